/* cli.c -- `lumatrix`, the command-line renderer.
 *
 *   lumatrix render SCENE [options] -o OUT.exr|OUT.png [-o ...] [--stats F]
 *   lumatrix compare A.exr B.exr
 *   lumatrix scenes
 *
 * SCENE is a built-in name (lumatrix scenes) or a .gltf/.glb path.  Bad
 * arguments print one line naming the problem and exit 2, before any work:
 * options out of range, a scene that names nothing, an output that cannot
 * be written.  A failed render exits 1.  Progress goes to stderr.
 */
#include "bvh.h"
#include "gl.h"
#include "image.h"
#include "oracle.h"
#include "params.h"
#include "render.h"
#include "render_json.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#define MAX_OUTPUTS 16

/* The numeric options come from params.h's table, with their ranges and
 * defaults, so --help says what the parser accepts. */
static void usage(FILE *f)
{
	size_t n;
	const struct lm_param *q = lm_params(&n);
	fprintf(f,
		"usage: lumatrix render SCENE [options] -o OUT.exr|OUT.png [-o ...]\n"
		"       lumatrix compare A.exr REFERENCE.exr\n"
		"       lumatrix scenes\n"
		"render options:\n"
		"  --method reference|mrcs|importance|lightslice|visclust|clustvis|lightcuts  (default reference)\n"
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
		"  --no-default-light  fail on a scene with no light (default: light it with a sky\n"
		"                      and a sun over the camera's shoulder)\n"
		"  --stats FILE        write timings and parameters as JSON\n"
		"  --quiet, -q         no progress on stderr\n");
}

static int parse_long(const char *opt, const char *s, long lo, long hi, long *out)
{
	char *end;
	errno = 0;
	long v = strtol(s, &end, 10);
	if (errno || end == s || *end || v < lo || v > hi) {
		fprintf(stderr, "lumatrix: %s: expected an integer in %ld..%ld, got '%s'\n", opt,
			lo, hi, s);
		return -1;
	}
	*out = v;
	return 0;
}

struct cli {
	const char *outputs[MAX_OUTPUTS];
	int noutputs;
	float exposure;
	struct lm_exr_options exr;
	long progress_every;
	int quiet, isatty;
	double last_print;
	long updates;
	int write_failed;
};

static int write_outputs(struct cli *c, const struct lm_image *img)
{
	char err[512];
	for (int i = 0; i < c->noutputs; i++) {
		if (lm_image_write(img, c->outputs[i], c->exposure, &c->exr, err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return -1;
		}
	}
	return 0;
}

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct cli *c = ud;
	double now = lm_now();
	if (p->image) {
		c->updates++;
		if (c->progress_every > 0 && c->updates % c->progress_every == 0 &&
		    write_outputs(c, p->image) != 0)
			c->write_failed = 1;
	}
	if (!c->quiet && (now - c->last_print > (c->isatty ? 0.2 : 2.0) || p->fraction >= 1.0)) {
		c->last_print = now;
		fprintf(stderr, c->isatty ? "\r%-10s %5.1f%%" : "%-10s %5.1f%%\n", p->stage,
			100.0 * p->fraction);
		fflush(stderr);
	}
	return c->write_failed;
}

