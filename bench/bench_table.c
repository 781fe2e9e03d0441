/* bench_table.c -- the course notes' results table: every built-in scene
 * rendered with every method, against a cached reference, with an
 * equal-time importance-sampling baseline.
 *
 *   bench_table [--quick] [--out DIR] [--cache DIR] [--scenes a,b,c]
 *               [--methods m1,m2] [--visibility shadowmap|raytrace]
 *               [--max-reference-seconds S] [--width W --height H]
 *               [--vpls N] [--cube-size N] [--seed S] [--scene-dir DIR]
 *               [--method-seeds K]
 *
 * DESIGN
 * One process, one thread (lm_render fans out on its own workers), one GL
 * context made here and used only here.  Per scene: the scene, its BVH and
 * one VPL set (passed to every render in params.vpl_set, so all methods
 * and the reference see the same lights); then the reference, then each
 * method configuration, each followed by importance sampling at equal time.
 *
 * Reference: the sum of all columns with the same oracle (DESIGN.md 2),
 * cached as an EXR plus a JSON sidecar (its timings) under the cache
 * folder; the file name is the key: scene, scene file content hash
 * (64-bit FNV-1a) and size, VPLs, seed, size, oracle (and cube size for
 * shadow maps).  Before a
 * reference is rendered in full its time is estimated from its first 1 %
 * of columns (the progress callback); over --max-reference-seconds it is
 * cancelled and the scene's rows say "no reference".
 *
 * Equal time: importance sampling runs with an unbounded pass count and
 * time_limit = the method's render time (a time limit counts from
 * lm_render's start, so its own G-buffer and oracle set-up spend it too),
 * in passes of about 1/20 of the budget after the setup both share (VPLs,
 * G-buffer, oracle; columns per pass from the reference's time per
 * column), so its total time matches the method's; the table prints the
 * ratio importance error / method error.
 *
 * Method seeds: MRCS's single errors are heavy-tailed, so one render
 * (the method seeded with --seed, like the VPLs) can flatter or wrong it.
 * With --method-seeds K > 1 each configuration is rendered again with
 * method seeds seed+1 .. seed+K-1 (same VPL set, same reference) and the
 * row also reports the median, mean and maximum error over the K; the
 * images, time, speedup and equal-time ratio stay those of the first.
 * Each seed also gets its own equal-time importance render (seeded alike,
 * at that seed's time), and the row reports the ratio of the medians,
 * median importance error / median method error: importance's single
 * errors are heavy-tailed too (grandcentral 640x480: 1.49 to 1.80).
 *
 * Quick mode (minutes): 160x120, 5000 VPLs, raytrace visibility unless
 * --visibility says otherwise (llvmpipe's cube maps cost 28x the rays on
 * the 730k-triangle temple), the smaller budgets of quick_configs, and a
 * scene whose reference is skipped runs no methods.
 *
 * Outputs under --out (default build/bench-out): per scene and method
 * EXR + PNG, a side-by-side PNG (reference | method | |difference| x 5,
 * tone mapped with the scene's exposure), and bench_table.json with every
 * figure.  The table goes to stdout, progress to stderr.  Exit status: 0,
 * 1 when a scene or a render failed (the others still run), 2 for bad
 * arguments.
 */
#include "bvh.h"
#include "cli_args.h"
#include "gl.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <dirent.h>
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#ifndef LM_SCENE_DIR
#define LM_SCENE_DIR "scenes"
#endif

#define MAX_SCENES 32
#define MAX_CONFIGS 16
#define MAX_ROWS (MAX_SCENES * (MAX_CONFIGS + 1))
#define SIDE_GAP 4           /* white pixels between the side-by-side panels */
#define DIFF_SCALE 5.0f      /* |method - reference| x 5 in the third panel */
#define ESTIMATE_FRACTION 0.01 /* of the reference's columns, timed for the estimate */
#define EQUAL_TIME_PASSES 20 /* importance passes the equal-time budget is cut into */
#define PATH_LEN 4096
#define BASE_LEN (PATH_LEN - 256) /* folders and keys, leaving room for file names */

/* One method at one budget; zero fields take lm_render's defaults. */
struct config {
	enum lm_method method;
	int rows, columns, slices, neighbours, shadowmaps, clusters;
	float cut_error;             /* lightcuts (0: its default, 2 %) */
	int max_cut;
};

/* The settings: 640x480, 100k VPLs, MRCS 300+900 and 100+300,
 * the other methods at comparable budgets (about 900 shadow maps). */
static const struct config full_configs[] = {
	{ LM_METHOD_MRCS, .rows = 300, .columns = 900 },
	{ LM_METHOD_MRCS, .rows = 100, .columns = 300 },
	{ LM_METHOD_IMPORTANCE, .columns = 900 },
	{ LM_METHOD_LIGHTSLICE, .slices = 300, .columns = 100, .neighbours = 8 },
	{ LM_METHOD_VISCLUST, .rows = 300, .shadowmaps = 900 },
	{ LM_METHOD_CLUSTVIS, .clusters = 300 },
	{ LM_METHOD_LIGHTCUTS, .cut_error = 0.02f, .max_cut = 1000 },
};

static const struct config quick_configs[] = {
	{ LM_METHOD_MRCS, .rows = 300, .columns = 900 },
	{ LM_METHOD_MRCS, .rows = 100, .columns = 300 },
	{ LM_METHOD_IMPORTANCE, .columns = 300 },
	{ LM_METHOD_LIGHTSLICE, .slices = 100, .columns = 50, .neighbours = 8 },
	{ LM_METHOD_VISCLUST, .rows = 100, .shadowmaps = 300 },
	{ LM_METHOD_CLUSTVIS, .clusters = 100 },
	{ LM_METHOD_LIGHTCUTS, .cut_error = 0.02f, .max_cut = 1000 },
};

struct settings {
	int quick;
	int width, height, cube_size;
	size_t vpls;
	uint64_t seed;
	enum lm_visibility vis;
	double max_ref_s;            /* < 0: no limit */
	int method_seeds;            /* renders per configuration (>= 1) */
	const char *out, *cache, *scene_dir;
	const char *scene_list;      /* comma-separated, or NULL: the library */
	unsigned method_mask;        /* bit per enum lm_method; 0: all */
};

/* The reference of one scene: the cached or rendered image and its times. */
struct reference {
	struct lm_image *img;        /* NULL: no reference */
	double seconds, t_columns, estimate;
	size_t shadow_maps, columns;
	int cached;
	char path[PATH_LEN];
	char why[256];               /* when img is NULL */
};

