/* bench_budget.c -- the automatic budget at sizes whose full reference is
 * out of reach here (issue 24's target: temple 640x480, 100k VPLs): the
 * time an MRCS render with a target error takes to reach 5 / 2 / 1 % true
 * error and to stop, against the reference's time.
 *
 *   bench_budget SCENE [--width W] [--height H] [--vpls N] [--target-error E]
 *                [--rows R] [--columns C] [--seeds K] [--first S]
 *                [--pixels K] [--ref-fraction F] [--ref PATH.exr]
 *
 * DESIGN
 * The truth is the reference at K random pixels (default 4096), exactly:
 * every gather point of those pixels against every VPL (the oracle's
 * rows, summed over the VPLs, resolved with the G-buffer's weights as the
 * renderer resolves, emission added), so the true relative RMS error of
 * an image is estimated from those pixels' squared errors and norms (a
 * ratio estimator; its standard error, by the delta method, is printed).
 * With --ref (a full reference EXR of the same VPLs), the full image's
 * error is printed beside it at the end, to check the estimator.  The
 * reference's time is that of its first F (default 1 %) of the VPLs'
 * columns, rendered as method_reference renders them, times 1 / F.  The
 * VPLs are traced once (seed 1), as in bench_error.  Per method seed: one
 * MRCS render (rows and columns 0: the automatic budget) with an image
 * after every batch; printed: the CPU seconds to the first image under
 * 5, 2 and 1 % ("-": never), at the stop, and the shadow rays (rows with
 * the pilot's hold-out, and columns x gather points) against the
 * reference's (VPLs x gather points).  CPU seconds are the process's, all
 * threads, without the time spent measuring.  Ray visibility.  Exit 0, 1
 * on a failed render, 2 on bad arguments.
 */
#include "bvh.h"
#include "cli_args.h"
#include "budget.h"
#include "gbuffer.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static const double levels[3] = { 0.05, 0.02, 0.01 };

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
	double t0, excluded, reached[3];
};

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct watch *w = ud;
	if (!p->image || p->pass < 1)
		return 0;
	double c0 = cpu_now(), t = c0 - w->t0 - w->excluded;
	double e = truth_error(w->t, p->image, NULL);
	for (int k = 0; k < 3; k++)
		if (w->reached[k] < 0 && e < levels[k])
			w->reached[k] = t;
	w->excluded += cpu_now() - c0;
	return 0;
}

static int usage(void)
{
	fprintf(stderr, "usage: bench_budget SCENE [--width W] [--height H] [--vpls N]\n"
			"       [--target-error E] [--rows R] [--columns C] [--seeds K] [--first S]\n"
			"       [--pixels K] [--ref-fraction F] [--ref PATH.exr]\n");
	return 2;
}

static void print_time(double t)
{
	if (t < 0)
		printf("%8s", "-");
	else
		printf("%8.2f", t);
}

int main(int argc, char **argv)
{
	char err[1024] = "";
	const char *scene = NULL, *refpath = NULL;
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 160, .height = 120,
				      .vpls = 20000, .seed = 1, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .target_error = 0.02,
				      .progress_interval = -1 };
	int seeds = 1, first = 1;
	size_t K = 4096;
	double frac = 0.01;
	for (int i = 1, rc; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (a[0] != '-') {
			scene = a;
			continue;
		}
		if (!v)
			return usage();
		i++;
		if (!strcmp(a, "--seeds"))
			seeds = atoi(v);
		else if (!strcmp(a, "--first"))
			first = atoi(v);
		else if (!strcmp(a, "--pixels"))
			K = (size_t)atol(v);
		else if (!strcmp(a, "--ref-fraction"))
			frac = atof(v);
		else if (!strcmp(a, "--ref"))
			refpath = v;
		else if ((rc = lm_cli_parse_param("bench_budget", a, v, &p)) < 0)
			return 2; /* the table's options, its ranges */
		else if (rc > 0)
			return usage();
	}
	if (!scene || seeds < 1 || K < 16 || !(frac > 0 && frac <= 1) || !(p.target_error > 0))
		return usage();

	struct lm_scene *s = lm_scene_open(scene, NULL, err, sizeof(err));
	struct lm_bvh *bvh = s ? lm_bvh_create(s, err, sizeof(err)) : NULL;
	struct lm_vpl_set *vs = NULL;
	struct lm_gbuffer *g = NULL;
	struct lm_oracle *o = NULL;
	struct lm_image *full = NULL;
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
	printf("truth: %zu pixels, %.1f CPU s\n", K, cpu_now() - tt);
	double tref = reference_time(o, vs->count, frac);
	double rays_ref = (double)vs->count * g->samples;
	printf("reference: %.1f CPU s (from %.1f %% of its columns), %.4g shadow rays\n", tref,
	       100 * frac, rays_ref);
	lm_oracle_destroy(o);
	o = NULL;
	if (refpath && !(full = lm_image_read_exr(refpath, err, sizeof(err))))
		goto fail;
	fflush(stdout);
	for (int k = 0; k < seeds; k++) {
		struct lm_image *img = NULL;
		struct lm_render_stats st;
		struct watch w = { &t, cpu_now(), 0, { -1, -1, -1 } };
		p.seed = (uint64_t)(first + k);
		p.t_origin = lm_now();
		if (lm_render(s, bvh, &p, &img, &st, on_progress, &w, err, sizeof(err)))
			goto fail;
		double cpu = cpu_now() - w.t0 - w.excluded, se;
		double e = truth_error(&t, img, &se);
		size_t ho = st.budget_clusterings ? lm_budget_holdout_count(st.rows) : 0;
		double rays = (double)(st.rows + ho) * vs->count + (double)st.columns * g->samples;
		printf("seed %d: %zu+%zu (%d clusterings, pass error %.4f), %zu passes, ended by %s;"
		       " true %.5f (+-%.5f) est %.5f; CPU to 5/2/1 %%:", first + k, st.rows,
		       st.clusters, st.budget_clusterings, st.budget_pass_error, st.passes,
		       st.stopped_by, e, se, st.estimated_error);
		for (int l = 0; l < 3; l++)
			print_time(w.reached[l]);
		printf("; stop %.2f CPU s = 1/%.1f of the reference; rays 1/%.1f",
		       cpu, tref / cpu, rays_ref / rays);
		if (full)
			printf("; full-image true %.5f", lm_image_rel_rms(img, full));
		printf("\n");
		printf("  seconds: rows %.2f clustering %.2f columns %.2f total %.2f (wall)\n",
		       st.t_rows, st.t_clustering, st.t_columns, st.t_total);
		fflush(stdout);
		lm_image_free(img);
	}
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_budget: %s\n", err);
out:
	free(t.pix);
	free(t.rgb);
	lm_image_free(full);
	lm_oracle_destroy(o);
	lm_gbuffer_free(g);
	lm_vpl_set_free(vs);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
	return status;
}
