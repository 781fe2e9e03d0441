/* test_shadow_edges.c -- shadow_edges (gbuffer.h): pixels whose centres'
 * shadow probes disagree get supersampled too.  A flat floor, seen from
 * above, under a sun that travels along (1, -1, 0): a square blocker,
 * turned 30 degrees, floats at height 0.5 outside the view and casts a
 * shadow with straight and diagonal borders onto the floor.  The view has
 * no geometric edge at all, so without the option no pixel gets more
 * samples; with it, exactly the pixels at the shadow's border do, and the
 * image is closer to one with 64 samples in every pixel. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "render.h"
#include "render_json.h"
#include "scene.h"
#include "../server/job_parse.h"

#include <jansson.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SE_HALF 0.4f    /* the blocker's half-size */
#define SE_TURN 0.5236f /* its rotation about Y (30 degrees) */
#define SE_CX (-1.2f)   /* its centre's X (Z 0), at height SE_Y */
#define SE_Y 0.5f       /* the sun moves X by SE_Y on the way to the floor */
#define SE_SIZE 48      /* image side: the camera at height 1 sees |X|, |Z| < 1 */

static struct lm_scene *shadow_scene(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("shadow-edge");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { 0.5f, 0.5f, 0.5f };
	float fc[3] = { 0, 0, 0 }, fu[3] = { 2, 0, 0 }, fv[3] = { 0, 0, -2 };
	float ct = cosf(SE_TURN), st = sinf(SE_TURN), bc[3] = { SE_CX, SE_Y, 0 };
	float u[3] = { SE_HALF * ct, 0, -SE_HALF * st }, v[3] = { -SE_HALF * st, 0, -SE_HALF * ct };
	struct lm_light sun = { .type = LM_LIGHT_DIRECTIONAL,
				.direction = { 0.70710678f, -0.70710678f, 0 },
				.color = { 3, 3, 3 } };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
	if (m < 0 || lm_fix_quad(s, fc, fu, fv, m) || lm_fix_quad(s, bc, u, v, m) ||
	    lm_fix_light(s, &sun)) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	float eye[3] = { 0, 1, 0 }, fwd[3] = { 0, -1, 0 }, up[3] = { 0, 0, -1 };
	lm_fix_camera(s, eye, fwd, up, 0.5f * 3.14159265f);
	return lm_fix_finish(s, err, errlen);
}

/* The distance, in pixels, from pixel (x, y)'s centre to the shadow's
 * outline on the floor: the blocker's square moved by SE_Y along X. */
static float shadow_distance(int x, int y)
{
	float X = 2.0f * (x + 0.5f) / SE_SIZE - 1.0f - (SE_CX + SE_Y);
	float Z = -(1.0f - 2.0f * (y + 0.5f) / SE_SIZE);
	float ct = cosf(SE_TURN), st = sinf(SE_TURN);
	float a = X * ct - Z * st, b = -X * st - Z * ct;
	float d = fmaxf(fabsf(a), fabsf(b)) - SE_HALF;
	return fabsf(d) * SE_SIZE / 2.0f;
}

static int same_gbuffer(const struct lm_gbuffer *a, const struct lm_gbuffer *b)
{
	size_t n = (size_t)a->width * a->height;
	return a->count == b->count && a->samples == b->samples &&
	       a->edge_pixels == b->edge_pixels && a->grid_height == b->grid_height &&
	       !memcmp(a->points, b->points, a->count * sizeof(*a->points)) &&
	       !memcmp(a->valid, b->valid, a->count) &&
	       !memcmp(a->emission, b->emission, a->count * 3 * sizeof(float)) &&
	       !memcmp(a->pixel, b->pixel, a->count * sizeof(*a->pixel)) &&
	       !memcmp(a->weight, b->weight, a->count * sizeof(*a->weight)) &&
	       !memcmp(a->extra, b->extra, (n + 1) * sizeof(*a->extra));
}

