/* daemon_client.h -- what the daemon's end-to-end tests share
 * (tests/test_daemon_*.c): start the real lumatrixd (build/lumatrixd) on a
 * free loopback port, speak HTTP/1.1 to it over plain sockets as a client
 * would (one request per connection), and the small jobs they submit.
 * Jobs are small (64x64, few VPLs, 64-texel cube maps) so the suite stays
 * short.
 */
#ifndef LM_DAEMON_CLIENT_H
#define LM_DAEMON_CLIENT_H

#include "test.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "util.h"

#include <jansson.h>

#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* --- a tiny HTTP/1.1 client (Connection: close) --- */

/* A whole response; resp_free releases it. */
struct resp {
	int status;
	char *head;   /* raw header block */
	char *body;   /* de-chunked, NUL-terminated */
	size_t len;
};
void resp_free(struct resp *r);
/* The monotonic clock, seconds. */
double now_s(void);
/* A connection to 127.0.0.1:port with send and receive timeouts, or -1. */
int dial(int port, double timeout);
/* A connection to port from the loopback address src ("127.0.0.N": every
 * 127/8 address is local, so one test can be many clients), or -1. */
int dial_from(int port, const char *src);
/* GET path from src with extra header lines ("K: V\r\n...", or NULL),
 * nothing read yet; the socket, or -1. */
int get_from(int port, const char *src, const char *path, const char *extra);
/* The status of the reply on fd within wait seconds: the code; 0 when
 * the connection was reset or closed before a status line; -1 when
 * nothing came in time.  The first bytes go to got. */
int reply_status(int fd, double wait, char *got, size_t gotlen);
/* All n bytes, or -1. */
int send_all(int fd, const void *p, size_t n);
/* Sends a request; extra is more header lines ("K: V\r\n..."), or NULL.
 * Reads the whole response (until close) into r (free with resp_free).
 * Returns 0 or -1 (no connection, or no HTTP response). */
int http(int port, const char *method, const char *path, const void *body, size_t blen,
	 const char *extra, double timeout, struct resp *r);
/* The value of header name in r (a thread-local buffer), or NULL. */
const char *header(const struct resp *r, const char *name);
/* 1 if r's body is a PNG. */
int is_png(const struct resp *r);
/* The value of the sample line that starts with name (a leading newline
 * ignored; # HELP/# TYPE lines skipped; without a trailing space or
 * labels, the name must be whole) in a /metrics body, or -1 when absent. */
double metric(const char *body, const char *name);
/* The bytes of build/scenes/NAME.glb (the caller frees), their count in
 * *len; NULL when it cannot be read. */
char *built_scene(const char *name, size_t *len);
/* Writes text to path; 0 or -1. */
int write_text(const char *path, const char *text);

/* --- the daemon under test --- */

struct daemon {
	pid_t pid;
	int port;
	char log[1024];     /* its stderr, in the test's scratch folder */
};
/* Starts lumatrixd with extra options (NULL-terminated) on 127.0.0.1 and
 * waits for /healthz.  Returns 0 or -1.  The daemon dies with the test. */
int daemon_start(struct daemon *d, ...);
/* The same on host (0.0.0.0: every address, loopback included). */
int daemon_start_on(struct daemon *d, const char *host, ...);
/* SIGTERM and wait; returns the exit status, or -1 if it did not exit
 * within timeout seconds (then it is killed). */
int daemon_stop(struct daemon *d, double timeout);
/* POST /v1/jobs; returns the status, with the new job's id in id on 202. */
int post_job(struct daemon *d, const char *json, char *id, size_t idlen);
/* Polls until the job leaves queued/running; returns its final state
 * in state (or "timeout"). */
void wait_job(struct daemon *d, const char *id, double timeout, char *state, size_t n);
/* The job's document, parsed (the caller frees), or NULL. */
json_t *get_job(struct daemon *d, const char *id);

/* --- jobs the tests submit (JSON members, without the braces) --- */

#define SMALL_RT_BASE "\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64," \
		      "\"vpls\":2000,\"rows\":50,\"columns\":100,\"visibility\":\"raytrace\""
#define SMALL_RT SMALL_RT_BASE ",\"seed\":7"
#define SMALL_SM "\"scene\":\"cornell\",\"method\":\"reference\",\"width\":64,\"height\":64," \
		 "\"vpls\":500,\"cube_size\":64,\"seed\":3,\"visibility\":\"shadowmap\""
/* a few seconds of columns: long enough to watch, poll and cancel */
#define LONG_BASE "\"scene\":\"cornell\",\"method\":\"reference\",\"width\":96,\"height\":96," \
		  "\"cube_size\":64,\"visibility\":\"shadowmap\""
#define LONG_SM LONG_BASE ",\"vpls\":6000,\"seed\":5"
#define HUGE_SM LONG_BASE ",\"vpls\":200000,\"seed\":5"

/* tokens of the access-control tests (--token-file) */
#define TOK_ALICE "alice-0123456789abcdef-submit"
#define TOK_BOB "bob-0123456789abcdef-read"

#endif
