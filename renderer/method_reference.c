/* method_reference.c -- brute force: the sum of every column, weight 1.
 * Progressive images are partial sums over a random order scaled by
 * total / done (lmi_job_columns); the final image is the exact sum.
 * With fresh_vpls, passes (lmi_job_passes) each sum every column of
 * their own VPL set (job_truth.c), and the image is their mean. */
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <stdlib.h>

/* One pass of fresh_vpls: every column of the pass's set. */
static int reference_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0,
			  double f1)
{
	uint32_t *idx = ud;
	size_t n = j->vset->count;
	float *w = malloc((n ? n : 1) * sizeof(*w));
	if (!w) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	for (size_t k = 0; k < n; k++) {
		idx[k] = (uint32_t)k;
		w[k] = 1.0f;
	}
	int rc = lmi_job_columns(j, idx, w, n, pass, f0, f1, seed);
	free(w);
	return rc;
}

int lmi_method_reference(struct lmi_job *j)
{
	size_t n = j->vset->count;
	uint32_t *idx = malloc((n ? n : 1) * sizeof(*idx));
	float *w = malloc((n ? n : 1) * sizeof(*w));
	int rc;
	double t0 = lm_now();
	if (!idx || !w) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	if (j->params->fresh_vpls) {
		uint32_t *all = realloc(idx, (j->params->vpls > n ? j->params->vpls : n) *
						     sizeof(*idx) + sizeof(*idx));
		if (!all) {
			lm_seterr(j->err, j->errlen, "out of memory");
			rc = -ENOMEM;
			goto out;
		}
		idx = all;
		rc = lmi_job_passes(j, 0.05, reference_pass, idx, NULL);
		goto out;
	}
	for (size_t k = 0; k < n; k++) {
		idx[k] = (uint32_t)k;
		w[k] = 1.0f;
	}
	rc = lmi_job_columns(j, idx, w, n, 1, 0.05, 1.0, j->params->seed);
	j->stats->t_columns = lm_now() - t0;
	j->stats->passes = 1;
	if (rc == 0)
		rc = lmi_job_publish(j, "done", 1.0, 0.0f, 1, 1);
out:
	free(idx);
	free(w);
	return rc;
}
