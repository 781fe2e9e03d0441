/* oracle_raytrace.c -- the Embree visibility backend; see oracle.h.
 *
 * DESIGN: matrix entries are lm_shade (shade.h) times one occlusion ray
 * from the gather point towards the light, over (0, dist * (1 - 1e-4)) for
 * point-like VPLs (the VPL itself sits lm_surface_epsilon off its surface)
 * and (0, inf) for directional ones.  Columns accumulate into a double
 * image, pixel-major: each lm_parallel_for chunk owns a run of pixels and
 * loops over the requested columns, so no two threads write one pixel.
 * The double sum is compensated (hi + lo, Knuth's TwoSum per addition of a
 * batch): its value is the exact sum of the batches to about 2^-100, so it
 * does not depend on the order the batches came in, and a sum split into
 * parts and added back (lm_oracle_read_sum / load_sum: the farm's split
 * jobs) reads back the same floats as the whole.
 * Rows are split over (pixel, VPL) pairs the same way.  Invalid pixels
 * give 0.  Uses only the shared, read-only lm_bvh; no GL.
 * Shared columns trace one ray per pixel towards the representative and
 * shade every member unshadowed; group columns look the weight up by the
 * pixel's group.
 */
#include "oracle_local.h"
#include "bvh.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define RT_SHORTEN 1e-4f

struct rt_impl {
	double *accum; /* width*height*3: the sum's high parts */
	double *lo;    /* and its low parts (the rounding errors of accum) */
};

/* *hi + *lo += x, compensated: the rounding error of hi + x (exact, by
 * TwoSum) goes into lo. */
static inline void acc_add(double *hi, double *lo, double x)
{
	double s = *hi + x, bp = s - *hi;
	*lo += (*hi - (s - bp)) + (x - bp);
	*hi = s;
}

static int rt_init(struct lm_oracle *o, char *err, size_t errlen)
{
	if (!o->desc.bvh) {
		lm_seterr(err, errlen, "raytrace oracle: no BVH");
		return -EINVAL;
	}
	o->impl = calloc(1, sizeof(struct rt_impl));
	if (!o->impl) {
		lm_seterr(err, errlen, "raytrace oracle: out of memory");
		return -ENOMEM;
	}
	return 0;
}

static void rt_fini(struct lm_oracle *o)
{
	struct rt_impl *r = o->impl;
	if (r) {
		free(r->accum);
		free(r->lo);
	}
	free(r);
	o->impl = NULL;
}

static int rt_gbuffer_changed(struct lm_oracle *o)
{
	struct rt_impl *r = o->impl;
	size_t n = (size_t)o->width * o->height * 3;
	double *a = calloc(n ? n : 1, sizeof(double)), *lo = calloc(n ? n : 1, sizeof(double));
	if (!a || !lo) {
		free(a);
		free(lo);
		return -ENOMEM;
	}
	free(r->accum);
	free(r->lo);
	r->accum = a;
	r->lo = lo;
	return 0;
}

static int rt_vpls_changed(struct lm_oracle *o)
{
	(void)o;
	return 0;
}

static int rt_clear(struct lm_oracle *o)
{
	struct rt_impl *r = o->impl;
	if (r->accum) {
		memset(r->accum, 0, (size_t)o->width * o->height * 3 * sizeof(double));
		memset(r->lo, 0, (size_t)o->width * o->height * 3 * sizeof(double));
	}
	return 0;
}

/* The end of the shadow ray towards a light lm_shade put at dist. */
static float rt_tfar(float dist)
{
	return isinf(dist) ? INFINITY : dist * (1.0f - RT_SHORTEN);
}

struct rt_cols {
	const struct lm_oracle *o;
	const uint32_t *idx;
	const float *w;
	size_t n;
	double *accum, *lo;
	int grouped; /* w is per (column, pixel group): w[k * ngroups + group[p]] */
};

/* Pixels are taken RT_BLOCK at a time (a run of neighbours in the chunk);
 * for each column in turn the rays of those its light can reach
 * (lm_shade_test_points: the geometry) go to Embree as one coherent ray stream
 * (lm_bvh_occluded_stream), the BRDFs are evaluated (lm_shade_values_column)
 * only for the rays nothing blocks, and each pixel's sum adds the columns in
 * order, so the image does not depend on the block size.
 * Plain columns weigh column k by w[3k + ch]; group columns by
 * w[k * ngroups + group[p]] (0: no ray). */
