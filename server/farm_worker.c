/* farm_worker.c -- the farm's worker half (farm.h): its threads.  The
 * take thread takes job entries from the Redis stream and hands each to
 * the intake (farm_intake.c: refused with a reason, or rendered through
 * this node's job table, local queue and render threads, watched and
 * stored as it goes by farm_watch.c, its end by farm_finish.c, before the
 * entry is acknowledged); the heartbeat, the cancel thread, the prune
 * of lm:jobs, start, stop and the farm's /metrics are here.
 *
 * Threads: the take thread owns one connection (XAUTOCLAIM, XREADGROUP
 * blocking at most 1 s so a stop is seen, then the job's writes while it
 * watches the job with lmd_job_wait_change); the cancel thread owns one
 * subscribed to lm:cancel and cancels the named job if it runs here.  One
 * job at a time per node.  The consumer name is host:pid.
 *
 * Guarantees: XACK only after the final image (f32 and EXR) and state are
 * stored; a crash before leaves the entry pending, and another worker
 * takes it over after claim_after seconds of silence (the take thread
 * re-claims its own entry every claim_after / 3).  A job whose stored
 * state is already final is acknowledged and not rendered; the final
 * write is one script that stores only if no other worker stored first
 * and the job's keys are still there, so a job ends done once even if a
 * slow worker was presumed dead; such a worker's images and progress
 * are refused alike, so it never makes an expired job's keys again.
 */
#include "farm_worker_local.h"
#include "image.h"
#include "log.h"
#include "queue.h"
#include "scenes.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

double lmd_farm_heartbeat_ttl(double hb)
{
	return 3 * (hb > 0 ? hb : 1);
}

int lmd_farm_worker_alive(struct lmd_redis *r, const char *name)
{
	redisReply *s = lmd_redis_cmd(r, "HGET lm:worker:%s state", name);
	if (!s || s->type == REDIS_REPLY_ERROR) {
		if (s)
			freeReplyObject(s);
		return -1;
	}
	int alive = s->type == REDIS_REPLY_STRING && strcmp(s->str, "stopped");
	freeReplyObject(s);
	return alive;
}

/* One heartbeat over c: the worker's hash (state: NULL for idle or
 * rendering, as the take thread is), its TTL, its name in lm:workers. */
static void heartbeat(struct lmd_farm_worker *w, struct lmd_redis *c, const char *state,
		      double ttl, int once)
{
	char job[96], wire[128], build[200];
	pthread_mutex_lock(&w->cur_mu);
	snprintf(job, sizeof(job), "%s", w->cur_job);
	pthread_mutex_unlock(&w->cur_mu);
	if (!state)
		state = job[0] ? "rendering" : "idle";
	lmd_farm_wire(wire, sizeof(wire));
	snprintf(build, sizeof(build), "%s built %s %s", wire, __DATE__, __TIME__);
	double now = wall_now();
	redisReply *(*cmd)(struct lmd_redis *, const char *, ...) = once ? lmd_redis_cmd_once
									 : lmd_redis_cmd;
	redisReply *r = cmd(c, "HSET lm:worker:%s name %s host %s pid %ld threads %d "
			       "render_threads %d state %s job %s jobs_done %ld jobs_failed %ld "
			       "takeovers %ld build %s started %.3f seen %.3f",
			    w->me, w->me, w->host, (long)getpid(), w->c.threads, w->c.render_threads,
			    state, job, atomic_load(&w->done), atomic_load(&w->failed),
			    atomic_load(&w->claims), build, w->started, now);
	if (!r)
		return;
	reply_free(r);
	reply_free(cmd(c, "PEXPIRE lm:worker:%s %lld", w->me, (long long)(ttl * 1000)));
	reply_free(cmd(c, "ZADD lm:workers %.3f %s", now, w->me));
}

