/* method_lightslice.c -- LightSlice (Ou and Pellacini 2011; the course
 * notes; docs/design.md, "The methods"): a global clustering of the lights, refined
 * differently in every slice of the gather points.
 *
 *   1. slices: the valid pixels are cut by a kd-tree over (position /
 *      scene diagonal, NORMAL_SCALE * normal), always splitting the most
 *      populous leaf at the median of its widest dimension, into `slices`
 *      leaves;
 *   2. rows: one random pixel per slice (the reduced matrix has one row
 *      per slice, cluster.h's layout);
 *   3. the slice probe (slice_probe_build): each light's unshadowed
 *      entries at its nearest gather points, given to those points'
 *      slices as pseudo-rows -- the local light that rows miss (a lamp or
 *      bounce a few centimetres from a corner's samples);
 *   4. global clustering: lm_cluster_mrcs_local into columns / 2 clusters,
 *      with the probe's norm as each light's measured local part;
 *   5. per slice (lm_parallel_for over slices): the rows of the slice and
 *      of its `neighbours` nearest slices (by centroid), and the slice's
 *      probe pseudo-rows, form the local reduced columns -- one row alone
 *      is too little to cluster, as the notes say.  The costliest cluster
 *      under the MRCS cost of the local
 *      columns is split along a random direction at the best sweep
 *      position (median where no position lowers the cost) until the slice
 *      has `columns` clusters or no cluster has local cost;
 *   6. representatives: in slice s, member j of cluster C is drawn with
 *      probability q_j / Q_C, q_j = 0.8 wL_j / WL_C + 0.2 g_j / G_C (wL the
 *      local norm, g the global norm, or the power where the cluster has
 *      no global norm), weight Q_C / q_j: unbiased per slice, and no
 *      member is left out where the few local rows miss it.  The draw is
 *      an exponential race with ONE random number per light and pass
 *      shared by every slice (key E_j / q_j, E_j ~ Exp(1)): each slice
 *      still draws with its own probabilities, but slices with similar
 *      ones pick the same light, and a light picked by several slices is
 *      one shadow map (lm_oracle_add_group_columns, a weight per slice);
 *   7. passes as in MRCS: new races over the same slices and rows.
 */
#include "cluster.h"
#include "kdtree.h"
#include "method_local.h"
#include "scene.h"
#include "shade.h"
#include "util.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NORMAL_SCALE 0.3f
#define GROUP_BATCH 16
/* The slice probe (slice_probe_build): the pseudo-rows per slice, and the
 * nearest gather points each light is evaluated at.  What they buy:
 * bench/TUNING.md. */
#define PROBE_BUCKETS 8
#define PROBE_K 16

/* ---- slicing ---------------------------------------------------------- */

static int cmp_by_dim(const void *a, const void *b, void *ctx)
{
	const float *feat = ctx; /* pre-offset by the dimension */
	float x = feat[6 * *(const uint32_t *)a], y = feat[6 * *(const uint32_t *)b];
	return x < y ? -1 : x > y;
}

/* Cuts the valid pixels into at most S slices; group[i] the slice of pixel
 * i (0 for invalid ones), centroids (6 floats per slice).  Returns the
 * slice count, or -ENOMEM. */
