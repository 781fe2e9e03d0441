/* alternate.c -- row/column alternation for MRCS (alternate.h).
 *
 * DESIGN
 * The pass loop is lmi_job_passes's; each pass draws representatives from
 * the current clustering and renders them (lmi_job_columns), and is also
 * added to an estimator of its own clustering's passes (the epoch).
 * After the epoch's second pass, before the next one, one decision:
 *
 * The figures, measured as the render goes: t_row, seconds per row (the
 * last exploration); t_cluster, seconds of the last clustering call
 * (scaled by the matrix's height for a larger one); t_pass, the epoch's
 * mean pass; V, the epoch's variance of one pass (sum over pixels and
 * channels of M2 / (n_e - 1)); Vm, the variance of the current mean of
 * all n passes, and S, the image's sum of squares (estimate.h).  With
 * equal weights, m more passes of variance V' give a mean of variance
 *     (n^2 Vm + m V') / (n + m)^2.
 * Over a horizon of T seconds: passes give m = T / t_pass of V; a round
 * of dR = R new rows (doubling) costs c = dR t_row + t_cluster (R + dR +
 * D) / (R + D) and gives m = (T - c) / t_pass of g V, g the round's
 * variance ratio.  The round is taken where its predicted error
 * sqrt(var / S) is the lower (and it leaves two passes to measure it).
 * g is not known in advance: until a round has run, it is the prior
 * ALT_GAIN_PRIOR (so a first, exploratory round runs only where even a
 * modest gain would pay for it); after each round, its measured ratio
 * (the new epoch's V over the old one's, after its second pass) is the
 * prediction for the next round, which doubles the rows again.  A
 * decision for passes is final (the horizon only shrinks).
 *
 * The horizon: the time left by time_limit, the passes left by `passes`
 * at t_pass each, and with target_error the time passes alone would take
 * until the stop rule ends the render (its margin and its least passes
 * included, job_error.c), whichever is least.
 * Rounds count against `passes` by the passes their time would have paid
 * for (lmi_job's round_passes), and their time is not a pass's pace for
 * time_limit (t_rounds).
 *
 * The new rows: pixels drawn by systematic sampling from the density
 * 1/2 uniform over valid pixels + 1/2 in proportion to the epoch's
 * per-pixel standard deviation of one pass (where the clustering is
 * worst, in the image's own units), then one of the pixel's gather
 * points.  The old rows are kept; the sketch's pseudo-rows are rescaled
 * to the new row count (mrcs_probe.c scales them by sqrt(R)); the light
 * weights (the probe's) are kept.  The clustering is from scratch
 * (cluster.h has no seeded entry point).
 *
 * Why unbiased: each pass is unbiased given its clustering, whatever
 * chose the rows (rows only shape the clustering), so a pass's error D_i
 * has mean 0 given everything before it; the equal-weight mean is then
 * unbiased, and the D_i are uncorrelated, so E sum (X_i - M)^2 = (n-1)/n
 * sum sigma_i^2 and estimate.h's v = sum sigma_i^2 / n^2 is the mean's
 * variance still, with passes of different variance.
 *
 * Runs on the job's thread; memory: the grown matrix besides the old one
 * during a round, and one more estimator (two doubles per value).
 */
#include "alternate.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The variance ratio a first round is assumed to bring before one is
 * measured: what decides whether to explore at all. */
#define ALT_GAIN_PRIOR 0.7
/* Rows stop growing at this many times the first clustering's, or at
 * ALT_MAX_BYTES of reduced matrix. */
#define ALT_MAX_ROW_FACTOR 8
#define ALT_MAX_BYTES ((size_t)1 << 31)
/* Passes of a clustering before it is judged (its V measured). */
#define ALT_EPOCH_PASSES 2

struct alt {
	struct lmi_job *j;
	struct lm_alternate_mrcs *m;
	struct lm_estimate epoch; /* the current clustering's passes */
	uint32_t *rep;
	float *w;
	size_t R0;
	double t_row, t_cluster;
	double epoch_t;           /* seconds of the epoch's passes */
	double t_columns;         /* seconds of every pass */
	double v_prev;            /* V of the clustering the last round replaced; 0: none */
	double gain;              /* measured by the last round; < 0: none yet */
	int decided, final;
	int round;
};

/* V of the epoch: the variance of one of its passes, summed. */
static double epoch_var(const struct lm_estimate *e)
{
	double v = 0;
	if (e->passes < 2)
		return -1;
	for (size_t k = 0; k < e->n; k++)
		v += e->m2[k];
	return v / (e->passes - 1);
}

