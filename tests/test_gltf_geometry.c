/* test_gltf_geometry.c -- glTF geometry beyond plain TRIANGLES (issue 34):
 * triangle strips and fans, skins, KHR_mesh_quantization, extensions
 * (required and ignored) and cameras.  Each file is built here as a .glb
 * (jansson for the JSON, scenes/gltf_write.c's packer), loaded through
 * lm_scene_load_file and, where the claim is about the image, rendered
 * through the CLI and compared pixel for pixel. */
#include "test.h"
#include "daemon_client.h"
#include "anim.h"
#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "scene.h"
#include "util.h"
#include "../scenes/gltf_write.h"

#include <jansson.h>
#include <meshoptimizer.h>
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

/* ---- skins ---- */

/* The quad (with normals) as node 0, turned by theta about X: as a node
 * rotation (skinned 0), or skinned to joint node 1 carrying that rotation
 * (inverse bind matrix identity, every vertex weight 1 on it, given in
 * WEIGHTS_0 or, split 0.5 + 0.5 over two copies of the joint in
 * WEIGHTS_0 and WEIGHTS_1, when split).  anim: the joint (or node) turns
 * from 0 at t = 0 to theta at t = 1 instead. */
/* A 1x1 PNG of the tangent-space normal (0.48, 0, 0.88): tilted towards
 * +tangent by about 29 degrees. */
#define TILT_PNG "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAIAAACQd1PeAAAADElEQVR4nGPY2/AeAAQqAi3lfHcqAAAAAElFTkSuQmCC"

/* mapped (turned_quad_mapped): 1 the quad gets uvs (u along -z, so that
 * the turn about X turns the tangent) and the tilting normal map
 * (tangents generated), 2 also TANGENT (0, 0, -1, 1). */
static void map_quad(struct glb *g, json_t *att, int mapped)
{
	static const float uv[4][2] = { { 0, 0 }, { 0, 1 }, { 1, 0 }, { 1, 1 } };
	static const float tg[4][4] = { { 0, 0, -1, 1 }, { 0, 0, -1, 1 }, { 0, 0, -1, 1 }, { 0, 0, -1, 1 } };
	json_object_set_new(att, "TEXCOORD_0", json_integer(glb_acc(g, uv, sizeof(uv), F, "VEC2", 4, 0)));
	if (mapped == 2)
		json_object_set_new(att, "TANGENT", json_integer(glb_acc(g, tg, sizeof(tg), F, "VEC4", 4, 0)));
	json_object_set_new(g->j, "images", json_pack("[{s:s}]", "uri", "data:image/png;base64," TILT_PNG));
	json_object_set_new(g->j, "textures", json_pack("[{s:i}]", "source", 0));
	json_object_set_new(g->j, "materials", json_pack("[{s:{s:i}}]", "normalTexture", "index", 0));
}

static const char *turned_quad_mapped(const char *name, int skinned, int split, int anim,
				      float theta, int mapped);

/* g started with the up-facing quad's positions, normals and 6 indices
 * (accessor *ai); its attributes object, for the caller's primitive. */
