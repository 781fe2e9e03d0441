/* bench_completion.c -- matrix completion (issue 36) against MRCS with
 * the automatic budget, LightSlice and lightcuts at equal CPU time.
 *
 *   bench_completion SCENE [--width W] [--height H] [--vpls N] [--pixels K]
 *                    [--target-error E] [--seed S] [--fractions F1,F2,..]
 *                    [--columns C | --col-factor X] [--skip-lightcuts]
 *                    [--skip-lightslice] [--ref-fraction F]
 *                    [--mrcs-cap T | --mrcs-cap-share X]
 *                    [--over X] [--pass-wait X] [--ref PATH.exr] [--save DIR]
 *                    [--bias F1,F2,..] [other render options of the table]
 *
 * DESIGN
 * The truth is the harness's (harness.h): the reference at K random
 * pixels (default 2048), exact, and the reference's CPU time from its
 * first F (1 %) of columns.  First MRCS with target_error E (default
 * 0.02) and the automatic budget runs to its stop, or is cancelled at T
 * CPU seconds (--mrcs-cap, or X times the reference's with
 * --mrcs-cap-share; its finished passes stand, below): its CPU seconds T and true
 * error e_M, and its time to E.  Then each other method runs with as many passes as
 * fit, its images watched after every batch: the image last published
 * before T CPU seconds is its "equal time" image, and the first CPU
 * second at which an image is under e_M is its "time to MRCS's error";
 * the render is cancelled at X T (--over, default 1) or at that time,
 * whichever is first.  Only finished passes are scored (harness.h,
 * struct equal_time): an equal-time image published inside pass k >= 2
 * gives way to its k - 1 finished passes (the request rendered again with
 * passes k - 1, at the watched run's CPU second where pass k - 1 ended),
 * and one inside the first pass is reported as "no finished pass by the
 * equal time" with the share of that pass done, by CPU time (the render
 * then runs on to that pass's end, or to X T with --pass-wait, default 3)
 * or for lightcuts by its rows -- no error figure: an unfinished pass's
 * image is its done share scaled by n / done (141-506 % on grandcentral,
 * bench/TUNING.md).  The times to an error count images of finished
 * passes only (pass 2 on, or the final one); when MRCS has no finished
 * pass by its cap, the others run to the cap with no error of MRCS's to
 * reach.  Completion runs with MRCS's rows, at each sampled
 * fraction of --fractions (default 0.05,0.1,0.2), with --columns (or
 * --col-factor X times MRCS's, default 2), and prints its sampled share,
 * ranks and where its column time went.  Lightcuts (one pass of
 * coarse-to-fine previews) is cut at T like the others and prints the
 * share it had done.  With --ref (a full reference EXR of the same VPLs)
 * each equal-time image's full-image error is printed beside, to check
 * the estimator.  Beside each relative RMS error, the same error without
 * the 1 % of pixels of largest squared error (bench_trimmed_error,
 * harness.h; of the truth's K pixels, or of the full image's).  With
 * --save DIR the equal-time images are written as DIR/SCENE-METHOD.png
 * (exposure 0) and .exr (uncompressed, for bench/error_tail.py); one of no
 * finished pass as SCENE-METHOD-unfinished.png and .exr.  --bias F1,..:
 * instead, one pass of MRCS with --columns C and MRCS's rows, then one
 * pass of completion at each fraction with the same rows, columns and
 * seed (so the same representatives): the true error of each, and
 * completion's difference from that MRCS pass (the recovery's own error).
 * CPU seconds are the process's, all threads, without the time spent
 * measuring.  Rays.  Exit 0, 1 on a failed render, 2 on bad arguments. */
#include "harness/harness.h"
#include "cli_args.h"
#include "image.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct opts {
	const char *scene, *refpath, *save;
	char fractions[256], bias[256];
	double target, frac, colf, cap, cap_share, over, wait;
	size_t K;
	int columns, lightcuts, lightslice;
};

