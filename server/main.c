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
 * Without it nothing changes: one process, the in-process queue.  main
 * runs the steps of the node's role: embedded (no --redis), api, worker,
 * or all (api and worker in one process).  The options are options.h's.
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
#include "http.h"
#include "auth.h"
#include "jobs.h"
#include "log.h"
#include "options.h"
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

/* /metrics of a farm node: what farm.h writes. */
struct farm_ctx {
	const struct lmd_redis_url *url;
	struct lmd_farm_worker *worker;
};

/* Everything the daemon starts, in the order it starts them; every
 * member may be NULL (not started), and stopping skips it. */
struct daemon {
	struct lmd_options o;
	struct lmd_auth *auth;
	char *index_html;
	size_t index_len;
	sigset_t sigs;
	struct lmd_jobs *jobs;
	struct lmd_scenes *scenes;
	struct lmd_queue queue;         /* embedded: in-process; api: Redis */
	struct lmd_jobs *wjobs;         /* a farm worker's own table */
	struct lmd_queue wqueue;        /* and its own queue, one job deep */
	struct lmd_workers *workers;
	struct lmd_farm_worker *farm;
	struct farm_ctx fctx;
	struct lmd_http *http, *mhttp;  /* mhttp: --metrics-listen */
	int farm_stuck;                 /* farm threads left waiting on Redis at shutdown */
};

static pthread_t main_thread;

static void farm_metrics(void *ud, FILE *f)
{
	struct farm_ctx *c = ud;
	lmd_farm_write_metrics(c->url, c->worker, f);
}

static void forward_signal(int sig)
{
	pthread_kill(main_thread, sig); /* async-signal-safe in glibc */
}

/* SIGTERM, SIGINT and SIGPIPE blocked before any thread starts, so every
 * thread inherits the mask.  Some library threads (TBB's, under Embree)
 * run with every signal unblocked, so a SIGTERM arriving while main is
 * not in sigtimedwait (during shutdown, say) went to one of them and
 * killed the process at once.  Any thread that catches one passes it to
 * main, where it stays blocked until sigtimedwait takes it. */
static void block_signals(struct daemon *d)
{
	sigemptyset(&d->sigs);
	sigaddset(&d->sigs, SIGTERM);
	sigaddset(&d->sigs, SIGINT);
	sigaddset(&d->sigs, SIGPIPE);
	pthread_sigmask(SIG_BLOCK, &d->sigs, NULL);
	main_thread = pthread_self();
	struct sigaction fwd = { .sa_handler = forward_signal };
	sigemptyset(&fwd.sa_mask);
	sigaction(SIGTERM, &fwd, NULL);
	sigaction(SIGINT, &fwd, NULL);
}

/* Log level, tokens, descriptor limit and signals.  0, or -1 (said). */
static int setup_process(struct daemon *d)
{
	char err[1024];
	lmd_log_set_level(d->o.log_level);
	if (d->o.token_file && !(d->auth = lmd_auth_load(d->o.token_file, err, sizeof(err)))) {
		fprintf(stderr, "lumatrixd: --token-file: %s\n", err);
		return -1;
	}
	struct rlimit nofile;
	if (getrlimit(RLIMIT_NOFILE, &nofile) == 0 && nofile.rlim_cur < nofile.rlim_max) {
		nofile.rlim_cur = nofile.rlim_max;
		if (setrlimit(RLIMIT_NOFILE, &nofile))
			lmd_log(LMD_LOG_WARN, "cannot raise the descriptor limit", "error=\"%s\"",
				strerror(errno));
	}
	block_signals(d);
	return 0;
}

static const char *web_dir(const struct daemon *d)
{
	return d->o.web_dir ? d->o.web_dir : LM_SRCDIR "/server/web";
}

