/* pool.c -- see pool.h.  A mutex-guarded FIFO of tasks and a condition
 * the threads wait on. */
#include "pool.h"
#include "util.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

struct task {
	lmd_task_fn fn;
	void *arg;
	struct task *next;
};

struct lmd_pool {
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct task *head, *tail;
	size_t pending, done;
	int stopping, nthreads;
	pthread_t *tids;
};

static void *pool_main(void *arg)
{
	struct lmd_pool *p = arg;
	pthread_mutex_lock(&p->mu);
	for (;;) {
		while (!p->head && !p->stopping)
			pthread_cond_wait(&p->cv, &p->mu);
		struct task *t = p->head;
		if (!t)
			break; /* stopping and drained */
		p->head = t->next;
		if (!p->head)
			p->tail = NULL;
		pthread_mutex_unlock(&p->mu);
		t->fn(t->arg);
		free(t);
		pthread_mutex_lock(&p->mu);
		p->pending--;
		p->done++;
	}
	pthread_mutex_unlock(&p->mu);
	return NULL;
}

struct lmd_pool *lmd_pool_start(int threads, char *err, size_t errlen)
{
	struct lmd_pool *p = calloc(1, sizeof(*p));
	int n = threads > 0 ? threads : 1;
	if (!p || !(p->tids = calloc((size_t)n, sizeof(*p->tids)))) {
		free(p);
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	pthread_mutex_init(&p->mu, NULL);
	pthread_cond_init(&p->cv, NULL);
	for (; p->nthreads < n; p->nthreads++) {
		int rc = pthread_create(&p->tids[p->nthreads], NULL, pool_main, p);
		if (rc) {
			lm_seterr(err, errlen, "cannot start worker thread %d: %s", p->nthreads,
				  strerror(rc));
			lmd_pool_stop(p);
			return NULL;
		}
	}
	return p;
}

int lmd_pool_submit(struct lmd_pool *p, lmd_task_fn fn, void *arg)
{
	struct task *t = malloc(sizeof(*t));
	if (!t)
		return -ENOMEM;
	*t = (struct task){ .fn = fn, .arg = arg };
	pthread_mutex_lock(&p->mu);
	if (p->stopping) {
		pthread_mutex_unlock(&p->mu);
		free(t);
		return -ESHUTDOWN;
	}
	if (p->tail)
		p->tail->next = t;
	else
		p->head = t;
	p->tail = t;
	p->pending++;
	pthread_cond_signal(&p->cv);
	pthread_mutex_unlock(&p->mu);
	return 0;
}

size_t lmd_pool_pending(struct lmd_pool *p)
{
	pthread_mutex_lock(&p->mu);
	size_t n = p->pending;
	pthread_mutex_unlock(&p->mu);
	return n;
}

size_t lmd_pool_done(struct lmd_pool *p)
{
	pthread_mutex_lock(&p->mu);
	size_t n = p->done;
	pthread_mutex_unlock(&p->mu);
	return n;
}

void lmd_pool_stop(struct lmd_pool *p)
{
	if (!p)
		return;
	pthread_mutex_lock(&p->mu);
	p->stopping = 1;
	pthread_cond_broadcast(&p->cv);
	pthread_mutex_unlock(&p->mu);
	for (int i = 0; i < p->nthreads; i++)
		pthread_join(p->tids[i], NULL);
	pthread_cond_destroy(&p->cv);
	pthread_mutex_destroy(&p->mu);
	free(p->tids);
	free(p);
}
