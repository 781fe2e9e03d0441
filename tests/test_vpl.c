/* test_vpl.c -- VPL tracing: direct samples conserve the lights' power,
 * punctual lights convert field by field, the sky sums to pi L, the set is
 * a function of the seed, and indirect flux in a closed box follows the
 * geometric series of its albedo. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "gbuffer.h"
#include "oracle.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

static double mean3d(const float *v)
{
	return ((double)v[0] + v[1] + v[2]) / 3.0;
}

LM_TEST(vpl_area_energy)
{
	char err[256] = "";
	const float h = 1.5f, a = 0.4f, L = 3.0f;
	struct lm_scene *s = lm_fix_plane_area(2.0f, 0.5f, h, a, L, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_vpl_params p = { .count = 1000, .seed = 9, .direct_fraction = 0.5f };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v, "vpl: %s", err);
	LM_CHECK(v->ndirect == 500 && v->count == 1000, "direct %zu of %zu", v->ndirect, v->count);
	double want = PI * L * 4.0 * a * a, sum = 0.0;
	float eps = lm_surface_epsilon(s);
	for (size_t i = 0; i < v->ndirect; i++) {
		const struct lm_vpl *x = &v->vpls[i];
		LM_CHECK((int)x->type == LM_VPL_ORIENTED && x->nrm[1] < -0.9999f && x->kd[0] == 1.0f &&
				 x->ks[0] == 0.0f,
			 "area sample %zu: type %g nrm.y %g", i, (double)x->type, (double)x->nrm[1]);
		LM_CHECK(fabsf(x->pos[1] - (h - eps)) < 1e-5f && fabsf(x->pos[0]) <= a &&
				 fabsf(x->pos[2]) <= a,
			 "area sample %zu off the light", i);
		sum += mean3d(x->power);
	}
	double e = fabs(sum - want) / want;
	LM_NOTE("area light: direct VPLs carry %.6g W of %.6g (%.2e); emitted_power %.6g", sum, want,
		e, v->emitted_power);
	LM_CHECK(e < 0.01, "direct power %g, emitted %g", sum, want);
	LM_CHECK(fabs(v->emitted_power - want) / want < 1e-5, "emitted_power %g", v->emitted_power);
	/* the open plane: particles lost to the sky, so no more than emitted reaches it */
	double ind = 0.0;
	for (size_t i = v->ndirect; i < v->count; i++)
		ind += mean3d(v->vpls[i].power);
	LM_CHECK(v->particles > 0 && ind > 0.0 && ind < want, "indirect %g of %g", ind, want);
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(vpl_punctual_lights)
{
	char err[256] = "";
	struct lm_scene *s = lm_fix_plane_point(2.0f, 0.5f, 1.0f, 5.0f, 0, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_light spot = { .type = LM_LIGHT_SPOT, .position = { 0.5f, 1, 0 },
				 .direction = { 0, -1, 0 }, .color = { 1, 2, 3 },
				 .inner_cone = 0.2f, .outer_cone = 0.6f };
	struct lm_light dir = { .type = LM_LIGHT_DIRECTIONAL, .direction = { 0, -1, 0 },
				.color = { 2, 2, 2 } };
	LM_CHECK(lm_fix_light(s, &spot) == 0 && lm_fix_light(s, &dir) == 0, "lights");
	struct lm_sky sky = { .has_sun = 1, .sun_direction = { 0, 0.6f, 0.8f },
			      .sun_irradiance = { 4, 4, 4 } };
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_vpl_params p = { .count = 200, .seed = 2, .sky = &sky };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v, "vpl: %s", err);
	LM_CHECK(v->ndirect == 4 && v->count == 200, "direct %zu, count %zu", v->ndirect, v->count);
	const struct lm_vpl *pt = &v->vpls[0], *sp = &v->vpls[1], *dl = &v->vpls[2], *sun = &v->vpls[3];
	LM_CHECK((int)pt->type == LM_VPL_OMNI && pt->power[0] == 5.0f && pt->pos[1] == 1.0f &&
			 pt->cos_outer < -1.0f,
		 "point light VPL");
	LM_CHECK((int)sp->type == LM_VPL_OMNI && sp->power[2] == 3.0f && sp->nrm[1] == -1.0f &&
			 fabsf(sp->cos_outer - cosf(0.6f)) < 1e-6f &&
			 fabsf(sp->cos_inner - cosf(0.2f)) < 1e-6f,
		 "spot VPL cos %g %g", (double)sp->cos_outer, (double)sp->cos_inner);
	LM_CHECK((int)dl->type == LM_VPL_DIRECTIONAL && dl->nrm[1] == 1.0f && dl->power[0] == 2.0f,
		 "directional VPL must point towards the light");
	LM_CHECK((int)sun->type == LM_VPL_DIRECTIONAL && fabsf(sun->nrm[2] - 0.8f) < 1e-6f &&
			 sun->power[1] == 4.0f,
		 "sun VPL");
	double want = 5.0 + 2.0 + 2.0 + 4.0;
	LM_CHECK(fabs(v->emitted_power - want) < 1e-6, "emitted_power %g, expected %g",
		 v->emitted_power, want);
	/* luminous weights are fluxes: point 4 pi I; directional E times cross-section */
	float wp = lm_vpl_luminous_weight(pt), wd = lm_vpl_luminous_weight(dl);
	float R = 0.5f * lm_scene_diagonal(s);
	LM_CHECK(fabsf(wp - 4.0f * (float)PI * 5.0f) < 1e-3f, "point weight %g", (double)wp);
	LM_CHECK(fabsf(wd - 2.0f * (float)PI * R * R) < 1e-3f * wd, "directional weight %g",
		 (double)wd);
	for (size_t i = v->ndirect; i < v->count; i++)
		LM_CHECK(v->vpls[i].pos[1] < 0.01f && v->vpls[i].nrm[1] > 0.99f,
			 "bounce VPL %zu not on the plane", i);
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* A uniform sky of radiance L gives irradiance pi L on an open upward
 * surface: the sky samples' sum, and through the oracle rho * L. */
LM_TEST(vpl_sky_irradiance)
{
	char err[256] = "";
	const float rho = 0.5f;
	struct lm_scene *s = lm_fix_plane_point(2.0f, rho, 1.0f, 0.0f, 0, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_sky sky = { .has_sky = 1, .sky_radiance = { 0.5f, 1.0f, 2.0f } };
	struct lm_vpl_params p = { .count = 2000, .seed = 4, .direct_fraction = 0.5f, .sky = &sky };
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v, "vpl: %s", err);
	LM_CHECK(v->ndirect == 1000, "sky samples %zu", v->ndirect);
	double E = 0.0;
	for (size_t i = 0; i < v->ndirect; i++) {
		LM_CHECK((int)v->vpls[i].type == LM_VPL_DIRECTIONAL && v->vpls[i].nrm[1] >= 0.0f,
			 "sky sample %zu", i);
		E += v->vpls[i].power[1] * v->vpls[i].nrm[1];
	}
	double e = fabs(E - PI) / PI;
	LM_NOTE("sky: sum of 1000 samples %.5f, pi L %.5f (%.2e)", E, PI, e);
	LM_CHECK(e < 0.01, "sky irradiance %g, expected %g", E, PI);
	struct lm_gather gp;
	float pos[3] = { 0.3f, lm_surface_epsilon(s), 0.2f }, up[3] = { 0, 1, 0 };
	lm_fix_gather(&gp, pos, up, NULL, rho);
	struct lm_gbuffer *g = lm_fix_gbuffer(&gp, 1);
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = s, .bvh = b, .dmin = 1e-3f };
	struct lm_oracle *o = lm_oracle_create(&d, err, sizeof(err));
	LM_CHECK(g && o, "oracle: %s", err);
	LM_CHECK(lm_oracle_set_gbuffer(o, g) == 0 && lm_oracle_set_vpls(o, v->vpls, v->ndirect) == 0,
		 "set");
	float *row = malloc(sizeof(float) * 3 * v->ndirect);
	uint32_t pix = 0;
	LM_CHECK(lm_oracle_rows(o, &pix, 1, row) == 0, "rows");
	double red = 0.0;
	for (size_t j = 0; j < v->ndirect; j++)
		red += row[3 * j];
	LM_CHECK(fabs(red - rho * 0.5) / (rho * 0.5) < 0.01, "sky radiance off the plane %g, expected %g",
		 red, rho * 0.5);
	free(row);
	lm_oracle_destroy(o);
	lm_gbuffer_free(g);
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(vpl_deterministic)
{
	char err[256] = "";
	struct lm_scene *s = lm_fix_box(0.6f, 1.0f, 4.0f, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_vpl_params p = { .count = 3000, .seed = 7 };
	struct lm_vpl_set *v1 = lm_vpl_trace(s, b, &p, err, sizeof(err));
	struct lm_vpl_set *v2 = lm_vpl_trace(s, b, &p, err, sizeof(err));
	p.seed = 8;
	struct lm_vpl_set *v3 = lm_vpl_trace(s, b, &p, err, sizeof(err));
	LM_CHECK(v1 && v2 && v3, "vpl: %s", err);
	LM_CHECK(v1->count == 3000 && v2->count == 3000 && v3->count == 3000, "counts");
	LM_CHECK(v1->particles == v2->particles && v1->ndirect == v2->ndirect, "same seed, other shape");
	LM_CHECK(!memcmp(v1->vpls, v2->vpls, v1->count * sizeof(struct lm_vpl)),
		 "same seed, different VPLs");
	LM_CHECK(memcmp(v1->vpls + v1->ndirect, v3->vpls + v3->ndirect,
			(v1->count - v1->ndirect) * sizeof(struct lm_vpl)) != 0 &&
			 memcmp(v1->vpls + 1, v3->vpls + 1, sizeof(struct lm_vpl)) != 0,
		 "different seeds, identical VPLs");
	lm_vpl_set_free(v1);
	lm_vpl_set_free(v2);
	lm_vpl_set_free(v3);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* Closed Lambert box of albedo rho with a point light: every particle
 * hits, survives each bounce with q = rho and keeps its flux, so the
 * indirect VPLs sum to Phi (1 - rho^B) / (1 - rho) over B = 8 bounces and
 * their reflected flux (luminous weight) to rho times that, below Phi. */
LM_TEST(vpl_indirect_closed_box)
{
	char err[256] = "";
	const float rho = 0.4f, I = 1.0f;
	struct lm_scene *s = lm_fix_box(rho, I, 0.0f, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_vpl_params p = { .count = 20000, .seed = 11 };
	double t0 = lm_now();
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &p, err, sizeof(err));
	double dt = lm_now() - t0;
	LM_CHECK(v, "vpl: %s", err);
	LM_CHECK(v->ndirect == 1 && v->count == 20000, "direct %zu count %zu", v->ndirect, v->count);
	double phi = 4.0 * PI * I, flux = 0.0, refl = 0.0;
	for (size_t i = 1; i < v->count; i++) {
		const struct lm_vpl *x = &v->vpls[i];
		LM_CHECK((int)x->type == LM_VPL_ORIENTED && fabsf(x->pos[0]) < 1.0f &&
				 fabsf(x->pos[1]) < 1.0f && fabsf(x->pos[2]) < 1.0f,
			 "bounce VPL %zu outside the box", i);
		/* the normal faces into the box, towards where the particle came from */
		LM_CHECK(lm_dot(x->nrm, x->wi) > 0.0f && lm_dot(x->nrm, x->pos) < 0.0f,
			 "bounce VPL %zu faces the wrong way", i);
		flux += mean3d(x->power);
		refl += lm_vpl_luminous_weight(x);
	}
	double series = (1.0 - pow(rho, 8)) / (1.0 - rho);
	double e = fabs(flux - phi * series) / (phi * series);
	LM_NOTE("closed box: %zu particles, %.3f VPLs each (expected %.3f), deposited flux %.4f "
		"(expected %.4f, %.2f %%), reflected %.4f of emitted %.4f; %.3fs",
		v->particles, (double)(v->count - 1) / v->particles, series, flux, phi * series,
		100 * e, refl, phi, dt);
	LM_CHECK(e < 0.03, "deposited flux %g, expected %g", flux, phi * series);
	LM_CHECK(refl < phi, "reflected flux %g above emitted %g", refl, phi);
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

LM_TEST(vpl_rejects_bad_params)
{
	char err[256] = "";
	struct lm_scene *s = lm_fix_plane_point(2.0f, 0.5f, 1.0f, 1.0f, 0, err, sizeof(err));
	LM_CHECK(s, "scene: %s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "bvh: %s", err);
	struct lm_vpl_params p = { .count = 100, .direct_fraction = 1.5f };
	LM_CHECK(!lm_vpl_trace(s, b, &p, err, sizeof(err)) && err[0], "direct_fraction 1.5 accepted");
	p.direct_fraction = 0.0f;
	p.max_bounces = -1;
	LM_CHECK(!lm_vpl_trace(s, b, &p, err, sizeof(err)), "max_bounces -1 accepted");
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* The Morton order: a permutation, directional lights last in index order,
 * and consecutive lights much closer than in trace order. */
LM_TEST(vpl_spatial_order)
{
	enum { N = 4000, ND = 100 };
	struct lm_vpl *vp = calloc(N, sizeof(*vp));
	uint32_t *order = malloc(N * sizeof(*order));
	unsigned char *seen = calloc(N, 1);
	lm_rng g;
	lm_rng_seed(&g, 3, 5);
	for (int k = 0; k < N; k++) {
		vp[k].type = k % (N / ND) == 7 ? LM_VPL_DIRECTIONAL : LM_VPL_OMNI;
		for (int a = 0; a < 3; a++)
			vp[k].pos[a] = lm_rng_float(&g) * (a == 1 ? 2.0f : 10.0f) - 3.0f;
	}
	struct lm_vpl_set set = { .vpls = vp, .count = N };
	LM_CHECK(lm_vpl_spatial_order(&set, order) == 0, "order");
	int perm = 1, tail = 1;
	for (int k = 0; k < N; k++) {
		perm &= order[k] < N && !seen[order[k]];
		if (order[k] < N)
			seen[order[k]] = 1;
		if (k >= N - ND)
			tail &= (int)vp[order[k]].type == LM_VPL_DIRECTIONAL &&
				(k == N - ND || order[k] > order[k - 1]);
	}
	LM_CHECK(perm, "not a permutation");
	LM_CHECK(tail, "the directional lights are not last, in index order");
	double dn = 0, dm = 0;
	for (int k = 1; k < N - ND; k++) {
		float a[3], b[3];
		for (int c = 0; c < 3; c++) {
			a[c] = vp[order[k]].pos[c] - vp[order[k - 1]].pos[c];
			b[c] = vp[k].pos[c] - vp[k - 1].pos[c];
		}
		dm += sqrt(lm_dot(a, a));
		dn += sqrt(lm_dot(b, b));
	}
	LM_NOTE("mean step between consecutive lights: %.3f in Morton order, %.3f in index order", dm / (N - ND - 1), dn / (N - ND - 1));
	LM_CHECK(dm < 0.25 * dn, "Morton order should keep neighbours together (%.3f vs %.3f)", dm, dn);
	struct lm_vpl_set none = { .vpls = vp, .count = 0 };
	LM_CHECK(lm_vpl_spatial_order(&none, order) == 0, "an empty set");
	free(vp);
	free(order);
	free(seen);
}
