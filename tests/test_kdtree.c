/* test_kdtree.c -- k nearest neighbours against brute force. */
#include "kdtree.h"
#include "test.h"
#include "util.h"

#include <stdlib.h>

LM_TEST(kdtree_matches_brute_force)
{
	enum { N = 3000, KMAX = 100, Q = 300 };
	float *p = malloc(N * 3 * sizeof(*p));
	lm_rng g;
	lm_rng_seed(&g, 7, 1);
	for (int i = 0; i < N * 3; i++)
		p[i] = lm_rng_float(&g) * (i % 3 == 1 ? 0.1f : 1.0f); /* flat cloud */
	for (int i = 0; i < 30; i++) /* duplicates: ties go to the lower index */
		for (int a = 0; a < 3; a++)
			p[3 * (N - 1 - i) + a] = p[3 * i + a];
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
