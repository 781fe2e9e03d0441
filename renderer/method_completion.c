/* method_completion.c -- matrix completion (the course notes' last open
 * problem; after Huo et al. 2015, "a matrix sampling-and-recovery
 * approach", and Wang and Holzschuch 2020, "adaptive matrix completion").
 *
 *   1. rows and clustering as MRCS (method_mrcs.c): `rows` stratified
 *      rows, the light probe, `columns` clusters; per pass one
 *      representative per cluster with MRCS's unbiased weight, so that
 *      with every entry traced a pass IS an MRCS pass;
 *   2. slices: the valid gather points cut as LightSlice cuts them
 *      (lmi_lightslice_slices: position and normal), `slices` of them;
 *   3. per slice, the visibility matrix M (points x representatives,
 *      entry 1 where the representative lights the point and its shadow
 *      ray is clear) is sampled sparsely:
 *        - unlit entries (lm_shade 0: back-facing) are known zeros, free;
 *        - basis: `basis_rows` random points of the slice traced whole;
 *          their SVD gives the slice's rank k and row space (completion.h);
 *        - sampled: each other point traces sample_fraction of its lit
 *          entries (at least k + 2), its brightest (w_c |S|: where an
 *          error costs most; uniform ones were 13x worse, bench/TUNING.md),
 *          and its row is the least-squares combination of the basis
 *          through them; the others are predicted, clamped to [0, 1];
 *        - adaptive: entries predicted between 0.2 and 0.8 (the recovery
 *          is unsure) are traced, the brightest first, up to
 *          adaptive_fraction of the point's lit entries;
 *      traced entries keep their exact value;
 *   4. shading: each point sums w_c S(i, rep_c) M(i, c) over the
 *      representatives (the unshadowed entries shade.h gives, times the
 *      cluster weight): MRCS's estimator with recovered visibility.
 *   5. passes as MRCS: new representatives, new samples, averaged; images
 *      after each batch of slices (in a random order, scaled by the share
 *      done, as columns are).
 * Biased where the recovery is wrong; at sample_fraction 1 exactly MRCS
 * (tests/test_completion.c).  The passes' spread does not see that bias,
 * so the estimate is not reported (stats.estimated_error -1: the job's
 * estimated_error is null) and target_error is refused.  Rays only: on
 * shadow maps every entry asked costs its light's whole map
 * (render_params.c refuses shadowmap; auto resolves to rays). */
#include "cluster.h"
#include "completion.h"
#include "method_local.h"
#include "mrcs_probe.h"
#include "shade.h"
#include "util.h"

#include <errno.h>
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define CLUSTER_FRAC0 0.30
#define CLUSTER_FRAC1 0.45
#define PROBE_SPAN (0.25 * (CLUSTER_FRAC1 - CLUSTER_FRAC0))
/* Slices per batch of progress (a progressive image at most every 0.5 s). */
#define SLICE_BATCH 4
/* The basis's rank: singular values above this share of the largest. */
#define RANK_TOL 0.05
/* Predictions in (UNSURE, 1 - UNSURE) are the recovery's unsure entries. */
#define UNSURE 0.2

/* Process CPU seconds: the column stage's split (t_mc_*) is measured in
 * them, since on a loaded machine its wall seconds say little (all
 * threads; in the daemon other jobs' threads count too). */
static double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Entry states (known[]). */
enum { MC_UNKNOWN = 0, MC_TRACED = 1, MC_UNLIT = 2 };