/* One line of the table. */
struct row {
	char scene[128];
	size_t triangles, vpls;
	int width, height;
	struct config cfg;
	int is_reference, has_error, has_equal_time;
	char note[256];
	struct lm_render_stats st;
	double error, speedup;
	double imp_error, imp_seconds, ratio;
	size_t imp_columns, imp_passes;
	int nseeds;                  /* errors over method seeds, > 1 with --method-seeds */
	double err_median, err_mean, err_max;
	double *seed_errors;         /* nseeds, owned */
	int nimp;                    /* equal-time importance errors, one per method seed */
	double *imp_errors;          /* nimp, owned */
	double imp_median, ratio_median; /* median importance error / median method error */
	uint64_t seed0;              /* the first method seed */
};

/* Everything a run owns, released at the end of main. */
struct bench {
	struct settings set;
	struct lm_gl *gl;
	struct row rows[MAX_ROWS];
	int nrows;
	json_t *json_scenes;
	int failures;
};

/* Progress of the reference render: the 1 % estimate and a line now and
 * then on stderr. */
struct ref_progress {
	const char *scene;
	double t0, t_first, f_first, last_print, limit, estimate;
	int estimated;
};

/* ---- arguments ---- */

static void usage(FILE *f)
{
	fprintf(f,
		"usage: bench_table [--quick] [--out DIR] [--cache DIR] [--scenes a,b,c]\n"
		"                   [--methods m1,m2] [--visibility shadowmap|raytrace]\n"
		"                   [--max-reference-seconds S] [--width W --height H] [--vpls N]\n"
		"                   [--cube-size N] [--seed S] [--scene-dir DIR]\n"
		"                   [--method-seeds K]\n"
		"Full mode: 640x480, 100000 VPLs, shadowmap, cube 512, no reference limit;\n"
		"--quick: 160x120, 5000 VPLs, raytrace, cube 256, references estimated over\n"
		"120 s skipped (with their scene).  Methods: mrcs, importance, lightslice,\n"
		"visclust, clustvis, lightcuts (the reference always runs).\n");
}

static int parse_number(const char *opt, const char *s, double lo, double hi, double *out)
{
	return lm_cli_parse_number("bench_table", opt, s, lo, hi, out);
}

static int parse_methods(const char *list, unsigned *mask)
{
	char buf[256];
	snprintf(buf, sizeof(buf), "%s", list);
	*mask = 0;
	for (char *save = NULL, *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
		int m = lm_method_parse(t);
		if (m < 0) {
			fprintf(stderr, "bench_table: --methods: unknown method '%s'\n", t);
			return -1;
		}
		*mask |= 1u << m;
	}
	return 0;
}

/* Fills *s from argv.  Returns 0, or 2 (bad arguments, message printed). */
static int parse_args(int argc, char **argv, struct settings *s)
{
	double v;
	int w = 0, h = 0, cube = 0;
	int vis = -1;
	double vpls = 0, max_ref = NAN;
	*s = (struct settings){ .seed = 1, .out = "build/bench-out", .method_seeds = 1 };
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "--quick")) {
			s->quick = 1;
			continue;
		}
		if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
			usage(stdout);
			exit(0);
		}
		if (!val) {
			fprintf(stderr, "bench_table: %s: %s\n", a,
				a[0] == '-' ? "unknown option or missing value" : "unexpected argument");
			usage(stderr);
			return 2;
		}
		i++;
		if (!strcmp(a, "--out")) {
			s->out = val;
		} else if (!strcmp(a, "--cache")) {
			s->cache = val;
		} else if (!strcmp(a, "--scene-dir")) {
			s->scene_dir = val;
		} else if (!strcmp(a, "--scenes")) {
			s->scene_list = val;
		} else if (!strcmp(a, "--methods")) {
			if (parse_methods(val, &s->method_mask))
				return 2;
		} else if (!strcmp(a, "--visibility")) {
			vis = lm_visibility_parse(val);
			if (vis < 0) {
				fprintf(stderr, "bench_table: --visibility: expected shadowmap or raytrace, got '%s'\n", val);
				return 2;
			}
		} else if (!strcmp(a, "--max-reference-seconds")) {
			if (parse_number(a, val, 0, 1e9, &max_ref))
				return 2;
		} else if (!strcmp(a, "--width") || !strcmp(a, "--height") ||
			   !strcmp(a, "--cube-size")) {
			if (parse_number(a, val, 16, 16384, &v))
				return 2;
			*(a[2] == 'w' ? &w : a[2] == 'h' ? &h : &cube) = (int)v;
		} else if (!strcmp(a, "--vpls")) {
			if (parse_number(a, val, 1, 10000000, &vpls))
				return 2;
		} else if (!strcmp(a, "--method-seeds")) {
			if (parse_number(a, val, 1, 1000, &v))
				return 2;
			s->method_seeds = (int)v;
		} else if (!strcmp(a, "--seed")) {
			if (parse_number(a, val, 0, 2147483647.0, &v))
				return 2;
			s->seed = (uint64_t)v;
		} else {
			fprintf(stderr, "bench_table: unknown option '%s'\n", a);
			usage(stderr);
			return 2;
		}
	}
	s->width = w ? w : s->quick ? 160 : 640;
	s->height = h ? h : s->quick ? 120 : 480;
	s->cube_size = cube ? cube : s->quick ? 256 : 512;
	s->vpls = vpls > 0 ? (size_t)vpls : s->quick ? 5000 : 100000;
	s->max_ref_s = !isnan(max_ref) ? max_ref : s->quick ? 120 : -1;
	/* Quick: rays, several times faster than llvmpipe's shadow maps on
	 * large scenes (28x on the 730k-triangle temple). */
	s->vis = vis >= 0 ? vis : s->quick ? LM_VIS_RAYTRACE : LM_VIS_SHADOWMAP;
	if (!s->scene_dir)
		s->scene_dir = LM_SCENE_DIR;
	return 0;
}

/* ---- small helpers ---- */

/* mkdir -p.  Returns 0 or -errno. */
static int make_dirs(const char *path)
{
	char buf[PATH_LEN];
	snprintf(buf, sizeof(buf), "%s", path);
	for (char *p = buf + 1; *p; p++) {
		if (*p != '/')
			continue;
		*p = 0;
		if (mkdir(buf, 0777) && errno != EEXIST)
			return -errno;
		*p = '/';
	}
	if (mkdir(buf, 0777) && errno != EEXIST)
		return -errno;
	return 0;
}

