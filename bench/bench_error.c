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
 *     within T), counted from the render's start, and what ended it.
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
#include "bvh.h"
#include "cli_args.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

static const double levels[3] = { 0.05, 0.02, 0.01 };

/* The process's CPU seconds, all threads. */
static double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

struct watch {
	const struct lm_image *ref;
	double t0;         /* CPU seconds at the start */
	double excluded;   /* CPU seconds spent measuring, not rendering */
	double reached[3]; /* CPU seconds from t0, or -1 */
};

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct watch *w = ud;
	if (!p->image || p->pass < 1)
		return 0;
	double c0 = cpu_now(), t = c0 - w->t0 - w->excluded;
	double e = lm_image_rel_rms(p->image, w->ref);
	for (int k = 0; k < 3; k++)
		if (w->reached[k] < 0 && e < levels[k])
			w->reached[k] = t;
	w->excluded += cpu_now() - c0;
	return 0;
}

static int usage(void)
{
	fprintf(stderr, "usage: bench_error SCENE [--rows R] [--columns C] [--vpls N] [--width W]\n"
			"       [--height H] [--seeds K] [--first S] [--ref PATH.exr]\n"
			"       [--passes P | --limit T] [--target-error E]\n"
			"       [--alternate] [--min-rounds K]\n");
	return 2;
}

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
				      .preview_columns = -1 };
	int seeds = 8, first = 1, passes = 0;
	double limit = 0;
	for (int i = 1, rc; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (a[0] != '-') {
			scene = a;
			continue;
		}
		if (!strcmp(a, "--alternate")) {
			p.alternate = 1;
			continue;
		}
		if (!v)
			return usage();
		i++;
		if (!strcmp(a, "--seeds"))
			seeds = atoi(v);
		else if (!strcmp(a, "--first"))
			first = atoi(v);
		else if (!strcmp(a, "--ref"))
			refpath = v;
		else if (!strcmp(a, "--passes"))
			passes = atoi(v);
		else if (!strcmp(a, "--limit"))
			limit = atof(v);
		else if (!strcmp(a, "--min-rounds"))
			p.alternate_min_rounds = atoi(v);
		else if ((rc = lm_cli_parse_param("bench_error", a, v, &p)) != 0)
			return rc < 0 ? 2 : usage(); /* the table's options, its ranges */
	}
	if (!scene || seeds < 1 || seeds > 256 || (passes > 0) == (limit > 0))
		return usage();

	struct lm_scene *s = lm_scene_open(scene, NULL, err, sizeof(err));
	struct lm_bvh *bvh = s ? lm_bvh_create(s, err, sizeof(err)) : NULL;
	struct lm_vpl_set *vs = NULL;
	struct lm_image *ref = NULL;
	double ratio[256], reached[3][256], np[256];
	int status = 1;
	if (!bvh)
		goto fail;
	struct lm_vpl_params vp = { .count = p.vpls, .seed = 1 };
	if (!(vs = lm_vpl_trace(s, bvh, &vp, err, sizeof(err))))
		goto fail;
	p.vpl_set = vs;
	struct stat st;
	if (refpath && stat(refpath, &st) == 0) {
		if (!(ref = lm_image_read_exr(refpath, err, sizeof(err))))
			goto fail;
	} else {
		struct lm_render_params rp = p;
		rp.method = LM_METHOD_REFERENCE;
		rp.target_error = 0;
		rp.alternate = 0;
		double t = cpu_now();
		if (lm_render(s, bvh, &rp, &ref, NULL, NULL, NULL, err, sizeof(err)))
			goto fail;
		printf("reference: %.2f CPU s\n", cpu_now() - t);
		/* uncompressed: a ZIP round trip of some images reads back NaNs
		 * here (issue 24's closing note) */
		struct lm_exr_options raw = { .compression = LM_EXR_NONE };
		if (refpath && lm_image_write_exr(ref, refpath, &raw, err, sizeof(err)))
			goto fail;
	}
	if (passes > 0)
		p.passes = passes;
	else {
		p.time_limit = limit;
		p.progress_interval = -1; /* an image after every batch */
	}
	struct lm_render_params shown = p;
	if (lm_render_params_resolve(&shown, s, err, sizeof(err)))
		goto fail;
	for (int k = 0; k < seeds; k++) {
		struct lm_image *img = NULL;
		struct lm_render_stats rs;
		struct watch w = { ref, cpu_now(), 0, { -1, -1, -1 } };
		p.seed = (uint64_t)(first + k);
		p.t_origin = lm_now();
		if (lm_render(s, bvh, &p, &img, &rs, passes ? NULL : on_progress, &w, err,
			      sizeof(err)))
			goto fail;
		double t = lm_image_rel_rms(img, ref);
		lm_image_free(img);
		ratio[k] = rs.estimated_error >= 0 ? rs.estimated_error / t : -1;
		np[k] = (double)rs.passes;
		if (passes) {
			printf("seed %d: %zu passes, true %.5f estimated %.5f ratio %.3f, %.2f CPU s, rows %zu (%zu rounds)\n",
			       first + k, rs.passes, t, rs.estimated_error, ratio[k],
			       cpu_now() - w.t0, rs.rows, rs.row_rounds);
		} else {
			printf("seed %d: rows %zu clusters %zu, to 5/2/1 %%:", first + k, rs.rows,
			       rs.clusters);
			for (int l = 0; l < 3; l++) {
				reached[l][k] = w.reached[l];
				print_time(w.reached[l]);
			}
			printf("  (%zu passes, final true %.5f est %.5f, ended by %s", rs.passes, t,
			       rs.estimated_error, rs.stopped_by);
			if (p.alternate) {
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
		}
		fflush(stdout);
	}
	printf("%s %dx%d, %zu VPLs, rows %d columns %d, %d seeds: ", scene, p.width, p.height,
	       vs->count, shown.rows, shown.columns, seeds);
	if (passes) {
		int within = 0;
		for (int k = 0; k < seeds; k++)
			within += fabs(ratio[k] - 1) <= 0.25;
		double r[256];
		memcpy(r, ratio, sizeof(double) * (size_t)seeds);
		double mn = 1e30, mx = -1e30;
		for (int k = 0; k < seeds; k++) {
			mn = fmin(mn, r[k]);
			mx = fmax(mx, r[k]);
		}
		printf("%d passes, estimated/true median %.3f min %.3f max %.3f, %d of %d within 25 %%\n",
		       passes, median(r, seeds), mn, mx, within, seeds);
	} else {
		printf("median CPU seconds to 5/2/1 %%:");
		for (int l = 0; l < 3; l++)
			print_time(median(reached[l], seeds));
		printf("  (limit %g s, median passes %.0f)\n", limit, median(np, seeds));
	}
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_error: %s\n", err);
out:
	lm_image_free(ref);
	lm_vpl_set_free(vs);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
	return status;
}
