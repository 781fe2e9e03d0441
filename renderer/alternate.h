/* alternate.h -- row/column alternation for MRCS (private to
 * method_mrcs.c and alternate.c; the notes' open problem "row / column
 * alternation", issue 24 item 3).
 *
 * Between passes of an MRCS render, the next seconds go either to more
 * columns (another pass of the current clustering) or to more rows: new
 * rows drawn where the current clustering's per-pixel error is, then a
 * new clustering of the grown reduced matrix, from scratch.  Which one:
 * whichever the measured figures say lowers the estimated error more by
 * the horizon (alternate.c says how).  The passes stay equal-weight
 * averaged, so the image stays unbiased and estimate.h's variance
 * estimate stays valid (alternate.c, "Why unbiased").
 *
 * The caller hands over its first clustering and reduced matrix; the
 * rounds replace them (freeing what they replace), and the caller frees
 * what is there at the end (lm_clustering_release, lm_scratch_free). */
#ifndef LM_ALTERNATE_H
#define LM_ALTERNATE_H

#include "cluster.h"
#include "job.h"

#include <stddef.h>

struct lm_alternate_mrcs {
	struct lm_clustering *cl; /* the current clustering (in, replaced by rounds) */
	float *reduced;           /* lm_scratch_alloc'd, cluster.h layout with the
				   * probe's sketch after the rows (replaced by rounds) */
	size_t R, D, dim;         /* rows, sketch pseudo-rows, 3 (R + D) */
	const float *power;       /* the clustering's light weights (the probe's mix) */
	double t_rows;            /* seconds the R rows took */
	double t_cluster;         /* seconds the clustering call took */
};

/* The pass loop of an MRCS render with alternation (lmi_job_passes with
 * a decision after the second pass of each clustering, and a round of
 * rows and clustering where it says so); progress from lo to 1.  Fills
 * stats->row_rounds and stats->alternate_step[] besides what
 * lmi_job_passes fills.  Returns 0, -ECANCELED, or a negative errno with
 * the job's err set; *m holds the current clustering and matrix either
 * way. */
int lm_alternate_passes(struct lmi_job *j, struct lm_alternate_mrcs *m, double lo);

#endif
