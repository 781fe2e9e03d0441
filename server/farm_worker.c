/* farm_worker.c -- the farm's worker half (farm.h): takes job entries
 * from the Redis stream, renders each through this node's job table,
 * local queue and render threads, and stores its progress, images and
 * final state in Redis before acknowledging the entry.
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
#include "farm.h"
#include "farm_frames.h"
#include "farm_split.h"
#include "image.h"
#include "jobs.h"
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

struct lmd_farm_worker {
	struct lmd_farm_worker_config c;
	struct lmd_redis_url url;
	struct lmd_redis r, sub, hb;
	char me[300], host[256];
	atomic_int stop, hb_stop;
	pthread_t take, cancel, hbt;
	int take_started, cancel_started, hb_started;
	atomic_long taken, done, failed, claims, exceeded, lost_taken;
	pthread_mutex_t cur_mu;     /* guards cur_job */
	char cur_job[96];           /* what the take thread renders ("" idle) */
	double started;             /* wall clock */
};

static const char *str_of(const redisReply *r)
{
	return r && r->type == REDIS_REPLY_STRING ? r->str : NULL;
}

static void reply_free(redisReply *r)
{
	if (r)
		freeReplyObject(r);
}

static double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void event_vline(char *line, size_t len, const char *kind, const char *fmt, va_list ap)
{
	char detail[600] = "";
	if (fmt)
		vsnprintf(detail, sizeof(detail), fmt, ap);
	for (char *c = detail; *c; c++)
		if (*c == '\n' || *c == '\t')
			*c = ' ';
	snprintf(line, len, "%.3f\t%s\t%s\n", wall_now(), kind, detail);
}

void lmd_farm_event_line(char *buf, size_t len, const char *kind, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	event_vline(buf, len, kind, fmt, ap);
	va_end(ap);
}

int lmd_farm_event(struct lmd_redis *r, const char *id, const char *tag, const char *kind,
		   const char *fmt, ...)
{
	static const char lua[] =
		"if redis.call('EXISTS', KEYS[1]) == 0 then return 0 end "
		"if ARGV[2] ~= '' then "
		"  if redis.call('HSETNX', KEYS[1], 'evtag:' .. ARGV[2], '1') == 0 then return 0 end "
		"end "
		"local e = redis.call('HGET', KEYS[1], 'events') or '' "
		"if #e + #ARGV[1] > tonumber(ARGV[3]) then return 0 end "
		"redis.call('HSET', KEYS[1], 'events', e .. ARGV[1]) return 1";
	char line[800], key[96], max[16];
	va_list ap;
	va_start(ap, fmt);
	event_vline(line, sizeof(line), kind, fmt, ap);
	va_end(ap);
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(max, sizeof(max), "%d", LMD_EVENTS_MAX);
	const char *argv[] = { "EVAL", lua, "1", key, line, tag ? tag : "", max };
	size_t lens[7];
	for (int i = 0; i < 7; i++)
		lens[i] = strlen(argv[i]);
	redisReply *rep = lmd_redis_cmdv(r, 7, argv, lens);
	int added = rep && rep->type == REDIS_REPLY_INTEGER && rep->integer == 1;
	if (rep)
		freeReplyObject(rep);
	return added;
}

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

