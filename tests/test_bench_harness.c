/* test_bench_harness.c -- the benchmarks' measuring harness
 * (bench/harness/): its truth at random pixels agrees with a full
 * reference of the CLI's (so the VPLs, the G-buffer and the resolve are
 * the renderer's), through bench_budget and bench_completion, and
 * bench_completion's --bias mode compares completion with the MRCS pass of
 * the same representatives (fraction 1: no difference); called directly,
 * the scene with its seed-1 VPLs and the reference rendered once and read
 * back (bench_error's and bench_seeds').  Cornell 48x36, 1000 VPLs (32x24,
 * 300 called directly): seconds.
 */
#include "test.h"
#include "../bench/harness/harness.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

static int sh(const char *cmd, char *out, size_t outlen)
{
	FILE *p = popen(cmd, "r");
	size_t n = 0;
	if (!p)
		return -1;
	while (n + 1 < outlen) {
		size_t k = fread(out + n, 1, outlen - 1 - n, p);
		if (!k)
			break;
		n += k;
	}
	out[n] = 0;
	int st = pclose(p);
	return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* The number after the first occurrence of key at or after from; -1 if
 * none. */
static double after(const char *from, const char *key)
{
	const char *s = from ? strstr(from, key) : NULL;
	double v = -1;
	if (s)
		sscanf(s + strlen(key), "%lf", &v);
	return v;
}

#define SIZE "cornell --width 48 --height 36 --vpls 1000"

/* bench_completion at SIZE with args; its output (stdout and stderr) in
 * out.  Returns its exit status. */
static int completion(const char *args, char *out, size_t outlen)
{
	char cmd[8192];
	snprintf(cmd, sizeof(cmd), "%s/bench/bench_completion " SIZE " %s 2>&1",
		 lm_test_builddir(), args);
	return sh(cmd, out, outlen);
}

static int make_reference(char *ref, size_t len, char *out, size_t outlen)
{
	char args[2048];
	snprintf(ref, len, "%s/ref.exr", lm_test_tmpdir());
	snprintf(args, sizeof(args),
		 "render " SIZE " --method reference --visibility raytrace --quiet -o %s", ref);
	return lm_test_run_cli(args, out, outlen);
}

LM_TEST(bench_harness_truth_matches_full_reference)
{
	static char out[65536];
	char ref[1024], cmd[4096];
	int rc = make_reference(ref, sizeof(ref), out, sizeof(out));
	LM_CHECK(rc == 0, "reference render exited %d: %.2000s", rc, out);
	/* 8192 draws over 1728 pixels: nearly every pixel, so the ratio
	 * estimator is within a few per cent of the full image's error */
	snprintf(cmd, sizeof(cmd),
		 "%s/bench/bench_budget " SIZE " --target-error 0.05 --pixels 8192 --ref %s 2>&1",
		 lm_test_builddir(), ref);
	rc = sh(cmd, out, sizeof(out));
	LM_CHECK(rc == 0, "bench_budget exited %d:\n%.3000s", rc, out);
	LM_CHECK(strstr(out, "truth: 8192 pixels") && strstr(out, "reference: "),
		 "no truth or reference line:\n%.3000s", out);
	const char *seed = strstr(out, "seed 1: ");
	double e = after(seed, "; true "), full = after(seed, "full-image true ");
	LM_CHECK(e > 0 && full > 0, "no errors parsed:\n%.3000s", out);
	LM_CHECK(fabs(e - full) <= 0.1 * full + 1e-3,
		 "bench_budget: truth %.5f against the full image's %.5f", e, full);
	LM_NOTE("bench_budget: truth at 8192 draws %.5f, full image %.5f", e, full);
	/* "true E (+-SE) (E1 without ...", "full-image true F (F1 without ..." */
	double et = after(strstr(seed, "(+-"), ") (");
	double ft = after(strstr(seed, "full-image true "), "(");
	LM_CHECK(et > 0 && ft > 0 && strstr(seed, "without the 1 % of pixels of largest squared"),
		 "bench_budget: no error without the worst 1 %% (%g, %g):\n%.3000s", et, ft, out);

	snprintf(cmd, sizeof(cmd),
		 "--pixels 8192 --fractions 0.1 --col-factor 1 --skip-lightslice --ref %s", ref);
	rc = completion(cmd, out, sizeof(out));
	LM_CHECK(rc == 0, "bench_completion exited %d:\n%.3000s", rc, out);
	const char *m = strstr(out, "mrcs target 0.020: ");
	e = after(m, ": true ");
	full = after(m, "mrcs full-image true ");
	LM_CHECK(e > 0 && full > 0, "no mrcs errors parsed:\n%.3000s", out);
	LM_CHECK(fabs(e - full) <= 0.1 * full + 1e-3,
		 "bench_completion: truth %.5f against the full image's %.5f", e, full);
	LM_CHECK(strstr(out, "completion 0.100: ") && strstr(out, "lightcuts (cut_error"),
		 "a method is missing:\n%.3000s", out);
	LM_NOTE("bench_completion: mrcs truth %.5f, full image %.5f", e, full);
	et = after(strstr(m, ": true "), "(");
	ft = after(strstr(m, "mrcs full-image true "), "(");
	LM_CHECK(et > 0 && ft > 0 && strstr(m, "without the 1 % of pixels of largest squared"),
		 "bench_completion: no error without the worst 1 %% (%g, %g):\n%.3000s", et, ft,
		 out);
	LM_NOTE("without the worst 1 %% of pixels: bench_completion mrcs truth %.5f, full %.5f",
		 et, ft);
}

LM_TEST(bench_completion_bias_against_the_same_representatives)
{
	static char out[65536];
	int rc = completion("--pixels 1024 --rows 60 --columns 120 --slices 8 --bias 0.05,1", out,
			    sizeof(out));
	LM_CHECK(rc == 0, "bench_completion --bias exited %d:\n%.3000s", rc, out);
	double em = after(strstr(out, "bias: mrcs 60+"), "1 pass: true ");
	const char *lo = strstr(out, "bias: completion 0.050: "),
		   *hi = strstr(out, "bias: completion 1.000: ");
	double dlo = after(lo, "from mrcs's pass "), dhi = after(hi, "from mrcs's pass ");
	double ehi = after(hi, ": true ");
	LM_CHECK(em > 0 && dlo >= 0 && dhi >= 0, "no bias lines:\n%.3000s", out);
	/* every entry traced: MRCS's pass, bit for bit (to the printed digits) */
	LM_CHECK(dhi < 1e-5 && fabs(ehi - em) < 1e-5,
		 "fraction 1 differs from mrcs by %.5f (true %.5f against %.5f)", dhi, ehi, em);
	LM_CHECK(dlo > 1e-4, "fraction 0.05 does not differ from mrcs (%.5f): not recovered?",
		 dlo);
	LM_NOTE("bias: mrcs %.5f; completion 0.05 %.5f from mrcs", em, dlo);
}

static int same_image(const struct lm_image *a, const struct lm_image *b)
{
	return a && b && a->width == b->width && a->height == b->height &&
	       !memcmp(a->rgb, b->rgb, (size_t)a->width * a->height * 3 * sizeof(float));
}

/* bench_scene_open and bench_reference: the VPLs are seed 1's and go to
 * p->vpl_set; the reference is the renderer's reference of that set
 * (without the request's target error and alternation, which it refuses),
 * rendered and written when the file is missing, read back bit for bit
 * (uncompressed) when it is there, and a file that is no EXR is an error
 * naming it. */
LM_TEST(bench_harness_reference_rendered_then_read)
{
	char err[1024] = "", path[1024];
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 32, .height = 24,
				      .vpls = 300, .seed = 5, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .target_error = 0.05,
				      .alternate = 1 };
	struct lm_scene *s = NULL;
	struct lm_bvh *bvh = NULL;
	struct lm_vpl_set *vs = NULL, *v1 = NULL;
	struct lm_image *ref = NULL, *again = NULL, *direct = NULL, *bad = NULL;
	double cpu = -2, wall = -2;
	int rc = bench_scene_open("cornell", &p, &s, &bvh, &vs, err, sizeof(err));
	LM_CHECK(rc == 0 && s && bvh && vs, "bench_scene_open: %s", err);
	LM_CHECK(p.vpl_set == vs && vs->count == 300, "vpl_set %p of %zu VPLs", (void *)p.vpl_set,
		 vs->count);
	struct lm_vpl_params vp = { .count = 300, .seed = 1 };
	v1 = lm_vpl_trace(s, bvh, &vp, err, sizeof(err));
	LM_CHECK(v1 && v1->count == vs->count &&
			 !memcmp(v1->vpls, vs->vpls, vs->count * sizeof(*vs->vpls)),
		 "not seed 1's VPLs: %s", err);

	snprintf(path, sizeof(path), "%s/ref.exr", lm_test_tmpdir());
	ref = bench_reference(s, bvh, &p, path, &cpu, &wall, err, sizeof(err));
	LM_CHECK(ref && cpu > 0 && wall > 0, "rendered: %s (cpu %g, wall %g)", err, cpu, wall);
	LM_CHECK(access(path, R_OK) == 0, "%s not written", path);
	double cpu0 = cpu;
	struct lm_render_params rp = p;
	rp.method = LM_METHOD_REFERENCE;
	rp.target_error = 0;
	rp.alternate = 0;
	rc = lm_render(s, bvh, &rp, &direct, NULL, NULL, NULL, err, sizeof(err));
	LM_CHECK(rc == 0 && same_image(ref, direct), "not the renderer's reference: %s", err);
	again = bench_reference(s, bvh, &p, path, &cpu, &wall, err, sizeof(err));
	LM_CHECK(again && cpu == -1 && wall == -1, "read: %s (cpu %g, wall %g)", err, cpu, wall);
	LM_CHECK(same_image(ref, again), "the file read back differs from the render");

	snprintf(path, sizeof(path), "%s/not.exr", lm_test_tmpdir());
	FILE *f = fopen(path, "w");
	LM_CHECK(f && fputs("no exr\n", f) >= 0 && fclose(f) == 0, "cannot write %s", path);
	err[0] = 0;
	bad = bench_reference(s, bvh, &p, path, NULL, NULL, err, sizeof(err));
	LM_CHECK(!bad && err[0], "a file that is no EXR was read (%s)", err);
	LM_NOTE("reference 32x24, 300 VPLs: %.2f CPU s; no EXR: %s", cpu0, err);
	lm_image_free(ref);
	lm_image_free(again);
	lm_image_free(direct);
	lm_vpl_set_free(v1);
	lm_vpl_set_free(vs);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
}

