/* farm_split.c -- a farm worker's side of split jobs; see farm_split.h. */
#include "farm_split.h"
#include "farm.h"
#include "image.h"
#include "log.h"

#include <errno.h>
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

static int on_planned(void *ud, const struct lm_split_plan *plan)
{
	struct lmd_farm_split *s = ud;
	free(s->plan_buf);
	s->plan_buf = lm_split_plan_pack(plan, &s->plan_len);
	return s->plan_buf ? 0 : -ENOMEM;
}

/* The render thread's end of a part: its partial stored and counted in
 * one script; the last one reads them all. */
static int on_finished(void *ud, const struct lm_split_partial *mine,
		       const struct lm_split_partial **all)
{
	static const char lua[] =
		"redis.call('SET', KEYS[1], ARGV[1]) redis.call('SADD', KEYS[2], ARGV[2]) "
		"return redis.call('SCARD', KEYS[2])";
	struct lmd_farm_split *s = ud;
	char key[96], set[96], ks[16], err[256];
	if (s->before_store)
		s->before_store(s);
	size_t len = 0;
	void *buf = lm_split_partial_pack(mine, &len);
	if (!buf)
		return -ENOMEM;
	snprintf(key, sizeof(key), "lm:job:%s:part:%d", s->id, s->part);
	snprintf(set, sizeof(set), "lm:job:%s:parts", s->id);
	snprintf(ks, sizeof(ks), "%d", s->part);
	const char *argv[] = { "EVAL", lua, "2", key, set, buf, ks };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), strlen(set), len, strlen(ks) };
	redisReply *r = lmd_redis_cmdv(&s->cb, 7, argv, lens);
	free(buf);
	long long have = r && r->type == REDIS_REPLY_INTEGER ? r->integer : -1;
	reply_free(r);
	if (have < 0)
		return -EIO; /* stopping, or refused: the entry stays pending */
	atomic_store(&s->arrived, (int)have);
	if (have < s->parts)
		return 0;
	for (int k = 0; k < s->parts; k++) {
		r = lmd_redis_cmd(&s->cb, "GET lm:job:%s:part:%d", s->id, k);
		int rc = str_of(r) ? lm_split_partial_unpack(r->str, r->len, &s->got[k], err,
							     sizeof(err))
				   : -EIO;
		reply_free(r);
		if (rc) {
			lmd_log(LMD_LOG_WARN, "farm split part unreadable", "job=%s part=%d error=\"%s\"",
				s->id, k, rc == -EIO ? "missing" : err);
			return -EIO;
		}
		all[k] = &s->got[k];
	}
	s->reduced = 1;
	return 1;
}

void lmd_farm_split_plan_init(struct lmd_farm_split *s, const char *id, int parts)
{
	memset(s, 0, sizeof(*s));
	snprintf(s->id, sizeof(s->id), "%s", id);
	s->parts = parts;
	s->part = LM_SPLIT_PLAN;
	s->ls = (struct lm_split){ .parts = parts, .part = LM_SPLIT_PLAN, .planned = on_planned,
				   .finished = on_finished, .ud = s };
}

int lmd_farm_split_part_init(struct lmd_farm_split *s, struct lmd_redis *r, const char *id,
			     int parts, int part, const struct lmd_redis_url *url,
			     const atomic_int *stop, char *err, size_t errlen)
{
	lmd_farm_split_plan_init(s, id, parts);
	s->part = s->ls.part = part;
	lmd_redis_init(&s->cb, url, stop);
	redisReply *p = lmd_redis_cmd(r, "GET lm:job:%s:plan", id);
	int rc = -1;
	char perr[256];
	if (!str_of(p))
		snprintf(err, errlen, "split part %d: the job's plan is not in Redis", part);
	else if (lm_split_plan_unpack(p->str, p->len, &s->plan, perr, sizeof(perr)))
		snprintf(err, errlen, "split part %d: %s", part, perr);
	else
		rc = 0;
	reply_free(p);
	if (rc == 0) {
		s->ls.plan = &s->plan;
		lm_split_range(s->plan.n, parts, part, &s->c0, &s->c1);
	}
	return rc;
}

