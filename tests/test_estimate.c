/* test_estimate.c -- the passes' error estimate (estimate.h): on synthetic
 * passes of known variance, then on real renders against their reference
 * (the calibration the closing note of issue 24 quotes). */
#include "test.h"

#include "estimate.h"
#include "util.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* A standard normal draw (Box-Muller). */
static double gauss(lm_rng *r)
{
	double u = 1.0 - lm_rng_double(r), v = lm_rng_double(r);
	return sqrt(-2.0 * log(u)) * cos(2.0 * M_PI * v);
}

/* Passes R + sigma_k z: the estimated variance of the mean matches
 * sigma_k^2 / n on average over many values, and the error estimate
 * matches the true relative RMS error of the mean. */
LM_TEST(estimate_matches_known_variance)
{
	const size_t N = 30000;
	const int P = 6;
	struct lm_estimate e = LM_ESTIMATE_INIT;
	float *pass = malloc(N * sizeof(*pass)), *ref = malloc(N * sizeof(*ref));
	float *img = malloc(N * sizeof(*img)), *sig = malloc(N * sizeof(*sig));
	double *sum = calloc(N, sizeof(*sum));
	LM_CHECK(pass && ref && img && sig && sum && lm_estimate_init(&e, N) == 0, "oom");
	lm_rng r;
	lm_rng_seed(&r, 7, 1);
	for (size_t k = 0; k < N; k++) {
		ref[k] = 1.0f + 3.0f * lm_rng_float(&r);
		sig[k] = 0.05f + 0.5f * lm_rng_float(&r);
	}
	LM_CHECK(lm_estimate_error(&e, NULL) == -1, "an estimate with no pass");
	for (int p = 0; p < P; p++) {
		for (size_t k = 0; k < N; k++) {
			pass[k] = (float)(ref[k] + sig[k] * gauss(&r));
			sum[k] += pass[k];
		}
		lm_estimate_add(&e, pass, 1.0f);
		if (p == 0)
			LM_CHECK(lm_estimate_error(&e, NULL) == -1, "an estimate from one pass");
	}
	double se = 0, sr = 0, vtrue = 0, vest = 0;
	LM_CHECK(lm_estimate_error_image(&e, img) == P, "error image passes");
	for (size_t k = 0; k < N; k++) {
		double m = sum[k] / P, d = m - ref[k];
		LM_CHECK(fabs(e.mean[k] - m) < 1e-5 * (1 + fabs(m)), "mean %g vs %g", e.mean[k], m);
		se += d * d;
		sr += (double)ref[k] * ref[k];
		vtrue += (double)sig[k] * sig[k] / P;
		vest += (double)img[k] * img[k];
	}
	double etrue = sqrt(se / sr), eest = lm_estimate_error(&e, NULL);
	LM_NOTE("synthetic %zu values, %d passes: variance of the mean %.5g estimated %.5g; error %.5f estimated %.5f",
		N, P, vtrue, vest, etrue, eest);
	LM_CHECK(fabs(vest / vtrue - 1) < 0.03, "variance %.5g vs %.5g", vest, vtrue);
	LM_CHECK(fabs(eest / etrue - 1) < 0.03, "error %.5f vs %.5f", eest, etrue);
	/* More passes like these: sqrt(n / (n + m)). */
	LM_CHECK(fabs(lm_estimate_after(&e, eest, 3 * P) - eest / 2) < 1e-12, "after");
	/* A base (emission) shared by every pass raises the image, not the
	 * spread: the relative error falls by the norms' ratio. */
	double sb = 0;
	for (size_t k = 0; k < N; k++) {
		img[k] = ref[k];
		sb += (2.0 * ref[k]) * (2.0 * ref[k]);
	}
	double eb = lm_estimate_error(&e, img);
	LM_CHECK(fabs(eb / (eest * sqrt(sr / sb)) - 1) < 0.01, "with base %.5f vs %.5f", eb,
		 eest * sqrt(sr / sb));
	lm_estimate_reset(&e);
	LM_CHECK(e.passes == 0 && lm_estimate_error(&e, NULL) == -1, "reset keeps passes");
	lm_estimate_release(&e);
	free(pass);
	free(ref);
	free(img);
	free(sig);
	free(sum);
}

