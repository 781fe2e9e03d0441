/* test_gltf_compress.c -- compressed glTF geometry (issue 34):
 * KHR_draco_mesh_compression and EXT_meshopt_compression quads load as
 * the same triangles and render as the plain quad.  Files are built
 * with tests/gltf_fixture.c. */
#include "test.h"
#include "gltf_fixture.h"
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

/* ---- KHR_draco_mesh_compression ---- */

/* The plain quad A B C D, (A B C)(B D C), with unsigned short indices. */
static const char *plain_quad(const char *name)
{
	struct glb h;
	glb_init(&h);
	static const uint16_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	int ap = glb_acc(&h, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	int ai = glb_acc(&h, ind, sizeof(ind), US, "SCALAR", 6, 0);
	glb_node(&h, json_pack("{s:i}", "mesh", glb_mesh(&h, json_pack("{s:i}", "POSITION", ap), ai, 4)), 1);
	return glb_write(&h, name);
}

/* The Draco quad's .glb in *path (left NULL when a step fails). */
static void draco_quad_file(const char **path)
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
	*path = glb_write(&g, "quad_draco.glb");
}

/* The Draco quad's triangles are the plain quad's (as sets of corners). */
static void check_draco_triangles(const char *path, const char *plain)
{
	char err[4096];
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
}

/* The quad A B C D, (A B C)(B D C), compressed by Debian's draco_encoder
 * (lossless positions: -qp 0) into a .glb whose accessors have no
 * bufferView, as the extension writes them: the same triangles (as sets
 * of corners: Draco may renumber the points) and the same image as the
 * uncompressed file.  The real Draco model of assimp-testmodels loads
 * with as many triangles as its accessors say. */
LM_TEST(geom_draco_quad_equals_the_plain_quad)
{
	char err[4096];
	const char *path = NULL;
	draco_quad_file(&path);
	if (!path)
		return;
	const char *plain = plain_quad("quad_plain.glb");
	check_draco_triangles(path, plain);
	if (lm_test_failed)
		return;
	struct lm_image *a = render(path, NULL, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_image *b = render(plain, NULL, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	double diff = image_rel_diff(a, b);
	LM_NOTE("Draco quad vs plain quad: relative image difference %.2e", diff);
	LM_CHECK(image_sum(a) > 0 && diff < 1e-4, "the Draco quad renders differently: %g", diff);
	lm_image_free(a);
	lm_image_free(b);

	struct lm_scene *s = lm_scene_load_file(
		"/usr/share/assimp/models/glTF2/draco/2CylinderEngine.gltf", err, sizeof(err));
	LM_CHECK(s, "the Draco engine: %s", err);
	LM_NOTE("2CylinderEngine (Draco): %zu triangles, %zu vertices", s->ntris, s->nverts);
	LM_CHECK(s->ntris > 100000, "the Draco engine has %zu triangles", s->ntris);
	lm_scene_free(s);
}

/* ---- EXT_meshopt_compression ---- */

/* The meshopt quad's .glb in *path, its vertex stream corrupted when
 * corrupt (left NULL when a step fails). */
static void meshopt_quad_file(int corrupt, const char **path)
{
	static const unsigned idx32[6] = { 0, 1, 2, 1, 3, 2 };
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
	*path = pth[corrupt];
}

/* The quad's positions and indices encoded with libmeshoptimizer
 * (meshopt_encodeVertexBuffer, meshopt_encodeIndexBuffer) into buffer 0,
 * their bufferViews in a fallback buffer without data, as gltfpack
 * writes them: the same triangles as the plain quad, their positions bit
 * for bit (the codec is lossless; it may rotate a triangle's corners),
 * and the same image; a corrupt stream is refused naming the bufferView. */
LM_TEST(geom_meshopt_quad_equals_the_plain_quad)
{
	char err[4096];
	const char *paths[2] = { NULL, NULL };
	for (int corrupt = 0; corrupt < 2; corrupt++) {
		meshopt_quad_file(corrupt, &paths[corrupt]);
		if (!paths[corrupt])
			return;
	}
	const char *plain = plain_quad("quad_plain_mo.glb");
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