static void cpu_model(char *out, size_t len)
{
	char line[512];
	FILE *f = fopen("/proc/cpuinfo", "r");
	snprintf(out, len, "unknown");
	while (f && fgets(line, sizeof(line), f)) {
		char *colon = strchr(line, ':');
		if (strncmp(line, "model name", 10) || !colon)
			continue;
		colon += 1 + (colon[1] == ' ');
		colon[strcspn(colon, "\n")] = 0;
		snprintf(out, len, "%s", colon);
		break;
	}
	if (f)
		fclose(f);
}

/* A budget for the table: "900", "100/slice", ... */
static void config_budget(const struct config *c, char *out, size_t len)
{
	switch (c->method) {
	case LM_METHOD_MRCS:
	case LM_METHOD_IMPORTANCE:
		snprintf(out, len, "%d", c->columns);
		break;
	case LM_METHOD_LIGHTSLICE:
		snprintf(out, len, "%d/slice", c->columns);
		break;
	case LM_METHOD_VISCLUST:
		snprintf(out, len, "%d maps", c->shadowmaps);
		break;
	case LM_METHOD_CLUSTVIS:
		snprintf(out, len, "%d clust", c->clusters);
		break;
	case LM_METHOD_LIGHTCUTS:
		snprintf(out, len, "%g%% cut", 100.0 * c->cut_error);
		break;
	default:
		snprintf(out, len, "all");
	}
}

/* File-name label: "mrcs-300-900", "clustvis-100", ... */
static void config_label(const struct config *c, char *out, size_t len)
{
	const char *m = lm_method_name(c->method);
	switch (c->method) {
	case LM_METHOD_MRCS:
		snprintf(out, len, "%s-%d-%d", m, c->rows, c->columns);
		break;
	case LM_METHOD_IMPORTANCE:
		snprintf(out, len, "%s-%d", m, c->columns);
		break;
	case LM_METHOD_LIGHTSLICE:
		snprintf(out, len, "%s-%d-%d", m, c->slices, c->columns);
		break;
	case LM_METHOD_VISCLUST:
		snprintf(out, len, "%s-%d-%d", m, c->rows, c->shadowmaps);
		break;
	case LM_METHOD_CLUSTVIS:
		snprintf(out, len, "%s-%d", m, c->clusters);
		break;
	case LM_METHOD_LIGHTCUTS:
		snprintf(out, len, "%s-%g-%d", m, 100.0 * c->cut_error, c->max_cut);
		break;
	default:
		snprintf(out, len, "%s", m);
	}
}

static struct lm_render_params base_params(const struct bench *b, const struct lm_vpl_set *v)
{
	return (struct lm_render_params){ .width = b->set.width, .height = b->set.height,
					  .vpls = v->count, .seed = b->set.seed,
					  .visibility = b->set.vis, .cube_size = b->set.cube_size,
					  .gl = b->gl, .vpl_set = v, .progress_interval = 1e9 };
}

/* Writes img as base.exr and base.png.  Returns 0 or -1 (message printed). */
static int write_pair(const struct lm_image *img, const char *base, float exposure)
{
	char path[PATH_LEN], err[512];
	snprintf(path, sizeof(path), "%s.exr", base);
	if (lm_image_write_exr(img, path, NULL, err, sizeof(err)) == 0) {
		snprintf(path, sizeof(path), "%s.png", base);
		if (lm_image_write_png(img, path, exposure, err, sizeof(err)) == 0)
			return 0;
	}
	fprintf(stderr, "bench_table: %s\n", err);
	return -1;
}

/* reference | method | |method - reference| x DIFF_SCALE, as one float
 * image tone mapped by the caller.  Returns NULL on allocation failure. */
static struct lm_image *side_by_side(const struct lm_image *ref, const struct lm_image *img)
{
	int W = ref->width, H = ref->height, SW = 3 * W + 2 * SIDE_GAP;
	struct lm_image *out = lm_image_create(SW, H);
	if (!out)
		return NULL;
	for (int y = 0; y < H; y++) {
		float *o = out->rgb + (size_t)y * SW * 3;
		const float *r = ref->rgb + (size_t)y * W * 3, *m = img->rgb + (size_t)y * W * 3;
		for (int k = 0; k < SW * 3; k++)
			o[k] = 1e6f; /* the gaps: white after any exposure */
		memcpy(o, r, (size_t)W * 3 * sizeof(float));
		memcpy(o + (size_t)(W + SIDE_GAP) * 3, m, (size_t)W * 3 * sizeof(float));
		float *d = o + (size_t)2 * (W + SIDE_GAP) * 3;
		for (int k = 0; k < W * 3; k++)
			d[k] = DIFF_SCALE * fabsf(m[k] - r[k]);
	}
	return out;
}

static int write_side_by_side(const struct lm_image *ref, const struct lm_image *img,
			      const char *path, float exposure)
{
	char err[512];
	struct lm_image *sbs = side_by_side(ref, img);
	int rc = sbs ? lm_image_write_png(sbs, path, exposure, err, sizeof(err)) : -ENOMEM;
	if (rc)
		fprintf(stderr, "bench_table: %s: %s\n", path, sbs ? err : "out of memory");
	lm_image_free(sbs);
	return rc;
}

/* ---- the reference and its cache ---- */

static int on_reference_progress(void *ud, const struct lm_progress *p)
{
	struct ref_progress *rp = ud;
	double now = lm_now();
	if (strcmp(p->stage, "columns"))
		return 0;
	if (rp->t_first == 0) {
		rp->t_first = now;
		rp->f_first = p->fraction;
		return 0;
	}
	/* Columns run from fraction 0.05 to 1 (method_reference.c). */
	double df = p->fraction - rp->f_first;
	if (!rp->estimated && df >= ESTIMATE_FRACTION * 0.95) {
		rp->estimated = 1;
		rp->estimate = (now - rp->t0) + (now - rp->t_first) / df * (1.0 - p->fraction);
		fprintf(stderr, "bench_table: %s: reference estimate %.0f s (from its first %.0f %% of columns)%s\n",
			rp->scene, rp->estimate, 100 * ESTIMATE_FRACTION,
			rp->limit >= 0 && rp->estimate > rp->limit ? ", over the limit: skipped" : "");
		if (rp->limit >= 0 && rp->estimate > rp->limit)
			return 1;
	}
	if (now - rp->last_print > 30) {
		rp->last_print = now;
		fprintf(stderr, "bench_table: %s: reference %.0f %%, %.0f s\n", rp->scene,
			100 * (p->fraction - 0.05) / 0.95, now - rp->t0);
	}
	return 0;
}

