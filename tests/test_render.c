/* test_render.c -- whole renders through lm_render and the CLI: the
 * Cornell box reference end to end, MRCS error against the reference and
 * its fall with the column budget, progressive updates whose mean is the
 * reference, importance sampling, and the CLI's handling of bad input. */
#include "test.h"

#include "bvh.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

struct world {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_vpl_set *v;
};

static int world_open(struct world *w, const char *scene, size_t nvpl, char *err, size_t errlen)
{
	memset(w, 0, sizeof(*w));
	w->s = lm_scene_open(scene, NULL, err, errlen);
	if (!w->s)
		return -1;
	w->b = lm_bvh_create(w->s, err, errlen);
	if (!w->b)
		return -1;
	struct lm_vpl_params vp = { .count = nvpl, .seed = 1 };
	w->v = lm_vpl_trace(w->s, w->b, &vp, err, errlen);
	return w->v ? 0 : -1;
}

static void world_close(struct world *w)
{
	lm_vpl_set_free(w->v);
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

/* spp 0: the default (4). */
static struct lm_image *render(struct world *w, enum lm_method m, int size, int spp, int rows,
			       int columns, uint64_t seed, char *err, size_t errlen)
{
	struct lm_render_params p = { .method = m, .width = size, .height = size, .spp = spp,
				      .seed = seed, .visibility = LM_VIS_RAYTRACE,
				      .rows = rows, .columns = columns, .vpl_set = w->v,
				      .vpls = w->v->count };
	struct lm_image *img = NULL;
	if (lm_render(w->s, w->b, &p, &img, NULL, NULL, NULL, err, errlen) != 0)
		return NULL;
	return img;
}

static double luminance_at(const struct lm_image *img, int x0, int y0, int x1, int y1)
{
	double s = 0;
	int n = 0;
	for (int y = y0; y < y1; y++)
		for (int x = x0; x < x1; x++, n++) {
			const float *p = &img->rgb[3 * ((size_t)y * img->width + x)];
			s += 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
		}
	return n ? s / n : 0;
}

LM_TEST(render_cornell_reference_end_to_end)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 3000, err, sizeof(err)) == 0, "%s", err);
	const int S = 48;
	struct lm_image *img = render(&w, LM_METHOD_REFERENCE, S, 0, 0, 0, 1, err, sizeof(err));
	LM_CHECK(img, "render: %s", err);
	size_t n = (size_t)S * S, black = 0;
	for (size_t k = 0; k < n * 3; k++)
		LM_CHECK(isfinite(img->rgb[k]) && img->rgb[k] >= 0, "pixel value %g", img->rgb[k]);
	for (size_t k = 0; k < n; k++)
		black += img->rgb[3 * k] + img->rgb[3 * k + 1] + img->rgb[3 * k + 2] == 0;
	/* Only the thin frame around the box's opening sees nothing. */
	LM_CHECK(black < n / 10, "%zu of %zu pixels are black", black, n);
	/* The brightest pixel is the light, in the top centre of the view,
	 * far above the mean; the floor (lit) is brighter than the ceiling's
	 * corners, which only bounce light reaches. */
	int bx = 0, by = 0;
	double best = -1;
	for (int y = 0; y < S; y++)
		for (int x = 0; x < S; x++) {
			double l = luminance_at(img, x, y, x + 1, y + 1);
			if (l > best) {
				best = l;
				bx = x;
				by = y;
			}
		}
	double mean = luminance_at(img, 0, 0, S, S);
	double ceiling_corner = luminance_at(img, 3, 1, 8, 4);
	double floor = luminance_at(img, S / 2 - 4, S - 6, S / 2 + 4, S - 3);
	LM_NOTE("cornell reference %dx%d, 3000 VPLs: brightest %.3f at (%d, %d), mean %.3f, floor %.3f, ceiling corner %.3f",
		S, S, best, bx, by, mean, floor, ceiling_corner);
	LM_CHECK(by < S / 4 && abs(bx - S / 2) < S / 6, "brightest pixel at (%d, %d)", bx, by);
	LM_CHECK(best > 10 * mean, "the light (%.3f) is not far above the mean (%.3f)", best, mean);
	LM_CHECK(floor > ceiling_corner, "floor %.3f darker than the ceiling corner %.3f", floor,
		 ceiling_corner);
	lm_image_free(img);
	world_close(&w);
}

