/* cli_http.c -- reading an HTTP/1.1 reply to close; see cli_http.h. */
#include "cli_http.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

/* Removes chunked framing from body[0..*len) in place (a chunk cut short
 * by the close keeps what came). */
static void dechunk(char *body, size_t *len)
{
	char *p = body, *end = body + *len, *out = body;
	while (p < end) {
		char *e;
		unsigned long n = strtoul(p, &e, 16);
		char *crlf = strstr(e, "\r\n");
		if (!crlf || n == 0)
			break;
		p = crlf + 2;
		if (n > (size_t)(end - p))
			n = (size_t)(end - p);
		memmove(out, p, n);
		out += n;
		p += n + 2;
	}
	*len = (size_t)(out - body);
	body[*len] = 0;
}

/* Everything fd sends until it closes, NUL-terminated, into *out (the
 * caller's) and *len; 0, or -1 (ENOMEM). */
static int read_all(int fd, char **out, size_t *len)
{
	size_t cap = 1 << 16, n = 0;
	char *buf = malloc(cap);
	if (!buf)
		goto oom;
	for (;;) {
		if (n + 4096 > cap) {
			char *nb = realloc(buf, cap *= 2);
			if (!nb)
				goto oom;
			buf = nb;
		}
		ssize_t got = recv(fd, buf + n, cap - n - 1, 0);
		if (got < 0 && errno == EINTR)
			continue;
		if (got <= 0)
			break;
		n += (size_t)got;
	}
	buf[n] = 0;
	*out = buf;
	*len = n;
	return 0;
oom:
	free(buf);
	errno = ENOMEM;
	return -1;
}

int lm_cli_http_read(int fd, struct lm_cli_http_reply *r)
{
	char *buf;
	size_t len;
	memset(r, 0, sizeof(*r));
	if (read_all(fd, &buf, &len))
		return -1;
	char *sep = strstr(buf, "\r\n\r\n");
	if (!sep || sscanf(buf, "HTTP/1.%*d %d", &r->status) != 1) {
		free(buf);
		r->status = 0;
		errno = EPROTO;
		return -1;
	}
	*sep = 0;
	r->head = strdup(buf);
	if (!r->head) {
		free(buf);
		errno = ENOMEM;
		return -1;
	}
	int chunked = strcasestr(r->head, "\r\ntransfer-encoding: chunked") != NULL;
	r->len = len - (size_t)(sep + 4 - buf);
	memmove(buf, sep + 4, r->len);
	buf[r->len] = 0;
	if (chunked)
		dechunk(buf, &r->len);
	r->body = buf;
	return 0;
}

void lm_cli_http_release(struct lm_cli_http_reply *r)
{
	free(r->head);
	free(r->body);
	memset(r, 0, sizeof(*r));
}
