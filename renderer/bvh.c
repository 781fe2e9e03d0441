/* bvh.c -- the scene's Embree BVH; see bvh.h.
 *
 * DESIGN: one Embree device per lm_bvh and a single
 * triangle geometry whose primitive IDs are the scene's triangle indices
 * (so lm_hit.tri indexes struct lm_scene directly).  Vertex and index data
 * are copied into Embree-owned buffers (rtcSetNewGeometryBuffer), which
 * handles Embree's padding rule and lets the scene's arrays change later
 * without dangling pointers.  Queries (rtcIntersect1/rtcOccluded1 on
 * committed scenes) keep all state on the caller's stack, so any number of
 * threads may query one lm_bvh at once.  Embree errors are collected by the
 * device error callback into the lm_bvh and reported through err.
 * Two Embree scenes share that one geometry (its buffers are held once):
 *   - `closest`, for lm_bvh_intersect (camera rays, particle paths), is
 *     built with RTC_SCENE_FLAG_ROBUST (watertight traversal).  Without
 *     it a ray through a shared edge can miss both triangles: a camera ray
 *     then sees what lies behind the surface -- the inside of a closed
 *     mesh, the sky, nothing -- and the pixel goes black (issue 18: the
 *     diagonal of BoxTextured, a plane of thin triangles);
 *   - `occlusion`, for the shadow rays of the oracle, is not robust: it
 *     traces about twice as fast, and a shadow ray that slips through an
 *     edge only lets one VPL through to one pixel, a speck among
 *     thousands of lights.
 * Alpha (scene.h: MASK, and BLEND as a mask at 0.5): a scene with such a
 * material gets an Embree filter function on its geometry, for both
 * scenes, that rejects a hit where lm_scene_cut says the point is cut
 * away: camera rays, particle paths and shadow rays all pass the holes.
 * A scene without alpha installs none and pays nothing.
 * Build quality MEDIUM: HIGH builds slower for no clear tracing gain
 * (bench/TUNING.md, "Embree build quality", and "Ray rate").
 * lm_bvh_create_poll hands its stop to Embree's progress monitor, asked
 * from the build threads (over a thousand times for a 180k triangle
 * build), so a daemon shutting down gives a scene's load up mid-build.
 */
#include "bvh.h"
#include "scene.h"
#include "util.h"

#include <embree3/rtcore.h>
#include <math.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct lm_bvh {
	RTCDevice device;
	RTCScene closest;   /* robust: lm_bvh_intersect */
	RTCScene occlusion; /* fast: lm_bvh_occluded, lm_bvh_occluded_packet */
	char error[256]; /* first Embree error during the build */
};

/* Embree's filter for intersect and occluded queries (alpha cut-outs). */
static void bvh_alpha_filter(const struct RTCFilterFunctionNArguments *a)
{
	const struct lm_scene *s = a->geometryUserPtr;
	for (unsigned i = 0; i < a->N; i++) {
		if (a->valid[i] != -1)
			continue;
		/* RTCHitN's SOA layout (rtcore_ray.h; its accessors are C++):
		 * Ng x, y, z, u, v, primID, ... each N wide */
		const float *hf = (const float *)a->hit;
		const unsigned *hu = (const unsigned *)a->hit;
		unsigned prim = hu[5 * a->N + i];
		float u = hf[3 * a->N + i], v = hf[4 * a->N + i];
		if (lm_scene_cut(s, prim, u, v))
			a->valid[i] = 0;
	}
}

static void bvh_error(void *user, enum RTCError code, const char *msg)
{
	struct lm_bvh *b = user;
	if (!b->error[0])
		snprintf(b->error, sizeof(b->error), "embree error %d: %s", (int)code,
			 msg ? msg : "(no message)");
}

struct bvh_poll {
	int (*stop)(void *ud);
	void *ud;
	atomic_int stopped; /* set from Embree's build threads */
};

/* Embree's progress monitor: false gives the build up. */
static bool bvh_progress(void *ptr, double n)
{
	struct bvh_poll *p = ptr;
	(void)n;
	if (!atomic_load(&p->stopped) && p->stop(p->ud))
		atomic_store(&p->stopped, 1);
	return !atomic_load(&p->stopped);
}

