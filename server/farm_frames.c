/* farm_frames.c -- frames jobs on the farm; see farm_frames.h. */
#include "farm_frames.h"
#include "farm.h"
#include "frames.h"
#include "image.h"
#include "jobs.h"
#include "log.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *str_of(const redisReply *r)
{
	return r && r->type == REDIS_REPLY_STRING ? r->str : NULL;
}

static void reply_free(redisReply *r)
{
	if (r)
		freeReplyObject(r);
}

/* An EVAL of lua with nkeys keys then args (argv[i] of lens[i] bytes;
 * lens NULL: strings).  The reply's integer, or -1. */
static long long eval(struct lmd_redis *r, const char *lua, int n, const char **args,
		      const size_t *lens, int nkeys)
{
	const char *argv[16];
	size_t alen[16];
	char nk[8];
	if (n > 13)
		return -1;
	snprintf(nk, sizeof(nk), "%d", nkeys);
	argv[0] = "EVAL", alen[0] = 4;
	argv[1] = lua, alen[1] = strlen(lua);
	argv[2] = nk, alen[2] = strlen(nk);
	for (int i = 0; i < n; i++) {
		argv[3 + i] = args[i];
		alen[3 + i] = lens && lens[i] != (size_t)-1 ? lens[i] : strlen(args[i]);
	}
	redisReply *rep = lmd_redis_cmdv(r, 3 + n, argv, alen);
	long long v = rep && rep->type == REDIS_REPLY_INTEGER ? rep->integer : -1;
	if (rep && rep->type == REDIS_REPLY_ERROR)
		lmd_log(LMD_LOG_WARN, "farm frames script refused", "error=\"%s\"", rep->str);
	reply_free(rep);
	return v;
}

/* (no state: the job's keys expired or were deleted; a late worker's
 * writes must not make them again without a TTL) */
#define FINAL_STATE "local s = redis.call('HGET', KEYS[1], 'state') " \
	"if not s or s == 'done' or s == 'failed' or s == 'cancelled' then return 0 end "

int lmd_farm_frames_plan(const struct lmd_jobspec *js, const struct lm_scene *sc, int *first,
			 int *count, int *per, int *tasks, char *err, size_t errlen)
{
	int last;
	if (!js->frames || js->params.method == LM_METHOD_TENSOR)
		return 0;
	if (lm_frames_range(sc, &js->params, first, &last, err, errlen))
		return -1;
	*count = last - *first + 1;
	*per = js->frames_per_task > 0 ? js->frames_per_task
				       : (*count + LMD_FARM_FRAMES_TASKS - 1) / LMD_FARM_FRAMES_TASKS;
	*tasks = (*count + *per - 1) / *per;
	return *tasks >= 2;
}

int lmd_farm_frames_queue(struct lmd_redis *r, const char *id, int first, int count, int per,
			  int tasks)
{
	static const char lua[] =
		FINAL_STATE
		"if redis.call('HSETNX', KEYS[1], 'tasks', ARGV[4]) == 0 then return 0 end "
		"redis.call('HSET', KEYS[1], 'frames', ARGV[1] .. ' ' .. ARGV[2], "
		"  'frames_per_task', ARGV[3], 'state', 'running', 'stage', 'load', 'progress', '0') "
		"for k = 0, tonumber(ARGV[4]) - 1 do "
		"  redis.call('XADD', KEYS[2], '*', 'id', ARGV[5], 'task', tostring(k)) end "
		"return 1";
	char key[96], a[16], n[16], p[16], t[16];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(a, sizeof(a), "%d", first);
	snprintf(n, sizeof(n), "%d", count);
	snprintf(p, sizeof(p), "%d", per);
	snprintf(t, sizeof(t), "%d", tasks);
	const char *args[] = { key, LMD_FARM_STREAM, a, n, p, t, id };
	return eval(r, lua, 7, args, NULL, 2);
}

