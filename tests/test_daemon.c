/* test_daemon.c -- end-to-end tests of lumatrixd: each test starts the real
 * daemon (build/lumatrixd) on a free loopback port and talks HTTP to it
 * over plain sockets, as a client would: submit, poll, long-poll, stream,
 * SSE, cancel, concurrent clients, bad input, scene uploads and eviction,
 * SIGTERM; the final image is compared with the CLI's for the same job.
 * Also runs the libFuzzer targets (job parser, glTF loader) for a bounded
 * time and the headless-Chromium test of the web page.  Jobs are small
 * (64x64, few VPLs, 64-texel cube maps) so the suite stays short.
 */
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
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* --- a tiny HTTP/1.1 client (Connection: close) --- */

struct resp {
	int status;
	char *head;   /* raw header block */
	char *body;
	size_t len;
};

static void resp_free(struct resp *r)
{
	free(r->head);
	free(r->body);
	memset(r, 0, sizeof(*r));
}

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int dial(int port, double timeout)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port) };
	struct timeval tv = { (time_t)timeout, (long)((timeout - floor(timeout)) * 1e6) };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
	if (connect(fd, (struct sockaddr *)&sa, sizeof(sa))) {
		close(fd);
		return -1;
	}
	return fd;
}

static int send_all(int fd, const void *p, size_t n)
{
	const char *c = p;
	while (n) {
		ssize_t w = send(fd, c, n, MSG_NOSIGNAL);
		if (w <= 0)
			return -1;
		c += w;
		n -= (size_t)w;
	}
	return 0;
}

/* Sends a request; extra is more header lines ("K: V\r\n..."), or NULL.
 * Reads the whole response (until close).  Returns 0 or -1. */
static int http(int port, const char *method, const char *path, const void *body, size_t blen,
		const char *extra, double timeout, struct resp *r)
{
	char head[2048];
	memset(r, 0, sizeof(*r));
	int fd = dial(port, timeout);
	if (fd < 0)
		return -1;
	int hn = snprintf(head, sizeof(head),
			  "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n%s"
			  "Content-Length: %zu\r\n\r\n",
			  method, path, extra ? extra : "", blen);
	if (send_all(fd, head, (size_t)hn) || (blen && send_all(fd, body, blen))) {
		/* a 413 may close while we send: read what came back */
	}
	size_t cap = 65536, len = 0;
	char *buf = malloc(cap);
	for (;;) {
		if (len + 4096 > cap)
			buf = realloc(buf, cap *= 2);
		ssize_t n = recv(fd, buf + len, cap - len - 1, 0);
		if (n <= 0)
			break;
		len += (size_t)n;
	}
	close(fd);
	buf[len] = 0;
	char *sep = strstr(buf, "\r\n\r\n");
	if (!sep || sscanf(buf, "HTTP/1.%*d %d", &r->status) != 1) {
		free(buf);
		return -1;
	}
	size_t hl = (size_t)(sep - buf);
	r->head = strndup(buf, hl);
	/* de-chunk if needed */
	char *b = sep + 4;
	size_t bl = len - hl - 4;
	if (strcasestr(r->head, "Transfer-Encoding: chunked")) {
		char *out = malloc(bl + 1);
		size_t ol = 0;
		char *p = b;
		while (p < b + bl) {
			unsigned long n = strtoul(p, &p, 16);
			p = strstr(p, "\r\n");
			if (!p || n == 0)
				break;
			p += 2;
			memcpy(out + ol, p, n);
			ol += n;
			p += n + 2;
		}
		r->body = out;
		r->len = ol;
		out[ol] = 0;
	} else {
		r->body = malloc(bl + 1);
		memcpy(r->body, b, bl);
		r->body[bl] = 0;
		r->len = bl;
	}
	free(buf);
	return 0;
}

/* The value of header name in r (a static buffer), or NULL. */
static const char *header(const struct resp *r, const char *name)
{
	static __thread char v[256];
	char key[128];
	snprintf(key, sizeof(key), "\r\n%s:", name);
	const char *p = strcasestr(r->head, key);
	if (!p)
		return NULL;
	p += strlen(key);
	while (*p == ' ')
		p++;
	size_t n = strcspn(p, "\r\n");
	if (n >= sizeof(v))
		n = sizeof(v) - 1;
	memcpy(v, p, n);
	v[n] = 0;
	return v;
}

/* --- the daemon under test --- */

struct daemon {
	pid_t pid;
	int port;
	char log[1024];
};

/* Starts lumatrixd with extra options (NULL-terminated) and waits for
 * /healthz.  Returns 0 or -1. */
static int daemon_start_va(struct daemon *d, const char *host, va_list ap)
{
	char bin[1024], listen[64];
	const char *argv[32];
	int n = 0;
	d->port = lm_test_free_port();
	snprintf(bin, sizeof(bin), "%s/lumatrixd", lm_test_builddir());
	snprintf(listen, sizeof(listen), "%s:%d", host, d->port);
	snprintf(d->log, sizeof(d->log), "%s/daemon.log", lm_test_tmpdir());
	argv[n++] = bin;
	argv[n++] = "--listen";
	argv[n++] = listen;
	for (const char *a; n < 30 && (a = va_arg(ap, const char *)) != NULL;)
		argv[n++] = a;
	argv[n] = NULL;
	d->pid = fork();
	if (d->pid == 0) {
		prctl(PR_SET_PDEATHSIG, SIGKILL); /* a failed test leaves no daemon behind */
		FILE *f = freopen(d->log, "w", stderr);
		(void)f;
		execv(bin, (char *const *)argv);
		_exit(127);
	}
	for (int i = 0; i < 200; i++) {
		struct resp r;
		if (http(d->port, "GET", "/healthz", NULL, 0, NULL, 2, &r) == 0) {
			int ok = r.status == 200;
			resp_free(&r);
			if (ok)
				return 0;
		}
		if (waitpid(d->pid, NULL, WNOHANG) == d->pid)
			return -1;
		usleep(50000);
	}
	return -1;
}

static int daemon_start(struct daemon *d, ...)
{
	va_list ap;
	va_start(ap, d);
	int rc = daemon_start_va(d, "127.0.0.1", ap);
	va_end(ap);
	return rc;
}

/* The same on host (0.0.0.0: every address, loopback included). */
static int daemon_start_on(struct daemon *d, const char *host, ...)
{
	va_list ap;
	va_start(ap, host);
	int rc = daemon_start_va(d, host, ap);
	va_end(ap);
	return rc;
}

/* SIGTERM and wait; returns the exit status, or -1 if it did not exit
 * within timeout seconds (then it is killed). */
static int daemon_stop(struct daemon *d, double timeout)
{
	int st;
	if (d->pid <= 0)
		return -1;
	kill(d->pid, SIGTERM);
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(20000))
		if (waitpid(d->pid, &st, WNOHANG) == d->pid) {
			d->pid = 0;
			return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
		}
	kill(d->pid, SIGKILL);
	waitpid(d->pid, &st, 0);
	d->pid = 0;
	return -1;
}

static int post_job(struct daemon *d, const char *json, char *id, size_t idlen)
{
	struct resp r;
	if (http(d->port, "POST", "/v1/jobs", json, strlen(json),
		 "Content-Type: application/json\r\n", 10, &r))
		return -1;
	int st = r.status;
	const char *p = strstr(r.body, "\"id\":\"");
	if (st == 202 && p && id)
		snprintf(id, idlen, "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	return st;
}

/* Polls until the job leaves queued/running; returns its final state
 * in state (or "timeout"). */
static void wait_job(struct daemon *d, const char *id, double timeout, char *state, size_t n)
{
	char path[128];
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	snprintf(state, n, "timeout");
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(30000)) {
		struct resp r;
		if (http(d->port, "GET", path, NULL, 0, NULL, 10, &r))
			continue;
		const char *p = strstr(r.body, "\"state\":\"");
		int fin = p && (!strncmp(p + 9, "done", 4) || !strncmp(p + 9, "failed", 6) ||
				!strncmp(p + 9, "cancelled", 9));
		if (fin)
			snprintf(state, n, "%.*s", (int)strcspn(p + 9, "\""), p + 9);
		if (fin && !strncmp(p + 9, "failed", 6))
			LM_NOTE("job %s failed: %s", id, r.body);
		resp_free(&r);
		if (fin)
			return;
	}
}

static int is_png(const struct resp *r)
{
	return r->len > 8 && !memcmp(r->body, "\x89PNG\r\n\x1a\n", 8);
}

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

LM_TEST(daemon_submit_poll_images)
{
	struct daemon d;
	struct resp r;
	char id[32], state[32], path[128];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "POST", "/v1/jobs", "{" SMALL_RT "}", strlen("{" SMALL_RT "}"), NULL,
		      10, &r) == 0, "no answer");
	LM_CHECK(r.status == 202, "POST /v1/jobs: %d %s", r.status, r.body);
	const char *loc = header(&r, "Location");
	LM_CHECK(loc && !strncmp(loc, "/v1/jobs/j-", 11), "Location: %s", loc ? loc : "(none)");
	snprintf(id, sizeof(id), "%s", loc + 9);
	resp_free(&r);
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);

	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "GET job");
	LM_CHECK(strstr(r.body, "\"progress\":1") && strstr(r.body, "\"clustering\":") &&
		 strstr(r.body, "\"columns\":"), "job JSON lacks progress/timings: %s", r.body);
	resp_free(&r);

	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET png");
	LM_CHECK(r.status == 200 && is_png(&r), "image.png: %d, %zu bytes", r.status, r.len);
	const char *ver = header(&r, "X-Image-Version");
	LM_CHECK(ver && atoi(ver) >= 1, "X-Image-Version: %s", ver ? ver : "(none)");
	char etag[128], inm[192];
	snprintf(etag, sizeof(etag), "%s", header(&r, "ETag") ? header(&r, "ETag") : "");
	LM_CHECK(etag[0] == '"', "no ETag");
	resp_free(&r);
	snprintf(inm, sizeof(inm), "If-None-Match: %s\r\n", etag);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, inm, 10, &r) == 0 && r.status == 304,
		 "If-None-Match: %d", r.status);
	resp_free(&r);

	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET exr");
	LM_CHECK(r.status == 200 && r.len > 4 && !memcmp(r.body, "\x76\x2f\x31\x01", 4),
		 "image.exr: %d, %zu bytes", r.status, r.len);
	resp_free(&r);

	LM_CHECK(http(d.port, "GET", "/v1/jobs", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, id), "GET /v1/jobs lacks %s", id);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* What the web console reads: the served defaults, the float image, PNGs
 * at another exposure, the stats download, scene lights, the page's files. */
