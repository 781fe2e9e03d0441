/* test_farm_nginx.c -- the farm behind Debian's nginx with the committed
 * conf (deploy/nginx/lumatrix.conf): the streams and events through the
 * proxy unbuffered, a .glb upload.  Real redis-server, lumatrixd and nginx
 * processes (farm_fixture.h, farm_jobs.h). */
#include "farm_jobs.h"
#include "image.h"
#include "test.h"
#include "texture.h"
#include "util.h"

#include <arpa/inet.h>
#include <errno.h>
#include <hiredis/hiredis.h>
#include <math.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdarg.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* Connects to port and sends GET path; the socket, or -1. */
static int open_get(int port, const char *path)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port) };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	struct timeval tv = { 0, 200000 };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	char head[512];
	int hn = snprintf(head, sizeof(head), "GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", path);
	if (connect(fd, (struct sockaddr *)&sa, sizeof(sa)) ||
	    send(fd, head, (size_t)hn, MSG_NOSIGNAL) != hn) {
		close(fd);
		return -1;
	}
	return fd;
}

/* Reads fd until needle has arrived (binary-safe) or timeout seconds
 * pass; 1 if it came. */
static int read_until(int fd, const char *needle, size_t nlen, double timeout)
{
	size_t cap = 1 << 20, len = 0;
	char *buf = malloc(cap);
	int found = 0;
	for (double t0 = now_s(); !found && now_s() - t0 < timeout && len < cap;) {
		ssize_t n = recv(fd, buf + len, cap - len, 0);
		if (n == 0)
			break;
		if (n > 0)
			len += (size_t)n;
		found = memmem(buf, len, needle, nlen) != NULL;
	}
	free(buf);
	return found;
}

static int job_finished(int port, const char *id)
{
	char path[128];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	if (farm_http(port, "GET", path, NULL, 10, &r))
		return -1;
	int done = strstr(r.body, "\"state\":\"done\"") || strstr(r.body, "\"state\":\"failed\"") ||
		   strstr(r.body, "\"state\":\"cancelled\"");
	resp_free(&r);
	return done;
}

/* What fd sends within secs seconds (SO_RCVTIMEO paces the loop), appended
 * to a growing buffer; eof set when the peer closes. */
struct sink {
	char *buf;
	size_t len, cap;
	int eof;
};

static void sink_read(int fd, struct sink *s, double secs)
{
	for (double t0 = now_s(); !s->eof && now_s() - t0 < secs;) {
		if (s->cap - s->len < 65536) {
			char *b = realloc(s->buf, s->cap + (1 << 20));
			if (!b)
				return;
			s->buf = b;
			s->cap += 1 << 20;
		}
		ssize_t n = recv(fd, s->buf + s->len, s->cap - s->len, 0);
		if (n == 0)
			s->eof = 1;
		else if (n > 0)
			s->len += (size_t)n;
	}
}

/* Bytes of the last whole PNG part in s: from the IEND before the last one
 * (or the start) to the last; 0 while there is none. */
static size_t sink_last_part(const struct sink *s)
{
	const char *prev = s->buf, *last = NULL, *end = s->buf + s->len;
	for (const char *p = s->buf; p && (p = memmem(p, (size_t)(end - p), "IEND", 4)); p += 4) {
		if (last)
			prev = last;
		last = p;
	}
	return last ? (size_t)(last - prev) : 0;
}

static int sink_count(const struct sink *s, const char *needle, size_t nlen)
{
	int n = 0;
	for (const char *p = s->buf, *end = s->buf + s->len;
	     p && (p = memmem(p, (size_t)(end - p), needle, nlen)); p += nlen)
		n++;
	return n;
}

/* FARM_SLOW at 192x144: parts of more than 8 KiB, past nginx's 4 KiB
 * buffers (the exposure is given, as it was when a job without one showed
 * black frames on api nodes: farm_same_png checks that case now). */
#define FARM_STREAM "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":192,\"height\":144," \
		    "\"exposure\":0,\"vpls\":4000,\"rows\":50,\"columns\":100,\"passes\":8," \
		    "\"seed\":5,\"visibility\":\"raytrace\"}"

/* Debian's nginx, as a normal user (nobody, when the tests run as root),
 * with the committed conf in front of two api nodes: only the upstream's
 * ports, the log folder and the TLS lines (listen 443 ssl, certificates)
 * are replaced (farm_nginx_start; its files live outside the checkout,
 * so the test passes wherever the checkout is).  Nothing on /events and /stream may wait in nginx: with the
 * worker stopped (SIGSTOP) the api nodes write nothing more, so whatever
 * they wrote must already be through nginx -- the first SSE event of a
 * queued job, and every multipart part a direct connection to an api node
 * got.  With proxy_buffering on, nginx holds the tail of a part that spans
 * its buffers until more comes, which fails the stream check (a 0.9 KB SSE
 * event fits one buffer and goes on even then).  A .glb upload passes. */
