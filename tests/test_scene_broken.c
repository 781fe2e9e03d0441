/* test_scene_broken.c -- scene files that must each fail with their own
 * message (scene.c, scene_gltf.cc): corrupted variants of the Cornell
 * box, broken third-party files, glTF 1.0, external files outside the
 * glTF's folder, node graphs too large, bad textures. */
#include "test.h"
#include "scene_fixture.h"
#include "scene.h"
#include "util.h"
#include "../scenes/gltf_write.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* Loads a corrupted variant of the Cornell box and expects failure with
 * the given substring; stores the message. */
static int expect_fail_mem(const void *d, size_t len, const char *want, char *msg, size_t msglen)
{
	struct lm_scene *s = lm_scene_load_memory(d, len, "broken", msg, msglen);
	if (s) {
		lm_scene_free(s);
		snprintf(msg, msglen, "(loaded)");
		return 0;
	}
	return strstr(msg, want) != NULL;
}

static int expect_fail_file(const char *path, const char *want, char *msg, size_t msglen)
{
	struct lm_scene *s = lm_scene_load_file(path, msg, msglen);
	if (s) {
		lm_scene_free(s);
		snprintf(msg, msglen, "(loaded)");
		return 0;
	}
	return strstr(msg, want) != NULL;
}

enum { NB = 32 };

/* The failures' messages so far. */
struct broken {
	char msgs[NB][256];
	int nm;
};

#define FAIL_MEM(data, n, want)                                                                 \
	do {                                                                                    \
		LM_CHECK(expect_fail_mem(data, n, want, b->msgs[b->nm], sizeof(b->msgs[b->nm])), \
			 "want \"%s\", got \"%s\"", want, b->msgs[b->nm]);                      \
		b->nm++;                                                                        \
	} while (0)
#define FAIL_FILE(path, want)                                                                   \
	do {                                                                                    \
		LM_CHECK(expect_fail_file(path, want, b->msgs[b->nm], sizeof(b->msgs[b->nm])),  \
			 "%s: want \"%s\", got \"%s\"", path, want, b->msgs[b->nm]);            \
		b->nm++;                                                                        \
	} while (0)

/* Files that are no glTF, and indices, positions, accessors and views
 * out of their bounds. */
static void broken_bytes(struct broken *b, const unsigned char *glb, size_t len)
{
	FAIL_FILE(tmp_path("does-not-exist.glb"), "No such file");
	FAIL_MEM("hello, world", 12, "not a glTF file");
	FAIL_MEM("{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [", 40, "glTF parse error");
	FAIL_MEM(glb, len - 100, "truncated .glb");
	size_t binlen, olen;
	unsigned char *bin;
	void *out;
	json_t *j;

	/* index out of range: the first index of mesh 0 (uint16) */
	j = glb_split(glb, len, &bin, &binlen);
	uint16_t big = 999;
	memcpy(bin + accessor_offset(j, (int)json_integer_value(json_object_get(prim0(j), "indices"))), &big, 2);
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "index 999 out of range");
	free(out), free(bin), json_decref(j);

	/* NaN position */
	j = glb_split(glb, len, &bin, &binlen);
	float nan = NAN;
	size_t po = accessor_offset(j, (int)json_integer_value(json_object_get(json_object_get(prim0(j), "attributes"), "POSITION")));
	memcpy(bin + po + 4 * 4, &nan, 4);
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "non-finite position");
	free(out), free(bin), json_decref(j);

	/* accessor past the end of its bufferView */
	j = glb_split(glb, len, &bin, &binlen);
	json_object_set_new(json_array_get(json_object_get(j, "accessors"), 0), "count", json_integer(1000000));
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "runs past the end of bufferView");
	free(out), free(bin), json_decref(j);

	/* bufferView past the end of the buffer */
	j = glb_split(glb, len, &bin, &binlen);
	json_t *bv0 = json_array_get(json_object_get(j, "bufferViews"), 0);
	json_object_set_new(bv0, "byteOffset", json_integer(binlen - 8));
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "runs past the end of buffer");
	free(out), free(bin), json_decref(j);
}