LM_TEST(daemon_console_endpoints)
{
	struct daemon d;
	struct resp r, e;
	char id[32], state[32], path[160], err[256];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "GET", "/v1/params", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "GET /v1/params");
	json_t *pj = json_loadb(r.body, r.len, 0, NULL);
	json_t *mrcs = NULL, *ref = NULL, *v;
	size_t k;
	json_array_foreach(json_object_get(pj, "methods"), k, v) {
		const char *n = json_string_value(json_object_get(v, "name"));
		if (n && !strcmp(n, "mrcs"))
			mrcs = json_object_get(v, "params");
		if (n && !strcmp(n, "reference"))
			ref = json_object_get(v, "params");
	}
	LM_CHECK(json_array_size(json_object_get(pj, "methods")) == LM_METHOD_COUNT,
		 "methods: %s", r.body);
	LM_CHECK(mrcs && json_integer_value(json_object_get(json_object_get(mrcs, "rows"),
							     "default")) == 300 &&
			 json_integer_value(json_object_get(json_object_get(mrcs, "columns"),
							    "default")) == 900,
		 "mrcs defaults: %s", r.body);
	LM_CHECK(ref && json_object_size(ref) == 0, "reference has no parameters of its own");
	LM_CHECK(json_integer_value(json_object_get(json_object_get(json_object_get(pj, "common"),
								     "cube_size"), "default")) == 512,
		 "cube_size default: %s", r.body);
	json_t *spp = json_object_get(json_object_get(pj, "common"), "spp");
	LM_CHECK(json_integer_value(json_object_get(spp, "default")) == 4 &&
			 json_integer_value(json_object_get(spp, "max")) == LM_MAX_SPP,
		 "spp: %s", r.body);
	json_decref(pj);
	resp_free(&r);

	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.f32", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "f32");
	LM_CHECK(r.len == 64 * 64 * 12 && header(&r, "X-Image-Width") &&
			 atoi(header(&r, "X-Image-Width")) == 64,
		 "image.f32: %zu bytes", r.len);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &e) == 0 && e.status == 200, "exr");
	char exr[512];
	snprintf(exr, sizeof(exr), "%s/console.exr", lm_test_tmpdir());
	FILE *f = fopen(exr, "wb");
	LM_CHECK(f && fwrite(e.body, 1, e.len, f) == e.len && fclose(f) == 0, "write %s", exr);
	struct lm_image *img = lm_image_read_exr(exr, err, sizeof(err));
	LM_CHECK(img, "%s", err);
	LM_CHECK(!memcmp(img->rgb, r.body, r.len), "image.f32 differs from the EXR's pixels");
	lm_image_free(img);
	resp_free(&r);
	resp_free(&e);

	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && is_png(&r), "png");
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?exposure=2", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &e) == 0 && is_png(&e), "png +2");
	LM_CHECK(r.len != e.len || memcmp(r.body, e.body, r.len), "exposure=2 changed nothing");
	char tag1[256];
	snprintf(tag1, sizeof(tag1), "%s", header(&r, "ETag") ? header(&r, "ETag") : "");
	LM_CHECK(header(&e, "ETag") && strcmp(tag1, header(&e, "ETag")),
		 "same ETag at two exposures");
	resp_free(&r);
	resp_free(&e);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?exposure=x", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 400 &&
			 strstr(r.body, "\"field\":\"exposure\""), "exposure=x: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream?exposure=-1", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 memmem(r.body, r.len, "\x89PNG", 4), "stream?exposure=-1: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream?exposure=99", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 400,
		 "stream?exposure=99: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/stats.json", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 header(&r, "Content-Disposition") && strstr(r.body, "\"timeline\":[[") &&
			 strstr(r.body, "\"render_total\""), "stats.json: %d %s", r.status, r.body);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 &&
			 strstr(r.body, "\"emissive_triangles\":2"), "scene lights: %s", r.body);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/app.js", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(header(&r, "Content-Type"), "javascript"), "app.js: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/..%2fMakefile.js", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404, "a name outside the web folder: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* The CLI's image for these arguments (cornell), or NULL with why set. */
static struct lm_image *cli_image(const char *cli_args, char *why, size_t whylen)
{
	char cmd[2048], cli_exr[512], err[256];
	snprintf(cli_exr, sizeof(cli_exr), "%s/cli.exr", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "%s/lumatrix render cornell %s --quiet -o %s", lm_test_builddir(),
		 cli_args, cli_exr);
	if (system(cmd) != 0) {
		snprintf(why, whylen, "CLI failed: %.400s", cmd);
		return NULL;
	}
	struct lm_image *ref = lm_image_read_exr(cli_exr, err, sizeof(err));
	if (!ref)
		snprintf(why, whylen, "%s", err);
	return ref;
}

/* Waits for job id, fetches its EXR and returns the largest relative
 * pixel difference from ref, or -1 with why set. */
static double job_vs_image(struct daemon *d, const char *id, const struct lm_image *ref,
			   char *why, size_t whylen)
{
	char path[256], d_exr[512], err[256], state[32];
	struct resp r;
	wait_job(d, id, 60, state, sizeof(state));
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	if (strcmp(state, "done") || http(d->port, "GET", path, NULL, 0, NULL, 10, &r) ||
	    r.status != 200) {
		snprintf(why, whylen, "job %s: %s", id, state);
		return -1;
	}
	snprintf(d_exr, sizeof(d_exr), "%s/daemon-%s.exr", lm_test_tmpdir(), id);
	FILE *f = fopen(d_exr, "wb");
	fwrite(r.body, 1, r.len, f);
	fclose(f);
	resp_free(&r);
	struct lm_image *img = lm_image_read_exr(d_exr, err, sizeof(err));
	if (!img || img->width != ref->width || img->height != ref->height) {
		snprintf(why, whylen, "daemon EXR unreadable or wrong size");
		lm_image_free(img);
		return -1;
	}
	double m = 0;
	for (size_t i = 0; i < (size_t)img->width * img->height * 3; i++) {
		double a = img->rgb[i], b = ref->rgb[i];
		double e = fabs(a - b) / fmax(fabs(b), 1e-30);
		if (a != b && e > m)
			m = e;
	}
	lm_image_free(img);
	return m;
}

/* Renders the job with the CLI and through the daemon; compares the EXRs. */
static double compare_with_cli(struct daemon *d, const char *json, const char *cli_args,
			       int repeat, char *why, size_t whylen)
{
	char id[32];
	double worst = -1;
	struct lm_image *ref = cli_image(cli_args, why, whylen);
	if (!ref)
		return -1;
	for (int k = 0; k < repeat; k++) { /* the second run reuses the resident oracle and VPLs */
		if (post_job(d, json, id, sizeof(id)) != 202) {
			snprintf(why, whylen, "POST failed");
			worst = -1;
			break;
		}
		double m = job_vs_image(d, id, ref, why, whylen);
		if (m < 0) {
			worst = -1;
			break;
		}
		worst = fmax(worst, m);
	}
	lm_image_free(ref);
	return worst;
}

LM_TEST(daemon_image_equals_cli)
{
	struct daemon d;
	char why[512] = "";
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	double e1 = compare_with_cli(&d, "{" SMALL_RT "}",
				     "--method mrcs --width 64 --height 64 --vpls 2000 --rows 50 "
				     "--columns 100 --visibility raytrace --seed 7",
				     2, why, sizeof(why));
	LM_CHECK(e1 >= 0, "mrcs/raytrace: %s", why);
	LM_NOTE("mrcs raytrace 64x64: max relative pixel difference daemon vs CLI %.3g", e1);
	LM_CHECK(e1 <= 1e-6, "mrcs/raytrace differs from the CLI by %.3g", e1);
	double e2 = compare_with_cli(&d, "{" SMALL_SM "}",
				     "--method reference --width 64 --height 64 --vpls 500 "
				     "--cube-size 64 --seed 3 --visibility shadowmap",
				     2, why, sizeof(why));
	LM_CHECK(e2 >= 0, "reference/shadowmap: %s", why);
	LM_NOTE("reference shadowmap 64x64: max relative pixel difference daemon vs CLI %.3g", e2);
	LM_CHECK(e2 <= 1e-6, "reference/shadowmap differs from the CLI by %.3g", e2);
	/* Both above at the default spp (4); the field reaches the render. */
	double e3 = compare_with_cli(&d, "{" SMALL_RT ",\"spp\":1}",
				     "--method mrcs --width 64 --height 64 --vpls 2000 --rows 50 "
				     "--columns 100 --visibility raytrace --seed 7 --spp 1",
				     2, why, sizeof(why));
	LM_CHECK(e3 >= 0, "mrcs/raytrace spp 1: %s", why);
	LM_CHECK(e3 <= 1e-6, "mrcs/raytrace at spp 1 differs from the CLI by %.3g", e3);
	daemon_stop(&d, 10);
}

/* Two MRCS jobs, one render context, two job threads: the first gives the
 * context back while it clusters and the second renders on it meanwhile
 * (the daemon's debug log records every loan in order); both images
 * equal the CLI's, though the context's oracle served the other job's
 * gather points in between. */
#define LEND_BASE "\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64," \
		  "\"vpls\":20000,\"rows\":300,\"columns\":600,\"cube_size\":64," \
		  "\"visibility\":\"shadowmap\""
#define LEND_CLI "--method mrcs --width 64 --height 64 --vpls 20000 --rows 300 --columns 600 " \
		 "--cube-size 64 --visibility shadowmap"

LM_TEST(daemon_clusters_while_another_renders)
{
	struct daemon d;
	char id[2][32], why[512] = "";
	struct lm_image *ref[2];
	ref[0] = cli_image(LEND_CLI " --seed 11", why, sizeof(why));
	ref[1] = cli_image(LEND_CLI " --seed 12", why, sizeof(why));
	LM_CHECK(ref[0] && ref[1], "CLI: %s", why);
	LM_CHECK(daemon_start(&d, "--render-threads", "1", "--job-threads", "2", "--log-level",
			      "debug", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" LEND_BASE ",\"seed\":11}", id[0], sizeof(id[0])) == 202, "POST");
	LM_CHECK(post_job(&d, "{" LEND_BASE ",\"seed\":12}", id[1], sizeof(id[1])) == 202, "POST 2");
	for (int k = 0; k < 2; k++) {
		double m = job_vs_image(&d, id[k], ref[k], why, sizeof(why));
		LM_CHECK(m >= 0, "job %d: %s", k, why);
		LM_NOTE("job %s: max relative pixel difference from the CLI %.3g", id[k], m);
		LM_CHECK(m <= 1e-6, "job %s differs from the CLI by %.3g", id[k], m);
		lm_image_free(ref[k]);
	}
	daemon_stop(&d, 10);
	/* The loans in log order: some job's context went to the other job
	 * between that job's two loans (rows, then columns after clustering). */
	FILE *f = fopen(d.log, "r");
	char line[2048], seq[64];
	int n = 0, loans[2] = { 0, 0 }, refreshed = 0;
	while (f && fgets(line, sizeof(line), f) && n < (int)sizeof(seq))
		for (int k = 0; k < 2; k++) {
			char key[48];
			snprintf(key, sizeof(key), "job=%s ", id[k]);
			if (!strstr(line, key))
				continue;
			if (strstr(line, "msg=\"context lent\"")) {
				seq[n++] = (char)('A' + k);
				loans[k]++;
				refreshed += loans[k] > 1 && strstr(line, "fresh=1") != NULL;
			}
		}
	if (f)
		fclose(f);
	seq[n] = 0;
	LM_NOTE("loans in order: %s (A = %s, B = %s); %d came back to a context another job had used",
		seq, id[0], id[1], refreshed);
	LM_CHECK(loans[0] == 2 && loans[1] == 2, "loans: %d and %d (expected 2 each)", loans[0],
		 loans[1]);
	LM_CHECK(strstr(seq, "ABA") || strstr(seq, "BAB"),
		 "no job rendered while the other clustered: loans %s", seq);
	LM_CHECK(refreshed >= 1, "no job found its context used by the other in between");
}

LM_TEST(daemon_longpoll)
{
	struct daemon d;
	struct resp r;
	char id[32], path[160], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id, sizeof(id)) == 202, "POST");
	/* no image yet: ?after=0 waits for version 1 */
	double t0 = now_s();
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?after=0&timeout=60", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 70, &r) == 0, "long-poll");
	LM_CHECK(r.status == 200 && is_png(&r), "after=0: %d", r.status);
	int v1 = atoi(header(&r, "X-Image-Version") ? header(&r, "X-Image-Version") : "0");
	LM_NOTE("long-poll for version 1 answered after %.2f s with version %d", now_s() - t0, v1);
	resp_free(&r);
	LM_CHECK(v1 >= 1, "version %d", v1);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?after=%d&timeout=60", id, v1);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 70, &r) == 0, "long-poll 2");
	int v2 = atoi(header(&r, "X-Image-Version") ? header(&r, "X-Image-Version") : "0");
	LM_CHECK(r.status == 200 && v2 > v1, "after=%d: %d, version %d", v1, r.status, v2);
	resp_free(&r);
	wait_job(&d, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job ended %s", state);
	/* nothing newer will come: a bounded wait answers 304 */
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?after=1000000&timeout=0.5", id);
	t0 = now_s();
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 304,
		 "after the end: %d", r.status);
	resp_free(&r);
	LM_CHECK(now_s() - t0 < 3, "the bounded wait took %.2f s", now_s() - t0);
	daemon_stop(&d, 10);
}

