/* main.c -- `lumatrixd`, the render service: options, signals, logs,
 * start-up and graceful shutdown.
 *
 *   lumatrixd [--listen 127.0.0.1:8080] [--render-threads N] [--job-threads N]
 *             [--encode-threads N]
 *             [--max-queued N] [--memory-budget BYTES[k|M|G]]
 *             [--retention SECONDS] [--result-budget BYTES[k|M|G]]
 *             [--gl auto|egl|osmesa]
 *             [--scene-dir DIR] [--web-dir DIR] [--max-upload BYTES]
 *             [--threads N] [--log-level debug|info|warn|error]
 *             [--http-threads N] [--max-connections N]
 *             [--max-connections-per-ip N] [--header-timeout SECONDS]
 *             [--redis URL [--role api|worker|all] [--claim-after SECONDS]
 *              [--max-deliveries N]]
 *
 * With --redis the node is part of a farm (farm.h): an api node queues
 * jobs into the Redis stream and serves every job from Redis; a worker
 * node takes them from the stream and renders them; all does both.
 * Without it nothing changes: one process, the in-process queue.
 *
 * Threads: main blocks SIGTERM/SIGINT/SIGPIPE before starting anything, so
 * every thread inherits the mask, and then waits for a signal with
 * sigtimedwait, reaping expired jobs once a second.  Shutdown on SIGTERM:
 * refuse new jobs, close the queue, report every still-queued job
 * cancelled, ask running jobs to stop (they end within one batch of
 * columns), join the render threads, then stop HTTP (streams end once
 * their job has ended).  The daemon writes no files, so nothing can be
 * left half-written.  Only main reads the environment (none so far).
 * At start it raises its descriptor limit to the hard limit: every
 * connection is one, and --max-connections counts twice (the gate's and
 * MHD's).
 */
#include "farm.h"
#include "gl.h"
#include "http.h"
#include "auth.h"
#include "jobs.h"
#include "log.h"
#include "queue.h"
#include "render_worker.h"
#include "scenes.h"
#include "util.h"

#include <errno.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#ifndef LM_SRCDIR
#define LM_SRCDIR "."
#endif

struct options {
	char host[64];
	int port;
	int render_threads, cpu_threads, job_threads, encode_threads;
	size_t max_queued, memory_budget, max_upload, result_budget;
	int http_threads;
	size_t max_connections, max_per_ip;
	double header_timeout;
	double retention;
	int gl_api;
	const char *scene_dir, *web_dir;
	int log_level;
	const char *redis;          /* NULL: embedded */
	struct lmd_redis_url redis_url;
	int role_api, role_worker;
	double claim_after;
	int max_deliveries;
	const char *token_file;     /* NULL: no access control */
	int insecure;               /* serve a public address without tokens */
	char metrics_host[64];      /* "": /metrics only on --listen, with a token */
	int metrics_port;
	const char *redis_password_file;
};

static pthread_t main_thread;

/* /metrics of a farm node: what farm.h writes. */
struct farm_ctx {
	const struct lmd_redis_url *url;
	struct lmd_farm_worker *worker;
};
static void farm_metrics(void *ud, FILE *f)
{
	struct farm_ctx *c = ud;
	lmd_farm_write_metrics(c->url, c->worker, f);
}

static void forward_signal(int sig)
{
	pthread_kill(main_thread, sig); /* async-signal-safe in glibc */
}

