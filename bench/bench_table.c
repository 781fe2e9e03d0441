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
 * This file drives (arguments, scenes, configurations); the pieces are in
 * bench/table/ (table.h): the configurations (config.c), the reference
 * and its cache with the 1 % time estimate (ref_cache.c), the equal-time
 * baseline and the method seeds (equal_time.c), the images, JSON and
 * table (report.c).  Scenes: --scenes, else every *.glb of --scene-dir,
 * else the built-in library, both listed by the library (lm_scene_list).
 *
 * Quick mode (minutes): 160x120, 5000 VPLs, raytrace visibility unless
 * --visibility says otherwise (llvmpipe's cube maps cost 28x the rays on
 * the 730k-triangle temple), the smaller budgets of quick mode, and a
 * scene whose reference is skipped runs no methods.
 *
 * Outputs under --out (default build/bench-out): see report.c.  The table
 * goes to stdout, progress to stderr.  Exit status: 0, 1 when a scene or a
 * render failed (the others still run), 2 for bad arguments.
 */
#include "bvh.h"
#include "cli_args.h"
#include "table/table.h"
#include "util.h"

#include <errno.h>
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

/* ---- arguments ---- */

static int parse_methods(const char *prog, const char *name, const char *list, void *dst)
{
	char buf[256];
	unsigned *mask = dst;
	snprintf(buf, sizeof(buf), "%s", list);
	*mask = 0;
	for (char *save = NULL, *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
		int m = lm_method_parse(t);
		if (m < 0) {
			fprintf(stderr, "%s: %s: unknown method '%s'\n", prog, name, t);
			return -1;
		}
		*mask |= 1u << m;
	}
	return 0;
}

/* Fills *s from argv by the option table (cli_args.h), the render
 * quantities with params.h's ranges; --help prints it and exits 0.
 * Returns 0, or 2 (bad arguments, message printed). */
static int parse_args(int argc, char **argv, struct settings *s)
{
	int w = 0, h = 0, cube = 0, vis = -1;
	size_t vpls = 0;
	long seed = 1;
	double max_ref = NAN;
	*s = (struct settings){ .seed = 1, .out = "build/bench-out", .method_seeds = 1 };
	const struct lm_cli_opt opts[] = {
		{ "--quick", LM_CLI_FLAG, 0, 0, &s->quick, NULL, NULL,
		  "160x120, 5000 VPLs, raytrace, cube 256, references estimated over 120 s "
		  "skipped (with their scene); else 640x480, 100000 VPLs, shadowmap, cube 512, "
		  "no reference limit" },
		{ "--out", LM_CLI_TEXT, 0, 0, &s->out, NULL, NULL, "the outputs' folder" },
		{ "--cache", LM_CLI_TEXT, 0, 0, &s->cache, NULL, NULL, "the references' folder (OUT/cache)" },
		{ "--scene-dir", LM_CLI_TEXT, 0, 0, &s->scene_dir, NULL, NULL, "the scenes' folder" },
		{ "--scenes", LM_CLI_TEXT, 0, 0, &s->scene_list, NULL, NULL, "a,b,c (default: all)" },
		{ "--methods", LM_CLI_WORD, 0, 0, &s->method_mask, NULL, parse_methods,
		  "m1,m2 of mrcs, importance, lightslice, visclust, clustvis, lightcuts (the "
		  "reference always runs)" },
		{ "--visibility", LM_CLI_WORD, 0, 0, &vis, NULL, lm_cli_word_visibility,
		  "shadowmap or raytrace" },
		{ "--max-reference-seconds", LM_CLI_REAL, 0, 1e9, &max_ref, NULL, NULL,
		  "skip a scene whose reference is estimated longer" },
		{ "--width", LM_CLI_INT, 0, 0, &w, "width", NULL, NULL },
		{ "--height", LM_CLI_INT, 0, 0, &h, "height", NULL, NULL },
		{ "--vpls", LM_CLI_SIZE, 0, 0, &vpls, "vpls", NULL, NULL },
		{ "--cube-size", LM_CLI_INT, 0, 0, &cube, "cube_size", NULL, NULL },
		{ "--seed", LM_CLI_LONG, 0, 0, &seed, "seed", NULL, NULL },
		{ "--method-seeds", LM_CLI_INT, 1, 1000, &s->method_seeds, NULL, NULL,
		  "renders per configuration" },
	};
	const struct lm_cli_program pg = { "bench_table", "[options]", opts,
					   sizeof(opts) / sizeof(opts[0]), NULL };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	if (rc > 0)
		exit(0);
	if (rc < 0)
		return 2;
	s->seed = (uint64_t)seed;
	s->width = w ? w : s->quick ? 160 : 640;
	s->height = h ? h : s->quick ? 120 : 480;
	s->cube_size = cube ? cube : s->quick ? 256 : 512;
	s->vpls = vpls > 0 ? vpls : s->quick ? 5000 : 100000;
	s->max_ref_s = !isnan(max_ref) ? max_ref : s->quick ? 120 : -1;
	/* Quick: rays, several times faster than llvmpipe's shadow maps on
	 * large scenes (28x on the 730k-triangle temple). */
	s->vis = vis >= 0 ? vis : s->quick ? LM_VIS_RAYTRACE : LM_VIS_SHADOWMAP;
	if (!s->scene_dir)
		s->scene_dir = LM_SCENE_DIR;
	return 0;
}

