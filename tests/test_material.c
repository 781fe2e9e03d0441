/* test_material.c -- glTF materials beyond the factors (issue 34): the
 * specification's defaults without pbrMetallicRoughness, the
 * metallicRoughness texture, COLOR_0, normal maps (with and without
 * TANGENT), sampler wrap modes and mipmaps, KHR_texture_transform, alpha
 * MASK through camera rays, shadow rays and particle paths, and emissive
 * textures lighting the scene.  Every input is a glTF written here: a
 * unit quad in y = 0 facing +Y (uv = ((x + 1) / 2, (z + 1) / 2)), PNG
 * textures encoded with libspng. */
#include "test.h"

#include "bvh.h"
#include "gbuffer.h"
#include "gl.h"
#include "oracle.h"
#include "scene.h"
#include "shade.h"
#include "texture.h"
#include "util.h"
#include "vpl.h"
#include "vpl_local.h"
#include "../scenes/gltf_write.h"

#include <math.h>
#include <spng.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* ---- a glTF builder: one binary buffer, views and accessors as JSON ---- */

struct gb {
	unsigned char *bin;
	size_t len;
	char views[8192], accs[8192], images[2048];
	int nviews, naccs, nimages;
};

static int gb_view(struct gb *b, const void *data, size_t n)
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
static int gb_acc(struct gb *b, const void *data, size_t n, int ctype, int count, const char *type,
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
static int gb_image(struct gb *b, int w, int h, const unsigned char *rgba)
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
static int gb_quad(struct gb *b, float y, float half, char *attrs, size_t alen)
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
static struct lm_scene *gb_load(struct gb *b, const char *body, char *err, size_t errlen)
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
static struct lm_vpl sun_up(float E)
{
	struct lm_vpl v;
	memset(&v, 0, sizeof(v));
	v.type = LM_VPL_DIRECTIONAL;
	v.nrm[1] = 1;
	v.power[0] = v.power[1] = v.power[2] = E;
	v.pad0 = 1;
	return v;
}

/* A gather point's direct sun value (the matrix element, no shadow). */
static float shade_sun(const struct lm_gather *g, float E)
{
	struct lm_vpl v = sun_up(E);
	float out[3], dir[3], dist;
	lm_shade(g, &v, 1e-3f, out, dir, &dist);
	return out[0];
}

/* A camera straight down on the quad. */
static const char *CAMERA_DOWN =
	"\"cameras\":[{\"type\":\"perspective\",\"perspective\":{\"yfov\":0.6,\"znear\":0.01}}]";
/* node 1: that camera at (0, 3, 0) looking down -Y (rotation -90 degrees about x) */
#define CAMERA_NODE "{\"camera\":0,\"translation\":[0,3,0],\"rotation\":[-0.7071068,0,0,0.7071068]}"

/* ---- tests ---- */

/* Issue 32 item 4: a material without pbrMetallicRoughness is the spec's
 * default, base 1, metallic 1, roughness 1: a rough white metal.  With the
 * sun and the eye along the normal, n.h = v.h = 1, so F = 1, D = 1 / pi
 * and V = 0.5 / (1 + 1): the pixel shows E / (4 pi), not black. */
LM_TEST(material_missing_pbr_is_the_spec_default)
{
	char err[512] = "", attrs[256];
	struct gb b = { 0 };
	int idx = gb_quad(&b, 0, 1, attrs, sizeof(attrs));
	char body[2048];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0,1]}],\"nodes\":[{\"mesh\":0}," CAMERA_NODE "],%s,"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":0}]}],"
		 "\"materials\":[{\"name\":\"no pbr\"}]",
		 CAMERA_DOWN, attrs, idx);
	struct lm_scene *s = gb_load(&b, body, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	const struct lm_material *m = &s->materials[s->tri_material[0]];
	LM_CHECK(m->metallic == 1 && m->roughness == 1 && m->base_color[0] == 1, "defaults %g %g %g",
		 (double)m->metallic, (double)m->roughness, (double)m->base_color[0]);
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	struct lm_gbuffer *g = bv ? lm_gbuffer_create(s, bv, NULL, NULL, 9, 9, err, sizeof(err)) : NULL;
	LM_CHECK(g, "gbuffer: %s", err);
	size_t c = 4 * 9 + 4; /* the centre pixel: eye along the normal */
	LM_CHECK(g->valid[c], "centre pixel misses the quad");
	const struct lm_gather *p = &g->points[c];
	float E = 3.0f, got = shade_sun(p, E);
	double want = E / (4 * PI);
	LM_NOTE("no pbrMetallicRoughness: kd %g ks %g alpha %g, centre %.6f (E / 4 pi = %.6f)",
		(double)p->kd[0], (double)p->ks[0], (double)p->alpha, (double)got, want);
	LM_CHECK(p->kd[0] == 0 && p->ks[0] == 1 && p->alpha == 1, "BRDF parameters");
	LM_CHECK(fabs(got - want) < 1e-4 * want + 1e-6, "centre %g, want %g", (double)got, want);
	lm_gbuffer_free(g);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

/* metallicRoughnessTexture: B metal, G rough, times the factors; COLOR_0
 * (normalized unsigned bytes, VEC4) multiplies the base colour and its
 * alpha. */
LM_TEST(material_metal_rough_texture_and_vertex_colour)
{
	char err[512] = "", attrs[256];
	struct gb b = { 0 };
	int idx = gb_quad(&b, 0, 1, attrs, sizeof(attrs));
	unsigned char mr[4 * 4];
	for (int i = 0; i < 4; i++) {
		mr[4 * i] = 0;
		mr[4 * i + 1] = 128; /* rough 128/255 * 0.8 */
		mr[4 * i + 2] = 255; /* metal 1 * 0.5 */
		mr[4 * i + 3] = 255;
	}
	int img = gb_image(&b, 2, 2, mr);
	uint8_t col[16] = { 255, 0, 0, 255, 255, 0, 0, 255, 0, 255, 0, 128, 0, 255, 0, 128 };
	int ca = gb_acc(&b, col, sizeof(col), 5121, 4, "VEC4", 1, NULL);
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s,\"COLOR_0\":%d},\"indices\":%d,\"material\":0}]}],"
		 "\"materials\":[{\"pbrMetallicRoughness\":{\"baseColorFactor\":[0.5,1,1,1],"
		 "\"metallicFactor\":0.5,\"roughnessFactor\":0.8,"
		 "\"metallicRoughnessTexture\":{\"index\":0}}}],"
		 "\"textures\":[{\"source\":%d}]", attrs, ca, idx, img);
	struct lm_scene *s = gb_load(&b, body, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	float metal, rough, c[4];
	lm_scene_metal_rough(s, 0, 0.3f, 0.3f, 0, &metal, &rough);
	LM_CHECK(fabsf(metal - 0.5f) < 1e-6f && fabsf(rough - 0.8f * 128 / 255.0f) < 1e-6f,
		 "metal %g rough %g", (double)metal, (double)rough);
	float kd[3], ks[3], alpha;
	lm_surface_material(s, 0, 0.3f, 0.3f, kd, ks, &alpha);
	float r = 0.8f * 128 / 255.0f;
	LM_CHECK(fabsf(alpha - r * r) < 1e-6f, "alpha %g", (double)alpha);
	/* vertex 0 (red, opaque) at barycentric (0, 0); vertex 2 (green, alpha 128/255) */
	lm_scene_base_color_lod(s, 0, 0, 0, 0, c);
	LM_CHECK(fabsf(c[0] - 0.5f) < 1e-6f && c[1] == 0 && c[3] == 1, "vertex 0 colour %g %g %g %g",
		 (double)c[0], (double)c[1], (double)c[2], (double)c[3]);
	lm_scene_base_color_lod(s, 0, 0, 1, 0, c);
	LM_CHECK(c[0] == 0 && fabsf(c[1] - 1) < 1e-6f && fabsf(c[3] - 128 / 255.0f) < 1e-6f,
		 "vertex 2 colour %g %g %g %g", (double)c[0], (double)c[1], (double)c[2], (double)c[3]);
	LM_NOTE("metallicRoughness texture: metal %.3f rough %.4f; COLOR_0 applied", (double)metal,
		(double)rough);
	lm_scene_free(s);
}

/* A constant normal map tilted by theta about the tangent's axis, under a
 * sun along the geometric normal: the shading normal makes theta with it
 * (n.s = cos theta, from the 8-bit texel exactly as stored), and the
 * pixel is E cos theta f(n_s) -- with TANGENT given and with tangents
 * generated from the uvs.  scale 1. */
static void normal_map_case(int with_tangent)
{
	char err[512] = "", attrs[256];
	struct gb b = { 0 };
	int idx = gb_quad(&b, 0, 1, attrs, sizeof(attrs));
	const double theta = 0.5;
	unsigned char t[4] = { (unsigned char)lround((sin(theta) + 1) * 127.5), 128,
			       (unsigned char)lround((cos(theta) + 1) * 127.5), 255 };
	unsigned char px[16];
	for (int i = 0; i < 4; i++)
		memcpy(px + 4 * i, t, 4);
	int img = gb_image(&b, 2, 2, px);
	char extra[64] = "";
	if (with_tangent) {
		float tan[16] = { 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1 };
		int ta = gb_acc(&b, tan, sizeof(tan), 5126, 4, "VEC4", 0, NULL);
		snprintf(extra, sizeof(extra), ",\"TANGENT\":%d", ta);
	}
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0,1]}],\"nodes\":[{\"mesh\":0}," CAMERA_NODE "],%s,"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s%s},\"indices\":%d,\"material\":0}]}],"
		 "\"materials\":[{\"pbrMetallicRoughness\":{\"metallicFactor\":0,\"roughnessFactor\":1},"
		 "\"normalTexture\":{\"index\":0,\"scale\":1}}],"
		 "\"textures\":[{\"source\":%d}]", CAMERA_DOWN, attrs, extra, idx, img);
	struct lm_scene *s = gb_load(&b, body, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	LM_CHECK(s->tangents, "no tangents");
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	struct lm_gbuffer *g = bv ? lm_gbuffer_create(s, bv, NULL, NULL, 9, 9, err, sizeof(err)) : NULL;
	LM_CHECK(g, "gbuffer: %s", err);
	/* the texel as stored: n = normalize(2 c / 255 - 1) */
	double nx = 2 * t[0] / 255.0 - 1, ny = 2 * t[1] / 255.0 - 1, nz = 2 * t[2] / 255.0 - 1;
	double want_cos = nz / sqrt(nx * nx + ny * ny + nz * nz);
	double worst = 0;
	int n = 0;
	for (size_t i = 0; i < 81; i++) {
		if (!g->valid[i])
			continue;
		const struct lm_gather *p = &g->points[i];
		double c = p->nrm[1];
		worst = fmax(worst, fabs(c - want_cos));
		/* radiance: E cos theta f(n_s, sun, wo) */
		float sun[3] = { 0, 1, 0 }, f[3], E = 2.0f;
		lm_brdf(p->nrm, sun, p->wo, p->kd, p->ks, p->alpha, f);
		double want = E * c * f[0], got = shade_sun(p, E);
		LM_CHECK(fabs(got - want) < 1e-5 * want, "pixel %zu: %g, want %g", i, got, want);
		/* the flat surface would give E f(n): the ratio is cos theta
		 * times the BRDF's change */
		n++;
	}
	/* the tilt is about the tangent (+x, u): the normal leans along +x */
	const struct lm_gather *p = &g->points[40];
	LM_NOTE("normal map %s TANGENT: n.ng %.5f (cos theta of the texel %.5f), normal %.4f %.4f %.4f, %d pixels",
		with_tangent ? "with" : "without", p->nrm[1], want_cos, (double)p->nrm[0],
		(double)p->nrm[1], (double)p->nrm[2], n);
	LM_CHECK(n > 40, "only %d pixels on the quad", n);
	LM_CHECK(worst < 1e-4, "shading normal off cos theta by %g", worst);
	LM_CHECK(fabsf(p->nrm[2]) < 0.01f && p->nrm[0] > 0.4f, "tilted the wrong way: %g %g %g",
		 (double)p->nrm[0], (double)p->nrm[1], (double)p->nrm[2]);
	lm_gbuffer_free(g);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

LM_TEST(material_normal_map_with_tangent)
{
	normal_map_case(1);
}

LM_TEST(material_normal_map_generated_tangents)
{
	normal_map_case(0);
}

/* Sampler wrap modes and mipmaps on lm_texture_sample directly. */
LM_TEST(material_sampler_wrap_and_mipmaps)
{
	/* 4x1: texels 0, 85, 170, 255 */
	unsigned char row[16];
	for (int i = 0; i < 4; i++) {
		row[4 * i] = row[4 * i + 1] = row[4 * i + 2] = (unsigned char)(85 * i);
		row[4 * i + 3] = 255;
	}
	struct lm_texture t = { .width = 4, .height = 1, .rgba = row };
	struct lm_texref r;
	lm_texref_init(&r);
	r.mag_nearest = 1;
	float o[4];
	/* u = 1.3 is texel 1 under REPEAT, texel 2 under MIRRORED_REPEAT
	 * (1.3 -> 0.7), texel 3 under CLAMP_TO_EDGE */
	r.wrap_s = LM_WRAP_REPEAT;
	lm_texture_sample(&t, &r, 1.3f, 0.5f, 0, 0, o);
	LM_CHECK(fabsf(o[0] - 85 / 255.0f) < 1e-6f, "repeat %g", (double)o[0]);
	r.wrap_s = LM_WRAP_MIRROR;
	lm_texture_sample(&t, &r, 1.3f, 0.5f, 0, 0, o);
	LM_CHECK(fabsf(o[0] - 170 / 255.0f) < 1e-6f, "mirror %g", (double)o[0]);
	lm_texture_sample(&t, &r, -0.2f, 0.5f, 0, 0, o);
	LM_CHECK(o[0] == 0, "mirror at -0.2: %g", (double)o[0]);
	r.wrap_s = LM_WRAP_CLAMP;
	lm_texture_sample(&t, &r, 1.3f, 0.5f, 0, 0, o);
	LM_CHECK(o[0] == 1, "clamp %g", (double)o[0]);
	/* bilinear between texel centres: u = 0.5 is halfway 85 .. 170 */
	r.mag_nearest = 0;
	lm_texture_sample(&t, &r, 0.5f, 0.5f, 0, 0, o);
	LM_CHECK(fabsf(o[0] - 127.5f / 255.0f) < 1e-5f, "bilinear %g", (double)o[0]);

	/* A 64x64 one-texel checker: magnified it is black or white, seen
	 * from far (lod 6, the 1x1 level) it is its mean, 0.5, not aliased. */
	unsigned char *ck = malloc(64 * 64 * 4);
	for (int y = 0; y < 64; y++)
		for (int x = 0; x < 64; x++) {
			unsigned char v = (x + y) % 2 ? 255 : 0;
			unsigned char *p = ck + 4 * (y * 64 + x);
			p[0] = p[1] = p[2] = v;
			p[3] = 255;
		}
	struct lm_texture c = { .width = 64, .height = 64, .rgba = ck };
	LM_CHECK(lm_texture_mipmaps(&c) == 0 && c.nlevels == 6, "mipmaps: %d levels", c.nlevels);
	lm_texref_init(&r);
	r.mag_nearest = 1;
	lm_texture_sample(&c, &r, 1.5f / 64, 0.5f / 64, 0, 0, o);
	LM_CHECK(o[0] == 1, "texel (1, 0) %g", (double)o[0]);
	double sum = 0, worst = 0;
	lm_rng rng;
	lm_rng_seed(&rng, 34, 3);
	for (int k = 0; k < 100; k++) {
		lm_texture_sample(&c, &r, lm_rng_float(&rng), lm_rng_float(&rng), 6.0f, 0, o);
		sum += o[0];
		worst = fmax(worst, fabs(o[0] - 0.5));
	}
	LM_NOTE("checker 64x64 at lod 6: mean %.4f, worst %.4f off 0.5", sum / 100, worst);
	LM_CHECK(worst < 0.01, "minified checker aliases: %g off its mean", worst);
	/* lod 5.5: halfway between the 2x2 and the 1x1 level, all grey too */
	lm_texture_sample(&c, &r, 0.3f, 0.6f, 5.5f, 0, o);
	LM_CHECK(fabsf(o[0] - 0.5f) < 0.01f, "lod 5.5: %g", (double)o[0]);
	free(c.mips);
	free(ck);
}

/* KHR_texture_transform with an offset of half the texture swaps its
 * halves (left red, right green); scale and rotation by their matrix;
 * the texCoord override picks TEXCOORD_1. */
LM_TEST(material_texture_transform_offset_swaps_halves)
{
	char err[512] = "", attrs[256];
	struct gb b = { 0 };
	int idx = gb_quad(&b, 0, 1, attrs, sizeof(attrs));
	unsigned char px[4 * 4];
	for (int y = 0; y < 2; y++)
		for (int x = 0; x < 2; x++) {
			unsigned char *p = px + 4 * (y * 2 + x);
			p[0] = x ? 0 : 255;
			p[1] = x ? 255 : 0;
			p[2] = 0;
			p[3] = 255;
		}
	int img = gb_image(&b, 2, 2, px);
	/* TEXCOORD_1: the uvs mirrored in u */
	float uv1[8] = { 1, 0, 1, 1, 0, 1, 0, 0 };
	int t1 = gb_acc(&b, uv1, sizeof(uv1), 5126, 4, "VEC2", 0, NULL);
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"extensionsUsed\":[\"KHR_texture_transform\"],"
		 "\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s,\"TEXCOORD_1\":%d},\"indices\":%d,\"material\":0},"
		 "{\"attributes\":{%s,\"TEXCOORD_1\":%d},\"indices\":%d,\"material\":1},"
		 "{\"attributes\":{%s,\"TEXCOORD_1\":%d},\"indices\":%d,\"material\":2}]}],"
		 "\"samplers\":[{\"magFilter\":9728,\"minFilter\":9728}],"
		 "\"materials\":[{\"pbrMetallicRoughness\":{\"baseColorTexture\":{\"index\":0}}},"
		 "{\"pbrMetallicRoughness\":{\"baseColorTexture\":{\"index\":0,\"extensions\":"
		 "{\"KHR_texture_transform\":{\"offset\":[0.5,0]}}}}},"
		 "{\"pbrMetallicRoughness\":{\"baseColorTexture\":{\"index\":0,\"extensions\":"
		 "{\"KHR_texture_transform\":{\"texCoord\":1}}}}}],"
		 "\"textures\":[{\"source\":%d,\"sampler\":0}]",
		 attrs, t1, idx, attrs, t1, idx, attrs, t1, idx, img);
	struct lm_scene *s = gb_load(&b, body, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	LM_CHECK(s->ntris == 6 && s->uvs1, "%zu triangles, uvs1 %p", s->ntris, (void *)s->uvs1);
	/* triangle 0 of each primitive: vertices 0 (u 0), 1 (u 0), 2 (u 1);
	 * b2 = 0.2 puts u at 0.2 (left half), b2 = 0.8 at 0.8 (right half) */
	float c[3];
	const char *names[3] = { "plain", "offset 0.5", "texCoord 1" };
	for (int prim = 0; prim < 3; prim++) {
		uint32_t tri = (uint32_t)(2 * prim);
		float l[3], r[3];
		lm_scene_base_color(s, tri, 0.1f, 0.2f, l);
		lm_scene_base_color(s, tri, 0.1f, 0.8f, r);
		LM_NOTE("%s: u 0.2 -> %.2f %.2f, u 0.8 -> %.2f %.2f", names[prim], (double)l[0],
			(double)l[1], (double)r[0], (double)r[1]);
		int swapped = prim > 0;
		LM_CHECK(swapped ? (l[1] == 1 && l[0] == 0 && r[0] == 1 && r[1] == 0)
				 : (l[0] == 1 && l[1] == 0 && r[1] == 1 && r[0] == 0),
			 "%s: left %g %g right %g %g", names[prim], (double)l[0], (double)l[1],
			 (double)r[0], (double)r[1]);
	}
	(void)c;
	lm_scene_free(s);
}

/* The checker alpha mask (4x4 cells, half open, MASK cutoff 0.5) on a
 * square at y = 0.5 over an opaque floor at y = 0, the sun straight
 * above.  The open cells' share (1/2) passes for camera rays (straight
 * down, through the holes to the floor), shadow rays (floor points under
 * the square lit), and particle paths (the sun's particles land on the
 * floor).  A BLEND material is a mask at 0.5, the same holes. */
static struct lm_scene *alpha_scene(const char *mode, char *err, size_t errlen)
{
	char a1[256], a2[256];
	struct gb b = { 0 };
	int i1 = gb_quad(&b, 0.0f, 2.0f, a1, sizeof(a1));
	int i2 = gb_quad(&b, 0.5f, 1.0f, a2, sizeof(a2));
	unsigned char px[4 * 4 * 4];
	for (int y = 0; y < 4; y++)
		for (int x = 0; x < 4; x++) {
			unsigned char *p = px + 4 * (y * 4 + x);
			p[0] = p[1] = p[2] = 200;
			p[3] = (x + y) % 2 ? 255 : 40; /* 40/255 is below the cutoff */
		}
	int img = gb_image(&b, 4, 4, px);
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0,1,2],\"extras\":{\"lumatrix\":{\"sun\":{\"direction\":[0,1,0],"
		 "\"irradiance\":[1,1,1]}}}}],"
		 "\"nodes\":[{\"mesh\":0},{\"mesh\":1}," CAMERA_NODE "],%s,"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":0}]},"
		 "{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":1}]}],"
		 "\"samplers\":[{\"magFilter\":9728,\"minFilter\":9728}],"
		 "\"materials\":[{\"pbrMetallicRoughness\":{\"metallicFactor\":0}},"
		 "{\"alphaMode\":\"%s\",\"pbrMetallicRoughness\":{\"metallicFactor\":0,"
		 "\"baseColorTexture\":{\"index\":0}}}],"
		 "\"textures\":[{\"source\":%d,\"sampler\":0}]",
		 CAMERA_DOWN, a1, i1, a2, i2, mode, img);
	return gb_load(&b, body, err, errlen);
}

