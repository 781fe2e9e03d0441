/* job_split.c -- a job's column stage in parts (split.h): the plan handed
 * over where lmi_job_columns would begin, a part's columns rendered from a
 * plan, and the parts' sum turned into the final image.
 *
 * DESIGN: the plan is the render order lmi_job_columns would use (the same
 * seeded permutation), so a part's batches are the unsplit pass's; the
 * final image goes through the toolkit's own lmi_job_end_pass and
 * lmi_job_publish once the oracle holds the parts' sum (lm_oracle_load_sum),
 * so it is formed exactly as the unsplit one.  Above the toolkit (job.c):
 * it calls the toolkit, and the toolkit reaches lmi_job_split_plan only
 * through the job's plan_columns hook, which lm_render sets.  Runs on the
 * job's thread.
 */
#include "job.h"
#include "split.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

int lm_split_applies(const struct lm_render_params *p, char *why, size_t whylen)
{
	const char *no = NULL;
	if (p->method != LM_METHOD_MRCS && p->method != LM_METHOD_IMPORTANCE &&
	    p->method != LM_METHOD_REFERENCE)
		no = "only mrcs, importance and reference split (one pass of weighted columns)";
	else if (p->passes != 1 || p->time_limit > 0)
		no = "a split job renders one pass (passes 1, no time_limit)";
	else if (p->visibility != LM_VIS_RAYTRACE)
		no = "only raytrace visibility splits (shadow maps accumulate in float on the "
		     "GPU, where a sum of parts differs from the whole)";
	if (no)
		lm_seterr(why, whylen, "%s", no);
	return no == NULL;
}

void lm_split_range(uint32_t n, int parts, int k, uint32_t *c0, uint32_t *c1)
{
	uint64_t b = ((uint64_t)n + LM_JOB_COLUMN_BATCH - 1) / LM_JOB_COLUMN_BATCH;
	uint64_t b0 = b * (uint64_t)k / (uint64_t)parts, b1 = b * (uint64_t)(k + 1) / (uint64_t)parts;
	*c0 = (uint32_t)(b0 * LM_JOB_COLUMN_BATCH);
	*c1 = (uint32_t)(b1 * LM_JOB_COLUMN_BATCH < n ? b1 * LM_JOB_COLUMN_BATCH : n);
	if (*c0 > *c1)
		*c0 = *c1;
}

int lmi_job_split_planning(const struct lm_render_params *p)
{
	const struct lm_split *s = p->split;
	return s && s->part == LM_SPLIT_PLAN && lm_split_applies(p, NULL, 0);
}

int lmi_job_split_plan(struct lmi_job *j, const uint32_t *idx, const float *w, size_t n,
		      int pass, uint64_t seed)
{
	const struct lm_split *s = j->params->split;
	struct lm_split_plan pl = {
		.n = (uint32_t)n, .nvpls = (uint32_t)j->vset->count,
		.rows = j->stats->rows, .clusters = j->stats->clusters,
		.cluster_cost = j->stats->cluster_cost, .t_rows = j->stats->t_rows,
		.t_clustering = j->stats->t_clustering, .t_vpls = j->stats->t_vpls,
		.t_gbuffer = j->stats->t_gbuffer,
	};
	uint32_t *order = malloc((n ? n : 1) * sizeof(*order));
	pl.idx = malloc((n ? n : 1) * sizeof(*pl.idx));
	pl.w = malloc((n ? n : 1) * sizeof(*pl.w));
	int rc = -ENOMEM;
	if (!order || !pl.idx || !pl.w || n > UINT32_MAX) {
		lm_seterr(j->err, j->errlen, "out of memory for the split plan");
		goto out;
	}
	lmi_job_column_order(seed, pass, order, n);
	for (size_t k = 0; k < n; k++) {
		pl.idx[k] = idx[order[k]];
		pl.w[k] = w[order[k]];
	}
	if ((rc = s->planned(s->ud, &pl)) != 0) {
		lm_seterr(j->err, j->errlen, "storing the split plan failed (%d)", rc);
		goto out;
	}
	rc = LM_SPLIT_PLANNED;
out:
	free(order);
	free(pl.idx);
	free(pl.w);
	return rc;
}

