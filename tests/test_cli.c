/* test_cli.c -- `lumatrix render`'s argument checks that come before any
 * work: outputs that cannot be written and scenes that name nothing are
 * bad arguments (exit 2, one line naming the path and the reason), found
 * at once rather than after the render; a file that exists but does not
 * load is a failed render (exit 1).  And --time-limit: kept from the
 * start, with the overshoot in the stats. */
#include "test.h"
#include "params.h"

#include <jansson.h>
#include <math.h>

#include <stdio.h>
#include <string.h>
#include <signal.h>
#include <unistd.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static size_t lines(const char *s)
{
	size_t n = 0;
	for (; *s; s++)
		n += *s == '\n';
	return n;
}

/* A render of many seconds, so "at once" means before it. */
#define SLOW "render cornell --method reference --vpls 200000 --width 512 --height 512 " \
	     "--visibility raytrace --quiet"

LM_TEST(cli_checks_outputs_before_rendering)
{
	char args[1024], out[4096], dir[600];
	const char *t = lm_test_tmpdir();
	struct {
		const char *opts, *expect;
	} cases[] = {
		{ "-o /nonexistent/x.png", "/nonexistent/x.png: cannot write it: No such file or directory" },
		{ "-o %s/ok.exr -o /nonexistent/y.exr", "/nonexistent/y.exr" },
		{ "-o %s/folder.png", "folder.png: is a folder" },
		{ "-o %s/ok.png --stats /nonexistent/s.json", "--stats /nonexistent/s.json: cannot write it" },
	};
	snprintf(dir, sizeof(dir), "%s/folder.png", t);
	LM_CHECK(mkdir(dir, 0755) == 0, "mkdir %s", dir);
	for (size_t k = 0; k < sizeof(cases) / sizeof(cases[0]); k++) {
		char opts[700];
		snprintf(opts, sizeof(opts), cases[k].opts, t);
		snprintf(args, sizeof(args), SLOW " %s", opts);
		double t0 = now_s();
		int rc = lm_test_run_cli(args, out, sizeof(out));
		double dt = now_s() - t0;
		LM_CHECK(rc == 2, "'%s' exited %d: %s", opts, rc, out);
		LM_CHECK(strstr(out, cases[k].expect) && lines(out) == 1,
			 "'%s' printed '%s', expected one line with '%s'", opts, out, cases[k].expect);
		LM_CHECK(dt < 1.5, "'%s' took %.2f s: checked after rendering?", opts, dt);
	}
	/* the check leaves nothing behind */
	snprintf(dir, sizeof(dir), "%s/ok.exr", t);
	struct stat st;
	LM_CHECK(stat(dir, &st) != 0, "%s was left behind by the check", dir);
}

LM_TEST(cli_bad_scene_exits_2)
{
	char args[1024], out[4096], path[600];
	const char *t = lm_test_tmpdir();
	struct {
		const char *scene, *expect;
	} cases[] = {
		{ "no_such_scene", "unknown scene \"no_such_scene\" (built-in: " },
		{ "/nonexistent/file.glb", "/nonexistent/file.glb: No such file or directory" },
		{ "missing.gltf", "missing.gltf: No such file or directory" },
		{ "/tmp", "/tmp: not a .gltf or .glb file" },
	};
	for (size_t k = 0; k < sizeof(cases) / sizeof(cases[0]); k++) {
		snprintf(args, sizeof(args), "render %s -o %s/x.png", cases[k].scene, t);
		int rc = lm_test_run_cli(args, out, sizeof(out));
		LM_CHECK(rc == 2, "'%s' exited %d: %s", cases[k].scene, rc, out);
		LM_CHECK(strstr(out, cases[k].expect) && lines(out) == 1,
			 "'%s' printed '%s', expected '%s'", cases[k].scene, out, cases[k].expect);
	}
	/* a file that exists but is no glTF: a failed render, exit 1 */
	snprintf(path, sizeof(path), "%s/junk.glb", t);
	FILE *f = fopen(path, "wb");
	LM_CHECK(f, "cannot write %s", path);
	fputs("this is not a glb file", f);
	fclose(f);
	snprintf(args, sizeof(args), "render %s --quiet -o %s/x.png", path, t);
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 1, "junk.glb exited %d: %s", rc, out);
}

/* --time-limit counts from before the scene loads, and a pass starts only
 * if it fits at the pace of the passes so far. */
