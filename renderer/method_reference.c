/* method_reference.c -- brute force: the sum of every column, weight 1.
 * Progressive images are partial sums over a random order scaled by
 * total / done (lmi_job_columns); the final image is the exact sum. */
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <stdlib.h>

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
