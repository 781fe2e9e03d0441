/* auth.c -- the token table and its constant-time comparison; see auth.h. */
#include "auth.h"
#include "util.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct lmd_auth {
	size_t n;
	struct lmd_token *t;
};

int lmd_ct_equal(const void *a, size_t alen, const void *b, size_t blen, size_t *touched)
{
	const volatile unsigned char *pa = a, *pb = b;
	/* Lengths are not secret from the side that sent them, but the
	 * stored one is: fold both into the result rather than branching. */
	size_t over = (alen > LMD_TOKEN_MAX) | (blen > LMD_TOKEN_MAX);
	size_t la = over ? 0 : alen, lb = over ? 0 : blen;
	unsigned diff = (unsigned)over | (unsigned)((la ^ lb) != 0);
	for (size_t i = 0; i < LMD_TOKEN_MAX; i++) {
		/* mask is all ones while i is inside the buffer: no branch and
		 * no read past its end */
		unsigned char ma = (unsigned char)-(unsigned char)(i < la);
		unsigned char mb = (unsigned char)-(unsigned char)(i < lb);
		unsigned char ca = pa ? pa[i < la ? i : 0] & ma : 0;
		unsigned char cb = pb ? pb[i < lb ? i : 0] & mb : 0;
		diff |= (unsigned)(ca ^ cb);
	}
	if (touched)
		*touched += LMD_TOKEN_MAX;
	return diff == 0;
}

const struct lmd_token *lmd_auth_find(const struct lmd_auth *a, const char *tok, size_t len,
				      size_t *touched)
{
	const struct lmd_token *hit = NULL;
	if (!a)
		return NULL;
	for (size_t i = 0; i < a->n; i++) {
		int eq = lmd_ct_equal(tok, len, a->t[i].token, a->t[i].len, touched);
		/* tokens are unique (the parser refuses duplicates): at most
		 * one eq is 1, and every entry is compared regardless */
		hit = eq ? &a->t[i] : hit;
	}
	return hit;
}

static int name_ok(const char *s, size_t n)
{
	if (!n || n >= sizeof(((struct lmd_token *)0)->name))
		return 0;
	for (size_t i = 0; i < n; i++)
		if (!strchr("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-@",
			    s[i]) || !s[i])
			return 0;
	return 1;
}

/* The fields f (NAME SCOPE TOKEN) of line line checked against the
 * tokens of a so far: 0 with *sc the scope, or -1 with err set. */
static int check_fields(const struct lmd_auth *a, char *const f[3], const char *path, int line,
			enum lmd_scope *sc, char *err, size_t errlen)
{
	/* Errors name the line and the field, never a field's text: on
	 * a malformed line any field could be a token. */
	if (!name_ok(f[0], strlen(f[0]))) {
		lm_seterr(err, errlen,
			  "%s:%d: the name (first field) is not 1..63 letters, digits, "
			  "'_', '.', '-', '@'", path, line);
		return -1;
	}
	if (!strcmp(f[1], "submit"))
		*sc = LMD_SCOPE_SUBMIT;
	else if (!strcmp(f[1], "read"))
		*sc = LMD_SCOPE_READ;
	else {
		lm_seterr(err, errlen,
			  "%s:%d: the scope (second field) is neither submit nor read",
			  path, line);
		return -1;
	}
	size_t tl = strlen(f[2]);
	if (tl < 16 || tl > LMD_TOKEN_MAX) {
		lm_seterr(err, errlen,
			  "%s:%d: the token (third field) has %zu characters, expected 16..%d",
			  path, line, tl, LMD_TOKEN_MAX);
		return -1;
	}
	for (size_t i = 0; i < tl; i++)
		if ((unsigned char)f[2][i] < 0x21 || (unsigned char)f[2][i] > 0x7e) {
			lm_seterr(err, errlen,
				  "%s:%d: the token (third field) holds a byte that is not "
				  "printable ASCII", path, line);
			return -1;
		}
	for (size_t i = 0; i < a->n; i++) {
		if (!strcmp(a->t[i].name, f[0])) {
			lm_seterr(err, errlen, "%s:%d: the name is the one of line %d", path,
				  line, a->t[i].line);
			return -1;
		}
		if (lmd_ct_equal(f[2], tl, a->t[i].token, a->t[i].len, NULL)) {
			lm_seterr(err, errlen, "%s:%d: the token is the one of line %d", path,
				  line, a->t[i].line);
			return -1;
		}
	}
	return 0;
}

