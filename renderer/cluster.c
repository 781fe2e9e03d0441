/* cluster.c -- MRCS clustering and the importance-sampling baseline.
 *
 * DESIGN: see cluster.h for the algorithm and the guarantees.  This file owns
 * no state between calls; every call allocates its working memory, frees it
 * at the one `out:` label, and hands the result arrays to the caller's
 * struct lm_clustering.  Parallel loops go through lm_parallel_for over
 * fixed blocks whose results are combined in block order, so the result does
 * not depend on the thread count; the splitting phase is sequential (one
 * random stream), the representatives use one stream per cluster.
 *
 * Columns are kept as segments of one permutation array: a split reorders
 * its segment in place into left | right, so the final members array is the
 * permutation itself and the clusters are its segments in order.
 */
#include "cluster.h"
#include "util.h"

#include <cblas.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define BLOCK_COLS 1024                 /* columns per block of a reduction */
#define SCORE_FLOATS (4u << 20)         /* bound of the gemm score buffer */
#define SPLIT_PAR_WORK (1u << 21)       /* m * dim above which a projection runs in parallel */

/* Rng streams, one per use, so that phases do not shift each other. */
enum { STREAM_CENTRES = 1, STREAM_SPLIT = 2, STREAM_IMPORTANCE = 3, STREAM_REPS = 16 };

/* ---- small kernels ---- */

static float dot_ff(const float *a, const float *b, size_t n)
{
	float s[8] = { 0 };
	size_t i = 0;
	for (; i + 8 <= n; i += 8)
		for (int k = 0; k < 8; k++)
			s[k] += a[i + k] * b[i + k];
	float t = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
	for (; i < n; i++)
		t += a[i] * b[i];
	return t;
}

static double dot_df(const double *a, const float *b, size_t n)
{
	double s[4] = { 0 };
	size_t i = 0;
	for (; i + 4 <= n; i += 4)
		for (int k = 0; k < 4; k++)
			s[k] += a[i + k] * b[i + k];
	double t = (s[0] + s[1]) + (s[2] + s[3]);
	for (; i < n; i++)
		t += a[i] * b[i];
	return t;
}

/* S += x, unrolled so that the compiler vectorises it. */
static void add_df(double *S, const float *x, size_t n)
{
	size_t i = 0;
	for (; i + 4 <= n; i += 4) {
		S[i] += x[i];
		S[i + 1] += x[i + 1];
		S[i + 2] += x[i + 2];
		S[i + 3] += x[i + 3];
	}
	for (; i < n; i++)
		S[i] += x[i];
}

/* The sweep's step: *a += SL . x, *b += S . x, then SL += x. */
static void sweep_step(double *SL, const double *S, const float *x, size_t n, double *a, double *b)
{
	double a0 = 0, a1 = 0, b0 = 0, b1 = 0;
	size_t i = 0;
	for (; i + 2 <= n; i += 2) {
		double v0 = x[i], v1 = x[i + 1];
		a0 += SL[i] * v0;
		a1 += SL[i + 1] * v1;
		b0 += S[i] * v0;
		b1 += S[i + 1] * v1;
		SL[i] += v0;
		SL[i + 1] += v1;
	}
	for (; i < n; i++) {
		a0 += SL[i] * x[i];
		b0 += S[i] * x[i];
		SL[i] += x[i];
	}
	*a += a0 + a1;
	*b += b0 + b1;
}

/* The norm w_j: the one definition every function here uses.  In double:
 * a float norm's rounding (6e-8) would show as a cost of 1e-7 W^2 in a
 * cluster of identical columns, more than a good cluster's true cost. */
static double col_norm(const float *x, size_t dim)
{
	double s[4] = { 0 };
	size_t i = 0;
	for (; i + 4 <= dim; i += 4)
		for (int k = 0; k < 4; k++)
			s[k] += (double)x[i + k] * x[i + k];
	double t = (s[0] + s[1]) + (s[2] + s[3]);
	for (; i < dim; i++)
		t += (double)x[i] * x[i];
	return sqrt(t);
}

/* cost(C) of members[0..m), with norms from norm[] or computed; S is dim
 * doubles of scratch and receives sum_C rho_j.  *Wout receives sum_C w_j. */
