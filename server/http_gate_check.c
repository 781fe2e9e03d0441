/* http_gate_check.c -- what the gate reads of a request's head
 * (http_gate.h, http_gate_local.h): the framing check (request line,
 * header names and values, Content-Length, Transfer-Encoding), whether a
 * request is a watcher (stream, feed, long-poll), a header's value.  Pure
 * functions, thread-safe. */
#include "http_gate_local.h"
#include "util.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static int is_tchar(unsigned char c)
{
	return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
	       (c && strchr("!#$%&'*+-.^_`|~", c));
}

/* One header's value without the optional whitespace around it. */
void lmd_gate_trim(const char **v, size_t *n)
{
	while (*n && (**v == ' ' || **v == '\t'))
		(*v)++, (*n)--;
	while (*n && ((*v)[*n - 1] == ' ' || (*v)[*n - 1] == '\t'))
		(*n)--;
}

static int fail(char *err, size_t errlen, const char *msg)
{
	lm_seterr(err, errlen, "%s", msg);
	return -EINVAL;
}

/* The request line: METHOD SP target SP HTTP/1.x, the target in visible
 * ASCII from '/' (or "*"), with no %00. */
static int check_request_line(const char *p, size_t n, char *err, size_t errlen)
{
	size_t i = 0;
	while (i < n && is_tchar((unsigned char)p[i]))
		i++;
	if (i == 0 || i >= n || p[i] != ' ')
		return fail(err, errlen, "malformed request line (expected METHOD /path HTTP/1.1)");
	size_t t0 = ++i;
	while (i < n && p[i] != ' ') {
		unsigned char c = (unsigned char)p[i];
		if (c <= 0x20 || c >= 0x7f)
			return fail(err, errlen, "the request target holds a control, space or non-ASCII byte (percent-encode it)");
		if (c == '%' && i + 2 < n && p[i + 1] == '0' && p[i + 2] == '0')
			return fail(err, errlen, "NUL (%00) in the request target");
		i++;
	}
	if (i == t0 || i >= n || (p[t0] != '/' && !(i - t0 == 1 && p[t0] == '*')))
		return fail(err, errlen, "malformed request line (expected METHOD /path HTTP/1.1)");
	i++;
	if (n - i != 8 || memcmp(p + i, "HTTP/1.", 7) || (p[i + 7] != '0' && p[i + 7] != '1'))
		return fail(err, errlen, "unsupported HTTP version (HTTP/1.0 or HTTP/1.1)");
	return 0;
}