static void *heartbeat_main(void *arg)
{
	struct lmd_farm_worker *w = arg;
	double hb = w->c.heartbeat > 0 ? w->c.heartbeat : 1;
	while (!atomic_load(&w->hb_stop)) {
		heartbeat(w, &w->hb, atomic_load(&w->stop) ? "stopping" : NULL,
			  lmd_farm_heartbeat_ttl(hb), 0);
		for (double t0 = lm_now(); lm_now() - t0 < hb && !atomic_load(&w->hb_stop);) {
			struct timespec ts = { 0, 50000000L };
			nanosleep(&ts, NULL);
		}
	}
	return NULL;
}

/* The retention in lm:jobs and lm:worker-jobs (their members have no
 * TTL of their own): ids whose job's keys expired or were deleted leave
 * lm:jobs (only ids created a retention time ago can be gone, at most
 * 500 checked a time), workers that ended no job for the retention time
 * leave lm:worker-jobs.  Run by every worker every min(retention / 2,
 * 60) s.  Its writes only shrink, so it runs at maxmemory too.  Returns
 * the ids removed, or -1. */
static long long prune(struct lmd_farm_worker *w)
{
	static const char lua[] =
		"local cut = tonumber(ARGV[1]) - tonumber(ARGV[2]) local n = 0 "
		"for _, id in ipairs(redis.call('ZRANGEBYSCORE', KEYS[1], '-inf', cut, 'LIMIT', 0, 500)) do "
		"  if redis.call('EXISTS', 'lm:job:' .. id) == 0 then "
		"    redis.call('ZREM', KEYS[1], id) n = n + 1 end end "
		"for _, m in ipairs(redis.call('ZRANGEBYSCORE', KEYS[2], '-inf', cut)) do "
		"  redis.call('HDEL', KEYS[3], m) redis.call('ZREM', KEYS[2], m) end "
		"return n";
	char now[32], ret[32];
	snprintf(now, sizeof(now), "%.3f", wall_now());
	snprintf(ret, sizeof(ret), "%.3f", w->c.retention > 0 ? w->c.retention : 0);
	redisReply *r = lmd_redis_cmd(&w->r, "EVAL %s 3 lm:jobs lm:worker-last lm:worker-jobs %s %s",
				      lua, now, ret);
	long long n = r && r->type == REDIS_REPLY_INTEGER ? r->integer : -1;
	reply_free(r);
	return n;
}

/* The first entry of a list [[id, [k, v, ...]], ...]: its stream id, its
 * field id and its fields part and task (-1 when absent); 0 when the list
 * is empty. */
static int first_entry(const redisReply *list, char *entry, size_t elen, char *id, size_t idlen,
		       int *part, int *task)
{
	*part = *task = -1;
	if (!list || list->type != REDIS_REPLY_ARRAY || !list->elements)
		return 0;
	const redisReply *e = list->element[0];
	if (e->type != REDIS_REPLY_ARRAY || e->elements != 2 || !str_of(e->element[0]))
		return 0;
	snprintf(entry, elen, "%s", e->element[0]->str);
	const redisReply *kv = e->element[1];
	id[0] = 0;
	if (kv->type == REDIS_REPLY_ARRAY)
		for (size_t i = 0; i + 1 < kv->elements; i += 2) {
			if (!str_of(kv->element[i]) || !str_of(kv->element[i + 1]))
				continue;
			if (!strcmp(kv->element[i]->str, "id"))
				snprintf(id, idlen, "%s", kv->element[i + 1]->str);
			else if (!strcmp(kv->element[i]->str, "part"))
				*part = atoi(kv->element[i + 1]->str);
			else if (!strcmp(kv->element[i]->str, "task"))
				*task = atoi(kv->element[i + 1]->str);
		}
	return 1;
}

/* An entry pending on a worker whose heartbeat is gone (or says
 * stopped), claimed for this one: 1 with entry, id, part, task and the
 * lost worker's name set; 0 when there is none.  The claim's min-idle
 * (1 s, or claim_after if shorter) makes two idle workers' claims of
 * one entry exclusive: the first resets its idle time. */
