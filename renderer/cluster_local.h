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
 * single-column moves), cluster_draw.c (representatives).  The dot
 * kernels here are CLUSTER_SHARED (static in each file, inlined there:
 * the inner loops of every phase); the other helpers (cost, heap,
 * selection, poll) are cluster_local.c's.  None keeps state.  Names: what the files share has
 * the private prefix lmi_cluster_ (STYLE.md), never lm_.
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
double lmi_cluster_cost_of(const float *reduced, size_t dim, const uint32_t *members, size_t m,
		      const double *norm, const double *pn, double *S, double *Wout);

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
int lmi_cluster_seg_before(const struct seg *a, const struct seg *b);

struct heap {
	uint32_t *h; /* indices into segs */
	size_t n;
	const struct seg *segs;
};

void lmi_cluster_heap_push(struct heap *hp, uint32_t s);

uint32_t lmi_cluster_heap_pop(struct heap *hp);

struct keyed {
	double key;
	uint32_t idx;
};

int lmi_cluster_cmp_keyed(const void *pa, const void *pb);


/* Moves the k smallest of v[0..n) (lmi_cluster_cmp_keyed order, a total order) to the
 * front, in any order: quickselect (Lomuto partition, middle pivot). */
void lmi_cluster_select_smallest(struct keyed *v, size_t n, size_t k);

int lmi_cluster_cmp_seg_start(const void *pa, const void *pb);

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
int lmi_cluster_poll_now(struct poller *pl, double fraction);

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


int lmi_cluster_polled_for(size_t n, size_t chunk, int threads, void (*fn)(void *, size_t, size_t),
		      void *ctx, struct poller *pl, double f0, double f1);

/* Chunks for lmi_cluster_polled_for: columns, blocks of BLOCK_COLS columns, clusters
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
void lmi_cluster_pass_seg_costs(void *ctx, size_t s0, size_t s1);

/* ---- phase 1 (cluster_sample.c) ---- */

long lmi_cluster_sample_phase(const float *reduced, size_t n, size_t dim, size_t ks,
			 const double *S, double W, uint64_t seed, int threads, double *norm,
			 const double *anorm, const double *pn, uint32_t *perm, struct seg *segs,
			 struct poller *poll, char *err, size_t errlen);

/* ---- phase 2 (cluster_split.c) ---- */

void lmi_cluster_gaussian_dir(lm_rng *r, float *d, size_t dim);
void lmi_cluster_split_seg(struct splitter *sp, struct seg *s, struct seg *right);
double lmi_cluster_zero_cost(const uint32_t *mem, size_t m, const double *pn);
void lmi_cluster_split_zero_seg(struct splitter *sp, struct seg *s, struct seg *right);

/* ---- phases 3 and 4 (cluster_refine.c) ---- */

int lmi_cluster_merge_split(struct splitter *sp, struct seg *segs, size_t nseg,
		       struct lm_clustering *c, double *total);
int lmi_cluster_local_moves(struct splitter *sp, struct seg *segs, size_t nseg, size_t n,
		       struct lm_clustering *c, double *total);

#endif
