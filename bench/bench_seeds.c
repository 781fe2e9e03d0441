/* bench_seeds.c -- a method's error over many seeds, with one VPL set.
 *
 *   bench_seeds SCENE [--method mrcs] [--rows R] [--columns C] [--vpls N]
 *               [--slices S --neighbours K]
 *               [--width W --height H] [--seeds K] [--first S] [--dmin D]
 *               [--visibility raytrace|shadowmap] [--ref PATH.exr]
 *               [--out DIR]
 *
 * DESIGN
 * The CLI's --seed seeds both the VPL set and the method, so the error of
 * `lumatrix render --seed 2` against a seed-1 reference mixes two sources
 * of variance.  Here the VPLs are traced once with seed 1 and passed to
 * every render (params.vpl_set); only the method's seed runs over
 * first .. first+K-1.  The reference is read from --ref when that file
 * exists, else rendered once (all VPLs, same oracle) and written there.
 * Single errors of MRCS are heavy-tailed, so the summary gives the median,
 * the mean and the maximum of the relative RMS errors and the error of the
 * average image (which falls like 1/sqrt(K) for an unbiased method and
 * stalls at the bias otherwise).  One thread of its own; lm_render fans
 * out.  Raytrace visibility by default (no GL context is made: shadowmap
 * needs one, so it is refused here).  Exit status 0, 1 on a failed render,
 * 2 on bad arguments.
 */
#include "harness/harness.h"
#include "cli_args.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* One run: the arguments, and what the steps share. */
struct bench {
	const char *scene, *refpath, *outdir;
	struct lm_render_params p;
	int seeds, first;
	struct lm_scene *s;
	struct lm_bvh *bvh;
	struct lm_vpl_set *vs;
	struct lm_image *ref, *sum; /* the reference; the sum of the seeds' images */
	double *errs, tsum;
	char err[1024];
};

/* The arguments, by the option table (cli_args.h) and params.h's for the
 * render options.  Returns 0, 1 (--help: exit 0) or 2 (printed). */
static int bench_args(struct bench *b, int argc, char **argv)
{
	const struct lm_cli_opt opts[] = {
		{ "SCENE", LM_CLI_TEXT, 0, 0, &b->scene, NULL, NULL, "a built-in name or a file" },
		{ "--method", LM_CLI_WORD, 0, 0, &b->p.method, NULL, lm_cli_word_method,
		  "mrcs, importance, lightslice, ..." },
		{ "--seeds", LM_CLI_INT, 1, 10000, &b->seeds, NULL, NULL, "method seeds" },
		{ "--first", LM_CLI_INT, 0, 1000000, &b->first, NULL, NULL, "the first seed" },
		{ "--ref", LM_CLI_TEXT, 0, 0, &b->refpath, NULL, NULL,
		  "the reference EXR: read when it exists, else rendered and written" },
		{ "--out", LM_CLI_TEXT, 0, 0, &b->outdir, NULL, NULL,
		  "a folder for each seed's image (seedN.exr)" },
	};
	const struct lm_cli_program pg = { "bench_seeds", "SCENE [options]", opts,
					   sizeof(opts) / sizeof(opts[0]), &b->p };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	if (rc)
		return rc < 0 ? 2 : 1;
	if (!b->scene) {
		fprintf(stderr, "bench_seeds: a scene, please (bench_seeds --help)\n");
		return 2;
	}
	return 0;
}

/* The VPLs (seed 1, shared by every render) and the reference: read from
 * --ref when that file exists, else rendered and written there
 * (bench_reference, harness.h).  Returns 0, or -1 with b->err set. */
static int bench_reference_open(struct bench *b)
{
	double wall;
	if (!(b->errs = calloc((size_t)b->seeds, sizeof(*b->errs)))) {
		snprintf(b->err, sizeof(b->err), "out of memory");
		return -1;
	}
	if (bench_scene_open(b->scene, &b->p, &b->s, &b->bvh, &b->vs, b->err, sizeof(b->err)) ||
	    !(b->ref = bench_reference(b->s, b->bvh, &b->p, b->refpath, NULL, &wall, b->err,
				       sizeof(b->err))))
		return -1;
	if (wall >= 0)
		fprintf(stderr, "bench_seeds: reference in %.1f s\n", wall);
	return 0;
}

/* Method seed k: one render, its line, its image (--out) and its share of
 * the average image.  Returns 0, or -1 with b->err set. */
static int bench_seed(struct bench *b, int k)
{
	struct lm_image *img = NULL;
	struct lm_render_stats rs;
	b->p.seed = (uint64_t)(b->first + k);
	if (lm_render(b->s, b->bvh, &b->p, &img, &rs, NULL, NULL, b->err, sizeof(b->err)))
		return -1;
	b->errs[k] = lm_image_rel_rms(img, b->ref);
	b->tsum += rs.t_total;
	printf("seed %d: %.4f  (%.2f s: rows %.2f, clustering %.2f, columns %.2f; "
	       "%zu distinct columns)\n",
	       b->first + k, b->errs[k], rs.t_total, rs.t_rows, rs.t_clustering, rs.t_columns,
	       rs.clusters);
	fflush(stdout);
	if (b->outdir) {
		char path[4096];
		snprintf(path, sizeof(path), "%s/seed%d.exr", b->outdir, b->first + k);
		if (lm_image_write_exr(img, path, NULL, b->err, sizeof(b->err)) != 0) {
			lm_image_free(img);
			return -1;
		}
	}
	if (!b->sum) {
		b->sum = img;
	} else {
		size_t np = (size_t)img->width * img->height * 3;
		for (size_t i = 0; i < np; i++)
			b->sum->rgb[i] += img->rgb[i];
		lm_image_free(img);
	}
	return 0;
}

int main(int argc, char **argv)
{
	static struct bench b = {
		.p = { .method = LM_METHOD_MRCS, .width = 160, .height = 120, .vpls = 20000,
		       .seed = 1, .visibility = LM_VIS_RAYTRACE, .progress_interval = 1e9,
		       .preview_columns = -1 },
		.seeds = 8, .first = 1,
	};
	int status = bench_args(&b, argc, argv), seeds = b.seeds;
	if (status)
		return status == 1 ? 0 : status;
	status = 1;
	if (bench_reference_open(&b))
		goto fail;
	for (int k = 0; k < seeds; k++)
		if (bench_seed(&b, k))
			goto fail;
	size_t np = (size_t)b.sum->width * b.sum->height * 3;
	for (size_t i = 0; i < np; i++)
		b.sum->rgb[i] /= (float)seeds;
	double mean = 0, avg_err = lm_image_rel_rms(b.sum, b.ref);
	for (int k = 0; k < seeds; k++)
		mean += b.errs[k] / seeds;
	double median = lm_sort_median(b.errs, (size_t)seeds);
	printf("%s %s rows %d columns %d, %zu VPLs, %dx%d, %d seeds: median %.4f mean %.4f "
	       "min %.4f max %.4f; average image %.4f; %.2f s per render\n",
	       b.scene, lm_method_name(b.p.method), b.p.rows, b.p.columns, b.vs->count, b.p.width,
	       b.p.height, seeds, median, mean, b.errs[0], b.errs[seeds - 1], avg_err,
	       b.tsum / seeds);
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_seeds: %s\n", b.err);
out:
	lm_image_free(b.sum);
	lm_image_free(b.ref);
	bench_scene_close(b.s, b.bvh, b.vs);
	free(b.errs);
	return status;
}
