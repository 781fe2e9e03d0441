/* method_tensor.c -- the notes' tensor extension of MRCS (Hasan et al.
 * 2008, "Animations: Tensor Extension"): the lights x pixels x frames
 * tensor of an animation, rows sampled in every frame, the reduced
 * tensor's light-frame columns clustered rectangularly.
 *
 *   1. rows: in every frame, about `rows` stratified gather points
 *      (lmi_job_pick_rows, a seed per frame: other pixels in each frame,
 *      so that the clustering sees frames x rows of them) explored
 *      against that frame's
 *      VPLs (lmi_job_explore): slice t holds rho_jt (3 R_t values) for every
 *      light j.  The frames' VPL sets are aligned (frames.c), so j is one
 *      light path moved from frame to frame.
 *   2. clustering: a cluster is L x T, a light subset times an interval of
 *      frames, represented by ONE light drawn with probability a_j / A
 *      (a_j = sum_{t in T} w'_jt, A = sum_L a_j) and used in each of its
 *      frames with the weight A / a_j: for every frame t in T,
 *      E[col(j, t) A / a_j] = sum_L col(., t), unbiased per frame.  The
 *      cost is that estimator's variance on the reduced tensor,
 *          cost(L x T) = A sum_L (sum_T w'_jt^2) / a_j
 *                        - sum_T (|sum_L rho_jt|^2 + sum_L pn_jt^2),
 *      which for one frame is MRCS's (sum w')^2 - |sum rho|^2 - sum pn^2
 *      (cluster.h) and for a still animation F times it.  w'_jt =
 *      sqrt(|rho_jt|^2 + pn_jt^2) carries MRCS's prior pn_jt = beta P_jt
 *      (P the light's luminous weight in frame t, beta = LM_CLUSTER_PRIOR
 *      sum w / sum P), so every light of non-zero power can be drawn.
 *      Start from all lights x all frames, clustered in lights by MRCS
 *      (lm_cluster_mrcs on the lights' slices concatenated over all
 *      frames, MRCS's light probe's sketch rows included) into
 *      TENSOR_SEED_SHARE of the budget: top-down halving alone misses what
 *      MRCS's sampling and refinement phases gain (bench/TUNING.md).
 *      Then, while the budget (`columns` clusters) allows, take the
 *      costliest cluster and try both splits:
 *      in time, the best cut of its interval (one sweep of per-light
 *      prefix sums), and in lights, MRCS's own clustering (lm_cluster_mrcs)
 *      into two of the lights' reduced columns concatenated over T; keep
 *      whichever leaves the lower total cost (the notes' "pick better
 *      alternative").
 *   3. columns: per frame, every cluster whose interval holds the frame
 *      adds its representative's column with its weight (lmi_job_columns),
 *      and the frame is published.  Shadow maps: sum over clusters of
 *      |T| -- a split in time costs none, one in lights costs |T|.
 *
 * Memory: the reduced tensor, sum_t 3 R_t floats per light (frames.c
 * refuses one over LM_MAX_REDUCED); a split in lights copies its
 * cluster's part.  The pixels-move warp of the notes is not needed: the
 * representatives are rendered in full in each frame, not reused.
 * One pass (passes > 1 draw nothing new here).
 */
#include "cluster.h"
#include "frames_local.h"
#include "mrcs_probe.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define STREAM_TENSOR_ROWS 0x7e5e0001ull /* xor-ed into the seed */
#define STREAM_TENSOR_REPS 0x7e5e0002ull
/* The share of the cluster budget that MRCS's clustering of all frames
 * at once takes before the greedy splits in lights or time. */
#define TENSOR_SEED_SHARE 0.9

struct tensor {
	const struct lm_tensor_src *src;
	size_t n;          /* lights */
	int F;             /* frames */
	size_t *R;         /* F: rows in each frame */
	size_t *dim;       /* F: 3 (R_t + the probe's sketch rows) */
	float **red;       /* F: n * dim_t (cluster.h layout, per frame) */
	double *w2;        /* F * n: |rho_jt|^2 + pn_jt^2 (w'^2) */
	double *pn2;       /* F * n: pn_jt^2 */
	float *power;      /* F * n: P_jt */
};

struct tclu {
	uint32_t *L;
	size_t nl;
	int t0, t1;        /* inclusive */
	double cost;
	int rep;           /* drawn light, -1: none (A == 0) */
	float weight;
};

