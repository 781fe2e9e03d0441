/* split.h -- one render's column stage split into parts that any host
 * renders (the farm's "split": N jobs), whose sum is the unsplit image.
 *
 * Three calls of lm_render with params->split set:
 *   plan   (part = LM_SPLIT_PLAN): VPLs, G-buffer, rows, clustering and
 *          representatives as usual; where the column stage begins, the
 *          method's columns in their render order with their weights
 *          (struct lm_split_plan: small, 8 bytes a column) go to
 *          split->planned, and lm_render returns 0 without rendering a
 *          column (*out: the last progressive image, the preview).
 *   part k (0 <= k < parts): VPLs, G-buffer and oracle only (no rows, no
 *          clustering); renders part k of the plan -- whole batches of the
 *          render order, batches [kB/N, (k+1)B/N) of B -- publishing
 *          progressive images that each estimate the whole image (the
 *          part's partial sum scaled by all columns / columns done: the
 *          render order is a random permutation, so any set of its
 *          positions is a uniformly random subset of the columns, and the
 *          estimate is unbiased); then hands its partial accumulation to
 *          split->finished.  If finished returns 1 with every part's
 *          partial (this part was the last to arrive), lm_render adds
 *          them in part order and forms the final image from that sum
 *          exactly as the unsplit render forms it from its own; else *out
 *          is the part's last estimate.
 * Combining the estimates of parts in flight: sum_k d_k E_k / sum_k d_k
 * over the parts that published (E_k its latest estimate, d_k its columns
 * done) is unbiased too (a mix of unbiased estimates with weights fixed
 * by progress, not by the pixels), and is the partial sum of every part
 * scaled by all columns / all columns done.
 *
 * Why the image is the unsplit one: a part renders the same batches, in
 * the same order and grouping, as the unsplit pass does, so each batch
 * adds the same doubles; the raytrace oracle keeps a compensated sum
 * (oracle.h), so a sum of parts equals the whole sum to about 2^-100 of
 * its value, and rounds to the same floats unless the exact sum lies
 * within that distance of a rounding boundary (test_split checks bit for
 * bit).  The shadow-map oracle accumulates in float on the GPU, where the
 * order matters: it cannot load a sum (lm_oracle_load_sum), so a job with
 * shadow-map visibility renders whole (planned is not called).
 *
 * Which jobs split: those whose column stage is one pass of weighted
 * columns (lmi_job_columns): mrcs, importance and reference, with passes 1
 * and no time limit (further passes draw new representatives from the
 * previous ones' time, and a time limit makes the pass count depend on a
 * clock).  lightslice weighs every column per slice, visclust and
 * clustvis render shared clusters (their plans would be the slices' or
 * clusters' member lists, 100k entries, not a few hundred), and
 * lightcuts has no columns; they render whole: planned is not called and
 * the plan call renders the job as usual.
 *
 * Threads: the callbacks run on lm_render's thread.  Ownership: what a
 * callback receives is valid during the call; what finished returns in
 * *all must stay valid until lm_render returns. */
#ifndef LM_SPLIT_H
#define LM_SPLIT_H

#include "params.h"

#include <stddef.h>
#include <stdint.h>

#define LM_SPLIT_PLAN (-1)
/* LM_SPLIT_MAX, the most parts: the table's limit of "split" (params.h) */

struct lm_render_params;

struct lm_split_plan {
	uint32_t n;            /* columns, in render order */
	uint32_t nvpls;        /* of the VPL set the plan indexes */
	uint32_t *idx;         /* n VPL indices */
	float *w;              /* n weights */
	/* the plan call's stats, for the final image's (render.h) */
	uint64_t rows, clusters;
	double cluster_cost, t_rows, t_clustering, t_vpls, t_gbuffer;
};

/* A part's accumulation: count values (gather points x 3), each the
 * compensated sum hi + lo. */
struct lm_split_partial {
	size_t count;
	double *hi, *lo;
};

struct lm_split {
	int parts;             /* 2 .. LM_SPLIT_MAX */
	int part;              /* LM_SPLIT_PLAN or 0 .. parts - 1 */
	const struct lm_split_plan *plan; /* for a part */
	/* plan: 0, or a negative errno (the render fails with it) */
	int (*planned)(void *ud, const struct lm_split_plan *plan);
	/* part: 1 with all[0 .. parts) filled (mine among them), 0 when
	 * parts are still missing, or a negative errno */
	int (*finished)(void *ud, const struct lm_split_partial *mine,
			const struct lm_split_partial **all);
	void *ud;
};

/* Whether a job with these resolved parameters (visibility resolved)
 * splits; why (may be NULL) says why not. */
int lm_split_applies(const struct lm_render_params *p, char *why, size_t whylen);

/* Columns [*c0, *c1) of a plan of n columns that part k of parts renders. */
void lm_split_range(uint32_t n, int parts, int k, uint32_t *c0, uint32_t *c1);

/* The transport encodings (a host stores them where other hosts find
 * them): a magic, a format version, then the fields in this machine's
 * byte order.  pack returns a malloc'd buffer (*len bytes), NULL when
 * out of memory; unpack fills *out with malloc'd arrays (release with
 * lm_split_plan_release / lm_split_partial_release) or returns -EINVAL
 * with err naming what is wrong. */
void *lm_split_plan_pack(const struct lm_split_plan *p, size_t *len);
int lm_split_plan_unpack(const void *buf, size_t len, struct lm_split_plan *out, char *err,
			 size_t errlen);
void lm_split_plan_release(struct lm_split_plan *p);
void *lm_split_partial_pack(const struct lm_split_partial *p, size_t *len);
int lm_split_partial_unpack(const void *buf, size_t len, struct lm_split_partial *out,
			    char *err, size_t errlen);
void lm_split_partial_release(struct lm_split_partial *p);

#endif
