/* gltf_fixture.c -- the tiny .glb builder and the image comparisons the
 * glTF geometry tests share (tests/test_gltf_*.c): see gltf_fixture.h. */
#include "gltf_fixture.h"
#include "test.h"
#include "image.h"
#include "scene.h"
#include "../scenes/gltf_write.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- a tiny .glb builder ---- */

void glb_init(struct glb *g)
{
	memset(g, 0, sizeof(*g));
	g->j = json_pack("{s:{s:s}, s:i, s:[{s:[]}], s:[], s:[], s:[], s:[]}", "asset", "version",
			 "2.0", "scene", 0, "scenes", "nodes", "nodes", "meshes", "accessors",
			 "bufferViews");
}

/* Appends count elements of type ("VEC3"...) and component type ctype
 * (5126 float, 5121 ubyte...) from data; returns the accessor index. */
int glb_acc(struct glb *g, const void *data, size_t bytes, int ctype, const char *type,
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
int glb_mesh(struct glb *g, json_t *attributes, int indices, int mode)
{
	json_t *p = json_pack("{s:o, s:i}", "attributes", attributes, "mode", mode);
	if (indices >= 0)
		json_object_set_new(p, "indices", json_integer(indices));
	json_t *meshes = json_object_get(g->j, "meshes");
	json_array_append_new(meshes, json_pack("{s:[o]}", "primitives", p));
	return (int)json_array_size(meshes) - 1;
}

/* Appends a node (stolen), listed in the scene when root; returns its index. */
int glb_node(struct glb *g, json_t *node, int root)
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
const char *glb_write(struct glb *g, const char *name)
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
struct lm_image *render(const char *path, const char *extra, char *err, size_t errlen)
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
int same_image(const struct lm_image *a, const struct lm_image *b)
{
	return a && b && a->width == b->width && a->height == b->height &&
	       !memcmp(a->rgb, b->rgb, (size_t)a->width * a->height * 3 * sizeof(float));
}

/* Sum |a - b| over sum |a|. */
double image_rel_diff(const struct lm_image *a, const struct lm_image *b)
{
	double d = 0, s = 0;
	for (size_t i = 0; i < (size_t)a->width * a->height * 3; i++) {
		d += fabs((double)a->rgb[i] - b->rgb[i]);
		s += fabs((double)a->rgb[i]);
	}
	return s > 0 ? d / s : (d > 0 ? 1 : 0);
}

double image_sum(const struct lm_image *a)
{
	double s = 0;
	for (size_t i = 0; i < (size_t)a->width * a->height * 3; i++)
		s += a->rgb[i];
	return s;
}


/* The quad A B C D in the y = 0 plane facing +Y, in strip order: A B on
 * z = 1, C D on z = -1. */
const float quad_pos[4][3] = { { -1, 0, 1 }, { 1, 0, 1 }, { -1, 0, -1 }, { 1, 0, -1 } };
const float up_nrm[4][3] = { { 0, 1, 0 }, { 0, 1, 0 }, { 0, 1, 0 }, { 0, 1, 0 } };

/* A quad file: positions in the order given by perm, mode, indices
 * (NULL: none); a point light above. */
const char *quad_file(const char *name, const int perm[4], int mode, const uint8_t *ind,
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

/* A 1x1 PNG of the tangent-space normal (0.48, 0, 0.88): tilted towards
 * +tangent by about 29 degrees. */
#define TILT_PNG "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAIAAACQd1PeAAAADElEQVR4nGPY2/AeAAQqAi3lfHcqAAAAAElFTkSuQmCC"

/* mapped (turned_quad_mapped): 1 the quad gets uvs (u along -z, so that
 * the turn about X turns the tangent) and the tilting normal map
 * (tangents generated), 2 also TANGENT (0, 0, -1, 1). */
void map_quad(struct glb *g, json_t *att, int mapped)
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


/* g started with the up-facing quad's positions, normals and 6 indices
 * (accessor *ai); its attributes object, for the caller's primitive. */
json_t *indexed_quad(struct glb *g, int *ai)
{
	glb_init(g);
	int ap = glb_acc(g, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	int an = glb_acc(g, up_nrm, sizeof(up_nrm), F, "VEC3", 4, 0);
	static const uint8_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	*ai = glb_acc(g, ind, 6, UB, "SCALAR", 6, 0);
	return json_pack("{s:i, s:i}", "POSITION", ap, "NORMAL", an);
}


/* Tangents of a frame agree with the node-turned quad's within tol (and
 * so does the normal map's shading normal at three points). */
int same_tangents(const struct lm_scene *a, const struct lm_scene *b, float tol, char *why,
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