/* What the take thread renders now (NULL: nothing), for the heartbeat. */
static void set_current(struct lmd_farm_worker *w, const char *id, int part, int task)
{
	pthread_mutex_lock(&w->cur_mu);
	if (!id)
		w->cur_job[0] = 0;
	else if (part >= 0)
		snprintf(w->cur_job, sizeof(w->cur_job), "%s part %d", id, part);
	else if (task >= 0)
		snprintf(w->cur_job, sizeof(w->cur_job), "%s task %d", id, task);
	else
		snprintf(w->cur_job, sizeof(w->cur_job), "%s", id);
	pthread_mutex_unlock(&w->cur_mu);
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

static void publish(struct lmd_farm_worker *w, const char *id)
{
	reply_free(lmd_redis_cmd(&w->r, "PUBLISH lm:job %s", id));
}

/* Stores a job's end that never rendered (cancelled before, or over its
 * deliveries) unless one is stored already. */
static void end_unrendered(struct lmd_farm_worker *w, const char *id, const char *state,
			   const char *error)
{
	/* stored even at maxmemory: a few bytes; the end and its event in
	 * one step (the event even when another end was stored first) */
	static const char lua[] =
		"#!lua flags=allow-oom\n" LMD_FARM_LUA_EVENT
		"local s = redis.call('HGET', KEYS[1], 'state') "
		"if not s then return 0 end "
		"local stored = 0 "
		"if s ~= 'done' and s ~= 'failed' and s ~= 'cancelled' then "
		"  redis.call('HSET', KEYS[1], 'state', ARGV[1], 'stage', ARGV[1], 'error', ARGV[2]) "
		"  redis.call('EXPIRE', KEYS[1], ARGV[3]) stored = 1 end "
		"event(ARGV[4]) return stored";
	char ttl[32], key[96], line[800];
	snprintf(ttl, sizeof(ttl), "%ld", (long)(w->c.retention > 1 ? w->c.retention : 1));
	snprintf(key, sizeof(key), "lm:job:%s", id);
	lmd_farm_event_line(line, sizeof(line), state, "%s%s%s", error, *error ? " " : "",
			    "(not rendered)");
	const char *argv[] = { "EVAL", lua, "1", key, state, error, ttl, line };
	size_t lens[8];
	for (int i = 0; i < 8; i++)
		lens[i] = strlen(argv[i]);
	reply_free(lmd_redis_cmdv(&w->r, 8, argv, lens));
	lmd_farm_frames_expire(&w->r, id, atol(ttl));
	publish(w, id);
}

static void ack(struct lmd_farm_worker *w, const char *entry);

/* Redis refused one of the job's writes (w->r.refused: at maxmemory, or
 * an ACL without a command): the job ends failed with the reason in
 * words, its image (incomplete) deleted, its split keys gone (parts >= 2)
 * and the entry acknowledged.  Never left running, never done without
 * its image. */
static void fail_refused(struct lmd_farm_worker *w, const char *entry, const char *id, int parts)
{
	static const char lua[] =
		"#!lua flags=allow-oom\n"
		"local s = redis.call('HGET', KEYS[1], 'state') "
		"if not s or s == 'done' or s == 'failed' or s == 'cancelled' then return 0 end "
		"redis.call('DEL', KEYS[1] .. ':f32') "
		"redis.call('HSET', KEYS[1], 'state', 'failed', 'stage', 'failed', 'error', ARGV[1]) "
		"redis.call('EXPIRE', KEYS[1], ARGV[2]) return 1";
	char why[600], key[96], ttl[32];
	lmd_redis_why(&w->r, why, sizeof(why));
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(ttl, sizeof(ttl), "%ld", (long)(w->c.retention > 1 ? w->c.retention : 1));
	redisReply *r = lmd_redis_cmd(&w->r, "EVAL %s 1 %s %s %s", lua, key, why, ttl);
	int stored = r && r->type == REDIS_REPLY_INTEGER && r->integer == 1;
	reply_free(r);
	if (parts >= 2)
		lmd_farm_split_cleanup(&w->r, id, parts);
	lmd_farm_frames_expire(&w->r, id, atol(ttl));
	publish(w, id);
	ack(w, entry);
	atomic_fetch_add(&w->failed, 1);
	lmd_log(LMD_LOG_ERROR, "farm job failed: redis refused a write", "job=%s stored=%d "
		"error=\"%s\" refused=\"%s\"", id, stored, why, w->r.refused);
}

/* Seconds since the epoch, as lm:jobs's scores (jobs.c: created). */

/* This worker's job done counted in lm:worker-jobs (the metric
 * lumatrix_farm_worker_jobs_total), its time in lm:worker-last: a
 * worker that ended no job for the retention time drops out of both
 * (prune), and both expire when the whole farm ended none. */
static void count_done(struct lmd_farm_worker *w)
{
	static const char lua[] =
		"redis.call('HINCRBY', KEYS[1], ARGV[1], 1) "
		"redis.call('ZADD', KEYS[2], ARGV[2], ARGV[1]) "
		"redis.call('EXPIRE', KEYS[1], ARGV[3]) redis.call('EXPIRE', KEYS[2], ARGV[3]) "
		"return 1";
	char now[32], ttl[32];
	snprintf(now, sizeof(now), "%.3f", wall_now());
	snprintf(ttl, sizeof(ttl), "%ld", (long)(w->c.retention > 1 ? w->c.retention : 1));
	reply_free(lmd_redis_cmd(&w->r, "EVAL %s 2 lm:worker-jobs lm:worker-last %s %s %s", lua,
				 w->me, now, ttl));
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

/* Acknowledges entry and deletes it from the stream: nothing reads an
 * acknowledged entry again, and the stream stays as long as the work
 * still waiting or running. */
static void ack(struct lmd_farm_worker *w, const char *entry)
{
	reply_free(lmd_redis_cmd(&w->r, "XACK " LMD_FARM_STREAM " " LMD_FARM_GROUP " %s", entry));
	reply_free(lmd_redis_cmd(&w->r, "XDEL " LMD_FARM_STREAM " %s", entry));
}

/* Stores img as the job's latest image: with version > 0, as that
 * version (after the pixels: an api node that sees the version finds
 * them); with 0, as the next version, taken and stored with the pixels in
 * one script (a split job, whose parts bump it).  Returns the version
 * stored, 0 when skipped. */
static unsigned long long store_image(struct lmd_farm_worker *w, const char *id,
				      const struct lm_image *img, unsigned long long version)
{
	/* a worker presumed dead that goes on after another ended the job (or
	 * after its keys expired) writes nothing: no stale image, and no key
	 * made again without a TTL */
	static const char lua[] =
		"local s = redis.call('HGET', KEYS[1], 'state') "
		"if not s or s == 'done' or s == 'failed' or s == 'cancelled' then return 0 end "
		"redis.call('SET', KEYS[2], ARGV[1]) "
		"if ARGV[2] == '0' then return redis.call('HINCRBY', KEYS[1], 'version', 1) end "
		"redis.call('HSET', KEYS[1], 'version', ARGV[2]) return tonumber(ARGV[2])";
	size_t n = (size_t)img->width * img->height * 3 * sizeof(float);
	char *buf = malloc(8 + n);
	if (!buf)
		return 0; /* a skipped progressive version is harmless */
	int32_t wh[2] = { img->width, img->height };
	memcpy(buf, wh, 8);
	memcpy(buf + 8, img->rgb, n);
	char key[96], f32[96], vs[32];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(f32, sizeof(f32), "lm:job:%s:f32", id);
	snprintf(vs, sizeof(vs), "%llu", version);
	const char *argv[] = { "EVAL", lua, "2", key, f32, buf, vs };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), strlen(f32), 8 + n, strlen(vs) };
	redisReply *r = lmd_redis_cmdv(&w->r, 7, argv, lens);
	version = r && r->type == REDIS_REPLY_INTEGER && r->integer > 0
			  ? (unsigned long long)r->integer : 0;
	reply_free(r);
	free(buf);
	return version;
}

