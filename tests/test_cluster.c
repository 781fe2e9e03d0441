/* test_cluster.c -- MRCS clustering, representatives and the importance
 * baseline on synthetic matrices: a low-rank-plus-noise matrix and the notes'
 * bad case (local lights).  The reduced matrix is R sampled rows of the full
 * one; the estimates are of the column sum of the FULL matrix. */
#include "test.h"

#include "cluster.h"
#include "method_local.h" /* lmi_importance_sample */
#include "util.h"

#include <cblas.h>
#include <errno.h>
#include <math.h>
#include <string.h>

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

static void mat_free(struct mat *m)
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

static int in_rows(const struct mat *m, size_t i)
{
	for (size_t r = 0; r < m->R; r++)
		if (m->rows[r] == i)
			return 1;
	return 0;
}

/* Stratified rows, then the reduced matrix and the exact sum. */
static void mat_finish(struct mat *m, lm_rng *g)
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
static void mat_start(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed, uint64_t stream,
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
static void make_lowrank(struct mat *m, size_t P, size_t n, size_t R, size_t nzero, uint64_t seed)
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
static void make_local(struct mat *m, size_t P, size_t n, size_t R, uint64_t seed)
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

	/* Identical columns: zero cost, median splits reach the budget, and the
	 * reduced estimate is exact. */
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

	/* Parallel columns of different norms, many of them: alpha is 0 for all,
	 * so one cluster leaves the sampling phase and is split (in parallel);
	 * the estimate of the reduced sum is close. */
	enum { NP = 4000, DP = 600 };
	float *par = malloc(sizeof(float) * NP * DP);
	double sum0 = 0;
	for (int j = 0; j < NP; j++) {
		float s = 0.1f + lm_rng_float(&g);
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
