/* test_first.c -- what a first user meets (issue 32): the default view of
 * a scene without a camera, the default light of a scene lit only by weak
 * emissive surfaces, the default method. */
#include "test.h"
#include "daemon_client.h"
#include "fixtures.h"

#include "../server/job_parse.h"
#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "params.h"
#include "render.h"
#include "scene.h"
#include "util.h"

#include <jansson.h>
#include <math.h>
#include <string.h>
#include <unistd.h>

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

/* A job that names no method is MRCS at the table's default target error
 * with the automatic budget; a given target (0 too) or a named method
 * keeps what was given; reference by name still works.  GET /v1/params
 * says so (default_method, no_method), so the form opens on it. */
LM_TEST(first_default_method_is_mrcs_at_the_default_target)
{
	struct lmd_jobspec js;
	char field[64], err[256];
	const double def = lm_param_find("target_error")->def;
	LM_CHECK(def > 0 && def < 0.1, "the table's default target error is %g", def);
	struct {
		const char *body;
		int method;
		double target;
	} cases[] = {
		{ "{\"scene\":\"cornell\"}", LM_METHOD_MRCS, def },
		{ "{\"scene\":\"cornell\",\"width\":64,\"rows\":50}", LM_METHOD_MRCS, def },
		{ "{\"scene\":\"cornell\",\"target_error\":0.05}", LM_METHOD_MRCS, 0.05 },
		{ "{\"scene\":\"cornell\",\"target_error\":0}", LM_METHOD_MRCS, 0 },
		{ "{\"scene\":\"cornell\",\"method\":\"mrcs\"}", LM_METHOD_MRCS, 0 },
		{ "{\"scene\":\"cornell\",\"method\":\"reference\"}", LM_METHOD_REFERENCE, 0 },
		{ "{\"scene\":\"cornell\",\"method\":\"lightslice\"}", LM_METHOD_LIGHTSLICE, 0 },
	};
	for (size_t k = 0; k < sizeof(cases) / sizeof(cases[0]); k++) {
		const char *b = cases[k].body;
		LM_CHECK(lmd_jobspec_parse(b, strlen(b), &js, field, sizeof(field), err,
					  sizeof(err)) == 0, "%s: %s", b, err);
		LM_CHECK((int)js.params.method == cases[k].method &&
				 js.params.target_error == cases[k].target,
			 "%s: method %s, target %g (want %s, %g)", b, lm_method_name(js.params.method),
			 js.params.target_error, lm_method_name(cases[k].method), cases[k].target);
	}
	/* no method, nothing else: the automatic budget picks rows and columns */
	const char *b = "{\"scene\":\"cornell\"}";
	LM_CHECK(lmd_jobspec_parse(b, strlen(b), &js, field, sizeof(field), err, sizeof(err)) == 0,
		 "%s", err);
	struct lm_render_params r = js.params;
	LM_CHECK(lm_render_params_resolve(&r, NULL, err, sizeof(err)) == 0, "resolve: %s", err);
	LM_CHECK(r.budget_auto && r.passes > 1, "no method: budget_auto %d, passes %d",
		 r.budget_auto, r.passes);
	json_t *d = lmd_jobspec_describe();
	LM_CHECK(d, "describe");
	const char *dm = json_string_value(json_object_get(d, "default_method"));
	json_t *nm = json_object_get(d, "no_method");
	double nt = json_number_value(json_object_get(nm, "target_error"));
	int ok = dm && !strcmp(dm, "mrcs") && nt == def &&
		 json_is_null(json_object_get(nm, "rows")) &&
		 json_is_null(json_object_get(nm, "columns"));
	json_decref(d);
	LM_CHECK(ok, "GET /v1/params: default_method %s, no_method target %g", dm ? dm : "(none)",
		 nt);
}

/* An emissive-label scene: a grey floor 4 x 4 with a small label on it
 * glowing at glTF's unit emissive (radiance 1), no other light, no
 * camera. */
static struct lm_scene *label_scene(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("label");
	float grey[3] = { 0.5f, 0.5f, 0.5f }, one[3] = { 1, 1, 1 };
	float c[3] = { 0, 0, 0 }, u[3] = { 0, 0, 2 }, v[3] = { 2, 0, 0 };
	float lc[3] = { 0, 0.01f, 1.2f }, lu[3] = { 0, 0, 0.1f }, lv[3] = { 0.6f, 0, 0 };
	int floor_m = s ? lm_fix_material(s, grey, 0.0f, 1.0f, NULL) : -1;
	int label_m = s ? lm_fix_material(s, grey, 0.0f, 1.0f, one) : -1;
	if (floor_m < 0 || label_m < 0 || lm_fix_quad(s, c, u, v, floor_m) ||
	    lm_fix_quad(s, lc, lu, lv, label_m)) {
		lm_scene_free(s);
		s = NULL;
	}
	return lm_fix_finish(s, err, errlen);
}

