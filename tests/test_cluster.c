/* test_cluster.c -- MRCS's estimates on synthetic matrices
 * (cluster_fixture.h: a low-rank-plus-noise matrix and the notes' bad
 * case, local lights): the representatives' sum is unbiased, the local
 * part of the prior, the error falling with the clusters against the
 * importance baseline, the baseline's sampler and the draw
 * probabilities.  The estimates are of the column sum of the FULL
 * matrix.  The clustering's structure and cost: test_cluster_cost.c. */
#include "test.h"

#include "cluster.h"
#include "cluster_fixture.h"
#include "method_local.h" /* lmi_importance_sample */
#include "util.h"

#include <errno.h>
#include <math.h>
#include <string.h>

/* est (P*3) = sum_k w_k column(idx_k). */
static void estimate(const struct mat *m, const uint32_t *idx, const float *w, size_t k,
		     double *est)
{
	memset(est, 0, m->P * 3 * sizeof(double));
	for (size_t c = 0; c < k; c++) {
		const float *a = m->A + (size_t)idx[c] * m->P * 3;
		for (size_t i = 0; i < m->P * 3; i++)
			est[i] += (double)w[c] * a[i];
	}
}

static double rel_err(const struct mat *m, const double *est)
{
	double e = 0, r = 0;
	for (size_t i = 0; i < m->P * 3; i++) {
		e += (est[i] - m->exact[i]) * (est[i] - m->exact[i]);
		r += m->exact[i] * m->exact[i];
	}
	return sqrt(e / r);
}

/* One MRCS estimate; returns 0 or a negative code.  drop_power: zero the
 * weights of by_power clusters (what dropping zero-norm lights would do). */
static int mrcs_estimate(const struct mat *m, size_t k, uint64_t seed, int drop_power,
			 double *est, struct lm_clustering *keep)
{
	struct lm_clustering c = LM_CLUSTERING_INIT;
	char err[256] = "";
	int rc = lm_cluster_mrcs_local(m->red, m->n, 3 * m->R, k, m->power, m->local, seed, 1, &c, err,
				       sizeof(err));
	if (rc)
		return rc;
	uint32_t *rep = malloc(c.nclusters * sizeof(*rep));
	float *w = malloc(c.nclusters * sizeof(*w));
	rc = lm_cluster_representatives(&c, m->red, 3 * m->R, m->power, seed ^ 0x5eed, rep, w);
	if (!rc) {
		if (drop_power)
			for (size_t i = 0; i < c.nclusters; i++)
				if (c.by_power[i])
					w[i] = 0;
		estimate(m, rep, w, c.nclusters, est);
	}
	free(rep);
	free(w);
	if (keep)
		*keep = c;
	else
		lm_clustering_release(&c);
	return rc;
}

static int importance_estimate(const struct mat *m, size_t k, uint64_t seed, double *est)
{
	uint32_t *idx = malloc(k * sizeof(*idx));
	float *w = malloc(k * sizeof(*w));
	size_t nout = 0;
	int rc = lmi_importance_sample(m->power, m->n, k, seed, idx, w, &nout);
	if (!rc)
		estimate(m, idx, w, nout, est);
	free(idx);
	free(w);
	return rc;
}

/* Statistics of a scalar over trials. */
struct stat {
	double sum, sq;
	int n;
};

static void stat_add(struct stat *s, double x)
{
	s->sum += x;
	s->sq += x * x;
	s->n++;
}

static double stat_z(const struct stat *s, double exact)
{
	double mean = s->sum / s->n, var = (s->sq / s->n - mean * mean) * s->n / (s->n - 1);
	double se = sqrt(var > 0 ? var : 0) / sqrt((double)s->n);
	return se > 0 ? (mean - exact) / se : (fabs(mean - exact) <= 1e-9 * fabs(exact) ? 0 : INFINITY);
}

