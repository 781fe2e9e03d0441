/* test_pathtrace.c -- the path tracer (method_pathtrace.c) against closed
 * forms and the brute-force VPL reference: a plane under a sun (exact,
 * noise-free), a furnace (a closed box whose walls all emit Le with
 * albedo rho: radiance Le / (1 - rho) everywhere), its mean over seeds,
 * progress, cancel and the shadow-map refusal. */
#include "test.h"
#include "fixtures.h"

#include "bvh.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PT_SIZE 16

/* The closed box [-1, 1]^3, every wall albedo rho emitting Le (front
 * faces inwards), seen from inside. */
static struct lm_scene *furnace(float rho, float Le, char *err, size_t errlen)
{
	static const float walls[6][3][3] = {
		{ { 0, -1, 0 }, { 0, 0, 1 }, { 1, 0, 0 } },
		{ { 0, 1, 0 }, { 1, 0, 0 }, { 0, 0, 1 } },
		{ { -1, 0, 0 }, { 0, 1, 0 }, { 0, 0, 1 } },
		{ { 1, 0, 0 }, { 0, 0, 1 }, { 0, 1, 0 } },
		{ { 0, 0, -1 }, { 1, 0, 0 }, { 0, 1, 0 } },
		{ { 0, 0, 1 }, { 0, 1, 0 }, { 1, 0, 0 } },
	};
	struct lm_scene *s = lm_fix_scene_new("furnace");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { rho, rho, rho }, em[3] = { Le, Le, Le };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, em), fail = m < 0;
	for (int i = 0; i < 6 && !fail; i++)
		fail = lm_fix_quad(s, walls[i][0], walls[i][1], walls[i][2], m) != 0;
	if (fail) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	/* the image's corners see the far wall, not an edge of the box */
	float eye[3] = { 0, 0, 0.5f }, fwd[3] = { 0, 0, -1 }, up[3] = { 0, 1, 0 };
	lm_fix_camera(s, eye, fwd, up, 3.14159265f / 3.0f);
	return lm_fix_finish(s, err, errlen);
}

/* A grey plane (albedo rho) under a sun of irradiance E at angle theta
 * from the zenith; nothing else. */
static struct lm_scene *sun_plane(float rho, float E, float theta, char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("sun_plane");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { rho, rho, rho }, c[3] = { 0, 0, 0 }, u[3] = { 0, 0, 4 },
	      v[3] = { 4, 0, 0 };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
	if (m < 0 || lm_fix_quad(s, c, u, v, m) != 0) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	s->sky.has_sun = 1;
	s->sky.sun_direction[0] = sinf(theta);
	s->sky.sun_direction[1] = cosf(theta);
	s->sky.sun_direction[2] = 0.0f;
	for (int k = 0; k < 3; k++)
		s->sky.sun_irradiance[k] = E;
	float eye[3] = { 0, 1, 0 }, fwd[3] = { 0, -1, 0 }, up[3] = { 0, 0, -1 };
	lm_fix_camera(s, eye, fwd, up, 3.14159265f / 2.0f);
	return lm_fix_finish(s, err, errlen);
}

struct pt_world {
	struct lm_scene *s;
	struct lm_bvh *b;
};

static int pt_open(struct pt_world *w, struct lm_scene *s, char *err, size_t errlen)
{
	w->s = s;
	w->b = s ? lm_bvh_create(s, err, errlen) : NULL;
	return w->b ? 0 : -1;
}

