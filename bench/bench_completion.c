/* bench_completion.c -- matrix completion (issue 36) against MRCS with
 * the automatic budget, LightSlice and lightcuts at equal CPU time.
 *
 *   bench_completion SCENE [--width W] [--height H] [--vpls N] [--pixels K]
 *                    [--target-error E] [--seed S] [--fractions F1,F2,..]
 *                    [--columns C | --col-factor X] [--skip-lightcuts]
 *                    [--ref-fraction F]
 *
 * DESIGN
 * The truth is bench_budget's: the reference at K random pixels (default
 * 2048), exact (every gather point of those pixels against every VPL),
 * and the reference's CPU time from its first F (1 %) of columns.  First
 * MRCS with target_error E (default 0.02) and the automatic budget runs to
 * its stop: its CPU seconds T and true error e_M.  Then each other method
 * runs with as many passes as fit, an image after every batch; the image
 * last published before T CPU seconds is its "equal time" image (the
 * render is cancelled there), and the first CPU second at which an image
 * is under e_M is its "time to MRCS's error".  Completion runs at each
 * sampled fraction of --fractions (default 0.05,0.1,0.2) with --columns
 * (or --col-factor X times MRCS's, default 2), and prints its sampled share, ranks and where its
 * column time went.  Lightcuts (one pass, no images to stop at) runs
 * whole.  CPU seconds are the process's, all threads, without the time
 * spent measuring.  Rays.  Exit 0, 1 on a failed render, 2 on bad
 * arguments. */
#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* The reference at K pixels: their indices and RGB values. */
struct truth {
	size_t k;
	uint32_t *pix;
	double *rgb; /* 3k */
};

/* The true error at the truth's pixels, and its standard error. */
static double truth_error(const struct truth *t, const struct lm_image *img, double *se)
{
	double sd = 0, sr = 0;
	for (size_t i = 0; i < t->k; i++)
		for (int c = 0; c < 3; c++) {
			double r = t->rgb[3 * i + c], d = img->rgb[3 * (size_t)t->pix[i] + c] - r;
			sd += d * d;
			sr += r * r;
		}
	double q = sr > 0 ? sd / sr : 0, v = 0;
	for (size_t i = 0; i < t->k && se; i++) {
		double di = 0, ri = 0;
		for (int c = 0; c < 3; c++) {
			double r = t->rgb[3 * i + c], d = img->rgb[3 * (size_t)t->pix[i] + c] - r;
			di += d * d;
			ri += r * r;
		}
		v += (di - q * ri) * (di - q * ri);
	}
	if (se) {
		double mr = sr / t->k, var_q = v / ((double)t->k * (t->k - 1)) / (mr * mr);
		*se = q > 0 ? sqrt(var_q) / (2 * sqrt(q)) : 0;
	}
	return sqrt(q);
}