void lmd_farm_split_release(struct lmd_farm_split *s)
{
	free(s->plan_buf);
	lm_split_plan_release(&s->plan);
	for (int k = 0; k < LM_SPLIT_MAX; k++)
		lm_split_partial_release(&s->got[k]);
	lmd_redis_close(&s->cb);
	s->plan_buf = NULL;
}

int lmd_farm_split_queue(struct lmd_redis *r, struct lmd_farm_split *s)
{
	static const char lua[] =
		"if redis.call('HSETNX', KEYS[1], 'planned', '1') == 0 then return 0 end "
		"redis.call('SET', KEYS[2], ARGV[1]) "
		"redis.call('HSET', KEYS[1], 'parts', ARGV[2], 'stage', 'columns') "
		"for k = 0, tonumber(ARGV[2]) - 1 do "
		"  redis.call('XADD', KEYS[3], '*', 'id', ARGV[3], 'part', tostring(k)) end "
		"return 1";
	char key[96], plan[96], ps[16];
	snprintf(key, sizeof(key), "lm:job:%s", s->id);
	snprintf(plan, sizeof(plan), "lm:job:%s:plan", s->id);
	snprintf(ps, sizeof(ps), "%d", s->parts);
	const char *argv[] = { "EVAL", lua, "3", key, plan, LMD_FARM_STREAM, s->plan_buf, ps, s->id };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), strlen(plan), strlen(LMD_FARM_STREAM),
			  s->plan_len, strlen(ps), strlen(s->id) };
	redisReply *rep = lmd_redis_cmdv(r, 9, argv, lens);
	int rc = rep && rep->type == REDIS_REPLY_INTEGER ? (int)rep->integer : -1;
	if (rc < 0)
		lmd_log(LMD_LOG_WARN, "farm split plan not stored", "job=%s error=\"%s\"", s->id,
			rep && rep->type == REDIS_REPLY_ERROR ? rep->str : "no reply");
	reply_free(rep);
	return rc;
}

/* The job's latest image from every part's latest estimate, weighted by
 * its columns done; none once every part's partial is in (the part that
 * completed the set stores the final image, and an estimate that comes
 * late, from a part's take thread behind its render thread, must not
 * replace it).  Returns the new version, or 0 (none stored). */
static long long combine(struct lmd_redis *r, struct lmd_farm_split *s, double *done_all)
{
	static const char lua[] =
		"local st = redis.call('HGET', KEYS[1], 'state') "
		"if not st or st == 'done' or st == 'failed' or st == 'cancelled' then return 0 end "
		"if redis.call('SCARD', KEYS[3]) >= tonumber(ARGV[2]) then return 0 end "
		"redis.call('SET', KEYS[2], ARGV[1]) return redis.call('HINCRBY', KEYS[1], 'version', 1)";
	double *acc = NULL, wsum = 0;
	int32_t wh[2] = { 0, 0 };
	long long v = 0;
	*done_all = 0;
	for (int k = 0; k < s->parts; k++) {
		redisReply *d = lmd_redis_cmd(r, "HGET lm:job:%s est:%d", s->id, k);
		double wk = str_of(d) ? atof(d->str) : 0;
		reply_free(d);
		if (wk <= 0)
			continue;
		redisReply *e = lmd_redis_cmd(r, "GET lm:job:%s:est:%d", s->id, k);
		int32_t ewh[2] = { 0, 0 };
		if (str_of(e) && e->len >= 8)
			memcpy(ewh, e->str, 8);
		size_t n = (size_t)ewh[0] * (size_t)ewh[1] * 3;
		int ok = ewh[0] > 0 && ewh[1] > 0 && e->len == 8 + n * sizeof(float) &&
			 (!acc || (ewh[0] == wh[0] && ewh[1] == wh[1]));
		if (ok && !acc) {
			wh[0] = ewh[0];
			wh[1] = ewh[1];
			acc = calloc(n, sizeof(double));
		}
		if (ok && acc) {
			const float *px = (const float *)(const void *)(e->str + 8);
			for (size_t i = 0; i < n; i++)
				acc[i] += wk * px[i];
			wsum += wk;
		}
		reply_free(e);
	}
	*done_all = wsum;
	if (!acc || wsum <= 0)
		goto out;
	size_t n = (size_t)wh[0] * wh[1] * 3;
	char *buf = malloc(8 + n * sizeof(float));
	if (!buf)
		goto out;
	memcpy(buf, wh, 8);
	float *px = (float *)(void *)(buf + 8);
	for (size_t i = 0; i < n; i++)
		px[i] = (float)(acc[i] / wsum);
	char key[96], f32[96], set[96], ps[16];
	snprintf(key, sizeof(key), "lm:job:%s", s->id);
	snprintf(f32, sizeof(f32), "lm:job:%s:f32", s->id);
	snprintf(set, sizeof(set), "lm:job:%s:parts", s->id);
	snprintf(ps, sizeof(ps), "%d", s->parts);
	const char *argv[] = { "EVAL", lua, "3", key, f32, set, buf, ps };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), strlen(f32), strlen(set),
			  8 + n * sizeof(float), strlen(ps) };
	redisReply *rep = lmd_redis_cmdv(r, 8, argv, lens);
	if (rep && rep->type == REDIS_REPLY_INTEGER)
		v = rep->integer;
	reply_free(rep);
	free(buf);
