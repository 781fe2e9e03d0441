/* parallel.c -- lm_parallel_for; see parallel.h. */
#include "parallel.h"

#include <pthread.h>
#include <stddef.h>
#include <unistd.h>

int lm_default_threads(void)
{
	long n = sysconf(_SC_NPROCESSORS_ONLN);
	if (n < 1)
		n = 1;
	if (n > 64)
		n = 64;
	return (int)n;
}

struct pf_task {
	void (*fn)(void *, size_t, size_t);
	void *ctx;
	size_t n, chunk;
	size_t next; /* guarded by lock */
	pthread_mutex_t lock;
};

static void *pf_worker(void *arg)
{
	struct pf_task *t = arg;
	for (;;) {
		pthread_mutex_lock(&t->lock);
		size_t b = t->next;
		t->next = b + t->chunk;
		pthread_mutex_unlock(&t->lock);
		if (b >= t->n)
			break;
		size_t e = b + t->chunk < t->n ? b + t->chunk : t->n;
		t->fn(t->ctx, b, e);
	}
	return NULL;
}

void lm_parallel_for(size_t n, int nthreads, void (*fn)(void *, size_t, size_t), void *ctx)
{
	if (n == 0)
		return;
	if (nthreads <= 0)
		nthreads = lm_default_threads();
	if (nthreads == 1 || n == 1) {
		fn(ctx, 0, n);
		return;
	}
	struct pf_task t = { .fn = fn, .ctx = ctx, .n = n, .next = 0 };
	/* Several chunks per thread balance uneven work. */
	t.chunk = n / ((size_t)nthreads * 8);
	if (t.chunk < 1)
		t.chunk = 1;
	pthread_mutex_init(&t.lock, NULL);
	pthread_t th[64];
	int started = 0;
	for (int i = 1; i < nthreads; i++)
		if (pthread_create(&th[started], NULL, pf_worker, &t) == 0)
			started++;
	pf_worker(&t);
	for (int i = 0; i < started; i++)
		pthread_join(th[i], NULL);
	pthread_mutex_destroy(&t.lock);
}