static json_t *stats_json(const char *scene_name, const struct lm_scene *s,
			  const struct lm_render_params *p, const struct lm_render_stats *st,
			  const struct lm_gl *gl, double t_load, double t_bvh, double t_encode)
{
	json_t *params = lm_render_params_json(p);
	json_t *times = json_pack(
		"{s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f}", "load", t_load, "bvh", t_bvh,
		"vpls", st->t_vpls, "gbuffer", st->t_gbuffer, "oracle_setup", st->t_oracle, "rows",
		st->t_rows, "clustering", st->t_clustering, "columns", st->t_columns, "encode",
		t_encode);
	json_object_set_new(times, "render_total", json_real(st->t_total));
	if (p->time_limit > 0)
		json_object_set_new(times, "time_limit_overshoot", json_real(st->time_overshoot));
	json_t *glj = gl ? json_pack("{s:s, s:s, s:s}", "platform", lm_gl_platform(gl),
				     "renderer", lm_gl_renderer(gl), "version", lm_gl_version(gl))
			 : json_null();
	return json_pack("{s:s, s:I, s:I, s:s, s:o, s:s, s:f, s:o, s:o, s:{s:I, s:I, s:I, s:I, "
			 "s:I, s:f, s:I, s:I, s:I}}",
			 "scene", scene_name, "triangles", (json_int_t)s->ntris, "vpls",
			 (json_int_t)st->nvpls, "method", lm_method_name(p->method), "parameters",
			 params, "visibility", lm_visibility_name(p->visibility), "dmin",
			 (double)st->dmin, "gl", glj, "seconds", times, "counts", "rows",
			 (json_int_t)st->rows, "columns", (json_int_t)st->columns, "clusters",
			 (json_int_t)st->clusters, "passes", (json_int_t)st->passes,
			 "shadow_maps", (json_int_t)st->shadow_maps, "cluster_cost",
			 st->cluster_cost, "progress_updates", (json_int_t)st->progress_updates,
			 "gather_points", (json_int_t)st->gather_points, "edge_pixels",
			 (json_int_t)st->edge_pixels);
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

static int cmd_render(int argc, char **argv)
{
	struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .seed = 1,
				      .visibility = LM_VIS_AUTO };
	struct cli c = { .exposure = NAN, .isatty = isatty(2) };
	const char *scene_name = NULL, *stats_path = NULL;
	int gl_api = LM_GL_AUTO;
	const struct lm_param *q;
	char err[1024] = "";
	long v;
	double d;

	for (int i = 0; i < argc; i++) {
		const char *a = argv[i];
		const char *val = i + 1 < argc ? argv[i + 1] : NULL;
#define NEED_VALUE                                                                   \
	if (!val) {                                                                  \
		fprintf(stderr, "lumatrix: %s needs a value\n", a);                  \
		return 2;                                                            \
	}                                                                            \
	i++;
		if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
			NEED_VALUE
			if (c.noutputs == MAX_OUTPUTS) {
				fprintf(stderr, "lumatrix: at most %d outputs\n", MAX_OUTPUTS);
				return 2;
			}
			const char *dot = strrchr(val, '.');
			if (!dot || (strcasecmp(dot, ".exr") && strcasecmp(dot, ".png"))) {
				fprintf(stderr, "lumatrix: -o %s: the output must end in .exr or .png\n",
					val);
				return 2;
			}
			c.outputs[c.noutputs++] = val;
		} else if ((q = lm_param_find_option(a)) != NULL) {
			NEED_VALUE
			if (lm_param_parse(q, val, a, &d, err, sizeof(err))) {
				fprintf(stderr, "lumatrix: %s\n", err);
				return 2;
			}
			if (!strcmp(q->name, "exposure"))
				c.exposure = (float)d;
			else
				lm_param_set(&p, q, d);
		} else if (!strcmp(a, "--method")) {
			NEED_VALUE
			int m = lm_method_parse(val);
			if (m < 0) {
				fprintf(stderr, "lumatrix: --method: unknown method '%s' (reference, mrcs, importance, lightslice, visclust, clustvis, lightcuts)\n", val);
				return 2;
			}
			p.method = m;
		} else if (!strcmp(a, "--visibility")) {
			NEED_VALUE
			int vis = lm_visibility_parse(val);
			if (vis < 0) {
				fprintf(stderr, "lumatrix: --visibility: expected auto, shadowmap or raytrace, got '%s'\n", val);
				return 2;
			}
			p.visibility = vis;
		} else if (!strcmp(a, "--gl")) {
			NEED_VALUE
			gl_api = lm_gl_api_parse(val);
			if (gl_api < 0) {
				fprintf(stderr, "lumatrix: --gl: expected auto, egl or osmesa, got '%s'\n", val);
				return 2;
			}
		} else if (!strcmp(a, "--no-default-light")) {
			p.no_default_light = 1;
		} else if (!strcmp(a, "--half")) {
			c.exr.half = 1;
		} else if (!strcmp(a, "--compression")) {
			NEED_VALUE
			if (!strcmp(val, "zip"))
				c.exr.compression = LM_EXR_ZIP;
			else if (!strcmp(val, "piz"))
				c.exr.compression = LM_EXR_PIZ;
			else if (!strcmp(val, "none"))
				c.exr.compression = LM_EXR_NONE;
			else {
				fprintf(stderr, "lumatrix: --compression: expected zip, piz or none, got '%s'\n", val);
				return 2;
			}
		} else if (!strcmp(a, "--progress-every")) {
			NEED_VALUE
			if (parse_long(a, val, 1, 1000000, &v))
				return 2;
			c.progress_every = v;
		} else if (!strcmp(a, "--stats")) {
			NEED_VALUE
			stats_path = val;
		} else if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
			c.quiet = 1;
		} else if (a[0] == '-' && a[1]) {
			fprintf(stderr, "lumatrix: unknown option '%s' (lumatrix --help)\n", a);
			return 2;
		} else if (!scene_name) {
			scene_name = a;
		} else {
			fprintf(stderr, "lumatrix: unexpected argument '%s' (one scene per render)\n", a);
			return 2;
		}