/* Builds both scenes, polling p if it has a stop; 1 when p gave up. */
static int bvh_commit(struct lm_bvh *b, struct bvh_poll *p)
{
	if (p->stop) {
		rtcSetSceneProgressMonitorFunction(b->closest, bvh_progress, p);
		rtcSetSceneProgressMonitorFunction(b->occlusion, bvh_progress, p);
	}
	rtcCommitScene(b->closest);
	if (!atomic_load(&p->stopped))
		rtcCommitScene(b->occlusion);
	return atomic_load(&p->stopped);
}

struct lm_bvh *lm_bvh_create(const struct lm_scene *s, char *err, size_t errlen)
{
	return lm_bvh_create_poll(s, NULL, NULL, err, errlen);
}

struct lm_bvh *lm_bvh_create_poll(const struct lm_scene *s, int (*stop)(void *ud), void *ud,
				  char *err, size_t errlen)
{
	struct bvh_poll poll = { .stop = stop, .ud = ud };
	struct lm_bvh *b = calloc(1, sizeof(*b));
	RTCGeometry geom = NULL;
	if (!b) {
		lm_seterr(err, errlen, "bvh: out of memory");
		return NULL;
	}
	if (!s || !s->ntris || !s->nverts || !s->positions || !s->indices) {
		lm_seterr(err, errlen, "bvh: scene has no triangles");
		goto fail;
	}
	if (s->ntris > 0x7fffffffu || s->nverts > 0x7fffffffu) {
		lm_seterr(err, errlen, "bvh: scene too large (%zu triangles)", s->ntris);
		goto fail;
	}
	b->device = rtcNewDevice(NULL);
	if (!b->device) {
		lm_seterr(err, errlen, "bvh: cannot create Embree device (error %d)",
			  (int)rtcGetDeviceError(NULL));
		goto fail;
	}
	rtcSetDeviceErrorFunction(b->device, bvh_error, b);

	geom = rtcNewGeometry(b->device, RTC_GEOMETRY_TYPE_TRIANGLE);
	if (!geom)
		goto embree_fail;
	float *v = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
					   3 * sizeof(float), s->nverts);
	unsigned *ix = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
					       3 * sizeof(unsigned), s->ntris);
	if (!v || !ix)
		goto embree_fail;
	memcpy(v, s->positions, s->nverts * 3 * sizeof(float));
	for (size_t i = 0; i < 3 * s->ntris; i++) {
		if (s->indices[i] >= s->nverts) {
			lm_seterr(err, errlen, "bvh: index %u out of range (%zu vertices)",
				  s->indices[i], s->nverts);
			goto fail;
		}
		ix[i] = s->indices[i];
	}
	rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_MEDIUM);
	if (lm_scene_has_alpha(s)) {
		rtcSetGeometryUserData(geom, (void *)s);
		rtcSetGeometryIntersectFilterFunction(geom, bvh_alpha_filter);
		rtcSetGeometryOccludedFilterFunction(geom, bvh_alpha_filter);
	}
	rtcCommitGeometry(geom);

	b->closest = rtcNewScene(b->device);
	b->occlusion = rtcNewScene(b->device);
	if (!b->closest || !b->occlusion)
		goto embree_fail;
	rtcSetSceneFlags(b->closest, RTC_SCENE_FLAG_ROBUST);
	rtcSetSceneBuildQuality(b->closest, RTC_BUILD_QUALITY_MEDIUM);
	rtcSetSceneBuildQuality(b->occlusion, RTC_BUILD_QUALITY_MEDIUM);
	rtcAttachGeometryByID(b->closest, geom, 0);
	rtcAttachGeometryByID(b->occlusion, geom, 0);
	rtcReleaseGeometry(geom);
	geom = NULL;
	if (bvh_commit(b, &poll)) {
		lm_seterr(err, errlen, "bvh: build stopped");
		goto fail;
	}
	if (b->error[0] || rtcGetDeviceError(b->device) != RTC_ERROR_NONE)
		goto embree_fail;
	return b;

embree_fail:
	lm_seterr(err, errlen, "bvh: %s", b->error[0] ? b->error : "Embree failed");
fail:
	if (geom)
		rtcReleaseGeometry(geom);
	lm_bvh_destroy(b);
	return NULL;
}

void lm_bvh_destroy(struct lm_bvh *b)
{
	if (!b)
		return;
	if (b->closest)
		rtcReleaseScene(b->closest);
	if (b->occlusion)
		rtcReleaseScene(b->occlusion);
	if (b->device)
		rtcReleaseDevice(b->device);
	free(b);
}