static double cost_of(const float *reduced, size_t dim, const uint32_t *members, size_t m,
		      const double *norm, double *S, double *Wout)
{
	double W = 0, ss = 0;
	memset(S, 0, dim * sizeof(*S));
	for (size_t i = 0; i < m; i++) {
		const float *x = reduced + (size_t)members[i] * dim;
		W += norm ? norm[members[i]] : col_norm(x, dim);
		add_df(S, x, dim);
	}
	for (size_t d = 0; d < dim; d++)
		ss += S[d] * S[d];
	if (Wout)
		*Wout = W;
	double c = W * W - ss;
	return c > 0 ? c : 0;
}

double lm_cluster_cost(const float *reduced, size_t dim, const uint32_t *members, size_t m)
{
	double *S = malloc((dim ? dim : 1) * sizeof(*S));
	if (!S)
		return -1;
	double c = cost_of(reduced, dim, members, m, NULL, S, NULL);
	free(S);
	return c;
}

void lm_clustering_release(struct lm_clustering *c)
{
	free(c->offsets);
	free(c->members);
	free(c->by_power);
	free(c->cost);
	free(c->norm);
	free(c->trace);
	*c = (struct lm_clustering)LM_CLUSTERING_INIT;
}

/* ---- parallel passes over all columns ---- */

struct pass {
	const float *reduced;
	size_t dim, n;
	double *norm;
	double *partial;      /* per block: dim doubles of sum rho */
	const double *S;      /* total sum, for alpha */
	double W;
	double *alpha;
};

static void pass_norms(void *ctx, size_t b0, size_t b1)
{
	struct pass *p = ctx;
	for (size_t b = b0; b < b1; b++) {
		size_t j0 = b * BLOCK_COLS, j1 = j0 + BLOCK_COLS < p->n ? j0 + BLOCK_COLS : p->n;
		double *acc = p->partial + b * p->dim;
		memset(acc, 0, p->dim * sizeof(*acc));
		for (size_t j = j0; j < j1; j++) {
			const float *x = p->reduced + j * p->dim;
			double w = col_norm(x, p->dim);
			p->norm[j] = w;
			if (w > 0 && isfinite(w))
				add_df(acc, x, p->dim);
		}
	}
}

static void pass_alpha(void *ctx, size_t j0, size_t j1)
{
	struct pass *p = ctx;
	for (size_t j = j0; j < j1; j++) {
		double a = 0, scale = p->norm[j] * p->W;
		if (p->norm[j] > 0)
			a = scale - dot_df(p->S, p->reduced + j * p->dim, p->dim);
		p->alpha[j] = a > 1e-9 * scale ? a : 0; /* below: parallel to S up to rounding */
	}
}

struct assign {
	const float *score;   /* rows x k */
	const double *norm;
	size_t k, j0;
	uint32_t *label;
};

static void pass_argmax(void *ctx, size_t r0, size_t r1)
{
	struct assign *a = ctx;
	for (size_t r = r0; r < r1; r++) {
		if (!(a->norm[a->j0 + r] > 0))
			continue;
		const float *s = a->score + r * a->k;
		size_t best = 0;
		for (size_t c = 1; c < a->k; c++)
			if (s[c] > s[best])
				best = c;
		a->label[a->j0 + r] = (uint32_t)best;
	}
}

/* ---- segments and the heap ---- */

struct seg {
	uint32_t start, count;
	double cost;
	unsigned char by_power;
};

/* Heap order: higher cost first, then more members, then lower start. */
static int seg_before(const struct seg *a, const struct seg *b)
{
	if (a->cost != b->cost)
		return a->cost > b->cost;
	if (a->count != b->count)
		return a->count > b->count;
	return a->start < b->start;
}

struct heap {
	uint32_t *h; /* indices into segs */
	size_t n;
	const struct seg *segs;
};

static void heap_push(struct heap *hp, uint32_t s)
{
	size_t i = hp->n++;
	hp->h[i] = s;
	while (i > 0) {
		size_t p = (i - 1) / 2;
		if (!seg_before(&hp->segs[hp->h[i]], &hp->segs[hp->h[p]]))
			break;
		uint32_t t = hp->h[i];
		hp->h[i] = hp->h[p];
		hp->h[p] = t;
		i = p;
	}
}