/* Totals over all pixels and over the pixels only unseen lights reach. */
static void totals(const struct mat *m, const double *v, double *all, double *unseen)
{
	*all = *unseen = 0;
	for (size_t i = 0; i < m->P; i++)
		for (int ch = 0; ch < 3; ch++) {
			*all += v[i * 3 + ch];
			if (m->unseen_px[i])
				*unseen += v[i * 3 + ch];
		}
}

static int count_zero_norm(const struct mat *m)
{
	int z = 0;
	for (size_t j = 0; j < m->n; j++) {
		int any = 0;
		for (size_t d = 0; d < 3 * m->R; d++)
			any |= m->red[j * 3 * m->R + d] != 0;
		z += !any;
	}
	return z;
}

/* Runs `trials` estimates of one method and checks |z| < 4 on the totals. */
static int unbiased(const char *what, const struct mat *m, int method, size_t k, int trials,
		    double *zmax_out, double *zdrop_out)
{
	double ex_all, ex_unseen;
	totals(m, m->exact, &ex_all, &ex_unseen);
	double *est = malloc(m->P * 3 * sizeof(double));
	struct stat sa = { 0 }, su = { 0 }, sd = { 0 };
	for (int t = 0; t < trials; t++) {
		double a, u;
		int rc = method == 0 ? mrcs_estimate(m, k, 1000 + t, 0, est, NULL)
				     : importance_estimate(m, k, 1000 + t, est);
		if (rc) {
			free(est);
			return rc;
		}
		totals(m, est, &a, &u);
		stat_add(&sa, a);
		stat_add(&su, u);
		if (method == 0) {
			mrcs_estimate(m, k, 1000 + t, 1, est, NULL);
			totals(m, est, &a, &u);
			stat_add(&sd, a);
		}
	}
	free(est);
	double za = stat_z(&sa, ex_all), zu = stat_z(&su, ex_unseen);
	LM_NOTE("%s: %d trials, k=%zu: z(total)=%+.2f z(unseen pixels)=%+.2f, rel. s.d. of total %.3g",
		what, trials, k, za, zu,
		sqrt(sa.sq / sa.n - (sa.sum / sa.n) * (sa.sum / sa.n)) / ex_all);
	if (method == 0)
		LM_NOTE("%s: dropping the by-power clusters instead: z(total)=%+.1f", what,
			stat_z(&sd, ex_all));
	*zmax_out = fmax(fabs(za), fabs(zu));
	if (zdrop_out)
		*zdrop_out = method == 0 ? stat_z(&sd, ex_all) : 0;
	return 0;
}

LM_TEST(cluster_unbiased_lowrank)
{
	struct mat m;
	make_lowrank(&m, 1500, 800, 40, 40, 7);
	int nz = count_zero_norm(&m);
	LM_NOTE("low rank: %zu pixels, %zu lights, %zu rows, %d zero-norm columns", m.P, m.n, m.R, nz);
	LM_CHECK(nz == 40, "expected 40 zero-norm columns, got %d", nz);
	double ex_all, ex_unseen;
	totals(&m, m.exact, &ex_all, &ex_unseen);
	LM_NOTE("unseen lights' share of the total: %.1f%%", 100 * ex_unseen / ex_all);
	double z = 0, zd = 0;
	int rc = unbiased("mrcs", &m, 0, 40, 400, &z, &zd);
	LM_CHECK(rc == 0, "mrcs failed: %d", rc);
	LM_CHECK(z < 4, "mrcs biased: |z| = %.2f", z);
	/* The test can see a dropped cluster: leaving out by-power clusters is far off. */
	LM_CHECK(fabs(zd) > 4, "dropping zero-norm columns should be detectably biased (z=%.1f)", zd);
	rc = unbiased("importance", &m, 1, 40, 400, &z, NULL);
	LM_CHECK(rc == 0, "importance failed: %d", rc);
	LM_CHECK(z < 4, "importance biased: |z| = %.2f", z);
	mat_free(&m);
}

