/* test_gltf_camera.c -- glTF cameras (issue 34): picked by name or index
 * on the CLI and in a daemon job, orthographic views and their gather
 * points.  Files are built with tests/gltf_fixture.c. */
#include "test.h"
#include "gltf_fixture.h"
#include "daemon_client.h"
#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "scene.h"
#include "util.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- cameras ---- */

/* The quad (facing +Y) under three cameras: 0 "top" perspective above,
 * 1 "ortho" orthographic above (ymag 0.5: the view is 1 high), 2 "side"
 * looking along -Z at the quad's edge.  A point light above. */
static const char *camera_file(void)
{
	struct glb g;
	glb_init(&g);
	int ap = glb_acc(&g, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	int an = glb_acc(&g, up_nrm, sizeof(up_nrm), F, "VEC3", 4, 0);
	int mesh = glb_mesh(&g, json_pack("{s:i, s:i}", "POSITION", ap, "NORMAL", an), -1, 5);
	glb_node(&g, json_pack("{s:i}", "mesh", mesh), 1);
	/* looking down: -Z onto -Y is a rotation of -90 degrees about X */
	double s2 = sqrt(0.5);
	glb_node(&g, json_pack("{s:i, s:[f, f, f], s:[f, f, f, f]}", "camera", 0, "translation", 0.0,
			       3.0, 0.0, "rotation", -s2, 0.0, 0.0, s2), 1);
	glb_node(&g, json_pack("{s:i, s:[f, f, f], s:[f, f, f, f]}", "camera", 1, "translation", 0.0,
			       3.0, 0.0, "rotation", -s2, 0.0, 0.0, s2), 1);
	glb_node(&g, json_pack("{s:i, s:[f, f, f]}", "camera", 2, "translation", 0.0, 0.5, 4.0), 1);
	glb_node(&g, json_pack("{s:[f, f, f], s:{s:{s:i}}}", "translation", 0.0, 2.0, 0.0,
			       "extensions", "KHR_lights_punctual", "light", 0), 1);
	json_object_set_new(g.j, "cameras",
			    json_pack("[{s:s, s:s, s:{s:f, s:f, s:f}}, {s:s, s:s, s:{s:f, s:f, s:f, "
				      "s:f}}, {s:s, s:s, s:{s:f, s:f}}]",
				      "name", "top", "type", "perspective", "perspective", "yfov", 0.5,
				      "znear", 0.01, "aspectRatio", 1.0, "name", "ortho", "type",
				      "orthographic", "orthographic", "xmag", 0.5, "ymag", 0.5, "znear",
				      0.01, "zfar", 100.0, "name", "side", "type", "perspective",
				      "perspective", "yfov", 0.7, "znear", 0.01));
	json_object_set_new(g.j, "extensionsUsed",
			    json_pack("[s, s]", "KHR_lights_punctual", "KHR_materials_clearcoat"));
	json_object_set_new(g.j, "extensions",
			    json_pack("{s:{s:[{s:s, s:f}]}}", "KHR_lights_punctual", "lights", "type",
				      "point", "intensity", 5.0));
	return glb_write(&g, "cameras.glb");
}

/* Lit pixels (any channel above 0) of an image. */
static size_t lit_pixels(const struct lm_image *a)
{
	size_t n = 0;
	for (size_t i = 0; i < (size_t)a->width * a->height; i++)
		n += a->rgb[3 * i] > 0 || a->rgb[3 * i + 1] > 0 || a->rgb[3 * i + 2] > 0;
	return n;
}

/* --camera picks by name and by index (the same image either way), auto
 * is the first; an unknown one is refused naming the cameras; an
 * orthographic camera of half height 0.5 inside the 2 x 2 quad sees the
 * quad in every pixel, with every ray parallel (each pixel's gather
 * point straight under it). */
LM_TEST(geom_cameras_by_name_index_and_orthographic)
{
	const char *path = camera_file();
	char err[4096];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->ncameras == 3 && s->camera_index == 0 && !strcmp(s->cameras[1].name, "ortho") &&
			 s->cameras[1].ortho && s->cameras[1].ymag == 0.5f && !s->cameras[0].ortho,
		 "%zu cameras", s->ncameras);
	int pick = -1;
	LM_CHECK(lm_scene_find_camera(s, "side", &pick, err, sizeof(err)) == 0 && pick == 3, "side: %d",
		 pick);
	LM_CHECK(lm_scene_find_camera(s, "1", &pick, err, sizeof(err)) == 0 && pick == 2, "1: %d", pick);
	LM_CHECK(lm_scene_find_camera(s, "auto", &pick, err, sizeof(err)) == 0 && pick == 1, "auto: %d",
		 pick);
	LM_CHECK(lm_scene_find_camera(s, "nope", &pick, err, sizeof(err)) != 0 &&
			 strstr(err, "no camera 'nope'") && strstr(err, "2 \"side\""),
		 "unknown camera: %s", err);
	LM_CHECK(lm_scene_find_camera(s, "3", &pick, err, sizeof(err)) != 0, "index 3 accepted");
	lm_scene_free(s);

	struct lm_image *first = render(path, NULL, err, sizeof(err));
	LM_CHECK(first, "%s", err);
	struct lm_image *top = render(path, "--camera top", err, sizeof(err));
	LM_CHECK(top, "%s", err);
	struct lm_image *by_index = render(path, "--camera 2", err, sizeof(err));
	LM_CHECK(by_index, "%s", err);
	struct lm_image *side = render(path, "--camera side", err, sizeof(err));
	LM_CHECK(side, "%s", err);
	struct lm_image *ortho = render(path, "--camera ortho", err, sizeof(err));
	LM_CHECK(ortho, "%s", err);
	LM_CHECK(same_image(first, top), "auto is not the first camera");
	LM_CHECK(same_image(side, by_index), "--camera 2 is not --camera side");
	LM_CHECK(!same_image(top, side), "top and side render the same image");
	size_t n = (size_t)ortho->width * ortho->height;
	LM_CHECK(lit_pixels(ortho) == n, "orthographic: %zu of %zu pixels see the quad",
		 lit_pixels(ortho), n);
	/* perspective from 3 up with yfov 0.5 sees |z| < 0.77, the 2-wide
	 * quad fills it too: the difference is in the shading (the point
	 * light at height 2 seen at the same spots) -- the ortho view is
	 * narrower (half height 0.5 < 3 tan 0.25 = 0.766), so its centre
	 * pixels look at points nearer the light: brighter on average */
	LM_CHECK(image_sum(ortho) > image_sum(top), "ortho sum %g, perspective %g", image_sum(ortho),
		 image_sum(top));
	char args[2048], out[4096];
	snprintf(args, sizeof(args), "render '%s' --camera nope --width 8 --height 8 -o '%s.x.exr'",
		 path, path);
	LM_CHECK(lm_test_run_cli(args, out, sizeof(out)) == 2 && strstr(out, "no camera 'nope'"),
		 "--camera nope: %s", out);
	lm_image_free(first);
	lm_image_free(top);
	lm_image_free(by_index);
	lm_image_free(side);
	lm_image_free(ortho);
}