/* An image whose every channel is value (the truth's pixels 0..k). */
static struct lm_image *flat(int w, int h, float value)
{
	struct lm_image *img = lm_image_create(w, h);
	for (size_t i = 0; img && i < (size_t)w * h * 3; i++)
		img->rgb[i] = value;
	return img;
}

/* bench_levels_progress (bench_budget's and bench_error's watch): an mrcs
 * preview (pass 0), a report without an image and an image inside the
 * first pass (no finished pass: bench_finished_passes 0), however low its
 * error, are not counted; an image of pass 2 on (one finished pass) and
 * the "done" image are, against the truth or, without one, the full
 * reference; each level keeps the first time it was reached. */
LM_TEST(bench_harness_levels_watch)
{
	uint32_t pix[4] = { 0, 1, 2, 3 };
	double rgb[12];
	for (int i = 0; i < 12; i++)
		rgb[i] = 1.0;
	struct truth t = { 4, pix, rgb };
	struct lm_image *ref = flat(2, 2, 1.0f), *e10 = flat(2, 2, 1.10f), *e3 = flat(2, 2, 1.03f),
			*e05 = flat(2, 2, 1.005f);
	LM_CHECK(ref && e10 && e3 && e05, "out of memory");
	for (int by_ref = 0; by_ref < 2; by_ref++) {
		struct levels_watch w = { .t = by_ref ? NULL : &t, .ref = by_ref ? ref : NULL,
					  .t0 = cpu_now(), .reached = { -1, -1, -1 } };
		struct lm_progress p = { .stage = "preview", .image = e05, .pass = 0 };
		LM_CHECK(bench_levels_progress(&w, &p) == 0 && w.reached[0] < 0,
			 "a preview was counted");
		p = (struct lm_progress){ .stage = "columns", .pass = 1 };
		LM_CHECK(bench_levels_progress(&w, &p) == 0 && w.reached[0] < 0,
			 "a report without an image was counted");
		p.image = e05; /* a partial first pass: no level's time, whatever its error */
		bench_levels_progress(&w, &p);
		LM_CHECK(w.reached[0] < 0 && w.reached[1] < 0 && w.reached[2] < 0,
			 "an image inside pass 1 (0.5 %%) set 5/2/1 %% at %g %g %g", w.reached[0],
			 w.reached[1], w.reached[2]);
		p.pass = 2;
		p.image = e10;
		bench_levels_progress(&w, &p);
		LM_CHECK(w.reached[0] < 0, "10 %% counted as under 5 %%");
		p.image = e3;
		bench_levels_progress(&w, &p);
		double t5 = w.reached[0];
		LM_CHECK(t5 >= 0 && w.reached[1] < 0, "3 %%: 5 %% at %g, 2 %% at %g", t5,
			 w.reached[1]);
		p = (struct lm_progress){ .stage = "done", .image = e05, .pass = 2 };
		bench_levels_progress(&w, &p);
		LM_CHECK(w.reached[0] == t5 && w.reached[1] >= t5 && w.reached[2] >= w.reached[1],
			 "0.5 %%: %g %g %g (5 %% first at %g)", w.reached[0], w.reached[1],
			 w.reached[2], t5);
	}
	/* a render of one pass: its "done" image is that finished pass */
	struct levels_watch w1 = { .t = &t, .t0 = cpu_now(), .reached = { -1, -1, -1 } };
	struct lm_progress d = { .stage = "done", .image = e3, .pass = 1 };
	bench_levels_progress(&w1, &d);
	LM_CHECK(w1.reached[0] >= 0 && w1.reached[1] < 0, "one pass's done image: %g %g",
		 w1.reached[0], w1.reached[1]);
	LM_CHECK(bench_finished_passes(0, 0) == 0 && bench_finished_passes(1, 0) == 0 &&
			 bench_finished_passes(3, 0) == 2 && bench_finished_passes(3, 1) == 3 &&
			 bench_finished_passes(0, 1) == 1,
		 "bench_finished_passes");
	lm_image_free(ref);
	lm_image_free(e10);
	lm_image_free(e3);
	lm_image_free(e05);
}

