/* queue_redis.c -- the farm's api backend (farm.h): submissions into the
 * Redis stream, and the node's job table kept a mirror of Redis.
 *
 * Threads: HTTP threads call push and deleted, sharing one connection
 * under q->mu, one attempt each (a handler never waits out a Redis
 * restart: the submission gets 503).  The sync thread owns two more
 * connections: one subscribed to lm:job, one for reading jobs.  It is
 * woken by messages only (never polls); after every (re)subscription it
 * reads every job in lm:jobs once, so changes published while it was
 * disconnected are not missed.
 */
#include "queue_redis_local.h"
#include "farm_frames.h"
#include "image.h"
#include "jobs.h"
#include "log.h"
#include "queue.h"
#include "util.h"

#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <sys/socket.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static struct seen *seen_of(struct rq *q, const char *id)
{
	for (size_t i = 0; i < q->nseen; i++)
		if (!strcmp(q->seen[i].id, id))
			return &q->seen[i];
	if (q->nseen == q->capseen) {
		size_t cap = q->capseen ? q->capseen * 2 : 64;
		struct seen *s = realloc(q->seen, cap * sizeof(*s));
		if (!s)
			return NULL;
		q->seen = s;
		q->capseen = cap;
	}
	struct seen *s = &q->seen[q->nseen++];
	snprintf(s->id, sizeof(s->id), "%s", id);
	s->version = 0;
	s->fv = NULL;
	return s;
}

/* Forgets id's applied version: once the mirror holds the job's end, it
 * never applies that job's hash again (sync_locked), so the list holds
 * only jobs still running. */
static void seen_drop(struct rq *q, const char *id)
{
	for (size_t i = 0; i < q->nseen; i++)
		if (!strcmp(q->seen[i].id, id)) {
			free(q->seen[i].fv);
			q->seen[i] = q->seen[--q->nseen];
			return;
		}
}

static enum lmd_job_state state_parse(const char *s)
{
	for (int i = 0; i < LMD_NSTATES; i++)
		if (!strcmp(s, lmd_job_state_name((enum lmd_job_state)i)))
			return (enum lmd_job_state)i;
	return LMD_QUEUED;
}

/* What the worker runs the job with (its field rspec), applied once, as
 * the mirror's resolved parameters (ignored extensions first: a resolved
 * document lists them). */
static void apply_rspec(struct lmd_job *j, const redisReply *rspec)
{
	struct lmd_jobspec rs;
	if (str_of(rspec) && rspec->len == sizeof(rs) && !lmd_job_spec_copy(j, &rs)) {
		memcpy(&rs, rspec->str, sizeof(rs));
		lmd_jobspec_unbind(&rs); /* another process's pointers */
		struct lm_render_params *rp = &rs.params;
		if (rs.ignored_extensions[0])
			lmd_job_ignored_extensions(j, rs.ignored_extensions);
		lmd_job_resolve(j, rp, rs.visibility_why[0] ? rs.visibility_why : NULL,
				rs.default_light, rs.exposure);
	}
}

/* The job's latest image (version v) from Redis into the mirror (final:
 * the job is done), its version noted in sn. */
static void apply_image(struct lmd_redis *c, const char *id, struct lmd_job *j, int final,
			unsigned long long v, struct seen *sn)
{
	redisReply *f = lmd_redis_cmd(c, "GET lm:job:%s:f32", id);
	if (f && f->type == REDIS_REPLY_STRING && f->len >= 8) {
		int32_t wh[2];
		memcpy(wh, f->str, 8);
		struct lm_image img = { .width = wh[0], .height = wh[1] };
		if (wh[0] > 0 && wh[1] > 0 &&
		    f->len == 8 + (size_t)wh[0] * wh[1] * 3 * sizeof(float)) {
			img.rgb = (float *)(void *)(f->str + 8);
			lmd_job_publish(j, &img, final);
			sn->version = v;
		}
	}
	if (f)
		freeReplyObject(f);
}

/* Applies lm:job:ID to the mirror over connection c, creating the job if
 * this node has not seen it.  sync_mu held. */