/* *hi + *lo += x compensated (as the raytrace oracle adds). */
static inline void sum_add(double *hi, double *lo, double x)
{
	double s = *hi + x, bp = s - *hi;
	*lo += (*hi - (s - bp)) + (x - bp);
	*hi = s;
}

/* The parts' sum, in part order, into the oracle; then the final image as
 * the unsplit pass forms it (lmi_job_end_pass, lmi_job_publish "done"). */
static int reduce(struct lmi_job *j, const struct lm_split_partial **all, int parts, size_t count)
{
	const struct lm_split_plan *pl = j->params->split->plan;
	double *hi = calloc(count ? count : 1, sizeof(*hi)), *lo = calloc(count ? count : 1,
									  sizeof(*lo));
	int rc = -ENOMEM;
	if (!hi || !lo) {
		lm_seterr(j->err, j->errlen, "out of memory for the split sum");
		goto out;
	}
	for (int k = 0; k < parts; k++) {
		if (!all[k] || all[k]->count != count) {
			lm_seterr(j->err, j->errlen, "split part %d: %zu values, expected %zu", k,
				  all[k] ? all[k]->count : 0, count);
			rc = -EINVAL;
			goto out;
		}
		for (size_t v = 0; v < count; v++) {
			sum_add(&hi[v], &lo[v], all[k]->hi[v]);
			lo[v] += all[k]->lo[v];
		}
	}
	if ((rc = lm_oracle_load_sum(j->oracle, hi, lo)) != 0 || (rc = lmi_job_end_pass(j, 1.0f))) {
		lm_seterr(j->err, j->errlen, "loading the split sum failed (%d)", rc);
		goto out;
	}
	j->stats->columns = pl->n;
	j->stats->passes = 1;
	j->stats->rows = pl->rows;
	j->stats->clusters = pl->clusters;
	j->stats->cluster_cost = pl->cluster_cost;
	j->stats->t_rows = pl->t_rows;
	j->stats->t_clustering = pl->t_clustering;
	rc = lmi_job_publish(j, "done", 1.0, 0.0f, 1, 1);
out:
	free(hi);
	free(lo);
	return rc;
}

/* Part k's columns, its estimates published; its partial handed over. */
static int render_part(struct lmi_job *j, uint32_t c0, uint32_t c1)
{
	const struct lm_split *s = j->params->split;
	const struct lm_split_plan *pl = s->plan;
	uint32_t m = c1 - c0;
	float bw[LM_JOB_COLUMN_BATCH * 3];
	double last = -INFINITY, t0 = lm_now();
	int rc;
	if ((rc = lmi_job_device_acquire(j)) != 0 || (rc = lm_oracle_clear(j->oracle)) != 0)
		return rc;
	for (uint32_t done = c0; done < c1;) {
		uint32_t b = c1 - done < LM_JOB_COLUMN_BATCH ? c1 - done : LM_JOB_COLUMN_BATCH;
		for (uint32_t k = 0; k < b; k++)
			bw[3 * k] = bw[3 * k + 1] = bw[3 * k + 2] = pl->w[done + k];
		if ((rc = lm_oracle_add_columns(j->oracle, &pl->idx[done], bw, b)) != 0) {
			lm_seterr(j->err, j->errlen, "rendering columns failed (%d)", rc);
			return rc;
		}
		done += b;
		j->stats->columns += b;
		/* the estimate of the whole image: scaled by n / done of this
		 * part; its progress is this part's share done */
		if (done < c1 && (rc = lmi_job_column_progress(j, done - c0, pl->n, 1, 0.0,
							      (double)pl->n / m, &last)) != 0)
			return rc;
	}
	j->stats->t_columns = lm_now() - t0;
	if (m && (rc = lmi_job_publish(j, "columns", 1.0, (float)pl->n / m, 1, 1)) != 0)
		return rc;
	return 0;
}

