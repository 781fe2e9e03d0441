/* harness.h -- the measuring harness of the benchmarks: the scene with
 * one VPL set (every bench), a full reference of that set read or
 * rendered once (bench_error, bench_seeds), the progress watch of the
 * first CPU second under 5, 2 and 1 % true error (bench_budget,
 * bench_error), for bench_budget and bench_completion the exact truth at
 * K random pixels and the reference's CPU time from a share of its
 * columns, the error without the worst 1 % of pixels beside the relative
 * RMS error, the process's CPU clock, and the one verdict on a published
 * image's finished passes (bench_finished_passes: only those are scored,
 * by bench_completion and by the levels watch).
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

/* The error without the worst 1 % of pixels (issue 36: on grandcentral
 * the brightest 0.1 % of the reference's pixels hold 52 % of its squared
 * norm, so the relative RMS error swings between seeds where this does
 * not).  Over n pixels with squared error se[i] = sum over RGB of
 * (image - reference)^2 and squared norm rn[i] = sum over RGB of
 * reference^2: drop the max(1, floor(n / 100 + 0.5)) pixels of largest
 * se (ties: the lower index first, as bench/error_tail.py's stable sort;
 * its Python round differs only where n / 100 ends in exactly .5), then
 * sqrt(sum se / sum rn) over the pixels left (0 where that rn sum is 0;
 * 0 for n < 2; a NaN se counts as the largest; -1 out of memory).  *rms
 * (if not NULL): the same over all n pixels. */
double bench_trimmed_error(const double *se, const double *rn, size_t n, double *rms);
/* bench_trimmed_error at the truth's pixels (each draw a pixel, as
 * truth_error counts them) and over the whole image against a full
 * reference; -1 on a size mismatch or out of memory. */
double truth_error_trimmed(const struct truth *t, const struct lm_image *img);
double image_error_trimmed(const struct lm_image *img, const struct lm_image *ref);

/* The finished passes a published image holds, the one verdict of the
 * benches (bench_levels_progress, bench_equal_time_text, bench_completion's
 * times to an error): an image published inside pass `pass`
 * (lm_progress.pass, 0 for an mrcs preview) holds pass - 1 finished passes
 * (averaged with pass's done share scaled by n / done); a final image
 * (final 1: lm_render's image, or the progress report of stage "done"
 * that lmi_job_passes publishes at the end with the pass count) all
 * `pass` of them, at least 1.  0: none, the image must not be scored. */
int bench_finished_passes(int pass, int final);

/* The first CPU second at which a published image that holds a finished
 * pass (bench_finished_passes >= 1: pass 2 on, or the "done" image; not a
 * first pass's nor an mrcs preview) is under each of bench_levels' true
 * errors (5, 2 and 1 %): against the truth t, or with t NULL against the
 * full reference ref.  Counted from t0 (cpu_now at the render's start;
 * reached -1 until then), without the CPU time the measuring took
 * (excluded).  The caller's progress_interval -1: an image after every
 * batch.  An image inside pass k >= 2 still holds pass k's done share at
 * weight 1 / k. */
extern const double bench_levels[3];
struct levels_watch {
	const struct truth *t;
	const struct lm_image *ref;
	double t0, excluded, reached[3];
};
/* A progress callback (ud: a struct levels_watch); never cancels. */
int bench_levels_progress(void *ud, const struct lm_progress *p);
/* Appends to buf " (E without the 1 % of pixels of largest squared
 * error)", E the trimmed
 * error (bench_trimmed_error), or nothing where trim < 0. */
void bench_trim_text(double trim, char *buf, size_t len);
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
	double trim;    /* its error without the worst 1 % of pixels
			 * (truth_error_trimmed), -1: not printed */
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
 * what the comparison says of it: "at T CPU s true E (E1 without the
 * 1 % of pixels of largest squared error)" for a final image (the parenthesis where trim >= 0);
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