static void sync_locked(struct rq *q, struct lmd_redis *c, const char *id)
{
	char wire[64];
	lmd_farm_wire(wire, sizeof(wire));
	redisReply *r = lmd_redis_cmd(c,
				      "HMGET lm:job:%s spec state stage progress error version stats "
				      "wire exposure frames worker deliveries owner events rspec "
				      "note lost created",
				      id);
	if (!r || r->type != REDIS_REPLY_ARRAY || r->elements != 18)
		goto out;
	redisReply **e = r->element;
	const char *state_s = str_of(e[1]);
	if (!state_s) { /* gone (expired, deleted): out of the job list too */
		seen_drop(q, id);
		redisReply *z = lmd_redis_cmd(c, "ZREM lm:jobs %s", id);
		if (z)
			freeReplyObject(z);
		goto out;
	}
	if (!str_of(e[7]) || strcmp(e[7]->str, wire) || !str_of(e[0]) ||
	    e[0]->len != sizeof(struct lmd_jobspec)) {
		lmd_log(LMD_LOG_WARN, "farm job from another build skipped",
			"job=%s wire=\"%s\" mine=\"%s\"", id, str_of(e[7]) ? e[7]->str : "none",
			wire);
		goto out;
	}
	struct lmd_job *j = lmd_jobs_get(q->jobs, id);
	if (!j) {
		struct lmd_jobspec spec;
		memcpy(&spec, e[0]->str, sizeof(spec));
		j = lmd_jobs_add_as(q->jobs, &spec, id);
		if (!j)
			goto out;
	}
	/* who, how often, the log; then what it runs with, once resolved */
	lmd_job_farm_update(j, str_of(e[10]), str_of(e[11]) ? atol(e[11]->str) : -1, str_of(e[12]),
			    str_of(e[13]), str_of(e[15]), str_of(e[16]) ? e[16]->str : "",
			    str_of(e[17]) ? atof(e[17]->str) : 0);
	apply_rspec(j, e[14]);
	enum lmd_job_state s = state_parse(state_s);
	struct lmd_job_snapshot snap;
	lmd_job_snapshot(j, &snap);
	enum lmd_job_state mine = snap.state;
	double mine_progress = snap.progress;
	const char *mine_stage = snap.stage;
	if (mine >= LMD_DONE)
		goto put; /* finished here already */
	if (s != LMD_QUEUED && s != LMD_CANCELLED && mine == LMD_QUEUED)
		lmd_job_start(j);
	const char *stage = str_of(e[2]);
	double progress = str_of(e[3]) ? atof(e[3]->str) : 0;
	if (s == LMD_RUNNING && stage && (strcmp(stage, mine_stage) || progress > mine_progress))
		lmd_job_stage(j, stage, progress);
	unsigned long long v = str_of(e[5]) ? strtoull(e[5]->str, NULL, 10) : 0;
	if (str_of(e[8])) /* the scene's, resolved by the worker */
		lmd_job_exposure(j, strtof(e[8]->str, NULL));
	struct seen *sn = seen_of(q, id);
	const char *frames = str_of(e[9]);
	if (sn && frames) /* a frames job: every frame (farm_frames.h); the main image follows */
		lmd_farm_frames_mirror(c, id, j, frames, &sn->fv);
	else if (sn && v > sn->version)
		apply_image(c, id, j, s == LMD_DONE, v, sn);
	if (s >= LMD_DONE) {
		struct lm_render_stats st;
		int has = str_of(e[6]) && e[6]->len == sizeof(st);
		if (has)
			memcpy(&st, e[6]->str, sizeof(st));
		const char *err = str_of(e[4]);
		lmd_job_finish(j, s, err && *err ? err : NULL, has ? &st : NULL);
		seen_drop(q, id);
	}
put:
	lmd_job_put(j);
out:
	if (r)
		freeReplyObject(r);
}

static void sync_one(struct rq *q, const char *id)
{
	pthread_mutex_lock(&q->sync_mu);
	sync_locked(q, &q->rd, id);
	pthread_mutex_unlock(&q->sync_mu);
}

/* An HTTP thread's unknown id: one attempt to find it in Redis. */
static int rq_lookup(void *impl, const char *id)
{
	struct rq *q = impl;
	int found = 0;
	pthread_mutex_lock(&q->mu);
	redisReply *r = lmd_redis_cmd_once(&q->cmd, "EXISTS lm:job:%s", id);
	if (r && r->type == REDIS_REPLY_INTEGER && r->integer == 1) {
		pthread_mutex_lock(&q->sync_mu);
		sync_locked(q, &q->cmd, id);
		pthread_mutex_unlock(&q->sync_mu);
		struct lmd_job *j = lmd_jobs_get(q->jobs, id);
		found = j != NULL;
		if (j)
			lmd_job_put(j);
	}
	if (r)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
	return found;
}