/* 64-bit FNV-1a of a file's bytes into *hash.  Returns 0 or -errno. */
static int file_fnv1a(const char *file, uint64_t *hash)
{
	unsigned char buf[1 << 16];
	uint64_t h = 0xcbf29ce484222325ull;
	size_t got;
	FILE *f = fopen(file, "rb");
	if (!f)
		return -errno;
	while ((got = fread(buf, 1, sizeof(buf), f)) > 0)
		for (size_t i = 0; i < got; i++)
			h = (h ^ buf[i]) * 0x100000001b3ull;
	int bad = ferror(f);
	fclose(f);
	if (bad)
		return -EIO;
	*hash = h;
	return 0;
}

/* The cache file name (without extension) for a scene's reference.  The
 * scene file enters by content (FNV-1a hash and size), not by mtime: the
 * generators are deterministic, so a rebuilt scene file keeps its
 * references.  ORACLE_REVISION goes up when an oracle's speed changes
 * (2: raytrace columns as packets, 1.4x; 3: the shading inlined, about
 * 1.1-1.3x), so that a cached reference's
 * time compares with this build's methods, and when the gather points
 * change (4: watertight camera rays, lifts that stop short of a
 * neighbouring surface), so that it is still the image they converge to. */
#define ORACLE_REVISION 4

static int reference_key(const struct bench *b, const char *scene, const char *file,
			 size_t nvpls, char *out, size_t len)
{
	struct stat st;
	uint64_t hash = 0;
	char cube[32] = "";
	const char *base = strrchr(scene, '/') ? strrchr(scene, '/') + 1 : scene;
	if (stat(file, &st))
		return -errno;
	int rc = file_fnv1a(file, &hash);
	if (rc)
		return rc;
	if (b->set.vis == LM_VIS_SHADOWMAP)
		snprintf(cube, sizeof(cube), "-cube%d", b->set.cube_size);
	snprintf(out, len, "%s/%.*s-h%016llx-b%lld-v%zu-s%llu-%dx%d-%s%s-r%d", b->set.cache,
		 (int)strcspn(base, "."), base, (unsigned long long)hash, (long long)st.st_size,
		 nvpls, (unsigned long long)b->set.seed, b->set.width, b->set.height,
		 lm_visibility_name(b->set.vis), cube, ORACLE_REVISION);
	return 0;
}

static int load_cached_reference(const char *key, struct reference *r)
{
	char path[PATH_LEN], err[512];
	snprintf(path, sizeof(path), "%s.json", key);
	json_t *j = json_load_file(path, 0, NULL);
	if (!j)
		return -1;
	r->seconds = json_number_value(json_object_get(j, "seconds"));
	r->t_columns = json_number_value(json_object_get(j, "t_columns"));
	r->shadow_maps = (size_t)json_integer_value(json_object_get(j, "shadow_maps"));
	r->columns = (size_t)json_integer_value(json_object_get(j, "columns"));
	json_decref(j);
	snprintf(path, sizeof(path), "%s.exr", key);
	r->img = lm_image_read_exr(path, err, sizeof(err));
	if (!r->img)
		return -1;
	r->cached = 1;
	snprintf(r->path, sizeof(r->path), "%s", path);
	return 0;
}

/* Writes the EXR and its sidecar under temporary names, then renames
 * them, so a cache entry is never half written. */
static void store_reference(const char *key, const struct reference *r)
{
	char tmp[PATH_LEN], path[PATH_LEN], err[512];
	snprintf(tmp, sizeof(tmp), "%s.tmp%d.exr", key, (int)getpid());
	snprintf(path, sizeof(path), "%s.exr", key);
	if (lm_image_write_exr(r->img, tmp, NULL, err, sizeof(err)) || rename(tmp, path)) {
		fprintf(stderr, "bench_table: cannot cache the reference %s: %s\n", path, err);
		unlink(tmp);
		return;
	}
	json_t *j = json_pack("{s:f, s:f, s:I, s:I}", "seconds", r->seconds, "t_columns",
			      r->t_columns, "shadow_maps", (json_int_t)r->shadow_maps, "columns",
			      (json_int_t)r->columns);
	snprintf(tmp, sizeof(tmp), "%s.tmp%d.json", key, (int)getpid());
	snprintf(path, sizeof(path), "%s.json", key);
	if (!j || json_dump_file(j, tmp, JSON_INDENT(2)) || rename(tmp, path)) {
		fprintf(stderr, "bench_table: cannot write %s\n", path);
		unlink(tmp);
	}
	json_decref(j);
}

/* Fills *r from the cache or by rendering.  r->img stays NULL (r->why
 * says why) when the reference was skipped or failed. */
static void get_reference(struct bench *b, const char *scene, const char *file,
			  const struct lm_scene *s, const struct lm_bvh *bvh,
			  const struct lm_vpl_set *v, struct reference *r)
{
	char key[BASE_LEN], err[1024] = "";
	struct lm_render_stats st;
	memset(r, 0, sizeof(*r));
	if (reference_key(b, scene, file, v->count, key, sizeof(key)) == 0 &&
	    load_cached_reference(key, r) == 0) {
		fprintf(stderr, "bench_table: %s: reference from the cache (%s)\n", scene, r->path);
		return;
	}
	struct lm_render_params p = base_params(b, v);
	p.method = LM_METHOD_REFERENCE;
	struct ref_progress rp = { .scene = scene, .t0 = lm_now(), .last_print = lm_now(),
				   .limit = b->set.max_ref_s };
	fprintf(stderr, "bench_table: %s: rendering the reference (%zu columns)\n", scene, v->count);
	int rc = lm_render(s, bvh, &p, &r->img, &st, on_reference_progress, &rp, err, sizeof(err));
	r->estimate = rp.estimate;
	if (rc == -ECANCELED) {
		snprintf(r->why, sizeof(r->why), "no reference: estimated %.0f s > %.0f s", rp.estimate,
			 b->set.max_ref_s);
		return;
	}
	if (rc) {
		snprintf(r->why, sizeof(r->why), "no reference: %s", err);
		b->failures++;
		return;
	}
	r->seconds = st.t_total;
	r->t_columns = st.t_columns;
	r->shadow_maps = st.shadow_maps;
	r->columns = st.columns;
	snprintf(r->path, sizeof(r->path), "%s.exr", key);
	store_reference(key, r);
}

/* ---- methods ---- */

static struct lm_render_params config_params(const struct bench *b, const struct lm_vpl_set *v,
					     const struct config *c)
{
	struct lm_render_params p = base_params(b, v);
	p.method = c->method;
	p.rows = c->rows;
	p.columns = c->columns;
	p.slices = c->slices;
	p.neighbours = c->neighbours;
	p.shadowmaps = c->shadowmaps;
	p.clusters = c->clusters;
	p.cut_error = c->cut_error;
	p.max_cut = c->max_cut;
	return p;
}

