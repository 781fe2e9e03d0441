/* vpl_emit.c -- the VPL tracer's emitters and how their particles and
 * direct samples start; see vpl.c for the paths and the budget.
 *
 * DESIGN
 *   Emitters.  Every light becomes an emitter with a scalar power (mean over
 *   RGB, in W) used to choose particle origins: point 4 pi I, spot
 *   2 pi (1 - cos_outer) I (the cone it is sampled in), directional/sun
 *   E pi R^2 and sky L 2 pi pi R^2 through a disk of the bounding sphere's
 *   radius R, and all emissive triangles together as one emitter of power
 *   sum pi L A (front faces only), with a CDF over its triangles.  Inside
 *   a triangle with an emissive texture the point follows the texture
 *   (texel cells, below); elsewhere it is uniform.  So an area sample's
 *   power is P_area / K_area times its radiance over its bound: the same
 *   for every sample of an untextured or NEAREST-textured emitter, equal
 *   on average otherwise.
 *
 *   Area and sky direct samples, particle starts: see vpl.c's DESIGN
 *   (Direct budget, Indirect VPLs, Animations).
 */
#include "vpl_local.h"
#include "bvh.h"
#include "gbuffer.h"
#include "scene.h"
#include "texture.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define VPL_STREAM_AREA 0xffffffffffff0001ull
#define VPL_STREAM_SKY 0xffffffffffff0002ull

static double radical_inverse2(uint32_t i)
{
	i = (i << 16) | (i >> 16);
	i = ((i & 0x00ff00ffu) << 8) | ((i & 0xff00ff00u) >> 8);
	i = ((i & 0x0f0f0f0fu) << 4) | ((i & 0xf0f0f0f0u) >> 4);
	i = ((i & 0x33333333u) << 2) | ((i & 0xccccccccu) >> 2);
	i = ((i & 0x55555555u) << 1) | ((i & 0xaaaaaaaau) >> 1);
	return i * (1.0 / 4294967296.0);
}

static void tri_point(const struct lm_scene *s, uint32_t tri, float u1, float u2, float p[3],
		      float bary[2])
{
	const uint32_t *ix = s->indices + 3 * (size_t)tri;
	float su = sqrtf(u1);
	float w0 = 1.0f - su, w1 = su * (1.0f - u2), w2 = su * u2;
	bary[0] = w1;
	bary[1] = w2;
	for (int k = 0; k < 3; k++)
		p[k] = w0 * s->positions[3 * ix[0] + k] + w1 * s->positions[3 * ix[1] + k] +
		       w2 * s->positions[3 * ix[2] + k];
}

/* The triangle's mean emitted radiance: its factor, or with an emissive
 * texture the mean over VPL_EMIT_GRID^2 equal sub-triangles' centroids
 * (a regular barycentric grid; exact for a nearest-sampled texture whose
 * texel edges fall on the grid). */
#define VPL_EMIT_GRID 16
static void tri_mean_emission(const struct lm_scene *s, uint32_t tri, float out[3])
{
	const struct lm_material *m = &s->materials[s->tri_material ? s->tri_material[tri] : 0];
	memcpy(out, m->emissive, 3 * sizeof(float));
	if (m->emission.index < 0 || !(m->emissive[0] > 0 || m->emissive[1] > 0 || m->emissive[2] > 0))
		return;
	const int n = VPL_EMIT_GRID;
	double acc[3] = { 0, 0, 0 };
	for (int i = 0; i < n; i++)
		for (int j = 0; i + j < n; j++)
			for (int up = 0; up < 2; up++) {
				if (up && i + j >= n - 1)
					continue;
				float o = up ? 2.0f / 3.0f : 1.0f / 3.0f, e[3];
				lm_scene_emission(s, tri, (i + o) / n, (j + o) / n, 0.0f, e);
				for (int c = 0; c < 3; c++)
					acc[c] += e[c];
			}
	for (int c = 0; c < 3; c++)
		out[c] = (float)(acc[c] / ((double)n * n));
}