static void pt_close(struct pt_world *w)
{
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

/* The tests' request: PT_SIZE^2, one sample a pixel, rays, 20k VPLs. */
static void pt_params(struct lm_render_params *p, enum lm_method m, int passes, int paths,
		      uint64_t seed)
{
	lm_render_params_init(p);
	p->method = m;
	p->width = p->height = PT_SIZE;
	p->spp = 1;
	p->visibility = LM_VIS_RAYTRACE;
	p->passes = passes;
	p->paths = paths;
	p->seed = seed;
	p->vpls = 20000;
	p->dmin = 0.02f;
	p->threads = 2;
}

static struct lm_image *pt_run(struct pt_world *w, const struct lm_render_params *p,
			       lm_progress_fn fn, void *ud, int *rc, char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	*rc = lm_render(w->s, w->b, p, &img, NULL, fn, ud, err, errlen);
	return img;
}

static struct lm_image *pt_render(struct pt_world *w, enum lm_method m, int passes, int paths,
				  uint64_t seed, lm_progress_fn fn, void *ud, int *rc, char *err,
				  size_t errlen)
{
	struct lm_render_params p;
	pt_params(&p, m, passes, paths, seed);
	return pt_run(w, &p, fn, ud, rc, err, errlen);
}

static double image_mean(const struct lm_image *img)
{
	double s = 0.0;
	size_t n = (size_t)img->width * img->height * 3;
	for (size_t k = 0; k < n; k++)
		s += img->rgb[k];
	return s / n;
}

/* RMS of a against b, relative to b's mean. */
static double rel_rms(const struct lm_image *a, const struct lm_image *b)
{
	double e = 0.0;
	size_t n = (size_t)a->width * a->height * 3;
	for (size_t k = 0; k < n; k++)
		e += (a->rgb[k] - b->rgb[k]) * (a->rgb[k] - b->rgb[k]);
	return sqrt(e / n) / image_mean(b);
}

LM_TEST(pathtrace_sun_plane_exact)
{
	char err[256] = "";
	struct pt_world w;
	float rho = 0.6f, E = 3.0f, theta = 0.5f;
	LM_CHECK(pt_open(&w, sun_plane(rho, E, theta, err, sizeof(err)), err, sizeof(err)) == 0,
		 "scene: %s", err);
	int rc;
	struct lm_image *pt = pt_render(&w, LM_METHOD_PATHTRACE, 2, 2, 1, NULL, NULL, &rc, err,
					sizeof(err));
	struct lm_image *ref = pt_render(&w, LM_METHOD_REFERENCE, 1, 0, 1, NULL, NULL, &rc, err,
					 sizeof(err));
	double want = rho / 3.14159265358979 * E * cos(theta), worst_pt = 0, worst_ref = 0;
	if (pt && ref)
		for (size_t k = 0; k < (size_t)PT_SIZE * PT_SIZE * 3; k++) {
			worst_pt = fmax(worst_pt, fabs(pt->rgb[k] - want) / want);
			worst_ref = fmax(worst_ref, fabs(ref->rgb[k] - want) / want);
		}
	LM_NOTE("sun plane: exact %.5f, pathtrace worst %.2e, reference worst %.2e", want,
		worst_pt, worst_ref);
	int ok = pt && ref;
	lm_image_free(pt);
	lm_image_free(ref);
	pt_close(&w);
	LM_CHECK(ok, "render failed: %s", err);
	LM_CHECK(worst_pt < 1e-4, "pathtrace %.2e off the exact %.5f", worst_pt, want);
	LM_CHECK(worst_ref < 1e-4, "reference %.2e off the exact %.5f", worst_ref, want);
}

/* Furnace rho 0.5, Le 1: radiance 2 everywhere.  The path tracer's mean
 * is within 1 % of it and its pixels within noise (64 paths: 2 % RMS); the VPL reference
 * (8 bounces: 2 (1 - 0.5^10) = 1.998, and its clamp) within 2 % of the
 * path tracer. */
LM_TEST(pathtrace_furnace_matches_closed_form_and_reference)
{
	char err[256] = "";
	struct pt_world w;
	LM_CHECK(pt_open(&w, furnace(0.5f, 1.0f, err, sizeof(err)), err, sizeof(err)) == 0,
		 "scene: %s", err);
	int rc;
	struct lm_image *pt = pt_render(&w, LM_METHOD_PATHTRACE, 4, 16, 1, NULL, NULL, &rc, err,
					sizeof(err));
	struct lm_image *ref = pt_render(&w, LM_METHOD_REFERENCE, 1, 0, 1, NULL, NULL, &rc, err,
					 sizeof(err));
	double mpt = pt ? image_mean(pt) : 0, mref = ref ? image_mean(ref) : 0;
	double e = pt && ref ? rel_rms(ref, pt) : 1;
	double rms = 0;
	for (size_t k = 0; pt && k < (size_t)PT_SIZE * PT_SIZE * 3; k++)
		rms += (pt->rgb[k] - 2.0) * (pt->rgb[k] - 2.0) / (PT_SIZE * PT_SIZE * 3);
	rms = sqrt(rms) / 2.0;
	LM_NOTE("furnace 0.5: pathtrace mean %.4f (pixels %.4f RMS off 2), reference %.4f, "
		"RMS against pathtrace %.4f", mpt, rms, mref, e);
	lm_image_free(pt);
	lm_image_free(ref);
	pt_close(&w);
	LM_CHECK(mpt > 0 && mref > 0, "render failed: %s", err);
	LM_CHECK(fabs(mpt - 2.0) < 0.02, "pathtrace mean %.4f, exact 2", mpt);
	LM_CHECK(rms < 0.04, "pixels %.4f RMS off the exact 2", rms);
	LM_CHECK(fabs(mref - mpt) / mpt < 0.02, "reference mean %.4f vs pathtrace %.4f", mref,
		 mpt);
}

/* Furnace rho 0.8 (radiance 5, a long series: 10 bounces hold only
 * 1 - 0.8^10 = 89 % of it): single-pass renders of several seeds differ,
 * and their mean is 5 within its standard error. */
LM_TEST(pathtrace_unbiased_across_seeds)
{
	char err[256] = "";
	struct pt_world w;
	LM_CHECK(pt_open(&w, furnace(0.8f, 1.0f, err, sizeof(err)), err, sizeof(err)) == 0,
		 "scene: %s", err);
	enum { SEEDS = 6 };
	double m[SEEDS], sum = 0, sq = 0;
	int rc = 0;
	for (int i = 0; i < SEEDS; i++) {
		struct lm_image *img = pt_render(&w, LM_METHOD_PATHTRACE, 1, 16, 11 + i, NULL, NULL,
						 &rc, err, sizeof(err));
		m[i] = img ? image_mean(img) : -1;
		lm_image_free(img);
		sum += m[i];
		sq += m[i] * m[i];
	}
	pt_close(&w);
	double mean = sum / SEEDS, sd = sqrt(fmax(0.0, sq / SEEDS - mean * mean));
	double se = sd / sqrt(SEEDS - 1.0);
	LM_NOTE("furnace 0.8: seed means %.4f %.4f %.4f %.4f %.4f %.4f, mean %.4f +- %.4f", m[0],
		m[1], m[2], m[3], m[4], m[5], mean, se);
	LM_CHECK(rc == 0, "render failed: %s", err);
	LM_CHECK(sd > 0, "every seed gave the same image mean");
	LM_CHECK(fabs(mean - 5.0) < fmax(4 * se, 0.005 * 5.0), "mean %.4f +- %.4f, exact 5", mean,
		 se);
	LM_CHECK(fabs(mean - 5.0) < 0.1, "mean %.4f, exact 5 (2 %%)", mean);
}

struct pt_watch {
	int images, reports, last_pass, cancel_at;
	double last_fraction;
	int monotone;
};

static int pt_watch_cb(void *ud, const struct lm_progress *p)
{
	struct pt_watch *w = ud;
	if (p->poll)
		return 0;
	w->reports++;
	if (p->fraction + 1e-12 < w->last_fraction)
		w->monotone = 0;
	w->last_fraction = p->fraction;
	if (p->image) {
		w->images++;
		w->last_pass = p->pass;
	}
	return w->cancel_at && w->images >= w->cancel_at;
}

LM_TEST(pathtrace_progress_and_cancel)
{
	char err[256] = "";
	struct pt_world w;
	LM_CHECK(pt_open(&w, furnace(0.5f, 1.0f, err, sizeof(err)), err, sizeof(err)) == 0,
		 "scene: %s", err);
	struct pt_watch a = { .monotone = 1 }, b = { .monotone = 1, .cancel_at = 2 };
	int rc1, rc2;
	struct lm_image *img = pt_render(&w, LM_METHOD_PATHTRACE, 3, 1, 1, pt_watch_cb, &a, &rc1,
					 err, sizeof(err));
	struct lm_image *none = pt_render(&w, LM_METHOD_PATHTRACE, 50, 1, 1, pt_watch_cb, &b,
					  &rc2, err, sizeof(err));
	LM_NOTE("progress: %d reports, %d images, last pass %d, last fraction %.3f; cancel rc %d "
		"after %d images", a.reports, a.images, a.last_pass, a.last_fraction, rc2, b.images);
	lm_image_free(img);
	lm_image_free(none);
	pt_close(&w);
	LM_CHECK(rc1 == 0 && img, "render failed: %s", err);
	LM_CHECK(a.images == 4 && a.last_pass == 3, "%d images (3 passes + done), last pass %d",
		 a.images, a.last_pass);
	LM_CHECK(a.monotone && a.last_fraction == 1.0, "progress not monotone to 1");
	LM_CHECK(rc2 == -ECANCELED && !none, "cancel: rc %d", rc2);
	LM_CHECK(b.images == 2, "cancelled after %d images", b.images);
}

LM_TEST(pathtrace_refuses_shadowmap_and_takes_target_error)
{
	char err[256] = "";
	struct lm_render_params p;
	lm_render_params_init(&p);
	p.method = LM_METHOD_PATHTRACE;
	p.visibility = LM_VIS_SHADOWMAP;
	int rc = lm_render_params_resolve(&p, NULL, err, sizeof(err));
	LM_NOTE("shadowmap: %s", err);
	LM_CHECK(rc == -EINVAL && strstr(err, "pathtrace") && strstr(err, "raytrace"),
		 "shadowmap accepted (%d: %s)", rc, err);
	lm_render_params_init(&p);
	p.method = LM_METHOD_PATHTRACE;
	p.target_error = 0.05;
	rc = lm_render_params_resolve(&p, NULL, err, sizeof(err));
	LM_CHECK(rc == 0 && p.paths == 4 && p.time_limit > 0, "target_error: %d %s (paths %d)", rc,
		 err, p.paths);
	LM_CHECK(lm_method_parse("pathtrace") == LM_METHOD_PATHTRACE, "method name");
	p.visibility = LM_VIS_AUTO;
	struct lm_visibility_host h = { .has_gl = 1, .gl_renderer = "NVIDIA H100" };
	char why[160];
	rc = lm_render_visibility(&p, 0, &h, why, sizeof(why), err, sizeof(err));
	LM_CHECK(rc == 0 && p.visibility == LM_VIS_RAYTRACE, "auto chose %d (%s)",
		 (int)p.visibility, why);
}

/* Furnace rho 0.8 (radiance 5): the VPL reference with particle paths
 * cut at 8 hits holds Le (1 + rho + ... + rho^9) = 5 (1 - 0.8^10) = 4.46;
 * with Russian roulette alone (bounces 1024) it reaches 5. */
LM_TEST(vpl_bounces_roulette_reaches_furnace)
{
	char err[256] = "";
	struct pt_world w;
	LM_CHECK(pt_open(&w, furnace(0.8f, 1.0f, err, sizeof(err)), err, sizeof(err)) == 0,
		 "scene: %s", err);
	struct lm_render_params p;
	int rc8, rcr;
	pt_params(&p, LM_METHOD_REFERENCE, 1, 0, 1);
	struct lm_image *cut = pt_run(&w, &p, NULL, NULL, &rc8, err, sizeof(err));
	p.bounces = 1024;
	struct lm_image *rr = pt_run(&w, &p, NULL, NULL, &rcr, err, sizeof(err));
	double m8 = cut ? image_mean(cut) : 0, mr = rr ? image_mean(rr) : 0;
	LM_NOTE("furnace 0.8: reference 8 bounces %.4f (series 4.463), roulette %.4f (exact 5)", m8,
		mr);
	lm_image_free(cut);
	lm_image_free(rr);
	pt_close(&w);
	LM_CHECK(rc8 == 0 && rcr == 0, "render failed: %s", err);
	LM_CHECK(fabs(m8 - 4.463) < 0.1, "8 bounces: %.4f, the series 4.463", m8);
	LM_CHECK(fabs(mr - 5.0) < 0.1, "roulette: %.4f, exact 5", mr);
}

/* A furnace rho 0.5 with a clamp of a quarter of the box (dmin 0.5): the
 * reference loses what sits nearer than dmin (the edges and corners);
 * compensate re-adds it: a third of the clamped image's error or less
 * (measured: 1.9347 clamped, 1.9891 compensated). */
LM_TEST(compensate_restores_the_clamped_residual)
{
	char err[256] = "";
	struct pt_world w;
	LM_CHECK(pt_open(&w, furnace(0.5f, 1.0f, err, sizeof(err)), err, sizeof(err)) == 0,
		 "scene: %s", err);
	struct lm_render_params p;
	struct lm_render_stats st;
	int rc1, rc2;
	pt_params(&p, LM_METHOD_REFERENCE, 1, 0, 1);
	p.dmin = 0.5f;
	p.vpls = 5000;
	struct lm_image *clamped = pt_run(&w, &p, NULL, NULL, &rc1, err, sizeof(err));
	p.compensate = 32;
	struct lm_image *img = NULL;
	rc2 = lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err));
	double mc = clamped ? image_mean(clamped) : 0, mk = img ? image_mean(img) : 0;
	LM_NOTE("furnace 0.5, dmin 0.5: clamped %.4f, compensated %.4f (exact 2), residual %.3f s",
		mc, mk, st.t_compensate);
	lm_image_free(clamped);
	lm_image_free(img);
	pt_close(&w);
	LM_CHECK(rc1 == 0 && rc2 == 0, "render failed: %s", err);
	LM_CHECK(mc < 1.95, "the clamp darkened only to %.4f", mc);
	LM_CHECK(fabs(mk - 2.0) < fabs(mc - 2.0) / 3, "compensated %.4f, clamped %.4f, exact 2", mk,
		 mc);
	LM_CHECK(st.t_compensate > 0, "no residual time booked");
}