#undef NEED_VALUE
	}
	if (!scene_name) {
		fprintf(stderr, "lumatrix: render needs a scene (a built-in name or a .glb/.gltf file)\n");
		return 2;
	}
	if (!c.noutputs) {
		fprintf(stderr, "lumatrix: render needs at least one -o OUT.exr|OUT.png\n");
		return 2;
	}

	/* The renderer's own limits (pixels, reduced-matrix size), before any
	 * loading: a copy, since defaults that depend on the scene come later. */
	struct lm_render_params check = p;
	if (lm_render_params_resolve(&check, NULL, err, sizeof(err)) != 0) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 2;
	}
	if (check_scene_arg(scene_name, err, sizeof(err))) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 2;
	}
	for (int i = 0; i < c.noutputs; i++)
		if (check_writable("-o", c.outputs[i], err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return 2;
		}
	if (stats_path && check_writable("--stats", stats_path, err, sizeof(err))) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 2;
	}

	int rc = 1;
	struct lm_scene *s = NULL;
	struct lm_bvh *bvh = NULL;
	struct lm_gl *gl = NULL;
	struct lm_image *img = NULL;
	struct lm_render_stats st;
	double t = lm_now();
	p.t_origin = t; /* --time-limit counts from here: loading is part of the wait */
	s = lm_scene_open(scene_name, NULL, err, sizeof(err));
	if (!s) {
		fprintf(stderr, "lumatrix: %s\n", err);
		goto out;
	}
	double t_load = lm_now() - t;
	t = lm_now();
	bvh = lm_bvh_create(s, err, sizeof(err));
	if (!bvh) {
		fprintf(stderr, "lumatrix: %s\n", err);
		goto out;
	}
	double t_bvh = lm_now() - t;
	char vis_why[160] = "";
	if (p.method == LM_METHOD_LIGHTCUTS && p.visibility != LM_VIS_RAYTRACE) {
		p.visibility = LM_VIS_RAYTRACE; /* as lm_render does */
		snprintf(vis_why, sizeof(vis_why),
			 "lightcuts traces one occlusion ray per cut node (Embree)");
		if (!c.quiet)
			fprintf(stderr, "lumatrix: visibility: %s\n", vis_why);
	}
	if (p.visibility != LM_VIS_RAYTRACE) {
		gl = lm_gl_create(gl_api, err, sizeof(err));
		if (!gl && p.visibility == LM_VIS_SHADOWMAP) {
			fprintf(stderr, "lumatrix: %s\n", err);
			goto out;
		}
		if (gl && !c.quiet)
			fprintf(stderr, "lumatrix: GL %s: %s, %s\n", lm_gl_platform(gl),
				lm_gl_renderer(gl), lm_gl_version(gl));
		if (p.visibility == LM_VIS_AUTO) {
			p.visibility = lm_visibility_choose(gl ? lm_gl_renderer(gl) : NULL, vis_why,
							    sizeof(vis_why));
			if (!c.quiet)
				fprintf(stderr, "lumatrix: visibility auto: %s\n", vis_why);
		}
		p.gl = p.visibility == LM_VIS_SHADOWMAP ? gl : NULL;
	}
	if (isnan(c.exposure))
		c.exposure = s->exposure;
	if (!c.quiet)
		fprintf(stderr, "lumatrix: %s: %zu triangles, %zu lights%s%s, %zu emissive triangles\n",
			scene_name, s->ntris, s->nlights + !!s->sky.has_sun + !!s->sky.has_sky,
			s->sky.has_sun ? " (sun" : s->sky.has_sky ? " (sky" : "",
			s->sky.has_sun && s->sky.has_sky ? " and sky)" : s->sky.has_sun || s->sky.has_sky ? ")" : "",
			s->nemissive);
	if (!lm_scene_has_light(s, NULL)) {
		if (p.no_default_light) {
			fprintf(stderr, "lumatrix: %s\n", LM_NO_LIGHT_MESSAGE);
			goto out;
		}
		fprintf(stderr, "lumatrix: the scene has no light: lit by a default sky and a sun over "
				"the camera's shoulder (--no-default-light to refuse instead)\n");
	}
	int r = lm_render(s, bvh, &p, &img, &st, on_progress, &c, err, sizeof(err));
	if (!c.quiet && c.isatty)
		fputc('\n', stderr);
	if (r) {
		fprintf(stderr, "lumatrix: render failed: %s\n",
			r == -ECANCELED ? "cancelled (an output could not be written)" : err);
		goto out;
	}
	t = lm_now();
	if (write_outputs(&c, img))
		goto out;
	double t_encode = lm_now() - t;
	lm_render_params_resolve(&p, s, NULL, 0);
	if (!c.quiet)
		fprintf(stderr, "lumatrix: %s %dx%d, spp %d (%zu gather points), %zu VPLs, %s: %.3f s (vpls %.3f, gbuffer %.3f, rows %.3f, clustering %.3f, columns %.3f)\n",
			lm_method_name(p.method), p.width, p.height, p.spp, st.gather_points, st.nvpls,
			lm_visibility_name(p.visibility), st.t_total, st.t_vpls, st.t_gbuffer,
			st.t_rows, st.t_clustering, st.t_columns);
	if (!c.quiet && p.method == LM_METHOD_LIGHTCUTS)
		fprintf(stderr, "lumatrix: lightcuts: cut size mean %.1f, max %zu; %.1f rays per pixel\n",
			st.cut_mean, st.cut_max, st.rays_per_pixel);
	if (!c.quiet && p.time_limit > 0)
		fprintf(stderr, "lumatrix: time limit %.3g s: %zu passes, ended %.3f s %s it\n",
			p.time_limit, st.passes, fabs(st.time_overshoot),
			st.time_overshoot > 0 ? "after" : "before");
	if (stats_path) {
		json_t *j = stats_json(scene_name, s, &p, &st, gl, t_load, t_bvh, t_encode);
		json_object_set_new(j, "default_light", json_boolean(st.default_light));
		if (p.method == LM_METHOD_LIGHTCUTS)
			json_object_set_new(j, "lightcuts",
					    json_pack("{s:f, s:I, s:f}", "cut_mean", st.cut_mean,
						      "cut_max", (json_int_t)st.cut_max,
						      "rays_per_pixel", st.rays_per_pixel));
		if (vis_why[0])
			json_object_set_new(j, "visibility_why", json_string(vis_why));
		if (!j || json_dump_file(j, stats_path, JSON_INDENT(2)) != 0) {
			fprintf(stderr, "lumatrix: cannot write stats to %s\n", stats_path);
			json_decref(j);
			goto out;
		}
		json_decref(j);
	}
	rc = 0;
