/* test_oracle.c -- the two visibility oracles: analytic values for the
 * shadow-map oracle (the ray oracle has its own in test_raytrace.c), and
 * agreement of the two, entry by entry, on the Cornell box. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "gl.h"
#include "oracle.h"
#include "scene.h"
#include "shade.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define W 48
#define H 48

struct setup {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_gbuffer *g;
	struct lm_gl *gl;
	struct lm_oracle *o;
};

static void teardown(struct setup *t)
{
	lm_oracle_destroy(t->o);
	lm_gl_destroy(t->gl);
	lm_gbuffer_free(t->g);
	lm_bvh_destroy(t->b);
	lm_scene_free(t->s);
}

static int make_oracle(struct setup *t, enum lm_visibility vis, float dmin, char *err,
		       size_t errlen)
{
	if (vis == LM_VIS_SHADOWMAP && !t->gl) {
		t->gl = lm_gl_create(LM_GL_AUTO, err, errlen);
		if (!t->gl)
			return -1;
	}
	struct lm_oracle_desc d = { .visibility = vis, .scene = t->s, .bvh = t->b, .gl = t->gl,
				    .dmin = dmin, .cube_size = 512 };
	lm_oracle_destroy(t->o);
	t->o = lm_oracle_create(&d, err, errlen);
	if (!t->o)
		return -1;
	int rc = lm_oracle_set_gbuffer(t->o, t->g);
	if (rc)
		lm_seterr(err, errlen, "set_gbuffer failed (%d)", rc);
	return rc;
}

static void point_analytic(int occluder)
{
	char err[512] = "";
	struct setup t = { 0 };
	const float h = 1.0f, rho = 0.5f, I = 10.0f;
	t.s = lm_fix_plane_point(1.5f, rho, h, I, occluder, err, sizeof(err));
	LM_CHECK(t.s, "scene: %s", err);
	t.b = lm_bvh_create(t.s, err, sizeof(err));
	LM_CHECK(t.b, "bvh: %s", err);
	t.g = lm_gbuffer_create(t.s, t.b, NULL, NULL, W, H, err, sizeof(err));
	LM_CHECK(t.g, "gbuffer: %s", err);
	int rc = make_oracle(&t, LM_VIS_SHADOWMAP, 1e-6f, err, sizeof(err));
	if (rc) {
		teardown(&t);
		LM_CHECK(0, "oracle: %s", err);
	}
	struct lm_vpl v = { .pos = { 0, h, 0 }, .type = LM_VPL_OMNI, .nrm = { 0, -1, 0 },
			    .power = { I, I, I }, .cos_outer = -2, .cos_inner = -2 };
	float one[3] = { 1, 1, 1 };
	uint32_t j = 0;
	float *img = malloc(W * H * 3 * sizeof(float));
	float *row = malloc(3 * sizeof(float));
	lm_oracle_set_vpls(t.o, &v, 1);
	lm_oracle_clear(t.o);
	LM_CHECK(lm_oracle_add_columns(t.o, &j, one, 1) == 0, "add_columns failed");
	LM_CHECK(lm_oracle_read_image(t.o, img) == 0, "read_image failed");
	double worst = 0;
	int checked = 0, dark = 0, occluded_lit = 0;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			size_t i = (size_t)y * W + x;
			if (!t.g->valid[i])
				continue;
			const struct lm_gather *gp = &t.g->points[i];
			float d[3] = { v.pos[0] - gp->pos[0], v.pos[1] - gp->pos[1],
				       v.pos[2] - gp->pos[2] };
			float d2 = lm_dot(d, d), len = sqrtf(d2);
			float cosx = lm_dot(gp->nrm, d) / len;
			double expect = rho / M_PI * I * cosx / d2;
			/* Under the occluder's shadow: the square of half-size
			 * 0.1h at h/2 shadows |X|,|Z| < 0.2h on the plane. */
			int shadowed = occluder && fabsf(gp->pos[0]) < 0.18f * h &&
				       fabsf(gp->pos[2]) < 0.18f * h;
			int open = !occluder || fabsf(gp->pos[0]) > 0.22f * h ||
				   fabsf(gp->pos[2]) > 0.22f * h;
			if (shadowed) {
				dark++;
				if (img[3 * i] != 0.0f)
					occluded_lit++;
			} else if (open) {
				double e = fabs(img[3 * i] - expect) / expect;
				if (e > worst)
					worst = e;
				checked++;
			}
		}
	LM_NOTE("shadowmap point light: %d pixels, worst relative error %.5f; %d shadowed, %d lit",
		checked, worst, dark, occluded_lit);
	LM_CHECK(checked > W * H / 2, "only %d pixels checked", checked);
	LM_CHECK(worst < 0.01, "worst error %.4f >= 1%%", worst);
	if (occluder) {
		LM_CHECK(dark > 4, "no shadowed pixels in view (%d)", dark);
		LM_CHECK(occluded_lit == 0, "%d shadowed pixels are lit", occluded_lit);
	}
	/* Rows: the same entries from cube maps at the gather points. */
	int rows_bad = 0;
	for (int k = 0; k < 40; k++) {
		uint32_t i = (uint32_t)((k * 7919) % (W * H));
		if (!t.g->valid[i])
			continue;
		LM_CHECK(lm_oracle_rows(t.o, &i, 1, row) == 0, "rows failed");
		float a = row[0], b = img[3 * i];
		if (fabsf(a - b) > 0.01f * fmaxf(fabsf(a), fabsf(b)) + 1e-7f)
			rows_bad++;
	}
	LM_CHECK(rows_bad == 0, "%d row entries disagree with the column", rows_bad);
	free(img);
	free(row);
	teardown(&t);
}