static void alpha_case(const char *mode)
{
	char err[512] = "";
	struct lm_scene *s = alpha_scene(mode, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	LM_CHECK(lm_scene_has_alpha(s), "no alpha material");
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(bv, "bvh: %s", err);
	/* camera rays straight down over the square's middle (a grid of
	 * 40x40 away from the cell edges): half reach the floor */
	int floor_hits = 0, rays = 0, lit = 0;
	for (int y = 0; y < 40; y++)
		for (int x = 0; x < 40; x++) {
			float o[3] = { -0.975f + 0.05f * x, 3, -0.975f + 0.05f * y };
			float d[3] = { 0, -1, 0 };
			struct lm_hit h;
			rays++;
			if (lm_bvh_intersect(bv, o, d, 0, INFINITY, &h) && o[1] - h.t < 0.25f)
				floor_hits++;
			/* the shadow ray of the floor point under it */
			float f[3] = { o[0], 1e-3f, o[2] }, up[3] = { 0, 1, 0 };
			lit += !lm_bvh_occluded(bv, f, up, 0, INFINITY);
		}
	/* particles from the sun, one bounce: where they land under the square */
	struct lm_vpl_params vp = { .count = 40000, .seed = 5, .max_bounces = 1 };
	struct lm_vpl_set *v = lm_vpl_trace(s, bv, &vp, err, sizeof(err));
	LM_CHECK(v, "vpls: %s", err);
	size_t under = 0, on_floor = 0;
	for (size_t k = v->ndirect; k < v->count; k++) {
		const struct lm_vpl *x = &v->vpls[k];
		if (fabsf(x->pos[0]) >= 1 || fabsf(x->pos[2]) >= 1)
			continue;
		under++;
		on_floor += x->pos[1] < 0.25f;
	}
	double fr = (double)on_floor / (double)under;
	double se = sqrt(0.25 / (double)under);
	LM_NOTE("alpha %s: camera rays %d of %d reach the floor, %d of %d floor points lit, "
		"%zu of %zu particles under the square land on the floor (%.4f +- %.4f)", mode,
		floor_hits, rays, lit, rays, on_floor, under, fr, se);
	LM_CHECK(floor_hits == rays / 2, "camera: %d of %d through", floor_hits, rays);
	LM_CHECK(lit == rays / 2, "shadow rays: %d of %d lit", lit, rays);
	LM_CHECK(under > 1000 && fabs(fr - 0.5) < 4 * se, "particles: %.4f on the floor", fr);
	lm_vpl_set_free(v);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

LM_TEST(material_alpha_mask_checker)
{
	alpha_case("MASK");
}

LM_TEST(material_alpha_blend_is_a_mask_at_half)
{
	alpha_case("BLEND");
}

/* An emissive square (factor 2, y = 0, x and z in [-1, 1]) with an 8x8
 * checker texture: lit where x + y is even and x < 6 (24 texels), filter
 * 9728 (NEAREST) or 9729 (LINEAR) for magnification.  px receives the
 * texels; returns the scene or NULL with err. */
static struct lm_scene *checker_emitter(int mag, unsigned char px[8 * 8 * 4], int *lit, char *err,
					size_t errlen)
{
	char attrs[256];
	struct gb b = { 0 };
	int idx = gb_quad(&b, 0, 1, attrs, sizeof(attrs));
	*lit = 0;
	for (int y = 0; y < 8; y++)
		for (int x = 0; x < 8; x++) {
			unsigned char *p = px + 4 * (y * 8 + x);
			int on = (x + y) % 2 == 0 && (x < 6);
			*lit += on;
			p[0] = p[1] = p[2] = on ? 255 : 0;
			p[3] = 255;
		}
	int img = gb_image(&b, 8, 8, px);
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0,1]}],\"nodes\":[{\"mesh\":0}," CAMERA_NODE "],%s,"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":0}]}],"
		 "\"samplers\":[{\"magFilter\":%d,\"minFilter\":9728}],"
		 "\"materials\":[{\"emissiveFactor\":[2,2,2],\"emissiveTexture\":{\"index\":0}}],"
		 "\"textures\":[{\"source\":%d,\"sampler\":0}]",
		 CAMERA_DOWN, attrs, idx, mag, img);
	return gb_load(&b, body, err, errlen);
}

