/* vpl_local.h -- what vpl.c (the particle paths, the budget) and
 * vpl_emit.c (the emitters and their sampling) share.  Not installed;
 * renderer-internal (docs/source.md, Names).
 */
#ifndef LM_VPL_LOCAL_H
#define LM_VPL_LOCAL_H

#include "vpl.h"
#include "scene.h"
#include "util.h"

#include <math.h>
#include <stdint.h>

#define VPL_PI 3.14159265358979323846
#define VPL_MAX_COUNT ((size_t)1 << 25)
#define VPL_PARTICLE_CAP LM_VPL_PARTICLE_CAP

enum em_kind { EM_POINT, EM_SPOT, EM_DIR, EM_SKY, EM_AREA };

struct emitter {
	enum em_kind kind;
	float pos[3];
	float axis[3]; /* spot: direction of travel; dir: towards the light */
	float rgb[3];  /* I, E or L */
	float cos_outer, cos_inner;
	double power;  /* scalar, W */
	const struct lm_vpl_dir_anchor *anchor; /* dir: a disk fixed over an animation, or NULL */
};

/* vpl_emit.c's texel cells of textured emissive triangles. */
struct emit_tri;
struct emit_cell;

struct vpl_ctx {
	const struct lm_scene *s;
	const struct lm_bvh *b;
	struct emitter *em;
	double *em_cdf; /* cumulative power */
	size_t nem;
	uint32_t *atri; /* emissive triangles with power > 0 */
	double *acdf;   /* cumulative pi * mean(L) * A */
	size_t natri;
	/* per area triangle (natri): its mean radiance (mean RGB) in acdf's
	 * weight, and for a textured one its texel cells (vpl_emit.c) */
	struct emit_tri *etri;
	struct emit_cell *cells;
	size_t ncells, capcells, scanned;
	float centre[3], radius, eps;
	int max_bounces;
	uint64_t seed;
	const struct lm_vpl_anchor *anchor;
	int (*poll)(void *ud, double fraction); /* lm_vpl_params' */
	void *poll_ud;
	/* current batch */
	uint64_t first;
	struct lm_vpl *slots; /* max_bounces per particle */
	int *nslots;
};

static inline float mean3(const float v[3])
{
	return (v[0] + v[1] + v[2]) * (1.0f / 3.0f);
}

static inline float max3(const float v[3])
{
	float m = v[0] > v[1] ? v[0] : v[1];
	return m > v[2] ? m : v[2];
}

/* The emitters and the triangle CDF of c (its s, anchor, centre and
 * radius set).  Returns 0 or -ENOMEM (what was allocated stays in c for
 * the caller to free). */
int lmi_vpl_build_emitters(struct vpl_ctx *c, const struct lm_sky *sky);
/* Frees what lmi_vpl_build_emitters allocated in c. */
void lmi_vpl_emitters_free(struct vpl_ctx *c);
/* The area emitter's power (0 without one). */
double lmi_vpl_area_power(const struct vpl_ctx *c);
/* The first emitter of kind k, or NULL. */
const struct emitter *lmi_vpl_find_kind(const struct vpl_ctx *c, enum em_kind k);
/* K stratified area-light samples into out. */
void lmi_vpl_direct_area(const struct vpl_ctx *c, size_t K, struct lm_vpl *out);
/* K stratified sky samples of emitter e into out. */
void lmi_vpl_direct_sky(const struct vpl_ctx *c, const struct emitter *e, size_t K,
			struct lm_vpl *out);
/* A particle's start: origin, direction, flux (already / p_emitter).
 * Returns whether the flux is positive. */
int lmi_vpl_particle_start(const struct vpl_ctx *c, lm_rng *r, float o[3], float d[3],
			   float flux[3]);

#endif
