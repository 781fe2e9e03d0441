/* test_alternate.c -- row/column alternation (alternate.h): at equal
 * shadow rays it is no worse than passes alone beyond noise, and its
 * image is unbiased (the mean over seeds converges to the reference).
 *
 * Equal budgets are counted, never timed: the alternated render runs
 * first, and passes alone then get the passes that spend at least the
 * shadow rays it spent (rows: one ray per VPL; columns: one per gather
 * point), so the comparison does not depend on the machine's load (the
 * decisions inside alternation use measured seconds; which rounds ran
 * can vary, the equality of budgets cannot). */
#include "test.h"

#include "bvh.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

struct world {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_vpl_set *v;
	struct lm_image *ref;
	struct lm_render_params p; /* the MRCS job, seed, passes and alternate aside */
};

static int world_open(struct world *w, const char *scene, int W, int H, size_t nvpl, int rows,
		      int columns, char *err, size_t errlen)
{
	memset(w, 0, sizeof(*w));
	if (!(w->s = lm_scene_open(scene, NULL, err, errlen)) ||
	    !(w->b = lm_bvh_create(w->s, err, errlen)))
		return -1;
	struct lm_vpl_params vp = { .count = nvpl, .seed = 1 };
	if (!(w->v = lm_vpl_trace(w->s, w->b, &vp, err, errlen)))
		return -1;
	w->p = (struct lm_render_params){ .method = LM_METHOD_REFERENCE, .width = W, .height = H,
					  .spp = 1, .seed = 1, .visibility = LM_VIS_RAYTRACE,
					  .vpl_set = w->v, .vpls = w->v->count, .threads = 2,
					  .preview_columns = -1 };
	if (lm_render(w->s, w->b, &w->p, &w->ref, NULL, NULL, NULL, err, errlen) != 0)
		return -1;
	w->p.method = LM_METHOD_MRCS;
	w->p.rows = rows;
	w->p.columns = columns;
	return 0;
}

static void world_close(struct world *w)
{
	lm_image_free(w->ref);
	lm_vpl_set_free(w->v);
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

/* One render; its true error, its stats.  NULL image: err set. */
static struct lm_image *render(const struct world *w, uint64_t seed, int passes, int alternate,
			       struct lm_render_stats *st, char *err, size_t errlen)
{
	struct lm_render_params p = w->p;
	p.alternate_min_rounds = alternate > 1 ? alternate - 1 : 0;
	alternate = alternate > 0;
	struct lm_image *img = NULL;
	p.seed = seed;
	p.passes = passes;
	p.alternate = alternate;
	if (lm_render(w->s, w->b, &p, &img, st, NULL, NULL, err, errlen) != 0)
		return NULL;
	return img;
}

/* Shadow rays of a render: rows x VPLs + columns x gather points. */
static double rays(const struct lm_render_stats *st)
{
	return (double)st->rows * st->nvpls + (double)st->columns * st->gather_points;
}

/* Over `seeds` seeds: alternation with `passes` passes, then passes
 * alone with at least its shadow rays; the paired difference of their
 * true errors must not be above noise (three standard errors: temple's
 * errors are heavy-tailed over 6 seeds). */
static void equal_rays(const char *scene, int W, int H, size_t nvpl, int rows, int columns,
		       int passes, int seeds)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, scene, W, H, nvpl, rows, columns, err, sizeof(err)) == 0, "%s: %s",
		 scene, err);
	double ea = 0, ep = 0, sd = 0, sdd = 0;
	int with_rounds = 0;
	for (int s = 0; s < seeds; s++) {
		struct lm_render_stats sa, sp;
		uint64_t seed = 501 + (uint64_t)s;
		struct lm_image *a = render(&w, seed, passes, 1, &sa, err, sizeof(err));
		LM_CHECK(a, "%s alternate: %s", scene, err);
		double first_rows = sa.alternate_steps ? sa.alternate_step[0].rows : (double)sa.rows;
		double left = rays(&sa) - first_rows * sa.nvpls;
		int peq = (int)ceil(left / ((double)sa.clusters * sa.gather_points) - 1e-9);
		struct lm_image *b = render(&w, seed, peq, 0, &sp, err, sizeof(err));
		LM_CHECK(b, "%s passes: %s", scene, err);
		LM_CHECK(rays(&sp) >= rays(&sa), "%s seed %d: passes alone %.0f rays, fewer than %.0f",
			 scene, s, rays(&sp), rays(&sa));
		double e1 = lm_image_rel_rms(a, w.ref), e2 = lm_image_rel_rms(b, w.ref);
		lm_image_free(a);
		lm_image_free(b);
		ea += e1 / seeds;
		ep += e2 / seeds;
		sd += (e1 - e2);
		sdd += (e1 - e2) * (e1 - e2);
		with_rounds += sa.row_rounds > 0;
		LM_NOTE("%s seed %d: alternate %zu rounds %zu rows %zu passes err %.4f; passes alone %d err %.4f",
			scene, s, sa.row_rounds, sa.rows, sa.passes, e1, peq, e2);
	}
	double md = sd / seeds, var = (sdd - seeds * md * md) / (seeds - 1);
	double se = sqrt(var > 0 ? var / seeds : 0);
	LM_NOTE("%s %dx%d, %zu VPLs, %d+%d, %d passes, %d seeds: mean true error alternate %.4f, passes alone at equal rays %.4f (paired difference %.4f +- %.4f); rounds in %d seeds",
		scene, W, H, nvpl, rows, columns, passes, seeds, ea, ep, md, se, with_rounds);
	LM_CHECK(md <= 3 * se, "%s: alternation's mean error %.4f is above passes alone's %.4f by more than noise (%.4f)",
		 scene, ea, ep, 3 * se);
	world_close(&w);
}