static uint32_t heap_pop(struct heap *hp)
{
	uint32_t top = hp->h[0];
	hp->h[0] = hp->h[--hp->n];
	size_t i = 0;
	for (;;) {
		size_t l = 2 * i + 1, r = l + 1, b = i;
		if (l < hp->n && seg_before(&hp->segs[hp->h[l]], &hp->segs[hp->h[b]]))
			b = l;
		if (r < hp->n && seg_before(&hp->segs[hp->h[r]], &hp->segs[hp->h[b]]))
			b = r;
		if (b == i)
			break;
		uint32_t t = hp->h[i];
		hp->h[i] = hp->h[b];
		hp->h[b] = t;
		i = b;
	}
	return top;
}

struct keyed {
	double key;
	uint32_t idx;
};

static int cmp_keyed(const void *pa, const void *pb)
{
	const struct keyed *a = pa, *b = pb;
	if (a->key != b->key)
		return a->key < b->key ? -1 : 1;
	return a->idx < b->idx ? -1 : a->idx > b->idx;
}

static void swap_keyed(struct keyed *a, struct keyed *b)
{
	struct keyed t = *a;
	*a = *b;
	*b = t;
}

/* Moves the k smallest of v[0..n) (cmp_keyed order, a total order) to the
 * front, in any order: quickselect (Lomuto partition, middle pivot). */
static void select_smallest(struct keyed *v, size_t n, size_t k)
{
	if (k == 0 || k >= n)
		return;
	size_t lo = 0, hi = n, t = k - 1;
	while (hi - lo > 1) {
		swap_keyed(&v[lo + (hi - lo) / 2], &v[hi - 1]);
		size_t store = lo;
		for (size_t i = lo; i + 1 < hi; i++)
			if (cmp_keyed(&v[i], &v[hi - 1]) < 0)
				swap_keyed(&v[i], &v[store++]);
		swap_keyed(&v[store], &v[hi - 1]);
		if (store == t)
			return;
		if (t < store)
			hi = store;
		else
			lo = store + 1;
	}
}

static int cmp_seg_start(const void *pa, const void *pb)
{
	const struct seg *a = pa, *b = pb;
	return a->start < b->start ? -1 : a->start > b->start;
}

/* ---- the split ---- */

struct splitter {
	const float *reduced;
	const double *norm;
	size_t dim;
	int threads;
	lm_rng rng;
	double *S, *SL;       /* dim each */
	float *dir;           /* dim */
	struct keyed *keys;   /* room for the largest segment */
	uint32_t *perm;
	size_t nmedian;
};

struct proj {
	struct splitter *sp;
	const uint32_t *mem;
};

static void pass_project(void *ctx, size_t i0, size_t i1)
{
	struct proj *p = ctx;
	struct splitter *sp = p->sp;
	for (size_t i = i0; i < i1; i++) {
		uint32_t j = p->mem[i];
		float v = dot_ff(sp->reduced + (size_t)j * sp->dim, sp->dir, sp->dim);
		sp->keys[i].key = v / sp->norm[j];
		sp->keys[i].idx = j;
	}
}

static void gaussian_dir(lm_rng *r, float *d, size_t dim)
{
	for (size_t i = 0; i < dim; i += 2) {
		double u1 = 1.0 - lm_rng_double(r), u2 = lm_rng_double(r);
		double rad = sqrt(-2.0 * log(u1)), th = 6.283185307179586 * u2;
		d[i] = (float)(rad * cos(th));
		if (i + 1 < dim)
			d[i + 1] = (float)(rad * sin(th));
	}
}

/* Splits segment *s (count >= 2) in place into *s (left) and *right, with
 * their costs. */
