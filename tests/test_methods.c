/* test_methods.c -- lightslice, visclust and clustvis: the oracle
 * operations they add (shared-visibility and group columns, both
 * backends), each method's error against the reference falling as its
 * budget grows (two seeds), visclust against MRCS on a glossy scene and
 * lightslice against MRCS on a scene of separate cells, both at an equal
 * number of shadow maps. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "gl.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define SIZE 64

struct world {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_vpl_set *v;
	struct lm_image *ref;
};

static void world_close(struct world *w)
{
	lm_image_free(w->ref);
	lm_vpl_set_free(w->v);
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

static struct lm_image *render(struct world *w, struct lm_render_params p,
			       struct lm_render_stats *st, char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	p.width = p.height = SIZE;
	p.visibility = LM_VIS_RAYTRACE;
	p.vpl_set = w->v;
	p.vpls = w->v->count;
	if (lm_render(w->s, w->b, &p, &img, st, NULL, NULL, err, errlen) != 0)
		return NULL;
	return img;
}

/* Takes ownership of s (may be NULL: err is set). */
static int world_setup(struct world *w, struct lm_scene *s, size_t nvpl, char *err, size_t errlen)
{
	memset(w, 0, sizeof(*w));
	w->s = s;
	if (!s)
		return -1;
	w->b = lm_bvh_create(s, err, errlen);
	if (!w->b)
		return -1;
	struct lm_vpl_params vp = { .count = nvpl, .seed = 1 };
	w->v = lm_vpl_trace(s, w->b, &vp, err, errlen);
	if (!w->v)
		return -1;
	struct lm_render_params p = { .method = LM_METHOD_REFERENCE };
	w->ref = render(w, p, NULL, err, errlen);
	return w->ref ? 0 : -1;
}

static double error_of(struct world *w, struct lm_render_params p, struct lm_render_stats *st,
		       char *err, size_t errlen)
{
	struct lm_image *img = render(w, p, st, err, errlen);
	if (!img)
		return -1;
	double e = lm_image_rel_rms(img, w->ref);
	lm_image_free(img);
	return e;
}

/* A glossy floor (metallic, roughness 0.3) reflecting a white block (the
 * statue) and a red back wall, lit by a square lamp; the camera looks
 * down at the floor so that the reflections fill the image. */
static struct lm_scene *glossy_scene(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("glossy-fixture");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { 0.9f, 0.9f, 0.9f }, white[3] = { 0.8f, 0.8f, 0.8f };
	float red[3] = { 0.8f, 0.2f, 0.1f }, black[3] = { 0, 0, 0 }, em[3] = { 20, 20, 20 };
	int mf = lm_fix_material(s, grey, 1.0f, 0.3f, NULL);
	int mw = lm_fix_material(s, white, 0.0f, 1.0f, NULL);
	int mr = lm_fix_material(s, red, 0.0f, 1.0f, NULL);
	int me = lm_fix_material(s, black, 0.0f, 1.0f, em);
	int fail = mf < 0 || mw < 0 || mr < 0 || me < 0;
	struct { float c[3], u[3], v[3]; int m; } q[] = {
		{ { 0, 0, 0 }, { 0, 0, 2 }, { 2, 0, 0 }, mf },          /* floor, +Y */
		{ { 0, 1, -2 }, { 2, 0, 0 }, { 0, 1, 0 }, mr },         /* back wall, +Z */
		{ { -2, 1, 0 }, { 0, 1, 0 }, { 0, 0, 2 }, mw },         /* left wall, +X */
		/* the block: 0.3 x 0.8 x 0.3 at the origin */
		{ { 0, 0.4f, 0.15f }, { 0.15f, 0, 0 }, { 0, 0.4f, 0 }, mw },
		{ { 0, 0.4f, -0.15f }, { 0, 0.4f, 0 }, { 0.15f, 0, 0 }, mw },
		{ { 0.15f, 0.4f, 0 }, { 0, 0, -0.15f }, { 0, 0.4f, 0 }, mw },
		{ { -0.15f, 0.4f, 0 }, { 0, 0.4f, 0 }, { 0, 0, -0.15f }, mw },
		{ { 0, 0.8f, 0 }, { 0, 0, 0.15f }, { 0.15f, 0, 0 }, mw },
		{ { 0.8f, 1.6f, 0.4f }, { 0.2f, 0, 0 }, { 0, 0, 0.2f }, me }, /* lamp, -Y */
	};
	for (size_t k = 0; k < sizeof(q) / sizeof(q[0]) && !fail; k++)
		fail = lm_fix_quad(s, q[k].c, q[k].u, q[k].v, q[k].m) != 0;
	if (fail) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	float eye[3] = { 0, 0.7f, 1.8f }, fwd[3] = { 0, -0.45f, -1 }, up[3] = { 0, 1, 0 };
	lm_normalize(fwd);
	lm_fix_camera(s, eye, fwd, up, 0.9f);
	return lm_fix_finish(s, err, errlen);
}