LM_TEST(farm_behind_nginx)
{
	struct proc redis = { 0 }, api[2] = { { 0 } }, w = { 0 };
	struct farm_nginx nginx;
	struct proc *const ngx = &nginx.p;
	char id[32], path[1100], err[512];
	struct resp r;
	if (access("/usr/sbin/nginx", X_OK)) {
		LM_NOTE("no /usr/sbin/nginx (deploy/install-deps.sh installs nginx-light): skipped");
		return;
	}
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api[0], &redis, "api", "api0", NULL) == 0, "api node 0 did not start");
	LM_CHECK(farm_node(&api[1], &redis, "api", "api1", NULL) == 0, "api node 1 did not start");
	LM_CHECK(farm_node(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	LM_CHECK(farm_nginx_start(&nginx, api[0].port, api[1].port, 0, err, sizeof(err)) == 0,
		 "%s", err);
	int up = 0;
	for (int i = 0; i < 100 && !up; i++, usleep(50000))
		if (farm_http(ngx->port, "GET", "/healthz", NULL, 2, &r) == 0) {
			up = r.status == 200;
			resp_free(&r);
		}
	LM_CHECK(up, "nginx did not answer /healthz (see %s)", nginx.error_log);

	/* the worker stopped: the job stays queued, its feed says so once
	 * (the next write would be a keep-alive, SSE_KEEPALIVE = 15 s later) */
	LM_CHECK(kill(w.pid, SIGSTOP) == 0, "SIGSTOP the worker");
	LM_CHECK(farm_post_job(ngx->port, FARM_STREAM, id, sizeof(id)) == 202, "POST through nginx");
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	int fd = open_get(ngx->port, path);
	LM_CHECK(fd >= 0, "no event feed");
	double t0 = now_s();
	int ev = read_until(fd, "event: progress", 15, 5);
	double t_event = now_s() - t0;
	close(fd);
	LM_CHECK(ev, "the queued job's first SSE event did not come through nginx in 5 s "
		     "(nothing else is written: does nginx buffer /events?)");

	/* the stream, through nginx and straight from an api node, until the
	 * direct one has a whole part of more than 8 KiB (the preview is
	 * smaller); then the worker stops again */
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream", id);
	int fdn = open_get(ngx->port, path), fdd = open_get(api[1].port, path);
	LM_CHECK(fdn >= 0 && fdd >= 0, "no stream");
	struct sink sn = { 0 }, sd = { 0 };
	LM_CHECK(kill(w.pid, SIGCONT) == 0, "SIGCONT the worker");
	t0 = now_s();
	while (sink_last_part(&sd) <= 8192 && !sd.eof && now_s() - t0 < 60)
		sink_read(fdd, &sd, 0.01);
	kill(w.pid, SIGSTOP);
	double t_direct = now_s() - t0;
	int finished = job_finished(api[1].port, id);
	size_t part_bytes = sink_last_part(&sd);
	/* what the api nodes wrote before the stop, read for up to 5 s more */
	double t1 = now_s();
	int nd = 0, nn = 0;
	do {
		sink_read(fdd, &sd, 0.2);
		sink_read(fdn, &sn, 0.2);
		nd = sink_count(&sd, "IEND", 4);
		nn = sink_count(&sn, "IEND", 4);
	} while (nn < nd && now_s() - t1 < 5);
	close(fdn);
	close(fdd);
	free(sn.buf);
	free(sd.buf);
	kill(w.pid, SIGCONT);
	LM_CHECK(part_bytes > 8192, "no PNG part of more than 8 KiB came straight from the api node "
		 "in 60 s (the last: %zu bytes)", part_bytes);
	LM_CHECK(finished == 0, "the job had ended when the part came (%.2f s)", t_direct);
	LM_CHECK(nn == nd,
		 "with the worker stopped, %d whole PNG parts came straight from the api node "
		 "but %d through nginx in 5 s (does nginx buffer /stream?)", nd, nn);
	LM_NOTE("through nginx: the queued job's first event %.2f s after the feed opened; "
		"with the worker stopped %.2f s after the stream opened, %d whole part(s) (the last "
		"%zu bytes), as many as straight from the api node", t_event, t_direct, nn, part_bytes);
	char state[32];
	farm_wait_job(ngx->port, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s through nginx ended %s", id, state);

	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	size_t len = 0;
	char *glb = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(glb, "%s", err);
	int st = http(ngx->port, "POST", "/v1/scenes?name=viaproxy", glb, len, NULL, 20, &r) == 0
			 ? r.status : -1;
	if (st >= 0)
		resp_free(&r);
	free(glb);
	LM_CHECK(st == 201, "upload of %zu bytes through nginx: %d", len, st);
	farm_nginx_stop(&nginx);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api[0], SIGTERM);
	farm_proc_kill(&api[1], SIGTERM);
	farm_proc_kill(&redis, SIGKILL);
}
