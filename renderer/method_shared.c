/* method_shared.c -- the exploitation step shared by visclust and clustvis:
 * clusters of VPLs rendered with the visibility of representatives
 * (lm_oracle_add_shared_columns), in a random order, with progressive
 * images.  See method_local.h. */
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>

int lm_job_shared_clusters(struct lm_job *j, const uint32_t *offsets, const uint32_t *members,
			   size_t nclusters, const uint32_t *reps, int nvis, double frac0,
			   double frac1, uint64_t seed)
{
	size_t maxm = 1;
	for (size_t c = 0; c < nclusters; c++)
		if (offsets[c + 1] - offsets[c] > maxm)
			maxm = offsets[c + 1] - offsets[c];
	uint32_t *order = malloc((nclusters ? nclusters : 1) * sizeof(*order));
	float *w = malloc(maxm * 3 * sizeof(*w));
	int rc = 0;
	double last = -INFINITY; /* the first batch publishes at once: a first image early */
	lm_rng rng;
	if (!order || !w) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	lm_rng_seed(&rng, seed, 0x5a4edu);
	lm_rng_permutation(&rng, order, nclusters);
	if ((rc = lm_job_device_acquire(j)) != 0 || (rc = lm_oracle_clear(j->oracle)) != 0)
		goto out;
	for (size_t done = 0; done < nclusters;) {
		size_t c = order[done];
		size_t m = offsets[c + 1] - offsets[c];
		int nv = 0;
		for (int v = 0; v < nvis; v++)
			nv += reps[c * nvis + v] != UINT32_MAX;
		for (size_t k = 0; k < 3 * m && nv; k++)
			w[k] = 1.0f / nv;
		for (int v = 0; v < nvis && m; v++) {
			uint32_t r = reps[c * nvis + v];
			if (r == UINT32_MAX)
				continue;
			rc = lm_oracle_add_shared_columns(j->oracle, r, &members[offsets[c]], w, m);
			if (rc) {
				lm_seterr(j->err, j->errlen, "rendering shared columns failed (%d)", rc);
				goto out;
			}
			j->stats->columns++;
		}
		done++;
		if ((rc = lm_job_column_progress(j, done, nclusters, 1, frac0, frac1, &last)) != 0)
			goto out;
	}
	rc = lm_job_end_pass(j, 1.0f);
out:
	free(order);
	free(w);
	return rc;
}
