/* cluster.h -- the CPU clustering core of matrix row-column sampling (MRCS).
 * Independent of rendering: input is
 * a reduced matrix in memory, output is clusters, representatives, weights.
 *
 * The reduced matrix has R sampled rows and n columns (lights), 3 channels:
 * it is stored column-major as floats, column j's dim = 3R values contiguous
 * at reduced[j * dim] (channel-interleaved per row: r0.R r0.G r0.B r1.R ...).
 * rho_j is that vector, w_j = |rho_j| its norm, x_j = rho_j / w_j its
 * direction.
 *
 * Cost of a cluster C (docs/design.md, "The methods": MRCS):
 *     cost(C) = (sum_C w_j)^2 - |sum_C rho_j|^2
 *             = 1/2 sum_{i,j in C} w_i w_j |x_i - x_j|^2   (the notes' form / 2)
 * It needs two running sums, so the best split along a line is one sweep,
 * and cost(L) + cost(R) <= cost(L u R) always (Cauchy-Schwarz), so no split
 * raises the total.
 *
 * lm_cluster_mrcs clusters in four phases:
 *  1. sampling: about 2/3 of the budget of centres is drawn without
 *     duplicates in proportion to alpha_j = w_j W - rho_j . S (W, S the sums
 *     over all columns; alpha_j = sum_k cost({j, k}); with the prior below,
 *     w'_j and W' = sum w'_j), by exponential keys
 *     (Efraimidis-Spirakis).  Every column goes to the centre c maximising
 *     x_j . x_c, i.e. minimising w_j |x_j - x_c|^2.  Why: cost(C) =
 *     W_C sum_{j in C} w_j (1 - x_j . m_C) with m_C = S_C / W_C the cluster's
 *     mean direction; taking the centre's direction for m_C and the same mass
 *     W_C for every cluster (what sampling by alpha aims at), column j adds
 *     w_j (1 - x_j . x_c) = w_j |x_j - x_c|^2 / 2 to the total, least for the
 *     nearest normalised centre.  The scores are one dense product
 *     (n x dim)(dim x k) by cblas_sgemm, in blocks of columns so that the
 *     score buffer stays under about 16 MB; with k and dim both at least
 *     256, they are taken in the centres' top 128-dimensional subspace
 *     first (four steps of subspace iteration on C^T C, C the centres:
 *     n x dim x 128 + n x 128 x k instead of n x dim x k), and then made
 *     exact: the 4 best centres by those scores, and every other whose
 *     score plus the bound |rho_perp| |c_perp| on what the subspace misses
 *     could still win, are scored again in full (lm_cluster_assign):
 *     the same clustering, in less time (bench/TUNING.md).
 *     Empty centres are dropped.
 *  2. divide and conquer: the costliest cluster (max-heap; ties go to the
 *     larger) is split along a direction that starts random (Gaussian) and
 *     is turned towards the members' principal direction by two power
 *     iterations (their normalised columns weighted by norm, about their
 *     mean: a lower final cost and error than a random direction alone,
 *     bench/TUNING.md): project the
 *     normalised members, sort, sweep with running sums of norms and vectors
 *     for the position minimising cost(left) + cost(right).  Where that does
 *     not lower the cost (a cluster of parallel columns) it is split at the
 *     median of the projection instead: still unbiased, and finer strata for
 *     the full matrix, which the reduced one cannot tell apart.  Repeat until
 *     the budget is reached or every cluster is a single column.
 *  3. merge and split: phase 2 splits the costliest cluster, but two of
 *     the sampled clusters may be so alike that merging them costs less
 *     than the next split would gain: merging a and b raises cost' by
 *     2 (W'_a W'_b - S_a . S_b), the cross term.  So while the cheapest
 *     such merge (every pair of non-zero clusters but the one to split)
 *     costs less than splitting the costliest gains, both are done, and the
 *     count stays the budget; at most nclusters / 4 rounds, and only up to
 *     4096 clusters (the pairs' products S_a . S_b are one cblas_dgemm,
 *     then three rows of it per round).  What it gains: bench/TUNING.md.
 *  4. single-column moves: the phases above never move a column once its
 *     cluster is split, so a column can sit on the wrong side of a cut.
 *     Moving column j from A to B changes cost' by 2 (f_B - a_A), with
 *     f_C = w'_j W'_C - S_C . rho_j and a_A the same for A without j
 *     (w'_j (W'_A - w'_j) - (S_A - rho_j) . rho_j).  Each sweep visits the
 *     non-zero columns cluster by cluster and moves each to whichever of
 *     its cluster's 8 candidates lowers cost' most, if any does; the
 *     candidates of A are the clusters c with the smallest
 *     W'_c - S_c . S_A / |S_A| (f_c of a column along A's mean; S_a . S_c
 *     from one cblas_ssyrk of the sums in float per sweep).  The sums change after every
 *     move, so the sweep is sequential: moves decided at once from the
 *     same sums pile into the same few clusters and can raise the total
 *     (a Lloyd-style reassignment diverges here).  The search is in float
 *     against a float copy of the sums, each move checked in double; no
 *     cluster is emptied.  At most 8 sweeps, fewer once one moves under
 *     1/1000 of the columns, and only up to 4096 clusters (what it gains,
 *     and why not more sweeps or candidates: bench/TUNING.md).
 *
 * The prior: the rows see a light's global part, not light local to pixels
 * no row hit; such a column has a small or zero reduced norm, is drawn with
 * a tiny probability and a huge weight (splotches), and a cluster of many
 * of them costs almost nothing, so it is never split.  Each column is
 * therefore given a private component of norm pn_j = beta power_j,
 * orthogonal to every other column (its unseen part, assumed independent),
 * beta = LM_CLUSTER_PRIOR sum_j w_j / sum_j power_j.  The clustering
 * minimises the augmented cost
 *     cost'(C) = (sum_C w'_j)^2 - |sum_C rho_j|^2 - sum_C pn_j^2,
 *     w'_j = sqrt(w_j^2 + pn_j^2),
 * (cost of the augmented vectors: still two running sums, and no split
 * raises it), centres are normalised by w'_j, and representatives of
 * non-zero clusters are drawn in proportion to w'_j: a defensive draw whose
 * weight W'_C / w'_j is bounded by the light's power.  `power` is whatever
 * scalar the caller has for a light's importance beyond the rows (its
 * power, or a probe of its local light: method_mrcs.c).
 *
 * The local part: beta P_j is the same share of every light's power
 * whatever its light does; a light close to a surface lights a small
 * patch brightly, which the rows miss but the image does not (one such
 * light drawn with a large weight is a splotch).  Where the caller has
 * measured that part (local_j: the norm its local light would have in the
 * reduced matrix, lm_cluster_mrcs_local), the private norm becomes
 *     pn_j = sqrt((beta P_j)^2 + local_j^2),
 * so such a light costs what it would cost if the rows had seen it: it is
 * split from clusters of other light and, where it shares one, drawn with
 * a weight bounded by W'_C / local_j.  Unbiased like any w' > 0.
 * (method_mrcs.c no longer passes local_j: its probe sketches each light's
 * local light into extra pseudo-rows of the reduced matrix instead, which
 * also tells lights that light the same pixels from lights that do not.)
 *
 * Zero-norm columns (lights that no sampled row sees) never share a cluster
 * with the others: they start as one segment flagged by_power, in order of
 * decreasing power, which the phase-2 heap splits like any cluster (by
 * cost' = (sum pn)^2 - sum pn^2, at the best position of the order: strata
 * of contiguous power), so their budget is set by the same objective; the
 * sampling phase's budget is two thirds of the non-zero columns' share
 * estimated by power (zero-norm share at least 1, at most half the
 * budget).  A by_power representative is drawn in proportion to `power`.
 * With a budget of 1 and both kinds present, the single cluster holds
 * everything and is drawn by power.  A light of power 0 in a by_power
 * cluster with some power is never drawn: give every light that may
 * contribute a power > 0.
 *
 * cost[] and total_cost report cost(C) of the reduced columns alone;
 * trace[] is the augmented total cost' the splits minimise.
 *
 * Threads: `threads` (0: lm_default_threads()) run the element-wise loops;
 * cblas_sgemm uses OpenBLAS's own pool, as configured by the environment of
 * the process.  Results depend on the seed only, never on either thread count
 * (reductions run in a fixed order of fixed blocks).
 *
 * Errors: functions return 0 or a negative errno code (-EINVAL bad input,
 * -ENOMEM), with a message in err where they take one; on error nothing is
 * allocated in *out.
 */
