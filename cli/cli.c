/* cli.c -- `lumatrix`, the command-line renderer: usage and dispatch.
 *
 *   lumatrix render SCENE [options] -o OUT.exr|OUT.png [-o ...] [--stats F]
 *   lumatrix compare A.exr B.exr
 *   lumatrix scenes
 *   lumatrix submit --server URL SCENE [options] -o OUT [-o ...]
 *   lumatrix jobs --server URL
 *   lumatrix workers --server URL
 *
 * DESIGN: this file owns the command table and the usage text; each
 * command lives in its own file (cli_render.c, cli_compare.c,
 * cli_scenes.c) behind cli_local.h.  SCENE is a built-in name (lumatrix
 * scenes) or a .gltf/.glb path.  Bad arguments print one line naming the
 * problem and exit 2, before any work: options out of range, a scene that
 * names nothing, an output that cannot be written.  A failed render exits
 * 1.  Progress goes to stderr.
 */
#include "cli_local.h"
#include "params.h"
#include "scene.h"

#include <stdio.h>
#include <string.h>

/* The numeric options come from params.h's table, with their ranges and
 * defaults, so --help says what the parser accepts. */
void lm_cli_usage(FILE *f)
{
	size_t n;
	const struct lm_param *q = lm_params(&n);
	fprintf(f,
		"usage: lumatrix render SCENE [options] -o OUT.exr|OUT.png [-o ...]\n"
		"       lumatrix compare A.exr REFERENCE.exr\n"
		"       lumatrix scenes\n"
		"       lumatrix submit --server http[s]://HOST[:PORT] SCENE [render options] -o OUT [-o ...]\n"
		"                (a daemon or farm renders it; Ctrl-C cancels the job;\n"
		"                 --split N: the farm renders its columns in N parts)\n"
		"       lumatrix jobs --server http[s]://HOST[:PORT]\n"
		"       lumatrix workers --server http[s]://HOST[:PORT]  (a farm's workers, their heartbeats)\n"
		"                (submit, jobs, workers: --cacert FILE trusts that certificate, e.g.\n"
		"                 deploy/farm-local.sh's; $LUMATRIX_TOKEN is the bearer token)\n"
		"render options:\n"
		"  --method reference|mrcs|importance|lightslice|visclust|clustvis|lightcuts|tensor\n"
		"                      (default reference; tensor: an animation's frames at once)\n"
		"  --visibility auto|shadowmap|raytrace  (default auto: shadow maps on a hardware GPU,\n"
		"                      rays on a software GL renderer such as llvmpipe)\n"
		"  --gl auto|egl|osmesa  GL platform (default auto)\n");
	for (size_t i = 0; i < n; i++) {
		char opt[64], range[72], def[32];
		if (!(q[i].flags & LM_PARAM_CLI))
			continue;
		lm_param_option(&q[i], opt, sizeof(opt));
		lm_param_range(&q[i], range, sizeof(range));
		snprintf(def, sizeof(def), "%g", q[i].def);
		fprintf(f, "  %s %s  %s (%s; default %s)\n", opt,
			q[i].type == LM_PARAM_INT ? "N" : "X", q[i].help, range,
			q[i].def_text ? q[i].def_text : def);
	}
	fprintf(f,
		"  --half              write half-float EXR\n"
		"  --compression zip|piz|none  EXR compression (default zip)\n"
		"  --progress-every N  write the outputs at every Nth progressive update\n"
		"  -o err.exr          an output named err.exr or *.err.exr (or .png) gets the\n"
		"                      estimated error image: the per-pixel standard deviation\n"
		"                      of the passes' mean (needs 2 passes or more)\n"
		"  --no-default-light  fail on a scene with no light (default: light it with a sky\n"
		"                      and a sun over the camera's shoulder)\n"
		"  --frames A:B        an animation's frames A..B (inclusive; A:, :B, A; default all\n"
		"                      with a numbered output, -o out_%%04d.png: one file a frame)\n"
		"  --stats FILE        write timings and parameters as JSON\n"
		"  --quiet, -q         no progress on stderr\n");
}

int main(int argc, char **argv)
{
	if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
		lm_cli_usage(argc < 2 ? stderr : stdout);
		return argc < 2 ? 2 : 0;
	}
	if (!strcmp(argv[1], "render"))
		return lm_cli_render(argc - 2, argv + 2);
	if (!strcmp(argv[1], "compare"))
		return lm_cli_compare(argc - 2, argv + 2);
	if (!strcmp(argv[1], "scenes"))
		return lm_cli_scenes();
	if (!strcmp(argv[1], "submit"))
		return lm_cli_submit(argc - 2, argv + 2);
	if (!strcmp(argv[1], "jobs"))
		return lm_cli_jobs(argc - 2, argv + 2);
	if (!strcmp(argv[1], "workers"))
		return lm_cli_workers(argc - 2, argv + 2);
	fprintf(stderr, "lumatrix: unknown command '%s' (render, compare, scenes, submit, jobs, "
		"workers)\n", argv[1]);
	return 2;
}
