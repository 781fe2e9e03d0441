/* rng.c -- the seeded generator and its draws; see rng.h. */
#include "rng.h"

/* PCG32 (O'Neill), XSH RR variant. */
void lm_rng_seed(lm_rng *r, uint64_t seed, uint64_t stream)
{
	r->state = 0;
	r->inc = (stream << 1) | 1u;
	lm_rng_u32(r);
	r->state += seed;
	lm_rng_u32(r);
}

uint32_t lm_rng_u32(lm_rng *r)
{
	uint64_t old = r->state;
	r->state = old * 6364136223846793005ULL + r->inc;
	uint32_t xorshifted = (uint32_t)(((old >> 18u) ^ old) >> 27u);
	uint32_t rot = (uint32_t)(old >> 59u);
	return (xorshifted >> rot) | (xorshifted << ((-rot) & 31));
}

float lm_rng_float(lm_rng *r)
{
	return (lm_rng_u32(r) >> 8) * (1.0f / 16777216.0f);
}

double lm_rng_double(lm_rng *r)
{
	uint64_t hi = lm_rng_u32(r) >> 5, lo = lm_rng_u32(r) >> 6;
	return (hi * 67108864.0 + lo) * (1.0 / 9007199254740992.0);
}

uint32_t lm_rng_below(lm_rng *r, uint32_t n)
{
	/* Lemire's nearly divisionless method, with rejection for exactness. */
	uint64_t m = (uint64_t)lm_rng_u32(r) * n;
	uint32_t l = (uint32_t)m;
	if (l < n) {
		uint32_t t = (-n) % n;
		while (l < t) {
			m = (uint64_t)lm_rng_u32(r) * n;
			l = (uint32_t)m;
		}
	}
	return (uint32_t)(m >> 32);
}

void lm_rng_permutation(lm_rng *r, uint32_t *order, size_t n)
{
	for (size_t k = 0; k < n; k++)
		order[k] = (uint32_t)k;
	for (size_t k = n; k > 1; k--) {
		uint32_t i = lm_rng_below(r, (uint32_t)k);
		uint32_t t = order[k - 1];
		order[k - 1] = order[i];
		order[i] = t;
	}
}

size_t lm_cdf_find(const double *cdf, size_t n, double u)
{
	size_t lo = 0, hi = n - 1;
	while (lo < hi) {
		size_t mid = lo + (hi - lo) / 2;
		if (cdf[mid] > u)
			hi = mid;
		else
			lo = mid + 1;
	}
	return lo;
}
