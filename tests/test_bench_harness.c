/* test_bench_harness.c -- the measuring harness bench_budget and
 * bench_completion share (bench/harness/): its truth at random pixels
 * agrees with a full reference of the CLI's (so the VPLs, the G-buffer
 * and the resolve are the renderer's), through both programs, and
 * bench_completion's --bias mode compares completion with the MRCS pass of
 * the same representatives (fraction 1: no difference).  Cornell 48x36,
 * 1000 VPLs: seconds.
 */
#include "test.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>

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

	snprintf(cmd, sizeof(cmd),
		 "%s/bench/bench_completion " SIZE " --pixels 8192 --fractions 0.1 "
		 "--col-factor 1 --skip-lightslice --ref %s 2>&1",
		 lm_test_builddir(), ref);
	rc = sh(cmd, out, sizeof(out));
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
}

LM_TEST(bench_completion_bias_against_the_same_representatives)
{
	static char out[65536];
	char cmd[4096];
	snprintf(cmd, sizeof(cmd),
		 "%s/bench/bench_completion " SIZE " --pixels 1024 --rows 60 --columns 120 --slices 8 "
		 "--bias 0.05,1 2>&1",
		 lm_test_builddir());
	int rc = sh(cmd, out, sizeof(out));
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