/* ---- textured emitters: the point follows the texture ----
 *
 * A triangle with an emissive texture is cut by the texel grid of the
 * texture's base level (the level emission is read at), in texture space
 * (after KHR_texture_transform, wrap modes applied per texel).  Each cell
 * (a texel for NEAREST magnification, else the square between four texel
 * centres, over which the bilinear value is their blend) clipped to the
 * triangle gets the weight M a: a its clipped area, M the mean-RGB
 * radiance of its texel, or the largest of its four (a bound: bilinear
 * light is nowhere brighter).  A point is drawn by choosing a cell by
 * weight, a fan triangle of its clipped polygon by area and a uniform
 * point in that; its density in texture space is M / W (W the
 * triangle's summed weight), so its weight against a uniform point is
 * (W / A_uv) / M, and a cell with M = 0 (black texels) is never chosen.
 * With NEAREST the triangle's power is exact, pi A W / A_uv, and every
 * sample carries the same power; with bilinear the weight L(p) / M <= 1
 * keeps the sum right on average.  A triangle whose bounding box holds
 * more than EMIT_CELLS_TRI cells is cut into blocks of B x B texels
 * instead (B = 2, 4 ... 64, the smallest that fits; the footprint's mip
 * level, with the block's largest texel as its bound, not the mip's
 * mean): points then follow the texture at that resolution, and those
 * falling on black texels of a mixed block carry no light (the sum stays
 * right).  A triangle over EMIT_SCAN_TRI texels, or once the scene's
 * cells pass EMIT_CELLS_MAX or their texels EMIT_SCAN_MAX, keeps uniform
 * points weighted by their radiance. */
#define EMIT_CELLS_TRI (1u << 16)
#define EMIT_CELLS_MAX ((size_t)1 << 21)
#define EMIT_SCAN_TRI ((double)(1 << 22))
#define EMIT_SCAN_MAX ((size_t)1 << 25)

struct emit_cell {
	int32_t x, y; /* the cell's corner in blocks: texel (x B, y B), + 0.5 for bilinear */
	float M;      /* its bound */
	double cdf;   /* cumulative M a within its triangle */
};

struct emit_tri {
	float mean;   /* mean-RGB radiance over the triangle (acdf's weight) */
	int linear;   /* cells between texel centres */
	int B;        /* block side in texels (1: single texels) */
	size_t first; /* cells[first, first + count); count 0: uniform points */
	uint32_t count;
	double W, auv; /* summed weight, texture-space area (texels^2) */
};

/* Tri's emission texture and its corners in texels; 0 without one. */
static int tex_corners(const struct lm_scene *s, uint32_t tri, const struct lm_texref **rr,
		       const struct lm_texture **tt, const float **fac, double T[3][2])
{
	const struct lm_material *m = &s->materials[s->tri_material ? s->tri_material[tri] : 0];
	const struct lm_texref *r = &m->emission;
	if (r->index < 0 || (size_t)r->index >= s->ntextures)
		return 0;
	const struct lm_texture *t = &s->textures[r->index];
	const float *uv = r->texcoord == 1 && s->uvs1 ? s->uvs1 : s->uvs;
	if (!t->rgba || t->width <= 0 || t->height <= 0 || !uv)
		return 0;
	const uint32_t *ix = s->indices + 3 * (size_t)tri;
	for (int k = 0; k < 3; k++) {
		float u = uv[2 * ix[k]], v = uv[2 * ix[k] + 1];
		T[k][0] = ((double)r->xf[0] * u + (double)r->xf[1] * v + r->xf[2]) * t->width;
		T[k][1] = ((double)r->xf[3] * u + (double)r->xf[4] * v + r->xf[5]) * t->height;
		if (!isfinite(T[k][0]) || !isfinite(T[k][1]))
			return 0;
	}
	*rr = r;
	*tt = t;
	*fac = m->emissive;
	return 1;
}

static double orient2(const double a[2], const double b[2], const double c[2])
{
	return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
}

