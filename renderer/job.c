/* job.c -- the job toolkit (job.h): the job's buffers and device, its
 * progress and progressive images, passes of weighted and of shared
 * columns, the pass loop, and the rows of the row-based methods.
 *
 * DESIGN: every method renders through these, so every method takes the
 * device, reports progress, publishes images and stops at the pass count,
 * the time limit or the target error alike.  mrcs, importance and lightslice draw new
 * columns per pass from what they computed once and average the passes
 * (lmi_job_passes over lmi_job_columns); visclust and clustvis render one
 * pass of shared columns.  Calls down only (oracle, G-buffer, util.h);
 * runs on the job's thread, with no state of its own.
 */
#include "job.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define COLUMN_BATCH LM_JOB_COLUMN_BATCH

/* lmi_job_columns' order: lmi_job_batches' permutation with its stream. */
void lmi_job_column_order(uint64_t seed, int pass, uint32_t *order, size_t n)
{
	lm_rng rng;
	lm_rng_seed(&rng, seed, 0xc0105u + (uint64_t)pass);
	lm_rng_permutation(&rng, order, n);
}
#define ROW_BATCH 16

int lmi_job_buffers(struct lmi_job *j)
{
	size_t npix = (size_t)j->gbuf->width * j->gbuf->height;
	j->image = lm_image_create(j->gbuf->width, j->gbuf->height);
	j->scratch = malloc(j->gbuf->count * 3 * sizeof(float));
	j->resolved = malloc(npix * 3 * sizeof(float));
	j->emission = malloc(npix * 3 * sizeof(float));
	j->pass_sum = calloc(npix * 3, sizeof(double));
	if (!j->image || !j->scratch || !j->resolved || !j->emission || !j->pass_sum ||
	    lmi_job_error_init(j) != 0) {
		lm_seterr(j->err, j->errlen, "out of memory for a %dx%d image", j->gbuf->width,
			  j->gbuf->height);
		return -ENOMEM;
	}
	int rc = lmi_job_poll(j);
	if (rc)
		return rc;
	lm_gbuffer_resolve(j->gbuf, j->gbuf->emission, j->emission);
	return lmi_job_poll(j);
}

void lmi_job_buffers_free(struct lmi_job *j)
{
	lm_image_free(j->image);
	free(j->scratch);
	free(j->resolved);
	free(j->emission);
	free(j->pass_sum);
	lmi_job_error_free(j);
	j->image = NULL;
	j->scratch = j->resolved = j->emission = NULL;
	j->pass_sum = NULL;
}

static int job_poll_cb(void *ud)
{
	return lmi_job_poll(ud) != 0;
}

static int device_upload(struct lmi_job *j)
{
	int rc;
	/* each step touches the whole image's worth of memory: a cancel is
	 * looked at between them */
	if ((rc = lmi_job_poll(j)) != 0)
		return rc;
	lm_oracle_set_poll(j->oracle, job_poll_cb, j);
	if ((rc = lm_oracle_set_gbuffer(j->oracle, j->gbuf)) != 0 ||
	    (rc = lmi_job_poll(j)) != 0 ||
	    (rc = lm_oracle_set_vpls(j->oracle, j->vset->vpls, j->vset->count)) != 0 ||
	    (rc = lmi_job_poll(j)) != 0 || (rc = lm_oracle_clear(j->oracle)) != 0 ||
	    (rc = lmi_job_poll(j)) != 0) {
		if (rc != -ECANCELED)
			lm_seterr(j->err, j->errlen, "uploading gather points and VPLs failed (%d)",
				  rc);
	}
	lm_oracle_set_poll(j->oracle, NULL, NULL); /* a leased oracle outlives the job */
	return rc;
}

int lmi_job_device_acquire(struct lmi_job *j)
{
	const struct lm_device_lease *l = j->params->lease;
	int fresh = !j->uploaded, rc;
	if (j->held)
		return 0;
	if (l) {
		struct lm_oracle *o = NULL;
		double t = lm_now();
		rc = l->acquire(l->ud, &o, &fresh, j->err, j->errlen);
		j->stats->t_device_wait += lm_now() - t;
		if (rc)
			return rc;
		j->oracle = o;
	}
	j->held = 1; /* from here lm_render's end gives it back, whatever happens */
	lm_oracle_get_stats(j->oracle, &j->os0);
	if (fresh && (rc = device_upload(j)) != 0)
		return rc;
	j->uploaded = 1;
	return 0;
}

