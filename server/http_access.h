/* http_access.h -- which HTTP requests the token table (auth.h) lets in.
 *
 * With no table every request is served.  With one, every route but
 * /healthz and the page's own files (/, /index.html, /NAME.js, /NAME.css:
 * they hold no data, and the page asks for the token) needs
 * "Authorization: Bearer TOKEN", else 401 with WWW-Authenticate; a read
 * token gets 403 for anything but GET and HEAD.  The URLs an EventSource,
 * <img> or download link loads (/v1/jobs/ID/stream, /events, /image.*,
 * /frames/N/image.*, /stats.json) also take ?access_token=TOKEN, since those cannot send
 * headers; only those, since a token in a URL can end up in a proxy's
 * access log or the browser's history.  The decision is logged with the
 * token's name, never the token.  Pure but for the log: any thread.
 */
#ifndef LMD_HTTP_ACCESS_H
#define LMD_HTTP_ACCESS_H

#include <stddef.h>

struct lmd_auth;

/* Why a request was refused: the status (401 or 403), the
 * WWW-Authenticate value to send with a 401 (NULL for 403), and the
 * error's words. */
struct lmd_access_refusal {
	unsigned status;
	const char *challenge;
	char message[160];
};

/* 1 if the request may go on; else 0 with r filled.  authorization is
 * the Authorization header (NULL: none), query_token the ?access_token=
 * argument (NULL: none; read only where the URL takes one). */
int lmd_access_check(const struct lmd_auth *auth, const char *url, const char *method,
		     const char *authorization, const char *query_token,
		     struct lmd_access_refusal *r);

#endif