struct lmd_auth *lmd_auth_parse(const char *text, const char *path, char *err, size_t errlen)
{
	struct lmd_auth *a = calloc(1, sizeof(*a));
	size_t cap = 0;
	int line = 0;
	if (!a) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	for (const char *p = text; p && *p;) {
		const char *end = strchr(p, '\n');
		size_t ll = end ? (size_t)(end - p) : strlen(p);
		char buf[1024];
		line++;
		if (ll >= sizeof(buf)) {
			lm_seterr(err, errlen, "%s:%d: line too long", path, line);
			goto fail;
		}
		memcpy(buf, p, ll);
		buf[ll] = 0;
		p = end ? end + 1 : NULL;
		/* A comment is a whole line: a '#' anywhere else belongs to its
		 * field (a token may hold one). */
		if (buf[strspn(buf, " \t\r")] == '#')
			continue;
		char *f[4] = { 0 }, *save = NULL;
		int nf = 0;
		for (char *w = strtok_r(buf, " \t\r", &save); w; w = strtok_r(NULL, " \t\r", &save))
			if (nf < 4)
				f[nf++] = w;
			else
				nf++;
		if (nf == 0)
			continue;
		if (nf != 3) {
			lm_seterr(err, errlen, "%s:%d: expected NAME SCOPE TOKEN, got %d field%s",
				  path, line, nf, nf == 1 ? "" : "s");
			goto fail;
		}
		enum lmd_scope sc;
		size_t tl = strlen(f[2]);
		if (check_fields(a, f, path, line, &sc, err, errlen))
			goto fail;
		if (a->n == cap) {
			size_t nc = cap ? cap * 2 : 8;
			struct lmd_token *t = realloc(a->t, nc * sizeof(*t));
			if (!t) {
				lm_seterr(err, errlen, "out of memory");
				goto fail;
			}
			a->t = t;
			cap = nc;
		}
		struct lmd_token *t = &a->t[a->n++];
		memset(t, 0, sizeof(*t));
		snprintf(t->name, sizeof(t->name), "%s", f[0]);
		t->scope = sc;
		t->line = line;
		t->len = tl;
		memcpy(t->token, f[2], tl);
	}
	if (!a->n) {
		lm_seterr(err, errlen, "%s: no tokens (lines NAME SCOPE TOKEN)", path);
		goto fail;
	}
	return a;
fail:
	lmd_auth_destroy(a);
	return NULL;
}

struct lmd_auth *lmd_auth_load(const char *path, char *err, size_t errlen)
{
	char e[512];
	size_t len;
	char *text = lm_read_file(path, &len, e, sizeof(e));
	if (!text) {
		lm_seterr(err, errlen, "%s", e);
		return NULL;
	}
	if (memchr(text, 0, len)) {
		lm_seterr(err, errlen, "%s: holds a NUL byte", path);
		free(text);
		return NULL;
	}
	struct lmd_auth *a = lmd_auth_parse(text, path, err, errlen);
	/* the file's copy of the tokens goes now */
	memset(text, 0, len);
	free(text);
	return a;
}

void lmd_auth_destroy(struct lmd_auth *a)
{
	if (!a)
		return;
	if (a->t)
		memset(a->t, 0, a->n * sizeof(*a->t));
	free(a->t);
	free(a);
}

size_t lmd_auth_count(const struct lmd_auth *a)
{
	return a ? a->n : 0;
}