void lmi_job_device_release(struct lmi_job *j)
{
	struct lm_oracle_stats os;
	if (!j->held)
		return;
	lm_oracle_get_stats(j->oracle, &os);
	j->stats->shadow_maps += os.shadow_maps - j->os0.shadow_maps;
	j->held = 0;
	if (j->params->lease) {
		j->params->lease->release(j->params->lease->ud);
		j->oracle = NULL;
	}
}

int lmi_job_cpu_stage(struct lmi_job *j, const char *stage, double fraction)
{
	if (j->params->lease)
		lmi_job_device_release(j);
	return lmi_job_report(j, stage, fraction);
}

int lmi_job_report(struct lmi_job *j, const char *stage, double fraction)
{
	j->stage = stage;
	j->fraction = fraction;
	if (!j->progress)
		return 0;
	struct lm_progress pr = { .stage = stage, .fraction = fraction,
				  .estimated_error = j->stats->estimated_error };
	return j->progress(j->ud, &pr) ? -ECANCELED : 0;
}

int lmi_job_poll(struct lmi_job *j)
{
	if (!j->stage || !j->progress)
		return 0;
	struct lm_progress pr = { .stage = j->stage, .fraction = j->fraction,
				  .estimated_error = j->stats->estimated_error, .poll = 1 };
	return j->progress(j->ud, &pr) ? -ECANCELED : 0;
}

int lmi_job_publish(struct lmi_job *j, const char *stage, double fraction, float scale,
		   int passes_in_image, int pass)
{
	size_t n = (size_t)j->gbuf->width * j->gbuf->height * 3;
	int rc = lm_oracle_read_image(j->oracle, j->scratch);
	if (rc) {
		lm_seterr(j->err, j->errlen, "reading the accumulated image failed (%d)", rc);
		return rc;
	}
	lm_gbuffer_resolve(j->gbuf, j->scratch, j->resolved);
	double inv = 1.0 / (passes_in_image > 0 ? passes_in_image : 1);
	for (size_t k = 0; k < n; k++)
		j->image->rgb[k] = j->emission[k] +
				   (float)((j->pass_sum[k] + (double)scale * j->resolved[k]) * inv);
	j->stats->progress_updates++;
	if (!j->progress)
		return 0;
	struct lm_progress pr = { .stage = stage, .fraction = fraction, .image = j->image,
				  .pass = pass, .estimated_error = j->stats->estimated_error,
				  .error_image = j->est.passes >= 2 ? j->error_image : NULL };
	return j->progress(j->ud, &pr) ? -ECANCELED : 0;
}

int lmi_job_end_pass(struct lmi_job *j, float scale)
{
	size_t n = (size_t)j->gbuf->width * j->gbuf->height * 3;
	int rc = lm_oracle_read_image(j->oracle, j->scratch);
	if (rc)
		return rc;
	lm_gbuffer_resolve(j->gbuf, j->scratch, j->resolved);
	for (size_t k = 0; k < n; k++)
		j->pass_sum[k] += (double)scale * j->resolved[k];
	lmi_job_error_pass(j, scale);
	return 0;
}

int lmi_job_column_progress(struct lmi_job *j, size_t done, size_t n, int pass, double frac0,
			   double frac1, double *last)
{
	if (done >= n)
		return 0;
	double now = lm_now(), every = j->params->progress_interval;
	double frac = frac0 + (frac1 - frac0) * (double)done / n;
	if (every < 0 || now - *last > (every > 0 ? every : 0.5)) {
		*last = now;
		return lmi_job_publish(j, "columns", frac, (float)n / done, pass, pass);
	}
	return lmi_job_report(j, "columns", frac);
}

int lmi_job_batches(struct lmi_job *j, size_t n, size_t batch, uint64_t seed, uint64_t stream,
		   int pass, double frac0, double frac1, lmi_job_batch_fn add, void *ud)
{
	uint32_t *order = malloc((n ? n : 1) * sizeof(*order));
	int rc = 0;
	double last = -INFINITY; /* the first batch publishes at once: a first image early */
	lm_rng rng;
	if (!order) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	lm_rng_seed(&rng, seed, stream);
	lm_rng_permutation(&rng, order, n);
	if ((rc = lmi_job_device_acquire(j)) != 0 || (rc = lm_oracle_clear(j->oracle)) != 0)
		goto out;
	for (size_t done = 0; done < n;) {
		size_t b = n - done < batch ? n - done : batch;
		if ((rc = add(ud, j, order + done, b)) != 0)
			goto out;
		done += b;
		if ((rc = lmi_job_column_progress(j, done, n, pass, frac0, frac1, &last)) != 0)
			goto out;
	}
	rc = lmi_job_end_pass(j, 1.0f);
out:
	free(order);
	return rc;
}