long lmi_lightslice_slices(const struct lmi_job *j, int S, uint32_t *group, float **cent_out,
			  uint32_t **pix_out, uint32_t **start_out)
{
	const struct lm_gbuffer *g = j->gbuf;
	size_t npix = g->count, nv = 0; /* every gather point (gbuffer.h), not only pixels */
	float diag = lm_scene_diagonal(j->scene);
	if (!(diag > 0))
		diag = 1;
	float *feat = malloc(npix * 6 * sizeof(float));
	uint32_t *pix = malloc((npix ? npix : 1) * sizeof(uint32_t));
	uint32_t *start = malloc(((size_t)S + 1) * sizeof(uint32_t));
	float *cent = calloc((size_t)S * 6, sizeof(float));
	if (!feat || !pix || !start || !cent) {
		free(feat);
		free(pix);
		free(start);
		free(cent);
		return -ENOMEM;
	}
	for (size_t i = 0; i < npix; i++) {
		group[i] = 0;
		if (!g->valid[i])
			continue;
		for (int a = 0; a < 3; a++) {
			feat[6 * i + a] = g->points[i].pos[a] / diag;
			feat[6 * i + 3 + a] = NORMAL_SCALE * g->points[i].nrm[a];
		}
		pix[nv++] = (uint32_t)i;
	}
	/* Leaves are runs [start[s], start[s+1]) of pix. */
	long ns = nv ? 1 : 0;
	start[0] = 0;
	start[1] = (uint32_t)nv;
	while (ns < S) {
		long best = -1;
		for (long s = 0; s < ns; s++)
			if (start[s + 1] - start[s] >= 2 &&
			    (best < 0 || start[s + 1] - start[s] > start[best + 1] - start[best]))
				best = s;
		if (best < 0)
			break;
		uint32_t b = start[best], e = start[best + 1];
		float lo[6], hi[6];
		for (int d = 0; d < 6; d++)
			lo[d] = FLT_MAX, hi[d] = -FLT_MAX;
		for (uint32_t k = b; k < e; k++)
			for (int d = 0; d < 6; d++) {
				float x = feat[6 * pix[k] + d];
				lo[d] = fminf(lo[d], x);
				hi[d] = fmaxf(hi[d], x);
			}
		int dim = 0;
		for (int d = 1; d < 6; d++)
			if (hi[d] - lo[d] > hi[dim] - lo[dim])
				dim = d;
		qsort_r(&pix[b], e - b, sizeof(uint32_t), cmp_by_dim, feat + dim);
		memmove(&start[best + 2], &start[best + 1], (size_t)(ns - best) * sizeof(uint32_t));
		start[best + 1] = b + (e - b) / 2;
		ns++;
	}
	for (long s = 0; s < ns; s++) {
		for (uint32_t k = start[s]; k < start[s + 1]; k++) {
			group[pix[k]] = (uint32_t)s;
			for (int d = 0; d < 6; d++)
				cent[6 * s + d] += feat[6 * pix[k] + d];
		}
		for (int d = 0; d < 6; d++)
			cent[6 * s + d] /= (float)(start[s + 1] - start[s]);
	}
	free(feat);
	*cent_out = cent;
	*pix_out = pix;
	*start_out = start;
	return ns;
}

/* ---- the slice probe -------------------------------------------------- */

/* What the rows miss of local light: a light next to a surface lights a
 * few pixels brightly (the 1/d^2 of its nearest points, clamped at dmin)
 * that none of a slice's rows is likely to be, and drawn through its
 * small row norm it is a splotch of a huge weight.  So each light is
 * evaluated, unshadowed (shade.h), at its PROBE_K nearest valid gather
 * points (kd-tree; every sample, not only pixel centres), and each value
 * goes to the slice of its point as a pseudo-row entry of that light:
 * one of PROBE_BUCKETS buckets by a hash of the point (lights that light
 * different points point different ways), in the units of the slice's
 * rows (a point is weight / npix of the slice, a row L / npix: times
 * weight L / npix).
 * Directional lights are not local and get none.  Stored per slice (CSR
 * over slices) for refine_slice. */
struct slice_probe {
	uint32_t *start;  /* S + 1: slice s's entries are [start[s], start[s+1]) */
	uint32_t *light;  /* per entry, in light order within a slice */
	uint8_t *slot;    /* per entry: its bucket */
	float *val;       /* per entry */
	float *norm;      /* n: the light's probe norm in the units of the reduced
			   * matrix (one row per slice), lm_cluster_mrcs_local's */
};

static void slice_probe_free(struct slice_probe *sp)
{
	free(sp->start);
	free(sp->light);
	free(sp->slot);
	free(sp->val);
	free(sp->norm);
}

struct probe_eval {
	const struct lm_vpl *vpls;
	const struct lm_gather *pts; /* the probed gather points (compact) */
	const uint32_t *pix;         /* their indices among the job's points */
	struct lm_kdtree *tree;
	size_t k;
	float dmin;
	uint32_t *hit;               /* n x k: a gather point, or UINT32_MAX */
	float *val;                  /* n x k: |unshadowed RGB entry| */
};