/* Importance sampling (seed `seed`) at the time the method took in m (see
 * DESIGN above).  Returns its image (the caller frees it) with its stats
 * in *st, or NULL with a message. */
static struct lm_image *equal_time_image(const struct bench *b, const struct lm_scene *s,
					 const struct lm_bvh *bvh, const struct lm_vpl_set *v,
					 const struct reference *ref,
					 const struct lm_render_stats *m, uint64_t seed,
					 const char *scene, struct lm_render_stats *st)
{
	char err[1024] = "";
	struct lm_image *img = NULL;
	double setup = m->t_vpls + m->t_gbuffer + m->t_oracle;
	double budget = m->t_total - setup;
	double per_column = ref->columns ? ref->t_columns / ref->columns : 0.01;
	double chunk = budget / EQUAL_TIME_PASSES / (per_column > 0 ? per_column : 0.01);
	struct lm_render_params p = base_params(b, v);
	p.method = LM_METHOD_IMPORTANCE;
	p.seed = seed;
	p.columns = (int)fmax(16, fmin(chunk, 1e6));
	p.time_limit = fmax(m->t_total, 1e-3);
	if (lm_render(s, bvh, &p, &img, st, NULL, NULL, err, sizeof(err))) {
		fprintf(stderr, "bench_table: %s: equal-time importance (seed %llu): %s\n", scene,
			(unsigned long long)seed, err);
		return NULL;
	}
	return img;
}

/* The first seed's equal-time importance: fills the row's imp_* fields and
 * writes its images under base.  Returns 0 or -1. */
static int run_equal_time(struct bench *b, const struct lm_scene *s, const struct lm_bvh *bvh,
			  const struct lm_vpl_set *v, const struct reference *ref,
			  struct row *row, const char *base)
{
	struct lm_render_stats st;
	struct lm_image *img = equal_time_image(b, s, bvh, v, ref, &row->st, b->set.seed,
						row->scene, &st);
	if (!img)
		return -1;
	row->has_equal_time = 1;
	row->imp_error = lm_image_rel_rms(img, ref->img);
	row->imp_seconds = st.t_total;
	row->imp_columns = st.columns;
	row->imp_passes = st.passes;
	row->ratio = row->error > 0 ? row->imp_error / row->error : INFINITY;
	write_pair(img, base, s->exposure);
	lm_image_free(img);
	return 0;
}

/* Whether the row has an equal-time importance error for every method seed. */
static int has_imp_seeds(const struct row *r)
{
	return r->has_equal_time && r->nimp > 1 && r->nimp == r->nseeds;
}

/* The other method seeds of a configuration (see DESIGN above): fills the
 * row's seed_errors and their summary.  A failed render ends the series. */
static void run_method_seeds(struct bench *b, const struct lm_scene *s, const struct lm_bvh *bvh,
			     const struct lm_vpl_set *v, const struct reference *ref,
			     const struct config *c, struct row *row)
{
	int K = b->set.method_seeds;
	row->seed_errors = malloc(K * sizeof(double));
	if (!row->seed_errors)
		return;
	row->seed_errors[0] = row->error;
	row->nseeds = 1;
	row->seed0 = b->set.seed;
	/* Equal time per seed too, where the first seed had it: importance's
	 * single errors are heavy-tailed like MRCS's, so the ratio of the
	 * medians is the figure to trust. */
	if (row->has_equal_time && (row->imp_errors = malloc(K * sizeof(double))) != NULL)
		row->imp_errors[row->nimp++] = row->imp_error;
	for (int k = 1; k < K; k++) {
		char err[1024] = "";
		struct lm_image *img = NULL;
		struct lm_render_stats st;
		struct lm_render_params p = config_params(b, v, c);
		p.seed = b->set.seed + (uint64_t)k;
		if (lm_render(s, bvh, &p, &img, &st, NULL, NULL, err, sizeof(err))) {
			fprintf(stderr, "bench_table: %s: method seed %llu: %s\n", row->scene,
				(unsigned long long)p.seed, err);
			b->failures++;
			break;
		}
		row->seed_errors[row->nseeds++] = lm_image_rel_rms(img, ref->img);
		lm_image_free(img);
		if (row->imp_errors) {
			struct lm_render_stats ist;
			struct lm_image *imp = equal_time_image(b, s, bvh, v, ref, &st, p.seed,
								row->scene, &ist);
			if (!imp) {
				b->failures++;
				break;
			}
			row->imp_errors[row->nimp++] = lm_image_rel_rms(imp, ref->img);
			lm_image_free(imp);
		}
	}
	double *sorted = malloc(row->nseeds * sizeof(double));
	if (!sorted)
		return;
	memcpy(sorted, row->seed_errors, row->nseeds * sizeof(double));
	int m = row->nseeds;
	row->err_median = lm_sort_median(sorted, (size_t)m);
	row->err_max = sorted[m - 1];
	row->err_mean = 0;
	for (int k = 0; k < m; k++)
		row->err_mean += sorted[k] / m;
	free(sorted);
	if (has_imp_seeds(row)) {
		double *si = malloc(row->nimp * sizeof(double));
		if (!si)
			return;
		memcpy(si, row->imp_errors, row->nimp * sizeof(double));
		row->imp_median = lm_sort_median(si, (size_t)row->nimp);
		row->ratio_median = row->err_median > 0 ? row->imp_median / row->err_median : INFINITY;
		free(si);
	}
}

/* Renders one configuration: image, error, side-by-side, equal time. */
static void run_config(struct bench *b, const char *scene, const char *dir,
		       const struct lm_scene *s, const struct lm_bvh *bvh,
		       const struct lm_vpl_set *v, const struct reference *ref,
		       const struct config *c, struct row *row)
{
	char err[1024] = "", label[64], base[PATH_LEN];
	struct lm_image *img = NULL;
	struct lm_render_params p = config_params(b, v, c);
	config_label(c, label, sizeof(label));
	fprintf(stderr, "bench_table: %s: %s\n", scene, label);
	row->cfg = *c;
	if (lm_render(s, bvh, &p, &img, &row->st, NULL, NULL, err, sizeof(err))) {
		snprintf(row->note, sizeof(row->note), "failed: %s", err);
		fprintf(stderr, "bench_table: %s: %s: %s\n", scene, label, err);
		b->failures++;
		return;
	}
	snprintf(base, sizeof(base), "%s/%s", dir, label);
	write_pair(img, base, s->exposure);
	if (ref->img) {
		row->has_error = 1;
		row->error = lm_image_rel_rms(img, ref->img);
		row->speedup = ref->seconds / row->st.t_total;
		snprintf(base, sizeof(base), "%s/%s-side.png", dir, label);
		write_side_by_side(ref->img, img, base, s->exposure);
		if (c->method != LM_METHOD_IMPORTANCE) {
			snprintf(base, sizeof(base), "%s/%s-eqtime-importance", dir, label);
			run_equal_time(b, s, bvh, v, ref, row, base);
		}
		if (b->set.method_seeds > 1)
			run_method_seeds(b, s, bvh, v, ref, c, row);
	}
	lm_image_free(img);
}

