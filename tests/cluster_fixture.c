/* cluster_fixture.c -- see cluster_fixture.h. */
#include "cluster_fixture.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void mat_free(struct mat *m)
{
	free(m->A);
	free(m->red);
	free(m->power);
	free(m->local);
	free(m->exact);
	free(m->rows);
	free(m->unseen_px);
	memset(m, 0, sizeof(*m));
}

int in_rows(const struct mat *m, size_t i)
{
	for (size_t r = 0; r < m->R; r++)
		if (m->rows[r] == i)
			return 1;
	return 0;
}

/* Stratified rows, then the reduced matrix and the exact sum. */
void mat_finish(struct mat *m, lm_rng *g)
{
	m->red = calloc(m->n * 3 * m->R, sizeof(float));
	m->exact = calloc(m->P * 3, sizeof(double));
	for (size_t j = 0; j < m->n; j++)
		for (size_t r = 0; r < m->R; r++)
			for (int ch = 0; ch < 3; ch++)
				m->red[j * 3 * m->R + 3 * r + ch] = m->A[(j * m->P + m->rows[r]) * 3 + ch];
	for (size_t j = 0; j < m->n; j++)
		for (size_t i = 0; i < m->P * 3; i++)
			m->exact[i] += m->A[j * m->P * 3 + i];
	(void)g;
}

static void pick_rows(struct mat *m, lm_rng *g)
{
	m->rows = malloc(m->R * sizeof(uint32_t));
	for (size_t r = 0; r < m->R; r++) {
		size_t a = r * m->P / m->R, b = (r + 1) * m->P / m->R;
		m->rows[r] = (uint32_t)(a + lm_rng_below(g, (uint32_t)(b - a)));
	}
}

/* A P x n matrix of zeros, its rows picked, g seeded (seed, stream). */
void mat_start(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed, uint64_t stream,
		      lm_rng *g)
{
	lm_rng_seed(g, seed, stream);
	memset(m, 0, sizeof(*m));
	m->P = P, m->n = n, m->R = R;
	m->A = calloc(P * n * 3, sizeof(float));
	m->power = malloc(n * sizeof(float));
	m->unseen_px = calloc(P, 1);
	pick_rows(m, g);
}

/* Low rank plus noise, nonnegative; the last nzero lights light only a few
 * pixels that no sampled row contains (zero-norm reduced columns). */
void make_lowrank(struct mat *m, size_t P, size_t n, size_t R, size_t nzero, uint64_t seed)
{
	enum { RANK = 3 };
	lm_rng g;
	mat_start(m, P, n, R, seed, 99, &g);
	float *U = malloc(P * RANK * sizeof(float));
	for (size_t i = 0; i < P * RANK; i++) {
		float u = lm_rng_float(&g);
		U[i] = u * u;
	}
	for (size_t j = 0; j < n; j++) {
		float s = expf(1.5f * (lm_rng_float(&g) + lm_rng_float(&g) - 1.0f)); /* strength */
		float col[3], v[RANK];
		for (int ch = 0; ch < 3; ch++)
			col[ch] = 0.3f + 0.7f * lm_rng_float(&g);
		for (int f = 0; f < RANK; f++)
			v[f] = lm_rng_float(&g);
		m->power[j] = s * (0.5f + lm_rng_float(&g)); /* a rough proxy, as in a renderer */
		float *a = m->A + j * P * 3;
		if (j >= n - nzero) {
			/* A light behind a wall: 4 unsampled pixels. */
			for (int t = 0; t < 4; t++) {
				size_t i;
				do
					i = lm_rng_below(&g, (uint32_t)P);
				while (in_rows(m, i));
				m->unseen_px[i] = 1;
				for (int ch = 0; ch < 3; ch++)
					a[i * 3 + ch] += 20.0f * s * col[ch];
			}
			continue;
		}
		for (size_t i = 0; i < P; i++) {
			float dot = 0;
			for (int f = 0; f < RANK; f++)
				dot += U[i * RANK + f] * v[f];
			for (int ch = 0; ch < 3; ch++)
				a[i * 3 + ch] = s * col[ch] * dot + 0.05f * s * lm_rng_float(&g);
		}
	}
	free(U);
	mat_finish(m, &g);
}

/* The notes' bad case: every light lights a few pixels around it only. */
void make_local(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed)
{
	lm_rng g;
	mat_start(m, P, n, R, seed, 98, &g);
	for (size_t j = 0; j < n; j++) {
		float s = 0.5f + lm_rng_float(&g);
		size_t c = lm_rng_below(&g, (uint32_t)P);
		m->power[j] = s;
		float *a = m->A + j * P * 3;
		for (int d = -3; d <= 3; d++) {
			long i = (long)c + d;
			if (i < 0 || i >= (long)P)
				continue;
			float f = s / (1.0f + d * d);
			for (int ch = 0; ch < 3; ch++)
				a[i * 3 + ch] = f * (ch == 0 ? 1.0f : 0.6f);
		}
	}
	mat_finish(m, &g);
	/* Pixels that only unseen lights reach. */
	memset(m->unseen_px, 1, P);
	for (size_t j = 0; j < n; j++) {
		int seen = 0;
		for (size_t d = 0; d < 3 * R; d++)
			seen |= m->red[j * 3 * R + d] != 0;
		for (size_t i = 0; i < P && seen; i++)
			if (m->A[(j * P + i) * 3] != 0)
				m->unseen_px[i] = 0;
	}
}