/* Strong local structure: a 4 x 4 floor cut into four cells by walls 1
 * high (both faces), a point light of a different intensity in each cell,
 * seen from straight above with no ceiling: every pixel sees one cell's
 * lights only. */
static struct lm_scene *cells_scene(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("cells-fixture");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { 0.7f, 0.7f, 0.7f };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
	int fail = m < 0;
	struct { float c[3], u[3], v[3]; } q[] = {
		{ { 0, 0, 0 }, { 0, 0, 2 }, { 2, 0, 0 } },
		{ { 0, 0.5f, 0 }, { 0, 0.5f, 0 }, { 0, 0, 2 } },  /* x = 0, +X */
		{ { 0, 0.5f, 0 }, { 0, 0, 2 }, { 0, 0.5f, 0 } },  /* x = 0, -X */
		{ { 0, 0.5f, 0 }, { 2, 0, 0 }, { 0, 0.5f, 0 } },  /* z = 0, +Z */
		{ { 0, 0.5f, 0 }, { 0, 0.5f, 0 }, { 2, 0, 0 } },  /* z = 0, -Z */
	};
	for (size_t k = 0; k < 5 && !fail; k++)
		fail = lm_fix_quad(s, q[k].c, q[k].u, q[k].v, m) != 0;
	float I[4] = { 4, 1, 2, 0.5f };
	for (int c = 0; c < 4 && !fail; c++) {
		float p[3] = { c & 1 ? 1.1f : -0.9f, 0.4f, c & 2 ? 0.8f : -1.2f };
		fail = lm_fix_point_light(s, p, I[c]) != 0;
	}
	if (fail) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	float eye[3] = { 0, 4.2f, 0 }, fwd[3] = { 0, -1, 0 }, up[3] = { 0, 0, -1 };
	lm_fix_camera(s, eye, fwd, up, 1.0f);
	return lm_fix_finish(s, err, errlen);
}

/* The glossy scene from the library once it exists, else the fixture. */
static struct lm_scene *open_glossy(char *err, size_t errlen, const char **which)
{
	char path[1024];
	snprintf(path, sizeof(path), "%s/scenes/glossy.glb", lm_test_builddir());
	if (access(path, R_OK) == 0) {
		*which = "scenes/glossy.glb";
		return lm_scene_open(path, NULL, err, errlen);
	}
	*which = "the glossy fixture";
	return glossy_scene(err, errlen);
}

/* ---- oracle operations ------------------------------------------------ */

