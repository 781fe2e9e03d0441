/* test_shade.c -- the glTF BRDF (shade.c, shaders/shade.glsl): its
 * directional albedo against a double-precision quadrature of the
 * specification's formulas (a white-furnace test), in C and through the
 * GLSL shaders of the shadow-map oracle (llvmpipe here), and the C and
 * GLSL matrix elements entry by entry. */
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

#define PI 3.14159265358979323846

/* The specification's formulas (Appendix B), written out again here in
 * double, for a white-furnace reference: the directional albedo
 * int f(wi, wo) n.wi dwi of a material (F0 f0, diffuse colour kd, GGX
 * alpha) seen at n.wo = mu.  The specular part is integrated over the
 * half vector with GGX's own distribution as the measure (u -> theta_h:
 * tan^2 = alpha^2 u / (1 - u), a midpoint grid in u and phi), the diffuse
 * part over wi (midpoint grid in cos theta and phi). */
static double spec_fresnel(double f0, double vh)
{
	return f0 + (1.0 - f0) * pow(1.0 - vh, 5.0);
}

static double spec_vis(double a, double nl, double nv)
{
	double a2 = a * a;
	return 0.5 / (nl * sqrt(nv * nv * (1 - a2) + a2) + nv * sqrt(nl * nl * (1 - a2) + a2));
}

static double ref_albedo(double mu, double alpha, double f0, double kd)
{
	double wo[3] = { sqrt(1 - mu * mu), 0, mu };
	const int NU = 3000, NP = 400;
	double spec = 0;
	for (int i = 0; i < NU; i++) {
		double u = (i + 0.5) / NU;
		double t2 = alpha * alpha * u / (1 - u);
		double ch = 1 / sqrt(1 + t2), sh = sqrt(1 - ch * ch);
		for (int j = 0; j < NP; j++) {
			double ph = 2 * PI * (j + 0.5) / NP;
			double h[3] = { sh * cos(ph), sh * sin(ph), ch };
			double vh = wo[0] * h[0] + wo[1] * h[1] + wo[2] * h[2];
			if (vh <= 0)
				continue;
			double nl = 2 * vh * h[2] - wo[2];
			if (nl <= 0)
				continue;
			/* f n.l / p(wi), p(wi) = D n.h / (4 v.h); D cancels */
			spec += spec_fresnel(f0, vh) * spec_vis(alpha, nl, mu) * nl * 4 * vh / ch;
		}
	}
	spec /= (double)NU * NP;
	const int NC = 1000, NQ = 400;
	double diff = 0;
	for (int i = 0; i < NC; i++) {
		double nl = (i + 0.5) / NC, sl = sqrt(1 - nl * nl);
		for (int j = 0; j < NQ; j++) {
			double ph = 2 * PI * (j + 0.5) / NQ;
			double wi[3] = { sl * cos(ph), sl * sin(ph), nl };
			double h[3] = { wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2] };
			double l = sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
			double vh = (wo[0] * h[0] + wo[1] * h[1] + wo[2] * h[2]) / l;
			/* int over dwi = d(cos) dphi: the measure is 2 pi / (NC NQ) */
			diff += kd * (1 - spec_fresnel(0.04, vh)) / PI * nl;
		}
	}
	diff *= 2 * PI / ((double)NC * NQ);
	return spec + diff;
}

/* The directional albedo of a white metal at alpha 1 (closed form). */
static double white_metal_rough1(double mu)
{
	return 1 - mu * log((1 + mu) / mu);
}

/* D of GGX, for the estimator's sampling density. */
static double ggx_d(double a, double nh)
{
	double a2 = a * a, t = nh * nh * (a2 - 1) + 1;
	return nh > 0 ? a2 / (PI * t * t) : 0;
}

/* The renderer's lm_brdf integrated by Monte Carlo: one-sample mixture of
 * GGX half-vector sampling and cosine sampling (balance heuristic), n
 * samples; the estimate and its standard error. */