static void tensor_release(struct tensor *T)
{
	for (int t = 0; T->red && t < T->F; t++)
		free(T->red[t]);
	free(T->red);
	free(T->R);
	free(T->dim);
	free(T->w2);
	free(T->pn2);
	free(T->power);
}

/* ---- 1. rows ---- */

static int tensor_rows(struct tensor *T)
{
	const struct lm_tensor_src *src = T->src;
	const struct lm_render_params *p = src->params;
	size_t n = T->n;
	uint32_t *pix = malloc((size_t)2 * p->rows * sizeof(*pix) + 1);
	int rc = 0;
	if (!pix)
		return -ENOMEM;
	for (int t = 0; t < T->F && !rc; t++) {
		struct lmi_job *j = NULL;
		if ((rc = src->open(src->ud, t, &j)) != 0)
			break;
		if (j->vset->count != n) {
			lm_seterr(src->err, src->errlen, "tensor: frame %d has %zu VPLs, not %zu", t,
				  j->vset->count, n);
			rc = -EINVAL;
		}
		size_t R = rc ? 0 : lmi_job_pick_rows(j, p->rows,
						     (p->seed ^ STREAM_TENSOR_ROWS) + 7919 * (uint64_t)t,
						     pix);
		size_t D = R ? MRCS_SKETCH_ROWS : 0, dim = 3 * (R + D);
		float *power = T->power + (size_t)t * n;
		T->R[t] = R;
		T->dim[t] = dim;
		if (!rc && !(T->red[t] = calloc(n * dim + 1, sizeof(float))))
			rc = -ENOMEM;
		if (!rc && (rc = lmi_job_device_acquire(j)) == 0)
			rc = lmi_job_explore_stride(j, pix, R, T->red[t], dim);
		for (size_t k = 0; !rc && k < n; k++)
			power[k] = lm_vpl_luminous_weight(&j->vset->vpls[k]);
		/* MRCS's light probe, frame by frame: each light's local light
		 * into its power and the sketch's pseudo-rows */
		if (!rc && R)
			rc = lm_mrcs_probe_lights(j, R, power, T->red[t] + 3 * R, dim, D, 0.3, 0.0);
		src->close(src->ud, t, j);
	}
	free(pix);
	if (rc == -ENOMEM)
		lm_seterr(src->err, src->errlen, "tensor: out of memory for the reduced tensor");
	return rc;
}

/* w'^2 and pn^2 of every light-frame pair, with the prior's beta. */
static void tensor_norms(struct tensor *T)
{
	size_t n = T->n;
	double sw = 0, sp = 0;
	for (int t = 0; t < T->F; t++) {
		size_t dim = T->dim[t];
		for (size_t j = 0; j < n; j++) {
			const float *x = T->red[t] + j * dim;
			double s = 0;
			for (size_t d = 0; d < dim; d++)
				s += (double)x[d] * x[d];
			T->w2[(size_t)t * n + j] = s;
			sw += sqrt(s);
			sp += T->power[(size_t)t * n + j];
		}
	}
	double beta = sp > 0 ? LM_CLUSTER_PRIOR * sw / sp : 0;
	if (!(sw > 0)) /* nothing seen by any row: the prior alone, by power */
		beta = 1;
	for (size_t k = 0; k < (size_t)T->F * n; k++) {
		double pn = beta * T->power[k];
		T->pn2[k] = pn * pn;
		T->w2[k] += pn * pn;
	}
}

/* ---- 2. costs and splits ---- */

/* |sum_L rho_jt|^2 for t in [t0, t1] into sq[t - t0]. */
struct sq_ctx {
	const struct tensor *T;
	const uint32_t *L;
	size_t nl;
	int t0;
	double *sq;
};

static void sq_frames(void *ctx, size_t b, size_t e)
{
	struct sq_ctx *c = ctx;
	for (size_t i = b; i < e; i++) {
		int t = c->t0 + (int)i;
		size_t dim = c->T->dim[t];
		double *S = calloc(dim + 1, sizeof(double));
		if (!S) {
			c->sq[i] = NAN;
			continue;
		}
		for (size_t k = 0; k < c->nl; k++) {
			const float *x = c->T->red[t] + (size_t)c->L[k] * dim;
			for (size_t d = 0; d < dim; d++)
				S[d] += x[d];
		}
		double s = 0;
		for (size_t d = 0; d < dim; d++)
			s += S[d] * S[d];
		c->sq[i] = s;
		free(S);
	}
}