struct watch {
	const struct truth *t;
	double t0, excluded;
	double budget;  /* equal time: the last image before it stands (0: none) */
	double stop;    /* cancelled past it (0: never) ... */
	double wait;    /* ... but with no finished pass by the equal time, not
			 * before that pass ends or this (CPU s): its share done */
	double target;
	double reached; /* CPU to the first image of finished passes under
			 * target (pass 2 on, or the final one; -1: never) */
	struct equal_time at; /* the equal-time image (harness.h) */
	double frac_at; /* the render's share done at it */
	int pass;       /* the pass of the last image, */
	double t_pass;  /* and the CPU second of that pass's first image */
	double t_cols;  /* CPU at the first report of the columns stage (-1: none) */
	int images;
	struct lm_image *keep; /* a copy of the equal-time image */
};

static void keep_image(struct watch *w, const struct lm_image *img)
{
	if (!w->keep || w->keep->width != img->width || w->keep->height != img->height) {
		lm_image_free(w->keep);
		w->keep = lm_image_create(img->width, img->height);
	}
	if (w->keep)
		memcpy(w->keep->rgb, img->rgb, (size_t)img->width * img->height * 3 * sizeof(float));
}

/* Whether the render runs on past its stop: its equal-time image holds no
 * finished pass and that pass has not ended yet. */
static int waiting(const struct watch *w, double t)
{
	return w->at.pass == 1 && !w->at.final && w->at.t_end < 0 && t <= w->wait;
}

/* An image at CPU second t (final: the render's last): its error, the
 * ends of passes, and whether it is the equal-time one.  Returns 1 when
 * the render may stop. */
static int watch_image(struct watch *w, const struct lm_image *img, double t, double frac,
		       int pass, int final)
{
	if (final || pass != w->pass) { /* the last image's pass has ended */
		if (w->at.pass == w->pass && !w->at.final && w->at.t_end < 0)
			w->at.t_end = t;
		w->pass = pass;
		w->t_pass = t;
	}
	double e = truth_error(w->t, img, NULL);
	if (w->reached < 0 && e < w->target && bench_finished_passes(pass, final) >= 1)
		w->reached = t;
	if (w->budget <= 0 || t <= w->budget) {
		w->at = (struct equal_time){ .pass = pass, .final = final, .t = t, .err = e,
					     .trim = truth_error_trimmed(w->t, img),
					     .budget = w->budget, .t_start = w->t_pass,
					     .t_end = -1, .share = -1 };
		w->frac_at = frac;
		w->images++;
		keep_image(w, img);
	}
	return w->budget > 0 && t > w->budget && w->reached >= 0 && !waiting(w, t);
}

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct watch *w = ud;
	double c0 = cpu_now(), t = c0 - w->t0 - w->excluded;
	if (w->stop > 0 && t > w->stop && !waiting(w, t))
		return 1;
	if (w->t_cols < 0 && p->stage && !strcmp(p->stage, "columns"))
		w->t_cols = t;
	if (!p->image || p->pass < 1)
		return 0;
	int done = watch_image(w, p->image, t, p->fraction, p->pass, 0);
	w->excluded += cpu_now() - c0;
	return done;
}

static void print_time(const char *label, double t)
{
	if (t < 0)
		printf(" %s -", label);
	else
		printf(" %s %.2f", label, t);
}

/* Renders p watched; *w and *st filled.  Returns 0 (cancelled by the
 * watch counts as done) or -1 with err set. */
static int run(const struct bench_setup *b, struct lm_render_params p, struct watch *w,
	       struct lm_render_stats *st, char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	w->t0 = cpu_now();
	w->excluded = 0;
	w->reached = -1;
	w->at = (struct equal_time){ .pass = -1, .t = -1, .err = -1, .trim = -1,
				     .budget = w->budget, .t_start = -1, .t_end = -1, .share = -1 };
	w->frac_at = 0;
	w->pass = -1;
	w->t_pass = -1;
	w->t_cols = -1;
	w->images = 0;
	p.t_origin = lm_now();
	memset(st, 0, sizeof(*st));
	int rc = lm_render(b->scene, b->bvh, &p, &img, st, on_progress, w, err, errlen);
	if (rc == 0 && img) /* finished: its final image */
		watch_image(w, img, cpu_now() - w->t0 - w->excluded, 1.0, (int)st->passes, 1);
	lm_image_free(img);
	return rc == 0 || rc == -ECANCELED ? 0 : -1;
}