/* The case that splotches make: one pass far off, the others exact.  The
 * estimate is then exactly the true error, whatever the outlier (its
 * deviation d enters the mean as d / n and the spread as |d|^2 / n^2). */
LM_TEST(estimate_one_outlier_pass_is_exact)
{
	const size_t N = 64;
	float ref[64], pass[64];
	for (size_t k = 0; k < N; k++)
		ref[k] = 1.0f + (float)(k % 7);
	for (int P = 2; P <= 8; P *= 2) {
		struct lm_estimate e = LM_ESTIMATE_INIT;
		LM_CHECK(lm_estimate_init(&e, N) == 0, "oom");
		double se = 0, sr = 0;
		for (int p = 0; p < P; p++) {
			for (size_t k = 0; k < N; k++)
				pass[k] = ref[k] + (p == 1 && k % 5 == 0 ? 40.0f : 0.0f);
			lm_estimate_add(&e, pass, 1.0f);
		}
		for (size_t k = 0; k < N; k++) {
			double d = e.mean[k] - ref[k];
			se += d * d;
			sr += (double)ref[k] * ref[k];
		}
		/* The denominator is the unbiased sum R^2 estimate, so compare
		 * numerators: err^2 * (sum I^2 - var) = var. */
		double est = lm_estimate_error(&e, NULL), sq = 0;
		for (size_t k = 0; k < N; k++)
			sq += e.mean[k] * e.mean[k];
		double var = est * est * sq / (1 + est * est);
		LM_CHECK(fabs(var / se - 1) < 1e-9, "%d passes: spread %.9g vs squared error %.9g", P,
			 var, se);
		lm_estimate_release(&e);
	}
}

/* Black passes: no spread, no error; a spread on a black mean is refused
 * as infinite rather than a division by zero. */
LM_TEST(estimate_black_and_degenerate)
{
	struct lm_estimate e = LM_ESTIMATE_INIT;
	float z[6] = { 0 }, a[6] = { 1, -1, 0, 0, 0, 0 }, b[6] = { -1, 1, 0, 0, 0, 0 };
	LM_CHECK(lm_estimate_init(&e, 6) == 0, "oom");
	lm_estimate_add(&e, z, 1.0f);
	lm_estimate_add(&e, z, 1.0f);
	LM_CHECK(lm_estimate_error(&e, NULL) == 0, "black: %g", lm_estimate_error(&e, NULL));
	lm_estimate_reset(&e);
	lm_estimate_add(&e, a, 1.0f);
	lm_estimate_add(&e, b, 1.0f);
	LM_CHECK(isinf(lm_estimate_error(&e, NULL)), "zero mean with spread: %g",
		 lm_estimate_error(&e, NULL));
	lm_estimate_release(&e);
	lm_estimate_release(&e); /* twice: harmless */
}

/* Renders on real scenes: a scene, its BVH and one VPL set for every
 * seed (the estimate is the variance given the VPL set), and the
 * reference of those VPLs. */
#include "bvh.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "vpl.h"

struct calib_world {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_vpl_set *v;
	struct lm_image *ref;
	struct lm_render_params p; /* the MRCS job, seed and passes aside */
};

static int calib_open(struct calib_world *w, const char *scene, int W, int H, size_t nvpl,
		      int rows, int columns, char *err, size_t errlen)
{
	memset(w, 0, sizeof(*w));
	if (!(w->s = lm_scene_open(scene, NULL, err, errlen)) ||
	    !(w->b = lm_bvh_create(w->s, err, errlen)))
		return -1;
	struct lm_vpl_params vp = { .count = nvpl, .seed = 1 };
	if (!(w->v = lm_vpl_trace(w->s, w->b, &vp, err, errlen)))
		return -1;
	w->p = (struct lm_render_params){ .method = LM_METHOD_REFERENCE, .width = W, .height = H,
					  .spp = 1, .seed = 1, .visibility = LM_VIS_RAYTRACE,
					  .vpl_set = w->v, .vpls = w->v->count,
					  .preview_columns = -1 };
	if (lm_render(w->s, w->b, &w->p, &w->ref, NULL, NULL, NULL, err, errlen) != 0)
		return -1;
	w->p.method = LM_METHOD_MRCS;
	w->p.rows = rows;
	w->p.columns = columns;
	return 0;
}

