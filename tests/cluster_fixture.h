/* cluster_fixture.h -- synthetic matrices for the clustering tests
 * (test_cluster.c: estimates and representatives; test_cluster_cost.c:
 * the clustering's structure and cost).  The reduced matrix is R sampled
 * rows of the full one. */
#ifndef LM_TEST_CLUSTER_FIXTURE_H
#define LM_TEST_CLUSTER_FIXTURE_H

#include "util.h"

#include <stddef.h>
#include <stdint.h>

/* A full matrix: P pixels x n lights x 3 channels, column j at A[j*P*3]. */
struct mat {
	size_t P, n, R;
	float *A;      /* full */
	float *red;    /* reduced: R rows, column j at red[j*3R] */
	float *power;  /* n */
	float *local;  /* n or NULL: the prior's local part (lm_cluster_mrcs_local) */
	double *exact; /* P*3: the sum of all columns */
	uint32_t *rows;
	unsigned char *unseen_px; /* P: pixel lit only by lights no row sees */
};

void mat_free(struct mat *m);
/* Whether pixel i is one of m's sampled rows. */
int in_rows(const struct mat *m, size_t i);
/* A P x n matrix of zeros, its rows picked, g seeded (seed, stream). */
void mat_start(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed, uint64_t stream,
	       lm_rng *g);
/* Stratified rows, then the reduced matrix and the exact sum. */
void mat_finish(struct mat *m, lm_rng *g);
/* Low rank plus noise, nonnegative; the last nzero lights light only a few
 * pixels that no sampled row contains (zero-norm reduced columns). */
void make_lowrank(struct mat *m, size_t P, size_t n, size_t R, size_t nzero, uint64_t seed);
/* The notes' bad case: every light lights a few pixels around it only. */
void make_local(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed);

#endif
