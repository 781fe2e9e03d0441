/* test_cli.c -- `lumatrix render`'s argument checks that come before any
 * work: outputs that cannot be written and scenes that name nothing are
 * bad arguments (exit 2, one line naming the path and the reason), found
 * at once rather than after the render; a file that exists but does not
 * load is a failed render (exit 1).  And --time-limit: kept from the
 * start, with the overshoot in the stats. */
#include "test.h"

#include <jansson.h>
#include <math.h>

#include <stdio.h>
#include <string.h>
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
