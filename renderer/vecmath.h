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

/* An orthonormal pair t1, t2 perpendicular to the unit n. */
static inline void lm_onb(const float n[3], float t1[3], float t2[3])
{
	float a[3] = { 1, 0, 0 };
	if (fabsf(n[0]) > 0.7f) {
		a[0] = 0;
		a[1] = 1;
	}
	lm_cross(n, a, t1);
	lm_normalize(t1);
	lm_cross(n, t1, t2);
}

/* The unit direction with cosine cz about the unit n and azimuth phi. */
static inline void lm_around(const float n[3], float cz, float phi, float out[3])
{
	float t1[3], t2[3];
	lm_onb(n, t1, t2);
	float sz = sqrtf(fmaxf(0.0f, 1.0f - cz * cz));
	float cx = sz * cosf(phi), cy = sz * sinf(phi);
	for (int k = 0; k < 3; k++)
		out[k] = cx * t1[k] + cy * t2[k] + cz * n[k];
	lm_normalize(out);
}

#endif