static void usage(FILE *f)
{
	fprintf(f,
		"usage: lumatrixd [options]\n"
		"  --listen HOST:PORT     address to serve on (default 127.0.0.1:8080)\n"
		"  --render-threads N     render contexts (GL), each lent to one job at a time (default 1)\n"
		"  --job-threads N        jobs run at once; a job gives its context back while it\n"
		"                         clusters (default: render threads + 1)\n"
		"  --encode-threads N     threads encoding progressive PNG/EXR (default 1)\n"
		"  --threads N            CPU threads per render (default: all cores)\n"
		"  --max-queued N         queued jobs before 429 (default 64)\n"
		"  --memory-budget B      resident scene memory, bytes, k/M/G suffix (default 2G)\n"
		"  --retention SECONDS    how long finished jobs stay listed (default 3600)\n"
		"  --result-budget B      bytes of job images kept (oldest finished dropped first); a job\n"
		"                         needing more while it runs is refused 507 (default: 1/4 of RAM)\n"
		"  --max-upload B         largest .glb upload (default 64M)\n"
		"  --gl auto|egl|osmesa   GL platform (default auto)\n"
		"  --scene-dir DIR        built-in scene folder (default: the build's)\n"
		"  --web-dir DIR          folder holding index.html (default: the source's server/web)\n"
		"  --log-level debug|info|warn|error  (default info)\n"
		"  --http-threads N       HTTP threads, each serving many connections (default 4)\n"
		"  --max-connections N    connections sending headers, and connections served (default 4096 each)\n"
		"  --max-connections-per-ip N  of those, from one client address (default 256 each)\n"
		"  --header-timeout S     seconds a request's line and headers may take (default 10)\n"
		"  --redis URL            join a farm: redis://[user:password@]host:port[/db] or a socket path\n"
		"  --role api|worker|all  with --redis: serve the API, render, or both (default all)\n"
		"  --claim-after S        with --redis: a silent worker's job is taken over after S (default 30)\n"
		"  --max-deliveries N     with --redis: a job delivered more often ends failed (default 3)\n"
		"  --redis-password-file F  with --redis: the Redis password (first line of F), kept off\n"
		"                         the command line\n"
		"  --token-file F         clients and their tokens, lines NAME submit|read TOKEN; requests\n"
		"                         need Authorization: Bearer TOKEN (all but /healthz and the page)\n"
		"  --metrics-listen HOST:PORT  also serve /healthz and /metrics here, without a token\n"
		"  --insecure             allow a non-loopback --listen without --token-file\n");
}

static int parse_size(const char *s, size_t *out)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (errno || end == s || v < 0)
		return -1;
	if (*end == 'k' || *end == 'K')
		v *= 1024, end++;
	else if (*end == 'M' || *end == 'm')
		v *= 1024 * 1024, end++;
	else if (*end == 'G' || *end == 'g')
		v *= 1024.0 * 1024 * 1024, end++;
	if (*end)
		return -1;
	*out = (size_t)v;
	return 0;
}

static int parse_int(const char *s, long lo, long hi, long *out)
{
	char *end;
	errno = 0;
	long v = strtol(s, &end, 10);
	if (errno || end == s || *end || v < lo || v > hi)
		return -1;
	*out = v;
	return 0;
}

