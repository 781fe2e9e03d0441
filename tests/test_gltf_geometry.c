/* test_gltf_geometry.c -- glTF geometry beyond plain TRIANGLES (issue 34):
 * triangle strips and fans, POINTS and LINES skipped, KHR_mesh_quantization
 * and extensions (required and ignored); skins, morph targets, cameras and
 * compressed meshes have their own test_gltf_*.c.  Each file is built here
 * as a .glb (tests/gltf_fixture.c: jansson for the JSON, scenes/gltf_write.c's
 * packer), loaded through lm_scene_load_file and, where the claim is about
 * the image, rendered through the CLI and compared pixel for pixel. */
#include "test.h"
#include "gltf_fixture.h"
#include "image.h"
#include "scene.h"
#include "util.h"
#include "../scenes/gltf_write.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- strips and fans ---- */

/* TRIANGLES (A B C)(B D C); the strip A B C D lists exactly these (the
 * spec: triangle i = v[i], v[i+1+i%2], v[i+2-i%2]); the fan C A B D
 * lists (v1 v2 v0)(v2 v3 v0) = (A B C)(B D C) too.  So all five files
 * (indexed or not) are the same two triangles in the same corner order,
 * and their renders must be equal bit for bit. */
LM_TEST(geom_strip_and_fan_equal_the_triangles_quad)
{
	static const int id[4] = { 0, 1, 2, 3 }, fan_perm[4] = { 2, 0, 1, 3 };
	static const uint8_t tri_ind[6] = { 0, 1, 2, 1, 3, 2 }, seq[4] = { 0, 1, 2, 3 },
			     fan_ind[4] = { 2, 0, 1, 3 };
	const char *files[5] = {
		quad_file("quad_tris.glb", id, 4, tri_ind, 6),
		quad_file("quad_strip.glb", id, 5, NULL, 0),
		quad_file("quad_strip_idx.glb", id, 5, seq, 4),
		quad_file("quad_fan.glb", fan_perm, 6, NULL, 0),
		quad_file("quad_fan_idx.glb", id, 6, fan_ind, 4),
	};
	char err[4096];
	struct lm_image *img[5] = { 0 };
	for (int f = 0; f < 5; f++) {
		struct lm_scene *s = lm_scene_load_file(files[f], err, sizeof(err));
		LM_CHECK(s, "%s: %s", files[f], err);
		LM_CHECK(s->ntris == 2, "%s: %zu triangles, want 2", files[f], s->ntris);
		for (uint32_t t = 0; t < 2; t++) {
			float n[3];
			float area = lm_scene_tri_geometry(s, t, n);
			LM_CHECK(fabsf(area - 2) < 1e-6f && n[1] > 0.999f,
				 "%s: triangle %u: area %g, normal %g %g %g (want 2 facing +Y)", files[f],
				 t, area, n[0], n[1], n[2]);
			for (int c = 0; c < 3; c++) {
				const float *p = s->positions + 3 * s->indices[3 * t + c];
				const float *w = quad_pos[tri_ind[3 * t + c]];
				LM_CHECK(!memcmp(p, w, 3 * sizeof(float)),
					 "%s: triangle %u corner %d is %g %g %g, want %g %g %g", files[f], t,
					 c, p[0], p[1], p[2], w[0], w[1], w[2]);
			}
		}
		lm_scene_free(s);
		img[f] = render(files[f], NULL, err, sizeof(err));
		LM_CHECK(img[f], "%s: %s", files[f], err);
		LM_CHECK(image_sum(img[f]) > 0, "%s: black", files[f]);
	}
	for (int f = 1; f < 5; f++)
		LM_CHECK(same_image(img[0], img[f]), "%s renders differently from the TRIANGLES quad",
			 files[f]);
	for (int f = 0; f < 5; f++)
		lm_image_free(img[f]);
}

/* A longer strip alternates its winding as the spec says, and keeps every
 * triangle facing one way; a fan turns around v0. */
