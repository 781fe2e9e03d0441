/* gbuffer.h -- the gather points: camera rays (Embree), one through every
 * pixel centre, and with spp > 1 several jittered ones in the pixels where
 * those first samples show an edge.  Points that see no surface have
 * valid = 0 and shade to zero; emission[] holds what a point sees directly
 * (emissive surfaces seen from their front face, the sky for misses),
 * added to every method's image.
 *
 * The points are a list, each with its pixel and filter weight; the image
 * is resolved from them (lm_gbuffer_resolve): pixel p = sum of weight *
 * value over p's points.  The filter is a box: a pixel's samples weigh
 * 1/n each and never reach a neighbour, so a pixel without an edge keeps
 * its one centre sample (weight 1) and is exactly its spp-1 value.
 *
 * Adaptive supersampling (spp > 1): the centre samples are shot first; a
 * pixel is an edge pixel when it differs from one of its 4 neighbours in
 * coverage (surface against miss), material, shading normal (more than
 * about 25 degrees) or depth (the neighbour lies more than two pixel
 * footprints off its tangent plane), and with shadow_edges also in what a
 * shadow probe sees: one shadow ray from each centre towards each probed
 * light (the sun, then directional lights, then point and spot lights,
 * strongest colour first, at most LM_GBUFFER_PROBES; emissive triangles
 * are not probed), a light counting as seen when it is in front of the
 * shading normal, inside a spot's cone and unblocked; neighbours differ
 * when their sets of seen lights do (a shadow or terminator boundary on a
 * flat floor, which the geometric test misses).  Edge pixels get spp samples placed
 * by N-rooks sampling (sample k in row stratum k and a permuted column
 * stratum, each jittered), the first replacing the centre sample; every
 * other pixel keeps one.  The jitter is fixed, the same for every render
 * (no seed): renders of one view at one size and spp share their gather
 * points, so a method's image at any seed compares with one reference
 * (samples moving between seeds would add edge noise to every error).
 *
 * Layout: the oracle sees the points as a grid of width x grid_height
 * (count = width * grid_height slots): points [0, width*height) are the
 * pixels' first samples in pixel order (point i belongs to pixel i), then
 * the extra samples pixel by pixel (pixel i's are points extra[i] ..
 * extra[i+1]), then invalid padding of weight 0 up to count.  With spp 1
 * that is exactly one point per pixel and grid_height = height.
 *
 * Camera: pinhole at camera->eye, right = forward x up, vertical field of
 * view yfov, aspect width/height; or orthographic (camera->ortho): rays
 * along forward from the plane through eye, half height ymag, half width
 * ymag * width/height (the vertical extent is kept whatever the file's
 * aspectRatio or xmag).  Pixel (x, y) shoots through its centre,
 * row 0 at the top.  A gather point sits lm_surface_epsilon off the hit
 * along the geometric normal turned to the camera's side (less near
 * another surface: lm_surface_lift); its shading
 * normal is the interpolated one (bent by the material's normal map)
 * turned to that side, or the geometric one where it faces away from wo.
 * Textures are filtered over the pixel's footprint (mipmaps, scene.c).
 *
 * Materials (lm_surface_material, also used for bounce VPLs):
 *   kd = (1 - metallic) * base, ks = mix(0.04, base, metallic), alpha =
 *   lm_roughness_alpha(roughness): the glTF BRDF of shade.h.  A material
 *   marked lambert (scenes built in code, e.g. the tests' analytic
 *   fixtures) gets ks = 0, pure Lambert kd / pi. */
#ifndef LM_GBUFFER_H
#define LM_GBUFFER_H

#include <stddef.h>
#include <stdint.h>
#include "shade.h"

/* The most samples a pixel may get (lm_render_params.spp). */
#define LM_MAX_SPP 64
/* The most lights shadow_edges probes (one shadow ray each per pixel). */
#define LM_GBUFFER_PROBES 4

struct lm_scene;
struct lm_bvh;
struct lm_camera;
struct lm_sky;

struct lm_gbuffer {
	int width, height;        /* the image, row 0 at the top */
	int grid_height;          /* rows of the point grid (width points each) */
	size_t count;             /* point slots: width * grid_height */
	struct lm_gather *points; /* count */
	uint8_t *valid;           /* count */
	float *emission;          /* count*3 */
	uint32_t *pixel;          /* count: the pixel of each point (0 for padding) */
	float *weight;            /* count: its filter weight (0 for padding) */
	uint32_t *extra;          /* width*height + 1: see Layout above */
	size_t edge_pixels;       /* pixels given more than one sample */
	size_t samples;           /* valid or not, padding excluded */
};