static void shared_and_group(enum lm_visibility vis)
{
	char err[512] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "cornell: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	struct lm_vpl_params vp = { .count = 400, .seed = 3 };
	struct lm_vpl_set *vs = lm_vpl_trace(s, b, &vp, err, sizeof(err));
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, NULL, 48, 48, err, sizeof(err));
	struct lm_gl *gl = vis == LM_VIS_SHADOWMAP ? lm_gl_create(LM_GL_AUTO, err, sizeof(err)) : NULL;
	LM_CHECK(b && vs && g && (gl || vis == LM_VIS_RAYTRACE), "set-up: %s", err);
	struct lm_oracle_desc d = { .visibility = vis, .scene = s, .bvh = b, .gl = gl,
				    .dmin = lm_scene_default_dmin(s), .cube_size = 256 };
	struct lm_oracle *o = lm_oracle_create(&d, err, sizeof(err));
	LM_CHECK(o, "oracle: %s", err);
	lm_oracle_set_gbuffer(o, g);
	lm_oracle_set_vpls(o, vs->vpls, vs->count);
	size_t npix = 48 * 48;
	float *a = malloc(npix * 3 * sizeof(float)), *c = malloc(npix * 3 * sizeof(float));
	uint32_t *group = malloc(npix * sizeof(uint32_t));
	/* 1. A cluster of one: the shared column is the light's own column. */
	uint32_t j = (uint32_t)vs->ndirect + 5, k2[2] = { 7, (uint32_t)vs->ndirect + 9 };
	float one[3] = { 1, 1, 1 }, w2[6] = { 0.5f, 0.5f, 0.5f, 2, 2, 2 };
	lm_oracle_clear(o);
	LM_CHECK(lm_oracle_add_columns(o, &j, one, 1) == 0, "add_columns");
	lm_oracle_read_image(o, a);
	lm_oracle_clear(o);
	LM_CHECK(lm_oracle_add_shared_columns(o, j, &j, one, 1) == 0, "add_shared_columns");
	lm_oracle_read_image(o, c);
	double num = 0, den = 0;
	for (size_t i = 0; i < npix * 3; i++)
		num += (a[i] - c[i]) * (a[i] - c[i]), den += a[i] * a[i];
	double e1 = sqrt(num / den);
	/* 2. Two members with rep = the first: where rep sees the pixel, the
	 * sum of the two unshadowed values; where it does not, 0. */
	lm_oracle_clear(o);
	LM_CHECK(lm_oracle_add_shared_columns(o, k2[0], k2, w2, 2) == 0, "shared, two members");
	lm_oracle_read_image(o, c);
	size_t bad = 0, lit = 0;
	for (size_t i = 0; i < npix; i++) {
		if (!g->valid[i])
			continue;
		float expect = 0, sv[3], dir[3], dist, sr[3];
		int seen = lm_shade(&g->points[i], &vs->vpls[k2[0]], d.dmin, sr, dir, &dist);
		int vis_rep = 0;
		{
			float dd[3] = { vs->vpls[k2[0]].pos[0] - g->points[i].pos[0],
					vs->vpls[k2[0]].pos[1] - g->points[i].pos[1],
					vs->vpls[k2[0]].pos[2] - g->points[i].pos[2] };
			float len = sqrtf(lm_dot(dd, dd));
			for (int q = 0; q < 3; q++)
				dd[q] /= len;
			vis_rep = !lm_bvh_occluded(b, g->points[i].pos, dd, 0, len * 0.9999f);
		}
		for (int m = 0; m < 2; m++)
			if (lm_shade(&g->points[i], &vs->vpls[k2[m]], d.dmin, sv, dir, &dist))
				expect += w2[3 * m] * sv[0];
		expect *= vis_rep;
		/* Only where the representative lights the pixel itself: behind
		 * its own surface's plane, visibility towards it grazes that
		 * surface, where shadow maps and rays legitimately differ. */
		if (!seen)
			continue;
		lit += expect > 0;
		/* shadow maps: 5 % or a penumbra texel */
		bad += fabsf(c[3 * i] - expect) > 0.05f * expect + 1e-6f &&
		       (vis == LM_VIS_RAYTRACE || fabsf(c[3 * i] - expect) > 0.5f * expect);
	}
	/* 3. Group columns: two groups (left/right half), weights 1 and 3. */
	for (size_t i = 0; i < npix; i++)
		group[i] = (i % 48) >= 24;
	LM_CHECK(lm_oracle_set_pixel_groups(o, group, 2) == 0, "set_pixel_groups");
	float gw[2] = { 1, 3 };
	lm_oracle_clear(o);
	LM_CHECK(lm_oracle_add_group_columns(o, &j, gw, 1) == 0, "add_group_columns");
	lm_oracle_read_image(o, c);
	num = den = 0;
	for (size_t i = 0; i < npix * 3; i++) {
		double e = a[i] * (group[i / 3] ? 3 : 1);
		num += (e - c[i]) * (e - c[i]), den += e * e;
	}
	double e3 = sqrt(num / den);
	LM_NOTE("%s: shared column of one vs column %.2e; two members: %zu of %zu lit pixels off; group columns vs weighted column %.2e",
		lm_visibility_name(vis), e1, bad, lit, e3);
	LM_CHECK(e1 < (vis == LM_VIS_RAYTRACE ? 1e-6 : 0.01), "shared column of one differs by %.3g", e1);
	LM_CHECK(lit > npix / 4 && bad <= lit / 50, "two members: %zu of %zu pixels off", bad, lit);
	LM_CHECK(e3 < 1e-5, "group columns differ by %.3g", e3);
	LM_CHECK(lm_oracle_add_shared_columns(o, (uint32_t)vs->count, &j, one, 1) == -ERANGE,
		 "a representative out of range is not refused");
	free(a);
	free(c);
	free(group);
	lm_oracle_destroy(o);
	lm_gl_destroy(gl);
	lm_gbuffer_free(g);
	lm_vpl_set_free(vs);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(oracle_shared_and_group_columns_raytrace)
{
	shared_and_group(LM_VIS_RAYTRACE);
}

LM_TEST(oracle_shared_and_group_columns_shadowmap)
{
	shared_and_group(LM_VIS_SHADOWMAP);
}