static int take_lost(struct lmd_farm_worker *w, char *entry, size_t elen, char *id, size_t idlen,
		     int *part, int *task, char *lost, size_t lostlen)
{
	long long min_idle = (long long)((w->c.claim_after > 0 ? w->c.claim_after : 30) * 1000);
	if (min_idle > 1000)
		min_idle = 1000;
	redisReply *s = lmd_redis_cmd(&w->r, "XPENDING " LMD_FARM_STREAM " " LMD_FARM_GROUP);
	int got = 0;
	if (!s || s->type != REDIS_REPLY_ARRAY || s->elements != 4 ||
	    s->element[3]->type != REDIS_REPLY_ARRAY)
		goto out;
	for (size_t i = 0; i < s->element[3]->elements && !got && !atomic_load(&w->stop); i++) {
		const redisReply *c = s->element[3]->element[i];
		if (c->type != REDIS_REPLY_ARRAY || c->elements < 1 || !str_of(c->element[0]) ||
		    !strcmp(c->element[0]->str, w->me))
			continue;
		const char *name = c->element[0]->str;
		if (lmd_farm_worker_alive(&w->r, name) != 0)
			continue;
		redisReply *p = lmd_redis_cmd(&w->r, "XPENDING " LMD_FARM_STREAM " " LMD_FARM_GROUP
						     " IDLE %lld - + 1 %s",
					      min_idle, name);
		if (p && p->type == REDIS_REPLY_ARRAY && p->elements >= 1 &&
		    p->element[0]->type == REDIS_REPLY_ARRAY && p->element[0]->elements >= 1 &&
		    str_of(p->element[0]->element[0])) {
			redisReply *cl = lmd_redis_cmd(&w->r, "XCLAIM " LMD_FARM_STREAM " "
								LMD_FARM_GROUP " %s %lld %s",
						       w->me, min_idle, p->element[0]->element[0]->str);
			got = first_entry(cl, entry, elen, id, idlen, part, task);
			if (got)
				snprintf(lost, lostlen, "%s", name);
			reply_free(cl);
		}
		reply_free(p);
	}
out:
	reply_free(s);
	return got;
}

static void *take_main(void *arg)
{
	struct lmd_farm_worker *w = arg;
	long long idle_ms = (long long)(w->c.claim_after * 1000);
	char entry[64], id[64];
	int part = -1, task = -1;
	double every = fmin(fmax(w->c.retention / 2, 1), 60), pruned = 0;
	while (!atomic_load(&w->stop)) {
		int got = 0;
		if (lm_now() - pruned >= every) {
			long long n = prune(w);
			if (n > 0)
				lmd_log(LMD_LOG_DEBUG, "farm jobs pruned", "ids=%lld", n);
			pruned = lm_now();
		}
		char lost[300];
		if (take_lost(w, entry, sizeof(entry), id, sizeof(id), &part, &task, lost,
			      sizeof(lost))) {
			atomic_fetch_add(&w->claims, 1);
			atomic_fetch_add(&w->lost_taken, 1);
			lmd_log(LMD_LOG_INFO, "farm entry of a lost worker taken over",
				"entry=%s job=%s lost=%s", entry, id, lost);
			if (id[0]) {
				char tag[400];
				snprintf(tag, sizeof(tag), "lost:%s:%s", entry, lost);
				lmd_farm_event(&w->r, id, tag, "lost", "worker %s stopped heartbeating",
					       lost);
				char what[32] = "the job";
				if (part >= 0 || task >= 0)
					snprintf(what, sizeof(what), "%s %d", part >= 0 ? "part" : "task",
						 part >= 0 ? part : task);
				lmd_farm_event(&w->r, id, NULL, "taken_over",
					       "%s by %s from lost worker %s", what, w->me, lost);
			}
			lmd_farm_intake(w, entry, id, part, task);
			continue;
		}
		redisReply *r = lmd_redis_cmd(&w->r, "XAUTOCLAIM " LMD_FARM_STREAM " " LMD_FARM_GROUP
						     " %s %lld 0-0 COUNT 1",
					      w->me, idle_ms);
		if (!r)
			break;
		if (r->type == REDIS_REPLY_ARRAY && r->elements >= 2 &&
		    first_entry(r->element[1], entry, sizeof(entry), id, sizeof(id), &part,
				&task)) {
			got = 1;
			atomic_fetch_add(&w->claims, 1);
			lmd_log(LMD_LOG_INFO, "farm entry taken over", "entry=%s job=%s", entry, id);
			if (id[0])
				lmd_farm_event(&w->r, id, NULL, "taken_over",
					       "by %s after --claim-after %g s of silence", w->me,
					       idle_ms / 1000.0);
		} else if (r->type == REDIS_REPLY_ERROR && strstr(r->str, "NOGROUP")) {
			reply_free(lmd_redis_cmd(&w->r, "XGROUP CREATE " LMD_FARM_STREAM
							" " LMD_FARM_GROUP " 0 MKSTREAM"));
		}
		reply_free(r);
		if (!got) {
			r = lmd_redis_cmd(&w->r, "XREADGROUP GROUP " LMD_FARM_GROUP " %s COUNT 1 "
						 "BLOCK 1000 STREAMS " LMD_FARM_STREAM " >",
					  w->me);
			if (!r)
				break;
			if (r->type == REDIS_REPLY_ARRAY && r->elements == 1 &&
			    r->element[0]->type == REDIS_REPLY_ARRAY && r->element[0]->elements == 2)
				got = first_entry(r->element[0]->element[1], entry, sizeof(entry), id,
						  sizeof(id), &part, &task);
			else if (r->type == REDIS_REPLY_ERROR)
				lmd_redis_backoff(4); /* NOGROUP after a restart: made above */
			reply_free(r);
		}
		if (got && id[0])
			lmd_farm_intake(w, entry, id, part, task);
		else if (got) /* an entry with no job id: nothing to render */
			lmd_farm_ack(w, entry);
	}
	return NULL;
}