/* HSET lm:job:ID field value ... only while the job's hash is there (a
 * late worker's progress must not make an expired job's hash again,
 * without a TTL).  args: field, value pairs (n strings). */
static void hset_live(struct lmd_farm_worker *w, const char *id, int n, const char **args)
{
	static const char lua[] =
		"if redis.call('EXISTS', KEYS[1]) == 0 then return 0 end "
		"return redis.call('HSET', KEYS[1], unpack(ARGV))";
	char key[96];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	const char *argv[12] = { "EVAL", lua, "1", key };
	size_t lens[12] = { 4, strlen(lua), 1, strlen(key) };
	for (int i = 0; i < n && i < 8; i++)
		argv[4 + i] = args[i], lens[4 + i] = strlen(args[i]);
	reply_free(lmd_redis_cmdv(&w->r, 4 + (n < 8 ? n : 8), argv, lens));
}

/* Stores a job's end (its final image, then its state in one script
 * that stores only if no other worker stored first), publishes it, then
 * XACKs entry.  A split part's final image takes the next version
 * (other parts bumped it meanwhile: store_image); a whole job's is base +
 * its own. */
static void store_end(struct lmd_farm_worker *w, const char *entry, const char *id,
		      struct lmd_job *j, unsigned long long base, double progress,
		      const struct lmd_farm_split *split)
{
	struct lmd_job_snapshot snap;
	lmd_job_snapshot(j, &snap);
	enum lmd_job_state s = snap.state;
	const char *error = snap.error;
	struct lm_render_stats st = snap.stats;
	int has_stats = snap.has_stats;
	struct lmd_frame *f = lmd_job_frame(j);
	unsigned long long v = base + (f ? f->version : 0);
	if (f && s == LMD_DONE) { /* the floats only: every api node encodes its own EXR */
		unsigned long long sv = store_image(w, id, f->img, split ? 0 : v);
		if (sv)
			v = sv;
	}
	lmd_frame_put(f);
	if (w->r.refused[0]) { /* its image is not (all) there: never done without it */
		fail_refused(w, entry, id, split ? split->parts : 0);
		return;
	}
	/* the image is stored: its end is, even at maxmemory, with its event
	 * in the same step (a reader never sees the end without it) */
	static const char lua[] =
		"#!lua flags=allow-oom\n" LMD_FARM_LUA_EVENT
		"local s = redis.call('HGET', KEYS[1], 'state') "
		"if not s or s == 'done' or s == 'failed' or s == 'cancelled' then return 0 end "
		"redis.call('HSET', KEYS[1], 'state', ARGV[1], 'stage', ARGV[1], 'error', ARGV[2], "
		"  'stats', ARGV[3], 'version', ARGV[4], 'progress', ARGV[5]) "
		"if ARGV[1] == 'done' then redis.call('HINCRBY', KEYS[1], 'renders', 1) end "
		"redis.call('EXPIRE', KEYS[1], ARGV[6]) "
		"redis.call('EXPIRE', KEYS[1] .. ':f32', ARGV[6]) event(ARGV[7]) return 1";
	char key[96], vs[32], ttl[32], ps[32], line[800];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(vs, sizeof(vs), "%llu", v);
	snprintf(ps, sizeof(ps), "%.6f", s == LMD_DONE ? 1.0 : progress);
	snprintf(ttl, sizeof(ttl), "%ld", (long)(w->c.retention > 1 ? w->c.retention : 1));
	lmd_farm_event_line(line, sizeof(line), lmd_job_state_name(s), "by %s%s%s", w->me,
			    *error ? ": " : "", error);
	const char *argv[] = { "EVAL", lua, "1", key, lmd_job_state_name(s), error,
			       (const char *)&st, vs, ps, ttl, line };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), strlen(argv[4]), strlen(error),
			  has_stats ? sizeof(st) : 0, strlen(vs), strlen(ps), strlen(ttl),
			  strlen(line) };
	redisReply *r = lmd_redis_cmdv(&w->r, 11, argv, lens);
	int stored = r && r->type == REDIS_REPLY_INTEGER && r->integer == 1;
	reply_free(r);
	if (split)
		lmd_farm_split_cleanup(&w->r, id, split->parts);
	lmd_farm_frames_expire(&w->r, id, atol(ttl));
	publish(w, id);
	ack(w, entry);
	atomic_fetch_add(s == LMD_DONE ? &w->done : &w->failed, 1);
	if (s == LMD_DONE && stored) /* a worker presumed dead that finished late stored nothing */
		count_done(w);
	lmd_log(LMD_LOG_INFO, "farm job ended", "job=%s state=%s stored=%d", id,
		lmd_job_state_name(s), stored);
}