struct mc {
	struct lmi_job *j;
	const uint32_t *spix, *start; /* the slices' points */
	size_t K;
	const uint32_t *rep;
	const float *w;
	uint64_t seed;
	/* the current slice */
	const uint32_t *pts;
	size_t n;
	float *S;          /* n x K x 3: w_c times the unshadowed entry */
	float *M;          /* n x K: visibility (traced, predicted, or 0) */
	uint8_t *known;    /* n x K */
	uint32_t *nlit;    /* n */
	uint8_t *isbasis;  /* n */
	double *vt;        /* K x k */
	int k;
	uint32_t *qoff;    /* n + 1: the point's queries */
	uint32_t *qent;    /* entries (i * K + c) asked */
	uint32_t *qpt, *qvpl;
	uint8_t *qvis;
	size_t qcap;
	float *out;        /* n x 3 */
	/* totals of the job */
	size_t lit, tb, tr, ta, ranks, rank_max, nranks;
	double t_rays, t_recover, t_shade;
	int failed;
};

static void shade_chunk(void *ctx, size_t b, size_t e)
{
	struct mc *m = ctx;
	const struct lmi_job *j = m->j;
	const struct lm_vpl *v = j->vset->vpls;
	float dmin = j->params->dmin;
	for (size_t i = b; i < e; i++) {
		const struct lm_gather *g = &j->gbuf->points[m->pts[i]];
		uint32_t lit = 0;
		for (size_t c = 0; c < m->K; c++) {
			float out[3], dir[3], dist;
			float *s = &m->S[(i * m->K + c) * 3];
			size_t x = i * m->K + c;
			m->M[x] = 0;
			if (lm_shade(g, &v[m->rep[c]], dmin, out, dir, &dist) &&
			    (out[0] > 0 || out[1] > 0 || out[2] > 0)) {
				for (int ch = 0; ch < 3; ch++)
					s[ch] = m->w[c] * out[ch];
				m->known[x] = MC_UNKNOWN;
				lit++;
			} else {
				s[0] = s[1] = s[2] = 0;
				m->known[x] = MC_UNLIT;
			}
		}
		m->nlit[i] = lit;
	}
}

/* Room for q queries. */
static int q_reserve(struct mc *m, size_t q)
{
	if (q <= m->qcap)
		return 0;
	size_t c = q + q / 2 + 64;
	uint32_t *a = realloc(m->qent, c * sizeof(uint32_t));
	if (a)
		m->qent = a;
	uint32_t *b = realloc(m->qpt, c * sizeof(uint32_t));
	if (b)
		m->qpt = b;
	uint32_t *d = realloc(m->qvpl, c * sizeof(uint32_t));
	if (d)
		m->qvpl = d;
	uint8_t *e = realloc(m->qvis, c);
	if (e)
		m->qvis = e;
	if (!a || !b || !d || !e)
		return -ENOMEM;
	m->qcap = c;
	return 0;
}

/* Traces the entries qent[0..nq) and stores them in M. */
static int trace(struct mc *m, size_t nq, size_t *count)
{
	struct lmi_job *j = m->j;
	double t = cpu_now();
	/* By light, then point (a counting sort; qpt holds the order
	 * meanwhile): neighbouring points of the slice towards one light
	 * fill a packet, as a column's pixels do. */
	uint32_t *cnt = calloc(m->K + 1, sizeof(uint32_t));
	if (!cnt)
		return -ENOMEM;
	for (size_t q = 0; q < nq; q++)
		cnt[m->qent[q] % m->K + 1]++;
	for (size_t c = 0; c < m->K; c++)
		cnt[c + 1] += cnt[c];
	for (size_t q = 0; q < nq; q++)
		m->qpt[cnt[m->qent[q] % m->K]++] = m->qent[q];
	free(cnt);
	memcpy(m->qent, m->qpt, nq * sizeof(uint32_t));
	for (size_t q = 0; q < nq; q++) {
		uint32_t x = m->qent[q];
		m->qpt[q] = m->pts[x / m->K];
		m->qvpl[q] = m->rep[x % m->K];
	}
	int rc = lm_oracle_visibility(j->oracle, m->qpt, m->qvpl, nq, m->qvis);
	if (rc) {
		lm_seterr(j->err, j->errlen, "completion: visibility queries failed (%d)", rc);
		return rc;
	}
	for (size_t q = 0; q < nq; q++) {
		m->M[m->qent[q]] = m->qvis[q];
		m->known[m->qent[q]] = MC_TRACED;
	}
	*count += nq;
	m->t_rays += cpu_now() - t;
	return 0;
}