static void c_albedo(double mu, float rough, float metal, float base, int n, double *est,
		     double *se)
{
	float nrm[3] = { 0, 0, 1 }, wo[3] = { sqrtf(1 - (float)(mu * mu)), 0, (float)mu };
	float kd[3], ks[3], alpha = lm_roughness_alpha(rough);
	for (int c = 0; c < 3; c++) {
		kd[c] = (1 - metal) * base;
		ks[c] = 0.04f * (1 - metal) + base * metal;
	}
	lm_rng r;
	lm_rng_seed(&r, 34, (uint64_t)(mu * 1000) * 7 + (uint64_t)(rough * 100));
	double sum = 0, sum2 = 0;
	for (int i = 0; i < n; i++) {
		double u1 = lm_rng_double(&r), u2 = lm_rng_double(&r), wi[3];
		if (lm_rng_double(&r) < 0.5) {
			double t2 = (double)alpha * alpha * u1 / (1 - u1);
			double ch = 1 / sqrt(1 + t2), sh = sqrt(1 - ch * ch), ph = 2 * PI * u2;
			double h[3] = { sh * cos(ph), sh * sin(ph), ch };
			double vh = wo[0] * h[0] + wo[2] * h[2];
			for (int k = 0; k < 3; k++)
				wi[k] = 2 * vh * h[k] - wo[k];
		} else {
			double cz = sqrt(u1), sz = sqrt(1 - u1), ph = 2 * PI * u2;
			wi[0] = sz * cos(ph);
			wi[1] = sz * sin(ph);
			wi[2] = cz;
		}
		double x = 0;
		if (wi[2] > 0) {
			double h[3] = { wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2] };
			double l = sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
			double nh = h[2] / l, vh = (wo[0] * h[0] + wo[2] * h[2]) / l;
			double p = 0.5 * ggx_d(alpha, nh) * nh / (4 * vh) + 0.5 * wi[2] / PI;
			float wif[3] = { (float)wi[0], (float)wi[1], (float)wi[2] }, f[3];
			lm_normalize(wif);
			lm_brdf(nrm, wif, wo, kd, ks, alpha, f);
			x = f[0] * wi[2] / p;
		}
		sum += x;
		sum2 += x * x;
	}
	*est = sum / n;
	*se = sqrt(fmax(0, sum2 / n - *est * *est) / n);
}

LM_TEST(shade_ggx_furnace_c)
{
	static const float roughs[] = { 0.2f, 0.5f, 1.0f };
	static const double mus[] = { 1.0, 0.6, 0.2 };
	/* white metal (F0 1), white dielectric, a half-metallic grey */
	static const float metals[] = { 1.0f, 0.0f, 0.5f }, bases[] = { 1.0f, 1.0f, 0.8f };
	int cases = 0;
	double worst = 0;
	for (int m = 0; m < 3; m++)
		for (int ri = 0; ri < 3; ri++)
			for (int mi = 0; mi < 3; mi++) {
				float rough = roughs[ri], metal = metals[m], base = bases[m];
				double a = lm_roughness_alpha(rough);
				double f0 = 0.04 * (1 - metal) + base * metal, kd = (1 - metal) * base;
				double ref = ref_albedo(mus[mi], a, f0, kd), est, se;
				c_albedo(mus[mi], rough, metal, base, 1 << 17, &est, &se);
				double d = fabs(est - ref);
				LM_NOTE("metallic %.1f base %.1f roughness %.1f n.v %.1f: albedo %.5f "
					"(quadrature %.5f, +- %.5f)", (double)metal, (double)base,
					(double)rough, mus[mi], est, ref, se);
				LM_CHECK(d < 4 * se + 2e-3 * ref,
					 "metallic %g roughness %g n.v %g: lm_brdf integrates to %.5f, "
					 "the specification's formulas to %.5f (+- %.5f)", (double)metal,
					 (double)rough, mus[mi], est, ref, se);
				/* energy: a white metal never gains (the dielectric
				 * can, slightly: its diffuse layer is weighted by
				 * 1 - F at each half vector, not by what the coat
				 * actually reflects, 1.0076 at roughness 0.2) */
				LM_CHECK(metal < 1.0f || ref <= 1.0 + 1e-3, "albedo %.5f above 1", ref);
				worst = fmax(worst, d / ref);
				cases++;
			}
	/* Closed form: at alpha 1, D = 1 / pi and V = 0.5 / (n.l + n.v), so a
	 * white metal (F = 1) reflects int_0^1 m / (m + mu) dm = 1 - mu
	 * ln((1 + mu) / mu); the quadrature and lm_brdf must give it.  Smooth,
	 * single-scattering GGX loses little: over 98 % at roughness 0.2. */
	for (int mi = 0; mi < 3; mi++) {
		double mu = mus[mi], closed = white_metal_rough1(mu), est, se;
		double q = ref_albedo(mu, 1.0, 1.0, 0.0);
		c_albedo(mu, 1.0f, 1.0f, 1.0f, 1 << 17, &est, &se);
		LM_NOTE("white metal, roughness 1, n.v %.1f: closed form %.5f, quadrature %.5f, "
			"lm_brdf %.5f +- %.5f", mu, closed, q, est, se);
		LM_CHECK(fabs(q - closed) < 2e-4, "quadrature %.5f, closed form %.5f", q, closed);
		LM_CHECK(fabs(est - closed) < 4 * se + 1e-3 * closed, "lm_brdf %.5f, closed form %.5f",
			 est, closed);
	}
	double smooth = ref_albedo(1.0, lm_roughness_alpha(0.2f), 1.0, 0.0);
	LM_CHECK(smooth > 0.98 && smooth <= 1.0 + 1e-4, "smooth white metal albedo %.4f", smooth);
	/* ks = 0 is pure Lambert: kd / pi exactly, whatever the directions */
	float n[3] = { 0, 0, 1 }, wi[3] = { 0.6f, 0, 0.8f }, wo[3] = { 0, 0.28f, 0.96f };
	float kd[3] = { 0.3f, 0.5f, 0.7f }, ks[3] = { 0, 0, 0 }, f[3];
	lm_brdf(n, wi, wo, kd, ks, lm_roughness_alpha(0.5f), f);
	for (int c = 0; c < 3; c++)
		LM_CHECK(f[c] == kd[c] * (float)(1 / PI), "Lambert channel %d: %g", c, (double)f[c]);
	LM_NOTE("%d cases, worst relative difference %.5f", cases, worst);
}

