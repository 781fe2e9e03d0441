/* fixtures.h -- scenes, gather points and G-buffers built by hand for the
 * tests (no files, no loader).  Every scene comes from lm_scene_finish and
 * is freed with lm_scene_free; every builder returns NULL with err set on
 * failure.  Geometry is in metres, Y up.
 *
 * Conventions shared by the canned scenes:
 *   - the plane is the square y = 0, |x|, |z| <= half, front face +Y,
 *     Lambert (roughness 1, so ks = 0) with grey albedo rho;
 *   - the camera sits at (0, LM_FIX_CAM_FRAC * h, 0) looking straight down
 *     (-Y) with up = -Z and a 90 degree field of view, so pixel (x, y) of a
 *     W x H image sees the plane at
 *       X = c (2 (x + 0.5) / W - 1) W / H,   Z = -c (1 - 2 (y + 0.5) / H),
 *     c = LM_FIX_CAM_FRAC * h (lm_fix_pixel_point computes it);
 *   - h is the light's height above the plane.
 */
#ifndef LM_FIXTURES_H
#define LM_FIXTURES_H

#include <stddef.h>
#include <stdint.h>

#include "gbuffer.h"
#include "scene.h"
#include "shade.h"

#define LM_FIX_CAM_FRAC 0.4f
/* The occluder: a black square of half-size LM_FIX_OCCLUDER_FRAC * h at
 * height h / 2, centred under the light. */
#define LM_FIX_OCCLUDER_FRAC 0.1f

/* Low-level builders. */
struct lm_scene *lm_fix_scene_new(const char *name);
/* Appends a material; returns its index, or -1 out of memory.  emissive
 * may be NULL (black). */
int lm_fix_material(struct lm_scene *s, const float base[3], float metallic, float roughness,
		    const float emissive[3]);
/* Appends the quad with corners c -u -v, c +u -v, c +u +v, c -u +v (two
 * triangles, front face along u x v, flat normals).  Returns 0 or -1. */
int lm_fix_quad(struct lm_scene *s, const float c[3], const float u[3], const float v[3],
		int material);
/* Appends a light (copied).  Returns 0 or -1. */
int lm_fix_light(struct lm_scene *s, const struct lm_light *l);
int lm_fix_point_light(struct lm_scene *s, const float pos[3], float intensity);
void lm_fix_camera(struct lm_scene *s, const float eye[3], const float forward[3],
		   const float up[3], float yfov);
/* lm_scene_finish; on failure frees s and returns NULL with err set. */
struct lm_scene *lm_fix_finish(struct lm_scene *s, char *err, size_t errlen);

/* The plane (half-size half, albedo rho) under a point light of intensity
 * I (W/sr, white) at (0, h, 0); occluder: add the black square. */
struct lm_scene *lm_fix_plane_point(float half, float rho, float h, float intensity,
				    int occluder, char *err, size_t errlen);
/* The plane under a square emissive light (radiance L, white, half-size
 * a, centred at (0, h, 0), facing down). */
struct lm_scene *lm_fix_plane_area(float half, float rho, float h, float a, float L,
				   char *err, size_t errlen);
/* A closed box [-1, 1]^3 seen from inside (all walls albedo rho, front
 * faces inwards), with a point light of intensity I at the origin when
 * I > 0 and a square emissive patch (radiance L, half-size 0.25, facing
 * down) just under the ceiling when L > 0.  Camera at (0, 0, 0.9) looking
 * along -Z, 60 degree field of view. */
struct lm_scene *lm_fix_box(float rho, float intensity, float L, char *err, size_t errlen);

/* Where pixel (x, y) of a width x height image of a canned plane scene
 * with light height h hits the plane. */
void lm_fix_pixel_point(float h, int width, int height, int x, int y, float out[3]);

/* A Lambert gather point (kd = rho grey, ks = 0); wo NULL: along nrm. */
void lm_fix_gather(struct lm_gather *g, const float pos[3], const float nrm[3],
		   const float wo[3], float rho);
/* A width n, height 1 G-buffer holding copies of points, all valid, no
 * emission; free with lm_gbuffer_free.  NULL when out of memory. */
struct lm_gbuffer *lm_fix_gbuffer(const struct lm_gather *points, size_t n);

#endif