/* Sampled lit entries of each non-basis point: its share, at least k + 2. */
static uint32_t sample_count(const struct mc *m, size_t i)
{
	uint32_t L = m->nlit[i];
	if (m->isbasis[i] || !L)
		return 0;
	double f = m->j->params->sample_fraction;
	uint32_t q = (uint32_t)ceil(f * L), lo = (uint32_t)m->k + 2;
	if (q < lo)
		q = lo;
	return q < L ? q : L;
}

struct cand { float score; uint32_t c; };

/* Moves the q highest scores of cd[0..n) to its front (any order):
 * quickselect, expected O(n). */
static void top_select(struct cand *cd, uint32_t n, uint32_t q)
{
	uint32_t lo = 0, hi = n;
	while (q > lo && q < hi && hi - lo > 1) {
		float piv = cd[lo + (hi - lo) / 2].score;
		uint32_t i = lo, k = lo, g = hi; /* [lo,i) > piv, [i,k) == piv, [g,hi) < piv */
		while (k < g) {
			if (cd[k].score > piv) {
				struct cand t = cd[i]; cd[i++] = cd[k]; cd[k++] = t;
			} else if (cd[k].score < piv) {
				struct cand t = cd[--g]; cd[g] = cd[k]; cd[k] = t;
			} else {
				k++;
			}
		}
		if (q <= i)
			hi = i;
		else if (q >= g)
			lo = g;
		else
			return;
	}
}

static void bright_chunk(void *ctx, size_t b, size_t e)
{
	struct mc *m = ctx;
	struct cand *cd = malloc((m->K ? m->K : 1) * sizeof(*cd));
	if (!cd) {
		m->failed = 1;
		return;
	}
	for (size_t i = b; i < e; i++) {
		uint32_t q = m->qoff[i + 1] - m->qoff[i], L = 0;
		if (!q)
			continue;
		for (size_t c = 0; c < m->K; c++)
			if (m->known[i * m->K + c] == MC_UNKNOWN) {
				const float *s3 = &m->S[3 * (i * m->K + c)];
				cd[L].score = s3[0] + s3[1] + s3[2];
				cd[L++].c = (uint32_t)c;
			}
		if (q < L)
			top_select(cd, L, q);
		for (uint32_t t = 0; t < q; t++)
			m->qent[m->qoff[i] + t] = (uint32_t)(i * m->K + cd[t].c);
	}
	free(cd);
}

/* Recovers each non-basis point's row; with unsure non-NULL, writes up
 * to cap(i) = qoff[i+1] - qoff[i] unsure entries of point i, brightest
 * first, from qent[qoff[i]] (the rest UINT32_MAX). */