/* fresh_vpls: every pass a new set, so 8 passes of a 500-VPL reference
 * land nearer the converged path tracer than one pass does (the set's
 * noise averages out); without it passes add nothing (one set). */
LM_TEST(fresh_vpls_passes_converge)
{
	char err[256] = "";
	struct pt_world w;
	LM_CHECK(pt_open(&w, lm_fix_box(0.5f, 10.0f, 0.0f, err, sizeof(err)), err, sizeof(err)) ==
			 0,
		 "scene: %s", err);
	struct lm_render_params p;
	int rc[3];
	pt_params(&p, LM_METHOD_PATHTRACE, 8, 32, 7);
	struct lm_image *truth = pt_run(&w, &p, NULL, NULL, &rc[0], err, sizeof(err));
	pt_params(&p, LM_METHOD_REFERENCE, 1, 0, 1);
	p.vpls = 500;
	p.bounces = 1024;
	struct lm_image *one = pt_run(&w, &p, NULL, NULL, &rc[1], err, sizeof(err));
	p.fresh_vpls = 1;
	p.passes = 8;
	struct lm_image *eight = pt_run(&w, &p, NULL, NULL, &rc[2], err, sizeof(err));
	double e1 = truth && one ? rel_rms(one, truth) : -1;
	double e8 = truth && eight ? rel_rms(eight, truth) : -1;
	LM_NOTE("box: one 500-VPL set %.4f RMS from pathtrace, 8 fresh sets %.4f", e1, e8);
	lm_image_free(truth);
	lm_image_free(one);
	lm_image_free(eight);
	pt_close(&w);
	LM_CHECK(rc[0] == 0 && rc[1] == 0 && rc[2] == 0, "render failed: %s", err);
	LM_CHECK(e8 < 0.6 * e1, "8 fresh sets %.4f, one set %.4f", e8, e1);
	struct lm_render_params q;
	pt_params(&q, LM_METHOD_MRCS, 2, 0, 1);
	q.fresh_vpls = 1;
	LM_CHECK(lm_render_params_resolve(&q, NULL, err, sizeof(err)) == -EINVAL &&
			 strstr(err, "fresh_vpls"),
		 "mrcs took fresh_vpls (%s)", err);
}