static void split_seg(struct splitter *sp, struct seg *s, struct seg *right)
{
	size_t m = s->count, dim = sp->dim;
	uint32_t *mem = sp->perm + s->start;
	double W = 0, Ssq = 0;
	cost_of(sp->reduced, dim, mem, m, sp->norm, sp->S, &W);
	for (size_t d = 0; d < dim; d++)
		Ssq += sp->S[d] * sp->S[d];

	gaussian_dir(&sp->rng, sp->dir, dim);
	struct proj pj = { sp, mem };
	if (m * dim > SPLIT_PAR_WORK)
		lm_parallel_for(m, sp->threads, pass_project, &pj);
	else
		pass_project(&pj, 0, m);
	qsort(sp->keys, m, sizeof(*sp->keys), cmp_keyed);

	/* The sweep: left = the first t sorted members. */
	double WL = 0, SLsq = 0, SSL = 0, best = INFINITY;
	size_t bt = 0;
	memset(sp->SL, 0, dim * sizeof(*sp->SL));
	for (size_t t = 0; t + 1 < m; t++) {
		uint32_t j = sp->keys[t].idx;
		double a = 0, b = 0, w = sp->norm[j];
		sweep_step(sp->SL, sp->S, sp->reduced + (size_t)j * dim, dim, &a, &b);
		SLsq += 2 * a + w * w;
		SSL += b;
		WL += w;
		double WR = W - WL;
		double cl = WL * WL - SLsq, cr = WR * WR - (Ssq - 2 * SSL + SLsq);
		if (cl + cr < best) {
			best = cl + cr;
			bt = t + 1;
		}
	}
	/* A gain below the rounding of W^2 - |S|^2 is no gain. */
	if (!(s->cost - best > 1e-9 * s->cost + 1e-13 * W * W) || bt == 0) {
		bt = m / 2; /* nothing to gain along this line: stratify */
		sp->nmedian++;
	}
	for (size_t i = 0; i < m; i++)
		mem[i] = sp->keys[i].idx;
	*right = (struct seg){ .start = s->start + (uint32_t)bt, .count = (uint32_t)(m - bt) };
	s->count = (uint32_t)bt;
	s->cost = cost_of(sp->reduced, dim, mem, bt, sp->norm, sp->S, NULL);
	right->cost = cost_of(sp->reduced, dim, mem + bt, m - bt, sp->norm, sp->S, NULL);
}

/* ---- the clustering ---- */

struct seg_costs {
	const float *reduced;
	const double *norm;
	size_t dim;
	const uint32_t *perm;
	struct seg *segs;
};

static void pass_seg_costs(void *ctx, size_t s0, size_t s1)
{
	struct seg_costs *p = ctx;
	double *S = malloc((p->dim ? p->dim : 1) * sizeof(*S));
	if (!S) {
		for (size_t s = s0; s < s1; s++)
			p->segs[s].cost = NAN; /* reported by the caller */
		return;
	}
	for (size_t s = s0; s < s1; s++)
		p->segs[s].cost = cost_of(p->reduced, p->dim, p->perm + p->segs[s].start,
					  p->segs[s].count, p->norm, S, NULL);
	free(S);
}

/* Phase 1 for the non-zero columns: fills the start of perm and segs with
 * ks centres' clusters, returns the number of segments or a negative errno.
 * S, W: the sums of all columns and norms. */