LM_TEST(daemon_stream_and_events)
{
	struct daemon d;
	struct resp r, e;
	char id[32], path[160];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id, sizeof(id)) == 202, "POST");
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 120, &r) == 0, "stream");
	LM_CHECK(r.status == 200 && strstr(header(&r, "Content-Type"), "multipart/x-mixed-replace"),
		 "stream: %d", r.status);
	int parts = 0;
	for (const char *p = r.body; (p = memmem(p, r.len - (size_t)(p - r.body),
						 "Content-Type: image/png", 23)) != NULL; p++)
		parts++;
	int pngs = 0;
	for (const char *p = r.body; (p = memmem(p, r.len - (size_t)(p - r.body), "\x89PNG", 4)) != NULL;
	     p++)
		pngs++;
	LM_NOTE("multipart stream: %d PNG parts", pngs);
	/* every PNG is closed at once by the next boundary and that part's
	 * headers (the browser shows a part when it sees them); the last,
	 * empty part ends the stream */
	LM_CHECK(pngs >= 2 && parts == pngs + 1, "%d parts, %d PNGs", parts, pngs);
	static const char iend[] = "IEND\xae\x42\x60\x82\r\n--lmframe\r\nContent-Type: image/png\r\n\r\n";
	int closed = 0;
	for (const char *p = r.body; (p = memmem(p, r.len - (size_t)(p - r.body), iend,
						 sizeof(iend) - 1)) != NULL; p++)
		closed++;
	LM_CHECK(closed == pngs, "%d of %d PNGs closed by the next part's headers", closed, pngs);
	LM_CHECK(r.len > 15 && !memcmp(r.body + r.len - 15, "\r\n--lmframe--\r\n", 15),
		 "no closing boundary at the end");
	resp_free(&r);
	/* the job is done: the event feed sends the final state and ends */
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 30, &e) == 0, "events");
	LM_CHECK(e.status == 200 && strstr(header(&e, "Content-Type"), "text/event-stream") &&
			 strstr(e.body, "event: end") && strstr(e.body, "\"state\":\"done\""),
		 "events: %d %s", e.status, e.body);
	resp_free(&e);
	/* a live feed on a running job: progress events before the end */
	LM_CHECK(post_job(&d, "{" LONG_BASE ",\"vpls\":6000,\"seed\":9}", id, sizeof(id)) == 202, "POST 2");
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 120, &e) == 0, "events 2");
	int nprog = 0;
	for (const char *p = e.body; (p = strstr(p, "event: progress")) != NULL; p++)
		nprog++;
	LM_NOTE("SSE feed: %d progress events", nprog);
	LM_CHECK(nprog >= 3 && strstr(e.body, "event: end"), "%d progress events", nprog);
	resp_free(&e);
	daemon_stop(&d, 10);
}

LM_TEST(daemon_cancel)
{
	struct daemon d;
	struct resp r;
	char id[32], id2[32], path[160], state[32];
	/* one job at a time, so the second one waits in the queue */
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 202, "POST");
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id2, sizeof(id2)) == 202, "POST 2");
	/* wait until the first renders columns */
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(50000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET");
		int cols = strstr(r.body, "\"stage\":\"columns\"") != NULL;
		resp_free(&r);
		if (cols)
			break;
	}
	/* the queued one is cancelled at once */
	snprintf(path, sizeof(path), "/v1/jobs/%s", id2);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "\"state\":\"cancelled\""), "cancel queued: %s", r.body);
	resp_free(&r);
	double t0 = now_s();
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "cancel running");
	resp_free(&r);
	wait_job(&d, id, 30, state, sizeof(state));
	double dt = now_s() - t0;
	LM_NOTE("a running job was cancelled %.3f s after DELETE", dt);
	LM_CHECK(!strcmp(state, "cancelled"), "job ended %s", state);
	LM_CHECK(dt < 2.0, "cancel took %.2f s", dt);
	LM_CHECK(http(d.port, "DELETE", "/v1/jobs/j-999", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404, "unknown job: %d", r.status);
	resp_free(&r);
	/* the daemon still renders */
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST 3");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job after cancel ended %s", state);
	daemon_stop(&d, 10);
}

struct client {
	struct daemon *d;
	int n, ok;
	double latency;
};

static void *client_main(void *arg)
{
	struct client *c = arg;
	char json[512], id[32], state[64];
	snprintf(json, sizeof(json), "{" SMALL_RT_BASE ",\"seed\":%d}", 100 + c->n);
	double t0 = now_s();
	if (post_job(c->d, json, id, sizeof(id)) != 202)
		return NULL;
	for (double t1 = now_s(); now_s() - t1 < 120; usleep(20000)) {
		char path[128];
		struct resp r;
		snprintf(path, sizeof(path), "/v1/jobs/%s", id);
		if (http(c->d->port, "GET", path, NULL, 0, NULL, 10, &r))
			continue;
		int done = strstr(r.body, "\"state\":\"done\"") != NULL;
		int bad = strstr(r.body, "\"state\":\"failed\"") || strstr(r.body, "\"state\":\"cancelled\"");
		resp_free(&r);
		if (bad)
			return NULL;
		if (done)
			break;
	}
	snprintf(state, sizeof(state), "/v1/jobs/%s/image.png", id);
	struct resp r;
	if (http(c->d->port, "GET", state, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 && is_png(&r))
		c->ok = 1;
	resp_free(&r);
	c->latency = now_s() - t0;
	return NULL;
}

LM_TEST(daemon_concurrent_clients)
{
	struct daemon d;
	struct client c[8];
	pthread_t t[8];
	LM_CHECK(daemon_start(&d, "--render-threads", "2", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	double t0 = now_s();
	for (int i = 0; i < 8; i++) {
		c[i] = (struct client){ .d = &d, .n = i };
		pthread_create(&t[i], NULL, client_main, &c[i]);
	}
	int ok = 0;
	double worst = 0;
	for (int i = 0; i < 8; i++) {
		pthread_join(t[i], NULL);
		ok += c[i].ok;
		worst = fmax(worst, c[i].latency);
	}
	LM_NOTE("8 concurrent clients: %d ok in %.2f s, worst latency %.2f s", ok, now_s() - t0, worst);
	LM_CHECK(ok == 8, "%d of 8 clients got their image", ok);
	daemon_stop(&d, 10);
}

struct bad {
	const char *body, *field;
};

LM_TEST(daemon_bad_input)
{
	static const struct bad bads[] = {
		{ "{\"scene\":\"cornell\",", "" },                       /* malformed */
		{ "[1,2]", "" },                                          /* not an object */
		{ "{}", "scene" },                                        /* missing */
		{ "{\"scene\":\"nowhere\"}", "scene" },
		{ "{\"scene\":7}", "scene" },
		{ "{\"scene\":\"cornell\",\"colour\":1}", "colour" },     /* unknown field */
		{ "{\"scene\":\"cornell\",\"method\":\"magic\"}", "method" },
		{ "{\"scene\":\"cornell\",\"method\":3}", "method" },
		{ "{\"scene\":\"cornell\",\"rows\":0}", "rows" },
		{ "{\"scene\":\"cornell\",\"rows\":\"300\"}", "rows" },
		{ "{\"scene\":\"cornell\",\"columns\":-4}", "columns" },
		{ "{\"scene\":\"cornell\",\"columns\":1.5}", "columns" },
		{ "{\"scene\":\"cornell\",\"width\":100000}", "width" },
		{ "{\"scene\":\"cornell\",\"height\":0}", "height" },
		{ "{\"scene\":\"cornell\",\"spp\":0}", "spp" },
		{ "{\"scene\":\"cornell\",\"spp\":65}", "spp" },
		{ "{\"scene\":\"cornell\",\"spp\":2.5}", "spp" },
		{ "{\"scene\":\"cornell\",\"vpls\":1e12}", "vpls" },
		{ "{\"scene\":\"cornell\",\"dmin\":-1}", "dmin" },
		{ "{\"scene\":\"cornell\",\"visibility\":\"xray\"}", "visibility" },
		{ "{\"scene\":\"cornell\",\"seed\":null}", "seed" },
		{ "{\"scene\":\"cornell\",\"seed\":1,\"seed\":2}", "" },  /* duplicate key */
		{ "{\"scene\":\"cornell\",\"method\":\"lightslice\",\"slices\":0}", "slices" },
		{ "{\"scene\":\"cornell\",\"neighbours\":\"8\"}", "neighbours" },
		{ "{\"scene\":\"cornell\",\"method\":\"visclust\",\"shadowmaps\":-3}", "shadowmaps" },
		{ "{\"scene\":\"cornell\",\"method\":\"clustvis\",\"clusters\":2.5}", "clusters" },
		{ "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"rows\":20000,\"vpls\":100000}", "rows" },
	};
	struct daemon d;
	struct resp r;
	char id[32];
	LM_CHECK(daemon_start(&d, "--max-queued", "2", "--max-upload", "1M", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	for (size_t i = 0; i < sizeof(bads) / sizeof(bads[0]); i++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", bads[i].body, strlen(bads[i].body), NULL, 10,
			      &r) == 0, "no answer to %s", bads[i].body);
		char want[64];
		snprintf(want, sizeof(want), "\"field\":\"%s\"", bads[i].field);
		LM_CHECK(r.status == 400 && strstr(r.body, "\"error\":") &&
				 (!*bads[i].field || strstr(r.body, want)),
			 "%s -> %d %s (want 400 naming '%s')", bads[i].body, r.status, r.body,
			 bads[i].field);
		resp_free(&r);
	}
	/* oversize bodies: 413, announced and chunked */
	size_t big = 200000;
	char *blob = malloc(big);
	memset(blob, ' ', big);
	LM_CHECK(http(d.port, "POST", "/v1/jobs", blob, big, NULL, 10, &r) == 0 && r.status == 413,
		 "oversize job body: %d", r.status);
	resp_free(&r);
	free(blob);
	int fd = dial(d.port, 10);
	const char *chunked = "POST /v1/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
			      "Transfer-Encoding: chunked\r\n\r\n";
	send_all(fd, chunked, strlen(chunked));
	char chunk[8200];
	memset(chunk, ' ', sizeof(chunk));
	memcpy(chunk, "2000\r\n", 6);
	memcpy(chunk + 6 + 0x2000, "\r\n", 2);
	for (int i = 0; i < 10; i++)
		send_all(fd, chunk, 6 + 0x2000 + 2);
	send_all(fd, "0\r\n\r\n", 5);
	char got[512] = "";
	ssize_t gn = recv(fd, got, sizeof(got) - 1, MSG_WAITALL);
	close(fd);
	LM_CHECK(gn > 12 && !strncmp(got + 9, "413", 3), "chunked oversize: %.40s", got);
	/* invalid .glb uploads: 422 naming the body */
	static const char *const glbs[] = { "not a glb at all", "glTF\x02\0\0\0\xff\xff\xff\x7f", "" };
	for (int i = 0; i < 3; i++) {
		size_t n = i == 1 ? 12 : strlen(glbs[i]);
		LM_CHECK(http(d.port, "POST", "/v1/scenes", glbs[i], n, NULL, 10, &r) == 0, "upload");
		LM_CHECK((r.status == 422 || r.status == 400) && strstr(r.body, "\"field\":\"body\""),
			 "bad glb %d -> %d %s", i, r.status, r.body);
		resp_free(&r);
	}
	blob = calloc(1, 2u << 20);
	LM_CHECK(http(d.port, "POST", "/v1/scenes", blob, 2u << 20, NULL, 10, &r) == 0 &&
			 r.status == 413, "oversize upload: %d", r.status);
	resp_free(&r);
	free(blob);
	/* a full queue: 429 */
	int got429 = 0;
	for (int i = 0; i < 6 && !got429; i++)
		got429 = post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 429;
	LM_CHECK(got429, "no 429 with --max-queued 2");
	LM_CHECK(http(d.port, "GET", "/v1/jobs/j-1/nothing", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404, "unknown route: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(d.port, "PUT", "/v1/jobs", "x", 1, NULL, 10, &r) == 0 && r.status == 405,
		 "PUT: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/healthz", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "healthz after bad input: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly after bad input");
}

LM_TEST(daemon_scenes_upload_evict)
{
	struct daemon d;
	struct resp r;
	char path[1024], id[32], state[32], sid[32];
	size_t len;
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	FILE *f = fopen(path, "rb");
	LM_CHECK(f, "no %s", path);
	fseek(f, 0, SEEK_END);
	len = (size_t)ftell(f);
	rewind(f);
	char *glb = malloc(len);
	LM_CHECK(fread(glb, 1, len, f) == len, "read");
	fclose(f);
	/* an 8 KiB budget: room for the stored upload (5 KB), so every scene
	 * is evicted as soon as no job uses it */
	LM_CHECK(daemon_start(&d, "--memory-budget", "8k", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(http(d.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
			 r.status == 201, "upload: %d %s", r.status, r.body);
	const char *p = strstr(r.body, "\"id\":\"");
	LM_CHECK(p, "no id");
	snprintf(sid, sizeof(sid), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	free(glb);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 && strstr(r.body, sid) &&
			 strstr(r.body, "\"id\":\"cornell\""), "list: %s", r.body);
	resp_free(&r);
	char json[512];
	snprintf(json, sizeof(json), "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
		 "\"vpls\":2000,\"rows\":50,\"columns\":100,\"visibility\":\"raytrace\"}", sid);
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 202, "POST on upload");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job on the upload ended %s", state);
	/* and again: reloaded from the kept bytes after eviction */
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 202, "POST again");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "second job ended %s", state);
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	p = strstr(r.body, "\nlumatrix_scene_evictions_total ");
	LM_CHECK(p && atoi(p + 32) >= 2, "evictions: %s", p ? p : "(none)");
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 &&
			 !strstr(r.body, "\"resident\":true"), "still resident: %s", r.body);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/scenes/%s", sid);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "delete");
	resp_free(&r);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 404, "delete twice");
	resp_free(&r);
	LM_CHECK(http(d.port, "DELETE", "/v1/scenes/cornell", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 403, "delete a library scene: %d", r.status);
	resp_free(&r);
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 400, "a job on a deleted scene");
	daemon_stop(&d, 10);
}

LM_TEST(daemon_metrics_health)
{
	struct daemon d;
	struct resp r;
	char id[32], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "metrics");
	static const char *const names[] = {
		"lumatrix_jobs{state=\"done\"} 1", "lumatrix_queue_length 0",
		"lumatrix_stage_seconds_sum{stage=\"clustering\"}", "lumatrix_columns_per_second",
		"lumatrix_scene_resident_bytes", "# TYPE lumatrix_jobs gauge",
		/* mrcs takes the context twice: rows, then columns after clustering */
		"lumatrix_render_leases_total 2", "lumatrix_job_threads 2", "lumatrix_jobs_running 0"
	};
	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++)
		LM_CHECK(strstr(r.body, names[i]), "metrics lack '%s'", names[i]);
	resp_free(&r);
	/* the final version's encodings are made on the encoder pool */
	int encoded = 0;
	for (double t0 = now_s(); !encoded && now_s() - t0 < 5; usleep(50000)) {
		LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
		const char *e = strstr(r.body, "\nlumatrix_encodes_total ");
		encoded = e && atoi(e + strlen("\nlumatrix_encodes_total ")) >= 1;
		resp_free(&r);
	}
	LM_CHECK(encoded, "the encoder pool ran no task for the finished job");
	LM_CHECK(http(d.port, "GET", "/", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "<html"), "GET /: %d", r.status);
	resp_free(&r);
	daemon_stop(&d, 10);
	/* structured logs: logfmt lines with the job's id */
	FILE *f = fopen(d.log, "r");
	char line[2048];
	int found = 0;
	while (f && fgets(line, sizeof(line), f))
		found += strstr(line, "level=info msg=\"job finished\"") && strstr(line, id) &&
			 !strncmp(line, "ts=", 3);
	if (f)
		fclose(f);
	LM_CHECK(found == 1, "no structured 'job finished' log line for %s", id);
}