out:
	free(acc);
	return v;
}

void lmd_farm_split_estimate(struct lmd_redis *r, struct lmd_farm_split *s,
			     const struct lm_image *img, double fraction)
{
	size_t n = (size_t)img->width * img->height * 3 * sizeof(float);
	char *buf = malloc(8 + n);
	if (!buf)
		return; /* a skipped estimate is harmless: the next one replaces it */
	int32_t wh[2] = { img->width, img->height };
	memcpy(buf, wh, 8);
	memcpy(buf + 8, img->rgb, n);
	double done = fraction * (double)(s->c1 - s->c0);
	/* not once the job ended (its split keys are deleted then): a late
	 * part's estimate would stay, without a TTL */
	static const char lua[] =
		"local st = redis.call('HGET', KEYS[1], 'state') "
		"if not st or st == 'done' or st == 'failed' or st == 'cancelled' then return 0 end "
		"redis.call('SET', KEYS[2], ARGV[1]) "
		"redis.call('HSET', KEYS[1], 'est:' .. ARGV[2], ARGV[3]) return 1";
	char key[96], est[96], ks[16], ds[32];
	snprintf(key, sizeof(key), "lm:job:%s", s->id);
	snprintf(est, sizeof(est), "lm:job:%s:est:%d", s->id, s->part);
	snprintf(ks, sizeof(ks), "%d", s->part);
	snprintf(ds, sizeof(ds), "%.3f", done);
	const char *argv[] = { "EVAL", lua, "2", key, est, buf, ks, ds };
	size_t lens[] = { 4, strlen(lua), 1, strlen(key), strlen(est), 8 + n, strlen(ks), strlen(ds) };
	reply_free(lmd_redis_cmdv(r, 8, argv, lens));
	free(buf);
	double all = 0;
	if (combine(r, s, &all) > 0) {
		/* the columns stage runs from 0.45 (the plan's clustering end) to 1 */
		double progress = 0.45 + 0.55 * (s->plan.n ? all / s->plan.n : 0);
		reply_free(lmd_redis_cmd(r, "HSET lm:job:%s stage columns progress %.6f", s->id,
					 progress < 0.999 ? progress : 0.999));
		reply_free(lmd_redis_cmd(r, "PUBLISH lm:job %s", s->id));
	}
}

void lmd_farm_split_cleanup(struct lmd_redis *r, const char *id, int parts)
{
	static const char lua[] =
		"redis.call('DEL', KEYS[1] .. ':plan', KEYS[1] .. ':parts') "
		"for k = 0, tonumber(ARGV[1]) - 1 do "
		"  redis.call('DEL', KEYS[1] .. ':part:' .. k, KEYS[1] .. ':est:' .. k) end return 1";
	char key[96];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	reply_free(lmd_redis_cmd(r, "EVAL %s 1 %s %d", lua, key, parts));
}
