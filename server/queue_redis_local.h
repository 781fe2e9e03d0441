/* queue_redis_local.h -- what the farm's api half shares (not for other
 * files: they go through farm.h and queue.h): the backend's state, which
 * queue_redis.c (submissions, the mirror, the workers list) and
 * farm_reconcile.c (the reconciler thread) use; queue_redis.c starts the
 * reconciler and calls nothing else of it, which calls nothing back. */
#ifndef LMD_QUEUE_REDIS_LOCAL_H
#define LMD_QUEUE_REDIS_LOCAL_H

#include "farm.h"

#include <pthread.h>
#include <stdatomic.h>
#include <time.h>

struct seen {
	char id[32];
	unsigned long long version;
	unsigned long long *fv;     /* a frames job's frame versions applied, or NULL */
};

struct orphan {
	char id[32];
	int pass;                   /* the reconciler pass that last saw it orphaned */
};

struct rq {
	struct lmd_jobs *jobs;
	double claim_after, retention;
	struct lmd_redis rec;       /* the reconciler's */
	pthread_t rthread;
	int rstarted;
	struct orphan *orphans;     /* the reconciler's (its thread only) */
	size_t norphans;
	int pass;
	pthread_mutex_t mu;         /* guards cmd */
	struct lmd_redis cmd;
	struct lmd_redis sub, rd;   /* the sync thread's */
	atomic_int stop;
	pthread_t thread;
	int started;
	pthread_mutex_t sync_mu;    /* serialises sync_one (sync thread, lookups); after mu */
	struct seen *seen;          /* image version applied per job (under sync_mu) */
	size_t nseen, capseen;
};

static inline const char *str_of(const redisReply *r)
{
	return r && r->type == REDIS_REPLY_STRING ? r->str : NULL;
}

static inline double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* The reconciler thread (arg: the struct rq), once a second until
 * q->stop: marks the jobs of lost workers, drops worker names past the
 * retention time, and every claim_after re-queues or fails the jobs left
 * running with no stream entry and no live worker (farm.h). */
void *lmd_farm_reconcile_main(void *arg);

#endif
