/* test_shade_halves.c -- lm_shade split in two for the ray oracle
 * (shade.c): its halves, its batched light tests and its column of values
 * against lm_shade as one function, pair by pair, bit for bit. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "gl.h"
#include "oracle.h"
#include "scene.h"
#include "shade.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* lm_shade as one function, as it was before the ray oracle split it in
 * two (shade.c): the reference the halves must match bit for bit. */
static int shade_whole(const struct lm_gather *g, const struct lm_vpl *v, float dmin,
		       float out[3], float dir[3], float *dist)
{
	float f[3], inten[3];
	out[0] = out[1] = out[2] = 0.0f;
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL) {
		memcpy(dir, v->nrm, 3 * sizeof(float));
		*dist = INFINITY;
		float cx = lm_dot(g->nrm, dir);
		if (cx <= 0.0f)
			return 0;
		lm_brdf(g->nrm, dir, g->wo, g->kd, g->ks, g->alpha, f);
		for (int c = 0; c < 3; c++)
			out[c] = f[c] * v->power[c] * cx;
		return 1;
	}
	float d[3] = { v->pos[0] - g->pos[0], v->pos[1] - g->pos[1], v->pos[2] - g->pos[2] };
	float d2 = lm_dot(d, d), len = sqrtf(d2);
	if (len <= 0.0f)
		return 0;
	for (int a = 0; a < 3; a++)
		dir[a] = d[a] / len;
	*dist = len;
	float cx = lm_dot(g->nrm, dir);
	if (cx <= 0.0f)
		return 0;
	float wl[3] = { -dir[0], -dir[1], -dir[2] };
	if (type == LM_VPL_OMNI) {
		float att = 1.0f;
		if (v->cos_outer >= -1.0f) {
			float cd = lm_dot(v->nrm, wl), span = v->cos_inner - v->cos_outer;
			float t = (cd - v->cos_outer) * (1.0f / (span > 0.001f ? span : 0.001f));
			t = t < 0.0f ? 0.0f : t > 1.0f ? 1.0f : t;
			att = t * t;
		}
		if (att <= 0.0f)
			return 0;
		for (int c = 0; c < 3; c++)
			inten[c] = v->power[c] * att;
	} else {
		float cy = lm_dot(v->nrm, wl), fy[3];
		if (cy <= 0.0f)
			return 0;
		lm_brdf(v->nrm, v->wi, wl, v->kd, v->ks, v->alpha, fy);
		for (int c = 0; c < 3; c++)
			inten[c] = v->power[c] * fy[c] * cy;
	}
	lm_brdf(g->nrm, dir, g->wo, g->kd, g->ks, g->alpha, f);
	float geo = cx / (d2 > dmin * dmin ? d2 : dmin * dmin);
	for (int c = 0; c < 3; c++)
		out[c] = f[c] * inten[c] * geo;
	return 1;
}

/* A random gather point and VPL of the given type; every fourth pair puts
 * the light within a hair of the point's tangent plane (or the point of
 * the VPL's), where the quick rejection of lm_shade_test_points/_lights
 * must leave the decision to the full test. */
static void random_pair(lm_rng *rng, int it, int type, struct lm_gather *g, struct lm_vpl *v)
{
	memset(g, 0, sizeof(*g));
	memset(v, 0, sizeof(*v));
	for (int a = 0; a < 3; a++) {
		g->pos[a] = 2.0f * lm_rng_float(rng) - 1.0f;
		g->nrm[a] = lm_rng_float(rng) - 0.5f;
		g->wo[a] = lm_rng_float(rng) - 0.5f;
		v->pos[a] = 4.0f * lm_rng_float(rng) - 2.0f;
		v->nrm[a] = lm_rng_float(rng) - 0.5f;
		v->wi[a] = lm_rng_float(rng) - 0.5f;
		v->power[a] = lm_rng_float(rng);
		g->kd[a] = lm_rng_float(rng);
		v->kd[a] = lm_rng_float(rng);
		g->ks[a] = it % 3 ? 0.04f + 0.9f * lm_rng_float(rng) : 0.0f;
		v->ks[a] = it % 5 ? 0.04f + 0.9f * lm_rng_float(rng) : 0.0f;
	}
	lm_normalize(g->nrm);
	lm_normalize(g->wo);
	lm_normalize(v->nrm);
	lm_normalize(v->wi);
	g->alpha = lm_roughness_alpha(lm_rng_float(rng));
	v->alpha = lm_roughness_alpha(lm_rng_float(rng));
	v->type = (float)type;
	if (type == LM_VPL_OMNI && it % 2) {
		v->cos_outer = 0.3f;
		v->cos_inner = 0.7f;
	} else if (type == LM_VPL_OMNI) {
		v->cos_outer = v->cos_inner = -2.0f;
	}
	if (it % 4 == 1 && type != LM_VPL_DIRECTIONAL) {
		/* v in g's tangent plane, off by 1e-7 .. 1e-5 of the distance */
		const float *n = it % 8 == 1 ? g->nrm : v->nrm;
		float d[3] = { v->pos[0] - g->pos[0], v->pos[1] - g->pos[1], v->pos[2] - g->pos[2] };
		float t = lm_dot(n, d), off = (lm_rng_float(rng) - 0.5f) * 2e-5f * sqrtf(lm_dot(d, d));
		for (int a = 0; a < 3; a++)
			v->pos[a] -= (t - off) * n[a];
	}
	if (it % 1000 == 7) /* a light on the point itself: no direction */
		memcpy(v->pos, g->pos, sizeof(v->pos));
}