static void probe_eval_chunk(void *ctx, size_t b, size_t e)
{
	const struct probe_eval *pe = ctx;
	uint32_t idx[PROBE_K];
	float d2[PROBE_K];
	for (size_t v = b; v < e; v++) {
		const struct lm_vpl *l = &pe->vpls[v];
		size_t m = 0;
		if ((int)l->type != LM_VPL_DIRECTIONAL)
			m = lm_kdtree_knn(pe->tree, l->pos, pe->k, idx, d2);
		for (size_t q = 0; q < pe->k; q++) {
			float out[3], dir[3], dist;
			pe->hit[v * pe->k + q] = UINT32_MAX;
			if (q >= m || !lm_shade(&pe->pts[idx[q]], l, pe->dmin, out, dir, &dist))
				continue;
			float x = sqrtf(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]);
			if (x > 0 && isfinite(x)) {
				pe->hit[v * pe->k + q] = pe->pix[idx[q]];
				pe->val[v * pe->k + q] = x;
			}
		}
	}
}

/* A gather point's bucket: splitmix64's finaliser, so neighbours scatter. */
static uint8_t probe_bucket(uint32_t pixel)
{
	uint64_t z = (uint64_t)pixel * 0x9e3779b97f4a7c15ull;
	z ^= z >> 31;
	z *= 0xbf58476d1ce4e5b9ull;
	z ^= z >> 29;
	return (uint8_t)((z >> 32) % PROBE_BUCKETS);
}

/* The per-slice CSR of the evaluated entries (scaled to row units) and
 * each light's norm.  npix[s]: the slice's pixels (its points' filter
 * weights summed), weight[p] point p's share of its pixel. */
static int probe_gather(struct slice_probe *sp, const struct probe_eval *pe, size_t n, size_t S,
			const uint32_t *group, const float *weight, const double *npix, size_t L)
{
	size_t tot = 0, ne = n * pe->k;
	if (!(sp->start = calloc(S + 1, sizeof(uint32_t))) ||
	    !(sp->norm = calloc(n ? n : 1, sizeof(float))))
		return -ENOMEM;
	for (size_t e = 0; e < ne; e++)
		if (pe->hit[e] != UINT32_MAX) {
			sp->start[group[pe->hit[e]] + 1]++;
			tot++;
		}
	for (size_t s = 0; s < S; s++)
		sp->start[s + 1] += sp->start[s];
	sp->light = malloc((tot ? tot : 1) * sizeof(uint32_t));
	sp->slot = malloc((tot ? tot : 1) * sizeof(uint8_t));
	sp->val = malloc((tot ? tot : 1) * sizeof(float));
	uint32_t *fill = malloc((S ? S : 1) * sizeof(uint32_t));
	if (!sp->light || !sp->slot || !sp->val || !fill) {
		free(fill);
		return -ENOMEM;
	}
	memcpy(fill, sp->start, S * sizeof(uint32_t));
	for (size_t v = 0; v < n; v++) {
		double sq = 0;
		for (size_t q = 0; q < pe->k; q++) {
			uint32_t p = pe->hit[v * pe->k + q];
			if (p == UINT32_MAX)
				continue;
			uint32_t s = group[p], at = fill[s]++;
			double share = weight[p] / (npix[s] > 0 ? npix[s] : 1);
			sp->light[at] = (uint32_t)v;
			sp->slot[at] = probe_bucket(p);
			sp->val[at] = (float)(pe->val[v * pe->k + q] * share * (double)L);
			sq += (pe->val[v * pe->k + q] * share) * (pe->val[v * pe->k + q] * share);
		}
		sp->norm[v] = (float)sqrt(sq);
	}
	free(fill);
	return 0;
}

/* Builds *sp (zeroed first) over the valid gather points of the slices
 * (group[point]), every sample: the extra samples of edge pixels are
 * where lights in corners sit closest; L rows per slice.  Returns 0 or -ENOMEM (then the
 * caller frees *sp). */