/* The pixels' gather points' rows summed over the VPLs, resolved. */
static int truth_build(struct lm_oracle *o, const struct lm_gbuffer *g, size_t nvpl, size_t k,
		       struct truth *t, char *err, size_t errlen)
{
	size_t npix = (size_t)g->width * g->height;
	float *src = calloc(g->count * 3, sizeof(float)), *dst = malloc(npix * 3 * sizeof(float));
	float *em = malloc(npix * 3 * sizeof(float));
	uint32_t *pts = malloc(g->count * sizeof(uint32_t));
	float *rows = malloc(64 * nvpl * 3 * sizeof(float));
	size_t np = 0;
	lm_rng rng;
	t->k = k;
	t->pix = malloc(k * sizeof(uint32_t));
	t->rgb = malloc(3 * k * sizeof(double));
	if (!src || !dst || !em || !pts || !rows || !t->pix || !t->rgb) {
		snprintf(err, errlen, "out of memory");
		return -1;
	}
	lm_rng_seed(&rng, 0x7e57u, 0x9u);
	for (size_t i = 0; i < k; i++) {
		uint32_t p = lm_rng_below(&rng, (uint32_t)npix);
		t->pix[i] = p;
		pts[np++] = p;
		for (uint32_t e = g->extra[p]; e < g->extra[p + 1]; e++)
			pts[np++] = e;
	}
	for (size_t b = 0; b < np; b += 64) {
		size_t m = np - b < 64 ? np - b : 64;
		int rc = lm_oracle_rows(o, pts + b, m, rows);
		if (rc) {
			snprintf(err, errlen, "rows failed (%d)", rc);
			return -1;
		}
		for (size_t r = 0; r < m; r++)
			for (int c = 0; c < 3; c++) {
				double s = 0;
				for (size_t j = 0; j < nvpl; j++)
					s += rows[(r * nvpl + j) * 3 + c];
				src[3 * (size_t)pts[b + r] + c] = (float)s;
			}
	}
	lm_gbuffer_resolve(g, src, dst);
	lm_gbuffer_resolve(g, g->emission, em);
	for (size_t i = 0; i < k; i++)
		for (int c = 0; c < 3; c++)
			t->rgb[3 * i + c] = (double)em[3 * (size_t)t->pix[i] + c] +
					    dst[3 * (size_t)t->pix[i] + c];
	free(src);
	free(dst);
	free(em);
	free(pts);
	free(rows);
	return 0;
}

/* CPU seconds of the reference, from its first share f of the columns. */
static double reference_time(struct lm_oracle *o, size_t nvpl, double f)
{
	size_t m = (size_t)ceil(f * nvpl);
	uint32_t idx[16];
	float w[48];
	for (int k = 0; k < 48; k++)
		w[k] = 1.0f;
	double t = cpu_now();
	lm_oracle_clear(o);
	for (size_t j = 0; j < m; j += 16) {
		size_t b = m - j < 16 ? m - j : 16;
		for (size_t k = 0; k < b; k++)
			idx[k] = (uint32_t)(j + k);
		lm_oracle_add_columns(o, idx, w, b);
	}
	return (cpu_now() - t) * (double)nvpl / (double)m;
}

struct watch {
	const struct truth *t;
	double t0, excluded, budget, target;
	double reached;      /* CPU to the first image under target (-1: never) */
	double err_at;       /* the last image's error within the budget */
	double t_at;         /* and its CPU time */
	int images;
};

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct watch *w = ud;
	if (!p->image || p->pass < 1)
		return 0;
	double c0 = cpu_now(), t = c0 - w->t0 - w->excluded;
	if (w->budget > 0 && t > w->budget)
		return 1; /* past equal time: the last image stands */
	double e = truth_error(w->t, p->image, NULL);
	if (w->reached < 0 && e < w->target)
		w->reached = t;
	w->err_at = e;
	w->t_at = t;
	w->images++;
	w->excluded += cpu_now() - c0;
	return 0;
}

static void print_time(const char *label, double t)
{
	if (t < 0)
		printf(" %s -", label);
	else
		printf(" %s %.2f", label, t);
}

/* Renders p watched; *w filled.  Returns 0 (cancelled at the budget
 * counts as done) or -1 with err set. */
static int run(const struct lm_scene *s, const struct lm_bvh *b, struct lm_render_params p,
	       struct watch *w, struct lm_render_stats *st, char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	w->t0 = cpu_now();
	w->excluded = 0;
	w->reached = -1;
	w->err_at = -1;
	w->images = 0;
	p.t_origin = lm_now();
	memset(st, 0, sizeof(*st));
	int rc = lm_render(s, b, &p, &img, st, on_progress, w, err, errlen);
	if (rc == 0 && img) { /* finished within the budget: its final image */
		double e = truth_error(w->t, img, NULL);
		w->err_at = e;
		w->t_at = cpu_now() - w->t0 - w->excluded;
		if (w->reached < 0 && e < w->target)
			w->reached = w->t_at;
	}
	lm_image_free(img);
	return rc == 0 || rc == -ECANCELED ? 0 : -1;
}

