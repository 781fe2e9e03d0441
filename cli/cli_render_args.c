/* cli_render_args.c -- the argument step of `lumatrix render`: every
 * option into struct render_cmd (params.h's table for the numeric ones),
 * then everything that can be refused before any work (the scene
 * argument, each output path, the renderer's limits).  A bad argument is
 * exit 2 with a line on stderr naming it; nothing is loaded here.
 */
#include "cli_args.h"
#include "cli_local.h"
#include "cli_render_local.h"
#include "gl.h"
#include "image.h"
#include "params.h"
#include "render.h"
#include "scene.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

/* Whether an output is the error image: its file name is err.exr or
 * ends in .err.exr (or the same in PNG). */
static int is_error_output(const char *path)
{
	const char *base = strrchr(path, '/');
	base = base ? base + 1 : path;
	size_t n = strlen(base);
	return !strcasecmp(base, "err.exr") || !strcasecmp(base, "err.png") ||
	       (n > 8 && (!strcasecmp(base + n - 8, ".err.exr") ||
			  !strcasecmp(base + n - 8, ".err.png")));
}

/* Whether path can be written, before any work: an existing file must be
 * writable and not a folder; a new one is created and removed again (so
 * every reason the system has -- no such folder, no permission, a
 * read-only file system -- is found).  Returns 0, or -1 with err naming
 * the path and the reason. */
static int check_writable(const char *opt, const char *path, char *err, size_t errlen)
{
	struct stat st;
	if (stat(path, &st) == 0) {
		if (S_ISDIR(st.st_mode)) {
			snprintf(err, errlen, "%s %s: is a folder, not a file", opt, path);
			return -1;
		}
		if (access(path, W_OK) != 0) {
			snprintf(err, errlen, "%s %s: cannot write it: %s", opt, path,
				 strerror(errno));
			return -1;
		}
		return 0;
	}
	int fd = open(path, O_WRONLY | O_CREAT | O_EXCL, 0644);
	if (fd < 0) {
		snprintf(err, errlen, "%s %s: cannot write it: %s", opt, path, strerror(errno));
		return -1;
	}
	close(fd);
	unlink(path);
	return 0;
}

/* A scene argument that names nothing is a bad argument (exit 2), found
 * before loading: a path that does not exist or cannot be read, or a name
 * not in the library.  A file that exists but does not load is a failed
 * render (exit 1).  Returns 0, or -1 with err set. */
static int check_scene_arg(const char *name, char *err, size_t errlen)
{
	size_t n = strlen(name);
	int path = strchr(name, '/') || (n > 5 && !strcasecmp(name + n - 5, ".gltf")) ||
		   (n > 4 && !strcasecmp(name + n - 4, ".glb"));
	if (path) {
		struct stat st;
		if (stat(name, &st) != 0 || access(name, R_OK) != 0) {
			snprintf(err, errlen, "%s: %s", name, strerror(errno));
			return -1;
		}
		if (!S_ISREG(st.st_mode)) {
			snprintf(err, errlen, "%s: not a .gltf or .glb file", name);
			return -1;
		}
		return 0;
	}
	for (const char *const *l = lm_scene_library(); l && *l; l++)
		if (!strcmp(*l, name))
			return 0;
	/* lm_scene_open's own message lists the library; it loads nothing for
	 * an unknown name. */
	struct lm_scene *s = lm_scene_open(name, NULL, err, errlen);
	if (!s)
		return -1;
	lm_scene_free(s);
	return 0;
}

/* An option that takes no value, or a choice among words.  Returns 1 if
 * argv[*i] is one of them (0 done, 2 in *status for a bad value), else 0. */