/* The square of side side at (x0, y0) clipped to triangle T into P (at
 * most 7 corners); returns their count. */
static int clip_cell(const double T[3][2], double x0, double y0, double side, double P[8][2])
{
	double x1 = x0 + side, y1 = y0 + side;
	double Q[8][2] = { { x0, y0 }, { x1, y0 }, { x1, y1 }, { x0, y1 } };
	double sg = orient2(T[0], T[1], T[2]) > 0 ? 1.0 : -1.0;
	int n = 4;
	double (*a)[2] = Q, (*b)[2] = P;
	for (int e = 0; e < 3 && n; e++) {
		const double *p = T[e], *q = T[(e + 1) % 3];
		int m = 0;
		for (int i = 0; i < n && m < 7; i++) {
			const double *u = a[i], *v = a[(i + 1) % n];
			double du = sg * orient2(p, q, u), dv = sg * orient2(p, q, v);
			if (du >= 0) {
				b[m][0] = u[0];
				b[m++][1] = u[1];
			}
			if ((du >= 0) != (dv >= 0) && m < 7) {
				double f = du / (du - dv);
				b[m][0] = u[0] + f * (v[0] - u[0]);
				b[m++][1] = u[1] + f * (v[1] - u[1]);
			}
		}
		double (*t)[2] = a;
		a = b;
		b = t;
		n = m;
	}
	if (a != P)
		memcpy(P, a, (size_t)n * sizeof(P[0]));
	return n;
}

/* The polygon's fan areas (from corner 0) into fan; returns their sum. */
static double fan_areas(const double P[8][2], int n, double fan[8])
{
	double sum = 0.0;
	for (int i = 1; i + 1 < n; i++)
		sum += fan[i] = fabs(orient2(P[0], P[i], P[i + 1])) * 0.5;
	return sum;
}

/* The bound M of the cell whose first texel is (x, y): the largest mean
 * RGB of factor * texel over its n x n texels (n = B, or B + 1 for a
 * bilinear cell, which blends the texels at its corners). */
static double cell_bound(const struct lm_texture *t, const struct lm_texref *r, const float *fac,
			 int x, int y, int n)
{
	double best = 0.0;
	for (int j = 0; j < n; j++)
		for (int i = 0; i < n; i++) {
			float px[4];
			lm_texture_texel(t, r, x + i, y + j, 1, px);
			double e = (fac[0] * px[0] + fac[1] * px[1] + fac[2] * px[2]) / 3.0;
			best = e > best ? e : best;
		}
	return best;
}

/* The block side for T's bounding box lo..hi (texels, offset applied):
 * the smallest power of two up to 64 whose cells fit EMIT_CELLS_TRI, or
 * 0 where none does or the box is over EMIT_SCAN_TRI texels. */
static int block_side(const double T[3][2], double off, double lo[2], double hi[2])
{
	double tx = 1.0;
	for (int k = 0; k < 2; k++)
		tx *= ceil(fmax(T[0][k], fmax(T[1][k], T[2][k])) - off) -
		      floor(fmin(T[0][k], fmin(T[1][k], T[2][k])) - off);
	if (!(tx <= EMIT_SCAN_TRI))
		return 0;
	for (int B = 1; B <= 64; B *= 2) {
		for (int k = 0; k < 2; k++) {
			lo[k] = floor((fmin(T[0][k], fmin(T[1][k], T[2][k])) - off) / B);
			hi[k] = ceil((fmax(T[0][k], fmax(T[1][k], T[2][k])) - off) / B);
		}
		if ((hi[0] - lo[0]) * (hi[1] - lo[1]) <= EMIT_CELLS_TRI)
			return B;
	}
	return 0;
}

/* Triangle tri's cells appended to c->cells, its record into et.
 * Returns 0 (et->count 0 where it keeps uniform points) or -ENOMEM. */
