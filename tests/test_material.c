/* test_material.c -- glTF materials beyond the factors (issue 34): the
 * specification's defaults without pbrMetallicRoughness, the
 * metallicRoughness texture, COLOR_0, normal maps (with and without
 * TANGENT), sampler wrap modes and mipmaps and KHR_texture_transform;
 * alpha MASK (test_material_alpha.c) and emissive textures
 * (test_material_emissive.c) have their own files.  Every input is a
 * glTF written here (tests/material_fixture.c): a
 * unit quad in y = 0 facing +Y (uv = ((x + 1) / 2, (z + 1) / 2)), PNG
 * textures encoded with libspng. */
#include "test.h"
#include "material_fixture.h"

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
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* A gather point's direct sun value (the matrix element, no shadow). */
static float shade_sun(const struct lm_gather *g, float E)
{
	struct lm_vpl v = sun_up(E);
	float out[3], dir[3], dist;
	lm_shade(g, &v, 1e-3f, out, dir, &dist);
	return out[0];
}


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
