/* method_mrcs.c -- matrix row-column sampling (the course notes; docs/design.md,
 * "The methods").
 *
 * MRCS, one job:
 *   1. rows: the image is cut into about `rows` blocks (a grid matching its
 *      aspect), one random valid gather point per block (a random pixel,
 *      then one of its samples: rows stand for pixels alike whatever
 *      their sample counts); each row comes from the
 *      oracle, in batches, transposed into the reduced matrix (column j's
 *      3 (R + MRCS_SKETCH_ROWS) values contiguous, cluster.h's layout);
 *   2. the light probe (mrcs_probe.c): each light's unshadowed light at its
 *      nearest gather points, what the rows miss of local lights, mixed
 *      into the clustering's light weights and sketched into 64 more
 *      pseudo-rows of the reduced matrix; clustering (cluster.c:
 *      sampling, divide and conquer, merge and split, then single-column
 *      moves, with the prior those weights set) into `columns` clusters,
 *      zero-norm columns drawn by them;
 *   3. per pass: one representative per cluster, weighted by
 *      sum_C|rho| / |rho_j| (unbiased), rendered in a random order with
 *      progressive images (lmi_job_columns); passes 2.. draw new
 *      representatives from the same clustering and are averaged in, so the
 *      image keeps converging for as long as passes or the time limit allow.
 *      New rows per pass would cost another exploration each time and the
 *      clustering is what they buy; reusing it keeps every pass at the
 *      price of its columns.  With `alternate`, alternate.c decides
 *      between passes whether a round of new rows and a new clustering
 *      would lower the error sooner than more passes, and runs it.
 */
#include "alternate.h"
#include "budget.h"
#include "cluster.h"
#include "method_local.h"
#include "mrcs_probe.h"
#include "util.h"

#include <errno.h>
#include <stddef.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The clustering stage's share of the job's progress, and the light
 * probe's share of that stage (it takes about a quarter of it). */
#define CLUSTER_FRAC0 0.30
#define CLUSTER_FRAC1 0.45
#define PROBE_SHARE_OF_STAGE 0.25
#define PROBE_SPAN (PROBE_SHARE_OF_STAGE * (CLUSTER_FRAC1 - CLUSTER_FRAC0))

/* The clustering's poll (cluster.h): the job's progress across the rest of
 * the clustering stage, and its cancel. */
static int poll_clustering(void *ud, double fraction)
{
	struct lmi_job *j = ud;
	double lo = CLUSTER_FRAC0 + PROBE_SPAN;
	return lmi_job_report(j, "clustering", lo + (CLUSTER_FRAC1 - lo) * fraction) != 0;
}

/* The first image, before exploration (which takes seconds with 100k VPLs
 * on a CPU): a few columns drawn in proportion to power, an unbiased
 * estimate of the reference like every later image, only noisier.  Its
 * shadow maps count in the stats; its columns do not. */
static int preview(struct lmi_job *j, const float *power)
{
	const struct lm_render_params *p = j->params;
	size_t count = p->preview_columns > 0 ? (size_t)p->preview_columns : 16;
	size_t n = j->vset->count, m = count < n ? count : n, nout = 0;
	uint32_t *idx = malloc((m ? m : 1) * sizeof(*idx));
	float *w = malloc((m ? m : 1) * sizeof(*w)), *w3 = malloc((m ? m : 1) * 3 * sizeof(*w3));
	int rc = -ENOMEM;
	if (!idx || !w || !w3) {
		lm_seterr(j->err, j->errlen, "out of memory");
		goto out;
	}
	if ((rc = lmi_importance_sample(power, n, count, p->seed ^ 0x9e7ee5u, idx, w, &nout)) != 0) {
		lm_seterr(j->err, j->errlen, "preview sampling failed (%d)", rc);
		goto out;
	}
	for (size_t k = 0; k < nout; k++)
		w3[3 * k] = w3[3 * k + 1] = w3[3 * k + 2] = w[k];
	if ((rc = lm_oracle_clear(j->oracle)) != 0 ||
	    (rc = lm_oracle_add_columns(j->oracle, idx, w3, nout)) != 0) {
		lm_seterr(j->err, j->errlen, "rendering the preview failed (%d)", rc);
		goto out;
	}
	rc = lmi_job_publish(j, "preview", 0.05, 1.0f, 1, 0);
out:
	free(idx);
	free(w);
	free(w3);
	return rc;
}

int lmi_method_preview(struct lmi_job *j)
{
	if (!j->progress || j->params->preview_columns < 0)
		return 0;
	float *power = lmi_job_vpl_powers(j);
	if (!power) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	int rc = lmi_job_device_acquire(j);
	if (!rc)
		rc = preview(j, power);
	free(power);
	return rc;
}

/* The clustering call (budget.h's re-clustering too). */
struct mrcs_cluster {
	struct lmi_job *j;
	const float *reduced, *power;
	size_t dim;
};

static int mrcs_cluster(void *ud, size_t columns, struct lm_clustering *out)
{
	const struct mrcs_cluster *m = ud;
	struct lmi_job *j = m->j;
	struct lm_cluster_poll poll = { poll_clustering, j };
	return lm_cluster_mrcs_poll(m->reduced, j->vset->count, m->dim, columns, m->power, NULL,
				    j->params->seed, j->params->threads, j->progress ? &poll : NULL,
				    out, j->err, j->errlen);
}

/* One pass: a representative per cluster, drawn from the pass's seed,
 * rendered as weighted columns. */