static int tri_cells(struct vpl_ctx *c, uint32_t tri, struct emit_tri *et)
{
	const struct lm_texref *r;
	const struct lm_texture *t;
	const float *fac;
	double T[3][2];
	et->count = 0;
	if (!tex_corners(c->s, tri, &r, &t, &fac, T))
		return 0;
	et->linear = !r->mag_nearest;
	et->auv = fabs(orient2(T[0], T[1], T[2])) * 0.5;
	double off = et->linear ? 0.5 : 0.0, lo[2], hi[2];
	int B = et->B = block_side(T, off, lo, hi);
	double nc = B ? (hi[0] - lo[0]) * (hi[1] - lo[1]) : 0.0;
	if (!B || !(et->auv > 1e-9) || c->ncells + nc > EMIT_CELLS_MAX ||
	    c->scanned + nc * B * B > EMIT_SCAN_MAX)
		return 0;
	c->scanned += (size_t)(nc * B * B);
	if (c->ncells + (size_t)nc > c->capcells) {
		size_t cap = 2 * c->capcells + (size_t)nc + 64;
		struct emit_cell *n = realloc(c->cells, cap * sizeof(*n));
		if (!n)
			return -ENOMEM;
		c->cells = n;
		c->capcells = cap;
	}
	et->first = c->ncells;
	double W = 0.0;
	for (int y = (int)lo[1]; y < (int)hi[1]; y++)
		for (int x = (int)lo[0]; x < (int)hi[0]; x++) {
			double P[8][2], fan[8];
			int n = clip_cell(T, (double)x * B + off, (double)y * B + off, B, P);
			double a = n >= 3 ? fan_areas(P, n, fan) : 0.0;
			double M = a > 0.0 ? cell_bound(t, r, fac, x * B, y * B, B + et->linear) : 0.0;
			if (!(M * a > 0.0))
				continue;
			W += M * a;
			c->cells[c->ncells++] = (struct emit_cell){ x, y, (float)M, W };
		}
	et->count = (uint32_t)(c->ncells - et->first);
	et->W = W;
	return 0;
}

/* A point on area triangle i: a cell chosen by uc, its fan triangle by
 * what is left of uc, the point by that and u2 (uniform points: tri_point
 * (u1, u2)).  Writes the point, its barycentrics and radiance; returns
 * its weight against a uniform point (1 for those). */
static double emit_point(const struct vpl_ctx *c, size_t i, double uc, float u1, float u2,
			 float p[3], float bary[2], float L[3])
{
	const struct lm_scene *s = c->s;
	const struct emit_tri *et = &c->etri[i];
	uint32_t tri = c->atri[i];
	const struct lm_texref *r;
	const struct lm_texture *t;
	const float *fac;
	double T[3][2];
	if (!et->count || !tex_corners(s, tri, &r, &t, &fac, T)) {
		tri_point(s, tri, u1, u2, p, bary);
		lm_scene_emission(s, tri, bary[0], bary[1], 0.0f, L);
		return 1.0;
	}
	const struct emit_cell *cl = c->cells + et->first;
	double u = fmin(fmax(uc, 0.0), 1.0) * et->W;
	size_t k = 0, n = et->count;
	while (n > 1) { /* the first cell whose cdf exceeds u */
		size_t h = n / 2;
		if (cl[k + h - 1].cdf <= u) {
			k += h;
			n -= h;
		} else {
			n = h;
		}
	}
	double lo = k ? cl[k - 1].cdf : 0.0, f = (u - lo) / (cl[k].cdf - lo);
	double off = et->linear ? 0.5 : 0.0, P[8][2], fan[8];
	int B = et->B;
	int np = clip_cell(T, (double)cl[k].x * B + off, (double)cl[k].y * B + off, B, P);
	double area = fan_areas(P, np, fan), acc = 0.0;
	int j = 1;
	f = fmin(fmax(f, 0.0), 1.0) * area;
	while (j + 2 < np && acc + fan[j] < f)
		acc += fan[j++];
	double g = fan[j] > 0.0 ? fmin(fmax((f - acc) / fan[j], 0.0), 1.0) : 0.5;
	double su = sqrt(g), w1 = su * (1.0 - u2), w2 = su * u2, q[2];
	for (int d = 0; d < 2; d++)
		q[d] = (1.0 - su) * P[0][d] + w1 * P[j][d] + w2 * P[j + 1][d];
	/* texture space back to the triangle's barycentrics */
	double e1[2] = { T[1][0] - T[0][0], T[1][1] - T[0][1] };
	double e2[2] = { T[2][0] - T[0][0], T[2][1] - T[0][1] };
	double dq[2] = { q[0] - T[0][0], q[1] - T[0][1] }, det = e1[0] * e2[1] - e1[1] * e2[0];
	double b1 = (dq[0] * e2[1] - dq[1] * e2[0]) / det, b2 = (e1[0] * dq[1] - e1[1] * dq[0]) / det;
	b1 = fmin(fmax(b1, 0.0), 1.0);
	b2 = fmin(fmax(b2, 0.0), 1.0 - b1);
	const uint32_t *ix = s->indices + 3 * (size_t)tri;
	bary[0] = (float)b1;
	bary[1] = (float)b2;
	for (int d = 0; d < 3; d++)
		p[d] = (float)((1.0 - b1 - b2) * s->positions[3 * ix[0] + d] +
			       b1 * s->positions[3 * ix[1] + d] + b2 * s->positions[3 * ix[2] + d]);
	lm_scene_emission(s, tri, bary[0], bary[1], 0.0f, L);
	double M = cl[k].M;
	return M > 0.0 ? et->W / et->auv / M : 0.0;
}