#define RT_BLOCK 64
#define RT_ROW_BLOCK 256
static void rt_cols_chunk(void *ctx, size_t begin, size_t end)
{
	const struct rt_cols *c = ctx;
	const struct lm_oracle *o = c->o;
	size_t ng = o->ngroups;
	float dmin = o->desc.dmin;
	struct lm_shadow_ray ray[RT_BLOCK];
	struct lm_shade_geo geo[RT_BLOCK];
	double sum[RT_BLOCK][3];
	float wg[RT_BLOCK], val[RT_BLOCK][3];
	uint32_t valid[RT_BLOCK], cand[RT_BLOCK], lit[RT_BLOCK];
	for (size_t p0 = begin; p0 < end; p0 += RT_BLOCK) {
		size_t m = end - p0 < RT_BLOCK ? end - p0 : RT_BLOCK, nvalid = 0;
		const struct lm_gather *pt = o->points + p0;
		memset(sum, 0, sizeof(sum));
		for (size_t q = 0; q < m; q++)
			if (o->valid[p0 + q])
				valid[nvalid++] = (uint32_t)q;
		for (size_t k = 0; k < c->n; k++) {
			const struct lm_vpl *v = &o->vpls[c->idx[k]];
			const uint32_t *use = valid;
			size_t nuse = nvalid;
			if (c->grouped) {
				nuse = 0;
				for (size_t i = 0; i < nvalid; i++) {
					size_t q = valid[i];
					if ((wg[q] = c->w[k * ng + o->group[p0 + q]]) != 0)
						cand[nuse++] = (uint32_t)q;
				}
				use = cand;
			}
			size_t nr = lm_shade_test_points(v, pt, use, nuse, geo, lit);
			for (size_t i = 0; i < nr; i++) {
				lm_shadow_ray_set(&ray[i], pt[lit[i]].pos, geo[i].dir, rt_tfar(geo[i].dist));
				ray[i].id = lit[i];
			}
			if (!nr)
				continue;
			lm_bvh_occluded_stream(o->desc.bvh, ray, nr, 1);
			size_t nu = 0; /* the unblocked, in place */
			for (size_t i = 0; i < nr; i++)
				if (ray[i].tfar != -INFINITY) {
					geo[nu] = geo[i];
					lit[nu++] = ray[i].id;
				}
			lm_shade_values_column(v, pt, lit, geo, nu, dmin, val);
			for (size_t i = 0; i < nu; i++) {
				size_t q = lit[i];
				for (int ch = 0; ch < 3; ch++)
					sum[q][ch] += (double)(c->grouped ? wg[q] : c->w[3 * k + ch]) *
						      val[i][ch];
			}
		}
		for (size_t q = 0; q < m; q++)
			for (int ch = 0; ch < 3; ch++)
				acc_add(&c->accum[3 * (p0 + q) + ch], &c->lo[3 * (p0 + q) + ch],
					sum[q][ch]);
	}
}

static int rt_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n,
		      int grouped)
{
	struct rt_impl *r = o->impl;
	struct rt_cols c = { o, idx, w, n, r->accum, r->lo, grouped };
	if (!r->accum)
		return -EINVAL;
	if (n)
		lm_parallel_for((size_t)o->width * o->height, o->desc.threads, rt_cols_chunk, &c);
	return 0;
}

static int rt_add_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n)
{
	return rt_columns(o, idx, w, n, 0);
}

static int rt_read_image(struct lm_oracle *o, float *rgb)
{
	struct rt_impl *r = o->impl;
	size_t n = (size_t)o->width * o->height * 3;
	if (!r->accum)
		return -EINVAL;
	for (size_t i = 0; i < n; i++)
		rgb[i] = (float)(r->accum[i] + r->lo[i]);
	return 0;
}

static int rt_read_sum(struct lm_oracle *o, double *hi, double *lo)
{
	struct rt_impl *r = o->impl;
	size_t n = (size_t)o->width * o->height * 3;
	if (!r->accum)
		return -EINVAL;
	memcpy(hi, r->accum, n * sizeof(double));
	memcpy(lo, r->lo, n * sizeof(double));
	return 0;
}

static int rt_load_sum(struct lm_oracle *o, const double *hi, const double *lo)
{
	struct rt_impl *r = o->impl;
	size_t n = (size_t)o->width * o->height * 3;
	if (!r->accum)
		return -EINVAL;
	memcpy(r->accum, hi, n * sizeof(double));
	memcpy(r->lo, lo, n * sizeof(double));
	return 0;
}

