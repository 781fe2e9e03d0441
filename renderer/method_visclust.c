/* method_visclust.c -- visibility clustering (Davidovic et al. 2010; the
 * course notes; docs/design.md, "The methods"): shading from every VPL, visibility
 * from cluster representatives.
 *
 *   1. rows: `rows` stratified pixels (as MRCS); the oracle gives the
 *      shadowed entries A_ij, shade.c the unshadowed S_ij, so the reduced
 *      visibility is V_ij = sum_c A_ij,c / sum_c S_ij,c (0 where S = 0) and
 *      the shading weight s_ij = |S_ij|^2;
 *   2. clustering, top-down: cluster C with representative r costs
 *          cost(C) = sum_{j in C} err_j(r),  err_j(r) = sum_i s_ij (V_ij - V_ir)^2,
 *      the squared L2 (Frobenius) error of the reduced matrix when every
 *      light of C takes r's visibility.  The costliest cluster is split by
 *      two-medoid iterations: seeds r and the member with the largest
 *      err_j(r); each member goes to the seed that approximates it better;
 *      each side takes the best of a few candidate medoids.  Until
 *      `shadowmaps` clusters.  Clusters of cost 0 (lights no row sees) are
 *      split in space (longest axis, median) once every costed cluster is
 *      exhausted, so unseen lights still get nearby visibility.
 *      Directional VPLs never share a cluster with point-like ones.
 *   3. exploitation: every VPL shades every pixel with its cluster
 *      representative's shadow map (lmi_job_shared_clusters): one shadow
 *      map per cluster.  Biased (visibility approximation), one pass.
 */
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define CANDIDATES 6
#define MEDOID_ITERS 2

struct vc {
	size_t n, R;
	const float *vis, *s2; /* [j * R + i] */
	const struct lm_vpl *vpls;
	uint32_t *perm;        /* clusters are runs of perm */
	unsigned char *side;
	lm_rng rng;
};

struct vc_cluster {
	uint32_t begin, end, rep;
	double cost;
};

static double err_j(const struct vc *v, uint32_t j, uint32_t r)
{
	const float *vj = &v->vis[(size_t)j * v->R], *vr = &v->vis[(size_t)r * v->R];
	const float *sj = &v->s2[(size_t)j * v->R];
	double e = 0;
	for (size_t i = 0; i < v->R; i++) {
		double d = (double)vj[i] - vr[i];
		e += sj[i] * d * d;
	}
	return e;
}

static double cluster_cost(const struct vc *v, uint32_t b, uint32_t e, uint32_t r)
{
	double c = 0;
	for (uint32_t k = b; k < e; k++)
		c += err_j(v, v->perm[k], r);
	return c;
}

/* The best of `seed` and a few random members as the medoid of [b, e). */
static void best_medoid(struct vc *v, struct vc_cluster *c, uint32_t seed)
{
	uint32_t m = c->end - c->begin;
	c->rep = seed;
	c->cost = cluster_cost(v, c->begin, c->end, seed);
	for (int t = 0; t < CANDIDATES && m > 1; t++) {
		uint32_t r = v->perm[c->begin + lm_rng_below(&v->rng, m)];
		if (r == c->rep)
			continue;
		double k = cluster_cost(v, c->begin, c->end, r);
		if (k < c->cost) {
			c->cost = k;
			c->rep = r;
		}
	}
}

/* Moves the members with side[k - b] == 0 to the front; returns the split. */
static uint32_t partition(struct vc *v, uint32_t b, uint32_t e)
{
	uint32_t lo = b;
	for (uint32_t k = b; k < e; k++)
		if (!v->side[k - b]) {
			uint32_t t = v->perm[lo];
			unsigned char s = v->side[lo - b];
			v->perm[lo] = v->perm[k];
			v->side[lo - b] = 0;
			v->perm[k] = t;
			v->side[k - b] = s;
			lo++;
		}
	return lo;
}

static int cmp_float_key(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return x < y ? -1 : x > y;
}