static void recover_chunk(void *ctx, size_t b, size_t e)
{
	struct mc *m = ctx;
	int k = m->k;
	size_t K = m->K;
	uint32_t *cols = malloc((K ? K : 1) * sizeof(uint32_t));
	double *vals = malloc((K ? K : 1) * sizeof(double));
	double *coef = malloc(((size_t)k + 1) * sizeof(double));
	double *scr = malloc(((size_t)k * (k + 1) + 1) * sizeof(double));
	struct cand *cd = malloc((K ? K : 1) * sizeof(*cd));
	if (!cols || !vals || !coef || !scr || !cd) {
		m->failed = 1;
		goto out;
	}
	for (size_t i = b; i < e; i++) {
		if (m->isbasis[i] || !m->nlit[i])
			continue;
		size_t mm = 0;
		double mean = 0;
		for (size_t c = 0; c < K; c++)
			if (m->known[i * K + c] == MC_TRACED) {
				cols[mm] = (uint32_t)c;
				vals[mm++] = m->M[i * K + c];
				mean += m->M[i * K + c];
			}
		mean = mm ? mean / (double)mm : 0;
		int ok = k > 0 && lm_completion_row(m->vt, k, cols, vals, mm, coef, scr) == 0;
		size_t nc = 0;
		for (size_t c = 0; c < K; c++) {
			size_t x = i * K + c;
			if (m->known[x] != MC_UNKNOWN)
				continue;
			double v = ok ? lm_completion_at(m->vt, k, (uint32_t)c, coef) : mean;
			v = v < 0 ? 0 : v > 1 ? 1 : v;
			m->M[x] = (float)v;
			if (v > UNSURE && v < 1 - UNSURE) {
				const float *s = &m->S[x * 3];
				cd[nc].score = (s[0] + s[1] + s[2]) * (float)(0.5 - fabs(v - 0.5));
				cd[nc++].c = (uint32_t)c;
			}
		}
		uint32_t cap = m->qoff[i + 1] - m->qoff[i];
		if (!cap)
			continue;
		if (nc > cap)
			top_select(cd, (uint32_t)nc, cap);
		for (uint32_t s = 0; s < cap; s++)
			m->qent[m->qoff[i] + s] = s < nc ? (uint32_t)(i * K + cd[s].c) : UINT32_MAX;
	}
out:
	free(cols);
	free(vals);
	free(coef);
	free(scr);
	free(cd);
}

static void sum_chunk(void *ctx, size_t b, size_t e)
{
	struct mc *m = ctx;
	for (size_t i = b; i < e; i++) {
		double s[3] = { 0, 0, 0 };
		for (size_t c = 0; c < m->K; c++) {
			size_t x = i * m->K + c;
			float v = m->M[x];
			if (v > 0)
				for (int ch = 0; ch < 3; ch++)
					s[ch] += (double)m->S[3 * x + ch] * v;
		}
		for (int ch = 0; ch < 3; ch++)
			m->out[3 * i + ch] = (float)s[ch];
	}
}

/* The slice's unshadowed entries, and the basis: B distinct random
 * points (rejection: B << n, or all), whose lit entries are queued in
 * qent[0..*nq).  Returns 0 or -ENOMEM. */
static int shade_and_basis(struct mc *m, uint32_t sl, size_t *nb, size_t *nq)
{
	const struct lm_render_params *p = m->j->params;
	size_t n = m->n, K = m->K;
	lm_parallel_for(n, p->threads, shade_chunk, m);
	size_t lit = 0;
	for (size_t i = 0; i < n; i++)
		lit += m->nlit[i];
	m->lit += lit;
	size_t B = (size_t)p->basis_rows < n ? (size_t)p->basis_rows : n;
	memset(m->isbasis, 0, n);
	lm_rng rng;
	lm_rng_seed(&rng, m->seed, 0xba515ull + sl);
	*nb = 0;
	*nq = 0;
	for (size_t s = 0; s < B; s++) {
		size_t i = B == n ? s : lm_rng_below(&rng, (uint32_t)n);
		if (m->isbasis[i]) {
			s--;
			continue;
		}
		m->isbasis[i] = 1;
		(*nb)++;
	}
	size_t want = 0;
	for (size_t i = 0; i < n; i++)
		if (m->isbasis[i])
			want += m->nlit[i];
	if (q_reserve(m, want))
		return -ENOMEM;
	for (size_t i = 0; i < n; i++)
		if (m->isbasis[i])
			for (size_t c = 0; c < K; c++)
				if (m->known[i * K + c] == MC_UNKNOWN)
					m->qent[(*nq)++] = (uint32_t)(i * K + c);
	return 0;
}