static int parse_options(int argc, char **argv, struct options *o)
{
	*o = (struct options){ .host = "127.0.0.1", .port = 8080, .render_threads = 1,
			       .max_queued = 64, .memory_budget = (size_t)2 << 30,
			       .max_upload = 64u << 20, .retention = 3600,
			       .gl_api = LM_GL_AUTO, .log_level = LMD_LOG_INFO,
			       .role_api = 1, .role_worker = 1, .claim_after = 30,
			       .max_deliveries = 3 };
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		long n;
		if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
			usage(stdout);
			exit(0);
		}
		if (!strcmp(a, "--insecure")) {
			o->insecure = 1;
			continue;
		}
		if (!v) {
			fprintf(stderr, "lumatrixd: %s needs a value (lumatrixd --help)\n", a);
			return -1;
		}
		i++;
		if (!strcmp(a, "--listen")) {
			const char *colon = strrchr(v, ':');
			if (!colon || colon == v || (size_t)(colon - v) >= sizeof(o->host) ||
			    parse_int(colon + 1, 0, 65535, &n)) {
				fprintf(stderr, "lumatrixd: --listen: expected HOST:PORT, got '%s'\n", v);
				return -1;
			}
			memcpy(o->host, v, (size_t)(colon - v));
			o->host[colon - v] = 0;
			o->port = (int)n;
		} else if (!strcmp(a, "--render-threads") || !strcmp(a, "--threads")) {
			if (parse_int(v, a[2] == 'r' ? 1 : 0, 64, &n)) {
				fprintf(stderr, "lumatrixd: %s: expected 1..64, got '%s'\n", a, v);
				return -1;
			}
			*(a[2] == 'r' ? &o->render_threads : &o->cpu_threads) = (int)n;
		} else if (!strcmp(a, "--job-threads") || !strcmp(a, "--encode-threads")) {
			if (parse_int(v, 1, 64, &n)) {
				fprintf(stderr, "lumatrixd: %s: expected 1..64, got '%s'\n", a, v);
				return -1;
			}
			*(a[2] == 'j' ? &o->job_threads : &o->encode_threads) = (int)n;
		} else if (!strcmp(a, "--max-queued")) {
			if (parse_int(v, 1, 1000000, &n)) {
				fprintf(stderr, "lumatrixd: --max-queued: expected 1..1000000, got '%s'\n", v);
				return -1;
			}
			o->max_queued = (size_t)n;
		} else if (!strcmp(a, "--result-budget")) {
			if (parse_size(v, &o->result_budget) || !o->result_budget) {
				fprintf(stderr, "lumatrixd: --result-budget: expected bytes (k, M, G suffix), got '%s'\n", v);
				return -1;
			}
		} else if (!strcmp(a, "--memory-budget") || !strcmp(a, "--max-upload")) {
			if (parse_size(v, a[2] == 'm' && a[3] == 'e' ? &o->memory_budget
								     : &o->max_upload)) {
				fprintf(stderr, "lumatrixd: %s: expected bytes (k, M, G suffix), got '%s'\n", a, v);
				return -1;
			}
		} else if (!strcmp(a, "--http-threads")) {
			if (parse_int(v, 1, 256, &n)) {
				fprintf(stderr, "lumatrixd: --http-threads: expected 1..256, got '%s'\n", v);
				return -1;
			}
			o->http_threads = (int)n;
		} else if (!strcmp(a, "--max-connections") ||
			   !strcmp(a, "--max-connections-per-ip")) {
			if (parse_int(v, 1, 1000000, &n)) {
				fprintf(stderr, "lumatrixd: %s: expected 1..1000000, got '%s'\n", a, v);
				return -1;
			}
			*(strlen(a) > 17 ? &o->max_per_ip : &o->max_connections) = (size_t)n;
		} else if (!strcmp(a, "--header-timeout")) {
			char *end;
			o->header_timeout = strtod(v, &end);
			if (end == v || *end || !(o->header_timeout > 0) || o->header_timeout > 3600) {
				fprintf(stderr, "lumatrixd: --header-timeout: expected seconds in (0, 3600], got '%s'\n", v);
				return -1;
			}
		} else if (!strcmp(a, "--retention")) {
			char *end;
			o->retention = strtod(v, &end);
			if (end == v || *end || !(o->retention >= 0)) {
				fprintf(stderr, "lumatrixd: --retention: expected seconds, got '%s'\n", v);
				return -1;
			}
		} else if (!strcmp(a, "--gl")) {
			o->gl_api = lm_gl_api_parse(v);
			if (o->gl_api < 0) {
				fprintf(stderr, "lumatrixd: --gl: expected auto, egl or osmesa, got '%s'\n", v);
				return -1;
			}
		} else if (!strcmp(a, "--redis")) {
			char err[512];
			if (lmd_redis_url_parse(v, &o->redis_url, err, sizeof(err))) {
				fprintf(stderr, "lumatrixd: --redis: %s\n", err);
				return -1;
			}
			o->redis = v;
		} else if (!strcmp(a, "--role")) {
			o->role_api = !strcmp(v, "api") || !strcmp(v, "all");
			o->role_worker = !strcmp(v, "worker") || !strcmp(v, "all");
			if (!o->role_api && !o->role_worker) {
				fprintf(stderr, "lumatrixd: --role: expected api, worker or all, got '%s'\n", v);
				return -1;
			}
		} else if (!strcmp(a, "--claim-after")) {
			char *end;
			o->claim_after = strtod(v, &end);
			if (end == v || *end || !(o->claim_after > 0) || o->claim_after > 86400) {
				fprintf(stderr, "lumatrixd: --claim-after: expected seconds in (0, 86400], got '%s'\n", v);
				return -1;
			}
		} else if (!strcmp(a, "--max-deliveries")) {
			if (parse_int(v, 1, 1000, &n)) {
				fprintf(stderr, "lumatrixd: --max-deliveries: expected 1..1000, got '%s'\n", v);
				return -1;
			}
			o->max_deliveries = (int)n;
		} else if (!strcmp(a, "--token-file")) {
			o->token_file = v;
		} else if (!strcmp(a, "--redis-password-file")) {
			o->redis_password_file = v;
		} else if (!strcmp(a, "--metrics-listen")) {
			const char *colon = strrchr(v, ':');
			if (!colon || colon == v || (size_t)(colon - v) >= sizeof(o->metrics_host) ||
			    parse_int(colon + 1, 1, 65535, &n)) {
				fprintf(stderr, "lumatrixd: --metrics-listen: expected HOST:PORT, got '%s'\n", v);
				return -1;
			}
			memcpy(o->metrics_host, v, (size_t)(colon - v));
			o->metrics_host[colon - v] = 0;
			o->metrics_port = (int)n;
		} else if (!strcmp(a, "--scene-dir")) {
			o->scene_dir = v;
		} else if (!strcmp(a, "--web-dir")) {
			o->web_dir = v;
		} else if (!strcmp(a, "--log-level")) {
			static const char *const lv[] = { "debug", "info", "warn", "error" };
			o->log_level = -1;
			for (int k = 0; k < 4; k++)
				if (!strcmp(v, lv[k]))
					o->log_level = k;
			if (o->log_level < 0) {
				fprintf(stderr, "lumatrixd: --log-level: expected debug, info, warn or error\n");
				return -1;
			}
		} else {
			fprintf(stderr, "lumatrixd: unknown option '%s' (lumatrixd --help)\n", a);
			return -1;
		}
	}
	if (o->redis_password_file) {
		char err[512];
		size_t len;
		char *pw = lm_read_file(o->redis_password_file, &len, err, sizeof(err));
		if (!pw) {
			fprintf(stderr, "lumatrixd: --redis-password-file: %s\n", err);
			return -1;
		}
		pw[strcspn(pw, "\r\n")] = 0;
		if (!pw[0] || strlen(pw) >= sizeof(o->redis_url.password)) {
			fprintf(stderr, "lumatrixd: --redis-password-file: %s: expected a password of "
				"1..%zu characters on its first line\n", o->redis_password_file,
				sizeof(o->redis_url.password) - 1);
			free(pw);
			return -1;
		}
		snprintf(o->redis_url.password, sizeof(o->redis_url.password), "%s", pw);
		memset(pw, 0, len);
		free(pw);
	}
	/* Anyone who can reach a public address could submit jobs and read
	 * every image: that takes tokens, or saying --insecure. */
	int loopback = !strncmp(o->host, "127.", 4) || !strcmp(o->host, "localhost");
	if (!loopback && !o->token_file && !o->insecure) {
		fprintf(stderr, "lumatrixd: --listen %s is not a loopback address and there is no "
			"--token-file: anyone who reaches it could submit jobs and read images; give "
			"--token-file FILE, or --insecure to serve it open anyway\n", o->host);
		return -1;
	}
	return 0;
}

