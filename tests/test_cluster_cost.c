/* test_cluster_cost.c -- the MRCS clustering itself on synthetic
 * matrices (cluster_fixture.h) and hand-made columns: its structure,
 * the cost never rising through its phases, determinism, edge cases,
 * groups split apart, merge-and-split and single moves lowering the cost,
 * and the assignment to a subspace.  The estimates it leads to:
 * test_cluster.c. */
#include "test.h"

#include "cluster.h"
#include "cluster_fixture.h"
#include "util.h"

#include <cblas.h>
#include <errno.h>
#include <math.h>
#include <string.h>

/* Structure of a clustering: a permutation, non-empty clusters, by_power
 * exactly where the norms are zero (unless the one-cluster fallback). */
static const char *check_structure(const struct lm_clustering *c, const float *red, size_t dim)
{
	if (c->offsets[0] != 0 || c->offsets[c->nclusters] != c->n)
		return "offsets do not span the columns";
	unsigned char *seen = calloc(c->n ? c->n : 1, 1);
	const char *why = NULL;
	for (size_t i = 0; i < c->n && !why; i++) {
		if (c->members[i] >= c->n || seen[c->members[i]])
			why = "members is not a permutation";
		else
			seen[c->members[i]] = 1;
	}
	free(seen);
	for (size_t k = 0; k < c->nclusters && !why; k++) {
		if (c->offsets[k + 1] <= c->offsets[k])
			why = "an empty cluster";
		if (c->nclusters == 1)
			break;
		for (uint32_t i = c->offsets[k]; i < c->offsets[k + 1] && !why; i++) {
			const float *x = red + (size_t)c->members[i] * dim;
			int zero = 1;
			for (size_t d = 0; d < dim; d++)
				zero &= x[d] == 0;
			if (zero != c->by_power[k])
				why = "by_power does not match the zero-norm columns";
		}
	}
	return why;
}

/* cost' of the final clustering, from scratch (cluster.h): per cluster
 * (sum w'_j)^2 - |sum rho_j|^2 - sum pn_j^2, w'_j = sqrt(w_j^2 + pn_j^2). */
static double cost_prime(const struct lm_clustering *c, const float *red, size_t dim)
{
	double total = 0, *S = malloc(dim * sizeof(*S));
	for (size_t k = 0; k < c->nclusters; k++) {
		double W = 0, q = 0, ss = 0;
		memset(S, 0, dim * sizeof(*S));
		for (uint32_t i = c->offsets[k]; i < c->offsets[k + 1]; i++) {
			uint32_t j = c->members[i];
			double pn = c->prior[j];
			W += sqrt(c->norm[j] * c->norm[j] + pn * pn);
			q += pn * pn;
			for (size_t d = 0; d < dim; d++)
				S[d] += red[(size_t)j * dim + d];
		}
		for (size_t d = 0; d < dim; d++)
			ss += S[d] * S[d];
		total += W * W - ss - q;
	}
	free(S);
	return total;
}