out:
	lm_image_free(img);
	lm_gl_destroy(gl);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
	return rc;
}

static int cmd_compare(int argc, char **argv)
{
	char err[512];
	if (argc != 2) {
		fprintf(stderr, "lumatrix: compare needs two EXR files: IMAGE REFERENCE\n");
		return 2;
	}
	struct lm_image *a = lm_image_read_exr(argv[0], err, sizeof(err));
	if (!a) {
		fprintf(stderr, "lumatrix: compare: %s\n", err);
		return 1;
	}
	struct lm_image *b = lm_image_read_exr(argv[1], err, sizeof(err));
	if (!b) {
		fprintf(stderr, "lumatrix: compare: %s\n", err);
		lm_image_free(a);
		return 1;
	}
	double e = lm_image_rel_rms(a, b);
	int rc = 0;
	if (e < 0) {
		fprintf(stderr, "lumatrix: compare: sizes differ (%dx%d vs %dx%d)\n", a->width,
			a->height, b->width, b->height);
		rc = 1;
	} else {
		printf("%.6f\n", e);
	}
	lm_image_free(a);
	lm_image_free(b);
	return rc;
}

/* "416 point lights", "sun + sky", "2 emissive triangles", ... joined by
 * ", " into buf: what lights a scene. */
static void describe_lights(const struct lm_scene *s, char *buf, size_t len)
{
	static const char *const kind[3] = { "point", "spot", "directional" };
	size_t n[3] = { 0, 0, 0 }, used = 0;
	buf[0] = 0;
	for (size_t i = 0; i < s->nlights; i++)
		if ((unsigned)s->lights[i].type < 3)
			n[s->lights[i].type]++;
#define ADD(...) (used += (size_t)snprintf(buf + used, used < len ? len - used : 0, __VA_ARGS__))
	for (int k = 0; k < 3; k++)
		if (n[k])
			ADD("%s%zu %s light%s", used ? ", " : "", n[k], kind[k], n[k] > 1 ? "s" : "");
	if (s->nemissive)
		ADD("%s%zu emissive triangle%s", used ? ", " : "", s->nemissive,
		    s->nemissive > 1 ? "s" : "");
	if (s->sky.has_sun)
		ADD("%ssun", used ? ", " : "");
	if (s->sky.has_sky)
		ADD("%ssky", used ? ", " : "");
	if (!used)
		ADD("no light");
#undef ADD
}

