/* test_raytrace.c -- the Embree oracle and the G-buffer against analytic
 * answers: a point light over a diffuse plane, an occluder, a square area
 * light (Lambert's polygon formula), rows against columns. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846

static struct lm_oracle *rt_oracle(const struct lm_scene *s, const struct lm_bvh *b, float dmin)
{
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = s, .bvh = b, .dmin = dmin };
	char err[256] = "";
	struct lm_oracle *o = lm_oracle_create(&d, err, sizeof(err));
	if (!o)
		fprintf(stderr, "  oracle: %s\n", err);
	return o;
}

static double rel(double a, double b)
{
	return fabs(a - b) / fmax(fabs(b), 1e-30);
}

/* One point light (intensity I) at (0, h, 0) over a plane of albedo rho:
 * L = rho/pi * I * cos / d^2, from a column and from a row. */
LM_TEST(rt_point_light_analytic)
{
	char err[256] = "";
	const float rho = 0.5f, h = 1.0f, I = 10.0f;
	struct lm_scene *s = lm_fix_plane_point(2.0f, rho, h, I, 0, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int W = 32, H = 32;
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, W, H, err, sizeof(err));
	LM_CHECK(g, "gbuffer: %s", err);
	struct lm_vpl_params p = { .count = 1, .seed = 1 };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v, "vpl: %s", err);
	LM_CHECK(v->count == 1 && (int)v->vpls[0].type == LM_VPL_OMNI, "expected one omni VPL, got %zu",
		 v->count);
	struct lm_oracle *o = rt_oracle(s, b, 1e-4f);
	LM_CHECK(o, "oracle");
	LM_CHECK(lm_oracle_set_gbuffer(o, g) == 0 && lm_oracle_set_vpls(o, v->vpls, v->count) == 0,
		 "set");
	uint32_t idx = 0;
	float w[3] = { 1, 1, 1 };
	LM_CHECK(lm_oracle_add_columns(o, &idx, w, 1) == 0, "add_columns");
	float *img = malloc(sizeof(float) * 3 * W * H);
	LM_CHECK(lm_oracle_read_image(o, img) == 0, "read_image");

	static const int px[][2] = { { 16, 16 }, { 0, 0 }, { 5, 27 }, { 31, 12 }, { 20, 3 } };
	double worst = 0.0, worst_row = 0.0;
	float eps = lm_surface_epsilon(s);
	for (size_t k = 0; k < sizeof(px) / sizeof(px[0]); k++) {
		uint32_t pix = (uint32_t)(px[k][1] * W + px[k][0]);
		const struct lm_gather *gp = &g->points[pix];
		float x[3] = { gp->pos[0], gp->pos[1] - eps, gp->pos[2] };
		double d[3] = { -x[0], h - x[1], -x[2] };
		double d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
		double want = rho / PI * I * (d[1] / sqrt(d2)) / d2;
		double e = rel(img[3 * pix + 1], want);
		worst = fmax(worst, e);
		LM_CHECK(e < 0.01, "pixel (%d,%d): %g, analytic %g", px[k][0], px[k][1],
			 (double)img[3 * pix + 1], want);
		float row[3];
		LM_CHECK(lm_oracle_rows(o, &pix, 1, row) == 0, "rows");
		worst_row = fmax(worst_row, rel(row[0], img[3 * pix]));
		LM_CHECK(rel(row[0], img[3 * pix]) < 1e-5, "row %g vs column %g", (double)row[0],
			 (double)img[3 * pix]);
	}
	LM_NOTE("point light over plane: worst relative error %.2e (column), row vs column %.2e",
		worst, worst_row);
	free(img);
	lm_oracle_destroy(o);
	lm_vpl_set_free(v);
	lm_gbuffer_free(g);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(rt_occluder_blocks)
{
	char err[256] = "";
	struct lm_scene *s = lm_fix_plane_point(2.0f, 0.5f, 1.0f, 10.0f, 1, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int W = 32, H = 32;
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, W, H, err, sizeof(err));
	LM_CHECK(g, "gbuffer: %s", err);
	struct lm_vpl_params p = { .count = 1 };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v && v->count == 1, "vpl: %s", err);
	struct lm_oracle *o = rt_oracle(s, b, 1e-4f);
	LM_CHECK(o, "oracle");
	LM_CHECK(lm_oracle_set_gbuffer(o, g) == 0 && lm_oracle_set_vpls(o, v->vpls, 1) == 0, "set");
	uint32_t idx = 0;
	float w[3] = { 1, 1, 1 }, img[3 * 32 * 32], row[3];
	LM_CHECK(lm_oracle_add_columns(o, &idx, w, 1) == 0 && lm_oracle_read_image(o, img) == 0,
		 "column");
	uint32_t under = 16 * W + 16, corner = 0;
	/* The line from the centre pixel's point to the light crosses the
	 * occluder; from the corner (x = z = -0.39) it passes beside it. */
	LM_CHECK(g->valid[under] && g->points[under].pos[1] < 0.01f, "centre pixel must see the plane");
	LM_CHECK(img[3 * under] == 0.0f, "shadowed pixel lit: %g", (double)img[3 * under]);
	LM_CHECK(lm_oracle_rows(o, &under, 1, row) == 0 && row[0] == 0.0f, "shadowed row entry %g",
		 (double)row[0]);
	LM_CHECK(img[3 * corner] > 0.0f, "unshadowed corner dark");
	size_t dark = 0;
	for (int i = 0; i < W * H; i++)
		dark += img[3 * i] == 0.0f;
	/* umbra: |x|, |z| < 0.2 m of the 0.8 m the image spans: pixels 8..23 */
	LM_NOTE("occluder: %zu of %d pixels in shadow", dark, W * H);
	LM_CHECK(dark == 256, "umbra of %zu pixels, expected 16 x 16", dark);
	lm_oracle_destroy(o);
	lm_vpl_set_free(v);
	lm_gbuffer_free(g);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* Packets answer like single rays: random rays in the Cornell box (walls
 * and blocks), packets of 1 .. 8 with some rays inactive, some ending
 * before the first wall, some infinite. */