static int usage(void)
{
	fprintf(stderr, "usage: bench_completion SCENE [--width W] [--height H] [--vpls N]\n"
			"       [--pixels K] [--target-error E] [--seed S] [--fractions F1,F2,..]\n"
			"       [--columns C] [--skip-lightcuts] [--ref-fraction F]\n");
	return 2;
}

int main(int argc, char **argv)
{
	char err[1024] = "", fr[256] = "0.05,0.1,0.2";
	const char *scene = NULL;
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 320, .height = 240,
				      .vpls = 50000, .seed = 1, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .progress_interval = -1 };
	double target = 0.02, frac = 0.01;
	size_t K = 2048;
	int columns = 0, lightcuts = 1;
	double colf = 2;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (a[0] != '-') {
			scene = a;
			continue;
		}
		if (!strcmp(a, "--skip-lightcuts")) {
			lightcuts = 0;
			continue;
		}
		if (!v)
			return usage();
		i++;
		if (!strcmp(a, "--vpls"))
			p.vpls = (size_t)atol(v);
		else if (!strcmp(a, "--width"))
			p.width = atoi(v);
		else if (!strcmp(a, "--height"))
			p.height = atoi(v);
		else if (!strcmp(a, "--pixels"))
			K = (size_t)atol(v);
		else if (!strcmp(a, "--target-error"))
			target = atof(v);
		else if (!strcmp(a, "--seed"))
			p.seed = (uint64_t)atol(v);
		else if (!strcmp(a, "--fractions"))
			snprintf(fr, sizeof(fr), "%s", v);
		else if (!strcmp(a, "--columns"))
			columns = atoi(v);
		else if (!strcmp(a, "--col-factor"))
			colf = atof(v);
		else if (!strcmp(a, "--ref-fraction"))
			frac = atof(v);
		else
			return usage();
	}
	if (!scene || K < 16 || !(target > 0) || !(frac > 0 && frac <= 1))
		return usage();
	struct lm_scene *s = lm_scene_open(scene, NULL, err, sizeof(err));
	struct lm_bvh *bvh = s ? lm_bvh_create(s, err, sizeof(err)) : NULL;
	struct lm_vpl_set *vs = NULL;
	struct lm_gbuffer *g = NULL;
	struct lm_oracle *o = NULL;
	struct truth t = { 0 };
	int status = 1;
	if (!bvh)
		goto fail;
	struct lm_vpl_params vp = { .count = p.vpls, .seed = 1 };
	if (!(vs = lm_vpl_trace(s, bvh, &vp, err, sizeof(err))))
		goto fail;
	p.vpl_set = vs;
	struct lm_render_params r = p;
	if (lm_render_params_resolve(&r, s, err, sizeof(err)))
		goto fail;
	if (!(g = lm_gbuffer_create_spp(s, bvh, NULL, NULL, r.width, r.height, r.spp, err,
					sizeof(err))))
		goto fail;
	struct lm_oracle_desc od = { .visibility = LM_VIS_RAYTRACE, .scene = s, .bvh = bvh,
				     .dmin = r.dmin };
	if (!(o = lm_oracle_create(&od, err, sizeof(err))) || lm_oracle_set_gbuffer(o, g) ||
	    lm_oracle_set_vpls(o, vs->vpls, vs->count))
		goto fail;
	double tt = cpu_now();
	if (truth_build(o, g, vs->count, K, &t, err, sizeof(err)))
		goto fail;
	double tref = reference_time(o, vs->count, frac);
	printf("%s %dx%d spp %d, %zu VPLs, %zu gather points: truth at %zu pixels %.1f CPU s; "
	       "reference %.1f CPU s (from %.1f %% of its columns)\n",
	       scene, r.width, r.height, r.spp, vs->count, g->samples, K, cpu_now() - tt, tref,
	       100 * frac);
	lm_oracle_destroy(o);
	o = NULL;
	fflush(stdout);

	/* MRCS, automatic budget, to its stop. */
	struct lm_render_stats st;
	struct watch w = { .t = &t, .target = target };
	struct lm_render_params m = p;
	m.target_error = target;
	if (run(s, bvh, m, &w, &st, err, sizeof(err)))
		goto fail;
	double T = w.t_at, eM = w.err_at;
	printf("mrcs target %.3f: %zu+%zu, %zu passes (%s): true %.5f in %.2f CPU s = 1/%.1f of "
	       "the reference; rows %.2f clustering %.2f columns %.2f s wall\n",
	       target, st.rows, st.clusters, st.passes, st.stopped_by, eM, T, tref / T, st.t_rows,
	       st.t_clustering, st.t_columns);
	size_t mcols = st.clusters;
	fflush(stdout);

	/* The others at equal CPU time, and their time to MRCS's error. */
	struct lm_render_params q = p;
	q.passes = 100000;
	q.method = LM_METHOD_LIGHTSLICE;
	w.budget = T;
	w.target = eM;
	q.columns = 0;
	if (run(s, bvh, q, &w, &st, err, sizeof(err)))
		goto fail;
	printf("lightslice: %zu slices x %zu columns, %zu passes: at %.2f CPU s true %.5f;",
	       (size_t)r.slices, st.clusters, st.passes, w.t_at, w.err_at);
	print_time("to mrcs's error", w.reached);
	printf("\n");
	fflush(stdout);
	char *save = NULL;
	for (char *f = strtok_r(fr, ",", &save); f; f = strtok_r(NULL, ",", &save)) {
		q = p;
		q.method = LM_METHOD_COMPLETION;
		q.passes = 100000;
		q.columns = columns > 0 ? columns : (int)(colf * mcols);
		q.sample_fraction = (float)atof(f);
		if (run(s, bvh, q, &w, &st, err, sizeof(err)))
			goto fail;
		size_t tr = st.mc_traced_basis + st.mc_traced_random + st.mc_traced_adaptive;
		double col = st.t_mc_rays + st.t_mc_recover + st.t_mc_shade;
		printf("completion %.3f: %zu columns, %zu passes: at %.2f CPU s true %.5f;",
		       q.sample_fraction, st.clusters, st.passes, w.t_at, w.err_at);
		print_time("to mrcs's error", w.reached);
		printf("; traced %.1f %% of %.3g lit entries (basis %.1f, sampled %.1f, adaptive "
		       "%.1f %%), rank mean %.1f max %zu; column CPU seconds: rays %.0f %% recovery "
		       "%.0f %% shading %.0f %% of %.2f; rows %.2f clustering %.2f\n",
		       100.0 * tr / (st.mc_lit ? st.mc_lit : 1), (double)st.mc_lit,
		       100.0 * st.mc_traced_basis / (st.mc_lit ? st.mc_lit : 1),
		       100.0 * st.mc_traced_random / (st.mc_lit ? st.mc_lit : 1),
		       100.0 * st.mc_traced_adaptive / (st.mc_lit ? st.mc_lit : 1), st.mc_rank_mean,
		       st.mc_rank_max, 100 * st.t_mc_rays / col, 100 * st.t_mc_recover / col,
		       100 * st.t_mc_shade / col, col, st.t_rows, st.t_clustering);
		fflush(stdout);
	}
	if (lightcuts) {
		q = p;
		q.method = LM_METHOD_LIGHTCUTS;
		w.budget = 0;
		if (run(s, bvh, q, &w, &st, err, sizeof(err)))
			goto fail;
		printf("lightcuts (whole, cut_error default): %.2f CPU s true %.5f, cut mean %.1f\n",
		       w.t_at, w.err_at, st.cut_mean);
	}
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_completion: %s\n", err);
out:
	free(t.pix);
	free(t.rgb);
	lm_oracle_destroy(o);
	lm_gbuffer_free(g);
	lm_vpl_set_free(vs);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
	return status;
}