/* The traced basis rows' SVD: the slice's rank m->k and row space m->vt. */
static int fit_basis(struct mc *m, size_t nb)
{
	struct lmi_job *j = m->j;
	size_t n = m->n, K = m->K;
	double *rows = malloc(nb * K * sizeof(double));
	if (!rows)
		return -ENOMEM;
	for (size_t i = 0, r = 0; i < n; i++)
		if (m->isbasis[i]) {
			for (size_t c = 0; c < K; c++)
				rows[r * K + c] = m->M[i * K + c];
			r++;
		}
	int rc = lm_completion_basis(rows, nb, K, RANK_TOL, m->vt, NULL, &m->k);
	free(rows);
	if (rc) {
		lm_seterr(j->err, j->errlen, "completion: the basis's SVD failed (%d)", rc);
		return rc;
	}
	m->ranks += (size_t)m->k;
	m->nranks++;
	if ((size_t)m->k > m->rank_max)
		m->rank_max = (size_t)m->k;
	return 0;
}

/* Sampled entries: each non-basis point's brightest, traced. */
static int sampled_entries(struct mc *m)
{
	size_t n = m->n;
	double t = cpu_now();
	m->qoff[0] = 0;
	for (size_t i = 0; i < n; i++)
		m->qoff[i + 1] = m->qoff[i] + sample_count(m, i);
	if (q_reserve(m, m->qoff[n]))
		return -ENOMEM;
	m->t_recover += cpu_now() - t;
	if (!m->qoff[n])
		return 0;
	lm_parallel_for(n, m->j->params->threads, bright_chunk, m);
	if (m->failed)
		return -ENOMEM;
	return trace(m, m->qoff[n], &m->tr);
}

/* The recovery, and the unsure entries it leaves, traced. */
static int adaptive_entries(struct mc *m)
{
	const struct lm_render_params *p = m->j->params;
	size_t n = m->n, nq = 0;
	double t = cpu_now();
	m->qoff[0] = 0;
	for (size_t i = 0; i < n; i++) {
		uint32_t cap = m->isbasis[i] ? 0 : (uint32_t)ceil(p->adaptive_fraction * m->nlit[i]);
		m->qoff[i + 1] = m->qoff[i] + cap;
	}
	if (q_reserve(m, m->qoff[n]))
		return -ENOMEM;
	lm_parallel_for(n, p->threads, recover_chunk, m);
	if (m->failed)
		return -ENOMEM;
	for (size_t q = 0; q < m->qoff[n]; q++)
		if (m->qent[q] != UINT32_MAX)
			m->qent[nq++] = m->qent[q];
	m->t_recover += cpu_now() - t;
	return nq ? trace(m, nq, &m->ta) : 0;
}

/* One slice: shade, basis, sampled entries, recovery, adaptive entries,
 * sum. */
static int do_slice(struct mc *m, uint32_t sl)
{
	struct lmi_job *j = m->j;
	size_t n = m->start[sl + 1] - m->start[sl], nb, nq;
	m->pts = m->spix + m->start[sl];
	m->n = n;
	if (!n || !m->K)
		return 0;
	double t = cpu_now();
	int rc = shade_and_basis(m, sl, &nb, &nq);
	m->t_shade += cpu_now() - t;
	if (rc || (rc = trace(m, nq, &m->tb)) != 0)
		return rc;
	t = cpu_now();
	rc = fit_basis(m, nb);
	m->t_recover += cpu_now() - t;
	if (rc || (rc = sampled_entries(m)) != 0 || (rc = adaptive_entries(m)) != 0)
		return rc;
	t = cpu_now();
	lm_parallel_for(n, j->params->threads, sum_chunk, m);
	rc = lm_oracle_add_values(j->oracle, m->pts, m->out, n);
	m->t_shade += cpu_now() - t;
	if (rc)
		lm_seterr(j->err, j->errlen, "completion: adding the slice failed (%d)", rc);
	return rc;
}

