/* test_farm_ops.c -- the farm as an operator runs it: what /healthz says
 * when Redis refuses the password, wants one, is stopped or hangs, and
 * that SIGTERM still ends a node; deploy/farm-local.sh's whole farm over
 * HTTPS; the console's farm views in headless Chromium; a job's frames
 * archive and requeue.  Real redis-server, nginx and lumatrixd processes
 * (farm_fixture.h, farm_jobs.h). */
#include "farm_jobs.h"
#include "test.h"

#include <hiredis/hiredis.h>
#include <jansson.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

/* Seconds until pid exits after SIGTERM (-1: not within limit; then
 * SIGKILLed). */
static double term_seconds(struct proc *p, double limit)
{
	double t0 = now_s();
	kill(p->pid, SIGTERM);
	for (; now_s() - t0 < limit; usleep(10000))
		if (waitpid(p->pid, NULL, WNOHANG) == p->pid) {
			p->pid = 0;
			return now_s() - t0;
		}
	farm_proc_kill(p, SIGKILL);
	return -1;
}

/* /healthz of the node at port until its redis_error contains want
 * (1), or timeout (0); the body in body. */
static int healthz_says(int port, const char *want, double timeout, char *body, size_t n)
{
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(100000)) {
		struct resp r;
		if (http(port, "GET", "/healthz", NULL, 0, NULL, 5, &r))
			continue;
		snprintf(body, n, "%d %s", r.status, r.body);
		int ok = r.status == 503 && strstr(r.body, "\"redis\":\"down\"") && strstr(r.body, want);
		resp_free(&r);
		if (ok)
			return 1;
	}
	return 0;
}

static int count_in_file(const char *path, const char *needle)
{
	size_t n = 0;
	char err[256];
	char *s = lm_read_file(path, &n, err, sizeof(err));
	int c = 0;
	for (const char *p = s; p && (p = strstr(p, needle)); p++)
		c++;
	free(s);
	return c;
}

/* Start a node whose /healthz need not answer 200 (Redis is refusing). */
static int node_start_down(struct proc *p, const struct proc *redis, const char *role,
			   const char *name, const char *url, const char *pwfile)
{
	char path[1024], listen[64], log[512];
	p->port = lm_test_free_port();
	snprintf(path, sizeof(path), "%s/lumatrixd", lm_test_builddir());
	snprintf(listen, sizeof(listen), "127.0.0.1:%d", p->port);
	snprintf(log, sizeof(log), "%s/%s.log", lm_test_tmpdir(), name);
	const char *argv[16] = { path, "--listen", listen, "--redis", url, "--role", role,
				 "--render-threads", "1", "--threads", "1" };
	int n = 11;
	if (pwfile)
		argv[n++] = "--redis-password-file", argv[n++] = pwfile;
	argv[n] = NULL;
	(void)redis;
	p->pid = farm_spawn(log, argv);
	/* a minute at most: under load 20-24 a worker was not up after 10 s */
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(50000)) {
		struct resp r;
		if (http(p->port, "GET", "/healthz", NULL, 0, NULL, 2, &r) == 0) {
			resp_free(&r);
			return 0;
		}
		if (waitpid(p->pid, NULL, WNOHANG) == p->pid)
			return -1;
	}
	return -1;
}

/* Redis refusing the password, wanting one, stopped, and hung: every
 * node starts anyway, /healthz says "redis": "down" with Redis's own
 * words and 503, the log says it once, a submission's 503 says why, and
 * SIGTERM ends the node within 2 s whatever Redis does. */