/* --- bookkeeping: what a job's document and /metrics say (issue 18) --- */

/* The job's document, parsed (the caller frees), or NULL. */
static json_t *get_job(struct daemon *d, const char *id)
{
	char path[128];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	if (http(d->port, "GET", path, NULL, 0, NULL, 10, &r))
		return NULL;
	json_t *j = r.status == 200 ? json_loadb(r.body, r.len, 0, NULL) : NULL;
	resp_free(&r);
	return j;
}

static double metric(const char *body, const char *name)
{
	const char *p = strstr(body, name);
	return p ? atof(p + strlen(name)) : -1;
}

/* A queued job shows the defaults it will run with (and the scene's dmin
 * once the scene has been loaded); the VPL stage's metric adds up what
 * the jobs report. */
LM_TEST(daemon_queued_params_and_vpl_metric)
{
	struct daemon d;
	struct resp r;
	char id[32], id2[32], id3[32], state[32];
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job ended %s", state);
	json_t *j = get_job(&d, id);
	double vpls = json_real_value(json_object_get(json_object_get(j, "seconds"), "vpls"));
	json_decref(j);
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	double m = metric(r.body, "lumatrix_stage_seconds_sum{stage=\"vpls\"} ");
	resp_free(&r);
	LM_NOTE("vpls: job %.4f s, metric %.4f s", vpls, m);
	LM_CHECK(vpls > 0 && fabs(m - vpls) < 1e-5, "vpls metric %.6f, job says %.6f", m, vpls);

	/* one job thread: the second job waits behind the first */
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id2, sizeof(id2)) == 202, "POST long");
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"vpls\":2000}", id3,
			  sizeof(id3)) == 202, "POST queued");
	j = get_job(&d, id3);
	json_t *p = json_object_get(j, "params");
	LM_CHECK(!strcmp(json_string_value(json_object_get(j, "state")), "queued"),
		 "the second job is not queued");
	static const struct { const char *k; long long v; } want[] = {
		{ "rows", 300 }, { "columns", 900 }, { "passes", 1 }, { "cube_size", 512 },
		{ "width", 512 }, { "height", 512 }, { "vpls", 2000 }, { "seed", 1 }
	};
	for (size_t k = 0; k < sizeof(want) / sizeof(want[0]); k++)
		LM_CHECK(json_integer_value(json_object_get(p, want[k].k)) == want[k].v,
			 "queued job's %s is %lld, not %lld", want[k].k,
			 json_integer_value(json_object_get(p, want[k].k)), want[k].v);
	double dmin = json_real_value(json_object_get(p, "dmin"));
	json_decref(j);
	snprintf(state, sizeof(state), "/v1/jobs/%s", id3);
	LM_CHECK(http(d.port, "DELETE", state, NULL, 0, NULL, 10, &r) == 0, "cancel");
	resp_free(&r);
	snprintf(state, sizeof(state), "/v1/jobs/%s", id2);
	LM_CHECK(http(d.port, "DELETE", state, NULL, 0, NULL, 10, &r) == 0, "cancel");
	resp_free(&r);
	/* cornell was loaded by the first job: its dmin is known at submission,
	 * and is the one the job renders with */
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	j = get_job(&d, id);
	double dmin_run = json_real_value(json_object_get(json_object_get(j, "params"), "dmin"));
	json_decref(j);
	LM_CHECK(dmin > 0 && fabs(dmin - dmin_run) < 1e-7, "queued dmin %g, rendered with %g", dmin,
		 dmin_run);
	daemon_stop(&d, 10);
}

/* Every stage's time only grows from poll to poll, the final document
 * included (it used to switch to another measure at the end). */
LM_TEST(daemon_stage_seconds_only_grow)
{
	struct daemon d;
	char id[32];
	const char *jobs[] = { "{" SMALL_SM "}", "{" SMALL_RT "}" };
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (size_t k = 0; k < 2; k++) {
		json_t *last = NULL;
		int polls = 0, fin = 0;
		LM_CHECK(post_job(&d, jobs[k], id, sizeof(id)) == 202, "POST");
		for (double t0 = now_s(); !fin && now_s() - t0 < 60; usleep(5000)) {
			json_t *j = get_job(&d, id);
			if (!j)
				continue;
			const char *st = json_string_value(json_object_get(j, "state"));
			fin = st && strcmp(st, "queued") && strcmp(st, "running");
			json_t *sec = json_object_get(j, "seconds"), *v;
			const char *key;
			polls++;
			json_object_foreach(json_object_get(last, "seconds"), key, v) {
				if (!strcmp(key, "queued"))
					continue;
				double a = json_real_value(v), b = json_real_value(json_object_get(sec, key));
				if (b < a - 1e-9) {
					json_decref(last);
					json_decref(j);
					LM_CHECK(0, "%s: %s fell from %.4f to %.4f s (%s)", jobs[k], key, a,
						 b, fin ? "final" : "running");
				}
			}
			json_decref(last);
			last = j;
		}
		LM_CHECK(fin && !strcmp(json_string_value(json_object_get(last, "state")), "done"),
			 "%s did not finish", jobs[k]);
		json_t *sec = json_object_get(last, "seconds");
		LM_CHECK(json_real_value(json_object_get(sec, "gbuffer")) > 0 &&
				 json_real_value(json_object_get(sec, "columns")) > 0,
			 "%s: final seconds lack gbuffer or columns", jobs[k]);
		LM_NOTE("%s: %d polls, final gbuffer %.3f oracle_setup %.3f columns %.3f s", jobs[k],
			polls, json_real_value(json_object_get(sec, "gbuffer")),
			json_real_value(json_object_get(sec, "oracle_setup")),
			json_real_value(json_object_get(sec, "columns")));
		json_decref(last);
	}
	daemon_stop(&d, 10);
}

/* time_limit counts from the job's start and a pass starts only if it
 * fits at the pace so far: a job with cheap passes ends close to the
 * limit, and says by how much it missed it. */
LM_TEST(daemon_time_limit_kept)
{
	struct daemon d;
	char id[32], state[32];
	const double limit = 1.5;
	char job[512];
	snprintf(job, sizeof(job),
		 "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
		 "\"vpls\":2000,\"rows\":50,\"columns\":100,\"visibility\":\"raytrace\","
		 "\"time_limit\":%g}", limit);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	/* the first job loads the scene; both count */
	for (int k = 0; k < 2; k++) {
		LM_CHECK(post_job(&d, job, id, sizeof(id)) == 202, "POST");
		wait_job(&d, id, 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "job ended %s", state);
		json_t *j = get_job(&d, id), *sec = json_object_get(j, "seconds");
		double running = json_real_value(json_object_get(sec, "running"));
		double cols = json_real_value(json_object_get(sec, "columns"));
		json_t *over = json_object_get(sec, "time_limit_overshoot");
		long long passes = json_integer_value(json_object_get(json_object_get(j, "counts"),
								       "passes"));
		double per = passes ? cols / passes : 0;
		json_decref(j);
		LM_NOTE("time_limit %.1f s: ran %.3f s, %lld passes of %.3f s, overshoot %.3f s", limit,
			running, passes, per, over ? json_real_value(over) : NAN);
		LM_CHECK(over, "no time_limit_overshoot in the job's seconds");
		LM_CHECK(passes >= 2, "only %lld passes", passes);
		/* ends before the limit plus one pass's time (noise) and the
		 * final encode's margin */
		LM_CHECK(running < limit + per + 0.1, "ran %.3f s for a %.1f s limit (passes of %.3f s)",
			 running, limit, per);
		LM_CHECK(running > limit - 2 * per - 0.1, "stopped early: %.3f s", running);
	}
	daemon_stop(&d, 10);
}

/* Clustering reports progress and hears a cancel (cluster.h's poll): the
 * job's progress moves while it clusters, and a DELETE then ends the job
 * within a second (it used to wait for the whole clustering). */
LM_TEST(daemon_clustering_progress_and_cancel)
{
	struct daemon d;
	struct resp r;
	char id[32], path[96], state[32];
	double seen[64];
	int nseen = 0;
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
			      "\"vpls\":100000,\"rows\":100,\"columns\":900,\"visibility\":\"raytrace\"}",
			  id, sizeof(id)) == 202, "POST");
	double t_clu = 0;
	for (double t0 = now_s(); now_s() - t0 < 120; usleep(30000)) {
		json_t *j = get_job(&d, id);
		const char *st = json_string_value(json_object_get(j, "stage"));
		const char *s = json_string_value(json_object_get(j, "state"));
		double pr = json_real_value(json_object_get(j, "progress"));
		int clu = st && !strcmp(st, "clustering"), fin = s && strcmp(s, "running") &&
								  strcmp(s, "queued");
		json_decref(j);
		LM_CHECK(!fin, "the job ended (%s) before it was cancelled", s);
		if (!clu)
			continue;
		if (!t_clu)
			t_clu = now_s();
		if (nseen < 64 && (!nseen || pr != seen[nseen - 1]))
			seen[nseen++] = pr;
		if (nseen >= 3 && now_s() - t_clu > 0.5)
			break;
	}
	LM_CHECK(t_clu > 0, "never saw the clustering stage");
	LM_NOTE("progress during clustering: %d values, %.3f .. %.3f", nseen, seen[0],
		seen[nseen - 1]);
	LM_CHECK(nseen >= 3 && seen[nseen - 1] > seen[0], "progress frozen at %.3f while clustering",
		 seen[0]);
	double t0 = now_s();
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "DELETE");
	resp_free(&r);
	json_t *j = get_job(&d, id);
	const char *stage_then = json_string_value(json_object_get(j, "stage"));
	int still = stage_then && !strcmp(stage_then, "clustering");
	json_decref(j);
	wait_job(&d, id, 60, state, sizeof(state));
	double dt = now_s() - t0;
	LM_NOTE("cancelled during clustering: ended %.3f s after DELETE", dt);
	LM_CHECK(still, "the job had left the clustering when the DELETE came");
	LM_CHECK(!strcmp(state, "cancelled"), "job ended %s", state);
	LM_CHECK(dt < 1.0, "cancel during clustering took %.2f s", dt);
	daemon_stop(&d, 10);
}

