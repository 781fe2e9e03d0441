/* job.h -- the job toolkit (private to renderer/): one render job's state
 * (struct lmi_job) and what every method does with it -- take and give back
 * the device, report progress, publish progressive images, render passes of
 * weighted or shared columns, run the pass loop, compute rows.
 *
 * Layering: lm_render (render.c) builds the job and calls one method
 * (method_*.c, method_local.h); the methods call this toolkit; the toolkit
 * (job.c) calls the oracle, the G-buffer and util.h, never a method,
 * lm_render, the split or the path tracer's convergence terms (job_split.c
 * and job_truth.c are built on the toolkit: they are reached through the
 * job's plan_columns and pass_start hooks, which lm_render sets).
 * Everything here runs on the job's thread (lm_parallel_for inside is
 * joined before it returns).
 *
 * Errors: functions returning int return 0, -ECANCELED (the host's progress
 * callback asked to stop) or a negative errno with the job's err set. */
#ifndef LM_JOB_H
#define LM_JOB_H

#include "estimate.h"
#include "gbuffer.h"
#include "image.h"
#include "oracle.h"
#include "render_params.h"
#include "util.h"
#include "vpl.h"

#include <stddef.h>
#include <stdint.h>

struct lm_bvh;

struct lmi_job {
	const struct lm_scene *scene;
	const struct lm_bvh *bvh;   /* the scene's (lightcuts traces its own rays) */
	const struct lm_render_params *params; /* resolved */
	const struct lm_vpl_set *vset;
	const struct lm_gbuffer *gbuf;
	struct lm_oracle *oracle;  /* NULL while a lease is given back */
	int held;                 /* the oracle is this job's now */
	int uploaded;             /* without a lease: gather points and VPLs are set */
	struct lm_oracle_stats os0; /* the oracle's counters when last taken */
	struct lm_render_stats *stats;
	lm_progress_fn progress;
	void *ud;
	struct lm_image *image;   /* the published / final image */
	float *scratch;           /* the oracle's accumulation: gbuf->count*3 */
	float *resolved;          /* scratch resolved into pixels: width*height*3 */
	float *emission;          /* the gather points' emission, resolved likewise */
	double *pass_sum;         /* sum of finished passes' images (pixels) */
	struct lm_estimate est;   /* the finished passes' spread (job_error.c) */
	struct lm_image *error_image; /* its per-pixel error, after 2 passes */
	char *err;
	size_t errlen;
	double t_origin;          /* lm_now() from which params->time_limit counts */
	/* Row/column alternation (alternate.c) between passes of the pass
	 * loop: the passes its rounds took the place of (they count against
	 * params->passes), and the seconds they took (not a pass's pace). */
	int round_passes;
	double t_rounds;
	/* the last lmi_job_report's stage and fraction, for lmi_job_poll */
	const char *stage;
	double fraction;
	/* Set by a method whose passes' spread is not its error (completion:
	 * the recovery's bias is the same in every pass): no estimate, no
	 * error image (stats->estimated_error stays -1). */
	int no_estimate;
	/* A split job's plan call (split.h; lm_render sets it from
	 * lmi_job_split_planning): the first pass's columns go to it in
	 * place of the oracle, and what it returns is lmi_job_columns'
	 * (LM_SPLIT_PLANNED once they are handed over).  NULL: rendered.
	 * A hook, so that the toolkit calls nothing of job_split.c, which
	 * is built on it. */
	int (*plan_columns)(struct lmi_job *j, const uint32_t *idx, const float *w, size_t n,
			    int pass, uint64_t seed);
	/* job_truth.c: the pass's own VPL set (fresh_vpls; NULL: the first
	 * set, lm_render's or the host's) and the clamp's residual, the sum
	 * of its batches' pixels (compensate; NULL: none yet) */
	struct lm_vpl_set *fresh;
	double *residual_sum;
	int residual_n;
	/* What lmi_job_passes runs before each pass (lm_render sets it to
	 * job_truth.c's lmi_job_pass_start; NULL: nothing).  A hook, so that
	 * the toolkit calls nothing of job_truth.c, which is built on it. */
	int (*pass_start)(struct lmi_job *j, int pass);
};

/* A cancel check inside a long step, with no change of stage: reports
 * the last stage and fraction again, marked poll (struct lm_progress;
 * nothing before the first report).
 * 0, or -ECANCELED when the host asked the job to stop.  The steps
 * between reports that take seconds on a big image (the oracle's copy of
 * the gather points and VPLs, its accumulation cleared, the job's pixel
 * buffers) call it between them, so a cancel is taken within one step. */
int lmi_job_poll(struct lmi_job *j);

/* The job's pixel buffers (image, scratch, resolved, emission, pass_sum)
 * for its G-buffer, emission resolved; lmi_job_buffers_free frees them
 * (NULL-safe, also after a failed lmi_job_buffers). */
int lmi_job_buffers(struct lmi_job *j);
void lmi_job_buffers_free(struct lmi_job *j);