static void sync_all(struct rq *q)
{
	redisReply *r = lmd_redis_cmd(&q->rd, "ZRANGE lm:jobs 0 -1");
	if (r && r->type == REDIS_REPLY_ARRAY)
		for (size_t i = 0; i < r->elements && !atomic_load(&q->stop); i++)
			if (str_of(r->element[i]))
				sync_one(q, r->element[i]->str);
	if (r)
		freeReplyObject(r);
}

static void *sync_main(void *arg)
{
	struct rq *q = arg;
	while (!atomic_load(&q->stop)) {
		redisReply *r = lmd_redis_cmd(&q->sub, "SUBSCRIBE lm:job");
		if (!r)
			break; /* stopping */
		if (r->type == REDIS_REPLY_ERROR) { /* refused (logged): never wait on it */
			freeReplyObject(r);
			lmd_redis_close(&q->sub);
			lmd_redis_backoff(6);
			continue;
		}
		freeReplyObject(r);
		sync_all(q);
		while ((r = lmd_redis_read(&q->sub)) != NULL) {
			if (r->type == REDIS_REPLY_ARRAY && r->elements == 3 &&
			    str_of(r->element[2]) && r->element[2]->str[0])
				sync_one(q, r->element[2]->str);
			freeReplyObject(r);
			if (atomic_load(&q->stop))
				break;
		}
		if (!atomic_load(&q->stop))
			lmd_log(LMD_LOG_WARN, "redis subscription lost; reconnecting", NULL);
	}
	return NULL;
}

/* A heartbeat hash's field as JSON: numbers for the counts and times. */
static json_t *worker_field(const char *k, const char *v)
{
	static const char *const ints[] = { "pid", "threads", "render_threads", "jobs_done",
					    "jobs_failed", "takeovers" };
	for (size_t i = 0; i < sizeof(ints) / sizeof(ints[0]); i++)
		if (!strcmp(k, ints[i]))
			return json_integer(atoll(v));
	if (!strcmp(k, "started") || !strcmp(k, "seen"))
		return json_real(atof(v));
	return json_string(v);
}

/* GET /v1/workers: every worker seen within the retention time, its
 * heartbeat's fields, "lost" for one whose heartbeat is gone. */
static json_t *rq_workers(void *impl)
{
	struct rq *q = impl;
	json_t *a = NULL;
	pthread_mutex_lock(&q->mu);
	redisReply *z = lmd_redis_cmd_once(&q->cmd, "ZRANGE lm:workers 0 -1 WITHSCORES");
	if (!z || z->type != REDIS_REPLY_ARRAY)
		goto out;
	a = json_array();
	double now = wall_now();
	for (size_t i = 0; i + 1 < z->elements; i += 2) {
		const char *name = str_of(z->element[i]), *score = str_of(z->element[i + 1]);
		if (!name || !score)
			continue;
		redisReply *h = lmd_redis_cmd_once(&q->cmd, "HGETALL lm:worker:%s", name);
		json_t *o = json_object();
		json_object_set_new(o, "name", json_string(name));
		if (h && h->type == REDIS_REPLY_ARRAY && h->elements >= 2) {
			for (size_t k = 0; k + 1 < h->elements; k += 2)
				if (str_of(h->element[k]) && str_of(h->element[k + 1]) &&
				    strcmp(h->element[k]->str, "name"))
					json_object_set_new(o, h->element[k]->str,
							    worker_field(h->element[k]->str,
									 h->element[k + 1]->str));
		} else {
			json_object_set_new(o, "state", json_string("lost"));
			json_object_set_new(o, "seen", json_real(atof(score)));
		}
		json_object_set_new(o, "seconds_since_heartbeat",
				    json_real(now - json_number_value(json_object_get(o, "seen"))));
		json_array_append_new(a, o);
		if (h)
			freeReplyObject(h);
	}
out:
	if (z)
		freeReplyObject(z);
	pthread_mutex_unlock(&q->mu);
	return a;
}

/* Why this thread's last push or upload failed, for the client. */
static __thread char refusal[600];

static void rq_refusal(void *impl, char *buf, size_t len)
{
	(void)impl;
	snprintf(buf, len, "%s", refusal);
}

