/* budget.c -- the automatic budget of an MRCS render with a target error:
 * rows and columns when the job gives none (budget.h).
 *
 * DESIGN: target_error ends the passes once the estimate (estimate.h),
 * times the stop rule's margin, is under the target, from the
 * LM_TARGET_MIN_PASSES-th pass on (job_error.c), so the soonest a target
 * can be met is that many passes.  Measured on the bench scenes
 * (bench/error_budget.sh, bench/TUNING.md "Automatic budget"): the error
 * of a pass falls about as columns^-1.1 to columns^-1.5, so fewer columns
 * and more passes cost more (a pass's cost falls as its columns, its
 * variance faster); the cheapest is the fewest columns whose first
 * passes reach the target.  Which count that is depends on the scene:
 * temple reaches 2 % with half the columns glossy needs.  Hence:
 *   - the first guess, from the target alone: columns = columns_ref
 *     (ref_error / target)^(2/3) in columns_min .. columns_max, rows =
 *     columns / columns_per_row in rows_min .. rows_max (the table's
 *     constants row, struct lm_param_budget in params.h: the numbers are
 *     written there once, and GET /v1/params and --help show them);
 *   - the pilot (lm_budget_pilot): the first guess's clustering measured
 *     on hold-out rows, which gives this scene's and image's error of one
 *     pass e1 at C0 columns; the columns then follow from e1 ~ C^-alpha:
 *         C = C0 (e1 / e_need)^(1 / alpha),
 *         e_need = SLACK target sqrt(P) / (1 + margin / sqrt(P - 1)),
 *     P = LM_TARGET_MIN_PASSES (so that the P-th pass's estimate, about
 *     e1 / sqrt(P), passes the stop rule); re-clustered at C only when P
 *     passes of C columns plus the new clustering cost less than the
 *     passes C0 would need (a column's time from the rows' rays), within
 *     pilot_min .. columns_max and a factor 4 of C0.
 * The rows stay the first guess's (the reduced matrix is computed once).
 * The figures behind ALPHA and SLACK: bench/TUNING.md, "Automatic budget".
 */
#include "budget.h"
#include "cluster.h"
#include "job.h"
#include "params.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The pass error's fall with columns before the pilot has measured it. */
#define ALPHA 1.2
/* Aim under the stop rule's threshold, so that the P-th pass stops the
 * render despite its estimate's own spread. */
#define SLACK 0.85
/* A re-clustering must save this share of the passes' time. */
#define GAIN 0.9
/* Pilot re-clusterings at most. */
#define STEPS 2

void lm_budget_auto(struct lm_render_params *p)
{
	const struct lm_param_budget *b = lm_param_budget();
	if (p->method != LM_METHOD_MRCS || !(p->target_error > 0))
		return;
	if (p->columns <= 0) {
		double c = b->columns_ref * pow(b->ref_error / p->target_error, 2.0 / 3.0);
		p->columns = (int)lround(fmin(b->columns_max, fmax(b->columns_min, c)));
		p->budget_auto = 1;
	}
	if (p->rows <= 0)
		p->rows = (int)lround(
			fmin(b->rows_max, fmax(b->rows_min, p->columns / b->columns_per_row)));
}

void lm_budget_default_method(struct lm_render_params *p, int target_given)
{
	p->method = LM_METHOD_MRCS;
	if (!target_given)
		p->target_error = lm_param_find("target_error")->def;
}

/* LM_REFERENCE_RAY_NS: the reference at 512x512, spp 4, 100k VPLs, rays,
 * on the 2-core VM (bench_budget's 1 % of the columns, December 2026):
 * cornell 2.927e10 rays in 801-812 CPU s (27.4 ns), temple 3.546e10 in
 * 1137 CPU s (32.1 ns). */
double lm_budget_reference_seconds(const struct lm_render_params *p, int threads)
{
	if (threads < 1)
		threads = 1;
	return (double)p->width * p->height * (double)p->vpls * LM_REFERENCE_RAY_NS * 1e-9 /
	       threads;
}

size_t lm_budget_holdout_count(size_t rows)
{
	size_t h = rows / 4;
	return h < 16 ? 16 : h > 64 ? 64 : h;
}