/* Vm and S of the job's mean (estimate.h's formula). */
static void mean_var(const struct lmi_job *j, double *vm, double *s)
{
	const struct lm_estimate *e = &j->est;
	double v = 0, ss = 0, nn = (double)e->passes * (e->passes - 1);
	for (size_t k = 0; k < e->n; k++) {
		double I = j->emission[k] + e->mean[k];
		v += e->m2[k] / nn;
		ss += I * I;
	}
	*vm = v;
	*s = ss - v > 0 ? ss - v : ss;
}

static double predict(double n, double vm, double m, double vpass, double s)
{
	return sqrt((n * n * vm + m * vpass) / ((n + m) * (n + m) * s));
}

/* Whether target_error's stop rule (job_error.c) would stop after n + m
 * passes, had the estimate the predicted value. */
static int would_stop(double n, double vm, double m, double vpass, double s, double target)
{
	return n + m >= LM_TARGET_MIN_PASSES &&
	       predict(n, vm, m, vpass, s) * lmi_job_error_margin((int)(n + m)) < target;
}

/* Passes alone until the stop rule would end the render from n passes:
 * the least whole m, by doubling then bisection; HUGE_VAL past 1e6. */
static double passes_to_target(double n, double vm, double vpass, double s, double target)
{
	double lo = n < LM_TARGET_MIN_PASSES ? LM_TARGET_MIN_PASSES - n : 0, hi = lo > 1 ? lo : 1;
	if (would_stop(n, vm, lo, vpass, s, target))
		return lo;
	while (!would_stop(n, vm, hi, vpass, s, target))
		if ((hi *= 2) > 1e6)
			return HUGE_VAL;
	while (hi - lo > 1) { /* lo fails, hi stops */
		double mid = floor(0.5 * (lo + hi));
		if (would_stop(n, vm, mid, vpass, s, target))
			hi = mid;
		else
			lo = mid;
	}
	return hi;
}

/* The rows a round adds at R rows (0: none may). */
static size_t round_rows(const struct alt *a)
{
	const struct lm_alternate_mrcs *m = a->m;
	size_t n = a->j->vset->count, R = m->R, rmax = ALT_MAX_ROW_FACTOR * a->R0;
	size_t bytes_row = 3 * n * sizeof(float);
	size_t rmem = bytes_row ? ALT_MAX_BYTES / bytes_row : 0;
	rmem = rmem > m->D ? rmem - m->D : 0;
	if (rmem < rmax)
		rmax = rmem;
	if (!R || R >= rmax)
		return 0;
	return R < rmax - R ? R : rmax - R;
}

/* The decision after `done` passes: fills step and returns 1 for a round,
 * 2 for a round alternate_min_rounds forces, 0 for passes. */
static int decide(struct alt *a, int done, size_t dr, struct lm_alternate_step *st)
{
	const struct lmi_job *j = a->j;
	const struct lm_render_params *p = j->params;
	const struct lm_alternate_mrcs *m = a->m;
	double vm, s, n = done, V = epoch_var(&a->epoch);
	double tp = a->epoch_t / a->epoch.passes;
	mean_var(j, &vm, &s);
	*st = (struct lm_alternate_step){ .pass = done, .rows = (int)m->R, .new_rows = (int)m->R,
					  .t_row = a->t_row, .t_cluster = a->t_cluster,
					  .t_pass = tp, .var_pass = V,
					  .gain = a->gain >= 0 ? a->gain : ALT_GAIN_PRIOR,
					  .prior = a->gain < 0, .err_rows = -1 };
	double T = HUGE_VAL;
	if (p->time_limit > 0)
		T = fmin(T, j->t_origin + p->time_limit - lm_now());
	T = fmin(T, (p->passes - done - j->round_passes) * tp);
	if (p->target_error > 0)
		T = fmin(T, passes_to_target(n, vm, V, s, p->target_error) * tp);
	st->horizon = T;
	if (!(s > 0) || !(V >= 0) || !(tp > 0) || !isfinite(T)) {
		st->err_passes = -1;
		return 0;
	}
	st->err_passes = predict(n, vm, T / tp, V, s);
	if (!dr)
		return 0;
	double c = dr * a->t_row +
		   a->t_cluster * (double)(m->R + dr + m->D) / (double)(m->R + m->D);
	int forced = a->round < p->alternate_min_rounds ? 2 : 0;
	if (T - c < ALT_EPOCH_PASSES * tp)
		return forced;
	st->err_rows = predict(n, vm, (T - c) / tp, st->gain * V, s);
	return st->err_rows < st->err_passes ? 1 : forced;
}

/* dr new row gather points into pix, drawn from the epoch's per-pixel
 * standard deviation (DESIGN above).  0, or -ENOMEM. */
