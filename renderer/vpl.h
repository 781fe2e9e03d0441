/* vpl.h -- virtual point lights by particle tracing (instant radiosity).
 *
 * Direct VPLs: each point and spot light becomes one OMNI VPL, the sun one
 * DIRECTIONAL VPL, the sky and the area lights share the direct budget
 * (stratified samples, each carrying an equal share of its light's power).
 * Indirect VPLs: particles leave the lights in proportion to their power,
 * deposit an ORIENTED VPL at every surface hit and continue by
 * cosine-weighted sampling with Russian roulette; fluxes are divided by the
 * number of particles launched, so the set is an unbiased estimate of the
 * scene's one-or-more-bounce light.  Same scene, params and seed: same set.
 */
#ifndef LM_VPL_H
#define LM_VPL_H

#include <stddef.h>
#include <stdint.h>
#include "shade.h"

struct lm_scene;
struct lm_bvh;
struct lm_lighttree;

/* An animation's fixed start frame for particles (frames.c), so that a
 * light path's hits move only as the scene and the light do: the sun and
 * sky start from this bounding sphere (every frame's), not the frame's,
 * and a directional light with an axis (dir[i] for scene->lights[i],
 * dir[nlights] for the sky's sun; axis zero: none) starts its particles
 * on a disk fixed over the animation instead of one facing the light:
 * the disk lies in the plane perpendicular to axis (unit, towards the
 * light) through centre - offset * axis, centred on centre's foot there,
 * of radius `radius` (the caller makes it cover the sphere's shadow along
 * every direction w of the animation: radius >= R / (axis . w) +
 * offset * tan(axis, w)).  A particle starts above the sphere on the line
 * through its disk point along w, with flux E pi radius^2 (axis . w) / p;
 * the light is chosen with power E pi radius^2 cos_sel (fixed over the
 * animation, so particle i picks the same light in every frame). */
struct lm_vpl_dir_anchor {
	float axis[3];
	float offset, radius, cos_sel;
};
struct lm_vpl_anchor {
	float centre[3], radius;
	size_t ndir;                       /* entries of dir (nlights + 1, or 0) */
	const struct lm_vpl_dir_anchor *dir;
};

struct lm_vpl_params {
	size_t count;          /* total VPLs (0: the table's default, params.h) */
	uint64_t seed;
	float direct_fraction; /* share of count for area/sky samples (0: 0.25) */
	int max_bounces;       /* 0: 8 */
	const struct lm_sky *sky; /* NULL: the scene's sky */
	int no_default_light;  /* 0: a scene with no light (lm_scene_has_light)
				* is lit by lm_scene_default_sky; 1: it fails */
	int default_light_on;  /* 1: lm_scene_default_sky always (neither: the
				* auto rule of lm_scene_default_light) */
	const struct lm_vpl_anchor *anchor; /* NULL: the frame's own sphere, disks facing the lights */
	/* A cancel check before every batch of particles (NULL: none), on
	 * the calling thread: poll(poll_ud, fraction), fraction the share of
	 * the indirect VPLs traced so far (0..1, non-decreasing).  Non-zero
	 * stops the trace: lm_vpl_trace returns NULL with err "vpl:
	 * cancelled" and errno ECANCELED, nothing left allocated. */
	int (*poll)(void *ud, double fraction);
	void *poll_ud;
};

struct lm_vpl_set {
	struct lm_vpl *vpls;
	size_t count;
	size_t ndirect;        /* vpls[0 .. ndirect) are light-source samples */
	size_t particles;      /* indirect particles launched */
	double emitted_power;  /* area lights: W; point/spot: W/sr summed; sun/sky: W/m^2 summed */
	/* Lightcuts' light tree of this set, built on first use by
	 * lm_lighttree_cached (lighttree.h; NULL until then, so a zeroed set
	 * is fine) and freed by lm_vpl_set_free. */
	struct lm_lighttree *tree;
	/* Each VPL's light path, the same in every frame of an animation (a
	 * light's column in two frames is the same light moved): a direct
	 * sample's index, or LM_VPL_PATH_ID(particle, hit) for an indirect
	 * one.  NULL in sets made by hand. */
	uint64_t *ids;
};

/* The path id of an indirect VPL: the hit-th surface hit (0-based) of
 * particle `particle` (particles are seeded by index, vpl.c). */
#define LM_VPL_PATH_BIT ((uint64_t)1 << 63)
#define LM_VPL_PATH_ID(particle, hit) (LM_VPL_PATH_BIT | (uint64_t)(particle) << 11 | (uint64_t)(hit))

struct lm_vpl_set *lm_vpl_trace(const struct lm_scene *s, const struct lm_bvh *b,
				const struct lm_vpl_params *p, char *err, size_t errlen);

/* Particles launched at most per VPL asked: a scene whose particles
 * mostly leave it or land on black surfaces ends with fewer VPLs. */
#define LM_VPL_PARTICLE_CAP 50

/* When set v has fewer VPLs than asked: writes why into buf ("25001 VPLs
 * of the 100000 asked: ...", one line) and returns 1; else buf is empty
 * and it returns 0. */
int lm_vpl_shortfall(const struct lm_vpl_set *v, size_t asked, char *buf, size_t len);
void lm_vpl_set_free(struct lm_vpl_set *v);

/* Scalar power of one VPL, used to draw VPLs in proportion to power: the
 * flux (W, mean over RGB) it sends out, comparable between types:
 *   ORIENTED     mean(power) * (mean(kd) + mean(ks))  (an area sample: power)
 *   OMNI         mean(power) * 4 pi (point), or * 2 pi (1 - (cos_outer +
 *                cos_inner) / 2) for a spot (its cone's solid angle)
 *   DIRECTIONAL  mean(power) * pad0, the scene's cross-section pi R^2 (m^2,
 *                R = half the diagonal) that lm_vpl_trace stores there;
 *                pad0 == 0 (VPLs made by hand) counts as 1 m^2. */
float lm_vpl_luminous_weight(const struct lm_vpl *v);

/* The set's indices along a Morton curve of the VPLs' positions, the
 * directional ones (no position) last, ties in index order: consecutive
 * lights are near each other, for loops whose work touches what is near
 * each light.  order has room for v->count.  Returns 0 or -ENOMEM. */
int lm_vpl_spatial_order(const struct lm_vpl_set *v, uint32_t *order);

#endif