static int slice_probe_build(const struct lmi_job *j, const uint32_t *group, size_t S, size_t L,
			     struct slice_probe *sp)
{
	const struct lm_gbuffer *g = j->gbuf;
	size_t n = j->vset->count, np = 0, npx = g->count;
	struct lm_gather *pts = malloc((npx ? npx : 1) * sizeof(*pts));
	float *pos = malloc((npx ? npx : 1) * 3 * sizeof(float));
	uint32_t *pix = malloc((npx ? npx : 1) * sizeof(uint32_t));
	double *npix = calloc(S ? S : 1, sizeof(double));
	struct probe_eval pe = { .vpls = j->vset->vpls, .pts = pts, .pix = pix,
				 .dmin = j->params->dmin };
	int rc = -ENOMEM;
	memset(sp, 0, sizeof(*sp));
	if (!pts || !pos || !pix || !npix)
		goto out;
	for (size_t i = 0; i < npx; i++) {
		if (!g->valid[i])
			continue;
		npix[group[i]] += g->weight[i];
		pts[np] = g->points[i];
		memcpy(&pos[3 * np], g->points[i].pos, 3 * sizeof(float));
		pix[np++] = (uint32_t)i;
	}
	pe.k = np < PROBE_K ? np : PROBE_K;
	size_t ne = n && pe.k ? n * pe.k : 1;
	pe.hit = malloc(ne * sizeof(uint32_t));
	pe.val = malloc(ne * sizeof(float));
	if (!pe.hit || !pe.val || (np && !(pe.tree = lm_kdtree_create(pos, np, 3))))
		goto out;
	if (pe.k)
		lm_parallel_for(n, j->params->threads, probe_eval_chunk, &pe);
	rc = probe_gather(sp, &pe, n, S, group, g->weight, npix, L);
out:
	lm_kdtree_destroy(pe.tree);
	free(pts);
	free(pos);
	free(pix);
	free(npix);
	free(pe.hit);
	free(pe.val);
	return rc;
}

/* ---- per-slice refinement -------------------------------------------- */

struct ls {
	const struct lm_clustering *cl;
	const float *reduced;  /* n x dim */
	size_t n, dim, nslices;
	const uint32_t *nbr;   /* per slice: L row indices (itself first) */
	size_t L;              /* rows per slice */
	const struct slice_probe *probe; /* its pseudo-rows (PROBE_BUCKETS per slice) */
	size_t budget;         /* clusters per slice */
	const float *power;
	const float *race;     /* n: E_j ~ Exp(1), this pass */
	uint64_t seed;
	uint32_t *out_rep;     /* nslices x budget (UINT32_MAX: none) */
	float *out_w;
	int failed;
};

struct lc { uint32_t b, e, global; double cost; };

struct scratch {
	uint32_t *perm;
	float *loc;    /* n x D local columns */
	double *wl;    /* n local norms */
	struct { float key; uint32_t j; } *kv;
	double *sum;
	struct lc *cls;
	float *dir;
};

static double local_cost(const struct scratch *s, size_t D, uint32_t b, uint32_t e, double *sum)
{
	double W = 0, n2 = 0;
	memset(sum, 0, D * sizeof(double));
	for (uint32_t k = b; k < e; k++) {
		uint32_t j = s->perm[k];
		W += s->wl[j];
		for (size_t d = 0; d < D; d++)
			sum[d] += s->loc[(size_t)j * D + d];
	}
	for (size_t d = 0; d < D; d++)
		n2 += sum[d] * sum[d];
	double c = W * W - n2;
	return c > 0 ? c : 0;
}

static int cmp_kv(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return x < y ? -1 : x > y;
}

