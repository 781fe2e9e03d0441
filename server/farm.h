/* farm.h -- lumatrixd as a farm node behind Redis (--redis URL --role).
 *
 * The keys (one schema, shared by both halves):
 *   lm:stream            the job stream; consumer group lm:workers; an
 *                        entry is {id: JOB}; acknowledged entries are
 *                        deleted (XDEL), so its length is the work
 *                        waiting or running
 *   lm:job:JOB           hash: spec (struct lmd_jobspec, the same build on
 *                        every node: wire, below), wire, state, stage, progress, error, stats
 *                        (struct lm_render_stats), worker, version (of the
 *                        latest image), deliveries, renders (final images
 *                        stored: 1 for a done job), cancel, created; a
 *                        split job's planned, parts, plan_renders,
 *                        part_renders, deliveries:K, est:K, part_worker:K
 *   lm:stream entries    {id: JOB} for a job, {id: JOB, part: K} for part
 *                        K of a split job
 *   lm:job:JOB:f32       the latest image: int32 width, height, then float RGB
 *   lm:job:JOB:plan, :part:K, :est:K, :parts
 *                        a split job's plan, parts and estimates
 *                        (farm_split.h), deleted at its end
 *   lm:job:JOB:frame:N:f32, :frame:N:exr, :tdone; stream entries
 *                        {id: JOB, task: K}: a frames job's frames and
 *                        frame-range tasks (farm_frames.h)
 *   lm:job:JOB fields owner (the submitting token's name), events (the
 *                        event log: lines "T\tEVENT\tDETAIL\n", appended by
 *                        lmd_farm_event), rspec (the spec as the worker
 *                        resolved it: visibility, dmin...), note, lost (the
 *                        worker lost while it rendered the job, until a
 *                        worker takes it over), evtag:TAG (events once)
 *   lm:worker:NAME       a worker's heartbeat, a hash (name, host, pid,
 *                        threads, render_threads, state idle|rendering|
 *                        stopping|stopped, job, jobs_done, build, started,
 *                        seen) rewritten every --heartbeat seconds with a
 *                        TTL of 3 heartbeats: gone = the worker is lost
 *   lm:workers           sorted set of worker names by last heartbeat (a
 *                        name whose hash is gone is a lost worker; names
 *                        older than the retention time are dropped)
 *   lm:jobs              sorted set of job ids by creation time
 *   channel lm:job       JOB, published after every change of that job
 *   channel lm:cancel    JOB, published by DELETE of a running job
 *   lm:worker-jobs       hash: jobs done per worker (consumer name);
 *   lm:worker-last       sorted set: each worker by the time of its last
 *                        job done (both: farm_finish.c count_done,
 *                        farm_worker.c prune)
 * Retention (--retention, one setting for all of it): a finished job's
 * keys expire after the retention time; lm:jobs drops ids whose keys are
 * gone, lm:worker-jobs workers that ended no job for that long, and both
 * worker keys expire when none did (farm_worker.c prune).  No EXR is
 * stored: every api node encodes its own from the floats.
 *
 * The commands the farm sends, which deploy/redis/lumatrix.conf's ACL
 * gives user lumatrix and nothing more (a new one must be added there;
 * test farm_redis_acl_exact runs the refused ones): GET SET EXISTS DEL
 * EXPIRE HGET HMGET HGETALL HSET HSETNX HINCRBY HDEL SADD SCARD ZADD ZRANGE
 * ZRANGEBYSCORE ZREM ZREMRANGEBYSCORE PEXPIRE (the heartbeats) XADD XACK XDEL
 * XLEN XRANGE (the reconciler) XPENDING XCLAIM XAUTOCLAIM
 * XREADGROUP XGROUP CREATE PUBLISH SUBSCRIBE EVAL (scripts call only
 * these) INFO (memory, for the out-of-memory message), and AUTH.  No
 * SELECT: the farm's keys are in database 0.
 *
 * The api half (queue_redis.c) is a queue backend (queue.h): push writes
 * the job's hash and XADDs it; a sync thread subscribed to lm:job keeps
 * the node's job table a mirror of Redis (creating the jobs other nodes
 * took, applying state, stage, progress, images), so the unchanged HTTP
 * layer serves every job, and its long-polls, streams and event feeds wake
 * on Redis pub/sub.  DELETE goes to Redis (lmd_queue_deleted).
 *
 * The worker half (farm_worker.c, farm_intake.c, farm_watch.c,
 * farm_finish.c: farm_worker_local.h) takes entries with XAUTOCLAIM (entries
 * idle longer than claim_after) or XREADGROUP, renders each through the
 * node's own job table, local queue and render threads, writes progress
 * and images to Redis as they come, keeps its entry claimed (XCLAIM of
 * its own entry every claim_after / 3), and XACKs only after the final
 * image and state are stored.  A finished job is never rendered again; an
 * entry delivered more than max_deliveries times ends failed.  An idle
 * worker also takes over, at once, the pending entries of a worker whose
 * heartbeat is gone (or says stopped): a lost worker's job moves on as
 * soon as the loss is known, not after claim_after (which stays the
 * fallback for a worker that heartbeats but whose take thread is stuck).
 *
 * The api half also runs the reconciler (farm_reconcile.c), once a second:
 * it marks the jobs of lost workers (event "lost", field lost), drops
 * worker names past the retention time, and every claim_after finds jobs
 * `running` with no stream entry and no live worker (a final write that
 * Redis lost in a restart, say): seen so on two passes claim_after apart,
 * a whole job is re-queued (event "requeued"), a split or tasked one
 * fails naming why.
 */

#ifndef LMD_FARM_H
#define LMD_FARM_H