/* The equal-time image's line (bench_equal_time_text) into buf.  An image
 * inside pass k >= 2 gives way to its k - 1 finished passes: p rendered
 * again with passes k - 1 (the same seeds, so the same passes where the
 * request is deterministic), scored, at the watched run's end of pass
 * k - 1.  Returns the finished passes scored (0: none, not scored), or -1
 * with err set. */
static int score(const struct bench_setup *b, struct lm_render_params p, struct watch *w,
		 char *buf, size_t len, char *err, size_t errlen)
{
	int n = bench_equal_time_text(&w->at, buf, len);
	if (n < 1 || w->at.final)
		return n;
	struct lm_image *img = NULL;
	p.passes = n;
	p.target_error = 0;
	p.time_limit = 0;
	if (lm_render(b->scene, b->bvh, &p, &img, NULL, NULL, NULL, err, errlen))
		return -1;
	w->at.err = truth_error(w->t, img, NULL);
	w->at.trim = truth_error_trimmed(w->t, img);
	w->at.t = w->at.t_start;
	w->at.pass = n;
	w->at.final = 1;
	keep_image(w, img);
	lm_image_free(img);
	size_t m = strlen(buf);
	snprintf(buf + m, len - m, ": true %.5f", w->at.err);
	bench_trim_text(w->at.trim, buf, len);
	m = strlen(buf);
	snprintf(buf + m, len - m, " (its %d passes rendered again)", n);
	return n;
}

/* The equal-time image: its full-image error (with --ref) and its PNG
 * (with --save). */
static void report_kept(const struct opts *o, const struct lm_image *full, struct watch *w,
			const char *label)
{
	if (!w->keep)
		return;
	if (full && w->at.final) {
		char trim[128] = "";
		bench_trim_text(image_error_trimmed(w->keep, full), trim, sizeof(trim));
		printf("  %s full-image true %.5f%s\n", label, lm_image_rel_rms(w->keep, full),
		       trim);
	} else if (full)
		printf("  %s full-image: no finished pass\n", label);
	if (o->save) { /* an unfinished pass's image is not the method's */
		char path[4096], err[256];
		snprintf(path, sizeof(path), "%s/%s-%s%s.png", o->save, o->scene, label,
			 w->at.final ? "" : "-unfinished");
		if (lm_image_write_png(w->keep, path, 0.0f, err, sizeof(err)))
			fprintf(stderr, "bench_completion: %s: %s\n", path, err);
		struct lm_exr_options raw = { .compression = LM_EXR_NONE }; /* error_tail.py's */
		snprintf(path + strlen(path) - 4, 5, ".exr");
		if (lm_image_write_exr(w->keep, path, &raw, err, sizeof(err)))
			fprintf(stderr, "bench_completion: %s: %s\n", path, err);
	}
	lm_image_free(w->keep);
	w->keep = NULL;
}

static void print_completion(const struct lm_render_params *q, const struct lm_render_stats *st,
			     const struct watch *w, const char *at)
{
	size_t tr = st->mc_traced_basis + st->mc_traced_random + st->mc_traced_adaptive;
	double col = st->t_mc_rays + st->t_mc_recover + st->t_mc_shade, cd = col > 0 ? col : 1;
	double lit = st->mc_lit ? (double)st->mc_lit : 1;
	printf("completion %.3f: %zu+%zu, at equal time: %s (columns from %.2f CPU s);",
	       q->sample_fraction, st->rows, st->clusters, at, w->t_cols);
	print_time("to mrcs's error", w->reached);
	printf("; traced %.1f %% of %.3g lit entries (basis %.1f, sampled %.1f, adaptive "
	       "%.1f %%), rank mean %.1f max %zu; column CPU seconds: rays %.0f %% recovery "
	       "%.0f %% shading %.0f %% of %.2f; rows %.2f clustering %.2f s wall\n",
	       100.0 * tr / lit, lit, 100.0 * st->mc_traced_basis / lit,
	       100.0 * st->mc_traced_random / lit, 100.0 * st->mc_traced_adaptive / lit,
	       st->mc_rank_mean, st->mc_rank_max, 100 * st->t_mc_rays / cd,
	       100 * st->t_mc_recover / cd, 100 * st->t_mc_shade / cd, col, st->t_rows,
	       st->t_clustering);
}