LM_TEST(shadowmap_point_light_analytic)
{
	point_analytic(0);
}

LM_TEST(shadowmap_point_light_occluded)
{
	point_analytic(1);
}

LM_TEST(shadowmap_directional_light)
{
	/* A sun straight above: every plane pixel gets rho/pi * E; with the
	 * occluder, the pixels right under it get 0. */
	char err[512] = "";
	struct setup t = { 0 };
	const float rho = 0.5f, E = 3.0f;
	t.s = lm_fix_plane_point(1.5f, rho, 1.0f, 1.0f, 1, err, sizeof(err));
	LM_CHECK(t.s, "scene: %s", err);
	t.b = lm_bvh_create(t.s, err, sizeof(err));
	t.g = lm_gbuffer_create(t.s, t.b, NULL, NULL, W, H, err, sizeof(err));
	LM_CHECK(t.g, "gbuffer: %s", err);
	if (make_oracle(&t, LM_VIS_SHADOWMAP, 1e-6f, err, sizeof(err))) {
		teardown(&t);
		LM_CHECK(0, "oracle: %s", err);
	}
	struct lm_vpl v = { .type = LM_VPL_DIRECTIONAL, .nrm = { 0, 1, 0 },
			    .power = { E, E, E } };
	float one[3] = { 1, 1, 1 }, img[W * H * 3];
	uint32_t j = 0;
	lm_oracle_set_vpls(t.o, &v, 1);
	lm_oracle_clear(t.o);
	LM_CHECK(lm_oracle_add_columns(t.o, &j, one, 1) == 0, "add_columns failed");
	lm_oracle_read_image(t.o, img);
	int lit_ok = 0, dark_ok = 0, bad = 0;
	for (int i = 0; i < W * H; i++) {
		if (!t.g->valid[i])
			continue;
		const float *p = t.g->points[i].pos;
		if (fabsf(p[0]) < 0.08f && fabsf(p[2]) < 0.08f)
			dark_ok += img[3 * i] == 0.0f, bad += img[3 * i] != 0.0f;
		else if (fabsf(p[0]) > 0.12f || fabsf(p[2]) > 0.12f) {
			float e = fabsf(img[3 * i] - rho / (float)M_PI * E) / (rho / (float)M_PI * E);
			if (e < 1e-4f)
				lit_ok++;
			else
				bad++;
		}
	}
	LM_NOTE("directional: %d lit pixels exact, %d shadowed, %d wrong", lit_ok, dark_ok, bad);
	LM_CHECK(bad == 0 && lit_ok > 100 && dark_ok > 0, "%d wrong pixels", bad);
	teardown(&t);
}

/* |a - b| small against the larger of the two (both zero: a match). */
static int entry_match(float a, float b, float floor)
{
	float m = fmaxf(fabsf(a), fabsf(b));
	return fabsf(a - b) <= 0.05f * m + floor;
}

