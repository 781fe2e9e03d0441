/* budget.h -- the automatic budget (rows, columns) of an MRCS render with a
 * target error: a first guess from the target (lm_budget_auto), then the
 * scene's own figure (the pilot: budget.c has the rule and its figures).
 *
 * The pilot, inside lmi_method_mrcs when the columns were not given:
 *   1. lm_budget_holdout: h more rows (another seed's stratified pixels),
 *      kept out of the clustering;
 *   2. after the clustering at the first guess, lm_budget_pilot: the exact
 *      variance of one pass at those rows (every cluster's draw
 *      probabilities, cluster.h) gives the pass's expected relative RMS
 *      error on this scene and image; from it the columns whose first
 *      passes reach the target, and a re-clustering at that count where
 *      the time it saves (the passes' columns, timed by the rows' rays)
 *      is more than the clustering costs; once more at most.
 * Runs on the job's thread. */
#ifndef LM_BUDGET_H
#define LM_BUDGET_H

#include "render_params.h"

#include <stddef.h>

struct lmi_job;
struct lm_clustering;

/* For an MRCS job with target_error > 0: sets rows and columns that are
 * 0 (not given) from the target alone, and budget_auto where it set the
 * columns (the pilot may then change them); anything else is left as it
 * is.  Call before the defaults are filled (lm_render_params_resolve
 * does). */
void lm_budget_auto(struct lm_render_params *p);

/* A render or job that names no method: MRCS, and, unless the target
 * error was given (target_given; 0 then means none), the default target
 * error of params.c's table ("target_error"'s def), so that
 * lm_budget_auto picks the rows and columns not given.  Call before
 * lm_render_params_resolve.  The CLI and the job parser both call it. */
void lm_budget_default_method(struct lm_render_params *p, int target_given);

/* The CPU time a reference (brute-force) render of p would take on
 * `threads` threads with ray visibility: every pixel against every VPL,
 * at LM_REFERENCE_RAY_NS CPU nanoseconds a shadow ray and its shading
 * (measured: budget.c).  The supersampled edges' extra gather points are
 * not counted, so it is a low estimate.  p resolved. */
double lm_budget_reference_seconds(const struct lm_render_params *p, int threads);
#define LM_REFERENCE_RAY_NS 30.0

/* The hold-out rows: h gather points' rows (lm_oracle_rows' layout, h x n
 * x 3) and their emission, with the pixels they stand for (those whose
 * first point is valid) and the image's emission's squared norm. */
struct lm_budget_holdout {
	float *rows;
	float *base;         /* h x 3: emission at those points */
	size_t h, n;
	double valid_pixels; /* pixels whose first point is valid */
	double emission_sq;  /* sum over the image of emission^2 */
};

#define LM_BUDGET_HOLDOUT_INIT { 0 }

/* Hold-out rows for a job of `rows` rows (a quarter of them, 16..64). */
size_t lm_budget_holdout_count(size_t rows);

/* Computes h hold-out rows of job j into *ho (the device must be held:
 * lmi_job_device_acquire).  0, or a negative errno with j's err set. */
int lm_budget_holdout(struct lmi_job *j, size_t h, struct lm_budget_holdout *ho);
void lm_budget_holdout_free(struct lm_budget_holdout *ho);

/* The expected relative RMS error of one pass of clustering cl (drawn as
 * lm_cluster_representatives draws) on the image, estimated at the
 * hold-out rows: sum of the clusters' exact variances over the image's
 * squared norm.  -1 where it cannot tell (no hold-out row, no light). */
double lm_budget_pass_error(const struct lm_budget_holdout *ho, const struct lm_clustering *cl,
			    const float *reduced, size_t dim, const float *power);

/* What the pilot knows after one clustering of `columns` clusters. */
struct lm_budget_probe {
	double target;     /* the job's target error */
	double columns;    /* clusters of that clustering */
	double pass_error; /* lm_budget_pass_error of it */
	double alpha;      /* how the pass error falls with columns: e ~ C^-alpha */
	double t_cluster;  /* seconds that clustering took */
	double t_column;   /* seconds one column takes over the image */
};

/* The rule: the columns whose LM_TARGET_MIN_PASSES passes reach the
 * target (with the stop rule's margin, job_error.c), when re-clustering
 * at that count costs less than the passes it saves; else
 * probe->columns.  Pure function (tests call it). */
size_t lm_budget_columns(const struct lm_budget_probe *probe);

/* Re-clusters into `columns` clusters (the caller's clustering call,
 * with its progress and cancel) into *out. */
typedef int (*lm_budget_cluster_fn)(void *ud, size_t columns, struct lm_clustering *out);

/* The pilot: *cl (clustered at stats->clusters columns in t_cluster
 * seconds) is measured at the hold-out rows and replaced by a clustering
 * at lm_budget_columns' count where that differs (at most twice, the
 * second time with the exponent the first two measured).  Sets
 * stats->budget_pass_error and stats->budget_clusterings.  0, or
 * cluster's error. */
int lm_budget_pilot(struct lmi_job *j, const struct lm_budget_holdout *ho, const float *reduced,
		    size_t dim, const float *power, double t_cluster, lm_budget_cluster_fn cluster,
		    void *ud, struct lm_clustering *cl);

#endif
