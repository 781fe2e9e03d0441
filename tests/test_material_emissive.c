/* test_material_emissive.c -- glTF emissive textures lighting the scene
 * (issue 34): the lit texels emit, light sampling and particle starts
 * follow the texture (nearest, bilinear, and by blocks for a large
 * one).  Every input is a glTF written with tests/material_fixture.c. */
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

/* c over s's BVH (*bv, the caller's to destroy) and its one emitter
 * (the emissive square, no sky), radius 2, seed 5; -1 with why ("bvh:
 * ..." or "emitters") on failure. */
static int emitter_ctx(struct lm_scene *s, struct vpl_ctx *c, struct lm_bvh **bv, char *why,
		       size_t n)
{
	char err[512] = "";
	*c = (struct vpl_ctx){ .s = s, .radius = 2.0f, .seed = 5 };
	if (!(c->b = *bv = lm_bvh_create(s, err, sizeof(err)))) {
		snprintf(why, n, "bvh: %s", err);
		return -1;
	}
	c->eps = lm_surface_epsilon(s);
	struct lm_sky sky = { 0 };
	if (lmi_vpl_build_emitters(c, &sky) == 0 && c->nem == 1)
		return 0;
	snprintf(why, n, "emitters");
	return -1;
}

/* n particle starts from c's emitters (particle i from stream i of
 * seed): their origins in o (3 n floats), how many had no flux, and the
 * flux (each the mean of its channels) summed, least and most. */
struct starts {
	int zero;
	double sum, lo, hi;
};

static struct starts particle_starts(const struct vpl_ctx *c, uint64_t seed, int n, float *o)
{
	struct starts st = { .lo = 1e30 };
	lm_rng r;
	for (int i = 0; i < n; i++) {
		float d[3], flux[3];
		lm_rng_seed(&r, seed, (uint64_t)i);
		st.zero += !lmi_vpl_particle_start(c, &r, o + 3 * i, d, flux);
		double f = (flux[0] + flux[1] + flux[2]) / 3;
		st.sum += f;
		st.lo = f < st.lo ? f : st.lo;
		st.hi = f > st.hi ? f : st.hi;
	}
	return st;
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
	struct vpl_ctx c;
	struct lm_bvh *bv = NULL;
	LM_CHECK(emitter_ctx(s, &c, &bv, err, sizeof(err)) == 0, "%s", err);
	double full = PI * 2.0 * 4.0, frac = lit / 64.0, P = lmi_vpl_area_power(&c);
	LM_CHECK(fabs(P / full - frac) < (mag == 9728 ? 1e-5 : 0.02), "area power %.5f of %.5f, want %.5f",
		 P / full, full, frac);
	enum { N = 24000 };
	static float org[3 * N];
	struct starts st = particle_starts(&c, 11, N, org);
	int hits[64] = { 0 }, black = 0, zero = st.zero;
	double sum = st.sum, lo = st.lo, hi = st.hi;
	for (int i = 0; i < N; i++) {
		const float *o = org + 3 * i;
		int tx = (int)((o[0] + 1) * 4), ty = (int)((o[2] + 1) * 4);
		tx = tx < 0 ? 0 : tx > 7 ? 7 : tx;
		ty = ty < 0 ? 0 : ty > 7 ? 7 : ty;
		hits[ty * 8 + tx]++;
		black += px[4 * (ty * 8 + tx)] == 0;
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
	struct vpl_ctx c;
	struct lm_bvh *bv = NULL;
	LM_CHECK(emitter_ctx(s, &c, &bv, err, sizeof(err)) == 0, "%s", err);
	double want = PI * 2.0 * 4.0 * LIT / S, P = lmi_vpl_area_power(&c);
	enum { N = 12000 };
	static float org[3 * N];
	struct starts st = particle_starts(&c, 17, N, org);
	int off = 0, zero = st.zero;
	double sum = st.sum, lo = st.lo, hi = st.hi;
	for (int i = 0; i < N; i++)
		off += (org[3 * i] + 1) * 0.5f * S >= LIT + 1e-3f;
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