/* The checker texel under a point of the square. */
static int checker_texel(const unsigned char *px, const float pos[3])
{
	int tx = (int)((pos[0] + 1) * 4), ty = (int)((pos[2] + 1) * 4);
	tx = tx < 0 ? 0 : tx > 7 ? 7 : tx;
	ty = ty < 0 ? 0 : ty > 7 ? 7 : ty;
	return px[4 * (ty * 8 + tx)];
}

/* The checker emitter, nearest sampled: it emits 3/8 of the untextured
 * power pi L A; no light sample lies on a black texel, and the camera
 * sees the texture's mean radiance. */
LM_TEST(material_emissive_texture_lights_the_scene)
{
	char err[512] = "";
	unsigned char px[8 * 8 * 4];
	int lit;
	struct lm_scene *s = checker_emitter(9728, px, &lit, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	LM_CHECK(s->nemissive == 2, "%zu emissive triangles", s->nemissive);
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(bv, "bvh: %s", err);
	struct lm_vpl_params vp = { .count = 4000, .seed = 3 };
	struct lm_vpl_set *v = lm_vpl_trace(s, bv, &vp, err, sizeof(err));
	LM_CHECK(v, "vpls: %s", err);
	double frac = lit / 64.0, full = PI * 2.0 * 4.0; /* pi L A, A = 4 */
	double direct = 0;
	int on_black = 0;
	for (size_t k = 0; k < v->ndirect; k++) {
		const struct lm_vpl *x = &v->vpls[k];
		direct += (x->power[0] + x->power[1] + x->power[2]) / 3;
		on_black += checker_texel(px, x->pos) == 0;
	}
	LM_NOTE("emissive checker %d of 64 texels lit: emitted %.5f of the untextured %.5f (%.5f, "
		"want %.5f); direct samples sum %.5f; %d of %zu on black texels", lit,
		v->emitted_power, full, v->emitted_power / full, frac, direct, on_black, v->ndirect);
	LM_CHECK(fabs(v->emitted_power / full - frac) < 1e-4, "emitted fraction %.5f, want %.5f",
		 v->emitted_power / full, frac);
	LM_CHECK(fabs(direct / (full * frac) - 1) < 0.05, "direct samples carry %.5f", direct);
	LM_CHECK(on_black == 0, "%d samples on black texels", on_black);
	/* the camera sees the texture: the pixels' mean emission is 3/8 of 2 */
	struct lm_gbuffer *g = lm_gbuffer_create(s, bv, NULL, NULL, 64, 64, err, sizeof(err));
	LM_CHECK(g, "gbuffer: %s", err);
	double sum = 0;
	int n = 0;
	for (size_t i = 0; i < 64 * 64; i++)
		if (g->valid[i] && fabsf(g->points[i].pos[0]) < 0.99f && fabsf(g->points[i].pos[2]) < 0.99f) {
			sum += g->emission[3 * i];
			n++;
		}
	LM_NOTE("camera: mean emission %.4f over %d pixels (want %.4f)", sum / n, n, 2 * frac);
	LM_CHECK(n > 500 && fabs(sum / n - 2 * frac) < 0.05, "seen emission %.4f", sum / n);
	lm_gbuffer_free(g);
	lm_vpl_set_free(v);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

/* Light sampling follows the checker inside each triangle (vpl_emit.c's
 * texel cells), nearest and bilinear: no direct sample and no particle
 * origin on a black texel (nearest: none where a black texel's whole
 * bilinear neighbourhood is black either), the lit texels drawn evenly,
 * every nearest sample the same power (the exact 3/8 share), and the
 * particles' mean flux the emitted power. */
static void checker_starts(int mag)
{
	char err[512] = "";
	unsigned char px[8 * 8 * 4];
	int lit;
	struct lm_scene *s = checker_emitter(mag, px, &lit, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(bv, "bvh: %s", err);
	struct vpl_ctx c = { .s = s, .b = bv, .radius = 2.0f, .seed = 5 };
	c.eps = lm_surface_epsilon(s);
	struct lm_sky sky = { 0 };
	LM_CHECK(lmi_vpl_build_emitters(&c, &sky) == 0 && c.nem == 1, "emitters");
	double full = PI * 2.0 * 4.0, frac = lit / 64.0, P = lmi_vpl_area_power(&c);
	LM_CHECK(fabs(P / full - frac) < (mag == 9728 ? 1e-5 : 0.02), "area power %.5f of %.5f, want %.5f",
		 P / full, full, frac);
	enum { N = 24000 };
	int hits[64] = { 0 }, black = 0, zero = 0;
	double sum = 0, lo = 1e30, hi = 0;
	lm_rng r;
	for (int i = 0; i < N; i++) {
		float o[3], d[3], flux[3];
		lm_rng_seed(&r, 11, (uint64_t)i);
		zero += !lmi_vpl_particle_start(&c, &r, o, d, flux);
		int tx = (int)((o[0] + 1) * 4), ty = (int)((o[2] + 1) * 4);
		tx = tx < 0 ? 0 : tx > 7 ? 7 : tx;
		ty = ty < 0 ? 0 : ty > 7 ? 7 : ty;
		hits[ty * 8 + tx]++;
		black += px[4 * (ty * 8 + tx)] == 0;
		double f = (flux[0] + flux[1] + flux[2]) / 3;
		sum += f;
		lo = f < lo ? f : lo;
		hi = f > hi ? f : hi;
	}
	struct lm_vpl dv[500];
	lmi_vpl_direct_area(&c, 500, dv);
	int dblack = 0;
	double dlo = 1e30, dhi = 0;
	for (int k = 0; k < 500; k++) {
		dblack += checker_texel(px, dv[k].pos) == 0;
		double f = (dv[k].power[0] + dv[k].power[1] + dv[k].power[2]) / 3;
		dlo = f < dlo ? f : dlo;
		dhi = f > dhi ? f : dhi;
	}
	int hmin = N, hmax = 0;
	for (int t = 0; t < 64; t++)
		if (px[4 * t]) {
			hmin = hits[t] < hmin ? hits[t] : hmin;
			hmax = hits[t] > hmax ? hits[t] : hmax;
		}
	LM_NOTE("checker mag %d: %d of %d particle origins on black texels (%d without flux), lit "
		"texels drawn %d..%d times (mean %d); flux %.4f..%.4f, mean %.4f of power %.4f; "
		"direct %d of 500 on black, power %.5f..%.5f", mag, black, N, zero, hmin, hmax,
		N / lit, lo, hi, sum / N, P, dblack, dlo, dhi);
	double sd = sqrt((double)N / lit);
	LM_CHECK(fabs(sum / N / (full * frac) - 1) < 0.02, "particles' mean flux %.4f, want %.4f",
		 sum / N, full * frac);
	if (mag == 9728) {
		LM_CHECK(hmin > N / lit - 5 * sd && hmax < N / lit + 5 * sd, "lit texels drawn %d..%d",
			 hmin, hmax);
		LM_CHECK(black == 0 && zero == 0 && dblack == 0, "%d origins, %d direct on black texels",
			 black, dblack);
		LM_CHECK(hi / lo - 1 < 1e-4 && dhi / dlo - 1 < 1e-4, "unequal samples: flux %g..%g, "
			 "direct %g..%g", lo, hi, dlo, dhi);
	} else {
		/* bilinear light reaches half a texel into a black one, no further */
		LM_CHECK(zero == 0, "%d origins without light", zero);
	}
	lmi_vpl_emitters_free(&c);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

LM_TEST(material_emissive_texture_samples_lit_texels)
{
	checker_starts(9728);
}

LM_TEST(material_emissive_texture_samples_bilinear)
{
	checker_starts(9729);
}

/* A 512x512 emissive texture lit in its first 64 columns (u < 1/8),
 * nearest sampled, on the square: each triangle's bounding box holds
 * 262144 texels, over the 65536 cells a triangle lists, so it is cut into
 * 2x2-texel blocks (vpl_emit.c), whose edges fall on the lit stripe's: no
 * particle origin and no direct sample off the stripe, every sample the
 * same power, the mean flux the emitted 1/8 (uniform points would put 7/8
 * of them on black). */
LM_TEST(material_emissive_texture_large_samples_by_blocks)
{
	char err[512] = "", attrs[256];
	struct gb b = { 0 };
	int idx = gb_quad(&b, 0, 1, attrs, sizeof(attrs));
	enum { S = 512, LIT = 64 };
	unsigned char *px = malloc((size_t)S * S * 4);
	LM_CHECK(px, "out of memory");
	for (int y = 0; y < S; y++)
		for (int x = 0; x < S; x++) {
			unsigned char *q = px + 4 * ((size_t)y * S + x);
			q[0] = q[1] = q[2] = x < LIT ? 255 : 0;
			q[3] = 255;
		}
	int img = gb_image(&b, S, S, px);
	free(px);
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0,1]}],\"nodes\":[{\"mesh\":0}," CAMERA_NODE "],%s,"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":0}]}],"
		 "\"samplers\":[{\"magFilter\":9728,\"minFilter\":9728}],"
		 "\"materials\":[{\"emissiveFactor\":[2,2,2],\"emissiveTexture\":{\"index\":0}}],"
		 "\"textures\":[{\"source\":%d,\"sampler\":0}]",
		 CAMERA_DOWN, attrs, idx, img);
	struct lm_scene *s = gb_load(&b, body, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(bv, "bvh: %s", err);
	struct vpl_ctx c = { .s = s, .b = bv, .radius = 2.0f, .seed = 5 };
	c.eps = lm_surface_epsilon(s);
	struct lm_sky sky = { 0 };
	LM_CHECK(lmi_vpl_build_emitters(&c, &sky) == 0 && c.nem == 1, "emitters");
	double want = PI * 2.0 * 4.0 * LIT / S, P = lmi_vpl_area_power(&c);
	enum { N = 12000 };
	int off = 0, zero = 0;
	double sum = 0, lo = 1e30, hi = 0;
	lm_rng r;
	for (int i = 0; i < N; i++) {
		float o[3], d[3], flux[3];
		lm_rng_seed(&r, 17, (uint64_t)i);
		zero += !lmi_vpl_particle_start(&c, &r, o, d, flux);
		off += (o[0] + 1) * 0.5f * S >= LIT + 1e-3f;
		double f = (flux[0] + flux[1] + flux[2]) / 3;
		sum += f;
		lo = f < lo ? f : lo;
		hi = f > hi ? f : hi;
	}
	struct lm_vpl dv[400];
	lmi_vpl_direct_area(&c, 400, dv);
	int doff = 0;
	for (int k = 0; k < 400; k++)
		doff += (dv[k].pos[0] + 1) * 0.5f * S >= LIT + 1e-3f;
	LM_NOTE("512x512 stripe: area power %.4f (want %.4f), %d of %d origins off the stripe (%d "
		"without flux), flux %.4f..%.4f mean %.4f; %d of 400 direct samples off it", P, want,
		off, N, zero, lo, hi, sum / N, doff);
	LM_CHECK(off == 0 && zero == 0 && doff == 0, "%d origins, %d direct samples off the stripe",
		 off, doff);
	LM_CHECK(fabs(sum / N / want - 1) < 0.02 && hi / lo - 1 < 0.01, "flux %g..%g, mean %g, want %g",
		 lo, hi, sum / N, want);
	lmi_vpl_emitters_free(&c);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

/* The same screen through the shadow-map oracle (the depth pass's alpha
 * test): an oblique sun (ortho map) and a point light above (cube map)
 * light the floor through the holes as the ray oracle does, entry by
 * entry but for the maps' texel-wide edges. */
LM_TEST(material_alpha_mask_shadow_maps)
{
	char err[512] = "";
	struct lm_scene *s = alpha_scene("MASK", err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	struct lm_gbuffer *g = bv ? lm_gbuffer_create(s, bv, NULL, NULL, 64, 64, err, sizeof(err)) : NULL;
	struct lm_gl *gl = g ? lm_gl_create(LM_GL_AUTO, err, sizeof(err)) : NULL;
	LM_CHECK(gl, "setup: %s", err);
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = s, .bvh = bv,
				    .dmin = 1e-3f, .cube_size = 512 };
	struct lm_oracle *rt = lm_oracle_create(&d, err, sizeof(err));
	d.visibility = LM_VIS_SHADOWMAP;
	d.gl = gl;
	struct lm_oracle *sm = rt ? lm_oracle_create(&d, err, sizeof(err)) : NULL;
	LM_CHECK(sm && lm_oracle_set_gbuffer(rt, g) == 0 && lm_oracle_set_gbuffer(sm, g) == 0,
		 "oracles: %s", err);
	struct lm_vpl v[2];
	memset(v, 0, sizeof(v));
	v[0] = sun_up(1.0f);
	v[0].nrm[0] = 0.3f;
	v[0].nrm[2] = 0.2f;
	lm_normalize(v[0].nrm);
	v[1].type = LM_VPL_OMNI;
	v[1].pos[0] = 0.2f;
	v[1].pos[1] = 2.0f;
	v[1].pos[2] = 0.1f;
	v[1].nrm[1] = -1;
	v[1].power[0] = v[1].power[1] = v[1].power[2] = 4.0f;
	v[1].cos_outer = v[1].cos_inner = -2.0f;
	lm_oracle_set_vpls(rt, v, 2);
	lm_oracle_set_vpls(sm, v, 2);
	float *a = malloc(64 * 64 * 3 * sizeof(float)), *b = malloc(64 * 64 * 3 * sizeof(float));
	float one[3] = { 1, 1, 1 };
	for (uint32_t j = 0; j < 2; j++) {
		lm_oracle_clear(rt);
		lm_oracle_clear(sm);
		LM_CHECK(lm_oracle_add_columns(rt, &j, one, 1) == 0 && lm_oracle_add_columns(sm, &j, one, 1) == 0,
			 "columns");
		LM_CHECK(lm_oracle_read_image(rt, a) == 0 && lm_oracle_read_image(sm, b) == 0, "read");
		int floor = 0, through = 0, agree = 0, lit_through = 0;
		for (size_t i = 0; i < 64 * 64; i++) {
			const struct lm_gather *p = &g->points[i];
			if (!g->valid[i] || p->pos[1] > 0.25f)
				continue;
			floor++;
			/* does the light's ray from this floor point cross the screen? */
			float dir[3];
			if (j == 0)
				memcpy(dir, v[0].nrm, sizeof(dir));
			else
				for (int k = 0; k < 3; k++)
					dir[k] = v[1].pos[k] - p->pos[k];
			float t = (0.5f - p->pos[1]) / dir[1];
			float x = p->pos[0] + t * dir[0], z = p->pos[2] + t * dir[2];
			if (fabsf(x) >= 1 || fabsf(z) >= 1)
				continue;
			through++;
			int lr = a[3 * i] > 0, ls = b[3 * i] > 0;
			agree += lr == ls;
			lit_through += ls;
		}
		LM_NOTE("%s: %d floor pixels, %d behind the screen: %d lit through its holes by the "
			"shadow maps, %d agree with the rays",
			j ? "point light (cube map)" : "sun (ortho map)", floor, through, lit_through, agree);
		LM_CHECK(through > 200, "only %d floor pixels behind the screen", through);
		LM_CHECK(agree >= 0.95 * through, "shadow maps agree with rays on %d of %d", agree, through);
		/* the camera sees the floor through the holes, so most of these
		 * are lit; a solid screen (no alpha test) would shadow them all */
		LM_CHECK(lit_through > 0.3 * through, "%d of %d lit through the holes", lit_through,
			 through);
	}
	free(a);
	free(b);
	lm_oracle_destroy(sm);
	lm_oracle_destroy(rt);
	lm_gl_destroy(gl);
	lm_gbuffer_free(g);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}