static int frame_sums(const struct tensor *T, const uint32_t *L, size_t nl, int t0, int t1,
		      double *sq)
{
	struct sq_ctx c = { T, L, nl, t0, sq };
	size_t nf = (size_t)(t1 - t0 + 1);
	lm_parallel_for(nf, T->src->params->threads, sq_frames, &c);
	for (size_t i = 0; i < nf; i++)
		if (isnan(sq[i]))
			return -ENOMEM;
	return 0;
}

/* The cost formula (header) from the per-frame |S_t|^2 of [t0, t1]. */
static double cost_of(const struct tensor *T, const uint32_t *L, size_t nl, int t0, int t1,
		      const double *sq)
{
	double A = 0, Q = 0, sub = 0;
	for (size_t k = 0; k < nl; k++) {
		double a = 0, q = 0;
		for (int t = t0; t <= t1; t++) {
			size_t i = (size_t)t * T->n + L[k];
			a += sqrt(T->w2[i]);
			q += T->w2[i];
			sub += T->pn2[i];
		}
		A += a;
		Q += a > 0 ? q / a : 0;
	}
	for (int t = t0; t <= t1; t++)
		sub += sq[t - t0];
	double c = A * Q - sub;
	return c > 0 ? c : 0;
}

static int cluster_cost(const struct tensor *T, struct tclu *c)
{
	double *sq = malloc((size_t)(c->t1 - c->t0 + 1) * sizeof(double));
	if (!sq || frame_sums(T, c->L, c->nl, c->t0, c->t1, sq)) {
		free(sq);
		return -ENOMEM;
	}
	c->cost = cost_of(T, c->L, c->nl, c->t0, c->t1, sq);
	free(sq);
	return 0;
}

/* The best cut of c's interval: *cut (left is [t0, cut]) and the two
 * sides' costs; -1 in *cut when the interval is one frame. */
static int split_time(const struct tensor *T, const struct tclu *c, int *cut, double *lc,
		      double *rc_)
{
	int nf = c->t1 - c->t0 + 1;
	*cut = -1;
	if (nf < 2)
		return 0;
	double *sq = malloc((size_t)nf * sizeof(double));
	double *pa = calloc(c->nl, sizeof(double)), *pq = calloc(c->nl, sizeof(double));
	double *ta = calloc(c->nl, sizeof(double)), *tq = calloc(c->nl, sizeof(double));
	int rc = -ENOMEM;
	if (!sq || !pa || !pq || !ta || !tq || frame_sums(T, c->L, c->nl, c->t0, c->t1, sq))
		goto out;
	double sub_tot = 0, sub_left = 0;
	for (int t = c->t0; t <= c->t1; t++) {
		sub_tot += sq[t - c->t0];
		for (size_t k = 0; k < c->nl; k++) {
			size_t i = (size_t)t * T->n + c->L[k];
			ta[k] += sqrt(T->w2[i]);
			tq[k] += T->w2[i];
			sub_tot += T->pn2[i];
		}
	}
	double best = INFINITY;
	for (int cu = c->t0; cu < c->t1; cu++) {
		double AL = 0, QL = 0, AR = 0, QR = 0;
		sub_left += sq[cu - c->t0];
		for (size_t k = 0; k < c->nl; k++) {
			size_t i = (size_t)cu * T->n + c->L[k];
			pa[k] += sqrt(T->w2[i]);
			pq[k] += T->w2[i];
			sub_left += T->pn2[i];
			double ra = ta[k] - pa[k], rq = tq[k] - pq[k];
			AL += pa[k];
			QL += pa[k] > 0 ? pq[k] / pa[k] : 0;
			AR += ra;
			QR += ra > 1e-300 ? rq / ra : 0;
		}
		double l = fmax(0, AL * QL - sub_left), r = fmax(0, AR * QR - (sub_tot - sub_left));
		if (l + r < best) {
			best = l + r;
			*cut = cu;
			*lc = l;
			*rc_ = r;
		}
	}
	rc = 0;
out:
	free(sq);
	free(pa);
	free(pq);
	free(ta);
	free(tq);
	return rc;
}

