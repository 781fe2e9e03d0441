/* gbuffer.h -- one gather point per pixel, from camera rays through the
 * pixel centres (Embree).  Pixels that see no surface have valid = 0 and
 * shade to zero; emission[] holds what the pixel sees directly (emissive
 * surfaces seen from their front face, the sky for misses), added to every
 * method's image.
 *
 * Camera: pinhole at camera->eye, right = forward x up, vertical field of
 * view yfov, aspect width/height; pixel (x, y) shoots through its centre,
 * row 0 at the top.  A gather point sits lm_surface_epsilon off the hit
 * along the geometric normal turned to the camera's side; its shading
 * normal is the interpolated one turned to that side, or the geometric one
 * where the interpolated normal faces away from wo.
 *
 * Materials (lm_surface_material, also used for bounce VPLs):
 *   kd = (1 - metallic) * base, ks = mix(0.04, base, metallic),
 *   except ks = 0 when roughness >= LM_LAMBERT_ROUGHNESS: a fully rough
 *   material is pure Lambert (no 4 % glossy floor), so analytic
 *   diffuse scenes are exactly rho/pi. */
#ifndef LM_GBUFFER_H
#define LM_GBUFFER_H

#include <stddef.h>
#include <stdint.h>
#include "shade.h"

struct lm_scene;
struct lm_bvh;
struct lm_camera;
struct lm_sky;

struct lm_gbuffer {
	int width, height;
	struct lm_gather *points; /* width*height, row 0 at the top */
	uint8_t *valid;
	float *emission;          /* width*height*3 */
};

/* camera NULL: the scene's camera; sky NULL: the scene's sky. */
struct lm_gbuffer *lm_gbuffer_create(const struct lm_scene *s, const struct lm_bvh *b,
				     const struct lm_camera *camera, const struct lm_sky *sky,
				     int width, int height, char *err, size_t errlen);
void lm_gbuffer_free(struct lm_gbuffer *g);

/* The world-space offset used to lift points off surfaces:
 * 1e-4 times the scene diagonal (1e-4 for a degenerate scene). */
float lm_surface_epsilon(const struct lm_scene *s);

#define LM_LAMBERT_ROUGHNESS 0.99f

struct lm_hit;
/* The hit point of h and its normals turned to the side of `towards`
 * (unit): ng the geometric normal, ns the interpolated one, or ng where
 * that faces away from `towards`.  Returns 1 when `towards` is on the
 * triangle's front side (its winding), 0 otherwise.  Shared by the
 * G-buffer and the VPL tracer so gather points and bounces agree. */
int lm_surface_frame(const struct lm_scene *s, const struct lm_hit *h, const float towards[3],
		     float pos[3], float ng[3], float ns[3]);

/* The BRDF parameters of triangle tri at barycentrics (b1, b2), by the
 * rule above. */
void lm_surface_material(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			 float kd[3], float ks[3], float *exponent);

#endif