int lmd_farm_frames_task_init(struct lmd_farm_frames *t, struct lmd_redis *r, const char *id,
			      int task, long ttl, char *err, size_t errlen)
{
	memset(t, 0, sizeof(*t));
	snprintf(t->id, sizeof(t->id), "%s", id);
	t->task = task;
	t->ttl = ttl;
	redisReply *h = lmd_redis_cmd(r, "HMGET lm:job:%s frames frames_per_task tasks", id);
	int per = 0, rc = -1;
	if (h && h->type == REDIS_REPLY_ARRAY && h->elements == 3 && str_of(h->element[0]) &&
	    str_of(h->element[1]) && str_of(h->element[2]) &&
	    sscanf(h->element[0]->str, "%d %d", &t->first, &t->count) == 2) {
		per = atoi(h->element[1]->str);
		t->tasks = atoi(h->element[2]->str);
	}
	reply_free(h);
	if (t->count < 1 || per < 1 || t->tasks < 2 || task < 0 || task >= t->tasks) {
		snprintf(err, errlen, "frame task %d: the job is not split into frame tasks", task);
		return -1;
	}
	t->t_first = t->first + task * per;
	t->t_count = t->first + t->count - t->t_first;
	t->t_count = t->t_count < per ? t->t_count : per;
	if (t->t_count < 1) {
		snprintf(err, errlen, "frame task %d: no frames of %d..%d", task, t->first,
			 t->first + t->count - 1);
		return -1;
	}
	t->ranged = 1;
	if (!(t->sent = calloc((size_t)t->t_count, sizeof(*t->sent)))) {
		snprintf(err, errlen, "out of memory");
		return -1;
	}
	rc = 0;
	return rc;
}

void lmd_farm_frames_whole_init(struct lmd_farm_frames *t, const char *id, long ttl)
{
	memset(t, 0, sizeof(*t));
	snprintf(t->id, sizeof(t->id), "%s", id);
	t->task = -1;
	t->ttl = ttl;
}

void lmd_farm_frames_release(struct lmd_farm_frames *t)
{
	free(t->sent);
	t->sent = NULL;
}

/* Frame n's version f stored (final: with its stats, once per frame of
 * the job; no EXR: the api node encodes its own from the floats).  1 stored, 0 refused (final already, or the job
 * ended), -1 Redis. */
static int store_frame(struct lmd_farm_frames *t, struct lmd_redis *r, int n,
		       struct lmd_frame *f, const struct lm_render_stats *st)
{
	static const char lua[] =
		FINAL_STATE
		"if redis.call('HGET', KEYS[1], 'fdone:' .. ARGV[1]) == '1' then return 0 end "
		"redis.call('SET', KEYS[2], ARGV[2]) "
		"redis.call('HINCRBY', KEYS[1], 'fv:' .. ARGV[1], 1) "
		"if ARGV[3] == '1' then "
		"  redis.call('HSET', KEYS[1], 'fdone:' .. ARGV[1], '1', 'fstats:' .. ARGV[1], ARGV[5]) "
		"  redis.call('HINCRBY', KEYS[1], 'frames_done', 1) end "
		"return 1";
	const struct lm_image *img = f->img;
	size_t n_px = (size_t)img->width * img->height * 3 * sizeof(float);
	char *buf = malloc(8 + n_px);
	if (!buf)
		return -1;
	int32_t wh[2] = { img->width, img->height };
	memcpy(buf, wh, 8);
	memcpy(buf + 8, img->rgb, n_px);
	char key[96], f32[128], ex[128], ns[16];
	snprintf(key, sizeof(key), "lm:job:%s", t->id);
	snprintf(f32, sizeof(f32), "lm:job:%s:frame:%d:f32", t->id, n);
	snprintf(ex, sizeof(ex), "lm:job:%s:frame:%d:exr", t->id, n);
	snprintf(ns, sizeof(ns), "%d", n);
	const char *args[] = { key, f32, ex, ns, buf, f->final ? "1" : "0", "", (const char *)st };
	size_t lens[] = { (size_t)-1, (size_t)-1, (size_t)-1, (size_t)-1, 8 + n_px, 1, 0,
			  sizeof(*st) };
	long long v = eval(r, lua, 8, args, lens, 3);
	free(buf);
	return v < 0 ? -1 : (int)v;
}

