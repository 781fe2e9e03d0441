/* scene_fixture.c -- what the scene loading tests (tests/test_scene*.c)
 * share: see scene_fixture.h. */
#include "scene_fixture.h"
#include "test.h"
#include "../scenes/gltf_write.h"

#define LM_GEN_NO_MAIN
#include "../scenes/gen_cornell.c"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int near(float a, float b, float eps)
{
	return fabsf(a - b) <= eps;
}

int near3(const float *a, float x, float y, float z, float eps)
{
	return near(a[0], x, eps) && near(a[1], y, eps) && near(a[2], z, eps);
}

int write_bytes(const char *path, const void *data, size_t len)
{
	FILE *f = fopen(path, "wb");
	if (!f)
		return -1;
	size_t n = fwrite(data, 1, len, f);
	return fclose(f) == 0 && n == len ? 0 : -1;
}

const char *tmp_path(const char *name)
{
	static char buf[4][1024];
	static int k;
	k = (k + 1) % 4;
	snprintf(buf[k], sizeof(buf[k]), "%s/%s", lm_test_tmpdir(), name);
	return buf[k];
}

/* The Cornell box as a .glb in memory (malloc'd). */
void *cornell_glb(size_t *len)
{
	struct gltfw *w = gltfw_create();
	void *data = NULL;
	char err[256];
	if (w && cornell_build(w) == 0 && gltfw_write_memory(w, &data, len, err, sizeof(err)) != 0)
		data = NULL;
	gltfw_destroy(w);
	return data;
}

/* Splits a .glb into its JSON (parsed) and a copy of its binary chunk. */
json_t *glb_split(const unsigned char *d, size_t len, unsigned char **bin, size_t *binlen)
{
	uint32_t h[5], c[2];
	if (len < 20)
		return NULL;
	memcpy(h, d, 20);
	json_t *j = json_loadb((const char *)d + 20, h[3], 0, NULL);
	size_t off = 20 + h[3];
	*bin = NULL;
	*binlen = 0;
	if (off + 8 <= len) {
		memcpy(c, d + off, 8);
		*bin = malloc(c[0]);
		memcpy(*bin, d + off + 8, c[0]);
		*binlen = c[0];
	}
	return j;
}

void *glb_join(json_t *j, const void *bin, size_t binlen, size_t *len)
{
	char *text = json_dumps(j, JSON_COMPACT);
	void *out = NULL;
	if (gltfw_pack_glb(text, strlen(text), bin, binlen, &out, len) != 0)
		out = NULL;
	free(text);
	return out;
}

/* Byte offset in the binary chunk of an accessor's first element. */
size_t accessor_offset(json_t *j, int acc)
{
	json_t *a = json_array_get(json_object_get(j, "accessors"), acc);
	int view = (int)json_integer_value(json_object_get(a, "bufferView"));
	json_t *v = json_array_get(json_object_get(j, "bufferViews"), view);
	return (size_t)json_integer_value(json_object_get(v, "byteOffset")) +
	       (size_t)json_integer_value(json_object_get(a, "byteOffset"));
}

json_t *prim0(json_t *j)
{
	return json_array_get(json_object_get(json_array_get(json_object_get(j, "meshes"), 0), "primitives"), 0);
}