/* A batch of lmi_job_columns: columns idx[c] with weights w[c] (RGB alike). */
struct columns {
	const uint32_t *idx;
	const float *w;
};

static int add_columns(void *ud, struct lmi_job *j, const uint32_t *items, size_t b)
{
	const struct columns *c = ud;
	uint32_t bi[COLUMN_BATCH];
	float bw[COLUMN_BATCH * 3];
	for (size_t k = 0; k < b; k++) {
		bi[k] = c->idx[items[k]];
		bw[3 * k] = bw[3 * k + 1] = bw[3 * k + 2] = c->w[items[k]];
	}
	int rc = lm_oracle_add_columns(j->oracle, bi, bw, b);
	if (rc) {
		lm_seterr(j->err, j->errlen, "rendering columns failed (%d)", rc);
		return rc;
	}
	j->stats->columns += b;
	return 0;
}

int lmi_job_columns(struct lmi_job *j, const uint32_t *idx, const float *w, size_t n,
		   int pass, double frac0, double frac1, uint64_t seed)
{
	struct columns c = { idx, w };
	if (j->plan_columns && pass == 1) /* a split job's plan call: the host renders */
		return j->plan_columns(j, idx, w, n, pass, seed);
	return lmi_job_batches(j, n, COLUMN_BATCH, seed, 0xc0105u + (uint64_t)pass, pass, frac0,
			      frac1, add_columns, &c);
}

/* A batch (one cluster) of lmi_job_shared_clusters. */
struct shared {
	const uint32_t *offsets, *members, *reps;
	int nvis;
	float *w; /* room for the largest cluster's 3 weights a member */
};

static int add_shared(void *ud, struct lmi_job *j, const uint32_t *items, size_t b)
{
	const struct shared *sh = ud;
	size_t c = items[0];
	size_t m = sh->offsets[c + 1] - sh->offsets[c];
	int nv = 0;
	(void)b; /* batches of 1 */
	for (int v = 0; v < sh->nvis; v++)
		nv += sh->reps[c * sh->nvis + v] != UINT32_MAX;
	for (size_t k = 0; k < 3 * m && nv; k++)
		sh->w[k] = 1.0f / nv;
	for (int v = 0; v < sh->nvis && m; v++) {
		uint32_t r = sh->reps[c * sh->nvis + v];
		if (r == UINT32_MAX)
			continue;
		int rc = lm_oracle_add_shared_columns(j->oracle, r, &sh->members[sh->offsets[c]],
						      sh->w, m);
		if (rc) {
			lm_seterr(j->err, j->errlen, "rendering shared columns failed (%d)", rc);
			return rc;
		}
		j->stats->columns++;
	}
	return 0;
}

int lmi_job_shared_clusters(struct lmi_job *j, const uint32_t *offsets, const uint32_t *members,
			   size_t nclusters, const uint32_t *reps, int nvis, double frac0,
			   double frac1, uint64_t seed)
{
	size_t maxm = 1;
	for (size_t c = 0; c < nclusters; c++)
		if (offsets[c + 1] - offsets[c] > maxm)
			maxm = offsets[c + 1] - offsets[c];
	struct shared sh = { offsets, members, reps, nvis, malloc(maxm * 3 * sizeof(float)) };
	if (!sh.w) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	int rc = lmi_job_batches(j, nclusters, 1, seed, 0x5a4edu, 1, frac0, frac1, add_shared, &sh);
	free(sh.w);
	return rc;
}

int lmi_job_shared_pass(struct lmi_job *j, const uint32_t *offsets, const uint32_t *members,
		       size_t nclusters, const uint32_t *reps, int nvis, double frac0)
{
	double t = lm_now();
	int rc = lmi_job_shared_clusters(j, offsets, members, nclusters, reps, nvis, frac0, 1.0,
					j->params->seed * 0x9e3779b97f4a7c15ull + 1);
	if (rc)
		return rc;
	j->stats->t_columns = lm_now() - t;
	j->stats->passes = 1;
	return lmi_job_publish(j, "done", 1.0, 0.0f, 1, 1);
}