/* MRCS against the reference of the same oracle and spp: 10k VPLs,
 * 64x64, ray visibility.  Bound defended in the closing note: 3 % at 100
 * rows + 300 columns, at spp 1 and with supersampled edges alike. */
static void mrcs_error_falls(int spp)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 10000, err, sizeof(err)) == 0, "%s", err);
	const int S = 64;
	struct lm_image *ref = render(&w, LM_METHOD_REFERENCE, S, spp, 0, 0, 1, err, sizeof(err));
	LM_CHECK(ref, "reference: %s", err);
	const int cols[3] = { 100, 300, 900 };
	double e[3] = { 0 }, e_imp = 0;
	const int seeds = 3;
	for (int c = 0; c < 3; c++)
		for (int s = 0; s < seeds; s++) {
			struct lm_image *img = render(&w, LM_METHOD_MRCS, S, spp, 100, cols[c],
						      (uint64_t)(11 + s), err, sizeof(err));
			LM_CHECK(img, "mrcs: %s", err);
			e[c] += lm_image_rel_rms(img, ref) / seeds;
			lm_image_free(img);
		}
	for (int s = 0; s < seeds; s++) {
		struct lm_image *img = render(&w, LM_METHOD_IMPORTANCE, S, spp, 0, 300,
					      (uint64_t)(11 + s), err, sizeof(err));
		LM_CHECK(img, "importance: %s", err);
		e_imp += lm_image_rel_rms(img, ref) / seeds;
		lm_image_free(img);
	}
	LM_NOTE("cornell 10k VPLs %dx%d spp %d, 100 rows: mrcs error %.4f (100 cols), %.4f (300), %.4f (900); importance 300 cols %.4f",
		S, S, spp, e[0], e[1], e[2], e_imp);
	LM_CHECK(e[1] < 0.03, "mrcs error %.4f at 100 rows + 300 columns is over 3 %%", e[1]);
	LM_CHECK(e[0] > e[1] && e[1] > e[2], "error does not fall with columns: %.4f %.4f %.4f",
		 e[0], e[1], e[2]);
	LM_CHECK(e_imp > e[1], "importance (%.4f) beats mrcs (%.4f) at 300 columns", e_imp, e[1]);
	lm_image_free(ref);
	world_close(&w);
}

LM_TEST(render_mrcs_cornell_error_falls_with_columns)
{
	mrcs_error_falls(1);
}

LM_TEST(render_mrcs_cornell_error_falls_with_columns_spp4)
{
	/* Edge pixels' extra gather points are rows to choose among and
	 * points every column shades. */
	mrcs_error_falls(4);
}

/* The scratch buffers (util.h) a process keeps between jobs: a freed
 * buffer is handed to the next request it fits, a larger request gets a
 * new one, and an MRCS job run on a kept buffer full of garbage (all bits
 * set: NaNs) gives the same image, bit for bit, as on a fresh one. */