static long sample_phase(const float *reduced, size_t n, size_t dim, size_t ks,
			 const double *S, double W, uint64_t seed, int threads,
			 double *norm, uint32_t *perm, struct seg *segs, char *err, size_t errlen)
{
	double *alpha = malloc(n * sizeof(*alpha));
	struct keyed *keys = malloc(n * sizeof(*keys));
	uint32_t *label = calloc(n, sizeof(*label));
	uint32_t *count = NULL;
	float *centres = NULL, *score = NULL;
	long ret = -ENOMEM, nseg = 0;
	if (!alpha || !keys || !label) {
		lm_seterr(err, errlen, "cluster: out of memory (n=%zu)", n);
		goto out;
	}

	/* alpha_j = w_j W - rho_j . S = sum_k cost({j, k}). */
	struct pass p = { .reduced = reduced, .dim = dim, .n = n, .norm = norm, .S = S, .W = W,
			  .alpha = alpha };
	lm_parallel_for(n, threads, pass_alpha, &p);

	/* Centres: ks smallest exponential keys E_j / alpha_j. */
	lm_rng r;
	lm_rng_seed(&r, seed, STREAM_CENTRES);
	size_t ncand = 0;
	for (size_t j = 0; j < n; j++) {
		double u = lm_rng_double(&r);
		if (alpha[j] > 0)
			keys[ncand++] = (struct keyed){ -log1p(-u) / alpha[j], (uint32_t)j };
	}
	size_t k = ncand < ks ? ncand : ks;
	select_smallest(keys, ncand, k);
	qsort(keys, k, sizeof(*keys), cmp_keyed);

	if (k >= 2) {
		centres = malloc(k * dim * sizeof(*centres));
		size_t rows = SCORE_FLOATS / k;
		rows = rows < 16 ? 16 : rows > 4096 ? 4096 : rows;
		score = malloc(rows * k * sizeof(*score));
		if (!centres || !score) {
			lm_seterr(err, errlen, "cluster: out of memory (%zu centres)", k);
			goto out;
		}
		for (size_t c = 0; c < k; c++) {
			const float *x = reduced + (size_t)keys[c].idx * dim;
			double inv = 1.0 / norm[keys[c].idx];
			for (size_t d = 0; d < dim; d++)
				centres[c * dim + d] = (float)(x[d] * inv);
		}
		/* score = rho_j . x_c; argmax over c is argmax of x_j . x_c. */
		for (size_t j0 = 0; j0 < n; j0 += rows) {
			size_t m = n - j0 < rows ? n - j0 : rows;
			cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)k, (int)dim,
				    1.0f, reduced + j0 * dim, (int)dim, centres, (int)dim, 0.0f,
				    score, (int)k);
			struct assign a = { score, norm, k, j0, label };
			lm_parallel_for(m, threads, pass_argmax, &a);
		}
	} else {
		k = 1; /* every label stays 0 */
	}

	/* Counting sort of the non-zero columns by label, in column order. */
	count = calloc(k + 1, sizeof(*count));
	if (!count)
		goto out;
	for (size_t j = 0; j < n; j++)
		if (norm[j] > 0)
			count[label[j] + 1]++;
	for (size_t c = 0; c < k; c++) {
		if (count[c + 1])
			segs[nseg++] = (struct seg){ .start = count[c], .count = count[c + 1] };
		count[c + 1] += count[c];
	}
	for (size_t j = 0; j < n; j++)
		if (norm[j] > 0)
			perm[count[label[j]]++] = (uint32_t)j;
	struct seg_costs sc = { reduced, norm, dim, perm, segs };
	lm_parallel_for((size_t)nseg, threads, pass_seg_costs, &sc);
	for (long s = 0; s < nseg; s++)
		if (isnan(segs[s].cost)) {
			lm_seterr(err, errlen, "cluster: out of memory");
			goto out;
		}
	ret = nseg;
out:
	free(alpha);
	free(keys);
	free(label);
	free(count);
	free(centres);
	free(score);
	return ret;
}

int lm_cluster_mrcs(const float *reduced, size_t n, size_t dim, size_t nclusters,
		    const float *power, uint64_t seed, int threads,
		    struct lm_clustering *out, char *err, size_t errlen)
{
	struct lm_clustering c = LM_CLUSTERING_INIT;
	struct seg *segs = NULL;
	struct heap hp = { 0 };
	struct splitter sp = { 0 };
	double *S = NULL;
	int ret = -ENOMEM;
	double t0 = lm_now();

	*out = (struct lm_clustering)LM_CLUSTERING_INIT;
	if (n == 0) {
		c.offsets = calloc(1, sizeof(*c.offsets));
		if (!c.offsets)
			return -ENOMEM;
		*out = c;
		return 0;
	}
	if (nclusters == 0 || n >= UINT32_MAX || dim > INT_MAX || (dim && !reduced)) {
		lm_seterr(err, errlen, "cluster: bad arguments (n=%zu, nclusters=%zu)", n, nclusters);
		return -EINVAL;
	}
	if (power)
		for (size_t j = 0; j < n; j++)
			if (!(power[j] >= 0) || !isfinite(power[j])) {
				lm_seterr(err, errlen, "cluster: power[%zu] = %g is not a finite value >= 0",
					  j, (double)power[j]);
				return -EINVAL;
			}
	size_t k = nclusters < n ? nclusters : n;
	c.n = n;
	c.norm = malloc(n * sizeof(*c.norm));
	c.members = malloc(n * sizeof(*c.members));
	segs = malloc(k * sizeof(*segs));
	if (!c.norm || !c.members || !segs) {
		lm_seterr(err, errlen, "cluster: out of memory (n=%zu)", n);
		goto out;
	}