static void *cancel_main(void *arg)
{
	struct lmd_farm_worker *w = arg;
	while (!atomic_load(&w->stop)) {
		redisReply *r = lmd_redis_cmd(&w->sub, "SUBSCRIBE lm:cancel");
		if (!r)
			break;
		if (r->type == REDIS_REPLY_ERROR) { /* refused (logged): never wait on it */
			reply_free(r);
			lmd_redis_close(&w->sub);
			lmd_redis_backoff(6);
			continue;
		}
		reply_free(r);
		while ((r = lmd_redis_read(&w->sub)) != NULL) {
			if (r->type == REDIS_REPLY_ARRAY && r->elements == 3 && str_of(r->element[2])) {
				struct lmd_job *j = lmd_jobs_get(w->c.jobs, r->element[2]->str);
				if (j) {
					lmd_job_cancel(j);
					lmd_log(LMD_LOG_INFO, "farm job cancelled", "job=%s", lmd_job_id(j));
					lmd_job_put(j);
				}
			}
			reply_free(r);
			if (atomic_load(&w->stop))
				break;
		}
	}
	return NULL;
}

struct lmd_farm_worker *lmd_farm_worker_start(const struct lmd_farm_worker_config *c, char *err,
					      size_t errlen)
{
	struct lmd_farm_worker *w = calloc(1, sizeof(*w));
	if (!w) {
		snprintf(err, errlen, "out of memory");
		return NULL;
	}
	w->c = *c;
	w->url = *c->url;
	w->c.url = &w->url;
	snprintf(w->host, sizeof(w->host), "localhost");
	gethostname(w->host, sizeof(w->host) - 1);
	snprintf(w->me, sizeof(w->me), "%s:%ld", w->host, (long)getpid());
	w->started = wall_now();
	pthread_mutex_init(&w->cur_mu, NULL);
	lmd_redis_init(&w->r, &w->url, &w->stop);
	lmd_redis_init(&w->sub, &w->url, &w->stop);
	lmd_redis_init(&w->hb, &w->url, &w->hb_stop);
	w->sub.timeout_ms = -1; /* a subscriber waits for messages as long as they take */
	/* Redis unreachable at start: the threads retry with backoff, and
	 * /healthz says why meanwhile (redis_conn.h) */
	char cerr[512];
	if (lmd_redis_connect(&w->r, cerr, sizeof(cerr)) == 0) {
		redisReply *r = redisCommand(w->r.c, "XGROUP CREATE " LMD_FARM_STREAM " "
						     LMD_FARM_GROUP " 0 MKSTREAM");
		if (lmd_redis_failed(r) && !(r && !strncmp(r->str, "BUSYGROUP", 9))) {
			/* a refusal (NOPERM: the ACL) is a configuration error */
			snprintf(err, errlen, "redis: XGROUP CREATE " LMD_FARM_STREAM ": %s",
				 r ? r->str : "no reply");
			reply_free(r);
			lmd_farm_worker_stop(w);
			return NULL;
		}
		reply_free(r);
	}
	if (pthread_create(&w->hbt, NULL, heartbeat_main, w))
		goto fail_thread;
	w->hb_started = 1;
	if (pthread_create(&w->take, NULL, take_main, w))
		goto fail_thread;
	w->take_started = 1;
	if (pthread_create(&w->cancel, NULL, cancel_main, w))
		goto fail_thread;
	w->cancel_started = 1;
	return w;
fail_thread:
	snprintf(err, errlen, "cannot start the farm threads");
	lmd_farm_worker_stop(w);
	return NULL;
}

