/* method_importance.c -- the importance-sampling baseline: per pass,
 * `columns` VPLs drawn in proportion to their power, weight 1 / (count p_j),
 * rendered as columns; passes are averaged while passes or the time limit
 * allow.
 *
 * DESIGN: lmi_importance_sample (method_local.h) is stateless and owns only
 * its scratch; its draws use their own rng stream of the seed, so they do
 * not shift with the other methods' streams.  lmi_method_importance sits on
 * the job toolkit (method_local.h) like every method.
 */
#include "method_local.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

/* The sampler's rng stream (cluster.c's streams are 1, 2, 4, 16 + c: the
 * values, hence the images, are those it had there). */
#define STREAM_IMPORTANCE 3

int lmi_importance_sample(const float *power, size_t n, size_t count, uint64_t seed,
			 uint32_t *idx, float *weight, size_t *nout)
{
	*nout = 0;
	if (count == 0)
		return 0;
	if (n == 0 || n >= UINT32_MAX || !idx || !weight)
		return -EINVAL;
	double *cdf = malloc(n * sizeof(*cdf));
	uint32_t *hits = calloc(n, sizeof(*hits));
	int ret = -ENOMEM;
	if (!cdf || !hits)
		goto out;
	double total = 0;
	for (size_t j = 0; j < n; j++) {
		double p = power ? power[j] : 1.0;
		if (!(p >= 0) || !isfinite(p)) {
			ret = -EINVAL;
			goto out;
		}
		total += p;
		cdf[j] = total;
	}
	int uniform = !(total > 0);
	lm_rng r;
	lm_rng_seed(&r, seed, STREAM_IMPORTANCE);
	for (size_t i = 0; i < count; i++) {
		size_t j;
		if (uniform) {
			j = lm_rng_below(&r, (uint32_t)n);
		} else {
			/* First j with cdf[j] > u: never a zero-power column. */
			double u = lm_rng_double(&r) * total;
			j = lm_cdf_find(cdf, n, u);
			while (j > 0 && power && power[j] == 0)
				j--; /* only if u rounded onto the top */
		}
		hits[j]++;
	}
	size_t o = 0;
	for (size_t j = 0; j < n; j++) {
		if (!hits[j])
			continue;
		double p = uniform ? 1.0 / n : power[j] / total;
		idx[o] = (uint32_t)j;
		weight[o] = (float)(hits[j] / (count * p));
		o++;
	}
	*nout = o;
	ret = 0;
out:
	free(cdf);
	free(hits);
	return ret;
}

/* One pass: `columns` draws in proportion to power, from the pass's seed. */
struct importance_pass {
	float *power;
	size_t n;
	uint32_t *idx;
	float *w;
};

static int importance_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0,
			   double f1)
{
	struct importance_pass *ip = ud;
	size_t nout = 0;
	int rc;
	if (j->vset->count != ip->n || j->fresh) { /* fresh_vpls: this pass's own set */
		float *power = lmi_job_vpl_powers(j);
		if (!power) {
			lm_seterr(j->err, j->errlen, "out of memory");
			return -ENOMEM;
		}
		free(ip->power);
		ip->power = power;
		ip->n = j->vset->count;
	}
	rc = lmi_importance_sample(ip->power, ip->n, (size_t)j->params->columns, seed, ip->idx,
				      ip->w, &nout);
	if (rc != 0) {
		lm_seterr(j->err, j->errlen, "importance sampling failed (%d)", rc);
		return rc;
	}
	return lmi_job_columns(j, ip->idx, ip->w, nout, pass, f0, f1, seed);
}

int lmi_method_importance(struct lmi_job *j)
{
	const struct lm_render_params *p = j->params;
	size_t n = j->vset->count, most = p->fresh_vpls && p->vpls > n ? p->vpls : n;
	size_t m = (size_t)p->columns < most ? (size_t)p->columns : most;
	float *power = lmi_job_vpl_powers(j), *w = malloc((m ? m : 1) * sizeof(float));
	uint32_t *idx = malloc((m ? m : 1) * sizeof(uint32_t));
	int rc;
	if (!power || !w || !idx) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
	} else {
		struct importance_pass ip = { power, n, idx, w };
		rc = lmi_job_passes(j, 0.05, importance_pass, &ip, NULL);
		power = ip.power;
	}
	free(power);
	free(w);
	free(idx);
	return rc;
}
