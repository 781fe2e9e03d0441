/* method_reference.c -- brute force: the sum of every column.
 *
 * Columns are taken in a random order (from the job's seed) and each
 * progressive image is the partial sum scaled by total / done, an unbiased
 * estimate of the final image rather than a dark partial sum.  The final
 * image is the exact sum. */
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <stdlib.h>

#define BATCH 64

int lm_method_reference(struct lm_job *j)
{
	size_t n = j->vset->count;
	uint32_t *order = malloc((n ? n : 1) * sizeof(*order));
	float *w = malloc(BATCH * 3 * sizeof(float));
	int rc = 0;
	double t0 = lm_now(), last = t0;
	if (!order || !w) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	for (size_t k = 0; k < BATCH * 3; k++)
		w[k] = 1.0f;
	lm_rng rng;
	lm_rng_seed(&rng, j->params->seed, 0x5eed0001u);
	for (size_t k = 0; k < n; k++)
		order[k] = (uint32_t)k;
	for (size_t k = n; k > 1; k--) {
		uint32_t r = lm_rng_below(&rng, (uint32_t)k);
		uint32_t tmp = order[k - 1];
		order[k - 1] = order[r];
		order[r] = tmp;
	}
	for (size_t done = 0; done < n;) {
		size_t b = n - done < BATCH ? n - done : BATCH;
		if ((rc = lm_oracle_add_columns(j->oracle, &order[done], w, b)) != 0) {
			lm_seterr(j->err, j->errlen, "rendering columns failed (%d)", rc);
			goto out;
		}
		done += b;
		double now = lm_now();
		double frac = 0.05 + 0.95 * (double)done / n;
		if (done < n && now - last > 0.5) {
			last = now;
			rc = lm_job_publish(j, "columns", frac, (float)n / done, 1, 1);
		} else if (done < n) {
			rc = lm_job_report(j, "columns", frac);
		}
		if (rc)
			goto out;
	}
	j->stats->t_columns = lm_now() - t0;
	j->stats->columns = n;
	j->stats->passes = 1;
	rc = lm_job_publish(j, "done", 1.0, 1.0f, 1, 1);
out:
	free(order);
	free(w);
	return rc;
}