/* Primitives, buffers, extensions and nodes the loader refuses. */
static void broken_meshes(struct broken *b, const unsigned char *glb, size_t len)
{
	size_t binlen, olen;
	unsigned char *bin;
	void *out;
	json_t *j;
	/* no triangles: every primitive drawn as lines */
	j = glb_split(glb, len, &bin, &binlen);
	size_t mi;
	json_t *mesh;
	json_array_foreach(json_object_get(j, "meshes"), mi, mesh)
		json_object_set_new(json_array_get(json_object_get(mesh, "primitives"), 0), "mode", json_integer(1));
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "no triangles");
	free(out), free(bin), json_decref(j);

	/* sparse accessor */
	j = glb_split(glb, len, &bin, &binlen);
	json_object_set_new(json_array_get(json_object_get(j, "accessors"), 0), "sparse",
			    json_pack("{s:i, s:{s:i, s:i}, s:{s:i}}", "count", 1, "indices", "bufferView", 1,
				      "componentType", 5125, "values", "bufferView", 1));
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "sparse");
	free(out), free(bin), json_decref(j);

	/* a .glb whose buffer has no binary chunk */
	j = glb_split(glb, len, &bin, &binlen);
	out = glb_join(j, NULL, 0, &olen);
	FAIL_MEM(out, olen, "buffer 0");
	free(out), free(bin), json_decref(j);

	/* .gltf naming a .bin that is not there */
	j = glb_split(glb, len, &bin, &binlen);
	json_object_set_new(json_array_get(json_object_get(j, "buffers"), 0), "uri", json_string("missing.bin"));
	LM_CHECK(json_dump_file(j, tmp_path("nobin.gltf"), 0) == 0, "dump");
	free(bin), json_decref(j);
	FAIL_FILE(tmp_path("nobin.gltf"), "external file not found");

	/* from memory, no external file may be read, even one that exists */
	LM_CHECK(write_bytes(tmp_path("present.bin"), bin = calloc(1, 4096), 4096) == 0, "write");
	free(bin);
	j = glb_split(glb, len, &bin, &binlen);
	json_object_set_new(json_array_get(json_object_get(j, "buffers"), 0), "uri", json_string(tmp_path("present.bin")));
	char *text = json_dumps(j, 0);
	FAIL_MEM(text, strlen(text), "a scene loaded from memory must embed its buffers");
	free(text), free(bin), json_decref(j);

	/* a Draco extension added to our own file: its bufferView is no Draco
	 * stream (the real Draco file loads: geom_draco_*) */
	j = glb_split(glb, len, &bin, &binlen);
	json_object_set_new(prim0(j), "extensions",
			    json_pack("{s:{s:i, s:{s:i}}}", "KHR_draco_mesh_compression", "bufferView", 0,
				      "attributes", "POSITION", 0));
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "mesh \"white\" primitive 0 (Draco): libdraco cannot decode it");
	free(out), free(bin), json_decref(j);

	/* cyclic node hierarchy: a real file */
	j = glb_split(glb, len, &bin, &binlen);
	json_t *nodes = json_object_get(j, "nodes");
	json_object_set_new(json_array_get(nodes, 0), "children", json_pack("[i]", 1));
	json_object_set_new(json_array_get(nodes, 1), "children", json_pack("[i]", 0));
	out = glb_join(j, bin, binlen, &olen);
	FAIL_MEM(out, olen, "a cycle");
	free(out), free(bin), json_decref(j);
}

LM_TEST(scene_broken_files)
{
	struct broken br = { .nm = 0 };
	size_t len;
	unsigned char *glb = cornell_glb(&len);
	LM_CHECK(glb, "writer");
	broken_bytes(&br, glb, len);
	if (lm_test_failed)
		return;
	broken_meshes(&br, glb, len);
	if (lm_test_failed)
		return;
	free(glb);
	char (*msgs)[256] = br.msgs;
	int nm = br.nm;
	for (int a = 0; a < nm; a++)
		for (int b = a + 1; b < nm; b++)
			LM_CHECK(strcmp(msgs[a], msgs[b]) != 0, "two failures share a message: %s", msgs[a]);
	for (int a = 0; a < nm; a++)
		LM_NOTE("%s", msgs[a]);
}

/* Third-party broken files from assimp-testmodels. */
LM_TEST(scene_broken_thirdparty)
{
	char err[256];
	struct {
		const char *path, *want;
	} cases[] = {
		{ ASSIMP_GLTF2 "/IndexOutOfRange/IndexOutOfRange.gltf", "out of range" },
		{ ASSIMP_GLTF2 "/MissingBin/BoxTextured.gltf", "external file not found" },
		{ ASSIMP_GLTF2 "/RecursiveNodes/RecursiveNodes.gltf", "a cycle" },
		{ ASSIMP_GLTF2 "/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb", "non-finite" },
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		struct lm_scene *s = lm_scene_load_file(cases[i].path, err, sizeof(err));
		if (s)
			lm_scene_free(s);
		LM_CHECK(!s, "%s loaded", cases[i].path);
		LM_CHECK(strstr(err, cases[i].want), "%s: want \"%s\", got \"%s\"", cases[i].path, cases[i].want, err);
	}
}