	/* Norms and per-block sums in one parallel pass, summed in block order. */
	size_t nblocks = (n + BLOCK_COLS - 1) / BLOCK_COLS;
	double *partial = malloc(nblocks * (dim ? dim : 1) * sizeof(double));
	S = calloc(dim ? dim : 1, sizeof(*S));
	if (!partial || !S) {
		free(partial);
		goto out;
	}
	struct pass p = { .reduced = reduced, .dim = dim, .n = n, .norm = c.norm, .partial = partial };
	lm_parallel_for(nblocks, threads, pass_norms, &p);
	for (size_t b = 0; b < nblocks; b++)
		for (size_t d = 0; d < dim; d++)
			S[d] += partial[b * dim + d];
	free(partial);
	size_t nn = 0;
	double W = 0;
	for (size_t j = 0; j < n; j++) {
		if (!isfinite(c.norm[j])) {
			lm_seterr(err, errlen, "cluster: column %zu of the reduced matrix is not finite", j);
			ret = -EINVAL;
			goto out;
		}
		nn += c.norm[j] > 0;
		W += c.norm[j];
	}
	size_t nz = n - nn;

	/* The budget: kn clusters for the non-zero columns, kz for the others. */
	size_t kn, kz, nseg = 0;
	int all_by_power = 0;
	if (k == n) {
		kn = nn;
		kz = nz;
	} else if (nz == 0) {
		kn = k;
		kz = 0;
	} else if (nn == 0) {
		kn = 0;
		kz = k;
	} else if (k == 1) {
		kn = kz = 0;
		all_by_power = 1;
	} else {
		/* Their share of the power, at least 1, at most half. */
		double pz = 0, pall = 0;
		for (size_t j = 0; j < n; j++) {
			double pj = power ? power[j] : 1.0;
			pall += pj;
			pz += c.norm[j] > 0 ? 0 : pj;
		}
		kz = pall > 0 ? (size_t)llround((double)k * pz / pall) : 1;
		kz = kz < 1 ? 1 : kz > k / 2 ? k / 2 : kz;
		kz = kz > nz ? nz : kz;
		kn = k - kz;
		if (kn >= nn) {
			kn = nn;
			kz = k - nn;
		}
	}

	if (all_by_power) {
		for (size_t j = 0; j < n; j++)
			c.members[j] = (uint32_t)j;
		segs[nseg++] = (struct seg){ .start = 0, .count = (uint32_t)n, .by_power = 1 };
		segs[0].cost = lm_cluster_cost(reduced, dim, c.members, n);
		if (segs[0].cost < 0)
			goto out;
	} else if (kn == nn) {
		size_t i = 0;
		for (size_t j = 0; j < n; j++)
			if (c.norm[j] > 0) {
				c.members[i] = (uint32_t)j;
				segs[nseg++] = (struct seg){ .start = (uint32_t)i++, .count = 1 };
			}
	} else {
		size_t ks = (2 * kn + 2) / 3;
		long r = sample_phase(reduced, n, dim, ks, S, W, seed, threads, c.norm, c.members,
				      segs, err, errlen);
		if (r < 0) {
			ret = (int)r;
			goto out;
		}
		nseg = (size_t)r;
	}
	c.nsampled = nseg;
	c.time_sample = lm_now() - t0;

	/* Phase 2: split the costliest until kn non-zero clusters. */
	double t1 = lm_now(), total = 0;
	for (size_t s = 0; s < nseg; s++)
		total += segs[s].cost;
	size_t cap_trace = (kn > nseg ? kn - nseg : 0) + 1;
	c.trace = malloc(cap_trace * sizeof(*c.trace));
	if (!c.trace)
		goto out;
	c.trace[c.ntrace++] = total;
	if (nseg < kn) {
		size_t maxm = 0;
		for (size_t s = 0; s < nseg; s++)
			maxm = segs[s].count > maxm ? segs[s].count : maxm;
		hp.h = malloc(kn * sizeof(*hp.h));
		hp.segs = segs;
		sp = (struct splitter){ .reduced = reduced, .norm = c.norm, .dim = dim,
					.threads = threads, .perm = c.members };
		lm_rng_seed(&sp.rng, seed, STREAM_SPLIT);
		sp.S = malloc(dim * sizeof(*sp.S));
		sp.SL = malloc(dim * sizeof(*sp.SL));
		sp.dir = malloc((dim + 1) * sizeof(*sp.dir));
		sp.keys = malloc(maxm * sizeof(*sp.keys));
		if (!hp.h || !sp.S || !sp.SL || !sp.dir || !sp.keys) {
			lm_seterr(err, errlen, "cluster: out of memory");
			goto out;
		}
		for (size_t s = 0; s < nseg; s++)
			heap_push(&hp, (uint32_t)s);
		while (nseg < kn) {
			uint32_t s = heap_pop(&hp);
			if (segs[s].count < 2)
				break; /* every cluster is a single column */
			double before = segs[s].cost;
			split_seg(&sp, &segs[s], &segs[nseg]);
			total += segs[s].cost + segs[nseg].cost - before;
			c.trace[c.ntrace++] = total;
			heap_push(&hp, s);
			heap_push(&hp, (uint32_t)nseg);
			nseg++;
		}
		c.nmedian = sp.nmedian;
	}