LM_TEST(cli_time_limit_kept)
{
	char args[1024], out[8192], path[600];
	const double limit = 1.5;
	const char *t = lm_test_tmpdir();
	snprintf(path, sizeof(path), "%s/s.json", t);
	snprintf(args, sizeof(args),
		 "render cornell --method mrcs --width 64 --height 64 --vpls 2000 --rows 50 "
		 "--columns 100 --visibility raytrace --time-limit %g --quiet -o %s/x.exr --stats %s",
		 limit, t, path);
	double t0 = now_s();
	int rc = lm_test_run_cli(args, out, sizeof(out));
	double wall = now_s() - t0;
	LM_CHECK(rc == 0, "exit %d: %s", rc, out);
	json_t *j = json_load_file(path, 0, NULL), *sec = json_object_get(j, "seconds");
	json_t *over = json_object_get(sec, "time_limit_overshoot");
	long long passes = json_integer_value(json_object_get(json_object_get(j, "counts"), "passes"));
	double per = passes ? json_real_value(json_object_get(sec, "columns")) / passes : 0;
	double o = over ? json_real_value(over) : NAN;
	json_decref(j);
	LM_NOTE("--time-limit %.1f: %.3f s wall, %lld passes of %.3f s, overshoot %.3f s", limit,
		wall, passes, per, o);
	LM_CHECK(over, "the stats lack seconds.time_limit_overshoot");
	LM_CHECK(passes >= 2, "only %lld passes", passes);
	LM_CHECK(o < per + 0.1 && o > -2 * per - 0.1, "overshoot %.3f s with passes of %.3f s", o, per);
	/* process start-up and the final encode come on top */
	LM_CHECK(wall < limit + per + 0.4, "%.3f s wall for a %.1f s limit", wall, limit);
}

/* `lumatrix scenes` names each built-in scene with its triangles and what
 * lights it (the README shows this output). */
LM_TEST(cli_scenes_lists_triangles_and_lights)
{
	char out[8192];
	int rc = lm_test_run_cli("scenes", out, sizeof(out));
	LM_CHECK(rc == 0, "exit %d: %s", rc, out);
	static const char *const want[] = {
		"scene           triangles  lights\n",
		"\ncornell                32  2 emissive triangles\n",
		"416 point lights\n",
		"\ntemple ",
		"sun, sky\n",
		"1 spot light, 2 emissive triangles\n",
	};
	for (size_t k = 0; k < sizeof(want) / sizeof(want[0]); k++)
		LM_CHECK(strstr(out, want[k]), "'lumatrix scenes' lacks '%s':\n%s", want[k], out);
}

/* Every command answers --help with its usage and its exit codes, exit 0. */
LM_TEST(cli_help_on_every_command)
{
	static const char *const cmds[] = { "render", "compare", "scenes", "submit", "jobs",
					    "workers" };
	char args[256], out[16384], want[64];
	for (size_t k = 0; k < sizeof(cmds) / sizeof(cmds[0]); k++) {
		snprintf(args, sizeof(args), "%s --help", cmds[k]);
		int rc = lm_test_run_cli(args, out, sizeof(out));
		snprintf(want, sizeof(want), "usage: lumatrix %s", cmds[k]);
		LM_CHECK(rc == 0, "'lumatrix %s' exited %d: %s", args, rc, out);
		LM_CHECK(strstr(out, want) && strstr(out, "exit status: 0 done; 1 ") &&
				 strstr(out, "; 2 bad usage"),
			 "'lumatrix %s' lacks its usage or exit codes:\n%s", args, out);
	}
	LM_CHECK(lm_test_run_cli("render --help", out, sizeof(out)) == 0 &&
			 strstr(out, "--default-light auto|on|off") && strstr(out, "--target-error"),
		 "render --help lacks options:\n%s", out);
}

/* The same kind of error exits the same everywhere: 2 for bad usage and
 * missing inputs (compare exited 1 for a missing file, render 2), 1 for a
 * failure while working. */
LM_TEST(cli_exit_codes_agree)
{
	char args[1024], out[4096], junk[600];
	const char *t = lm_test_tmpdir();
	snprintf(junk, sizeof(junk), "%s/junk.exr", t);
	FILE *f = fopen(junk, "wb");
	LM_CHECK(f, "cannot write %s", junk);
	fputs("not an exr", f);
	fclose(f);
	char a[9][700];
	int want[9] = { 2, 2, 2, 2, 2, 2, 2, 1, 1 };
	snprintf(a[0], sizeof(a[0]), "compare /nonexistent/a.exr %s", junk);
	snprintf(a[1], sizeof(a[1]), "compare %s", junk); /* one file: usage */
	snprintf(a[2], sizeof(a[2]), "render /nonexistent/a.glb -o %s.png", junk);
	snprintf(a[3], sizeof(a[3]), "submit --server http://127.0.0.1:1 /nonexistent/a.glb -o %s.png",
		 junk);
	snprintf(a[4], sizeof(a[4]), "scenes --frobnicate");
	snprintf(a[5], sizeof(a[5]), "jobs --frobnicate");
	snprintf(a[6], sizeof(a[6]), "render cornell --frobnicate -o %s.png", junk);
	snprintf(a[7], sizeof(a[7]), "compare %s %s", junk, junk); /* there, but not an EXR */
	snprintf(a[8], sizeof(a[8]), "jobs --server http://127.0.0.1:1"); /* nothing listens */
	for (size_t k = 0; k < 9; k++) {
		int rc = lm_test_run_cli(a[k], out, sizeof(out));
		LM_CHECK(rc == want[k], "'lumatrix %s' exited %d, want %d: %s", a[k], rc, want[k],
			 out);
		LM_CHECK(strstr(out, "lumatrix: ") && lines(out) >= 1, "'%s' said nothing", a[k]);
	}
	(void)args;
}