LM_TEST(render_mrcs_on_a_dirty_scratch_buffer)
{
	lm_scratch_release();
	unsigned char *a = lm_scratch_alloc(1000);
	LM_CHECK(a, "lm_scratch_alloc failed");
	lm_scratch_free(a);
	unsigned char *b = lm_scratch_alloc(600);
	LM_CHECK(b == a, "a kept buffer of 1000 bytes was not reused for 600");
	unsigned char *c = lm_scratch_alloc(2000);
	LM_CHECK(c && c != b, "a request of 2000 bytes got the 1000-byte buffer");
	lm_scratch_free(b);
	lm_scratch_free(c); /* the larger is kept, the other freed */
	unsigned char *d = lm_scratch_alloc(1500);
	LM_CHECK(d == c, "the larger buffer was not the one kept");
	lm_scratch_free(d);
	lm_scratch_release();

	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 10000, err, sizeof(err)) == 0, "%s", err);
	struct lm_image *fresh = render(&w, LM_METHOD_MRCS, 48, 0, 100, 300, 5, err, sizeof(err));
	LM_CHECK(fresh, "mrcs: %s", err);
	/* The job's reduced matrix: 10k VPLs x 3 (100 rows + 64 sketch rows)
	 * floats, 19.7 MB; a dirty 32 MB buffer takes its place. */
	size_t big = (size_t)32 << 20;
	lm_scratch_release();
	unsigned char *g = lm_scratch_alloc(big);
	LM_CHECK(g, "lm_scratch_alloc(32 MB) failed");
	memset(g, 0xff, big);
	lm_scratch_free(g);
	struct lm_image *dirty = render(&w, LM_METHOD_MRCS, 48, 0, 100, 300, 5, err, sizeof(err));
	LM_CHECK(dirty, "mrcs: %s", err);
	unsigned char *again = lm_scratch_alloc(big);
	LM_CHECK(again == g, "the job did not run on the kept buffer (or did not give it back)");
	lm_scratch_free(again);
	LM_CHECK(dirty->width == fresh->width && dirty->height == fresh->height, "sizes differ");
	LM_CHECK(memcmp(dirty->rgb, fresh->rgb, (size_t)48 * 48 * 3 * sizeof(float)) == 0,
		 "the image depends on what the scratch buffer held before");
	lm_image_free(fresh);
	lm_image_free(dirty);
	lm_scratch_release();
	world_close(&w);
}

/* mean += img / n (same size); returns img's error against ref, / n. */
static double add_to_mean(struct lm_image *mean, const struct lm_image *img,
			  const struct lm_image *ref, int n)
{
	for (size_t k = 0; k < (size_t)img->width * img->height * 3; k++)
		mean->rgb[k] += img->rgb[k] / n;
	return lm_image_rel_rms(img, ref) / n;
}

/* At 416x416 the light probe's grid takes every second pixel and its
 * nearest blocks pixel by pixel (method_mrcs.c), and its sketch rides in
 * the reduced matrix: the mean of many seeds still converges to the
 * reference (of the same spp).  The probe only shapes the clustering;
 * what this guards is that the representatives' weights stay unbiased with
 * the sketch's pseudo-rows in the norms, and, with spp > 1, with rows and
 * columns over the edge pixels' extra gather points.  Measured: mean/single
 * 0.28 (1/sqrt(20) = 0.22); weights of clusters of two or more raised by
 * 3 % give 0.34 and fail. */
static void mrcs_unbiased(int spp)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 400, err, sizeof(err)) == 0, "%s", err);
	const int S = 416, N = 20;
	struct lm_image *ref = render(&w, LM_METHOD_REFERENCE, S, spp, 0, 0, 1, err, sizeof(err));
	LM_CHECK(ref, "reference: %s", err);
	struct lm_image *mean = lm_image_create(S, S);
	LM_CHECK(mean, "out of memory");
	double single = 0;
	for (int s = 0; s < N; s++) {
		struct lm_image *img = render(&w, LM_METHOD_MRCS, S, spp, 40, 60, (uint64_t)(300 + s),
					      err, sizeof(err));
		LM_CHECK(img, "mrcs: %s", err);
		single += add_to_mean(mean, img, ref, N);
		lm_image_free(img);
	}
	double e = lm_image_rel_rms(mean, ref);
	LM_NOTE("cornell 400 VPLs %dx%d spp %d, 40 rows + 60 columns: single error %.4f, mean of %d %.4f "
		"(1/sqrt(N) = %.3f of single)", S, S, spp, single, N, e, 1 / sqrt((double)N));
	LM_CHECK(e < 0.32 * single, "mean of %d MRCS images %.4f is not converging (single %.4f)", N, e,
		 single);
	lm_image_free(mean);
	lm_image_free(ref);
	world_close(&w);
}

LM_TEST(render_mrcs_unbiased_with_probe_blocks)
{
	mrcs_unbiased(1);
}

LM_TEST(render_mrcs_unbiased_with_probe_blocks_spp4)
{
	mrcs_unbiased(4);
}

struct first_update {
	struct lm_image *img;
	int updates;
	char stage[32];
};

static int keep_first(void *ud, const struct lm_progress *p)
{
	struct first_update *f = ud;
	if (!p->image)
		return 0;
	f->updates++;
	if (!f->img) {
		snprintf(f->stage, sizeof(f->stage), "%s", p->stage);
		f->img = lm_image_create(p->image->width, p->image->height);
		if (f->img)
			memcpy(f->img->rgb, p->image->rgb,
			       (size_t)p->image->width * p->image->height * 3 * sizeof(float));
	}
	return 0;
}