static void calib_close(struct calib_world *w)
{
	lm_image_free(w->ref);
	lm_vpl_set_free(w->v);
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* Over `seeds` seeds at `passes` passes: the ratio of the estimated error
 * to the true one (against the reference), sorted into ratio[]; returns
 * how many lie within 25 %, or -1 with err set. */
static int calibrate(struct calib_world *w, int passes, int seeds, double *ratio, double *mean_true,
		     char *err, size_t errlen)
{
	int within = 0;
	*mean_true = 0;
	for (int s = 0; s < seeds; s++) {
		struct lm_render_params p = w->p;
		struct lm_render_stats st;
		struct lm_image *img = NULL;
		p.seed = 101 + (uint64_t)s;
		p.passes = passes;
		if (lm_render(w->s, w->b, &p, &img, &st, NULL, NULL, err, errlen) != 0)
			return -1;
		double t = lm_image_rel_rms(img, w->ref);
		lm_image_free(img);
		ratio[s] = st.estimated_error / t;
		*mean_true += t / seeds;
		within += fabs(ratio[s] - 1) <= 0.25;
	}
	qsort(ratio, (size_t)seeds, sizeof(*ratio), cmp_double);
	return within;
}

/* Issue 24's calibration: over 20 seeds on cornell and temple at small
 * size, at 4 passes, the estimate is within 25 % of the true
 * error in at least 90 % of the runs. */
static void calibration(const char *scene, int W, int H, size_t nvpl, int rows, int columns,
			const int SEEDS)
{
	char err[512] = "";
	struct calib_world w;
	double ratio[64], mt;
	LM_CHECK(SEEDS <= 64, "at most 64 seeds");
	LM_CHECK(calib_open(&w, scene, W, H, nvpl, rows, columns, err, sizeof(err)) == 0, "%s: %s",
		 scene, err);
	{
		const int passes = 4;
		int within = calibrate(&w, passes, SEEDS, ratio, &mt, err, sizeof(err));
		LM_CHECK(within >= 0, "%s: %s", scene, err);
		LM_NOTE("%s %dx%d, %zu VPLs, %d+%d, %d passes: true error mean %.4f; estimated/true min %.3f, 10%% %.3f, median %.3f, 90%% %.3f, max %.3f; %d of %d within 25 %%",
			scene, W, H, nvpl, rows, columns, passes, mt, ratio[0], ratio[SEEDS / 10],
			ratio[SEEDS / 2], ratio[SEEDS - 1 - SEEDS / 10], ratio[SEEDS - 1], within, SEEDS);
		LM_CHECK(within >= SEEDS * 9 / 10, "%s, %d passes: %d of %d within 25 %%", scene,
			 passes, within, SEEDS);
	}
	calib_close(&w);
}

LM_TEST(estimate_calibrated_on_cornell)
{
	calibration("cornell", 32, 32, 2000, 40, 100, 20);
}

/* 40 seeds on temple: since its walls have the glTF BRDF's glossy coat,
 * 20 seeds are too few to tell 90 % within 25 % from 85 %. */
LM_TEST(estimate_calibrated_on_temple)
{
	calibration("temple", 40, 30, 2000, 40, 100, 40);
}

/* The CLI: -o NAME.err.exr writes the error image, whose norm against the
 * image's is the estimate the stats report (the estimate's own formula,
 * with the image's emission inside); the progress line and the summary
 * carry it; an error output that no estimate can fill is refused before
 * any work. */
#include <jansson.h>

LM_TEST(estimate_cli_error_image_and_stats)
{
	char out[16384], args[1024], path[512], err[256];
	const char *d = lm_test_tmpdir();
	snprintf(args, sizeof(args),
		 "render cornell --method mrcs --rows 20 --columns 40 --vpls 1000 --width 40 "
		 "--height 30 --passes 3 -o %s/a.exr -o %s/a.err.exr --stats %s/s.json",
		 d, d, d);
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0, "exit %d: %s", rc, out);
	LM_CHECK(strstr(out, "estimated error "), "no estimate on stderr: %s", out);
	snprintf(path, sizeof(path), "%s/a.exr", d);
	struct lm_image *img = lm_image_read_exr(path, err, sizeof(err));
	LM_CHECK(img, "EXR: %s", err);
	snprintf(path, sizeof(path), "%s/a.err.exr", d);
	struct lm_image *e = lm_image_read_exr(path, err, sizeof(err));
	LM_CHECK(e && e->width == 40 && e->height == 30, "error EXR: %s", err);
	double var = 0, sq = 0;
	size_t nz = 0;
	for (size_t k = 0; k < (size_t)40 * 30 * 3; k++) {
		LM_CHECK(e->rgb[k] >= 0 && isfinite(e->rgb[k]), "error value %g", e->rgb[k]);
		var += (double)e->rgb[k] * e->rgb[k];
		sq += (double)img->rgb[k] * img->rgb[k];
		nz += e->rgb[k] > 0;
	}
	lm_image_free(img);
	lm_image_free(e);
	snprintf(path, sizeof(path), "%s/s.json", d);
	json_error_t je;
	json_t *j = json_load_file(path, 0, &je);
	LM_CHECK(j, "stats: %s", je.text);
	double est = json_real_value(json_object_get(j, "estimated_error"));
	const char *by = json_string_value(json_object_get(j, "stopped_by"));
	LM_CHECK(by && !strcmp(by, "passes"), "stopped_by %s", by ? by : "(none)");
	json_decref(j);
	LM_CHECK(nz > 40 * 30, "only %zu values of the error image are positive", nz);
	double from_image = sqrt(var / (sq - var));
	LM_CHECK(est > 0 && fabs(from_image / est - 1) < 1e-3,
		 "stats estimate %.6f, from the images %.6f", est, from_image);
	/* One pass, or a method without passes: refused, exit 2, nothing written. */
	const char *bad[] = { "--method mrcs --passes 1", "--method reference",
			      "--method visclust --passes 4" };
	for (size_t k = 0; k < sizeof(bad) / sizeof(bad[0]); k++) {
		snprintf(args, sizeof(args), "render cornell %s --vpls 100 --width 8 --height 8 "
			 "-o %s/b.exr -o %s/err.exr", bad[k], d, d);
		rc = lm_test_run_cli(args, out, sizeof(out));
		LM_CHECK(rc == 2 && strstr(out, "err.exr: the error image needs 2 passes"),
			 "%s: exit %d: %s", bad[k], rc, out);
	}
}