int lmd_gate_check(const char *buf, size_t len, char *err, size_t errlen)
{
	int have_cl = 0, have_te = 0, have_authz = 0;
	uint64_t cl = 0;
	/* Every line ends in CRLF; no CR or LF elsewhere. */
	for (size_t i = 0; i < len; i++) {
		if (buf[i] == '\n' && (i == 0 || buf[i - 1] != '\r'))
			return fail(err, errlen, "bare LF in the request head (lines end in CRLF)");
		if (buf[i] == '\r' && (i + 1 >= len || buf[i + 1] != '\n'))
			return fail(err, errlen, "bare CR in the request head");
	}
	if (len < 4 || memcmp(buf + len - 4, "\r\n\r\n", 4))
		return fail(err, errlen, "incomplete request head");
	const char *p = buf, *end = buf + len - 2; /* end: the blank line */
	const char *eol = memchr(p, '\r', (size_t)(end - p));
	if (check_request_line(p, (size_t)(eol - p), err, errlen))
		return -EINVAL;
	for (p = eol + 2; p < end; p = eol + 2) {
		eol = memchr(p, '\r', (size_t)(end - p));
		size_t n = (size_t)(eol - p), k = 0;
		if (p[0] == ' ' || p[0] == '\t')
			return fail(err, errlen, "folded header line (obsolete line folding is refused)");
		while (k < n && is_tchar((unsigned char)p[k]))
			k++;
		if (k == 0 || k >= n || p[k] != ':')
			return fail(err, errlen, "malformed header line (expected Name: value)");
		const char *v = p + k + 1;
		size_t vn = n - k - 1;
		for (size_t i = 0; i < vn; i++) {
			unsigned char c = (unsigned char)v[i];
			if ((c < 0x20 && c != '\t') || c == 0x7f)
				return fail(err, errlen, "control byte in a header value");
		}
		lmd_gate_trim(&v, &vn);
		if (k == 14 && !strncasecmp(p, "Content-Length", 14)) {
			uint64_t x = 0;
			if (vn == 0)
				return fail(err, errlen, "empty Content-Length");
			for (size_t i = 0; i < vn; i++) {
				if (v[i] < '0' || v[i] > '9')
					return fail(err, errlen, "Content-Length is not a decimal number of bytes");
				unsigned d = (unsigned)(v[i] - '0');
				if (x > (UINT64_MAX - d) / 10)
					return fail(err, errlen, "Content-Length is 2^64 or more");
				x = x * 10 + d;
			}
			if (have_cl && x != cl)
				return fail(err, errlen, "two different Content-Length headers");
			have_cl = 1;
			cl = x;
		} else if (k == 13 && !strncasecmp(p, "Authorization", 13)) {
			/* which one counts is not defined: a proxy may check one
			 * and pass both */
			if (have_authz++)
				return fail(err, errlen, "more than one Authorization header");
		} else if (k == 17 && !strncasecmp(p, "Transfer-Encoding", 17)) {
			if (have_te)
				return fail(err, errlen, "more than one Transfer-Encoding header");
			if (vn != 7 || strncasecmp(v, "chunked", 7))
				return fail(err, errlen, "Transfer-Encoding other than chunked");
			have_te = 1;
		}
	}
	if (have_cl && have_te)
		return fail(err, errlen, "Content-Length together with Transfer-Encoding");
	return 0;
}

/* The value of the last header line named name (len n) in head, or NULL. */
const char *lmd_gate_last_header(const char *head, size_t len, const char *name, size_t n,
				 size_t *vlen)
{
	const char *found = NULL, *end = head + len;
	for (const char *p = memchr(head, '\n', len); p && p + 1 < end;
	     p = memchr(p + 1, '\n', (size_t)(end - p - 1))) {
		const char *line = p + 1, *eol = memchr(line, '\r', (size_t)(end - line));
		if (!eol || (size_t)(eol - line) <= n || line[n] != ':' || strncasecmp(line, name, n))
			continue;
		const char *v = line + n + 1;
		size_t vn = (size_t)(eol - v);
		lmd_gate_trim(&v, &vn);
		found = v;
		*vlen = vn;
	}
	return found;
}

int lmd_gate_is_watcher(const char *head, size_t len)
{
	const char *sp = memchr(head, ' ', len);
	if (!sp || sp - head != 3 || memcmp(head, "GET", 3))
		return 0;
	const char *t = sp + 1, *end = head + len;
	const char *te = memchr(t, ' ', (size_t)(end - t));
	if (!te || te - t < 10 || memcmp(t, "/v1/jobs/", 9))
		return 0;
	const char *q = memchr(t, '?', (size_t)(te - t));
	const char *pe = q ? q : te;
	const char *sub = memchr(t + 9, '/', (size_t)(pe - t - 9));
	if (!sub)
		return 0;
	size_t sn = (size_t)(pe - sub);
	if ((sn == 7 && !memcmp(sub, "/stream", 7)) || (sn == 7 && !memcmp(sub, "/events", 7)))
		return 1;
	/* ?after=V on an image: a long-poll */
	int after = 0;
	for (const char *a = q; a && a < te; a = memchr(a + 1, '&', (size_t)(te - a - 1)))
		after |= te - a > 6 && !memcmp(a + 1, "after=", 6);
	if (!after)
		return 0;
	const char *img = sub;
	if (sn > 8 && !memcmp(sub, "/frames/", 8)) {
		img = sub + 8;
		while (img < pe && *img >= '0' && *img <= '9')
			img++;
	}
	size_t in = (size_t)(pe - img);
	return in == 10 && (!memcmp(img, "/image.png", 10) || !memcmp(img, "/image.exr", 10) ||
			    !memcmp(img, "/image.f32", 10));
}
