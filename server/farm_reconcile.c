/* farm_reconcile.c -- the farm api half's reconciler (farm.h,
 * queue_redis_local.h): once a second it marks the jobs of lost workers
 * (event "lost", field lost) and drops worker names past the retention
 * time; every claim_after it finds jobs running with no stream entry and
 * no live worker, and seen so on two passes, re-queues a whole one or
 * fails a split or tasked one, saying why. */
#include "queue_redis_local.h"
#include "jobs.h"
#include "log.h"
#include "util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The job id of stream entry eid ("" when it is gone). */
static void entry_job(struct lmd_redis *c, const char *eid, char *id, size_t idlen)
{
	id[0] = 0;
	redisReply *x = lmd_redis_cmd(c, "XRANGE " LMD_FARM_STREAM " %s %s", eid, eid);
	if (x && x->type == REDIS_REPLY_ARRAY && x->elements == 1 &&
	    x->element[0]->type == REDIS_REPLY_ARRAY && x->element[0]->elements == 2) {
		const redisReply *kv = x->element[0]->element[1];
		for (size_t i = 0; kv->type == REDIS_REPLY_ARRAY && i + 1 < kv->elements; i += 2)
			if (str_of(kv->element[i]) && !strcmp(kv->element[i]->str, "id") &&
			    str_of(kv->element[i + 1]))
				snprintf(id, idlen, "%s", kv->element[i + 1]->str);
	}
	if (x)
		freeReplyObject(x);
}

/* Marks the jobs of lost workers: every entry pending on a consumer whose
 * heartbeat is gone gets its job the event "lost" (once) and the field
 * lost, until a worker takes it over (farm_worker.c). */
static void mark_lost(struct rq *q)
{
	struct lmd_redis *c = &q->rec;
	redisReply *s = lmd_redis_cmd(c, "XPENDING " LMD_FARM_STREAM " " LMD_FARM_GROUP);
	if (!s || s->type != REDIS_REPLY_ARRAY || s->elements != 4 ||
	    s->element[3]->type != REDIS_REPLY_ARRAY)
		goto out;
	for (size_t i = 0; i < s->element[3]->elements && !atomic_load(&q->stop); i++) {
		const redisReply *cn = s->element[3]->element[i];
		if (cn->type != REDIS_REPLY_ARRAY || cn->elements < 1 || !str_of(cn->element[0]))
			continue;
		const char *name = cn->element[0]->str;
		if (lmd_farm_worker_alive(c, name) != 0)
			continue;
		redisReply *p = lmd_redis_cmd(c, "XPENDING " LMD_FARM_STREAM " " LMD_FARM_GROUP
						 " - + 100 %s", name);
		for (size_t k = 0; p && p->type == REDIS_REPLY_ARRAY && k < p->elements; k++) {
			const redisReply *pe = p->element[k];
			if (pe->type != REDIS_REPLY_ARRAY || pe->elements < 1 || !str_of(pe->element[0]))
				continue;
			char id[64], tag[400];
			entry_job(c, pe->element[0]->str, id, sizeof(id));
			if (!id[0])
				continue;
			snprintf(tag, sizeof(tag), "lost:%s:%s", pe->element[0]->str, name);
			if (lmd_farm_event(c, id, tag, "lost", "worker %s stopped heartbeating",
					   name)) {
				redisReply *h = lmd_redis_cmd(c, "HSET lm:job:%s lost %s", id, name);
				if (h)
					freeReplyObject(h);
				h = lmd_redis_cmd(c, "PUBLISH lm:job %s", id);
				if (h)
					freeReplyObject(h);
				lmd_log(LMD_LOG_WARN, "farm worker lost", "worker=%s job=%s entry=%s",
					name, id, pe->element[0]->str);
			}
		}
		if (p)
			freeReplyObject(p);
	}
out:
	if (s)
		freeReplyObject(s);
}

/* 1 if id was orphaned on the previous pass too (and still is). */
static int orphan_seen(struct rq *q, const char *id)
{
	for (size_t i = 0; i < q->norphans; i++)
		if (!strcmp(q->orphans[i].id, id)) {
			int again = q->orphans[i].pass == q->pass - 1;
			q->orphans[i].pass = q->pass;
			return again;
		}
	struct orphan *o = realloc(q->orphans, (q->norphans + 1) * sizeof(*o));
	if (!o)
		return 0;
	q->orphans = o;
	snprintf(o[q->norphans].id, sizeof(o[q->norphans].id), "%s", id);
	o[q->norphans++].pass = q->pass;
	return 0;
}

/* 1 if the stream's entries x (XRANGE) hold one of job id. */
static int has_entry(const redisReply *x, const char *id)
{
	int entry = 0;
	for (size_t k = 0; k < x->elements && !entry; k++) {
		const redisReply *kv = x->element[k]->type == REDIS_REPLY_ARRAY &&
					       x->element[k]->elements == 2
				       ? x->element[k]->element[1] : NULL;
		for (size_t f = 0; kv && kv->type == REDIS_REPLY_ARRAY && f + 1 < kv->elements;
		     f += 2)
			if (str_of(kv->element[f]) && !strcmp(kv->element[f]->str, "id") &&
			    str_of(kv->element[f + 1]) && !strcmp(kv->element[f + 1]->str, id))
				entry = 1;
	}
	return entry;
}

/* Jobs `running` with no stream entry and no live worker, seen so on two
 * passes claim_after apart: a whole job is queued again, a split or
 * tasked one (its parts are gone with their entries) fails saying why. */