/* A refused push or upload: its errno, refusal[] in words, logged. */
static int refused(struct rq *q, redisReply *r, const char *what, const char *id)
{
	int oom = lmd_redis_is_oom(r);
	if (oom)
		lmd_redis_oom_words(&q->cmd, refusal, sizeof(refusal));
	else if (r)
		snprintf(refusal, sizeof(refusal), "Redis refused the %s: %.400s", what, r->str);
	else
		refusal[0] = 0; /* unreachable: the caller says so */
	lmd_log(LMD_LOG_WARN, oom ? "redis is out of memory: refused" : "redis refused",
		"what=%s id=%s error=\"%s\"", what, id, r ? r->str : "unreachable");
	return oom ? -ENOSPC : -EIO;
}

/* A submission, in one script: the job's hash, its place in lm:jobs, its
 * stream entry and the message, all or none (Redis refuses the script at
 * its first write when it is at maxmemory, and a crash replays it whole
 * from the AOF). */
static int rq_push(void *impl, struct lmd_job *j)
{
	struct rq *q = impl;
	static const char lua[] =
		"redis.call('HSET', KEYS[1], 'spec', ARGV[1], 'wire', ARGV[2], 'state', 'queued', "
		"  'stage', 'queued', 'created', ARGV[3], 'owner', ARGV[5], 'events', ARGV[6]) "
		"redis.call('ZADD', KEYS[2], ARGV[3], ARGV[4]) "
		"redis.call('XADD', KEYS[3], '*', 'id', ARGV[4]) "
		"redis.call('PUBLISH', 'lm:job', ARGV[4]) return 1";
	char wire[64], key[96], created[32];
	lmd_farm_wire(wire, sizeof(wire));
	snprintf(key, sizeof(key), "lm:job:%s", lmd_job_id(j));
	snprintf(created, sizeof(created), "%.3f", lmd_job_created(j));
	char ev[256], host[128] = "?";
	gethostname(host, sizeof(host) - 1);
	snprintf(ev, sizeof(ev), "%.3f\tqueued\t%s%s%son api node %s:%ld\n", lmd_job_created(j),
		 j->owner[0] ? "by " : "", j->owner, j->owner[0] ? " " : "", host, (long)getpid());
	const char *argv[] = { "EVAL", lua, "3", key, "lm:jobs", LMD_FARM_STREAM,
			       (const char *)lmd_job_spec(j), wire, created, lmd_job_id(j), j->owner,
			       ev };
	size_t lens[12];
	for (int i = 0; i < 12; i++)
		lens[i] = strlen(argv[i]);
	lens[6] = sizeof(struct lmd_jobspec);
	refusal[0] = 0;
	pthread_mutex_lock(&q->mu);
	redisReply *r = NULL;
	for (int i = 0; i < 2 && !r; i++) { /* one reconnect, as lmd_redis_cmd_once */
		char err[256];
		if (lmd_redis_connect(&q->cmd, err, sizeof(err)))
			break;
		r = lmd_redis_cmdv_once(&q->cmd, 12, argv, lens);
	}
	int rc = 0;
	if (!r || r->type != REDIS_REPLY_INTEGER)
		rc = r ? refused(q, r, "job", lmd_job_id(j)) : -EIO;
	if (r)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
	if (rc == -EIO && !refusal[0])
		lmd_log(LMD_LOG_WARN, "cannot queue the job in redis", "job=%s", lmd_job_id(j));
	return rc;
}

/* DELETE: a removed (finished) job's keys go; a cancelled one is marked
 * (a still-queued one ends cancelled at once, atomically against a worker
 * taking it) and every worker told. */
static void rq_deleted(void *impl, struct lmd_job *j, int removed)
{
	struct rq *q = impl;
	static const char cancel_lua[] = /* even at maxmemory: a few bytes */
		"#!lua flags=allow-oom\n"
		"redis.call('HSET', KEYS[1], 'cancel', '1') "
		"if redis.call('HGET', KEYS[1], 'state') == 'queued' then "
		"  redis.call('HSET', KEYS[1], 'state', 'cancelled', 'stage', 'cancelled') end "
		"redis.call('PUBLISH', 'lm:cancel', ARGV[1]) "
		"redis.call('PUBLISH', 'lm:job', ARGV[1]) return 1";
	pthread_mutex_lock(&q->mu);
	redisReply *r = removed ? lmd_redis_cmd_once(&q->cmd, "DEL lm:job:%s lm:job:%s:f32 "
							      "lm:job:%s:exr",
						     lmd_job_id(j), lmd_job_id(j), lmd_job_id(j))
				: lmd_redis_cmd_once(&q->cmd, "EVAL %s 1 lm:job:%s %s", cancel_lua,
						     lmd_job_id(j), lmd_job_id(j));
	if (lmd_redis_failed(r)) /* the job's end or its cancel is not in Redis */
		lmd_log(LMD_LOG_WARN, removed ? "cannot delete the job in redis"
					      : "cannot cancel the job in redis",
			"job=%s error=\"%s\"", lmd_job_id(j), r ? r->str : "unreachable");
	if (r)
		freeReplyObject(r);
	if (removed && (r = lmd_redis_cmd_once(&q->cmd, "ZREM lm:jobs %s", lmd_job_id(j))) != NULL)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
}