/* A plane seen obliquely: two squares side by side, white metal of
 * roughness 1 (left, x < 0) and a white dielectric of roughness 0.6
 * (right), lit by nothing of their own. */
static struct lm_scene *furnace_plane(char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("furnace");
	if (!s)
		return NULL;
	float white[3] = { 1, 1, 1 };
	int metal = lm_fix_material(s, white, 1.0f, 1.0f, NULL);
	int diel = lm_fix_material(s, white, 0.0f, 0.6f, NULL);
	float cl[3] = { -1, 0, 0 }, cr[3] = { 1, 0, 0 }, u[3] = { 0, 0, 1 }, v[3] = { 1, 0, 0 };
	if (metal < 0 || diel < 0 || lm_fix_quad(s, cl, u, v, metal) || lm_fix_quad(s, cr, u, v, diel)) {
		lm_scene_free(s);
		return NULL;
	}
	float eye[3] = { 0, 1.0f, 2.2f }, fwd[3] = { 0, -1.0f, -2.2f }, up[3] = { 0, 1, 0 };
	lm_normalize(fwd);
	lm_fix_camera(s, eye, fwd, up, 0.9f);
	return lm_fix_finish(s, err, errlen);
}

struct rig {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_gbuffer *g;
	struct lm_gl *gl;
	struct lm_oracle *rt, *sm;
};

static void rig_free(struct rig *r)
{
	lm_oracle_destroy(r->sm);
	lm_oracle_destroy(r->rt);
	lm_gl_destroy(r->gl);
	lm_gbuffer_free(r->g);
	lm_bvh_destroy(r->b);
	lm_scene_free(r->s);
}

static int rig_open(struct rig *r, int w, int h, char *err, size_t errlen)
{
	memset(r, 0, sizeof(*r));
	if (!(r->s = furnace_plane(err, errlen)) || !(r->b = lm_bvh_create(r->s, err, errlen)) ||
	    !(r->g = lm_gbuffer_create(r->s, r->b, NULL, NULL, w, h, err, errlen)) ||
	    !(r->gl = lm_gl_create(LM_GL_AUTO, err, errlen)))
		return -1;
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = r->s, .bvh = r->b,
				    .dmin = 1e-4f, .cube_size = 256 };
	if (!(r->rt = lm_oracle_create(&d, err, errlen)))
		return -1;
	d.visibility = LM_VIS_SHADOWMAP;
	d.gl = r->gl;
	if (!(r->sm = lm_oracle_create(&d, err, errlen)))
		return -1;
	if (lm_oracle_set_gbuffer(r->rt, r->g) || lm_oracle_set_gbuffer(r->sm, r->g)) {
		lm_seterr(err, errlen, "set_gbuffer failed");
		return -1;
	}
	return 0;
}