	/* The zero-norm columns: after the others, kz strata of decreasing power. */
	if (kz > 0) {
		uint32_t *zm = c.members + nn;
		size_t i = 0;
		for (size_t j = 0; j < n; j++)
			if (!(c.norm[j] > 0))
				zm[i++] = (uint32_t)j;
		double pz = 0;
		for (i = 0; i < nz && power; i++)
			pz += power[zm[i]];
		int by_count = !(pz > 0);
		if (kz > 1 && !by_count) {
			struct keyed *zk = malloc(nz * sizeof(*zk));
			if (!zk)
				goto out;
			for (i = 0; i < nz; i++)
				zk[i] = (struct keyed){ -(double)power[zm[i]], zm[i] };
			qsort(zk, nz, sizeof(*zk), cmp_keyed);
			for (i = 0; i < nz; i++)
				zm[i] = zk[i].idx;
			free(zk);
		}
		/* Contiguous strata of about pz / kz power each (or equal counts). */
		double cum = 0, target = by_count ? (double)nz : pz;
		for (size_t g = 0, a = 0; g < kz; g++) {
			size_t b = nz;
			if (g + 1 < kz) {
				double goal = (double)(g + 1) * target / kz;
				b = a + 1;
				cum += by_count ? 1.0 : power[zm[a]];
				while (b < nz - (kz - g - 1) &&
				       cum + (by_count ? 1.0 : power[zm[b]]) <= goal)
					cum += by_count ? 1.0 : power[zm[b++]];
			}
			segs[nseg++] = (struct seg){ .start = (uint32_t)(nn + a), .count = (uint32_t)(b - a),
						     .cost = 0, .by_power = 1 };
			a = b;
		}
	}
	c.time_split = lm_now() - t1;

	/* Hand out the segments in order of position. */
	qsort(segs, nseg, sizeof(*segs), cmp_seg_start);
	c.nclusters = nseg;
	c.offsets = malloc((nseg + 1) * sizeof(*c.offsets));
	c.by_power = malloc(nseg ? nseg : 1);
	c.cost = malloc((nseg ? nseg : 1) * sizeof(*c.cost));
	if (!c.offsets || !c.by_power || !c.cost)
		goto out;
	c.total_cost = 0;
	for (size_t s = 0; s < nseg; s++) {
		c.offsets[s] = segs[s].start;
		c.by_power[s] = segs[s].by_power;
		c.cost[s] = segs[s].cost;
		c.total_cost += segs[s].cost;
	}
	c.offsets[nseg] = (uint32_t)n;
	ret = 0;
out:
	free(S);
	free(segs);
	free(hp.h);
	free(sp.S);
	free(sp.SL);
	free(sp.dir);
	free(sp.keys);
	if (ret == 0) {
		*out = c;
	} else {
		if (ret == -ENOMEM && err && !err[0])
			lm_seterr(err, errlen, "cluster: out of memory");
		lm_clustering_release(&c);
	}
	return ret;
}

/* ---- representatives ---- */

/* Draws index i of m with probability v[i] / sum v (uniform where v is NULL
 * or sums to 0); returns i and sets *w to 1 / probability. */
