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
 * error is printed beside it at the end, to check the estimator.  Beside
 * each relative RMS error, the same without the 1 % of pixels of largest
 * squared error (bench_trimmed_error, harness.h).  The
 * reference's time is that of its first F (default 1 %) of the VPLs'
 * columns, rendered as method_reference renders them, times 1 / F.  The
 * VPLs are traced once (seed 1), as in bench_error.  Per method seed: one
 * MRCS render (rows and columns 0: the automatic budget) with an image
 * after every batch; printed: the CPU seconds to the first image under
 * 5, 2 and 1 % ("-": never) among those that hold a finished pass (pass 2
 * on, or the final one: bench_levels_progress), at the stop, and the shadow rays (rows with
 * the pilot's hold-out, and columns x gather points) against the
 * reference's (VPLs x gather points).  CPU seconds are the process's, all
 * threads, without the time spent measuring.  Ray visibility.  Exit 0, 1
 * on a failed render, 2 on bad arguments.
 */
#include "harness/harness.h"
#include "cli_args.h"
#include "budget.h"
#include "image.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static int usage(void)
{
	fprintf(stderr, "usage: bench_budget SCENE [--width W] [--height H] [--vpls N]\n"
			"       [--target-error E] [--rows R] [--columns C] [--seeds K] [--first S]\n"
			"       [--pixels K] [--ref-fraction F] [--ref PATH.exr]\n");
	return 2;
}

/* The arguments: the bench's own, and the render options of the table. */
struct opts {
	const char *scene, *refpath;
	int seeds, first;
	size_t K;
	double frac;
};

/* Returns 0, or the exit status (2) after a message. */
static int parse(int argc, char **argv, struct opts *o, struct lm_render_params *p)
{
	for (int i = 1, rc; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (a[0] != '-') {
			o->scene = a;
			continue;
		}
		if (!v)
			return usage();
		i++;
		if (!strcmp(a, "--seeds"))
			o->seeds = atoi(v);
		else if (!strcmp(a, "--first"))
			o->first = atoi(v);
		else if (!strcmp(a, "--pixels"))
			o->K = (size_t)atol(v);
		else if (!strcmp(a, "--ref-fraction"))
			o->frac = atof(v);
		else if (!strcmp(a, "--ref"))
			o->refpath = v;
		else if ((rc = lm_cli_parse_param("bench_budget", a, v, p)) < 0)
			return 2; /* the table's options, its ranges */
		else if (rc > 0)
			return usage();
	}
	if (!o->scene || o->seeds < 1 || o->K < 16 || !(o->frac > 0 && o->frac <= 1) ||
	    !(p->target_error > 0))
		return usage();
	return 0;
}

/* Method seed `seed`: one render watched, its two lines.  Returns 0, or -1
 * with err set. */
static int run_seed(const struct bench_setup *b, struct lm_render_params *p, int seed,
		    const struct lm_image *full, char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	struct lm_render_stats st;
	struct levels_watch w = { .t = &b->truth, .t0 = cpu_now(), .reached = { -1, -1, -1 } };
	p->seed = (uint64_t)seed;
	p->t_origin = lm_now();
	if (lm_render(b->scene, b->bvh, p, &img, &st, bench_levels_progress, &w, err, errlen))
		return -1;
	double cpu = cpu_now() - w.t0 - w.excluded, se;
	double e = truth_error(&b->truth, img, &se);
	size_t ho = st.budget_clusterings ? lm_budget_holdout_count(st.rows) : 0;
	double rays = (double)(st.rows + ho) * b->vpls->count + (double)st.columns * b->gbuf->samples;
	char trim[128] = "";
	bench_trim_text(truth_error_trimmed(&b->truth, img), trim, sizeof(trim));
	printf("seed %d: %zu+%zu (%d clusterings, pass error %.4f), %zu passes, ended by %s;"
	       " true %.5f (+-%.5f)%s est %.5f; CPU to 5/2/1 %%:", seed, st.rows,
	       st.clusters, st.budget_clusterings, st.budget_pass_error, st.passes,
	       st.stopped_by, e, se, trim, st.estimated_error);
	for (int l = 0; l < 3; l++)
		bench_print_time(w.reached[l]);
	printf("; stop %.2f CPU s = 1/%.1f of the reference; rays 1/%.1f",
	       cpu, b->t_ref / cpu, b->rays_ref / rays);
	if (full) {
		trim[0] = 0;
		bench_trim_text(image_error_trimmed(img, full), trim, sizeof(trim));
		printf("; full-image true %.5f%s", lm_image_rel_rms(img, full), trim);
	}
	printf("\n");
	printf("  seconds: rows %.2f clustering %.2f columns %.2f total %.2f (wall)\n",
	       st.t_rows, st.t_clustering, st.t_columns, st.t_total);
	fflush(stdout);
	lm_image_free(img);
	return 0;
}

int main(int argc, char **argv)
{
	char err[1024] = "";
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 160, .height = 120,
				      .vpls = 20000, .seed = 1, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .target_error = 0.02,
				      .progress_interval = -1 };
	struct opts o = { .seeds = 1, .first = 1, .K = 4096, .frac = 0.01 };
	int rc = parse(argc, argv, &o, &p);
	if (rc)
		return rc;
	struct bench_setup b;
	struct lm_image *full = NULL;
	int status = 1;
	if (bench_setup_open(&b, o.scene, &p, o.K, o.frac, err, sizeof(err)))
		goto fail;
	printf("truth: %zu pixels, %.1f CPU s\n", o.K, b.t_truth);
	printf("reference: %.1f CPU s (from %.1f %% of its columns), %.4g shadow rays\n", b.t_ref,
	       100 * o.frac, b.rays_ref);
	if (o.refpath && !(full = lm_image_read_exr(o.refpath, err, sizeof(err))))
		goto fail;
	fflush(stdout);
	for (int k = 0; k < o.seeds; k++)
		if (run_seed(&b, &p, o.first + k, full, err, sizeof(err)))
			goto fail;
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_budget: %s\n", err);
out:
	lm_image_free(full);
	bench_setup_close(&b);
	return status;
}