/* Splits cls[c] (cost > 0, >= 2 members) into cls[c] and cls[nc]. */
static void split_local(struct scratch *s, size_t D, struct lc *cls, size_t c, size_t nc,
			lm_rng *rng)
{
	uint32_t b = cls[c].b, e = cls[c].e, m = e - b;
	for (size_t d = 0; d < D; d++) { /* Gaussian direction (Box-Muller) */
		double u1 = lm_rng_double(rng) + 1e-12, u2 = lm_rng_double(rng);
		s->dir[d] = (float)(sqrt(-2 * log(u1)) * cos(2 * M_PI * u2));
	}
	for (uint32_t k = 0; k < m; k++) {
		uint32_t j = s->perm[b + k];
		double pr = 0;
		for (size_t d = 0; d < D; d++)
			pr += s->loc[(size_t)j * D + d] * s->dir[d];
		s->kv[k].key = s->wl[j] > 0 ? (float)(pr / s->wl[j]) : 0;
		s->kv[k].j = j;
	}
	qsort(s->kv, m, sizeof(*s->kv), cmp_kv);
	for (uint32_t k = 0; k < m; k++)
		s->perm[b + k] = s->kv[k].j;
	/* Sweep: left sums grow, right = total - left. */
	double *tot = s->sum, *left = s->sum + D;
	double Wt = 0, best = cls[c].cost, Wl = 0;
	uint32_t cut = 0;
	for (uint32_t k = b; k < e; k++)
		Wt += s->wl[s->perm[k]];
	local_cost(s, D, b, e, tot);
	memset(left, 0, D * sizeof(double));
	for (uint32_t k = 1; k < m; k++) {
		uint32_t j = s->perm[b + k - 1];
		Wl += s->wl[j];
		double nl = 0, nr = 0;
		for (size_t d = 0; d < D; d++) {
			left[d] += s->loc[(size_t)j * D + d];
			double r = tot[d] - left[d];
			nl += left[d] * left[d];
			nr += r * r;
		}
		double cst = (Wl * Wl - nl) + ((Wt - Wl) * (Wt - Wl) - nr);
		if (cst < best) {
			best = cst;
			cut = k;
		}
	}
	if (!cut)
		cut = m / 2;
	cls[nc] = (struct lc){ b + cut, e, cls[c].global, 0 };
	cls[c].e = b + cut;
	cls[c].cost = local_cost(s, D, cls[c].b, cls[c].e, s->sum);
	cls[nc].cost = local_cost(s, D, cls[nc].b, cls[nc].e, s->sum);
}

static void refine_slice(const struct ls *x, struct scratch *s, size_t sl)
{
	const struct lm_clustering *cl = x->cl;
	const struct slice_probe *sp = x->probe;
	size_t R = 3 * x->L, D = R + PROBE_BUCKETS, n = x->n;
	const uint32_t *rows = &x->nbr[sl * x->L];
	for (size_t j = 0; j < n; j++) {
		float *lj = &s->loc[j * D];
		for (size_t l = 0; l < x->L; l++)
			for (int ch = 0; ch < 3; ch++)
				lj[3 * l + ch] = x->reduced[j * x->dim + 3 * rows[l] + ch];
		memset(lj + R, 0, PROBE_BUCKETS * sizeof(float));
	}
	for (uint32_t e = sp->start[sl]; e < sp->start[sl + 1]; e++) {
		float *x0 = &s->loc[sp->light[e] * D + R + sp->slot[e]];
		*x0 = sqrtf(*x0 * *x0 + sp->val[e] * sp->val[e]);
	}
	for (size_t j = 0; j < n; j++) {
		double w2 = 0;
		for (size_t d = 0; d < D; d++)
			w2 += (double)s->loc[j * D + d] * s->loc[j * D + d];
		s->wl[j] = sqrt(w2);
	}
	memcpy(s->perm, cl->members, n * sizeof(uint32_t));
	size_t nc = cl->nclusters;
	for (size_t c = 0; c < nc; c++) {
		s->cls[c] = (struct lc){ cl->offsets[c], cl->offsets[c + 1], (uint32_t)c, 0 };
		s->cls[c].cost = local_cost(s, D, s->cls[c].b, s->cls[c].e, s->sum);
	}
	lm_rng rng;
	lm_rng_seed(&rng, x->seed, 0x511ceu + sl);
	while (nc < x->budget) {
		long best = -1;
		for (size_t c = 0; c < nc; c++)
			if (s->cls[c].cost > 0 && s->cls[c].e - s->cls[c].b >= 2 &&
			    (best < 0 || s->cls[c].cost > s->cls[best].cost))
				best = (long)c;
		if (best < 0)
			break;
		split_local(s, D, s->cls, (size_t)best, nc, &rng);
		nc++;
	}
	/* Representatives: the shared exponential race. */
	uint32_t *orep = &x->out_rep[sl * x->budget];
	float *ow = &x->out_w[sl * x->budget];
	for (size_t c = 0; c < x->budget; c++)
		orep[c] = UINT32_MAX, ow[c] = 0;
	for (size_t c = 0; c < nc; c++) {
		uint32_t b = s->cls[c].b, e = s->cls[c].e;
		double WL = 0, G = 0, P = 0;
		for (uint32_t k = b; k < e; k++) {
			uint32_t j = s->perm[k];
			WL += s->wl[j];
			G += cl->norm ? cl->norm[j] : 0;
			P += x->power ? x->power[j] : 1;
		}
		int use_g = G > 0;
		double Gs = use_g ? G : P;
		double best = INFINITY, qbest = 0, Q = 0;
		uint32_t rep = UINT32_MAX;
		for (uint32_t k = b; k < e; k++) {
			uint32_t j = s->perm[k];
			double gj = use_g ? cl->norm[j] : (x->power ? x->power[j] : 1);
			double q = (WL > 0 ? 0.8 * s->wl[j] / WL : 0) +
				   (Gs > 0 ? (WL > 0 ? 0.2 : 1.0) * gj / Gs : 0);
			if (WL <= 0 && Gs <= 0)
				q = 1;
			Q += q;
			if (q > 0 && x->race[j] / q < best) {
				best = x->race[j] / q;
				qbest = q;
				rep = j;
			}
		}
		if (rep != UINT32_MAX) {
			orep[c] = rep;
			ow[c] = (float)(Q / qbest);
		}
	}
}