LM_TEST(daemon_sigterm_graceful)
{
	struct daemon d;
	char id[32], id2[32];
	struct resp r;
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 202, "POST");
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id2, sizeof(id2)) == 202, "POST 2");
	/* a stream is open while the daemon stops */
	char path[128];
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?after=0&timeout=30", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 60, &r) == 0 && r.status == 200, "first image");
	resp_free(&r);
	double t0 = now_s();
	int st = daemon_stop(&d, 15);
	LM_NOTE("SIGTERM with a job running and one queued: exit %d after %.2f s", st, now_s() - t0);
	LM_CHECK(st == 0, "exit status %d", st);
	FILE *f = fopen(d.log, "r");
	char line[2048];
	int queued_cancelled = 0, running_cancelled = 0, stopped = 0;
	while (f && fgets(line, sizeof(line), f)) {
		queued_cancelled += strstr(line, "cancelled by shutdown") && strstr(line, id2);
		running_cancelled += strstr(line, "job finished") && strstr(line, id) &&
				     strstr(line, "state=cancelled");
		stopped += strstr(line, "msg=\"stopped\"") != NULL;
	}
	if (f)
		fclose(f);
	LM_CHECK(queued_cancelled == 1 && running_cancelled == 1 && stopped == 1,
		 "log: queued cancelled %d, running cancelled %d, stopped %d", queued_cancelled,
		 running_cancelled, stopped);
}

/* --- hostile clients --- */

/* A connection to port from the loopback address src ("127.0.0.N": every
 * 127/8 address is local, so one test can be many clients), or -1. */
static int dial_from(int port, const char *src)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in me = { .sin_family = AF_INET };
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port) };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	inet_pton(AF_INET, src, &me.sin_addr);
	if (fd < 0 || bind(fd, (struct sockaddr *)&me, sizeof(me)) ||
	    connect(fd, (struct sockaddr *)&sa, sizeof(sa))) {
		if (fd >= 0)
			close(fd);
		return -1;
	}
	return fd;
}

/* 1 if the server has closed fd (EOF or reset) within wait seconds;
 * the first bytes it sent, if any, go to got. */
static int closed_by_server(int fd, double wait, char *got, size_t gotlen)
{
	struct timeval tv = { (time_t)wait, (long)((wait - floor(wait)) * 1e6) };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	size_t n = 0;
	for (;;) {
		ssize_t r = recv(fd, got + n, gotlen - 1 - n, 0);
		if (r > 0 && n + (size_t)r < gotlen - 1) {
			n += (size_t)r;
			continue;
		}
		got[n] = 0;
		return r == 0 || (r < 0 && errno == ECONNRESET);
	}
}

/* 2,000 slow clients (20 addresses, 100 each) sending their headers one
 * byte at a time hold connections while /healthz and a job submission
 * are answered within a second; the header deadline (3 s here) then cuts
 * them though they kept sending; a 301st connection from one address
 * (--max-connections-per-ip 300) is refused at once.  Under select(2) the
 * daemon stopped answering at about 1,020 connections. */
#define FLOOD_N 2000
#define FLOOD_ADDRS 20

LM_TEST(daemon_connection_flood)
{
	static int fds[FLOOD_N + 400];
	static const char slow[] = "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: aaaaaaaaaaaaaaaaaaaa";
	struct rlimit rl;
	struct daemon d;
	struct resp r;
	char src[32], got[512];
	getrlimit(RLIMIT_NOFILE, &rl);
	rl.rlim_cur = rl.rlim_max;
	setrlimit(RLIMIT_NOFILE, &rl);
	LM_CHECK(rl.rlim_cur >= FLOOD_N + 600, "descriptor limit %llu", (unsigned long long)rl.rlim_cur);
	LM_CHECK(daemon_start(&d, "--header-timeout", "3", "--max-connections-per-ip", "300",
			      NULL) == 0, "daemon did not start (see %s)", d.log);
	double t_open = now_s();
	int held = 0;
	for (int i = 0; i < FLOOD_N; i++) {
		snprintf(src, sizeof(src), "127.0.0.%d", 10 + i % FLOOD_ADDRS);
		fds[i] = dial_from(d.port, src);
		if (fds[i] >= 0 && send(fds[i], slow, 1, MSG_NOSIGNAL) == 1)
			held++;
	}
	LM_CHECK(held == FLOOD_N, "only %d of %d slow connections opened", held, FLOOD_N);
	/* one more header byte on each, then the service must still answer */
	double worst = 0;
	int answered = 0, tries = 0, pos = 1;
	for (; tries < 6; tries++, pos++) {
		for (int i = 0; i < FLOOD_N; i++)
			send(fds[i], slow + pos, 1, MSG_NOSIGNAL);
		double t0 = now_s();
		int ok = http(d.port, "GET", "/healthz", NULL, 0, NULL, 5, &r) == 0 && r.status == 200;
		double dt = now_s() - t0;
		resp_free(&r);
		answered += ok && dt < 1.0;
		worst = fmax(worst, dt);
		usleep(200000);
	}
	char id[64];
	double t0 = now_s();
	int st = post_job(&d, "{" SMALL_RT "}", id, sizeof(id));
	double t_job = now_s() - t0;
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 5, &r) == 0, "metrics");
	const char *p = strstr(r.body, "\nlumatrix_http_connections_pending ");
	int pending = p ? atoi(p + strlen("\nlumatrix_http_connections_pending ")) : -1;
	resp_free(&r);
	LM_NOTE("%d slow connections held (daemon counts %d pending); /healthz answered %d of %d "
		"times within 1 s, worst %.3f s; job POST %d in %.3f s", held, pending, answered, tries,
		worst, st, t_job);
	LM_CHECK(answered == tries, "/healthz answered %d of %d times within 1 s (worst %.2f s)",
		 answered, tries, worst);
	LM_CHECK(st == 202 && t_job < 1.0, "job submission under the flood: %d in %.2f s", st, t_job);
	LM_CHECK(pending >= FLOOD_N, "the daemon holds %d connections, not %d", pending, FLOOD_N);
	/* the per-address limit: 300 held from one address, the rest refused */
	int refused = 0;
	for (int i = 0; i < 310; i++) {
		fds[FLOOD_N + i] = dial_from(d.port, "127.0.0.99");
		if (fds[FLOOD_N + i] >= 0)
			send(fds[FLOOD_N + i], slow, 1, MSG_NOSIGNAL);
	}
	for (int i = 300; i < 310; i++)
		refused += fds[FLOOD_N + i] < 0 ||
			   (closed_by_server(fds[FLOOD_N + i], 2, got, sizeof(got)) &&
			    strstr(got, " 503 "));
	LM_CHECK(refused == 10, "%d of the 10 connections over the per-address limit refused", refused);
	/* the header deadline counts from accept: still sending, they are cut */
	while (now_s() - t_open < 3.5) {
		for (int i = 0; i < FLOOD_N; i++)
			send(fds[i], slow + pos % (sizeof(slow) - 1), 1, MSG_NOSIGNAL);
		pos++;
		usleep(200000);
	}
	int cut = 0;
	for (int i = 0; i < FLOOD_N; i++)
		cut += closed_by_server(fds[i], 2, got, sizeof(got)) && strstr(got, " 408 ");
	LM_NOTE("%d of %d slow connections cut by the header deadline, %.2f s after opening", cut,
		FLOOD_N, now_s() - t_open);
	LM_CHECK(cut == FLOOD_N, "%d of %d slow connections cut by the header deadline", cut, FLOOD_N);
	for (int i = 0; i < FLOOD_N + 310; i++)
		if (fds[i] >= 0)
			close(fds[i]);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* Sends raw bytes on a fresh connection and reads until the server
 * closes; the status line's code, or -1 if nothing came back.  The whole
 * reply goes to got. */
static int raw_request(int port, const char *req, size_t len, char *got, size_t gotlen)
{
	int fd = dial(port, 5);
	if (fd < 0)
		return -1;
	send_all(fd, req, len);
	size_t n = 0;
	for (ssize_t r; n < gotlen - 1 && (r = recv(fd, got + n, gotlen - 1 - n, 0)) > 0;)
		n += (size_t)r;
	got[n] = 0;
	close(fd);
	int st = -1;
	if (sscanf(got, "HTTP/1.%*d %d", &st) != 1)
		return -1;
	return st;
}

/* Framing that a proxy and the daemon could read differently is refused
 * with one 400 (libmicrohttpd alone answered a bad Content-Length with
 * its headers twice, took the first of two Content-Lengths, accepted
 * Content-Length with chunked, and cut paths at %00). */
LM_TEST(daemon_http_framing)
{
	static const char *const bad[] = {
		"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n",
		"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n",
		"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 18446744073709551616\r\n\r\n",
		"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\nContent-Length: 40\r\n\r\n{}",
		"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 7\r\n"
		"Transfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n",
		"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n",
		"GET /v1/jobs/j-1/image.png%00.txt HTTP/1.1\r\nHost: x\r\n\r\n",
		"GET /healthz HTTP/1.1\r\nHost: x\r\n folded: yes\r\n\r\n",
		"GET /healthz HTTP/1.1\r\nHost: x\nX: y\r\n\r\n",
	};
	struct daemon d;
	struct resp r;
	char got[4096], id[64], path[192];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		int st = raw_request(d.port, bad[i], strlen(bad[i]), got, sizeof(got));
		char *second = strstr(got + 1, "HTTP/1.");
		LM_CHECK(st == 400 && !second && strstr(got, "\"error\":"),
			 "request %zu (%.50s...) -> %d, reply: %.300s", i, bad[i], st, got);
	}
	/* the same requests framed properly are served */
	const char *good = "GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n";
	LM_CHECK(raw_request(d.port, good, strlen(good), got, sizeof(got)) == 200, "good: %.200s", got);
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	/* ?after must be a version number: -1 is not 2^64 - 1 */
	static const char *const afters[] = { "-1", "%2B1", "%201", "1x", "",
					      "18446744073709551616" };
	for (size_t i = 0; i < sizeof(afters) / sizeof(afters[0]); i++) {
		snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?after=%s&timeout=0", id, afters[i]);
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 400 &&
				 strstr(r.body, "\"field\":\"after\""),
			 "after=%s -> %d %s", afters[i], r.status, r.body);
		resp_free(&r);
	}
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* A .glb holding only the JSON chunk json (padded with spaces); the
 * caller frees it. */
static char *glb_of_json(const char *json, size_t *len)
{
	size_t jn = strlen(json), pad = (4 - jn % 4) % 4, total = 12 + 8 + jn + pad;
	char *b = malloc(total);
	uint32_t h[5] = { 0x46546c67, 2, (uint32_t)total, (uint32_t)(jn + pad), 0x4e4f534a };
	memcpy(b, h, sizeof(h));
	memcpy(b + 20, json, jn);
	memset(b + 20 + jn, ' ', pad);
	*len = total;
	return b;
}

/* The reply is JSON whose every string is UTF-8 (jansson checks). */
static int reply_is_json(const struct resp *r)
{
	json_t *j = json_loadb(r->body, r->len, 0, NULL);
	int ok = j != NULL;
	json_decref(j);
	return ok;
}

/* Error texts that quote bytes which are not UTF-8, or cut a multibyte
 * character, still make a JSON reply (before, jansson refused the string
 * and the client got a closed connection); an upload whose name is not
 * UTF-8 is answered and listed (it used to be stored without a reply and
 * left out of the list). */
