/* job_truth.c -- what the VPL methods' passes add to converge to a path
 * tracer's image (issue 37): a fresh, independent VPL set every pass
 * (fresh_vpls) and the clamp's residual (compensate); see job.h.
 *
 * DESIGN
 *   Fresh sets.  Pass 1 renders the job's set (the host's or the one
 *   lm_render traced from the seed); pass k > 1 traces a new one from
 *   seed ^ k * 0x9e3779b97f4a7c15 with the job's count, sky and bounces,
 *   and hands it to the oracle.  Every pass is then an estimate of the
 *   infinite-VPL limit (given the clamp and the bounce rule), not of one
 *   set's image, so the passes' mean converges there and their spread
 *   measures the set's noise too.  Only the methods whose pass needs
 *   nothing but the set use it (reference, importance); render_params.c
 *   refuses it for the others (rows and clusterings belong to one set).
 *
 *   The residual.  lmi_pathtrace_residual's per-point estimate, resolved
 *   into pixels; the job keeps the running mean of every batch in
 *   residual_sum / residual_n and adds it to j->emission, which every
 *   published image adds: one batch before the method (so a one-pass
 *   method has it), one more at the start of every later pass, so the
 *   compensation converges with the passes too.  Its noise is not in the
 *   passes' error estimate.
 */
#include "job.h"
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

/* The trace's cancel check between its batches (vpl.h): the job's poll. */
static int trace_poll(void *ud, double fraction)
{
	(void)fraction;
	return lmi_job_poll(ud) != 0;
}

static int fresh_set(struct lmi_job *j, int pass)
{
	const struct lm_render_params *p = j->params;
	struct lm_vpl_params vp = { .count = p->vpls,
				    .seed = p->seed ^ (uint64_t)pass * 0x9e3779b97f4a7c15ull,
				    .sky = p->sky, .max_bounces = p->bounces, .poll = trace_poll,
				    .poll_ud = j };
	double t = lm_now();
	struct lm_vpl_set *v = lm_vpl_trace(j->scene, j->bvh, &vp, j->err, j->errlen);
	if (!v)
		return errno == ECANCELED ? -ECANCELED : -EINVAL; /* the poll stopped it */
	lm_vpl_set_free(j->fresh);
	j->fresh = v;
	j->vset = v;
	j->stats->t_vpls += lm_now() - t;
	int rc = lmi_job_device_acquire(j);
	if (rc == 0 && (rc = lm_oracle_set_vpls(j->oracle, v->vpls, v->count)) != 0)
		lm_seterr(j->err, j->errlen, "uploading pass %d's VPLs failed (%d)", pass, rc);
	return rc;
}

int lmi_job_compensate(struct lmi_job *j, int pass)
{
	const struct lm_render_params *p = j->params;
	size_t npix = (size_t)j->gbuf->width * j->gbuf->height * 3;
	if (p->compensate <= 0 || p->method == LM_METHOD_PATHTRACE)
		return 0;
	double t = lm_now();
	if (!j->residual_sum && !(j->residual_sum = calloc(npix, sizeof(double)))) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	float *pt = calloc(j->gbuf->count * 3, sizeof(float));
	if (!pt) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	int rc = lmi_pathtrace_residual(j, p->compensate,
					p->seed * 0x2545f4914f6cdd1dull + 0xc1a3u + (uint64_t)pass, pt);
	if (rc == 0) {
		lm_gbuffer_resolve(j->gbuf, pt, j->resolved);
		int n = j->residual_n;
		for (size_t k = 0; k < npix; k++) {
			double old = n ? j->residual_sum[k] / n : 0.0;
			j->residual_sum[k] += j->resolved[k];
			j->emission[k] += (float)(j->residual_sum[k] / (n + 1) - old);
		}
		j->residual_n = n + 1;
	}
	free(pt);
	j->stats->t_compensate += lm_now() - t;
	return rc;
}

int lmi_job_pass_start(struct lmi_job *j, int pass)
{
	int rc = 0;
	if (pass <= 1)
		return 0;
	if (j->params->fresh_vpls && (rc = fresh_set(j, pass)) != 0)
		return rc;
	return lmi_job_compensate(j, pass);
}

void lmi_job_truth_free(struct lmi_job *j)
{
	lm_vpl_set_free(j->fresh);
	free(j->residual_sum);
	j->fresh = NULL;
	j->residual_sum = NULL;
	j->residual_n = 0;
}
