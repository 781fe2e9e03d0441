/* shade.c -- see shade.h; mirrored line for line by shaders/shade.glsl. */
#include "shade.h"
#include "util.h"

#include <math.h>

#define LM_PI 3.14159265358979323846f

float lm_roughness_alpha(float roughness)
{
	float r = roughness < LM_MIN_ROUGHNESS ? LM_MIN_ROUGHNESS : roughness > 1.0f ? 1.0f : roughness;
	return r * r;
}

/* The BRDF (shade.h), inlined into lm_shade (its hot path: every matrix
 * entry evaluates it twice for a bounce VPL).  nl = n.wi and nv = n.wo are
 * clamped to LM_BRDF_MIN_COS so that a grazing direction gives a finite
 * visibility term. */
static inline void brdf(const float n[3], const float wi[3], const float wo[3],
			const float kd[3], const float ks[3], float alpha, float out[3])
{
	if (!(ks[0] > 0.0f || ks[1] > 0.0f || ks[2] > 0.0f)) {
		for (int c = 0; c < 3; c++)
			out[c] = kd[c] * (1.0f / LM_PI);
		return;
	}
	float h[3] = { wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2] };
	float hl = sqrtf(lm_dot(h, h));
	float nh = 0.0f, vh = 1.0f;
	if (hl > 0.0f) {
		nh = lm_dot(n, h) / hl;
		vh = lm_dot(wo, h) / hl;
	}
	vh = vh < 0.0f ? 0.0f : vh > 1.0f ? 1.0f : vh;
	float nl = lm_dot(n, wi), nv = lm_dot(n, wo);
	nl = nl < LM_BRDF_MIN_COS ? LM_BRDF_MIN_COS : nl;
	nv = nv < LM_BRDF_MIN_COS ? LM_BRDF_MIN_COS : nv;
	float a2 = alpha * alpha;
	float spec = 0.0f;
	if (nh > 0.0f) {
		float t = nh * nh * (a2 - 1.0f) + 1.0f;
		float d = a2 / (LM_PI * t * t);
		float v = 0.5f / (nl * sqrtf(nv * nv * (1.0f - a2) + a2) +
				  nv * sqrtf(nl * nl * (1.0f - a2) + a2));
		spec = d * v;
	}
	float m = 1.0f - vh, m2 = m * m, fw = m2 * m2 * m;
	float fd = 1.0f - (LM_DIELECTRIC_F0 + (1.0f - LM_DIELECTRIC_F0) * fw);
	for (int c = 0; c < 3; c++) {
		float f = ks[c] + (1.0f - ks[c]) * fw;
		out[c] = kd[c] * fd * (1.0f / LM_PI) + f * spec;
	}
}

void lm_brdf(const float n[3], const float wi[3], const float wo[3],
	     const float kd[3], const float ks[3], float alpha, float out[3])
{
	brdf(n, wi, wo, kd, ks, alpha, out);
}

/* The geometry of lm_shade: every test that can make the entry zero, and
 * what the value needs of it.  lm_shade_value then does the same float
 * operations lm_shade did in one piece, so the halves give its bits. */
#define SHADE_INLINE static inline __attribute__((always_inline))
SHADE_INLINE int shade_test(const struct lm_gather *g, const struct lm_vpl *v,
			    struct lm_shade_geo *s)
{
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL) {
		s->dir[0] = v->nrm[0];
		s->dir[1] = v->nrm[1];
		s->dir[2] = v->nrm[2];
		s->dist = INFINITY;
		s->cx = lm_dot(g->nrm, s->dir);
		return s->cx > 0.0f;
	}
	float d[3] = { v->pos[0] - g->pos[0], v->pos[1] - g->pos[1], v->pos[2] - g->pos[2] };
	float d2 = lm_dot(d, d);
	float len = sqrtf(d2);
	if (len <= 0.0f) {
		s->dir[0] = s->dir[1] = s->dir[2] = s->dist = 0.0f;
		return 0;
	}
	float *dir = s->dir;
	dir[0] = d[0] / len;
	dir[1] = d[1] / len;
	dir[2] = d[2] / len;
	s->dist = len;
	s->d2 = d2;
	float cx = lm_dot(g->nrm, dir);
	s->cx = cx;
	if (cx <= 0.0f)
		return 0;
	float wl[3] = { -dir[0], -dir[1], -dir[2] }; /* from the light to the point */
	if (type == LM_VPL_OMNI) {
		float att = 1.0f;
		if (v->cos_outer >= -1.0f) {
			float cd = lm_dot(v->nrm, wl);
			float span = v->cos_inner - v->cos_outer;
			float scale = 1.0f / (span > 0.001f ? span : 0.001f);
			float t = (cd - v->cos_outer) * scale;
			t = t < 0.0f ? 0.0f : t > 1.0f ? 1.0f : t;
			att = t * t;
		}
		s->t = att;
		return att > 0.0f;
	}
	s->t = lm_dot(v->nrm, wl);
	return s->t > 0.0f;
}