/* The mean over N seeds of the first progressive image against the
 * reference, against the mean error of one image. */
static void first_image_mean(int preview, const char *want_stage)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 2000, err, sizeof(err)) == 0, "%s", err);
	const int S = 32, N = 40;
	struct lm_image *ref = render(&w, LM_METHOD_REFERENCE, S, 0, 0, 0, 1, err, sizeof(err));
	LM_CHECK(ref, "reference: %s", err);
	struct lm_image *mean = lm_image_create(S, S);
	double single = 0;
	for (int s = 0; s < N; s++) {
		struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = S, .height = S,
					      .seed = (uint64_t)(100 + s), .visibility = LM_VIS_RAYTRACE,
					      .rows = 40, .columns = 120, .vpl_set = w.v,
					      .vpls = w.v->count, .progress_interval = -1,
					      .preview_columns = preview };
		struct first_update f = { 0 };
		struct lm_image *img = NULL;
		LM_CHECK(lm_render(w.s, w.b, &p, &img, NULL, keep_first, &f, err, sizeof(err)) == 0,
			 "render: %s", err);
		LM_CHECK(f.img && f.updates >= 5, "only %d progressive updates", f.updates);
		LM_CHECK(!strcmp(f.stage, want_stage), "first image from stage '%s', not '%s'",
			 f.stage, want_stage);
		single += add_to_mean(mean, f.img, ref, N);
		lm_image_free(f.img);
		lm_image_free(img);
	}
	double e = lm_image_rel_rms(mean, ref);
	LM_NOTE("first progressive image (%s): single error %.4f, mean of %d %.4f (1/sqrt(N) = %.3f of single)",
		want_stage, single, N, e, 1 / sqrt((double)N));
	LM_CHECK(e < 0.4 * single, "mean of first images %.4f is not converging (single %.4f)", e, single);
	lm_image_free(mean);
	lm_image_free(ref);
	world_close(&w);
}

LM_TEST(render_progressive_updates_are_unbiased)
{
	/* The first image of MRCS proper (one batch of 16 of its 120 columns,
	 * scaled up) averaged over many seeds converges to the reference; a
	 * dark partial sum would sit near 1 - 16/120 below it. */
	first_image_mean(-1, "columns");
}

LM_TEST(render_preview_is_first_and_unbiased)
{
	/* With the preview on (the default), the first image comes before the
	 * rows, from 16 power-sampled columns, and is unbiased too. */
	first_image_mean(0, "preview");
}

/* A lease over two oracles that takes turns: every acquire hands over
 * the other one, marked fresh, as a daemon's context would after serving
 * another job. */
struct two_oracles {
	struct lm_oracle *o[2];
	int acquires, releases, held, turn;
	int held_in_clustering, stages_clustering;
};

static int two_acquire(void *ud, struct lm_oracle **oracle, int *fresh, char *err, size_t errlen)
{
	struct two_oracles *t = ud;
	(void)err;
	(void)errlen;
	if (t->held)
		return -EBUSY; /* acquired twice without a release */
	t->held = 1;
	t->acquires++;
	*oracle = t->o[t->turn];
	t->turn ^= 1;
	*fresh = 1;
	return 0;
}

static void two_release(void *ud)
{
	struct two_oracles *t = ud;
	t->held = 0;
	t->releases++;
}

static int watch_clustering(void *ud, const struct lm_progress *p)
{
	struct two_oracles *t = ud;
	if (!strcmp(p->stage, "clustering") && !p->poll) {
		t->stages_clustering++;
		t->held_in_clustering += t->held;
	}
	return 0;
}

