/* util.h -- small helpers shared by every renderer module.
 *
 * Errors travel in a caller-supplied buffer (err, errlen); lm_seterr writes
 * into it with printf formatting and tolerates err == NULL.  lm_now() is a
 * monotonic clock in seconds.  lm_rng is a small, seedable generator
 * (PCG32) so that every random choice in the renderer is reproducible from
 * the job's seed.  lm_parallel_for runs a function over [0, n) on a fixed
 * number of threads (created per call; work items should be coarse).
 */
#ifndef LM_UTIL_H
#define LM_UTIL_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

void lm_seterr(char *err, size_t errlen, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
double lm_now(void);

/* Reads a whole file; *len receives its size.  Returns a malloc'd buffer
 * (one extra NUL byte appended) the caller frees, or NULL with err set. */
char *lm_read_file(const char *path, size_t *len, char *err, size_t errlen);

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

/* Number of worker threads used by lm_parallel_for when nthreads == 0. */
int lm_default_threads(void);
/* Calls fn(ctx, begin, end) on disjoint chunks covering [0, n), from
 * nthreads threads (0: lm_default_threads()).  Returns when all are done. */
void lm_parallel_for(size_t n, int nthreads,
		     void (*fn)(void *ctx, size_t begin, size_t end), void *ctx);

/* Large scratch buffers that outlive a job.  A freed buffer of hundreds
 * of MB goes back to the kernel, and faulting it in again page by page is
 * dear (a large share of an MRCS job's rows: bench/TUNING.md, "Scratch
 * buffers").  So lm_scratch_free keeps the last buffer freed (one, the larger of two, at
 * most LM_SCRATCH_KEEP bytes) for the next lm_scratch_alloc that fits in
 * it; the process holds that memory until lm_scratch_release.  Contents
 * are undefined: the caller initialises what it reads.  Thread-safe. */
#define LM_SCRATCH_KEEP ((size_t)1 << 30)
void *lm_scratch_alloc(size_t bytes);     /* NULL when out of memory */
void lm_scratch_free(void *p);            /* NULL: nothing */
void lm_scratch_release(void);            /* frees the kept buffer */

/* Vector helpers. */
/* Sorts v (n values) ascending and returns their median (the mean of the
 * middle two for even n, 0 for n == 0). */
double lm_sort_median(double *v, size_t n);

/* The 30-bit Morton code of p in the box lo + [0, ext] (10 bits per axis,
 * clamped; ext <= 0 counts as 1): nearby points get nearby codes. */
uint32_t lm_morton3(const float p[3], const float lo[3], const float ext[3]);

static inline float lm_dot(const float *a, const float *b)
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
/* v /= |v| (unchanged when zero); inline: the shading's hot path. */
static inline void lm_normalize(float *v)
{
	float l = sqrtf(lm_dot(v, v));
	if (l > 0) {
		v[0] /= l;
		v[1] /= l;
		v[2] /= l;
	}
}
void lm_cross(const float *a, const float *b, float *out);

#endif