/* ---- JSON ---- */

static json_t *json_number_or_null(int has, double v)
{
	return has && isfinite(v) ? json_real(v) : json_null();
}

static json_t *row_json(const struct row *r)
{
	char label[64];
	config_label(&r->cfg, label, sizeof(label));
	const struct lm_render_stats *st = &r->st;
	json_t *j = json_pack(
		"{s:s, s:s, s:{s:i, s:i, s:i, s:i, s:i, s:i}, s:f, s:I, s:I, s:I, s:I, s:I, "
		"s:{s:f, s:f, s:f, s:f, s:f, s:f, s:f}, s:f}",
		"method", r->is_reference ? "reference" : lm_method_name(r->cfg.method), "label",
		r->is_reference ? "reference" : label, "parameters", "rows", r->cfg.rows,
		"columns", r->cfg.columns, "slices", r->cfg.slices, "neighbours",
		r->cfg.neighbours, "shadowmaps", r->cfg.shadowmaps, "clusters", r->cfg.clusters,
		"seconds", st->t_total, "shadow_maps", (json_int_t)st->shadow_maps, "rows",
		(json_int_t)st->rows, "columns", (json_int_t)st->columns, "clusters",
		(json_int_t)st->clusters, "passes", (json_int_t)st->passes, "stage_seconds",
		"vpls", st->t_vpls, "gbuffer", st->t_gbuffer, "oracle", st->t_oracle, "rows",
		st->t_rows, "clustering", st->t_clustering, "columns", st->t_columns, "total",
		st->t_total, "dmin", (double)st->dmin);
	if (!r->is_reference && r->cfg.method == LM_METHOD_LIGHTCUTS)
		json_object_set_new(j, "lightcuts",
				    json_pack("{s:f, s:i, s:f, s:I, s:f}", "cut_error",
					      (double)r->cfg.cut_error, "max_cut", r->cfg.max_cut,
					      "cut_mean", st->cut_mean, "cut_max",
					      (json_int_t)st->cut_max, "rays_per_pixel",
					      st->rays_per_pixel));
	json_object_set_new(j, "rel_rms", json_number_or_null(r->has_error, r->error));
	json_object_set_new(j, "speedup", json_number_or_null(r->has_error, r->speedup));
	if (r->has_equal_time)
		json_object_set_new(
			j, "equal_time_importance",
			json_pack("{s:f, s:f, s:I, s:I, s:o}", "seconds", r->imp_seconds, "rel_rms",
				  r->imp_error, "columns", (json_int_t)r->imp_columns, "passes",
				  (json_int_t)r->imp_passes, "error_ratio",
				  json_number_or_null(1, r->ratio)));
	if (has_imp_seeds(r)) {
		json_t *e = json_array();
		for (int k = 0; k < r->nimp; k++)
			json_array_append_new(e, json_real(r->imp_errors[k]));
		json_object_set_new(json_object_get(j, "equal_time_importance"), "seeds",
				    json_pack("{s:o, s:f, s:o}", "rel_rms", e, "median", r->imp_median,
					      "error_ratio_of_medians",
					      json_number_or_null(1, r->ratio_median)));
	}
	if (r->nseeds > 1) {
		json_t *e = json_array();
		for (int k = 0; k < r->nseeds; k++)
			json_array_append_new(e, json_real(r->seed_errors[k]));
		json_object_set_new(j, "method_seeds",
				    json_pack("{s:I, s:I, s:o, s:f, s:f, s:f}", "first",
					      (json_int_t)r->seed0, "count", (json_int_t)r->nseeds,
					      "rel_rms", e, "median", r->err_median, "mean",
					      r->err_mean, "max", r->err_max));
	}
	if (r->note[0])
		json_object_set_new(j, "note", json_string(r->note));
	return j;
}

/* ---- one scene ---- */