/* The furnace through the GLSL shaders: a dome of K directional lights,
 * stratified over the hemisphere, each of irradiance 2 pi L / K, makes a
 * uniform sky of radiance L; a pixel then shows L times the directional
 * albedo at its n.wo: for the white metal of roughness 1 the closed form
 * 1 - mu ln((1 + mu) / mu), for the dielectric the quadrature.  The same set through the C shading (the ray
 * oracle) must match entry by entry, and both the quadrature. */
LM_TEST(shade_ggx_furnace_glsl)
{
	char err[512] = "";
	struct rig r;
	enum { W = 24, H = 16, NZ = 24, NP = 32, K = NZ * NP };
	int rc = rig_open(&r, W, H, err, sizeof(err));
	if (rc) {
		rig_free(&r);
		LM_CHECK(0, "setup: %s", err);
	}
	struct lm_vpl *v = calloc(K, sizeof(*v));
	uint32_t *idx = malloc(K * sizeof(*idx));
	float *wts = malloc(K * 3 * sizeof(float));
	for (int i = 0; i < NZ; i++)
		for (int j = 0; j < NP; j++) {
			struct lm_vpl *x = &v[i * NP + j];
			/* uniform in solid angle: cos theta stratified */
			float cz = (i + 0.5f) / NZ, sz = sqrtf(1 - cz * cz);
			float ph = 2 * (float)PI * (j + 0.5f + 0.5f * (i % 2)) / NP;
			x->type = LM_VPL_DIRECTIONAL;
			x->nrm[0] = sz * cosf(ph);
			x->nrm[1] = cz;
			x->nrm[2] = sz * sinf(ph);
			for (int c = 0; c < 3; c++)
				x->power[c] = (float)(2 * PI / K);
			x->pad0 = 1;
		}
	for (int k = 0; k < K; k++) {
		idx[k] = (uint32_t)k;
		wts[3 * k] = wts[3 * k + 1] = wts[3 * k + 2] = 1;
	}
	float *a = malloc(W * H * 3 * sizeof(float)), *b = malloc(W * H * 3 * sizeof(float));
	lm_oracle_set_vpls(r.rt, v, K);
	lm_oracle_set_vpls(r.sm, v, K);
	lm_oracle_clear(r.rt);
	lm_oracle_clear(r.sm);
	LM_CHECK(lm_oracle_add_columns(r.rt, idx, wts, K) == 0, "ray oracle columns");
	LM_CHECK(lm_oracle_add_columns(r.sm, idx, wts, K) == 0, "shadow-map oracle columns");
	LM_CHECK(lm_oracle_read_image(r.rt, a) == 0 && lm_oracle_read_image(r.sm, b) == 0, "read");
	double worst_cg = 0, worst_q = 0;
	int checked = 0;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			size_t i = (size_t)y * W + x;
			if (!r.g->valid[i])
				continue;
			double e = fabs(a[3 * i] - b[3 * i]) / fmax(a[3 * i], 1e-6);
			worst_cg = fmax(worst_cg, e);
			/* the quadrature at a few pixels (it is slow) */
			if ((x % 6 != 2) || (y % 5 != 2))
				continue;
			const struct lm_gather *p = &r.g->points[i];
			double mu = lm_dot(p->nrm, p->wo);
			int metal = p->pos[0] < 0;
			double ref = metal ? white_metal_rough1(mu) : ref_albedo(mu, p->alpha, 0.04, 1.0);
			double q = fabs(b[3 * i] - ref) / ref;
			LM_NOTE("pixel (%d, %d) %s n.v %.3f: GLSL %.5f, C %.5f, quadrature %.5f", x, y,
				metal ? "metal" : "dielectric", mu, (double)b[3 * i], (double)a[3 * i],
				ref);
			worst_q = fmax(worst_q, q);
			checked++;
		}
	LM_NOTE("GLSL against C: worst relative difference %.2e; against the quadrature %.4f (%d pixels)",
		worst_cg, worst_q, checked);
	LM_CHECK(checked >= 6, "only %d pixels checked", checked);
	LM_CHECK(worst_cg < 1e-3, "GLSL and C differ by %.2e", worst_cg);
	LM_CHECK(worst_q < 0.02, "the GLSL furnace is %.4f off the quadrature", worst_q);
	free(a);
	free(b);
	free(v);
	free(idx);
	free(wts);
	rig_free(&r);
}