/* target_error: over 10 seeds on each calibration scene, the render
 * stops on the target and its true error is below it in at least 9. */
static void target_stops_below(const char *scene, int W, int H, size_t nvpl, int rows,
			       int columns, double target)
{
	char err[512] = "";
	struct calib_world w;
	enum { SEEDS = 10 };
	int below = 0;
	double passes = 0, worst = 0;
	LM_CHECK(calib_open(&w, scene, W, H, nvpl, rows, columns, err, sizeof(err)) == 0, "%s: %s",
		 scene, err);
	for (int s = 0; s < SEEDS; s++) {
		struct lm_render_params p = w.p;
		struct lm_render_stats st;
		struct lm_image *img = NULL;
		p.seed = 201 + (uint64_t)s;
		p.target_error = target;
		LM_CHECK(lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err)) == 0,
			 "%s: %s", scene, err);
		double t = lm_image_rel_rms(img, w.ref);
		lm_image_free(img);
		LM_CHECK(!strcmp(st.stopped_by, "target_error") && st.estimated_error < target &&
				 st.passes >= 4,
			 "%s seed %d: stopped by %s after %zu passes at estimate %.4f", scene, s,
			 st.stopped_by, st.passes, st.estimated_error);
		below += t < target;
		passes += (double)st.passes / SEEDS;
		worst = t > worst ? t : worst;
	}
	LM_NOTE("%s %dx%d %d+%d, target %.4f: true error below it in %d of %d seeds (worst %.4f), %.1f passes on average",
		scene, W, H, rows, columns, target, below, SEEDS, worst, passes);
	LM_CHECK(below >= SEEDS * 9 / 10, "%s: below the target in %d of %d seeds", scene, below,
		 SEEDS);
	calib_close(&w);
}