LM_TEST(render_lease_gives_device_back_for_clustering)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 3000, err, sizeof(err)) == 0, "%s", err);
	static const enum lm_method ms[] = { LM_METHOD_MRCS, LM_METHOD_LIGHTSLICE,
					     LM_METHOD_VISCLUST, LM_METHOD_CLUSTVIS,
					     LM_METHOD_IMPORTANCE };
	for (size_t k = 0; k < sizeof(ms) / sizeof(ms[0]); k++) {
		struct lm_render_params p = { .method = ms[k], .width = 40, .height = 40, .seed = 3,
					      .visibility = LM_VIS_RAYTRACE, .rows = 60,
					      .columns = 120, .slices = 30, .shadowmaps = 60,
					      .clusters = 40, .vpl_set = w.v, .vpls = w.v->count };
		struct lm_image *plain = NULL, *leased = NULL;
		LM_CHECK(lm_render(w.s, w.b, &p, &plain, NULL, NULL, NULL, err, sizeof(err)) == 0,
			 "%s: %s", lm_method_name(ms[k]), err);
		struct lm_render_params rp = p;
		LM_CHECK(lm_render_params_resolve(&rp, w.s, err, sizeof(err)) == 0, "%s", err);
		struct two_oracles t = { 0 };
		for (int i = 0; i < 2; i++) {
			struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = w.s,
						    .bvh = w.b, .dmin = rp.dmin };
			t.o[i] = lm_oracle_create(&d, err, sizeof(err));
			LM_CHECK(t.o[i], "oracle: %s", err);
		}
		struct lm_device_lease l = { two_acquire, two_release, &t };
		p.lease = &l;
		LM_CHECK(lm_render(w.s, w.b, &p, &leased, NULL, watch_clustering, &t, err,
				   sizeof(err)) == 0, "%s with a lease: %s", lm_method_name(ms[k]), err);
		size_t n = (size_t)40 * 40 * 3, diff = 0;
		for (size_t i = 0; i < n; i++)
			diff += plain->rgb[i] != leased->rgb[i];
		LM_NOTE("%s: %d acquires, %d releases, held in %d of %d clustering reports, %zu of %zu values differ",
			lm_method_name(ms[k]), t.acquires, t.releases, t.held_in_clustering,
			t.stages_clustering, diff, n);
		LM_CHECK(diff == 0, "%s: the leased render differs in %zu values", lm_method_name(ms[k]),
			 diff);
		LM_CHECK(t.acquires == t.releases && !t.held, "%s: %d acquires, %d releases",
			 lm_method_name(ms[k]), t.acquires, t.releases);
		if (ms[k] != LM_METHOD_IMPORTANCE) {
			LM_CHECK(t.acquires >= 2 && t.stages_clustering >= 1 && !t.held_in_clustering,
				 "%s: the device was not given back while clustering",
				 lm_method_name(ms[k]));
		} else {
			LM_CHECK(t.acquires == 1, "importance: %d acquires", t.acquires);
		}
		lm_oracle_destroy(t.o[0]);
		lm_oracle_destroy(t.o[1]);
		lm_image_free(plain);
		lm_image_free(leased);
	}
	world_close(&w);
}

LM_TEST(render_cli_writes_outputs_and_stats)
{
	char out[8192], args[1024], path[512], err[256];
	const char *d = lm_test_tmpdir();
	snprintf(args, sizeof(args),
		 "render cornell --method mrcs --rows 20 --columns 40 --vpls 1000 --width 40 --height 30 "
		 "--quiet -o %s/a.exr -o %s/a.png --stats %s/s.json",
		 d, d, d);
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0, "exit %d: %s", rc, out);
	snprintf(path, sizeof(path), "%s/a.exr", d);
	struct lm_image *img = lm_image_read_exr(path, err, sizeof(err));
	LM_CHECK(img && img->width == 40 && img->height == 30, "EXR: %s", err);
	lm_image_free(img);
	snprintf(path, sizeof(path), "%s/s.json", d);
	json_error_t je;
	json_t *j = json_load_file(path, 0, &je);
	LM_CHECK(j, "stats: %s", je.text);
	const char *keys[] = { "scene", "triangles", "vpls", "method", "parameters", "visibility",
			       "dmin", "gl", "seconds" };
	for (size_t k = 0; k < sizeof(keys) / sizeof(keys[0]); k++)
		LM_CHECK(json_object_get(j, keys[k]), "stats lack '%s'", keys[k]);
	const char *stages[] = { "load", "bvh", "vpls", "gbuffer", "rows", "clustering",
				 "columns", "encode" };
	json_t *sec = json_object_get(j, "seconds");
	for (size_t k = 0; k < sizeof(stages) / sizeof(stages[0]); k++)
		LM_CHECK(json_is_number(json_object_get(sec, stages[k])), "no time for '%s'", stages[k]);
	LM_CHECK(json_integer_value(json_object_get(j, "vpls")) == 1000, "vpls in stats");
	LM_CHECK(json_integer_value(json_object_get(json_object_get(j, "parameters"), "spp")) == 4,
		 "spp in stats (the default, 4)");
	json_t *counts = json_object_get(j, "counts");
	json_int_t gp = json_integer_value(json_object_get(counts, "gather_points"));
	json_int_t ep = json_integer_value(json_object_get(counts, "edge_pixels"));
	LM_CHECK(ep > 0 && gp == 40 * 30 + 3 * ep, "%lld gather points, %lld edge pixels",
		 (long long)gp, (long long)ep);
	LM_CHECK(json_integer_value(json_object_get(json_object_get(j, "counts"), "clusters")) == 40,
		 "clusters in stats");
	LM_CHECK(json_is_string(json_object_get(json_object_get(j, "gl"), "renderer")), "GL renderer");
	json_decref(j);
	/* compare prints 0 for an image against itself. */
	snprintf(args, sizeof(args), "compare %s/a.exr %s/a.exr", d, d);
	rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0 && atof(out) == 0.0, "compare: exit %d, '%s'", rc, out);
}

