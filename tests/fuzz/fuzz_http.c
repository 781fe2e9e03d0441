/* fuzz_http.c -- libFuzzer target for the daemon's HTTP layer: each input
 * is the bytes a client sends on one connection, to the real lmd_http
 * (the gate, libmicrohttpd, the route table, the job table, the queue,
 * the scene registry) started once in this process on a loopback port.
 * No render threads run (the jobs it accepts stay queued), so an input
 * costs a connection, not a render.  Each input goes to two of them: one
 * open, one with a token table (auth.h, FUZZ_TOKEN submit and a read
 * token).  Properties: no crash or memory error in our code (ASan), every
 * reply starts with a status line, and a JSON reply with a body is JSON
 * that jansson reads back (UTF-8 included); from the one with tokens, no
 * reply quotes a token, and an input holding no token gets no 2xx but on
 * the routes open to all (/healthz and the page's files).  Built by the Makefile with clang -fsanitize=fuzzer,address
 * (the server sources instrumented) into $(BUILD)/fuzz/fuzz_http and run by
 * tests/test_daemon_fuzz.c over tests/fuzz/corpus_http with -detect_leaks=0
 * (the daemon's state lives for the whole run). */
#include "auth.h"
#include "http.h"
#include "jobs.h"
#include "log.h"
#include "queue.h"
#include "scenes.h"

#include <arpa/inet.h>
#include <jansson.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

static int port, tport; /* open; with the token table */

#define FUZZ_TOKEN "fuzz-submit-token-0123456789"
#define FUZZ_READ_TOKEN "fuzz-read-token-0123456789"

static int free_port(void)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET };
	socklen_t sl = sizeof(sa);
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	bind(fd, (struct sockaddr *)&sa, sizeof(sa));
	getsockname(fd, (struct sockaddr *)&sa, &sl);
	close(fd);
	return ntohs(sa.sin_port);
}

static void start(void)
{
	static struct lmd_queue queue;
	static char page[] = "<!doctype html><title>fuzz</title>";
	char err[512];
	struct lmd_auth *auth = lmd_auth_parse("alice submit " FUZZ_TOKEN "\nbob read "
					       FUZZ_READ_TOKEN "\n", "fuzz", err, sizeof(err));
	if (!auth)
		abort();
	lmd_log_set_level(LMD_LOG_ERROR);
	struct lmd_jobs *jobs = lmd_jobs_create(60);
	lmd_jobs_set_result_budget(jobs, 64u << 20);
	struct lmd_scenes_config sc = { .memory_budget = 64u << 20, .max_uploads = 4,
					.id_prefix = lmd_jobs_id_prefix(jobs) };
	struct lmd_scenes *scenes = lmd_scenes_create(&sc);
	if (!jobs || !scenes || lmd_queue_local_init(&queue, 8))
		abort();
	for (int k = 0; k < 2; k++) {
		int *p = k ? &tport : &port;
		for (int tries = 0; tries < 20 && !*p; tries++) {
			int try_port = free_port();
			struct lmd_http_config hc = { .host = "127.0.0.1", .port = try_port,
						      .max_upload = 1u << 20, .longpoll_max = 0.05,
						      .index_html = page, .index_len = sizeof(page) - 1,
						      .threads = 2, .header_timeout = 0.5,
						      .max_connections = 64, .max_per_ip = 64,
						      .max_watchers = 16, .max_watchers_per_ip = 16,
						      .body_timeout = 1, .idle_timeout = 1,
						      .jobs = jobs, .queue = &queue, .scenes = scenes,
						      .auth = k ? auth : NULL };
			if (lmd_http_start(&hc, err, sizeof(err)))
				*p = try_port;
		}
		if (!*p) {
			fprintf(stderr, "fuzz_http: cannot start: %s\n", err);
			abort();
		}
	}
}

/* 1 if the request line of data names a route open without a token
 * (/healthz, /, /index.html, /NAME.js, /NAME.css), as far as it can be
 * read; 1 as well when it cannot (nothing to hold the reply to). */
