/* rng.h -- the renderer's random numbers: a small, seedable generator
 * (PCG32), so that every random choice is reproducible from the job's
 * seed, and the draws built on it.  A generator is the caller's: one per
 * thread or stream, no shared state. */
#ifndef LM_RNG_H
#define LM_RNG_H

#include <stddef.h>
#include <stdint.h>

typedef struct lm_rng { uint64_t state, inc; } lm_rng;
void lm_rng_seed(lm_rng *r, uint64_t seed, uint64_t stream);
uint32_t lm_rng_u32(lm_rng *r);
float lm_rng_float(lm_rng *r);   /* uniform in [0, 1) */
double lm_rng_double(lm_rng *r); /* uniform in [0, 1) */
uint32_t lm_rng_below(lm_rng *r, uint32_t n); /* uniform in [0, n), n > 0 */
/* order[0..n) = a uniformly random permutation of 0..n-1 (Fisher-Yates). */
void lm_rng_permutation(lm_rng *r, uint32_t *order, size_t n);

/* The first i in [0, n) with cdf[i] > u, for a non-decreasing cdf and
 * u in [0, cdf[n-1]); n - 1 if none (n > 0). */
size_t lm_cdf_find(const double *cdf, size_t n, double u);

#endif