/* c's lights clustered by MRCS (lm_cluster_mrcs) into at most k subsets,
 * from their reduced columns concatenated over c's frames (and their
 * powers summed over them, for MRCS's prior), each subset times c's
 * frames into parts[0 .. *np) with its cost.  When MRCS returns one
 * cluster of two or more lights (all alike) the list is cut in two. */
static int lights_cluster(const struct tensor *T, const struct tclu *c, size_t k, uint64_t seed,
			  struct tclu *parts, size_t *np)
{
	const struct lm_tensor_src *src = T->src;
	size_t D = 0;
	for (int t = c->t0; t <= c->t1; t++)
		D += T->dim[t];
	float *M = malloc((c->nl * D + 1) * sizeof(float)), *pw = malloc(c->nl * sizeof(float));
	struct lm_clustering cl = LM_CLUSTERING_INIT;
	uint32_t halves[3];
	const uint32_t *off = halves;
	int rc = -ENOMEM;
	*np = 0;
	if (!M || !pw)
		goto out;
	for (size_t m = 0; m < c->nl; m++) {
		float *dst = M + m * D;
		pw[m] = 0;
		for (int t = c->t0; t <= c->t1; t++) {
			size_t dim = T->dim[t];
			memcpy(dst, T->red[t] + (size_t)c->L[m] * dim, dim * sizeof(float));
			dst += dim;
			pw[m] += T->power[(size_t)t * T->n + c->L[m]];
		}
	}
	if ((rc = lm_cluster_mrcs(M, c->nl, D, k, pw, seed, src->params->threads, &cl, src->err,
				  src->errlen)) != 0)
		goto out;
	size_t nparts = cl.nclusters;
	if (nparts >= 2) {
		off = cl.offsets;
	} else {
		halves[0] = 0, halves[1] = (uint32_t)(c->nl / 2), halves[2] = (uint32_t)c->nl;
		nparts = 2;
	}
	rc = -ENOMEM;
	for (size_t q = 0; q < nparts; q++) {
		struct tclu *p = &parts[q];
		*p = (struct tclu){ .nl = off[q + 1] - off[q], .t0 = c->t0, .t1 = c->t1, .rep = -1 };
		if (!(p->L = malloc((p->nl + 1) * sizeof(uint32_t))))
			goto out;
		(*np)++;
		for (size_t m = 0; m < p->nl; m++)
			p->L[m] = c->L[cl.nclusters >= 2 ? cl.members[off[q] + m] : off[q] + m];
		if (cluster_cost(T, p))
			goto out;
	}
	rc = 0;
out:
	if (rc) {
		for (size_t q = 0; q < *np; q++)
			free(parts[q].L);
		*np = 0;
	}
	lm_clustering_release(&cl);
	free(M);
	free(pw);
	return rc;
}

static int split_lights(const struct tensor *T, const struct tclu *c, uint64_t seed,
			struct tclu *a, struct tclu *b)
{
	struct tclu parts[2];
	size_t np;
	int rc = lights_cluster(T, c, 2, seed, parts, &np);
	if (!rc) {
		*a = parts[0];
		*b = parts[1];
	}
	return rc;
}

/* Splits cluster ci of cl (room for one more at cl[*nc]); *did = 0 when
 * it cannot be split. */
static int split_one(const struct tensor *T, struct tclu *cl, size_t *nc, size_t ci, int *did)
{
	struct tclu *c = &cl[ci], a = { 0 }, b = { 0 };
	int cut;
	double lc = 0, rc_ = 0;
	int rc = split_time(T, c, &cut, &lc, &rc_);
	*did = 0;
	if (rc)
		return rc;
	int lights = c->nl >= 2;
	if (lights && (rc = split_lights(T, c, T->src->params->seed * 0x2545f4914f6cdd1dull + *nc,
					 &a, &b)) != 0)
		return rc;
	/* in lights unless a cut in time leaves strictly less: a still
	 * animation gains nothing in time, where lights are the only strata */
	if (cut >= 0 && (!lights || lc + rc_ < a.cost + b.cost)) {
		free(a.L);
		free(b.L);
		uint32_t *L2 = malloc((c->nl + 1) * sizeof(uint32_t));
		if (!L2)
			return -ENOMEM;
		memcpy(L2, c->L, c->nl * sizeof(uint32_t));
		cl[*nc] = (struct tclu){ .L = L2, .nl = c->nl, .t0 = cut + 1, .t1 = c->t1,
					 .cost = rc_, .rep = -1 };
		c->t1 = cut;
		c->cost = lc;
	} else if (lights) {
		free(c->L);
		*c = a;
		cl[*nc] = b;
	} else {
		return 0;
	}
	(*nc)++;
	*did = 1;
	return 0;
}

