/* method_local.h -- the methods lm_render calls (private to renderer/).
 *
 * A method reads the job's oracle (gather points and VPLs already set),
 * accumulates columns, and publishes progressive images, all through the
 * job toolkit (job.h), which calls no method back.  It returns 0,
 * -ECANCELED, or a negative errno with job->err set. */
#ifndef LM_METHOD_LOCAL_H
#define LM_METHOD_LOCAL_H

#include "job.h"

/* The rows of MRCS's reduced matrix for `rows` sampled rows: its light
 * probe adds the pseudo-rows of its sketch (mrcs_probe.h). */
size_t lmi_mrcs_reduced_rows(size_t rows);

/* MRCS's rows (method_mrcs.c), completion's too: *R stratified row
 * pixels of the job's seed into pix (lmi_job_pick_rows: room for
 * 2 * rows), and the reduced matrix *reduced (n VPLs x *dim floats,
 * lm_scratch_alloc'd, the caller frees it with lm_scratch_free; NULL when
 * *R is 0) with those rows in the first 3 *R values of each column and
 * the light probe's *D sketch pseudo-rows after them zeroed
 * (mrcs_probe.h adds into them).  Sets stats->rows and stats->t_rows.
 * 0, or a negative errno with the job's err set. */
int lmi_mrcs_rows(struct lmi_job *j, uint32_t *pix, float **reduced, size_t *R, size_t *D,
		  size_t *dim);

/* The shared first image (method_mrcs.c): preview_columns (16) columns
 * drawn in proportion to power, unbiased like every later image, only
 * noisier, published as stage "preview" before any row or clustering.
 * MRCS, LightSlice, visclust and clustvis show it; nothing without a
 * progress callback or with preview_columns < 0.  Leaves the oracle's
 * accumulation dirty: the methods' passes clear it (lmi_job_batches). */
int lmi_method_preview(struct lmi_job *j);

int lmi_method_reference(struct lmi_job *j);
int lmi_method_mrcs(struct lmi_job *j);
int lmi_method_importance(struct lmi_job *j);
int lmi_method_lightslice(struct lmi_job *j);
int lmi_method_visclust(struct lmi_job *j);
int lmi_method_clustvis(struct lmi_job *j);
int lmi_method_lightcuts(struct lmi_job *j);
int lmi_method_completion(struct lmi_job *j);
/* method_pathtrace.c: the ground truth, no VPLs (the job's set is empty) */
int lmi_method_pathtrace(struct lmi_job *j);
/* The clamp's residual of the VPL methods at every gather point
 * (method_pathtrace.c: rays bounce rays each, from seed) into out
 * (gbuf->count * 3, per point, unresolved); nothing (zeros untouched)
 * with dmin or rays 0.  0, -ECANCELED or -ENOMEM. */
int lmi_pathtrace_residual(struct lmi_job *j, int rays, uint64_t seed, float *out);

/* LightSlice's slicing (method_lightslice.c), also completion's: the valid
 * gather points cut by a kd-tree over (position / diagonal, 0.3 normal)
 * into at most S slices; group[i] the slice of point i (0 for invalid
 * ones), *cent 6 floats per slice, *pix the valid points slice by slice,
 * slice s being pix[start[s] .. start[s+1]) (all three malloc'd).  Returns
 * the slice count, or -ENOMEM. */
long lmi_lightslice_slices(const struct lmi_job *j, int S, uint32_t *group, float **cent,
			  uint32_t **pix, uint32_t **start);

/* The importance baseline's sampler (method_importance.c), also the mrcs
 * preview's. */
/* `count` independent draws of a column in proportion to
 * power (CDF and binary search; uniform where all power is 0), each of
 * weight 1 / (count p_j); duplicates are merged by adding their weights.
 * Writes *nout <= min(count, n) distinct indices in increasing order to idx
 * and their weights to weight (caller-owned, room for min(count, n)).
 * Returns 0, -EINVAL (negative or non-finite power, n == 0 with count > 0,
 * n >= 2^32) or -ENOMEM. */
int lmi_importance_sample(const float *power, size_t n, size_t count, uint64_t seed,
			 uint32_t *idx, float *weight, size_t *nout);

#endif