/* ---- scenes and configurations ---- */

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

/* Renders one configuration: image, error, side-by-side, equal time. */
static void run_config(struct bench *b, const char *dir, const struct scene_ctx *sc,
		       const struct reference *ref, const struct config *c, struct row *row)
{
	char err[1024] = "", label[64], base[PATH_LEN];
	struct lm_image *img = NULL;
	struct lm_render_params p = config_params(b, sc->v, c);
	const char *scene = row->scene;
	config_label(c, label, sizeof(label));
	fprintf(stderr, "bench_table: %s: %s\n", scene, label);
	row->cfg = *c;
	if (lm_render(sc->s, sc->bvh, &p, &img, &row->st, NULL, NULL, err, sizeof(err))) {
		snprintf(row->note, sizeof(row->note), "failed: %s", err);
		fprintf(stderr, "bench_table: %s: %s: %s\n", scene, label, err);
		b->failures++;
		return;
	}
	snprintf(base, sizeof(base), "%s/%s", dir, label);
	report_write_pair(img, base, sc->s->exposure);
	if (ref->img) {
		row->has_error = 1;
		row->error = lm_image_rel_rms(img, ref->img);
		row->speedup = ref->seconds / row->st.t_total;
		snprintf(base, sizeof(base), "%s/%s-side.png", dir, label);
		report_write_side_by_side(ref->img, img, base, sc->s->exposure);
		if (c->method != LM_METHOD_IMPORTANCE) {
			snprintf(base, sizeof(base), "%s/%s-eqtime-importance", dir, label);
			equal_time_run(b, sc, ref, row, base);
		}
		if (b->set.method_seeds > 1)
			equal_time_seeds(b, sc, ref, c, row);
	}
	lm_image_free(img);
}

/* The scene's first row: the reference (its images written under dir). */
static struct row *reference_row(struct bench *b, const char *name, const char *dir,
				 const struct scene_ctx *sc, const struct reference *ref)
{
	char base[PATH_LEN];
	struct row *rr = &b->rows[b->nrows++];
	*rr = (struct row){ .is_reference = 1, .triangles = sc->s->ntris, .vpls = sc->v->count,
			    .width = b->set.width, .height = b->set.height };
	snprintf(rr->scene, sizeof(rr->scene), "%.*s", (int)strcspn(name, "."), name);
	if (!ref->img) {
		snprintf(rr->note, sizeof(rr->note), "%s", ref->why);
		return rr;
	}
	rr->has_error = 1;
	rr->speedup = 1;
	rr->st = (struct lm_render_stats){ .t_total = ref->seconds, .t_columns = ref->t_columns,
					   .shadow_maps = ref->shadow_maps, .columns = ref->columns,
					   .nvpls = sc->v->count };
	snprintf(rr->note, sizeof(rr->note), "%s", ref->cached ? "cached" : "rendered");
	snprintf(base, sizeof(base), "%s/reference", dir);
	report_write_pair(ref->img, base, sc->s->exposure);
	return rr;
}