LM_TEST(render_cli_rejects_bad_arguments)
{
	struct {
		const char *args, *expect;
	} cases[] = {
		{ "render cornell", "-o" },
		{ "render -o x.exr", "scene" },
		{ "render cornell --method magic -o x.exr", "unknown method" },
		{ "render cornell --vpls -5 -o x.exr", "--vpls" },
		{ "render cornell --vpls 12abc -o x.exr", "--vpls" },
		{ "render cornell --width 0 -o x.exr", "--width" },
		{ "render cornell --height 99999999 -o x.exr", "--height" },
		{ "render cornell --spp 0 -o x.exr", "--spp" },
		{ "render cornell --spp 65 -o x.exr", "--spp" },
		{ "render cornell --visibility lasers -o x.exr", "--visibility" },
		{ "render cornell --gl vulkan -o x.exr", "--gl" },
		{ "render cornell --dmin nan -o x.exr", "--dmin" },
		{ "render cornell -o x.tiff", ".exr or .png" },
		{ "render cornell --width 8000 --height 8000 -o x.exr", "pixels" },
		{ "render cornell --method mrcs --rows 20000 --vpls 100000 -o x.exr", "reduced matrix" },
		{ "render cornell --frobnicate -o x.exr", "unknown option" },
		{ "render no_such_scene -o x.exr", "unknown scene" },
		{ "render /nonexistent/file.glb -o x.exr", "file.glb" },
		{ "compare /nonexistent.exr /nonexistent.exr", "nonexistent" },
		{ "explode", "unknown command" },
	};
	char out[8192];
	for (size_t k = 0; k < sizeof(cases) / sizeof(cases[0]); k++) {
		int rc = lm_test_run_cli(cases[k].args, out, sizeof(out));
		LM_CHECK(rc != 0 && rc != -1, "'%s' exited %d", cases[k].args, rc);
		LM_CHECK(strstr(out, cases[k].expect), "'%s' printed '%s', expected '%s'",
			 cases[k].args, out, cases[k].expect);
		size_t lines = 0;
		for (char *c = out; *c; c++)
			lines += *c == '\n';
		LM_CHECK(lines == 1, "'%s' printed %zu lines: %s", cases[k].args, lines, out);
	}
}

static size_t zero_pixels(const struct lm_image *img, int *fx, int *fy)
{
	size_t n = 0;
	for (int y = 0; y < img->height; y++)
		for (int x = 0; x < img->width; x++) {
			const float *p = &img->rgb[3 * ((size_t)y * img->width + x)];
			if (p[0] == 0.0f && p[1] == 0.0f && p[2] == 0.0f && !n++) {
				*fx = x;
				*fy = y;
			}
		}
	return n;
}

