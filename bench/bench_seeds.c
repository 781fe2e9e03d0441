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


static int usage(void)
{
	fprintf(stderr, "usage: bench_seeds SCENE [--method M] [--rows R] [--columns C] [--vpls N]\n"
			"       [--slices S --neighbours K]\n"
			"       [--width W --height H] [--seeds K] [--first S] [--dmin D] [--ref PATH.exr]\n"
			"       [--out DIR]\n");
	return 2;
}

int main(int argc, char **argv)
{
	char err[1024] = "";
	const char *scene = NULL, *refpath = NULL, *outdir = NULL;
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 160, .height = 120,
				      .vpls = 20000, .seed = 1, .visibility = LM_VIS_RAYTRACE,
				      .progress_interval = 1e9, .preview_columns = -1 };
	int seeds = 8, first = 1;
	for (int i = 1, rc; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (a[0] != '-') {
			scene = a;
			continue;
		}
		if (!v)
			return usage();
		i++;
		if (!strcmp(a, "--method")) {
			int m = lm_method_parse(v);
			if (m < 0)
				return usage();
			p.method = (enum lm_method)m;
		} else if (!strcmp(a, "--seeds")) {
			seeds = atoi(v);
		} else if (!strcmp(a, "--first")) {
			first = atoi(v);
		} else if (!strcmp(a, "--ref")) {
			refpath = v;
		} else if (!strcmp(a, "--out")) {
			outdir = v;
		} else if ((rc = lm_cli_parse_param("bench_seeds", a, v, &p)) != 0) {
			return rc < 0 ? 2 : usage(); /* the table's options, its ranges */
		}
	}
	if (!scene || seeds < 1)
		return usage();

	struct lm_scene *s = lm_scene_open(scene, NULL, err, sizeof(err));
	struct lm_bvh *bvh = s ? lm_bvh_create(s, err, sizeof(err)) : NULL;
	struct lm_vpl_set *vs = NULL;
	struct lm_image *ref = NULL, *sum = NULL;
	double *errs = calloc((size_t)seeds, sizeof(*errs));
	int status = 1;
	if (!bvh || !errs)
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
		double t = lm_now();
		if (lm_render(s, bvh, &rp, &ref, NULL, NULL, NULL, err, sizeof(err)))
			goto fail;
		fprintf(stderr, "bench_seeds: reference in %.1f s\n", lm_now() - t);
		if (refpath && lm_image_write_exr(ref, refpath, NULL, err, sizeof(err)))
			goto fail;
	}

	double tsum = 0;
	for (int k = 0; k < seeds; k++) {
		struct lm_image *img = NULL;
		struct lm_render_stats rs;
		p.seed = (uint64_t)(first + k);
		if (lm_render(s, bvh, &p, &img, &rs, NULL, NULL, err, sizeof(err)))
			goto fail;
		errs[k] = lm_image_rel_rms(img, ref);
		tsum += rs.t_total;
		printf("seed %d: %.4f  (%.2f s: rows %.2f, clustering %.2f, columns %.2f; "
		       "%zu distinct columns)\n",
		       first + k, errs[k], rs.t_total, rs.t_rows, rs.t_clustering, rs.t_columns,
		       rs.clusters);
		fflush(stdout);
		if (outdir) {
			char path[4096];
			snprintf(path, sizeof(path), "%s/seed%d.exr", outdir, first + k);
			if (lm_image_write_exr(img, path, NULL, err, sizeof(err)) != 0) {
				lm_image_free(img);
				goto fail;
			}
		}
		if (!sum) {
			sum = img;
		} else {
			size_t np = (size_t)img->width * img->height * 3;
			for (size_t i = 0; i < np; i++)
				sum->rgb[i] += img->rgb[i];
			lm_image_free(img);
		}
	}
	size_t np = (size_t)sum->width * sum->height * 3;
	for (size_t i = 0; i < np; i++)
		sum->rgb[i] /= (float)seeds;
	double mean = 0, avg_err = lm_image_rel_rms(sum, ref);
	for (int k = 0; k < seeds; k++)
		mean += errs[k] / seeds;
	double median = lm_sort_median(errs, (size_t)seeds);
	printf("%s %s rows %d columns %d, %zu VPLs, %dx%d, %d seeds: median %.4f mean %.4f "
	       "min %.4f max %.4f; average image %.4f; %.2f s per render\n",
	       scene, lm_method_name(p.method), p.rows, p.columns, vs->count, p.width, p.height, seeds,
	       median, mean, errs[0], errs[seeds - 1], avg_err, tsum / seeds);
	status = 0;
	goto out;
fail:
	fprintf(stderr, "bench_seeds: %s\n", err);
out:
	lm_image_free(sum);
	lm_image_free(ref);
	lm_vpl_set_free(vs);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
	free(errs);
	return status;
}