/* Every configuration (of --methods) after the reference row rr. */
static void run_configs(struct bench *b, const char *dir, const struct scene_ctx *sc,
			const struct reference *ref, const struct row *rr)
{
	size_t ncfg;
	const struct config *cfgs = config_list(b->set.quick, &ncfg);
	/* Quick mode is for minutes: without a reference the methods' rows
	 * would say nothing but their time. */
	if (b->set.quick && !ref->img)
		ncfg = 0;
	for (size_t k = 0; k < ncfg && b->nrows < MAX_ROWS; k++) {
		if (b->set.method_mask && !(b->set.method_mask & (1u << cfgs[k].method)))
			continue;
		struct row *row = &b->rows[b->nrows++];
		*row = *rr;
		row->is_reference = row->has_error = 0;
		row->note[0] = 0;
		memset(&row->st, 0, sizeof(row->st));
		run_config(b, dir, sc, ref, &cfgs[k], row);
		if (!row->has_error && !row->note[0])
			snprintf(row->note, sizeof(row->note), "no reference");
	}
}

/* The scene's figure: the first configuration (MRCS at the notes' budget
 * where it ran) under a fixed name, dir/side-by-side.png. */
static void link_figure(const struct bench *b, const char *dir, int first_row)
{
	char label[64], target[PATH_LEN], base[PATH_LEN];
	if (b->nrows <= first_row + 1 || !b->rows[first_row + 1].has_error)
		return;
	config_label(&b->rows[first_row + 1].cfg, label, sizeof(label));
	snprintf(target, sizeof(target), "%s-side.png", label);
	snprintf(base, sizeof(base), "%s/side-by-side.png", dir);
	unlink(base);
	if (symlink(target, base))
		fprintf(stderr, "bench_table: cannot link %s\n", base);
}

/* One scene (a library name, a name in --scene-dir or a path): its rows
 * and its JSON.  A scene that fails to load counts a failure. */
static void run_scene(struct bench *b, const char *scene)
{
	char err[1024] = "", file[BASE_LEN], dir[BASE_LEN];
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
	struct scene_ctx sc = { .scene = scene, .file = file, .s = s, .bvh = bvh, .v = v };
	ref_cache_get(b, &sc, &ref);
	run_configs(b, dir, &sc, &ref, reference_row(b, name, dir, &sc, &ref));
	link_figure(b, dir, first_row);
	report_scene_json(b, &sc, &ref, first_row);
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

/* The scenes of --scenes, else every *.glb of --scene-dir (as the
 * library lists a folder), else the built-in library. */
static void run_scenes(struct bench *b)
{
	if (b->set.scene_list) {
		char list[1024];
		snprintf(list, sizeof(list), "%s", b->set.scene_list);
		for (char *save = NULL, *t = strtok_r(list, ",", &save); t;
		     t = strtok_r(NULL, ",", &save))
			run_scene(b, t);
		return;
	}
	int own = strcmp(b->set.scene_dir, LM_SCENE_DIR) != 0;
	char **names = own ? lm_scene_list(b->set.scene_dir) : NULL;
	const char *const *list = own ? (const char *const *)names : lm_scene_library();
	if (own && !names)
		fprintf(stderr, "bench_table: out of memory listing %s\n", b->set.scene_dir);
	else if (!list[0])
		fprintf(stderr, "bench_table: no scenes in %s\n", b->set.scene_dir);
	for (size_t k = 0; list && list[k] && k < MAX_SCENES; k++)
		run_scene(b, list[k]);
	lm_scene_list_free(names);
}

int main(int argc, char **argv)
{
	struct bench *b = calloc(1, sizeof(*b));
	char err[1024] = "", cpu[256], cache[PATH_LEN];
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
	b->gl = lm_gl_create(LM_GL_AUTO, err, sizeof(err));
	if (!b->gl && b->set.vis == LM_VIS_SHADOWMAP) {
		fprintf(stderr, "bench_table: shadowmap visibility needs GL: %s\n", err);
		goto out;
	}
	report_print_header(b, cpu, sizeof(cpu), err);
	b->json_scenes = json_array();
	run_scenes(b);
	printf("\n");
	report_print_table(b);
	printf("\n");
	report_print_stages(b);
	if (report_write_json(b, cpu))
		b->failures++;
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