/* Progress in a pipe: one line at each new stage or whole percent (not a
 * line every 2 s, not \r), the whole render's share only growing and at
 * most 100 % (the clustering's own estimate went back and past 100 %),
 * each line with the elapsed time, an ETA once it can; and a no-method
 * render says what it runs. */
LM_TEST(cli_progress_monotonic_in_a_pipe)
{
	char args[1024], out[65536];
	snprintf(args, sizeof(args),
		 "render cornell --method mrcs --width 8 --height 8 --vpls 2000 --visibility raytrace "
		 "-o %s/x.png", lm_test_tmpdir());
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0, "exit %d: %s", rc, out);
	LM_CHECK(!strchr(out, '\r'), "a \\r in a pipe's progress");
	double last = -1;
	int n = 0, eta = 0;
	char stages[512] = "";
	for (char *l = out; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
		char stage[32];
		double pct;
		if (sscanf(l, "%31s %lf %%", stage, &pct) != 2 || !strncmp(stage, "lumatrix", 8))
			continue;
		char *nl = strchr(l, '\n');
		size_t len = nl ? (size_t)(nl - l) : strlen(l);
		LM_CHECK(memmem(l, len, " elapsed", 8), "no elapsed time: %.*s", (int)len, l);
		eta += memmem(l, len, "ETA ", 4) != NULL;
		LM_CHECK(pct >= last && pct <= 100.0, "progress %.1f after %.1f: %.*s", pct, last,
			 (int)len, l);
		last = pct;
		n++;
		if (!strstr(stages, stage) && strlen(stages) + strlen(stage) + 2 < sizeof(stages))
			strcat(strcat(stages, stage), " ");
	}
	LM_NOTE("%d progress lines, stages: %s", n, stages);
	LM_CHECK(n >= 20 && last == 100.0 && eta > 0, "%d lines, last %.1f %%, %d with an ETA", n,
		 last, eta);
	LM_CHECK(strstr(stages, "rows") && strstr(stages, "clustering") &&
			 strstr(stages, "columns") && strstr(stages, "done"),
		 "stages seen: %s", stages);
	/* no method: the line that says what it runs */
	snprintf(args, sizeof(args),
		 "render cornell --width 8 --height 8 --vpls 500 --visibility raytrace -o %s/y.png",
		 lm_test_tmpdir());
	rc = lm_test_run_cli(args, out, sizeof(out));
	char want[96];
	snprintf(want, sizeof(want), "no --method: mrcs until a %g %% estimated error",
		 100 * lm_param_find("target_error")->def);
	LM_CHECK(rc == 0 && strstr(out, want), "exit %d, no '%s': %s", rc, want, out);
}

/* Runs lumatrix with args (a shell word list), reading its stderr and
 * stdout until a line holding want appears or it exits; then kills it.
 * Returns 1 when the line came (in out), 0 when it did not, -1 on a
 * failure to start. */
static int cli_until_line(const char *args, const char *want, char *out, size_t outlen)
{
	int fd[2];
	if (pipe(fd))
		return -1;
	pid_t pid = fork();
	if (pid < 0)
		return -1;
	if (pid == 0) {
		char cmd[2048];
		snprintf(cmd, sizeof(cmd), "exec %s/lumatrix %s 2>&1", lm_test_builddir(), args);
		dup2(fd[1], 1);
		close(fd[0]);
		close(fd[1]);
		execl("/bin/sh", "sh", "-c", cmd, (char *)NULL);
		_exit(127);
	}
	close(fd[1]);
	size_t n = 0;
	int found = 0;
	ssize_t r;
	while (!found && n + 1 < outlen && (r = read(fd[0], out + n, outlen - 1 - n)) > 0) {
		n += (size_t)r;
		out[n] = 0;
		found = strstr(out, want) != NULL;
	}
	out[n] = 0;
	kill(pid, SIGKILL);
	waitpid(pid, NULL, 0);
	close(fd[0]);
	return found;
}

/* A brute-force render that will take long says so in one line before it
 * starts, with its estimate and the faster method. */
LM_TEST(cli_reference_warns_when_long)
{
	char args[1024], out[8192];
	snprintf(args, sizeof(args), "render cornell --method reference --visibility raytrace "
		 "--threads 2 -o %s/ref.png", lm_test_tmpdir());
	int got = cli_until_line(args, "typically 30x faster", out, sizeof(out));
	LM_CHECK(got == 1, "no warning before the brute-force render:\n%s", out);
	LM_CHECK(strstr(out, "reference is brute force: 512x512 pixels x 100000 VPLs = 2.6e+10 "
			     "shadow rays, about 7 minutes on 2 threads") &&
			 strstr(out, "mrcs (no --method"),
		 "the warning lacks its figures:\n%s", out);
	/* a small one says nothing */
	snprintf(args, sizeof(args), "render cornell --method reference --visibility raytrace "
		 "--width 8 --height 8 --vpls 100 -o %s/small.png", lm_test_tmpdir());
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0 && !strstr(out, "brute force"), "small reference: exit %d: %s", rc, out);
}