static int add_slices(void *ud, struct lmi_job *j, const uint32_t *items, size_t b)
{
	struct mc *m = ud;
	(void)j;
	for (size_t k = 0; k < b; k++) {
		int rc = do_slice(m, items[k]);
		if (rc == -ENOMEM)
			lm_seterr(m->j->err, m->j->errlen, "out of memory");
		if (rc)
			return rc;
	}
	return 0;
}

static int poll_clustering(void *ud, double fraction)
{
	double lo = CLUSTER_FRAC0 + PROBE_SPAN;
	return lmi_job_report(ud, "clustering", lo + (CLUSTER_FRAC1 - lo) * fraction) != 0;
}

struct mc_pass {
	struct mc *m;
	const struct lm_clustering *cl;
	const float *reduced, *power;
	size_t dim, nslices;
	uint32_t *rep;
	float *w;
};

static int completion_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0,
			   double f1)
{
	struct mc_pass *mp = ud;
	int rc = lm_cluster_representatives(mp->cl, mp->reduced, mp->dim, mp->power, seed, mp->rep,
					    mp->w);
	if (rc != 0) {
		lm_seterr(j->err, j->errlen, "drawing representatives failed (%d)", rc);
		return rc;
	}
	mp->m->seed = seed;
	rc = lmi_job_batches(j, mp->nslices, SLICE_BATCH, seed, 0x5c0e7u, pass, f0, f1, add_slices,
			    mp->m);
	if (rc == 0)
		j->stats->columns += mp->cl->nclusters;
	return rc;
}

/* The lights' clustering (probe, then MRCS's) and the points' slices
 * (*ns of them: spix[start[s]..start[s+1]) is slice s). */
static int cluster_stage(struct lmi_job *j, size_t R, size_t D, size_t dim, float *power,
			 float *reduced, struct lm_clustering *cl, uint32_t *group, float **cent,
			 uint32_t **spix, uint32_t **start, long *ns)
{
	const struct lm_render_params *p = j->params;
	int rc = lmi_job_cpu_stage(j, "clustering", CLUSTER_FRAC0);
	if (rc)
		return rc;
	double t = lm_now();
	if (R && (rc = lm_mrcs_probe_lights(j, R, power, D ? reduced + 3 * R : NULL, dim, D,
					    CLUSTER_FRAC0, PROBE_SPAN)) != 0) {
		if (rc != -ECANCELED)
			lm_seterr(j->err, j->errlen, "out of memory");
		return rc == -ECANCELED ? rc : -ENOMEM;
	}
	struct lm_cluster_poll poll = { poll_clustering, j };
	if ((rc = lm_cluster_mrcs_poll(reduced, j->vset->count, dim, (size_t)p->columns, power,
				       NULL, p->seed, p->threads, j->progress ? &poll : NULL, cl,
				       j->err, j->errlen)) != 0)
		return rc;
	*ns = lmi_lightslice_slices(j, p->slices, group, cent, spix, start);
	if (*ns < 0) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	j->stats->t_clustering = lm_now() - t;
	j->stats->clusters = cl->nclusters;
	j->stats->cluster_cost = cl->total_cost;
	return 0;
}

/* The per-slice buffers: K columns, the largest of the ns slices. */
static int mc_alloc(struct mc *m, long ns, size_t K)
{
	struct lmi_job *j = m->j;
	size_t nmax = 0, Bmax = (size_t)j->params->basis_rows;
	for (long s = 0; s < ns; s++)
		if (m->start[s + 1] - m->start[s] > nmax)
			nmax = m->start[s + 1] - m->start[s];
	m->K = K;
	size_t nk = (nmax ? nmax : 1) * (K ? K : 1);
	if (nk > UINT32_MAX) {
		lm_seterr(j->err, j->errlen,
			  "completion: a slice of %zu gather points x %zu columns is over 2^32 "
			  "entries: more slices", nmax, K);
		return -EINVAL;
	}
	m->S = malloc(nk * 3 * sizeof(float));
	m->M = malloc(nk * sizeof(float));
	m->known = malloc(nk);
	m->nlit = malloc((nmax + 1) * sizeof(uint32_t));
	m->isbasis = malloc(nmax + 1);
	m->vt = malloc((K ? K : 1) * (Bmax < K ? Bmax : K) * sizeof(double) + sizeof(double));
	m->qoff = malloc((nmax + 2) * sizeof(uint32_t));
	m->out = malloc((nmax + 1) * 3 * sizeof(float));
	if (!m->S || !m->M || !m->known || !m->nlit || !m->isbasis || !m->vt || !m->qoff ||
	    !m->out) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	return 0;
}

