/* bench_error.c -- the error estimate against the truth, and the time a
 * progressive render takes to reach a given true error (issue 24).
 *
 *   bench_error SCENE [--rows R] [--columns C] [--vpls N] [--width W]
 *               [--height H] [--seeds K] [--first S] [--ref PATH.exr]
 *               [--passes P | --limit T] [--target-error E]
 *               [--alternate] [--min-rounds K]
 *
 * DESIGN
 * The VPLs are traced once (seed 1) and shared by every render, so the
 * reference (all VPLs, the same oracle; read from --ref when that file
 * exists, else rendered and written there, its time printed) is the
 * truth the estimate is about.  Per method seed:
 *   --passes P: one MRCS render of P passes; prints the estimated and the
 *     true error of the final image and their ratio (the calibration);
 *   --limit T: passes until T seconds (or --target-error), an image
 *     published after every batch of columns; prints the first time the
 *     published image's true error is under 5 %, 2 % and 1 % ("-": not
 *     within T), counted from the render's start, and what ended it; only
 *     images that hold a finished pass count (pass 2 on, or the final
 *     one: bench_levels_progress), not a first pass's.
 * Times are the process's CPU seconds (every thread's user and system
 * time: on a machine shared with other jobs wall time moves with their
 * load, CPU time much less), the reference's too; the time spent
 * measuring the published images' error is not counted.
 * --alternate: MRCS with row/column alternation (alternate.h); each seed's
 * line then says how many row rounds ran and the rows it ended with;
 * --min-rounds K forces K rounds whatever the figures say (experiments).
 * Rows and columns 0: the renderer's choice (with a target error, the
 * automatic budget; else 300 and 900).  Summary: medians over the seeds.
 * Ray visibility.  Exit 0, 1 on a failed render, 2 on bad arguments.
 */
#include "harness/harness.h"
#include "cli_args.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static double median(double *v, int n)
{
	double s[256];
	int m = 0;
	for (int i = 0; i < n && m < 256; i++)
		if (v[i] >= 0)
			s[m++] = v[i];
	if (m * 2 <= n) /* most did not reach it */
		return -1;
	for (int i = 1; i < m; i++)
		for (int j = i; j > 0 && s[j - 1] > s[j]; j--) {
			double x = s[j];
			s[j] = s[j - 1];
			s[j - 1] = x;
		}
	/* the missing ones count as above every reached one */
	int k = n / 2;
	return k < m ? s[k] : -1;
}

/* One run: the arguments, and what the steps share. */
struct bench {
	const char *scene, *refpath;
	struct lm_render_params p;
	int seeds, first, passes;
	double limit;
	struct lm_scene *s;
	struct lm_bvh *bvh;
	struct lm_vpl_set *vs;
	struct lm_image *ref;
	double ratio[256], reached[3][256], np[256];
	char err[1024];
};

/* The arguments, by the option table (cli_args.h) and params.h's for the
 * render options.  Returns 0, 1 (--help: exit 0) or 2 (printed). */
static int bench_args(struct bench *b, int argc, char **argv)
{
	const struct lm_cli_opt opts[] = {
		{ "SCENE", LM_CLI_TEXT, 0, 0, &b->scene, NULL, NULL, "a built-in name or a file" },
		{ "--seeds", LM_CLI_INT, 1, 256, &b->seeds, NULL, NULL, "method seeds" },
		{ "--first", LM_CLI_INT, 0, 1000000, &b->first, NULL, NULL, "the first seed" },
		{ "--ref", LM_CLI_TEXT, 0, 0, &b->refpath, NULL, NULL,
		  "the reference EXR: read when it exists, else rendered and written" },
		{ "--passes", LM_CLI_INT, 0, 0, &b->passes, "passes", NULL,
		  "passes of each render (or --limit)" },
		{ "--limit", LM_CLI_REAL, 0, 0, &b->limit, "time_limit", NULL,
		  "CPU seconds of each render (or --passes)" },
		{ "--alternate", LM_CLI_FLAG, 0, 0, &b->p.alternate, NULL, NULL,
		  "row/column alternation" },
		{ "--min-rounds", LM_CLI_INT, 0, 100000, &b->p.alternate_min_rounds, NULL, NULL,
		  "alternation: at least this many row rounds" },
	};
	const struct lm_cli_program pg = {
		"bench_error", "SCENE [--passes P | --limit T] [options]", opts,
		sizeof(opts) / sizeof(opts[0]), &b->p
	};
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	if (rc)
		return rc < 0 ? 2 : 1;
	if (!b->scene || (b->passes > 0) == (b->limit > 0)) {
		fprintf(stderr, "bench_error: a scene and one of --passes and --limit, please "
				"(bench_error --help)\n");
		return 2;
	}
	return 0;
}

/* The VPLs (seed 1, shared by every render) and the reference: read from
 * --ref when that file exists, else rendered (its CPU time printed) and
 * written there (bench_reference, harness.h).  Returns 0, or -1 with
 * b->err set. */
