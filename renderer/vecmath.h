/* vecmath.h -- small helpers on 3-vectors and on arrays of numbers.  Pure
 * functions: safe from any thread. */
#ifndef LM_VECMATH_H
#define LM_VECMATH_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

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
