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
 * names nothing, an output that cannot be written, a missing file.  A
 * failure while working (a render, a job, a scene that does not load)
 * exits 1.  Every command answers --help.  Progress goes to stderr.
 */
#include "cli_local.h"
#include "params.h"
#include "scene.h"

#include <stdio.h>
#include <string.h>

#define EXIT_CODES                                                                 \
	"exit status: 0 done; 1 a failure while working (a scene that does not load, a\n" \
	"  failed render or job, an unreachable server); 2 bad usage or a missing input\n" \
	"  (an unknown option, a value out of range, a file that is not there), found\n"  \
	"  before any work\n"

static void usage_render(FILE *f)
{
	size_t n;
	const struct lm_param *q = lm_params(&n);
	char budget[512], *then;
	lm_param_budget_describe(budget, sizeof(budget));
	if ((then = strstr(budget, "; ")) != NULL) /* one clause a line */
		*++then = 0, then++;
	else
		then = "";
	fprintf(f,
		"usage: lumatrix render SCENE [options] -o OUT.exr|OUT.png [-o ...]\n"
		"  SCENE: a built-in name (lumatrix scenes) or a .gltf/.glb file\n"
		"render options:\n"
		"  --method reference|mrcs|importance|lightslice|visclust|clustvis|lightcuts|tensor|completion|pathtrace\n"
		"                      (default: none named is mrcs until a %g %% estimated error,\n"
		"                      rows and columns picked for it; reference: brute force;\n"
		"                      tensor: an animation's frames at once; pathtrace: the\n"
		"                      ground truth, a path tracer)\n"
		"  the automatic budget (mrcs with a target error and no --columns):\n"
		"                      %s\n"
		"                      %s\n"
		"  --visibility auto|shadowmap|raytrace  (default auto: shadow maps on a hardware GPU,\n"
		"                      rays on a software GL renderer such as llvmpipe)\n"
		"  --gl auto|egl|osmesa  GL platform (default auto)\n"
		"  --camera NAME|INDEX|auto  which of the file's cameras (default auto: its first,\n"
		"                      else the default view)\n",
		100 * lm_param_find("target_error")->def, budget, then);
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
		"  --default-light auto|on|off  a sky and a sun over the camera's shoulder: auto\n"
		"                      (default) for a scene with no light or lit only by weak\n"
		"                      emissive surfaces; on: always; off: never (a scene with no\n"
		"                      light fails); --no-default-light is off\n"
		"  --frames A:B        an animation's frames A..B (inclusive; A:, :B, A; default all\n"
		"                      with a numbered output, -o out_%%04d.png: one file a frame)\n"
		"  --stats FILE        write timings and parameters as JSON\n"
		"  --quiet, -q         no progress on stderr\n"
		"progress (stderr): stage, the whole render's share done (never going back),\n"
		"  elapsed time and ETA; a line rewritten on a terminal, in a pipe a line at each\n"
		"  new stage or whole percent\n"
		EXIT_CODES);
}

void lm_cli_usage_command(const char *cmd, FILE *f)
{
	if (!strcmp(cmd, "render")) {
		usage_render(f);
	} else if (!strcmp(cmd, "compare")) {
		fprintf(f, "usage: lumatrix compare IMAGE.exr REFERENCE.exr\n"
			   "  prints the relative RMS error of IMAGE against REFERENCE (the same\n"
			   "  size): sqrt(sum |a - r|^2 / sum |r|^2) over pixels and channels\n"
			   EXIT_CODES);
	} else if (!strcmp(cmd, "scenes")) {
		fprintf(f, "usage: lumatrix scenes\n"
			   "  loads each built-in scene and prints its triangles and lights\n"
			   "exit status: 0 done; 1 a scene did not load; 2 bad usage\n");
	} else if (!strcmp(cmd, "submit")) {
		fprintf(f, "usage: lumatrix submit --server http[s]://HOST[:PORT] SCENE [options] -o OUT [-o ...]\n"
			   "  a daemon or farm renders it (a .glb file is uploaded first); progress on\n"
			   "  stderr as render's (a pipe gets one line a change); Ctrl-C cancels the job\n"
			   "options: render's --method, --visibility, --default-light, --no-default-light,\n"
			   "  the numeric options (lumatrix render --help), --split N (the farm renders the\n"
			   "  columns in N parts), --quiet, --cacert FILE (trust that certificate: a\n"
			   "  private CA's, or deploy/farm-local.sh's); the token: $LUMATRIX_TOKEN\n"
			   EXIT_CODES);
	} else if (!strcmp(cmd, "jobs")) {
		fprintf(f, "usage: lumatrix jobs --server http[s]://HOST[:PORT] [--cacert FILE]\n"
			   "  lists the server's jobs: id, scene, method, state, progress\n"
			   "  (the token: $LUMATRIX_TOKEN)\n"
			   EXIT_CODES);
	} else if (!strcmp(cmd, "workers")) {
		fprintf(f, "usage: lumatrix workers --server http[s]://HOST[:PORT] [--cacert FILE]\n"
			   "  lists a farm's workers from their heartbeats: name, state, threads, jobs\n"
			   "  done, seconds since the last heartbeat, job, host (the token: $LUMATRIX_TOKEN)\n"
			   EXIT_CODES);
	}
}

/* The commands, and render's options (the numeric ones come from
 * params.h's table, with their ranges and defaults, so --help says what
 * the parser accepts). */
void lm_cli_usage(FILE *f)
{
	fprintf(f,
		"usage: lumatrix render SCENE [options] -o OUT.exr|OUT.png [-o ...]\n"
		"       lumatrix compare A.exr REFERENCE.exr\n"
		"       lumatrix scenes\n"
		"       lumatrix submit --server http[s]://HOST[:PORT] SCENE [render options] -o OUT [-o ...]\n"
		"       lumatrix jobs --server http[s]://HOST[:PORT]\n"
		"       lumatrix workers --server http[s]://HOST[:PORT]   (a farm's workers)\n"
		"       lumatrix COMMAND --help   (one command's options)\n\n");
	usage_render(f);
}

/* "12.3 s", "4:05", "1:02:03". */
static void fmt_time(double t, char *b, size_t n)
{
	long s = (long)(t + 0.5);
	if (t < 60)
		snprintf(b, n, "%.1f s", t);
	else if (s < 3600)
		snprintf(b, n, "%ld:%02ld", s / 60, s % 60);
	else
		snprintf(b, n, "%ld:%02ld:%02ld", s / 3600, s / 60 % 60, s % 60);
}

void lm_cli_progress_line(const char *stage, double fraction, double elapsed,
			  double estimated_error, char *out, size_t len)
{
	char el[32], eta[48] = "", est[48] = "";
	fmt_time(elapsed, el, sizeof(el));
	if (fraction >= 0.05 && fraction < 1) {
		char t[32];
		fmt_time(elapsed * (1 - fraction) / fraction, t, sizeof(t));
		snprintf(eta, sizeof(eta), ", ETA %s", t);
	}
	if (estimated_error >= 0)
		snprintf(est, sizeof(est), "  estimated error %.2f %%", 100.0 * estimated_error);
	snprintf(out, len, "%-12s %5.1f %%  %s elapsed%s%s", stage ? stage : "?", 100.0 * fraction,
		 el, eta, est);
}

int lm_cli_wants_help(int argc, char **argv)
{
	for (int i = 0; i < argc; i++)
		if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h"))
			return 1;
	return 0;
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
		return lm_cli_scenes(argc - 2, argv + 2);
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
