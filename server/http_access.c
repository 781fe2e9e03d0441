/* http_access.c -- access control of the HTTP API; see http_access.h.
 * Owns nothing: the token table is the caller's (auth.h). */
#include "http_access.h"
#include "auth.h"
#include "log.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

#define CHALLENGE "Bearer realm=\"lumatrix\""

/* 1 if url is one of the page's own files (/, /index.html, /NAME.js,
 * /NAME.css), which hold no data and stay open so the page can ask for a
 * token. */
static int is_page_file(const char *url)
{
	if (!strcmp(url, "/") || !strcmp(url, "/index.html"))
		return 1;
	if (strchr(url + 1, '/'))
		return 0;
	size_t n = strlen(url);
	return (n > 3 && !strcmp(url + n - 3, ".js")) || (n > 4 && !strcmp(url + n - 4, ".css"));
}

static int is_image(const char *s)
{
	return !strcmp(s, "/image.png") || !strcmp(s, "/image.exr") || !strcmp(s, "/image.f32");
}

/* 1 if url may carry ?access_token= (what an EventSource, an <img> or a
 * download link loads: they cannot send an Authorization header): a
 * job's stream, events, stats.json and images, an animation frame's
 * (frames/N/image.*) among them. */
static int takes_query_token(const char *url)
{
	if (strncmp(url, "/v1/jobs/", 9))
		return 0;
	const char *sub = strchr(url + 9, '/');
	if (sub && !strncmp(sub, "/frames/", 8)) {
		size_t nd = strspn(sub + 8, "0123456789");
		return nd > 0 && is_image(sub + 8 + nd);
	}
	return sub && (!strcmp(sub, "/stream") || !strcmp(sub, "/events") || is_image(sub) ||
		       !strcmp(sub, "/stats.json"));
}

static int refuse(struct lmd_access_refusal *r, unsigned status, const char *challenge,
		  const char *message)
{
	r->status = status;
	r->challenge = challenge;
	snprintf(r->message, sizeof(r->message), "%s", message);
	return 0;
}

int lmd_access_check(const struct lmd_auth *auth, const char *url, const char *method,
		     const char *authorization, const char *query_token,
		     struct lmd_access_refusal *r)
{
	const char *tok = NULL;
	if (!auth || !strcmp(url, "/healthz") || is_page_file(url))
		return 1;
	if (authorization) {
		if (strncasecmp(authorization, "Bearer ", 7))
			return refuse(r, 401, CHALLENGE, "Authorization must be 'Bearer TOKEN'");
		tok = authorization + 7;
		while (*tok == ' ')
			tok++;
	} else if (takes_query_token(url)) {
		tok = query_token;
	}
	if (!tok)
		return refuse(r, 401, CHALLENGE, "a token is needed (Authorization: Bearer TOKEN)");
	const struct lmd_token *t = lmd_auth_find(auth, tok, strlen(tok), NULL);
	if (!t) {
		lmd_log(LMD_LOG_INFO, "token refused", "method=%s url=%s", method, url);
		return refuse(r, 401, CHALLENGE ", error=\"invalid_token\"", "the token is not valid");
	}
	int reads = !strcmp(method, "GET") || !strcmp(method, "HEAD");
	if (!reads && t->scope != LMD_SCOPE_SUBMIT) {
		lmd_log(LMD_LOG_INFO, "token lacks scope", "token=%s method=%s url=%s", t->name,
			method, url);
		char msg[160];
		snprintf(msg, sizeof(msg), "token '%s' may only read (scope read)", t->name);
		return refuse(r, 403, NULL, msg);
	}
	lmd_log(reads ? LMD_LOG_DEBUG : LMD_LOG_INFO, "request", "token=%s method=%s url=%s",
		t->name, method, url);
	return 1;
}
