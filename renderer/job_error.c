/* job_error.c -- the job's error estimate: every finished pass goes into
 * the estimator (estimate.h), whose figure reaches the stats, every
 * progressive update and the target_error test of the pass loop.
 *
 * DESIGN: the job toolkit calls lmi_job_error_pass once per finished pass
 * (lmi_job_end_pass), with the pass's own image in j->resolved; methods
 * with one pass leave the estimate at -1.  Runs on the job's thread.
 */
#include "job.h"

#include <errno.h>
#include <math.h>

/* LM_TARGET_MIN_PASSES (job.h), the passes before target_error may stop
 * a render: the estimate from 2 or 3 passes is itself too noisy to stop on
 * (its spread: bench/TUNING.md, "Error estimate"). */
/* Stopping at the first pass whose estimate is under the target picks the
 * passes whose estimate happens to read low: the true error is then over
 * the target about half the time.  So the estimate must be under the
 * target with a margin that shrinks as passes add degrees of freedom to
 * the variance estimate: est * (1 + TARGET_MARGIN / sqrt(passes - 1)) <
 * target (the figures behind it: bench/TUNING.md). */
#define TARGET_MARGIN 0.8

int lmi_job_error_init(struct lmi_job *j)
{
	size_t n = (size_t)j->gbuf->width * j->gbuf->height * 3;
	j->error_image = lm_image_create(j->gbuf->width, j->gbuf->height);
	if (!j->error_image || lm_estimate_init(&j->est, n) != 0) {
		lmi_job_error_free(j);
		return -ENOMEM;
	}
	j->stats->estimated_error = -1;
	return 0;
}

void lmi_job_error_free(struct lmi_job *j)
{
	lm_estimate_release(&j->est);
	lm_image_free(j->error_image);
	j->error_image = NULL;
}

void lmi_job_error_pass(struct lmi_job *j, float scale)
{
	if (j->no_estimate)
		return;
	lm_estimate_add(&j->est, j->resolved, scale);
	j->stats->estimated_error = lm_estimate_error(&j->est, j->emission);
	if (j->est.passes >= 2)
		lm_estimate_error_image(&j->est, j->error_image->rgb);
}

int lmi_job_error_reached(const struct lmi_job *j)
{
	double e = j->stats->estimated_error;
	if (j->params->target_error <= 0 || j->est.passes < LM_TARGET_MIN_PASSES || e < 0)
		return 0;
	return e * lmi_job_error_margin(j->est.passes) < j->params->target_error;
}

double lmi_job_error_margin(int passes)
{
	return 1 + TARGET_MARGIN / sqrt(passes > 1 ? passes - 1.0 : 1.0);
}