/* Joins t within the deadline (monotonic lm_now()); 0, or -1 when it is
 * still running (Redis hung mid-command): the caller leaves it. */
static int join_by(pthread_t t, double deadline)
{
	double left = deadline - lm_now();
	if (left < 0.01)
		left = 0.01;
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	ts.tv_sec += (time_t)left;
	ts.tv_nsec += (long)((left - (double)(time_t)left) * 1e9);
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	return pthread_timedjoin_np(t, NULL, &ts) ? -1 : 0;
}

int lmd_farm_worker_stop(struct lmd_farm_worker *w)
{
	if (!w)
		return 0;
	/* Whatever Redis does (down, hung, refusing), this returns within
	 * about 1.2 s: every wait below is bounded, and a thread stuck in a
	 * command past it is left to the process's exit. */
	double deadline = lm_now() + 1.2;
	atomic_store(&w->stop, 1);
	int stuck = 0;
	struct lmd_redis p;
	lmd_redis_init(&p, &w->url, NULL);
	p.timeout_ms = 200;
	if (w->cancel_started) /* a message wakes the subscriber */
		reply_free(lmd_redis_cmd_once(&p, "PUBLISH lm:cancel %s", ""));
	if (w->take_started && join_by(w->take, deadline))
		stuck = 1;
	atomic_store(&w->hb_stop, 1);
	if (w->hb_started && join_by(w->hbt, deadline))
		stuck = 1;
	else if (w->hb_started) /* its job (if any) is left pending: taken over at once */
		heartbeat(w, &p, "stopped", w->c.retention > 1 ? w->c.retention : 1, 1);
	lmd_redis_close(&p);
	if (w->cancel_started && join_by(w->cancel, deadline))
		stuck = 1;
	if (stuck) {
		lmd_log(LMD_LOG_WARN, "farm threads still waiting on redis at shutdown; "
			"leaving them", NULL);
		return -1; /* w stays theirs until the process exits */
	}
	lmd_redis_close(&w->r);
	lmd_redis_close(&w->sub);
	lmd_redis_close(&w->hb);
	pthread_mutex_destroy(&w->cur_mu);
	free(w);
	return 0;
}

void lmd_farm_worker_metrics(struct lmd_farm_worker *w, struct lmd_farm_metrics *m)
{
	memset(m, 0, sizeof(*m));
	if (!w)
		return;
	m->jobs_taken = atomic_load(&w->taken);
	m->jobs_done = atomic_load(&w->done);
	m->jobs_failed = atomic_load(&w->failed);
	m->claims = atomic_load(&w->claims);
	m->deliveries_exceeded = atomic_load(&w->exceeded);
}

int lmd_farm_up(void *unused)
{
	(void)unused;
	return atomic_load(&lmd_redis_up);
}

void lmd_farm_error(void *unused, char *buf, size_t len)
{
	(void)unused;
	lmd_redis_state(buf, len);
}

