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
 *   3. the slice probe (lmi_slice_probe_build, lightslice_slices.c): each light's unshadowed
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
#include "lightslice_local.h"
#include "util.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define GROUP_BATCH 16

/* ---- per-slice refinement -------------------------------------------- */

struct ls {
	const struct lm_clustering *cl;
	const float *reduced;  /* n x dim */
	size_t n, dim, nslices;
	const uint32_t *nbr;   /* per slice: L row indices (itself first) */
	size_t L;              /* rows per slice */
	const struct lmi_slice_probe *probe; /* its pseudo-rows (LMI_PROBE_BUCKETS per slice) */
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
	const struct lmi_slice_probe *sp = x->probe;
	size_t R = 3 * x->L, D = R + LMI_PROBE_BUCKETS, n = x->n;
	const uint32_t *rows = &x->nbr[sl * x->L];
	for (size_t j = 0; j < n; j++) {
		float *lj = &s->loc[j * D];
		for (size_t l = 0; l < x->L; l++)
			for (int ch = 0; ch < 3; ch++)
				lj[3 * l + ch] = x->reduced[j * x->dim + 3 * rows[l] + ch];
		memset(lj + R, 0, LMI_PROBE_BUCKETS * sizeof(float));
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
	size_t n = x->n, D = 3 * x->L + LMI_PROBE_BUCKETS;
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

/* The rows of S slices (one random pixel of each) into *rowpix (S), and
 * each slice's L nearest slices by centroid, itself first, into *nbr
 * (S x L); both malloc'd.  0, or -ENOMEM. */
static int slice_rows(uint64_t seed, size_t S, size_t L, const uint32_t *spix,
		      const uint32_t *start, const float *cent, uint32_t **rowpix, uint32_t **nbr)
{
	uint32_t *rp = *rowpix = malloc((S ? S : 1) * sizeof(uint32_t));
	uint32_t *nbrs = *nbr = malloc((S ? S : 1) * L * sizeof(uint32_t));
	float *dist = malloc((S ? S : 1) * sizeof(float));
	if (!rp || !nbrs || !dist) {
		free(dist);
		return -ENOMEM;
	}
	lm_rng rng;
	lm_rng_seed(&rng, seed, 0x511c3u);
	for (size_t s = 0; s < S; s++)
		rp[s] = spix[start[s] + lm_rng_below(&rng, start[s + 1] - start[s])];
	for (size_t s = 0; s < S; s++) {
		uint32_t *nb = &nbrs[s * L];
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
	}
	free(dist);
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
	struct lmi_slice_probe sp = { 0 };
	int rc = 0;
	if (!group || !power)
		goto oom;
	long ns = lmi_lightslice_slices(j, p->slices, group, &cent, &spix, &start);
	if (ns < 0)
		goto oom;
	/* One random pixel per slice; the K nearest slices by centroid. */
	size_t S = (size_t)ns, K = (size_t)p->neighbours < S ? (size_t)p->neighbours : (S ? S - 1 : 0);
	size_t L = K + 1, dim = 3 * S;
	if (slice_rows(p->seed, S, L, spix, start, cent, &rowpix, &nbr))
		goto oom;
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
	if (lmi_slice_probe_build(j, group, S, L, &sp))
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
	lmi_slice_probe_free(&sp);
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
