/* bench_oracle.c -- the foundation's figures: time per column and per row
 * for each visibility oracle, and the cube-map time with and without
 * per-face chunk culling.
 *
 * Usage: bench_oracle SCENE [width height vpls]   (default 256 256 10000)
 * Prints one line per measurement, medians of 3 runs, plus the GL
 * renderer.  Columns are timed in batches of 32 through add_columns; rows
 * one at a time; culling is measured on 32x32 images so the cube map
 * dominates the column. */
#include "bvh.h"
#include "cli_args.h"
#include "gbuffer.h"
#include "gl.h"
#include "oracle.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <stdio.h>
#include <stdlib.h>

#define RUNS 3
#define NCOL 32
#define NROW 16

static struct lm_oracle *make(enum lm_visibility vis, int culling, const struct lm_scene *s,
			      const struct lm_bvh *b, struct lm_gl *gl,
			      const struct lm_gbuffer *g, const struct lm_vpl_set *v)
{
	char err[512];
	struct lm_oracle_desc d = { .visibility = vis, .scene = s, .bvh = b, .gl = gl,
				    .face_culling = culling, .dmin = lm_scene_default_dmin(s) };
	struct lm_oracle *o = lm_oracle_create(&d, err, sizeof(err));
	if (!o) {
		fprintf(stderr, "bench_oracle: %s\n", err);
		exit(1);
	}
	lm_oracle_set_gbuffer(o, g);
	lm_oracle_set_vpls(o, v->vpls, v->count);
	return o;
}

/* Median seconds per column over RUNS batches of NCOL random VPLs. */
/* A random VPL of the given type (-1: any). */
static uint32_t pick(const struct lm_vpl_set *v, int type, lm_rng *rng)
{
	for (int t = 0; t < 100000; t++) {
		uint32_t j = lm_rng_below(rng, (uint32_t)v->count);
		if (type < 0 || (int)v->vpls[j].type == type)
			return j;
	}
	return 0;
}

static double time_columns(struct lm_oracle *o, const struct lm_vpl_set *v, size_t npix,
			   int type, lm_rng *rng)
{
	double t[RUNS];
	uint32_t idx[NCOL];
	float w[NCOL * 3];
	float *img = malloc(npix * 3 * sizeof(float));
	for (int k = 0; k < NCOL * 3; k++)
		w[k] = 1;
	for (int r = 0; r < RUNS; r++) {
		for (int k = 0; k < NCOL; k++)
			idx[k] = pick(v, type, rng);
		lm_oracle_clear(o);
		double t0 = lm_now();
		lm_oracle_add_columns(o, idx, w, NCOL);
		lm_oracle_read_image(o, img); /* waits for the GL work */
		t[r] = (lm_now() - t0) / NCOL;
	}
	free(img);
	return lm_sort_median(t, RUNS);
}

static double time_rows(struct lm_oracle *o, const struct lm_gbuffer *g,
			const struct lm_vpl_set *v, lm_rng *rng)
{
	double t[RUNS];
	float *out = malloc(v->count * 3 * sizeof(float));
	for (int r = 0; r < RUNS; r++) {
		double t0 = lm_now();
		for (int k = 0; k < NROW; k++) {
			uint32_t i;
			do
				i = lm_rng_below(rng, (uint32_t)(g->width * g->height));
			while (!g->valid[i]);
			lm_oracle_rows(o, &i, 1, out);
		}
		t[r] = (lm_now() - t0) / NROW;
	}
	free(out);
	return lm_sort_median(t, RUNS);
}

/* SCENE [WIDTH HEIGHT VPLS], by the option table (cli_args.h) with
 * params.h's ranges.  Returns 0, 1 (--help: exit 0) or 2 (printed). */
static int bench_args(int argc, char **argv, const char **scene, int *w, int *h, size_t *nv)
{
	const struct lm_cli_opt opts[] = {
		{ "SCENE", LM_CLI_TEXT, 0, 0, scene, NULL, NULL, "a built-in name or a file" },
		{ "WIDTH", LM_CLI_INT, 0, 0, w, "width", NULL, NULL },
		{ "HEIGHT", LM_CLI_INT, 0, 0, h, "height", NULL, NULL },
		{ "VPLS", LM_CLI_SIZE, 0, 0, nv, "vpls", NULL, NULL },
	};
	const struct lm_cli_program pg = { "bench_oracle", "SCENE [WIDTH HEIGHT VPLS]", opts,
					   sizeof(opts) / sizeof(opts[0]), NULL };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	if (rc)
		return rc < 0 ? 2 : 1;
	if (!*scene) {
		lm_cli_opts_usage(&pg, stderr);
		return 2;
	}
	return 0;
}