static size_t draw_member(lm_rng *r, const double *v, size_t m, float *w)
{
	double sum = 0;
	if (v)
		for (size_t i = 0; i < m; i++)
			sum += v[i];
	if (!(sum > 0)) {
		*w = (float)m;
		return lm_rng_below(r, (uint32_t)m);
	}
	double u = lm_rng_double(r) * sum, cum = 0;
	size_t pick = m, last = m;
	for (size_t i = 0; i < m && pick == m; i++) {
		if (!(v[i] > 0))
			continue;
		last = i;
		cum += v[i];
		if (u < cum)
			pick = i;
	}
	if (pick == m)
		pick = last; /* u landed on the rounding at the end */
	*w = (float)(sum / v[pick]);
	return pick;
}

int lm_cluster_representatives(const struct lm_clustering *c, const float *reduced,
			       size_t dim, const float *power, uint64_t seed,
			       uint32_t *rep, float *weight)
{
	if (!c || (c->nclusters && (!c->offsets || !c->members || !rep || !weight)))
		return -EINVAL;
	if (c->nclusters == 0)
		return 0;
	if (!c->norm && dim && !reduced)
		return -EINVAL;
	if (c->offsets[0] != 0 || c->offsets[c->nclusters] != c->n)
		return -EINVAL;
	size_t maxm = 0;
	for (size_t k = 0; k < c->nclusters; k++) {
		if (c->offsets[k + 1] <= c->offsets[k])
			return -EINVAL;
		size_t m = c->offsets[k + 1] - c->offsets[k];
		maxm = m > maxm ? m : maxm;
	}
	for (size_t i = 0; i < c->n; i++)
		if (c->members[i] >= c->n)
			return -EINVAL;
	double *v = malloc(maxm * sizeof(*v));
	if (!v)
		return -ENOMEM;
	for (size_t k = 0; k < c->nclusters; k++) {
		const uint32_t *mem = c->members + c->offsets[k];
		size_t m = c->offsets[k + 1] - c->offsets[k];
		int by_power = c->by_power && c->by_power[k];
		double W = 0;
		lm_rng r;
		lm_rng_seed(&r, seed, STREAM_REPS + k);
		if (!by_power) {
			for (size_t i = 0; i < m; i++) {
				v[i] = c->norm ? c->norm[mem[i]]
					       : dim ? col_norm(reduced + (size_t)mem[i] * dim, dim) : 0;
				W += v[i];
			}
		}
		if (by_power || !(W > 0))
			for (size_t i = 0; i < m; i++)
				v[i] = power ? power[mem[i]] : 0; /* all 0: uniform */
		rep[k] = mem[draw_member(&r, v, m, &weight[k])];
	}
	free(v);
	return 0;
}

/* ---- the baseline ---- */

int lm_importance_sample(const float *power, size_t n, size_t count, uint64_t seed,
			 uint32_t *idx, float *weight, size_t *nout)
{
	*nout = 0;
	if (count == 0)
		return 0;
	if (n == 0 || n >= UINT32_MAX || !idx || !weight)
		return -EINVAL;
	double *cdf = malloc(n * sizeof(*cdf));
	uint32_t *hits = calloc(n, sizeof(*hits));
	int ret = -ENOMEM;
	if (!cdf || !hits)
		goto out;
	double total = 0;
	for (size_t j = 0; j < n; j++) {
		double p = power ? power[j] : 1.0;
		if (!(p >= 0) || !isfinite(p)) {
			ret = -EINVAL;
			goto out;
		}
		total += p;
		cdf[j] = total;
	}
	int uniform = !(total > 0);
	lm_rng r;
	lm_rng_seed(&r, seed, STREAM_IMPORTANCE);
	for (size_t i = 0; i < count; i++) {
		size_t j;
		if (uniform) {
			j = lm_rng_below(&r, (uint32_t)n);
		} else {
			/* First j with cdf[j] > u: never a zero-power column. */
			double u = lm_rng_double(&r) * total;
			j = lm_cdf_find(cdf, n, u);
			while (j > 0 && power && power[j] == 0)
				j--; /* only if u rounded onto the top */
		}
		hits[j]++;
	}
	size_t o = 0;
	for (size_t j = 0; j < n; j++) {
		if (!hits[j])
			continue;
		double p = uniform ? 1.0 / n : power[j] / total;
		idx[o] = (uint32_t)j;
		weight[o] = (float)(hits[j] / (count * p));
		o++;
	}
	*nout = o;
	ret = 0;
out:
	free(cdf);
	free(hits);
	return ret;
}