LM_TEST(alternate_no_worse_at_equal_rays_cornell)
{
	equal_rays("cornell", 32, 32, 2000, 40, 100, 16, 6);
}

LM_TEST(alternate_no_worse_at_equal_rays_temple)
{
	equal_rays("temple", 40, 30, 2000, 40, 100, 16, 6);
}

/* The mean of N alternated renders converges to the reference as N
 * grows (1/sqrt(N) of one render's error when unbiased; render.c's MRCS
 * unbiasedness test takes the same bound).  Rounds draw rows from the
 * passes' own error image and recluster: a bias there (a sketch or a
 * weight not rescaled for the new rows) would stop the mean short.
 * Two rounds are forced (the figures may say none at this size), so
 * every render has three clusterings. */
LM_TEST(alternate_is_unbiased)
{
	char err[512] = "";
	struct world w;
	const int N = 20;
	LM_CHECK(world_open(&w, "cornell", 32, 32, 400, 20, 30, err, sizeof(err)) == 0, "%s", err);
	struct lm_image *mean = lm_image_create(32, 32);
	LM_CHECK(mean, "out of memory");
	double single = 0;
	int with_rounds = 0;
	for (int s = 0; s < N; s++) {
		struct lm_render_stats st;
		struct lm_image *img = render(&w, 300 + (uint64_t)s, 8, 3, &st, err, sizeof(err));
		LM_CHECK(img, "alternate: %s", err);
		for (size_t k = 0; k < (size_t)32 * 32 * 3; k++)
			mean->rgb[k] += img->rgb[k] / N;
		single += lm_image_rel_rms(img, w.ref) / N;
		with_rounds += st.row_rounds == 2;
		lm_image_free(img);
	}
	double e = lm_image_rel_rms(mean, w.ref);
	LM_NOTE("cornell 32x32, 400 VPLs, 20+30 rows doubled twice, 8 passes: single error %.4f, mean of %d %.4f (1/sqrt(N) = %.3f of single); two rounds in %d",
		single, N, e, 1 / sqrt((double)N), with_rounds);
	LM_CHECK(with_rounds == N, "two rounds ran in only %d of %d renders", with_rounds, N);
	LM_CHECK(e < 0.32 * single, "mean of %d alternated images %.4f is not converging (single %.4f)",
		 N, e, single);
	lm_image_free(mean);
	world_close(&w);
}

/* Alternation is MRCS's: another method is refused by name. */
LM_TEST(alternate_refused_off_mrcs)
{
	char err[256] = "";
	struct lm_render_params p = { .method = LM_METHOD_IMPORTANCE, .alternate = 1 };
	LM_CHECK(lm_render_params_resolve(&p, NULL, err, sizeof(err)) == -EINVAL, "accepted");
	LM_CHECK(strstr(err, "alternate"), "message: %s", err);
}