struct rt_rows {
	const struct lm_oracle *o;
	const uint32_t *pixel;
	float *out;
};

/* Entries are taken RT_ROW_BLOCK at a time; the rays of the lit ones
 * (lm_shade_test_lights, over each run of one gather point) go to Embree as one incoherent stream, the unblocked
 * ones get their value (lm_shade_value) and the rest are zeroed. */
static void rt_rows_chunk(void *ctx, size_t begin, size_t end)
{
	const struct rt_rows *c = ctx;
	const struct lm_oracle *o = c->o;
	size_t nv = o->nvpls;
	if (!nv)
		return;
	size_t k = begin / nv, j = begin % nv;
	struct lm_shadow_ray ray[RT_ROW_BLOCK];
	struct lm_shade_geo geo[RT_ROW_BLOCK];
	uint32_t lit[RT_ROW_BLOCK], vj[RT_ROW_BLOCK];
	const struct lm_gather *pt[RT_ROW_BLOCK];
	for (size_t i0 = begin; i0 < end; i0 += RT_ROW_BLOCK) {
		size_t m = end - i0 < RT_ROW_BLOCK ? end - i0 : RT_ROW_BLOCK, nr = 0;
		memset(c->out + 3 * i0, 0, 3 * m * sizeof(float));
		/* the block's runs of one gather point */
		for (size_t i = i0; i < i0 + m;) {
			if (j == nv)
				j = 0, k++;
			size_t run = nv - j < i0 + m - i ? nv - j : i0 + m - i;
			uint32_t p = c->pixel[k];
			if (o->valid[p]) {
				const struct lm_gather *g = &o->points[p];
				size_t r = lm_shade_test_lights(g, o->vpls + j, run, geo + nr, lit);
				for (size_t t = 0; t < r; t++, nr++) {
					pt[nr] = g;
					vj[nr] = (uint32_t)(j + lit[t]);
					lm_shadow_ray_set(&ray[nr], g->pos, geo[nr].dir, rt_tfar(geo[nr].dist));
					ray[nr].id = (unsigned)(i - i0 + lit[t]);
				}
			}
			i += run;
			j += run;
		}
		if (!nr)
			continue;
		lm_bvh_occluded_stream(o->desc.bvh, ray, nr, 0);
		for (size_t r = 0; r < nr; r++)
			if (ray[r].tfar != -INFINITY)
				lm_shade_value(pt[r], &o->vpls[vj[r]], o->desc.dmin, &geo[r],
					       c->out + 3 * (i0 + ray[r].id));
	}
}

static int rt_rows(struct lm_oracle *o, const uint32_t *pixel, size_t n, float *out)
{
	struct rt_rows c = { o, pixel, out };
	lm_parallel_for(n * o->nvpls, o->desc.threads, rt_rows_chunk, &c);
	return 0;
}

/* Shared visibility: one ray per pixel towards the representative, then
 * the members' unshadowed values. */
struct rt_shared {
	const struct lm_oracle *o;
	const struct lm_vpl *rep;
	const uint32_t *members;
	const float *w;
	size_t n;
	double *accum, *lo;
};

static void rt_shared_chunk(void *ctx, size_t begin, size_t end)
{
	const struct rt_shared *c = ctx;
	const struct lm_oracle *o = c->o;
	for (size_t p = begin; p < end; p++) {
		if (!o->valid[p])
			continue;
		const struct lm_gather *g = &o->points[p];
		float val[3], dir[3], dist;
		if ((int)c->rep->type == LM_VPL_DIRECTIONAL) {
			if (lm_dot(g->nrm, c->rep->nrm) <= 0)
				continue;
			if (lm_bvh_occluded(o->desc.bvh, g->pos, c->rep->nrm, 0.0f, INFINITY))
				continue;
		} else {
			float d[3] = { c->rep->pos[0] - g->pos[0], c->rep->pos[1] - g->pos[1],
				       c->rep->pos[2] - g->pos[2] };
			float len = sqrtf(lm_dot(d, d));
			if (len <= 0)
				continue;
			for (int a = 0; a < 3; a++)
				d[a] /= len;
			if (lm_bvh_occluded(o->desc.bvh, g->pos, d, 0.0f, len * (1.0f - RT_SHORTEN)))
				continue;
		}
		double sum[3] = { 0, 0, 0 };
		for (size_t k = 0; k < c->n; k++) {
			if (!lm_shade(g, &o->vpls[c->members[k]], o->desc.dmin, val, dir, &dist))
				continue;
			for (int ch = 0; ch < 3; ch++)
				sum[ch] += (double)c->w[3 * k + ch] * val[ch];
		}
		for (int ch = 0; ch < 3; ch++)
			acc_add(&c->accum[3 * p + ch], &c->lo[3 * p + ch], sum[ch]);
	}
}

