/* test_nginx.c -- deploy/nginx/lumatrix.conf as committed, run by Debian's
 * nginx as a normal user (farm_nginx_start): what it logs of query
 * tokens, its TLS suites and HSTS, and its per-client connection limits
 * together with lumatrixd's (--trusted-proxy, the watchers' cap).  The
 * daemon and the HTTP client: daemon_client.h. */
#include "daemon_client.h"
#include "farm_fixture.h"

#include <strings.h>

#define SECRET "nginx-query-token-SECRET-0123456789"

/* The bytes of path; NULL when unreadable (the caller frees). */
static char *slurp(const char *path)
{
	size_t len;
	char err[256];
	return lm_read_file(path, &len, err, sizeof(err));
}

/* With no api node up, every request nginx passes on fails and is logged
 * in its error log (request line and all).  The URLs that take
 * ?access_token= must not put the token there, nor in the access log;
 * other URLs with one are refused by nginx itself (401), as the daemon
 * would.  A request without a token is logged, so the log is on. */
LM_TEST(nginx_query_tokens_never_logged)
{
	struct farm_nginx n;
	struct resp r;
	char err[512], path[256];
	if (access("/usr/sbin/nginx", X_OK)) {
		LM_NOTE("no /usr/sbin/nginx (deploy/install-deps.sh installs nginx-light): skipped");
		return;
	}
	int down0 = lm_test_free_port(), down1 = lm_test_free_port();
	LM_CHECK(farm_nginx_start(&n, down0, down1, 0, err, sizeof(err)) == 0, "%s", err);
	static const char *const taking[] = {
		"/v1/jobs/j-1/events", "/v1/jobs/j-1/stream", "/v1/jobs/j-1/image.png",
		"/v1/jobs/j-1/image.exr", "/v1/jobs/j-1/image.f32", "/v1/jobs/j-1/stats.json",
		"/v1/jobs/j-1/frames/3/image.png", "/v1/jobs/j-1/frames/0/image.exr",
	};
	static const char *const stray[] = { "/v1/jobs/j-1", "/v1/jobs", "/v1/scenes", "/healthz",
					     "/v1/jobs/j-1/frames/x/image.png" };
	int n502 = 0;
	for (size_t i = 0; i < sizeof(taking) / sizeof(taking[0]); i++) {
		snprintf(path, sizeof(path), "%s?after=0&access_token=" SECRET, taking[i]);
		LM_CHECK(http(n.p.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "no answer: %s", path);
		LM_CHECK(r.status == 502, "%s with the api nodes down: %d", taking[i], r.status);
		n502++;
		resp_free(&r);
	}
	for (size_t i = 0; i < sizeof(stray) / sizeof(stray[0]); i++) {
		snprintf(path, sizeof(path), "%s?access_token=" SECRET, stray[i]);
		LM_CHECK(http(n.p.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "no answer: %s", path);
		LM_CHECK(r.status == 401 && strstr(r.body, "access_token"),
			 "%s with a query token: %d %s (nginx should refuse it)", stray[i], r.status,
			 r.body);
		resp_free(&r);
	}
	LM_CHECK(http(n.p.port, "GET", "/v1/jobs?limit=LOGGED", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 502, "GET /v1/jobs with the api nodes down: %d", r.status);
	resp_free(&r);
	farm_nginx_stop(&n); /* flushes the logs */
	char lelog[400];
	snprintf(lelog, sizeof(lelog), "%s/var/lumatrix.error.log", n.dir);
	char *elog = slurp(n.error_log), *alog = slurp(n.access_log), *l2 = slurp(lelog);
	LM_CHECK(elog && alog, "no logs at %s, %s", n.error_log, n.access_log);
	int e_secret = strstr(elog, "SECRET") || (l2 && strstr(l2, "SECRET"));
	int a_secret = strstr(alog, "SECRET") != NULL;
	free(l2);
	int e_on = strstr(elog, "LOGGED") != NULL && strstr(elog, "upstream") != NULL;
	int a_on = strstr(alog, "/v1/jobs/j-1/frames/3/image.png") != NULL;
	free(elog);
	free(alog);
	LM_CHECK(e_on, "the error log has no line for GET /v1/jobs with the api nodes down (%s): "
		 "the test proves nothing", n.error_log);
	LM_CHECK(a_on, "the access log lacks the requests (%s)", n.access_log);
	LM_CHECK(!e_secret, "a query token reached nginx's error log %s", n.error_log);
	LM_CHECK(!a_secret, "a query token reached nginx's access log %s", n.access_log);
	LM_NOTE("%d requests with ?access_token= answered 502 and %zu refused 401 by nginx; the "
		"token in neither log, GET /v1/jobs's failure in the error log",
		n502, sizeof(stray) / sizeof(stray[0]));
}

/* The TLS server block as committed, with a self-signed RSA certificate:
 * of every TLS 1.2 suite with RSA authentication this openssl offers
 * (plain RSA, DHE and ECDHE key exchange; CBC, GCM, CCM, ChaCha20 and the
 * rest), nginx takes only forward-secret AEAD ones (ECDHE with AES-GCM or ChaCha20-Poly1305), refuses TLS 1.1,
 * and sends HSTS, on errors too. */
LM_TEST(nginx_tls_suites_and_hsts)
{
	struct farm_nginx n;
	struct daemon d;
	char err[512], cmd[2048], line[8192];
	if (access("/usr/sbin/nginx", X_OK) || access("/usr/bin/openssl", X_OK) ||
	    access("/usr/bin/curl", X_OK)) {
		LM_NOTE("no nginx, openssl or curl (deploy/install-deps.sh): skipped");
		return;
	}
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(farm_nginx_start(&n, d.port, d.port, FARM_NGINX_TLS, err, sizeof(err)) == 0, "%s",
		 err);
	FILE *p = popen("openssl ciphers -tls1_2 'aRSA:@SECLEVEL=0' 2>/dev/null", "r");
	LM_CHECK(p && fgets(line, sizeof(line), p), "openssl ciphers gave nothing");
	pclose(p);
	line[strcspn(line, "\n")] = 0;
	int offered = 0, taken = 0, bad = 0;
	char taken_list[4096] = "", bad_name[128] = "";
	for (char *save = NULL, *c = strtok_r(line, ":", &save); c; c = strtok_r(NULL, ":", &save)) {
		if (strncmp(c, "TLS_", 4) == 0)
			continue; /* TLS 1.3 suites: all forward-secret AEAD */
		offered++;
		snprintf(cmd, sizeof(cmd),
			 "openssl s_client -connect 127.0.0.1:%d -tls1_2 -cipher '%s:@SECLEVEL=0' "
			 "</dev/null >/dev/null 2>&1", n.p.port, c);
		if (system(cmd) != 0)
			continue;
		taken++;
		snprintf(taken_list + strlen(taken_list), sizeof(taken_list) - strlen(taken_list),
			 "%s ", c);
		if (strncmp(c, "ECDHE-", 6) || !(strstr(c, "-GCM-") || strstr(c, "CHACHA20-POLY1305")))
			bad++, snprintf(bad_name, sizeof(bad_name), "%s", c);
	}
	LM_CHECK(offered > 20, "only %d TLS 1.2 suites to try", offered);
	LM_CHECK(taken > 0, "no TLS 1.2 suite was taken");
	LM_CHECK(!bad, "nginx took %d suites that are not forward-secret AEAD, %s among them "
		 "(taken: %s)", bad, bad_name, taken_list);
	snprintf(cmd, sizeof(cmd), "openssl s_client -connect 127.0.0.1:%d -tls1_1 </dev/null "
		 ">/dev/null 2>&1", n.p.port);
	LM_CHECK(system(cmd) != 0, "TLS 1.1 was taken");
	snprintf(cmd, sizeof(cmd), "openssl s_client -connect 127.0.0.1:%d -tls1_3 </dev/null "
		 ">/dev/null 2>&1", n.p.port);
	LM_CHECK(system(cmd) == 0, "TLS 1.3 was refused");
	static const char *const paths[] = { "/healthz", "/no-such-route" };
	for (int i = 0; i < 2; i++) {
		snprintf(cmd, sizeof(cmd), "curl -sk -o /dev/null -D - https://127.0.0.1:%d%s", n.p.port,
			 paths[i]);
		p = popen(cmd, "r");
		int hsts = 0, status = 0;
		while (p && fgets(line, sizeof(line), p)) {
			if (!strncmp(line, "HTTP/", 5))
				status = atoi(strchr(line, ' ') ? strchr(line, ' ') + 1 : "0");
			if (!strncasecmp(line, "strict-transport-security: max-age=", 35) &&
			    atol(line + 35) >= 31536000)
				hsts = 1;
		}
		LM_CHECK(p && pclose(p) == 0 && status, "curl %s failed", paths[i]);
		LM_CHECK(hsts, "%s (%d): no Strict-Transport-Security of a year or more", paths[i],
			 status);
	}
	farm_nginx_stop(&n);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	LM_NOTE("TLS 1.2: %d of %d suites taken (%s); TLS 1.1 refused, 1.3 taken; HSTS on 200 and 404",
		taken, offered, taken_list);
}

/* The 300-watcher run: lumatrixd --trusted-proxy 127.0.0.1 behind the
 * committed nginx; client A (127.0.0.2) opens 300 SSE feeds on a running
 * job through nginx, then client B (127.0.0.3) asks /healthz and submits
 * a job, and A asks /healthz too.  nginx's limit_conn lets 64 of A's
 * watchers through and answers the rest 503 (the daemon's own cap per
 * client is raised here, so the refusals are nginx's: the daemon's is
 * daemon_watchers_capped's); the daemon serves those 64, counted as A's
 * from X-Forwarded-For; nobody gets a reset or a 502, and B's requests
 * and A's /healthz are answered. */
#define NGX_WATCHERS 300
LM_TEST(nginx_watchers_do_not_starve_others)
{
	static int fds[NGX_WATCHERS];
	struct farm_nginx n;
	struct daemon d;
	struct resp r;
	char err[512], id[32], jid[64], path[160], got[2048], first_other[256] = "";
	int counts[4] = { 0 }; /* 200, 503, reset or closed, other */
	if (access("/usr/sbin/nginx", X_OK)) {
		LM_NOTE("no /usr/sbin/nginx (deploy/install-deps.sh installs nginx-light): skipped");
		return;
	}
	LM_CHECK(daemon_start(&d, "--trusted-proxy", "127.0.0.1", "--max-watchers-per-ip", "1000",
			      NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	LM_CHECK(farm_nginx_start(&n, d.port, d.port, 0, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 202, "POST the long job");
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	double t0 = now_s();
	for (int i = 0; i < NGX_WATCHERS; i++) {
		fds[i] = get_from(n.p.port, "127.0.0.2", path, NULL);
		LM_CHECK(fds[i] >= 0, "watcher %d: no connection to nginx", i);
	}
	for (int i = 0; i < NGX_WATCHERS; i++) {
		int st = reply_status(fds[i], 15, got, sizeof(got));
		int k = st == 200 ? 0 : st == 503 ? 1 : st == 0 ? 2 : 3;
		if (k >= 2 && !first_other[0])
			snprintf(first_other, sizeof(first_other), "%d: %.200s", st, got);
		counts[k]++;
		if (st != 200) {
			close(fds[i]);
			fds[i] = -1;
		}
	}
	double t_open = now_s() - t0;
	/* B, and A itself, while A's watchers are open */
	t0 = now_s();
	int hb = get_from(n.p.port, "127.0.0.3", "/healthz", NULL);
	int st_hb = hb >= 0 ? reply_status(hb, 10, got, sizeof(got)) : -2;
	double t_hb = now_s() - t0;
	if (hb >= 0)
		close(hb);
	int ha = get_from(n.p.port, "127.0.0.2", "/healthz", NULL);
	int st_ha = ha >= 0 ? reply_status(ha, 10, got, sizeof(got)) : -2;
	if (ha >= 0)
		close(ha);
	const char *job = "{" SMALL_RT "}";
	int fb = dial_from(n.p.port, "127.0.0.3");
	char req[512];
	int rn = snprintf(req, sizeof(req), "POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: "
			  "%zu\r\nConnection: close\r\n\r\n%s", strlen(job), job);
	t0 = now_s();
	int st_post = fb >= 0 && !send_all(fb, req, (size_t)rn) ? reply_status(fb, 10, got,
									    sizeof(got)) : -2;
	double t_post = now_s() - t0;
	if (fb >= 0)
		close(fb);
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	double served = metric(r.body, "lumatrix_http_connections_served{class=\"watcher\"}");
	resp_free(&r);
	for (int i = 0; i < NGX_WATCHERS; i++)
		if (fds[i] >= 0)
			close(fds[i]);
	LM_NOTE("through nginx, %d watchers from 127.0.0.2 in %.2f s: %d served (200), %d refused "
		"503, %d reset or closed, %d other; the daemon counts %g watchers; 127.0.0.3's "
		"/healthz %d in %.3f s, its job POST %d in %.3f s; 127.0.0.2's /healthz %d",
		NGX_WATCHERS, t_open, counts[0], counts[1], counts[2], counts[3], served, st_hb,
		t_hb, st_post, t_post, st_ha);
	LM_CHECK(counts[2] == 0 && counts[3] == 0, "%d watchers reset, %d answered otherwise (the "
		 "first: %s)", counts[2], counts[3], first_other);
	LM_CHECK(counts[0] == 64 && counts[1] == NGX_WATCHERS - 64,
		 "%d watchers served and %d refused (nginx limit_conn lumatrix_watch 64)", counts[0],
		 counts[1]);
	LM_CHECK(st_hb == 200 && st_ha == 200, "/healthz under 300 watchers: %d (B), %d (A)", st_hb,
		 st_ha);
	LM_CHECK(st_post == 202, "B's job POST under 300 watchers: %d", st_post);
	LM_CHECK(served == 64, "the daemon serves %g watchers, 64 came through", served);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r);
	resp_free(&r);
	(void)jid;
	farm_nginx_stop(&n);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}