LM_TEST(geom_strip_and_fan_winding)
{
	/* a strip of 5 along x: v0 (0,0,1) v1 (0,0,0) v2 (1,0,1) v3 (1,0,0) v4 (2,0,1) */
	struct glb g;
	glb_init(&g);
	float p[5][3] = { { 0, 0, 1 }, { 0, 0, 0 }, { 1, 0, 1 }, { 1, 0, 0 }, { 2, 0, 1 } };
	int ap = glb_acc(&g, p, sizeof(p), F, "VEC3", 5, 0);
	int mesh = glb_mesh(&g, json_pack("{s:i}", "POSITION", ap), -1, 5);
	glb_node(&g, json_pack("{s:i}", "mesh", mesh), 1);
	/* a fan of 5 around the centre v0 (0,0,0) */
	struct glb h;
	glb_init(&h);
	float q[5][3] = { { 0, 0, 0 }, { 1, 0, 0 }, { 0, 0, -1 }, { -1, 0, 0 }, { 0, 0, 1 } };
	int aq = glb_acc(&h, q, sizeof(q), F, "VEC3", 5, 0);
	int mq = glb_mesh(&h, json_pack("{s:i}", "POSITION", aq), -1, 6);
	glb_node(&h, json_pack("{s:i}", "mesh", mq), 1);
	const char *strip = glb_write(&g, "strip5.glb"), *fan = glb_write(&h, "fan5.glb");
	char err[512];
	struct lm_scene *s = lm_scene_load_file(strip, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->ntris == 3, "strip of 5: %zu triangles", s->ntris);
	/* no normals: each triangle has its own 3 vertices, in corner order */
	static const int want[3][3] = { { 0, 1, 2 }, { 1, 3, 2 }, { 2, 3, 4 } };
	for (uint32_t t = 0; t < 3; t++) {
		float n[3];
		lm_scene_tri_geometry(s, t, n);
		/* (0,0,1)->(0,0,0)->(1,0,1): e1 (0,0,-1) x e2 (1,0,0) = (0,-1,0) */
		LM_CHECK(n[1] < -0.999f, "strip triangle %u faces %g %g %g, not -Y like triangle 0", t,
			 n[0], n[1], n[2]);
		for (int c = 0; c < 3; c++)
			LM_CHECK(!memcmp(s->positions + 3 * s->indices[3 * t + c], p[want[t][c]],
					 3 * sizeof(float)),
				 "strip triangle %u corner %d is not v%d", t, c, want[t][c]);
	}
	lm_scene_free(s);
	s = lm_scene_load_file(fan, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->ntris == 3, "fan of 5: %zu triangles", s->ntris);
	for (uint32_t t = 0; t < 3; t++) {
		float n[3];
		lm_scene_tri_geometry(s, t, n);
		int w[3] = { (int)t + 1, (int)t + 2, 0 };
		LM_CHECK(n[1] > 0.999f, "fan triangle %u faces %g %g %g", t, n[0], n[1], n[2]);
		for (int c = 0; c < 3; c++)
			LM_CHECK(!memcmp(s->positions + 3 * s->indices[3 * t + c], q[w[c]],
					 3 * sizeof(float)),
				 "fan triangle %u corner %d is not v%d", t, c, w[c]);
	}
	lm_scene_free(s);
}

/* POINTS and LINES beside triangles: skipped, and the scene says so. */
LM_TEST(geom_points_and_lines_skipped_with_a_note)
{
	struct glb g;
	glb_init(&g);
	int ap = glb_acc(&g, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	json_t *prims = json_pack("[{s:{s:i}, s:i}, {s:{s:i}, s:i}, {s:{s:i}, s:i}]", "attributes",
				  "POSITION", ap, "mode", 4, "attributes", "POSITION", ap, "mode", 1,
				  "attributes", "POSITION", ap, "mode", 0);
	json_array_append_new(json_object_get(g.j, "meshes"), json_pack("{s:o}", "primitives", prims));
	glb_node(&g, json_pack("{s:i}", "mesh", 0), 1);
	const char *path = glb_write(&g, "lines.glb");
	char err[512];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->ntris == 1, "%zu triangles (want the TRIANGLES primitive's 1)", s->ntris);
	LM_CHECK(strstr(s->load_note, "2 primitive(s) skipped") && strstr(s->load_note, "POINTS") &&
			 strstr(s->load_note, "LINES"),
		 "note: '%s'", s->load_note);
	lm_scene_free(s);
}