LM_TEST(daemon_utf8_errors)
{
	struct daemon d;
	struct resp r;
	char body[1024], path[1200], sid[64];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	/* 'unknown method' quotes the value cut to 60 bytes: mid-character here */
	strcpy(body, "{\"scene\":\"cornell\",\"method\":\"a");
	for (int i = 0; i < 40; i++)
		strcat(body, "\xc3\xa9");
	strcat(body, "\"}");
	static const char *const bodies[] = {
		NULL,                              /* the one above */
		"[\"\\\xf0\x9f\x8c\x80\"]",        /* JSONTestSuite n_string_escaped_emoji */
		"{\"scene\":\"\xff\xfe\"}",        /* bytes that are not UTF-8 at all */
		"{\"scene\":\"cornell\",\"\xe6\x97\xa5\xe6\x9c\xac\":1}",
	};
	for (size_t i = 0; i < sizeof(bodies) / sizeof(bodies[0]); i++) {
		const char *b = bodies[i] ? bodies[i] : body;
		LM_CHECK(http(d.port, "POST", "/v1/jobs", b, strlen(b), NULL, 10, &r) == 0,
			 "no reply to body %zu", i);
		LM_CHECK(r.status == 400 && reply_is_json(&r), "body %zu -> %d %s", i, r.status, r.body);
		resp_free(&r);
	}
	LM_CHECK(http(d.port, "GET", "/v1/jobs/%ff%fe", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404 && reply_is_json(&r), "GET /v1/jobs/%%ff%%fe: %d %s", r.status,
		 r.body ? r.body : "");
	resp_free(&r);
	/* a glTF URI error, its message cut at 200 bytes mid-character */
	char json[1024] = "{\"asset\":{\"version\":\"2.0\"},\"buffers\":[{\"byteLength\":4,\"uri\":\"a";
	for (int i = 0; i < 150; i++)
		strcat(json, "\xc3\xa9");
	strcat(json, ".bin\"}]}");
	size_t glen;
	char *glb = glb_of_json(json, &glen);
	LM_CHECK(http(d.port, "POST", "/v1/scenes", glb, glen, NULL, 10, &r) == 0, "no reply to the glTF");
	free(glb);
	LM_CHECK((r.status == 422 || r.status == 400) && reply_is_json(&r), "glTF URI: %d %s",
		 r.status, r.body);
	resp_free(&r);
	/* an upload named %ff: answered, listed, deletable */
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	FILE *f = fopen(path, "rb");
	LM_CHECK(f, "no %s", path);
	static char cornell[1 << 20];
	size_t clen = fread(cornell, 1, sizeof(cornell), f);
	fclose(f);
	LM_CHECK(http(d.port, "POST", "/v1/scenes?name=%ff", cornell, clen, NULL, 10, &r) == 0,
		 "no reply to the upload named %%ff");
	LM_CHECK(r.status == 201 && reply_is_json(&r), "upload named %%ff: %d %s", r.status, r.body);
	const char *p = strstr(r.body, "\"id\":\"");
	LM_CHECK(p, "no id");
	snprintf(sid, sizeof(sid), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 && reply_is_json(&r) &&
			 strstr(r.body, sid), "the list lacks %s: %s", sid, r.body);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* Cancelling queued jobs frees their queue slots at once. */
LM_TEST(daemon_cancelled_frees_queue)
{
	struct daemon d;
	struct resp r;
	char run[64], q[3][64], id[64], path[256];
	LM_CHECK(daemon_start(&d, "--job-threads", "1", "--max-queued", "3", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", run, sizeof(run)) == 202, "POST running");
	/* wait until it leaves the queue */
	snprintf(path, sizeof(path), "/v1/jobs/%s", run);
	for (double t0 = now_s(); now_s() - t0 < 30; usleep(20000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET");
		int running = strstr(r.body, "\"state\":\"running\"") != NULL;
		resp_free(&r);
		if (running)
			break;
	}
	for (int i = 0; i < 3; i++)
		LM_CHECK(post_job(&d, "{" LONG_SM "}", q[i], sizeof(q[i])) == 202, "POST queued %d", i);
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id, sizeof(id)) == 429, "a full queue takes a 4th job");
	for (int i = 0; i < 3; i++) {
		snprintf(path, sizeof(path), "/v1/jobs/%s", q[i]);
		LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
			 "DELETE %s", q[i]);
		resp_free(&r);
	}
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	int qlen = strstr(r.body, "\nlumatrix_queue_length 0\n") != NULL;
	resp_free(&r);
	LM_CHECK(qlen, "the queue is not empty after cancelling every queued job");
	for (int i = 0; i < 3; i++)
		LM_CHECK(post_job(&d, "{" LONG_SM "}", id, sizeof(id)) == 202,
			 "job %d after the cancels refused", i);
	daemon_stop(&d, 10);
}

/* A job id or upload id from before a restart names nothing after it. */
LM_TEST(daemon_ids_unique_across_restarts)
{
	struct daemon d;
	struct resp r;
	char id[2][64], path[160];
	for (int k = 0; k < 2; k++) {
		LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
		LM_CHECK(post_job(&d, "{" SMALL_RT "}", id[k], sizeof(id[k])) == 202, "POST");
		if (k == 1) {
			snprintf(path, sizeof(path), "/v1/jobs/%s", id[0]);
			LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 &&
					 r.status == 404, "the old id %s answers %d after a restart",
				 id[0], r.status);
			resp_free(&r);
		}
		LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	}
	LM_NOTE("the first job's id before and after a restart: %s, %s", id[0], id[1]);
	LM_CHECK(strcmp(id[0], id[1]), "the same id %s after a restart", id[0]);
}

/* Bodies that are JSON but not a job name where the problem is;
 * duplicate keys name the key; HEAD answers wherever GET does, with no
 * body; 405 says what is allowed. */
LM_TEST(daemon_api_consistency)
{
	static const struct bad bads[] = {
		{ "[1]", "body" }, { "\"cornell\"", "body" }, { "7", "body" }, { "null", "body" },
		{ "true", "body" }, { "{\"\":0}", "" },
		{ "{\"scene\":\"cornell\",\"seed\":1,\"seed\":2}", "seed" },
	};
	struct daemon d;
	struct resp r, g;
	char id[64], path[160], want[64];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (size_t i = 0; i < sizeof(bads) / sizeof(bads[0]); i++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", bads[i].body, strlen(bads[i].body), NULL, 10,
			      &r) == 0, "no answer to %s", bads[i].body);
		snprintf(want, sizeof(want), "\"field\":\"%s\"", bads[i].field);
		LM_CHECK(r.status == 400 && strstr(r.body, want), "%s -> %d %s (want 400 naming '%s')",
			 bads[i].body, r.status, r.body, bads[i].field);
		LM_CHECK(i != 6 || strstr(r.body, "duplicate field seed"), "duplicate: %s", r.body);
		resp_free(&r);
	}
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	char state[32];
	wait_job(&d, id, 60, state, sizeof(state));
	const char *gets[] = { "/", "/healthz", "/metrics", "/v1/scenes", "/v1/jobs", "/v1/params",
			       "/v1/jobs/%s", "/v1/jobs/%s/image.png", "/v1/jobs/%s/image.exr",
			       "/v1/jobs/%s/events", "/v1/jobs/%s/stream" };
	for (size_t i = 0; i < sizeof(gets) / sizeof(gets[0]); i++) {
		snprintf(path, sizeof(path), gets[i], id);
		LM_CHECK(http(d.port, "HEAD", path, NULL, 0, NULL, 10, &r) == 0, "HEAD %s", path);
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &g) == 0, "GET %s", path);
		const char *ht = header(&r, "Content-Type");
		char htype[256];
		snprintf(htype, sizeof(htype), "%s", ht ? ht : "");
		const char *gt = header(&g, "Content-Type");
		LM_CHECK(r.status == g.status && r.status == 200 && r.len == 0 && gt &&
				 !strcmp(htype, gt), "HEAD %s: %d, %zu body bytes, %s (GET: %d, %s)",
			 path, r.status, r.len, htype, g.status, gt ? gt : "");
		resp_free(&r);
		resp_free(&g);
	}
	static const char *const nots[][3] = {
		{ "PUT", "/v1/jobs", "GET, HEAD, POST" }, { "DELETE", "/healthz", "GET, HEAD" },
		{ "POST", "/v1/jobs/%s", "GET, HEAD, DELETE" },
		{ "POST", "/v1/jobs/%s/image.png", "GET, HEAD" }, { "GET", "/v1/scenes/cornell", "DELETE" },
		{ "PATCH", "/metrics", "GET, HEAD" },
	};
	for (size_t i = 0; i < sizeof(nots) / sizeof(nots[0]); i++) {
		snprintf(path, sizeof(path), nots[i][1], id);
		LM_CHECK(http(d.port, nots[i][0], path, NULL, 0, NULL, 10, &r) == 0, "%s %s",
			 nots[i][0], path);
		const char *allow = header(&r, "Allow");
		LM_CHECK(r.status == 405 && allow && !strcmp(allow, nots[i][2]),
			 "%s %s: %d, Allow: %s", nots[i][0], path, r.status, allow ? allow : "(none)");
		resp_free(&r);
	}
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* Opens an SSE feed on job id: the socket, with the request sent. */
static int open_events(struct daemon *d, const char *id)
{
	char req[256];
	int fd = dial(d->port, 30);
	if (fd < 0)
		return -1;
	int n = snprintf(req, sizeof(req), "GET /v1/jobs/%s/events HTTP/1.1\r\nHost: x\r\n\r\n", id);
	send_all(fd, req, (size_t)n);
	return fd;
}

/* Reads fd until the server closes it (at most timeout seconds); the
 * bytes go to a malloc'd string. */
static char *read_to_close(int fd, double timeout)
{
	size_t cap = 1 << 16, len = 0;
	char *b = malloc(cap);
	struct timeval tv = { 1, 0 };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	for (double t0 = now_s(); now_s() - t0 < timeout;) {
		if (len + 4096 > cap)
			b = realloc(b, cap *= 2);
		ssize_t n = recv(fd, b + len, cap - len - 1, 0);
		if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR))
			break;
		if (n > 0)
			len += (size_t)n;
	}
	b[len] = 0;
	close(fd);
	return b;
}

/* The last SSE event in feed is "end" and shows state. */
static int ends_with_state(const char *feed, const char *state)
{
	const char *last = NULL;
	for (const char *p = feed; (p = strstr(p, "event: ")) != NULL; p++)
		last = p;
	char want[64];
	snprintf(want, sizeof(want), "\"state\":\"%s\"", state);
	return last && !strncmp(last, "event: end\n", 11) && strstr(last, want);
}

/* Every SSE watcher gets its job's final event: when a queued job is
 * cancelled, and when SIGTERM stops the daemon with a job running (its
 * feeds used to be closed without one). */
LM_TEST(daemon_sse_final_event)
{
	struct daemon d;
	struct resp r;
	char run[64], queued[64], path[160];
	int fr[3], fq[2];
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	/* SIGTERM during a long clustering (100k VPLs x 364 rows into 900
	 * clusters: seconds, with no progress to report): feeds used to be
	 * closed a second into draining, without the end event */
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,"
			      "\"height\":64,\"vpls\":100000,\"rows\":300,\"columns\":900,"
			      "\"visibility\":\"raytrace\",\"seed\":5}", run, sizeof(run)) == 202,
		 "POST");
	LM_CHECK(post_job(&d, "{" LONG_SM "}", queued, sizeof(queued)) == 202, "POST 2");
	snprintf(path, sizeof(path), "/v1/jobs/%s", run);
	int tracing = 0;
	for (double t0 = now_s(); !tracing && now_s() - t0 < 30; usleep(20000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET");
		tracing = strstr(r.body, "\"stage\":\"clustering\"") != NULL;
		resp_free(&r);
	}
	LM_CHECK(tracing, "the job never reached its clustering");
	for (int i = 0; i < 3; i++)
		LM_CHECK((fr[i] = open_events(&d, run)) >= 0, "events");
	for (int i = 0; i < 2; i++)
		LM_CHECK((fq[i] = open_events(&d, queued)) >= 0, "events 2");
	usleep(300000);
	snprintf(path, sizeof(path), "/v1/jobs/%s", queued);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "DELETE");
	resp_free(&r);
	for (int i = 0; i < 2; i++) {
		char *feed = read_to_close(fq[i], 10);
		int ok = ends_with_state(feed, "cancelled");
		LM_CHECK(ok, "the cancelled job's feed %d did not end with its cancelled state: %.300s", i,
			 feed + (strlen(feed) > 300 ? strlen(feed) - 300 : 0));
		free(feed);
	}
	double t0 = now_s();
	kill(d.pid, SIGTERM);
	usleep(20000);
	kill(d.pid, SIGTERM); /* a second one while it stops must not kill it */
	for (int i = 0; i < 3; i++) {
		char *feed = read_to_close(fr[i], 30);
		int ok = ends_with_state(feed, "cancelled");
		LM_CHECK(ok, "after SIGTERM feed %d did not end with the cancelled state: %.300s", i,
			 feed + (strlen(feed) > 300 ? strlen(feed) - 300 : 0));
		free(feed);
	}
	LM_NOTE("SIGTERM: 3 SSE watchers got their job's cancelled end event within %.2f s",
		now_s() - t0);
	int st = -1;
	for (double t1 = now_s(); now_s() - t1 < 15 && d.pid; usleep(20000))
		if (waitpid(d.pid, &st, WNOHANG) == d.pid)
			d.pid = 0;
	LM_CHECK(!d.pid && WIFEXITED(st) && WEXITSTATUS(st) == 0,
		 "daemon did not exit cleanly after SIGTERM (status %d)", st);
}

