/* cluster_local.h -- what the files of the MRCS clustering share
 * (private to renderer/): the tuning constants, the rng streams, the dot
 * kernels and the cost, the segments and their heap, the caller's poll,
 * and each phase's entry point.
 *
 * DESIGN: cluster.c is the driver (arguments, column norms, the prior, the
 * budget, the seed segments, the split loop, the output); the phases sit
 * one group per file: cluster_sample.c (phase 1, centres drawn by alpha
 * and every column assigned), cluster_split.c (phase 2, one split along a
 * projection), cluster_refine.c (phases 3 and 4, merge-and-split and
 * single-column moves), cluster_draw.c (representatives).  The kernels
 * and helpers here are CLUSTER_SHARED: static in each file that includes
 * them, as when they shared one file (the compiler inlines them as it did
 * then), and not an error where a file leaves one unused.  None keeps
 * state.
 *
 * Columns are kept as segments of one permutation array: a split reorders
 * its segment in place into left | right, so the final members array is the
 * permutation itself and the clusters are its segments in order.
 */
#ifndef LM_CLUSTER_LOCAL_H
#define LM_CLUSTER_LOCAL_H

#include "cluster.h"
#include "util.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define CLUSTER_SHARED static __attribute__((unused))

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

CLUSTER_SHARED float dot_ff(const float *a, const float *b, size_t n)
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

CLUSTER_SHARED double dot_df(const double *a, const float *b, size_t n)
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
CLUSTER_SHARED void add_df(double *S, const float *x, size_t n)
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
CLUSTER_SHARED void sweep_step(double *SL, const double *S, const float *x, size_t n, double *a, double *b)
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
CLUSTER_SHARED double col_norm(const float *x, size_t dim)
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
CLUSTER_SHARED double cost_of(const float *reduced, size_t dim, const uint32_t *members, size_t m,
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

/* ---- segments and the heap ---- */

struct seg {
	uint32_t start, count;
	double cost;
	unsigned char by_power;
};

/* Heap order: higher cost first, then more members, then lower start. */
CLUSTER_SHARED int seg_before(const struct seg *a, const struct seg *b)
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

CLUSTER_SHARED void heap_push(struct heap *hp, uint32_t s)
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

CLUSTER_SHARED uint32_t heap_pop(struct heap *hp)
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

CLUSTER_SHARED int cmp_keyed(const void *pa, const void *pb)
{
	const struct keyed *a = pa, *b = pb;
	if (a->key != b->key)
		return a->key < b->key ? -1 : 1;
	return a->idx < b->idx ? -1 : a->idx > b->idx;
}

CLUSTER_SHARED void swap_keyed(struct keyed *a, struct keyed *b)
{
	struct keyed t = *a;
	*a = *b;
	*b = t;
}

/* Moves the k smallest of v[0..n) (cmp_keyed order, a total order) to the
 * front, in any order: quickselect (Lomuto partition, middle pivot). */
CLUSTER_SHARED void select_smallest(struct keyed *v, size_t n, size_t k)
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

CLUSTER_SHARED int cmp_seg_start(const void *pa, const void *pb)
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
CLUSTER_SHARED int poll_now(struct poller *pl, double fraction)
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

CLUSTER_SHARED void offset_pass(void *ctx, size_t b, size_t e)
{
	const struct offset_for *o = ctx;
	o->fn(o->ctx, o->off + b, o->off + e);
}

CLUSTER_SHARED int polled_for(size_t n, size_t chunk, int threads, void (*fn)(void *, size_t, size_t),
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

/* Per-segment cost (cost' with pn set, else cost) over segs[s0, s1), for
 * lm_parallel_for; a segment whose scratch could not be allocated gets NaN. */
struct seg_costs {
	const float *reduced;
	const double *norm, *pn;
	size_t dim;
	const uint32_t *perm;
	struct seg *segs;
};
void cluster_pass_seg_costs(void *ctx, size_t s0, size_t s1);

/* ---- phase 1 (cluster_sample.c) ---- */

long cluster_sample_phase(const float *reduced, size_t n, size_t dim, size_t ks,
			 const double *S, double W, uint64_t seed, int threads, double *norm,
			 const double *anorm, const double *pn, uint32_t *perm, struct seg *segs,
			 struct poller *poll, char *err, size_t errlen);

/* ---- phase 2 (cluster_split.c) ---- */

void cluster_gaussian_dir(lm_rng *r, float *d, size_t dim);
void cluster_split_seg(struct splitter *sp, struct seg *s, struct seg *right);
double cluster_zero_cost(const uint32_t *mem, size_t m, const double *pn);
void cluster_split_zero_seg(struct splitter *sp, struct seg *s, struct seg *right);

/* ---- phases 3 and 4 (cluster_refine.c) ---- */

int cluster_merge_split(struct splitter *sp, struct seg *segs, size_t nseg,
		       struct lm_clustering *c, double *total);
int cluster_local_moves(struct splitter *sp, struct seg *segs, size_t nseg, size_t n,
		       struct lm_clustering *c, double *total);

#endif