LM_TEST(cluster_unbiased_local_lights)
{
	struct mat m;
	make_local(&m, 2000, 1000, 50, 11);
	int nz = count_zero_norm(&m);
	LM_NOTE("local lights: %zu pixels, %zu lights, %zu rows, %d zero-norm columns", m.P, m.n, m.R, nz);
	LM_CHECK(nz > 500, "the bad case should hide most lights from the rows (%d)", nz);
	double z = 0, zd = 0;
	int rc = unbiased("mrcs (local)", &m, 0, 100, 400, &z, &zd);
	LM_CHECK(rc == 0, "mrcs failed: %d", rc);
	LM_CHECK(z < 4, "mrcs biased: |z| = %.2f", z);
	LM_CHECK(fabs(zd) > 10, "dropping zero-norm columns should be detectably biased (z=%.1f)", zd);
	rc = unbiased("importance (local)", &m, 1, 100, 400, &z, NULL);
	LM_CHECK(rc == 0, "importance failed: %d", rc);
	LM_CHECK(z < 4, "importance biased: |z| = %.2f", z);
	/* Per-pixel error: the bad case is bad for both. */
	double *est = malloc(m.P * 3 * sizeof(double)), em = 0, ei = 0;
	for (int t = 0; t < 10; t++) {
		mrcs_estimate(&m, 100, 300 + t, 0, est, NULL);
		em += rel_err(&m, est) / 10;
		importance_estimate(&m, 100, 300 + t, est);
		ei += rel_err(&m, est) / 10;
	}
	free(est);
	LM_NOTE("local lights, k=100: relative RMS error mrcs %.3f, importance %.3f", em, ei);
	mat_free(&m);
}

/* Lights of equal power: the first half light every pixel smoothly, the
 * second half light 7 pixels each, 40 times brighter per pixel (VPLs close
 * to a surface); power says nothing about which is which. */
static void make_mixed(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed)
{
	lm_rng g;
	mat_start(m, P, n, R, seed, 99, &g);
	for (size_t j = 0; j < n; j++) {
		float *a = m->A + j * P * 3, tint = 0.4f + 0.6f * lm_rng_float(&g);
		m->power[j] = 1.0f;
		if (j < n / 2) {
			float f = 1.0f + 3.0f * lm_rng_float(&g), ph = 6.3f * lm_rng_float(&g);
			for (size_t i = 0; i < P; i++) {
				float v = 0.01f * (1.2f + sinf(f * (float)i / P * 6.3f + ph));
				a[3 * i] = v, a[3 * i + 1] = v * tint, a[3 * i + 2] = v * (1.4f - tint);
			}
			continue;
		}
		size_t c = lm_rng_below(&g, (uint32_t)P);
		for (int d = -3; d <= 3; d++) {
			long i = (long)c + d;
			if (i < 0 || i >= (long)P)
				continue;
			float v = 0.4f / (1.0f + d * d);
			a[3 * i] = v, a[3 * i + 1] = v * tint, a[3 * i + 2] = v * (1.4f - tint);
		}
	}
	mat_finish(m, &g);
}

/* The probe a renderer can only estimate, exactly: each column's full norm
 * scaled to the rows, sqrt(R / P) |A_j|. */
static float *ideal_local(const struct mat *m, float kappa)
{
	float *l = malloc(m->n * sizeof(*l));
	for (size_t j = 0; j < m->n; j++) {
		double q = 0;
		for (size_t i = 0; i < m->P * 3; i++)
			q += (double)m->A[j * m->P * 3 + i] * m->A[j * m->P * 3 + i];
		l[j] = (float)(kappa * sqrt(q * m->R / m->P));
	}
	return l;
}

/* The prior's local part: unbiased, the private norms it says, lower
 * error where power cannot tell local lights from global ones. */