/* lm_shade_test + lm_shade_value (the ray oracle's halves: the geometry,
 * then the BRDFs for the unblocked rays only) and lm_shade against the
 * one-piece shade_whole, bit for bit, on random pairs of every VPL type: glossy and Lambertian oriented
 * VPLs, point and spot lights, directional lights, glossy and Lambertian
 * gather points, facing towards and away from each other. */
LM_TEST(shade_halves_match_whole)
{
	lm_rng rng;
	lm_rng_seed(&rng, 37, 1);
	size_t lit[3] = { 0 }, unlit[3] = { 0 }, differ = 0;
	for (int it = 0; it < 200000; it++) {
		struct lm_gather g = { 0 };
		struct lm_vpl v = { 0 };
		for (int a = 0; a < 3; a++) {
			g.pos[a] = 2.0f * lm_rng_float(&rng) - 1.0f;
			g.nrm[a] = lm_rng_float(&rng) - 0.5f;
			g.wo[a] = lm_rng_float(&rng) - 0.5f;
			v.pos[a] = 4.0f * lm_rng_float(&rng) - 2.0f;
			v.nrm[a] = lm_rng_float(&rng) - 0.5f;
			v.wi[a] = lm_rng_float(&rng) - 0.5f;
			v.power[a] = lm_rng_float(&rng);
			g.kd[a] = lm_rng_float(&rng);
			v.kd[a] = lm_rng_float(&rng);
			g.ks[a] = it % 3 ? 0.04f + 0.9f * lm_rng_float(&rng) : 0.0f;
			v.ks[a] = it % 5 ? 0.04f + 0.9f * lm_rng_float(&rng) : 0.0f;
		}
		lm_normalize(g.nrm);
		lm_normalize(g.wo);
		lm_normalize(v.nrm);
		lm_normalize(v.wi);
		g.alpha = lm_roughness_alpha(lm_rng_float(&rng));
		v.alpha = lm_roughness_alpha(lm_rng_float(&rng));
		int type = it % 3;
		v.type = (float)type;
		if (type == LM_VPL_OMNI) {
			int spot = it % 2;
			v.cos_outer = spot ? 0.3f : -2.0f;
			v.cos_inner = spot ? 0.7f : -2.0f;
		}
		if (it % 1000 == 7) /* a light on the point itself: no direction */
			memcpy(v.pos, g.pos, sizeof(v.pos));
		float dmin = it % 2 ? 0.5f : 1e-3f;
		float out[3], dir[3], dist, half[3] = { 0, 0, 0 };
		float o2[3], dir2[3], dist2;
		int whole = shade_whole(&g, &v, dmin, out, dir, &dist);
		int api = lm_shade(&g, &v, dmin, o2, dir2, &dist2);
		struct lm_shade_geo s;
		int test = lm_shade_test(&g, &v, &s);
		if (test)
			lm_shade_value(&g, &v, dmin, &s, half);
		int same = test == whole && api == whole && !memcmp(out, half, sizeof(out)) &&
			   !memcmp(out, o2, sizeof(out));
		if (whole)
			same = same && !memcmp(dir, s.dir, sizeof(dir)) && dist == s.dist &&
			       !memcmp(dir, dir2, sizeof(dir)) && dist == dist2;
		differ += !same;
		(whole ? lit : unlit)[type]++;
	}
	LM_NOTE("lit/unlit: oriented %zu/%zu, omni %zu/%zu, directional %zu/%zu", lit[0],
		unlit[0], lit[1], unlit[1], lit[2], unlit[2]);
	for (int t = 0; t < 3; t++)
		LM_CHECK(lit[t] > 1000 && unlit[t] > 1000, "type %d: %zu lit, %zu unlit", t, lit[t],
			 unlit[t]);
	LM_CHECK(differ == 0, "%zu of 200000 pairs differ from the one-piece lm_shade", differ);
}

/* lm_shade_test_points (one light, a column's points) and
 * lm_shade_test_lights (one point, a row's lights) against shade_whole,
 * pair by pair, bit for bit, on batches of 64 with a quarter of the pairs
 * within a hair of a tangent plane. */
