/* farm_worker_local.h -- what the farm worker's files share (not for
 * other files: they go through farm.h).  farm_worker.c runs the threads
 * (take, cancel, heartbeat) and hands each entry to farm_intake.c, which
 * refuses it with a reason or renders it through farm_watch.c (queued on
 * this node, watched, its progress and images stored), whose end
 * farm_finish.c stores; each calls only the ones after it. */
#ifndef LMD_FARM_WORKER_LOCAL_H
#define LMD_FARM_WORKER_LOCAL_H

#include "farm.h"
#include "farm_frames.h"
#include "farm_split.h"
#include "jobs.h"

#include <pthread.h>
#include <stdatomic.h>
#include <time.h>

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

static inline const char *str_of(const redisReply *r)
{
	return r && r->type == REDIS_REPLY_STRING ? r->str : NULL;
}

static inline void reply_free(redisReply *r)
{
	if (r)
		freeReplyObject(r);
}

static inline double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* --- farm_intake.c --- */

/* A job entry (part < 0, task < 0), a split job's part entry or a
 * frames job's task entry: decides whether to render it, and how. */
void lmd_farm_intake(struct lmd_farm_worker *w, const char *entry, const char *id, int part,
		     int task);

/* --- farm_watch.c --- */

/* Queues job id of entry on this node and watches it to its end (split:
 * a plan call or a part of a split job, else NULL; fr: a frames job's
 * frames, a task of them or all, else NULL), storing its progress and
 * images as they come and then its end (farm_finish.c), which XACKs.
 * Returns with the entry unacknowledged when stopping. */
void lmd_farm_watch_job(struct lmd_farm_worker *w, const char *entry, const char *id,
			const struct lmd_jobspec *spec0, unsigned long long base,
			struct lmd_farm_split *split, struct lmd_farm_frames *fr,
			long long deliveries);

/* --- farm_finish.c --- */

/* PUBLISH lm:job id. */
void lmd_farm_publish(struct lmd_farm_worker *w, const char *id);
/* Acknowledges entry and deletes it from the stream: nothing reads an
 * acknowledged entry again, and the stream stays as long as the work
 * still waiting or running. */
void lmd_farm_ack(struct lmd_farm_worker *w, const char *entry);
/* Stores img as the job's latest image: with version > 0, as that
 * version; with 0, as the next version (a split job's parts).  Returns
 * the version stored, 0 when skipped. */
unsigned long long lmd_farm_store_image(struct lmd_farm_worker *w, const char *id,
					const struct lm_image *img, unsigned long long version);
/* Stores a job's end that never rendered (cancelled before, or over its
 * deliveries) unless one is stored already, with its event. */
void lmd_farm_end_unrendered(struct lmd_farm_worker *w, const char *id, const char *state,
			     const char *error);
/* Redis refused one of the job's writes: the job ends failed saying why,
 * its image deleted, its split keys gone (parts >= 2), entry acknowledged. */
void lmd_farm_fail_refused(struct lmd_farm_worker *w, const char *entry, const char *id,
			   int parts);
/* A job's end (its final image, then its state and final event in one
 * script that stores only if no other worker stored first), published,
 * then entry XACKed. */
void lmd_farm_store_end(struct lmd_farm_worker *w, const char *entry, const char *id,
			struct lmd_job *j, unsigned long long base, double progress,
			const struct lmd_farm_split *split);
/* A frame task's end: done (the last task ends the job), or the job ends
 * failed or cancelled with it.  Then XACKs. */
void lmd_farm_task_end(struct lmd_farm_worker *w, const char *entry, struct lmd_job *j,
		       struct lmd_farm_frames *fr);

#endif