/* MRCS with the automatic budget to its stop (or the cap): T, e_M (its
 * finished passes only: score). */
static int run_mrcs(const struct opts *o, const struct bench_setup *b, struct lm_render_params p,
		    const struct lm_image *full, struct watch *w, struct lm_render_stats *st,
		    char *err, size_t errlen)
{
	double cap = o->cap > 0 ? o->cap : o->cap_share * b->t_ref;
	char at[512];
	p.target_error = o->target;
	w->budget = cap;
	w->stop = cap;
	w->wait = o->wait * cap;
	w->target = o->target;
	if (run(b, p, w, st, err, errlen))
		return -1;
	struct lm_render_params again = p; /* its budget, without the pilot */
	again.rows = (int)st->rows;
	again.columns = (int)st->clusters;
	int n = score(b, again, w, at, sizeof(at), err, errlen);
	if (n < 0)
		return -1;
	printf("mrcs target %.3f: %zu+%zu, %zu passes (%s): ", o->target, st->rows, st->clusters,
	       st->passes, st->stopped_by[0] ? st->stopped_by : "the cap");
	if (!strncmp(at, "at ", 3)) { /* a final image: the line as before */
		char trim[128] = "";
		bench_trim_text(w->at.trim, trim, sizeof(trim));
		printf("true %.5f%s in %.2f CPU s", w->at.err, trim, w->at.t);
	} else {
		printf("%s", at);
	}
	if (n > 0)
		printf(" = 1/%.1f of the reference", b->t_ref / w->at.t);
	printf(";");
	print_time("to the target", w->reached);
	if (w->reached > 0)
		printf(" (1/%.1f)", b->t_ref / w->reached);
	printf("; columns from %.2f CPU s; rows %.2f clustering %.2f columns %.2f s wall\n",
	       w->t_cols, st->t_rows, st->t_clustering, st->t_columns);
	report_kept(o, full, w, "mrcs");
	fflush(stdout);
	return 0;
}

/* One of the others at equal time, its line's "at" part into at (score).
 * Returns -1 with err set on a failed render. */
static int run_other(const struct bench_setup *b, const struct lm_render_params *q,
		     struct watch *w, struct lm_render_stats *st, char *at, size_t len, char *err,
		     size_t errlen)
{
	if (run(b, *q, w, st, err, errlen))
		return -1;
	if (q->method == LM_METHOD_LIGHTCUTS) /* one pass: its rows done */
		w->at.share = w->frac_at;
	return score(b, *q, w, at, len, err, errlen) < 0 ? -1 : 0;
}

/* LightSlice, completion at each fraction and lightcuts at MRCS's T (its
 * finished passes' time, else the cap: then there is no error of MRCS's
 * to reach). */
static int run_others(const struct opts *o, const struct bench_setup *b,
		      const struct lm_render_params *p, const struct lm_image *full,
		      struct watch *w, size_t mrows, size_t mcols, char *err, size_t errlen)
{
	struct lm_render_stats st;
	char at[512];
	double T = w->at.final ? w->at.t : w->budget;
	if (!(T > 0)) { /* no image to be equal to: the others would run unbounded */
		snprintf(err, errlen, "mrcs published no image within its cap: a larger cap");
		return -1;
	}
	w->target = w->at.final ? w->at.err : 0;
	w->budget = T;
	w->stop = o->over * T;
	w->wait = o->wait * T;
	struct lm_render_params q = *p;
	q.passes = 100000;
	if (o->lightslice) {
		q.method = LM_METHOD_LIGHTSLICE;
		if (run_other(b, &q, w, &st, at, sizeof(at), err, errlen))
			return -1;
		printf("lightslice: %zu slices x %zu columns, at equal time: %s;",
		       (size_t)b->resolved.slices, st.clusters, at);
		print_time("to mrcs's error", w->reached);
		printf("\n");
		report_kept(o, full, w, "lightslice");
		fflush(stdout);
	}
	char fr[256], *save = NULL;
	snprintf(fr, sizeof(fr), "%s", o->fractions);
	for (char *f = strtok_r(fr, ",", &save); f; f = strtok_r(NULL, ",", &save)) {
		q = *p;
		q.method = LM_METHOD_COMPLETION;
		q.passes = 100000;
		q.rows = (int)mrows;
		q.columns = o->columns > 0 ? o->columns : (int)(o->colf * mcols);
		q.sample_fraction = (float)atof(f);
		if (run_other(b, &q, w, &st, at, sizeof(at), err, errlen))
			return -1;
		print_completion(&q, &st, w, at);
		char label[64];
		snprintf(label, sizeof(label), "completion-%s", f);
		report_kept(o, full, w, label);
		fflush(stdout);
	}
	if (o->lightcuts) {
		q = *p;
		q.method = LM_METHOD_LIGHTCUTS;
		w->stop = T;
		w->wait = 0;
		if (run_other(b, &q, w, &st, at, sizeof(at), err, errlen))
			return -1;
		printf("lightcuts (cut_error default): %s, cut mean %.1f\n", at, st.cut_mean);
		report_kept(o, full, w, "lightcuts");
	}
	return 0;
}