#ifdef LM_TEST_HOOKS
static void die_now(struct lmd_farm_split *s)
{
	(void)s;
	kill(getpid(), SIGKILL);
}
#endif

/* The test build's lost part: part 1 of a job with seed 48879, on its
 * first delivery, kills its worker at its first estimate, or (where the
 * part ends before it publishes one) just before its partial is stored,
 * so that the hook fires on every run. */
static void part_hook(struct lmd_farm_split *split, const struct lmd_jobspec *js,
		      long long deliveries)
{
#ifdef LM_TEST_HOOKS
	if (js->params.seed == 48879 && split->part == 1 && deliveries == 1)
		split->before_store = die_now;
#else
	(void)split;
	(void)js;
	(void)deliveries;
#endif
}

/* A split part's estimate of the whole image: stored and combined (and
 * the lost part's hook, above, at its first). */
static void part_estimate(struct lmd_farm_worker *w, struct lmd_farm_split *split,
			  const struct lm_image *img, double fraction)
{
	lmd_farm_split_estimate(&w->r, split, img, fraction);
	if (split->before_store)
		split->before_store(split);
}

/* A frames job's frames stored as they come (fr); in the test build, a
 * frame task 1 of a job with seed 51966 kills its worker once its first
 * frame is stored final, on its first delivery (a worker lost mid-task). */
static void frames_push(struct lmd_farm_worker *w, struct lmd_farm_frames *fr,
			struct lmd_job *j, long long deliveries)
{
	lmd_farm_frames_push(fr, &w->r, j);
#ifdef LM_TEST_HOOKS
	if (lmd_job_spec(j)->params.seed == 51966 && fr->task == 1 && deliveries == 1 && fr->finals >= 1)
		kill(getpid(), SIGKILL);
#else
	(void)deliveries;
#endif
}

/* A frame task's end: done (the last task ends the job), or the job ends
 * failed or cancelled with it.  Then XACKs. */
static void task_end(struct lmd_farm_worker *w, const char *entry, struct lmd_job *j,
		     struct lmd_farm_frames *fr)
{
	struct lmd_job_snapshot snap;
	lmd_job_snapshot(j, &snap);
	enum lmd_job_state s = snap.state;
	const char *error = snap.error;
	struct lm_render_stats st = snap.stats;
	int rc = 0;
	if (s == LMD_DONE) {
		if ((rc = lmd_farm_frames_task_done(fr, &w->r, &st, w->me)) < 0) {
			if (w->r.refused[0]) /* an error reply: the job fails, saying why */
				fail_refused(w, entry, fr->id, 0);
			return; /* else unreachable: left pending */
		}
	} else {
		lmd_farm_frames_task_failed(fr, &w->r, lmd_job_state_name(s), error, w->me);
	}
	ack(w, entry);
	if (rc == 2) {
		atomic_fetch_add(&w->done, 1);
		count_done(w);
	} else if (s != LMD_DONE) {
		atomic_fetch_add(&w->failed, 1);
	}
	lmd_log(LMD_LOG_INFO, "farm frame task ended", "job=%s task=%d frames=%d..%d state=%s "
		"job_ended=%d", fr->id, fr->task, fr->t_first, fr->t_first + fr->t_count - 1,
		lmd_job_state_name(s), rc == 2);
}