static int tensor_cluster(const struct tensor *T, struct tclu **out, size_t *nout)
{
	const struct lm_tensor_src *src = T->src;
	size_t budget = (size_t)src->params->columns, nc = 1;
	if (budget > T->n * (size_t)T->F)
		budget = T->n * (size_t)T->F;
	if (budget < 1)
		budget = 1;
	struct tclu *cl = calloc(budget + 1, sizeof(*cl));
	unsigned char *stuck = calloc(budget + 1, 1);
	int rc = -ENOMEM;
	if (!cl || !stuck)
		goto fail;
	/* all lights x all frames, first clustered in lights by MRCS over
	 * the whole tensor (its sampling and refinement, which top-down
	 * halving alone misses) into a share of the budget */
	struct tclu all = { .L = malloc((T->n + 1) * sizeof(uint32_t)), .nl = T->n, .t0 = 0,
			    .t1 = T->F - 1, .rep = -1 };
	if (!all.L)
		goto fail;
	for (size_t k = 0; k < T->n; k++)
		all.L[k] = (uint32_t)k;
	size_t k0 = (size_t)(budget * TENSOR_SEED_SHARE);
	if (k0 < 1)
		k0 = 1;
	if (k0 == 1 || T->n < 2) {
		cl[0] = all;
		if (cluster_cost(T, &cl[0]))
			goto fail;
	} else {
		rc = lights_cluster(T, &all, k0, src->params->seed ^ 0x5eed7e5eull, cl, &nc);
		free(all.L);
		if (rc)
			goto fail;
	}
	while (nc < budget) {
		size_t best = SIZE_MAX;
		for (size_t k = 0; k < nc; k++)
			if (!stuck[k] && (best == SIZE_MAX || cl[k].cost > cl[best].cost))
				best = k;
		if (best == SIZE_MAX || !(cl[best].cost > 0))
			break; /* nothing left to gain */
		int did;
		if ((rc = split_one(T, cl, &nc, best, &did)) != 0)
			goto fail;
		if (!did)
			stuck[best] = 1;
	}
	free(stuck);
	*out = cl;
	*nout = nc;
	return 0;
fail:
	if (rc == -ENOMEM)
		lm_seterr(src->err, src->errlen, "tensor: out of memory clustering");
	for (size_t k = 0; cl && k < nc; k++)
		free(cl[k].L);
	free(cl);
	free(stuck);
	return rc ? rc : -ENOMEM;
}

/* One light per cluster, drawn in proportion to a_j, weight A / a_j. */
static void tensor_reps(const struct tensor *T, struct tclu *cl, size_t nc, uint64_t seed)
{
	for (size_t k = 0; k < nc; k++) {
		struct tclu *c = &cl[k];
		double A = 0;
		for (size_t m = 0; m < c->nl; m++)
			for (int t = c->t0; t <= c->t1; t++)
				A += sqrt(T->w2[(size_t)t * T->n + c->L[m]]);
		c->rep = -1;
		if (!(A > 0))
			continue; /* no power, no row sees it: it adds nothing */
		lm_rng r;
		lm_rng_seed(&r, seed, STREAM_TENSOR_REPS + k);
		double u = lm_rng_double(&r) * A, acc = 0;
		for (size_t m = 0; m < c->nl; m++) {
			double a = 0;
			for (int t = c->t0; t <= c->t1; t++)
				a += sqrt(T->w2[(size_t)t * T->n + c->L[m]]);
			if (!(a > 0))
				continue;
			acc += a;
			c->rep = (int)c->L[m]; /* the last with a > 0 should rounding leave u >= acc */
			c->weight = (float)(A / a);
			if (u < acc)
				break;
		}
	}
}

/* ---- 3. columns ---- */