LM_TEST(shadow_edges_sample_only_the_shadow_border)
{
	char err[512] = "";
	struct lm_scene *s = shadow_scene(err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int S = SE_SIZE;
	struct lm_gbuffer *today = lm_gbuffer_create_spp(s, b, NULL, NULL, S, S, 4, err, sizeof(err));
	struct lm_gbuffer *off = NULL, *on = NULL, *on1 = NULL;
	LM_CHECK(today, "gbuffer: %s", err);
	LM_CHECK(lm_gbuffer_build_opt(s, b, NULL, NULL, S, S, 4, 0, NULL, &off, err,
				      sizeof(err)) == 0 &&
			 lm_gbuffer_build_opt(s, b, NULL, NULL, S, S, 4, 1, NULL, &on, err,
					      sizeof(err)) == 0 &&
			 lm_gbuffer_build_opt(s, b, NULL, NULL, S, S, 1, 1, NULL, &on1, err,
					      sizeof(err)) == 0,
		 "gbuffer: %s", err);
	LM_CHECK(same_gbuffer(today, off), "shadow_edges 0 differs from lm_gbuffer_build");
	LM_CHECK(today->edge_pixels == 0, "a flat floor has %zu geometric edge pixels",
		 today->edge_pixels);
	LM_CHECK(on1->edge_pixels == 0 && on1->samples == (size_t)S * S,
		 "spp 1 with shadow_edges: %zu edge pixels", on1->edge_pixels);
	size_t far = 0, near = 0, near_plain = 0;
	for (int y = 0; y < S; y++)
		for (int x = 0; x < S; x++) {
			int i = y * S + x, edge = on->extra[i + 1] > on->extra[i];
			float d = shadow_distance(x, y);
			near += d < 0.5f;
			near_plain += !edge && d < 0.5f;
			far += edge && d > 1.5f;
			if (!edge)
				LM_CHECK(!memcmp(&on->points[i], &off->points[i], sizeof(on->points[i])),
					 "plain pixel %d differs with shadow_edges", i);
		}
	LM_NOTE("shadow_edges %dx%d spp 4: %zu edge pixels (0 without), %zu of them more than "
		"1.5 px off the shadow's border, %zu of %zu border pixels without", S, S,
		on->edge_pixels, far, near_plain, near);
	LM_CHECK(near > 20 && near_plain == 0, "%zu of %zu border pixels not supersampled",
		 near_plain, near);
	LM_CHECK(far == 0, "%zu edge pixels away from the shadow's border", far);
	LM_CHECK(on->samples == (size_t)S * S + 3 * on->edge_pixels, "%zu samples", on->samples);
	lm_gbuffer_free(today);
	lm_gbuffer_free(off);
	lm_gbuffer_free(on);
	lm_gbuffer_free(on1);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

static struct lm_image *render(const struct lm_scene *s, const struct lm_bvh *b, int size,
			       int spp, int shadow_edges, char *err, size_t errlen)
{
	struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .width = size,
				      .height = size, .spp = spp, .shadow_edges = shadow_edges,
				      .seed = 1, .visibility = LM_VIS_RAYTRACE, .vpls = 16 };
	struct lm_image *img = NULL;
	return lm_render(s, b, &p, &img, NULL, NULL, NULL, err, errlen) == 0 ? img : NULL;
}

/* sqrt(sum (a - r)^2 / sum r^2) over the pixels' RGB. */
static double rel_rms(const float *a, const float *r, size_t n)
{
	double e = 0, t = 0;
	for (size_t k = 0; k < 3 * n; k++) {
		e += ((double)a[k] - r[k]) * ((double)a[k] - r[k]);
		t += (double)r[k] * r[k];
	}
	return t > 0 ? sqrt(e / t) : INFINITY;
}

LM_TEST(shadow_edges_bring_the_image_closer_to_supersampled)
{
	char err[512] = "";
	struct lm_scene *s = shadow_scene(err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int S = SE_SIZE, F = 8, n = S * S;
	/* The truth: 8x the resolution at spp 1, box-filtered down (64
	 * samples in every pixel, the same VPLs: the seed is the same). */
	struct lm_image *big = render(s, b, S * F, 1, 0, err, sizeof(err));
	struct lm_image *off = render(s, b, S, 4, 0, err, sizeof(err));
	struct lm_image *on = render(s, b, S, 4, 1, err, sizeof(err));
	LM_CHECK(big && off && on, "render: %s", err);
	float *truth = calloc((size_t)n * 3, sizeof(float));
	LM_CHECK(truth, "out of memory");
	for (int y = 0; y < S * F; y++)
		for (int x = 0; x < S * F; x++)
			for (int c = 0; c < 3; c++)
				truth[3 * ((y / F) * S + x / F) + c] +=
					big->rgb[3 * ((size_t)y * S * F + x) + c] / (F * F);
	double e_off = rel_rms(off->rgb, truth, (size_t)n), e_on = rel_rms(on->rgb, truth, (size_t)n);
	LM_NOTE("shadow-edge floor %dx%d spp 4 against 64 samples a pixel: relative RMS %.4f "
		"without shadow_edges, %.4f with", S, S, e_off, e_on);
	LM_CHECK(e_on < 0.7 * e_off, "shadow_edges error %.4f, without %.4f", e_on, e_off);
	free(truth);
	lm_image_free(big);
	lm_image_free(off);
	lm_image_free(on);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* The option reaches a render from a job document (the params table) and
 * is reported in the render's parameters only when on. */
LM_TEST(shadow_edges_job_field_and_params_json)
{
	struct lmd_jobspec spec;
	char field[64] = "", err[256] = "";
	const char *body = "{\"scene\":\"cornell\",\"method\":\"reference\",\"spp\":4,"
			   "\"shadow_edges\":1}";
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
				  sizeof(err)) == 0, "%s: %s", field, err);
	LM_CHECK(spec.params.shadow_edges == 1 && spec.params.spp == 4, "shadow_edges %d spp %d",
		 spec.params.shadow_edges, spec.params.spp);
	json_t *on = lm_render_params_json(&spec.params);
	spec.params.shadow_edges = 0;
	json_t *off = lm_render_params_json(&spec.params);
	LM_CHECK(on && off, "lm_render_params_json failed");
	LM_CHECK(json_integer_value(json_object_get(on, "shadow_edges")) == 1 &&
			 !json_object_get(off, "shadow_edges"),
		 "params json: shadow_edges not reported as it should be");
	json_decref(on);
	json_decref(off);
}