int lmi_job_split_part(struct lmi_job *j)
{
	const struct lm_split *s = j->params->split;
	const struct lm_split_plan *pl = s->plan;
	char why[160];
	size_t count = j->gbuf->count * 3;
	struct lm_split_partial mine = { count, NULL, NULL };
	const struct lm_split_partial **all = NULL;
	uint32_t c0, c1;
	int rc = -EINVAL;
	if (!lm_split_applies(j->params, why, sizeof(why))) {
		lm_seterr(j->err, j->errlen, "split: %s", why);
		return -EINVAL;
	}
	if (!pl || s->parts < 2 || s->parts > LM_SPLIT_MAX || s->part < 0 || s->part >= s->parts ||
	    !s->finished) {
		lm_seterr(j->err, j->errlen, "split: part %d of %d without a plan", s->part,
			  s->parts);
		return -EINVAL;
	}
	if (pl->nvpls != j->vset->count) {
		lm_seterr(j->err, j->errlen, "split: the plan indexes %u VPLs, this job has %zu",
			  pl->nvpls, j->vset->count);
		return -EINVAL;
	}
	for (uint32_t k = 0; k < pl->n; k++)
		if (pl->idx[k] >= pl->nvpls || !isfinite(pl->w[k])) {
			lm_seterr(j->err, j->errlen, "split: the plan's column %u is bad", k);
			return -EINVAL;
		}
	lm_split_range(pl->n, s->parts, s->part, &c0, &c1);
	if ((rc = render_part(j, c0, c1)) != 0)
		return rc;
	mine.hi = malloc((count ? count : 1) * sizeof(double));
	mine.lo = malloc((count ? count : 1) * sizeof(double));
	all = calloc((size_t)s->parts, sizeof(*all));
	if (!mine.hi || !mine.lo || !all) {
		lm_seterr(j->err, j->errlen, "out of memory for the split part");
		rc = -ENOMEM;
		goto out;
	}
	if ((rc = lm_oracle_read_sum(j->oracle, mine.hi, mine.lo)) != 0) {
		lm_seterr(j->err, j->errlen, "reading the part's sum failed (%d)", rc);
		goto out;
	}
	rc = s->finished(s->ud, &mine, all);
	if (rc < 0) {
		lm_seterr(j->err, j->errlen, "storing split part %d failed (%d)", s->part, rc);
		goto out;
	}
	rc = rc == 1 ? reduce(j, all, s->parts, count) : 0;
out:
	free(mine.hi);
	free(mine.lo);
	free(all);
	return rc;
}

/* --- transport --- */

#define PLAN_MAGIC "LMSPLAN1"
#define PART_MAGIC "LMSPART1"

struct plan_head {
	char magic[8];
	uint32_t n, nvpls;
	uint64_t rows, clusters;
	double cluster_cost, t_rows, t_clustering, t_vpls, t_gbuffer;
};

void *lm_split_plan_pack(const struct lm_split_plan *p, size_t *len)
{
	struct plan_head h = { .n = p->n, .nvpls = p->nvpls, .rows = p->rows,
			       .clusters = p->clusters, .cluster_cost = p->cluster_cost,
			       .t_rows = p->t_rows, .t_clustering = p->t_clustering,
			       .t_vpls = p->t_vpls, .t_gbuffer = p->t_gbuffer };
	memcpy(h.magic, PLAN_MAGIC, 8);
	*len = sizeof(h) + (size_t)p->n * (sizeof(uint32_t) + sizeof(float));
	char *b = malloc(*len);
	if (!b)
		return NULL;
	memcpy(b, &h, sizeof(h));
	memcpy(b + sizeof(h), p->idx, (size_t)p->n * sizeof(uint32_t));
	memcpy(b + sizeof(h) + (size_t)p->n * sizeof(uint32_t), p->w, (size_t)p->n * sizeof(float));
	return b;
}