static float spot_falloff(const struct emitter *e, const float d[3])
{
	float cd = lm_dot(e->axis, d);
	float scale = 1.0f / fmaxf(0.001f, e->cos_inner - e->cos_outer);
	float t = (cd - e->cos_outer) * scale;
	t = t < 0.0f ? 0.0f : t > 1.0f ? 1.0f : t;
	return t * t;
}

/* Directional light `index` (scene->lights' index, nlights: the sky's
 * sun) anchored over an animation: e gets its disk and its choice power. */
static void dir_anchor(const struct vpl_ctx *c, size_t index, struct emitter *e)
{
	const struct lm_vpl_anchor *an = c->anchor;
	if (!an || index >= an->ndir)
		return;
	const struct lm_vpl_dir_anchor *d = &an->dir[index];
	if (!(lm_dot(d->axis, d->axis) > 0.0f) || !(d->radius > 0.0f) || !(d->cos_sel > 0.0f))
		return;
	e->anchor = d;
	e->power = mean3(e->rgb) * VPL_PI * (double)d->radius * d->radius * d->cos_sel;
}

/* The emissive triangles with power (their CDF, their texel cells) and,
 * if any, the area emitter after c's other emitters.  Returns 0 or
 * -ENOMEM. */
static int build_area(struct vpl_ctx *c)
{
	const struct lm_scene *s = c->s;
	double acc = 0.0;
	for (size_t i = 0; i < s->nemissive; i++) {
		uint32_t t = s->emissive_tris[i];
		float n[3];
		float L[3];
		struct emit_tri *et = &c->etri[c->natri];
		if (tri_cells(c, t, et) != 0)
			return -ENOMEM;
		tri_mean_emission(s, t, L);
		et->mean = mean3(L);
		if (et->count && !et->linear && et->B == 1) /* exact: the cells' sum */
			et->mean = (float)(et->W / et->auv);
		double w = VPL_PI * et->mean * lm_scene_tri_geometry(s, t, n);
		if (!(w > 0.0) || !isfinite(w)) {
			c->ncells = et->count ? et->first : c->ncells;
			continue;
		}
		acc += w;
		c->atri[c->natri] = t;
		c->acdf[c->natri++] = acc;
	}
	if (c->natri) {
		struct emitter *e = &c->em[c->nem++];
		e->kind = EM_AREA;
		e->power = acc;
	}
	return 0;
}