/* The library with each scene's triangles and lights (each is loaded:
 * a second or two for the whole library). */
static int cmd_scenes(void)
{
	char err[512], lights[256];
	int rc = 0;
	printf("%-14s %10s  %s\n", "scene", "triangles", "lights");
	for (const char *const *n = lm_scene_library(); n && *n; n++) {
		struct lm_scene *s = lm_scene_open(*n, NULL, err, sizeof(err));
		if (!s) {
			fprintf(stderr, "lumatrix: %s\n", err);
			rc = 1;
			continue;
		}
		describe_lights(s, lights, sizeof(lights));
		printf("%-14s %10zu  %s\n", *n, s->ntris, lights);
		lm_scene_free(s);
	}
	return rc;
}

int main(int argc, char **argv)
{
	if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
		usage(argc < 2 ? stderr : stdout);
		return argc < 2 ? 2 : 0;
	}
	if (!strcmp(argv[1], "render"))
		return cmd_render(argc - 2, argv + 2);
	if (!strcmp(argv[1], "compare"))
		return cmd_compare(argc - 2, argv + 2);
	if (!strcmp(argv[1], "scenes"))
		return cmd_scenes();
	fprintf(stderr, "lumatrix: unknown command '%s' (render, compare, scenes)\n", argv[1]);
	return 2;
}