int main(int argc, char **argv)
{
	char err[512];
	const char *scene = NULL;
	int W = 256, H = 256;
	size_t nv = 10000;
	int rc = bench_args(argc, argv, &scene, &W, &H, &nv);
	if (rc)
		return rc == 1 ? 0 : rc;
	struct lm_scene *s = lm_scene_open(scene, NULL, err, sizeof(err));
	if (!s) {
		fprintf(stderr, "bench_oracle: %s\n", err);
		return 1;
	}
	double t0 = lm_now();
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	double t_bvh = lm_now() - t0;
	/* A model without lights (many third-party ones) gets a sun and sky. */
	struct lm_sky sky = { .has_sun = 1, .sun_direction = { 0.3f, 0.9f, 0.3f },
			      .sun_irradiance = { 3, 3, 3 }, .has_sky = 1,
			      .sky_radiance = { 0.3f, 0.35f, 0.4f } };
	lm_normalize(sky.sun_direction);
	int unlit = !s->nlights && !s->nemissive && !s->sky.has_sun && !s->sky.has_sky;
	struct lm_vpl_params vp = { .count = nv, .seed = 1, .sky = unlit ? &sky : NULL };
	t0 = lm_now();
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &vp, err, sizeof(err));
	double t_vpl = lm_now() - t0;
	const struct lm_sky *gsky = unlit ? &sky : NULL;
	struct lm_gbuffer *g = lm_gbuffer_create(s, b, NULL, gsky, W, H, err, sizeof(err));
	struct lm_gbuffer *small = lm_gbuffer_create(s, b, NULL, gsky, 32, 32, err, sizeof(err));
	struct lm_gl *gl = lm_gl_create(LM_GL_AUTO, err, sizeof(err));
	if (!b || !v || !g || !small || !gl) {
		fprintf(stderr, "bench_oracle: %s\n", err);
		return 1;
	}
	printf("scene %s: %zu triangles, %zu VPLs%s, %dx%d; GL %s: %s; %d threads\n", scene,
	       s->ntris, v->count, unlit ? " (added sun and sky)" : "", W, H, lm_gl_platform(gl), lm_gl_renderer(gl),
	       lm_default_threads());
	printf("bvh build %.1f ms, vpl trace %.1f ms\n", 1e3 * t_bvh, 1e3 * t_vpl);
	lm_rng rng;
	lm_rng_seed(&rng, 3, 0);
	for (int vis = 0; vis < 2; vis++) {
		struct lm_oracle *o = make(vis, 0, s, b, gl, g, v);
		double tc = time_columns(o, v, (size_t)W * H, LM_VPL_ORIENTED, &rng);
		double td = time_columns(o, v, (size_t)W * H, LM_VPL_DIRECTIONAL, &rng);
		double tr = time_rows(o, g, v, &rng);
		printf("%-9s column %7.2f ms (point VPL), %7.2f ms (directional)   row %7.2f ms\n",
		       lm_visibility_name(vis), 1e3 * tc, 1e3 * td, 1e3 * tr);
		lm_oracle_destroy(o);
	}
	for (int cull = 0; cull >= -1; cull--) {
		struct lm_oracle *o = make(LM_VIS_SHADOWMAP, cull, s, b, gl, small, v);
		struct lm_oracle_stats st;
		double tc = time_columns(o, v, 32 * 32, LM_VPL_ORIENTED, &rng);
		lm_oracle_get_stats(o, &st);
		printf("cube map (32x32 column) %s: %7.2f ms, chunks drawn %.1f %%\n",
		       cull ? "without culling" : "with culling   ", 1e3 * tc,
		       st.chunks_total ? 100.0 * st.chunks_drawn / st.chunks_total : 0.0);
		lm_oracle_destroy(o);
	}
	lm_gl_destroy(gl);
	lm_gbuffer_free(small);
	lm_gbuffer_free(g);
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
	return 0;
}