/* Defect 3 of issue 18: glTF 1.0 files said "no triangles" or '"asset"
 * object not found'; they say what they are.  Every 1.0 file of
 * assimp-testmodels (text, embedded, binary container version 1, and
 * CesiumMilkTruck's numeric asset.version 1), and one made by hand with
 * neither asset nor mesh arrays. */
LM_TEST(scene_gltf1_refused_by_name)
{
	static const char *const files[] = {
		"BoxTextured-glTF/BoxTextured.gltf", "BoxTextured-glTF-Embedded/BoxTextured.gltf",
		"BoxTextured-glTF-MaterialsCommon/BoxTextured.gltf",
		"BoxTextured-glTF-Binary/BoxTextured.glb", "CesiumMilkTruck/CesiumMilkTruck.gltf",
		"IncorrectVertexArrays/Cube_v1.gltf", "TwoBoxes/TwoBoxes.gltf",
	};
	char err[256], path[512];
	for (size_t i = 0; i < sizeof(files) / sizeof(files[0]); i++) {
		snprintf(path, sizeof(path), "/usr/share/assimp/models/glTF/%s", files[i]);
		err[0] = 0;
		struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
		lm_scene_free(s);
		LM_CHECK(!s, "%s loaded", path);
		LM_CHECK(strstr(err, "glTF 1.0 is not supported ("), "%s: %s", files[i], err);
	}
	static const char old[] = "{\"meshes\": {\"m\": {\"primitives\": []}}, \"scene\": \"s\"}";
	err[0] = 0;
	struct lm_scene *s = lm_scene_load_memory(old, sizeof(old) - 1, "old.gltf", err, sizeof(err));
	lm_scene_free(s);
	LM_CHECK(!s && strstr(err, "glTF 1.0 is not supported"), "no asset, meshes object: %s", err);
	static const char v3[] = "{\"asset\": {\"version\": \"3.0\"}}";
	s = lm_scene_load_memory(v3, sizeof(v3) - 1, "v3.gltf", err, sizeof(err));
	lm_scene_free(s);
	LM_CHECK(!s && strstr(err, "glTF 3.0 is not supported"), "version 3.0: %s", err);
}

/* A buffer missing beside its .gltf was read from the process's working
 * folder (tinygltf also searches "."): the assimp sweep's
 * SchemaFailures/sceneWrongType.gltf loaded or not depending on the cwd. */
LM_TEST(scene_external_files_only_beside_the_gltf)
{
	char dir[512], path[600], err[256] = "";
	snprintf(dir, sizeof(dir), "%s/sub", lm_test_tmpdir());
	LM_CHECK(mkdir(dir, 0755) == 0, "mkdir %s", dir);
	LM_CHECK(chdir(lm_test_tmpdir()) == 0, "chdir");
	static const char bin[4] = { 0 };
	static const char gltf[] = "{\"asset\": {\"version\": \"2.0\"}, "
				   "\"buffers\": [{\"uri\": \"cwd_only.bin\", \"byteLength\": 4}]}";
	LM_CHECK(write_bytes("cwd_only.bin", bin, sizeof(bin)) == 0, "write bin");
	snprintf(path, sizeof(path), "%s/x.gltf", dir);
	LM_CHECK(write_bytes(path, gltf, sizeof(gltf) - 1) == 0, "write gltf");
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	lm_scene_free(s);
	LM_CHECK(!s && strstr(err, "external file not found") && strstr(err, "sub/cwd_only.bin"),
		 "%s", err);
}

/* A node graph that lists one child twice at each of `levels` levels
 * (fan times) over a one-triangle mesh: fan^levels instances from a file
 * of a few hundred bytes.  The JSON in buf. */
static void dag_gltf(char *buf, size_t cap, int levels, int fan)
{
	size_t n = (size_t)snprintf(buf, cap, "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,"
				    "\"scenes\":[{\"nodes\":[0]}],\"nodes\":[");
	for (int i = 0; i < levels && n < cap; i++) {
		n += (size_t)snprintf(buf + n, cap - n, "{\"children\":[");
		for (int k = 0; k < fan && n < cap; k++)
			n += (size_t)snprintf(buf + n, cap - n, "%s%d", k ? "," : "", i + 1);
		n += (size_t)snprintf(buf + n, cap - n, "]},");
	}
	snprintf(buf + n, cap - n,
		 "{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
		 "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,"
		 "\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,1,0]}],"
		 "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],\"buffers\":[{\"byteLength\":36,"
		 "\"uri\":\"data:application/octet-stream;base64,"
		 "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA\"}]}");
}