LM_TEST(estimate_target_error_cornell)
{
	target_stops_below("cornell", 32, 32, 2000, 40, 100, 0.003);
}

LM_TEST(estimate_target_error_temple)
{
	target_stops_below("temple", 40, 30, 2000, 40, 100, 0.02);
}

/* A target out of reach: the time limit ends it, less than one pass past
 * the limit (or past the passes' start, when rows and clustering alone
 * outlast it on a loaded machine: the first pass always runs). */
LM_TEST(estimate_target_error_time_limit_ends_it)
{
	char err[512] = "";
	struct calib_world w;
	LM_CHECK(calib_open(&w, "cornell", 32, 32, 2000, 40, 100, err, sizeof(err)) == 0, "%s", err);
	struct lm_render_params p = w.p;
	struct lm_render_stats st;
	struct lm_image *img = NULL;
	p.target_error = 1e-6;
	p.time_limit = 2.0;
	LM_CHECK(lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err)) == 0, "%s", err);
	lm_image_free(img);
	double per = st.t_columns / (double)st.passes;
	double late = fmax(0.0, st.t_total - st.t_columns - p.time_limit);
	LM_NOTE("target 1e-6, time limit 2 s: %zu passes of %.3f s (longest %.3f s) from %.3f s, overshoot %.3f s, estimate %.4f",
		st.passes, per, st.t_pass_max, st.t_total - st.t_columns, st.time_overshoot,
		st.estimated_error);
	LM_CHECK(!strcmp(st.stopped_by, "time_limit"), "stopped by %s", st.stopped_by);
	/* one pass, the longest (under load a pass can take twice the
	 * average), and the final image's publication */
	LM_CHECK(st.time_overshoot < late + st.t_pass_max + 0.1,
		 "%.3f s past the limit, the longest pass takes %.3f s", st.time_overshoot,
		 st.t_pass_max);
	calib_close(&w);
}

/* A job of only a scene and a target error is an MRCS job with passes;
 * a target on a method without passes, or out of range, is refused with
 * the field's name; GET /v1/params lists target_error for the pass
 * methods. */
#include "../server/job_parse.h"
#include "params.h"

