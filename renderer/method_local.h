/* method_local.h -- what lm_render hands a method (private to renderer/).
 *
 * A method reads the job's oracle (gather points and VPLs already set),
 * accumulates columns, and publishes progressive images through
 * lm_job_publish.  It returns 0, -ECANCELED, or a negative errno with
 * job->err set. */
#ifndef LM_METHOD_LOCAL_H
#define LM_METHOD_LOCAL_H

#include "gbuffer.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "vpl.h"

struct lm_job {
	const struct lm_scene *scene;
	const struct lm_render_params *params; /* resolved */
	const struct lm_vpl_set *vset;
	const struct lm_gbuffer *gbuf;
	struct lm_oracle *oracle;
	struct lm_render_stats *stats;
	lm_progress_fn progress;
	void *ud;
	struct lm_image *image;   /* the published / final image */
	float *scratch;           /* width*height*3 */
	double *pass_sum;         /* sum of finished passes' images */
	char *err;
	size_t errlen;
};

/* Reports progress without an image.  Returns -ECANCELED if asked to stop. */
int lm_job_report(struct lm_job *j, const char *stage, double fraction);
/* Reads the oracle's accumulation, forms
 *   image = emission + (pass_sum + scale * accumulation) / passes_in_image
 * into j->image and publishes it.  passes_in_image counts the current one.
 * Returns -ECANCELED if asked to stop. */
int lm_job_publish(struct lm_job *j, const char *stage, double fraction, float scale,
		   int passes_in_image, int pass);
/* Adds the current accumulation (times scale) to pass_sum. */
int lm_job_end_pass(struct lm_job *j, float scale);

/* One pass of weighted columns: clears the accumulation, renders
 * idx[0..n) with scalar weights w[0..n) in a random order (from rng), and
 * publishes progressive images -- the partial sum scaled by n / done, an
 * unbiased estimate -- at most every 0.5 s, averaged with the passes
 * already in pass_sum (pass is 1-based).  Progress runs from frac0 to
 * frac1.  Adds the finished pass to pass_sum.  Returns 0, -ECANCELED or a
 * negative errno with the job's err set. */
int lm_job_columns(struct lm_job *j, const uint32_t *idx, const float *w, size_t n,
		   int pass, double frac0, double frac1, uint64_t seed);

int lm_method_reference(struct lm_job *j);
int lm_method_mrcs(struct lm_job *j);
int lm_method_importance(struct lm_job *j);

#endif