#ifndef LM_CLUSTER_H
#define LM_CLUSTER_H

#include <stddef.h>
#include <stdint.h>

struct lm_clustering {
	size_t n;                /* columns clustered */
	size_t nclusters;
	uint32_t *offsets;       /* nclusters + 1: cluster c is members[offsets[c] .. offsets[c+1]) */
	uint32_t *members;       /* n: a permutation of the columns, grouped by cluster */
	unsigned char *by_power; /* nclusters: 1 where the representative is drawn by power */
	double *cost;            /* nclusters: cost(C) of each cluster */
	double total_cost;       /* sum of cost[] */
	double *norm;            /* n: w_j, as lm_cluster_cost computes it */
	double *prior;           /* n: pn_j, the prior's private norm of column j */
	/* Diagnostics: the total augmented cost' after the sampling phase
	 * (trace[0]), then after each split, each merge-and-split round and
	 * each sweep of moves (trace[1 .. ntrace-1]); never increasing up to
	 * rounding.
	 * nsampled: clusters left by the sampling phase (non-zero columns
	 * only); nmedian: splits that fell back to the median; nmerged: rounds
	 * of phase 3; nsweeps: sweeps of phase 4 (after phase 3's rounds in
	 * trace); nmoved: the columns they moved. */
	double *trace;
	size_t ntrace, nsampled, nmedian, nmerged, nsweeps, nmoved;
	double time_sample, time_split; /* seconds spent in each phase */
};