/* The mean of the image's pixels that are not the label itself (which
 * glows the same whatever lights it): the floor's light. */
static int render_mean(const struct lm_scene *s, int mode, double *mean, int *default_light,
		       char *err, size_t errlen)
{
	struct lm_bvh *b = lm_bvh_create(s, err, errlen);
	if (!b)
		return -1;
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 24, .height = 24, .spp = 1,
				      .vpls = 600, .seed = 1, .rows = 24, .columns = 48,
				      .visibility = LM_VIS_RAYTRACE,
				      .no_default_light = mode == LM_DEFAULT_LIGHT_OFF,
				      .default_light_on = mode == LM_DEFAULT_LIGHT_ON };
	struct lm_render_stats st;
	struct lm_image *img = NULL;
	int rc = lm_render(s, b, &p, &img, &st, NULL, NULL, err, errlen);
	lm_bvh_destroy(b);
	if (rc)
		return -1;
	double sum = 0;
	size_t n = 0;
	for (size_t i = 0; i < (size_t)img->width * img->height; i++) {
		const float *c = img->rgb + 3 * i;
		double v = (c[0] + c[1] + c[2]) / 3.0;
		if (v < 0.9) { /* not the label (radiance 1) */
			sum += v;
			n++;
		}
	}
	lm_image_free(img);
	*mean = n ? sum / n : 0;
	*default_light = st.default_light;
	return 0;
}

/* default_light auto gives a scene lit only by a weak emissive label the
 * default environment too (its floor is lit, as with on; with off it is
 * lit by the label alone, under a third as bright); the Cornell box keeps its area light alone under auto,
 * and gets the environment only when asked (on). */
LM_TEST(first_default_light_auto_on_weak_emissive_only)
{
	char err[512];
	struct lm_scene *s = label_scene(err, sizeof(err));
	LM_CHECK(s, "label scene: %s", err);
	const char *why = NULL;
	LM_CHECK(lm_scene_has_light(s, NULL) && s->nemissive == 2, "the label is not a light");
	double area, pw = lm_scene_emissive_power(s, &area);
	LM_NOTE("label: %.3g W over %.3g m^2 (%.3g of the default sun's %.3g W)", pw, area,
		pw / lm_scene_default_sun_power(s), lm_scene_default_sun_power(s));
	LM_CHECK(lm_scene_default_light(s, NULL, LM_DEFAULT_LIGHT_AUTO, &why) && why &&
			 strstr(why, "weak emissive"),
		 "auto: the label scene gets no default light (%s)", why ? why : "no reason");
	LM_CHECK(!lm_scene_default_light(s, NULL, LM_DEFAULT_LIGHT_OFF, NULL), "off lit it");
	double m_auto, m_on, m_off;
	int d_auto, d_on, d_off;
	LM_CHECK(render_mean(s, LM_DEFAULT_LIGHT_AUTO, &m_auto, &d_auto, err, sizeof(err)) == 0 &&
			 render_mean(s, LM_DEFAULT_LIGHT_ON, &m_on, &d_on, err, sizeof(err)) == 0 &&
			 render_mean(s, LM_DEFAULT_LIGHT_OFF, &m_off, &d_off, err, sizeof(err)) == 0,
		 "render: %s", err);
	LM_NOTE("floor's mean radiance: auto %.4f, on %.4f, off %.4f", m_auto, m_on, m_off);
	LM_CHECK(d_auto == 1 && d_on == 1 && d_off == 0, "stats.default_light auto %d on %d off %d",
		 d_auto, d_on, d_off);
	LM_CHECK(m_auto == m_on && m_auto > 2 * m_off && m_auto > 0.1,
		 "floor: auto %g, on %g, off %g", m_auto, m_on, m_off);
	lm_scene_free(s);

	s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "cornell: %s", err);
	why = NULL;
	int a = lm_scene_default_light(s, NULL, LM_DEFAULT_LIGHT_AUTO, &why);
	int on = lm_scene_default_light(s, NULL, LM_DEFAULT_LIGHT_ON, NULL);
	double c_auto, c_on;
	int cd_auto, cd_on;
	int rc = render_mean(s, LM_DEFAULT_LIGHT_AUTO, &c_auto, &cd_auto, err, sizeof(err));
	if (!rc)
		rc = render_mean(s, LM_DEFAULT_LIGHT_ON, &c_on, &cd_on, err, sizeof(err));
	lm_scene_free(s);
	LM_CHECK(!a && on, "cornell: auto %d (%s), on %d", a, why ? why : "-", on);
	LM_CHECK(rc == 0 && cd_auto == 0 && cd_on == 1, "cornell renders: %d, default_light %d %d: %s",
		 rc, cd_auto, cd_on, err);
}