/* Defect 1 of issue 18: exactly-zero pixels along triangle edges.
 * BoxTextured under a sun and sky (its diagonal: camera rays slipped
 * through the shared edge into the box), temple (gather points lifted
 * through the floor beside the column bases, and camera rays into the
 * columns through the crack between base and fluted shaft) and
 * grandcentral, at the sizes the issue names, ray visibility. */
LM_TEST(render_no_black_pixels_on_edges)
{
	static const struct {
		const char *scene;
		enum lm_method method;
		int w, h;
		size_t vpls;
	} cases[] = {
		{ "/usr/share/assimp/models/glTF2/BoxTextured-glTF/BoxTextured.gltf", LM_METHOD_MRCS,
		  128, 128, 5000 },
		{ "temple", LM_METHOD_REFERENCE, 160, 120, 2000 },
		{ "grandcentral", LM_METHOD_REFERENCE, 160, 120, 2000 },
	};
	const struct lm_sky sky = { .has_sun = 1, .has_sky = 1,
				    .sun_direction = { 0.3f / 0.9695f, 0.9f / 0.9695f, 0.2f / 0.9695f },
				    .sun_irradiance = { 3, 3, 2.8f },
				    .sky_radiance = { 0.3f, 0.35f, 0.45f } };
	for (size_t c = 0; c < sizeof(cases) / sizeof(cases[0]); c++) {
		char err[512] = "";
		struct world w = { 0 };
		w.s = lm_scene_open(cases[c].scene, NULL, err, sizeof(err));
		LM_CHECK(w.s, "%s: %s (package assimp-testmodels)", cases[c].scene, err);
		w.b = lm_bvh_create(w.s, err, sizeof(err));
		LM_CHECK(w.b, "%s: %s", cases[c].scene, err);
		struct lm_render_params p = { .method = cases[c].method, .width = cases[c].w,
					      .height = cases[c].h, .vpls = cases[c].vpls,
					      .seed = 1, .visibility = LM_VIS_RAYTRACE,
					      .rows = 100, .columns = 300,
					      .sky = c == 0 ? &sky : NULL };
		struct lm_image *img = NULL;
		int rc = lm_render(w.s, w.b, &p, &img, NULL, NULL, NULL, err, sizeof(err));
		LM_CHECK(rc == 0, "%s: %s", cases[c].scene, err);
		int fx = 0, fy = 0;
		size_t z = zero_pixels(img, &fx, &fy);
		lm_image_free(img);
		world_close(&w);
		LM_CHECK(z == 0, "%s: %zu zero pixels, the first at (%d, %d)", cases[c].scene, z,
			 fx, fy);
	}
}

#define UNLIT_BOX "/usr/share/assimp/models/glTF2/BoxTextured-glTF/BoxTextured.gltf"

/* Defect 2 of issue 18: a scene with no light (BoxTextured: no
 * KHR_lights_punctual, no emission, no extras) failed in mrcs and
 * importance with "preview sampling failed (-22)" and rendered black in
 * reference and lightslice.  Every method now renders it under the
 * default sky and sun (stats.default_light, a lit image), and with
 * no_default_light every method fails with the same sentence. */