/* ---- KHR_mesh_quantization ---- */

/* The quad's positions as shorts (x 1000, scaled back by the node),
 * normals as normalised bytes, texture coordinates as normalised unsigned
 * shorts: the same scene as the float quad. */
LM_TEST(geom_quantized_attributes)
{
	struct glb g;
	glb_init(&g);
	int16_t p[4][4];
	int8_t n[4][4];
	uint16_t t[4][2];
	for (int v = 0; v < 4; v++) {
		for (int c = 0; c < 3; c++) {
			p[v][c] = (int16_t)(quad_pos[v][c] * 1000);
			n[v][c] = (int8_t)(up_nrm[v][c] * 127);
		}
		p[v][3] = 0, n[v][3] = 0; /* 4-byte aligned elements, as the spec requires */
		t[v][0] = (uint16_t)(v & 1 ? 65535 : 0), t[v][1] = (uint16_t)(v & 2 ? 65535 : 0);
	}
	int ap = glb_acc(&g, p, sizeof(p), S, "VEC3", 4, 0);
	int an = glb_acc(&g, n, sizeof(n), B, "VEC3", 4, 1);
	int at = glb_acc(&g, t, sizeof(t), US, "VEC2", 4, 1);
	json_t *views = json_object_get(g.j, "bufferViews");
	json_object_set_new(json_array_get(views, 0), "byteStride", json_integer(8));
	json_object_set_new(json_array_get(views, 1), "byteStride", json_integer(4));
	int mesh = glb_mesh(&g, json_pack("{s:i, s:i, s:i}", "POSITION", ap, "NORMAL", an,
					  "TEXCOORD_0", at), -1, 5);
	glb_node(&g, json_pack("{s:i, s:[f, f, f]}", "mesh", mesh, "scale", 0.001, 0.001, 0.001), 1);
	json_object_set_new(g.j, "extensionsUsed", json_pack("[s]", "KHR_mesh_quantization"));
	json_object_set_new(g.j, "extensionsRequired", json_pack("[s]", "KHR_mesh_quantization"));
	const char *path = glb_write(&g, "quantized.glb");
	char err[512];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->ntris == 2 && s->nverts == 4, "%zu triangles, %zu vertices", s->ntris, s->nverts);
	for (size_t v = 0; v < 4; v++) {
		for (int c = 0; c < 3; c++)
			LM_CHECK(fabsf(s->positions[3 * v + c] - quad_pos[v][c]) < 1e-6f &&
					 fabsf(s->normals[3 * v + c] - up_nrm[v][c]) < 1e-6f,
				 "vertex %zu: %g %g %g, normal %g %g %g", v, s->positions[3 * v],
				 s->positions[3 * v + 1], s->positions[3 * v + 2], s->normals[3 * v],
				 s->normals[3 * v + 1], s->normals[3 * v + 2]);
		LM_CHECK(s->uvs[2 * v] == (v & 1 ? 1.0f : 0.0f) && s->uvs[2 * v + 1] == (v & 2 ? 1.0f : 0.0f),
			 "uv %zu: %g %g", v, s->uvs[2 * v], s->uvs[2 * v + 1]);
	}
	LM_CHECK(!s->ignored_extensions[0], "KHR_mesh_quantization reported ignored: %s",
		 s->ignored_extensions);
	lm_scene_free(s);
}

/* ---- extensions ---- */

/* extensionsRequired naming what is not implemented: refused, naming it;
 * only used: loaded, named in the note, the stats and ignored_extensions. */
