/* cluster_refine.c -- MRCS clustering, phases 3 and 4: merge-and-split
 * of neighbouring clusters, then single-column moves to a cheaper
 * neighbouring cluster, each step taken only when it lowers the total
 * cost'.
 *
 * DESIGN: both work on the driver's segments and permutation in place and
 * update its running total and trace; the dense products go through BLAS;
 * both poll the caller between rounds and sweeps.
 */
#include "cluster_local.h"

#include <cblas.h>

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

/* The costliest splittable non-zero cluster, or nseg if none. */
static size_t costliest_splittable(const struct seg *segs, size_t nseg)
{
	size_t s = nseg;
	for (size_t t = 0; t < nseg; t++)
		if (!segs[t].by_power && segs[t].count >= 2 &&
		    (s == nseg || lmi_cluster_seg_before(&segs[t], &segs[s])))
			s = t;
	return s;
}

/* The cheapest merge of two non-zero clusters other than s: returns the
 * rise of cost', 2 (W_a W_b - S_a . S_b), and the pair in *ma < *mb
 * (INFINITY and untouched when there is none). */
static double cheapest_merge(const struct seg *segs, size_t nseg, size_t s, const double *W,
			     const double *G, size_t *ma, size_t *mb)
{
	double best = INFINITY;
	for (size_t a = 0; a < nseg; a++) {
		if (a == s || segs[a].by_power)
			continue;
		for (size_t b = a + 1; b < nseg; b++) {
			if (b == s || segs[b].by_power)
				continue;
			double d = 2 * (W[a] * W[b] - G[a * nseg + b]);
			if (d < best) {
				best = d;
				*ma = a;
				*mb = b;
			}
		}
	}
	return best;
}

/* The sums of the three clusters a round changed, and their rows and
 * columns of G. */