LM_TEST(shade_batch_tests_match_whole)
{
	enum { B = 64, ITERS = 3000 };
	lm_rng rng;
	lm_rng_seed(&rng, 37, 2);
	struct lm_gather g[B];
	struct lm_vpl v[B];
	struct lm_shade_geo geo[B];
	uint32_t cand[B], lit[B];
	size_t differ = 0, nlit = 0, total = 0, grazing_lit = 0, grazing_unlit = 0;
	for (int it = 0; it < ITERS; it++) {
		int type = it % 3, rows = it % 2;
		for (int q = 0; q < B; q++) {
			random_pair(&rng, it * B + q, type, &g[q], &v[q]);
			if (rows)
				g[q] = g[0]; /* one point, B lights */
			else
				v[q] = v[0]; /* one light, B points */
			cand[q] = (uint32_t)(B - 1 - q); /* in reverse, to check the indices */
		}
		size_t r = rows ? lm_shade_test_lights(&g[0], v, B, geo, lit)
				: lm_shade_test_points(&v[0], g, cand, B, geo, lit);
		size_t t = 0;
		for (int i = 0; i < B; i++) {
			int q = rows ? i : (int)cand[i];
			float out[3], dir[3], dist, val[3];
			int whole = shade_whole(&g[q], &v[q], 0.01f, out, dir, &dist);
			int grazing = ((it * B + q) % 4) == 1;
			grazing_lit += grazing && whole;
			grazing_unlit += grazing && !whole;
			total++;
			if (!whole) {
				differ += t < r && lit[t] == (uint32_t)q;
				continue;
			}
			nlit++;
			if (t >= r || lit[t] != (uint32_t)q) {
				differ++;
				continue;
			}
			lm_shade_value(&g[q], &v[q], 0.01f, &geo[t], val);
			differ += memcmp(val, out, sizeof(val)) || memcmp(dir, geo[t].dir, sizeof(dir)) ||
				  dist != geo[t].dist;
			t++;
		}
		differ += t != r;
	}
	LM_NOTE("%zu pairs, %zu lit; near a tangent plane %zu lit, %zu not", total, nlit,
		grazing_lit, grazing_unlit);
	LM_CHECK(nlit > total / 10 && grazing_lit > 1000 && grazing_unlit > 1000,
		 "too few of a kind: %zu lit, grazing %zu lit / %zu not", nlit, grazing_lit,
		 grazing_unlit);
	LM_CHECK(differ == 0, "%zu answers differ from the one-piece lm_shade", differ);
}

/* lm_shade_values_column (four pairs at a time on SSE lanes) against
 * lm_shade_value pair by pair, bit for bit: one light of each type (glossy
 * and Lambertian oriented VPLs, point and spot lights, directional) against
 * batches of 1 .. 64 lit points, glossy and Lambertian. */
LM_TEST(shade_values_column_match)
{
	enum { B = 64 };
	lm_rng rng;
	lm_rng_seed(&rng, 37, 3);
	struct lm_gather g[B];
	struct lm_vpl v[B];
	struct lm_shade_geo geo[B];
	uint32_t idx[B];
	float out[B][3];
	size_t differ = 0, pairs = 0, types[3] = { 0 };
	for (int it = 0; it < 4000; it++) {
		int type = it % 3;
		size_t n = 0, want = 1 + (size_t)(it % B);
		struct lm_vpl light;
		for (int tries = 0; n < want && tries < 40 * B; tries++) {
			random_pair(&rng, it * 7 + tries, type, &g[n], &v[n]);
			if (n == 0)
				light = v[0];
			if (lm_shade_test(&g[n], &light, &geo[n])) {
				idx[n] = (uint32_t)n;
				n++;
			}
		}
		/* the points in another order, as the oracle's unblocked pixels */
		for (size_t i = 0; i + 1 < n; i += 2) {
			uint32_t t = idx[i];
			idx[i] = idx[i + 1];
			idx[i + 1] = t;
			struct lm_shade_geo s = geo[i];
			geo[i] = geo[i + 1];
			geo[i + 1] = s;
		}
		lm_shade_values_column(&light, g, idx, geo, n, it % 2 ? 0.5f : 1e-3f, out);
		for (size_t i = 0; i < n; i++) {
			float one[3];
			lm_shade_value(&g[idx[i]], &light, it % 2 ? 0.5f : 1e-3f, &geo[i], one);
			differ += memcmp(one, out[i], sizeof(one)) != 0;
		}
		pairs += n;
		types[type] += n;
	}
	LM_NOTE("%zu pairs: oriented %zu, omni %zu, directional %zu", pairs, types[0], types[1],
		types[2]);
	for (int t = 0; t < 3; t++)
		LM_CHECK(types[t] > 10000, "type %d: only %zu pairs", t, types[t]);
	LM_CHECK(differ == 0, "%zu of %zu values differ from lm_shade_value", differ, pairs);
}

