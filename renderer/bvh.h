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

#endif