LM_TEST(cluster_cost_never_rises)
{
	struct mat m;
	make_lowrank(&m, 600, 2000, 40, 30, 3);
	size_t dim = 3 * m.R;
	double prev_total = INFINITY;
	size_t ks[] = { 10, 40, 160, 640 };
	for (size_t q = 0; q < sizeof(ks) / sizeof(ks[0]); q++) {
		struct lm_clustering c = LM_CLUSTERING_INIT;
		char err[256] = "";
		int rc = lm_cluster_mrcs(m.red, m.n, dim, ks[q], m.power, 42, 2, &c, err, sizeof(err));
		LM_CHECK(rc == 0, "k=%zu: %s", ks[q], err);
		LM_CHECK(c.nclusters == ks[q], "k=%zu: got %zu clusters", ks[q], c.nclusters);
		const char *why = check_structure(&c, m.red, dim);
		LM_CHECK(!why, "k=%zu: %s", ks[q], why);
		size_t rises = 0;
		double worst = 0;
		for (size_t t = 1; t < c.ntrace; t++)
			if (c.trace[t] > c.trace[t - 1]) {
				rises++;
				worst = fmax(worst, (c.trace[t] - c.trace[t - 1]) / c.trace[0]);
			}
		LM_CHECK(worst <= 1e-9, "k=%zu: a split or merge-and-split raised the cost by %.3g of the total", ks[q], worst);
		double sum = 0;
		for (size_t k = 0; k < c.nclusters; k++) {
			double ck = lm_cluster_cost(m.red, dim, c.members + c.offsets[k],
						    c.offsets[k + 1] - c.offsets[k]);
			LM_CHECK(fabs(ck - c.cost[k]) <= 1e-12 * c.trace[0], "k=%zu: cost[%zu] %g != %g",
				 ks[q], k, c.cost[k], ck);
			sum += ck;
		}
		LM_CHECK(fabs(sum - c.total_cost) <= 1e-9 * sum, "k=%zu: total_cost %.9g != sum %.9g",
			 ks[q], c.total_cost, sum);
		/* The trace follows every split, merge and move exactly. */
		double cp = cost_prime(&c, m.red, dim);
		LM_CHECK(fabs(cp - c.trace[c.ntrace - 1]) <= 1e-9 * c.trace[0],
			 "k=%zu: the trace ends at %.9g, the clusters' cost' is %.9g", ks[q],
			 c.trace[c.ntrace - 1], cp);
		/* The trace is the augmented cost' (the prior), never below cost. */
		LM_CHECK(c.trace[c.ntrace - 1] >= c.total_cost * (1 - 1e-9),
			 "k=%zu: trace ends at %.9g, below the cost %.9g", ks[q], c.trace[c.ntrace - 1],
			 c.total_cost);
		LM_CHECK(c.total_cost < prev_total, "k=%zu: total cost %g not below that of fewer clusters %g",
			 ks[q], c.total_cost, prev_total);
		LM_NOTE("k=%4zu: %zu sampled + %zu splits (%zu median) + %zu merge-and-splits + %zu "
			"sweeps (%zu moves), %zu tiny rises, cost %.4g -> %.4g",
			ks[q], c.nsampled, c.ntrace - 1 - c.nmerged - c.nsweeps, c.nmedian, c.nmerged,
			c.nsweeps, c.nmoved, rises, c.trace[0], c.total_cost);
		prev_total = c.total_cost;
		lm_clustering_release(&c);
	}
	uint32_t *all = malloc(m.n * sizeof(uint32_t));
	for (size_t j = 0; j < m.n; j++)
		all[j] = (uint32_t)j;
	LM_NOTE("cost of one cluster of everything: %.4g", lm_cluster_cost(m.red, dim, all, m.n));
	free(all);
	mat_free(&m);
}

