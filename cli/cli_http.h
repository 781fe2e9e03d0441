/* cli_http.h -- the HTTP/1.1 reply reader of lumatrix's client commands
 * (cli_submit.c), which the end-to-end tests' client uses too
 * (tests/daemon_client.c): one request per connection (Connection:
 * close), so a reply is whatever the server sends until it closes.
 *
 * Layering: needs only libc; the CLI does not depend on the tests, the
 * tests link this object.
 */
#ifndef LM_CLI_HTTP_H
#define LM_CLI_HTTP_H

#include <stddef.h>

/* A whole reply.  head and body are the caller's (lm_cli_http_release). */
struct lm_cli_http_reply {
	int status;
	char *head;  /* the status line and headers, without the blank line; NUL-terminated */
	char *body;  /* de-chunked when the reply was chunked; NUL-terminated */
	size_t len;  /* of body */
};

/* Reads fd until the peer closes it, or a receive fails or times out
 * (SO_RCVTIMEO; EINTR is retried), and splits what came into r.
 * Returns 0, or -1 with r empty: errno ENOMEM, or EPROTO when what came
 * is not an HTTP reply (nothing at all included).  Does not close fd. */
int lm_cli_http_read(int fd, struct lm_cli_http_reply *r);
/* Frees r's head and body and empties it (an empty r is fine). */
void lm_cli_http_release(struct lm_cli_http_reply *r);

#endif