/* The difference of img from ref at the truth's pixels, relative to the
 * truth's norm. */
static double diff_at(const struct truth *t, const struct lm_image *img, const struct lm_image *ref)
{
	double sd = 0, sr = 0;
	for (size_t i = 0; i < t->k; i++)
		for (int c = 0; c < 3; c++) {
			size_t x = 3 * (size_t)t->pix[i] + c;
			double d = (double)img->rgb[x] - ref->rgb[x];
			sd += d * d;
			sr += t->rgb[3 * i + c] * t->rgb[3 * i + c];
		}
	return sr > 0 ? sqrt(sd / sr) : 0;
}

/* --bias: one pass each, the same rows, columns and representatives. */
static int run_bias(const struct opts *o, const struct bench_setup *b, struct lm_render_params p,
		    char *err, size_t errlen)
{
	struct lm_render_stats st;
	struct watch w = { .t = &b->truth };
	p.passes = 1;
	p.rows = p.rows > 0 ? p.rows : 189;
	p.columns = o->columns > 0 ? o->columns : 1000;
	if (run(b, p, &w, &st, err, errlen))
		return -1;
	struct lm_image *mrcs = w.keep;
	w.keep = NULL;
	printf("bias: mrcs %zu+%zu, 1 pass: true %.5f in %.2f CPU s\n", st.rows, st.clusters,
	       w.at.err, w.at.t);
	fflush(stdout);
	char fr[256], *save = NULL;
	snprintf(fr, sizeof(fr), "%s", o->bias);
	for (char *f = strtok_r(fr, ",", &save); f; f = strtok_r(NULL, ",", &save)) {
		struct lm_render_params q = p;
		q.method = LM_METHOD_COMPLETION;
		q.sample_fraction = (float)atof(f);
		if (run(b, q, &w, &st, err, errlen)) {
			lm_image_free(mrcs);
			return -1;
		}
		size_t tr = st.mc_traced_basis + st.mc_traced_random + st.mc_traced_adaptive;
		printf("bias: completion %.3f: traced %.1f %% of lit entries, rank mean %.1f: true "
		       "%.5f, from mrcs's pass %.5f, in %.2f CPU s\n",
		       q.sample_fraction, 100.0 * tr / (st.mc_lit ? st.mc_lit : 1), st.mc_rank_mean,
		       w.at.err, mrcs && w.keep ? diff_at(&b->truth, w.keep, mrcs) : -1, w.at.t);
		fflush(stdout);
		lm_image_free(w.keep);
		w.keep = NULL;
	}
	lm_image_free(mrcs);
	return 0;
}

static int usage(void)
{
	fprintf(stderr, "usage: bench_completion SCENE [--width W] [--height H] [--vpls N]\n"
			"       [--pixels K] [--target-error E] [--seed S] [--fractions F1,F2,..]\n"
			"       [--columns C | --col-factor X] [--skip-lightcuts] [--skip-lightslice]\n"
			"       [--ref-fraction F] [--mrcs-cap T | --mrcs-cap-share X] [--over X]\n"
			"       [--pass-wait X] [--ref PATH.exr] [--save DIR] [--bias F1,F2,..]\n");
	return 2;
}