LM_TEST(farm_redis_errors_explained)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 }, api2 = { 0 };
	char url[128], bad[512], body[2048], log[600];
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	snprintf(bad, sizeof(bad), "%s/wrong-password", lm_test_tmpdir());
	LM_CHECK(write_text(bad, "not-the-password\n") == 0, "password file");
	snprintf(url, sizeof(url), "redis://" REDIS_USER ":@127.0.0.1:%d", redis.port);
	LM_CHECK(node_start_down(&api, &redis, "api", "api-wrongpass", url, bad) == 0,
		 "the api node did not start with a wrong password");
	LM_CHECK(healthz_says(api.port, "WRONGPASS", 20, body, sizeof(body)),
		 "healthz with a wrong password: %s", body);
	LM_NOTE("wrong password: /healthz %s", body);
	LM_CHECK(node_start_down(&w, &redis, "worker", "w-wrongpass", url, bad) == 0,
		 "the worker did not start with a wrong password");
	LM_CHECK(healthz_says(w.port, "WRONGPASS", 20, body, sizeof(body)), "worker: %s", body);
	char pid[64];
	int st = farm_post_job_reply(api.port, "{" FARM_SMALL_AUTO "}", NULL, pid, sizeof(pid), body, sizeof(body));
	LM_CHECK(st == 503 && strstr(body, "WRONGPASS"), "POST with a wrong password: %d %s", st,
		 body);
	sleep(3); /* several reconnection attempts: logged once */
	snprintf(log, sizeof(log), "%s/api-wrongpass.log", lm_test_tmpdir());
	int downs = count_in_file(log, "redis down");
	LM_CHECK(downs == 1, "'redis down' logged %d times in %s", downs, log);
	LM_CHECK(count_in_file(log, "WRONGPASS") >= 1, "the log names no WRONGPASS");
	double t = term_seconds(&api, 10);
	LM_NOTE("SIGTERM with a wrong password: the api node exited after %.2f s", t);
	LM_CHECK(t >= 0 && t < 2, "api node: SIGTERM took %.2f s (-1: over 10 s)", t);
	t = term_seconds(&w, 10);
	LM_CHECK(t >= 0 && t < 2, "worker: SIGTERM took %.2f s (-1: over 10 s)", t);

	/* no password at all: NOAUTH */
	snprintf(url, sizeof(url), "redis://127.0.0.1:%d", redis.port);
	LM_CHECK(node_start_down(&api, &redis, "api", "api-noauth", url, NULL) == 0, "api noauth");
	LM_CHECK(healthz_says(api.port, "NOAUTH", 20, body, sizeof(body)), "noauth: %s", body);
	LM_NOTE("no password: /healthz %s", body);
	LM_CHECK(term_seconds(&api, 10) >= 0, "noauth api did not stop");

	/* the right password, then Redis hung (SIGSTOP) and stopped */
	LM_CHECK(farm_node_start(&api2, &redis, "lumatrixd", "api", "api-ok", NULL) == 0, "api ok");
	LM_CHECK(farm_node_start(&w, &redis, "lumatrixd", "worker", "w-ok", NULL) == 0, "worker ok");
	struct proc api3 = { 0 };
	LM_CHECK(farm_node_start(&api3, &redis, "lumatrixd", "api", "api-hung", NULL) == 0, "api 3");
	kill(redis.pid, SIGSTOP);
	sleep(1);
	t = term_seconds(&w, 10);
	LM_NOTE("SIGTERM with Redis hung (SIGSTOP): the worker exited after %.2f s", t);
	LM_CHECK(t >= 0 && t < 2, "worker with Redis hung: SIGTERM took %.2f s", t);
	t = term_seconds(&api3, 10);
	LM_NOTE("SIGTERM with Redis hung (SIGSTOP): the api node exited after %.2f s", t);
	LM_CHECK(t >= 0 && t < 2, "api node with Redis hung: SIGTERM took %.2f s", t);
	kill(redis.pid, SIGCONT);
	farm_proc_kill(&redis, SIGKILL);
	LM_CHECK(healthz_says(api2.port, "refused", 30, body, sizeof(body)), "stopped: %s", body);
	LM_NOTE("Redis stopped: /healthz %s", body);
	t = term_seconds(&api2, 10);
	LM_NOTE("SIGTERM with Redis stopped: the api node exited after %.2f s", t);
	LM_CHECK(t >= 0 && t < 2, "api with Redis stopped: SIGTERM took %.2f s", t);
}