static int bench_reference_open(struct bench *b)
{
	double cpu;
	if (bench_scene_open(b->scene, &b->p, &b->s, &b->bvh, &b->vs, b->err, sizeof(b->err)) ||
	    !(b->ref = bench_reference(b->s, b->bvh, &b->p, b->refpath, &cpu, NULL, b->err,
				       sizeof(b->err))))
		return -1;
	if (cpu >= 0)
		printf("reference: %.2f CPU s\n", cpu);
	return 0;
}

/* Method seed k: one render, its line.  Returns 0, or -1 with b->err. */
static int bench_seed(struct bench *b, int k)
{
	struct lm_render_params *p = &b->p;
	struct lm_image *img = NULL;
	struct lm_render_stats rs;
	struct levels_watch w = { .ref = b->ref, .t0 = cpu_now(), .reached = { -1, -1, -1 } };
	p->seed = (uint64_t)(b->first + k);
	p->t_origin = lm_now();
	lm_progress_fn watch = b->passes ? NULL : bench_levels_progress;
	if (lm_render(b->s, b->bvh, p, &img, &rs, watch, &w, b->err, sizeof(b->err)))
		return -1;
	double t = lm_image_rel_rms(img, b->ref);
	lm_image_free(img);
	b->ratio[k] = rs.estimated_error >= 0 ? rs.estimated_error / t : -1;
	b->np[k] = (double)rs.passes;
	if (b->passes) {
		printf("seed %d: %zu passes, true %.5f estimated %.5f ratio %.3f, %.2f CPU s, rows %zu (%zu rounds)\n",
		       b->first + k, rs.passes, t, rs.estimated_error, b->ratio[k],
		       cpu_now() - w.t0, rs.rows, rs.row_rounds);
		return 0;
	}
	printf("seed %d: rows %zu clusters %zu, to 5/2/1 %%:", b->first + k, rs.rows, rs.clusters);
	for (int l = 0; l < 3; l++) {
		b->reached[l][k] = w.reached[l];
		bench_print_time(w.reached[l]);
	}
	printf("  (%zu passes, final true %.5f est %.5f, ended by %s", rs.passes, t,
	       rs.estimated_error, rs.stopped_by);
	if (p->alternate) {
		printf("; %zu rounds:", rs.row_rounds);
		for (int d = 0; d < rs.alternate_steps; d++) {
			const struct lm_alternate_step *st = &rs.alternate_step[d];
			printf(" [pass %d %s, gain %.2f%s, c/t_pass %.1f, T/t_pass %.1f]",
			       st->pass, st->new_rows > st->rows ? "rows" : "passes",
			       st->gain, st->prior ? " prior" : "",
			       (st->t_row * st->rows + st->t_cluster) / st->t_pass,
			       st->horizon / st->t_pass);
		}
	}
	printf(")\n");
	return 0;
}

/* The summary line: medians over the seeds. */
static void bench_summary(struct bench *b, const struct lm_render_params *shown)
{
	int seeds = b->seeds;
	printf("%s %dx%d, %zu VPLs, rows %d columns %d, %d seeds: ", b->scene, b->p.width,
	       b->p.height, b->vs->count, shown->rows, shown->columns, seeds);
	if (!b->passes) {
		printf("median CPU seconds to 5/2/1 %%:");
		for (int l = 0; l < 3; l++)
			bench_print_time(median(b->reached[l], seeds));
		printf("  (limit %g s, median passes %.0f)\n", b->limit, median(b->np, seeds));
		return;
	}
	int within = 0;
	for (int k = 0; k < seeds; k++)
		within += fabs(b->ratio[k] - 1) <= 0.25;
	double r[256];
	memcpy(r, b->ratio, sizeof(double) * (size_t)seeds);
	double mn = 1e30, mx = -1e30;
	for (int k = 0; k < seeds; k++) {
		mn = fmin(mn, r[k]);
		mx = fmax(mx, r[k]);
	}
	printf("%d passes, estimated/true median %.3f min %.3f max %.3f, %d of %d within 25 %%\n",
	       b->passes, median(r, seeds), mn, mx, within, seeds);
}

int main(int argc, char **argv)
{
	static struct bench b = {
		.p = { .method = LM_METHOD_MRCS, .width = 160, .height = 120, .vpls = 20000,
		       .seed = 1, .visibility = LM_VIS_RAYTRACE, .preview_columns = -1 },
		.seeds = 8, .first = 1,
	};
	int status = bench_args(&b, argc, argv);
	if (status)
		return status == 1 ? 0 : status;
	status = 1;
	if (bench_reference_open(&b))
		goto fail;
	if (b.passes > 0)
		b.p.passes = b.passes;
	else {
		b.p.time_limit = b.limit;
		b.p.progress_interval = -1; /* an image after every batch */
	}
	struct lm_render_params shown = b.p;
	if (lm_render_params_resolve(&shown, b.s, b.err, sizeof(b.err)))
		goto fail;
	for (int k = 0; k < b.seeds; k++) {
		if (bench_seed(&b, k))
			goto fail;
		fflush(stdout);
	}
	bench_summary(&b, &shown);
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_error: %s\n", b.err);
out:
	lm_image_free(b.ref);
	bench_scene_close(b.s, b.bvh, b.vs);
	return status;
}