static void bvh_ray(struct RTCRay *r, const float org[3], const float dir[3], float tnear,
		    float tfar)
{
	r->org_x = org[0];
	r->org_y = org[1];
	r->org_z = org[2];
	r->tnear = tnear;
	r->dir_x = dir[0];
	r->dir_y = dir[1];
	r->dir_z = dir[2];
	r->time = 0.0f;
	r->tfar = tfar;
	r->mask = 0xffffffffu;
	r->id = 0;
	r->flags = 0;
}

int lm_bvh_intersect(const struct lm_bvh *b, const float org[3], const float dir[3],
		     float tnear, float tfar, struct lm_hit *hit)
{
	struct RTCIntersectContext ctx;
	struct RTCRayHit rh;
	if (!(tfar > tnear))
		return 0;
	rtcInitIntersectContext(&ctx);
	bvh_ray(&rh.ray, org, dir, tnear, tfar);
	rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
	rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
	rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
	rtcIntersect1(b->closest, &ctx, &rh);
	if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID)
		return 0;
	hit->t = rh.ray.tfar;
	hit->tri = rh.hit.primID;
	hit->b1 = rh.hit.u;
	hit->b2 = rh.hit.v;
	return 1;
}

int lm_bvh_occluded(const struct lm_bvh *b, const float org[3], const float dir[3],
		    float tnear, float tfar)
{
	struct RTCIntersectContext ctx;
	struct RTCRay r;
	if (!(tfar > tnear))
		return 0;
	rtcInitIntersectContext(&ctx);
	bvh_ray(&r, org, dir, tnear, tfar);
	rtcOccluded1(b->occlusion, &ctx, &r);
	return r.tfar == -INFINITY;
}

void lm_bvh_occluded_packet(const struct lm_bvh *b, size_t n,
			    const float org[][3], const float dir[][3], const float *tfar,
			    unsigned char *blocked)
{
	struct RTCIntersectContext ctx;
	struct RTCRay8 r;
	_Static_assert(LM_BVH_PACKET == 8, "lm_bvh_occluded_packet traces RTCRay8");
	int valid[LM_BVH_PACKET];
	int any = 0;
	rtcInitIntersectContext(&ctx);
	ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
	for (size_t k = 0; k < LM_BVH_PACKET; k++) {
		int on = k < n && tfar[k] > 0;
		valid[k] = on ? -1 : 0;
		any |= on;
		r.org_x[k] = on ? org[k][0] : 0.0f;
		r.org_y[k] = on ? org[k][1] : 0.0f;
		r.org_z[k] = on ? org[k][2] : 0.0f;
		r.dir_x[k] = on ? dir[k][0] : 0.0f;
		r.dir_y[k] = on ? dir[k][1] : 0.0f;
		r.dir_z[k] = on ? dir[k][2] : 1.0f;
		r.tnear[k] = 0.0f;
		r.tfar[k] = on ? tfar[k] : 0.0f;
		r.time[k] = 0.0f;
		r.mask[k] = 0xffffffffu;
		r.id[k] = 0;
		r.flags[k] = 0;
	}
	if (any)
		rtcOccluded8(valid, b->occlusion, &ctx, &r);
	for (size_t k = 0; k < n; k++)
		blocked[k] = valid[k] && r.tfar[k] == -INFINITY;
}

_Static_assert(sizeof(struct lm_shadow_ray) == sizeof(struct RTCRay) &&
		       offsetof(struct lm_shadow_ray, tnear) == offsetof(struct RTCRay, tnear) &&
		       offsetof(struct lm_shadow_ray, dir) == offsetof(struct RTCRay, dir_x) &&
		       offsetof(struct lm_shadow_ray, time) == offsetof(struct RTCRay, time) &&
		       offsetof(struct lm_shadow_ray, tfar) == offsetof(struct RTCRay, tfar) &&
		       offsetof(struct lm_shadow_ray, flags) == offsetof(struct RTCRay, flags),
	       "struct lm_shadow_ray is laid out as RTCRay");

void lm_bvh_occluded_stream(const struct lm_bvh *b, struct lm_shadow_ray *ray, size_t n,
			    int coherent)
{
	struct RTCIntersectContext ctx;
	rtcInitIntersectContext(&ctx);
	ctx.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT
			     : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
	while (n) {
		unsigned m = n > 65536 ? 65536 : (unsigned)n;
		rtcOccluded1M(b->occlusion, &ctx, (struct RTCRay *)ray, m, sizeof(*ray));
		ray += m;
		n -= m;
	}
}