/* The job field default_light takes auto, on, off (true: auto, false:
 * off) and names anything else. */
LM_TEST(first_default_light_job_field)
{
	struct {
		const char *v;
		int off, on;
	} ok[] = { { "\"auto\"", 0, 0 }, { "\"on\"", 0, 1 }, { "\"off\"", 1, 0 },
		   { "true", 0, 0 }, { "false", 1, 0 } };
	char body[128], field[64], err[256];
	struct lmd_jobspec js;
	for (size_t k = 0; k < sizeof(ok) / sizeof(ok[0]); k++) {
		snprintf(body, sizeof(body), "{\"scene\":\"cornell\",\"default_light\":%s}", ok[k].v);
		LM_CHECK(lmd_jobspec_parse(body, strlen(body), &js, field, sizeof(field), err,
					  sizeof(err)) == 0, "%s: %s", body, err);
		LM_CHECK(js.params.no_default_light == ok[k].off &&
				 js.params.default_light_on == ok[k].on,
			 "%s: off %d on %d", body, js.params.no_default_light,
			 js.params.default_light_on);
	}
	snprintf(body, sizeof(body), "{\"scene\":\"cornell\",\"default_light\":\"sometimes\"}");
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &js, field, sizeof(field), err,
				  sizeof(err)) != 0 && !strcmp(field, "default_light") &&
			 strstr(err, "\"auto\", \"on\" or \"off\""),
		 "sometimes: field '%s', '%s'", field, err);
}

/* Fewer VPLs than asked is said, with the reason: a black plane under a
 * point light deposits no bounce VPL, so the particle limit ends the
 * trace with the one light VPL; a grey plane gives the count asked and
 * says nothing. */
LM_TEST(first_vpl_shortfall_is_said)
{
	char err[512];
	for (int grey = 0; grey < 2; grey++) {
		struct lm_scene *s = lm_fix_plane_point(1.0f, grey ? 0.5f : 0.0f, 1.0f, 1.0f, 0, err,
							sizeof(err));
		LM_CHECK(s, "plane: %s", err);
		struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
		LM_CHECK(b, "bvh: %s", err);
		struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 8, .height = 8,
					      .spp = 1, .vpls = 200, .seed = 1, .rows = 8,
					      .columns = 16, .visibility = LM_VIS_RAYTRACE };
		struct lm_render_stats st;
		struct lm_image *img = NULL;
		int rc = lm_render(s, b, &p, &img, &st, NULL, NULL, err, sizeof(err));
		lm_image_free(img);
		lm_bvh_destroy(b);
		lm_scene_free(s);
		LM_CHECK(rc == 0, "render: %s", err);
		if (grey) {
			LM_CHECK(st.nvpls == 200 && !st.vpls_short[0], "grey: %zu VPLs, '%s'", st.nvpls,
				 st.vpls_short);
		} else {
			LM_NOTE("black plane: %s", st.vpls_short);
			LM_CHECK(st.nvpls < 200 && strstr(st.vpls_short, "of the 200 asked") &&
					 strstr(st.vpls_short, "particle limit"),
				 "black: %zu VPLs, '%s'", st.nvpls, st.vpls_short);
		}
	}
}

/* `make run` builds the daemon and the built-in scenes only, with -j from
 * nproc: no CLI, tests, benchmarks or fuzzers (make -n into a fresh
 * build folder, so every step it would take is printed). */