/* bench_equal_time_text (bench_completion's equal-time images): an image
 * inside an unfinished first pass is flagged with the share of that pass
 * done and not scored (no error figure, 0 finished passes), grandcentral's
 * 505.9 % at 45 % of a pass (bench/TUNING.md) among them; one inside pass
 * k >= 2 stands for its k - 1 finished passes; a final image is scored. */
LM_TEST(bench_harness_unfinished_pass_flagged)
{
	char buf[512];
	/* pass 1 at 45 % by CPU time: begun at 1 s, ended at 21 s, equal time 10 s */
	struct equal_time e = { .pass = 1, .final = 0, .t = 9.9, .err = 5.059, .budget = 10,
				.t_start = 1, .t_end = 21, .share = -1 };
	int n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 0, "an unfinished first pass scored as %d passes: %s", n, buf);
	LM_CHECK(strstr(buf, "no finished pass by the equal time") && strstr(buf, "45 % done"),
		 "not flagged with its share: %s", buf);
	LM_CHECK(!strstr(buf, "true") && !strstr(buf, "5.059") && !strstr(buf, "505"),
		 "an error figure for an unfinished pass: %s", buf);
	/* not ended within the run: no share, still flagged */
	e.t_end = -1;
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 0 && strstr(buf, "no finished pass") && strstr(buf, "not ended") &&
			 !strstr(buf, "true"),
		 "%d: %s", n, buf);
	/* lightcuts: the share as the method counts it */
	e.share = 0.43;
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 0 && strstr(buf, "43 % done") && !strstr(buf, "true"), "%d: %s", n, buf);
	/* an mrcs preview, and no image at all */
	e = (struct equal_time){ .pass = 0, .err = 1.4, .budget = 10, .t_start = -1, .t_end = -1,
				 .share = -1 };
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 0 && strstr(buf, "no finished pass") && !strstr(buf, "true"), "%d: %s", n,
		 buf);
	e.pass = -1;
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 0 && strstr(buf, "no image") && !strstr(buf, "true"), "%d: %s", n, buf);
	/* inside pass 3: its 2 finished passes, ended where pass 3 began */
	e = (struct equal_time){ .pass = 3, .t = 9.9, .err = 0.4, .budget = 10, .t_start = 7.5,
				 .t_end = -1, .share = -1 };
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 2 && strstr(buf, "last finished pass, 2") && strstr(buf, "7.50") &&
			 !strstr(buf, "true"),
		 "%d: %s", n, buf);
	/* a final image of 4 passes: scored */
	e = (struct equal_time){ .pass = 4, .final = 1, .t = 8.25, .err = 0.0312, .trim = -1,
				 .budget = 10 };
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 4 && !strcmp(buf, "at 8.25 CPU s true 0.03120"), "%d: %s", n, buf);
	/* with its error without the worst 1 % of pixels */
	e.trim = 0.00421;
	n = bench_equal_time_text(&e, buf, sizeof(buf));
	LM_CHECK(n == 4 && !strcmp(buf, "at 8.25 CPU s true 0.03120 (0.00421 without the 1 % of "
					 "pixels of largest squared error)"),
		 "%d: %s", n, buf);
}

