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
/* Rough shares of the clustering's time at which each phase starts, for
 * the poll's fraction (cluster.h): norms, sampling (alpha, then the
 * assignment, the longest part), splits, merges, moves. */
#define NORM_FRACTION 0.05
#define ASSIGN_FRACTION 0.10
#define SPLIT_FRACTION 0.45
#define MERGE_FRACTION 0.65
#define MOVE_FRACTION 0.80
#define MERGE_SPLIT_SHARE 4   /* phase 3: at most nclusters / 4 rounds */
#define MERGE_SPLIT_MAX 4096  /* phase 3 only up to this many clusters (G: 128 MB) */
#define LOCAL_NBRS 8          /* phase 4: candidate clusters of each cluster */
#define LOCAL_SWEEPS 8        /* phase 4: at most this many sweeps */
#define LOCAL_STOP 1000       /* phase 4: no further sweep after one that moved
			       * under 1 / LOCAL_STOP of the columns */
#define SAMPLE_BASIS 128     /* phase 1: dimensions of the centres' subspace */
#define SAMPLE_BASIS_ITERS 4 /* phase 1: subspace iterations for it */
#define SAMPLE_REFINE 4      /* phase 1: best centres scored again in full */
#define SAMPLE_SLACK 1e-4    /* phase 1: margin of the subspace's bound, per unit
			      * of |rho_j| |c| (the float products' rounding) */
#define SPLIT_POWER_ITERS 2             /* power iterations from the random direction
					 * towards the principal one (cluster.h) */

/* Rng streams, one per use, so that phases do not shift each other. */
enum { STREAM_CENTRES = 1, STREAM_SPLIT = 2, STREAM_IMPORTANCE = 3, STREAM_BASIS = 4,
       STREAM_REPS = 16 };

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
 * doubles of scratch and receives sum_C rho_j.  *Wout receives sum_C w_j.
 * With pn (the prior's private norms, cluster.h) norm[] must hold the
 * augmented norms sqrt(w_j^2 + pn_j^2) and the cost is cost'(C). */
static double cost_of(const float *reduced, size_t dim, const uint32_t *members, size_t m,
		      const double *norm, const double *pn, double *S, double *Wout)
{
	double W = 0, ss = 0, q = 0;
	memset(S, 0, dim * sizeof(*S));
	for (size_t i = 0; i < m; i++) {
		const float *x = reduced + (size_t)members[i] * dim;
		W += norm ? norm[members[i]] : col_norm(x, dim);
		if (pn)
			q += pn[members[i]] * pn[members[i]];
		add_df(S, x, dim);
	}
	for (size_t d = 0; d < dim; d++)
		ss += S[d] * S[d];
	if (Wout)
		*Wout = W;
	double c = W * W - ss - q;
	return c > 0 ? c : 0;
}

double lm_cluster_cost(const float *reduced, size_t dim, const uint32_t *members, size_t m)
{
	double *S = malloc((dim ? dim : 1) * sizeof(*S));
	if (!S)
		return -1;
	double c = cost_of(reduced, dim, members, m, NULL, NULL, S, NULL);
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
	free(c->prior);
	free(c->trace);
	*c = (struct lm_clustering)LM_CLUSTERING_INIT;
}

/* ---- parallel passes over all columns ---- */

struct pass {
	const float *reduced;
	size_t dim, n;
	double *norm;
	const double *anorm;  /* augmented norms, for alpha */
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
		double a = 0, scale = p->anorm[j] * p->W;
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

/* The caller's poll (cluster.h, lm_cluster_mrcs_poll), called from the
 * calling thread only, between parallel passes and inside the long
 * sequential loops, at most every POLL_EVERY seconds: the fraction it is
 * told is a rough share of the work done.  Once it asks to stop, every
 * later check says stop too. */
#define POLL_EVERY 0.02

struct poller {
	const struct lm_cluster_poll *p;
	double last;
	int stop;
};

/* Non-zero when the clustering should stop (-ECANCELED). */
static int poll_now(struct poller *pl, double fraction)
{
	if (!pl || !pl->p || !pl->p->fn)
		return 0;
	if (pl->stop)
		return 1;
	double now = lm_now();
	if (now - pl->last < POLL_EVERY)
		return 0;
	pl->last = now;
	if (pl->p->fn(pl->p->ud, fraction < 0 ? 0 : fraction > 1 ? 1 : fraction))
		pl->stop = 1;
	return pl->stop;
}

/* lm_parallel_for over [0, n) in chunks of at most `chunk` items, polling
 * between them at fractions f0 .. f1: a pass over the whole reduced matrix
 * (hundreds of ms at 300k VPLs) never keeps the poll waiting.  The same
 * items go to fn as in one call, so results do not change.  Returns 0, or
 * -ECANCELED (some chunks not run) when the poll asks to stop. */
struct offset_for {
	void (*fn)(void *, size_t, size_t);
	void *ctx;
	size_t off;
};

static void offset_pass(void *ctx, size_t b, size_t e)
{
	const struct offset_for *o = ctx;
	o->fn(o->ctx, o->off + b, o->off + e);
}

static int polled_for(size_t n, size_t chunk, int threads, void (*fn)(void *, size_t, size_t),
		      void *ctx, struct poller *pl, double f0, double f1)
{
	for (size_t b = 0; b < n; b += chunk) {
		if (poll_now(pl, f0 + (f1 - f0) * (double)b / n))
			return -ECANCELED;
		struct offset_for o = { fn, ctx, b };
		lm_parallel_for(n - b < chunk ? n - b : chunk, threads, offset_pass, &o);
	}
	return poll_now(pl, f1) ? -ECANCELED : 0;
}

/* Chunks for polled_for: columns, blocks of BLOCK_COLS columns, clusters
 * (a cluster pass touches every member column once). */
#define POLL_COLUMNS 16384
#define POLL_SEGS 128

struct splitter {
	const float *reduced;
	const double *norm;   /* w_j */
	const double *anorm;  /* sqrt(w_j^2 + pn_j^2) */
	const double *pn;     /* the prior */
	size_t dim;
	int threads;
	lm_rng rng;
	double *S, *SL;       /* dim each */
	float *dir;           /* dim */
	struct keyed *keys;   /* room for the largest segment */
	uint32_t *perm;
	size_t nmedian;
	struct poller *poll;  /* NULL: none */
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
		sp->keys[i].key = v / sp->anorm[j];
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

/* Turns sp->dir (a random start) towards the principal direction of the
 * segment's normalised columns y_j = rho_j / w'_j, weighted by w'_j, with
 * mean m = S / W: SPLIT_POWER_ITERS steps of
 *     v <- sum_j w'_j (y_j - m)(y_j - m) . v
 *        = sum_j rho_j (rho_j . v) / w'_j - S (S . v) / W,
 * normalised.  acc: dim doubles of scratch.  Keeps the direction where the
 * spread vanishes (all members parallel). */
static void principal_dir(struct splitter *sp, const uint32_t *mem, size_t m, double W,
			  double *acc)
{
	size_t dim = sp->dim;
	for (int it = 0; it < SPLIT_POWER_ITERS; it++) {
		double sv = 0, q = 0;
		for (size_t d = 0; d < dim; d++)
			sv += sp->S[d] * sp->dir[d];
		memset(acc, 0, dim * sizeof(*acc));
		for (size_t i = 0; i < m; i++) {
			const float *x = sp->reduced + (size_t)mem[i] * dim;
			double t = dot_ff(x, sp->dir, dim) / sp->anorm[mem[i]];
			for (size_t d = 0; d < dim; d++)
				acc[d] += t * x[d];
		}
		for (size_t d = 0; d < dim; d++) {
			acc[d] -= sp->S[d] * sv / W;
			q += acc[d] * acc[d];
		}
		if (!(q > 0) || !isfinite(q))
			return;
		q = 1 / sqrt(q);
		for (size_t d = 0; d < dim; d++)
			sp->dir[d] = (float)(acc[d] * q);
	}
}

/* Splits segment *s (count >= 2) in place into *s (left) and *right, with
 * their costs. */
static void split_seg(struct splitter *sp, struct seg *s, struct seg *right)
{
	size_t m = s->count, dim = sp->dim;
	uint32_t *mem = sp->perm + s->start;
	double W = 0, Ssq = 0, Q = 0;
	cost_of(sp->reduced, dim, mem, m, sp->anorm, sp->pn, sp->S, &W);
	for (size_t d = 0; d < dim; d++)
		Ssq += sp->S[d] * sp->S[d];
	for (size_t i = 0; i < m; i++)
		Q += sp->pn[mem[i]] * sp->pn[mem[i]];

	gaussian_dir(&sp->rng, sp->dir, dim);
	if (W > 0)
		principal_dir(sp, mem, m, W, sp->SL);
	struct proj pj = { sp, mem };
	if (m * dim > SPLIT_PAR_WORK)
		lm_parallel_for(m, sp->threads, pass_project, &pj);
	else
		pass_project(&pj, 0, m);
	qsort(sp->keys, m, sizeof(*sp->keys), cmp_keyed);

	/* The sweep: left = the first t sorted members. */
	double WL = 0, SLsq = 0, SSL = 0, QL = 0, best = INFINITY;
	size_t bt = 0;
	memset(sp->SL, 0, dim * sizeof(*sp->SL));
	for (size_t t = 0; t + 1 < m; t++) {
		uint32_t j = sp->keys[t].idx;
		double a = 0, b = 0, w = sp->norm[j];
		sweep_step(sp->SL, sp->S, sp->reduced + (size_t)j * dim, dim, &a, &b);
		SLsq += 2 * a + w * w;
		SSL += b;
		WL += sp->anorm[j];
		QL += sp->pn[j] * sp->pn[j];
		double WR = W - WL;
		double cl = WL * WL - SLsq - QL, cr = WR * WR - (Ssq - 2 * SSL + SLsq) - (Q - QL);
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
	s->cost = cost_of(sp->reduced, dim, mem, bt, sp->anorm, sp->pn, sp->S, NULL);
	right->cost = cost_of(sp->reduced, dim, mem + bt, m - bt, sp->anorm, sp->pn, sp->S, NULL);
}

/* cost' of a segment of zero-norm columns: (sum pn)^2 - sum pn^2. */
static double zero_cost(const uint32_t *mem, size_t m, const double *pn)
{
	double a = 0, q = 0;
	for (size_t i = 0; i < m; i++) {
		a += pn[mem[i]];
		q += pn[mem[i]] * pn[mem[i]];
	}
	double c = a * a - q;
	return c > 0 ? c : 0;
}

/* Splits a segment of zero-norm columns (count >= 2, in order of
 * decreasing power) into two contiguous strata at the position of least
 * cost'(left) + cost'(right); at the median of the count where the prior
 * is 0 throughout. */
static void split_zero_seg(struct splitter *sp, struct seg *s, struct seg *right)
{
	size_t m = s->count, bt = 0;
	uint32_t *mem = sp->perm + s->start;
	double A = 0, Q = 0, AL = 0, QL = 0, best = INFINITY;
	for (size_t i = 0; i < m; i++) {
		A += sp->pn[mem[i]];
		Q += sp->pn[mem[i]] * sp->pn[mem[i]];
	}
	for (size_t t = 0; t + 1 < m; t++) {
		double x = sp->pn[mem[t]];
		AL += x;
		QL += x * x;
		double AR = A - AL, c = (AL * AL - QL) + (AR * AR - (Q - QL));
		if (c < best) {
			best = c;
			bt = t + 1;
		}
	}
	if (!(s->cost - best > 1e-9 * s->cost) || bt == 0) {
		bt = m / 2;
		sp->nmedian++;
	}
	*right = (struct seg){ .start = s->start + (uint32_t)bt, .count = (uint32_t)(m - bt),
			       .by_power = 1 };
	s->count = (uint32_t)bt;
	s->cost = zero_cost(mem, bt, sp->pn);
	right->cost = zero_cost(mem + bt, m - bt, sp->pn);
}

/* ---- phase 3: merge and split ---- */

/* Moves segment b's members to right after segment a's in perm, shifting
 * what lies between (whose segments' starts follow), so that a and b are
 * one contiguous range, segs[a]; segs[b] is left stale for the caller.
 * tmp: room for b's members. */
static void seg_join(uint32_t *perm, struct seg *segs, size_t nseg, size_t a, size_t b,
		     uint32_t *tmp)
{
	struct seg A = segs[a], B = segs[b];
	memcpy(tmp, perm + B.start, B.count * sizeof(*tmp));
	if (B.start > A.start) { /* [end of a, b) moves right by |b| */
		uint32_t e = A.start + A.count;
		memmove(perm + e + B.count, perm + e, (B.start - e) * sizeof(*perm));
		memcpy(perm + e, tmp, B.count * sizeof(*tmp));
		for (size_t s = 0; s < nseg; s++)
			if (s != a && s != b && segs[s].start >= e && segs[s].start < B.start)
				segs[s].start += B.count;
	} else { /* [end of b, a) moves left by |b|, b goes just before a */
		uint32_t e = B.start + B.count;
		memmove(perm + B.start, perm + e, (A.start - e) * sizeof(*perm));
		for (size_t s = 0; s < nseg; s++)
			if (s != a && s != b && segs[s].start >= e && segs[s].start < A.start)
				segs[s].start -= B.count;
		segs[a].start -= B.count;
		memcpy(perm + segs[a].start, tmp, B.count * sizeof(*tmp));
	}
	segs[a].count += B.count;
}

/* S_s = sum rho_j and W'_s = sum w'_j over segment s. */
static void seg_sums(const struct splitter *sp, const struct seg *s, double *S, double *W)
{
	memset(S, 0, sp->dim * sizeof(*S));
	*W = 0;
	for (uint32_t i = 0; i < s->count; i++) {
		uint32_t j = sp->perm[s->start + i];
		add_df(S, sp->reduced + (size_t)j * sp->dim, sp->dim);
		*W += sp->anorm[j];
	}
}

struct sums_pass {
	const struct splitter *sp;
	const struct seg *segs;
	double *S, *W;
};

static void pass_seg_sums(void *ctx, size_t s0, size_t s1)
{
	const struct sums_pass *p = ctx;
	for (size_t s = s0; s < s1; s++)
		seg_sums(p->sp, &p->segs[s], p->S + s * p->sp->dim, &p->W[s]);
}

/* Phase 3 (cluster.h): while the cheapest merge of two non-zero clusters
 * costs less than the split of the costliest gains, do both.  G holds
 * S_a . S_b for every pair, kept up to date for the three clusters each
 * round changes.  Appends the total cost' to c->trace after each round.
 * 0 or -ENOMEM. */
static int merge_split(struct splitter *sp, struct seg *segs, size_t nseg,
		       struct lm_clustering *c, double *total)
{
	size_t dim = sp->dim, rounds = nseg / MERGE_SPLIT_SHARE, room = 0;
	if (nseg < 3 || nseg > MERGE_SPLIT_MAX || rounds == 0)
		return 0;
	/* Merged clusters outgrow phase 2's largest: the split's keys and the
	 * join's scratch get room for all non-zero columns. */
	for (size_t s = 0; s < nseg; s++)
		room += segs[s].by_power ? 0 : segs[s].count;
	if (room < 3)
		return 0;
	double *S = malloc(nseg * dim * sizeof(*S)), *W = malloc(nseg * sizeof(*W));
	double *G = malloc(nseg * nseg * sizeof(*G));
	uint32_t *tmp = malloc(room * sizeof(*tmp));
	struct keyed *keys = realloc(sp->keys, room * sizeof(*keys));
	int ret = -ENOMEM;
	if (keys)
		sp->keys = keys;
	if (!S || !W || !G || !tmp || !keys)
		goto out;
	struct sums_pass ps = { sp, segs, S, W };
	if (polled_for(nseg, POLL_SEGS, sp->threads, pass_seg_sums, &ps, sp->poll,
		       MERGE_FRACTION, MERGE_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
	/* G = S S^T by blocks of rows, polling between them (one product of
	 * 2000 clusters x 642 values took 1.8 s on a busy machine). */
	for (size_t r0 = 0; r0 < nseg; r0 += POLL_SEGS) {
		size_t m = nseg - r0 < POLL_SEGS ? nseg - r0 : POLL_SEGS;
		if (poll_now(sp->poll, MERGE_FRACTION)) {
			ret = -ECANCELED;
			goto out;
		}
		cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)nseg, (int)dim, 1.0,
			    S + r0 * dim, (int)dim, S, (int)dim, 0.0, G + r0 * nseg, (int)nseg);
	}
	for (size_t r = 0; r < rounds; r++) {
		if (poll_now(sp->poll, MERGE_FRACTION + (MOVE_FRACTION - MERGE_FRACTION) * r / rounds)) {
			ret = -ECANCELED;
			goto out;
		}
		size_t s = nseg; /* the costliest splittable cluster */
		for (size_t t = 0; t < nseg; t++)
			if (!segs[t].by_power && segs[t].count >= 2 &&
			    (s == nseg || seg_before(&segs[t], &segs[s])))
				s = t;
		if (s == nseg)
			break;
		double best = INFINITY; /* the cheapest merge without s */
		size_t ma = 0, mb = 0;
		for (size_t a = 0; a < nseg; a++) {
			if (a == s || segs[a].by_power)
				continue;
			for (size_t b = a + 1; b < nseg; b++) {
				if (b == s || segs[b].by_power)
					continue;
				double d = 2 * (W[a] * W[b] - G[a * nseg + b]);
				if (d < best) {
					best = d;
					ma = a;
					mb = b;
				}
			}
		}
		struct seg whole = segs[s], right;
		split_seg(sp, &segs[s], &right);
		double gain = whole.cost - segs[s].cost - right.cost;
		/* A net gain below the rounding of the total is none. */
		if (!(gain - best > 1e-9 * *total)) {
			segs[s] = whole; /* the same members, reordered */
			break;
		}
		double merged = segs[ma].cost + segs[mb].cost + best;
		uint32_t off = right.start - whole.start;
		seg_join(sp->perm, segs, nseg, ma, mb, tmp);
		segs[ma].cost = merged > 0 ? merged : 0;
		right.start = segs[s].start + off; /* s may have moved */
		segs[mb] = right;
		*total += best - gain;
		c->trace[c->ntrace++] = *total;
		c->nmerged++;
		size_t ch[3] = { ma, mb, s };
		for (int k = 0; k < 3; k++)
			seg_sums(sp, &segs[ch[k]], S + ch[k] * dim, &W[ch[k]]);
		for (int k = 0; k < 3; k++) {
			double *row = G + ch[k] * nseg;
			cblas_dgemv(CblasRowMajor, CblasNoTrans, (int)nseg, (int)dim, 1.0, S, (int)dim,
				    S + ch[k] * dim, 1, 0.0, row, 1);
			for (size_t t = 0; t < nseg; t++)
				G[t * nseg + ch[k]] = row[t];
		}
	}
	ret = 0;
out:
	free(S);
	free(W);
	free(G);
	free(tmp);
	return ret;
}

/* ---- phase 4: single-column moves ---- */

/* Moving column j (rho_j = x, w'_j, pn_j) from cluster A to B changes cost'
 * by 2 (f_B - a_A), with f_C = w'_j W'_C - S_C . x and a_A the same for A
 * without j: w'_j W'_A - S_A . x - pn_j^2. */

#define LOCAL_CAND (LOCAL_NBRS + 1) /* a column's own cluster and its candidates */

typedef float v4sf __attribute__((vector_size(16)));

/* out[k] = rows[k] . x in float, x loaded once for all LOCAL_CAND rows. */
static void cand_dots(const float *const rows[LOCAL_CAND], const float *x, size_t n,
		      const float *next, float out[LOCAL_CAND])
{
	v4sf acc[LOCAL_CAND] = { 0 };
	size_t i = 0;
	for (; i + 4 <= n; i += 4) {
		v4sf xv;
		if ((i & 15) == 0)
			__builtin_prefetch(next + i);
		memcpy(&xv, x + i, sizeof(xv));
#pragma GCC unroll 16
		for (int k = 0; k < LOCAL_CAND; k++) {
			v4sf r;
			memcpy(&r, rows[k] + i, sizeof(r));
			acc[k] += r * xv;
		}
	}
	for (int k = 0; k < LOCAL_CAND; k++) {
		float t = (acc[k][0] + acc[k][1]) + (acc[k][2] + acc[k][3]);
		for (size_t d = i; d < n; d++)
			t += rows[k][d] * x[d];
		out[k] = t;
	}
}

/* Candidates of cluster a: the LOCAL_NBRS clusters c with the smallest
 * W'_c - S_c . S_a / |S_a| (f_c of a column along a's centroid, per w'),
 * padded with a itself where there are fewer. */
static void cluster_neighbours(const float *G, const double *W, size_t ne, uint32_t *nbr,
			       struct keyed *tmp)
{
	size_t L = ne - 1 < LOCAL_NBRS ? ne - 1 : LOCAL_NBRS;
	for (size_t a = 0; a < ne; a++) {
		double inv = G[a * ne + a] > 0 ? 1.0 / sqrt(G[a * ne + a]) : 0;
		for (size_t c = 0; c < ne; c++) {
			/* G holds the upper triangle (ssyrk). */
			double g = c >= a ? G[a * ne + c] : G[c * ne + a];
			tmp[c] = (struct keyed){ c == a ? INFINITY : W[c] - g * inv, (uint32_t)c };
		}
		select_smallest(tmp, ne, L);
		for (size_t k = 0; k < LOCAL_NBRS; k++)
			nbr[a * LOCAL_NBRS + k] = k < L ? tmp[k].idx : (uint32_t)a;
	}
}

/* Phase 4 (cluster.h): sweeps of single-column moves between the non-zero
 * clusters, in perm order.  Each column goes to the candidate of its cluster
 * that lowers cost' most, found in float against a float copy of the sums
 * and checked in double against the sums themselves, so cost' never rises.
 * The non-zero clusters must tile perm[0, nn); the result does too, each
 * cluster's members in column order.  Appends the total cost' to c->trace
 * after each sweep; the segments' cost fields are left stale (the caller
 * recomputes the costs it reports).  0 or -ENOMEM. */
static int local_moves(struct splitter *sp, struct seg *segs, size_t nseg, size_t n,
		       struct lm_clustering *c, double *total)
{
	size_t dim = sp->dim, ne = 0, nn = 0;
	for (size_t s = 0; s < nseg; s++)
		if (!segs[s].by_power) {
			ne++;
			nn += segs[s].count;
		}
	for (size_t s = 0; s < nseg; s++)
		if (!segs[s].by_power && segs[s].start + segs[s].count > nn)
			return 0; /* not a tiling of [0, nn) */
	if (ne < 2 || ne > MERGE_SPLIT_MAX || dim == 0)
		return 0;
	int ret = -ENOMEM;
	uint32_t *sid = malloc(ne * sizeof(*sid)), *label = malloc(n * sizeof(*label));
	uint32_t *count = malloc(ne * sizeof(*count)), *nbr = malloc(ne * LOCAL_NBRS * sizeof(*nbr));
	double *S = malloc(ne * dim * sizeof(*S)), *W = malloc(ne * sizeof(*W));
	float *G = malloc(ne * ne * sizeof(*G)), *Sf = malloc(ne * dim * sizeof(*Sf));
	struct keyed *tmp = malloc(ne * sizeof(*tmp));
	struct seg *es = malloc(ne * sizeof(*es));
	if (!sid || !label || !count || !nbr || !S || !W || !G || !Sf || !tmp || !es)
		goto out;
	for (size_t j = 0; j < n; j++)
		label[j] = UINT32_MAX;
	for (size_t s = 0, e = 0; s < nseg; s++) {
		if (segs[s].by_power)
			continue;
		sid[e] = (uint32_t)s;
		es[e] = segs[s];
		count[e] = segs[s].count;
		for (uint32_t i = 0; i < segs[s].count; i++)
			label[sp->perm[segs[s].start + i]] = (uint32_t)e;
		e++;
	}
	struct sums_pass ps = { sp, es, S, W };
	if (polled_for(ne, POLL_SEGS, sp->threads, pass_seg_sums, &ps, sp->poll, MOVE_FRACTION,
		       MOVE_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
	size_t moved_total = 0;
	for (int sweep = 0; sweep < LOCAL_SWEEPS; sweep++) {
		double fs = MOVE_FRACTION + (1 - MOVE_FRACTION) * sweep / LOCAL_SWEEPS;
		for (size_t i = 0; i < ne * dim; i++)
			Sf[i] = (float)S[i];
		if (poll_now(sp->poll, fs)) {
			ret = -ECANCELED;
			goto out;
		}
		cblas_ssyrk(CblasRowMajor, CblasUpper, CblasNoTrans, (int)ne, (int)dim, 1.0f, Sf,
			    (int)dim, 0.0f, G, (int)ne);
		if (poll_now(sp->poll, fs)) {
			ret = -ECANCELED;
			goto out;
		}
		cluster_neighbours(G, W, ne, nbr, tmp);
		size_t moved = 0;
		for (size_t i = 0; i < nn; i++) {
			if ((i & 255) == 0 &&
			    poll_now(sp->poll, MOVE_FRACTION + (1 - MOVE_FRACTION) *
						  (sweep + (double)i / nn) / LOCAL_SWEEPS)) {
				ret = -ECANCELED;
				goto out;
			}
			size_t j = sp->perm[i];
			uint32_t A = label[j];
			if (count[A] < 2)
				continue;
			const float *x = sp->reduced + j * dim, *rows[LOCAL_CAND];
			float dots[LOCAL_CAND];
			rows[0] = Sf + (size_t)A * dim;
			for (int k = 0; k < LOCAL_NBRS; k++)
				rows[k + 1] = Sf + (size_t)nbr[(size_t)A * LOCAL_NBRS + k] * dim;
			size_t next = sp->perm[i + 1 < nn ? i + 1 : i];
			cand_dots(rows, x, dim, sp->reduced + next * dim, dots);
			double w = sp->anorm[j], pn = sp->pn[j], tol = 1e-9 * w * W[A];
			double best = w * W[A] - dots[0] - pn * pn - tol;
			uint32_t B = UINT32_MAX;
			for (int k = 0; k < LOCAL_NBRS; k++) {
				uint32_t b = nbr[(size_t)A * LOCAL_NBRS + k];
				double f = w * W[b] - dots[k + 1];
				if (b != A && f < best) {
					best = f;
					B = b;
				}
			}
			if (B == UINT32_MAX)
				continue;
			double *SA = S + (size_t)A * dim, *SB = S + (size_t)B * dim;
			double aA = w * W[A] - dot_df(SA, x, dim) - pn * pn;
			double fB = w * W[B] - dot_df(SB, x, dim);
			if (!(aA - fB > tol))
				continue;
			float *FA = Sf + (size_t)A * dim, *FB = Sf + (size_t)B * dim;
			for (size_t d = 0; d < dim; d++) {
				SA[d] -= x[d];
				SB[d] += x[d];
				FA[d] = (float)SA[d];
				FB[d] = (float)SB[d];
			}
			W[A] -= w;
			W[B] += w;
			count[A]--;
			count[B]++;
			label[j] = B;
			*total += 2 * (fB - aA);
			moved++;
		}
		c->trace[c->ntrace++] = *total;
		c->nsweeps++;
		moved_total += moved;
		if (moved * LOCAL_STOP < nn)
			break;
	}
	c->nmoved = moved_total;
	if (moved_total > 0) {
		/* The new tiling: clusters in their old order, members in column order. */
		uint32_t start = 0;
		for (size_t e = 0; e < ne; e++) {
			uint32_t m = count[e];
			count[e] = start;
			segs[sid[e]].start = start;
			segs[sid[e]].count = m;
			start += m;
		}
		for (size_t j = 0; j < n; j++)
			if (label[j] != UINT32_MAX)
				sp->perm[count[label[j]]++] = (uint32_t)j;
	}
	ret = 0;
out:
	free(sid);
	free(label);
	free(count);
	free(nbr);
	free(S);
	free(W);
	free(G);
	free(Sf);
	free(tmp);
	free(es);
	return ret;
}

/* ---- the clustering ---- */

struct seg_costs {
	const float *reduced;
	const double *norm, *pn;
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
					  p->segs[s].count, p->norm, p->pn, S, NULL);
	free(S);
}

/* ---- phase 1's scores in a subspace ---- */

/* Q (q x dim, orthonormal rows) spanning about the top q right singular
 * vectors of the k centres C (k x dim): SAMPLE_BASIS_ITERS steps of
 * subspace iteration Q <- orth(C^T C Q^T)^T from a Gaussian start, each
 * orthonormalised by modified Gram-Schmidt in double.  Z: k x q floats of
 * scratch; on return it holds C Q^T, the centres in the basis.  Returns 0
 * or -ENOMEM. */
static int centre_basis(const float *C, size_t k, size_t dim, size_t q, lm_rng *r, float *Q,
			float *Z, struct poller *poll)
{
	double *Y = malloc(q * dim * sizeof(*Y));
	if (!Y)
		return -ENOMEM;
	for (size_t i = 0; i < q; i++)
		gaussian_dir(r, Q + i * dim, dim);
	for (int it = 0; it < SAMPLE_BASIS_ITERS; it++) {
		if (poll_now(poll, ASSIGN_FRACTION)) {
			free(Y);
			return -ECANCELED;
		}
		cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)k, (int)q, (int)dim, 1.0f,
			    C, (int)dim, Q, (int)dim, 0.0f, Z, (int)q);
		cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, (int)q, (int)dim, (int)k, 1.0f,
			    Z, (int)q, C, (int)dim, 0.0f, Q, (int)dim);
		for (size_t i = 0; i < q; i++) {
			double *y = Y + i * dim;
			for (size_t d = 0; d < dim; d++)
				y[d] = Q[i * dim + d];
			for (size_t l = 0; l < i; l++) {
				const double *b = Y + l * dim;
				double t = 0;
				for (size_t d = 0; d < dim; d++)
					t += y[d] * b[d];
				for (size_t d = 0; d < dim; d++)
					y[d] -= t * b[d];
			}
			double nn = 0;
			for (size_t d = 0; d < dim; d++)
				nn += y[d] * y[d];
			/* A direction the centres lack (rank below q) stays zero. */
			double inv = nn > 1e-24 ? 1.0 / sqrt(nn) : 0.0;
			for (size_t d = 0; d < dim; d++) {
				y[d] *= inv;
				Q[i * dim + d] = (float)y[d];
			}
		}
	}
	cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)k, (int)q, (int)dim, 1.0f, C,
		    (int)dim, Q, (int)dim, 0.0f, Z, (int)q);
	free(Y);
	return 0;
}

/* pass_argmax on scores from the subspace, made exact: with Q the basis,
 * rho . c = (Q rho) . (Q c) + rho_perp . c_perp, and the second term is at
 * most |rho_perp| |c_perp| (both known: |rho_perp|^2 = |rho|^2 - |Q rho|^2).
 * The SAMPLE_REFINE best centres by subspace score are scored in full;
 * then every other centre whose subspace score plus that bound (and a
 * margin for the float products) still beats the best so far is too.  So
 * the label is the exact argmax up to rounding, at the price of a few
 * full products where the subspace holds the columns (low rank) and of
 * more where it does not. */
struct refine {
	const float *score;   /* rows x k, in the subspace */
	const float *proj;    /* rows x q: the columns in the basis */
	const float *reduced, *centres;
	const float *cperp;   /* k: |c_perp| */
	const float *cnorm;   /* k: |c| */
	const double *norm;
	size_t k, q, dim, j0;
	uint32_t *label;
};

static void pass_argmax_refine(void *ctx, size_t r0, size_t r1)
{
	struct refine *a = ctx;
	for (size_t r = r0; r < r1; r++) {
		size_t j = a->j0 + r;
		if (!(a->norm[j] > 0))
			continue;
		const float *s = a->score + r * a->k;
		uint32_t top[SAMPLE_REFINE] = { 0 };
		size_t nt = 0;
		for (size_t c = 0; c < a->k; c++) {
			if (nt == SAMPLE_REFINE && !(s[c] > s[top[nt - 1]]))
				continue;
			size_t i = nt < SAMPLE_REFINE ? nt++ : nt - 1;
			for (; i > 0 && s[c] > s[top[i - 1]]; i--)
				top[i] = top[i - 1];
			top[i] = (uint32_t)c;
		}
		const float *x = a->reduced + j * a->dim;
		size_t best = top[0];
		float bs = dot_ff(x, a->centres + (size_t)top[0] * a->dim, a->dim);
		for (size_t i = 1; i < nt; i++) {
			float v = dot_ff(x, a->centres + (size_t)top[i] * a->dim, a->dim);
			if (v > bs || (v == bs && top[i] < best)) {
				bs = v;
				best = top[i];
			}
		}
		double w = a->norm[j], pp = dot_ff(a->proj + r * a->q, a->proj + r * a->q, a->q);
		float xperp = (float)sqrt(fmax(0.0, w * w - pp)), slack = (float)(SAMPLE_SLACK * w);
		for (size_t c = 0; c < a->k; c++) {
			if (!(s[c] + xperp * a->cperp[c] + slack * a->cnorm[c] >= bs))
				continue;
			int done = 0;
			for (size_t i = 0; i < nt; i++)
				done |= top[i] == c;
			if (done)
				continue;
			float v = dot_ff(x, a->centres + c * a->dim, a->dim);
			if (v > bs || (v == bs && c < best)) {
				bs = v;
				best = c;
			}
		}
		a->label[j] = (uint32_t)best;
	}
}

/* label[j] = argmax_c rho_j . centres_c (ties: the lower c) for every j
 * with norm[j] > 0 (the others are left alone): one dense product
 * (n x dim)(dim x k) by cblas_sgemm in blocks whose score buffer stays
 * under SCORE_FLOATS (with unit centres, the argmax of x_j . c too).  With
 * k >= 2 q and dim >= 2 q (q = SAMPLE_BASIS) it scores in the centres' top
 * q-dimensional subspace instead (centre_basis: n x dim x q + n x q x k
 * instead of n x dim x k), then in full the centres that could still win
 * (pass_argmax_refine).  Returns 0 or -ENOMEM. */
static int assign_centres(const float *reduced, size_t n, size_t dim, const float *centres,
			  size_t k, const double *norm, int threads, uint64_t seed, uint32_t *label,
			  struct poller *poll)
{
	/* At most 1024 columns a block: the poll comes between blocks, and a
	 * block of 3000 columns x 1333 centres took 0.3 s on a busy machine. */
	size_t rows = SCORE_FLOATS / k;
	rows = rows < 16 ? 16 : rows > 1024 ? 1024 : rows;
	size_t q = SAMPLE_BASIS;
	int sub = k >= 2 * q && dim >= 2 * q, rc = -ENOMEM;
	float *score = malloc(rows * k * sizeof(*score)), *basis = NULL, *cq = NULL, *proj = NULL;
	float *cperp = NULL;
	if (!score)
		goto out;
	if (sub) {
		lm_rng r;
		lm_rng_seed(&r, seed, STREAM_BASIS);
		basis = malloc(q * dim * sizeof(*basis));
		cq = malloc(k * q * sizeof(*cq));
		proj = malloc(rows * q * sizeof(*proj));
		cperp = malloc(2 * k * sizeof(*cperp)); /* |c_perp|, then |c| */
		if (!basis || !cq || !proj || !cperp ||
		    (rc = centre_basis(centres, k, dim, q, &r, basis, cq, poll)) != 0) {
			rc = rc == -ECANCELED ? rc : -ENOMEM;
			goto out;
		}
		for (size_t c = 0; c < k; c++) {
			double cc = dot_ff(centres + c * dim, centres + c * dim, dim);
			double pc = dot_ff(cq + c * q, cq + c * q, q);
			cperp[c] = (float)sqrt(fmax(0.0, cc - pc));
			cperp[k + c] = (float)sqrt(cc);
		}
	}
	for (size_t j0 = 0; j0 < n; j0 += rows) {
		size_t m = n - j0 < rows ? n - j0 : rows;
		if (poll_now(poll, ASSIGN_FRACTION +
					   (SPLIT_FRACTION - ASSIGN_FRACTION) * (double)j0 / n)) {
			rc = -ECANCELED;
			goto out;
		}
		if (!sub) {
			cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)k, (int)dim,
				    1.0f, reduced + j0 * dim, (int)dim, centres, (int)dim, 0.0f,
				    score, (int)k);
			struct assign a = { score, norm, k, j0, label };
			lm_parallel_for(m, threads, pass_argmax, &a);
			continue;
		}
		cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)q, (int)dim, 1.0f,
			    reduced + j0 * dim, (int)dim, basis, (int)dim, 0.0f, proj, (int)q);
		cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)k, (int)q, 1.0f,
			    proj, (int)q, cq, (int)q, 0.0f, score, (int)k);
		struct refine a = { score, proj, reduced, centres, cperp, cperp + k, norm, k, q, dim, j0,
				    label };
		lm_parallel_for(m, threads, pass_argmax_refine, &a);
	}
	rc = 0;
