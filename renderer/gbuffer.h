/* gbuffer.h -- one gather point per pixel, from camera rays through the
 * pixel centres (Embree).  Pixels that see no surface have valid = 0 and
 * shade to zero; emission[] holds what the pixel sees directly (emissive
 * surfaces, the sky), added to every method's image. */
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

/* The world-space offset used to lift points off surfaces. */
float lm_surface_epsilon(const struct lm_scene *s);

#endif