static int rt_add_shared_columns(struct lm_oracle *o, uint32_t rep, const uint32_t *members,
				 const float *w, size_t n)
{
	struct rt_impl *r = o->impl;
	struct rt_shared c = { o, &o->vpls[rep], members, w, n, r->accum, r->lo };
	if (!r->accum)
		return -EINVAL;
	if (n)
		lm_parallel_for((size_t)o->width * o->height, o->desc.threads, rt_shared_chunk, &c);
	return 0;
}

static int rt_groups_changed(struct lm_oracle *o)
{
	(void)o;
	return 0;
}

static int rt_add_group_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n)
{
	return rt_columns(o, idx, w, n, 1);
}

/* Sparse entries: runs of LM_BVH_PACKET consecutive entries as one
 * packet, each ray as rt_entry traces it. */
struct rt_vis {
	const struct lm_oracle *o;
	const uint32_t *point, *vpl;
	uint8_t *vis;
};

static void rt_vis_chunk(void *ctx, size_t begin, size_t end)
{
	const struct rt_vis *c = ctx;
	const struct lm_oracle *o = c->o;
	for (size_t k0 = begin; k0 < end; k0 += LM_BVH_PACKET) {
		size_t m = end - k0 < LM_BVH_PACKET ? end - k0 : LM_BVH_PACKET;
		float org[LM_BVH_PACKET][3], dir[LM_BVH_PACKET][3], tfar[LM_BVH_PACKET];
		unsigned char blocked[LM_BVH_PACKET], lit[LM_BVH_PACKET];
		int any = 0;
		for (size_t q = 0; q < m; q++) {
			uint32_t p = c->point[k0 + q];
			struct lm_shade_geo geo;
			tfar[q] = 0;
			lit[q] = o->valid[p] && lm_shade_test(&o->points[p], &o->vpls[c->vpl[k0 + q]], &geo);
			if (!lit[q])
				continue;
			memcpy(org[q], o->points[p].pos, sizeof(org[q]));
			memcpy(dir[q], geo.dir, sizeof(dir[q]));
			tfar[q] = rt_tfar(geo.dist);
			any = 1;
		}
		if (any)
			lm_bvh_occluded_packet(o->desc.bvh, m, (const float(*)[3])org,
					       (const float(*)[3])dir, tfar, blocked);
		for (size_t q = 0; q < m; q++)
			c->vis[k0 + q] = lit[q] && !blocked[q];
	}
}

static int rt_visibility(struct lm_oracle *o, const uint32_t *point, const uint32_t *vpl,
			 size_t n, uint8_t *vis)
{
	struct rt_vis c = { o, point, vpl, vis };
	lm_parallel_for(n, o->desc.threads, rt_vis_chunk, &c);
	return 0;
}

static int rt_add_values(struct lm_oracle *o, const uint32_t *point, const float *rgb, size_t n)
{
	struct rt_impl *r = o->impl;
	if (!r->accum)
		return -EINVAL;
	for (size_t k = 0; k < n; k++)
		for (int ch = 0; ch < 3; ch++)
			acc_add(&r->accum[3 * (size_t)point[k] + ch], &r->lo[3 * (size_t)point[k] + ch],
				(double)rgb[3 * k + ch]);
	return 0;
}

const struct lm_oracle_ops lm_oracle_raytrace_ops = {
	.name = "raytrace",
	.init = rt_init,
	.fini = rt_fini,
	.gbuffer_changed = rt_gbuffer_changed,
	.vpls_changed = rt_vpls_changed,
	.clear = rt_clear,
	.add_columns = rt_add_columns,
	.read_image = rt_read_image,
	.read_sum = rt_read_sum,
	.load_sum = rt_load_sum,
	.rows = rt_rows,
	.add_shared_columns = rt_add_shared_columns,
	.groups_changed = rt_groups_changed,
	.add_group_columns = rt_add_group_columns,
	.visibility = rt_visibility,
	.add_values = rt_add_values,
};
