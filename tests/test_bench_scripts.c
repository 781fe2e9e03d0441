/* test_bench_scripts.c -- the benchmark scripts that must work the first
 * time someone runs them somewhere else: bench/gpu.sh (run once, on a
 * machine with a GPU, in one call) at its --tiny size on this machine's
 * GL, and bench_rays --quick's agreement of every Embree mode.
 */
#include "test.h"

#include <stdio.h>
#include <string.h>
#include <sys/wait.h>

/* Runs a shell command, its output (stdout and stderr) into out. */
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

static int read_file(const char *path, char *buf, size_t len)
{
	FILE *f = fopen(path, "r");
	if (!f)
		return -1;
	size_t n = fread(buf, 1, len - 1, f);
	buf[n] = 0;
	fclose(f);
	return 0;
}

LM_TEST(gpu_script_tiny_report)
{
	static char out[65536], rep[65536];
	char cmd[2048], path[1024];
	snprintf(path, sizeof(path), "%s/gpu-report.txt", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "bash %s/bench/gpu.sh --build %s --tiny --out %s 2>&1",
		 lm_test_srcdir(), lm_test_builddir(), path);
	int rc = sh(cmd, out, sizeof(out));
	LM_CHECK(rc == 0, "gpu.sh --tiny exited %d: %.2000s", rc, out);
	LM_CHECK(read_file(path, rep, sizeof(rep)) == 0, "no report at %s", path);
	/* every step is in the report, and the report is what was printed */
	const char *steps[] = { "## 1. machine", "## 2. shadow maps against rays",
				"## 3. cornell", "## 4. cornell", "## 5. brute force",
				"## 6. the daemon's first image", "total " };
	for (size_t i = 0; i < sizeof(steps) / sizeof(steps[0]); i++)
		LM_CHECK(strstr(rep, steps[i]), "report lacks '%s':\n%.3000s", steps[i], rep);
	LM_CHECK(strstr(out, "## 6. the daemon's first image"), "stdout lacks the report");
	/* which GL it got, and what that means for the timings */
	LM_CHECK(strstr(rep, "gl: platform "), "no GL context line:\n%.3000s", rep);
	int hw = strstr(rep, "gl: platform egl-device") != NULL;
	LM_CHECK(strstr(rep, hw ? "=> a hardware EGL device" : "=> no hardware EGL device"),
		 "the verdict on the GL does not match its platform:\n%.3000s", rep);
	/* the oracles agree on cornell: shadow maps within 5 % of rays */
	const char *d = strstr(rep, "cornell: shadow maps differ from rays by ");
	LM_CHECK(d, "no agreement line:\n%.3000s", rep);
	double pct = -1;
	sscanf(d + strlen("cornell: shadow maps differ from rays by "), "%lf", &pct);
	LM_CHECK(pct >= 0 && pct < 5, "cornell: shadow maps differ from rays by %g %%", pct);
	/* the ray timings ran (rays never depend on the GL) */
	const char *ok[] = { "cornell mrcs 300+900 raytrace: ", "cornell target 2 % raytrace: ",
			     "cornell reference raytrace: ", "daemon raytrace: first image " };
	for (size_t i = 0; i < sizeof(ok) / sizeof(ok[0]); i++) {
		const char *l = strstr(rep, ok[i]);
		LM_CHECK(l, "report lacks '%s':\n%.3000s", ok[i], rep);
		LM_CHECK(strncmp(l + strlen(ok[i]), "ran out", 7) != 0 &&
				 strncmp(l + strlen(ok[i]), "failed", 6) != 0,
			 "'%s' did not finish:\n%.3000s", ok[i], rep);
	}
	LM_NOTE("gpu.sh --tiny: %s", strstr(rep, "total ") ? strstr(rep, "total ") : "?");
}

LM_TEST(bench_rays_modes_agree_quick)
{
	static char out[65536];
	char cmd[2048];
	/* bench_rays exits 1 when any Embree mode's blocked count differs
	 * from rtcOccluded1's on the same rays and BVH */
	snprintf(cmd, sizeof(cmd),
		 "%s/bench/bench_rays cornell --width 32 --height 24 --vpls 500 --columns 4 "
		 "--rows 4 --runs 1 2>&1",
		 lm_test_builddir());
	int rc = sh(cmd, out, sizeof(out));
	LM_CHECK(rc == 0, "bench_rays exited %d:\n%.3000s", rc, out);
	LM_CHECK(strstr(out, "summary: columns best "), "no columns summary:\n%.3000s", out);
	LM_CHECK(strstr(out, "summary: rows    best "), "no rows summary:\n%.3000s", out);
	const char *modes[] = { "occluded1", "packet4", "packet8", "packet16", "stream1M coherent",
				"stream1M incoherent", "streamNp coherent", "streamNp incoherent" };
	for (size_t i = 0; i < sizeof(modes) / sizeof(modes[0]); i++)
		LM_CHECK(strstr(out, modes[i]), "mode %s not measured:\n%.3000s", modes[i], out);
}

/* bench/cycles.sh (issue 37, item 5) without Blender: one skip line that
 * says why, exit 0, nothing rendered (BLENDER names a program that is
 * not there, so the test reads the same where Blender is installed). */
LM_TEST(cycles_script_skips_without_blender)
{
	static char out[8192];
	char cmd[2048];
	snprintf(cmd, sizeof(cmd),
		 "BLENDER=lm-no-such-blender bash %s/bench/cycles.sh %s 2>&1", lm_test_srcdir(),
		 lm_test_builddir());
	int rc = sh(cmd, out, sizeof(out));
	LM_CHECK(rc == 0, "cycles.sh exited %d: %.2000s", rc, out);
	LM_CHECK(!strncmp(out, "cycles: skipped: 'lm-no-such-blender' is not installed", 54),
		 "no skip line: %.2000s", out);
	LM_CHECK(strchr(out, '\n') == out + strlen(out) - 1, "more than the skip line: %.2000s",
		 out);
}