/* Task t's share of the job's progress (frames done, fractional), the
 * job's progress over all its frames recomputed. */
static void task_progress(struct lmd_farm_frames *t, struct lmd_redis *r, double done,
			  const char *stage)
{
	static const char lua[] =
		FINAL_STATE
		"redis.call('HSET', KEYS[1], 'tp:' .. ARGV[1], ARGV[2]) "
		"local sum = 0 "
		"for k = 0, tonumber(ARGV[3]) - 1 do "
		"  local v = redis.call('HGET', KEYS[1], 'tp:' .. k) "
		"  if v then sum = sum + tonumber(v) end end "
		"local p = sum / tonumber(ARGV[4]) if p > 0.999 then p = 0.999 end "
		"redis.call('HSET', KEYS[1], 'progress', string.format('%.6f', p), 'stage', ARGV[5]) "
		"return 1";
	char key[96], ks[16], ds[32], ts[16], cs[16];
	snprintf(key, sizeof(key), "lm:job:%s", t->id);
	snprintf(ks, sizeof(ks), "%d", t->task);
	snprintf(ds, sizeof(ds), "%.4f", done);
	snprintf(ts, sizeof(ts), "%d", t->tasks);
	snprintf(cs, sizeof(cs), "%d", t->count);
	const char *args[] = { key, ks, ds, ts, cs, stage };
	eval(r, lua, 6, args, NULL, 1);
}

int lmd_farm_frames_push(struct lmd_farm_frames *t, struct lmd_redis *r, struct lmd_job *j)
{
	int a, n, stored = 0;
	if (!lmd_job_anim_get_range(j, &a, &n))
		return 0; /* the render has not set its range yet */
	if (!t->sent) { /* a job rendered whole: its range, as the render resolved it */
		t->first = t->t_first = a;
		t->count = t->t_count = n;
		if (!(t->sent = calloc((size_t)n, sizeof(*t->sent))))
			return 0;
	}
	if (a != t->t_first || n != t->t_count)
		return 0; /* not this task's frames: never stored */
	if (!t->ranged) {
		char fr[32];
		snprintf(fr, sizeof(fr), "%d %d", a, n); /* one argument */
		redisReply *h = lmd_redis_cmd(r, "HSET lm:job:%s frames %s", t->id, fr);
		t->ranged = h && h->type == REDIS_REPLY_INTEGER;
		reply_free(h);
		if (!t->ranged)
			return 0;
	}
	for (int k = 0; k < n; k++) {
		struct lmd_frame *f = lmd_job_anim_image(j, a + k, NULL, NULL, NULL);
		if (f && f->version > t->sent[k]) {
			struct lm_render_stats st;
			memset(&st, 0, sizeof(st));
			pthread_mutex_lock(&j->mu);
			if (j->anim && j->anim[k].has_stats)
				st = j->anim[k].stats;
			pthread_mutex_unlock(&j->mu);
			int rc = store_frame(t, r, a + k, f, &st);
			if (rc >= 0)
				t->sent[k] = f->version;
			stored += rc > 0;
			t->finals += rc > 0 && f->final;
		}
		lmd_frame_put(f);
	}
	int moved = 0;
	if (t->task >= 0) {
		pthread_mutex_lock(&j->mu);
		double done = j->state == LMD_DONE ? n : j->progress * n;
		char stage[16];
		snprintf(stage, sizeof(stage), "%s", j->stage);
		pthread_mutex_unlock(&j->mu);
		/* the job's progress moves in steps of 1/1000 of its frames */
		if (fabs(done - t->last_done) * 1000 >= t->count || strcmp(stage, t->last_stage)) {
			task_progress(t, r, done, stage);
			t->last_done = done;
			snprintf(t->last_stage, sizeof(t->last_stage), "%s", stage);
			moved = 1;
		}
	}
	if (stored || moved)
		reply_free(lmd_redis_cmd(r, "PUBLISH lm:job %s", t->id));
	return stored;
}