/* An upload: its bytes once under their SHA-1 (Redis computes it), and
 * the id naming them, for workers to load on first use.  0, or -ENOSPC
 * (Redis at maxmemory) / -EIO with refusal[] set. */
static int rq_uploaded(void *impl, const char *id, const char *name, const void *glb, size_t len)
{
	struct rq *q = impl;
	static const char lua[] =
		"local h = redis.sha1hex(ARGV[1]) "
		"redis.call('SET', 'lm:blob:' .. h, ARGV[1], 'NX') "
		"redis.call('HSET', KEYS[1], 'blob', h, 'name', ARGV[2]) return h";
	char key[128];
	snprintf(key, sizeof(key), "lm:scene:%s", id);
	const char *argv[] = { "EVAL", lua, "1", key, glb, name };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), len, strlen(name) };
	refusal[0] = 0;
	pthread_mutex_lock(&q->mu);
	redisReply *r = NULL;
	for (int i = 0; i < 2 && !r; i++) { /* one reconnect, as for the other commands */
		char err[256];
		if (lmd_redis_connect(&q->cmd, err, sizeof(err)))
			break;
		r = lmd_redis_cmdv_once(&q->cmd, 6, argv, lens);
	}
	int rc = 0;
	if (!r || r->type == REDIS_REPLY_ERROR) {
		rc = r ? refused(q, r, "upload", id) : -EIO;
		if (!r)
			snprintf(refusal, sizeof(refusal), "Redis is unreachable (the farm's store of "
				 "uploads); retry later");
		lmd_log(LMD_LOG_WARN, "cannot store the upload in redis", "scene=%s error=\"%s\"",
			id, r ? r->str : "unreachable");
	}
	if (r)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
	return rc;
}

/* POST naming a scene this node never saw: one attempt to find an upload
 * another api node stored. */
static int rq_scene_known(void *impl, const char *id)
{
	struct rq *q = impl;
	pthread_mutex_lock(&q->mu);
	redisReply *r = lmd_redis_cmd_once(&q->cmd, "EXISTS lm:scene:%s", id);
	int known = r && r->type == REDIS_REPLY_INTEGER && r->integer == 1;
	if (r)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
	return known;
}

static struct lmd_job *rq_pop(void *impl)
{
	(void)impl; /* an api node renders nothing */
	return NULL;
}

static size_t rq_length(void *impl)
{
	struct rq *q = impl;
	size_t n = 0;
	pthread_mutex_lock(&q->mu);
	redisReply *r = lmd_redis_cmd_once(&q->cmd, "XLEN " LMD_FARM_STREAM);
	if (r && r->type == REDIS_REPLY_INTEGER)
		n = (size_t)r->integer;
	if (r)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
	return n;
}

static void rq_close(void *impl)
{
	struct rq *q = impl;
	atomic_store(&q->stop, 1);
	pthread_mutex_lock(&q->mu); /* wakes the subscriber; never long: shutdown is bounded */
	redisReply *r = NULL;
	if (q->cmd.c) { /* one try on the open connection, 200 ms at most: no reconnecting */
		redisSetTimeout(q->cmd.c, (struct timeval){ 0, 200000 });
		r = redisCommand(q->cmd.c, "PUBLISH lm:job %s", "");
		if (!r)
			lmd_redis_close(&q->cmd);
	}
	if (r)
		freeReplyObject(r);
	pthread_mutex_unlock(&q->mu);
}

static struct lmd_job *rq_drain(void *impl)
{
	(void)impl; /* queued jobs stay in Redis for the workers */
	return NULL;
}

/* Joins t within secs; 0, or -1 when it still runs (stuck on Redis). */
static int join_within(pthread_t t, double secs)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	ts.tv_sec += (time_t)secs;
	ts.tv_nsec += (long)((secs - (double)(time_t)secs) * 1e9);
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	return pthread_timedjoin_np(t, NULL, &ts) ? -1 : 0;
}

