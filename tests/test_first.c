/* test_first.c -- what a first user meets (issue 32): the default view of
 * a scene without a camera, the default light of a scene lit only by weak
 * emissive surfaces, the default method. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "scene.h"
#include "util.h"

#include <math.h>
#include <string.h>

/* A unit cube [0, 1]^3 seen from outside, one material per face (front
 * faces outwards), no camera. */
static struct lm_scene *unit_cube(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("cube");
	float grey[3] = { 0.5f, 0.5f, 0.5f };
	for (int axis = 0; s && axis < 3; axis++)
		for (int side = 0; side < 2; side++) {
			/* face centre, and u, v with u x v outwards */
			float c[3] = { 0.5f, 0.5f, 0.5f }, u[3] = { 0 }, v[3] = { 0 };
			int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
			c[axis] = (float)side;
			u[a1] = 0.5f;
			v[a2] = side ? 0.5f : -0.5f;
			int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
			if (m < 0 || lm_fix_quad(s, c, u, v, m)) {
				lm_scene_free(s);
				s = NULL;
			}
		}
	return lm_fix_finish(s, err, errlen);
}

/* The faces a camera sees: for each outward axis direction (+X -X +Y -Y
 * +Z -Z), the pixels whose gather point's normal is that direction. */
static int view_faces(const struct lm_scene *s, int w, int h, size_t count[6], int *border,
		      int *span, char *err, size_t errlen)
{
	struct lm_bvh *b = lm_bvh_create(s, err, errlen);
	struct lm_gbuffer *g = b ? lm_gbuffer_create(s, b, NULL, NULL, w, h, err, errlen) : NULL;
	if (!g) {
		lm_bvh_destroy(b);
		return -1;
	}
	memset(count, 0, 6 * sizeof(size_t));
	*border = 0;
	int x0 = w, x1 = -1;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			size_t i = (size_t)y * w + x;
			if (!g->valid[i])
				continue;
			if (x == 0 || y == 0 || x == w - 1 || y == h - 1)
				(*border)++;
			x0 = x < x0 ? x : x0;
			x1 = x > x1 ? x : x1;
			const float *n = g->points[i].nrm;
			for (int a = 0; a < 3; a++) {
				if (n[a] > 0.99f)
					count[2 * a]++;
				if (n[a] < -0.99f)
					count[2 * a + 1]++;
			}
		}
	*span = x1 - x0 + 1; /* columns from the leftmost to the rightmost hit */
	lm_gbuffer_free(g);
	lm_bvh_destroy(b);
	return 0;
}

/* The default view of a unit cube shows three faces (top, front, right:
 * a three-quarter view from above), each a fair share of the image, and
 * the cube fits with a margin (no pixel of the border sees it).  The old
 * default (straight down -Z) showed one face. */
LM_TEST(first_default_view_unit_cube_three_faces)
{
	char err[256];
	struct lm_scene *s = unit_cube(err, sizeof(err));
	LM_CHECK(s, "cube: %s", err);
	LM_CHECK(s->camera_default, "the cube has no camera, yet camera_default is not set");
	size_t n[6];
	int border, span;
	int w = 96, h = 96;
	int rc = view_faces(s, w, h, n, &border, &span, err, sizeof(err));
	LM_CHECK(rc == 0, "gbuffer: %s", err);
	LM_NOTE("faces seen (pixels of %d): +X %zu -X %zu +Y %zu -Y %zu +Z %zu -Z %zu; eye %.3f %.3f %.3f",
		w * h, n[0], n[1], n[2], n[3], n[4], n[5], s->camera.eye[0], s->camera.eye[1],
		s->camera.eye[2]);
	size_t total = n[0] + n[2] + n[4];
	LM_CHECK(n[1] == 0 && n[3] == 0 && n[5] == 0, "a back face is seen: -X %zu -Y %zu -Z %zu",
		 n[1], n[3], n[5]);
	for (int a = 0; a < 3; a++)
		LM_CHECK(n[2 * a] > total / 10, "face +%c has %zu of the cube's %zu pixels (want > 10 %%)",
			 "XYZ"[a], n[2 * a], total);
	LM_CHECK(n[4] > n[0], "the front (+Z, %zu pixels) is not the larger side face (+X: %zu)",
		 n[4], n[0]);
	LM_CHECK(border == 0, "%d border pixels see the cube: no margin", border);
	/* fitted: the cube fills a good part of the frame, not a speck */
	LM_CHECK(total > (size_t)(w * h) / 5, "the cube covers %zu of %d pixels: not fitted",
		 total, w * h);
	/* the default sun follows the view: over the camera's shoulder, above */
	struct lm_sky sky;
	lm_scene_default_sky(s, &sky);
	float to_eye[3];
	for (int k = 0; k < 3; k++)
		to_eye[k] = -s->camera.forward[k];
	LM_CHECK(sky.sun_direction[1] > 0 && lm_dot(sky.sun_direction, to_eye) > 0,
		 "default sun %g %g %g is not above and behind the camera",
		 sky.sun_direction[0], sky.sun_direction[1], sky.sun_direction[2]);
	lm_scene_free(s);
}

/* lm_scene_default_camera fits any box: a long flat one (10 x 0 x 1)
 * stays inside the frame too, and a scene with a camera keeps it. */
LM_TEST(first_default_view_fits_flat_box)
{
	char err[256];
	struct lm_scene *s = lm_fix_scene_new("slab");
	float grey[3] = { 0.5f, 0.5f, 0.5f };
	float c[3] = { 0, 0, 0 }, u[3] = { 5, 0, 0 }, v[3] = { 0, 0, -0.5f };
	int m = s ? lm_fix_material(s, grey, 0.0f, 1.0f, NULL) : -1;
	LM_CHECK(m >= 0 && lm_fix_quad(s, c, u, v, m) == 0, "slab");
	s = lm_fix_finish(s, err, sizeof(err));
	LM_CHECK(s, "finish: %s", err);
	size_t n[6];
	int border, span;
	LM_CHECK(view_faces(s, 128, 128, n, &border, &span, err, sizeof(err)) == 0, "gbuffer: %s",
		 err);
	/* seen from above, inside the frame, and spanning most of its width */
	LM_CHECK(n[2] > 0 && border == 0 && span > 128 / 2 && span < 128,
		 "slab: top %zu pixels, border %d, %d columns wide of 128", n[2], border, span);
	lm_scene_free(s);

	s = lm_fix_scene_new("cam");
	m = s ? lm_fix_material(s, grey, 0.0f, 1.0f, NULL) : -1;
	LM_CHECK(m >= 0 && lm_fix_quad(s, c, u, v, m) == 0, "quad");
	float eye[3] = { 0, 0, 9 }, fwd[3] = { 0, 0, -1 }, up[3] = { 0, 1, 0 };
	lm_fix_camera(s, eye, fwd, up, 0.5f);
	s = lm_fix_finish(s, err, sizeof(err));
	LM_CHECK(s, "finish: %s", err);
	LM_CHECK(!s->camera_default && s->camera.eye[2] == 9 && s->camera.yfov == 0.5f,
		 "a given camera was replaced");
	lm_scene_free(s);
}
