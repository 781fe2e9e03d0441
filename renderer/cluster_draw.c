/* cluster_draw.c -- MRCS representatives: each cluster's member
 * probabilities |rho_j| / sum_C |rho| and one member drawn from them with
 * its weight (cluster.h: the estimate is unbiased).
 *
 * DESIGN: stateless; one rng stream per cluster (STREAM_REPS + c), so a
 * cluster's draw does not depend on the others or on the thread count.
 */
#include "cluster_local.h"

/* ---- representatives ---- */

/* The clustering's shape: offsets cover [0, n) with no empty cluster and
 * members are in range.  Sets *maxm to the largest cluster.  0 or -EINVAL. */
static int check_clustering(const struct lm_clustering *c, size_t *maxm)
{
	*maxm = 0;
	if (!c->offsets || !c->members || c->offsets[0] != 0 || c->offsets[c->nclusters] != c->n)
		return -EINVAL;
	for (size_t k = 0; k < c->nclusters; k++) {
		if (c->offsets[k + 1] <= c->offsets[k])
			return -EINVAL;
		size_t m = c->offsets[k + 1] - c->offsets[k];
		*maxm = m > *maxm ? m : *maxm;
	}
	for (size_t i = 0; i < c->n; i++)
		if (c->members[i] >= c->n)
			return -EINVAL;
	return 0;
}

/* The draw probabilities of cluster k's m members into v[0..m), summing
 * to 1 (cluster.h, lm_cluster_probabilities). */
static void cluster_probs(const struct lm_clustering *c, size_t k, const float *reduced,
			  size_t dim, const float *power, double *v)
{
	const uint32_t *mem = c->members + c->offsets[k];
	size_t m = c->offsets[k + 1] - c->offsets[k];
	int by_power = c->by_power && c->by_power[k];
	double W = 0, P = 0;
	if (!by_power)
		for (size_t i = 0; i < m; i++) {
			double w = c->norm ? c->norm[mem[i]]
					   : dim ? col_norm(reduced + (size_t)mem[i] * dim, dim) : 0;
			double q = c->prior && w > 0 ? c->prior[mem[i]] : 0;
			v[i] = q > 0 ? sqrt(w * w + q * q) : w;
			W += v[i];
		}
	if (by_power || !(W > 0)) {
		for (size_t i = 0; i < m; i++)
			P += v[i] = power ? power[mem[i]] : 0;
		W = P;
	}
	for (size_t i = 0; i < m; i++)
		v[i] = W > 0 ? v[i] / W : 1.0 / (double)m;
}

/* The argument checks both per-member functions share: a scratch of room
 * for the largest cluster, or NULL with *rc set (0: no clusters, nothing
 * to do). */
static double *member_scratch(const struct lm_clustering *c, const float *reduced, size_t dim,
			      int out_ok, int *rc)
{
	size_t maxm;
	*rc = -EINVAL;
	if (!c || (c->nclusters && !out_ok))
		return NULL;
	*rc = 0;
	if (c->nclusters == 0)
		return NULL;
	*rc = -EINVAL;
	if ((!c->norm && dim && !reduced) || check_clustering(c, &maxm))
		return NULL;
	double *v = malloc(maxm * sizeof(*v));
	*rc = v ? 0 : -ENOMEM;
	return v;
}

int lm_cluster_probabilities(const struct lm_clustering *c, const float *reduced, size_t dim,
			     const float *power, double *prob)
{
	int rc;
	double *v = member_scratch(c, reduced, dim, prob != NULL, &rc);
	if (!v)
		return rc;
	for (size_t k = 0; k < c->nclusters; k++) {
		const uint32_t *mem = c->members + c->offsets[k];
		cluster_probs(c, k, reduced, dim, power, v);
		for (size_t i = 0; i < c->offsets[k + 1] - c->offsets[k]; i++)
			prob[mem[i]] = v[i];
	}
	free(v);
	return 0;
}

/* Draws index i of m with probability p[i] (summing to 1); returns i and
 * sets *w to 1 / p[i].  Never returns an i with p[i] == 0. */
static size_t draw_member(lm_rng *r, const double *p, size_t m, float *w)
{
	double u = lm_rng_double(r), cum = 0;
	size_t pick = m, last = m;
	for (size_t i = 0; i < m && pick == m; i++) {
		if (!(p[i] > 0))
			continue;
		last = i;
		cum += p[i];
		if (u < cum)
			pick = i;
	}
	if (pick == m)
		pick = last; /* u landed on the rounding at the end */
	*w = (float)(1.0 / p[pick]);
	return pick;
}

int lm_cluster_representatives(const struct lm_clustering *c, const float *reduced,
			       size_t dim, const float *power, uint64_t seed,
			       uint32_t *rep, float *weight)
{
	int rc;
	double *v = member_scratch(c, reduced, dim, rep && weight, &rc);
	if (!v)
		return rc;
	for (size_t k = 0; k < c->nclusters; k++) {
		const uint32_t *mem = c->members + c->offsets[k];
		size_t m = c->offsets[k + 1] - c->offsets[k];
		lm_rng r;
		lm_rng_seed(&r, seed, STREAM_REPS + k);
		cluster_probs(c, k, reduced, dim, power, v);
		rep[k] = mem[draw_member(&r, v, m, &weight[k])];
	}
	free(v);
	return 0;
}