static void rq_destroy(void *impl)
{
	struct rq *q = impl;
	if (q->started) {
		rq_close(q);
		/* a subscriber blocked on a hung Redis is woken by its socket's
		 * shutdown (the fd stays open until the thread is done with it) */
		if (q->sub.c && q->sub.c->fd >= 0)
			shutdown(q->sub.c->fd, SHUT_RDWR);
		double t0 = lm_now(); /* both within 0.8 s together */
		int stuck = join_within(q->thread, 0.8);
		double left = 0.8 - (lm_now() - t0);
		if (q->rstarted && join_within(q->rthread, left > 0.01 ? left : 0.01))
			stuck = 1;
		if (stuck) { /* left to the process's exit, with what they use */
			lmd_log(LMD_LOG_WARN, "farm sync threads still waiting on redis at "
				"shutdown; leaving them", NULL);
			return;
		}
	} else if (q->rstarted) {
		atomic_store(&q->stop, 1);
		pthread_join(q->rthread, NULL);
	}
	lmd_redis_close(&q->rec);
	free(q->orphans);
	lmd_redis_close(&q->cmd);
	lmd_redis_close(&q->sub);
	lmd_redis_close(&q->rd);
	pthread_mutex_destroy(&q->mu);
	pthread_mutex_destroy(&q->sync_mu);
	for (size_t i = 0; i < q->nseen; i++)
		free(q->seen[i].fv);
	free(q->seen);
	free(q);
}

static const struct lmd_queue_ops redis_ops = {
	.name = "redis", .push = rq_push, .pop = rq_pop, .length = rq_length,
	.close = rq_close, .drain = rq_drain, .destroy = rq_destroy, .deleted = rq_deleted,
	.uploaded = rq_uploaded, .lookup = rq_lookup, .scene_known = rq_scene_known,
	.workers = rq_workers,
	.refusal = rq_refusal,
};

int lmd_queue_redis_init(struct lmd_queue *out, const struct lmd_redis_url *url,
			 struct lmd_jobs *jobs, double claim_after, double retention, char *err,
			 size_t errlen)
{
	struct rq *q = calloc(1, sizeof(*q));
	if (!q) {
		snprintf(err, errlen, "out of memory");
		return -ENOMEM;
	}
	q->jobs = jobs;
	q->claim_after = claim_after > 0 ? claim_after : 30;
	q->retention = retention;
	pthread_mutex_init(&q->mu, NULL);
	pthread_mutex_init(&q->sync_mu, NULL);
	lmd_redis_init(&q->cmd, url, NULL);
	lmd_redis_init(&q->sub, url, &q->stop);
	lmd_redis_init(&q->rd, url, &q->stop);
	lmd_redis_init(&q->rec, url, &q->stop);
	q->sub.timeout_ms = -1; /* a subscriber waits for messages as long as they take */
	/* Redis unreachable now is no reason not to start: the threads
	 * retry, /healthz says why (redis_conn.h), submissions get 503 */
	char cerr[512];
	if (lmd_redis_connect(&q->cmd, cerr, sizeof(cerr)) == 0) {
		/* the group exists before the first entry, so no worker misses one;
		 * a refusal (NOPERM: the ACL) is a configuration error */
		redisReply *r = redisCommand(q->cmd.c, "XGROUP CREATE " LMD_FARM_STREAM " "
						       LMD_FARM_GROUP " 0 MKSTREAM");
		if (lmd_redis_failed(r) && !(r && !strncmp(r->str, "BUSYGROUP", 9))) {
			snprintf(err, errlen, "redis: XGROUP CREATE " LMD_FARM_STREAM ": %s",
				 r ? r->str : "no reply");
			if (r)
				freeReplyObject(r);
			rq_destroy(q);
			return -EIO;
		}
		if (r)
			freeReplyObject(r);
	}
	if (pthread_create(&q->rthread, NULL, lmd_farm_reconcile_main, q)) {
		snprintf(err, errlen, "cannot start the reconciler thread");
		rq_destroy(q);
		return -EAGAIN;
	}
	q->rstarted = 1;
	if (pthread_create(&q->thread, NULL, sync_main, q)) {
		snprintf(err, errlen, "cannot start the sync thread");
		rq_destroy(q);
		return -EAGAIN;
	}
	q->started = 1;
	out->ops = &redis_ops;
	out->impl = q;
	return 0;
}
