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
		s->d2 = s->t = 0.0f; /* unused: defined for lm_shade_values_column's lanes */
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

/* ---- lm_shade_values_column: lm_shade_value four pairs at a time ----
 *
 * The same float operations as brdf and lm_shade_value, in the same order,
 * on four lanes of SSE (whose lanes round as the scalar SSE code does, and
 * sqrtps as sqrtf); the scalar code's branches become selects between
 * values computed in every lane.  So the lanes give lm_shade_value's bits
 * (shade_values_column_match tests it). */
#if defined(__SSE2__)
typedef float v4f __attribute__((vector_size(16)));
typedef int v4i __attribute__((vector_size(16)));

static inline v4f v4(float x)
{
	return (v4f){ x, x, x, x };
}

static inline v4f sel(v4i m, v4f a, v4f b)
{
	return (v4f)(((v4i)a & m) | ((v4i)b & ~m));
}

static inline v4f dot4(const v4f a[3], const v4f b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void brdf4(const v4f n[3], const v4f wi[3], const v4f wo[3], const v4f kd[3],
		  const v4f ks[3], v4f alpha, v4i lambert, v4f out[3])
{
	const v4f one = v4(1.0f), zero = v4(0.0f), mincos = v4(LM_BRDF_MIN_COS);
	v4f h[3] = { wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2] };
	v4f hl = __builtin_ia32_sqrtps(dot4(h, h));
	v4i hpos = hl > zero;
	v4f hd = sel(hpos, hl, one);
	v4f nh = sel(hpos, dot4(n, h) / hd, zero), vh = sel(hpos, dot4(wo, h) / hd, one);
	vh = sel(vh < zero, zero, sel(vh > one, one, vh));
	v4f nl = dot4(n, wi), nv = dot4(n, wo);
	nl = sel(nl < mincos, mincos, nl);
	nv = sel(nv < mincos, mincos, nv);
	v4f a2 = alpha * alpha;
	v4f t = nh * nh * (a2 - one) + one;
	v4f d = a2 / (v4(LM_PI) * t * t);
	v4f v = v4(0.5f) / (nl * __builtin_ia32_sqrtps(nv * nv * (one - a2) + a2) +
			    nv * __builtin_ia32_sqrtps(nl * nl * (one - a2) + a2));
	v4f spec = sel(nh > zero, d * v, zero);
	v4f m = one - vh, m2 = m * m, fw = m2 * m2 * m;
	v4f fd = one - (v4(LM_DIELECTRIC_F0) + (one - v4(LM_DIELECTRIC_F0)) * fw);
	for (int c = 0; c < 3; c++) {
		v4f f = ks[c] + (one - ks[c]) * fw;
		out[c] = sel(lambert, kd[c] * v4(1.0f / LM_PI),
			     kd[c] * fd * v4(1.0f / LM_PI) + f * spec);
	}
}

static inline int lambert_of(const float ks[3])
{
	return !(ks[0] > 0.0f || ks[1] > 0.0f || ks[2] > 0.0f);
}

/* Lanes 0 .. 3 from pairs i0 .. i0 + 3 (the last repeated past n), the
 * light's part and the point's BRDF, into out. */
static void values4(const struct lm_vpl *v, const struct lm_gather *pts, const uint32_t *idx,
		    const struct lm_shade_geo *geo, size_t i0, size_t n, float dmin,
		    v4f out[3])
{
	v4f n3[3], wo[3], kd[3], ks[3], dir[3], alpha, cx, d2, t;
	v4i lam;
	for (int l = 0; l < 4; l++) {
		size_t i = i0 + l < n ? i0 + l : n - 1;
		const struct lm_gather *g = &pts[idx[i]];
		const struct lm_shade_geo *s = &geo[i];
		for (int a = 0; a < 3; a++) {
			n3[a][l] = g->nrm[a], wo[a][l] = g->wo[a], kd[a][l] = g->kd[a];
			ks[a][l] = g->ks[a], dir[a][l] = s->dir[a];
		}
		alpha[l] = g->alpha, cx[l] = s->cx, d2[l] = s->d2, t[l] = s->t;
		lam[l] = -lambert_of(g->ks);
	}
	v4f f[3], inten[3];
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL) {
		brdf4(n3, dir, wo, kd, ks, alpha, lam, f);
		for (int c = 0; c < 3; c++)
			out[c] = f[c] * v4(v->power[c]) * cx;
		return;
	}
	if (type == LM_VPL_OMNI) {
		for (int c = 0; c < 3; c++)
			inten[c] = v4(v->power[c]) * t;
	} else {
		v4f vn[3], vwi[3], vkd[3], vks[3], wl[3] = { -dir[0], -dir[1], -dir[2] }, fy[3];
		for (int a = 0; a < 3; a++) {
			vn[a] = v4(v->nrm[a]), vwi[a] = v4(v->wi[a]);
			vkd[a] = v4(v->kd[a]), vks[a] = v4(v->ks[a]);
		}
		int vl = -lambert_of(v->ks);
		brdf4(vn, vwi, wl, vkd, vks, v4(v->alpha), (v4i){ vl, vl, vl, vl }, fy);
		for (int c = 0; c < 3; c++)
			inten[c] = v4(v->power[c]) * fy[c] * t;
	}
	brdf4(n3, dir, wo, kd, ks, alpha, lam, f);
	float d2c = dmin * dmin;
	v4f geo4 = cx / sel(d2 > v4(d2c), d2, v4(d2c));
	for (int c = 0; c < 3; c++)
		out[c] = f[c] * inten[c] * geo4;
}
#endif

void lm_shade_values_column(const struct lm_vpl *v, const struct lm_gather *pts,
			    const uint32_t *idx, const struct lm_shade_geo *geo, size_t n,
			    float dmin, float (*out)[3])
{
	size_t i = 0;
#if defined(__SSE2__)
	for (; i + 4 <= n; i += 4) {
		v4f o[3];
		values4(v, pts, idx, geo, i, n, dmin, o);
		for (int l = 0; l < 4; l++)
			for (int c = 0; c < 3; c++)
				out[i + l][c] = o[c][l];
	}
#endif
	for (; i < n; i++)
		lm_shade_value(&pts[idx[i]], v, dmin, &geo[i], out[i]);
}