LM_TEST(rt_packet_matches_single_rays)
{
	char err[256] = "";
	struct lm_scene *s = lm_fix_box(0.5f, 10.0f, 0.0f, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	lm_rng g;
	lm_rng_seed(&g, 5, 3);
	size_t rays = 0, blocked_n = 0, differ = 0;
	for (int t = 0; t < 2000; t++) {
		size_t n = 1 + lm_rng_below(&g, LM_BVH_PACKET);
		float org[LM_BVH_PACKET][3], dir[LM_BVH_PACKET][3], tfar[LM_BVH_PACKET];
		unsigned char blocked[LM_BVH_PACKET];
		for (size_t k = 0; k < n; k++) {
			for (int a = 0; a < 3; a++) {
				org[k][a] = 0.9f * (2 * lm_rng_float(&g) - 1);
				dir[k][a] = 2 * lm_rng_float(&g) - 1;
			}
			lm_normalize(dir[k]);
			uint32_t kind = lm_rng_below(&g, 8);
			tfar[k] = kind == 0 ? 0.0f : kind == 1 ? INFINITY : 0.05f + 2 * lm_rng_float(&g);
		}
		lm_bvh_occluded_packet(b, n, (const float(*)[3])org, (const float(*)[3])dir, tfar,
				       blocked);
		for (size_t k = 0; k < n; k++) {
			int one = tfar[k] > 0 && lm_bvh_occluded(b, org[k], dir[k], 0.0f, tfar[k]);
			differ += one != blocked[k];
			blocked_n += one;
			rays += tfar[k] > 0;
		}
	}
	LM_NOTE("%zu active rays, %zu blocked, %zu answered differently", rays, blocked_n, differ);
	LM_CHECK(blocked_n > rays / 10 && blocked_n < rays, "rays must both hit and miss (%zu of %zu)",
		 blocked_n, rays);
	LM_CHECK(differ == 0, "%zu packet answers differ from single rays", differ);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* Irradiance at x (normal +Y) from a polygon of radiance L: Lambert's
 * formula E = L/2 |sum_i theta_i n . unit(r_i x r_i+1)|. */
static double polygon_irradiance(const double (*poly)[3], int n, const double x[3], double L)
{
	double sum = 0.0;
	for (int i = 0; i < n; i++) {
		double a[3], b[3], c[3];
		for (int k = 0; k < 3; k++) {
			a[k] = poly[i][k] - x[k];
			b[k] = poly[(i + 1) % n][k] - x[k];
		}
		double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
		double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
		double cs = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (la * lb);
		double th = acos(fmax(-1.0, fmin(1.0, cs)));
		c[0] = a[1] * b[2] - a[2] * b[1];
		c[1] = a[2] * b[0] - a[0] * b[2];
		c[2] = a[0] * b[1] - a[1] * b[0];
		double lc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
		sum += th * c[1] / lc;
	}
	return 0.5 * L * fabs(sum);
}

LM_TEST(rt_area_light_analytic)
{
	char err[256] = "";
	const float rho = 0.5f, h = 1.0f, a = 0.5f, L = 2.0f;
	struct lm_scene *s = lm_fix_plane_area(3.0f, rho, h, a, L, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	/* its own light only: a small dim lamp is one that the default-light
	 * rule's auto lights with the default sun and sky too */
	struct lm_vpl_params p = { .count = 4096, .seed = 3, .direct_fraction = 1.0f,
				   .no_default_light = 1 };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v, "vpl: %s", err);
	LM_CHECK(v->count == 4096 && v->ndirect == 4096, "expected 4096 direct VPLs, got %zu/%zu",
		 v->ndirect, v->count);

	float eps = lm_surface_epsilon(s), up[3] = { 0, 1, 0 };
	const double xs[][3] = { { 0, 0, 0 }, { 0.7, 0, 0.3 }, { 1.5, 0, -1.0 }, { 0.3, 0, 0.3 } };
	enum { N = 4 };
	struct lm_gather pts[N];
	for (int i = 0; i < N; i++) {
		float pos[3] = { (float)xs[i][0], eps, (float)xs[i][2] };
		lm_fix_gather(&pts[i], pos, up, NULL, rho);
	}
	struct lm_gbuffer *g = lm_fix_gbuffer(pts, N);
	struct lm_oracle *o = rt_oracle(s, b, 1e-4f);
	LM_CHECK(g && o, "oracle");
	LM_CHECK(lm_oracle_set_gbuffer(o, g) == 0 && lm_oracle_set_vpls(o, v->vpls, v->count) == 0,
		 "set");
	uint32_t pix[N] = { 0, 1, 2, 3 };
	float *rows = malloc(sizeof(float) * 3 * N * v->count);
	LM_CHECK(lm_oracle_rows(o, pix, N, rows) == 0, "rows");

	const double poly[4][3] = { { -a, h, -a }, { a, h, -a }, { a, h, a }, { -a, h, a } };
	/* The test's own formula against the closed form on the axis. */
	double A = a / h, q = A / sqrt(1 + A * A);
	double e_axis = 4.0 * L * q * atan(q);
	LM_CHECK(rel(polygon_irradiance(poly, 4, xs[0], L), e_axis) < 1e-9, "formula check");
	double worst = 0.0;
	for (int i = 0; i < N; i++) {
		double sum = 0.0;
		for (size_t j = 0; j < v->count; j++)
			sum += rows[3 * (i * v->count + j) + 1];
		double want = rho / PI * polygon_irradiance(poly, 4, xs[i], L);
		double e = rel(sum, want);
		worst = fmax(worst, e);
		LM_CHECK(e < 0.02, "point %d: %g, analytic %g (%.2f %%)", i, sum, want, 100 * e);
	}
	LM_NOTE("square area light, 4096 direct VPLs: worst relative error %.3f %%", 100 * worst);
	free(rows);
	lm_oracle_destroy(o);
	lm_gbuffer_free(g);
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* The sum of a row equals the pixel of the all-columns image; times. */
LM_TEST(rt_rows_match_columns)
{
	char err[256] = "";
	struct lm_scene *s = lm_fix_box(0.5f, 1.0f, 4.0f, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int W = 48, H = 48;
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, W, H, err, sizeof(err));
	LM_CHECK(g, "gbuffer: %s", err);
	struct lm_vpl_params p = { .count = 2000, .seed = 5 };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v && v->count == 2000, "vpl: %s", err);
	struct lm_oracle *o = rt_oracle(s, b, lm_scene_default_dmin(s));
	LM_CHECK(o, "oracle");
	LM_CHECK(lm_oracle_set_gbuffer(o, g) == 0 && lm_oracle_set_vpls(o, v->vpls, v->count) == 0,
		 "set");
	uint32_t *idx = malloc(sizeof(uint32_t) * v->count);
	float *w = malloc(sizeof(float) * 3 * v->count);
	for (size_t j = 0; j < v->count; j++) {
		idx[j] = (uint32_t)j;
		w[3 * j] = w[3 * j + 1] = w[3 * j + 2] = 1.0f;
	}
	double t0 = lm_now();
	LM_CHECK(lm_oracle_add_columns(o, idx, w, v->count) == 0, "add_columns");
	double tc = lm_now() - t0;
	float *img = malloc(sizeof(float) * 3 * W * H);
	LM_CHECK(lm_oracle_read_image(o, img) == 0, "read");
	enum { R = 64 };
	uint32_t pix[R];
	for (int k = 0; k < R; k++)
		pix[k] = (uint32_t)((k * 37 + 11) % (W * H));
	float *rows = malloc(sizeof(float) * 3 * R * v->count);
	t0 = lm_now();
	LM_CHECK(lm_oracle_rows(o, pix, R, rows) == 0, "rows");
	double tr = lm_now() - t0;
	double worst = 0.0;
	int lit = 0;
	for (int k = 0; k < R; k++) {
		double sum = 0.0;
		for (size_t j = 0; j < v->count; j++)
			sum += rows[3 * (k * v->count + j) + 2];
		double ref = img[3 * pix[k] + 2];
		lit += ref > 0.0;
		worst = fmax(worst, fabs(sum - ref) / fmax(ref, 1e-6));
	}
	LM_CHECK(lit == R, "only %d of %d pixels lit inside a lit box", lit, R);
	LM_CHECK(worst < 1e-4, "row sums differ from columns by %g", worst);
	double nc = (double)W * H * v->count, nr = (double)R * v->count;
	LM_NOTE("raytrace oracle: columns %.0f entries in %.3fs (%.2f M/s), rows %.0f in %.3fs "
		"(%.2f M/s); row vs column %.1e",
		nc, tc, nc / tc * 1e-6, nr, tr, nr / tr * 1e-6, worst);
	LM_CHECK(lm_oracle_clear(o) == 0 && lm_oracle_read_image(o, img) == 0 && img[0] == 0.0f,
		 "clear");
	free(rows);
	free(img);
	free(idx);
	free(w);
	lm_oracle_destroy(o);
	lm_vpl_set_free(v);
	lm_gbuffer_free(g);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(gbuffer_plane_pixels)
{
	char err[256] = "";
	const float h = 1.0f, rho = 0.25f;
	struct lm_scene *s = lm_fix_plane_point(2.0f, rho, h, 1.0f, 0, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	const int W = 40, H = 30;
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, W, H, err, sizeof(err));
	LM_CHECK(g, "gbuffer: %s", err);
	float eps = lm_surface_epsilon(s);
	static const int px[][2] = { { 3, 5 }, { 39, 0 }, { 0, 29 }, { 20, 15 } };
	for (size_t k = 0; k < 4; k++) {
		int x = px[k][0], y = px[k][1];
		size_t i = (size_t)y * W + x;
		float want[3];
		lm_fix_pixel_point(h, W, H, x, y, want);
		const struct lm_gather *gp = &g->points[i];
		LM_CHECK(g->valid[i], "pixel (%d,%d) invalid", x, y);
		LM_CHECK(fabsf(gp->pos[0] - want[0]) < 1e-4f && fabsf(gp->pos[2] - want[2]) < 1e-4f &&
				 fabsf(gp->pos[1] - eps) < 1e-6f,
			 "pixel (%d,%d) at (%g %g %g), expected (%g 0+%g %g)", x, y, (double)gp->pos[0],
			 (double)gp->pos[1], (double)gp->pos[2], (double)want[0], (double)eps,
			 (double)want[2]);
		float to_eye[3] = { -gp->pos[0], LM_FIX_CAM_FRAC * h - gp->pos[1], -gp->pos[2] };
		lm_normalize(to_eye);
		LM_CHECK(lm_dot(to_eye, gp->wo) > 0.99999f, "wo does not point at the eye");
		LM_CHECK(gp->nrm[1] > 0.9999f, "normal not +Y");
		LM_CHECK(fabsf(gp->kd[0] - rho) < 1e-6f && gp->ks[0] == 0.0f,
			 "material kd %g ks %g (rough dielectric must be pure Lambert)",
			 (double)gp->kd[0], (double)gp->ks[0]);
		LM_CHECK(g->emission[3 * i] == 0.0f, "plane emits");
	}
	/* Looking up: sky for every pixel when the scene has one. */
	struct lm_camera up = { .eye = { 0, 0.4f, 0 }, .forward = { 0, 1, 0 }, .up = { 0, 0, 1 },
				.yfov = 1.0f };
	struct lm_sky sky = { .has_sky = 1, .sky_radiance = { 0.1f, 0.2f, 0.3f } };
	struct lm_gbuffer *gs = lm_gbuffer_create(s, b, &up, &sky, 8, 8, err, sizeof(err));
	LM_CHECK(gs, "gbuffer: %s", err);
	for (int i = 0; i < 64; i++)
		LM_CHECK(!gs->valid[i] && gs->emission[3 * i + 2] == 0.3f, "sky pixel %d", i);
	lm_gbuffer_free(gs);
	lm_gbuffer_free(g);
	lm_bvh_destroy(b);
	lm_scene_free(s);

	/* An emissive square seen from its front face emits; from the back not. */
	s = lm_fix_plane_area(2.0f, rho, 1.0f, 0.5f, 3.0f, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	gs = lm_gbuffer_create(s, b, &up, NULL, 8, 8, err, sizeof(err));
	LM_CHECK(gs, "gbuffer: %s", err);
	LM_CHECK(gs->valid[27] && gs->emission[3 * 27] == 3.0f, "front of the light: emission %g",
		 (double)gs->emission[3 * 27]);
	struct lm_camera down = { .eye = { 0, 2.0f, 0 }, .forward = { 0, -1, 0 }, .up = { 0, 0, -1 },
				  .yfov = 0.3f };
	lm_gbuffer_free(gs);
	gs = lm_gbuffer_create(s, b, &down, NULL, 8, 8, err, sizeof(err));
	LM_CHECK(gs, "gbuffer: %s", err);
	LM_CHECK(gs->valid[27] && gs->emission[3 * 27] == 0.0f && gs->points[27].nrm[1] > 0.99f,
		 "back of the light: emission %g", (double)gs->emission[3 * 27]);
	lm_gbuffer_free(gs);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(gbuffer_rejects_bad_sizes)
{
	char err[256];
	struct lm_scene *s = lm_fix_plane_point(2.0f, 0.5f, 1.0f, 1.0f, 0, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	static const int sizes[][2] = { { 0, 10 }, { 10, 0 }, { -4, 4 }, { 16385, 1 }, { 1, 20000 },
					{ 16384, 16384 }, { 8193, 8193 } };
	for (size_t k = 0; k < sizeof(sizes) / sizeof(sizes[0]); k++) {
		err[0] = 0;
		struct lm_gbuffer *g =
			lm_gbuffer_create(s, b, NULL, NULL, sizes[k][0], sizes[k][1], err, sizeof(err));
		LM_CHECK(!g, "%dx%d accepted", sizes[k][0], sizes[k][1]);
		LM_CHECK(strstr(err, "size"), "%dx%d: message '%s'", sizes[k][0], sizes[k][1], err);
	}
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, 16384, 1, err, sizeof(err));
	LM_CHECK(g, "16384x1 rejected: %s", err);
	lm_gbuffer_free(g);
	struct lm_camera bad = s->camera;
	bad.up[0] = 0, bad.up[1] = -1, bad.up[2] = 0; /* parallel to forward */
	g = lm_gbuffer_create(s, b, &bad, NULL, 4, 4, err, sizeof(err));
	LM_CHECK(!g && strstr(err, "parallel"), "degenerate camera accepted");
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* Defect 1 of issue 18: camera rays slipped through the shared edges of
 * triangles (Embree's fast, non-watertight traversal) and the pixel went
 * black.  A plane of 192 thin strips, each two slivers, seen from above
 * so that every pixel centre lies on a strip's edge, under a sun and no
 * sky (a miss is black): every pixel must see the plane, and a reference
 * render must have no exactly-zero pixel. */
LM_TEST(gbuffer_thin_triangles_no_holes)
{
	char err[256] = "";
	enum { W = 64, STRIPS = 192 };
	const float half = 1.5f, h = 2.5f; /* camera at 0.4 h = 1 sees |X|, |Z| < 1 */
	struct lm_scene *s = lm_fix_scene_new("thin-strips");
	float grey[3] = { 0.5f, 0.5f, 0.5f };
	int m = s ? lm_fix_material(s, grey, 0.0f, 1.0f, NULL) : -1;
	for (int k = 0; m >= 0 && k < STRIPS; k++) {
		float w = 2.0f * half / STRIPS;
		float c[3] = { -half + (k + 0.5f) * w, 0, 0 }, u[3] = { 0.5f * w, 0, 0 },
		      v[3] = { 0, 0, half };
		if (lm_fix_quad(s, c, u, v, m))
			m = -1;
	}
	LM_CHECK(m >= 0, "fixture: out of memory");
	float eye[3] = { 0, LM_FIX_CAM_FRAC * h, 0 }, fwd[3] = { 0, -1, 0 }, up[3] = { 0, 0, -1 };
	lm_fix_camera(s, eye, fwd, up, 0.5f * (float)PI);
	s->sky.has_sun = 1;
	float sun[3] = { 0.3f, 1.0f, 0.2f };
	lm_normalize(sun);
	memcpy(s->sky.sun_direction, sun, sizeof(sun));
	s->sky.sun_irradiance[0] = s->sky.sun_irradiance[1] = s->sky.sun_irradiance[2] = 1.0f;
	s = lm_fix_finish(s, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, W, W, err, sizeof(err));
	LM_CHECK(g, "gbuffer: %s", err);
	size_t holes = 0, first = 0;
	for (size_t i = 0; i < (size_t)W * W; i++)
		if (!g->valid[i] && !holes++)
			first = i;
	lm_gbuffer_free(g);
	LM_CHECK(holes == 0, "%zu of %d camera rays missed the plane (first: pixel %zu, %zu)",
		 holes, W * W, first % W, first / W);

	struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .width = W, .height = W,
				      .vpls = 64, .seed = 1, .visibility = LM_VIS_RAYTRACE };
	struct lm_image *img = NULL;
	int rc = lm_render(s, b, &p, &img, NULL, NULL, NULL, err, sizeof(err));
	LM_CHECK(rc == 0, "render: %s", err);
	size_t zeros = 0;
	for (size_t i = 0; i < (size_t)W * W; i++)
		zeros += img->rgb[3 * i] == 0.0f && img->rgb[3 * i + 1] == 0.0f &&
			 img->rgb[3 * i + 2] == 0.0f;
	lm_image_free(img);
	lm_bvh_destroy(b);
	lm_scene_free(s);
	LM_CHECK(zeros == 0, "%zu zero pixels under the sun", zeros);
}
