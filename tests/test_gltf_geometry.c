/* test_gltf_geometry.c -- glTF geometry beyond plain TRIANGLES (issue 34):
 * triangle strips and fans, skins, KHR_mesh_quantization, extensions
 * (required and ignored) and cameras.  Each file is built here as a .glb
 * (jansson for the JSON, scenes/gltf_write.c's packer), loaded through
 * lm_scene_load_file and, where the claim is about the image, rendered
 * through the CLI and compared pixel for pixel. */
#include "test.h"
#include "anim.h"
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

/* ---- a tiny .glb builder ---- */

struct glb {
	json_t *j;
	unsigned char bin[65536];
	size_t len;
};

static void glb_init(struct glb *g)
{
	memset(g, 0, sizeof(*g));
	g->j = json_pack("{s:{s:s}, s:i, s:[{s:[]}], s:[], s:[], s:[], s:[]}", "asset", "version",
			 "2.0", "scene", 0, "scenes", "nodes", "nodes", "meshes", "accessors",
			 "bufferViews");
}

/* Appends count elements of type ("VEC3"...) and component type ctype
 * (5126 float, 5121 ubyte...) from data; returns the accessor index. */
static int glb_acc(struct glb *g, const void *data, size_t bytes, int ctype, const char *type,
		   size_t count, int normalized)
{
	g->len = (g->len + 3) & ~(size_t)3;
	memcpy(g->bin + g->len, data, bytes);
	json_t *views = json_object_get(g->j, "bufferViews");
	json_array_append_new(views, json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset",
					       (json_int_t)g->len, "byteLength", (json_int_t)bytes));
	g->len += bytes;
	json_t *accs = json_object_get(g->j, "accessors");
	json_t *a = json_pack("{s:i, s:i, s:I, s:s}", "bufferView",
			      (int)json_array_size(views) - 1, "componentType", ctype, "count",
			      (json_int_t)count, "type", type);
	if (normalized)
		json_object_set_new(a, "normalized", json_true());
	json_array_append_new(accs, a);
	return (int)json_array_size(accs) - 1;
}

/* Appends a mesh of one primitive (attributes: an object, stolen;
 * indices -1: none); returns the mesh index. */
static int glb_mesh(struct glb *g, json_t *attributes, int indices, int mode)
{
	json_t *p = json_pack("{s:o, s:i}", "attributes", attributes, "mode", mode);
	if (indices >= 0)
		json_object_set_new(p, "indices", json_integer(indices));
	json_t *meshes = json_object_get(g->j, "meshes");
	json_array_append_new(meshes, json_pack("{s:[o]}", "primitives", p));
	return (int)json_array_size(meshes) - 1;
}

/* Appends a node (stolen), listed in the scene when root; returns its index. */
static int glb_node(struct glb *g, json_t *node, int root)
{
	json_t *nodes = json_object_get(g->j, "nodes");
	json_array_append_new(nodes, node);
	int i = (int)json_array_size(nodes) - 1;
	if (root)
		json_array_append_new(json_object_get(json_array_get(json_object_get(g->j, "scenes"), 0),
						      "nodes"), json_integer(i));
	return i;
}

/* Writes the file to the test's tmpdir as name and frees the builder. */
static const char *glb_write(struct glb *g, const char *name)
{
	static char paths[8][1024];
	static int k;
	char *path = paths[k++ % 8];
	snprintf(path, 1024, "%s/%s", lm_test_tmpdir(), name);
	json_object_set_new(g->j, "buffers", json_pack("[{s:I}]", "byteLength", (json_int_t)g->len));
	if (!json_array_size(json_object_get(g->j, "meshes")))
		json_object_del(g->j, "meshes");
	char *text = json_dumps(g->j, JSON_COMPACT);
	void *out = NULL;
	size_t outlen = 0;
	FILE *f = NULL;
	if (text && gltfw_pack_glb(text, strlen(text), g->bin, g->len, &out, &outlen) == 0 &&
	    (f = fopen(path, "wb"))) {
		fwrite(out, 1, outlen, f);
		fclose(f);
	}
	free(out);
	free(text);
	json_decref(g->j);
	return path;
}

/* The CLI's render of path into an EXR (small, seeded, deterministic);
 * NULL with the CLI's output in err when it fails. */
static struct lm_image *render(const char *path, const char *extra, char *err, size_t errlen)
{
	char exr[1024], args[3072], out[4096];
	snprintf(exr, sizeof(exr), "%s.exr", path);
	snprintf(args, sizeof(args),
		 "render '%s' --method mrcs --vpls 400 --rows 20 --columns 40 --width 32 --height 24 "
		 "--spp 1 --visibility raytrace --quiet %s -o '%s'", path, extra ? extra : "", exr);
	if (lm_test_run_cli(args, out, sizeof(out)) != 0) {
		snprintf(err, errlen, "%s", out);
		return NULL;
	}
	return lm_image_read_exr(exr, err, errlen);
}

/* Whether two images are equal bit for bit. */
static int same_image(const struct lm_image *a, const struct lm_image *b)
{
	return a && b && a->width == b->width && a->height == b->height &&
	       !memcmp(a->rgb, b->rgb, (size_t)a->width * a->height * 3 * sizeof(float));
}

/* Sum |a - b| over sum |a|. */
static double image_rel_diff(const struct lm_image *a, const struct lm_image *b)
{
	double d = 0, s = 0;
	for (size_t i = 0; i < (size_t)a->width * a->height * 3; i++) {
		d += fabs((double)a->rgb[i] - b->rgb[i]);
		s += fabs((double)a->rgb[i]);
	}
	return s > 0 ? d / s : (d > 0 ? 1 : 0);
}

static double image_sum(const struct lm_image *a)
{
	double s = 0;
	for (size_t i = 0; i < (size_t)a->width * a->height * 3; i++)
		s += a->rgb[i];
	return s;
}

#define F 5126
#define UB 5121
#define US 5123
#define B 5120
#define S 5122

/* The quad A B C D in the y = 0 plane facing +Y, in strip order: A B on
 * z = 1, C D on z = -1. */
static const float quad_pos[4][3] = { { -1, 0, 1 }, { 1, 0, 1 }, { -1, 0, -1 }, { 1, 0, -1 } };
static const float up_nrm[4][3] = { { 0, 1, 0 }, { 0, 1, 0 }, { 0, 1, 0 }, { 0, 1, 0 } };

/* A quad file: positions in the order given by perm, mode, indices
 * (NULL: none); a point light above. */
static const char *quad_file(const char *name, const int perm[4], int mode, const uint8_t *ind,
			     int nind)
{
	struct glb g;
	glb_init(&g);
	float p[4][3], n[4][3];
	for (int i = 0; i < 4; i++) {
		memcpy(p[i], quad_pos[perm[i]], sizeof(p[i]));
		memcpy(n[i], up_nrm[i], sizeof(n[i]));
	}
	int ap = glb_acc(&g, p, sizeof(p), F, "VEC3", 4, 0);
	int an = glb_acc(&g, n, sizeof(n), F, "VEC3", 4, 0);
	int ai = ind ? glb_acc(&g, ind, (size_t)nind, UB, "SCALAR", (size_t)nind, 0) : -1;
	int mesh = glb_mesh(&g, json_pack("{s:i, s:i}", "POSITION", ap, "NORMAL", an), ai, mode);
	glb_node(&g, json_pack("{s:i}", "mesh", mesh), 1);
	return glb_write(&g, name);
}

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
