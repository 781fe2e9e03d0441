/* queue_local.c -- the in-process queue backend: a bounded FIFO under a
 * mutex and condition variable (see queue.h).  A job cancelled while
 * queued is taken out of the FIFO the next time anyone pushes or asks the
 * length, so it frees its slot at once (with --max-queued 20, cancelling
 * the 20 waiting jobs used to leave the queue full until a running job
 * ended); the render thread still skips one popped meanwhile.  Locks:
 * q->mu, then a job's own lock (lmd_job_finished) inside it. */
#include "queue.h"
#include "jobs.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>

struct node {
	struct node *next;
	struct lmd_job *job;
};

struct local {
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct node *head, *tail;
	size_t len, max;
	int closed;
};

/* Unlinks every finished (cancelled) job (q->mu held). */
static void purge(struct local *q)
{
	struct node *prev = NULL;
	for (struct node **l = &q->head; *l;) {
		struct node *n = *l;
		if (lmd_job_finished(n->job)) {
			*l = n->next;
			q->len--;
			lmd_job_put(n->job);
			free(n);
		} else {
			prev = n;
			l = &n->next;
		}
	}
	q->tail = prev;
}

static int local_push(void *impl, struct lmd_job *j)
{
	struct local *q = impl;
	struct node *n = malloc(sizeof(*n));
	if (!n)
		return -ENOMEM;
	n->next = NULL;
	n->job = j;
	pthread_mutex_lock(&q->mu);
	purge(q);
	int rc = q->closed ? -ESHUTDOWN : q->len >= q->max ? -EAGAIN : 0;
	if (rc == 0) {
		lmd_job_get(j);
		if (q->tail)
			q->tail->next = n;
		else
			q->head = n;
		q->tail = n;
		q->len++;
		pthread_cond_signal(&q->cv);
	}
	pthread_mutex_unlock(&q->mu);
	if (rc)
		free(n);
	return rc;
}

/* Unlinks the head (q->mu held, queue not empty). */
static struct lmd_job *take(struct local *q)
{
	struct node *n = q->head;
	struct lmd_job *j = n->job;
	q->head = n->next;
	if (!q->head)
		q->tail = NULL;
	q->len--;
	free(n);
	return j;
}

static struct lmd_job *local_pop(void *impl)
{
	struct local *q = impl;
	struct lmd_job *j = NULL;
	pthread_mutex_lock(&q->mu);
	while (!q->closed && !q->head)
		pthread_cond_wait(&q->cv, &q->mu);
	if (!q->closed)
		j = take(q);
	pthread_mutex_unlock(&q->mu);
	return j;
}

static size_t local_length(void *impl)
{
	struct local *q = impl;
	pthread_mutex_lock(&q->mu);
	purge(q);
	size_t n = q->len;
	pthread_mutex_unlock(&q->mu);
	return n;
}

static void local_close(void *impl)
{
	struct local *q = impl;
	pthread_mutex_lock(&q->mu);
	q->closed = 1;
	pthread_cond_broadcast(&q->cv);
	pthread_mutex_unlock(&q->mu);
}

static struct lmd_job *local_drain(void *impl)
{
	struct local *q = impl;
	struct lmd_job *j = NULL;
	pthread_mutex_lock(&q->mu);
	if (q->head)
		j = take(q);
	pthread_mutex_unlock(&q->mu);
	return j;
}

static void local_destroy(void *impl)
{
	struct local *q = impl;
	struct lmd_job *j;
	while ((j = local_drain(q)) != NULL)
		lmd_job_put(j);
	pthread_mutex_destroy(&q->mu);
	pthread_cond_destroy(&q->cv);
	free(q);
}

static const struct lmd_queue_ops local_ops = {
	.name = "local",
	.push = local_push,
	.pop = local_pop,
	.length = local_length,
	.close = local_close,
	.drain = local_drain,
	.destroy = local_destroy,
};

int lmd_queue_local_init(struct lmd_queue *q, size_t max_queued)
{
	if (!max_queued) /* lumatrixd's --max-queued (options.c) is at least 1 */
		return -EINVAL;
	struct local *l = calloc(1, sizeof(*l));
	if (!l)
		return -ENOMEM;
	pthread_mutex_init(&l->mu, NULL);
	pthread_cond_init(&l->cv, NULL);
	l->max = max_queued;
	q->ops = &local_ops;
	q->impl = l;
	return 0;
}
