/* bvh.h -- the scene's Embree BVH: closest-hit and occlusion queries.
 *
 * One lm_bvh per resident scene, built once and shared read-only by every
 * thread (Embree's rtcIntersect1/rtcOccluded1 are thread-safe on a
 * committed scene).  The scene must outlive the BVH.
 */
#ifndef LM_BVH_H
#define LM_BVH_H

#include <stddef.h>
#include <stdint.h>

struct lm_scene;
struct lm_bvh;

struct lm_hit {
	float t;
	uint32_t tri;   /* triangle index in scene order */
	float b1, b2;   /* barycentrics of vertices 1 and 2 */
};

/* Builds the BVH.  Returns NULL with err set on failure. */
struct lm_bvh *lm_bvh_create(const struct lm_scene *s, char *err, size_t errlen);
/* The same, asking stop(ud) as the build goes (Embree's progress
 * monitor, from its build threads): non-zero gives the build up (NULL,
 * err "bvh: build stopped").  stop may be NULL. */
struct lm_bvh *lm_bvh_create_poll(const struct lm_scene *s, int (*stop)(void *ud), void *ud,
				  char *err, size_t errlen);
void lm_bvh_destroy(struct lm_bvh *b);

/* Closest hit along org + t*dir for t in (tnear, tfar).  Returns 1 on a hit
 * (filling *hit), 0 on a miss.  Watertight: a ray through an edge shared
 * by two triangles hits one of them. */
int lm_bvh_intersect(const struct lm_bvh *b, const float org[3], const float dir[3],
		     float tnear, float tfar, struct lm_hit *hit);
/* 1 if anything blocks org + t*dir for t in (tnear, tfar). */
int lm_bvh_occluded(const struct lm_bvh *b, const float org[3], const float dir[3],
		    float tnear, float tfar);

/* Up to LM_BVH_PACKET occlusion rays traced together (an Embree packet:
 * faster where they are coherent, e.g. neighbouring pixels towards one
 * light).  Ray k is org[k] + t dir[k], t in (0, tfar[k]); rays with
 * tfar[k] <= 0 are inactive.  blocked[k] = 1 if anything blocks ray k,
 * else 0 (0 for inactive rays).  Same answers as lm_bvh_occluded. */
#define LM_BVH_PACKET 8
void lm_bvh_occluded_packet(const struct lm_bvh *b, size_t n,
			    const float org[][3], const float dir[][3], const float *tfar,
			    unsigned char *blocked);

/* A shadow ray laid out as Embree's RTCRay (bvh.c checks it), so callers
 * fill arrays that lm_bvh_occluded_stream hands to Embree without a copy.
 * The ray is org + t dir, t in (tnear, tfar); mask all ones, id and flags
 * 0, time 0. */
struct lm_shadow_ray {
	float org[3], tnear;
	float dir[3], time;
	float tfar;
	unsigned mask, id, flags;
} __attribute__((aligned(16)));

/* Traces n shadow rays as one Embree ray stream (rtcOccluded1M) with the
 * coherent flag (neighbouring pixels towards one light: a column's rays)
 * or the incoherent one (one point towards many lights: a row's rays),
 * the fastest way each is traced here (bench/bench_rays.c, TUNING.md "Ray
 * rate").  On return ray[k].tfar is -INFINITY where something blocks ray
 * k, else unchanged: the same answers as lm_bvh_occluded. */
void lm_bvh_occluded_stream(const struct lm_bvh *b, struct lm_shadow_ray *ray, size_t n,
			    int coherent);

/* Fills r for org + t dir, t in (0, tfar). */
static inline void lm_shadow_ray_set(struct lm_shadow_ray *r, const float org[3],
				     const float dir[3], float tfar)
{
	r->org[0] = org[0], r->org[1] = org[1], r->org[2] = org[2];
	r->dir[0] = dir[0], r->dir[1] = dir[1], r->dir[2] = dir[2];
	r->tnear = 0.0f, r->time = 0.0f, r->tfar = tfar;
	r->mask = 0xffffffffu, r->id = 0, r->flags = 0;
}

#endif