/* bench_trimmed_error, truth_error_trimmed and image_error_trimmed: 200
 * pixels, the reference 1 in every channel, the image 1.01 (squared error
 * 3e-4 a pixel) but pixel 57 at 11 (squared error 300, 99.99 % of the
 * image's).  The RMS is sqrt((199 * 3e-4 + 300) / 600), the closed form
 * with the outlier; 1 % of 200 is 2 pixels: the outlier and the
 * lowest-index one of the ties (pixel 0), leaving 198 pixels of error
 * 0.01 exactly; the truth at those 200 pixels says the same; one pixel's
 * 1 % rounds up to 1 (nothing left: 0). */
LM_TEST(bench_harness_trimmed_error_drops_the_outlier)
{
	enum { N = 200, OUT = 57 };
	static double se[N], rn[N];
	uint32_t pix[N];
	static double rgb[3 * N];
	struct lm_image *ref = flat(20, 10, 1.0f), *img = flat(20, 10, 1.01f);
	LM_CHECK(ref && img, "out of memory");
	for (int c = 0; c < 3; c++)
		img->rgb[3 * OUT + c] = 11.0f;
	for (int i = 0; i < N; i++) {
		double d = (double)img->rgb[3 * i] - 1.0;
		se[i] = 3 * d * d;
		rn[i] = 3;
		pix[i] = (uint32_t)i;
		rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = 1.0;
	}
	double d = (double)1.01f - 1.0; /* the float image's error, exactly */
	double rms_closed = sqrt(((N - 1) * 3 * d * d + 300) / (3.0 * N));
	double rms = -1, trim = bench_trimmed_error(se, rn, N, &rms);
	LM_CHECK(fabs(rms - rms_closed) < 1e-12 * rms_closed, "rms %.15g, closed form %.15g", rms,
		 rms_closed);
	LM_CHECK(fabs(trim - fabs(d)) < 1e-12, "trimmed %.15g, closed form %.15g", trim, fabs(d));
	LM_CHECK(rms > 0.7 && trim < 0.0101, "the outlier does not dominate: %g %g", rms, trim);
	struct truth t = { N, pix, rgb };
	double tt = truth_error_trimmed(&t, img), ti = image_error_trimmed(img, ref);
	LM_CHECK(fabs(tt - trim) < 1e-12 && fabs(ti - trim) < 1e-12,
		 "truth %.15g, image %.15g, against %.15g", tt, ti, trim);
	LM_CHECK(fabs(truth_error(&t, img, NULL) - rms_closed) < 1e-9 &&
			 fabs(lm_image_rel_rms(img, ref) - rms_closed) < 1e-6,
		 "truth_error %.15g, lm_image_rel_rms %.15g, closed form %.15g",
		 truth_error(&t, img, NULL), lm_image_rel_rms(img, ref), rms_closed);
	/* 150 pixels, the outlier among them: 1 % is 1.5, 2 dropped */
	LM_CHECK(fabs(bench_trimmed_error(se, rn, 150, NULL) - fabs(d)) < 1e-12, "150 pixels");
	LM_CHECK(bench_trimmed_error(se, rn, 1, &rms) == 0 && rms > 0, "one pixel");
	/* a NaN pixel (issue 24's ZIP round trip) is the worst: dropped with the
	 * outlier, the 198 left as before */
	se[3] = NAN;
	trim = bench_trimmed_error(se, rn, N, &rms);
	LM_CHECK(isnan(rms) && fabs(trim - fabs(d)) < 1e-12, "with a NaN: rms %g, trimmed %.15g",
		 rms, trim);
	struct lm_image *small = flat(2, 2, 1.0f);
	LM_CHECK(small && image_error_trimmed(small, ref) == -1, "a size mismatch");
	lm_image_free(small);
	lm_image_free(ref);
	lm_image_free(img);
}