/* index.html of the web folder, or a line saying it is missing. */
static void load_page(struct daemon *d)
{
	char path[2048], err[1024];
	snprintf(path, sizeof(path), "%s/index.html", web_dir(d));
	d->index_html = lm_read_file(path, &d->index_len, err, sizeof(err));
	if (!d->index_html) {
		lmd_log(LMD_LOG_WARN, "no web page", "path=%s error=\"%s\"", path, err);
		d->index_html = strdup("<!doctype html><title>lumatrixd</title><p>The web page was not found; the API is under /v1.\n");
		d->index_len = d->index_html ? strlen(d->index_html) : 0;
	}
}

/* The job table (with its result budget: by default a quarter of the
 * machine's memory) and the scene library.  0, or -1 (logged). */
static int start_tables(struct daemon *d)
{
	struct lmd_options *o = &d->o;
	d->jobs = lmd_jobs_create(o->retention);
	if (!o->result_budget) {
		long pages = sysconf(_SC_PHYS_PAGES), psize = sysconf(_SC_PAGESIZE);
		o->result_budget = pages > 0 && psize > 0 ? (size_t)pages * (size_t)psize / 4
							  : (size_t)2 << 30;
	}
	if (d->jobs)
		lmd_jobs_set_result_budget(d->jobs, o->result_budget);
	struct lmd_scenes_config sc = { .libdir = o->scene_dir, .memory_budget = o->memory_budget,
					.id_prefix = d->jobs ? lmd_jobs_id_prefix(d->jobs) : NULL };
	d->scenes = lmd_scenes_create(&sc);
	if (!d->scenes || !d->jobs) {
		lmd_log(LMD_LOG_ERROR, "out of memory", NULL);
		return -1;
	}
	return 0;
}

/* The job threads and render contexts, popping jobs from q. */
static int start_workers(struct daemon *d, struct lmd_queue *q)
{
	char err[1024];
	struct lmd_workers_config wc = { .threads = d->o.render_threads,
					 .job_threads = d->o.job_threads,
					 .encode_threads = d->o.encode_threads,
					 .gl_api = d->o.gl_api, .cpu_threads = d->o.cpu_threads,
					 .queue = q, .scenes = d->scenes };
	d->workers = lmd_workers_start(&wc, err, sizeof(err));
	if (!d->workers) {
		lmd_log(LMD_LOG_ERROR, "cannot start render threads", "error=\"%s\"", err);
		return -1;
	}
	return 0;
}

/* Embedded: the in-process queue and the render threads on it. */
static int start_embedded(struct daemon *d)
{
	if (lmd_queue_local_init(&d->queue, d->o.max_queued)) {
		lmd_log(LMD_LOG_ERROR, "out of memory", NULL);
		return -1;
	}
	return start_workers(d, &d->queue);
}

/* The api role: jobs go to, and are read from, the farm's Redis. */
static int start_api(struct daemon *d)
{
	char err[1024];
	if (lmd_queue_redis_init(&d->queue, &d->o.redis_url, d->jobs, d->o.claim_after,
				 d->o.retention, err, sizeof(err))) {
		lmd_log(LMD_LOG_ERROR, "cannot join the farm", "redis=%s:%d error=\"%s\"",
			d->o.redis_url.host, d->o.redis_url.port, err);
		return -1;
	}
	return 0;
}

/* The worker role: its own job table and one-deep queue, the render
 * threads on it, and the farm worker that fills it from the stream.
 * -1 (logged) before the render threads started; -2 after. */
static int start_worker(struct daemon *d)
{
	char err[1024];
	if (!(d->wjobs = lmd_jobs_create(d->o.retention)) || lmd_queue_local_init(&d->wqueue, 1)) {
		lmd_log(LMD_LOG_ERROR, "out of memory", NULL);
		return -1;
	}
	if (start_workers(d, &d->wqueue))
		return -1;
	struct lmd_farm_worker_config fc = { .url = &d->o.redis_url, .jobs = d->wjobs,
					     .queue = &d->wqueue, .scenes = d->scenes,
					     .claim_after = d->o.claim_after,
					     .max_deliveries = d->o.max_deliveries,
					     .retention = d->o.retention,
					     .heartbeat = d->o.heartbeat,
					     .threads = d->o.cpu_threads,
					     .render_threads = d->o.render_threads };
	d->farm = lmd_farm_worker_start(&fc, err, sizeof(err));
	if (!d->farm) {
		lmd_log(LMD_LOG_ERROR, "cannot join the farm", "redis=%s:%d error=\"%s\"",
			d->o.redis_url.host, d->o.redis_url.port, err);
		return -2;
	}
	return 0;
}

