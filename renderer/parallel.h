/* parallel.h -- lm_parallel_for: a function over [0, n) on a fixed number
 * of threads, created per call (work items should be coarse) and joined
 * before it returns. */
#ifndef LM_PARALLEL_H
#define LM_PARALLEL_H

#include <stddef.h>

/* Number of worker threads used by lm_parallel_for when nthreads == 0. */
int lm_default_threads(void);
/* Calls fn(ctx, begin, end) on disjoint chunks covering [0, n), from
 * nthreads threads (0: lm_default_threads()).  Returns when all are done. */
void lm_parallel_for(size_t n, int nthreads,
		     void (*fn)(void *ctx, size_t begin, size_t end), void *ctx);

#endif