/* Glossy oriented VPLs (the BRDF at the light as well), point and spot
 * lights above the plane: the C and the GLSL matrix elements, entry by
 * entry (the plane casts no shadow on itself, so visibility is 1). */
LM_TEST(shade_glsl_matches_c)
{
	char err[512] = "";
	struct rig r;
	enum { W = 24, H = 16, N = 40 };
	int rc = rig_open(&r, W, H, err, sizeof(err));
	if (rc) {
		rig_free(&r);
		LM_CHECK(0, "setup: %s", err);
	}
	struct lm_vpl *v = calloc(N, sizeof(*v));
	lm_rng rng;
	lm_rng_seed(&rng, 34, 2);
	for (int k = 0; k < N; k++) {
		struct lm_vpl *x = &v[k];
		x->pos[0] = 2.4f * lm_rng_float(&rng) - 1.2f;
		x->pos[1] = 0.3f + 0.6f * lm_rng_float(&rng);
		x->pos[2] = 2.4f * lm_rng_float(&rng) - 1.2f;
		for (int c = 0; c < 3; c++)
			x->power[c] = 0.2f + lm_rng_float(&rng);
		if (k % 4 == 3) {
			x->type = LM_VPL_OMNI;
			x->nrm[1] = -1;
			x->cos_outer = k % 8 == 3 ? -2.0f : 0.5f;
			x->cos_inner = k % 8 == 3 ? -2.0f : 0.8f;
			continue;
		}
		/* a surface facing down (a ceiling), lit from below-sideways */
		x->type = LM_VPL_ORIENTED;
		x->nrm[0] = 0.3f * (lm_rng_float(&rng) - 0.5f);
		x->nrm[1] = -1;
		lm_normalize(x->nrm);
		x->wi[0] = lm_rng_float(&rng) - 0.5f;
		x->wi[1] = -1;
		x->wi[2] = lm_rng_float(&rng) - 0.5f;
		lm_normalize(x->wi);
		float rough = 0.2f + 0.8f * lm_rng_float(&rng), metal = lm_rng_float(&rng);
		x->alpha = lm_roughness_alpha(rough);
		for (int c = 0; c < 3; c++) {
			float base = 0.3f + 0.7f * lm_rng_float(&rng);
			x->kd[c] = (1 - metal) * base;
			x->ks[c] = 0.04f * (1 - metal) + base * metal;
		}
	}
	lm_oracle_set_vpls(r.rt, v, N);
	lm_oracle_set_vpls(r.sm, v, N);
	float *a = malloc(W * H * 3 * sizeof(float)), *b = malloc(W * H * 3 * sizeof(float));
	float one[3] = { 1, 1, 1 };
	size_t total = 0, close = 0, nonzero = 0;
	double worst = 0;
	for (uint32_t j = 0; j < N; j++) {
		lm_oracle_clear(r.rt);
		lm_oracle_clear(r.sm);
		LM_CHECK(lm_oracle_add_columns(r.rt, &j, one, 1) == 0 &&
				 lm_oracle_add_columns(r.sm, &j, one, 1) == 0, "column %u", j);
		LM_CHECK(lm_oracle_read_image(r.rt, a) == 0 && lm_oracle_read_image(r.sm, b) == 0,
			 "read");
		float peak = 0;
		for (size_t k = 0; k < W * H * 3; k++)
			peak = fmaxf(peak, a[k]);
		for (size_t k = 0; k < W * H * 3; k++) {
			double e = fabs(a[k] - b[k]) / fmax(fabs(a[k]), 1e-4 * peak);
			worst = fmax(worst, e);
			close += e < 1e-3;
			nonzero += a[k] > 0;
			total++;
		}
	}
	LM_NOTE("%d lights, %zu entries (%zu nonzero): %.4f within 1e-3 relative, worst %.2e", N,
		total, nonzero, (double)close / total, worst);
	LM_CHECK(nonzero > total / 3, "mostly black: %zu of %zu nonzero", nonzero, total);
	LM_CHECK(close == total, "%zu of %zu entries differ by more than 1e-3 (worst %.2e)",
		 total - close, total, worst);
	free(a);
	free(b);
	free(v);
	rig_free(&r);
}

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
