/* test_cluster_poll.c -- progress and cancellation inside the MRCS
 * clustering (cluster.h, lm_cluster_mrcs_poll): the poll is called often
 * enough to show progress (non-decreasing fractions, no long silence),
 * never changes the clustering, and a stop request ends the clustering
 * within about 100 ms with nothing allocated. */
#include "test.h"

#include "cluster.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define N 60000
#define ROWS 100
#define K 900

/* Low rank plus noise, 2 % unseen columns (as bench_cluster.c makes). */
static float *make_matrix(float *power)
{
	size_t dim = 3 * ROWS;
	float *red = malloc((size_t)N * dim * sizeof(float));
	lm_rng g;
	lm_rng_seed(&g, 4242, 0);
	float U[8][3 * ROWS];
	for (int f = 0; f < 8; f++)
		for (size_t d = 0; d < dim; d++) {
			float u = lm_rng_float(&g);
			U[f][d] = u * u;
		}
	for (size_t j = 0; red && j < N; j++) {
		float s = 0.2f + lm_rng_float(&g) * lm_rng_float(&g) * 5, v[8];
		power[j] = s;
		for (int f = 0; f < 8; f++)
			v[f] = s * lm_rng_float(&g) * lm_rng_float(&g);
		float *x = red + j * dim;
		int unseen = lm_rng_below(&g, 50) == 0;
		for (size_t d = 0; d < dim; d++) {
			float a = 0;
			for (int f = 0; f < 8; f++)
				a += v[f] * U[f][d];
			x[d] = unseen ? 0 : a + 0.05f * s * lm_rng_float(&g);
		}
	}
	return red;
}

struct recorder {
	double t0, last, max_gap, last_fraction, stop_after, asked;
	int calls, decreasing;
};

static int record(void *ud, double f)
{
	struct recorder *r = ud;
	double now = lm_now();
	if (now - r->last > r->max_gap)
		r->max_gap = now - r->last;
	r->last = now;
	r->decreasing |= f < r->last_fraction || f < 0 || f > 1;
	r->last_fraction = f;
	r->calls++;
	if (r->stop_after > 0 && now - r->t0 >= r->stop_after) {
		if (!r->asked)
			r->asked = now;
		return 1;
	}
	return 0;
}

LM_TEST(cluster_poll_progress_and_cancel)
{
	size_t dim = 3 * ROWS;
	float *power = malloc(N * sizeof(float)), *red = power ? make_matrix(power) : NULL;
	struct lm_clustering a = LM_CLUSTERING_INIT, b = LM_CLUSTERING_INIT, c = LM_CLUSTERING_INIT;
	char err[256] = "";
	LM_CHECK(red, "out of memory");
	double t0 = lm_now();
	LM_CHECK(lm_cluster_mrcs(red, N, dim, K, power, 7, 0, &a, err, sizeof(err)) == 0, "%s", err);
	double plain = lm_now() - t0;

	/* a poll that never stops: the same clustering, and steady reports */
	struct recorder r = { .t0 = lm_now(), .last = lm_now() };
	struct lm_cluster_poll poll = { record, &r };
	LM_CHECK(lm_cluster_mrcs_poll(red, N, dim, K, power, NULL, 7, 0, &poll, &b, err,
				      sizeof(err)) == 0, "%s", err);
	double tail = lm_now() - r.last;
	if (tail > r.max_gap)
		r.max_gap = tail;
	LM_NOTE("%d x %d x %d: clustering %.3f s, %d polls, longest silence %.3f s, last fraction %.2f",
		N, ROWS, K, plain, r.calls, r.max_gap, r.last_fraction);
	LM_CHECK(a.nclusters == b.nclusters && a.n == b.n &&
			 !memcmp(a.members, b.members, N * sizeof(*a.members)) &&
			 !memcmp(a.offsets, b.offsets, (a.nclusters + 1) * sizeof(*a.offsets)),
		 "the poll changed the clustering");
	LM_CHECK(!r.decreasing, "fractions decreased or left 0..1");
	LM_CHECK(r.calls >= 5, "only %d polls in %.3f s", r.calls, plain);
	LM_CHECK(r.max_gap < 0.1 + 0.1 * plain, "%.3f s without a poll", r.max_gap);

	/* stop a third of the way through */
	struct recorder s = { .t0 = lm_now(), .last = lm_now(), .stop_after = plain / 3 };
	poll.ud = &s;
	int rc = lm_cluster_mrcs_poll(red, N, dim, K, power, NULL, 7, 0, &poll, &c, err, sizeof(err));
	double latency = lm_now() - s.asked;
	LM_NOTE("cancelled %.3f s into the clustering, returned %.3f s after the request",
		s.asked - s.t0, latency);
	LM_CHECK(rc == -ECANCELED, "rc %d (%s)", rc, err);
	LM_CHECK(s.asked > 0 && latency < 0.1, "returned %.3f s after the stop request", latency);
	LM_CHECK(c.nclusters == 0 && !c.members && !c.offsets, "a cancelled clustering left arrays");
	lm_clustering_release(&a);
	lm_clustering_release(&b);
	free(red);
	free(power);
}