static int render_option_word(struct render_cmd *r, const char *a, const char *val, int *i,
			      int *status)
{
	*status = 0;
	if (!strcmp(a, "--no-default-light")) {
		r->p.no_default_light = 1;
	} else if (!strcmp(a, "--half")) {
		r->c.exr.half = 1;
	} else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
		r->c.quiet = 1;
	} else if (!strcmp(a, "--method") || !strcmp(a, "--visibility") || !strcmp(a, "--gl") ||
		   !strcmp(a, "--compression") || !strcmp(a, "--default-light") ||
		   !strcmp(a, "--camera")) {
		if (!val) {
			fprintf(stderr, "lumatrix: %s needs a value\n", a);
			*status = 2;
			return 1;
		}
		(*i)++;
		int m = 0;
		if (!strcmp(a, "--method") && (m = lm_method_parse(val)) < 0) {
			fprintf(stderr, "lumatrix: --method: unknown method '%s' (reference, mrcs, importance, lightslice, visclust, clustvis, lightcuts, tensor, completion, pathtrace)\n", val);
			*status = 2;
		} else if (!strcmp(a, "--method")) {
			r->p.method = m;
			r->method_given = 1;
		} else if (!strcmp(a, "--visibility") && (m = lm_visibility_parse(val)) < 0) {
			fprintf(stderr, "lumatrix: --visibility: expected auto, shadowmap or raytrace, got '%s'\n", val);
			*status = 2;
		} else if (!strcmp(a, "--visibility")) {
			r->p.visibility = m;
		} else if (!strcmp(a, "--gl") && (r->gl_api = lm_gl_api_parse(val)) < 0) {
			fprintf(stderr, "lumatrix: --gl: expected auto, egl or osmesa, got '%s'\n", val);
			*status = 2;
		} else if (!strcmp(a, "--default-light")) {
			int mode = lm_default_light_parse(val);
			if (mode < 0) {
				fprintf(stderr, "lumatrix: --default-light: expected auto, on or off, got '%s'\n", val);
				*status = 2;
			}
			r->p.no_default_light = mode == LM_DEFAULT_LIGHT_OFF;
			r->p.default_light_on = mode == LM_DEFAULT_LIGHT_ON;
		} else if (!strcmp(a, "--camera")) {
			r->camera = val; /* checked against the scene once it is loaded */
		} else if (!strcmp(a, "--compression")) {
			if (!strcmp(val, "zip"))
				r->c.exr.compression = LM_EXR_ZIP;
			else if (!strcmp(val, "piz"))
				r->c.exr.compression = LM_EXR_PIZ;
			else if (!strcmp(val, "none"))
				r->c.exr.compression = LM_EXR_NONE;
			else {
				fprintf(stderr, "lumatrix: --compression: expected zip, piz or none, got '%s'\n", val);
				*status = 2;
			}
		}
	} else {
		return 0;
	}
	return 1;
}

/* --frames A:B (inclusive), A: (to the last), :B, or A (one frame), into
 * frame_start and frame_end.  Returns 0, or 2 after printing why. */
static int render_frames_option(struct render_cmd *r, const char *val)
{
	const struct lm_param *qa = lm_param_find("frame_start"), *qb = lm_param_find("frame_end");
	const char *colon = strchr(val, ':');
	char a[32] = "", b[32] = "", err[256];
	double va = 0, vb = -1;
	size_t la = colon ? (size_t)(colon - val) : strlen(val);
	if (la >= sizeof(a) || (colon && strlen(colon + 1) >= sizeof(b)) || (!colon && !la) ||
	    (colon && !la && !colon[1])) {
		fprintf(stderr, "lumatrix: --frames: expected A:B, A:, :B or A (frame numbers), got '%s'\n",
			val);
		return 2;
	}
	memcpy(a, val, la);
	if (colon)
		snprintf(b, sizeof(b), "%s", colon + 1);
	else
		memcpy(b, a, sizeof(b));
	if ((a[0] && lm_param_parse(qa, a, "--frames", &va, err, sizeof(err))) ||
	    (b[0] && lm_param_parse(qb, b, "--frames", &vb, err, sizeof(err)))) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 2;
	}
	if (vb >= 0 && vb < va) {
		fprintf(stderr, "lumatrix: --frames %s: the last frame is before the first\n", val);
		return 2;
	}
	lm_param_set(&r->p, qa, va);
	lm_param_set(&r->p, qb, vb);
	r->c.frames_given = 1;
	return 0;
}

/* argv[*i] and, if it takes one, its value (then *i moves past it).
 * Returns 0, or 2 after printing why. */