/* The role's queues and threads: 0; -1 (logged) with nothing running
 * yet, -2 (logged) with threads to stop. */
static int start_role(struct daemon *d)
{
	if (!d->o.redis)
		return start_embedded(d);
	if (d->o.role_api && start_api(d))
		return -1;
	return d->o.role_worker ? start_worker(d) : 0;
}

/* HTTP on --listen and, with --metrics-listen, /healthz and /metrics
 * there too.  A worker-only node serves its own table (healthz, metrics,
 * its job).  0, or -1 (logged). */
static int start_http(struct daemon *d)
{
	char err[1024];
	int own = d->o.redis && !d->o.role_api;
	struct lmd_http_config hc = { .host = d->o.host, .port = d->o.port,
				      .max_upload = d->o.max_upload, .index_html = d->index_html,
				      .job_budget = d->o.job_memory_budget ? d->o.job_memory_budget
									    : d->o.memory_budget,
				      .max_job_seconds = d->o.max_job_seconds,
				      .index_len = d->index_len, .web_dir = web_dir(d),
				      .jobs = own ? d->wjobs : d->jobs,
				      .queue = own ? &d->wqueue : &d->queue,
				      .scenes = d->scenes, .workers = d->workers,
				      .threads = d->o.http_threads,
				      .max_connections = d->o.max_connections,
				      .max_per_ip = d->o.max_per_ip,
				      .max_watchers = d->o.max_watchers,
				      .max_watchers_per_ip = d->o.max_watchers_per_ip,
				      .trusted_proxies = d->o.trusted_proxies,
				      .ntrusted = (size_t)d->o.ntrusted_proxies,
				      .header_timeout = d->o.header_timeout, .auth = d->auth };
	d->fctx = (struct farm_ctx){ .url = &d->o.redis_url, .worker = d->farm };
	if (d->o.redis) {
		hc.farm_up = lmd_farm_up;
		hc.farm_error = lmd_farm_error;
		hc.farm_metrics = farm_metrics;
		hc.farm_ud = &d->fctx;
	}
	if (!(d->http = lmd_http_start(&hc, err, sizeof(err)))) {
		lmd_log(LMD_LOG_ERROR, "cannot start HTTP", "error=\"%s\"", err);
		return -1;
	}
	if (!d->o.metrics_port)
		return 0;
	hc.host = d->o.metrics_host;
	hc.port = d->o.metrics_port;
	hc.threads = 1;
	hc.auth = NULL;
	hc.metrics_only = 1;
	if (!(d->mhttp = lmd_http_start(&hc, err, sizeof(err)))) {
		lmd_log(LMD_LOG_ERROR, "cannot start --metrics-listen", "error=\"%s\"", err);
		return -1;
	}
	return 0;
}