int lm_split_plan_unpack(const void *buf, size_t len, struct lm_split_plan *out, char *err,
			 size_t errlen)
{
	struct plan_head h;
	memset(out, 0, sizeof(*out));
	if (len < sizeof(h) || memcmp(buf, PLAN_MAGIC, 8)) {
		lm_seterr(err, errlen, "not a split plan of this format (%s)", PLAN_MAGIC);
		return -EINVAL;
	}
	memcpy(&h, buf, sizeof(h));
	if (len != sizeof(h) + (size_t)h.n * (sizeof(uint32_t) + sizeof(float))) {
		lm_seterr(err, errlen, "split plan: %zu bytes for %u columns", len, h.n);
		return -EINVAL;
	}
	*out = (struct lm_split_plan){ .n = h.n, .nvpls = h.nvpls, .rows = h.rows,
				       .clusters = h.clusters, .cluster_cost = h.cluster_cost,
				       .t_rows = h.t_rows, .t_clustering = h.t_clustering,
				       .t_vpls = h.t_vpls, .t_gbuffer = h.t_gbuffer };
	out->idx = malloc((h.n ? h.n : 1) * sizeof(uint32_t));
	out->w = malloc((h.n ? h.n : 1) * sizeof(float));
	if (!out->idx || !out->w) {
		lm_split_plan_release(out);
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	const char *b = buf;
	memcpy(out->idx, b + sizeof(h), (size_t)h.n * sizeof(uint32_t));
	memcpy(out->w, b + sizeof(h) + (size_t)h.n * sizeof(uint32_t), (size_t)h.n * sizeof(float));
	return 0;
}

void lm_split_plan_release(struct lm_split_plan *p)
{
	free(p->idx);
	free(p->w);
	p->idx = NULL;
	p->w = NULL;
}

void *lm_split_partial_pack(const struct lm_split_partial *p, size_t *len)
{
	uint64_t n = p->count;
	*len = 8 + sizeof(n) + 2 * p->count * sizeof(double);
	char *b = malloc(*len);
	if (!b)
		return NULL;
	memcpy(b, PART_MAGIC, 8);
	memcpy(b + 8, &n, sizeof(n));
	memcpy(b + 16, p->hi, p->count * sizeof(double));
	memcpy(b + 16 + p->count * sizeof(double), p->lo, p->count * sizeof(double));
	return b;
}

int lm_split_partial_unpack(const void *buf, size_t len, struct lm_split_partial *out,
			    char *err, size_t errlen)
{
	uint64_t n;
	memset(out, 0, sizeof(*out));
	if (len < 16 || memcmp(buf, PART_MAGIC, 8)) {
		lm_seterr(err, errlen, "not a split part of this format (%s)", PART_MAGIC);
		return -EINVAL;
	}
	memcpy(&n, (const char *)buf + 8, sizeof(n));
	if (n > (len - 16) / (2 * sizeof(double)) || len != 16 + 2 * n * sizeof(double)) {
		lm_seterr(err, errlen, "split part: %zu bytes for %llu values", len,
			  (unsigned long long)n);
		return -EINVAL;
	}
	out->count = (size_t)n;
	out->hi = malloc((n ? n : 1) * sizeof(double));
	out->lo = malloc((n ? n : 1) * sizeof(double));
	if (!out->hi || !out->lo) {
		lm_split_partial_release(out);
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	memcpy(out->hi, (const char *)buf + 16, n * sizeof(double));
	memcpy(out->lo, (const char *)buf + 16 + n * sizeof(double), n * sizeof(double));
	return 0;
}

void lm_split_partial_release(struct lm_split_partial *p)
{
	free(p->hi);
	free(p->lo);
	p->hi = NULL;
	p->lo = NULL;
}
