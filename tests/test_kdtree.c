/* test_kdtree.c -- k nearest neighbours against brute force. */
#include "kdtree.h"
#include "test.h"
#include "util.h"

#include <math.h>
#include <stdlib.h>

/* n random points in the unit box, y scaled by ys, the last dups of them
 * copies of the first (ties go to the lower index); *g is left seeded for
 * the queries. */
static float *cloud(size_t n, uint64_t seed, uint64_t stream, float ys, size_t dups, lm_rng *g)
{
	float *p = malloc(n * 3 * sizeof(*p));
	lm_rng_seed(g, seed, stream);
	for (size_t i = 0; p && i < n * 3; i++)
		p[i] = lm_rng_float(g) * (i % 3 == 1 ? ys : 1.0f);
	for (size_t i = 0; p && i < dups; i++)
		for (int a = 0; a < 3; a++)
			p[3 * (n - 1 - i) + a] = p[3 * i + a];
	return p;
}

LM_TEST(kdtree_matches_brute_force)
{
	enum { N = 3000, KMAX = 100, Q = 300 };
	lm_rng g;
	float *p = cloud(N, 7, 1, 0.1f, 30, &g); /* flat */
	struct lm_kdtree *t = lm_kdtree_create(p, N, 3);
	LM_CHECK(t != NULL, "create");
	uint32_t idx[KMAX];
	float d2[KMAX];
	for (int q = 0; q < Q && t; q++) {
		size_t K = q % 3 ? 8 : KMAX; /* few, and many (the probe's) */
		float x[3] = { lm_rng_float(&g), lm_rng_float(&g) * 0.1f, lm_rng_float(&g) };
		if (q < 30)
			for (int a = 0; a < 3; a++)
				x[a] = p[3 * q + a];
		if (q >= Q - 60) /* far outside the cloud (a light far from view) */
			for (int a = 0; a < 3; a++)
				x[a] = x[a] * 11.0f - 5.0f;
		size_t m = lm_kdtree_knn(t, x, K, idx, d2);
		LM_CHECK(m == K, "query %d: %zu found", q, m);
		/* brute force: the K smallest (d2, index) pairs, in order */
		uint32_t bi[KMAX];
		float bd[KMAX];
		size_t bm = 0;
		for (uint32_t i = 0; i < N; i++) {
			float dx = p[3 * i] - x[0], dy = p[3 * i + 1] - x[1], dz = p[3 * i + 2] - x[2];
			float d = dx * dx + dy * dy + dz * dz;
			if (bm == K && !(d < bd[K - 1]))
				continue;
			size_t s = bm < K ? bm++ : K - 1;
			while (s > 0 && bd[s - 1] > d) {
				bd[s] = bd[s - 1];
				bi[s] = bi[s - 1];
				s--;
			}
			bd[s] = d;
			bi[s] = i;
		}
		for (size_t k = 0; k < K; k++)
			LM_CHECK(idx[k] == bi[k] && d2[k] == bd[k], "query %d, neighbour %zu: %u (%g) != %u (%g)", q,
				 k, idx[k], d2[k], bi[k], bd[k]);
	}
	LM_CHECK(lm_kdtree_knn(t, p, 0, idx, d2) == 0, "k = 0");
	lm_kdtree_destroy(t);
	struct lm_kdtree *one = lm_kdtree_create(p, 1, 3);
	LM_CHECK(one && lm_kdtree_knn(one, p + 3, 8, idx, d2) == 1 && idx[0] == 0, "one point");
	lm_kdtree_destroy(one);
	struct lm_kdtree *none = lm_kdtree_create(p, 0, 3);
	LM_CHECK(none && lm_kdtree_knn(none, p, 8, idx, d2) == 0, "no points");
	lm_kdtree_destroy(none);
	free(p);
}

/* The k nearest among the points within a bound, as a set: brute force. */
static int within_matches(const float *p, size_t n, const float x[3], size_t k, float bound2,
			  const uint32_t *idx, const float *d2, size_t m)
{
	size_t want = 0;
	unsigned char *in = calloc(n, 1);
	float *d = malloc(n * sizeof(*d));
	int ok = in && d;
	for (size_t i = 0; ok && i < n; i++) {
		float dx = p[3 * i] - x[0], dy = p[3 * i + 1] - x[1], dz = p[3 * i + 2] - x[2];
		d[i] = dx * dx + dy * dy + dz * dz;
	}
	/* the rank of each point within the bound by (d, index) */
	for (size_t i = 0; ok && i < n; i++) {
		if (!(d[i] <= bound2))
			continue;
		size_t rank = 0;
		for (size_t j = 0; j < n && rank < k; j++)
			rank += d[j] <= bound2 && (d[j] < d[i] || (d[j] == d[i] && j < i));
		if (rank < k) {
			in[i] = 1;
			want++;
		}
	}
	ok = ok && m == want;
	for (size_t q = 0; ok && q < m; q++) {
		ok = idx[q] < n && in[idx[q]] && d2[q] == d[idx[q]];
		if (ok)
			in[idx[q]] = 0; /* each once */
	}
	free(in);
	free(d);
	return ok;
}

LM_TEST(kdtree_within_bound)
{
	/* More points than a bounded query collects (4096), so a loose bound
	 * takes the heap's path too. */
	enum { N = 6000, K = 64, Q = 200 };
	lm_rng g;
	float *p = cloud(N, 11, 2, 1.0f, 20, &g);
	struct lm_kdtree *t = lm_kdtree_create(p, N, 3);
	LM_CHECK(t != NULL, "create");
	uint32_t idx[K], ref[K];
	float d2[K], rd[K];
	for (int q = 0; q < Q && t; q++) {
		float x[3] = { lm_rng_float(&g), lm_rng_float(&g), lm_rng_float(&g) };
		if (q < 20)
			for (int a = 0; a < 3; a++)
				x[a] = p[3 * q + a];
		size_t rm = lm_kdtree_knn(t, x, K, ref, rd);
		/* the bounds: exactly the k-th distance (the set of knn), a
		 * loose one, one that holds fewer than k points, none, infinity */
		float bounds[] = { rd[rm - 1], rd[rm - 1] * 1.7f, rd[rm / 3], 0.0f, INFINITY };
		for (int b = 0; b < 5; b++) {
			size_t m = lm_kdtree_knn_within(t, x, K, bounds[b], idx, d2);
			LM_CHECK(within_matches(p, N, x, K, bounds[b], idx, d2, m),
				 "query %d, bound %d (%g): %zu found", q, b, bounds[b], m);
			if (b == 0 || b == 4)
				LM_CHECK(m == rm, "query %d, bound %d: %zu of %zu", q, b, m, rm);
		}
	}
	float nan = NAN;
	/* point 0 and its duplicate, the only points at distance 0 */
	LM_CHECK(lm_kdtree_knn_within(t, p, K, nan, idx, d2) == 2, "a NaN bound counts as 0");
	lm_kdtree_destroy(t);
	free(p);
}