void lmd_farm_write_metrics(const struct lmd_redis_url *url, struct lmd_farm_worker *w, FILE *f)
{
	struct lmd_redis r;
	lmd_redis_init(&r, url, NULL);
	fprintf(f, "# HELP lumatrix_farm_redis_up 1 while Redis answers this node.\n"
		   "# TYPE lumatrix_farm_redis_up gauge\nlumatrix_farm_redis_up %d\n"
		   "# TYPE lumatrix_farm_reconnects_total counter\n"
		   "lumatrix_farm_reconnects_total %ld\n"
		   "# HELP lumatrix_farm_redis_errors_total Error replies from Redis to this node (BUSYGROUP excepted).\n"
		   "# TYPE lumatrix_farm_redis_errors_total counter\nlumatrix_farm_redis_errors_total %ld\n"
		   "# HELP lumatrix_farm_redis_oom_errors_total Writes Redis refused at maxmemory (noeviction).\n"
		   "# TYPE lumatrix_farm_redis_oom_errors_total counter\n"
		   "lumatrix_farm_redis_oom_errors_total %ld\n",
		atomic_load(&lmd_redis_up), atomic_load(&lmd_redis_reconnects),
		atomic_load(&lmd_redis_errors), atomic_load(&lmd_redis_oom_errors));
	redisReply *x = lmd_redis_cmd_once(&r, "XLEN " LMD_FARM_STREAM);
	redisReply *p = x ? lmd_redis_cmd_once(&r, "XPENDING " LMD_FARM_STREAM " " LMD_FARM_GROUP)
			  : NULL;
	redisReply *per = p ? lmd_redis_cmd_once(&r, "HGETALL lm:worker-jobs") : NULL;
	if (x && x->type == REDIS_REPLY_INTEGER)
		fprintf(f, "# HELP lumatrix_farm_stream_length Entries in the job stream: waiting or running (acknowledged ones are deleted).\n"
			   "# TYPE lumatrix_farm_stream_length gauge\nlumatrix_farm_stream_length %lld\n",
			x->integer);
	if (p && p->type == REDIS_REPLY_ARRAY && p->elements >= 1 &&
	    p->element[0]->type == REDIS_REPLY_INTEGER)
		fprintf(f, "# HELP lumatrix_farm_pending Entries delivered to a worker and not yet acknowledged.\n"
			   "# TYPE lumatrix_farm_pending gauge\nlumatrix_farm_pending %lld\n",
			p->element[0]->integer);
	if (per && per->type == REDIS_REPLY_ARRAY && per->elements) {
		fprintf(f, "# HELP lumatrix_farm_worker_jobs_total Jobs each worker rendered to done.\n"
			   "# TYPE lumatrix_farm_worker_jobs_total counter\n");
		for (size_t i = 0; i + 1 < per->elements; i += 2)
			if (str_of(per->element[i]) && str_of(per->element[i + 1]))
				fprintf(f, "lumatrix_farm_worker_jobs_total{worker=\"%s\"} %s\n",
					per->element[i]->str, per->element[i + 1]->str);
	}
	reply_free(x);
	reply_free(p);
	reply_free(per);
	lmd_redis_close(&r);
	if (!w)
		return;
	struct lmd_farm_metrics m;
	lmd_farm_worker_metrics(w, &m);
	fprintf(f, "# HELP lumatrix_farm_deliveries_total Entries this worker took (first deliveries and take-overs).\n"
		   "# TYPE lumatrix_farm_deliveries_total counter\nlumatrix_farm_deliveries_total %ld\n"
		   "# HELP lumatrix_farm_claims_total Entries this worker took over from a silent worker.\n"
		   "# TYPE lumatrix_farm_claims_total counter\nlumatrix_farm_claims_total %ld\n"
		   "# TYPE lumatrix_farm_jobs_total counter\n"
		   "lumatrix_farm_jobs_total{state=\"done\"} %ld\n"
		   "lumatrix_farm_jobs_total{state=\"failed\"} %ld\n"
		   "lumatrix_farm_jobs_total{state=\"over_deliveries\"} %ld\n",
		m.jobs_taken, m.claims, m.jobs_done, m.jobs_failed, m.deliveries_exceeded);
}