static int draw_rows(const struct alt *a, size_t dr, uint64_t seed, uint32_t *pix)
{
	const struct lm_gbuffer *g = a->j->gbuf;
	const struct lm_estimate *e = &a->epoch;
	size_t npix = (size_t)g->width * g->height, nvalid = 0, k = 0;
	double *cdf = malloc((npix ? npix : 1) * sizeof(*cdf)), sd = 0, tot = 0;
	lm_rng rng;
	if (!cdf)
		return -ENOMEM;
	lm_rng_seed(&rng, seed, 0xa17e5u);
	for (size_t i = 0; i < npix; i++) {
		const double *m2 = &e->m2[3 * i];
		cdf[i] = g->valid[i] ? sqrt((m2[0] + m2[1] + m2[2]) / (e->passes - 1)) : 0;
		sd += cdf[i];
		nvalid += g->valid[i] != 0;
	}
	for (size_t i = 0; i < npix && nvalid; i++) {
		double u = g->valid[i] ? 0.5 / nvalid : 0;
		tot += u + (sd > 0 ? 0.5 * cdf[i] / sd : u);
		cdf[i] = tot;
	}
	if (tot > 0) {
		double u0 = lm_rng_double(&rng);
		for (size_t i = 0; k < dr; k++) {
			double t = (k + u0) / dr * tot;
			while (i + 1 < npix && cdf[i] <= t)
				i++;
			uint32_t pt = lmi_job_pick_sample(g, (uint32_t)i, &rng);
			pix[k] = g->valid[pt] ? pt : (uint32_t)i;
		}
	}
	free(cdf);
	/* A black image: stratified rows instead (pix has room for 2 dr). */
	if (k < dr)
		k += lmi_job_pick_rows(a->j, (int)(dr - k), seed, pix + k);
	return 0;
}

/* The old matrix's rows, its sketch rescaled, into the grown one. */
struct grow {
	const float *old;
	float *neu;
	size_t dim0, dim1, r0, r1, D;
	float sk;
};

static void pass_grow(void *ctx, size_t c0, size_t c1)
{
	const struct grow *g = ctx;
	for (size_t c = c0; c < c1; c++) {
		const float *src = g->old + c * g->dim0;
		float *dst = g->neu + c * g->dim1;
		memcpy(dst, src, 3 * g->r0 * sizeof(float));
		for (size_t k = 0; k < 3 * g->D; k++)
			dst[3 * g->r1 + k] = g->sk * src[3 * g->r0 + k];
	}
}

/* The round's clustering reports the job's progress where it stands,
 * and hears a cancel. */
struct round_poll {
	struct lmi_job *j;
	double frac;
};

static int poll_round(void *ud, double fraction)
{
	const struct round_poll *rp = ud;
	(void)fraction;
	return lmi_job_report(rp->j, "clustering", rp->frac) != 0;
}

/* A round: dr new rows, the grown matrix, a new clustering; measures
 * t_row and t_cluster and starts a new epoch.  0, -ECANCELED, or a
 * negative errno with err set (the current clustering kept). */
static int do_round(struct alt *a, size_t dr, double frac)
{
	struct lmi_job *j = a->j;
	struct lm_alternate_mrcs *m = a->m;
	const struct lm_render_params *p = j->params;
	size_t n = j->vset->count, R1 = m->R + dr, dim1 = 3 * (R1 + m->D);
	uint64_t seed = p->seed * 0x2545f4914f6cdd1dull + (uint64_t)++a->round;
	uint32_t *pix = malloc(2 * dr * sizeof(*pix));
	float *neu = lm_scratch_alloc(n * dim1 * sizeof(float));
	struct lm_clustering cl = LM_CLUSTERING_INIT;
	int rc = -ENOMEM;
	double t0 = lm_now();
	if (!pix || !neu || (rc = draw_rows(a, dr, seed, pix)) != 0) {
		lm_seterr(j->err, j->errlen, "out of memory for %zu more rows", dr);
		goto out;
	}
	struct grow gr = { m->reduced, neu, m->dim, dim1, m->R, R1, m->D,
			   (float)sqrt((double)R1 / m->R) };
	lm_parallel_for(n, p->threads, pass_grow, &gr);
	if ((rc = lmi_job_device_acquire(j)) != 0 ||
	    (rc = lmi_job_explore_range(j, pix, dr, neu + 3 * m->R, dim1, frac, frac)) != 0)
		goto out;
	double t1 = lm_now();
	if ((rc = lmi_job_cpu_stage(j, "clustering", frac)) != 0)
		goto out;
	struct round_poll rp = { j, frac };
	struct lm_cluster_poll poll = { poll_round, &rp };
	/* as many clusters as the current clustering (the automatic budget's
	 * pilot may have picked them, budget.h) */
	size_t k = m->cl->nclusters ? m->cl->nclusters : (size_t)p->columns;
	rc = lm_cluster_mrcs_poll(neu, n, dim1, k, m->power, NULL, seed,
				  p->threads, j->progress ? &poll : NULL, &cl, j->err, j->errlen);
	if (rc)
		goto out;
	double t2 = lm_now();
	a->t_row = (t1 - t0) / dr;
	a->t_cluster = t2 - t1;
	j->stats->t_rows += t1 - t0;
	j->stats->t_clustering += t2 - t1;
	j->stats->rows = R1;
	j->stats->clusters = cl.nclusters;
	j->stats->cluster_cost = cl.total_cost;
	j->stats->row_rounds++;
	lm_clustering_release(m->cl);
	*m->cl = cl;
	lm_scratch_free(m->reduced);
	m->reduced = neu;
	neu = NULL;
	m->R = R1;
	m->dim = dim1;
	a->v_prev = epoch_var(&a->epoch);
	lm_estimate_reset(&a->epoch);
	a->epoch_t = 0;
out:
	lm_scratch_free(neu);
	free(pix);
	return rc;
}

