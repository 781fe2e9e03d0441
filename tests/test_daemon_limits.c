/* test_daemon_limits.c -- lumatrixd end to end: hostile clients and limits:
 * a connection flood from many addresses, malformed HTTP framing, and the
 * result budget (--result-budget). The daemon and the HTTP client:
 * daemon_client.h. */
#include "daemon_client.h"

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

/* Opens 310 slow connections from one address into fds, each sending
 * slow's first byte: how many of the last 10, past the 300 of
 * --max-connections-per-ip, were refused 503 (or not let in). */
static int over_one_address(int port, int *fds, const char *slow)
{
	char got[512];
	int refused = 0;
	for (int i = 0; i < 310; i++) {
		fds[i] = dial_from(port, "127.0.0.99");
		if (fds[i] >= 0)
			send(fds[i], slow, 1, MSG_NOSIGNAL);
	}
	for (int i = 300; i < 310; i++)
		refused += fds[i] < 0 ||
			   (closed_by_server(fds[i], 2, got, sizeof(got)) && strstr(got, " 503 "));
	return refused;
}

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
	int refused = over_one_address(d.port, fds + FLOOD_N, slow);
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

/* Uploads the built cornell.glb three times: their statuses in st, and
 * NULL, or what went wrong. */
static const char *three_uploads(int port, int st[3])
{
	struct resp r;
	size_t glen;
	char *glb = built_scene("cornell", &glen);
	if (!glb)
		return "no cornell.glb in the build";
	for (int i = 0; i < 3; i++) {
		if (http(port, "POST", "/v1/scenes", glb, glen, NULL, 10, &r)) {
			static char why[32];
			snprintf(why, sizeof(why), "upload %d", i);
			free(glb);
			return why;
		}
		st[i] = r.status;
		if (i == 2)
			LM_NOTE("a third upload of %zu bytes under a 12k memory budget: %d %s", glen,
				r.status, r.body);
		resp_free(&r);
	}
	free(glb);
	return NULL;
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
	LM_CHECK(daemon_start(&d, "--result-budget", "1100k", "--memory-budget", "12k",
			      "--job-memory-budget", "1G", NULL) == 0,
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
	int st[3];
	const char *why = three_uploads(d.port, st);
	LM_CHECK(!why, "%s", why);
	LM_CHECK(st[0] == 201 && st[1] == 201 && st[2] == 507, "uploads: %d %d %d", st[0], st[1],
		 st[2]);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* --- watchers and the client behind a proxy --- */

/* Reads the rest of a refusal (until the server closes): its body. */
static void read_rest(int fd, char *got, size_t gotlen)
{
	size_t n = strlen(got);
	for (ssize_t r; n < gotlen - 1 && (r = recv(fd, got + n, gotlen - 1 - n, 0)) > 0;)
		n += (size_t)r;
	got[n] = 0;
}

static double served_watchers(int port)
{
	struct resp r;
	if (http(port, "GET", "/metrics", NULL, 0, NULL, 10, &r))
		return -1;
	double v = metric(r.body, "lumatrix_http_connections_served{class=\"watcher\"}");
	resp_free(&r);
	return v;
}

/* 300 SSE watchers from one address: --max-watchers-per-ip (64) of them
 * are served, every other one gets a 503 naming the limit (never a reset
 * or silence), and while they are open the same address and another
 * still get /healthz and a job POST: watchers have a cap of their own.
 * When they close, their places are given back. */
#define WATCHERS 300
LM_TEST(daemon_watchers_capped)
{
	static int fds[WATCHERS];
	struct daemon d;
	struct resp r;
	char id[32], path[128], got[2048], jid[32];
	int st_of[3] = { 0 }; /* 200, 503, other */
	/* The 300 are opened in one burst: the daemon may accept all of them
	 * before it reads any request, and from the 257th on the header cap
	 * (--max-connections-per-ip, 256) would answer its own 503. This test
	 * is about the watcher cap, so the header cap is set above the burst. */
	LM_CHECK(daemon_start(&d, "--max-connections-per-ip", "1000", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 202, "POST the long job");
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	int other = 0;
	char other_got[256] = "";
	for (int i = 0; i < WATCHERS; i++) {
		fds[i] = get_from(d.port, "127.0.0.50", path, NULL);
		LM_CHECK(fds[i] >= 0, "watcher %d: no connection", i);
	}
	for (int i = 0; i < WATCHERS; i++) {
		int st = reply_status(fds[i], 10, got, sizeof(got));
		if (st == 503) {
			read_rest(fds[i], got, sizeof(got));
			LM_CHECK(strstr(got, "--max-watchers-per-ip"), "a 503 not naming the limit: %s",
				 got);
		} else if (st != 200 && !other++) {
			snprintf(other_got, sizeof(other_got), "%d: %.200s", st, got);
		}
		st_of[st == 200 ? 0 : st == 503 ? 1 : 2]++;
	}
	double t0 = now_s();
	int h_same = get_from(d.port, "127.0.0.50", "/healthz", NULL);
	int h_other = get_from(d.port, "127.0.0.51", "/healthz", NULL);
	int s_same = reply_status(h_same, 10, got, sizeof(got));
	int s_other = reply_status(h_other, 10, got, sizeof(got));
	double t_health = now_s() - t0;
	close(h_same);
	close(h_other);
	t0 = now_s();
	int st_post = post_job(&d, "{" SMALL_RT "}", jid, sizeof(jid));
	double t_post = now_s() - t0;
	double counted = served_watchers(d.port);
	LM_NOTE("%d watchers from one address: %d served, %d refused 503, %d otherwise; /healthz "
		"%d (same address) %d (another) in %.3f s, job POST %d in %.3f s; %g watchers counted",
		WATCHERS, st_of[0], st_of[1], st_of[2], s_same, s_other, t_health, st_post, t_post,
		counted);
	LM_CHECK(st_of[2] == 0, "%d watchers got neither 200 nor 503 (the first: %s)", st_of[2],
		 other_got);
	LM_CHECK(st_of[0] == 64 && st_of[1] == WATCHERS - 64, "%d served, %d refused (cap 64)",
		 st_of[0], st_of[1]);
	LM_CHECK(s_same == 200 && s_other == 200, "/healthz under 64 watchers: %d, %d", s_same,
		 s_other);
	LM_CHECK(st_post == 202, "job POST under 64 watchers: %d", st_post);
	LM_CHECK(counted == 64, "the metrics count %g watchers, 64 are open", counted);
	for (int i = 0; i < WATCHERS; i++)
		close(fds[i]);
	/* their places come back when MHD sees them closed (an SSE feed
	 * notices at its next write: the job's next progress event) */
	double left = -1;
	for (double t1 = now_s(); now_s() - t1 < 60 && (left = served_watchers(d.port)) != 0;)
		usleep(100000);
	LM_CHECK(left == 0, "%g watchers still counted after all closed", left);
	int again = get_from(d.port, "127.0.0.50", path, NULL);
	LM_CHECK(reply_status(again, 10, got, sizeof(got)) == 200, "a new watcher after: %.80s", got);
	close(again);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* --trusted-proxy: from that address, the client is the one its
 * X-Forwarded-For ends with (right to left, past trusted proxies), else
 * its X-Real-IP; from any other peer those headers change nothing, so a
 * client cannot dodge its limit by naming others. */
LM_TEST(daemon_trusted_proxy_clients)
{
	struct daemon d;
	struct resp r;
	char id[32], path[128], got[2048], hdr[256];
	int fds[64], nf = 0;
	LM_CHECK(daemon_start(&d, "--trusted-proxy", "127.0.0.60,127.0.0.62",
			      "--max-watchers-per-ip", "4", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 202, "POST the long job");
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	static const struct {
		const char *peer, *hdr;
		int want; /* status */
		const char *why;
	} steps[] = {
		/* 4 for 10.0.0.1 behind the proxy, in the forms a proxy sends */
		{ "127.0.0.60", "X-Forwarded-For: 10.0.0.1", 200, "10.0.0.1's first" },
		{ "127.0.0.60", "X-Forwarded-For: 6.6.6.6, 10.0.0.1", 200, "the rightmost entry" },
		{ "127.0.0.60", "X-Forwarded-For: 10.0.0.1, 127.0.0.62", 200, "past a trusted proxy" },
		{ "127.0.0.60", "X-Real-IP: 10.0.0.1", 200, "X-Real-IP" },
		{ "127.0.0.60", "X-Forwarded-For: 10.0.0.1", 503, "10.0.0.1's fifth" },
		{ "127.0.0.60", "X-Forwarded-For: 10.0.0.2", 200, "another client behind the proxy" },
		{ "127.0.0.60", "X-Forwarded-For: 10.0.0.1, 10.0.0.3", 200, "10.0.0.3 (rightmost)" },
		/* an untrusted peer is itself, whatever it says */
		{ "127.0.0.61", "X-Forwarded-For: 10.0.0.4", 200, "untrusted 1" },
		{ "127.0.0.61", "X-Forwarded-For: 10.0.0.5", 200, "untrusted 2" },
		{ "127.0.0.61", "X-Real-IP: 10.0.0.6", 200, "untrusted 3" },
		{ "127.0.0.61", NULL, 200, "untrusted 4" },
		{ "127.0.0.61", "X-Forwarded-For: 10.0.0.7", 503, "untrusted 5: its own fifth" },
	};
	for (size_t i = 0; i < sizeof(steps) / sizeof(steps[0]); i++) {
		snprintf(hdr, sizeof(hdr), "%s\r\n", steps[i].hdr ? steps[i].hdr : "");
		int fd = get_from(d.port, steps[i].peer, path, steps[i].hdr ? hdr : NULL);
		LM_CHECK(fd >= 0, "no connection");
		int st = reply_status(fd, 10, got, sizeof(got));
		LM_CHECK(st == steps[i].want, "%s (%s from %s): %d, expected %d: %.200s", steps[i].why,
			 steps[i].hdr ? steps[i].hdr : "no header", steps[i].peer, st, steps[i].want,
			 got);
		if (st == 200)
			fds[nf++] = fd;
		else
			close(fd);
	}
	/* the proxy's own short requests are not its clients' watchers */
	LM_CHECK(http(d.port, "GET", "/healthz", NULL, 0, "X-Forwarded-For: 10.0.0.1\r\n", 10, &r) ==
			 0 && r.status == 200, "/healthz for 10.0.0.1: %d", r.status);
	resp_free(&r);
	for (int i = 0; i < nf; i++)
		close(fds[i]);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	LM_NOTE("%d watchers served by client as named by the trusted proxy; forged headers from "
		"an untrusted peer counted as the peer", nf);
}

/* Admission (admission.h): a job is costed before it runs, part by part,
 * against the job memory budget (by default --memory-budget, 2 GB): the
 * two jobs of issue 31 (vpls 2,000,000 with rows 100 reached 5.5 GB; a
 * 4096^2 job 3.8 GB in oracle_setup) get 507 with the estimate, a
 * 1024^2 job is admitted, and --job-memory-budget moves the line. */
LM_TEST(daemon_admission_memory)
{
	struct daemon d;
	struct resp r;
	char id[64], path[160];
	static const struct { const char *json, *want; } over[] = {
		{ "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"vpls\":2000000,\"rows\":100,"
		  "\"width\":256,\"height\":256}", "reduced matrix 3.94 GB" },
		{ "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":4096,\"height\":4096}",
		  "G-buffer 1.61 GB" },
	};
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (int i = 0; i < 2; i++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", over[i].json, strlen(over[i].json), NULL, 10,
			      &r) == 0, "no answer");
		LM_CHECK(r.status == 507 && strstr(r.body, over[i].want) &&
				 strstr(r.body, "over the job memory budget of 2.15 GB") &&
				 strstr(r.body, "--memory-budget"),
			 "%s: %d %s", over[i].json, r.status, r.body);
		LM_NOTE("%s: %d %s", over[i].json, r.status, r.body);
		resp_free(&r);
	}
	const char *ok = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":1024,\"height\":1024,"
			 "\"vpls\":2000,\"rows\":50,\"columns\":100}";
	LM_CHECK(post_job(&d, ok, id, sizeof(id)) == 202, "a 1024^2 job was not admitted");
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	LM_CHECK(daemon_start(&d, "--job-memory-budget", "200M", NULL) == 0, "daemon did not start");
	LM_CHECK(http(d.port, "POST", "/v1/jobs", ok, strlen(ok), NULL, 10, &r) == 0 &&
			 r.status == 507 && strstr(r.body, "over the job memory budget of 0.21 GB"),
		 "the 1024^2 job under --job-memory-budget 200M: %d %s", r.status, r.body);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* --max-job-seconds: a job's passes stop by then (its time_limit capped,
 * shown in its parameters), and a job whose stage runs on (the reference
 * method's one pass over 200,000 shadow-mapped VPLs) is cancelled by the
 * daemon, logged naming the option.  States asserted, not timings. */
LM_TEST(daemon_max_job_seconds)
{
	struct daemon d;
	char id[64], id2[64], state[32];
	LM_CHECK(daemon_start(&d, "--max-job-seconds", "2", NULL) == 0, "daemon did not start");
	const char *many = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
			   "\"vpls\":2000,\"rows\":50,\"columns\":100,\"passes\":100000,"
			   "\"visibility\":\"raytrace\"}";
	LM_CHECK(post_job(&d, many, id, sizeof(id)) == 202, "POST the many-pass job");
	json_t *doc = get_job(&d, id);
	double tl = json_number_value(json_object_get(json_object_get(doc, "params"), "time_limit"));
	json_decref(doc);
	LM_CHECK(tl == 2, "the job's time_limit is %g, not --max-job-seconds 2", tl);
	wait_job(&d, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the many-pass job ended %s", state);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", id2, sizeof(id2)) == 202, "POST the long job");
	wait_job(&d, id2, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "the long job ended %s, not cancelled", state);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	size_t ll;
	char err[256];
	char *log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log, "%s", err);
	int named = strstr(log, "ran past --max-job-seconds") && strstr(log, id2);
	free(log);
	LM_CHECK(named, "no log line names --max-job-seconds for %s (%s)", id2, d.log);
}
