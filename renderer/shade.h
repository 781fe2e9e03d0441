/* shade.h -- the matrix element without visibility: what VPL j sends to
 * gather point i (docs/design.md, "The matrix").  The same formulas live
 * in shaders/shade.glsl for the shadow-map oracle; tests check they agree.
 *
 * BRDF model (both at gather points and at glossy VPLs):
 *   kd = (1 - metallic) * base,  ks = mix(0.04, base, metallic)
 *   f(wi, wo) = kd / pi + ks * (e + 8) / (8 pi) * max(0, n.h)^e
 *   e = 2 / alpha^2 - 2, alpha = max(roughness, LM_MIN_ROUGHNESS)^2
 * a normalised Blinn-Phong lobe; roughness is clamped from below because a
 * mirror lobe cannot be sampled by point lights without fireflies.
 * Materials with roughness >= 0.99 get ks = 0 (pure Lambert; see
 * lm_surface_material in gbuffer.h).
 */
#ifndef LM_SHADE_H
#define LM_SHADE_H

#include <stdint.h>

#define LM_MIN_ROUGHNESS 0.2f

enum lm_vpl_type { LM_VPL_ORIENTED = 0, LM_VPL_OMNI = 1, LM_VPL_DIRECTIONAL = 2 };

/* One virtual point light; 24 floats, laid out for a GPU buffer.
 *   ORIENTED (area-light sample, bounce): pos, nrm = surface normal on the
 *     lit side, power = flux arriving (W), kd/ks/exponent = the surface's
 *     BRDF, wi = unit direction back towards where the light came from.
 *     I(w) = power * f(wi, w) * max(0, nrm.w).  An area-light sample has
 *     kd = 1, ks = 0, so I(w) = power / pi * cos.
 *   OMNI (point, spot light): power = intensity (W/sr); nrm = spot axis
 *     (direction of travel), cos_outer/cos_inner the cone (cos_outer < -1
 *     for a point light).
 *   DIRECTIONAL (sun, sky sample): nrm = unit direction towards the light,
 *     power = irradiance (W/m^2) on a surface facing it; pos unused; pad0 =
 *     the scene cross-section for lm_vpl_luminous_weight (vpl.h). */
struct lm_vpl {
	float pos[3];   float type;
	float nrm[3];   float exponent;
	float power[3]; float cos_outer;
	float kd[3];    float cos_inner;
	float ks[3];    float pad0;
	float wi[3];    float pad1;
};

/* A gather point, offset off its surface so that visibility queries start
 * clear of it. */
struct lm_gather {
	float pos[3];
	float nrm[3];  /* shading normal, on the camera's side */
	float wo[3];   /* unit, towards the camera */
	float kd[3], ks[3];
	float exponent;
};

/* Blinn-Phong exponent from glTF roughness. */
float lm_roughness_exponent(float roughness);
/* f(wi, wo) with normal n, all unit; out = RGB. */
void lm_brdf(const float n[3], const float wi[3], const float wo[3],
	     const float kd[3], const float ks[3], float exponent, float out[3]);

/* Unshadowed contribution of v to g, into out (RGB).  Returns 0 when the
 * contribution is zero (back-facing, outside the cone), 1 otherwise; then
 * *dir (unit, from the gather point towards the light) and *dist (infinity
 * for directional) describe the visibility query. */
int lm_shade(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
	     float out[3], float dir[3], float *dist);

#endif
