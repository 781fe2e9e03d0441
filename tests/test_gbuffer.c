/* test_gbuffer.c -- adaptive supersampling (gbuffer.h): which pixels get
 * more samples and how the image is resolved from them.  A lit square,
 * turned 30 degrees, under a sun straight above, seen from above against
 * black: a high-contrast silhouette with a flat inside, where every lit
 * pixel is rho/pi E and every miss 0.  Checks: only pixels at the
 * silhouette get more samples, the layout and weights are consistent, the
 * silhouette gets intermediate values at spp 4 that it lacks at spp 1 and
 * covers the square's true area more closely, and everywhere else the
 * image is bit for bit the spp-1 image (box filter, fixed jitter). */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "gl.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SQ_HALF 0.6f   /* the square's half-size */
#define SQ_TURN 0.5236f /* its rotation about Y, radians (30 degrees) */
#define SQ_RHO 0.5f
#define SQ_E 3.0f      /* the sun's irradiance */
#define SQ_SIZE 64     /* image side; the camera at height 1 sees |X|, |Z| < 1 */

static struct lm_scene *square_scene(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("turned-square");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { SQ_RHO, SQ_RHO, SQ_RHO }, c[3] = { 0, 0, 0 };
	float ct = cosf(SQ_TURN), st = sinf(SQ_TURN);
	float u[3] = { SQ_HALF * ct, 0, -SQ_HALF * st }, v[3] = { -SQ_HALF * st, 0, -SQ_HALF * ct };
	struct lm_light sun = { .type = LM_LIGHT_DIRECTIONAL, .direction = { 0, -1, 0 },
				.color = { SQ_E, SQ_E, SQ_E } };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
	if (m < 0 || lm_fix_quad(s, c, u, v, m) || lm_fix_light(s, &sun)) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	float eye[3] = { 0, 1, 0 }, fwd[3] = { 0, -1, 0 }, up[3] = { 0, 0, -1 };
	lm_fix_camera(s, eye, fwd, up, 0.5f * 3.14159265f);
	return lm_fix_finish(s, err, errlen);
}

/* The distance, in pixels, from pixel (x, y)'s centre to the square's
 * outline (the camera maps X, Z in [-1, 1] to the image's width). */
static float outline_distance(int x, int y)
{
	float X = 2.0f * (x + 0.5f) / SQ_SIZE - 1.0f, Z = -(1.0f - 2.0f * (y + 0.5f) / SQ_SIZE);
	float ct = cosf(SQ_TURN), st = sinf(SQ_TURN);
	float a = X * ct - Z * st, b = -X * st - Z * ct; /* along u and v */
	float d = fmaxf(fabsf(a), fabsf(b)) - SQ_HALF;  /* outside: > 0 (near enough) */
	return fabsf(d) * SQ_SIZE / 2.0f;
}