/* The value of KEY=... in the env file at path (into buf), or "". */
static void env_value(const char *path, const char *key, char *buf, size_t n)
{
	size_t len = 0;
	char err[256];
	char *s = lm_read_file(path, &len, err, sizeof(err));
	buf[0] = 0;
	size_t kl = strlen(key);
	for (char *p = s; p && *p;) {
		char *nl = strchr(p, '\n');
		if (!strncmp(p, key, kl) && p[kl] == '=')
			snprintf(buf, n, "%.*s", (int)((nl ? nl : p + strlen(p)) - p - kl - 1), p + kl + 1);
		p = nl ? nl + 1 : p + strlen(p);
	}
	free(s);
}

/* cmd's stdout (cut to n - 1 bytes) into out; its exit status, or -1. */
static int run_out(const char *cmd, char *out, size_t n)
{
	FILE *pf = popen(cmd, "r");
	size_t got = pf ? fread(out, 1, n - 1, pf) : 0;
	out[got] = 0;
	return pf ? pclose(pf) : -1;
}

/* Workers listed idle or rendering in lumatrix workers' out, after the
 * header. */
static int worker_lines(const char *out)
{
	int lines = 0;
	for (const char *p = strchr(out, '\n'); p && p[1]; p = strchr(p + 1, '\n')) {
		const char *nl = strchr(p + 1, '\n');
		size_t ll = nl ? (size_t)(nl - p) : strlen(p);
		char line[512];
		snprintf(line, sizeof(line), "%.*s", (int)(ll < sizeof(line) ? ll : sizeof(line) - 1), p);
		if (strstr(line, " idle ") || strstr(line, " rendering "))
			lines++;
	}
	return lines;
}

/* script (deploy/farm-local.sh) started on dir with its output in log,
 * up to 5 bases tried (a taken port ends it early): farm->pid set once
 * env (farm.env) appears, which it does once everything answers, else 0.
 * Returns the last base port tried. */
static int farm_local_start(struct proc *farm, const char *script, char *dir, const char *env,
			    const char *log)
{
	int base = 0;
	for (int attempt = 0; attempt < 5 && !farm->pid; attempt++) {
		base = 20000 + (int)((unsigned)getpid() * 7919u + (unsigned)attempt * 104729u) % 40000;
		char ports[16], bd[1024];
		snprintf(ports, sizeof(ports), "%d", base);
		snprintf(bd, sizeof(bd), "%s", lm_test_builddir());
		const char *argv[] = { "bash", script, "--port", ports, "--dir", dir, "--build", bd,
				       NULL };
		farm->pid = farm_spawn(log, argv);
		/* farm.env appears once everything answers */
		int ready = 0;
		for (double t0 = now_s(); now_s() - t0 < 90 && !ready; usleep(100000)) {
			ready = access(env, R_OK) == 0;
			if (waitpid(farm->pid, NULL, WNOHANG) == farm->pid) {
				farm->pid = 0; /* a taken port: another base */
				break;
			}
		}
		if (farm->pid && !ready)
			farm_proc_kill(farm, SIGINT);
	}
	return base;
}

/* deploy/farm-local.sh: the whole farm in one command (the committed
 * Redis and nginx configs, an api node, two workers, a self-signed
 * certificate, generated tokens); `lumatrix submit` renders through
 * nginx over HTTPS with --cacert (and is refused the certificate
 * without it), `lumatrix workers` lists both workers, and SIGINT (Ctrl-C)
 * stops every process. */