int main(int argc, char **argv)
{
	struct options o;
	struct lmd_queue queue = { 0 }, wqueue = { 0 }; /* wqueue: a farm worker's own */
	struct lmd_scenes *scenes = NULL;
	struct lmd_jobs *jobs = NULL, *wjobs = NULL;    /* wjobs: a farm worker's own */
	struct lmd_farm_worker *farm = NULL;
	struct lmd_workers *workers = NULL;
	struct lmd_http *http = NULL, *mhttp = NULL; /* mhttp: --metrics-listen */
	struct lmd_auth *auth = NULL;
	char *index_html = NULL, path[2048], err[1024];
	size_t index_len = 0;
	sigset_t sigs;
	int rc = 1;

	if (parse_options(argc, argv, &o))
		return 2;
	lmd_log_set_level(o.log_level);
	if (o.token_file && !(auth = lmd_auth_load(o.token_file, err, sizeof(err)))) {
		fprintf(stderr, "lumatrixd: --token-file: %s\n", err);
		return 2;
	}
	struct rlimit nofile;
	if (getrlimit(RLIMIT_NOFILE, &nofile) == 0 && nofile.rlim_cur < nofile.rlim_max) {
		nofile.rlim_cur = nofile.rlim_max;
		if (setrlimit(RLIMIT_NOFILE, &nofile))
			lmd_log(LMD_LOG_WARN, "cannot raise the descriptor limit", "error=\"%s\"",
				strerror(errno));
	}

	sigemptyset(&sigs);
	sigaddset(&sigs, SIGTERM);
	sigaddset(&sigs, SIGINT);
	sigaddset(&sigs, SIGPIPE);
	pthread_sigmask(SIG_BLOCK, &sigs, NULL);
	/* Some library threads (TBB's, under Embree) run with every signal
	 * unblocked, so a SIGTERM arriving while main is not in sigtimedwait
	 * (during shutdown, say) went to one of them and killed the process
	 * at once.  Any thread that catches one passes it to main, where it
	 * stays blocked until sigtimedwait takes it. */
	main_thread = pthread_self();
	struct sigaction fwd = { .sa_handler = forward_signal };
	sigemptyset(&fwd.sa_mask);
	sigaction(SIGTERM, &fwd, NULL);
	sigaction(SIGINT, &fwd, NULL);

	snprintf(path, sizeof(path), "%s/index.html",
		 o.web_dir ? o.web_dir : LM_SRCDIR "/server/web");
	index_html = lm_read_file(path, &index_len, err, sizeof(err));
	if (!index_html) {
		lmd_log(LMD_LOG_WARN, "no web page", "path=%s error=\"%s\"", path, err);
		index_html = strdup("<!doctype html><title>lumatrixd</title><p>The web page was not found; the API is under /v1.\n");
		index_len = strlen(index_html);
	}
	jobs = lmd_jobs_create(o.retention);
	if (!o.result_budget) { /* a quarter of the machine's memory */
		long pages = sysconf(_SC_PHYS_PAGES), psize = sysconf(_SC_PAGESIZE);
		o.result_budget = pages > 0 && psize > 0 ? (size_t)pages * (size_t)psize / 4
							 : (size_t)2 << 30;
	}
	if (jobs)
		lmd_jobs_set_result_budget(jobs, o.result_budget);
	struct lmd_scenes_config sc = { .libdir = o.scene_dir, .memory_budget = o.memory_budget,
					.id_prefix = jobs ? lmd_jobs_id_prefix(jobs) : NULL };
	scenes = lmd_scenes_create(&sc);
	if (!scenes || !jobs || (!o.redis && lmd_queue_local_init(&queue, o.max_queued))) {
		lmd_log(LMD_LOG_ERROR, "out of memory", NULL);
		goto out;
	}
	if (o.redis && o.role_api &&
	    lmd_queue_redis_init(&queue, &o.redis_url, jobs, err, sizeof(err))) {
		lmd_log(LMD_LOG_ERROR, "cannot join the farm", "redis=%s:%d error=\"%s\"", o.redis_url.host, o.redis_url.port, err);
		goto out;
	}
	if (o.redis && o.role_worker &&
	    (!(wjobs = lmd_jobs_create(o.retention)) || lmd_queue_local_init(&wqueue, 1))) {
		lmd_log(LMD_LOG_ERROR, "out of memory", NULL);
		goto out;
	}
	if (!o.redis || o.role_worker) {
		struct lmd_workers_config wc = { .threads = o.render_threads,
						 .job_threads = o.job_threads,
						 .encode_threads = o.encode_threads,
						 .gl_api = o.gl_api, .cpu_threads = o.cpu_threads,
						 .queue = o.redis ? &wqueue : &queue,
						 .scenes = scenes };
		workers = lmd_workers_start(&wc, err, sizeof(err));
		if (!workers) {
			lmd_log(LMD_LOG_ERROR, "cannot start render threads", "error=\"%s\"", err);
			goto out;
		}
	}
	if (o.redis && o.role_worker) {
		struct lmd_farm_worker_config fc = { .url = &o.redis_url, .jobs = wjobs,
						     .queue = &wqueue, .scenes = scenes,
						     .claim_after = o.claim_after,
						     .max_deliveries = o.max_deliveries,
						     .retention = o.retention };
		farm = lmd_farm_worker_start(&fc, err, sizeof(err));
		if (!farm) {
			lmd_log(LMD_LOG_ERROR, "cannot join the farm", "redis=%s:%d error=\"%s\"",
				o.redis_url.host, o.redis_url.port, err);
			goto stop_workers;
		}
	}
	/* a worker-only node serves its own table (healthz, metrics, its job) */
	int own = o.redis && !o.role_api;
	struct lmd_http_config hc = { .host = o.host, .port = o.port,
				      .max_upload = o.max_upload, .index_html = index_html,
				      .index_len = index_len,
				      .web_dir = o.web_dir ? o.web_dir : LM_SRCDIR "/server/web",
				      .jobs = own ? wjobs : jobs, .queue = own ? &wqueue : &queue,
				      .scenes = scenes, .workers = workers,
				      .threads = o.http_threads,
				      .max_connections = o.max_connections,
				      .max_per_ip = o.max_per_ip,
				      .header_timeout = o.header_timeout };
	struct farm_ctx fctx = { .url = &o.redis_url, .worker = farm };
	if (o.redis) {
		hc.farm_up = lmd_farm_up;
		hc.farm_metrics = farm_metrics;
		hc.farm_ud = &fctx;
	}
	hc.auth = auth;
	http = lmd_http_start(&hc, err, sizeof(err));
	if (!http) {
		lmd_log(LMD_LOG_ERROR, "cannot start HTTP", "error=\"%s\"", err);
		goto stop_workers;
	}
	if (o.metrics_port) {
		struct lmd_http_config mc = hc;
		mc.host = o.metrics_host;
		mc.port = o.metrics_port;
		mc.threads = 1;
		mc.auth = NULL;
		mc.metrics_only = 1;
		if (!(mhttp = lmd_http_start(&mc, err, sizeof(err)))) {
			lmd_log(LMD_LOG_ERROR, "cannot start --metrics-listen", "error=\"%s\"", err);
			goto stop_workers;
		}
	}
	if (auth)
		lmd_log(LMD_LOG_INFO, "access control", "tokens=%zu file=%s", lmd_auth_count(auth),
			o.token_file);
	lmd_log(LMD_LOG_INFO, "listening",
		"address=%s:%d render_threads=%d max_queued=%zu memory_budget=%zu "
		"result_budget=%zu queue=%s",
		o.host, o.port, o.render_threads, o.max_queued, o.memory_budget,
		o.result_budget, own ? "redis (worker)" : queue.ops->name);

	for (;;) {
		struct timespec one = { 1, 0 };
		int sig = sigtimedwait(&sigs, NULL, &one);
		if (sig == SIGTERM || sig == SIGINT) {
			lmd_log(LMD_LOG_INFO, "shutting down", "signal=%s",
				sig == SIGTERM ? "TERM" : "INT");
			break;
		}
		lmd_jobs_reap(jobs);
		lmd_jobs_enforce_budget(jobs); /* encodings made since count too */
	}
	rc = 0;
	lmd_http_drain(http);
	if (mhttp)
		lmd_http_drain(mhttp);
stop_workers:
	lmd_farm_worker_stop(farm); /* its job is left pending for another worker */
	for (int k = 0; k < 2; k++) {
		struct lmd_queue *q = k ? &wqueue : &queue;
		if (!q->ops)
			continue;
		lmd_queue_close(q);
		for (struct lmd_job *j; (j = lmd_queue_drain(q)) != NULL;) {
			if (!lmd_job_finished(j)) {
				lmd_job_finish(j, LMD_CANCELLED, "the daemon shut down", NULL);
				lmd_log(LMD_LOG_INFO, "job cancelled by shutdown", "job=%s", j->id);
			}
			lmd_job_put(j);
		}
	}
	lmd_jobs_cancel_running(jobs);
	if (wjobs)
		lmd_jobs_cancel_running(wjobs);
	lmd_workers_stop(workers);
	if (mhttp)
		lmd_http_stop(mhttp);
	if (http)
		lmd_http_stop(http);
	lmd_log(LMD_LOG_INFO, "stopped", NULL);
out:
	lmd_queue_release(&queue);
	lmd_queue_release(&wqueue);
	lmd_jobs_destroy(jobs);
	if (wjobs)
		lmd_jobs_destroy(wjobs);
	lmd_scenes_destroy(scenes);
	free(index_html);
	lmd_auth_destroy(auth);
	return rc;
}
