/* harness.h -- the measuring harness of the benchmarks: the scene with
 * one VPL set (every bench), a full reference of that set read or
 * rendered once (bench_error, bench_seeds), the progress watch of the
 * first CPU second under 5, 2 and 1 % true error (bench_budget,
 * bench_error), for bench_budget and bench_completion the exact truth at
 * K random pixels and the reference's CPU time from a share of its
 * columns, the process's CPU clock, and bench_completion's verdict on an
 * equal-time image (only finished passes are scored).
 *
 * The truth is the reference at K random pixels, exactly: every gather
 * point of those pixels against every VPL (the oracle's rows, summed over
 * the VPLs, resolved with the G-buffer's weights as the renderer resolves,
 * emission added), so the true relative RMS error of an image is
 * estimated from those pixels' squared errors and norms (a ratio
 * estimator; truth_error gives its standard error by the delta method).
 * The reference's time is that of its first share f of the VPLs' columns,
 * rendered as method_reference renders them, times 1 / f.  The VPLs are
 * traced once, with seed 1, and every render of a bench uses that set.
 * Ray visibility throughout.
 *
 * Layering: the library only; a bench's main drives.  struct bench_setup
 * owns everything it points at (bench_setup_close frees it).
 */
#ifndef LM_BENCH_HARNESS_H
#define LM_BENCH_HARNESS_H

#include "bvh.h"
#include "gbuffer.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "vpl.h"

#include <stddef.h>
#include <stdint.h>

/* CPU seconds of the process, all threads. */
double cpu_now(void);

/* The scene (a built-in name or a file), its BVH and p->vpls VPLs traced
 * with seed 1, which every render of a bench shares: p->vpl_set is set to
 * them.  Returns 0, or -1 with err set (what was made is in the out
 * pointers, NULL the rest: the caller frees them either way). */
int bench_scene_open(const char *name, struct lm_render_params *p, struct lm_scene **scene,
		     struct lm_bvh **bvh, struct lm_vpl_set **vpls, char *err, size_t errlen);

/* Frees what bench_scene_open made (any may be NULL). */
void bench_scene_close(struct lm_scene *scene, struct lm_bvh *bvh, struct lm_vpl_set *vpls);

/* The reference of p's VPL set (p->vpl_set, from bench_scene_open): read
 * from path when that file exists, else rendered (method reference, p's
 * size and oracle; p's target error and alternation off, which the
 * reference has not) and, when path is not NULL, written there
 * uncompressed (a ZIP round trip of some images read back NaNs: issue
 * 24's closing note).  *t_cpu and *t_wall (either may be NULL): the
 * render's CPU seconds (cpu_now) and wall seconds, -1 when it was read.
 * Returns the image (lm_image_free), or NULL with err set. */
struct lm_image *bench_reference(const struct lm_scene *scene, const struct lm_bvh *bvh,
				 const struct lm_render_params *p, const char *path,
				 double *t_cpu, double *t_wall, char *err, size_t errlen);

/* The reference at k pixels: their indices and RGB values. */
struct truth {
	size_t k;
	uint32_t *pix;
	double *rgb; /* 3k */
};

/* The relative RMS error of img at the truth's pixels; *se (if not NULL)
 * its standard error. */
double truth_error(const struct truth *t, const struct lm_image *img, double *se);

/* The first CPU second at which a published image of a pass (not an mrcs
 * preview) is under each of bench_levels' true errors (5, 2 and 1 %):
 * against the truth t, or with t NULL against the full reference ref.
 * Counted from t0 (cpu_now at the render's start; reached -1 until then),
 * without the CPU time the measuring took (excluded).  Every published
 * image counts, a pass's unfinished ones too (the caller's
 * progress_interval -1: one after every batch). */
extern const double bench_levels[3];
struct levels_watch {
	const struct truth *t;
	const struct lm_image *ref;
	double t0, excluded, reached[3];
};
/* A progress callback (ud: a struct levels_watch); never cancels. */
int bench_levels_progress(void *ud, const struct lm_progress *p);
/* A CPU time as an 8-character column, "-" where it is negative (not
 * reached). */
void bench_print_time(double t);

/* An equal-time image, as a watch saw it: a progressive method's image is
 * scored only where it is made of finished passes.  Inside pass k the
 * renderer publishes the k - 1 finished passes averaged with pass k's
 * done share scaled by n / done, which on grandcentral (local lights, a
 * cluster's spot in x n / done or out) read 141-506 % in an unfinished
 * first pass (bench/TUNING.md, "Why grandcentral reads over 100 %"): that
 * measures how far the pass had got, not the method.  A render's final
 * image is all finished passes (lm_render_stats.passes of them). */
struct equal_time {
	int pass;       /* lm_progress.pass it was published in (0: an mrcs
			 * preview; -1: no image by the equal time) */
	int final;      /* 1: the render's final image */
	double t, err;  /* its CPU seconds and true error */
	double budget;  /* the equal time, CPU seconds */
	double t_start; /* CPU seconds at its pass's first image (-1: unknown) */
	double t_end;   /* CPU seconds at that pass's end: the next pass's first
			 * image or the final one (-1: not within the run) */
	double share;   /* the share of its pass done as the method counts
			 * (lightcuts' rows), or -1: by CPU time from t_start
			 * and t_end where both are known */
};

/* The finished passes e stands for: every pass of a final image, else
 * pass - 1 (0: none, and the image must not be scored).  Writes to buf
 * what the comparison says of it: "at T CPU s true E" for a final image;
 * for an unfinished pass with passes finished before it, the last of them
 * (the caller renders those passes again for their image); with none,
 * "no finished pass by the equal time" and how much of the first pass was
 * done -- no error figure. */
int bench_equal_time_text(const struct equal_time *e, char *buf, size_t len);

struct bench_setup {
	struct lm_scene *scene;
	struct lm_bvh *bvh;
	struct lm_vpl_set *vpls;
	struct lm_gbuffer *gbuf;
	struct lm_render_params resolved; /* the request's, resolved */
	struct truth truth;
	double t_truth;  /* CPU seconds the truth took */
	double t_ref;    /* the reference's CPU seconds, extrapolated */
	double rays_ref; /* its shadow rays: VPLs x gather points */
};

/* Opens the scene, traces p->vpls VPLs (seed 1; p->vpl_set is set to
 * them), builds the G-buffer at p's size and the truth at k pixels, and
 * times the reference from its first share ref_fraction of columns.
 * Returns 0, or -1 with err set (*b then holds what was made: close it). */
int bench_setup_open(struct bench_setup *b, const char *scene, struct lm_render_params *p,
		     size_t k, double ref_fraction, char *err, size_t errlen);
void bench_setup_close(struct bench_setup *b);

#endif