LM_TEST(farm_local_script_https_submit)
{
	if (access("/usr/sbin/nginx", X_OK)) {
		LM_NOTE("no /usr/sbin/nginx (deploy/install-deps.sh installs nginx-light): skipped");
		return;
	}
	char dir[] = "/tmp/lm-farm-local.XXXXXX", env[256], cmd[4096], log[512], script[1024];
	LM_CHECK(mkdtemp(dir), "mkdtemp");
	snprintf(env, sizeof(env), "%s/farm.env", dir);
	snprintf(log, sizeof(log), "%s/farm-local.out", lm_test_tmpdir());
	snprintf(script, sizeof(script), "%s/deploy/farm-local.sh", lm_test_srcdir());
	struct proc farm = { 0 };
	int base = farm_local_start(&farm, script, dir, env, log);
	LM_CHECK(farm.pid, "deploy/farm-local.sh did not come up (see %s)", log);
	char token[128], cacert[512], server[128], out[8192] = "";
	env_value(env, "LUMATRIX_TOKEN", token, sizeof(token));
	env_value(env, "LUMATRIX_CACERT", cacert, sizeof(cacert));
	env_value(env, "LUMATRIX_SERVER", server, sizeof(server));
	LM_CHECK(token[0] && cacert[0] && !strncmp(server, "https://", 8), "farm.env: %s %s %s",
		 token, cacert, server);
	/* the printed summary names the URL and the token */
	size_t n = 0;
	char err[256];
	char *printed = lm_read_file(log, &n, err, sizeof(err));
	LM_CHECK(printed && strstr(printed, server) && strstr(printed, token),
		 "farm-local.sh did not print the URL and token: %s", printed ? printed : err);
	free(printed);
	snprintf(cmd, sizeof(cmd),
		 "LUMATRIX_TOKEN=%s %s/lumatrix submit --server %s --cacert %s cornell --method mrcs "
		 "--width 32 --height 32 --vpls 1000 --rows 30 --columns 60 --quiet -o %s/out.png "
		 "2>&1",
		 token, lm_test_builddir(), server, cacert, dir);
	int rc = run_out(cmd, out, sizeof(out));
	snprintf(cmd, sizeof(cmd), "%s/out.png", dir);
	struct resp fake = { 0 };
	fake.body = lm_read_file(cmd, &fake.len, err, sizeof(err));
	int png = fake.body && is_png(&fake);
	free(fake.body);
	LM_CHECK(rc == 0 && png, "lumatrix submit through nginx (HTTPS): %d, png %d: %s", rc, png,
		 out);
	/* without --cacert: the self-signed certificate is refused */
	snprintf(cmd, sizeof(cmd),
		 "LUMATRIX_TOKEN=%s %s/lumatrix jobs --server %s 2>&1", token, lm_test_builddir(),
		 server);
	rc = run_out(cmd, out, sizeof(out));
	LM_CHECK(rc != 0 && strstr(out, "certificate"), "no --cacert: %d %s", rc, out);
	snprintf(cmd, sizeof(cmd),
		 "LUMATRIX_TOKEN=%s %s/lumatrix workers --server %s --cacert %s 2>&1", token,
		 lm_test_builddir(), server, cacert);
	rc = run_out(cmd, out, sizeof(out));
	int lines = worker_lines(out);
	LM_CHECK(rc == 0 && lines == 2, "lumatrix workers through nginx: %d (%d workers) %s", rc,
		 lines, out);
	LM_NOTE("lumatrix workers through the local farm's nginx:\n%s", out);
	/* Ctrl-C stops everything: nothing answers on the api node's port */
	double t0 = now_s();
	kill(farm.pid, SIGINT);
	int status = 0;
	int exited = 0;
	while (!(exited = waitpid(farm.pid, &status, WNOHANG) == farm.pid) && now_s() - t0 < 30)
		usleep(50000);
	if (!exited) /* its processes die with it (setpriv --pdeathsig) */
		farm_proc_kill(&farm, SIGKILL);
	farm.pid = 0;
	LM_CHECK(exited, "farm-local.sh did not exit within 30 s of SIGINT");
	struct resp r;
	int gone = http(base + 2, "GET", "/healthz", NULL, 0, NULL, 2, &r) != 0;
	if (!gone)
		resp_free(&r);
	LM_CHECK(gone, "the api node still answers after Ctrl-C");
	LM_NOTE("Ctrl-C stopped the local farm in %.2f s", now_s() - t0);
	snprintf(cmd, sizeof(cmd), "rm -rf %s", dir);
	LM_CHECK(system(cmd) == 0, "rm %s", dir);
}