/* The sum of the tasks' stats: times and counts added, the rest the
 * first task's. */
static void stats_sum(struct lmd_redis *r, const char *id, int tasks, struct lm_render_stats *o)
{
	memset(o, 0, sizeof(*o));
	o->estimated_error = -1;
	for (int k = 0; k < tasks; k++) {
		redisReply *h = lmd_redis_cmd(r, "HGET lm:job:%s tstats:%d", id, k);
		struct lm_render_stats s;
		if (!str_of(h) || h->len != sizeof(s)) {
			reply_free(h);
			continue;
		}
		memcpy(&s, h->str, sizeof(s));
		reply_free(h);
		if (!o->passes) {
			*o = s;
			continue;
		}
		o->t_vpls += s.t_vpls, o->t_gbuffer += s.t_gbuffer, o->t_oracle += s.t_oracle;
		o->t_rows += s.t_rows, o->t_clustering += s.t_clustering;
		o->t_columns += s.t_columns, o->t_total += s.t_total;
		o->t_device_wait += s.t_device_wait;
		o->rows += s.rows, o->columns += s.columns, o->shadow_maps += s.shadow_maps;
		o->gather_points += s.gather_points, o->edge_pixels += s.edge_pixels;
		o->progress_updates += s.progress_updates;
		o->nvpls = s.nvpls > o->nvpls ? s.nvpls : o->nvpls;
		/* the job's estimate is its worst frame's, when every one has one */
		if (o->estimated_error >= 0)
			o->estimated_error = s.estimated_error < 0 ? -1
					   : fmax(o->estimated_error, s.estimated_error);
	}
}

/* The job's end after its last task: the range's last frame as the job's
 * image, the summed stats, state done. */
static int end_done(struct lmd_farm_frames *t, struct lmd_redis *r, const char *me)
{
	static const char lua[] =
		LMD_FARM_LUA_EVENT FINAL_STATE
		"local f = redis.call('GET', KEYS[1] .. ':frame:' .. ARGV[2] .. ':f32') "
		"if f then redis.call('SET', KEYS[2], f) end "
		"redis.call('HINCRBY', KEYS[1], 'version', 1) "
		"redis.call('HSET', KEYS[1], 'state', 'done', 'stage', 'done', 'error', '', "
		"  'stats', ARGV[1], 'progress', '1') "
		"redis.call('HINCRBY', KEYS[1], 'renders', 1) "
		"for _, k in ipairs({KEYS[1], KEYS[2], KEYS[3]}) do "
		"  redis.call('EXPIRE', k, ARGV[3]) end "
		"event(ARGV[4]) return 1";
	struct lm_render_stats st;
	stats_sum(r, t->id, t->tasks, &st);
	char key[96], f32[96], exr[96], last[16], ttl[32], line[800];
	snprintf(key, sizeof(key), "lm:job:%s", t->id);
	snprintf(f32, sizeof(f32), "lm:job:%s:f32", t->id);
	snprintf(exr, sizeof(exr), "lm:job:%s:exr", t->id);
	snprintf(last, sizeof(last), "%d", t->first + t->count - 1);
	snprintf(ttl, sizeof(ttl), "%ld", t->ttl > 1 ? t->ttl : 1);
	lmd_farm_event_line(line, sizeof(line), "done", "by %s (its last frame task)", me);
	const char *args[] = { key, f32, exr, (const char *)&st, last, ttl, line };
	size_t lens[] = { (size_t)-1, (size_t)-1, (size_t)-1, sizeof(st), (size_t)-1, (size_t)-1,
			  (size_t)-1 };
	int rc = (int)eval(r, lua, 7, args, lens, 3);
	lmd_farm_frames_expire(r, t->id, t->ttl);
	return rc;
}