LM_TEST(oracles_agree_on_cornell_box)
{
	char err[512] = "";
	struct setup rt = { 0 }, sm = { 0 };
	enum { CW = 96, CH = 96, NV = 3000, NCOL = 24, NROW = 24 };
	rt.s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(rt.s, "cornell: %s", err);
	rt.b = lm_bvh_create(rt.s, err, sizeof(err));
	LM_CHECK(rt.b, "bvh: %s", err);
	struct lm_vpl_params vp = { .count = NV, .seed = 7 };
	struct lm_vpl_set *vs = lm_vpl_trace(rt.s, rt.b, &vp, err, sizeof(err));
	LM_CHECK(vs, "vpls: %s", err);
	rt.g = lm_gbuffer_create(rt.s, rt.b, NULL, NULL, CW, CH, err, sizeof(err));
	LM_CHECK(rt.g, "gbuffer: %s", err);
	float dmin = lm_scene_default_dmin(rt.s);
	LM_CHECK(make_oracle(&rt, LM_VIS_RAYTRACE, dmin, err, sizeof(err)) == 0, "rt: %s", err);
	sm.s = rt.s;
	sm.b = rt.b;
	sm.g = rt.g;
	LM_CHECK(make_oracle(&sm, LM_VIS_SHADOWMAP, dmin, err, sizeof(err)) == 0, "sm: %s", err);
	lm_oracle_set_vpls(rt.o, vs->vpls, vs->count);
	lm_oracle_set_vpls(sm.o, vs->vpls, vs->count);

	/* A typical entry size, for the absolute floor of the comparison. */
	lm_rng rng;
	lm_rng_seed(&rng, 11, 0);
	size_t npix = (size_t)CW * CH;
	float *a = malloc(npix * 3 * sizeof(float)), *b = malloc(npix * 3 * sizeof(float));
	float one[3] = { 1, 1, 1 };
	size_t match = 0, total = 0, nonzero = 0;
	for (int c = 0; c < NCOL; c++) {
		/* Half the columns from the light's samples, half indirect. */
		uint32_t j = c % 2 ? lm_rng_below(&rng, (uint32_t)vs->ndirect)
				   : (uint32_t)(vs->ndirect + lm_rng_below(&rng, (uint32_t)(vs->count - vs->ndirect)));
		lm_oracle_clear(rt.o);
		lm_oracle_clear(sm.o);
		LM_CHECK(lm_oracle_add_columns(rt.o, &j, one, 1) == 0, "rt column");
		LM_CHECK(lm_oracle_add_columns(sm.o, &j, one, 1) == 0, "sm column");
		lm_oracle_read_image(rt.o, a);
		lm_oracle_read_image(sm.o, b);
		float peak = 0;
		for (size_t k = 0; k < npix * 3; k++)
			peak = fmaxf(peak, fabsf(a[k]));
		for (size_t k = 0; k < npix * 3; k++) {
			match += entry_match(a[k], b[k], 1e-3f * peak);
			nonzero += a[k] != 0;
			total++;
		}
	}
	double col_frac = (double)match / total;
	size_t rmatch = 0, rtotal = 0;
	size_t rowlen = vs->count * 3;
	float *ra = malloc(rowlen * sizeof(float)), *rb = malloc(rowlen * sizeof(float));
	for (int r = 0; r < NROW; r++) {
		uint32_t i;
		do
			i = lm_rng_below(&rng, (uint32_t)npix);
		while (!rt.g->valid[i]);
		LM_CHECK(lm_oracle_rows(rt.o, &i, 1, ra) == 0, "rt row");
		LM_CHECK(lm_oracle_rows(sm.o, &i, 1, rb) == 0, "sm row");
		float peak = 0;
		for (size_t k = 0; k < rowlen; k++)
			peak = fmaxf(peak, fabsf(ra[k]));
		for (size_t k = 0; k < rowlen; k++) {
			rmatch += entry_match(ra[k], rb[k], 1e-3f * peak);
			rtotal++;
		}
	}
	double row_frac = (double)rmatch / rtotal;
	LM_NOTE("cornell, %d VPLs, %dx%d: columns agree on %.4f of %zu entries (%zu nonzero), rows on %.4f of %zu",
		NV, CW, CH, col_frac, total, nonzero, row_frac, rtotal);
	LM_CHECK(nonzero > total / 10, "columns are mostly black (%zu of %zu nonzero)", nonzero, total);
	LM_CHECK(col_frac >= 0.99, "columns agree on only %.4f", col_frac);
	LM_CHECK(row_frac >= 0.99, "rows agree on only %.4f", row_frac);
	free(a);
	free(b);
	free(ra);
	free(rb);
	lm_vpl_set_free(vs);
	lm_oracle_destroy(sm.o);
	lm_gl_destroy(sm.gl);
	teardown(&rt);
}

/* Feature 2 of issue 18: visibility "auto" picks shadow maps on a
 * hardware GL renderer and rays on a software one or without GL. */
LM_TEST(oracle_visibility_auto_choice)
{
	static const struct {
		const char *renderer;
		enum lm_visibility want;
	} cases[] = {
		{ "llvmpipe (LLVM 15.0.6, 256 bits)", LM_VIS_RAYTRACE },
		{ "softpipe", LM_VIS_RAYTRACE },
		{ "Mesa OffScreen (swrast)", LM_VIS_RAYTRACE },
		{ "Google SwiftShader", LM_VIS_RAYTRACE },
		{ NULL, LM_VIS_RAYTRACE },
		{ "", LM_VIS_RAYTRACE },
		{ "NVIDIA GeForce RTX 4090/PCIe/SSE2", LM_VIS_SHADOWMAP },
		{ "AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 15.0.7, DRM 3.54)", LM_VIS_SHADOWMAP },
		{ "Mesa Intel(R) UHD Graphics 630 (CFL GT2)", LM_VIS_SHADOWMAP },
	};
	char why[160];
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		why[0] = 0;
		enum lm_visibility v = lm_visibility_choose(cases[i].renderer, why, sizeof(why));
		LM_CHECK(v == cases[i].want, "%s: chose %s", cases[i].renderer ? cases[i].renderer : "(no GL)",
			 lm_visibility_name(v));
		LM_CHECK(!strncmp(why, lm_visibility_name(v), strlen(lm_visibility_name(v))) &&
				 strlen(why) > 12,
			 "reason '%s'", why);
	}
	LM_CHECK(lm_visibility_parse("auto") == LM_VIS_AUTO &&
			 !strcmp(lm_visibility_name(LM_VIS_AUTO), "auto") &&
			 lm_visibility_parse("Auto") < 0,
		 "parse auto");
}