LM_TEST(geom_extensions_required_and_ignored)
{
	static const int id[4] = { 0, 1, 2, 3 };
	const char *base = quad_file("ext_base.glb", id, 5, NULL, 0);
	char err[4096];
	size_t len;
	char *bytes = lm_read_file(base, &len, err, sizeof(err));
	LM_CHECK(bytes, "%s", err);
	unsigned char *bin;
	uint32_t h[5], c[2];
	memcpy(h, bytes, 20);
	json_t *j = json_loadb(bytes + 20, h[3], 0, NULL);
	memcpy(c, bytes + 20 + h[3], 8);
	bin = (unsigned char *)bytes + 28 + h[3];
	json_object_set_new(j, "extensionsUsed",
			    json_pack("[s, s, s]", "KHR_materials_clearcoat", "KHR_lights_punctual",
				      "EXT_fancy_thing"));
	json_object_set_new(j, "materials", json_pack("[{s:{s:{s:f}}}]", "extensions",
						      "KHR_materials_clearcoat", "clearcoatFactor", 1.0));
	json_object_set_new(json_array_get(json_object_get(json_array_get(json_object_get(j, "meshes"), 0),
							   "primitives"), 0), "material", json_integer(0));
	char used[1024], req[1024];
	snprintf(used, sizeof(used), "%s/ext_used.glb", lm_test_tmpdir());
	snprintf(req, sizeof(req), "%s/ext_required.glb", lm_test_tmpdir());
	const char *paths[2] = { used, req };
	for (int k = 0; k < 2; k++) {
		if (k)
			json_object_set_new(j, "extensionsRequired", json_pack("[s, s]", "KHR_lights_punctual",
									   "KHR_materials_clearcoat"));
		char *text = json_dumps(j, JSON_COMPACT);
		void *out;
		size_t outlen;
		LM_CHECK(gltfw_pack_glb(text, strlen(text), bin, c[0], &out, &outlen) == 0, "pack");
		FILE *f = fopen(paths[k], "wb");
		LM_CHECK(f, "cannot write %s", paths[k]);
		fwrite(out, 1, outlen, f);
		fclose(f);
		free(out);
		free(text);
	}
	json_decref(j);
	free(bytes);
	struct lm_scene *s = lm_scene_load_file(used, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(!strcmp(s->ignored_extensions, "KHR_materials_clearcoat, EXT_fancy_thing"),
		 "ignored: '%s'", s->ignored_extensions);
	LM_CHECK(strstr(s->load_note, "glTF extensions ignored: KHR_materials_clearcoat, EXT_fancy_thing"),
		 "note: '%s'", s->load_note);
	lm_scene_free(s);
	s = lm_scene_load_file(req, err, sizeof(err));
	LM_CHECK(!s && strstr(err, "requires the glTF extension KHR_materials_clearcoat"),
		 "a required unsupported extension: %s", s ? "loaded" : err);
	/* the CLI: one line naming them, and the stats */
	char args[3072], out[4096], stats[1024];
	snprintf(stats, sizeof(stats), "%s/ext_stats.json", lm_test_tmpdir());
	snprintf(args, sizeof(args),
		 "render '%s' --method mrcs --vpls 200 --rows 10 --columns 20 --width 16 --height 16 "
		 "--spp 1 --visibility raytrace --stats '%s' -o '%s.exr'", used, stats, used);
	LM_CHECK(lm_test_run_cli(args, out, sizeof(out)) == 0, "render: %s", out);
	LM_CHECK(strstr(out, "glTF extensions ignored: KHR_materials_clearcoat, EXT_fancy_thing\n"),
		 "no line naming the ignored extensions: %s", out);
	json_t *st = json_load_file(stats, 0, NULL);
	json_t *ig = json_object_get(st, "ignored_extensions");
	LM_CHECK(json_array_size(ig) == 2 &&
			 !strcmp(json_string_value(json_array_get(ig, 0)), "KHR_materials_clearcoat") &&
			 !strcmp(json_string_value(json_array_get(ig, 1)), "EXT_fancy_thing"),
		 "stats ignored_extensions wrong");
	json_decref(st);
	snprintf(args, sizeof(args), "render '%s' --width 16 --height 16 -o '%s.exr'", req, req);
	LM_CHECK(lm_test_run_cli(args, out, sizeof(out)) == 1 &&
			 strstr(out, "requires the glTF extension KHR_materials_clearcoat"),
		 "CLI on the required file: %s", out);
}