/* Splits c into c and *out; returns 0 if it cannot (a single light). */
static int split(struct vc *v, struct vc_cluster *c, struct vc_cluster *out)
{
	uint32_t b = c->begin, e = c->end, m = e - b;
	if (m < 2)
		return 0;
	uint32_t mid = b, sa = c->rep, sb = c->rep;
	if (c->cost > 0) {
		double worst = -1;
		for (uint32_t k = b; k < e; k++) {
			double x = err_j(v, v->perm[k], sa);
			if (x > worst) {
				worst = x;
				sb = v->perm[k];
			}
		}
		for (int it = 0; it < MEDOID_ITERS; it++) {
			for (uint32_t k = b; k < e; k++) {
				uint32_t j = v->perm[k];
				v->side[k - b] = j == sb || (j != sa && err_j(v, j, sb) < err_j(v, j, sa));
			}
			mid = partition(v, b, e);
			if (mid == b || mid == e)
				break;
			struct vc_cluster l = { b, mid, 0, 0 }, r = { mid, e, 0, 0 };
			best_medoid(v, &l, sa);
			best_medoid(v, &r, sb);
			sa = l.rep;
			sb = r.rep;
		}
	}
	if (mid == b || mid == e) {
		/* No cost to lower (or no separation): split in space. */
		float lo[3] = { INFINITY, INFINITY, INFINITY }, hi[3] = { -INFINITY, -INFINITY, -INFINITY };
		for (uint32_t k = b; k < e; k++) {
			const float *p = (int)v->vpls[v->perm[k]].type == LM_VPL_DIRECTIONAL
						 ? v->vpls[v->perm[k]].nrm : v->vpls[v->perm[k]].pos;
			for (int a = 0; a < 3; a++) {
				lo[a] = fminf(lo[a], p[a]);
				hi[a] = fmaxf(hi[a], p[a]);
			}
		}
		int ax = 0;
		for (int a = 1; a < 3; a++)
			if (hi[a] - lo[a] > hi[ax] - lo[ax])
				ax = a;
		struct { float key; uint32_t j; } *kv = malloc(m * sizeof(*kv));
		if (!kv)
			return -ENOMEM;
		for (uint32_t k = b; k < e; k++) {
			const struct lm_vpl *l = &v->vpls[v->perm[k]];
			kv[k - b].key = ((int)l->type == LM_VPL_DIRECTIONAL ? l->nrm : l->pos)[ax];
			kv[k - b].j = v->perm[k];
		}
		qsort(kv, m, sizeof(*kv), cmp_float_key);
		for (uint32_t k = 0; k < m; k++)
			v->perm[b + k] = kv[k].j;
		free(kv);
		mid = b + m / 2;
		sa = v->perm[b + lm_rng_below(&v->rng, mid - b)];
		sb = v->perm[mid + lm_rng_below(&v->rng, e - mid)];
	}
	c->end = mid;
	*out = (struct vc_cluster){ mid, e, 0, 0 };
	best_medoid(v, c, sa);
	best_medoid(v, out, sb);
	return 1;
}

/* Index of the cluster to split next: the costliest, or where every cost
 * is 0 the largest; -1 when every cluster is one light.  A linear scan:
 * budgets are thousands, not millions. */
static long pick(const struct vc_cluster *cl, size_t nc)
{
	long best = -1;
	for (size_t c = 0; c < nc; c++) {
		if (cl[c].end - cl[c].begin < 2)
			continue;
		if (best < 0 || cl[c].cost > cl[best].cost ||
		    (cl[c].cost == cl[best].cost &&
		     cl[c].end - cl[c].begin > cl[best].end - cl[best].begin))
			best = (long)c;
	}
	return best;
}

/* Phase 1: R rows (v->R) at pix, split into visibility v->vis and
 * shading weight v->s2 (both malloc'd, [j * R + i]; the caller frees
 * them, also on error). */
static int visclust_rows(struct lmi_job *j, struct vc *v, const uint32_t *pix, size_t R)
{
	const struct lm_render_params *p = j->params;
	size_t n = v->n;
	int rc = 0;
	float *reduced = malloc((n * 3 * R > 0 ? n * 3 * R : 1) * sizeof(float));
	float *vis = malloc((n * R > 0 ? n * R : 1) * sizeof(float));
	float *s2 = malloc((n * R > 0 ? n * R : 1) * sizeof(float));
	v->R = R;
	v->vis = vis;
	v->s2 = s2;
	if (!reduced || !vis || !s2) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	if (R && (rc = lmi_job_explore(j, pix, R, reduced)) != 0)
		goto out;
	/* Split every entry into visibility and shading. */
	for (size_t i = 0; i < R; i++) {
		const struct lm_gather *g = &j->gbuf->points[pix[i]];
		for (size_t k = 0; k < n; k++) {
			float s[3], dir[3], dist, *a = &reduced[k * 3 * R + 3 * i];
			float vv = 0, ss = 0;
			if (lm_shade(g, &j->vset->vpls[k], p->dmin, s, dir, &dist)) {
				float sa = s[0] + s[1] + s[2];
				ss = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
				vv = sa > 0 ? fminf(1.0f, fmaxf(0.0f, (a[0] + a[1] + a[2]) / sa)) : 0;
			}
			vis[k * R + i] = vv;
			s2[k * R + i] = ss;
		}
	}
out:
	free(reduced);
	return rc;
}

/* Phase 2: point-like lights and directional ones as two initial clusters
 * (v->perm: point-like first), then splits of the costliest until budget
 * clusters or none splits.  *nc: the clusters in cl. */