static int open_route(const uint8_t *data, size_t size)
{
	const uint8_t *sp = memchr(data, ' ', size);
	if (!sp)
		return 1;
	size_t i = (size_t)(sp - data) + 1, j = i;
	while (j < size && data[j] != ' ' && data[j] != '?' && data[j] != '\r')
		j++;
	char path[256];
	if (j - i >= sizeof(path))
		return 0;
	memcpy(path, data + i, j - i);
	path[j - i] = 0;
	size_t n = j - i;
	if (!strcmp(path, "/healthz") || !strcmp(path, "/") || !strcmp(path, "/index.html"))
		return 1;
	return !strchr(path + (n ? 1 : 0), '/') &&
	       ((n > 3 && !strcmp(path + n - 3, ".js")) || (n > 4 && !strcmp(path + n - 4, ".css")));
}

/* The reply to data sent on one connection to port, in reply; its length. */
static size_t exchange(int to, const uint8_t *data, size_t size, char *reply, size_t cap)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)to) };
	struct timeval tv = { 0, 300000 };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
	if (connect(fd, (struct sockaddr *)&sa, sizeof(sa))) {
		close(fd);
		return 0;
	}
	for (size_t off = 0; off < size;) {
		ssize_t w = send(fd, data + off, size - off, MSG_NOSIGNAL);
		if (w <= 0)
			break;
		off += (size_t)w;
	}
	shutdown(fd, SHUT_WR);
	size_t n = 0;
	for (ssize_t r; n < cap && (r = recv(fd, reply + n, cap - n, 0)) > 0;)
		n += (size_t)r;
	close(fd);
	return n;
}

/* A reply: a status line; a JSON body that announces its length is JSON. */
static void check_reply(const char *b, size_t n, int head_request)
{
	if (!n)
		return; /* e.g. a body never completed: closed after its deadline */
	if (n < 12 || memcmp(b, "HTTP/1.", 7))
		abort();
	const char *end = memmem(b, n, "\r\n\r\n", 4);
	if (!end || head_request)
		return;
	size_t hl = (size_t)(end - b), bl = n - hl - 4;
	char head[4096];
	snprintf(head, sizeof(head), "%.*s", (int)(hl < sizeof(head) - 1 ? hl : sizeof(head) - 1), b);
	const char *cl = strcasestr(head, "\r\nContent-Length:");
	if (!strcasestr(head, "\r\nContent-Type: application/json") || !cl)
		return;
	if ((size_t)strtoull(cl + 17, NULL, 10) != bl || !bl)
		return;
	json_t *j = json_loadb(end + 4, bl, 0, NULL);
	if (!j)
		abort();
	json_decref(j);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static char reply[1 << 20];
	if (!port)
		start();
	int head = size >= 5 && !memcmp(data, "HEAD ", 5);
	size_t n = exchange(port, data, size, reply, sizeof(reply));
	check_reply(reply, n, head);
	n = exchange(tport, data, size, reply, sizeof(reply));
	check_reply(reply, n, head);
	if (memmem(reply, n, FUZZ_TOKEN, strlen(FUZZ_TOKEN)) ||
	    memmem(reply, n, FUZZ_READ_TOKEN, strlen(FUZZ_READ_TOKEN)))
		abort(); /* a token quoted back */
	/* a token may come percent-encoded in ?access_token= */
	static char plain[1 << 20];
	size_t pn = 0;
	for (size_t i = 0; i < size && pn < sizeof(plain); i++) {
		unsigned v;
		if (data[i] == '%' && i + 2 < size && sscanf((const char *)data + i + 1, "%2x", &v) == 1)
			plain[pn++] = (char)v, i += 2;
		else
			plain[pn++] = (char)data[i];
	}
	int has_token = memmem(plain, pn, FUZZ_TOKEN, strlen(FUZZ_TOKEN)) ||
			memmem(plain, pn, FUZZ_READ_TOKEN, strlen(FUZZ_READ_TOKEN));
	if (n >= 12 && reply[9] == '2' && !has_token && !open_route(data, size))
		abort(); /* served without a token */
	return 0;
}