static void mc_free(struct mc *m)
{
	free(m->S);
	free(m->M);
	free(m->known);
	free(m->nlit);
	free(m->isbasis);
	free(m->vt);
	free(m->qoff);
	free(m->qent);
	free(m->qpt);
	free(m->qvpl);
	free(m->qvis);
	free(m->out);
}

/* The job's totals into its stats (the column stage's split). */
static void mc_stats(struct lmi_job *j, const struct mc *m)
{
	/* The passes' spread misses the recovery's bias: no estimate. */
	j->stats->estimated_error = -1;
	j->stats->mc_lit = m->lit;
	j->stats->mc_traced_basis = m->tb;
	j->stats->mc_traced_random = m->tr;
	j->stats->mc_traced_adaptive = m->ta;
	j->stats->mc_rank_mean = m->nranks ? (double)m->ranks / (double)m->nranks : 0;
	j->stats->mc_rank_max = m->rank_max;
	j->stats->t_mc_rays = m->t_rays;
	j->stats->t_mc_recover = m->t_recover;
	j->stats->t_mc_shade = m->t_shade;
}

int lmi_method_completion(struct lmi_job *j)
{
	const struct lm_render_params *p = j->params;
	size_t npts = j->gbuf->count, R = 0, D = 0, dim = 0;
	struct lm_clustering cl = LM_CLUSTERING_INIT;
	uint32_t *pix = malloc(2 * (size_t)p->rows * sizeof(*pix)), *rep = NULL;
	uint32_t *group = malloc((npts ? npts : 1) * sizeof(uint32_t)), *spix = NULL, *start = NULL;
	float *power = lmi_job_vpl_powers(j), *reduced = NULL, *cent = NULL, *w = NULL;
	struct mc m = { .j = j };
	long ns = 0;
	int rc = lmi_method_preview(j); /* a first image before the rows (method_local.h) */
	j->no_estimate = 1;
	if (rc)
		goto out;
	if (!pix || !group || !power)
		goto oom;
	if ((rc = lmi_mrcs_rows(j, pix, &reduced, &R, &D, &dim)) != 0 ||
	    (rc = cluster_stage(j, R, D, dim, power, reduced, &cl, group, &cent, &spix, &start,
				&ns)) != 0)
		goto out;
	size_t K = cl.nclusters;
	rep = malloc((K ? K : 1) * sizeof(*rep));
	w = malloc((K ? K : 1) * sizeof(*w));
	m.spix = spix;
	m.start = start;
	m.rep = rep;
	m.w = w;
	if ((rc = mc_alloc(&m, ns, K)) != 0)
		goto out;
	if (!rep || !w)
		goto oom;
	struct mc_pass mp = { &m, &cl, reduced, power, dim, (size_t)ns, rep, w };
	rc = lmi_job_passes(j, CLUSTER_FRAC1, completion_pass, &mp, NULL);
	mc_stats(j, &m);
	goto out;
oom:
	lm_seterr(j->err, j->errlen, "out of memory");
	rc = -ENOMEM;
out:
	lm_clustering_release(&cl);
	free(pix);
	free(group);
	free(power);
	lm_scratch_free(reduced);
	free(cent);
	free(spix);
	free(start);
	free(rep);
	free(w);
	mc_free(&m);
	return rc;
}
