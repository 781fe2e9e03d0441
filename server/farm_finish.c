/* farm_finish.c -- what a farm worker stores at a job's end
 * (farm_worker_local.h): the final image and state with the final event
 * in one script that stores only if no other worker stored first and the
 * job's keys are still there, a frame task's end, a job that ends without
 * a render, a job whose writes Redis refused; then the entry's XACK. */
#include "farm_worker_local.h"
#include "image.h"
#include "log.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void lmd_farm_publish(struct lmd_farm_worker *w, const char *id)
{
	reply_free(lmd_redis_cmd(&w->r, "PUBLISH lm:job %s", id));
}

/* Stores a job's end that never rendered (cancelled before, or over its
 * deliveries) unless one is stored already. */
void lmd_farm_end_unrendered(struct lmd_farm_worker *w, const char *id, const char *state,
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
	snprintf(ttl, sizeof(ttl), "%ld", lmd_farm_ttl(w->c.retention));
	snprintf(key, sizeof(key), "lm:job:%s", id);
	lmd_farm_event_line(line, sizeof(line), state, "%s%s%s", error, *error ? " " : "",
			    "(not rendered)");
	const char *argv[] = { "EVAL", lua, "1", key, state, error, ttl, line };
	size_t lens[8];
	for (int i = 0; i < 8; i++)
		lens[i] = strlen(argv[i]);
	reply_free(lmd_redis_cmdv(&w->r, 8, argv, lens));
	lmd_farm_frames_expire(&w->r, id, atol(ttl));
	lmd_farm_publish(w, id);
}

/* Redis refused one of the job's writes (w->r.refused: at maxmemory, or
 * an ACL without a command): the job ends failed with the reason in
 * words, its image (incomplete) deleted, its split keys gone (parts >= 2)
 * and the entry acknowledged.  Never left running, never done without
 * its image. */
void lmd_farm_fail_refused(struct lmd_farm_worker *w, const char *entry, const char *id, int parts)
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
	snprintf(ttl, sizeof(ttl), "%ld", lmd_farm_ttl(w->c.retention));
	redisReply *r = lmd_redis_cmd(&w->r, "EVAL %s 1 %s %s %s", lua, key, why, ttl);
	int stored = r && r->type == REDIS_REPLY_INTEGER && r->integer == 1;
	reply_free(r);
	if (parts >= 2)
		lmd_farm_split_cleanup(&w->r, id, parts);
	lmd_farm_frames_expire(&w->r, id, atol(ttl));
	lmd_farm_publish(w, id);
	lmd_farm_ack(w, entry);
	atomic_fetch_add(&w->failed, 1);
	lmd_log(LMD_LOG_ERROR, "farm job failed: redis refused a write", "job=%s stored=%d "
		"error=\"%s\" refused=\"%s\"", id, stored, why, w->r.refused);
}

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
	snprintf(ttl, sizeof(ttl), "%ld", lmd_farm_ttl(w->c.retention));
	reply_free(lmd_redis_cmd(&w->r, "EVAL %s 2 lm:worker-jobs lm:worker-last %s %s %s", lua,
				 w->me, now, ttl));
}

/* Acknowledges entry and deletes it from the stream: nothing reads an
 * acknowledged entry again, and the stream stays as long as the work
 * still waiting or running. */
void lmd_farm_ack(struct lmd_farm_worker *w, const char *entry)
{
	reply_free(lmd_redis_cmd(&w->r, "XACK " LMD_FARM_STREAM " " LMD_FARM_GROUP " %s", entry));
	reply_free(lmd_redis_cmd(&w->r, "XDEL " LMD_FARM_STREAM " %s", entry));
}

/* Stores img as the job's latest image: with version > 0, as that
 * version (after the pixels: an api node that sees the version finds
 * them); with 0, as the next version, taken and stored with the pixels in
 * one script (a split job, whose parts bump it).  Returns the version
 * stored, 0 when skipped. */
unsigned long long lmd_farm_store_image(struct lmd_farm_worker *w, const char *id,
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

/* Stores a job's end (its final image, then its state in one script
 * that stores only if no other worker stored first), publishes it, then
 * XACKs entry.  A split part's final image takes the next version
 * (other parts bumped it meanwhile: store_image); a whole job's is base +
 * its own. */
void lmd_farm_store_end(struct lmd_farm_worker *w, const char *entry, const char *id,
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
		unsigned long long sv = lmd_farm_store_image(w, id, f->img, split ? 0 : v);
		if (sv)
			v = sv;
		if (split && split->final_stored)
			split->final_stored(split, &w->r);
	}
	lmd_frame_put(f);
	if (w->r.refused[0]) { /* its image is not (all) there: never done without it */
		lmd_farm_fail_refused(w, entry, id, split ? split->parts : 0);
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
	snprintf(ttl, sizeof(ttl), "%ld", lmd_farm_ttl(w->c.retention));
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
	lmd_farm_publish(w, id);
	lmd_farm_ack(w, entry);
	atomic_fetch_add(s == LMD_DONE ? &w->done : &w->failed, 1);
	if (s == LMD_DONE && stored) /* a worker presumed dead that finished late stored nothing */
		count_done(w);
	lmd_log(LMD_LOG_INFO, "farm job ended", "job=%s state=%s stored=%d", id,
		lmd_job_state_name(s), stored);
}

/* A frame task's end: done (the last task ends the job), or the job ends
 * failed or cancelled with it.  Then XACKs. */
void lmd_farm_task_end(struct lmd_farm_worker *w, const char *entry, struct lmd_job *j,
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
				lmd_farm_fail_refused(w, entry, fr->id, 0);
			return; /* else unreachable: left pending */
		}
	} else {
		lmd_farm_frames_task_failed(fr, &w->r, lmd_job_state_name(s), error, w->me);
	}
	lmd_farm_ack(w, entry);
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
