/* vpl_emit.c -- the VPL tracer's emitters and how their particles and
 * direct samples start; see vpl.c for the paths and the budget.
 *
 * DESIGN
 *   Emitters.  Every light becomes an emitter with a scalar power (mean over
 *   RGB, in W) used to choose particle origins: point 4 pi I, spot
 *   2 pi (1 - cos_outer) I (the cone it is sampled in), directional/sun
 *   E pi R^2 and sky L 2 pi pi R^2 through a disk of the bounding sphere's
 *   radius R, and all emissive triangles together as one emitter of power
 *
 *   Area and sky direct samples, particle starts: see vpl.c's DESIGN
 *   (Direct budget, Indirect VPLs, Animations).
 */
#include "vpl_local.h"
#include "bvh.h"
#include "gbuffer.h"
#include "scene.h"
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

/* The emitters and the triangle CDF.  Returns 0 or -ENOMEM. */
int lmi_vpl_build_emitters(struct vpl_ctx *c, const struct lm_sky *sky)
{
	const struct lm_scene *s = c->s;
	double R2 = VPL_PI * (double)c->radius * c->radius;
	c->em = calloc(s->nlights + 3, sizeof(*c->em));
	c->em_cdf = calloc(s->nlights + 3, sizeof(double));
	c->atri = malloc((s->nemissive ? s->nemissive : 1) * sizeof(uint32_t));
	c->acdf = malloc((s->nemissive ? s->nemissive : 1) * sizeof(double));
	if (!c->em || !c->em_cdf || !c->atri || !c->acdf)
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
	double acc = 0.0;
	for (size_t i = 0; i < s->nemissive; i++) {
		uint32_t t = s->emissive_tris[i];
		float n[3];
		float L[3];
		tri_mean_emission(s, t, L);
		double w = VPL_PI * mean3(L) * lm_scene_tri_geometry(s, t, n);
		if (!(w > 0.0) || !isfinite(w))
			continue;
		acc += w;
		c->atri[c->natri] = t;
		c->acdf[c->natri++] = acc;
	}
	if (c->natri) {
		struct emitter *e = &c->em[c->nem++];
		e->kind = EM_AREA;
		e->power = acc;
	}
	acc = 0.0;
	for (size_t i = 0; i < c->nem; i++)
		c->em_cdf[i] = acc += c->em[i].power;
	return 0;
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
		float n[3], p[3], bary[2], L[3], Lm[3];
		lm_scene_tri_geometry(s, t, n);
		tri_point(s, t, (float)fmin(fmax(f, 0.0), 1.0), (float)g, p, bary);
		/* the point's own radiance over the triangle's mean: a textured
		 * emitter's black texels emit nothing, and the sum stays exact
		 * on average */
		lm_scene_emission(s, t, bary[0], bary[1], 0.0f, L);
		tri_mean_emission(s, t, Lm);
		struct lm_vpl *v = &out[k];
		memset(v, 0, sizeof(*v));
		v->type = LM_VPL_ORIENTED;
		float scale = (float)(total / K) / mean3(Lm);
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
		around(up, cz, (float)(2.0 * VPL_PI * g), v->nrm);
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
	onb(an->axis, t1, t2);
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
		around(z, 1.0f - 2.0f * u1, phi, d);
		memcpy(o, e->pos, 3 * sizeof(float));
		scale = 4.0 * VPL_PI / pe;
		break;
	}
	case EM_SPOT:
		around(e->axis, 1.0f - u1 * (1.0f - e->cos_outer), phi, d);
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
			around(up, lm_rng_float(r), 2.0f * (float)VPL_PI * lm_rng_float(r), w);
			scale = 2.0 * VPL_PI * VPL_PI * R * R / pe;
		} else {
			memcpy(w, e->axis, sizeof(w));
			scale = VPL_PI * R * R / pe;
		}
		onb(w, t1, t2);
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
		tri_point(c->s, t, u1, u2, o, bary);
		lm_scene_emission(c->s, t, bary[0], bary[1], 0.0f, L);
		lm_surface_lift(c->b, o, n, c->eps, o);
		around(n, sqrtf(lm_rng_float(r)), 2.0f * (float)VPL_PI * lm_rng_float(r), d);
		/* pi L A / (p_tri p_emitter) with p_tri = w / at */
		for (int k = 0; k < 3; k++)
			flux[k] = (float)(VPL_PI * L[k] * area * at / w / pe);
		return max3(flux) > 0.0f;
	}
	}
	for (int k = 0; k < 3; k++)
		flux[k] = (float)(e->rgb[k] * scale);
	return max3(flux) > 0.0f;
}