int lm_shade_test(const struct lm_gather *g, const struct lm_vpl *v, struct lm_shade_geo *s)
{
	return shade_test(g, v, s);
}

/* Whether the point-like light v is surely behind the gather point g, or g
 * surely behind v's surface (an oriented VPL), from d = v - g before it is
 * normalised: n.d below -SURE_BEHIND sum |n_i d_i| puts shade_test's
 * n.(d / len), whose rounding errors are a few 2^-24 of that sum, below 0
 * too.  So rejecting here gives shade_test's answer without its square
 * root and divisions; what is not surely behind goes to shade_test. */
#define SURE_BEHIND 1e-5f
SHADE_INLINE int surely_behind(const float n[3], const float d[3], float sign)
{
	float a = n[0] * d[0], b = n[1] * d[1], c = n[2] * d[2];
	float e = sign * (a + b + c), m = fabsf(a) + fabsf(b) + fabsf(c);
	return m > 1e-30f && e < -SURE_BEHIND * m; /* far above the denormals */
}

SHADE_INLINE int quick_reject(const struct lm_gather *g, const struct lm_vpl *v)
{
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL)
		return 0;
	float d[3] = { v->pos[0] - g->pos[0], v->pos[1] - g->pos[1], v->pos[2] - g->pos[2] };
	return surely_behind(g->nrm, d, 1.0f) ||
	       (type == LM_VPL_ORIENTED && surely_behind(v->nrm, d, -1.0f));
}

size_t lm_shade_test_points(const struct lm_vpl *v, const struct lm_gather *pts,
			    const uint32_t *cand, size_t n, struct lm_shade_geo *geo,
			    uint32_t *lit)
{
	size_t nr = 0;
	for (size_t i = 0; i < n; i++) {
		const struct lm_gather *g = &pts[cand[i]];
		if (quick_reject(g, v) || !shade_test(g, v, &geo[nr]))
			continue;
		lit[nr++] = cand[i];
	}
	return nr;
}

size_t lm_shade_test_lights(const struct lm_gather *g, const struct lm_vpl *v, size_t n,
			    struct lm_shade_geo *geo, uint32_t *lit)
{
	size_t nr = 0;
	for (size_t j = 0; j < n; j++) {
		if (quick_reject(g, &v[j]) || !shade_test(g, &v[j], &geo[nr]))
			continue;
		lit[nr++] = (uint32_t)j;
	}
	return nr;
}

void lm_shade_value(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
		    const struct lm_shade_geo *s, float out[3])
{
	float f[3], inten[3], geo;
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL) {
		brdf(g->nrm, s->dir, g->wo, g->kd, g->ks, g->alpha, f);
		for (int c = 0; c < 3; c++)
			out[c] = f[c] * v->power[c] * s->cx;
		return;
	}
	if (type == LM_VPL_OMNI) {
		for (int c = 0; c < 3; c++)
			inten[c] = v->power[c] * s->t;
	} else {
		float fy[3], wl[3] = { -s->dir[0], -s->dir[1], -s->dir[2] };
		brdf(v->nrm, v->wi, wl, v->kd, v->ks, v->alpha, fy);
		for (int c = 0; c < 3; c++)
			inten[c] = v->power[c] * fy[c] * s->t;
	}
	brdf(g->nrm, s->dir, g->wo, g->kd, g->ks, g->alpha, f);
	float d2c = dmin * dmin; /* ternaries, not fmaxf: a libm call at -O2 */
	geo = s->cx / (s->d2 > d2c ? s->d2 : d2c);
	for (int c = 0; c < 3; c++)
		out[c] = f[c] * inten[c] * geo;
}

int lm_shade(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
	     float out[3], float dir[3], float *dist)
{
	struct lm_shade_geo s;
	if (quick_reject(g, v)) {
		out[0] = out[1] = out[2] = 0.0f;
		dir[0] = dir[1] = dir[2] = *dist = 0.0f;
		return 0;
	}
	int lit = shade_test(g, v, &s);
	if (lit)
		lm_shade_value(g, v, dmin, &s, out);
	else
		out[0] = out[1] = out[2] = 0.0f;
	dir[0] = s.dir[0];
	dir[1] = s.dir[1];
	dir[2] = s.dir[2];
	*dist = s.dist;
	return lit;
}