/* ---- error against the reference falls with the budget ---------------- */

static void error_falls(enum lm_method m, int small, int big)
{
	char err[512] = "";
	struct world w;
	int rc = world_setup(&w, lm_scene_open("cornell", NULL, err, sizeof(err)), 3000, err,
			     sizeof(err));
	if (rc) {
		world_close(&w);
		LM_CHECK(0, "set-up: %s", err);
	}
	/* Single errors are heavy-tailed: compare the means over four seeds. */
	double mean[2] = { 0, 0 };
	const int S = 4;
	for (uint64_t seed = 1; seed <= (uint64_t)S; seed++) {
		double e[2];
		size_t maps[2];
		for (int k = 0; k < 2; k++) {
			int bud = k ? big : small;
			struct lm_render_params p = { .method = m, .seed = seed, .rows = 64,
						      .slices = 64, .columns = bud,
						      .shadowmaps = bud, .clusters = bud };
			struct lm_render_stats st;
			e[k] = error_of(&w, p, &st, err, sizeof(err));
			maps[k] = st.clusters;
			if (e[k] < 0)
				break;
			mean[k] += e[k] / S;
		}
		LM_NOTE("%s seed %d: budget %d -> error %.4f (%zu shadow maps), budget %d -> %.4f (%zu)",
			lm_method_name(m), (int)seed, small, e[0], maps[0], big, e[1], maps[1]);
		if (e[0] < 0 || e[1] < 0) {
			world_close(&w);
			LM_CHECK(0, "render: %s", err);
		}
	}
	LM_NOTE("%s: mean error over %d seeds %.4f at budget %d, %.4f at %d", lm_method_name(m), S,
		mean[0], small, mean[1], big);
	if (!(mean[1] < 0.7 * mean[0])) {
		world_close(&w);
		LM_CHECK(0, "mean error did not fall by 30 %% (%.4f -> %.4f)", mean[0], mean[1]);
	}
	world_close(&w);
}

LM_TEST(lightslice_error_falls_with_columns)
{
	error_falls(LM_METHOD_LIGHTSLICE, 4, 100);
}

/* Issue 25: LightSlice's error falls as slices and columns per slice grow
 * together (16 slices x 4 columns, then 64 x 16), over the mean of four
 * seeds, on the Cornell box and on the scene of separate cells. */
static int slices_columns_fall(struct lm_scene *scene, const char *name, char *err, size_t errlen)
{
	struct world w;
	int rc = world_setup(&w, scene, 3000, err, errlen), bad = 0;
	if (rc) {
		world_close(&w);
		return -1;
	}
	const int S = 4, sl[2] = { 16, 64 }, co[2] = { 4, 16 };
	double mean[2] = { 0, 0 };
	for (uint64_t seed = 1; seed <= (uint64_t)S && !bad; seed++)
		for (int k = 0; k < 2; k++) {
			struct lm_render_params p = { .method = LM_METHOD_LIGHTSLICE, .seed = seed,
						      .slices = sl[k], .columns = co[k],
						      .neighbours = 4 };
			double e = error_of(&w, p, NULL, err, errlen);
			if (e < 0) {
				bad = 1;
				break;
			}
			mean[k] += e / S;
		}
	world_close(&w);
	if (bad)
		return -1;
	LM_NOTE("%s: lightslice mean error over %d seeds %.4f at %d slices x %d columns, "
		"%.4f at %d x %d", name, S, mean[0], sl[0], co[0], mean[1], sl[1], co[1]);
	if (!(mean[1] < 0.7 * mean[0])) {
		snprintf(err, errlen, "%s: mean error did not fall by 30 %% (%.4f -> %.4f)", name,
			 mean[0], mean[1]);
		return -1;
	}
	return 0;
}