/* The device: lmi_job_device_acquire (re)takes the oracle, uploading the
 * gather points and VPLs where it is fresh, and does nothing while it is
 * held; lmi_job_cpu_stage reports a stage that needs no device and, with a
 * lease, gives it back meanwhile (call it only between a published image
 * and the next clear of the accumulation).  lmi_job_device_release counts
 * the oracle's shadow maps since it was taken and, with a lease, gives it
 * back (nothing when not held): lm_render's end.  The column helpers below
 * acquire by themselves. */
int lmi_job_device_acquire(struct lmi_job *j);
int lmi_job_cpu_stage(struct lmi_job *j, const char *stage, double fraction);
void lmi_job_device_release(struct lmi_job *j);

/* Reports progress without an image. */
int lmi_job_report(struct lmi_job *j, const char *stage, double fraction);
/* Reads the oracle's accumulation, forms
 *   image = emission + (pass_sum + scale * accumulation) / passes_in_image
 * into j->image and publishes it.  passes_in_image counts the current one. */
int lmi_job_publish(struct lmi_job *j, const char *stage, double fraction, float scale,
		   int passes_in_image, int pass);
/* Adds the current accumulation (times scale) to pass_sum. */
int lmi_job_end_pass(struct lmi_job *j, float scale);

/* After done of n columns of a pass (1-based) whose progress runs from
 * frac0 to frac1: publishes the partial sum scaled by n / done when the
 * progress interval has passed since *last (the first call always does),
 * else reports progress.  Nothing when done == n: the pass ends with
 * lmi_job_end_pass. */
int lmi_job_column_progress(struct lmi_job *j, size_t done, size_t n, int pass, double frac0,
			   double frac1, double *last);

/* Adds one batch of a pass: the caller's items items[0 .. b), rendered
 * into the accumulation (columns counted in stats->columns).  0, or a
 * negative errno with err set. */
typedef int (*lmi_job_batch_fn)(void *ud, struct lmi_job *j, const uint32_t *items, size_t b);
/* One pass over n items: a random order of 0 .. n-1 (seed, stream), the
 * device taken and the accumulation cleared, the order handed to add in
 * batches of at most `batch`, progress after each (lmi_job_column_progress,
 * pass `pass`, frac0 to frac1), and the pass added to pass_sum.  A method
 * that sets the oracle up for its columns takes the device first
 * (lmi_job_device_acquire) and sets it up before calling this. */
int lmi_job_batches(struct lmi_job *j, size_t n, size_t batch, uint64_t seed, uint64_t stream,
		   int pass, double frac0, double frac1, lmi_job_batch_fn add, void *ud);

/* One pass of weighted columns: clears the accumulation, renders
 * idx[0..n) with scalar weights w[0..n) in a random order (from seed), and
 * publishes progressive images -- the partial sum scaled by n / done, an
 * unbiased estimate -- at most every 0.5 s, averaged with the passes
 * already in pass_sum (pass is 1-based).  Progress runs from frac0 to
 * frac1.  Adds the finished pass to pass_sum. */
int lmi_job_columns(struct lmi_job *j, const uint32_t *idx, const float *w, size_t n,
		   int pass, double frac0, double frac1, uint64_t seed);

/* Columns lmi_job_columns renders per oracle call (a split part renders
 * whole batches of them, job_split.c). */
#define LM_JOB_COLUMN_BATCH 16
/* lmi_job_columns' render order of n columns in pass (1-based) from seed:
 * a random permutation into order. */
void lmi_job_column_order(uint64_t seed, int pass, uint32_t *order, size_t n);

/* Split column stages (split.h, job_split.c, over this toolkit).
 * lmi_job_split_planning: whether a job of these (resolved) parameters is
 * a split job's plan call, whose first pass's columns go to the plan
 * instead of the oracle; lm_render then sets the job's plan_columns to
 * lmi_job_split_plan, which hands them over in render order and returns
 * LM_SPLIT_PLANNED (positive: the methods pass it up as they would an
 * error, and lm_render returns 0); lmi_job_split_part renders the part
 * (instead of the method) and, when the host has every part, the final
 * image. */
#define LM_SPLIT_PLANNED 1
int lmi_job_split_planning(const struct lm_render_params *p);
int lmi_job_split_plan(struct lmi_job *j, const uint32_t *idx, const float *w, size_t n,
		      int pass, uint64_t seed);
int lmi_job_split_part(struct lmi_job *j);

/* One pass of clusters with shared visibility (visclust, clustvis):
 * cluster c is members[offsets[c] .. offsets[c+1]), rendered with the
 * visibility of reps[c*nvis .. c*nvis + nvis) (each with weight 1/nvis:
 * the average of nvis shadow maps; nvis >= 1).  Clusters go in a random
 * order with progressive images (partial sum scaled by nclusters / done,
 * unbiased over the order).  Adds the pass to pass_sum. */
int lmi_job_shared_clusters(struct lmi_job *j, const uint32_t *offsets, const uint32_t *members,
			   size_t nclusters, const uint32_t *reps, int nvis, double frac0,
			   double frac1, uint64_t seed);