/* Waits for SIGTERM or SIGINT, reaping expired jobs once a second. */
static void serve(struct daemon *d)
{
	int own = d->o.redis && !d->o.role_api;
	if (d->auth)
		lmd_log(LMD_LOG_INFO, "access control", "tokens=%zu file=%s",
			lmd_auth_count(d->auth), d->o.token_file);
	/* Each open door said once, at start, where an operator looks. */
	if (d->o.insecure && !d->auth)
		lmd_log(LMD_LOG_WARN, "serving without access control (--insecure)",
			"address=%s:%d why=\"anyone who reaches it can submit jobs, upload "
			"scenes and read every image; give --token-file\"", d->o.host, d->o.port);
	if (d->o.metrics_port && !lmd_is_loopback(d->o.metrics_host))
		lmd_log(LMD_LOG_WARN, "metrics on a public address without a token",
			"address=%s:%d why=\"anyone who reaches it reads /metrics (job counts, "
			"queue, workers) and /healthz; bind it to a private address or firewall "
			"it\"", d->o.metrics_host, d->o.metrics_port);
	lmd_log(LMD_LOG_INFO, "listening",
		"address=%s:%d render_threads=%d max_queued=%zu memory_budget=%zu "
		"result_budget=%zu queue=%s",
		d->o.host, d->o.port, d->o.render_threads, d->o.max_queued, d->o.memory_budget,
		d->o.result_budget, own ? "redis (worker)" : lmd_queue_name(&d->queue));
	for (;;) {
		struct timespec one = { 1, 0 };
		int sig = sigtimedwait(&d->sigs, NULL, &one);
		if (sig == SIGTERM || sig == SIGINT) {
			lmd_log(LMD_LOG_INFO, "shutting down", "signal=%s",
				sig == SIGTERM ? "TERM" : "INT");
			return;
		}
		lmd_jobs_reap(d->jobs);
		lmd_jobs_enforce_budget(d->jobs); /* encodings made since count too */
		if (d->o.max_job_seconds > 0) { /* the passes stop by then (http.c); a stage
						 * that runs on is cancelled */
			if (!d->o.redis || d->o.role_api == d->o.role_worker)
				lmd_jobs_cancel_overdue(d->jobs, d->o.max_job_seconds);
			if (d->wjobs)
				lmd_jobs_cancel_overdue(d->wjobs, d->o.max_job_seconds);
		}
	}
}

/* Closes q and reports every job still in it cancelled. */
static void close_queue(struct lmd_queue *q)
{
	if (!q->ops)
		return;
	lmd_queue_close(q);
	for (struct lmd_job *j; (j = lmd_queue_drain(q)) != NULL;) {
		if (!lmd_job_finished(j)) {
			lmd_job_finish(j, LMD_CANCELLED, "the daemon shut down", NULL);
			lmd_log(LMD_LOG_INFO, "job cancelled by shutdown", "job=%s", lmd_job_id(j));
		}
		lmd_job_put(j);
	}
}

/* Stops what runs, in order: the farm worker (its job is left pending
 * for another worker), the queues, the running jobs, the render threads,
 * then HTTP (streams end once their job has ended). */
static void stop_threads(struct daemon *d)
{
	d->farm_stuck = lmd_farm_worker_stop(d->farm) < 0;
	close_queue(&d->queue);
	close_queue(&d->wqueue);
	lmd_jobs_cancel_running(d->jobs);
	if (d->wjobs)
		lmd_jobs_cancel_running(d->wjobs);
	lmd_workers_stop(d->workers);
	if (d->mhttp)
		lmd_http_stop(d->mhttp);
	if (d->http)
		lmd_http_stop(d->http);
	lmd_log(LMD_LOG_INFO, "stopped", NULL);
}

static void release(struct daemon *d)
{
	lmd_queue_release(&d->queue);
	lmd_queue_release(&d->wqueue);
	lmd_jobs_destroy(d->jobs);
	if (d->wjobs)
		lmd_jobs_destroy(d->wjobs);
	lmd_scenes_destroy(d->scenes);
	free(d->index_html);
	lmd_auth_destroy(d->auth);
}

int main(int argc, char **argv)
{
	static struct daemon d; /* zero: nothing started */
	int rc = 1, started;

	if (lmd_options_parse(argc, argv, &d.o))
		return 2;
	if (d.o.help)
		return 0;
	if (setup_process(&d))
		return 2;
	load_page(&d);
	if (start_tables(&d) || (started = start_role(&d)) == -1)
		goto out;
	if (started == 0 && start_http(&d) == 0) {
		serve(&d);
		rc = 0;
		lmd_http_drain(d.http);
		if (d.mhttp)
			lmd_http_drain(d.mhttp);
	}
	stop_threads(&d);
	if (d.farm_stuck) /* its threads still use the tables: exit as they are */
		return rc;
out:
	release(&d);
	return rc;
}