int lm_cli_render_option(struct render_cmd *r, int argc, char **argv, int *i)
{
	const char *a = argv[*i];
	const char *val = *i + 1 < argc ? argv[*i + 1] : NULL;
	const struct lm_param *q = NULL;
	char err[1024] = "";
	int status;
	long v;
	double d;

	if (render_option_word(r, a, val, i, &status))
		return status;
	int takes_value = !strcmp(a, "-o") || !strcmp(a, "--output") ||
			  !strcmp(a, "--progress-every") || !strcmp(a, "--stats") ||
			  !strcmp(a, "--frames") ||
			  (q = lm_param_find_option(a)) != NULL;
	if (takes_value && !val) {
		fprintf(stderr, "lumatrix: %s needs a value\n", a);
		return 2;
	}
	if (takes_value)
		(*i)++;
	if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
		if (r->c.noutputs == RENDER_MAX_OUTPUTS) {
			fprintf(stderr, "lumatrix: at most %d outputs\n", RENDER_MAX_OUTPUTS);
			return 2;
		}
		const char *dot = strrchr(val, '.');
		if (!dot || (strcasecmp(dot, ".exr") && strcasecmp(dot, ".png"))) {
			fprintf(stderr, "lumatrix: -o %s: the output must end in .exr or .png\n", val);
			return 2;
		}
		r->c.is_error[r->c.noutputs] = is_error_output(val);
		int num = lm_cli_frame_pattern(val, err, sizeof(err));
		if (num < 0) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return 2;
		}
		r->c.numbered |= num;
		r->c.outputs[r->c.noutputs++] = val;
	} else if (!strcmp(a, "--frames")) {
		return render_frames_option(r, val);
	} else if (!strcmp(a, "--progress-every")) {
		if (lm_cli_parse_long("lumatrix", a, val, 1, 1000000, &v))
			return 2;
		r->c.progress_every = v;
	} else if (!strcmp(a, "--stats")) {
		r->stats_path = val;
	} else if (takes_value) {
		if (lm_param_parse(q, val, a, &d, err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return 2;
		}
		if (!strcmp(q->name, "exposure"))
			r->c.exposure = (float)d;
		else
			lm_param_set(&r->p, q, d);
		r->target_given |= !strcmp(q->name, "target_error");
	} else if (a[0] == '-' && a[1]) {
		fprintf(stderr, "lumatrix: unknown option '%s' (lumatrix --help)\n", a);
		return 2;
	} else if (!r->scene_name) {
		r->scene_name = a;
	} else {
		fprintf(stderr, "lumatrix: unexpected argument '%s' (one scene per render)\n", a);
		return 2;
	}
	return 0;
}

/* Everything that can be refused before any work.  Returns 0, or 2 after
 * printing why. */
int lm_cli_render_check(struct render_cmd *r)
{
	char err[1024] = "";
	if (!r->scene_name) {
		fprintf(stderr, "lumatrix: render needs a scene (a built-in name or a .glb/.gltf file)\n");
		return 2;
	}
	if (!r->c.noutputs) {
		fprintf(stderr, "lumatrix: render needs at least one -o OUT.exr|OUT.png\n");
		return 2;
	}
	/* The one resolve (render_params.h), before any loading: the defaults
	 * and the renderer's own limits (pixels, reduced-matrix size); the
	 * scene's dmin is bound when the scene is there. */
	const struct lm_render_params *check = &r->p;
	if (lm_render_params_resolve(&r->p, NULL, err, sizeof(err)) != 0 ||
	    check_scene_arg(r->scene_name, err, sizeof(err))) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 2;
	}
	int passes = check->method == LM_METHOD_MRCS || check->method == LM_METHOD_IMPORTANCE ||
		     check->method == LM_METHOD_LIGHTSLICE;
	for (int i = 0; i < r->c.noutputs; i++)
		if (r->c.is_error[i] && (!passes || check->passes < 2)) {
			fprintf(stderr, "lumatrix: -o %s: the error image needs 2 passes or more of "
					"mrcs, importance or lightslice (--passes, --time-limit or "
					"--target-error)\n", r->c.outputs[i]);
			return 2;
		}
	for (int i = 0; i < r->c.noutputs; i++) {
		char first[4096];
		const char *o = r->c.outputs[i];
		if (lm_cli_frame_pattern(o, NULL, 0) == 1) { /* checked as its first frame's name */
			if (lm_cli_frame_path(o, r->p.frame_start, first, sizeof(first))) {
				fprintf(stderr, "lumatrix: -o %s: too long\n", o);
				return 2;
			}
			o = first;
		}
		if (check_writable("-o", o, err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return 2;
		}
	}
	if (r->stats_path && check_writable("--stats", r->stats_path, err, sizeof(err))) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 2;
	}
	return 0;
}