/* A job of that one pass: lmi_job_shared_clusters from frac0 to 1 with the
 * first pass's seed, then stats->t_columns and stats->passes and the final
 * image published ("done"). */
int lmi_job_shared_pass(struct lmi_job *j, const uint32_t *offsets, const uint32_t *members,
		       size_t nclusters, const uint32_t *reps, int nvis, double frac0);

/* Whether another pass fits (the target error met, lmi_job_error_reached;
 * the pass count; then the time limit counted from the job's origin: a
 * pass starts only if it ends by the deadline at the average pace of the
 * passes so far, which began at t0), and the progress at the start of pass
 * (1-based): lo + (1 - lo) times the share of the pass budget, of the time
 * from t0 to the deadline, or of the passes the estimate says a target
 * error needs, whichever is furthest along. */
int lmi_job_another_pass(const struct lmi_job *j, int done, double t0);
double lmi_job_pass_fraction(const struct lmi_job *j, int pass, double t0, double lo);

/* One pass of a method: render pass `pass` (1-based) with its seed,
 * its progress running from f0 to f1. */
typedef int (*lmi_job_pass_fn)(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0,
			      double f1);
/* The pass loop: passes while lmi_job_another_pass allows, progress from lo
 * to 1, pass seeds seed * 0x9e3779b97f4a7c15 + pass; then stats->t_columns
 * (*t_columns if given, else the loop's wall time), stats->passes,
 * stats->t_pass_max and stats->stopped_by (what ended them), and the
 * final image published ("done").  Returns fn's first error, or
 * lmi_job_publish's result. */
int lmi_job_passes(struct lmi_job *j, double lo, lmi_job_pass_fn fn, void *ud,
		  const double *t_columns);

/* Convergence to the path tracer (job_truth.c).  lmi_job_pass_start:
 * what pass `pass` > 1 of lmi_job_passes starts with -- with fresh_vpls a
 * new, independent VPL set traced and uploaded (j->vset), with
 * compensate one more batch of the clamp's residual (nothing for pass 1).
 * lmi_job_passes reaches it through the job's pass_start hook.
 * lmi_job_compensate: one batch of the residual (compensate bounce rays
 * per gather point), its running mean added to j->emission (lm_render
 * calls it once before the method).  lmi_job_truth_free frees both. */
int lmi_job_pass_start(struct lmi_job *j, int pass);
int lmi_job_compensate(struct lmi_job *j, int pass);
void lmi_job_truth_free(struct lmi_job *j);

/* Rows, for the row-based methods (mrcs, lightslice, visclust). */
/* Each VPL's luminous weight (lm_vpl_luminous_weight); malloc'd, the
 * caller frees it; NULL when out of memory. */
float *lmi_job_vpl_powers(const struct lmi_job *j);
/* One of pixel i's gather points, uniformly (the pixel's own point when
 * it has one sample: nothing drawn). */
uint32_t lmi_job_pick_sample(const struct lm_gbuffer *g, uint32_t i, lm_rng *rng);
/* Stratified row pixels, one random valid gather point per block of
 * pixels (a random pixel, then one of its samples); pix has room for
 * 2*rows.  Returns the count written. */
size_t lmi_job_pick_rows(const struct lmi_job *j, int rows, uint64_t seed, uint32_t *pix);
/* The rows pix[0..R) into the first 3R values of each column of reduced
 * (cluster.h layout), whose columns are dim floats apart, reporting
 * progress "rows" from 0.05 to 0.3.  lmi_job_explore: dim = 3R. */
int lmi_job_explore_stride(struct lmi_job *j, const uint32_t *pix, size_t R, float *reduced,
			  size_t dim);
int lmi_job_explore(struct lmi_job *j, const uint32_t *pix, size_t R, float *reduced);
/* lmi_job_explore_stride with the "rows" progress from f0 to f1. */
int lmi_job_explore_range(struct lmi_job *j, const uint32_t *pix, size_t R, float *reduced,
			 size_t dim, double f0, double f1);

/* The error estimate of the job's passes (job_error.c, estimate.h).
 * lmi_job_error_init allocates it for the job's image (0 or -ENOMEM);
 * lmi_job_error_free frees it (NULL-safe; lmi_job_buffers and
 * lmi_job_buffers_free call both).  lmi_job_error_pass adds the pass in
 * j->resolved (times scale), just finished, and updates
 * stats->estimated_error and j->error_image (lmi_job_end_pass calls it).
 * lmi_job_error_reached says whether params->target_error is met (a
 * target, enough passes for the estimate to be trusted, and an estimate
 * under it with a margin). */
int lmi_job_error_init(struct lmi_job *j);
void lmi_job_error_free(struct lmi_job *j);
void lmi_job_error_pass(struct lmi_job *j, float scale);
int lmi_job_error_reached(const struct lmi_job *j);
/* The stop rule's terms, for the budget that aims at it (budget.c): the
 * passes before a target may stop a render, and the factor the estimate
 * is multiplied by before it is compared with the target after `passes`
 * (>= 2) passes. */
#define LM_TARGET_MIN_PASSES 4
double lmi_job_error_margin(int passes);

#endif