LM_TEST(gbuffer_spp_samples_only_the_silhouette)
{
	char err[512] = "";
	struct lm_scene *s = square_scene(err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int W = SQ_SIZE, H = SQ_SIZE, n = W * H;
	struct lm_gbuffer *g1 = lm_gbuffer_create_spp(s, b, NULL, NULL, W, H, 1, err, sizeof(err));
	struct lm_gbuffer *g4 = lm_gbuffer_create_spp(s, b, NULL, NULL, W, H, 4, err, sizeof(err));
	LM_CHECK(g1 && g4, "gbuffer: %s", err);
	LM_CHECK(g1->edge_pixels == 0 && g1->grid_height == H && g1->count == (size_t)n &&
			 g1->samples == (size_t)n,
		 "spp 1: %zu edge pixels, grid height %d", g1->edge_pixels, g1->grid_height);
	size_t far_edges = 0, near_plain = 0, near = 0;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			int i = y * W + x;
			int edge = g4->extra[i + 1] > g4->extra[i];
			float d = outline_distance(x, y);
			near += d < 0.5f;
			far_edges += edge && d > 1.5f;
			near_plain += !edge && d < 0.5f;
			/* A pixel's weights sum to 1 and its points name it. */
			double sw = g4->weight[i];
			LM_CHECK(g4->pixel[i] == (uint32_t)i, "pixel %d's first point", i);
			for (uint32_t k = g4->extra[i]; k < g4->extra[i + 1]; k++) {
				LM_CHECK(g4->pixel[k] == (uint32_t)i, "point %u not of pixel %d", k, i);
				sw += g4->weight[k];
			}
			LM_CHECK(fabs(sw - 1.0) < 1e-6, "pixel %d's weights sum to %g", i, sw);
			LM_CHECK(edge ? g4->extra[i + 1] - g4->extra[i] == 3 : g4->weight[i] == 1.0f,
				 "pixel %d: %u extra samples, weight %g", i,
				 g4->extra[i + 1] - g4->extra[i], g4->weight[i]);
			/* Off the edge, the spp-4 point is the spp-1 point. */
			if (!edge)
				LM_CHECK(g4->valid[i] == g1->valid[i] &&
						 !memcmp(&g4->points[i], &g1->points[i], sizeof(g1->points[i])),
					 "plain pixel %d differs from spp 1", i);
		}
	LM_NOTE("spp 4, %dx%d turned square: %zu edge pixels (%zu gather points, grid %dx%d), "
		"%zu more than 1.5 px off the outline, %zu of %zu pixels on it without",
		W, H, g4->edge_pixels, g4->samples, W, g4->grid_height, far_edges, near_plain, near);
	LM_CHECK(far_edges == 0, "%zu edge pixels away from the silhouette", far_edges);
	LM_CHECK(near_plain == 0 && near > 50, "%zu of %zu silhouette pixels not supersampled",
		 near_plain, near);
	LM_CHECK(g4->samples == (size_t)n + 3 * g4->edge_pixels && g4->count >= g4->samples &&
			 g4->count == (size_t)W * g4->grid_height && g4->extra[n] == g4->samples,
		 "layout: %zu samples, %zu slots, extra[n] %u", g4->samples, g4->count,
		 g4->extra[n]);
	for (size_t k = g4->samples; k < g4->count; k++)
		LM_CHECK(!g4->valid[k] && g4->weight[k] == 0.0f, "padding slot %zu is used", k);
	/* Resolving copies a plain pixel exactly. */
	float *src = malloc(g4->count * 3 * sizeof(float)), *dst = malloc((size_t)n * 3 * sizeof(float));
	LM_CHECK(src && dst, "out of memory");
	for (size_t k = 0; k < g4->count * 3; k++)
		src[k] = (float)(k % 7) * 0.1f + 0.01f;
	lm_gbuffer_resolve(g4, src, dst);
	for (int i = 0; i < n; i++)
		if (g4->extra[i + 1] == g4->extra[i])
			LM_CHECK(!memcmp(&dst[3 * i], &src[3 * i], 3 * sizeof(float)),
				 "resolve changed plain pixel %d", i);
	LM_CHECK(!lm_gbuffer_create_spp(s, b, NULL, NULL, W, H, 0, err, sizeof(err)) &&
			 strstr(err, "spp"),
		 "spp 0 accepted (%s)", err);
	LM_CHECK(!lm_gbuffer_create_spp(s, b, NULL, NULL, W, H, LM_MAX_SPP + 1, err, sizeof(err)),
		 "spp %d accepted", LM_MAX_SPP + 1);
	free(src);
	free(dst);
	lm_gbuffer_free(g1);
	lm_gbuffer_free(g4);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

static struct lm_image *render_spp(const struct lm_scene *s, const struct lm_bvh *b,
				   enum lm_method m, int size, int spp, size_t vpls, char *err,
				   size_t errlen)
{
	struct lm_render_params p = { .method = m, .width = size, .height = size, .spp = spp,
				      .seed = 1, .visibility = LM_VIS_RAYTRACE, .vpls = vpls,
				      .rows = 40, .columns = 100 };
	struct lm_image *img = NULL;
	return lm_render(s, b, &p, &img, NULL, NULL, NULL, err, errlen) == 0 ? img : NULL;
}

LM_TEST(render_spp_antialiases_a_silhouette)
{
	char err[512] = "";
	struct lm_scene *s = square_scene(err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int S = SQ_SIZE, n = S * S;
	struct lm_image *i1 = render_spp(s, b, LM_METHOD_REFERENCE, S, 1, 64, err, sizeof(err));
	struct lm_image *i4 = render_spp(s, b, LM_METHOD_REFERENCE, S, 4, 64, err, sizeof(err));
	LM_CHECK(i1 && i4, "render: %s", err);
	struct lm_gbuffer *g4 = lm_gbuffer_create_spp(s, b, NULL, NULL, S, S, 4, err, sizeof(err));
	LM_CHECK(g4, "gbuffer: %s", err);
	const float L = SQ_RHO / 3.14159265f * SQ_E;
	size_t mid1 = 0, mid4 = 0, plain = 0;
	double cov1 = 0, cov4 = 0;
	for (int i = 0; i < n; i++) {
		float v1 = i1->rgb[3 * i], v4 = i4->rgb[3 * i];
		mid1 += v1 > 0.1f * L && v1 < 0.9f * L;
		mid4 += v4 > 0.1f * L && v4 < 0.9f * L;
		cov1 += v1 / L;
		cov4 += v4 / L;
		if (g4->extra[i + 1] == g4->extra[i]) {
			plain++;
			LM_CHECK(!memcmp(&i1->rgb[3 * i], &i4->rgb[3 * i], 3 * sizeof(float)),
				 "plain pixel %d: %g at spp 1, %g at spp 4", i, v1, v4);
		}
	}
	/* The square covers (2 half)^2 of the view's 2 x 2, in pixels.  Its outline
	 * crosses about 150 pixels; at spp 4 one it covers partly is 1/4, 1/2
	 * or 3/4 lit (or 0 or 1 where the samples miss the partial cover). */
	double area = (double)SQ_HALF * SQ_HALF * n;
	LM_NOTE("turned square %dx%d: pixels between 10 %% and 90 %% of the lit value: %zu at "
		"spp 1, %zu at spp 4; coverage %.1f and %.1f pixels (true %.1f); %zu plain pixels "
		"bit for bit equal", S, S, mid1, mid4, cov1, cov4, area, plain);
	LM_CHECK(mid1 == 0, "spp 1 has %zu intermediate pixels", mid1);
	LM_CHECK(mid4 > 50, "spp 4 has only %zu intermediate pixels", mid4);
	LM_CHECK(fabs(cov4 - area) < fabs(cov1 - area) && fabs(cov4 - area) < 0.01 * area,
		 "coverage %.1f at spp 4, %.1f at spp 1, true %.1f", cov4, cov1, area);
	LM_CHECK(plain > (size_t)n / 2, "only %zu plain pixels", plain);
	lm_image_free(i1);
	lm_image_free(i4);
	lm_gbuffer_free(g4);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(render_spp_plain_pixels_equal_spp1_on_cornell)
{
	/* Every method with spp 4 on the Cornell box; the reference's pixels
	 * without an edge are bit for bit its spp-1 pixels. */
	char err[512] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int S = 40, n = S * S;
	struct lm_image *i1 = render_spp(s, b, LM_METHOD_REFERENCE, S, 1, 1000, err, sizeof(err));
	struct lm_image *i4 = render_spp(s, b, LM_METHOD_REFERENCE, S, 4, 1000, err, sizeof(err));
	struct lm_gbuffer *g4 = lm_gbuffer_create_spp(s, b, NULL, NULL, S, S, 4, err, sizeof(err));
	LM_CHECK(i1 && i4 && g4, "render: %s", err);
	size_t plain = 0, differ = 0;
	for (int i = 0; i < n; i++)
		if (g4->extra[i + 1] == g4->extra[i]) {
			plain++;
			differ += memcmp(&i1->rgb[3 * i], &i4->rgb[3 * i], 3 * sizeof(float)) != 0;
		}
	LM_NOTE("cornell %dx%d spp 4: %zu edge pixels, %zu plain, %zu of them differ from spp 1",
		S, S, g4->edge_pixels, plain, differ);
	LM_CHECK(differ == 0 && plain > (size_t)n / 2 && g4->edge_pixels > 0,
		 "%zu of %zu plain pixels differ", differ, plain);
	for (int m = LM_METHOD_MRCS; m < LM_METHOD_COUNT; m++) {
		struct lm_image *img = render_spp(s, b, (enum lm_method)m, S, 4, 1000, err, sizeof(err));
		LM_CHECK(img, "%s at spp 4: %s", lm_method_name(m), err);
		double e = lm_image_rel_rms(img, i4);
		LM_NOTE("%s spp 4: error %.4f against the spp-4 reference", lm_method_name(m), e);
		LM_CHECK(e < 0.25, "%s at spp 4: error %.4f", lm_method_name(m), e);
		lm_image_free(img);
	}
	lm_image_free(i1);
	lm_image_free(i4);
	lm_gbuffer_free(g4);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(render_spp_shadowmap_matches_raytrace)
{
	/* The shadow-map oracle takes the gather points as a texture of
	 * width x grid_height; at spp 4 its reference agrees with the ray
	 * oracle's as at spp 1 (oracles_agree_on_cornell_box: 99.8 % of
	 * entries). */
	char err[512] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_gl *gl = lm_gl_create(LM_GL_AUTO, err, sizeof(err));
	LM_CHECK(gl, "GL: %s", err);
	struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .width = 48, .height = 40,
				      .spp = 4, .seed = 1, .visibility = LM_VIS_RAYTRACE,
				      .vpls = 500, .cube_size = 256 };
	struct lm_image *rt = NULL, *sm = NULL;
	struct lm_render_stats st;
	LM_CHECK(lm_render(s, b, &p, &rt, NULL, NULL, NULL, err, sizeof(err)) == 0, "rt: %s", err);
	p.visibility = LM_VIS_SHADOWMAP;
	p.gl = gl;
	LM_CHECK(lm_render(s, b, &p, &sm, &st, NULL, NULL, err, sizeof(err)) == 0, "sm: %s", err);
	double e = lm_image_rel_rms(sm, rt);
	LM_NOTE("cornell 48x40 spp 4 (%zu gather points), 500 VPLs: shadowmap vs raytrace %.4f",
		st.gather_points, e);
	LM_CHECK(st.gather_points > 48 * 40 && e < 0.03, "shadowmap vs raytrace at spp 4: %.4f", e);
	lm_image_free(rt);
	lm_image_free(sm);
	lm_gl_destroy(gl);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}