/* Renders job id of entry here (split: a plan call or a part of a split
 * job, else NULL; fr: a frames job's frames, a task of them or all, else
 * NULL); stores everything, then XACKs.  Returns with the entry
 * unacknowledged when stopping. */
static void render(struct lmd_farm_worker *w, const char *entry, const char *id,
		   const struct lmd_jobspec *spec0, unsigned long long base,
		   struct lmd_farm_split *split, struct lmd_farm_frames *fr, long long deliveries)
{
	struct lmd_jobspec spec = *spec0;
	spec.params.split = split ? &split->ls : NULL;
	int task = fr && fr->task >= 0;
	if (task) { /* the task's frames, as a frames job of its own */
		spec.frames = 1;
		spec.params.frame_start = fr->t_first;
		spec.params.frame_end = fr->t_first + fr->t_count - 1;
		spec.params.frame_end_set = 1;
	}
	struct lmd_job *j = lmd_jobs_add_as(w->c.jobs, &spec, id);
	int part = split && split->part >= 0, sub = part || task;
	if (!j)
		return;
	if (lmd_queue_push(w->c.queue, j)) {
		lmd_jobs_remove(w->c.jobs, j);
		lmd_job_put(j);
		return;
	}
	set_current(w, id, part ? split->part : -1, task ? fr->task : -1);
	if (part) {
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s part_worker:%d %s", id, split->part,
					 w->me));
		lmd_farm_event(&w->r, id, NULL, "taken", "part %d by %s (delivery %lld)", split->part,
			       w->me, deliveries);
	} else if (task) { /* a tasked job's worker: the one that took a task last */
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s task_worker:%d %s worker %s", id,
					 fr->task, w->me, w->me));
		lmd_farm_event(&w->r, id, NULL, "taken", "task %d (frames %d..%d) by %s (delivery %lld)",
			       fr->task, fr->t_first, fr->t_first + fr->t_count - 1, w->me, deliveries);
	} else {
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s state running stage load progress 0 "
						"worker %s error %s",
					 id, w->me, ""));
		lmd_farm_event(&w->r, id, NULL, "taken", "by %s (delivery %lld)", w->me, deliveries);
	}
	reply_free(lmd_redis_cmd(&w->r, "HDEL lm:job:%s lost", id));
	if (split || task)
		reply_free(lmd_redis_cmd(&w->r, "HINCRBY lm:job:%s %s 1", id,
					 task ? "task_renders" : part ? "part_renders" : "plan_renders"));
	publish(w, id);
	lmd_log(LMD_LOG_INFO, "farm job taken", "job=%s entry=%s worker=%s part=%d task=%d", id,
		entry, w->me, split ? split->part : -2, fr ? fr->task : -2);
	double claim = w->c.claim_after, last_claim = lm_now(); /* options.c: > 0 */
	uint64_t seq = 0, last_v = 0;
	char stage[16] = "";
	struct lmd_job_snapshot snap;
	double progress = -1;
	int stopped = 0, exposure_sent = 0, rspec_sent = part;
	for (;;) {
		seq = lmd_job_wait_change(j, seq, 0.25);
		if (atomic_load(&w->stop) && !stopped) {
			stopped = 1;
			lmd_job_cancel(j);
		}
		if (w->r.refused[0] && !stopped && snap.state < LMD_DONE)
			lmd_job_cancel(j); /* Redis refuses its writes: no use going on (below) */
		lmd_job_snapshot(j, &snap);
		int fin = snap.state >= LMD_DONE;
		int changed = strcmp(stage, snap.stage) || snap.progress != progress;
		snprintf(stage, sizeof(stage), "%s", snap.stage);
		progress = snap.progress;
		if (stopped) {
			if (fin)
				break;
			continue;
		}
		struct lmd_jobspec rs;
		if (!rspec_sent && lmd_job_spec_copy(j, &rs)) {
			/* what it runs with (visibility, dmin...), for the api nodes */
			rs.params.split = NULL;
			if (task) { /* the job's range, not this task's; the first task's stays */
				rs.params.frame_start = spec0->params.frame_start;
				rs.params.frame_end = spec0->params.frame_end;
				rs.params.frame_end_set = spec0->params.frame_end_set;
			}
			reply_free(lmd_redis_cmd(&w->r, "%s lm:job:%s rspec %b", task ? "HSETNX" : "HSET",
						 id, (const char *)&rs, sizeof(rs)));
			char why[256];
			if (spec0->split >= 2 && !lm_split_applies(&rs.params, why, sizeof(why))) {
				char note[400];
				snprintf(note, sizeof(note), "split %d: rendered whole (%s)", spec0->split,
					 why);
				reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s note %s", id, note));
				lmd_farm_event(&w->r, id, NULL, "note", "%s", note);
			}
			rspec_sent = 1;
			changed = 1;
		}
		struct lmd_frame *f = lmd_job_frame(j);
		/* a part's last estimate comes just before its end: kept */
		int keep = !fin || (part && !split->reduced && snap.state == LMD_DONE);
		if (f && !exposure_sent && !isnan(f->exposure)) { /* before the image: see queue_redis.c */
			char ex[32];
			snprintf(ex, sizeof(ex), "%.9g", (double)f->exposure);
			const char *kv[] = { "exposure", ex };
			hset_live(w, id, 2, kv);
			exposure_sent = 1;
		}
		if (f && f->version > last_v && keep) {
			if (part) /* the part's share done: its progress in "columns" */
				part_estimate(w, split, f->img,
					      fin ? 1.0 : strcmp(stage, "columns") ? 0 : progress);
			else if (!fr) /* a frames job's images go by frame */
				store_image(w, id, f->img, base + f->version);
			last_v = f->version;
			changed = 1;
		}
		lmd_frame_put(f);
		if (fr) /* after the exposure: the api node encodes with it */
			frames_push(w, fr, j, deliveries);
		if (fin)
			break;
		if (changed && !sub) {
			char ps[32];
			snprintf(ps, sizeof(ps), "%.6f", progress);
			const char *kv[] = { "stage", stage, "progress", ps };
			hset_live(w, id, 4, kv);
			publish(w, id);
		}
		if (lm_now() - last_claim > claim / 3) {
			/* resets the entry's idle time: nobody takes it over */
			reply_free(lmd_redis_cmd(&w->r, "XCLAIM " LMD_FARM_STREAM " " LMD_FARM_GROUP
							" %s 0 %s JUSTID",
						 w->me, entry));
			redisReply *c = lmd_redis_cmd(&w->r, "HMGET lm:job:%s cancel state", id);
			if (c && c->type == REDIS_REPLY_ARRAY && c->elements == 2 &&
			    ((str_of(c->element[0]) && !strcmp(c->element[0]->str, "1")) ||
			     (task && str_of(c->element[1]) && (!strcmp(c->element[1]->str, "failed") ||
			      !strcmp(c->element[1]->str, "cancelled")))))
				lmd_job_cancel(j); /* a task of a job that ended: no use going on */
			reply_free(c);
			last_claim = lm_now();
		}
	}
	if (stopped) { /* left pending: another worker renders it */
		lmd_log(LMD_LOG_INFO, "farm job left for another worker", "job=%s", id);
		goto out;
	}
	if (w->r.refused[0]) {
		fail_refused(w, entry, id, split ? split->parts : 0);
		goto out;
	}
	lmd_job_snapshot(j, &snap);
	int done = snap.state == LMD_DONE;
	if (done && split && !part && split->plan_buf) {
		/* the plan: the parts go on the stream, the job's entry is done */
		if (lmd_farm_split_queue(&w->r, split) >= 0) {
			lmd_farm_event(&w->r, id, NULL, "split", "into %d parts (%zu columns) by %s",
				       split->parts, snap.stats.columns, w->me);
			publish(w, id);
			ack(w, entry);
			lmd_log(LMD_LOG_INFO, "farm job split", "job=%s parts=%d columns=%zu", id,
				split->parts, snap.stats.columns);
		} else if (w->r.refused[0]) {
			fail_refused(w, entry, id, split->parts);
		}
		goto out;
	}
	if (task) {
		frames_push(w, fr, j, deliveries); /* the last frames */
		task_end(w, entry, j, fr);
		goto out;
	}
	if (fr)
		frames_push(w, fr, j, deliveries);
	if (done && part && !split->reduced) { /* other parts still to come */
		lmd_farm_event(&w->r, id, NULL, "part_done", "part %d by %s", split->part, w->me);
		publish(w, id);
		ack(w, entry);
		lmd_log(LMD_LOG_INFO, "farm split part done", "job=%s part=%d", id, split->part);
		goto out;
	}
	store_end(w, entry, id, j, base, progress, split && (part || split->plan_buf) ? split : NULL);