static void reconcile_orphans(struct rq *q)
{
	/* the change and its event (ARGV[5] or [6]) in one step: a feed's end
	 * lists "failed", and a worker's "taken" never comes before
	 * "requeued" */
	static const char lua[] =
		LMD_FARM_LUA_EVENT
		"if redis.call('HGET', KEYS[1], 'state') ~= 'running' then return 0 end "
		"if ARGV[2] == 'fail' then "
		"  redis.call('HSET', KEYS[1], 'state', 'failed', 'stage', 'failed', 'error', ARGV[3]) "
		"  redis.call('EXPIRE', KEYS[1], ARGV[4]) event(ARGV[6]) return 2 end "
		"redis.call('HSET', KEYS[1], 'state', 'queued', 'stage', 'queued', 'progress', '0') "
		"redis.call('HDEL', KEYS[1], 'worker') event(ARGV[5]) "
		"redis.call('XADD', KEYS[2], '*', 'id', ARGV[1]) return 1";
	struct lmd_redis *c = &q->rec;
	q->pass++;
	redisReply *x = lmd_redis_cmd(c, "XRANGE " LMD_FARM_STREAM " - + COUNT 100000");
	redisReply *z = x ? lmd_redis_cmd(c, "ZRANGE lm:jobs 0 -1") : NULL;
	if (!x || x->type != REDIS_REPLY_ARRAY || !z || z->type != REDIS_REPLY_ARRAY)
		goto out;
	for (size_t i = 0; i < z->elements && !atomic_load(&q->stop); i++) {
		const char *id = str_of(z->element[i]);
		if (!id)
			continue;
		if (has_entry(x, id))
			continue;
		redisReply *h = lmd_redis_cmd(c, "HMGET lm:job:%s state worker planned tasks", id);
		int orphan = h && h->type == REDIS_REPLY_ARRAY && h->elements == 4 &&
			     str_of(h->element[0]) && !strcmp(h->element[0]->str, "running") &&
			     (!str_of(h->element[1]) || lmd_farm_worker_alive(c, h->element[1]->str) == 0);
		if (orphan && orphan_seen(q, id)) {
			int split = str_of(h->element[2]) || str_of(h->element[3]);
			char key[96], why[400], ttl[32];
			const char *was = str_of(h->element[1]) ? h->element[1]->str : "none";
			snprintf(key, sizeof(key), "lm:job:%s", id);
			snprintf(ttl, sizeof(ttl), "%ld", lmd_farm_ttl(q->retention));
			snprintf(why, sizeof(why),
				 "the job was running with no stream entry and no live worker (last "
				 "worker %s) for --claim-after %g s: its %s were lost (a Redis restart "
				 "that lost writes?)",
				 was, q->claim_after, split ? "parts or frame tasks" : "entry");
			char ev[2][800];
			for (int k = 0; k < 2; k++)
				lmd_farm_event_line(ev[k], sizeof(ev[k]), k ? "failed" : "requeued",
						    "by the reconciler: running with no stream entry "
						    "and no live worker (last %s) for %g s", was,
						    q->claim_after);
			const char *argv[] = { "EVAL", lua, "2", key, LMD_FARM_STREAM, id,
					       split ? "fail" : "requeue", why, ttl, ev[0], ev[1] };
			size_t lens[11];
			for (int a = 0; a < 11; a++)
				lens[a] = strlen(argv[a]);
			redisReply *e = lmd_redis_cmdv(c, 11, argv, lens);
			long long done = e && e->type == REDIS_REPLY_INTEGER ? e->integer : 0;
			if (e)
				freeReplyObject(e);
			if (done) {
				redisReply *pb = lmd_redis_cmd(c, "PUBLISH lm:job %s", id);
				if (pb)
					freeReplyObject(pb);
				lmd_log(LMD_LOG_WARN, done == 1 ? "farm orphaned job re-queued"
								: "farm orphaned job failed",
					"job=%s last_worker=%s", id, was);
			}
		}
		if (h)
			freeReplyObject(h);
	}
	/* forget what was not seen this pass */
	for (size_t i = 0; i < q->norphans;)
		if (q->orphans[i].pass != q->pass)
			q->orphans[i] = q->orphans[--q->norphans];
		else
			i++;
out:
	if (x)
		freeReplyObject(x);
	if (z)
		freeReplyObject(z);
}

void *lmd_farm_reconcile_main(void *arg)
{
	struct rq *q = arg;
	double last_orphans = lm_now();
	int grouped = 0;
	while (!atomic_load(&q->stop)) {
		if (!grouped) { /* the group before the first entry, once Redis answers */
			redisReply *g = lmd_redis_cmd(&q->rec, "XGROUP CREATE " LMD_FARM_STREAM " "
							       LMD_FARM_GROUP " 0 MKSTREAM");
			grouped = g != NULL;
			if (g)
				freeReplyObject(g);
		}
		mark_lost(q);
		redisReply *z = lmd_redis_cmd(&q->rec, "ZREMRANGEBYSCORE lm:workers -inf %.3f",
					      wall_now() - (q->retention > 1 ? q->retention : 1));
		if (z)
			freeReplyObject(z);
		double every = q->claim_after > 0 ? q->claim_after : 30;
		if (lm_now() - last_orphans >= every) {
			reconcile_orphans(q);
			last_orphans = lm_now();
		}
		for (double t0 = lm_now(); lm_now() - t0 < 1 && !atomic_load(&q->stop);) {
			struct timespec ts = { 0, 50000000L };
			nanosleep(&ts, NULL);
		}
	}
	return NULL;
}