/* What ends the passes after `done` of them, or NULL when another one
 * fits: the target error (job_error.c: the estimate under it), the pass
 * count (with the passes alternation's rounds took the place of), then
 * the time limit, which counts from the job's origin (so rows and
 * clustering spend it too): a pass starts only if it ends by the
 * deadline at the average pace of the passes so far (t0: when they
 * began; the rounds' time is not a pass's). */
static const char *stop_reason(const struct lmi_job *j, int done, double t0)
{
	if (lmi_job_error_reached(j))
		return "target_error";
	if (done + j->round_passes >= j->params->passes)
		return "passes";
	if (j->params->time_limit > 0) {
		double now = lm_now(), per = (now - t0 - j->t_rounds) / done;
		if (now + per > j->t_origin + j->params->time_limit)
			return "time_limit";
	}
	return NULL;
}

int lmi_job_another_pass(const struct lmi_job *j, int done, double t0)
{
	return stop_reason(j, done, t0) == NULL;
}

/* Progress at the start of pass (1-based): lo + (1 - lo) times the share
 * of the pass budget or of the time from t0 to the deadline; with a
 * target error, the share of the passes the estimate says it needs (its
 * variance falls as 1 / passes), if that is further along. */
double lmi_job_pass_fraction(const struct lmi_job *j, int pass, double t0, double lo)
{
	const struct lm_render_params *p = j->params;
	double f;
	if (p->time_limit > 0 && p->passes > 1) {
		double left = j->t_origin + p->time_limit - t0;
		f = left > 0 ? fmin(1.0, (lm_now() - t0) / left) : 1.0;
	} else {
		f = (double)(pass - 1) / p->passes;
	}
	double e = j->stats->estimated_error;
	if (p->target_error > 0 && e >= 0 && j->est.passes > 0) {
		double need = fmax(pass, j->est.passes * (e / p->target_error) * (e / p->target_error));
		f = fmax(f, fmin(1.0, (double)(pass - 1) / need));
	}
	return lo + (1.0 - lo) * f;
}

int lmi_job_passes(struct lmi_job *j, double lo, lmi_job_pass_fn fn, void *ud,
		  const double *t_columns)
{
	const struct lm_render_params *p = j->params;
	int pass = 0, rc;
	const char *stop;
	double tp = lm_now();
	do {
		pass++;
		uint64_t seed = p->seed * 0x9e3779b97f4a7c15ull + (uint64_t)pass;
		double f0 = lmi_job_pass_fraction(j, pass, tp, lo);
		double f1 = lmi_job_pass_fraction(j, pass + 1, tp, lo);
		double t = lm_now();
		if ((j->pass_start && (rc = j->pass_start(j, pass)) != 0) ||
		    (rc = fn(ud, j, pass, seed, f0, f1)) != 0)
			return rc;
		j->stats->t_pass_max = fmax(j->stats->t_pass_max, lm_now() - t);
	} while (!(stop = stop_reason(j, pass, tp)));
	snprintf(j->stats->stopped_by, sizeof(j->stats->stopped_by), "%s", stop);
	j->stats->t_columns = t_columns ? *t_columns : lm_now() - tp;
	j->stats->passes = (size_t)pass;
	return lmi_job_publish(j, "done", 1.0, 0.0f, pass, pass);
}

float *lmi_job_vpl_powers(const struct lmi_job *j)
{
	const struct lm_vpl_set *vs = j->vset;
	float *p = malloc((vs->count ? vs->count : 1) * sizeof(*p));
	if (p)
		for (size_t k = 0; k < vs->count; k++)
			p[k] = lm_vpl_luminous_weight(&vs->vpls[k]);
	return p;
}

/* One of pixel i's samples, uniformly (its filter weights are equal):
 * the pixel's own point when it has one sample, drawing nothing, so an
 * spp-1 G-buffer picks the rows it always did. */
uint32_t lmi_job_pick_sample(const struct lm_gbuffer *g, uint32_t i, lm_rng *rng)
{
	uint32_t e = g->extra[i + 1] - g->extra[i];
	if (!e)
		return i;
	uint32_t k = lm_rng_below(rng, e + 1);
	return k ? g->extra[i] + k - 1 : i;
}

/* Stratified rows: one random valid gather point per block of pixels (a
 * random pixel, then one of its samples).  Returns the count written to
 * pix (room for `rows` + the grid's rounding: 2*rows). */