static void update_sums(struct splitter *sp, const struct seg *segs, size_t nseg,
			const size_t ch[3], double *S, double *W, double *G)
{
	size_t dim = sp->dim;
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

/* Phase 3 (cluster.h): while the cheapest merge of two non-zero clusters
 * costs less than the split of the costliest gains, do both.  G holds
 * S_a . S_b for every pair, kept up to date for the three clusters each
 * round changes.  Appends the total cost' to c->trace after each round.
 * 0 or -ENOMEM. */
int lmi_cluster_merge_split(struct splitter *sp, struct seg *segs, size_t nseg,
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
	if (lmi_cluster_polled_for(nseg, POLL_SEGS, sp->threads, pass_seg_sums, &ps, sp->poll,
		       MERGE_FRACTION, MERGE_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
	/* G = S S^T by blocks of rows, polling between them (one product of
	 * 2000 clusters x 642 values took 1.8 s on a busy machine). */
	for (size_t r0 = 0; r0 < nseg; r0 += POLL_SEGS) {
		size_t m = nseg - r0 < POLL_SEGS ? nseg - r0 : POLL_SEGS;
		if (lmi_cluster_poll_now(sp->poll, MERGE_FRACTION)) {
			ret = -ECANCELED;
			goto out;
		}
		cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)nseg, (int)dim, 1.0,
			    S + r0 * dim, (int)dim, S, (int)dim, 0.0, G + r0 * nseg, (int)nseg);
	}
	for (size_t r = 0; r < rounds; r++) {
		if (lmi_cluster_poll_now(sp->poll, MERGE_FRACTION + (MOVE_FRACTION - MERGE_FRACTION) * r / rounds)) {
			ret = -ECANCELED;
			goto out;
		}
		size_t s = costliest_splittable(segs, nseg), ma = 0, mb = 0;
		if (s == nseg)
			break;
		double best = cheapest_merge(segs, nseg, s, W, G, &ma, &mb);
		struct seg whole = segs[s], right;
		lmi_cluster_split_seg(sp, &segs[s], &right);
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
		update_sums(sp, segs, nseg, ch, S, W, G);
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
		lmi_cluster_select_smallest(tmp, ne, L);
		for (size_t k = 0; k < LOCAL_NBRS; k++)
			nbr[a * LOCAL_NBRS + k] = k < L ? tmp[k].idx : (uint32_t)a;
	}
}

/* A sweep's state: the non-zero clusters' sums in double (S, W) and in
 * float (Sf), their sizes, each column's cluster and each cluster's
 * candidates. */
struct moves {
	struct splitter *sp;
	double *S, *W;
	float *Sf;
	uint32_t *count, *label;
	const uint32_t *nbr;
	size_t ne, nn;        /* non-zero clusters, their columns */
	float *G;             /* ne x ne: the float sums' Gram matrix */
	struct keyed *tmp;    /* ne: cluster_neighbours' scratch */
};

/* Column perm[i] (of nn) to whichever candidate cluster lowers cost'
 * most, if any does by more than the tolerance, its sums updated and
 * *total lowered.  Returns 1 if it moved, else 0. */
static size_t move_column(struct moves *mv, size_t i, size_t nn, double *total)
{
	struct splitter *sp = mv->sp;
	size_t dim = sp->dim;
	double *S = mv->S, *W = mv->W;
	float *Sf = mv->Sf;
	uint32_t *count = mv->count, *label = mv->label;
	const uint32_t *nbr = mv->nbr;
	size_t j = sp->perm[i];
	uint32_t A = label[j];
	if (count[A] < 2)
		return 0;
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
		return 0;
	double *SA = S + (size_t)A * dim, *SB = S + (size_t)B * dim;
	double aA = w * W[A] - dot_df(SA, x, dim) - pn * pn;
	double fB = w * W[B] - dot_df(SB, x, dim);
	if (!(aA - fB > tol))
		return 0;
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
	return 1;
}

/* Sweep `sweep` (0-based) of phase 4: the float sums, their Gram matrix
 * and the candidates anew, then every column of perm[0, nn) in order.
 * nbr: mv->nbr, writable.  Returns the columns moved or -ECANCELED. */
static long local_sweep(struct moves *mv, uint32_t *nbr, int sweep, double *total)
{
	struct splitter *sp = mv->sp;
	size_t ne = mv->ne, nn = mv->nn, dim = sp->dim;
	double fs = MOVE_FRACTION + (1 - MOVE_FRACTION) * sweep / LOCAL_SWEEPS;
	for (size_t i = 0; i < ne * dim; i++)
		mv->Sf[i] = (float)mv->S[i];
	if (lmi_cluster_poll_now(sp->poll, fs))
		return -ECANCELED;
	cblas_ssyrk(CblasRowMajor, CblasUpper, CblasNoTrans, (int)ne, (int)dim, 1.0f, mv->Sf,
		    (int)dim, 0.0f, mv->G, (int)ne);
	if (lmi_cluster_poll_now(sp->poll, fs))
		return -ECANCELED;
	cluster_neighbours(mv->G, mv->W, ne, nbr, mv->tmp);
	long moved = 0;
	for (size_t i = 0; i < nn; i++) {
		if ((i & 255) == 0 &&
		    lmi_cluster_poll_now(sp->poll, MOVE_FRACTION + (1 - MOVE_FRACTION) *
							  (sweep + (double)i / nn) / LOCAL_SWEEPS))
			return -ECANCELED;
		moved += (long)move_column(mv, i, nn, total);
	}
	return moved;
}

/* The new tiling after moves: clusters in their old order, members in
 * column order.  count[] is reused for the running starts. */
static void retile(uint32_t *perm, struct seg *segs, const uint32_t *sid, size_t ne,
		   uint32_t *count, const uint32_t *label, size_t n)
{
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
			perm[count[label[j]]++] = (uint32_t)j;
}

/* Phase 4 (cluster.h): sweeps of single-column moves between the non-zero
 * clusters, in perm order.  Each column goes to the candidate of its cluster
 * that lowers cost' most, found in float against a float copy of the sums
 * and checked in double against the sums themselves, so cost' never rises.
 * The non-zero clusters must tile perm[0, nn); the result does too, each
 * cluster's members in column order.  Appends the total cost' to c->trace
 * after each sweep; the segments' cost fields are left stale (the caller
 * recomputes the costs it reports).  0 or -ENOMEM. */
int lmi_cluster_local_moves(struct splitter *sp, struct seg *segs, size_t nseg, size_t n,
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
	if (lmi_cluster_polled_for(ne, POLL_SEGS, sp->threads, pass_seg_sums, &ps, sp->poll, MOVE_FRACTION,
		       MOVE_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
	struct moves mv = { .sp = sp, .S = S, .W = W, .Sf = Sf, .count = count, .label = label,
			    .nbr = nbr, .ne = ne, .nn = nn, .G = G, .tmp = tmp };
	size_t moved_total = 0;
	for (int sweep = 0; sweep < LOCAL_SWEEPS; sweep++) {
		long moved = local_sweep(&mv, nbr, sweep, total);
		if (moved < 0) {
			ret = (int)moved;
			goto out;
		}
		c->trace[c->ntrace++] = *total;
		c->nsweeps++;
		moved_total += (size_t)moved;
		if ((size_t)moved * LOCAL_STOP < nn)
			break;
	}
	c->nmoved = moved_total;
	if (moved_total > 0)
		retile(sp->perm, segs, sid, ne, count, label, n);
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