/* The emitters and the triangle CDF.  Returns 0 or -ENOMEM. */
int lmi_vpl_build_emitters(struct vpl_ctx *c, const struct lm_sky *sky)
{
	const struct lm_scene *s = c->s;
	double R2 = VPL_PI * (double)c->radius * c->radius;
	c->em = calloc(s->nlights + 3, sizeof(*c->em));
	c->em_cdf = calloc(s->nlights + 3, sizeof(double));
	c->atri = malloc((s->nemissive ? s->nemissive : 1) * sizeof(uint32_t));
	c->acdf = malloc((s->nemissive ? s->nemissive : 1) * sizeof(double));
	c->etri = malloc((s->nemissive ? s->nemissive : 1) * sizeof(*c->etri));
	if (!c->em || !c->em_cdf || !c->atri || !c->acdf || !c->etri)
		return -ENOMEM;
	for (size_t i = 0; i < s->nlights; i++) {
		const struct lm_light *l = &s->lights[i];
		struct emitter *e = &c->em[c->nem];
		memcpy(e->rgb, l->color, sizeof(e->rgb));
		memcpy(e->pos, l->position, sizeof(e->pos));
		memcpy(e->axis, l->direction, sizeof(e->axis));
		lm_normalize(e->axis);
		if (l->type == LM_LIGHT_POINT) {
			e->kind = EM_POINT;
			e->cos_outer = -2.0f;
			e->cos_inner = -1.0f;
			e->power = 4.0 * VPL_PI * mean3(e->rgb);
		} else if (l->type == LM_LIGHT_SPOT) {
			float outer = l->outer_cone > 0.0f ? fminf(l->outer_cone, (float)VPL_PI) : 1e-3f;
			float inner = fminf(fmaxf(l->inner_cone, 0.0f), outer);
			e->kind = EM_SPOT;
			e->cos_outer = cosf(outer);
			e->cos_inner = cosf(inner);
			e->power = 2.0 * VPL_PI * (1.0 - e->cos_outer) * mean3(e->rgb);
		} else {
			e->kind = EM_DIR;
			for (int k = 0; k < 3; k++)
				e->axis[k] = -e->axis[k];
			e->power = mean3(e->rgb) * R2;
			dir_anchor(c, i, e);
		}
		if (e->power > 0.0 && (e->kind == EM_POINT || lm_dot(e->axis, e->axis) > 0.0f))
			c->nem++;
	}
	if (sky->has_sun) {
		struct emitter *e = &c->em[c->nem];
		e->kind = EM_DIR;
		memcpy(e->axis, sky->sun_direction, sizeof(e->axis));
		lm_normalize(e->axis);
		memcpy(e->rgb, sky->sun_irradiance, sizeof(e->rgb));
		e->power = mean3(e->rgb) * R2;
		dir_anchor(c, s->nlights, e);
		if (e->power > 0.0 && lm_dot(e->axis, e->axis) > 0.0f)
			c->nem++;
	}
	if (sky->has_sky) {
		struct emitter *e = &c->em[c->nem];
		e->kind = EM_SKY;
		memcpy(e->rgb, sky->sky_radiance, sizeof(e->rgb));
		e->power = mean3(e->rgb) * 2.0 * VPL_PI * R2;
		if (e->power > 0.0)
			c->nem++;
	}
	if (build_area(c) != 0)
		return -ENOMEM;
	double acc = 0.0;
	for (size_t i = 0; i < c->nem; i++)
		c->em_cdf[i] = acc += c->em[i].power;
	return 0;
}

void lmi_vpl_emitters_free(struct vpl_ctx *c)
{
	free(c->em);
	free(c->em_cdf);
	free(c->atri);
	free(c->acdf);
	free(c->etri);
	free(c->cells);
	c->em = NULL;
	c->em_cdf = c->acdf = NULL;
	c->atri = NULL;
	c->etri = NULL;
	c->cells = NULL;
}

double lmi_vpl_area_power(const struct vpl_ctx *c)
{
	return c->natri ? c->acdf[c->natri - 1] : 0.0;
}