/* Finished jobs' images stay within --result-budget (oldest dropped
 * first, their documents kept with a note, their images 410); a job that
 * would need more than the budget while it runs is refused 507 with the
 * estimate; DELETE of a finished job removes it and frees its images;
 * stored uploads count in --memory-budget. */
#define TINY_JOB "{\"scene\":\"cornell\",\"method\":\"reference\",\"width\":64,\"height\":64," \
		 "\"vpls\":300,\"visibility\":\"raytrace\",\"seed\":%d}"

LM_TEST(daemon_result_budget)
{
	struct daemon d;
	struct resp r;
	char ids[16][64], json[256], path[192], state[32];
	LM_CHECK(daemon_start(&d, "--result-budget", "1100k", "--memory-budget", "12k", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	const char *big = "{\"scene\":\"cornell\",\"method\":\"importance\",\"columns\":10,\"vpls\":100,"
			  "\"width\":4096,\"height\":4096,\"visibility\":\"raytrace\"}";
	LM_CHECK(http(d.port, "POST", "/v1/jobs", big, strlen(big), NULL, 10, &r) == 0, "POST big");
	LM_NOTE("a 4096x4096 job under a 1100 KiB budget: %d %s", r.status, r.body);
	LM_CHECK(r.status == 507 && strstr(r.body, "would need about 4.29 GB"),
		 "4096x4096 under a 1100k budget: %d %s", r.status, r.body);
	resp_free(&r);
	for (int i = 0; i < 16; i++) {
		snprintf(json, sizeof(json), TINY_JOB, 20 + i);
		LM_CHECK(post_job(&d, json, ids[i], sizeof(ids[i])) == 202, "POST %d", i);
	}
	for (int i = 0; i < 16; i++) {
		wait_job(&d, ids[i], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "job %d ended %s", i, state);
	}
	double held = -1, budget = -1;
	for (double t0 = now_s(); now_s() - t0 < 5; usleep(100000)) { /* the encodings land */
		LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
		held = metric(r.body, "\nlumatrix_result_bytes ");
		budget = metric(r.body, "\nlumatrix_result_budget_bytes ");
		int idle = metric(r.body, "\nlumatrix_encodes_pending ") == 0;
		resp_free(&r);
		if (idle)
			break;
	}
	snprintf(path, sizeof(path), "/v1/jobs/%s", ids[0]);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "GET old");
	int noted = strstr(r.body, "\"note\":") != NULL;
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", ids[0]);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET old image");
	int gone = r.status;
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", ids[15]);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 && is_png(&r),
		 "the newest image: %d", r.status);
	resp_free(&r);
	LM_NOTE("16 finished 64x64 jobs hold %.0f bytes of images under a budget of %.0f; the oldest's "
		"image.png answers %d", held, budget, gone);
	LM_CHECK(held > 0 && held <= budget, "images hold %.0f bytes, budget %.0f", held, budget);
	LM_CHECK(noted && gone == 410, "the oldest job: note %d, image.png %d", noted, gone);
	/* DELETE of a finished job: gone from the table, its bytes freed */
	snprintf(path, sizeof(path), "/v1/jobs/%s", ids[15]);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "\"deleted\":true"), "DELETE finished: %d %s", r.status, r.body);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 404,
		 "a deleted job answers %d", r.status);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/jobs", NULL, 0, NULL, 10, &r) == 0 && !strstr(r.body, ids[15]),
		 "a deleted job is still listed");
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	double after = metric(r.body, "\nlumatrix_result_bytes ");
	resp_free(&r);
	LM_CHECK(after < held, "DELETE freed nothing (%.0f then %.0f bytes)", held, after);
	/* uploads: two cornell.glb (5 KB each) fit 12k, a third does not */
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	FILE *f = fopen(path, "rb");
	LM_CHECK(f, "no %s", path);
	static char glb[1 << 16];
	size_t glen = fread(glb, 1, sizeof(glb), f);
	fclose(f);
	int st[3];
	for (int i = 0; i < 3; i++) {
		LM_CHECK(http(d.port, "POST", "/v1/scenes", glb, glen, NULL, 10, &r) == 0, "upload %d", i);
		st[i] = r.status;
		if (i == 2)
			LM_NOTE("a third upload of %zu bytes under a 12k memory budget: %d %s", glen,
				r.status, r.body);
		resp_free(&r);
	}
	LM_CHECK(st[0] == 201 && st[1] == 201 && st[2] == 507, "uploads: %d %d %d", st[0], st[1],
		 st[2]);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* --- fuzzers and the browser --- */

/* A fixed seed and run count: the same inputs on every run, so a red test
 * means a change broke something, not that the dice found something new
 * (longer, unseeded runs belong outside the test suite). */
static void run_fuzzer_flags(const char *name, const char *corpus, int runs, const char *flags);

static void run_fuzzer(const char *name, const char *corpus, int runs)
{
	run_fuzzer_flags(name, corpus, runs, "");
}

static void run_fuzzer_flags(const char *name, const char *corpus, int runs, const char *flags)
{
	char cmd[4096], bin[1024];
	snprintf(bin, sizeof(bin), "%s/fuzz/%s", lm_test_builddir(), name);
	LM_CHECK(access(bin, X_OK) == 0, "%s not built (make builds it with clang)", bin);
	snprintf(cmd, sizeof(cmd),
		 "mkdir -p %s/new && %s -seed=1 -runs=%d -max_total_time=300 -timeout=10 -rss_limit_mb=2048 -artifact_prefix=%s/ "
		 "-print_final_stats=1 %s %s/new %s/tests/fuzz/%s > %s/fuzz.log 2>&1",
		 lm_test_tmpdir(), bin, runs, lm_test_tmpdir(), flags, lm_test_tmpdir(), lm_test_srcdir(),
		 corpus, lm_test_tmpdir());
	int rc = system(cmd);
	snprintf(cmd, sizeof(cmd), "grep -E 'stat::number_of_executed_units|ERROR' %s/fuzz.log >&2",
		 lm_test_tmpdir());
	if (system(cmd)) {
	}
	LM_CHECK(rc == 0, "%s found a crash (see %s/fuzz.log)", name, lm_test_tmpdir());
}

LM_TEST(daemon_fuzz_job_parser)
{
	run_fuzzer("fuzz_job", "corpus_job", 2000000);
}

/* The HTTP layer in-process (tests/fuzz/fuzz_http.c); its state lives
 * for the whole run, so no leak check. */
LM_TEST(daemon_fuzz_http)
{
	run_fuzzer_flags("fuzz_http", "corpus_http", 1500, "-detect_leaks=0");
}

LM_TEST(daemon_fuzz_gltf_loader)
{
	run_fuzzer("fuzz_gltf", "corpus_gltf", 150000);
}

/* The console's pixel and error against the EXRs they came from: the
 * browser test's results.json names them. */
static void check_browser_results(const char *dir)
{
	char path[1024], err[256], cmd[4096], line[64];
	snprintf(path, sizeof(path), "%s/results.json", dir);
	json_t *r = json_load_file(path, 0, NULL);
	LM_CHECK(r, "no %s", path);
	json_t *px = json_object_get(r, "pixel"), *cmp = json_object_get(r, "compare");
	json_t *fi = json_object_get(r, "first_image");
	LM_CHECK(px && cmp && fi, "results lack pixel, compare or first_image");
	LM_NOTE("first image on screen %.3f s after the click, the daemon's first_image %.3f s "
		"(lag %.3f s, bound 1 s)",
		json_real_value(json_object_get(fi, "on_screen_after_click")),
		json_real_value(json_object_get(fi, "first_image")),
		json_real_value(json_object_get(fi, "lag")));
	struct lm_image *img = lm_image_read_exr(json_string_value(json_object_get(px, "exr")), err,
						 sizeof(err));
	LM_CHECK(img, "%s", err);
	int x = (int)json_integer_value(json_object_get(px, "x"));
	int y = (int)json_integer_value(json_object_get(px, "y"));
	LM_CHECK(x >= 0 && y >= 0 && x < img->width && y < img->height, "pixel (%d, %d)", x, y);
	for (int c = 0; c < 3; c++) {
		double shown = json_number_value(json_array_get(json_object_get(px, "rgb"), (size_t)c));
		double exr = img->rgb[3 * ((size_t)y * img->width + x) + c];
		LM_CHECK(fabs(shown - exr) <= 1e-6 * fabs(exr) + 1e-12,
			 "inspector at (%d, %d) channel %d: %.9g, the EXR %.9g", x, y, c, shown, exr);
	}
	LM_NOTE("inspector at (%d, %d) equals the EXR: %.6g %.6g %.6g", x, y,
		img->rgb[3 * ((size_t)y * img->width + x)], img->rgb[3 * ((size_t)y * img->width + x) + 1],
		img->rgb[3 * ((size_t)y * img->width + x) + 2]);
	lm_image_free(img);
	snprintf(cmd, sizeof(cmd), "%s/lumatrix compare %s %s", lm_test_builddir(),
		 json_string_value(json_object_get(cmp, "image_exr")),
		 json_string_value(json_object_get(cmp, "reference_exr")));
	FILE *p = popen(cmd, "r");
	LM_CHECK(p && fgets(line, sizeof(line), p), "no output from %s", cmd);
	LM_CHECK(pclose(p) == 0, "%s failed", cmd);
	double cli = atof(line), shown = json_number_value(json_object_get(cmp, "shown"));
	LM_CHECK(cli > 0 && fabs(shown - cli) <= 1.5e-6, "compare view %.9f, lumatrix compare %.6f",
		 shown, cli);
	LM_NOTE("compare view %.6f, lumatrix compare %.6f", shown, cli);
	json_decref(r);
}

LM_TEST(daemon_browser_page)
{
	struct daemon d;
	char cmd[4096];
	struct stat st;
	LM_CHECK(access("/usr/bin/chromium", X_OK) == 0, "no /usr/bin/chromium (deploy/install-deps.sh)");
	snprintf(cmd, sizeof(cmd), "%s/tests/browser/node_modules/playwright-core", lm_test_srcdir());
	LM_CHECK(access(cmd, R_OK) == 0, "no %s (npm ci --prefix tests/browser)", cmd);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	snprintf(cmd, sizeof(cmd), "node %s/tests/browser/run.js http://127.0.0.1:%d/ %s %s %s/scenes/cornell.glb >&2",
		 lm_test_srcdir(), d.port, lm_test_tmpdir(), lm_test_tmpdir(), lm_test_builddir());
	int rc = system(cmd);
	daemon_stop(&d, 10);
	if (rc != 0) {
		/* The daemon's side of a failure, on the test's stderr. */
		snprintf(cmd, sizeof(cmd), "tail -n 40 %s >&2", d.log);
		if (system(cmd) != 0)
			fprintf(stderr, "  (no daemon log at %s)\n", d.log);
	}
	LM_CHECK(rc == 0, "browser test failed (exit %d; screenshots in %s)", rc, lm_test_tmpdir());
	check_browser_results(lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "%s/job.png", lm_test_tmpdir());
	LM_CHECK(stat(cmd, &st) == 0 && st.st_size > 1000, "no screenshot at %s", cmd);
	LM_NOTE("screenshots of the views: %s/{jobs-empty,new-job,job-running,job,jobs,compare,scenes}.png",
		lm_test_tmpdir());
}

/* Issue 18: visibility "auto" is the default; /healthz and the job say
 * what it chose and why; a scene with no light gets the default sky and
 * sun ("default_light": true in the job), or fails in words with
 * "default_light": false. */