size_t lmi_job_pick_rows(const struct lmi_job *j, int rows, uint64_t seed, uint32_t *pix)
{
	const struct lm_gbuffer *g = j->gbuf;
	int W = g->width, H = g->height;
	int gx = (int)lround(sqrt((double)rows * W / H));
	if (gx < 1)
		gx = 1;
	if (gx > W)
		gx = W;
	int gy = (rows + gx - 1) / gx;
	if (gy > H)
		gy = H;
	lm_rng rng;
	lm_rng_seed(&rng, seed, 0x70f5u);
	size_t n = 0;
	for (int by = 0; by < gy; by++)
		for (int bx = 0; bx < gx && n < (size_t)rows; bx++) {
			int x0 = bx * W / gx, x1 = (bx + 1) * W / gx;
			int y0 = by * H / gy, y1 = (by + 1) * H / gy;
			if (x1 <= x0 || y1 <= y0)
				continue;
			/* A few tries for a pixel that sees a surface. */
			for (int t = 0; t < 16; t++) {
				int x = x0 + (int)lm_rng_below(&rng, (uint32_t)(x1 - x0));
				int y = y0 + (int)lm_rng_below(&rng, (uint32_t)(y1 - y0));
				uint32_t i = lmi_job_pick_sample(g, (uint32_t)(y * W + x), &rng);
				if (g->valid[i]) {
					pix[n++] = i;
					break;
				}
			}
		}
	/* Blocks that see only sky give their rows to random valid pixels
	 * elsewhere, so the budget is spent (a pixel may then repeat). */
	for (size_t t = 0; n < (size_t)rows && t < 64 * (size_t)rows; t++) {
		uint32_t i = lmi_job_pick_sample(g, lm_rng_below(&rng, (uint32_t)(W * H)), &rng);
		if (g->valid[i])
			pix[n++] = i;
	}
	return n;
}

/* A batch of rows into the reduced matrix: light by light, so each light's
 * 3b values are written together (row by row, every write would touch a
 * new cache line: 100k lights x 300 rows of misses, seconds). */
struct transpose {
	const float *batch;
	float *reduced;
	size_t n, dim, r0, b;
};

static void pass_transpose(void *ctx, size_t c0, size_t c1)
{
	const struct transpose *t = ctx;
	for (size_t c = c0; c < c1; c++) {
		float *dst = &t->reduced[c * t->dim + 3 * t->r0];
		for (size_t k = 0; k < t->b; k++) {
			const float *src = &t->batch[(k * t->n + c) * 3];
			dst[3 * k] = src[0];
			dst[3 * k + 1] = src[1];
			dst[3 * k + 2] = src[2];
		}
	}
}

/* The R rows into the first 3R values of each column of reduced, whose
 * columns are dim floats apart (MRCS: the probe's sketch follows). */
int lmi_job_explore_stride(struct lmi_job *j, const uint32_t *pix, size_t R, float *reduced,
			  size_t dim)
{
	return lmi_job_explore_range(j, pix, R, reduced, dim, 0.05, 0.3);
}

int lmi_job_explore_range(struct lmi_job *j, const uint32_t *pix, size_t R, float *reduced,
			 size_t dim, double f0, double f1)
{
	size_t n = j->vset->count;
	float *batch = malloc(ROW_BATCH * n * 3 * sizeof(float));
	int rc = 0;
	if (!batch) {
		lm_seterr(j->err, j->errlen, "out of memory for rows");
		return -ENOMEM;
	}
	for (size_t r0 = 0; r0 < R; r0 += ROW_BATCH) {
		size_t b = R - r0 < ROW_BATCH ? R - r0 : ROW_BATCH;
		if ((rc = lm_oracle_rows(j->oracle, &pix[r0], b, batch)) != 0) {
			lm_seterr(j->err, j->errlen, "computing rows failed (%d)", rc);
			break;
		}
		struct transpose tr = { batch, reduced, n, dim, r0, b };
		lm_parallel_for(n, j->params->threads, pass_transpose, &tr);
		if ((rc = lmi_job_report(j, "rows", f0 + (f1 - f0) * (double)(r0 + b) / R)) != 0)
			break;
	}
	free(batch);
	return rc;
}

int lmi_job_explore(struct lmi_job *j, const uint32_t *pix, size_t R, float *reduced)
{
	return lmi_job_explore_stride(j, pix, R, reduced, 3 * R);
}