const struct emitter *lmi_vpl_find_kind(const struct vpl_ctx *c, enum em_kind k)
{
	for (size_t i = 0; i < c->nem; i++)
		if (c->em[i].kind == k)
			return &c->em[i];
	return NULL;
}

/* K stratified area-light samples into out. */
void lmi_vpl_direct_area(const struct vpl_ctx *c, size_t K, struct lm_vpl *out)
{
	const struct lm_scene *s = c->s;
	double total = lmi_vpl_area_power(c);
	lm_rng r;
	lm_rng_seed(&r, c->seed, VPL_STREAM_AREA);
	double shift = lm_rng_double(&r);
	for (size_t k = 0; k < K; k++) {
		double u = (k + lm_rng_double(&r)) / K * total;
		size_t i = lm_cdf_find(c->acdf, c->natri, u);
		double lo = i ? c->acdf[i - 1] : 0.0, w = c->acdf[i] - lo;
		double f = (u - lo) / w;
		double g = radical_inverse2((uint32_t)k) + shift;
		g -= floor(g);
		uint32_t t = c->atri[i];
		float n[3], p[3], bary[2], L[3];
		lm_scene_tri_geometry(s, t, n);
		/* the point's own radiance over the triangle's mean, times its
		 * weight against a uniform point (emit_point): the sum stays
		 * exact on average, exact per sample for a NEAREST texture */
		double wt = emit_point(c, i, f, (float)fmin(fmax(f, 0.0), 1.0), (float)g, p, bary, L);
		struct lm_vpl *v = &out[k];
		memset(v, 0, sizeof(*v));
		v->type = LM_VPL_ORIENTED;
		float scale = (float)(total / K) / c->etri[i].mean;
		if (wt != 1.0)
			scale = (float)(total / K / c->etri[i].mean * wt);
		lm_surface_lift(c->b, p, n, c->eps, v->pos);
		for (int q = 0; q < 3; q++) {
			v->nrm[q] = n[q];
			v->wi[q] = n[q];
			v->power[q] = L[q] * scale;
			v->kd[q] = 1.0f;
		}
	}
}

void lmi_vpl_direct_sky(const struct vpl_ctx *c, const struct emitter *e, size_t K,
		       struct lm_vpl *out)
{
	static const float up[3] = { 0, 1, 0 };
	lm_rng r;
	lm_rng_seed(&r, c->seed, VPL_STREAM_SKY);
	double shift = lm_rng_double(&r);
	for (size_t k = 0; k < K; k++) {
		float cz = (float)((k + lm_rng_double(&r)) / K);
		double g = radical_inverse2((uint32_t)k) + shift;
		g -= floor(g);
		struct lm_vpl *v = &out[k];
		memset(v, 0, sizeof(*v));
		v->type = LM_VPL_DIRECTIONAL;
		lm_around(up, cz, (float)(2.0 * VPL_PI * g), v->nrm);
		for (int q = 0; q < 3; q++)
			v->power[q] = e->rgb[q] * (float)(2.0 * VPL_PI / K);
		v->pad0 = (float)(VPL_PI * c->radius * c->radius);
	}
}

/* A directional light's particle from its animation disk (vpl.h,
 * lm_vpl_dir_anchor): the disk point q over the fixed plane, the start
 * above the sphere on the line through q along w; returns the flux
 * scale E-less: pi radius^2 (axis . w) / pe, 0 where the light is at or
 * below the disk's plane. */
static double dir_anchored(const struct vpl_ctx *c, const struct emitter *e, float u1, float phi,
			   double pe, float o[3], float d[3])
{
	const struct lm_vpl_dir_anchor *an = e->anchor;
	const float *w = e->axis;
	float cw = lm_dot(an->axis, w), t1[3], t2[3];
	if (!(cw > 1e-4f))
		return 0.0;
	lm_onb(an->axis, t1, t2);
	float rr = an->radius * sqrtf(u1), cx = rr * cosf(phi), cy = rr * sinf(phi);
	float up = (c->radius + an->offset) / cw;
	for (int k = 0; k < 3; k++) {
		float q = c->centre[k] - an->offset * an->axis[k] + cx * t1[k] + cy * t2[k];
		o[k] = q + up * w[k];
		d[k] = -w[k];
	}
	return VPL_PI * (double)an->radius * an->radius * cw / pe;
}