out:
	set_current(w, NULL, -1, -1);
	lmd_jobs_remove(w->c.jobs, j);
	lmd_job_put(j);
}

/* Makes an uploaded scene another node took resident here (first use).
 * 0, or -1 with err set. */
static int fetch_scene(struct lmd_farm_worker *w, const char *scene, char *err, size_t errlen)
{
	if (lmd_scenes_exists(w->c.scenes, scene))
		return 0;
	int rc = -1;
	redisReply *m = lmd_redis_cmd(&w->r, "HMGET lm:scene:%s blob name", scene), *b = NULL;
	const char *blob = m && m->type == REDIS_REPLY_ARRAY && m->elements == 2
				   ? str_of(m->element[0]) : NULL;
	if (blob)
		b = lmd_redis_cmd(&w->r, "GET lm:blob:%s", blob);
	if (!str_of(b)) {
		snprintf(err, errlen, "scene '%s' is neither in the library nor uploaded to the farm",
			 scene);
		goto out;
	}
	char id[64], lerr[512];
	const char *name = str_of(m->element[1]) ? m->element[1]->str : "upload";
	int r = lmd_scenes_upload_as(w->c.scenes, b->str, b->len, name, scene, id, sizeof(id),
				     lerr, sizeof(lerr));
	if (r && !lmd_scenes_exists(w->c.scenes, scene)) {
		snprintf(err, errlen, "scene '%s' from the farm: %.400s", scene, lerr);
		goto out;
	}
	lmd_log(LMD_LOG_INFO, "farm scene loaded", "scene=%s blob=%s bytes=%zu", scene, blob, b->len);
	rc = 0;
out:
	reply_free(m);
	reply_free(b);
	return rc;
}