LM_TEST(cluster_deterministic)
{
	struct mat m;
	make_lowrank(&m, 300, 3000, 30, 20, 9);
	size_t dim = 3 * m.R;
	struct lm_clustering a = LM_CLUSTERING_INIT, b = LM_CLUSTERING_INIT, c = LM_CLUSTERING_INIT;
	char err[256];
	LM_CHECK(lm_cluster_mrcs(m.red, m.n, dim, 200, m.power, 1, 1, &a, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(lm_cluster_mrcs(m.red, m.n, dim, 200, m.power, 1, 2, &b, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(lm_cluster_mrcs(m.red, m.n, dim, 200, m.power, 2, 2, &c, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(a.nclusters == b.nclusters && !memcmp(a.members, b.members, m.n * 4) &&
			 !memcmp(a.offsets, b.offsets, (a.nclusters + 1) * 4) && a.total_cost == b.total_cost,
		 "1 and 2 threads disagree");
	LM_CHECK(memcmp(a.members, c.members, m.n * 4) != 0, "another seed gave the same clustering");
	/* Nor on OpenBLAS's threads (this test runs in its own process). */
	int blas = openblas_get_num_threads();
	struct lm_clustering d = LM_CLUSTERING_INIT;
	openblas_set_num_threads(blas > 1 ? 1 : 2);
	int rc = lm_cluster_mrcs(m.red, m.n, dim, 200, m.power, 1, 2, &d, err, sizeof(err));
	openblas_set_num_threads(blas);
	LM_CHECK(rc == 0, "%s", err);
	LM_CHECK(!memcmp(a.members, d.members, m.n * 4) && a.total_cost == d.total_cost,
		 "%d and %d BLAS threads disagree", blas, blas > 1 ? 1 : 2);
	lm_clustering_release(&d);
	uint32_t ra[200], rb[200];
	float wa[200], wb[200];
	LM_CHECK(lm_cluster_representatives(&a, m.red, dim, m.power, 3, ra, wa) == 0, "reps");
	LM_CHECK(lm_cluster_representatives(&b, m.red, dim, m.power, 3, rb, wb) == 0, "reps");
	LM_CHECK(!memcmp(ra, rb, sizeof(ra)) && !memcmp(wa, wb, sizeof(wa)), "representatives differ");
	/* Without the cached norms the draws are the same. */
	free(b.norm);
	b.norm = NULL;
	LM_CHECK(lm_cluster_representatives(&b, m.red, dim, m.power, 3, rb, wb) == 0, "reps");
	LM_CHECK(!memcmp(ra, rb, sizeof(ra)) && !memcmp(wa, wb, sizeof(wa)),
		 "representatives differ without cached norms");
	lm_clustering_release(&a);
	lm_clustering_release(&b);
	lm_clustering_release(&c);
	mat_free(&m);
}

/* Identical columns: zero cost, median splits reach the budget, and the
 * reduced estimate is exact. */
static void identical_columns(void)
{
	char err[256];
	struct lm_clustering c = LM_CLUSTERING_INIT;
	enum { NI = 50 };
	float same[NI * 4];
	for (int j = 0; j < NI; j++)
		for (int d = 0; d < 4; d++)
			same[j * 4 + d] = 0.25f * (d + 1);
	LM_CHECK(lm_cluster_mrcs(same, NI, 4, 7, NULL, 1, 1, &c, err, sizeof(err)) == 0, "same: %s", err);
	LM_CHECK(c.nclusters == 7, "identical: %zu clusters", c.nclusters);
	LM_CHECK(c.total_cost <= 1e-9, "identical: cost %g", c.total_cost);
	LM_NOTE("identical columns: %zu clusters, %zu median splits, cost %.3g", c.nclusters, c.nmedian,
		c.total_cost);
	uint32_t r7[7];
	float w7[7];
	LM_CHECK(lm_cluster_representatives(&c, same, 4, NULL, 1, r7, w7) == 0, "same: reps");
	double tot = 0;
	for (int k = 0; k < 7; k++)
		tot += w7[k];
	LM_CHECK(fabs(tot - NI) < 1e-4, "identical: weights sum to %g, not %d", tot, NI);
	lm_clustering_release(&c);
}

/* Parallel columns of different norms, many of them: alpha is 0 for all,
 * so one cluster leaves the sampling phase and is split (in parallel);
 * the estimate of the reduced sum is close (g goes on drawing). */
static void parallel_columns(lm_rng *g)
{
	char err[256];
	struct lm_clustering c = LM_CLUSTERING_INIT;
	enum { NP = 4000, DP = 600 };
	float *par = malloc(sizeof(float) * NP * DP);
	double sum0 = 0;
	for (int j = 0; j < NP; j++) {
		float s = 0.1f + lm_rng_float(g);
		for (int d = 0; d < DP; d++)
			par[j * DP + d] = s * (1 + d % 7);
		sum0 += s * (1 + 0 % 7);
	}
	LM_CHECK(lm_cluster_mrcs(par, NP, DP, 20, NULL, 1, 2, &c, err, sizeof(err)) == 0, "par: %s", err);
	LM_CHECK(c.nclusters == 20 && c.nsampled == 1, "parallel: %zu clusters, %zu sampled", c.nclusters,
		 c.nsampled);
	const char *why = check_structure(&c, par, DP);
	LM_CHECK(!why, "parallel: %s", why);
	uint32_t r20[20];
	float w20[20];
	LM_CHECK(lm_cluster_representatives(&c, par, DP, NULL, 5, r20, w20) == 0, "par: reps");
	double est0 = 0;
	for (int k = 0; k < 20; k++)
		est0 += (double)w20[k] * par[(size_t)r20[k] * DP];
	/* Drawn by the augmented norm w' (the prior), not by w alone, the
	 * estimate of parallel columns is no longer exact, only close: the
	 * price of bounding the weights of weak columns. */
	LM_CHECK(fabs(est0 - sum0) < 0.03 * sum0, "parallel: estimate %.7g, exact %.7g", est0, sum0);
	LM_NOTE("parallel columns: cost %.3g of %.3g, %zu median splits", c.total_cost,
		c.trace[0], c.nmedian);
	lm_clustering_release(&c);
	free(par);
}

LM_TEST(cluster_edge_cases)
{
	char err[256];
	struct lm_clustering c = LM_CLUSTERING_INIT;
	float red[6 * 4], power[6] = { 1, 2, 3, 4, 5, 6 };
	uint32_t rep[8];
	float w[8];
	lm_rng g;
	lm_rng_seed(&g, 1, 1);
	for (int i = 0; i < 24; i++)
		red[i] = lm_rng_float(&g);

	/* n == 0 */
	LM_CHECK(lm_cluster_mrcs(NULL, 0, 4, 5, NULL, 1, 1, &c, err, sizeof(err)) == 0, "n=0: %s", err);
	LM_CHECK(c.nclusters == 0 && c.offsets && c.offsets[0] == 0, "n=0: clusters");
	LM_CHECK(lm_cluster_representatives(&c, NULL, 4, NULL, 1, rep, w) == 0, "n=0: reps");
	lm_clustering_release(&c);
	/* bad input */
	LM_CHECK(lm_cluster_mrcs(red, 6, 4, 0, NULL, 1, 1, &c, err, sizeof(err)) == -EINVAL, "k=0");
	float bad[4] = { 1, NAN, 0, 0 };
	LM_CHECK(lm_cluster_mrcs(bad, 1, 4, 1, NULL, 1, 1, &c, err, sizeof(err)) == -EINVAL, "NaN");
	LM_NOTE("NaN input: %s", err);
	float negp[6] = { 1, -1, 1, 1, 1, 1 };
	LM_CHECK(lm_cluster_mrcs(red, 6, 4, 2, negp, 1, 1, &c, err, sizeof(err)) == -EINVAL, "power<0");
	LM_CHECK(!c.members && !c.offsets, "nothing allocated on error");

	/* n == 1 and n < k: singletons, weight 1: the estimate is exact. */
	LM_CHECK(lm_cluster_mrcs(red, 1, 4, 3, power, 1, 1, &c, err, sizeof(err)) == 0, "n=1: %s", err);
	LM_CHECK(c.nclusters == 1 && c.members[0] == 0 && c.total_cost == 0, "n=1");
	LM_CHECK(lm_cluster_representatives(&c, red, 4, power, 1, rep, w) == 0 && rep[0] == 0 && w[0] == 1,
		 "n=1: rep %u weight %g", rep[0], w[0]);
	lm_clustering_release(&c);
	red[4 * 2 + 0] = red[4 * 2 + 1] = red[4 * 2 + 2] = red[4 * 2 + 3] = 0; /* column 2: zero */
	LM_CHECK(lm_cluster_mrcs(red, 6, 4, 8, power, 1, 1, &c, err, sizeof(err)) == 0, "n<k: %s", err);
	LM_CHECK(c.nclusters == 6, "n<k: %zu clusters", c.nclusters);
	LM_CHECK(lm_cluster_representatives(&c, red, 4, power, 1, rep, w) == 0, "n<k: reps");
	for (size_t k = 0; k < 6; k++)
		LM_CHECK(w[k] == 1 && c.members[c.offsets[k]] == rep[k], "n<k: cluster %zu weight %g", k, w[k]);
	lm_clustering_release(&c);

	/* k == 1 with a zero-norm column: one cluster, drawn by power. */
	LM_CHECK(lm_cluster_mrcs(red, 6, 4, 1, power, 1, 1, &c, err, sizeof(err)) == 0, "k=1: %s", err);
	LM_CHECK(c.nclusters == 1 && c.by_power[0] == 1, "k=1 mixed: one by-power cluster");
	lm_clustering_release(&c);
	/* k == 2: the zero column alone. */
	LM_CHECK(lm_cluster_mrcs(red, 6, 4, 2, power, 1, 1, &c, err, sizeof(err)) == 0, "k=2: %s", err);
	LM_CHECK(c.nclusters == 2 && c.by_power[1] == 1 && c.offsets[1] == 5 && c.members[5] == 2,
		 "k=2: the zero-norm column is not alone");
	lm_clustering_release(&c);

	/* dim == 0 and an all-zero matrix: clusters by power, strata. */
	LM_CHECK(lm_cluster_mrcs(NULL, 6, 0, 3, power, 1, 1, &c, err, sizeof(err)) == 0, "dim=0: %s", err);
	LM_CHECK(c.nclusters == 3 && c.by_power[0] && c.by_power[2], "dim=0: %zu clusters", c.nclusters);
	LM_CHECK(c.members[0] == 5 && c.members[1] == 4, "dim=0: strata not by decreasing power");
	lm_clustering_release(&c);
	float zero[6 * 4] = { 0 };
	LM_CHECK(lm_cluster_mrcs(zero, 6, 4, 2, power, 1, 1, &c, err, sizeof(err)) == 0, "zero: %s", err);
	LM_CHECK(c.nclusters == 2 && c.total_cost == 0, "all-zero");
	/* Unbiased by power: the mean of weight * power over draws is sum power. */
	double mean = 0;
	for (int t = 0; t < 2000; t++) {
		LM_CHECK(lm_cluster_representatives(&c, zero, 4, power, t, rep, w) == 0, "zero: reps");
		mean += (w[0] * power[rep[0]] + w[1] * power[rep[1]]) / 2000;
		LM_CHECK(fabs(w[0] * power[rep[0]] + w[1] * power[rep[1]] - 21) < 1e-4,
			 "by power: w * P is the cluster's power");
	}
	/* Strata at the least cost' (sum P)^2 - sum P^2: {6, 5} (60) + {4..1} (70)
	 * beats {6} + {5..1} (170).  power == NULL: uniform, weight = size. */
	LM_CHECK(c.offsets[1] == 2 && c.members[0] == 5 && c.members[1] == 4,
		 "all-zero: strata of least cost: {6, 5}, {4..1}");
	LM_CHECK(lm_cluster_representatives(&c, zero, 4, NULL, 1, rep, w) == 0 && w[0] == 2 && w[1] == 4,
		 "uniform weights %g %g", w[0], w[1]);
	lm_clustering_release(&c);

	identical_columns();
	if (lm_test_failed)
		return;
	parallel_columns(&g);
}

/* Seeds g and draws `groups` base columns of dim positive values into
 * base (groups x dim), the centres the grouped tests scatter columns
 * around; g goes on to draw the scatter. */
static void group_bases(lm_rng *g, uint64_t seed, int groups, int dim, float *base)
{
	lm_rng_seed(g, seed, 1);
	for (int k = 0; k < groups; k++)
		for (int d = 0; d < dim; d++)
			base[k * dim + d] = 0.2f + 3.0f * lm_rng_float(g);
}

/* Split quality: groups of columns with a common direction each, noisy
 * enough that a random projection in 300 dimensions often cuts through a
 * group or leaves two together.  Over 8 seeds, 32 clusters of 8 groups:
 * splitting along the principal direction (SPLIT_POWER_ITERS 2) leaves 26
 * clusters holding more than one group, random directions alone (0) 59,
 * with phase 3's merges 19, and with phase 4's moves 1. */
LM_TEST(cluster_splits_separate_groups)
{
	enum { G = 8, PER = 60, R = 100, DIM = 3 * R, K = 32 };
	const float noise = 1.0f;
	size_t n = G * PER, mixed = 0;
	float *red = malloc(n * DIM * sizeof(float)), base[G][DIM];
	lm_rng g;
	group_bases(&g, 7, G, DIM, &base[0][0]);
	for (size_t j = 0; j < n; j++)
		for (int d = 0; d < DIM; d++) {
			float e = base[j / PER][d] + noise * (2.0f * lm_rng_float(&g) - 1.0f);
			red[j * DIM + d] = e > 0 ? e : 0;
		}
	for (uint64_t seed = 1; seed <= 8; seed++) {
		struct lm_clustering c = LM_CLUSTERING_INIT;
		char err[256] = "";
		int rc = lm_cluster_mrcs(red, n, DIM, K, NULL, seed, 2, &c, err, sizeof(err));
		LM_CHECK(rc == 0, "seed %llu: %s", (unsigned long long)seed, err);
		for (size_t k = 0; k < c.nclusters; k++) {
			uint32_t first = c.members[c.offsets[k]] / PER;
			for (size_t i = c.offsets[k] + 1; i < c.offsets[k + 1]; i++)
				if (c.members[i] / PER != first) {
					mixed++;
					break;
				}
		}
		lm_clustering_release(&c);
	}
	LM_NOTE("%zu of 8 x %d clusters hold more than one group", mixed, K);
	LM_CHECK(mixed < 8, "%zu clusters mix groups (random split directions: 59, principal "
		 "ones without the moves of phase 4: 19)", mixed);
	free(red);
}

/* Phase 3 (cluster.h): tight groups that the sampling phase gives several
 * centres each, beside one group of random directions whose splits gain
 * more than merging those duplicates costs.  Merge-and-split rounds must
 * run, keep the structure and the count, and lower the total cost'. */
LM_TEST(cluster_merge_split_lowers_cost)
{
	enum { G = 6, PER = 80, SPREAD = 300, R = 60, DIM = 3 * R, K = 40 };
	size_t n = G * PER + SPREAD;
	float *red = malloc(n * DIM * sizeof(float)), base[G][DIM];
	lm_rng g;
	group_bases(&g, 11, G, DIM, &base[0][0]);
	for (size_t j = 0; j < n; j++)
		for (int d = 0; d < DIM; d++)
			red[j * DIM + d] = j < (size_t)G * PER
						   ? base[j / PER][d] * (1.0f + 0.01f * lm_rng_float(&g))
						   : 4.0f * lm_rng_float(&g) * lm_rng_float(&g);
	size_t runs = 0;
	for (uint64_t seed = 1; seed <= 6; seed++) {
		struct lm_clustering c = LM_CLUSTERING_INIT;
		char err[256] = "";
		int rc = lm_cluster_mrcs(red, n, DIM, K, NULL, seed, 2, &c, err, sizeof(err));
		LM_CHECK(rc == 0, "seed %llu: %s", (unsigned long long)seed, err);
		LM_CHECK(c.nclusters == K, "seed %llu: %zu clusters", (unsigned long long)seed,
			 c.nclusters);
		const char *why = check_structure(&c, red, DIM);
		LM_CHECK(!why, "seed %llu: %s", (unsigned long long)seed, why);
		LM_CHECK(c.ntrace > c.nmerged + c.nsweeps, "seed %llu: trace too short",
			 (unsigned long long)seed);
		double before = c.trace[c.ntrace - 1 - c.nsweeps - c.nmerged];
		double after = c.trace[c.ntrace - 1 - c.nsweeps];
		if (c.nmerged > 0) {
			runs++;
			LM_CHECK(after < before, "seed %llu: %zu rounds left cost' at %.6g (was %.6g)",
				 (unsigned long long)seed, c.nmerged, after, before);
		}
		LM_NOTE("seed %llu: %zu merge-and-split rounds, cost' %.4g -> %.4g",
			(unsigned long long)seed, c.nmerged, before, after);
		lm_clustering_release(&c);
	}
	LM_CHECK(runs >= 4, "phase 3 ran for only %zu of 6 seeds", runs);
	free(red);
}

/* Phase 4 (cluster.h): on a low-rank matrix the sweeps must run and move
 * columns, each sweep must lower cost', together by at least 5 % of where
 * phases 1-3 left it (15-18 % measured); the result keeps its structure
 * and count, and its cost' from scratch is where the trace ends. */
LM_TEST(cluster_moves_lower_cost)
{
	for (uint64_t seed = 1; seed <= 4; seed++) {
		struct mat m;
		make_lowrank(&m, 600, 2000, 40, 30, seed);
		size_t dim = 3 * m.R, k = 160;
		struct lm_clustering c = LM_CLUSTERING_INIT;
		char err[256] = "";
		int rc = lm_cluster_mrcs(m.red, m.n, dim, k, m.power, seed, 2, &c, err, sizeof(err));
		LM_CHECK(rc == 0, "seed %llu: %s", (unsigned long long)seed, err);
		LM_CHECK(c.nclusters == k, "seed %llu: %zu clusters", (unsigned long long)seed,
			 c.nclusters);
		const char *why = check_structure(&c, m.red, dim);
		LM_CHECK(!why, "seed %llu: %s", (unsigned long long)seed, why);
		LM_CHECK(c.nsweeps >= 1 && c.nmoved > 0, "seed %llu: %zu sweeps moved %zu columns",
			 (unsigned long long)seed, c.nsweeps, c.nmoved);
		double before = c.trace[c.ntrace - 1 - c.nsweeps], after = c.trace[c.ntrace - 1];
		for (size_t t = c.ntrace - c.nsweeps; t < c.ntrace; t++)
			LM_CHECK(c.trace[t] < c.trace[t - 1], "seed %llu: sweep %zu did not lower cost'",
				 (unsigned long long)seed, t - (c.ntrace - c.nsweeps));
		LM_CHECK(after < 0.95 * before, "seed %llu: the sweeps lowered cost' only from %.6g to %.6g",
			 (unsigned long long)seed, before, after);
		double cp = cost_prime(&c, m.red, dim);
		LM_CHECK(fabs(cp - after) <= 1e-9 * before, "seed %llu: cost' %.9g, trace %.9g",
			 (unsigned long long)seed, cp, after);
		LM_NOTE("seed %llu: %zu sweeps, %zu moves, cost' %.4g -> %.4g (%.1f %% lower)",
			(unsigned long long)seed, c.nsweeps, c.nmoved, before, after,
			100 * (1 - after / before));
		lm_clustering_release(&c);
		mat_free(&m);
	}
}

/* Phase 1's assignment (lm_cluster_assign) against the argmax in double,
 * with 400 centres of 300 dimensions: low rank (20 directions plus 2 %
 * noise) and full rank (uniform entries: every column nearly parallel to
 * the others, the differences outside any 128-dimensional subspace).  With
 * k and dim at least 256 the scores come from the centres' subspace, and
 * the bound on what it misses decides which centres are scored again in
 * full (also with centres of lengths 1 to 19, not only unit ones).
 * Without that bound (the 4 best by subspace score only), 957 of 4000
 * such full-rank labels were wrong, by up to 3.4 % of the score.  Every
 * label must be the argmax up to float rounding (1e-4 of the score). */
static void assign_case(int full_rank, size_t k, int scaled, size_t *differ, double *worst)
{
	enum { N = 2000, DIM = 300, RANK = 20 };
	float *red = malloc((size_t)N * DIM * sizeof(float));
	float *cen = malloc(k * DIM * sizeof(float)), *basis = malloc(RANK * DIM * sizeof(float));
	uint32_t *label = malloc(N * sizeof(uint32_t));
	lm_rng g;
	lm_rng_seed(&g, 21 + (uint64_t)full_rank, 3);
	for (size_t i = 0; i < (size_t)RANK * DIM; i++)
		basis[i] = lm_rng_float(&g);
	for (size_t j = 0; j < N; j++)
		for (int d = 0; d < DIM; d++) {
			float v = lm_rng_float(&g);
			if (!full_rank) {
				v = 0.02f * v;
				for (int f = 0; f < 3; f++)
					v += basis[(size_t)((j * 7 + f * 5) % RANK) * DIM + d] *
					     (0.5f + (float)((j * 13 + f) % 11) / 11.0f);
			}
			red[j * DIM + d] = v;
		}
	for (size_t c = 0; c < k; c++) {
		const float *x = red + c * (N / k) * DIM;
		double nn = 0;
		for (int d = 0; d < DIM; d++)
			nn += (double)x[d] * x[d];
		double len = scaled ? 1.0 + (double)(c % 7) * 3.0 : 1.0; /* |centre| */
		for (int d = 0; d < DIM; d++)
			cen[c * DIM + d] = (float)(len * x[d] / sqrt(nn));
	}
	int rc = lm_cluster_assign(red, N, DIM, cen, k, 2, label);
	LM_CHECK(rc == 0, "lm_cluster_assign: %d", rc);
	*differ = 0;
	*worst = 0;
	for (size_t j = 0; rc == 0 && j < N; j++) {
		double best = -INFINITY, got = 0;
		for (size_t c = 0; c < k; c++) {
			double s = 0;
			for (int d = 0; d < DIM; d++)
				s += (double)red[j * DIM + d] * cen[c * DIM + d];
			best = s > best ? s : best;
			if (c == label[j])
				got = s;
		}
		LM_CHECK(label[j] < k, "column %zu: label %u of %zu", j, label[j], k);
		if (got < best) {
			double shortfall = (best - got) / best;
			*worst = shortfall > *worst ? shortfall : *worst;
			*differ += shortfall > 1e-4; /* beyond float rounding */
		}
	}
	free(red);
	free(cen);
	free(basis);
	free(label);
}

LM_TEST(cluster_assign_subspace)
{
	size_t differ;
	double worst;
	assign_case(0, 400, 0, &differ, &worst);
	LM_NOTE("low rank: worst shortfall %.2g", worst);
	LM_CHECK(differ == 0, "low rank: %zu labels wrong (worst %.3g)", differ, worst);
	assign_case(1, 400, 0, &differ, &worst);
	LM_NOTE("full rank: worst shortfall %.2g", worst);
	LM_CHECK(differ == 0, "full rank: %zu labels wrong (worst %.3g)", differ, worst);
	/* Centres of lengths 1 to 19: the bound's margin scales with |c|. */
	assign_case(1, 400, 1, &differ, &worst);
	LM_CHECK(differ == 0, "full rank, scaled centres: %zu labels wrong (worst %.3g)", differ,
		 worst);
	/* Below 256 centres: the plain product. */
	assign_case(1, 200, 0, &differ, &worst);
	LM_CHECK(differ == 0, "200 centres: %zu labels wrong (worst %.3g)", differ, worst);
	uint32_t l;
	LM_CHECK(lm_cluster_assign(NULL, 0, 3, NULL, 0, 1, &l) == -EINVAL, "k == 0 accepted");
}