static void refine_chunk(void *ctx, size_t begin, size_t end)
{
	struct ls *x = ctx;
	size_t n = x->n, D = 3 * x->L + PROBE_BUCKETS;
	struct scratch s = { 0 };
	s.perm = malloc(n * sizeof(uint32_t));
	s.loc = malloc(n * D * sizeof(float));
	s.wl = malloc(n * sizeof(double));
	s.kv = malloc(n * sizeof(*s.kv));
	s.sum = malloc(2 * D * sizeof(double));
	s.cls = malloc((x->budget + x->cl->nclusters + 1) * sizeof(struct lc));
	s.dir = malloc(D * sizeof(float));
	if (!s.perm || !s.loc || !s.wl || !s.kv || !s.sum || !s.cls || !s.dir)
		x->failed = 1;
	else
		for (size_t sl = begin; sl < end; sl++)
			refine_slice(x, &s, sl);
	free(s.perm);
	free(s.loc);
	free(s.wl);
	free(s.kv);
	free(s.sum);
	free(s.cls);
	free(s.dir);
}

/* ---- the method ------------------------------------------------------- */

struct pair { uint32_t rep, slice; float w; };

static int cmp_pair(const void *a, const void *b)
{
	const struct pair *x = a, *y = b;
	if (x->rep != y->rep)
		return x->rep < y->rep ? -1 : 1;
	return x->slice < y->slice ? -1 : x->slice > y->slice;
}

/* A batch of render_pairs: distinct columns d (pairs first[d] ..
 * first[d+1]), each with its weight in every slice. */
struct pair_batch {
	const struct pair *pr;
	const uint32_t *first;
	size_t ns;
	float *w; /* GROUP_BATCH * ns */
};

static int add_pairs(void *ud, struct lmi_job *j, const uint32_t *items, size_t b)
{
	const struct pair_batch *pb = ud;
	uint32_t idx[GROUP_BATCH];
	memset(pb->w, 0, b * pb->ns * sizeof(float));
	for (size_t k = 0; k < b; k++) {
		uint32_t d = items[k];
		idx[k] = pb->pr[pb->first[d]].rep;
		for (uint32_t q = pb->first[d]; q < pb->first[d + 1]; q++)
			pb->w[k * pb->ns + pb->pr[q].slice] += pb->pr[q].w;
	}
	int rc = lm_oracle_add_group_columns(j->oracle, idx, pb->w, b);
	if (rc) {
		lm_seterr(j->err, j->errlen, "rendering slice columns failed (%d)", rc);
		return rc;
	}
	j->stats->columns += b;
	return 0;
}

/* Renders the pairs (sorted by rep) as distinct columns in a random
 * order, GROUP_BATCH at a time, publishing progressive images
 * (lmi_job_batches).  The slices (group) are set on the oracle here, after
 * taking the device: a leased one may have served another job since the
 * rows. */