LM_TEST(cluster_local_part)
{
	struct mat m;
	make_mixed(&m, 1500, 600, 40, 5);
	size_t dim = 3 * m.R;
	float *local = ideal_local(&m, 1.0f);
	double *est = malloc(m.P * 3 * sizeof(double)), e0 = 0, e1 = 0;
	enum { T = 12 };
	for (int t = 0; t < T; t++) {
		LM_CHECK(mrcs_estimate(&m, 60, 500 + t, 0, est, NULL) == 0, "mrcs");
		e0 += rel_err(&m, est) / T;
		m.local = local;
		LM_CHECK(mrcs_estimate(&m, 60, 500 + t, 0, est, NULL) == 0, "mrcs, local");
		e1 += rel_err(&m, est) / T;
		m.local = NULL;
	}
	LM_NOTE("mixed lights, k=60, %d seeds: mean relative RMS error %.3f without the local part, %.3f with it",
		T, e0, e1);
	LM_CHECK(e1 < 0.8 * e0, "the local part should lower the error: %.3f vs %.3f", e1, e0);

	/* pn_j^2 = (beta P_j)^2 + local_j^2 */
	struct lm_clustering a = LM_CLUSTERING_INIT, b = LM_CLUSTERING_INIT;
	char err[256] = "";
	LM_CHECK(lm_cluster_mrcs(m.red, m.n, dim, 60, m.power, 3, 1, &a, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(lm_cluster_mrcs_local(m.red, m.n, dim, 60, m.power, local, 3, 1, &b, err, sizeof(err)) == 0,
		 "%s", err);
	double worst = 0;
	for (size_t j = 0; j < m.n && a.prior && b.prior; j++) {
		double want = sqrt(a.prior[j] * a.prior[j] + (double)local[j] * local[j]);
		worst = fmax(worst, fabs(b.prior[j] - want) / want);
	}
	LM_CHECK(worst < 1e-9, "private norms off by %.3g", worst);
	lm_clustering_release(&a);
	lm_clustering_release(&b);

	m.local = local;
	double z = 0, zd = 0;
	LM_CHECK(unbiased("mrcs (local part)", &m, 0, 60, 400, &z, &zd) == 0, "mrcs failed");
	LM_CHECK(z < 4, "mrcs with the local part biased: |z| = %.2f", z);
	m.local = NULL;

	local[7] = -1.0f;
	LM_CHECK(lm_cluster_mrcs_local(m.red, m.n, dim, 60, m.power, local, 3, 1, &a, err, sizeof(err)) ==
			 -EINVAL && strstr(err, "local[7]"),
		 "a negative local part: %s", err);
	local[7] = NAN;
	LM_CHECK(lm_cluster_mrcs_local(m.red, m.n, dim, 60, m.power, local, 3, 1, &a, err, sizeof(err)) ==
			 -EINVAL,
		 "a NaN local part");
	free(local);
	free(est);
	mat_free(&m);
}

LM_TEST(cluster_error_falls_with_k)
{
	struct mat m;
	make_lowrank(&m, 1500, 3000, 60, 0, 5);
	double *est = malloc(m.P * 3 * sizeof(double));
	size_t ks[] = { 10, 40, 160 };
	double prev = INFINITY, em[3], ei[3];
	for (int q = 0; q < 3; q++) {
		em[q] = ei[q] = 0;
		for (int t = 0; t < 8; t++) {
			int rc = mrcs_estimate(&m, ks[q], 77 + t, 0, est, NULL);
			LM_CHECK(rc == 0, "mrcs: %d", rc);
			em[q] += rel_err(&m, est) / 8;
			rc = importance_estimate(&m, ks[q], 77 + t, est);
			LM_CHECK(rc == 0, "importance: %d", rc);
			ei[q] += rel_err(&m, est) / 8;
		}
		LM_NOTE("k=%3zu: mean relative RMS error mrcs %.4f, importance %.4f", ks[q], em[q], ei[q]);
		LM_CHECK(em[q] < prev, "k=%zu: error %.4f not below %.4f", ks[q], em[q], prev);
		prev = em[q];
	}
	LM_CHECK(em[2] < ei[2], "on a low-rank matrix mrcs (%.4f) should beat importance (%.4f) at k=160",
		 em[2], ei[2]);
	free(est);
	mat_free(&m);
}

LM_TEST(cluster_importance_sample)
{
	float power[5] = { 1, 0, 3, 0, 4 };
	uint32_t idx[100];
	float w[100];
	size_t nout = 0;
	LM_CHECK(lmi_importance_sample(power, 5, 100, 1, idx, w, &nout) == 0, "sample");
	LM_CHECK(nout == 3, "expected the 3 powered lights, got %zu", nout);
	double s = 0;
	for (size_t i = 0; i < nout; i++) {
		LM_CHECK(power[idx[i]] > 0, "a zero-power light was drawn");
		LM_CHECK(i == 0 || idx[i] > idx[i - 1], "indices not increasing");
		s += w[i] * power[idx[i]];
	}
	LM_CHECK(fabs(s - 8) < 1e-4, "sum of weight * power = %g, not the total power 8", s);
	LM_CHECK(lmi_importance_sample(power, 5, 0, 1, idx, w, &nout) == 0 && nout == 0, "count 0");
	float zero[3] = { 0 };
	LM_CHECK(lmi_importance_sample(zero, 3, 50, 1, idx, w, &nout) == 0 && nout == 3, "uniform");
	float neg[2] = { 1, -1 };
	LM_CHECK(lmi_importance_sample(neg, 2, 5, 1, idx, w, &nout) == -EINVAL, "negative power");
	LM_CHECK(lmi_importance_sample(power, 0, 5, 1, idx, w, &nout) == -EINVAL, "n=0");
}

/* lm_cluster_probabilities: a distribution per cluster, the one the
 * representatives are drawn from (their weight is 1 / p), positive for
 * every light with power, and the prior bounds a weak column's weight. */
LM_TEST(cluster_probabilities)
{
	struct mat m;
	make_local(&m, 1200, 600, 30, 11);
	size_t dim = 3 * m.R;
	struct lm_clustering c = LM_CLUSTERING_INIT;
	char err[256] = "";
	LM_CHECK(lm_cluster_mrcs(m.red, m.n, dim, 60, m.power, 3, 1, &c, err, sizeof(err)) == 0, "%s", err);
	double *prob = malloc(m.n * sizeof(*prob));
	uint32_t *rep = malloc(c.nclusters * sizeof(*rep));
	float *w = malloc(c.nclusters * sizeof(*w));
	LM_CHECK(lm_cluster_probabilities(&c, m.red, dim, m.power, prob) == 0, "probabilities");
	double worst = 0;
	for (size_t k = 0; k < c.nclusters; k++) {
		double sum = 0, pc = 0, wc = 0;
		for (uint32_t i = c.offsets[k]; i < c.offsets[k + 1]; i++) {
			uint32_t j = c.members[i];
			LM_CHECK(prob[j] > 0 || m.power[j] == 0, "light %u with power never drawn", j);
			sum += prob[j];
			pc += m.power[j];
			wc += c.norm[j];
		}
		LM_CHECK(fabs(sum - 1) < 1e-9, "cluster %zu: probabilities sum to %.12g", k, sum);
		/* w'_j >= pn_j = beta P_j and W'_C <= W_C + beta P_C, so 1 / p_j is at
		 * most (W_C + beta P_C) / (beta P_j): bounded by the power. */
		for (uint32_t i = c.offsets[k]; i < c.offsets[k + 1] && !c.by_power[k]; i++) {
			uint32_t j = c.members[i];
			if (m.power[j] > 0 && c.prior[j] > 0) {
				double beta = c.prior[j] / m.power[j];
				double bound = (wc + beta * pc) / (beta * m.power[j]);
				worst = fmax(worst, (1 / prob[j]) / bound);
			}
		}
	}
	LM_CHECK(worst <= 1 + 1e-9, "a weight exceeds the prior's bound by %.3g", worst);
	LM_CHECK(lm_cluster_representatives(&c, m.red, dim, m.power, 9, rep, w) == 0, "reps");
	for (size_t k = 0; k < c.nclusters; k++)
		LM_CHECK(fabs(w[k] * prob[rep[k]] - 1) < 1e-5, "cluster %zu: weight %g != 1 / p %g", k,
			 w[k], 1 / prob[rep[k]]);
	free(prob);
	free(rep);
	free(w);
	lm_clustering_release(&c);
	mat_free(&m);
}