/* bench_completion with MRCS cut long before its first pass ends (a cap
 * of 0.01 CPU s): its line and the others' say there was no finished
 * pass (or no image) by the equal time instead of an error figure, and
 * the run goes on to the end (exit 0). */
LM_TEST(bench_completion_unfinished_pass_not_scored)
{
	static char out[65536];
	int rc = completion("--pixels 256 --fractions 0.1 --col-factor 1 --mrcs-cap 0.01 "
			    "--skip-lightslice --pass-wait 1",
			    out, sizeof(out));
	LM_CHECK(rc == 0, "bench_completion exited %d:\n%.3000s", rc, out);
	const char *lines[] = { "mrcs target 0.020: ", "completion 0.100: ", "lightcuts (cut_error" };
	for (size_t i = 0; i < sizeof(lines) / sizeof(lines[0]); i++) {
		const char *l = strstr(out, lines[i]);
		LM_CHECK(l, "no '%s' line:\n%.3000s", lines[i], out);
		size_t n = strcspn(l, "\n");
		char line[2048];
		snprintf(line, sizeof(line), "%.*s", (int)(n < sizeof(line) ? n : sizeof(line) - 1), l);
		LM_CHECK((strstr(line, "no finished pass by the equal time") ||
			  strstr(line, "no image by the equal time")) && !strstr(line, " true "),
			 "scored or not flagged: %s", line);
	}
}