#include <stddef.h>
#include <stdio.h>
#include "redis_conn.h"

struct lmd_jobs;
struct lmd_queue;

/* The api backend over table jobs (the mirror), and the reconciler
 * (claim_after and retention as the workers').  Returns 0 and fills *q,
 * or a negative errno with err set (out of memory, no threads); Redis
 * unreachable at start is not an error: the threads retry, /healthz says
 * why, submissions get 503. */
int lmd_queue_redis_init(struct lmd_queue *q, const struct lmd_redis_url *url,
			 struct lmd_jobs *jobs, double claim_after, double retention, char *err,
			 size_t errlen);

struct lmd_farm_worker_config {
	const struct lmd_redis_url *url;
	struct lmd_jobs *jobs;     /* this node's own table (not the mirror) */
	struct lmd_queue *queue;   /* the local queue the render threads pop */
	struct lmd_scenes *scenes; /* where uploads from Redis are loaded */
	double claim_after;        /* seconds (> 0; the default: options.c) */
	int max_deliveries;        /* >= 1 (the default: options.c) */
	double retention;          /* seconds a finished job's keys live */
	double heartbeat;          /* seconds between heartbeats (0: 1) */
	int threads, render_threads; /* shown in the heartbeat */
};

struct lmd_farm_metrics {
	long jobs_taken, jobs_done, jobs_failed, claims, deliveries_exceeded;
};

struct lmd_farm_worker;
/* Starts the worker threads.  NULL with err set. */
struct lmd_farm_worker *lmd_farm_worker_start(const struct lmd_farm_worker_config *c, char *err,
					      size_t errlen);
/* Stops taking entries; a job still rendering is cancelled here and left
 * pending in the stream for another worker.  Joins the threads, frees. */
/* Returns within about 1.2 s whatever Redis does: 0, or -1 when a thread
 * was left waiting on Redis (w is then not freed; the caller exits
 * without freeing what those threads use). */
int lmd_farm_worker_stop(struct lmd_farm_worker *w);
void lmd_farm_worker_metrics(struct lmd_farm_worker *w, struct lmd_farm_metrics *m);

/* Appends an event to job id's log in Redis (never creating the hash of
 * a job that is gone); with tag (not NULL), only once per tag.  A
 * printf detail.  1 when appended, 0 when not (gone, tagged already,
 * the log full, Redis down). */
int lmd_farm_event(struct lmd_redis *r, const char *id, const char *tag, const char *kind,
		   const char *fmt, ...) __attribute__((format(printf, 5, 6)));
/* The event line lmd_farm_event appends ("T\tKIND\tDETAIL\n", the
 * detail's tabs and newlines made spaces; a printf detail), for a script
 * that appends it in the same step as the change it records
 * (LMD_FARM_LUA_EVENT): a job's end and the event that says so are one
 * write, so whoever reads the job (an api node's mirror, a feed's end)
 * sees both or neither. */
void lmd_farm_event_line(char *buf, size_t len, const char *kind, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
/* Lua defining event(line): appends line to KEYS[1]'s field events
 * unless that makes it longer than LMD_EVENTS_MAX (jobs.h), as
 * lmd_farm_event does.  After a script's "#!lua" line, if any. */
#define LMD_FARM_STR_(x) #x
#define LMD_FARM_STR(x) LMD_FARM_STR_(x)
#define LMD_FARM_LUA_EVENT                                                                    \
	"local function event(l) local e = redis.call('HGET', KEYS[1], 'events') or '' "      \
	"if #e + #l <= " LMD_FARM_STR(LMD_EVENTS_MAX) " then "                                 \
	"redis.call('HSET', KEYS[1], 'events', e .. l) end end "
/* The heartbeat TTL for a heartbeat of hb seconds (0: 1): 3 heartbeats. */
double lmd_farm_heartbeat_ttl(double hb);
/* 1 if worker name has a live heartbeat (its hash exists and its state is
 * not stopped), 0 if not, -1 when Redis did not answer. */
int lmd_farm_worker_alive(struct lmd_redis *r, const char *name);

/* 1 while Redis answers (process-wide: the last attempt of any thread). */
int lmd_farm_up(void *unused);
/* Why Redis does not answer (its own words: WRONGPASS..., NOAUTH...,
 * Connection refused), "" while it does. */
void lmd_farm_error(void *unused, char *buf, size_t len);
/* Appends the farm's /metrics lines to f: stream length and pending
 * entries (asked of Redis, one attempt), reconnections, and, from Redis,
 * jobs done per worker; with w (a worker node) its own counters. */
void lmd_farm_write_metrics(const struct lmd_redis_url *url, struct lmd_farm_worker *w, FILE *f);

/* The wire format of the hash's binary fields (spec: struct lmd_jobspec,
 * stats: struct lm_render_stats, which travel as this build's structs):
 * LMD_FARM_WIRE_FORMAT, bumped by hand whenever their meaning changes,
 * and the sizes and a few offsets this build sees.  Stored as the job's
 * `wire` field at submission; a worker refuses a job whose wire differs
 * from its own (the job ends failed, naming both), and an api node skips
 * it, so nodes of different builds fail with a clear error instead of
 * misreading each other's bytes.  Writes "lmwire/N/..." into buf. */
#define LMD_FARM_WIRE_FORMAT 3
void lmd_farm_wire(char *buf, size_t len);

#define LMD_FARM_STREAM "lm:stream"
#define LMD_FARM_GROUP "lm:workers"

/* The time to live, in whole seconds, of a finished job's keys: the
 * retention time, at least 1 (EXPIRE takes whole seconds above 0). */
static inline long lmd_farm_ttl(double retention)
{
	return (long)(retention > 1 ? retention : 1);
}

#endif