/* A cancel check for lm_gbuffer_build: fn(ud, fraction) on the calling
 * thread before every band of about 128k camera rays (the rays are traced
 * on lm_parallel_for's threads), fraction the share of the G-buffer done,
 * 0..1 and non-decreasing.  Non-zero stops the build. */
struct lm_gbuffer_poll {
	int (*fn)(void *ud, double fraction);
	void *ud;
};

/* camera NULL: the scene's camera; sky NULL: the scene's sky.  spp
 * 1..LM_MAX_SPP (above) samples in edge pixels (1: one per pixel
 * centre); poll NULL: none.  Returns 0 with the G-buffer in *out, or
 * -EINVAL (a bad size, spp or camera), -ENOMEM or -ECANCELED (the poll
 * said stop) with *out NULL, err set and nothing left allocated. */
int lm_gbuffer_build(const struct lm_scene *s, const struct lm_bvh *b,
		     const struct lm_camera *camera, const struct lm_sky *sky, int width,
		     int height, int spp, const struct lm_gbuffer_poll *poll,
		     struct lm_gbuffer **out, char *err, size_t errlen);
/* lm_gbuffer_build with shadow_edges: non-zero adds the shadow probes'
 * edges (above; only with spp > 1), 0 is lm_gbuffer_build exactly. */
int lm_gbuffer_build_opt(const struct lm_scene *s, const struct lm_bvh *b,
			 const struct lm_camera *camera, const struct lm_sky *sky, int width,
			 int height, int spp, int shadow_edges, const struct lm_gbuffer_poll *poll,
			 struct lm_gbuffer **out, char *err, size_t errlen);
/* lm_gbuffer_build without a poll: the G-buffer, or NULL with err set. */
struct lm_gbuffer *lm_gbuffer_create_spp(const struct lm_scene *s, const struct lm_bvh *b,
					 const struct lm_camera *camera, const struct lm_sky *sky,
					 int width, int height, int spp, char *err, size_t errlen);
/* The same with spp 1. */
struct lm_gbuffer *lm_gbuffer_create(const struct lm_scene *s, const struct lm_bvh *b,
				     const struct lm_camera *camera, const struct lm_sky *sky,
				     int width, int height, char *err, size_t errlen);
void lm_gbuffer_free(struct lm_gbuffer *g);

/* Resolves per-point values src (count*3) into pixels dst (width*height*3):
 * dst[p] = sum over p's points of weight * src.  With one point of weight
 * 1 a pixel's value is copied exactly. */
void lm_gbuffer_resolve(const struct lm_gbuffer *g, const float *src, float *dst);

/* The world-space offset used to lift points off surfaces:
 * 1e-4 times the scene diagonal (1e-4 for a degenerate scene). */
float lm_surface_epsilon(const struct lm_scene *s);

struct lm_hit;
/* The hit point of h and its normals turned to the side of `towards`
 * (unit): ng the geometric normal, ns the interpolated one, or ng where
 * that faces away from `towards`.  Returns 1 when `towards` is on the
 * triangle's front side (its winding), 0 otherwise.  Shared by the
 * G-buffer and the VPL tracer so gather points and bounces agree. */
int lm_surface_frame(const struct lm_scene *s, const struct lm_hit *h, const float towards[3],
		     float pos[3], float ng[3], float ns[3]);

/* pos (on a surface) lifted along ng (unit, the side it is seen from) by
 * eps, or by half the distance to the first other surface that way when
 * that is nearer: a fixed lift near a corner (a moulding meeting a floor)
 * crosses the other surface and leaves the point inside it, where every
 * light is blocked and the pixel is black.  Used for gather points and
 * VPLs.  out may alias pos. */
void lm_surface_lift(const struct lm_bvh *b, const float pos[3], const float ng[3], float eps,
		     float out[3]);

/* The BRDF parameters of triangle tri at barycentrics (b1, b2), by the
 * rule above. */
void lm_surface_material(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			 float kd[3], float ks[3], float *alpha);
/* The same with textures filtered for a sample of world width foot (the
 * camera's pixel footprint; 0: the finest level). */
void lm_surface_material_lod(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			     float foot, float kd[3], float ks[3], float *alpha);

#endif