static int visclust_cluster(struct lmi_job *j, struct vc *v, struct vc_cluster *cl,
			    size_t budget, size_t *nc_out)
{
	size_t n = v->n, npt = 0, nc = 0;
	int rc;
	lm_rng_seed(&v->rng, j->params->seed, 0x715c1u);
	for (size_t k = 0; k < n; k++)
		if ((int)v->vpls[k].type != LM_VPL_DIRECTIONAL)
			v->perm[npt++] = (uint32_t)k;
	for (size_t k = 0, d = npt; k < n; k++)
		if ((int)v->vpls[k].type == LM_VPL_DIRECTIONAL)
			v->perm[d++] = (uint32_t)k;
	if (npt) {
		cl[nc] = (struct vc_cluster){ 0, (uint32_t)npt, 0, 0 };
		best_medoid(v, &cl[nc], v->perm[lm_rng_below(&v->rng, (uint32_t)npt)]);
		nc++;
	}
	if (n > npt) {
		cl[nc] = (struct vc_cluster){ (uint32_t)npt, (uint32_t)n, 0, 0 };
		best_medoid(v, &cl[nc], v->perm[npt + lm_rng_below(&v->rng, (uint32_t)(n - npt))]);
		nc++;
	}
	*nc_out = nc;
	while (nc < budget) {
		long c = pick(cl, nc);
		if (c < 0)
			break;
		if (split(v, &cl[c], &cl[nc]) < 0) {
			lm_seterr(j->err, j->errlen, "out of memory");
			return -ENOMEM;
		}
		*nc_out = ++nc;
		if ((nc & 63) == 0 && (rc = lmi_job_report(j, "clustering", 0.3 + 0.05 * nc / budget)))
			return rc;
	}
	return 0;
}

/* The clusters as runs of members (offsets[0 .. nc]) with their
 * representatives; stats: the clusters and their total cost. */
static void visclust_flatten(struct lmi_job *j, const struct vc *v, const struct vc_cluster *cl,
			     size_t nc, uint32_t *offsets, uint32_t *members, uint32_t *reps)
{
	double total = 0;
	for (size_t c = 0; c < nc; c++)
		total += cl[c].cost;
	j->stats->clusters = nc;
	j->stats->cluster_cost = total;
	offsets[0] = 0;
	for (size_t c = 0; c < nc; c++) {
		uint32_t m = cl[c].end - cl[c].begin;
		memcpy(&members[offsets[c]], &v->perm[cl[c].begin], m * sizeof(uint32_t));
		offsets[c + 1] = offsets[c] + m;
		reps[c] = cl[c].rep;
	}
}

int lmi_method_visclust(struct lmi_job *j)
{
	int first = lmi_method_preview(j); /* a first image before the rows (method_local.h) */
	if (first)
		return first;
	const struct lm_render_params *p = j->params;
	size_t n = j->vset->count, budget = (size_t)p->shadowmaps, nc = 0;
	struct vc v = { .n = n, .vpls = j->vset->vpls };
	uint32_t *pix = malloc(2 * (size_t)p->rows * sizeof(*pix));
	struct vc_cluster *cl = NULL;
	uint32_t *offsets = NULL, *reps = NULL, *members = NULL;
	int rc = 0;
	v.perm = malloc((n ? n : 1) * sizeof(uint32_t));
	v.side = malloc(n ? n : 1);
	if (budget > n)
		budget = n ? n : 1;
	cl = malloc((budget + 2) * sizeof(*cl));
	if (!pix || !v.perm || !v.side || !cl)
		goto oom;
	size_t R = lmi_job_pick_rows(j, p->rows, p->seed, pix);
	j->stats->rows = R;
	double t = lm_now();
	if ((rc = visclust_rows(j, &v, pix, R)) != 0)
		goto out;
	j->stats->t_rows = lm_now() - t;
	if ((rc = lmi_job_cpu_stage(j, "clustering", 0.3)) != 0)
		goto out;
	t = lm_now();
	if ((rc = visclust_cluster(j, &v, cl, budget, &nc)) != 0)
		goto out;
	j->stats->t_clustering = lm_now() - t;
	offsets = malloc((nc + 1) * sizeof(*offsets));
	reps = malloc((nc ? nc : 1) * sizeof(*reps));
	members = malloc((n ? n : 1) * sizeof(*members));
	if (!offsets || !reps || !members)
		goto oom;
	visclust_flatten(j, &v, cl, nc, offsets, members, reps);
	rc = lmi_job_shared_pass(j, offsets, members, nc, reps, 1, 0.35);
	goto out;
oom:
	lm_seterr(j->err, j->errlen, "out of memory");
	rc = -ENOMEM;
out:
	free(pix);
	free((float *)v.vis);
	free((float *)v.s2);
	free(cl);
	free(offsets);
	free(reps);
	free(members);
	free(v.perm);
	free(v.side);
	return rc;
}