static int render_pairs(struct lmi_job *j, const uint32_t *group, const struct pair *pr,
			size_t np, size_t ns, int pass, double f0, double f1, uint64_t seed,
			size_t *ndistinct)
{
	size_t nd = 0;
	uint32_t *first = malloc((np + 1) * sizeof(uint32_t));
	float *w = malloc(GROUP_BATCH * ns * sizeof(float));
	int rc = 0;
	if (!first || !w) {
		rc = -ENOMEM;
		lm_seterr(j->err, j->errlen, "out of memory");
		goto out;
	}
	for (size_t k = 0; k < np; k++)
		if (!k || pr[k].rep != pr[k - 1].rep)
			first[nd++] = (uint32_t)k;
	first[nd] = (uint32_t)np;
	*ndistinct = nd;
	if ((rc = lmi_job_device_acquire(j)) != 0)
		goto out;
	if ((rc = lm_oracle_set_pixel_groups(j->oracle, group, ns ? ns : 1)) != 0) {
		lm_seterr(j->err, j->errlen, "setting the slices failed (%d)", rc);
		goto out;
	}
	/* The distinct columns shuffled (their run starts move together). */
	struct pair_batch pb = { pr, first, ns, w };
	rc = lmi_job_batches(j, nd, GROUP_BATCH, seed, 0x0de5u, pass, f0, f1, add_pairs, &pb);
out:
	free(first);
	free(w);
	return rc;
}

/* The global clustering's poll (cluster.h): progress across 0.30-0.35 of
 * the job, and its cancel. */
static int poll_global(void *ud, double fraction)
{
	return lmi_job_report(ud, "clustering", 0.30 + 0.05 * fraction) != 0;
}

/* One pass: a fresh race of the lights (the pass's seed), each slice's
 * clusters refined from its neighbours' rows, then the (light, slice)
 * pairs rendered.  Its refinement time adds to t_clustering, its
 * rendering to tcol. */
struct ls_pass {
	struct ls x;           /* the pass-independent part */
	const uint32_t *group;
	struct pair *pairs;
	float *race;
	double tcol;
};

static int lightslice_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0,
			   double f1)
{
	struct ls_pass *lp = ud;
	size_t S = lp->x.nslices, budget = lp->x.budget;
	lm_rng rr;
	lm_rng_seed(&rr, seed, 0x7ace5u);
	for (size_t k = 0; k < lp->x.n; k++)
		lp->race[k] = (float)-log1p(-lm_rng_double(&rr));
	double tc = lm_now();
	struct ls x = lp->x;
	x.race = lp->race;
	x.seed = seed;
	lm_parallel_for(S, j->params->threads, refine_chunk, &x);
	if (x.failed) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	size_t np = 0;
	for (size_t s = 0; s < S; s++)
		for (size_t c = 0; c < budget; c++)
			if (x.out_rep[s * budget + c] != UINT32_MAX)
				lp->pairs[np++] = (struct pair){ x.out_rep[s * budget + c], (uint32_t)s,
								 x.out_w[s * budget + c] };
	qsort(lp->pairs, np, sizeof(*lp->pairs), cmp_pair);
	j->stats->t_clustering += lm_now() - tc;
	size_t nd = 0;
	double t0 = lm_now();
	int rc = render_pairs(j, lp->group, lp->pairs, np, S ? S : 1, pass, f0, f1, seed, &nd);
	if (rc != 0)
		return rc;
	lp->tcol += lm_now() - t0;
	j->stats->clusters = nd; /* distinct columns (shadow maps) of the last pass */
	return 0;
}