static int tensor_columns(const struct tensor *T, const struct tclu *cl, size_t nc)
{
	const struct lm_tensor_src *src = T->src;
	uint32_t *idx = malloc((nc + 1) * sizeof(*idx));
	float *w = malloc((nc + 1) * sizeof(*w));
	int rc = 0;
	if (!idx || !w) {
		rc = -ENOMEM;
		lm_seterr(src->err, src->errlen, "out of memory");
	}
	for (int t = 0; t < T->F && !rc; t++) {
		size_t m = 0;
		for (size_t k = 0; k < nc; k++)
			if (cl[k].rep >= 0 && cl[k].t0 <= t && t <= cl[k].t1) {
				idx[m] = (uint32_t)cl[k].rep;
				w[m++] = cl[k].weight;
			}
		struct lmi_job *j = NULL;
		if ((rc = src->open(src->ud, t, &j)) != 0)
			break;
		rc = lmi_job_columns(j, idx, w, m, 1, 0.45, 1.0, src->params->seed + (uint64_t)t);
		if (!rc)
			rc = lmi_job_publish(j, "done", 1.0, 0.0f, 1, 1);
		if (!rc) {
			j->stats->rows = T->R[t];
			j->stats->clusters = nc;
			j->stats->passes = 1;
			rc = src->done(src->ud, t, j);
		}
		src->close(src->ud, t, j);
	}
	free(idx);
	free(w);
	return rc;
}

int lmi_tensor_run(const struct lm_tensor_src *src)
{
	struct tensor T = { .src = src, .n = src->nvpls, .F = src->count };
	struct tclu *cl = NULL;
	size_t nc = 0, nf = (size_t)src->count;
	int rc = -ENOMEM;
	T.R = calloc(nf, sizeof(size_t));
	T.dim = calloc(nf, sizeof(size_t));
	T.red = calloc(nf, sizeof(float *));
	T.w2 = malloc((nf * T.n + 1) * sizeof(double));
	T.pn2 = malloc((nf * T.n + 1) * sizeof(double));
	T.power = malloc((nf * T.n + 1) * sizeof(float));
	if (!T.R || !T.dim || !T.red || !T.w2 || !T.pn2 || !T.power) {
		lm_seterr(src->err, src->errlen, "tensor: out of memory for %zu lights x %d frames",
			  T.n, T.F);
		goto out;
	}
	double t0 = lm_now();
	if ((rc = tensor_rows(&T)) != 0)
		goto out;
	double t1 = lm_now();
	tensor_norms(&T);
	if ((rc = tensor_cluster(&T, &cl, &nc)) != 0)
		goto out;
	tensor_reps(&T, cl, nc, src->params->seed ^ 0x7e5e0a5eull);
	if (src->stats) {
		double cost = 0;
		size_t maps = 0;
		for (size_t k = 0; k < nc; k++) {
			cost += cl[k].cost;
			maps += cl[k].rep >= 0 ? (size_t)(cl[k].t1 - cl[k].t0 + 1) : 0;
		}
		src->stats->clusters = nc;
		src->stats->cluster_cost = cost;
		src->stats->columns = maps;
		src->stats->t_rows = t1 - t0;
		src->stats->t_clustering = lm_now() - t1;
	}
	double t2 = lm_now();
	rc = tensor_columns(&T, cl, nc);
	if (src->stats)
		src->stats->t_columns = lm_now() - t2;
out:
	for (size_t k = 0; cl && k < nc; k++)
		free(cl[k].L);
	free(cl);
	tensor_release(&T);
	return rc;
}

/* ---- lm_render's one frame ---- */

static int one_open(void *ud, int index, struct lmi_job **j)
{
	(void)index;
	*j = ud;
	return 0;
}

static void one_close(void *ud, int index, struct lmi_job *j)
{
	(void)ud, (void)index, (void)j;
}

static int one_done(void *ud, int index, struct lmi_job *j)
{
	(void)ud, (void)index, (void)j;
	return 0;
}

int lmi_method_tensor(struct lmi_job *j)
{
	struct lm_render_stats st = { 0 };
	struct lm_tensor_src src = { .count = 1, .open = one_open, .close = one_close,
				     .done = one_done, .ud = j, .params = j->params,
				     .nvpls = j->vset->count, .err = j->err, .errlen = j->errlen,
				     .stats = &st };
	int rc = lmi_tensor_run(&src);
	j->stats->clusters = st.clusters;
	j->stats->cluster_cost = st.cluster_cost;
	j->stats->t_rows = st.t_rows;
	j->stats->t_clustering = st.t_clustering;
	j->stats->t_columns = st.t_columns;
	return rc;
}