#define LM_CLUSTERING_INIT { 0 }

/* gamma of the prior: sum_j pn_j = gamma sum_j w_j (cluster.h, "The
 * prior").  Too large and the prior outweighs what the rows saw; too small
 * and unseen local light splotches: 0.1 is the compromise between temple
 * and grandcentral (the sweep: bench/TUNING.md). */
#define LM_CLUSTER_PRIOR 0.1

/* Frees what lm_cluster_mrcs allocated in *c and resets it to
 * LM_CLUSTERING_INIT.  Safe on an initialised or released struct. */
void lm_clustering_release(struct lm_clustering *c);

/* Clusters the n columns of `reduced` (layout above) into at most nclusters
 * clusters (exactly min(nclusters, n) unless n == 0).  power (n values >= 0,
 * may be NULL: all equal) is used for the zero-norm columns only.  *out must
 * be LM_CLUSTERING_INIT or released; on success the caller owns its arrays
 * and frees them with lm_clustering_release.  n == 0 gives no clusters;
 * dim == 0 makes every column zero-norm.  -EINVAL for nclusters == 0 with
 * n > 0, n >= 2^32, dim > INT_MAX, non-finite entries or negative power. */
int lm_cluster_mrcs(const float *reduced, size_t n, size_t dim, size_t nclusters,
		    const float *power, uint64_t seed, int threads,
		    struct lm_clustering *out, char *err, size_t errlen);

/* lm_cluster_mrcs with the prior's measured local part (cluster.h, "The
 * local part"): local (n values >= 0, in the units of the reduced columns'
 * norms; NULL: none) joins each column's private norm.  -EINVAL also for a
 * negative or non-finite local value. */