LM_TEST(first_make_run_builds_only_the_daemon)
{
	char cmd[2048], b[1024];
	snprintf(b, sizeof(b), "%s/fresh", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "make -n -C %s run BUILD=%s 2>&1", lm_test_srcdir(), b);
	FILE *f = popen(cmd, "r");
	LM_CHECK(f, "popen");
	static char out[1 << 20];
	size_t n = fread(out, 1, sizeof(out) - 1, f);
	out[n] = 0;
	int st = pclose(f);
	LM_CHECK(st == 0, "make -n run: status %d: %.2000s", st, out);
	long nproc = sysconf(_SC_NPROCESSORS_ONLN);
	char want[64], daemon[1100], cli[1100], hooks[1100];
	snprintf(want, sizeof(want), "-j%ld daemon", nproc);
	snprintf(daemon, sizeof(daemon), "-o %s/lumatrixd ", b);
	snprintf(cli, sizeof(cli), "-o %s/lumatrix ", b);
	snprintf(hooks, sizeof(hooks), "%s/tests/", b);
	LM_CHECK(strstr(out, want), "make run does not build with %s:\n%.2000s", want, out);
	LM_CHECK(strstr(out, daemon) && strstr(out, "gen_cornell") && strstr(out, "temple.glb"),
		 "make run does not build the daemon and its scenes:\n%.3000s", out);
	LM_CHECK(!strstr(out, cli) && !strstr(out, hooks) && !strstr(out, "/fuzz/") &&
			 !strstr(out, "/bench/"),
		 "make run builds more than the daemon (CLI %d, tests %d, fuzz %d, bench %d)",
		 !!strstr(out, cli), !!strstr(out, hooks), !!strstr(out, "/fuzz/"),
		 !!strstr(out, "/bench/"));
	LM_CHECK(strstr(out, "lumatrixd --listen 127.0.0.1:8080"), "make run does not start it");
}

/* Every method with a row or clustering stage shows a first image before
 * it (issue 32 item 8): in the daemon, a LightSlice, visclust, clustvis
 * and MRCS job each publish a version in the preview, at progress 0.05,
 * before any row, so the timeline holds a version long before the final
 * one.  (Without it, LightSlice's first image came with its columns,
 * after rows and clustering: 25.7 s at 256^2 in the issue.)  No timing
 * asserted: the order of versions and stages. */
LM_TEST(first_daemon_preview_from_every_clustering_method)
{
	static const char *const methods[] = { "lightslice", "visclust", "clustvis", "mrcs",
						"completion" };
	struct daemon d;
	char id[32], state[32], body[512];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (size_t k = 0; k < sizeof(methods) / sizeof(methods[0]); k++) {
		snprintf(body, sizeof(body),
			 "{\"scene\":\"cornell\",\"method\":\"%s\",\"width\":48,\"height\":48,"
			 "\"vpls\":1500,\"rows\":40,\"columns\":80,\"slices\":40,\"shadowmaps\":40,"
			 "\"clusters\":20,\"visibility\":\"raytrace\"}", methods[k]);
		LM_CHECK(post_job(&d, body, id, sizeof(id)) == 202, "POST %s", body);
		wait_job(&d, id, 120, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "%s job ended %s", methods[k], state);
		json_t *j = get_job(&d, id);
		json_t *tl = json_object_get(j, "timeline");
		double first_p = -1, first_t = -1;
		json_int_t last_v = 0;
		size_t i;
		json_t *pt;
		json_array_foreach(tl, i, pt) {
			json_int_t v = json_integer_value(json_array_get(pt, 2));
			if (v >= 1 && first_p < 0) {
				first_p = json_number_value(json_array_get(pt, 1));
				first_t = json_number_value(json_array_get(pt, 0));
			}
			last_v = v > last_v ? v : last_v;
		}
		json_decref(j);
		LM_NOTE("%s: first version at progress %.3f, %.3f s after the start, %lld versions",
			methods[k], first_p, first_t, (long long)last_v);
		LM_CHECK(first_p >= 0 && first_p <= 0.06 && last_v >= 2,
			 "%s: first version at progress %.3f (want the preview's 0.05), %lld versions",
			 methods[k], first_p, (long long)last_v);
	}
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* The README's and docs/http-api.md's shell examples run as pasted
 * (tests/readme.sh: a daemon started for them, ids captured by the
 * commands themselves, every block under bash -e). */
LM_TEST(first_readme_commands_run)
{
	char cmd[2048], log[1024];
	snprintf(log, sizeof(log), "%s/readme.log", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "TMPDIR=%s bash %s/tests/readme.sh %s > %s 2>&1",
		 lm_test_tmpdir(), lm_test_srcdir(), lm_test_builddir(), log);
	int rc = system(cmd);
	FILE *f = fopen(log, "r");
	static char out[65536];
	size_t n = f ? fread(out, 1, sizeof(out) - 1, f) : 0;
	out[n] = 0;
	if (f)
		fclose(f);
	int blocks = 0;
	const char *r = strstr(out, "readme: ");
	if (r)
		sscanf(r, "readme: %d blocks ran", &blocks);
	LM_NOTE("%d blocks ran", blocks);
	LM_CHECK(rc == 0 && blocks >= 6, "tests/readme.sh: status %d, %d blocks:\n%s", rc, blocks,
		 out);
}