out:
	free(score);
	free(basis);
	free(cq);
	free(proj);
	free(cperp);
	return rc;
}

int lm_cluster_assign(const float *reduced, size_t n, size_t dim, const float *centres, size_t k,
		      int threads, uint32_t *label)
{
	if (!k || !centres || (n && (!label || !reduced)) || k > UINT32_MAX || dim > INT_MAX ||
	    n >= ((size_t)1 << 32))
		return -EINVAL;
	double *norm = malloc((n ? n : 1) * sizeof(*norm));
	if (!norm)
		return -ENOMEM;
	for (size_t j = 0; j < n; j++) {
		norm[j] = col_norm(reduced + j * dim, dim);
		label[j] = 0;
	}
	int rc = n ? assign_centres(reduced, n, dim, centres, k, norm, threads, 0, label, NULL) : 0;
	free(norm);
	return rc;
}

/* Phase 1 for the non-zero columns: fills the start of perm and segs with
 * ks centres' clusters, returns the number of segments or a negative errno.
 * S, W: the sums of all columns and norms. */
static long sample_phase(const float *reduced, size_t n, size_t dim, size_t ks,
			 const double *S, double W, uint64_t seed, int threads, double *norm,
			 const double *anorm, const double *pn, uint32_t *perm, struct seg *segs,
			 struct poller *poll, char *err, size_t errlen)
{
	double *alpha = malloc(n * sizeof(*alpha));
	struct keyed *keys = malloc(n * sizeof(*keys));
	uint32_t *label = calloc(n, sizeof(*label));
	uint32_t *count = NULL;
	float *centres = NULL;
	long ret = -ENOMEM, nseg = 0;
	if (!alpha || !keys || !label) {
		lm_seterr(err, errlen, "cluster: out of memory (n=%zu)", n);
		goto out;
	}