struct mrcs_pass {
	const struct lm_clustering *cl;
	const float *reduced;
	size_t dim;
	const float *power;
	uint32_t *rep;
	float *w;
};

static int mrcs_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0, double f1)
{
	struct mrcs_pass *m = ud;
	int rc = lm_cluster_representatives(m->cl, m->reduced, m->dim, m->power, seed, m->rep, m->w);
	if (rc != 0) {
		lm_seterr(j->err, j->errlen, "drawing representatives failed (%d)", rc);
		return rc;
	}
	return lmi_job_columns(j, m->rep, m->w, m->cl->nclusters, pass, f0, f1, seed);
}

int lmi_mrcs_rows(struct lmi_job *j, uint32_t *pix, float **reduced, size_t *R, size_t *D,
		  size_t *dim)
{
	const struct lm_render_params *p = j->params;
	size_t n = j->vset->count;
	*R = lmi_job_pick_rows(j, p->rows, p->seed, pix);
	*D = *R ? MRCS_SKETCH_ROWS : 0;
	*dim = 3 * (*R + *D);
	j->stats->rows = *R;
	if (!*R)
		return 0;
	/* Kept between jobs (scratch.h, lm_scratch_alloc): the rows overwrite
	 * their part; the sketch's pseudo-rows are zeroed, as the probe adds
	 * into them. */
	*reduced = lm_scratch_alloc(n * *dim * sizeof(float));
	if (!*reduced) {
		lm_seterr(j->err, j->errlen,
			  "out of memory for the reduced matrix (%zu rows x %zu VPLs)", *R, n);
		return -ENOMEM;
	}
	double t = lm_now();
	lm_mrcs_probe_zero_sketch(*reduced, n, *dim, 3 * *R, p->threads);
	int rc = lmi_job_explore_stride(j, pix, *R, *reduced, *dim);
	if (rc == 0)
		j->stats->t_rows = lm_now() - t;
	return rc;
}

int lmi_method_mrcs(struct lmi_job *j)
{
	const struct lm_render_params *p = j->params;
	struct lm_clustering cl = LM_CLUSTERING_INIT;
	struct lm_budget_holdout ho = LM_BUDGET_HOLDOUT_INIT;
	uint32_t *pix = malloc(2 * (size_t)p->rows * sizeof(*pix));
	float *power = lmi_job_vpl_powers(j), *reduced = NULL, *w = NULL;
	uint32_t *rep = NULL;
	int rc = 0;
	double t;
	if (!pix || !power) {
		rc = -ENOMEM;
		goto oom;
	}
	if (j->progress && p->preview_columns >= 0 && (rc = preview(j, power)) != 0)
		goto out;
	size_t R, D, dim;
	if ((rc = lmi_mrcs_rows(j, pix, &reduced, &R, &D, &dim)) != 0)
		goto out;
	if (R && p->budget_auto) { /* the budget's hold-out rows count as rows */
		t = lm_now();
		if ((rc = lm_budget_holdout(j, lm_budget_holdout_count(R), &ho)) != 0)
			goto out;
		j->stats->t_rows += lm_now() - t;
	}
	if ((rc = lmi_job_cpu_stage(j, "clustering", CLUSTER_FRAC0)) != 0)
		goto out;
	t = lm_now();
	/* The probe needs no device: it runs with the clustering (and counts
	 * in its time). */
	if (R && (rc = lm_mrcs_probe_lights(j, R, power, D ? reduced + 3 * R : NULL, dim, D,
					    CLUSTER_FRAC0, PROBE_SPAN)) != 0) {
		if (rc == -ECANCELED)
			goto out;
		goto oom;
	}
	/* With no valid row pixel (a black image) every column is zero-norm
	 * and the clustering falls back to power. */
	struct mrcs_cluster mc = { j, reduced, power, dim };
	double tc = lm_now();
	if ((rc = mrcs_cluster(&mc, (size_t)p->columns, &cl)) != 0)
		goto out;
	tc = lm_now() - tc;
	if (ho.h && (rc = lm_budget_pilot(j, &ho, reduced, dim, power, tc, mrcs_cluster,
					  &mc, &cl)) != 0)
		goto out;
	j->stats->t_clustering = lm_now() - t;
	j->stats->clusters = cl.nclusters;
	j->stats->cluster_cost = cl.total_cost;
	if (p->alternate) {
		struct lm_alternate_mrcs am = { &cl, reduced, R, D, dim, power, j->stats->t_rows, tc };
		rc = lm_alternate_passes(j, &am, CLUSTER_FRAC1);
		reduced = am.reduced; /* the last round's */
		goto out;
	}
	rep = malloc((cl.nclusters ? cl.nclusters : 1) * sizeof(*rep));
	w = malloc((cl.nclusters ? cl.nclusters : 1) * sizeof(*w));
	if (!rep || !w)
		goto oom;
	struct mrcs_pass mp = { &cl, reduced, dim, power, rep, w };
	rc = lmi_job_passes(j, CLUSTER_FRAC1, mrcs_pass, &mp, NULL);
	goto out;
oom:
	lm_seterr(j->err, j->errlen, "out of memory");
	rc = -ENOMEM;
out:
	lm_clustering_release(&cl);
	lm_budget_holdout_free(&ho);
	free(pix);
	free(power);
	lm_scratch_free(reduced);
	free(rep);
	free(w);
	return rc;
}

size_t lmi_mrcs_reduced_rows(size_t rows)
{
	return rows + MRCS_SKETCH_ROWS;
}