static json_t *indexed_quad(struct glb *g, int *ai)
{
	glb_init(g);
	int ap = glb_acc(g, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	int an = glb_acc(g, up_nrm, sizeof(up_nrm), F, "VEC3", 4, 0);
	static const uint8_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	*ai = glb_acc(g, ind, 6, UB, "SCALAR", 6, 0);
	return json_pack("{s:i, s:i}", "POSITION", ap, "NORMAL", an);
}

static const char *turned_quad(const char *name, int skinned, int split, int anim, float theta)
{
	return turned_quad_mapped(name, skinned, split, anim, theta, 0);
}

static const char *turned_quad_mapped(const char *name, int skinned, int split, int anim,
				      float theta, int mapped)
{
	struct glb g;
	int ai;
	json_t *att = indexed_quad(&g, &ai);
	if (skinned) {
		uint8_t j0[4][4] = { { 0 } }, j1[4][4];
		float w0[4][4] = { { 0 } }, w1[4][4] = { { 0 } };
		for (int v = 0; v < 4; v++) {
			w0[v][0] = split ? 0.5f : 1.0f;
			w1[v][0] = split ? 0.5f : 0.0f;
			j1[v][0] = 1, j1[v][1] = j1[v][2] = j1[v][3] = 0;
		}
		json_object_set_new(att, "JOINTS_0", json_integer(glb_acc(&g, j0, sizeof(j0), UB, "VEC4", 4, 0)));
		json_object_set_new(att, "WEIGHTS_0", json_integer(glb_acc(&g, w0, sizeof(w0), F, "VEC4", 4, 0)));
		if (split) {
			json_object_set_new(att, "JOINTS_1", json_integer(glb_acc(&g, j1, sizeof(j1), UB, "VEC4", 4, 0)));
			json_object_set_new(att, "WEIGHTS_1", json_integer(glb_acc(&g, w1, sizeof(w1), F, "VEC4", 4, 0)));
		}
	}
	if (mapped)
		map_quad(&g, att, mapped);
	int mesh = glb_mesh(&g, att, ai, 4);
	if (mapped)
		json_object_set_new(json_array_get(json_object_get(json_array_get(json_object_get(g.j,
			"meshes"), (size_t)mesh), "primitives"), 0), "material", json_integer(0));
	float q[4] = { sinf(theta / 2), 0, 0, cosf(theta / 2) };
	json_t *rot = json_pack("[f, f, f, f]", q[0], q[1], q[2], q[3]);
	json_t *node = json_pack("{s:i}", "mesh", mesh);
	if (!skinned && !anim)
		json_object_set_new(node, "rotation", json_incref(rot));
	if (skinned) {
		json_object_set_new(node, "skin", json_integer(0));
		/* the mesh node's own transform is ignored for a skinned mesh */
		json_object_set_new(node, "translation", json_pack("[f, f, f]", 5.0, 0.0, 0.0));
	}
	glb_node(&g, node, 1);
	if (skinned) {
		json_t *joint = json_object();
		if (!anim)
			json_object_set_new(joint, "rotation", json_incref(rot));
		int jn = glb_node(&g, joint, 1);
		json_t *joints = split ? json_pack("[i, i]", jn, jn) : json_pack("[i]", jn);
		json_object_set_new(g.j, "skins", json_pack("[{s:o}]", "joints", joints));
	}
	if (anim) {
		float t[2] = { 0, 1 }, r[2][4] = { { 0, 0, 0, 1 }, { q[0], q[1], q[2], q[3] } };
		int in = glb_acc(&g, t, sizeof(t), F, "SCALAR", 2, 0);
		int out = glb_acc(&g, r, sizeof(r), F, "VEC4", 2, 0);
		json_object_set_new(g.j, "animations",
				    json_pack("[{s:[{s:i, s:{s:i, s:s}}], s:[{s:i, s:i}]}]", "channels",
					      "sampler", 0, "target", "node", skinned ? 1 : 0, "path",
					      "rotation", "samplers", "input", in, "output", out));
		/* min/max on the input accessor, as the spec asks */
		json_t *acc = json_array_get(json_object_get(g.j, "accessors"), (size_t)in);
		json_object_set_new(acc, "min", json_pack("[f]", 0.0));
		json_object_set_new(acc, "max", json_pack("[f]", 1.0));
	}
	json_decref(rot);
	return glb_write(&g, name);
}

/* Positions and normals of two scenes agree within tol. */
static int same_geometry(const struct lm_scene *a, const struct lm_scene *b, float tol, char *why,
			 size_t whylen)
{
	if (a->nverts != b->nverts || a->ntris != b->ntris) {
		snprintf(why, whylen, "%zu/%zu vertices, %zu/%zu triangles", a->nverts, b->nverts,
			 a->ntris, b->ntris);
		return 0;
	}
	for (size_t i = 0; i < a->nverts * 3; i++)
		if (fabsf(a->positions[i] - b->positions[i]) > tol ||
		    fabsf(a->normals[i] - b->normals[i]) > tol) {
			snprintf(why, whylen, "vertex %zu: position %g %g %g vs %g %g %g, normal %g %g %g "
				 "vs %g %g %g", i / 3, a->positions[i / 3 * 3], a->positions[i / 3 * 3 + 1],
				 a->positions[i / 3 * 3 + 2], b->positions[i / 3 * 3],
				 b->positions[i / 3 * 3 + 1], b->positions[i / 3 * 3 + 2],
				 a->normals[i / 3 * 3], a->normals[i / 3 * 3 + 1], a->normals[i / 3 * 3 + 2],
				 b->normals[i / 3 * 3], b->normals[i / 3 * 3 + 1], b->normals[i / 3 * 3 + 2]);
			return 0;
		}
	return 1;
}

/* A skinned quad turned by its joint is the quad turned as a node: the
 * same vertices and normals (the mesh node's own translation ignored, as
 * the spec says), the same image within float rounding; weights split
 * over JOINTS_0 and JOINTS_1 give the same. */
LM_TEST(geom_skinned_quad_shades_like_the_node_turned)
{
	const float theta = 0.6f;
	const char *node = turned_quad("turned_node.glb", 0, 0, 0, theta);
	const char *skin = turned_quad("turned_skin.glb", 1, 0, 0, theta);
	const char *split = turned_quad("turned_split.glb", 1, 1, 0, theta);
	char err[4096], why[512];
	struct lm_scene *a = lm_scene_load_file(node, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_scene *b = lm_scene_load_file(skin, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	struct lm_scene *c = lm_scene_load_file(split, err, sizeof(err));
	LM_CHECK(c, "%s", err);
	LM_CHECK(fabsf(a->normals[1] - cosf(theta)) < 1e-6f && fabsf(a->normals[2] - sinf(theta)) < 1e-6f,
		 "the node-turned quad's normal %g %g %g", a->normals[0], a->normals[1], a->normals[2]);
	LM_CHECK(same_geometry(a, b, 1e-6f, why, sizeof(why)), "skinned vs node: %s", why);
	LM_CHECK(same_geometry(a, c, 1e-6f, why, sizeof(why)), "split weights vs node: %s", why);
	LM_CHECK(!b->anim && !c->anim, "a still skinned file keeps an animation");
	lm_scene_free(a);
	lm_scene_free(b);
	lm_scene_free(c);
	struct lm_image *ia = render(node, NULL, err, sizeof(err));
	LM_CHECK(ia, "%s", err);
	struct lm_image *ib = render(skin, NULL, err, sizeof(err));
	LM_CHECK(ib, "%s", err);
	double d = image_rel_diff(ia, ib);
	LM_NOTE("skinned vs node-turned quad: relative image difference %.2e", d);
	LM_CHECK(image_sum(ia) > 0 && d < 1e-4, "the skinned quad shades differently: %g", d);
	lm_image_free(ia);
	lm_image_free(ib);
}

/* An animation turning the joint: the still scene is the pose at t = 0
 * (unturned), a frame at t = 1 the node turned by theta; the file loads
 * (it was refused: "skinned animation is not supported"). */
LM_TEST(geom_skinned_animation_poses_every_frame)
{
	const float theta = 0.6f;
	const char *anim = turned_quad("skin_anim.glb", 1, 0, 1, theta);
	const char *node = turned_quad("skin_anim_node.glb", 0, 0, 0, theta);
	const char *flat = turned_quad("skin_anim_flat.glb", 0, 0, 0, 0);
	char err[4096], why[512];
	struct lm_scene *s = lm_scene_load_file(anim, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_scene *a = lm_scene_load_file(node, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_scene *z = lm_scene_load_file(flat, err, sizeof(err));
	LM_CHECK(z, "%s", err);
	LM_CHECK(s->anim && s->anim->nmeshes == 1 && s->anim->meshes[0].njoints == 1,
		 "no skinned mesh in the animation");
	LM_CHECK(same_geometry(s, z, 1e-6f, why, sizeof(why)), "still scene vs t = 0: %s", why);
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(s->anim, s, 1.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	LM_CHECK(same_geometry(&f.scene, a, 1e-5f, why, sizeof(why)), "frame at t = 1: %s", why);
	LM_CHECK(lm_anim_pose(s->anim, s, 0.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	LM_CHECK(fabsf(f.scene.normals[1] - cosf(theta / 2)) < 1e-5f &&
			 fabsf(f.scene.normals[2] - sinf(theta / 2)) < 1e-5f,
		 "normal at t = 0.5: %g %g %g, want 0 %g %g", f.scene.normals[0], f.scene.normals[1],
		 f.scene.normals[2], cosf(theta / 2), sinf(theta / 2));
	lm_anim_frame_release(&f);
	lm_scene_free(s);
	lm_scene_free(a);
	lm_scene_free(z);
}

/* Tangents of a frame agree with the node-turned quad's within tol (and
 * so does the normal map's shading normal at three points). */
static int same_tangents(const struct lm_scene *a, const struct lm_scene *b, float tol, char *why,
			 size_t whylen)
{
	if (!a->tangents || !b->tangents || a->nverts != b->nverts) {
		snprintf(why, whylen, "tangents %p / %p", (void *)a->tangents, (void *)b->tangents);
		return 0;
	}
	for (size_t i = 0; i < a->nverts * 4; i++)
		if (!(fabsf(a->tangents[i] - b->tangents[i]) <= tol)) {
			const float *x = a->tangents + i / 4 * 4, *y = b->tangents + i / 4 * 4;
			snprintf(why, whylen, "vertex %zu: tangent %g %g %g %g vs %g %g %g %g", i / 4, x[0],
				 x[1], x[2], x[3], y[0], y[1], y[2], y[3]);
			return 0;
		}
	static const float bc[3][2] = { { 0.2f, 0.3f }, { 0.6f, 0.1f }, { 0.1f, 0.8f } };
	for (int k = 0; k < 3; k++) {
		float na[3], nb[3];
		lm_scene_normal(a, 0, bc[k][0], bc[k][1], na);
		lm_scene_normal(b, 0, bc[k][0], bc[k][1], nb);
		lm_scene_normal_map(a, 0, bc[k][0], bc[k][1], na);
		lm_scene_normal_map(b, 0, bc[k][0], bc[k][1], nb);
		for (int c = 0; c < 3; c++)
			if (!(fabsf(na[c] - nb[c]) <= tol)) {
				snprintf(why, whylen, "shading normal %g %g %g vs %g %g %g", na[0], na[1],
					 na[2], nb[0], nb[1], nb[2]);
				return 0;
			}
	}
	return 1;
}

/* A normal-mapped skinned quad turned by its joint, in a still file and
 * in an animation's frame at t = 1, has the tangents (and the mapped
 * shading normal) of the same quad turned as a node: generated from the
 * uvs (mapped 1) and from TANGENT (2).  Before, a frame kept the rest
 * tangents and a still skinned TANGENT stayed unturned. */
LM_TEST(geom_skinned_tangents_follow_the_joint)
{
	const float theta = 0.6f;
	char err[4096], why[512];
	for (int mapped = 1; mapped <= 2; mapped++) {
		const char *node = turned_quad_mapped("tan_node.glb", 0, 0, 0, theta, mapped);
		const char *still = turned_quad_mapped("tan_skin.glb", 1, 0, 0, theta, mapped);
		const char *anim = turned_quad_mapped("tan_anim.glb", 1, 0, 1, theta, mapped);
		const char *nanim = turned_quad_mapped("tan_nanim.glb", 0, 0, 1, theta, mapped);
		struct lm_scene *a = lm_scene_load_file(node, err, sizeof(err));
		LM_CHECK(a, "%s", err);
		struct lm_scene *b = lm_scene_load_file(still, err, sizeof(err));
		LM_CHECK(b, "%s", err);
		struct lm_scene *c = lm_scene_load_file(anim, err, sizeof(err));
		LM_CHECK(c && c->anim, "%s", c ? "no animation" : err);
		struct lm_scene *d = lm_scene_load_file(nanim, err, sizeof(err));
		LM_CHECK(d && d->anim, "%s", d ? "no animation" : err);
		LM_CHECK(a->tangents && fabsf(a->tangents[1] - sinf(theta)) < 1e-5f &&
				 fabsf(a->tangents[2] + cosf(theta)) < 1e-5f, "node quad's tangent %g %g %g",
			 a->tangents ? a->tangents[0] : 0, a->tangents ? a->tangents[1] : 0,
			 a->tangents ? a->tangents[2] : 0);
		LM_CHECK(same_tangents(a, b, 1e-5f, why, sizeof(why)), "mapped %d: still skin vs node: %s",
			 mapped, why);
		struct lm_anim_frame f = { 0 }, g = { 0 };
		LM_CHECK(lm_anim_pose(c->anim, c, 1.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&f.scene, a, 1e-5f, why, sizeof(why)),
			 "mapped %d: skin frame at t = 1 vs node: %s", mapped, why);
		LM_CHECK(lm_anim_pose(d->anim, d, 1.0f, &g, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&g.scene, a, 1e-5f, why, sizeof(why)),
			 "mapped %d: node frame at t = 1 vs node: %s", mapped, why);
		LM_CHECK(lm_anim_pose(c->anim, c, 0.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(fabsf(f.scene.tangents[2] + 1) < 1e-6f && fabsf(f.scene.tangents[1]) < 1e-6f,
			 "frame at t = 0: tangent %g %g %g", f.scene.tangents[0], f.scene.tangents[1],
			 f.scene.tangents[2]);
		LM_NOTE("mapped %d: skinned and node-animated frames' tangents match the node-turned "
			"quad's within 1e-5", mapped);
		lm_anim_frame_release(&f);
		lm_anim_frame_release(&g);
		lm_scene_free(a);
		lm_scene_free(b);
		lm_scene_free(c);
		lm_scene_free(d);
	}
}

/* ---- morph targets' TANGENT deltas ---- */

/* The normal-mapped quad (normal +Y, the tilting map of map_quad) with
 * TANGENT base; with delta >= 0 also one morph target whose POSITION and
 * NORMAL deltas are zero and whose TANGENT delta is (-1, 0, -1), which
 * turns the tangent (1, 0, 0) by 90 degrees about the normal to
 * (0, 0, -1): delta 0 float VEC3, 1 normalised signed byte VEC3
 * (KHR_mesh_quantization), and malformed: 2 float VEC4, 3 three
 * elements for four vertices, 4 unsigned byte, not normalised (5: the
 * TANGENT delta float, the NORMAL delta unsigned byte).  weight:
 * the mesh's weights; how & 1 (anim): a weights channel from 0 at t = 0
 * to 1 at t = 1 instead; how & 2: skinned to one joint node that holds
 * still (the skinned run poses the morph, anim.c's pose_skin). */
static void skin_to_still_joint(struct glb *g, json_t *att, json_t *node)
{
	static const uint8_t j[4][4] = { { 0 } };
	static const float w[4][4] = { { 1, 0, 0, 0 }, { 1, 0, 0, 0 }, { 1, 0, 0, 0 }, { 1, 0, 0, 0 } };
	json_object_set_new(att, "JOINTS_0", json_integer(glb_acc(g, j, sizeof(j), UB, "VEC4", 4, 0)));
	json_object_set_new(att, "WEIGHTS_0", json_integer(glb_acc(g, w, sizeof(w), F, "VEC4", 4, 0)));
	json_object_set_new(node, "skin", json_integer(0));
}

static const char *morph_tangent_quad(const char *name, const float base[4], int delta,
				      float weight, int how)
{
	int anim = how & 1;
	json_t *node = json_object();
	struct glb g;
	int ai;
	json_t *att = indexed_quad(&g, &ai);
	map_quad(&g, att, 1);
	float tg[4][4], zero[4][3] = { { 0 } }, dt[4][4];
	int8_t db[4][4];
	uint8_t du[4][4];
	for (int v = 0; v < 4; v++) {
		memcpy(tg[v], base, sizeof(tg[v]));
		dt[v][0] = dt[v][2] = -1, dt[v][1] = dt[v][3] = 0;
		db[v][0] = db[v][2] = -127, db[v][1] = db[v][3] = 0;
		du[v][0] = du[v][2] = 1, du[v][1] = du[v][3] = 0;
	}
	json_object_set_new(att, "TANGENT", json_integer(glb_acc(&g, tg, sizeof(tg), F, "VEC4", 4, 0)));
	if (how & 2)
		skin_to_still_joint(&g, att, node);
	int mesh = glb_mesh(&g, att, ai, 4);
	json_t *jm = json_array_get(json_object_get(g.j, "meshes"), (size_t)mesh);
	json_t *prim = json_array_get(json_object_get(jm, "primitives"), 0);
	json_object_set_new(prim, "material", json_integer(0));
	if (delta >= 0) {
		/* VEC3 packed tightly (3 floats, or 3 bytes padded to 4: byteStride) */
		float d3[4][3];
		for (int v = 0; v < 4; v++)
			memcpy(d3[v], dt[v], sizeof(d3[v]));
		int az = glb_acc(&g, zero, sizeof(zero), F, "VEC3", 4, 0);
		int at = delta == 0   ? glb_acc(&g, d3, sizeof(d3), F, "VEC3", 4, 0)
			 : delta == 1 ? glb_acc(&g, db, sizeof(db), 5120, "VEC3", 4, 1)
			 : delta == 2 ? glb_acc(&g, dt, sizeof(dt), F, "VEC4", 4, 0)
			 : delta == 3 ? glb_acc(&g, d3, sizeof(d3), F, "VEC3", 3, 0)
			 : delta == 4 ? glb_acc(&g, du, sizeof(du), UB, "VEC3", 4, 0)
				      : glb_acc(&g, d3, sizeof(d3), F, "VEC3", 4, 0);
		int an0 = delta == 5 ? glb_acc(&g, du, sizeof(du), UB, "VEC3", 4, 0) : az;
		json_t *views = json_object_get(g.j, "bufferViews");
		if (delta == 1 || delta >= 4) /* 4-byte aligned elements of 3 bytes */
			json_object_set_new(json_array_get(views, json_array_size(views) - 1),
					    "byteStride", json_integer(4));
		json_object_set_new(prim, "targets", json_pack("[{s:i, s:i, s:i}]", "POSITION", az,
							       "NORMAL", an0, "TANGENT", at));
		if (!anim)
			json_object_set_new(jm, "weights", json_pack("[f]", (double)weight));
	}
	json_object_set_new(node, "mesh", json_integer(mesh));
	glb_node(&g, node, 1);
	if (how & 2)
		json_object_set_new(g.j, "skins", json_pack("[{s:[i]}]", "joints",
							    glb_node(&g, json_object(), 1)));
	if (anim) {
		float t[2] = { 0, 1 }, w[2] = { 0, 1 };
		int in = glb_acc(&g, t, sizeof(t), F, "SCALAR", 2, 0);
		int out = glb_acc(&g, w, sizeof(w), F, "SCALAR", 2, 0);
		json_object_set_new(g.j, "animations",
				    json_pack("[{s:[{s:i, s:{s:i, s:s}}], s:[{s:i, s:i}]}]", "channels",
					      "sampler", 0, "target", "node", 0, "path", "weights",
					      "samplers", "input", in, "output", out));
		json_t *acc = json_array_get(json_object_get(g.j, "accessors"), (size_t)in);
		json_object_set_new(acc, "min", json_pack("[f]", 0.0));
		json_object_set_new(acc, "max", json_pack("[f]", 1.0));
	}
	return glb_write(&g, name);
}

static const float tan_x[4] = { 1, 0, 0, 1 }, tan_turned[4] = { 0, 0, -1, 1 };

/* A target's TANGENT delta turns the normal-mapped quad's tangent by 90
 * degrees: at weight 1 (float, or KHR_mesh_quantization's normalised
 * bytes) its tangents and mapped shading normals are those of the quad
 * whose TANGENT is the turned one, at weight 0 those of the unturned
 * quad, in a still file and in an animation's frames (t = 0, 1, and 0.5:
 * the normalised half-way tangent, w kept).  Before, the delta was
 * ignored and every weight shaded as the unturned quad. */
LM_TEST(geom_morph_tangent_delta_turns_the_tangent)
{
	char err[4096], why[512];
	struct lm_scene *r0 = lm_scene_load_file(morph_tangent_quad("mt_r0.glb", tan_x, -1, 0, 0),
						 err, sizeof(err));
	LM_CHECK(r0, "%s", err);
	struct lm_scene *r1 =
		lm_scene_load_file(morph_tangent_quad("mt_r1.glb", tan_turned, -1, 0, 0), err, sizeof(err));
	LM_CHECK(r1, "%s", err);
	LM_CHECK(!same_tangents(r0, r1, 1e-3f, why, sizeof(why)),
		 "the turned and unturned quads shade alike: the test would show nothing");
	static const struct { int delta; float weight; int turned, skin; } still[] = {
		{ 0, 1, 1, 0 }, { 1, 1, 1, 0 }, { 0, 0, 0, 0 }, { 1, 0, 0, 0 }, { 0, 1, 1, 2 },
	};
	for (size_t i = 0; i < sizeof(still) / sizeof(still[0]); i++) {
		struct lm_scene *s = lm_scene_load_file(
			morph_tangent_quad("mt_still.glb", tan_x, still[i].delta, still[i].weight,
					   still[i].skin), err, sizeof(err));
		LM_CHECK(s, "%s", err);
		LM_CHECK(same_tangents(s, still[i].turned ? r1 : r0, 1e-5f, why, sizeof(why)),
			 "still%s, %s delta, weight %g vs the %s quad: %s", still[i].skin ? " skinned" : "",
			 still[i].delta ? "quantized" : "float", (double)still[i].weight,
			 still[i].turned ? "turned" : "unturned", why);
		lm_scene_free(s);
	}
	for (int how = 1; how <= 3; how += 2) { /* animated weights; then skinned too */
		struct lm_scene *a = lm_scene_load_file(
			morph_tangent_quad("mt_anim.glb", tan_x, 0, 0, how), err, sizeof(err));
		LM_CHECK(a && a->anim, "%s", a ? "no animation" : err);
		LM_CHECK(same_tangents(a, r0, 1e-5f, why, sizeof(why)), "how %d: still: %s", how, why);
		struct lm_anim_frame f = { 0 };
		LM_CHECK(lm_anim_pose(a->anim, a, 1.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&f.scene, r1, 1e-5f, why, sizeof(why)), "how %d: frame at t = 1: "
			 "%s", how, why);
		LM_CHECK(lm_anim_pose(a->anim, a, 0.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&f.scene, r0, 1e-5f, why, sizeof(why)), "how %d: frame at t = 0: "
			 "%s", how, why);
		LM_CHECK(lm_anim_pose(a->anim, a, 0.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		for (size_t v = 0; v < f.scene.nverts; v++) {
			const float *t = f.scene.tangents + 4 * v;
			LM_CHECK(fabsf(t[0] - (float)M_SQRT1_2) < 1e-5f && fabsf(t[1]) < 1e-5f &&
					 fabsf(t[2] + (float)M_SQRT1_2) < 1e-5f && t[3] == 1.0f,
				 "how %d: frame at t = 0.5: vertex %zu tangent %g %g %g %g (want 0.7071 0 "
				 "-0.7071 1)", how, v, t[0], t[1], t[2], t[3]);
		}
		lm_anim_frame_release(&f);
		lm_scene_free(a);
	}
	LM_NOTE("TANGENT deltas: weight 1 shades as the turned quad, 0 as the unturned, within 1e-5 "
		"(still, animated, skinned)");
	lm_scene_free(r0);
	lm_scene_free(r1);
}

/* What the daemon counts for a scene against --memory-budget
 * (lm_scene_bytes) includes its animation: the rest vertices and the
 * morph deltas of an animated, skinned, morphing quad, its skin's
 * influences, and its channels' keys. */
LM_TEST(geom_scene_bytes_count_the_animation)
{
	char err[4096];
	struct lm_scene *a = lm_scene_load_file(morph_tangent_quad("mt_bytes.glb", tan_x, 0, 0, 3),
						err, sizeof(err));
	LM_CHECK(a && a->anim && a->anim->nmeshes == 1, "%s", a ? "no animated mesh" : err);
	const struct lm_anim_mesh *m = &a->anim->meshes[0];
	LM_CHECK(m->ntargets >= 1 && m->dpos && m->dtan && m->vjoint, "targets %d, deltas %p %p, "
		 "skin %p", m->ntargets, (void *)m->dpos, (void *)m->dtan, (void *)m->vjoint);
	size_t with = lm_scene_bytes(a);
	struct lm_anim *anim = a->anim;
	a->anim = NULL;
	size_t without = lm_scene_bytes(a);
	a->anim = anim;
	size_t keys = 0;
	for (size_t i = 0; i < anim->nchannels; i++)
		keys += anim->channels[i].s.nkeys * (1 + (size_t)anim->channels[i].s.ncomp);
	size_t least = sizeof(float) * (m->vcount * (3 + 3 + 4 + (size_t)m->ntargets * 6) + keys) +
		       m->vcount * LM_ANIM_INFLUENCES * 8;
	LM_NOTE("animated quad: %zu bytes counted, %zu without its animation (%zu at least for "
		"%zu vertices, %d targets, %zu channels)", with, without, least, m->vcount,
		m->ntargets, anim->nchannels);
	LM_CHECK(with >= without + least, "the animation counts %zu bytes, under the %zu it holds",
		 with - without, least);
	lm_scene_free(a);
}
/* A TANGENT delta accessor of the wrong type, count or component type is
 * refused naming the target and TANGENT, as a bad NORMAL delta is (a
 * NORMAL delta of unsigned bytes too). */
LM_TEST(geom_morph_tangent_delta_refused)
{
	static const struct { int delta; const char *want; } cases[] = {
		{ 2, "has 4 components, not 3" },
		{ 3, "TANGENT has 3 elements, the primitive 4 vertices" },
		{ 4, "has component type 5121 (a TANGENT delta must be float, or normalised byte or "
		     "short with KHR_mesh_quantization)" },
		{ 5, "has component type 5121 (a NORMAL delta must be float, or normalised byte or "
		     "short with KHR_mesh_quantization)" },
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		char err[4096] = "";
		struct lm_scene *s = lm_scene_load_file(
			morph_tangent_quad("mt_bad.glb", tan_x, cases[i].delta, 1, 0), err, sizeof(err));
		LM_CHECK(!s, "case %zu loaded", i);
		const char *attr = cases[i].delta == 5 ? "NORMAL" : "TANGENT";
		char head[128];
		snprintf(head, sizeof(head), "mesh \"\" primitive 0 morph target 0: %s", attr);
		LM_CHECK(strstr(err, head) && strstr(err, cases[i].want),
			 "case %zu: '%s' (want '%s' and '%s')", i, err, head, cases[i].want);
	}
}

/* Two joints, one translated by (0, 2, 0), weights 0.25 / 0.75 on them
 * (as normalised unsigned bytes 64 / 192): every vertex rises 1.5. */
LM_TEST(geom_skin_blends_joints_linearly)
{
	struct glb g;
	glb_init(&g);
	int ap = glb_acc(&g, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	uint8_t j[4][4], w[4][4];
	for (int v = 0; v < 4; v++) {
		j[v][0] = 0, j[v][1] = 1, j[v][2] = j[v][3] = 0;
		w[v][0] = 85, w[v][1] = 255 - 85, w[v][2] = w[v][3] = 0;
	}
	int aj = glb_acc(&g, j, sizeof(j), UB, "VEC4", 4, 0);
	int aw = glb_acc(&g, w, sizeof(w), UB, "VEC4", 4, 1);
	static const uint8_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	int ai = glb_acc(&g, ind, 6, UB, "SCALAR", 6, 0);
	int mesh = glb_mesh(&g, json_pack("{s:i, s:i, s:i}", "POSITION", ap, "JOINTS_0", aj,
					  "WEIGHTS_0", aw), ai, 4);
	glb_node(&g, json_pack("{s:i, s:i}", "mesh", mesh, "skin", 0), 1);
	int j0 = glb_node(&g, json_object(), 1);
	int j1 = glb_node(&g, json_pack("{s:[f, f, f]}", "translation", 0.0, 2.0, 0.0), 1);
	json_object_set_new(g.j, "skins", json_pack("[{s:[i, i]}]", "joints", j0, j1));
	const char *path = glb_write(&g, "skin_blend.glb");
	char err[512];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	float want = 2.0f * (255 - 85) / 255.0f;
	for (size_t v = 0; v < s->nverts; v++)
		LM_CHECK(fabsf(s->positions[3 * v + 1] - want) < 1e-5f, "vertex %zu at y %g, want %g", v,
			 s->positions[3 * v + 1], want);
	lm_scene_free(s);
}

/* The assimp model that rendered before animations were read, refused
 * since ("node 2 is a joint of skin 0"), loads and renders again. */
LM_TEST(geom_simple_skin_renders)
{
	const char *path = "/usr/share/assimp/models/glTF2/simple_skin/simple_skin.gltf";
	char err[4096];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->anim && s->anim->nmeshes >= 1 && s->anim->meshes[0].njoints == 2,
		 "simple_skin: no skinned mesh of 2 joints");
	/* the animation bends the upper joint: a later frame moves vertices */
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(s->anim, s, 1.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	double moved = 0;
	for (size_t i = 0; i < s->nverts * 3; i++)
		moved = fmax(moved, fabs(f.scene.positions[i] - s->positions[i]));
	LM_CHECK(moved > 0.05, "frame at t = 1.5 moves no vertex by more than %g", moved);
	lm_anim_frame_release(&f);
	lm_scene_free(s);
	struct lm_image *img = render(path, NULL, err, sizeof(err));
	LM_CHECK(img && image_sum(img) > 0, "simple_skin does not render: %s", err);
	lm_image_free(img);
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

/* ---- KHR_draco_mesh_compression ---- */

/* The quad A B C D, (A B C)(B D C), compressed by Debian's draco_encoder
 * (lossless positions: -qp 0) into a .glb whose accessors have no
 * bufferView, as the extension writes them: the same triangles (as sets
 * of corners: Draco may renumber the points) and the same image as the
 * uncompressed file.  The real Draco model of assimp-testmodels loads
 * with as many triangles as its accessors say. */
LM_TEST(geom_draco_quad_equals_the_plain_quad)
{
	char ply[1024], drc[1024], cmd[3072], err[4096];
	snprintf(ply, sizeof(ply), "%s/quad.ply", lm_test_tmpdir());
	snprintf(drc, sizeof(drc), "%s/quad.drc", lm_test_tmpdir());
	FILE *f = fopen(ply, "w");
	LM_CHECK(f, "cannot write %s", ply);
	fprintf(f, "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
		   "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
		   "end_header\n");
	for (int v = 0; v < 4; v++)
		fprintf(f, "%g %g %g\n", quad_pos[v][0], quad_pos[v][1], quad_pos[v][2]);
	fprintf(f, "3 0 1 2\n3 1 3 2\n");
	fclose(f);
	snprintf(cmd, sizeof(cmd), "draco_encoder -i '%s' -o '%s' -qp 0 > /dev/null 2>&1", ply, drc);
	LM_CHECK(system(cmd) == 0, "draco_encoder failed (package draco): %s", cmd);
	size_t dlen;
	char *d = lm_read_file(drc, &dlen, err, sizeof(err));
	LM_CHECK(d && dlen > 0, "%s", err);

	struct glb g;
	glb_init(&g);
	memcpy(g.bin, d, dlen);
	g.len = dlen;
	free(d);
	json_array_append_new(json_object_get(g.j, "bufferViews"),
			      json_pack("{s:i, s:i, s:I}", "buffer", 0, "byteOffset", 0, "byteLength",
					(json_int_t)dlen));
	json_t *accs = json_object_get(g.j, "accessors");
	json_array_append_new(accs, json_pack("{s:i, s:i, s:s, s:[f, f, f], s:[f, f, f]}",
					      "componentType", F, "count", 4, "type", "VEC3", "min",
					      -1.0, 0.0, -1.0, "max", 1.0, 0.0, 1.0));
	json_array_append_new(accs, json_pack("{s:i, s:i, s:s}", "componentType", US, "count", 6,
					      "type", "SCALAR"));
	json_array_append_new(json_object_get(g.j, "meshes"),
			      json_pack("{s:[{s:{s:i}, s:i, s:i, s:{s:{s:i, s:{s:i}}}}]}", "primitives",
					"attributes", "POSITION", 0, "indices", 1, "mode", 4,
					"extensions", "KHR_draco_mesh_compression", "bufferView", 0,
					"attributes", "POSITION", 0));
	glb_node(&g, json_pack("{s:i}", "mesh", 0), 1);
	json_object_set_new(g.j, "extensionsUsed", json_pack("[s]", "KHR_draco_mesh_compression"));
	json_object_set_new(g.j, "extensionsRequired", json_pack("[s]", "KHR_draco_mesh_compression"));
	const char *path = glb_write(&g, "quad_draco.glb");

	struct glb h;
	glb_init(&h);
	static const uint16_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	int ap = glb_acc(&h, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	int ai = glb_acc(&h, ind, sizeof(ind), US, "SCALAR", 6, 0);
	glb_node(&h, json_pack("{s:i}", "mesh", glb_mesh(&h, json_pack("{s:i}", "POSITION", ap), ai, 4)), 1);
	const char *plain = glb_write(&h, "quad_plain.glb");

	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_scene *p = lm_scene_load_file(plain, err, sizeof(err));
	LM_CHECK(p, "%s", err);
	LM_CHECK(s->ntris == 2 && !s->ignored_extensions[0], "Draco quad: %zu triangles, ignored '%s'",
		 s->ntris, s->ignored_extensions);
	for (uint32_t t = 0; t < 2; t++) {
		float n[3];
		LM_CHECK(fabsf(lm_scene_tri_geometry(s, t, n) - 2) < 1e-6f && n[1] > 0.999f,
			 "Draco triangle %u: normal %g %g %g", t, n[0], n[1], n[2]);
		int found = 0;
		for (uint32_t u = 0; u < 2 && !found; u++) {
			int all = 1;
			for (int c = 0; c < 3; c++) {
				int any = 0;
				for (int e = 0; e < 3; e++)
					any |= !memcmp(s->positions + 3 * s->indices[3 * t + c],
						       p->positions + 3 * p->indices[3 * u + e], 12);
				all &= any;
			}
			found = all;
		}
		LM_CHECK(found, "Draco triangle %u is none of the plain quad's", t);
	}
	lm_scene_free(s);
	lm_scene_free(p);
	struct lm_image *a = render(path, NULL, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_image *b = render(plain, NULL, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	double diff = image_rel_diff(a, b);
	LM_NOTE("Draco quad vs plain quad: relative image difference %.2e", diff);
	LM_CHECK(image_sum(a) > 0 && diff < 1e-4, "the Draco quad renders differently: %g", diff);
	lm_image_free(a);
	lm_image_free(b);

	s = lm_scene_load_file("/usr/share/assimp/models/glTF2/draco/2CylinderEngine.gltf", err,
			       sizeof(err));
	LM_CHECK(s, "the Draco engine: %s", err);
	LM_NOTE("2CylinderEngine (Draco): %zu triangles, %zu vertices", s->ntris, s->nverts);
	LM_CHECK(s->ntris > 100000, "the Draco engine has %zu triangles", s->ntris);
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

/* ---- EXT_meshopt_compression ---- */

/* The quad's positions and indices encoded with libmeshoptimizer
 * (meshopt_encodeVertexBuffer, meshopt_encodeIndexBuffer) into buffer 0,
 * their bufferViews in a fallback buffer without data, as gltfpack
 * writes them: the same triangles as the plain quad, their positions bit
 * for bit (the codec is lossless; it may rotate a triangle's corners),
 * and the same image; a corrupt stream is refused naming the bufferView. */
LM_TEST(geom_meshopt_quad_equals_the_plain_quad)
{
	static const unsigned idx32[6] = { 0, 1, 2, 1, 3, 2 };
	static const uint16_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	char err[4096];
	const char *paths[2];
	for (int corrupt = 0; corrupt < 2; corrupt++) {
		struct glb g;
		glb_init(&g);
		size_t vlen = meshopt_encodeVertexBuffer(g.bin, sizeof(g.bin), quad_pos, 4, 12);
		size_t ioff = (vlen + 3) & ~(size_t)3;
		size_t ilen = meshopt_encodeIndexBuffer(g.bin + ioff, sizeof(g.bin) - ioff, idx32, 6);
		LM_CHECK(vlen > 0 && ilen > 0, "meshopt encoding failed");
		g.len = ioff + ilen;
		if (corrupt)
			memset(g.bin, 0xff, vlen);
		json_t *views = json_object_get(g.j, "bufferViews");
		json_array_append_new(views, json_pack("{s:i, s:i, s:i, s:i, s:{s:{s:i, s:i, s:I, s:i, s:i, s:s}}}",
						       "buffer", 1, "byteOffset", 0, "byteLength", 48,
						       "byteStride", 12, "extensions", "EXT_meshopt_compression",
						       "buffer", 0, "byteOffset", 0, "byteLength",
						       (json_int_t)vlen, "byteStride", 12, "count", 4, "mode",
						       "ATTRIBUTES"));
		json_array_append_new(views, json_pack("{s:i, s:i, s:i, s:{s:{s:i, s:I, s:I, s:i, s:i, s:s}}}",
						       "buffer", 1, "byteOffset", 48, "byteLength", 12,
						       "extensions", "EXT_meshopt_compression", "buffer", 0,
						       "byteOffset", (json_int_t)ioff, "byteLength",
						       (json_int_t)ilen, "byteStride", 2, "count", 6, "mode",
						       "TRIANGLES"));
		json_t *accs = json_object_get(g.j, "accessors");
		json_array_append_new(accs, json_pack("{s:i, s:i, s:i, s:s, s:[f, f, f], s:[f, f, f]}",
						      "bufferView", 0, "componentType", F, "count", 4,
						      "type", "VEC3", "min", -1.0, 0.0, -1.0, "max", 1.0, 0.0,
						      1.0));
		json_array_append_new(accs, json_pack("{s:i, s:i, s:i, s:s}", "bufferView", 1,
						      "componentType", US, "count", 6, "type", "SCALAR"));
		glb_node(&g, json_pack("{s:i}", "mesh", glb_mesh(&g, json_pack("{s:i}", "POSITION", 0), 1, 4)), 1);
		json_object_set_new(g.j, "extensionsUsed", json_pack("[s]", "EXT_meshopt_compression"));
		json_object_set_new(g.j, "extensionsRequired", json_pack("[s]", "EXT_meshopt_compression"));
		/* glb_write adds buffer 0 (the BIN chunk); the fallback is buffer 1 */
		char *text;
		json_object_set_new(g.j, "buffers",
				    json_pack("[{s:I}, {s:i, s:{s:{s:b}}}]", "byteLength", (json_int_t)g.len,
					      "byteLength", 60, "extensions", "EXT_meshopt_compression",
					      "fallback", 1));
		text = json_dumps(g.j, JSON_COMPACT);
		void *out;
		size_t outlen;
		LM_CHECK(gltfw_pack_glb(text, strlen(text), g.bin, g.len, &out, &outlen) == 0, "pack");
		static char pth[2][1024];
		snprintf(pth[corrupt], sizeof(pth[corrupt]), "%s/quad_meshopt%s.glb", lm_test_tmpdir(),
			 corrupt ? "_bad" : "");
		FILE *f = fopen(pth[corrupt], "wb");
		LM_CHECK(f, "cannot write");
		fwrite(out, 1, outlen, f);
		fclose(f);
		free(out);
		free(text);
		json_decref(g.j);
		paths[corrupt] = pth[corrupt];
	}
	struct glb h;
	glb_init(&h);
	int ap = glb_acc(&h, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	int ai = glb_acc(&h, ind, sizeof(ind), US, "SCALAR", 6, 0);
	glb_node(&h, json_pack("{s:i}", "mesh", glb_mesh(&h, json_pack("{s:i}", "POSITION", ap), ai, 4)), 1);
	const char *plain = glb_write(&h, "quad_plain_mo.glb");
	struct lm_scene *s = lm_scene_load_file(paths[0], err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_scene *p = lm_scene_load_file(plain, err, sizeof(err));
	LM_CHECK(p, "%s", err);
	/* the index codec keeps each triangle but may rotate its corners */
	LM_CHECK(s->ntris == p->ntris && !s->ignored_extensions[0], "%zu triangles, ignored '%s'",
		 s->ntris, s->ignored_extensions);
	for (uint32_t t = 0; t < s->ntris; t++) {
		int found = 0;
		for (int r = 0; r < 3 && !found; r++) {
			int all = 1;
			for (int c = 0; c < 3; c++)
				all &= !memcmp(s->positions + 3 * s->indices[3 * t + (c + r) % 3],
					       p->positions + 3 * p->indices[3 * t + c], 12);
			found = all;
		}
		LM_CHECK(found, "meshopt triangle %u is not the plain quad's triangle %u (in any "
			 "rotation of its corners)", t, t);
	}
	lm_scene_free(s);
	lm_scene_free(p);
	struct lm_image *a = render(paths[0], NULL, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_image *b = render(plain, NULL, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	double diff = image_rel_diff(a, b);
	LM_NOTE("meshopt quad vs plain quad: relative image difference %.2e", diff);
	LM_CHECK(diff < 1e-4 && image_sum(a) > 0, "the meshopt quad renders differently: %g", diff);
	lm_image_free(a);
	lm_image_free(b);
	s = lm_scene_load_file(paths[1], err, sizeof(err));
	LM_CHECK(!s && strstr(err, "bufferView 0 (EXT_meshopt_compression): libmeshoptimizer cannot "
				   "decode it"), "a corrupt stream: %s", s ? "loaded" : err);
}