LM_TEST(render_default_light_when_the_scene_has_none)
{
	char err[512] = "";
	struct world w = { 0 };
	w.s = lm_scene_open(UNLIT_BOX, NULL, err, sizeof(err));
	LM_CHECK(w.s, "%s (package assimp-testmodels)", err);
	w.b = lm_bvh_create(w.s, err, sizeof(err));
	LM_CHECK(w.b, "%s", err);
	LM_CHECK(!lm_scene_has_light(w.s, NULL), "BoxTextured has a light");
	struct lm_sky sky;
	lm_scene_default_sky(w.s, &sky);
	LM_CHECK(sky.has_sun && sky.has_sky && lm_scene_has_light(w.s, &sky), "default sky unlit");
	/* over the camera's shoulder: towards the camera's up, behind it */
	LM_CHECK(lm_dot(sky.sun_direction, w.s->camera.up) > 0.5f &&
			 lm_dot(sky.sun_direction, w.s->camera.forward) < 0.0f,
		 "sun direction %g %g %g", sky.sun_direction[0], sky.sun_direction[1],
		 sky.sun_direction[2]);
	for (int m = 0; m < LM_METHOD_COUNT; m++) {
		struct lm_render_params p = { .method = m, .width = 24, .height = 24, .spp = 1,
					      .vpls = 500, .seed = 1, .rows = 20, .columns = 40,
					      .slices = 20, .shadowmaps = 20, .clusters = 10,
					      .paths = 32, /* pathtrace: no pixel black by chance */
					      .visibility = LM_VIS_RAYTRACE };
		struct lm_render_stats st;
		struct lm_image *img = NULL;
		int rc = lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err));
		LM_CHECK(rc == 0, "%s: %s", lm_method_name(m), err);
		int fx, fy;
		/* the box's centre pixel is lit, not black */
		const float *c = &img->rgb[3 * (12 * 24 + 12)];
		float centre = c[0] + c[1] + c[2];
		size_t z = zero_pixels(img, &fx, &fy);
		lm_image_free(img);
		LM_CHECK(st.default_light == 1, "%s: stats.default_light %d", lm_method_name(m),
			 st.default_light);
		LM_CHECK(centre > 0.0f && z == 0, "%s: centre %g, %zu black pixels",
			 lm_method_name(m), (double)centre, z);
		p.no_default_light = 1;
		err[0] = 0;
		rc = lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err));
		lm_image_free(img);
		LM_CHECK(rc == -EINVAL && !strcmp(err, LM_NO_LIGHT_MESSAGE), "%s without default: %d '%s'",
			 lm_method_name(m), rc, err);
	}
	struct lm_vpl_params vp = { .count = 100, .seed = 1, .no_default_light = 1 };
	struct lm_vpl_set *v = lm_vpl_trace(w.s, w.b, &vp, err, sizeof(err));
	lm_vpl_set_free(v);
	LM_CHECK(!v && !strcmp(err, LM_NO_LIGHT_MESSAGE), "VPLs without default: '%s'", err);
	world_close(&w);
	/* A lit scene is left alone. */
	LM_CHECK(world_open(&w, "cornell", 500, err, sizeof(err)) == 0, "%s", err);
	struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .width = 8, .height = 8,
				      .vpl_set = w.v, .vpls = w.v->count, .seed = 1,
				      .visibility = LM_VIS_RAYTRACE, .no_default_light = 1 };
	struct lm_render_stats st;
	struct lm_image *img = NULL;
	int rc = lm_render(w.s, w.b, &p, &img, &st, NULL, NULL, err, sizeof(err));
	lm_image_free(img);
	world_close(&w);
	LM_CHECK(rc == 0 && st.default_light == 0, "cornell: %d %s", rc, err);
}

/* The CLI says in one line that it lit an unlit scene (and the stats file
 * says default_light), refuses with --no-default-light, and counts a sun
 * and a sky as lights (temple printed "0 lights"). */
LM_TEST(render_cli_default_light_and_light_count)
{
	char out[8192], args[1024], path[512];
	const char *d = lm_test_tmpdir();
	snprintf(args, sizeof(args),
		 "render " UNLIT_BOX " --method mrcs --rows 20 --columns 40 --vpls 500 --width 16 "
		 "--height 16 --visibility raytrace -o %s/b.exr --stats %s/b.json", d, d);
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0, "exit %d: %s", rc, out);
	LM_CHECK(strstr(out, "the scene has no light: lit by a default sky and a sun"), "%s", out);
	snprintf(path, sizeof(path), "%s/b.json", d);
	json_t *j = json_load_file(path, 0, NULL);
	LM_CHECK(j && json_is_true(json_object_get(j, "default_light")), "stats: default_light");
	json_decref(j);
	snprintf(args, sizeof(args),
		 "render " UNLIT_BOX " --method mrcs --vpls 500 --width 16 --height 16 "
		 "--no-default-light -o %s/c.exr", d);
	rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 1 && strstr(out, LM_NO_LIGHT_MESSAGE), "--no-default-light: exit %d: %s", rc,
		 out);
	snprintf(args, sizeof(args),
		 "render temple --method reference --vpls 50 --width 8 --height 8 --spp 1 "
		 "--visibility raytrace -o %s/t.exr", d);
	rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0 && strstr(out, "2 lights (sun and sky)"), "temple: exit %d: %s", rc, out);
}