/* The particle's start: origin, direction, flux (already / p_emitter). */
int lmi_vpl_particle_start(const struct vpl_ctx *c, lm_rng *r, float o[3], float d[3],
			  float flux[3])
{
	double total = c->em_cdf[c->nem - 1];
	size_t ei = lm_cdf_find(c->em_cdf, c->nem, lm_rng_double(r) * total);
	const struct emitter *e = &c->em[ei];
	double pe = e->power / total;
	float u1 = lm_rng_float(r), u2 = lm_rng_float(r);
	float phi = 2.0f * (float)VPL_PI * u2;
	double scale = 0.0;
	switch (e->kind) {
	case EM_POINT: {
		static const float z[3] = { 0, 0, 1 };
		lm_around(z, 1.0f - 2.0f * u1, phi, d);
		memcpy(o, e->pos, 3 * sizeof(float));
		scale = 4.0 * VPL_PI / pe;
		break;
	}
	case EM_SPOT:
		lm_around(e->axis, 1.0f - u1 * (1.0f - e->cos_outer), phi, d);
		memcpy(o, e->pos, 3 * sizeof(float));
		scale = 2.0 * VPL_PI * (1.0 - e->cos_outer) * spot_falloff(e, d) / pe;
		break;
	case EM_DIR:
		if (e->anchor) {
			scale = dir_anchored(c, e, u1, phi, pe, o, d);
			break;
		}
		/* fall through */
	case EM_SKY: {
		float w[3], t1[3], t2[3];
		double R = c->radius;
		if (e->kind == EM_SKY) {
			static const float up[3] = { 0, 1, 0 };
			lm_around(up, lm_rng_float(r), 2.0f * (float)VPL_PI * lm_rng_float(r), w);
			scale = 2.0 * VPL_PI * VPL_PI * R * R / pe;
		} else {
			memcpy(w, e->axis, sizeof(w));
			scale = VPL_PI * R * R / pe;
		}
		lm_onb(w, t1, t2);
		float rr = (float)R * sqrtf(u1), cx = rr * cosf(phi), cy = rr * sinf(phi);
		for (int k = 0; k < 3; k++) {
			o[k] = c->centre[k] + 2.0f * (float)R * w[k] + cx * t1[k] + cy * t2[k];
			d[k] = -w[k];
		}
		break;
	}
	case EM_AREA: {
		double at = lmi_vpl_area_power(c);
		size_t i = lm_cdf_find(c->acdf, c->natri, lm_rng_double(r) * at);
		double w = c->acdf[i] - (i ? c->acdf[i - 1] : 0.0);
		uint32_t t = c->atri[i];
		float n[3], bary[2], L[3];
		float area = lm_scene_tri_geometry(c->s, t, n);
		/* a textured triangle's cell from a number of its own */
		double uc = c->etri[i].count ? lm_rng_double(r) : 0.0;
		double wt = emit_point(c, i, uc, u1, u2, o, bary, L);
		lm_surface_lift(c->b, o, n, c->eps, o);
		lm_around(n, sqrtf(lm_rng_float(r)), 2.0f * (float)VPL_PI * lm_rng_float(r), d);
		/* pi L A / (p_tri p_emitter) with p_tri = w / at, times the
		 * point's weight against a uniform one */
		for (int k = 0; k < 3; k++)
			flux[k] = (float)(VPL_PI * L[k] * area * at / w / pe * wt);
		return max3(flux) > 0.0f;
	}
	}
	for (int k = 0; k < 3; k++)
		flux[k] = (float)(e->rgb[k] * scale);
	return max3(flux) > 0.0f;
}
