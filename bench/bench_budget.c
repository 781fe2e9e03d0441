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

	struct bench_setup b;
	struct lm_image *full = NULL;
	int status = 1;
	if (bench_setup_open(&b, scene, &p, K, frac, err, sizeof(err)))
		goto fail;
	printf("truth: %zu pixels, %.1f CPU s\n", K, b.t_truth);
	printf("reference: %.1f CPU s (from %.1f %% of its columns), %.4g shadow rays\n", b.t_ref,
	       100 * frac, b.rays_ref);
	if (refpath && !(full = lm_image_read_exr(refpath, err, sizeof(err))))
		goto fail;
	fflush(stdout);
	for (int k = 0; k < seeds; k++) {
		struct lm_image *img = NULL;
		struct lm_render_stats st;
		struct levels_watch w = { .t = &b.truth, .t0 = cpu_now(), .reached = { -1, -1, -1 } };
		p.seed = (uint64_t)(first + k);
		p.t_origin = lm_now();
		if (lm_render(b.scene, b.bvh, &p, &img, &st, bench_levels_progress, &w, err, sizeof(err)))
			goto fail;
		double cpu = cpu_now() - w.t0 - w.excluded, se;
		double e = truth_error(&b.truth, img, &se);
		size_t ho = st.budget_clusterings ? lm_budget_holdout_count(st.rows) : 0;
		double rays = (double)(st.rows + ho) * b.vpls->count + (double)st.columns * b.gbuf->samples;
		printf("seed %d: %zu+%zu (%d clusterings, pass error %.4f), %zu passes, ended by %s;"
		       " true %.5f (+-%.5f) est %.5f; CPU to 5/2/1 %%:", first + k, st.rows,
		       st.clusters, st.budget_clusterings, st.budget_pass_error, st.passes,
		       st.stopped_by, e, se, st.estimated_error);
		for (int l = 0; l < 3; l++)
			bench_print_time(w.reached[l]);
		printf("; stop %.2f CPU s = 1/%.1f of the reference; rays 1/%.1f",
		       cpu, b.t_ref / cpu, b.rays_ref / rays);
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
	lm_image_free(full);
	bench_setup_close(&b);
	return status;
}