static void run_scene(struct bench *b, const char *scene)
{
	char err[1024] = "", file[BASE_LEN], dir[BASE_LEN], base[PATH_LEN];
	const struct config *cfgs = b->set.quick ? quick_configs : full_configs;
	size_t ncfg = b->set.quick ? sizeof(quick_configs) / sizeof(quick_configs[0])
				   : sizeof(full_configs) / sizeof(full_configs[0]);
	struct lm_scene *s = NULL;
	struct lm_bvh *bvh = NULL;
	struct lm_vpl_set *v = NULL;
	struct reference ref = { 0 };
	int first_row = b->nrows;
	const char *name = strrchr(scene, '/') ? strrchr(scene, '/') + 1 : scene;

	if (strchr(scene, '/') || strstr(scene, ".gl"))
		snprintf(file, sizeof(file), "%s", scene);
	else
		snprintf(file, sizeof(file), "%s/%s.glb", b->set.scene_dir, scene);
	s = lm_scene_open(file, NULL, err, sizeof(err));
	if (!s || !(bvh = lm_bvh_create(s, err, sizeof(err))))
		goto fail;
	struct lm_vpl_params vp = { .count = b->set.vpls, .seed = b->set.seed };
	double t = lm_now();
	if (!(v = lm_vpl_trace(s, bvh, &vp, err, sizeof(err))))
		goto fail;
	fprintf(stderr, "bench_table: %s: %zu triangles, %zu VPLs traced in %.2f s\n", name,
		s->ntris, v->count, lm_now() - t);
	snprintf(dir, sizeof(dir), "%s/%.*s", b->set.out, (int)strcspn(name, "."), name);
	if (make_dirs(dir)) {
		snprintf(err, sizeof(err), "cannot create the output folder");
		goto fail;
	}

	get_reference(b, scene, file, s, bvh, v, &ref);
	struct row *rr = &b->rows[b->nrows++];
	*rr = (struct row){ .is_reference = 1, .triangles = s->ntris, .vpls = v->count,
			    .width = b->set.width, .height = b->set.height };
	snprintf(rr->scene, sizeof(rr->scene), "%.*s", (int)strcspn(name, "."), name);
	if (ref.img) {
		rr->has_error = 1;
		rr->speedup = 1;
		rr->st = (struct lm_render_stats){ .t_total = ref.seconds, .t_columns = ref.t_columns,
						   .shadow_maps = ref.shadow_maps,
						   .columns = ref.columns, .nvpls = v->count };
		snprintf(rr->note, sizeof(rr->note), "%s", ref.cached ? "cached" : "rendered");
		snprintf(base, sizeof(base), "%s/reference", dir);
		write_pair(ref.img, base, s->exposure);
	} else {
		snprintf(rr->note, sizeof(rr->note), "%s", ref.why);
	}

	/* Quick mode is for minutes: without a reference the methods' rows
	 * would say nothing but their time. */
	if (b->set.quick && !ref.img)
		ncfg = 0;
	for (size_t k = 0; k < ncfg && b->nrows < MAX_ROWS; k++) {
		if (b->set.method_mask && !(b->set.method_mask & (1u << cfgs[k].method)))
			continue;
		struct row *row = &b->rows[b->nrows++];
		*row = *rr;
		row->is_reference = row->has_error = 0;
		row->note[0] = 0;
		memset(&row->st, 0, sizeof(row->st));
		run_config(b, rr->scene, dir, s, bvh, v, &ref, &cfgs[k], row);
		if (!row->has_error && !row->note[0])
			snprintf(row->note, sizeof(row->note), "no reference");
	}
	/* The scene's figure: the first configuration (MRCS at the notes'
	 * budget where it ran) under a fixed name. */
	if (b->nrows > first_row + 1 && b->rows[first_row + 1].has_error) {
		char label[64], target[PATH_LEN];
		config_label(&b->rows[first_row + 1].cfg, label, sizeof(label));
		snprintf(target, sizeof(target), "%s-side.png", label);
		snprintf(base, sizeof(base), "%s/side-by-side.png", dir);
		unlink(base);
		if (symlink(target, base))
			fprintf(stderr, "bench_table: cannot link %s\n", base);
	}

	json_t *rows = json_array();
	for (int k = first_row; k < b->nrows; k++)
		json_array_append_new(rows, row_json(&b->rows[k]));
	json_t *js = json_pack("{s:s, s:s, s:I, s:I, s:i, s:i, s:f, s:o, s:o}", "scene", rr->scene,
			       "file", file, "triangles", (json_int_t)s->ntris, "vpls",
			       (json_int_t)v->count, "width", b->set.width, "height",
			       b->set.height, "exposure", (double)s->exposure, "reference",
			       json_pack("{s:b, s:b, s:s, s:f, s:f, s:s}", "available", ref.img != NULL,
					 "cached", ref.cached, "file", ref.path, "seconds",
					 ref.seconds, "estimate_seconds", ref.estimate, "note",
					 ref.img ? "" : ref.why),
			       "rows", rows);
	json_array_append_new(b->json_scenes, js);
	goto out;
fail:
	fprintf(stderr, "bench_table: %s: %s\n", scene, err);
	b->failures++;
out:
	lm_image_free(ref.img);
	lm_vpl_set_free(v);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
}