LM_TEST(estimate_job_with_only_scene_and_target)
{
	struct lmd_jobspec js;
	char field[64], err[256];
	const char *ok = "{\"scene\": \"cornell\", \"target_error\": 0.02}";
	LM_CHECK(lmd_jobspec_parse(ok, strlen(ok), &js, field, sizeof(field), err, sizeof(err)) == 0,
		 "%s", err);
	LM_CHECK(js.params.method == LM_METHOD_MRCS && js.params.target_error == 0.02,
		 "method %s, target %g", lm_method_name(js.params.method), js.params.target_error);
	struct lm_render_params r = js.params;
	LM_CHECK(lm_render_params_resolve(&r, NULL, err, sizeof(err)) == 0 && r.passes > 1,
		 "resolved passes %d: %s", r.passes, err);
	/* The automatic budget (budget.c): more columns for a tighter target,
	 * rows in 100..600, a given value kept, nothing without a target. */
	struct lm_render_params loose = r, tight = r, given = r, none = r;
	loose.rows = loose.columns = tight.rows = tight.columns = none.rows = none.columns = 0;
	loose.target_error = 0.05;
	tight.target_error = 0.005;
	given.rows = 50;
	given.columns = 0;
	none.target_error = 0;
	/* requests again: a resolved struct is not filled a second time */
	loose.resolved = tight.resolved = given.resolved = none.resolved = 0;
	LM_CHECK(lm_render_params_resolve(&loose, NULL, err, sizeof(err)) == 0 &&
			 lm_render_params_resolve(&tight, NULL, err, sizeof(err)) == 0 &&
			 lm_render_params_resolve(&given, NULL, err, sizeof(err)) == 0 &&
			 lm_render_params_resolve(&none, NULL, err, sizeof(err)) == 0,
		 "%s", err);
	LM_NOTE("automatic budget: target 5 %% %d+%d, 2 %% %d+%d, 0.5 %% %d+%d", loose.rows,
		loose.columns, r.rows, r.columns, tight.rows, tight.columns);
	LM_CHECK(loose.columns < r.columns && r.columns < tight.columns, "columns %d %d %d",
		 loose.columns, r.columns, tight.columns);
	LM_CHECK(loose.rows >= 100 && tight.rows <= 600 && loose.rows <= tight.rows, "rows %d %d",
		 loose.rows, tight.rows);
	LM_CHECK(given.rows == 50 && given.columns == r.columns, "given rows: %d+%d", given.rows,
		 given.columns);
	LM_CHECK(none.rows == lm_param_find("rows")->def &&
			 none.columns == lm_param_find("columns")->def,
		 "no target: %d+%d, not the defaults", none.rows, none.columns);
	const char *bad[][2] = {
		{ "{\"scene\": \"cornell\", \"method\": \"reference\", \"target_error\": 0.02}",
		  "target_error: reference has no passes" },
		{ "{\"scene\": \"cornell\", \"target_error\": 2}", "target_error: 2 out of range" },
		{ "{\"scene\": \"cornell\", \"target_error\": -0.1}", "target_error: -0.1 out of range" },
	};
	for (size_t k = 0; k < sizeof(bad) / sizeof(bad[0]); k++) {
		int rc = lmd_jobspec_parse(bad[k][0], strlen(bad[k][0]), &js, field, sizeof(field), err,
					  sizeof(err));
		LM_CHECK(rc != 0 && !strcmp(field, "target_error") && strstr(err, bad[k][1]),
			 "%s: rc %d, field '%s', '%s'", bad[k][0], rc, field, err);
	}
	json_t *d = lmd_jobspec_describe();
	LM_CHECK(d, "describe");
	size_t i;
	json_t *m;
	int with = 0;
	json_array_foreach(json_object_get(d, "methods"), i, m) {
		const char *name = json_string_value(json_object_get(m, "name"));
		int has = json_object_get(json_object_get(m, "params"), "target_error") != NULL;
		int passes = !strcmp(name, "mrcs") || !strcmp(name, "importance") ||
			     !strcmp(name, "lightslice");
		LM_CHECK(has == passes, "%s: target_error %s", name, has ? "listed" : "missing");
		with += has;
	}
	json_decref(d);
	LM_CHECK(with == 3, "%d methods list target_error", with);
}

/* The automatic budget's rule (budget.c, lm_budget_columns): the columns
 * whose LM_TARGET_MIN_PASSES passes reach the target, from the pass
 * error measured at the first guess's columns; kept where re-clustering
 * would cost more than it saves, and within 4x of the first guess. */
#include "budget.h"
#include "job.h"

LM_TEST(budget_columns_rule)
{
	const double P = LM_TARGET_MIN_PASSES;
	/* the pass error whose P passes pass the stop rule, with the slack */
	struct lm_budget_probe b = { .target = 0.02, .columns = 400, .alpha = 1.0,
				     .t_cluster = 0.1, .t_column = 0.01 };
	size_t c0 = lm_budget_columns(&b);
	LM_CHECK(c0 == 400, "no measured error: %zu columns, not the first guess", c0);
	b.pass_error = 0.02 * sqrt(P) / lmi_job_error_margin(LM_TARGET_MIN_PASSES);
	size_t at = lm_budget_columns(&b);
	LM_CHECK(at > 400 && at < 520, "error at the stop rule's threshold: %zu columns", at);
	/* twice the error: about twice the columns with alpha 1 */
	b.pass_error *= 2;
	size_t more = lm_budget_columns(&b);
	LM_CHECK(more > 1.9 * at && more < 2.1 * at, "twice the error: %zu vs %zu", more, at);
	/* alpha 2: the square root of that ratio */
	b.alpha = 2.0;
	size_t sq = lm_budget_columns(&b);
	LM_CHECK(fabs((double)sq - sqrt(400.0 * more)) < 3, "alpha 2: %zu vs %.0f", sq,
		 sqrt(400.0 * more));
	/* a quarter of the error: fewer columns, when clustering is cheap */
	b.alpha = 1.0;
	b.pass_error /= 8;
	size_t fewer = lm_budget_columns(&b);
	LM_CHECK(fewer > 0.24 * at && fewer < 0.26 * at, "a quarter of the error: %zu vs %zu",
		 fewer, at);
	/* ... but not when the clustering costs more than the columns saved */
	b.t_cluster = 4 * 400 * b.t_column; /* the columns of 4 first passes */
	LM_CHECK(lm_budget_columns(&b) == 400, "expensive clustering: %zu", lm_budget_columns(&b));
	/* far too much error: at most 4x the first guess */
	b.t_cluster = 0;
	b.pass_error = 1.0;
	LM_CHECK(lm_budget_columns(&b) == 1600, "clamped: %zu", lm_budget_columns(&b));
	/* the first guess marks itself, a given count does not */
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .target_error = 0.02 };
	struct lm_render_params g = p;
	g.columns = 300;
	lm_budget_auto(&p);
	lm_budget_auto(&g);
	LM_CHECK(p.budget_auto && p.columns > 0 && !g.budget_auto && g.columns == 300,
		 "budget_auto %d (%d columns), given %d (%d)", p.budget_auto, p.columns,
		 g.budget_auto, g.columns);
}