/* The console's farm views in headless Chromium (tests/browser/farm.js)
 * against Redis, an api node behind --token-file and two workers: the
 * token form (missing, refused, dismissed), jobs with worker, owner,
 * submitted and deliveries, the Workers page, a job's event log.
 * Screenshots in the test's scratch folder. */
LM_TEST(farm_console_views)
{
	char cmd[4096], tokens[512];
	snprintf(cmd, sizeof(cmd), "%s/tests/browser/node_modules/playwright-core", lm_test_srcdir());
	if (access("/usr/bin/chromium", X_OK) || access(cmd, R_OK)) {
		LM_NOTE("no chromium or playwright-core (npm ci --prefix tests/browser): skipped");
		return;
	}
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\n") == 0, "token file");
	const char *more[] = { "--token-file", tokens, NULL };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", more) == 0, "api");
	LM_CHECK(farm_node_start(&w[0], &redis, "lumatrixd", "worker", "w0", NULL) == 0, "w0");
	LM_CHECK(farm_node_start(&w[1], &redis, "lumatrixd", "worker", "w1", NULL) == 0, "w1");
	snprintf(cmd, sizeof(cmd), "node %s/tests/browser/farm.js http://127.0.0.1:%d/ %s %s >&2",
		 lm_test_srcdir(), api.port, TOK_ALICE, lm_test_tmpdir());
	int rc = system(cmd);
	LM_CHECK(rc == 0, "tests/browser/farm.js failed (exit %d; screenshots in %s)", rc,
		 lm_test_tmpdir());
	LM_NOTE("screenshots: %s/{token-form,token-refused,token-missing,farm-jobs-running,farm-jobs,"
		"farm-workers,farm-job,farm-frames}.png", lm_test_tmpdir());
	for (int i = 0; i < 2; i++)
		farm_proc_kill(&w[i], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* The daemon's bytes at path (the caller frees), or NULL. */
static char *get_bytes(int port, const char *path, size_t *len, int *status)
{
	struct resp r;
	if (http(port, "GET", path, NULL, 0, NULL, 20, &r))
		return NULL;
	*status = r.status;
	*len = r.len;
	char *b = malloc(r.len + 1);
	if (b)
		memcpy(b, r.body, r.len + 1);
	resp_free(&r);
	return b;
}

/* Job id's frames.tar at port: ustar entries, the EXR and PNG of its 3
 * frames, each byte for byte frames/N/image.*. */
static void check_frames_tar(int port, const char *id)
{
	char path[160];
	size_t len = 0;
	int st = 0;
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames.tar", id);
	char *tar = get_bytes(port, path, &len, &st);
	LM_CHECK(tar && st == 200 && len % 512 == 0 && len >= 1024, "frames.tar: %d, %zu bytes", st,
		 len);
	int entries = 0, same = 0;
	for (size_t off = 0; off + 512 <= len && tar[off];) {
		char name[101], size[13];
		snprintf(name, sizeof(name), "%.100s", tar + off);
		snprintf(size, sizeof(size), "%.12s", tar + off + 124);
		size_t n = strtoull(size, NULL, 8);
		LM_CHECK(!memcmp(tar + off + 257, "ustar", 5), "entry %s: no ustar magic", name);
		int frame = -1;
		char ext[8] = "";
		const char *base = strrchr(name, '/');
		LM_CHECK(base && sscanf(base, "/frame_%d.%3s", &frame, ext) == 2, "entry name %s", name);
		char fpath[200];
		snprintf(fpath, sizeof(fpath), "/v1/jobs/%s/frames/%d/image.%s", id, frame, ext);
		size_t fl = 0;
		int fs = 0;
		char *fb = get_bytes(port, fpath, &fl, &fs);
		same += fb && fs == 200 && fl == n && off + 512 + n <= len &&
			!memcmp(fb, tar + off + 512, n);
		free(fb);
		entries++;
		off += 512 + (n + 511) / 512 * 512;
	}
	free(tar);
	LM_CHECK(entries == 6 && same == 6, "frames.tar: %d entries, %d equal to the frames' images",
		 entries, same);
	LM_NOTE("frames.tar: %d entries (3 frames, EXR and PNG), each byte for byte the frame's", entries);
}

/* Without a farm: GET /v1/jobs/ID/frames.tar holds every finished frame's
 * EXR and PNG (ustar, each byte for byte frames/N/image.*); POST
 * /v1/jobs/ID/requeue runs a finished job again as it ran (a new job,
 * the same EXR) and refuses a running one with 409. */
LM_TEST(daemon_frames_archive_and_requeue)
{
	struct daemon d;
	char id[64], id2[64], state[32], path[160], body[1024];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon");
	LM_CHECK(post_job(&d, "{\"scene\":\"anim\",\"width\":32,\"height\":24,\"rows\":20,"
			  "\"columns\":40,\"vpls\":500,\"method\":\"mrcs\",\"visibility\":\"raytrace\","
			  "\"frame_start\":1,\"frame_end\":3}",
			  id, sizeof(id)) == 202,
		 "POST frames job");
	wait_job(&d, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "frames job %s", state);
	check_frames_tar(d.port, id);
	if (lm_test_failed)
		return;
	size_t len = 0;
	int st = 0;
	/* a one-image job: not a frames job */
	LM_CHECK(post_job(&d, "{" FARM_SMALL_AUTO ",\"seed\":5}", id2, sizeof(id2)) == 202, "POST");
	wait_job(&d, id2, 60, state, sizeof(state));
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames.tar", id2);
	char *none = get_bytes(d.port, path, &len, &st);
	LM_CHECK(st == 404 && none && strstr(none, "not a frames job"), "frames.tar of a one-image "
		 "job: %d %s", st, none ? none : "");
	free(none);
	/* requeue: the same job again, the same EXR */
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s/requeue", id2);
	LM_CHECK(http(d.port, "POST", path, NULL, 0, NULL, 10, &r) == 0, "POST requeue");
	snprintf(body, sizeof(body), "%s", r.body);
	st = r.status;
	resp_free(&r);
	const char *p = strstr(body, "\"id\":\"");
	char id3[64] = "";
	if (p)
		snprintf(id3, sizeof(id3), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	LM_CHECK(st == 202 && id3[0] && strcmp(id3, id2) && strstr(body, "requeue of"),
		 "requeue: %d %s", st, body);
	wait_job(&d, id3, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "requeued job %s", state);
	char pa[128], pb[128];
	snprintf(pa, sizeof(pa), "/v1/jobs/%s/image.exr", id2);
	snprintf(pb, sizeof(pb), "/v1/jobs/%s/image.exr", id3);
	size_t la = 0, lb = 0;
	int sa = 0, sb = 0;
	char *ea = get_bytes(d.port, pa, &la, &sa), *eb = get_bytes(d.port, pb, &lb, &sb);
	LM_CHECK(ea && eb && sa == 200 && sb == 200 && la == lb && !memcmp(ea, eb, la),
		 "the requeued job's EXR differs (%zu and %zu bytes)", la, lb);
	free(ea);
	free(eb);
	/* a running job: 409 */
	char slow[64];
	LM_CHECK(post_job(&d, FARM_SLOW, slow, sizeof(slow)) == 202, "POST slow");
	snprintf(path, sizeof(path), "/v1/jobs/%s/requeue", slow);
	LM_CHECK(http(d.port, "POST", path, NULL, 0, NULL, 10, &r) == 0, "POST requeue running");
	st = r.status;
	snprintf(body, sizeof(body), "%s", r.body);
	resp_free(&r);
	LM_CHECK(st == 409 && strstr(body, "cancel it first"), "requeue of a running job: %d %s", st,
		 body);
	daemon_stop(&d, 10);
}