/* A frames job of a per-frame method whose range makes several tasks:
 * its tasks queued (farm_frames.h), 1; 0 when it renders whole; -1 with
 * err set when its range is not the scene's. */
static int frames_tasks(struct lmd_farm_worker *w, const char *id, const struct lmd_jobspec *js,
			char *err, size_t errlen)
{
	int first, count, per, tasks;
	if (!js->frames || js->params.method == LM_METHOD_TENSOR)
		return 0;
	struct lmd_scene_ref *ref = lmd_scenes_acquire(w->c.scenes, js->scene, err, errlen);
	if (!ref)
		return -1;
	int rc = lmd_farm_frames_plan(js, lmd_scene_ref_scene(ref), &first, &count, &per, &tasks,
				      err, errlen);
	lmd_scenes_release(w->c.scenes, ref);
	if (rc == 1 && lmd_farm_frames_queue(&w->r, id, first, count, per, tasks) >= 0) {
		publish(w, id);
		lmd_log(LMD_LOG_INFO, "farm frames job queued as tasks", "job=%s frames=%d..%d "
			"tasks=%d frames_per_task=%d", id, first, first + count - 1, tasks, per);
	} else if (rc == 1 && lmd_redis_why(&w->r, err, errlen)) {
		return -1; /* its tasks could not be queued: it ends failed, saying why */
	}
	return rc;
}

/* A job entry (part < 0, task < 0), a split job's part entry or a
 * frames job's task entry: decides whether to render it, and how. */