	/* alpha_j = w'_j W' - rho_j . S = sum_k cost'({j, k}) / 2 (W' = sum w'). */
	struct pass p = { .reduced = reduced, .dim = dim, .n = n, .norm = norm, .anorm = anorm,
			  .S = S, .W = W, .alpha = alpha };
	if (polled_for(n, POLL_COLUMNS, threads, pass_alpha, &p, poll, NORM_FRACTION,
		       ASSIGN_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}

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
		if (!centres) {
			lm_seterr(err, errlen, "cluster: out of memory (%zu centres)", k);
			goto out;
		}
		for (size_t c = 0; c < k; c++) {
			const float *x = reduced + (size_t)keys[c].idx * dim;
			double inv = 1.0 / anorm[keys[c].idx];
			for (size_t d = 0; d < dim; d++)
				centres[c * dim + d] = (float)(x[d] * inv);
		}
		int rc = assign_centres(reduced, n, dim, centres, k, norm, threads, seed, label,
					poll);
		if (rc == -ECANCELED) {
			ret = rc;
			goto out;
		}
		if (rc != 0) {
			lm_seterr(err, errlen, "cluster: out of memory (%zu centres)", k);
			goto out;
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
	struct seg_costs sc = { reduced, anorm, pn, dim, perm, segs };
	if (polled_for((size_t)nseg, POLL_SEGS, threads, pass_seg_costs, &sc, poll, SPLIT_FRACTION,
		       SPLIT_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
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
	return ret;
}

/* Whether a (n values, NULL: none) is finite and >= 0; else err names the
 * first bad value as name[j]. */
static int finite_nonneg(const float *a, size_t n, const char *name, char *err, size_t errlen)
{
	for (size_t j = 0; a && j < n; j++)
		if (!(a[j] >= 0) || !isfinite(a[j])) {
			lm_seterr(err, errlen, "cluster: %s[%zu] = %g is not a finite value >= 0", name, j,
				  (double)a[j]);
			return 0;
		}
	return 1;
}

int lm_cluster_mrcs(const float *reduced, size_t n, size_t dim, size_t nclusters,
		    const float *power, uint64_t seed, int threads,
		    struct lm_clustering *out, char *err, size_t errlen)
{
	return lm_cluster_mrcs_local(reduced, n, dim, nclusters, power, NULL, seed, threads, out,
				     err, errlen);
}

int lm_cluster_mrcs_local(const float *reduced, size_t n, size_t dim, size_t nclusters,
			  const float *power, const float *local, uint64_t seed, int threads,
			  struct lm_clustering *out, char *err, size_t errlen)
{
	return lm_cluster_mrcs_poll(reduced, n, dim, nclusters, power, local, seed, threads, NULL,
				    out, err, errlen);
}

int lm_cluster_mrcs_poll(const float *reduced, size_t n, size_t dim, size_t nclusters,
			 const float *power, const float *local, uint64_t seed, int threads,
			 const struct lm_cluster_poll *poll, struct lm_clustering *out, char *err,
			 size_t errlen)
{
	struct poller pl = { .p = poll, .last = -INFINITY };
	struct lm_clustering c = LM_CLUSTERING_INIT;
	struct seg *segs = NULL;
	struct heap hp = { 0 };
	struct splitter sp = { 0 };
	double *S = NULL, *anorm = NULL;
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
	if (!finite_nonneg(power, n, "power", err, errlen) ||
	    !finite_nonneg(local, n, "local", err, errlen))
		return -EINVAL;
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
	if (polled_for(nblocks, POLL_COLUMNS / BLOCK_COLS ? POLL_COLUMNS / BLOCK_COLS : 1, threads,
		       pass_norms, &p, &pl, 0, NORM_FRACTION)) {
		free(partial);
		ret = -ECANCELED;
		goto out;
	}
	for (size_t b = 0; b < nblocks; b++)
		for (size_t d = 0; d < dim; d++)
			S[d] += partial[b * dim + d];
	free(partial);
	if (poll_now(&pl, NORM_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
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

	/* The prior (cluster.h): pn_j = sqrt((beta P_j)^2 + local_j^2),
	 * beta = gamma W / sum P, and the augmented norms
	 * w'_j = sqrt(w_j^2 + pn_j^2). */
	c.prior = malloc(n * sizeof(*c.prior));
	anorm = malloc(n * sizeof(*anorm));
	if (!c.prior || !anorm)
		goto out;
	double ptot = 0, Wa = 0;
	for (size_t j = 0; j < n; j++)
		ptot += power ? power[j] : 1.0;
	double beta = !(ptot > 0) ? 0 : W > 0 ? LM_CLUSTER_PRIOR * W / ptot : 1.0 / ptot;
	for (size_t j = 0; j < n; j++) {
		double pl = beta * (power ? power[j] : 1.0), lo = local ? local[j] : 0.0;
		c.prior[j] = sqrt(pl * pl + lo * lo);
		anorm[j] = sqrt(c.norm[j] * c.norm[j] + c.prior[j] * c.prior[j]);
		if (c.norm[j] > 0)
			Wa += anorm[j];
	}

	/* The budget: the sampling phase gets about two thirds of an estimate of
	 * the non-zero columns' share kn (the rest is decided by cost'). */
	size_t kn, nseg = 0;
	int all_by_power = 0;
	if (k == n || nz == 0) {
		kn = k;
	} else if (nn == 0) {
		kn = 0;
	} else if (k == 1) {
		kn = 0;
		all_by_power = 1;
	} else {
		/* The zero columns' share of the power, at least 1, at most half. */
		double pz = 0;
		for (size_t j = 0; j < n; j++)
			pz += c.norm[j] > 0 ? 0 : power ? power[j] : 1.0;
		size_t kz = ptot > 0 ? (size_t)llround((double)k * pz / ptot) : 1;
		kz = kz < 1 ? 1 : kz > k / 2 ? k / 2 : kz;
		kn = k - kz;
	}

	if (all_by_power) {
		for (size_t j = 0; j < n; j++)
			c.members[j] = (uint32_t)j;
		segs[nseg++] = (struct seg){ .start = 0, .count = (uint32_t)n, .by_power = 1 };
		segs[0].cost = lm_cluster_cost(reduced, dim, c.members, n);
		if (segs[0].cost < 0)
			goto out;
	} else if (kn >= nn) {
		size_t i = 0;
		for (size_t j = 0; j < n; j++)
			if (c.norm[j] > 0) {
				c.members[i] = (uint32_t)j;
				segs[nseg++] = (struct seg){ .start = (uint32_t)i++, .count = 1 };
			}
	} else {
		size_t ks = (2 * kn + 2) / 3;
		long r = sample_phase(reduced, n, dim, ks, S, Wa, seed, threads, c.norm, anorm,
				      c.prior, c.members, segs, &pl, err, errlen);
		if (r < 0) {
			ret = (int)r;
			goto out;
		}
		nseg = (size_t)r;
	}
	c.nsampled = nseg;
	/* The zero-norm columns: one segment after the others, in order of
	 * decreasing power, split into contiguous strata below. */
	if (nz > 0 && !all_by_power) {
		uint32_t *zm = c.members + nn;
		struct keyed *zk = malloc(nz * sizeof(*zk));
		if (!zk)
			goto out;
		size_t i = 0;
		for (size_t j = 0; j < n; j++)
			if (!(c.norm[j] > 0))
				zk[i++] = (struct keyed){ -(power ? (double)power[j] : 1.0), (uint32_t)j };
		qsort(zk, nz, sizeof(*zk), cmp_keyed);
		for (i = 0; i < nz; i++)
			zm[i] = zk[i].idx;
		free(zk);
		segs[nseg] = (struct seg){ .start = (uint32_t)nn, .count = (uint32_t)nz, .by_power = 1 };
		segs[nseg].cost = zero_cost(zm, nz, c.prior);
		nseg++;
	}
	c.time_sample = lm_now() - t0;

	/* Phase 2: split the costliest (by cost') until k clusters. */
	double t1 = lm_now(), total = 0;
	for (size_t s = 0; s < nseg; s++)
		total += segs[s].cost;
	size_t cap_trace = (k > nseg ? k - nseg : 0) + 1 + k / MERGE_SPLIT_SHARE + LOCAL_SWEEPS;
	c.trace = malloc(cap_trace * sizeof(*c.trace));
	if (!c.trace)
		goto out;
	c.trace[c.ntrace++] = total;
	if (nseg < k) {
		size_t maxm = 0;
		for (size_t s = 0; s < nseg; s++)
			maxm = segs[s].count > maxm ? segs[s].count : maxm;
		hp.h = malloc(k * sizeof(*hp.h));
		hp.segs = segs;
		sp = (struct splitter){ .reduced = reduced, .norm = c.norm, .anorm = anorm,
					.pn = c.prior, .dim = dim, .threads = threads,
					.perm = c.members, .poll = &pl };
		lm_rng_seed(&sp.rng, seed, STREAM_SPLIT);
		sp.S = malloc((dim ? dim : 1) * sizeof(*sp.S));
		sp.SL = malloc((dim ? dim : 1) * sizeof(*sp.SL));
		sp.dir = malloc((dim + 1) * sizeof(*sp.dir));
		sp.keys = malloc(maxm * sizeof(*sp.keys));
		if (!hp.h || !sp.S || !sp.SL || !sp.dir || !sp.keys) {
			lm_seterr(err, errlen, "cluster: out of memory");
			goto out;
		}
		for (size_t s = 0; s < nseg; s++)
			heap_push(&hp, (uint32_t)s);
		size_t nseg0 = nseg;
		while (nseg < k) {
			if (poll_now(&pl, SPLIT_FRACTION + (MERGE_FRACTION - SPLIT_FRACTION) *
							       (double)(nseg - nseg0) / (k - nseg0))) {
				ret = -ECANCELED;
				goto out;
			}
			uint32_t s = heap_pop(&hp);
			if (segs[s].count < 2)
				break; /* every cluster is a single column */
			double before = segs[s].cost;
			if (segs[s].by_power)
				split_zero_seg(&sp, &segs[s], &segs[nseg]);
			else
				split_seg(&sp, &segs[s], &segs[nseg]);
			total += segs[s].cost + segs[nseg].cost - before;
			c.trace[c.ntrace++] = total;
			heap_push(&hp, s);
			heap_push(&hp, (uint32_t)nseg);
			nseg++;
		}
		c.nmedian = sp.nmedian;
		if ((ret = merge_split(&sp, segs, nseg, &c, &total)) != 0)
			goto out;
		if ((ret = local_moves(&sp, segs, nseg, n, &c, &total)) != 0)
			goto out;
		ret = -ENOMEM; /* again the default of the failures below */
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
	/* cost[] and total_cost report cost(C) of the reduced columns alone. */
	struct seg_costs sc = { reduced, c.norm, NULL, dim, c.members, segs };
	if (polled_for(nseg, POLL_SEGS, threads, pass_seg_costs, &sc, &pl, 1, 1)) {
		ret = -ECANCELED;
		goto out;
	}
	c.total_cost = 0;
	for (size_t s = 0; s < nseg; s++) {
		if (isnan(segs[s].cost))
			goto out;
		c.offsets[s] = segs[s].start;
		c.by_power[s] = segs[s].by_power;
		c.cost[s] = segs[s].cost;
		c.total_cost += segs[s].cost;
	}
	c.offsets[nseg] = (uint32_t)n;
	ret = 0;
out:
	free(S);
	free(anorm);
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
		if (ret == -ECANCELED)
			lm_seterr(err, errlen, "cluster: cancelled");
		lm_clustering_release(&c);
	}
	return ret;
}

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
