/* shade.h -- the matrix element without visibility: what VPL j sends to
 * gather point i (docs/design.md, "The matrix").  The same formulas live
 * in shaders/shade.glsl for the shadow-map oracle; tests check they agree.
 *
 * BRDF model (both at gather points and at glossy VPLs): the glTF 2.0
 * metallic-roughness BRDF of the specification's Appendix B,
 *   kd = (1 - metallic) * base,  ks = F0 = mix(0.04, base, metallic),
 *   alpha = max(roughness, LM_MIN_ROUGHNESS)^2,  h = unit(wi + wo),
 *   Fw = (1 - v.h)^5,  F = ks + (1 - ks) Fw  (Schlick),
 *   D = alpha^2 / (pi ((n.h)^2 (alpha^2 - 1) + 1)^2)  (Trowbridge-Reitz/GGX),
 *   V = 0.5 / (n.l sqrt((n.v)^2 (1 - alpha^2) + alpha^2)
 *            + n.v sqrt((n.l)^2 (1 - alpha^2) + alpha^2))  (Smith, height-correlated),
 *   f(wi, wo) = kd (1 - F_dielectric) / pi + F D V,
 *   F_dielectric = 0.04 + 0.96 Fw.
 * That is mix(dielectric, metal, metallic) exactly: the specular terms
 * are linear in F0, and the diffuse layer under the dielectric coat is
 * weighted by the dielectric's own Fresnel (1 - F with F0 = 0.04), as
 * fresnel_mix(ior 1.5) in the specification.  n.l and n.v are clamped to
 * LM_BRDF_MIN_COS.
 * ks = 0 (all three channels) means pure Lambert, f = kd / pi: area-light
 * samples (kd = 1) and materials marked lambert (struct lm_material) use
 * it; no glTF metallic-roughness material has F0 = 0.
 * Roughness floor: LM_MIN_ROUGHNESS.  A point light (a VPL) seen in a
 * near-mirror lobe is a firefly: D's peak 1 / (pi alpha^2) grows as
 * roughness^-4 (at roughness 0.2 it is 199 /sr).  The floor applies at
 * gather points and VPLs alike (docs: the figure of what it changes).
 */
#ifndef LM_SHADE_H
#define LM_SHADE_H

#include <stddef.h>
#include <stdint.h>

/* the floor (above); -DLM_MIN_ROUGHNESS=... builds the figure's variants */
#ifndef LM_MIN_ROUGHNESS
#define LM_MIN_ROUGHNESS 0.2f
#endif
#define LM_DIELECTRIC_F0 0.04f
#define LM_BRDF_MIN_COS 1e-4f

enum lm_vpl_type { LM_VPL_ORIENTED = 0, LM_VPL_OMNI = 1, LM_VPL_DIRECTIONAL = 2 };

/* One virtual point light; 24 floats, laid out for a GPU buffer.
 *   ORIENTED (area-light sample, bounce): pos, nrm = surface normal on the
 *     lit side, power = flux arriving (W), kd/ks/alpha = the surface's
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
	float nrm[3];   float alpha;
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
	float alpha;   /* GGX roughness, roughness^2 (floored) */
};

/* GGX alpha from glTF roughness: max(roughness, LM_MIN_ROUGHNESS)^2,
 * roughness above 1 taken as 1. */
float lm_roughness_alpha(float roughness);
/* f(wi, wo) with normal n, all unit; out = RGB. */
void lm_brdf(const float n[3], const float wi[3], const float wo[3],
	     const float kd[3], const float ks[3], float alpha, float out[3]);

/* Unshadowed contribution of v to g, into out (RGB).  Returns 0 when the
 * contribution is zero (back-facing, outside the cone), 1 otherwise; then
 * *dir (unit, from the gather point towards the light) and *dist (infinity
 * for directional) describe the visibility query. */
int lm_shade(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
	     float out[3], float dir[3], float *dist);

/* lm_shade in two halves, for a caller that traces the shadow ray in
 * between and evaluates the BRDFs only where nothing blocks it (the ray
 * oracle).  lm_shade_test does the geometry: it returns what lm_shade
 * returns and fills s (dir and dist as lm_shade's); lm_shade_value, given
 * a test that returned 1, writes lm_shade's out, bit for bit. */
struct lm_shade_geo {
	float dir[3], dist;
	float d2;  /* squared distance (point-like VPLs) */
	float cx;  /* n.dir at the gather point */
	float t;   /* OMNI: the cone's attenuation; ORIENTED: the VPL's cosine */
};
int lm_shade_test(const struct lm_gather *g, const struct lm_vpl *v, struct lm_shade_geo *s);
void lm_shade_value(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
		    const struct lm_shade_geo *s, float out[3]);
/* lm_shade_test in a loop, the same answers, with a cheaper rejection of
 * the pairs that surely face away: light v against the gather points
 * pts[cand[0 .. n)] (a column), or gather point g against the lights
 * v[0 .. n) (a row).  The lit ones' tests go to geo[0 .. r) and their
 * indices (cand[i], or j) to lit[0 .. r); returns r. */
size_t lm_shade_test_points(const struct lm_vpl *v, const struct lm_gather *pts,
			    const uint32_t *cand, size_t n, struct lm_shade_geo *geo,
			    uint32_t *lit);
size_t lm_shade_test_lights(const struct lm_gather *g, const struct lm_vpl *v, size_t n,
			    struct lm_shade_geo *geo, uint32_t *lit);
/* lm_shade_value for light v and the gather points pts[idx[0 .. n)] with
 * their tests geo[0 .. n), into out[0 .. n): the same bits, four pairs at
 * a time where the CPU has SSE2. */
void lm_shade_values_column(const struct lm_vpl *v, const struct lm_gather *pts,
			    const uint32_t *idx, const struct lm_shade_geo *geo, size_t n,
			    float dmin, float (*out)[3]);

#endif
