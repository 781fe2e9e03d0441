/* job_passes.c -- the job toolkit's pass loop: passes of a method run
 * until the pass count or the time limit says stop, each with its own
 * seed and its share of the progress, then the final image published.
 *
 * DESIGN: mrcs, importance and lightslice draw new columns per pass from
 * what they computed once and average the passes (method_local.h's
 * lm_job_columns); this file owns only the loop's arithmetic -- the pass
 * seeds, the progress fractions, the time-limit test -- so every method
 * stops and reports progress alike.  Runs on the job's thread; no state.
 */
#include "method_local.h"
#include "util.h"

#include <math.h>

/* Whether another pass fits: the pass count, then the time limit, which
 * counts from the job's origin (so rows and clustering spend it too): a
 * pass starts only if it ends by the deadline at the average pace of the
 * passes so far (t0: when they began). */
int lm_job_another_pass(const struct lm_job *j, int done, double t0)
{
	if (done >= j->params->passes)
		return 0;
	if (j->params->time_limit > 0) {
		double now = lm_now(), per = (now - t0) / done;
		return now + per <= j->t_origin + j->params->time_limit;
	}
	return 1;
}

/* Progress at the start of pass (1-based): lo + (1 - lo) times the share
 * of the pass budget or of the time from t0 to the deadline. */
double lm_job_pass_fraction(const struct lm_job *j, int pass, double t0, double lo)
{
	double f;
	if (j->params->time_limit > 0 && j->params->passes > 1) {
		double left = j->t_origin + j->params->time_limit - t0;
		f = left > 0 ? fmin(1.0, (lm_now() - t0) / left) : 1.0;
	} else {
		f = (double)(pass - 1) / j->params->passes;
	}
	return lo + (1.0 - lo) * f;
}

int lm_job_passes(struct lm_job *j, double lo, lm_job_pass_fn fn, void *ud,
		  const double *t_columns)
{
	const struct lm_render_params *p = j->params;
	int pass = 0, rc;
	double tp = lm_now();
	do {
		pass++;
		uint64_t seed = p->seed * 0x9e3779b97f4a7c15ull + (uint64_t)pass;
		double f0 = lm_job_pass_fraction(j, pass, tp, lo);
		double f1 = lm_job_pass_fraction(j, pass + 1, tp, lo);
		if ((rc = fn(ud, j, pass, seed, f0, f1)) != 0)
			return rc;
	} while (lm_job_another_pass(j, pass, tp));
	j->stats->t_columns = t_columns ? *t_columns : lm_now() - tp;
	j->stats->passes = (size_t)pass;
	return lm_job_publish(j, "done", 1.0, 0.0f, pass, pass);
}
