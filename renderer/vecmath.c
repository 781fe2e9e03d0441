/* vecmath.c -- small vector and number helpers; see vecmath.h. */
#include "vecmath.h"

#include <math.h>
#include <stdlib.h>

void lm_cross(const float *a, const float *b, float *out)
{
	float x = a[1] * b[2] - a[2] * b[1];
	float y = a[2] * b[0] - a[0] * b[2];
	float z = a[0] * b[1] - a[1] * b[0];
	out[0] = x;
	out[1] = y;
	out[2] = z;
}

static uint32_t spread10(uint32_t x)
{
	x &= 0x3ff;
	x = (x | (x << 16)) & 0x030000ff;
	x = (x | (x << 8)) & 0x0300f00f;
	x = (x | (x << 4)) & 0x030c30c3;
	x = (x | (x << 2)) & 0x09249249;
	return x;
}

uint32_t lm_morton3(const float p[3], const float lo[3], const float ext[3])
{
	uint32_t code = 0;
	for (int a = 0; a < 3; a++) {
		float u = (p[a] - lo[a]) / (ext[a] > 0 ? ext[a] : 1.0f);
		uint32_t q = (uint32_t)fminf(fmaxf(u * 1023.0f, 0.0f), 1023.0f);
		code |= spread10(q) << a;
	}
	return code;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

double lm_sort_median(double *v, size_t n)
{
	if (n == 0)
		return 0.0;
	qsort(v, n, sizeof(*v), cmp_double);
	return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
