/* lightslice_slices.c -- LightSlice's gather-point slices and its slice
 * probe (lightslice_local.h): steps 1 and 3 of method_lightslice.c's
 * list.  The slicing is completion's too (lmi_lightslice_slices,
 * method_local.h).  Runs on the job's thread (the probe's evaluation
 * fans out on lm_parallel_for). */
#include "kdtree.h"
#include "lightslice_local.h"
#include "scene.h"
#include "shade.h"
#include "util.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NORMAL_SCALE 0.3f
/* The nearest gather points each light is evaluated at (the probe's
 * pseudo-rows: LMI_PROBE_BUCKETS).  What they buy: bench/TUNING.md. */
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

/* ---- the slice probe (lightslice_local.h) ----------------------------- */

void lmi_slice_probe_free(struct lmi_slice_probe *sp)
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
	return (uint8_t)((z >> 32) % LMI_PROBE_BUCKETS);
}

/* The per-slice CSR of the evaluated entries (scaled to row units) and
 * each light's norm.  npix[s]: the slice's pixels (its points' filter
 * weights summed), weight[p] point p's share of its pixel. */
static int probe_gather(struct lmi_slice_probe *sp, const struct probe_eval *pe, size_t n, size_t S,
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
int lmi_slice_probe_build(const struct lmi_job *j, const uint32_t *group, size_t S, size_t L,
			  struct lmi_slice_probe *sp)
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