/* The pilot's pass error (budget.c: the exact variance of one pass at
 * hold-out rows) predicts the passes' true error: over 10 seeds, the
 * true error of 4 passes against pass_error / 2, within 30 % in at least
 * 8; and the pilot picked the columns (the clustering it ran is the
 * one rendered). */
static void pilot_predicts(const char *scene, int W, int H, size_t nvpl, double target)
{
	char err[512] = "";
	struct calib_world w;
	enum { SEEDS = 10 };
	double ratio[SEEDS];
	int within = 0;
	size_t cmin = SIZE_MAX, cmax = 0;
	LM_CHECK(calib_open(&w, scene, W, H, nvpl, 0, 0, err, sizeof(err)) == 0, "%s: %s", scene,
		 err);
	for (int s = 0; s < SEEDS; s++) {
		struct lm_render_params p = w.p;
		struct lm_render_stats st;
		struct lm_image *img = NULL;
		p.seed = 301 + (uint64_t)s;
		p.target_error = target;
		p.passes = LM_TARGET_MIN_PASSES;
		LM_CHECK(lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err)) == 0,
			 "%s: %s", scene, err);
		double t = lm_image_rel_rms(img, w.ref);
		lm_image_free(img);
		LM_CHECK(st.budget_clusterings >= 1 && st.budget_pass_error > 0 &&
				 st.passes == LM_TARGET_MIN_PASSES,
			 "%s seed %d: %d clusterings, pass error %g, %zu passes", scene, s,
			 st.budget_clusterings, st.budget_pass_error, st.passes);
		ratio[s] = t / (st.budget_pass_error / sqrt(LM_TARGET_MIN_PASSES));
		within += fabs(ratio[s] - 1) <= 0.3;
		cmin = st.clusters < cmin ? st.clusters : cmin;
		cmax = st.clusters > cmax ? st.clusters : cmax;
	}
	qsort(ratio, SEEDS, sizeof(*ratio), cmp_double);
	LM_NOTE("%s %dx%d, %zu VPLs, target %.3f: %zu..%zu columns; true / predicted (4 passes) min %.3f median %.3f max %.3f; %d of %d within 30 %%",
		scene, W, H, nvpl, target, cmin, cmax, ratio[0], ratio[SEEDS / 2], ratio[SEEDS - 1],
		within, SEEDS);
	LM_CHECK(within >= 8, "%s: %d of %d within 30 %%", scene, within, SEEDS);
	calib_close(&w);
}

LM_TEST(budget_pilot_predicts_cornell)
{
	pilot_predicts("cornell", 32, 32, 2000, 0.02);
}

LM_TEST(budget_pilot_predicts_temple)
{
	pilot_predicts("temple", 40, 30, 2000, 0.02);
}

/* target_error with the automatic budget (the pilot's columns): below
 * the target in true error in at least 9 of 10 seeds, as with a given
 * budget. */
LM_TEST(budget_target_error_cornell)
{
	target_stops_below("cornell", 32, 32, 2000, 0, 0, 0.02);
}

LM_TEST(budget_target_error_temple)
{
	target_stops_below("temple", 40, 30, 2000, 0, 0, 0.02);
}
