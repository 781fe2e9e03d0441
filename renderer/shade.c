/* shade.c -- see shade.h; mirrored by shaders/shade.glsl. */
#include "shade.h"
#include "util.h"

#include <math.h>

#define LM_PI 3.14159265358979323846f

float lm_roughness_exponent(float roughness)
{
	float r = roughness < LM_MIN_ROUGHNESS ? LM_MIN_ROUGHNESS : roughness;
	float a = r * r;
	float e = 2.0f / (a * a) - 2.0f;
	return e < 0.0f ? 0.0f : e;
}

/* The BRDF, inlined into lm_shade (its hot path: every matrix entry
 * evaluates it twice for a bounce VPL). */
static inline void brdf(const float n[3], const float wi[3], const float wo[3],
			const float kd[3], const float ks[3], float exponent, float out[3])
{
	float lobe = 0.0f;
	if (ks[0] > 0.0f || ks[1] > 0.0f || ks[2] > 0.0f) {
		float h[3] = { wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2] };
		lm_normalize(h);
		float nh = lm_dot(n, h);
		if (nh > 0.0f)
			lobe = (exponent + 8.0f) / (8.0f * LM_PI) * powf(nh, exponent);
	}
	for (int c = 0; c < 3; c++)
		out[c] = kd[c] / LM_PI + ks[c] * lobe;
}

void lm_brdf(const float n[3], const float wi[3], const float wo[3],
	     const float kd[3], const float ks[3], float exponent, float out[3])
{
	brdf(n, wi, wo, kd, ks, exponent, out);
}

int lm_shade(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
	     float out[3], float dir[3], float *dist)
{
	float f[3], inten[3], geo;
	out[0] = out[1] = out[2] = 0.0f;
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL) {
		dir[0] = v->nrm[0];
		dir[1] = v->nrm[1];
		dir[2] = v->nrm[2];
		*dist = INFINITY;
		float cx = lm_dot(g->nrm, dir);
		if (cx <= 0.0f)
			return 0;
		brdf(g->nrm, dir, g->wo, g->kd, g->ks, g->exponent, f);
		for (int c = 0; c < 3; c++)
			out[c] = f[c] * v->power[c] * cx;
		return 1;
	}
	float d[3] = { v->pos[0] - g->pos[0], v->pos[1] - g->pos[1], v->pos[2] - g->pos[2] };
	float d2 = lm_dot(d, d);
	float len = sqrtf(d2);
	if (len <= 0.0f)
		return 0;
	dir[0] = d[0] / len;
	dir[1] = d[1] / len;
	dir[2] = d[2] / len;
	*dist = len;
	float cx = lm_dot(g->nrm, dir);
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
		if (att <= 0.0f)
			return 0;
		for (int c = 0; c < 3; c++)
			inten[c] = v->power[c] * att;
	} else {
		float cy = lm_dot(v->nrm, wl);
		if (cy <= 0.0f)
			return 0;
		float fy[3];
		brdf(v->nrm, v->wi, wl, v->kd, v->ks, v->exponent, fy);
		for (int c = 0; c < 3; c++)
			inten[c] = v->power[c] * fy[c] * cy;
	}
	brdf(g->nrm, dir, g->wo, g->kd, g->ks, g->exponent, f);
	float d2c = dmin * dmin; /* ternaries, not fmaxf: a libm call at -O2 */
	geo = cx / (d2 > d2c ? d2 : d2c);
	for (int c = 0; c < 3; c++)
		out[c] = f[c] * inten[c] * geo;
	return 1;
}