void lm_budget_holdout_free(struct lm_budget_holdout *ho)
{
	free(ho->rows);
	free(ho->base);
	memset(ho, 0, sizeof(*ho));
}

/* The image's pixels that rows stand for, and its emission's squared
 * norm, exactly (an emitter that no hold-out row sees can hold most of
 * the image's norm: cornell's light). */
static void holdout_image(const struct lmi_job *j, struct lm_budget_holdout *ho)
{
	const struct lm_gbuffer *g = j->gbuf;
	size_t npix = (size_t)g->width * g->height;
	ho->valid_pixels = 0;
	ho->emission_sq = 0;
	for (size_t i = 0; i < npix; i++) {
		ho->valid_pixels += g->valid[i] != 0;
		for (int c = 0; c < 3; c++)
			ho->emission_sq += (double)j->emission[3 * i + c] * j->emission[3 * i + c];
	}
}

int lm_budget_holdout(struct lmi_job *j, size_t h, struct lm_budget_holdout *ho)
{
	size_t n = j->vset->count;
	uint32_t *pix = malloc(2 * (h ? h : 1) * sizeof(*pix));
	int rc = -ENOMEM;
	memset(ho, 0, sizeof(*ho));
	if (!pix)
		goto oom;
	/* another stream than the clustering's rows: held out of it */
	ho->h = lmi_job_pick_rows(j, (int)h, j->params->seed ^ 0x401d0u, pix);
	ho->n = n;
	ho->rows = malloc((ho->h ? ho->h : 1) * n * 3 * sizeof(float));
	ho->base = malloc((ho->h ? ho->h : 1) * 3 * sizeof(float));
	if (!ho->rows || !ho->base)
		goto oom;
	for (size_t k = 0; k < ho->h; k++)
		for (int c = 0; c < 3; c++)
			ho->base[3 * k + c] = j->gbuf->emission[3 * (size_t)pix[k] + c];
	holdout_image(j, ho);
	if (ho->h && (rc = lm_oracle_rows(j->oracle, pix, ho->h, ho->rows)) != 0) {
		lm_seterr(j->err, j->errlen, "computing the budget's hold-out rows failed (%d)", rc);
		goto fail;
	}
	free(pix);
	return 0;
oom:
	lm_seterr(j->err, j->errlen, "out of memory for %zu hold-out rows", h);
	rc = -ENOMEM;
fail:
	free(pix);
	lm_budget_holdout_free(ho);
	return rc;
}

/* The exact variance of one pass's estimate at the hold-out rows:
 * sum_C (sum_{j in C} |h_j|^2 / p_j - |sum_{j in C} h_j|^2), and the
 * rows' true values (sum of every column) into truth (3h). */
static double holdout_variance(const struct lm_budget_holdout *ho, const struct lm_clustering *cl,
			       const double *prob, double *sum, double *truth)
{
	size_t d = 3 * ho->h;
	double var = 0;
	for (size_t c = 0; c < cl->nclusters; c++) {
		double sq = 0, s2 = 0;
		memset(sum, 0, d * sizeof(*sum));
		for (uint32_t m = cl->offsets[c]; m < cl->offsets[c + 1]; m++) {
			uint32_t col = cl->members[m];
			double q = 0;
			for (size_t k = 0; k < ho->h; k++) {
				const float *v = &ho->rows[(k * ho->n + col) * 3];
				for (int ch = 0; ch < 3; ch++) {
					q += (double)v[ch] * v[ch];
					sum[3 * k + ch] += v[ch];
				}
			}
			if (prob[col] > 0)
				sq += q / prob[col];
		}
		for (size_t k = 0; k < d; k++) {
			s2 += sum[k] * sum[k];
			truth[k] += sum[k];
		}
		var += fmax(0.0, sq - s2);
	}
	return var;
}

