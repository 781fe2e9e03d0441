/* test_lightcuts.c -- lightcuts (lighttree.h, method_lightcuts.c): with
 * cut_error 0 the image is the reference (every leaf); at the default 2 %
 * most of the Cornell box's pixels are within a few percent of the
 * reference (the distribution is printed); every node's bound is at least
 * the exact unshadowed sum of its members at random gather points, on the
 * Cornell box's VPLs and on random lights of every type with glossy
 * materials; the parameters' defaults, ranges and the 0 that means "every
 * leaf"; the tree cached with its VPL set (one per set, from any number of
 * threads) with each job's representatives drawn as a build with the
 * job's seed would draw them. */
#include "test.h"

#include "bvh.h"
#include "image.h"
#include "lighttree.h"
#include "params.h"
#include "render.h"
#include "scene.h"
#include "shade.h"
#include "util.h"
#include "vpl.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct world {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_vpl_set *v;
};

static void world_close(struct world *w)
{
	lm_vpl_set_free(w->v);
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

static int world_open(struct world *w, size_t nvpl, char *err, size_t errlen)
{
	char path[1024];
	memset(w, 0, sizeof(*w));
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	if (!(w->s = lm_scene_load_file(path, err, errlen)) ||
	    !(w->b = lm_bvh_create(w->s, err, errlen)))
		return -1;
	struct lm_vpl_params vp = { .count = nvpl, .seed = 1 };
	w->v = lm_vpl_trace(w->s, w->b, &vp, err, errlen);
	return w->v ? 0 : -1;
}

static struct lm_image *render(struct world *w, struct lm_render_params p, int size,
			       struct lm_render_stats *st, char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	p.width = p.height = size;
	p.visibility = LM_VIS_RAYTRACE;
	p.vpl_set = w->v;
	p.vpls = w->v->count;
	if (lm_render(w->s, w->b, &p, &img, st, NULL, NULL, err, errlen) != 0)
		return NULL;
	return img;
}

LM_TEST(lightcuts_cut_error_zero_is_the_reference)
{
	char err[512] = "";
	struct world w;
	struct lm_image *ref = NULL, *lc = NULL;
	struct lm_render_stats st;
	int ok = world_open(&w, 600, err, sizeof(err)) == 0;
	if (ok) {
		/* spp 2: the edge pixels' extra gather points too */
		struct lm_render_params pr = { .method = LM_METHOD_REFERENCE, .spp = 2 };
		struct lm_render_params pl = { .method = LM_METHOD_LIGHTCUTS, .spp = 2,
					       .cut_error = 0, .cut_error_set = 1,
					       .max_cut = 1000000 };
		ref = render(&w, pr, 24, NULL, err, sizeof(err));
		lc = ref ? render(&w, pl, 24, &st, err, sizeof(err)) : NULL;
	}
	world_close(&w);
	LM_CHECK(ok && ref && lc, "render failed: %s", err);
	double maxrel = 0;
	size_t exact = 0, n = (size_t)24 * 24 * 3;
	for (size_t k = 0; k < n; k++) {
		double a = lc->rgb[k], r = ref->rgb[k];
		double d = fabs(a - r) / (fabs(r) > 1e-20 ? fabs(r) : 1e-20);
		maxrel = d > maxrel ? d : maxrel;
		exact += a == r;
	}
	LM_NOTE("cut_error 0: %zu of %zu values bit-exact, max relative difference %.2g; "
		"cut size mean %.1f (of %zu VPLs)", exact, n, maxrel, st.cut_mean, st.nvpls);
	LM_CHECK(st.cut_max == st.nvpls && st.cut_mean > st.nvpls - 0.5,
		 "the cut is every leaf (mean %.1f, max %zu of %zu)", st.cut_mean, st.cut_max,
		 st.nvpls);
	LM_CHECK(maxrel < 1e-5, "max relative difference %.3g (summation order only)", maxrel);
	lm_image_free(ref);
	lm_image_free(lc);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

LM_TEST(lightcuts_two_percent_on_cornell)
{
	char err[512] = "";
	struct world w;
	struct lm_image *ref = NULL, *lc = NULL;
	struct lm_render_stats st;
	enum { S = 48 };
	int ok = world_open(&w, 4000, err, sizeof(err)) == 0;
	if (ok) {
		struct lm_render_params pr = { .method = LM_METHOD_REFERENCE, .spp = 1 };
		struct lm_render_params pl = { .method = LM_METHOD_LIGHTCUTS, .spp = 1 };
		ref = render(&w, pr, S, NULL, err, sizeof(err));
		lc = ref ? render(&w, pl, S, &st, err, sizeof(err)) : NULL;
	}
	world_close(&w);
	LM_CHECK(ok && ref && lc, "render failed: %s", err);
	/* Per-pixel relative error of the RGB sum, over pixels with light. */
	double e[S * S];
	size_t n = 0, under2 = 0, under5 = 0; /* under 2 % and 5 % */
	for (size_t p = 0; p < (size_t)S * S; p++) {
		double a = 0, r = 0;
		for (int c = 0; c < 3; c++) {
			a += lc->rgb[3 * p + c];
			r += ref->rgb[3 * p + c];
		}
		if (r <= 1e-6)
			continue;
		e[n] = fabs(a - r) / r;
		under2 += e[n] < 0.02;
		under5 += e[n] < 0.05;
		n++;
	}
	qsort(e, n, sizeof(e[0]), cmp_double);
	double rms = lm_image_rel_rms(lc, ref);
	LM_NOTE("cornell %dx%d, 4000 VPLs, cut_error 0.02: relative RMS %.4f; per-pixel error "
		"median %.4f, 90th %.4f, 99th %.4f, max %.4f; %.1f %% of pixels under 2 %%, "
		"%.1f %% under 5 %%; cut mean %.1f, max %zu, %.1f rays per pixel",
		S, S, rms, e[n / 2], e[n * 9 / 10], e[n * 99 / 100], e[n - 1], 100.0 * under2 / n,
		100.0 * under5 / n, st.cut_mean, st.cut_max, st.rays_per_pixel);
	LM_CHECK(n > (size_t)S * S / 2, "only %zu lit pixels", n);
	LM_CHECK(under5 >= n * 95 / 100, "%zu of %zu pixels under 5 %%", under5, n);
	LM_CHECK(e[n / 2] < 0.02, "median per-pixel error %.4f", e[n / 2]);
	LM_CHECK(st.cut_mean < 0.5 * st.nvpls, "the cut (mean %.1f) is most of the %zu lights",
		 st.cut_mean, st.nvpls);
	lm_image_free(ref);
	lm_image_free(lc);
}

/* Every node's exact sum of unshadowed entries at g, bottom up, into
 * sum (3 per node); returns the number of nodes whose bound is below it
 * in any channel, and the largest ratio sum / bound in *worst. */
static size_t check_bounds(const struct lm_lighttree *t, const struct lm_gather *g, float dmin,
			   double *sum, double *worst, double *tightness, size_t *ntight)
{
	size_t bad = 0;
	/* Children are built after their parent: walking nodes from the last
	 * makes every child's sum ready before its parent's. */
	for (size_t i = t->nnodes; i-- > 0;) {
		const struct lm_lt_node *n = &t->nodes[i];
		if (n->left == LM_LT_LEAF) {
			float out[3], dir[3], dist;
			lm_shade(g, &t->vpls[n->rep], dmin, out, dir, &dist);
			for (int c = 0; c < 3; c++)
				sum[3 * i + c] = out[c];
		} else {
			for (int c = 0; c < 3; c++)
				sum[3 * i + c] = sum[3 * n->left + c] + sum[3 * n->right + c];
		}
	}
	for (int type = 0; type < 3; type++) {
		/* the nodes of each tree: walk it from its root */
		uint32_t stack[128];
		int sp = 0;
		if (t->root[type] != LM_LT_LEAF)
			stack[sp++] = t->root[type];
		while (sp > 0) {
			uint32_t i = stack[--sp];
			const struct lm_lt_node *n = &t->nodes[i];
			float b[3];
			lm_lighttree_bound(t, i, type, g, dmin, b);
			for (int c = 0; c < 3; c++) {
				double s = sum[3 * i + c];
				if (s > b[c]) {
					bad++;
					if (b[c] > 0 && s / b[c] > *worst)
						*worst = s / b[c];
					else if (b[c] <= 0)
						*worst = INFINITY;
				}
				if (c == 0 && s > 0 && n->count > 1) {
					*tightness += log(b[c] / s);
					(*ntight)++;
				}
			}
			if (n->left != LM_LT_LEAF && sp + 2 <= 128) {
				stack[sp++] = n->left;
				stack[sp++] = n->right;
			}
		}
	}
	return bad;
}

static void random_unit(lm_rng *r, float v[3])
{
	do {
		for (int k = 0; k < 3; k++)
			v[k] = 2.0f * lm_rng_float(r) - 1.0f;
	} while (lm_dot(v, v) > 1.0f || lm_dot(v, v) < 1e-4f);
	lm_normalize(v);
}

static void random_gather(lm_rng *r, struct lm_gather *g, float spread)
{
	memset(g, 0, sizeof(*g));
	for (int k = 0; k < 3; k++)
		g->pos[k] = spread * (2.0f * lm_rng_float(r) - 1.0f);
	random_unit(r, g->nrm);
	random_unit(r, g->wo);
	if (lm_dot(g->wo, g->nrm) < 0)
		for (int k = 0; k < 3; k++)
			g->wo[k] = -g->wo[k];
	float rough = 0.2f + 0.8f * lm_rng_float(r), metal = lm_rng_float(r);
	for (int k = 0; k < 3; k++) {
		float base = 0.2f + 0.8f * lm_rng_float(r);
		g->kd[k] = (1 - metal) * base;
		g->ks[k] = lm_rng_float(r) < 0.2f ? 0.0f : 0.04f + (base - 0.04f) * metal;
	}
	g->alpha = lm_roughness_alpha(rough);
}

/* Random lights of every type: oriented ones with glossy lobes, omni
 * (points and spots) and directional, clustered so nodes are tight. */
static struct lm_vpl_set *random_lights(lm_rng *r, size_t n)
{
	struct lm_vpl_set *v = calloc(1, sizeof(*v));
	if (!v || !(v->vpls = calloc(n, sizeof(*v->vpls)))) {
		free(v);
		return NULL;
	}
	v->count = n;
	for (size_t i = 0; i < n; i++) {
		struct lm_vpl *l = &v->vpls[i];
		float u = lm_rng_float(r);
		int type = u < 0.7f ? LM_VPL_ORIENTED : u < 0.85f ? LM_VPL_OMNI : LM_VPL_DIRECTIONAL;
		l->type = (float)type;
		float centre = (float)(i % 7) - 3.0f;
		for (int k = 0; k < 3; k++) {
			l->pos[k] = centre + 0.5f * (2.0f * lm_rng_float(r) - 1.0f);
			l->power[k] = 0.1f + lm_rng_float(r);
		}
		random_unit(r, l->nrm);
		l->cos_outer = -2.0f;
		if (type == LM_VPL_ORIENTED) {
			float rough = 0.2f + 0.8f * lm_rng_float(r);
			random_unit(r, l->wi);
			if (lm_dot(l->wi, l->nrm) < 0)
				for (int k = 0; k < 3; k++)
					l->wi[k] = -l->wi[k];
			for (int k = 0; k < 3; k++) {
				l->kd[k] = 0.5f * lm_rng_float(r);
				l->ks[k] = lm_rng_float(r) < 0.5f ? 0.0f : 0.5f * lm_rng_float(r);
			}
			l->alpha = lm_roughness_alpha(rough);
		} else if (type == LM_VPL_OMNI && lm_rng_float(r) < 0.5f) {
			l->cos_outer = 0.5f;
			l->cos_inner = 0.8f;
		}
	}
	return v;
}

LM_TEST(lightcuts_bounds_are_conservative)
{
	char err[512] = "";
	struct world w;
	lm_rng r;
	lm_rng_seed(&r, 25, 1);
	int ok = world_open(&w, 3000, err, sizeof(err)) == 0;
	struct lm_vpl_set *rnd = random_lights(&r, 3000);
	struct lm_lighttree *tc = ok ? lm_lighttree_build(w.v, lm_scene_diagonal(w.s), 1, err,
							   sizeof(err)) : NULL;
	struct lm_lighttree *tr = rnd ? lm_lighttree_build(rnd, 10.0f, 2, err, sizeof(err)) : NULL;
	double *sum = malloc((2 * 3000 + 1) * 3 * sizeof(double));
	size_t bad = 0, points = 0, nodes = 0, ntight = 0;
	double worst = 0, tight = 0;
	if (ok && tc && tr && sum) {
		float dmin = lm_scene_default_dmin(w.s);
		for (int k = 0; k < 300; k++, points++) {
			struct lm_gather g;
			/* inside the box [-1, 1]^3 (cornell's scale) and around the
			 * random clusters, dmin small and large */
			random_gather(&r, &g, k < 150 ? 1.0f : 4.0f);
			const struct lm_lighttree *t = k < 150 ? tc : tr;
			float dm = k % 3 == 0 ? 0.5f : dmin;
			bad += check_bounds(t, &g, dm, sum, &worst, &tight, &ntight);
			nodes += t->nnodes;
		}
	}
	LM_CHECK(ok && tc && tr && sum, "setup failed: %s", err);
	LM_NOTE("%zu gather points, %zu node bounds x 3 channels: %zu below the exact sum "
		"(worst ratio %.4g); geometric mean bound / exact sum %.3g", points, nodes, bad,
		worst, ntight ? exp(tight / ntight) : 0.0);
	LM_CHECK(bad == 0, "%zu bounds below the exact sum (worst sum/bound %.6g)", bad, worst);
	free(sum);
	lm_lighttree_free(tc);
	lm_lighttree_free(tr);
	lm_vpl_set_free(rnd);
	world_close(&w);
}

struct cached_call {
	const struct lm_vpl_set *v;
	float diag;
	const struct lm_lighttree *got;
};

static void *call_cached(void *arg)
{
	struct cached_call *c = arg;
	char err[128];
	c->got = lm_lighttree_cached(c->v, c->diag, err, sizeof(err));
	return NULL;
}

/* Whether rep[k] lies in node k's subtree, for every node (a walk that
 * carries each node's leaves' range up: children are built after their
 * parent, leaves hold their own light). */
static int reps_are_members(const struct lm_lighttree *t, const uint32_t *rep)
{
	for (size_t k = 0; k < t->nnodes; k++) {
		uint32_t stack[128];
		int sp = 0, found = 0;
		stack[sp++] = (uint32_t)k;
		while (sp > 0 && !found) {
			const struct lm_lt_node *n = &t->nodes[stack[--sp]];
			if (n->left == LM_LT_LEAF)
				found = n->rep == rep[k];
			else if (sp + 2 <= 128) {
				stack[sp++] = n->left;
				stack[sp++] = n->right;
			}
		}
		if (!found)
			return 0;
	}
	return 1;
}

LM_TEST(lightcuts_tree_cached_with_the_set)
{
	char err[512] = "";
	struct world w;
	int ok = world_open(&w, 600, err, sizeof(err)) == 0;
	LM_CHECK(ok, "setup: %s", err);
	float diag = lm_scene_diagonal(w.s);
	/* four threads ask a fresh set at once: one tree, kept in the set */
	struct cached_call calls[4];
	pthread_t th[4];
	for (int i = 0; i < 4; i++) {
		calls[i] = (struct cached_call){ w.v, diag, NULL };
		pthread_create(&th[i], NULL, call_cached, &calls[i]);
	}
	for (int i = 0; i < 4; i++)
		pthread_join(th[i], NULL);
	const struct lm_lighttree *t = calls[0].got;
	int same = t != NULL;
	for (int i = 1; i < 4; i++)
		same = same && calls[i].got == t;
	LM_CHECK(same && w.v->tree == t && lm_lighttree_cached(w.v, diag, err, sizeof(err)) == t,
		 "not one tree per set");
	/* a job's draw with seed s is the build's with seed s */
	struct lm_lighttree *b7 = lm_lighttree_build(w.v, diag, 7, err, sizeof(err));
	uint32_t *r7 = malloc(t->nnodes * sizeof(uint32_t)), *r8 = malloc(t->nnodes * sizeof(uint32_t));
	LM_CHECK(b7 && r7 && r8 && b7->nnodes == t->nnodes, "build: %s", err);
	lm_lighttree_draw_reps(t, 7, r7);
	lm_lighttree_draw_reps(t, 8, r8);
	size_t differ7 = 0, differ8 = 0;
	for (size_t k = 0; k < t->nnodes; k++) {
		differ7 += r7[k] != b7->nodes[k].rep;
		differ8 += r8[k] != r7[k];
	}
	int members = reps_are_members(t, r7) && reps_are_members(t, r8);
	LM_NOTE("%zu nodes; seed 8 draws %zu other representatives than seed 7", t->nnodes, differ8);
	lm_lighttree_free(b7);
	free(r7);
	free(r8);
	LM_CHECK(differ7 == 0, "%zu representatives differ from the build's with the same seed", differ7);
	LM_CHECK(differ8 > 0, "another seed draws the same representatives");
	LM_CHECK(members, "a representative outside its node");
	/* a render on the cached tree is the render on a fresh set's */
	struct lm_render_params p = { .method = LM_METHOD_LIGHTCUTS, .seed = 3 };
	struct lm_render_stats st;
	struct lm_image *a = render(&w, p, 24, &st, err, sizeof(err));
	struct lm_vpl_set *cached = w.v;
	struct lm_vpl_params vp = { .count = 600, .seed = 1 };
	w.v = lm_vpl_trace(w.s, w.b, &vp, err, sizeof(err));
	struct lm_image *b = w.v ? render(&w, p, 24, &st, err, sizeof(err)) : NULL;
	int equal = a && b && !memcmp(a->rgb, b->rgb, sizeof(float) * 3 * 24 * 24);
	lm_image_free(a);
	lm_image_free(b);
	lm_vpl_set_free(cached);
	world_close(&w);
	LM_CHECK(equal, "the cached tree's image differs from a fresh set's: %s", err);
}

LM_TEST(lightcuts_parameters)
{
	char err[256] = "";
	const struct lm_param *ce = lm_param_find("cut_error"), *mc = lm_param_find("max_cut");
	const struct lm_param *opt = lm_param_find_option("--cut-error");
	LM_CHECK(ce && mc && opt == ce && lm_param_find_option("--max-cut") == mc,
		 "cut_error and max_cut in the table, with their options");
	struct lm_render_params p = { .method = LM_METHOD_LIGHTCUTS };
	LM_CHECK(lm_render_params_resolve(&p, NULL, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(fabsf(p.cut_error - 0.02f) < 1e-7f && p.max_cut == 1000,
		 "defaults 0.02 and 1000, got %g and %d", p.cut_error, p.max_cut);
	struct lm_render_params z = { .method = LM_METHOD_LIGHTCUTS };
	double v;
	LM_CHECK(lm_param_parse(ce, "0", "--cut-error", &v, err, sizeof(err)) == 0, "%s", err);
	lm_param_set(&z, ce, v);
	LM_CHECK(lm_render_params_resolve(&z, NULL, err, sizeof(err)) == 0 && z.cut_error == 0,
		 "a stored 0 stays 0 (every leaf), got %g", z.cut_error);
	LM_CHECK(lm_param_parse(ce, "1.5", "--cut-error", &v, err, sizeof(err)) != 0 &&
			 strstr(err, "out of range"),
		 "1.5 refused: '%s'", err);
	LM_CHECK(lm_param_parse(mc, "0", "--max-cut", &v, err, sizeof(err)) != 0,
		 "max_cut 0 refused");
	LM_CHECK(lm_method_parse("lightcuts") == LM_METHOD_LIGHTCUTS &&
			 !strcmp(lm_method_name(LM_METHOD_LIGHTCUTS), "lightcuts"),
		 "method name");
}
