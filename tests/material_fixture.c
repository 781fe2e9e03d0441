/* material_fixture.c -- the glTF builder the material tests
 * (tests/test_material*.c) share: see material_fixture.h. */
#include "material_fixture.h"
#include "scene.h"
#include "vpl.h"
#include "../scenes/gltf_write.h"

#include <spng.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- a glTF builder: one binary buffer, views and accessors as JSON ---- */

int gb_view(struct gb *b, const void *data, size_t n)
{
	size_t off = (b->len + 3) & ~(size_t)3;
	unsigned char *p = realloc(b->bin, off + n);
	if (!p)
		return -1;
	memset(p + b->len, 0, off - b->len);
	memcpy(p + off, data, n);
	b->bin = p;
	b->len = off + n;
	size_t u = strlen(b->views);
	snprintf(b->views + u, sizeof(b->views) - u, "%s{\"buffer\":0,\"byteOffset\":%zu,\"byteLength\":%zu}",
		 b->nviews ? "," : "", off, n);
	return b->nviews++;
}

/* An accessor of count elements of type ("VEC3") with componentType
 * ctype; returns its index. */
int gb_acc(struct gb *b, const void *data, size_t n, int ctype, int count, const char *type,
	   int normalized, const char *minmax)
{
	int v = gb_view(b, data, n);
	size_t u = strlen(b->accs);
	snprintf(b->accs + u, sizeof(b->accs) - u,
		 "%s{\"bufferView\":%d,\"componentType\":%d,\"count\":%d,\"type\":\"%s\"%s%s}",
		 b->naccs ? "," : "", v, ctype, count, type, normalized ? ",\"normalized\":true" : "",
		 minmax ? minmax : "");
	return b->naccs++;
}

static void *png_encode(int w, int h, const unsigned char *rgba, size_t *len)
{
	spng_ctx *ctx = spng_ctx_new(SPNG_CTX_ENCODER);
	struct spng_ihdr ih = { .width = (uint32_t)w, .height = (uint32_t)h, .bit_depth = 8,
				.color_type = SPNG_COLOR_TYPE_TRUECOLOR_ALPHA };
	void *out = NULL;
	int e = 0;
	spng_set_option(ctx, SPNG_ENCODE_TO_BUFFER, 1);
	spng_set_ihdr(ctx, &ih);
	if (spng_encode_image(ctx, rgba, (size_t)w * h * 4, SPNG_FMT_PNG, SPNG_ENCODE_FINALIZE) == 0)
		out = spng_get_png_buffer(ctx, len, &e);
	spng_ctx_free(ctx);
	return out;
}

/* An image (PNG in a bufferView); returns its index. */
int gb_image(struct gb *b, int w, int h, const unsigned char *rgba)
{
	size_t n = 0;
	void *png = png_encode(w, h, rgba, &n);
	if (!png)
		return -1;
	int v = gb_view(b, png, n);
	free(png);
	size_t u = strlen(b->images);
	snprintf(b->images + u, sizeof(b->images) - u, "%s{\"bufferView\":%d,\"mimeType\":\"image/png\"}",
		 b->nimages ? "," : "", v);
	return b->nimages++;
}

/* The quad's attributes: POSITION, NORMAL, TEXCOORD_0 and indices, at y;
 * returns the "attributes" JSON body in attrs and the index accessor. */
int gb_quad(struct gb *b, float y, float half, char *attrs, size_t alen)
{
	float pos[12] = { -half, y, -half, -half, y, half, half, y, half, half, y, -half };
	float nrm[12] = { 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0 };
	float uv[8] = { 0, 0, 0, 1, 1, 1, 1, 0 };
	uint16_t idx[6] = { 0, 1, 2, 0, 2, 3 };
	char mm[160];
	snprintf(mm, sizeof(mm), ",\"min\":[%g,%g,%g],\"max\":[%g,%g,%g]", -half, y, -half, half, y, half);
	int p = gb_acc(b, pos, sizeof(pos), 5126, 4, "VEC3", 0, mm);
	int n = gb_acc(b, nrm, sizeof(nrm), 5126, 4, "VEC3", 0, NULL);
	int t = gb_acc(b, uv, sizeof(uv), 5126, 4, "VEC2", 0, NULL);
	int i = gb_acc(b, idx, sizeof(idx), 5123, 6, "SCALAR", 0, NULL);
	snprintf(attrs, alen, "\"POSITION\":%d,\"NORMAL\":%d,\"TEXCOORD_0\":%d", p, n, t);
	return i;
}

/* The glb of body (meshes, materials, textures, samplers, nodes, scenes...
 * as JSON members) with b's buffer, views, accessors and images. */
struct lm_scene *gb_load(struct gb *b, const char *body, char *err, size_t errlen)
{
	size_t cap = strlen(body) + 20000;
	char *json = malloc(cap);
	snprintf(json, cap,
		 "{\"asset\":{\"version\":\"2.0\"},%s,\"bufferViews\":[%s],\"accessors\":[%s]%s%s%s,"
		 "\"buffers\":[{\"byteLength\":%zu}]}",
		 body, b->views, b->accs, b->nimages ? ",\"images\":[" : "", b->images,
		 b->nimages ? "]" : "", b->len);
	void *glb = NULL;
	size_t len = 0;
	struct lm_scene *s = NULL;
	if (gltfw_pack_glb(json, strlen(json), b->bin, b->len, &glb, &len) == 0)
		s = lm_scene_load_memory(glb, len, "material-test", err, errlen);
	else
		snprintf(err, errlen, "pack failed");
	free(glb);
	free(json);
	free(b->bin);
	memset(b, 0, sizeof(*b));
	return s;
}

/* The sun straight above: one directional VPL of irradiance E. */
struct lm_vpl sun_up(float E)
{
	struct lm_vpl v;
	memset(&v, 0, sizeof(v));
	v.type = LM_VPL_DIRECTIONAL;
	v.nrm[1] = 1;
	v.power[0] = v.power[1] = v.power[2] = E;
	v.pad0 = 1;
	return v;
}


/* A camera straight down on the quad. */
const char *const CAMERA_DOWN =
	"\"cameras\":[{\"type\":\"perspective\",\"perspective\":{\"yfov\":0.6,\"znear\":0.01}}]";