/* The node graph is costed before anything is instanced: the 2^40 DAG
 * of issue 31 (40 nodes, each listing the next twice; 32 s and 2.6 GB
 * before its 422) is refused naming the instance limit, as are 1000^3
 * and 2^24; 2^10 one-triangle instances are refused against a memory
 * budget of 100 kB (1024 x 112 bytes) naming it, and load under 1 MB; a
 * cycle is named.  The corpus holds these graphs too
 * (tests/fuzz/corpus_gltf/dag_*). */
LM_TEST(scene_node_graph_bounded)
{
	static char buf[16384];
	char err[512];
	static const struct { int levels, fan; const char *want; } big[] = {
		{ 40, 2, "instances 2.199e+12 nodes" },
		{ 24, 2, "instances 3.355e+07 nodes" },
		{ 3, 1000, "instances 1.001e+09 nodes" },
	};
	for (int i = 0; i < 3; i++) {
		dag_gltf(buf, sizeof(buf), big[i].levels, big[i].fan);
		double t0 = lm_now();
		struct lm_scene *s = lm_scene_load_memory_max(buf, strlen(buf), "dag", 0, err,
							      sizeof(err));
		double dt = lm_now() - t0;
		LM_CHECK(!s, "the %d^%d DAG loaded", big[i].fan, big[i].levels);
		LM_CHECK(strstr(err, big[i].want) && strstr(err, "over the limit of 10 million"),
			 "%d^%d: %s", big[i].fan, big[i].levels, err);
		LM_NOTE("%d^%d DAG (%zu bytes) refused in %.4f s: %s", big[i].fan, big[i].levels,
			strlen(buf), dt, err);
	}
	dag_gltf(buf, sizeof(buf), 10, 2);
	struct lm_scene *s = lm_scene_load_memory_max(buf, strlen(buf), "dag", 100000, err,
						      sizeof(err));
	LM_CHECK(!s && strstr(err, "instances 1024 triangles") &&
			 strstr(err, "over the memory budget") && strstr(err, "--memory-budget"),
		 "2^10 under 100 kB: %s", s ? "loaded" : err);
	s = lm_scene_load_memory_max(buf, strlen(buf), "dag", 1000000, err, sizeof(err));
	LM_CHECK(s && s->ntris == 1024, "2^10 under 1 MB: %s", s ? "wrong count" : err);
	lm_scene_free(s);
	/* the last node lists the first: a cycle */
	snprintf(buf, sizeof(buf), "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":"
		 "[0]}],\"nodes\":[{\"children\":[1]},{\"children\":[0]}]}");
	s = lm_scene_load_memory_max(buf, strlen(buf), "cycle", 0, err, sizeof(err));
	LM_CHECK(!s && strstr(err, "cycle"), "a cycle: %s", s ? "loaded" : err);
}

/* tests/fuzz/corpus_gltf/BoxTextured.glb with its PNG's header damaged
 * (the caller frees; *len its size), or NULL. */
static unsigned char *box_bad_texture(size_t *len)
{
	char path[1024], err[256];
	snprintf(path, sizeof(path), "%s/tests/fuzz/corpus_gltf/BoxTextured.glb", lm_test_srcdir());
	unsigned char *b = (unsigned char *)lm_read_file(path, len, err, sizeof(err));
	unsigned char *png = b ? memmem(b, *len, "\x89PNG\r\n\x1a\n", 8) : NULL;
	if (!png || (size_t)(png - b) + 40 > *len) {
		free(b);
		return NULL;
	}
	memset(png + 16, 0xff, 16); /* IHDR: width, height, depth ... and its CRC */
	return b;
}

/* An image that cannot be decoded is said, not dropped silently: the
 * scene loads, untextured, with one line in its warning. */
LM_TEST(scene_bad_texture_reported)
{
	size_t len;
	char err[512];
	unsigned char *glb = box_bad_texture(&len);
	LM_CHECK(glb, "no BoxTextured.glb with a PNG");
	struct lm_scene *s = lm_scene_load_memory(glb, len, "box", err, sizeof(err));
	free(glb);
	LM_CHECK(s, "the box with a bad texture did not load: %s", err);
	LM_CHECK(strstr(s->warning, "image 0 not decoded") && strstr(s->warning, "untextured") &&
			 !strchr(s->warning, '\n'), "warning: '%s'", s->warning);
	LM_NOTE("warning: %s", s->warning);
	lm_scene_free(s);
	char path[1024];
	snprintf(path, sizeof(path), "%s/tests/fuzz/corpus_gltf/BoxTextured.glb", lm_test_srcdir());
	s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s && !s->warning[0], "the sound box: %s", s ? s->warning : err);
	lm_scene_free(s);
}