double lm_budget_pass_error(const struct lm_budget_holdout *ho, const struct lm_clustering *cl,
			    const float *reduced, size_t dim, const float *power)
{
	size_t d = 3 * ho->h;
	double *prob = malloc((ho->n ? ho->n : 1) * sizeof(*prob));
	double *sum = malloc((d ? d : 1) * sizeof(*sum)), *truth = calloc(d ? d : 1, sizeof(*truth));
	double e = -1;
	if (!ho->h || !prob || !sum || !truth ||
	    lm_cluster_probabilities(cl, reduced, dim, power, prob) != 0)
		goto out;
	double var = holdout_variance(ho, cl, prob, sum, truth), lit = 0;
	/* |E + T|^2 = |E|^2 (exact) + the rows' sample of 2 E.T + |T|^2 over
	 * the valid pixels they stand for */
	for (size_t k = 0; k < d; k++)
		lit += truth[k] * (2.0 * ho->base[k] + truth[k]);
	double scale = ho->valid_pixels / (double)ho->h;
	double norm = scale * lit + ho->emission_sq;
	if (norm > 0)
		e = sqrt(scale * var / norm);
out:
	free(prob);
	free(sum);
	free(truth);
	return e;
}

size_t lm_budget_columns(const struct lm_budget_probe *b)
{
	const struct lm_param_budget *t = lm_param_budget();
	double P = LM_TARGET_MIN_PASSES, c0 = b->columns;
	double need = SLACK * b->target * sqrt(P) / lmi_job_error_margin(LM_TARGET_MIN_PASSES);
	if (!(b->pass_error > 0) || !(need > 0) || !(c0 >= 1) || !(b->alpha > 0))
		return (size_t)c0;
	double c = c0 * pow(b->pass_error / need, 1.0 / b->alpha);
	c = fmin(fmin(t->columns_max, 4 * c0), fmax(fmax(t->pilot_min, c0 / 4), c));
	/* C0's passes: at least P, else as many as its error needs */
	double r = b->pass_error / need, keep = c0 * P * fmax(1.0, r * r);
	double again = c * P + b->t_cluster * fmax(1.0, c / c0) / fmax(b->t_column, 1e-12);
	return again < GAIN * keep ? (size_t)lround(c) : (size_t)c0;
}

/* The time of one column over the image, from the rows' rays (the
 * clustering's and the hold-out's, in stats->t_rows; a row is one point
 * against every light, a column every point against one). */
static double column_time(const struct lmi_job *j, const struct lm_budget_holdout *ho)
{
	double rays = (double)(j->stats->rows + ho->h) * (double)j->vset->count;
	if (!(rays > 0) || !(j->stats->t_rows > 0))
		return 0;
	return j->stats->t_rows / rays * (double)j->gbuf->samples;
}

int lm_budget_pilot(struct lmi_job *j, const struct lm_budget_holdout *ho, const float *reduced,
		    size_t dim, const float *power, double t_cluster, lm_budget_cluster_fn cluster,
		    void *ud, struct lm_clustering *cl)
{
	struct lm_budget_probe b = { .target = j->params->target_error,
				     .columns = (double)cl->nclusters, .alpha = ALPHA,
				     .t_cluster = t_cluster, .t_column = column_time(j, ho) };
	b.pass_error = lm_budget_pass_error(ho, cl, reduced, dim, power);
	j->stats->budget_pass_error = b.pass_error;
	j->stats->budget_clusterings = 1;
	for (int step = 0; step < STEPS; step++) {
		size_t c = lm_budget_columns(&b);
		if (c == (size_t)b.columns || c == 0)
			break;
		struct lm_clustering next = LM_CLUSTERING_INIT;
		double t = lm_now();
		int rc = cluster(ud, c, &next);
		if (rc)
			return rc;
		double e = lm_budget_pass_error(ho, &next, reduced, dim, power);
		lm_clustering_release(cl);
		*cl = next;
		j->stats->budget_clusterings++;
		j->stats->budget_pass_error = e;
		/* the exponent between the two measured counts, within reason */
		if (e > 0 && fabs(log((double)c / b.columns)) > 0.05) {
			double a = log(b.pass_error / e) / log((double)c / b.columns);
			b.alpha = fmin(2.0, fmax(0.5, a));
		}
		b.columns = (double)c;
		b.pass_error = e;
		b.t_cluster = lm_now() - t;
	}
	return 0;
}