LM_TEST(daemon_visibility_auto_and_default_light)
{
	struct daemon d;
	struct resp r;
	char id[32], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "GET", "/healthz", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "healthz");
	json_t *h = json_loadb(r.body, r.len, 0, NULL);
	resp_free(&r);
	const char *chosen = json_string_value(json_object_get(json_object_get(h, "visibility_auto"), "chosen"));
	const char *why = json_string_value(json_object_get(json_object_get(h, "visibility_auto"), "why"));
	LM_CHECK(chosen && why && (!strcmp(chosen, "raytrace") || !strcmp(chosen, "shadowmap")) &&
			 !strncmp(why, chosen, strlen(chosen)),
		 "healthz visibility_auto: %s / %s", chosen ? chosen : "-", why ? why : "-");
	LM_NOTE("auto here: %s", why);
	char want[32];
	snprintf(want, sizeof(want), "%s", chosen);
	json_decref(h);

	static const char job[] = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":32,"
				  "\"height\":32,\"vpls\":500,\"rows\":20,\"columns\":40,"
				  "\"cube_size\":64}";
	LM_CHECK(post_job(&d, job, id, sizeof(id)) == 202, "submit");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);
	json_t *j = get_job(&d, id);
	const char *vis = json_string_value(json_object_get(json_object_get(j, "params"), "visibility"));
	const char *jwhy = json_string_value(json_object_get(j, "visibility_why"));
	LM_CHECK(vis && !strcmp(vis, want) && jwhy && !strncmp(jwhy, want, strlen(want)),
		 "job visibility %s (%s), healthz %s", vis ? vis : "-", jwhy ? jwhy : "-", want);
	LM_CHECK(!json_object_get(j, "default_light"), "cornell got the default light");
	json_decref(j);

	/* an unlit upload: lit by default, or refused */
	size_t len = 0;
	char *glb = lm_read_file("/usr/share/assimp/models/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb",
				 &len, NULL, 0);
	LM_CHECK(glb, "BoxTextured.glb (package assimp-testmodels)");
	int ok = http(d.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
		 r.status == 201;
	free(glb);
	json_t *up = ok ? json_loadb(r.body, r.len, 0, NULL) : NULL;
	resp_free(&r);
	LM_CHECK(up, "upload");
	char body[512], sid[64];
	snprintf(sid, sizeof(sid), "%s", json_string_value(json_object_get(up, "id")));
	json_decref(up);
	for (int off = 0; off < 2; off++) {
		snprintf(body, sizeof(body),
			 "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":16,\"height\":16,"
			 "\"vpls\":500,\"rows\":20,\"columns\":40%s}",
			 sid, off ? ",\"default_light\":false" : "");
		LM_CHECK(post_job(&d, body, id, sizeof(id)) == 202, "submit %s", body);
		wait_job(&d, id, 60, state, sizeof(state));
		j = get_job(&d, id);
		const char *e = json_string_value(json_object_get(j, "error"));
		if (!off)
			LM_CHECK(!strcmp(state, "done") && json_is_true(json_object_get(j, "default_light")),
				 "default light: %s, %s", state, e ? e : "");
		else
			LM_CHECK(!strcmp(state, "failed") && e && strstr(e, LM_NO_LIGHT_MESSAGE) &&
					 json_is_false(json_object_get(json_object_get(j, "params"),
								      "default_light")),
				 "no default light: %s, %s", state, e ? e : "");
		json_decref(j);
	}
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* --- access control (--token-file, auth.h) --- */

#define TOK_ALICE "alice-0123456789abcdef-submit"
#define TOK_BOB "bob-0123456789abcdef-read"

static int write_text(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	if (!f)
		return -1;
	fputs(text, f);
	return fclose(f);
}

/* The routes http.c's header comment lists ("GET /path" ...), read from
 * the source so that a route added there is walked here too.  Returns the
 * count; {id} becomes job, and a scene {id} u-none. */
static int route_table(const char *job, char methods[][8], char paths[][128], int max)
{
	char file[1024], line[512];
	int n = 0;
	snprintf(file, sizeof(file), "%s/server/http.c", lm_test_srcdir());
	FILE *f = fopen(file, "r");
	if (!f)
		return -1;
	while (n < max && fgets(line, sizeof(line), f)) {
		char m[8], p[100];
		if (!strncmp(line, " */", 3))
			break;
		if (sscanf(line, " * %7s %99s", m, p) != 2 ||
		    (strcmp(m, "GET") && strcmp(m, "POST") && strcmp(m, "DELETE")))
			continue;
		p[strcspn(p, "[,")] = 0;
		char *id = strstr(p, "{id}");
		if (id) {
			*id = 0;
			snprintf(paths[n], 128, "%s%s%s", p, strstr(p, "scenes") ? "u-none" : job,
				 id + 4);
		} else if (!strcmp(p, "/NAME.js")) {
			snprintf(paths[n], 128, "/app.js");
		} else {
			snprintf(paths[n], 128, "%s", p);
		}
		snprintf(methods[n], 8, "%s", m);
		n++;
	}
	fclose(f);
	return n;
}

LM_TEST(daemon_tokens_every_route)
{
	struct daemon d;
	struct resp r;
	char tokens[1024], mlisten[64], id[32], path[256];
	char methods[40][8], paths[40][128];
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "# who may call\nalice submit " TOK_ALICE "\n"
			    "bob read " TOK_BOB "  # dashboards\n") == 0, "write %s", tokens);
	int mport = lm_test_free_port();
	snprintf(mlisten, sizeof(mlisten), "127.0.0.1:%d", mport);
	LM_CHECK(daemon_start(&d, "--token-file", tokens, "--metrics-listen", mlisten,
			      "--log-level", "debug", NULL) == 0,
		 "daemon did not start (see %s)", d.log);

	const char *alice = "Authorization: Bearer " TOK_ALICE "\r\n";
	const char *bob = "Authorization: Bearer " TOK_BOB "\r\n";
	const char *job = "{" SMALL_RT "}";
	LM_CHECK(http(d.port, "POST", "/v1/jobs", job, strlen(job), alice, 10, &r) == 0 &&
			 r.status == 202, "POST with a submit token: %d %s", r.status, r.body);
	snprintf(id, sizeof(id), "%s", header(&r, "Location") + 9);
	resp_free(&r);

	int n = route_table(id, methods, paths, 40);
	LM_CHECK(n >= 15, "only %d routes read from http.c", n);
	const char *creds[] = { NULL, "Authorization: Bearer wrong-0123456789abcdef\r\n",
				"Authorization: Basic YTpi\r\n",
				"Authorization: Bearer " TOK_ALICE "x\r\n" };
	for (int i = 0; i < n; i++) {
		int open = !strcmp(paths[i], "/healthz") || !strcmp(paths[i], "/") ||
			   !strcmp(paths[i], "/app.js");
		for (int c = 0; c < 4; c++) {
			LM_CHECK(http(d.port, methods[i], paths[i], NULL, 0, creds[c], 10, &r) == 0,
				 "%s %s: no answer", methods[i], paths[i]);
			if (open) {
				LM_CHECK(r.status == 200, "%s %s (credentials %d): %d", methods[i],
					 paths[i], c, r.status);
			} else {
				const char *w = header(&r, "WWW-Authenticate");
				LM_CHECK(r.status == 401 && w && !strncmp(w, "Bearer", 6),
					 "%s %s (credentials %d): %d, WWW-Authenticate %s", methods[i],
					 paths[i], c, r.status, w ? w : "(none)");
			}
			resp_free(&r);
		}
		/* a read token reads, and nothing else */
		LM_CHECK(http(d.port, methods[i], paths[i], NULL, 0, bob, 10, &r) == 0, "no answer");
		int reads = !strcmp(methods[i], "GET");
		LM_CHECK(reads ? r.status != 401 && r.status != 403 : r.status == 403,
			 "%s %s with a read token: %d %s", methods[i], paths[i], r.status, r.body);
		resp_free(&r);
	}
	LM_NOTE("%d routes walked: 401 without a valid token, 403 for a read token's writes", n);

	/* what an EventSource or <img> loads takes ?access_token=, nothing else does */
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(50000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, bob, 10, &r) == 0 && r.status == 200,
			 "GET the job with a read token: %d", r.status);
		int done = strstr(r.body, "\"state\":\"done\"") != NULL;
		resp_free(&r);
		if (done)
			break;
	}
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 is_png(&r), "image.png?access_token=: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/events?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "event: end"), "events?access_token=: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 401,
		 "the job document took ?access_token=: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, alice, 10, &r) == 0 && r.status == 200,
		 "DELETE with a submit token: %d %s", r.status, r.body);
	resp_free(&r);

	/* lumatrix jobs sends $LUMATRIX_TOKEN */
	char cli[2048];
	snprintf(cli, sizeof(cli), "LUMATRIX_TOKEN=%s %s/lumatrix jobs --server http://127.0.0.1:%d "
		 ">/dev/null 2>&1", TOK_BOB, lm_test_builddir(), d.port);
	int with = system(cli);
	snprintf(cli, sizeof(cli), "env -u LUMATRIX_TOKEN %s/lumatrix jobs --server "
		 "http://127.0.0.1:%d >/dev/null 2>&1", lm_test_builddir(), d.port);
	int without = system(cli);
	LM_CHECK(with == 0 && without != 0, "lumatrix jobs: %d with $LUMATRIX_TOKEN, %d without",
		 with, without);

	/* --metrics-listen: /metrics open there, nothing else served */
	LM_CHECK(http(mport, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "lumatrix_"), "/metrics on --metrics-listen: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(mport, "GET", "/v1/jobs", NULL, 0, NULL, 10, &r) == 0 && r.status == 404,
		 "/v1/jobs on --metrics-listen: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");

	/* the log names tokens, never shows them */
	size_t ll;
	char err[256];
	char *log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log, "%s", err);
	int leaked = strstr(log, "0123456789abcdef") != NULL;
	int named = strstr(log, "token=alice") && strstr(log, "token=bob");
	free(log);
	LM_CHECK(!leaked, "a token reached the log %s", d.log);
	LM_CHECK(named, "the log does not name the tokens (%s)", d.log);
}

LM_TEST(daemon_refuses_public_listen)
{
	struct daemon d;
	char tokens[1024];
	size_t ll;
	char err[256], *log;
	LM_CHECK(daemon_start_on(&d, "0.0.0.0", NULL) != 0, "served 0.0.0.0 without tokens");
	log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log && strstr(log, "not a loopback address") && strstr(log, "--insecure"),
		 "no reason given: %s", log ? log : err);
	free(log);

	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\nbob reads " TOK_BOB "\n") == 0,
		 "write");
	LM_CHECK(daemon_start(&d, "--token-file", tokens, NULL) != 0, "bad token file accepted");
	log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log && strstr(log, ":2: scope of 'bob' is 'reads'"), "error: %s", log ? log : err);
	LM_CHECK(!strstr(log, "0123456789abcdef"), "the error shows a token: %s", log);
	free(log);

	LM_CHECK(daemon_start_on(&d, "0.0.0.0", "--insecure", NULL) == 0,
		 "--insecure did not start (see %s)", d.log);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* The web console behind --token-file (tests/browser/token.js): one prompt
 * on the first 401, the token kept in sessionStorage, the live image
 * loaded with ?access_token=. */
LM_TEST(daemon_browser_token)
{
	struct daemon d;
	char cmd[4096], tokens[1024];
	LM_CHECK(access("/usr/bin/chromium", X_OK) == 0, "no /usr/bin/chromium (deploy/install-deps.sh)");
	snprintf(cmd, sizeof(cmd), "%s/tests/browser/node_modules/playwright-core", lm_test_srcdir());
	LM_CHECK(access(cmd, R_OK) == 0, "no %s (npm ci --prefix tests/browser)", cmd);
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\n") == 0, "write %s", tokens);
	LM_CHECK(daemon_start(&d, "--token-file", tokens, NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	snprintf(cmd, sizeof(cmd), "node %s/tests/browser/token.js http://127.0.0.1:%d/ %s %s >&2",
		 lm_test_srcdir(), d.port, TOK_ALICE, lm_test_tmpdir());
	int rc = system(cmd);
	daemon_stop(&d, 10);
	LM_CHECK(rc == 0, "browser token test failed (exit %d; daemon log %s)", rc, d.log);
}
