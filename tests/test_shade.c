/* test_shade.c -- the glTF BRDF (shade.c, shaders/shade.glsl): its
 * directional albedo against a double-precision quadrature of the
 * specification's formulas (a white-furnace test), in C and through the
 * GLSL shaders of the shadow-map oracle (llvmpipe here), and the C and
 * GLSL matrix elements entry by entry (lm_shade's halves and batches:
 * test_shade_halves.c). */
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