int lmi_method_lightslice(struct lmi_job *j)
{
	int first = lmi_method_preview(j); /* a first image before the rows (method_local.h) */
	if (first)
		return first;
	const struct lm_render_params *p = j->params;
	size_t n = j->vset->count, npix = j->gbuf->count; /* gather points */
	struct lm_clustering cl = LM_CLUSTERING_INIT;
	uint32_t *group = malloc(npix * sizeof(uint32_t)), *spix = NULL, *start = NULL;
	uint32_t *rowpix = NULL, *nbr = NULL, *orep = NULL;
	float *cent = NULL, *reduced = NULL, *power = lmi_job_vpl_powers(j), *race = NULL;
	float *ow = NULL;
	struct pair *pairs = NULL;
	struct slice_probe sp = { 0 };
	int rc = 0;
	if (!group || !power)
		goto oom;
	long ns = lmi_lightslice_slices(j, p->slices, group, &cent, &spix, &start);
	if (ns < 0)
		goto oom;
	/* One random pixel per slice; the K nearest slices by centroid. */
	size_t S = (size_t)ns, K = (size_t)p->neighbours < S ? (size_t)p->neighbours : (S ? S - 1 : 0);
	size_t L = K + 1, dim = 3 * S;
	rowpix = malloc((S ? S : 1) * sizeof(uint32_t));
	nbr = malloc((S ? S : 1) * L * sizeof(uint32_t));
	if (!rowpix || !nbr)
		goto oom;
	lm_rng rng;
	lm_rng_seed(&rng, p->seed, 0x511c3u);
	for (size_t s = 0; s < S; s++)
		rowpix[s] = spix[start[s] + lm_rng_below(&rng, start[s + 1] - start[s])];
	for (size_t s = 0; s < S; s++) {
		uint32_t *nb = &nbr[s * L];
		float *dist = malloc(S * sizeof(float));
		if (!dist)
			goto oom;
		for (size_t q = 0; q < S; q++) {
			float d = 0;
			for (int a = 0; a < 6; a++)
				d += (cent[6 * s + a] - cent[6 * q + a]) * (cent[6 * s + a] - cent[6 * q + a]);
			dist[q] = q == s ? -1 : d;
		}
		for (size_t l = 0; l < L; l++) { /* L smallest, itself first */
			size_t bi = 0;
			for (size_t q = 1; q < S; q++)
				if (dist[q] < dist[bi])
					bi = q;
			nb[l] = (uint32_t)bi;
			dist[bi] = FLT_MAX;
		}
		free(dist);
	}
	j->stats->rows = S;
	reduced = malloc((n * dim > 0 ? n * dim : 1) * sizeof(float));
	if (!reduced)
		goto oom;
	double tr = lm_now();
	if (S && (rc = lmi_job_explore(j, rowpix, S, reduced)) != 0)
		goto out;
	j->stats->t_rows = lm_now() - tr;
	if ((rc = lmi_job_cpu_stage(j, "clustering", 0.3)) != 0)
		goto out;
	double tc = lm_now();
	if (slice_probe_build(j, group, S, L, &sp))
		goto oom;
	size_t budget = (size_t)p->columns, gbudget = budget / 2 ? budget / 2 : 1;
	struct lm_cluster_poll poll = { poll_global, j };
	rc = lm_cluster_mrcs_poll(reduced, n, dim, gbudget, power, sp.norm, p->seed, p->threads,
				  j->progress ? &poll : NULL, &cl, j->err, j->errlen);
	if (rc)
		goto out;
	if (budget < cl.nclusters)
		budget = cl.nclusters;
	j->stats->cluster_cost = cl.total_cost;
	orep = malloc((S ? S : 1) * budget * sizeof(uint32_t));
	ow = malloc((S ? S : 1) * budget * sizeof(float));
	race = malloc((n ? n : 1) * sizeof(float));
	pairs = malloc((S ? S : 1) * budget * sizeof(*pairs));
	if (!orep || !ow || !race || !pairs)
		goto oom;
	j->stats->t_clustering = lm_now() - tc;
	struct ls_pass lp = { .x = { .cl = &cl, .reduced = reduced, .n = n, .dim = dim,
				     .nslices = S, .nbr = nbr, .L = L, .probe = &sp, .budget = budget,
				     .power = power, .out_rep = orep, .out_w = ow },
			      .group = group, .pairs = pairs, .race = race };
	rc = lmi_job_passes(j, 0.35, lightslice_pass, &lp, &lp.tcol);
	goto out;
oom:
	lm_seterr(j->err, j->errlen, "out of memory");
	rc = -ENOMEM;
out:
	slice_probe_free(&sp);
	lm_clustering_release(&cl);
	free(group);
	free(spix);
	free(start);
	free(cent);
	free(rowpix);
	free(nbr);
	free(reduced);
	free(power);
	free(race);
	free(orep);
	free(ow);
	free(pairs);
	return rc;
}