int lm_cluster_mrcs_local(const float *reduced, size_t n, size_t dim, size_t nclusters,
			  const float *power, const float *local, uint64_t seed, int threads,
			  struct lm_clustering *out, char *err, size_t errlen);

/* Progress and cancellation from inside lm_cluster_mrcs_poll: fn(ud,
 * fraction) is called on the calling thread (never from a worker) at most
 * every 20 ms while the clustering runs -- between its parallel passes, per
 * block of the assignment, per split, merge round and few hundred moved
 * columns, so never more than a block's work apart (tens of ms for 100k
 * VPLs) -- with a rough share 0..1 of the work done, non-decreasing.
 * Returning non-zero stops the clustering: it returns -ECANCELED and
 * nothing is allocated in *out.  The poll never changes the result. */
struct lm_cluster_poll {
	int (*fn)(void *ud, double fraction);
	void *ud;
};

/* lm_cluster_mrcs_local with a poll (NULL: none); also -ECANCELED. */
int lm_cluster_mrcs_poll(const float *reduced, size_t n, size_t dim, size_t nclusters,
			 const float *power, const float *local, uint64_t seed, int threads,
			 const struct lm_cluster_poll *poll, struct lm_clustering *out, char *err,
			 size_t errlen);

/* Phase 1's assignment on its own: label[j] (n values) = the c of the k
 * centres (k x dim floats, row c at centres[c * dim]) maximising
 * rho_j . centre_c, ties to the lower c, as cluster.h's phase 1 computes
 * it (through the centres' subspace when k and dim are both at least 256,
 * exact up to float rounding either way); 0 for zero columns.  Returns 0, -EINVAL
 * (k == 0, a NULL array, sizes out of range) or -ENOMEM. */
int lm_cluster_assign(const float *reduced, size_t n, size_t dim, const float *centres, size_t k,
		      int threads, uint32_t *label);

/* Draws one representative per cluster into rep[c] with weight weight[c]
 * (both arrays of c->nclusters, owned by the caller):
 *  - a norm cluster: member j with probability w'_j / W'_C, weight
 *    W'_C / w'_j (w' the augmented norm; w where c->prior is NULL);
 *  - a by_power cluster: probability P_j / P_C, weight P_C / P_j (uniform,
 *    weight m, where P_C == 0 or power == NULL).
 * sum_c weight[c] * column(rep[c]) of the FULL matrix is then an unbiased
 * estimate of the sum of all its columns, for any clustering.  The weight is
 * one scalar, by the norm, not one per channel: a per-channel weight
 * W_C,ch / rho_j,ch is unbiased only if the member is drawn with the
 * per-channel probability rho_j,ch / W_C,ch, i.e. a different draw (and a
 * different column to render) per channel.  Norms come from c->norm, or from
 * `reduced` where c->norm is NULL.  The draw of cluster c depends only on
 * (seed, c).  Returns 0, or -EINVAL on a malformed clustering. */
int lm_cluster_representatives(const struct lm_clustering *c, const float *reduced,
			       size_t dim, const float *power, uint64_t seed,
			       uint32_t *rep, float *weight);

/* The probability with which lm_cluster_representatives draws each column
 * as its cluster's representative, into prob[j] for column j (c->n values,
 * caller-owned); they sum to 1 over each cluster.  For tests and for an
 * estimator's exact variance: sum_C (sum_{j in C} |col_j|^2 / p_j -
 * |sum_C col_j|^2).  Returns 0, -EINVAL on a malformed clustering, or
 * -ENOMEM. */
int lm_cluster_probabilities(const struct lm_clustering *c, const float *reduced, size_t dim,
			     const float *power, double *prob);

/* cost(C) of the m columns listed in members, computed in double from the
 * same norms lm_cluster_mrcs uses (clamped at 0 against rounding).  For
 * tests and diagnostics; returns -1 where memory runs out. */
double lm_cluster_cost(const float *reduced, size_t dim, const uint32_t *members, size_t m);

#endif