/* Returns 0, or the exit status (2) after a message. */
static int parse(int argc, char **argv, struct opts *o, struct lm_render_params *p)
{
	for (int i = 1, rc; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (a[0] != '-') {
			o->scene = a;
			continue;
		}
		if (!strcmp(a, "--skip-lightcuts") || !strcmp(a, "--skip-lightslice")) {
			*(strcmp(a, "--skip-lightcuts") ? &o->lightslice : &o->lightcuts) = 0;
			continue;
		}
		if (!v)
			return usage();
		i++;
		if (!strcmp(a, "--pixels"))
			o->K = (size_t)atol(v);
		else if (!strcmp(a, "--target-error"))
			o->target = atof(v);
		else if (!strcmp(a, "--fractions"))
			snprintf(o->fractions, sizeof(o->fractions), "%s", v);
		else if (!strcmp(a, "--bias"))
			snprintf(o->bias, sizeof(o->bias), "%s", v);
		else if (!strcmp(a, "--columns"))
			o->columns = atoi(v);
		else if (!strcmp(a, "--col-factor"))
			o->colf = atof(v);
		else if (!strcmp(a, "--ref-fraction"))
			o->frac = atof(v);
		else if (!strcmp(a, "--mrcs-cap"))
			o->cap = atof(v);
		else if (!strcmp(a, "--mrcs-cap-share"))
			o->cap_share = atof(v);
		else if (!strcmp(a, "--over"))
			o->over = atof(v);
		else if (!strcmp(a, "--pass-wait"))
			o->wait = atof(v);
		else if (!strcmp(a, "--ref"))
			o->refpath = v;
		else if (!strcmp(a, "--save"))
			o->save = v;
		else if ((rc = lm_cli_parse_param("bench_completion", a, v, p)) < 0)
			return 2; /* the table's options, its ranges */
		else if (rc > 0)
			return usage();
	}
	if (!o->scene || o->K < 16 || !(o->target > 0) || !(o->frac > 0 && o->frac <= 1) ||
	    !(o->over >= 1) || !(o->wait >= 0) || o->cap < 0 || o->cap_share < 0)
		return usage();
	return 0;
}

int main(int argc, char **argv)
{
	char err[1024] = "";
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 320, .height = 240,
				      .vpls = 50000, .seed = 1, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .progress_interval = -1 };
	struct opts o = { .fractions = "0.05,0.1,0.2", .target = 0.02, .frac = 0.01, .colf = 2,
			  .over = 1, .wait = 3, .K = 2048, .lightcuts = 1, .lightslice = 1 };
	int rc = parse(argc, argv, &o, &p);
	if (rc)
		return rc;
	struct bench_setup b;
	struct lm_image *full = NULL;
	int status = 1;
	if (bench_setup_open(&b, o.scene, &p, o.K, o.frac, err, sizeof(err)))
		goto fail;
	printf("%s %dx%d spp %d, %zu VPLs, %zu gather points: truth at %zu pixels %.1f CPU s; "
	       "reference %.1f CPU s (from %.1f %% of its columns)\n",
	       o.scene, b.resolved.width, b.resolved.height, b.resolved.spp, b.vpls->count,
	       b.gbuf->samples, o.K, b.t_truth, b.t_ref, 100 * o.frac);
	fflush(stdout);
	if (o.refpath && !(full = lm_image_read_exr(o.refpath, err, sizeof(err))))
		goto fail;
	if (o.bias[0]) {
		if (run_bias(&o, &b, p, err, sizeof(err)))
			goto fail;
	} else {
		struct lm_render_stats st;
		struct watch w = { .t = &b.truth };
		if (run_mrcs(&o, &b, p, full, &w, &st, err, sizeof(err)) ||
		    run_others(&o, &b, &p, full, &w, st.rows, st.clusters, err, sizeof(err)))
			goto fail;
	}
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_completion: %s\n", err);
out:
	lm_image_free(full);
	bench_setup_close(&b);
	return status;
}
