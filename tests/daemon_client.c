/* daemon_client.c -- the daemon tests' HTTP client and daemon control;
 * see daemon_client.h. */
#include "daemon_client.h"
#include "cli_http.h"

#include <sys/prctl.h>

void resp_free(struct resp *r)
{
	free(r->head);
	free(r->body);
	memset(r, 0, sizeof(*r));
}

double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int dial(int port, double timeout)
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

int send_all(int fd, const void *p, size_t n)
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
int http(int port, const char *method, const char *path, const void *body, size_t blen,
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
	struct lm_cli_http_reply hr;
	int rc = lm_cli_http_read(fd, &hr);
	close(fd);
	if (rc)
		return -1;
	r->status = hr.status;
	r->head = hr.head;
	r->body = hr.body;
	r->len = hr.len;
	return 0;
}

/* The value of header name in r (a static buffer), or NULL. */
const char *header(const struct resp *r, const char *name)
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

int daemon_start(struct daemon *d, ...)
{
	va_list ap;
	va_start(ap, d);
	int rc = daemon_start_va(d, "127.0.0.1", ap);
	va_end(ap);
	return rc;
}

/* The same on host (0.0.0.0: every address, loopback included). */
int daemon_start_on(struct daemon *d, const char *host, ...)
{
	va_list ap;
	va_start(ap, host);
	int rc = daemon_start_va(d, host, ap);
	va_end(ap);
	return rc;
}

/* SIGTERM and wait; returns the exit status, or -1 if it did not exit
 * within timeout seconds (then it is killed). */
int daemon_stop(struct daemon *d, double timeout)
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

int post_job(struct daemon *d, const char *json, char *id, size_t idlen)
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
void wait_job(struct daemon *d, const char *id, double timeout, char *state, size_t n)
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

int is_png(const struct resp *r)
{
	return r->len > 8 && !memcmp(r->body, "\x89PNG\r\n\x1a\n", 8);
}

/* The job's document, parsed (the caller frees), or NULL. */
json_t *get_job(struct daemon *d, const char *id)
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

double metric(const char *body, const char *name)
{
	while (*name == '\n')
		name++;
	size_t n = strlen(name);
	for (const char *line = body; n && line && *line;
	     line = strchr(line, '\n'), line = line ? line + 1 : NULL) {
		if (*line == '#' || strncmp(line, name, n))
			continue; /* # HELP and # TYPE name it too */
		if (name[n - 1] != ' ' && line[n] != ' ')
			continue; /* another metric whose name starts with this one */
		return atof(line + n);
	}
	return -1;
}

int write_text(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	if (!f)
		return -1;
	fputs(text, f);
	return fclose(f);
}

char *built_scene(const char *name, size_t *len)
{
	char path[1024], err[256];
	snprintf(path, sizeof(path), "%s/scenes/%s.glb", lm_test_builddir(), name);
	return lm_read_file(path, len, err, sizeof(err));
}

/* A connection to port from the loopback address src ("127.0.0.N": every
 * 127/8 address is local, so one test can be many clients), or -1. */
int dial_from(int port, const char *src)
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

/* GET path from src with extra header lines (or NULL); the socket, or -1. */
int get_from(int port, const char *src, const char *path, const char *extra)
{
	char req[1024];
	int fd = dial_from(port, src);
	int n = snprintf(req, sizeof(req), "GET %s HTTP/1.1\r\nHost: x\r\n%s\r\n", path,
			 extra ? extra : "");
	if (fd >= 0 && send_all(fd, req, (size_t)n)) {
		close(fd);
		fd = -1;
	}
	return fd;
}

/* The status of the reply on fd within wait seconds: the code; 0 when
 * the connection was reset or closed before a status line; -1 when
 * nothing came in time.  The first bytes go to got. */
int reply_status(int fd, double wait, char *got, size_t gotlen)
{
	struct timeval tv = { (time_t)wait, (long)((wait - floor(wait)) * 1e6) };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	size_t n = 0;
	int st = -1;
	while (n < 12 || !memchr(got, '\n', n)) {
		ssize_t r = recv(fd, got + n, gotlen - 1 - n, 0);
		if (r <= 0) {
			if (r == 0 || errno == ECONNRESET)
				st = 0;
			break;
		}
		n += (size_t)r;
		got[n] = 0;
		if (n >= gotlen - 1)
			break;
	}
	got[n] = 0;
	if (n >= 12 && sscanf(got, "HTTP/1.%*d %d", &st) != 1)
		st = 0;
	return st;
}