static int cmp_name(const void *a, const void *b)
{
	return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Every *.glb of a --scene-dir, by name, like lm_scene_library. */
static void run_folder(struct bench *b, const char *dir)
{
	char *names[MAX_SCENES];
	size_t n = 0;
	DIR *d = opendir(dir);
	struct dirent *e;
	while (d && (e = readdir(d)) && n < MAX_SCENES) {
		size_t len = strlen(e->d_name);
		if (len > 4 && !strcmp(e->d_name + len - 4, ".glb") &&
		    (names[n] = strndup(e->d_name, len - 4)))
			n++;
	}
	if (d)
		closedir(d);
	if (!n)
		fprintf(stderr, "bench_table: no scenes in %s\n", dir);
	qsort(names, n, sizeof(names[0]), cmp_name);
	for (size_t k = 0; k < n; k++) {
		run_scene(b, names[k]);
		free(names[k]);
	}
}

/* ---- the table ---- */

static void print_table(const struct bench *b)
{
	const char *fmt = "%-12s %8s %7s %8s %-10s %5s %10s %8s %6s %8s %8s %8s %8s %7s\n";
	printf(fmt, "scene", "tris", "VPLs", "size", "method", "rows", "columns", "time_s", "maps",
	       "rel_rms", "speedup", "imp_t_s", "imp_err", "ratio");
	for (int k = 0; k < b->nrows; k++) {
		const struct row *r = &b->rows[k];
		char tris[32], vpls[32], size[32], rows[16], cols[32], time[32], maps[32];
		char err[32] = "-", speed[32] = "-", imp_t[32] = "-", imp[32] = "-", ratio[32] = "-";
		snprintf(tris, sizeof(tris), "%zu", r->triangles);
		snprintf(vpls, sizeof(vpls), "%zu", r->vpls);
		snprintf(size, sizeof(size), "%dx%d", r->width, r->height);
		snprintf(rows, sizeof(rows), r->st.rows ? "%zu" : "-", r->st.rows);
		if (r->is_reference)
			snprintf(cols, sizeof(cols), "%zu", r->vpls);
		else
			config_budget(&r->cfg, cols, sizeof(cols));
		snprintf(time, sizeof(time), "%.2f", r->st.t_total);
		snprintf(maps, sizeof(maps), "%zu", r->st.shadow_maps);
		if (!r->is_reference && r->cfg.method == LM_METHOD_LIGHTCUTS) /* rays, not maps */
			snprintf(maps, sizeof(maps), "%.0fr/px", r->st.rays_per_pixel);
		if (r->has_error) {
			snprintf(err, sizeof(err), "%.4f", r->is_reference ? 0.0 : r->error);
			snprintf(speed, sizeof(speed), "%.1fx", r->speedup);
		}
		if (r->has_equal_time) {
			snprintf(imp_t, sizeof(imp_t), "%.2f", r->imp_seconds);
			snprintf(imp, sizeof(imp), "%.4f", r->imp_error);
			snprintf(ratio, sizeof(ratio), "%.2fx", r->ratio);
		}
		if (r->is_reference && !r->has_error)
			snprintf(time, sizeof(time), "-");
		printf(fmt, r->scene, tris, vpls, size,
		       r->is_reference ? "reference" : lm_method_name(r->cfg.method), rows, cols,
		       time, maps, err, speed, imp_t, imp, ratio);
		if (r->note[0] && (!r->has_error || r->is_reference))
			printf("%-12s   (%s)\n", "", r->note);
		if (r->nseeds > 1)
			printf("%-12s   (rel_rms over %d method seeds: median %.4f, mean %.4f, max %.4f)\n",
			       "", r->nseeds, r->err_median, r->err_mean, r->err_max);
		if (has_imp_seeds(r))
			printf("%-12s   (equal time over %d seeds: importance median %.4f, ratio of medians %.2fx)\n",
			       "", r->nimp, r->imp_median, r->ratio_median);
	}
}

/* Per scene: which stage of each method took most of its time. */
static void print_stages(const struct bench *b)
{
	for (int k = 0; k < b->nrows; k++) {
		const struct row *r = &b->rows[k];
		if (r->is_reference) {
			printf("%s%s: dominant stage --", k ? "\n" : "", r->scene);
			continue;
		}
		const struct lm_render_stats *st = &r->st;
		if (st->t_total <= 0)
			continue;
		const char *names[] = { "rows", "clustering", "columns", "setup" };
		double t[] = { st->t_rows, st->t_clustering, st->t_columns,
			       st->t_vpls + st->t_gbuffer + st->t_oracle };
		int best = 0;
		for (int i = 1; i < 4; i++)
			if (t[i] > t[best])
				best = i;
		char label[64];
		config_label(&r->cfg, label, sizeof(label));
		printf(" %s %s %.0f%% (rows %.0f%%, clustering %.0f%%, columns %.0f%%);", label,
		       names[best], 100 * t[best] / st->t_total, 100 * t[0] / st->t_total,
		       100 * t[1] / st->t_total, 100 * t[2] / st->t_total);
	}
	printf("\n");
}

int main(int argc, char **argv)
{
	struct bench *b = calloc(1, sizeof(*b));
	char err[1024] = "", cpu[256], cache[PATH_LEN], path[PATH_LEN];
	int rc = 1;
	if (!b)
		return 1;
	if ((rc = parse_args(argc, argv, &b->set)) != 0)
		goto out;
	rc = 1;
	if (!b->set.cache) {
		snprintf(cache, sizeof(cache), "%s/cache", b->set.out);
		b->set.cache = cache;
	}
	if (make_dirs(b->set.out) || make_dirs(b->set.cache)) {
		fprintf(stderr, "bench_table: cannot create %s or %s\n", b->set.out, b->set.cache);
		goto out;
	}

	/* The machine first. */
	cpu_model(cpu, sizeof(cpu));
	b->gl = lm_gl_create(LM_GL_AUTO, err, sizeof(err));
	if (!b->gl && b->set.vis == LM_VIS_SHADOWMAP) {
		fprintf(stderr, "bench_table: shadowmap visibility needs GL: %s\n", err);
		goto out;
	}
	printf("machine: %s, %ld cores, %d render threads\n", cpu, sysconf(_SC_NPROCESSORS_ONLN),
	       lm_default_threads());
	printf("GL: %s: %s, %s\n", b->gl ? lm_gl_platform(b->gl) : "none",
	       b->gl ? lm_gl_renderer(b->gl) : err, b->gl ? lm_gl_version(b->gl) : "-");
	printf("settings: %s, %dx%d, %zu VPLs, %s visibility, seed %llu\n",
	       b->set.quick ? "quick" : "full", b->set.width, b->set.height, b->set.vpls,
	       lm_visibility_name(b->set.vis), (unsigned long long)b->set.seed);
	if (b->set.method_seeds > 1)
		printf("method seeds: %llu .. %llu per configuration (error summary under each row)\n",
		       (unsigned long long)b->set.seed,
		       (unsigned long long)(b->set.seed + b->set.method_seeds - 1));
	if (b->set.vis == LM_VIS_SHADOWMAP)
		printf("          shadow cube faces %d px\n", b->set.cube_size);
	if (b->set.max_ref_s >= 0)
		printf("          references estimated over %.0f s are skipped\n", b->set.max_ref_s);
	printf("equal time: importance with unbounded passes and time_limit = the method's time\n"
	       "            minus shared setup; ratio = importance error / method error\n\n");
	fflush(stdout);

	b->json_scenes = json_array();
	if (b->set.scene_list) {
		char list[1024];
		snprintf(list, sizeof(list), "%s", b->set.scene_list);
		for (char *save = NULL, *t = strtok_r(list, ",", &save); t;
		     t = strtok_r(NULL, ",", &save))
			run_scene(b, t);
	} else if (strcmp(b->set.scene_dir, LM_SCENE_DIR)) {
		run_folder(b, b->set.scene_dir);
	} else {
		const char *const *lib = lm_scene_library();
		if (!lib[0])
			fprintf(stderr, "bench_table: no scenes in %s\n", LM_SCENE_DIR);
		for (size_t k = 0; lib[k] && k < MAX_SCENES; k++)
			run_scene(b, lib[k]);
	}

	printf("\n");
	print_table(b);
	printf("\n");
	print_stages(b);

	json_t *root = json_pack(
		"{s:{s:s, s:I, s:s, s:s, s:s}, s:{s:b, s:i, s:i, s:I, s:s, s:i, s:I, s:i, s:f}, s:s, s:o}",
		"machine", "cpu", cpu, "cores", (json_int_t)sysconf(_SC_NPROCESSORS_ONLN),
		"gl_platform", b->gl ? lm_gl_platform(b->gl) : "none", "gl_renderer",
		b->gl ? lm_gl_renderer(b->gl) : "none", "gl_version",
		b->gl ? lm_gl_version(b->gl) : "none", "settings", "quick", b->set.quick, "width",
		b->set.width, "height", b->set.height, "vpls", (json_int_t)b->set.vpls,
		"visibility", lm_visibility_name(b->set.vis), "cube_size", b->set.cube_size,
		"seed", (json_int_t)b->set.seed, "method_seeds", b->set.method_seeds,
		"max_reference_seconds", b->set.max_ref_s,
		"equal_time",
		"importance, passes unbounded, time_limit = method time - (vpls + gbuffer + oracle "
		"setup); error_ratio = importance rel_rms / method rel_rms",
		"scenes", b->json_scenes);
	b->json_scenes = NULL;
	snprintf(path, sizeof(path), "%s/bench_table.json", b->set.out);
	if (!root || json_dump_file(root, path, JSON_INDENT(2))) {
		fprintf(stderr, "bench_table: cannot write %s\n", path);
		b->failures++;
	} else {
		printf("\nimages and %s written\n", path);
	}
	json_decref(root);
	rc = b->failures ? 1 : 0;
out:
	for (int k = 0; k < b->nrows; k++) {
		free(b->rows[k].seed_errors);
		free(b->rows[k].imp_errors);
	}
	json_decref(b->json_scenes);
	lm_gl_destroy(b->gl);
	free(b);
	return rc;
}