static void handle(struct lmd_farm_worker *w, const char *entry, const char *id, int part,
		   int task)
{
	atomic_fetch_add(&w->taken, 1);
	lmd_redis_clear(&w->r); /* what Redis refuses from here is this job's */
	redisReply *r = lmd_redis_cmd(&w->r, "HMGET lm:job:%s state cancel spec version wire "
					     "planned parts tasks",
				      id);
	if (!r)
		return; /* stopping */
	const char *state = r->type == REDIS_REPLY_ARRAY && r->elements == 8
				    ? str_of(r->element[0]) : NULL;
	char wire[64];
	lmd_farm_wire(wire, sizeof(wire));
	if (!state || !strcmp(state, "done") || !strcmp(state, "failed") ||
	    !strcmp(state, "cancelled") ||
	    (part < 0 && task < 0 && (str_of(r->element[5]) || str_of(r->element[7])))) {
		/* gone, finished already, or split already (its parts or
		 * tasks are on the stream): never rendered twice */
		ack(w, entry);
		goto out;
	}
	char dfield[32] = "deliveries";
	if (part >= 0)
		snprintf(dfield, sizeof(dfield), "deliveries:%d", part);
	else if (task >= 0)
		snprintf(dfield, sizeof(dfield), "tdeliveries:%d", task);
	redisReply *d = lmd_redis_cmd(&w->r, "HINCRBY lm:job:%s %s 1", id, dfield);
	long long n = d && d->type == REDIS_REPLY_INTEGER ? d->integer : 0;
	reply_free(d);
	int max = w->c.max_deliveries; /* options.c: >= 1 */
	int parts = str_of(r->element[6]) ? atoi(r->element[6]->str) : 0;
	const char *cancel = str_of(r->element[1]), *spec = str_of(r->element[2]);
	if (cancel && !strcmp(cancel, "1")) {
		end_unrendered(w, id, "cancelled", "");
	} else if (n > max) {
		char why[200], what[32] = "";
		if (part >= 0)
			snprintf(what, sizeof(what), "split part %d ", part);
		else if (task >= 0)
			snprintf(what, sizeof(what), "frame task %d ", task);
		snprintf(why, sizeof(why),
			 "%sdelivered %lld times, over --max-deliveries %d (its workers kept dying)",
			 what, n, max);
		atomic_fetch_add(&w->exceeded, 1);
		end_unrendered(w, id, "failed", why);
		lmd_log(LMD_LOG_WARN, "farm job over its deliveries", "job=%s part=%d deliveries=%lld",
			id, part, n);
	} else if (!spec || r->element[2]->len != sizeof(struct lmd_jobspec) ||
		   !str_of(r->element[4]) || strcmp(r->element[4]->str, wire)) {
		char why[256];
		snprintf(why, sizeof(why),
			 "the job was queued by another build of lumatrixd (wire %.80s, this "
			 "worker's %s): run the same build on every node",
			 str_of(r->element[4]) ? r->element[4]->str : "none", wire);
		end_unrendered(w, id, "failed", why);
	} else if (task >= 0 && !str_of(r->element[7])) {
		end_unrendered(w, id, "failed", "a frame task entry of a job that is not split into "
			       "frame tasks");
	} else if (part >= 0 && (parts < 2 || parts > LM_SPLIT_MAX || part >= parts)) {
		end_unrendered(w, id, "failed", "a split part entry of a job that is not split");
	} else {
		struct lmd_jobspec js;
		struct lmd_farm_split split;
		char err[600];
		int rc;
		memcpy(&js, spec, sizeof(js));
		js.params.split = NULL; /* another process's pointer */
#ifdef LM_TEST_HOOKS
		/* test build only: the poison job (seed 57005) kills its worker
		 * every time it is delivered, as a crashing render would */
		if (js.params.seed == 57005)
			kill(getpid(), SIGKILL);
#endif
		if (fetch_scene(w, js.scene, err, sizeof(err))) {
			end_unrendered(w, id, "failed", err);
			goto acked;
		}
		const char *vs = str_of(r->element[3]);
		unsigned long long base = vs ? strtoull(vs, NULL, 10) : 0;
		long ttl = (long)(w->c.retention > 1 ? w->c.retention : 1);
		struct lmd_farm_frames fr;
		int frames = js.frames || js.params.method == LM_METHOD_TENSOR;
		if (frames)
			js.split = 0; /* a frames job's tasks are its frames (farm_frames.h) */
		if (task >= 0) {
			if (lmd_farm_frames_task_init(&fr, &w->r, id, task, ttl, err, sizeof(err))) {
				lmd_farm_frames_release(&fr);
				end_unrendered(w, id, "failed", err);
				goto acked;
			}
			render(w, entry, id, &js, base, NULL, &fr, n);
			lmd_farm_frames_release(&fr);
		} else if (frames && (rc = frames_tasks(w, id, &js, err, sizeof(err))) != 0) {
			if (rc < 0)
				end_unrendered(w, id, "failed", err);
			goto acked; /* its tasks render it */
		} else if (frames) {
			lmd_farm_frames_whole_init(&fr, id, ttl);
			render(w, entry, id, &js, base, NULL, &fr, n);
			lmd_farm_frames_release(&fr);
		} else if (part >= 0) {
			if (lmd_farm_split_part_init(&split, &w->r, id, parts, part, &w->url, &w->stop,
						     err, sizeof(err))) {
				lmd_farm_split_release(&split);
				end_unrendered(w, id, "failed", err);
				goto acked;
			}
			part_hook(&split, &js, n);
			render(w, entry, id, &js, base, &split, NULL, n);
			lmd_farm_split_release(&split);
		} else if (js.split >= 2) {
			lmd_farm_split_plan_init(&split, id, js.split);
			render(w, entry, id, &js, base, &split, NULL, n);
			lmd_farm_split_release(&split);
		} else {
			render(w, entry, id, &js, base, NULL, NULL, n);
		}
		goto out;
	}
acked:
	if (parts >= 2) /* ended without rendering: its split keys go */
		lmd_farm_split_cleanup(&w->r, id, parts);
	ack(w, entry);
out:
	reply_free(r);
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
			handle(w, entry, id, part, task);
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
			handle(w, entry, id, part, task);
		else if (got) /* an entry with no job id: nothing to render */
			ack(w, entry);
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

void lmd_farm_wire(char *buf, size_t len)
{
	snprintf(buf, len, "lmwire/%d/spec=%zu/params=%zu/stats=%zu/at=%zu,%zu,%zu",
		 LMD_FARM_WIRE_FORMAT, sizeof(struct lmd_jobspec), sizeof(struct lm_render_params),
		 sizeof(struct lm_render_stats), offsetof(struct lmd_jobspec, exposure),
		 offsetof(struct lm_render_params, seed),
		 offsetof(struct lm_render_params, preview_columns));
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