/* Before pass `pass`: where its clustering has ALT_EPOCH_PASSES passes
 * and is not judged, the gain of the last round (if any) is measured,
 * then the decision, then the round it chose. */
static int between(struct alt *a, int pass, double frac)
{
	struct lmi_job *j = a->j;
	struct lm_render_stats *st = j->stats;
	if (a->final || a->decided || a->epoch.passes < ALT_EPOCH_PASSES)
		return 0;
	a->decided = 1;
	if (a->v_prev > 0)
		a->gain = epoch_var(&a->epoch) / a->v_prev;
	size_t dr = round_rows(a);
	struct lm_alternate_step step;
	int round = decide(a, pass - 1, dr, &step);
	if (round)
		step.new_rows = (int)(a->m->R + dr);
	if (st->alternate_steps < LM_ALTERNATE_STEPS)
		st->alternate_step[st->alternate_steps++] = step;
	if (!round) {
		a->final = 1;
		return 0;
	}
	double t = lm_now();
	int rc = do_round(a, dr, frac);
	if (rc)
		return rc;
	double c = lm_now() - t;
	j->t_rounds += c;
	if (!j->params->alternate_min_rounds) /* forcing rounds: none takes a pass's place */
		j->round_passes += (int)lround(c / step.t_pass);
	a->decided = 0;
	return 0;
}

static int alt_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0, double f1)
{
	struct alt *a = ud;
	struct lm_alternate_mrcs *m = a->m;
	int rc = between(a, pass, f0);
	if (rc)
		return rc;
	double t = lm_now();
	if ((rc = lm_cluster_representatives(m->cl, m->reduced, m->dim, m->power, seed, a->rep,
					     a->w)) != 0) {
		lm_seterr(j->err, j->errlen, "drawing representatives failed (%d)", rc);
		return rc;
	}
	if ((rc = lmi_job_columns(j, a->rep, a->w, m->cl->nclusters, pass, f0, f1, seed)) != 0)
		return rc;
	lm_estimate_add(&a->epoch, j->resolved, 1.0f); /* the pass just ended */
	t = lm_now() - t;
	a->epoch_t += t;
	a->t_columns += t;
	return 0;
}

int lm_alternate_passes(struct lmi_job *j, struct lm_alternate_mrcs *m, double lo)
{
	const struct lm_render_params *p = j->params;
	size_t npix = (size_t)j->gbuf->width * j->gbuf->height;
	size_t k = m->cl->nclusters > (size_t)p->columns ? m->cl->nclusters : (size_t)p->columns;
	struct alt a = { .j = j, .m = m, .R0 = m->R, .t_cluster = m->t_cluster, .gain = -1,
			 .rep = malloc((k ? k : 1) * sizeof(uint32_t)),
			 .w = malloc((k ? k : 1) * sizeof(float)) };
	int rc = -ENOMEM;
	a.t_row = m->R ? m->t_rows / m->R : 0;
	if (!a.rep || !a.w || lm_estimate_init(&a.epoch, npix * 3) != 0) {
		lm_seterr(j->err, j->errlen, "out of memory");
		goto out;
	}
	rc = lmi_job_passes(j, lo, alt_pass, &a, &a.t_columns);
out:
	lm_estimate_release(&a.epoch);
	free(a.rep);
	free(a.w);
	return rc;
}