/* Orthographic rays are parallel: the gather points of an orthographic
 * view straight down lie on a regular grid of the plane, pixel centres
 * mapped by x = (2 (i + 0.5) / W - 1) ymag W / H, whatever the depth. */
LM_TEST(geom_orthographic_gather_points_on_a_grid)
{
	const char *path = camera_file();
	char err[1024];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	const int W = 8, H = 4;
	struct lm_gbuffer *g = lm_gbuffer_create_spp(s, b, &s->cameras[1], NULL, W, H, 1, err,
						     sizeof(err));
	LM_CHECK(g, "%s", err);
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			const struct lm_gather *p = &g->points[y * W + x];
			float wx = (2.0f * (x + 0.5f) / W - 1.0f) * 0.5f * W / H;
			/* up is the camera's world Y: rotated onto -Z; image top is -Z */
			float wz = -(1.0f - 2.0f * (y + 0.5f) / H) * 0.5f;
			LM_CHECK(g->valid[y * W + x] && fabsf(p->pos[0] - wx) < 1e-4f &&
					 fabsf(p->pos[2] - wz) < 1e-4f && fabsf(p->wo[1] - 1) < 1e-5f,
				 "pixel %d %d: point %g %g %g (want x %g z %g), wo %g %g %g", x, y,
				 p->pos[0], p->pos[1], p->pos[2], wx, wz, p->wo[0], p->wo[1], p->wo[2]);
		}
	lm_gbuffer_free(g);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* The daemon: the job field camera picks the camera (shown in the job
 * document), an unknown one fails the job naming it, and the document
 * lists the scene's ignored extensions. */
LM_TEST(geom_daemon_job_camera_and_ignored_extensions)
{
	const char *path = camera_file();
	char err[512], id[32], state[32], json[1024], sid[32];
	size_t len;
	char *glb = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(glb, "%s", err);
	struct daemon d;
	struct resp r;
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "POST", "/v1/scenes?name=cams", glb, len, NULL, 10, &r) == 0 &&
			 r.status == 201, "upload: %d %s", r.status, r.body);
	free(glb);
	const char *p = strstr(r.body, "\"id\":\"");
	LM_CHECK(p, "no id: %s", r.body);
	snprintf(sid, sizeof(sid), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	const char *cams[3] = { "\"ortho\"", "1", "\"nope\"" };
	for (int k = 0; k < 3; k++) {
		snprintf(json, sizeof(json), "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":16,"
			 "\"height\":16,\"vpls\":200,\"rows\":10,\"columns\":20,"
			 "\"visibility\":\"raytrace\",\"camera\":%s}", sid, cams[k]);
		LM_CHECK(post_job(&d, json, id, sizeof(id)) == 202, "POST with camera %s", cams[k]);
		wait_job(&d, id, 60, state, sizeof(state));
		json_t *doc = get_job(&d, id);
		LM_CHECK(doc, "no job document");
		const char *cam = json_string_value(json_object_get(doc, "camera"));
		if (k < 2) {
			json_t *ig = json_object_get(doc, "ignored_extensions");
			LM_CHECK(!strcmp(state, "done"), "camera %s: job ended %s: %s", cams[k], state,
				 json_string_value(json_object_get(doc, "error")));
			LM_CHECK(cam && !strcmp(cam, k ? "1" : "ortho"), "document's camera: %s",
				 cam ? cam : "(none)");
			LM_CHECK(json_array_size(ig) == 1 &&
					 !strcmp(json_string_value(json_array_get(ig, 0)),
						 "KHR_materials_clearcoat"),
				 "document's ignored_extensions wrong");
		} else {
			const char *e = json_string_value(json_object_get(doc, "error"));
			LM_CHECK(!strcmp(state, "failed") && e && strstr(e, "no camera 'nope'"),
				 "camera nope: %s: %s", state, e ? e : "(no error)");
		}
		json_decref(doc);
	}
	snprintf(json, sizeof(json), "{\"scene\":\"%s\",\"camera\":[1]}", sid);
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 400, "a camera given as an array accepted");
	daemon_stop(&d, 10);
}