/* The event "task_end" of task t, ended state by worker me. */
static void task_end_line(const struct lmd_farm_frames *t, const char *state, const char *me,
			  char *line, size_t len)
{
	lmd_farm_event_line(line, len, "task_end", "task %d (frames %d..%d) %s by %s", t->task,
			    t->t_first, t->t_first + t->t_count - 1, state, me);
}

/* (the task's event is appended even when the job has ended, while its
 * keys are there) */
#define TASK_EVENT(ARG) "local s = redis.call('HGET', KEYS[1], 'state') " \
	"if not s then return 0 end event(" ARG ") " \
	"if s == 'done' or s == 'failed' or s == 'cancelled' then return 0 end "

int lmd_farm_frames_task_done(struct lmd_farm_frames *t, struct lmd_redis *r,
			      const struct lm_render_stats *st, const char *me)
{
	static const char lua[] =
		LMD_FARM_LUA_EVENT TASK_EVENT("ARGV[4]")
		"redis.call('SADD', KEYS[2], ARGV[1]) "
		"redis.call('HSET', KEYS[1], 'tstats:' .. ARGV[1], ARGV[2]) "
		"if redis.call('SCARD', KEYS[2]) < tonumber(ARGV[3]) then return 1 end "
		"return 2";
	char key[96], set[96], ks[16], ts[16], line[800];
	snprintf(key, sizeof(key), "lm:job:%s", t->id);
	snprintf(set, sizeof(set), "lm:job:%s:tdone", t->id);
	snprintf(ks, sizeof(ks), "%d", t->task);
	snprintf(ts, sizeof(ts), "%d", t->tasks);
	task_end_line(t, "done", me, line, sizeof(line));
	const char *args[] = { key, set, ks, (const char *)st, ts, line };
	size_t lens[] = { (size_t)-1, (size_t)-1, (size_t)-1, sizeof(*st), (size_t)-1, (size_t)-1 };
	long long rc = eval(r, lua, 6, args, lens, 2);
	if (rc == 2 && end_done(t, r, me) != 1)
		rc = 0; /* another delivery of the last task ended it first */
	if (rc >= 0)
		reply_free(lmd_redis_cmd(r, "PUBLISH lm:job %s", t->id));
	return (int)rc;
}

void lmd_farm_frames_task_failed(struct lmd_farm_frames *t, struct lmd_redis *r,
				 const char *state, const char *error, const char *me)
{
	static const char lua[] =
		LMD_FARM_LUA_EVENT TASK_EVENT("ARGV[4]")
		"redis.call('HSET', KEYS[1], 'state', ARGV[1], 'stage', ARGV[1], 'error', ARGV[2]) "
		"redis.call('EXPIRE', KEYS[1], ARGV[3]) return 1";
	char key[96], why[700], ttl[32], line[800];
	snprintf(key, sizeof(key), "lm:job:%s", t->id);
	if (error && *error)
		snprintf(why, sizeof(why), "frame task %d (frames %d..%d): %s", t->task, t->t_first,
			 t->t_first + t->t_count - 1, error);
	else
		why[0] = 0;
	snprintf(ttl, sizeof(ttl), "%ld", t->ttl > 1 ? t->ttl : 1);
	task_end_line(t, state, me, line, sizeof(line));
	const char *args[] = { key, state, why, ttl, line };
	eval(r, lua, 5, args, NULL, 1);
	lmd_farm_frames_expire(r, t->id, t->ttl);
	reply_free(lmd_redis_cmd(r, "PUBLISH lm:job %s", t->id));
}