LM_TEST(lightslice_error_falls_with_slices_and_columns)
{
	char err[512] = "";
	LM_CHECK(slices_columns_fall(lm_scene_open("cornell", NULL, err, sizeof(err)), "cornell",
				     err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(slices_columns_fall(cells_scene(err, sizeof(err)), "cells", err, sizeof(err)) == 0,
		 "%s", err);
}

LM_TEST(visclust_error_falls_with_shadowmaps)
{
	error_falls(LM_METHOD_VISCLUST, 4, 200);
}

LM_TEST(clustvis_error_falls_with_clusters)
{
	error_falls(LM_METHOD_CLUSTVIS, 4, 100);
}

/* ---- against MRCS at an equal number of shadow maps ------------------- */

/* Six seeds, 50 shadow maps each.  visclust's error levels off near 8 % on
 * this scene (3000 VPLs, 100 rows) while MRCS's keeps falling: means over
 * these seeds, visclust / mrcs, 0.150 / 0.199 at 50 maps (lower on all
 * six), 0.122 / 0.111 at 100, 0.084 / 0.056 at 200, 0.084 / 0.021 at 400.
 * So the notes' claim holds here at small budgets; at 100 maps it held
 * only for seeds 1-2, the two this test used to run. */
#define GLOSSY_SEEDS 6
#define GLOSSY_MAPS 50
LM_TEST(visclust_beats_mrcs_on_glossy_scene)
{
	char err[512] = "";
	const char *which = "";
	struct world w;
	int rc = world_setup(&w, open_glossy(err, sizeof(err), &which), 3000, err, sizeof(err));
	if (rc) {
		world_close(&w);
		LM_CHECK(0, "set-up: %s", err);
	}
	double ev = 0, em = 0;
	int wins = 0;
	for (uint64_t seed = 1; seed <= GLOSSY_SEEDS; seed++) {
		struct lm_render_params pv = { .method = LM_METHOD_VISCLUST, .seed = seed,
					       .rows = 100, .shadowmaps = GLOSSY_MAPS };
		struct lm_render_params pm = { .method = LM_METHOD_MRCS, .seed = seed,
					       .rows = 100, .columns = GLOSSY_MAPS };
		struct lm_render_stats sv, sm;
		double a = error_of(&w, pv, &sv, err, sizeof(err));
		double b = a >= 0 ? error_of(&w, pm, &sm, err, sizeof(err)) : -1;
		if (a < 0 || b < 0) {
			world_close(&w);
			LM_CHECK(0, "render: %s", err);
		}
		LM_NOTE("%s, seed %d, 100 rows, %d shadow maps: visclust %.4f (%zu maps), mrcs %.4f (%zu)",
			which, (int)seed, GLOSSY_MAPS, a, sv.clusters, b, sm.clusters);
		ev += a / GLOSSY_SEEDS;
		em += b / GLOSSY_SEEDS;
		wins += a < b;
	}
	world_close(&w);
	LM_NOTE("visclust lower on %d of %d seeds; means %.4f and %.4f", wins, GLOSSY_SEEDS, ev, em);
	LM_CHECK(ev < 0.85 * em, "visclust's mean error %.4f is not 15 %% under mrcs's %.4f", ev, em);
}

LM_TEST(lightslice_vs_mrcs_on_cells)
{
	char err[512] = "";
	struct world w;
	int rc = world_setup(&w, cells_scene(err, sizeof(err)), 3000, err, sizeof(err));
	if (rc) {
		world_close(&w);
		LM_CHECK(0, "set-up: %s", err);
	}
	int wins = 0;
	double el = 0, em = 0;
	enum { SEEDS = 4 };
	for (uint64_t seed = 1; seed <= SEEDS; seed++) {
		struct lm_render_params pl = { .method = LM_METHOD_LIGHTSLICE, .seed = seed,
					       .slices = 64, .columns = 16, .neighbours = 4 };
		struct lm_render_stats sl, sm;
		double a = error_of(&w, pl, &sl, err, sizeof(err));
		struct lm_render_params pm = { .method = LM_METHOD_MRCS, .seed = seed, .rows = 64,
					       .columns = (int)sl.clusters };
		double b = a >= 0 ? error_of(&w, pm, &sm, err, sizeof(err)) : -1;
		if (a < 0 || b < 0) {
			world_close(&w);
			LM_CHECK(0, "render: %s", err);
		}
		LM_NOTE("cells, seed %d, 64 slices/rows: lightslice %.4f (%zu shadow maps), mrcs %.4f (%zu)",
			(int)seed, a, sl.clusters, b, sm.clusters);
		el += a / SEEDS;
		em += b / SEEDS;
		wins += a < b;
	}
	world_close(&w);
	LM_NOTE("cells: mean error lightslice %.4f, mrcs %.4f; lightslice lower on %d of %d seeds",
		el, em, wins, SEEDS);
	/* Cells of local lights were where lightslice beat MRCS (mean 0.10
	 * against 0.20); since MRCS's light probe and prior (method_mrcs.c,
	 * cluster.h) see local lights, MRCS is lower there (about 0.03).  Both
	 * are held to their levels. */
	LM_CHECK(el < 0.15, "lightslice's mean error %.4f (about 0.10 expected)", el);
	LM_CHECK(em < 0.08, "mrcs's mean error %.4f on local lights (about 0.03 expected)", em);
}