void lmd_farm_frames_expire(struct lmd_redis *r, const char *id, long ttl)
{
	static const char lua[] =
		"redis.call('DEL', KEYS[1] .. ':tdone') "
		"local fr = redis.call('HGET', KEYS[1], 'frames') "
		"if not fr then return 0 end "
		"local a, n = string.match(fr, '^(%d+) (%d+)$') "
		"if not a then return 0 end "
		"for i = tonumber(a), tonumber(a) + tonumber(n) - 1 do "
		"  redis.call('EXPIRE', KEYS[1] .. ':frame:' .. i .. ':f32', ARGV[1]) end "
		"return 1";
	char key[96], ts[32];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(ts, sizeof(ts), "%ld", ttl > 1 ? ttl : 1);
	const char *args[] = { key, ts };
	eval(r, lua, 2, args, NULL, 1);
}

/* ---- the api node's mirror ---- */

/* Frame n's latest image from Redis published in j (final: with its
 * stats).  0, or -1 (not there yet: tried again on the next change). */
static int mirror_one(struct lmd_redis *c, const char *id, struct lmd_job *j, int n, int final)
{
	redisReply *f = lmd_redis_cmd(c, "GET lm:job:%s:frame:%d:f32", id, n);
	redisReply *s = final ? lmd_redis_cmd(c, "HGET lm:job:%s fstats:%d", id, n) : NULL;
	int rc = -1;
	int32_t wh[2] = { 0, 0 };
	if (str_of(f) && f->len >= 8)
		memcpy(wh, f->str, 8);
	if (wh[0] > 0 && wh[1] > 0 && f->len == 8 + (size_t)wh[0] * wh[1] * 3 * sizeof(float)) {
		struct lm_image img = { .width = wh[0], .height = wh[1],
					.rgb = (float *)(void *)(f->str + 8) };
		struct lm_render_stats st;
		int has = str_of(s) && s->len == sizeof(st);
		if (has)
			memcpy(&st, s->str, sizeof(st));
		rc = lmd_job_anim_publish(j, n, &img, final, -1, has ? &st : NULL) ? -1 : 0;
	}
	reply_free(f);
	reply_free(s);
	return rc;
}

void lmd_farm_frames_mirror(struct lmd_redis *c, const char *id, struct lmd_job *j,
			    const char *fr, unsigned long long **fv)
{
	int a, n;
	if (sscanf(fr, "%d %d", &a, &n) != 2 || a < 0 || n < 1 || n > 100001 ||
	    lmd_job_anim_range(j, a, n))
		return;
	if (!*fv && !(*fv = calloc((size_t)n, sizeof(**fv))))
		return;
	size_t argc = 2 + 2 * (size_t)n;
	const char **argv = malloc(argc * sizeof(*argv));
	size_t *lens = malloc(argc * sizeof(*lens));
	char *names = malloc((size_t)n * 2 * 32), key[96];
	if (!argv || !lens || !names)
		goto out;
	snprintf(key, sizeof(key), "lm:job:%s", id);
	argv[0] = "HMGET", argv[1] = key;
	for (int k = 0; k < n; k++) {
		char *v = names + (size_t)k * 64, *d = v + 32;
		snprintf(v, 32, "fv:%d", a + k);
		snprintf(d, 32, "fdone:%d", a + k);
		argv[2 + 2 * k] = v, argv[3 + 2 * k] = d;
	}
	for (size_t i = 0; i < argc; i++)
		lens[i] = strlen(argv[i]);
	redisReply *h = lmd_redis_cmdv(c, (int)argc, argv, lens);
	if (h && h->type == REDIS_REPLY_ARRAY && h->elements == 2 * (size_t)n)
		for (int k = 0; k < n; k++) {
			const char *vs = str_of(h->element[2 * k]);
			const char *ds = str_of(h->element[2 * k + 1]);
			unsigned long long v = vs ? strtoull(vs, NULL, 10) : 0;
			if (v > (*fv)[k] && !mirror_one(c, id, j, a + k, ds && !strcmp(ds, "1")))
				(*fv)[k] = v;
		}
	reply_free(h);
out:
	free(argv);
	free(lens);
	free(names);
}
