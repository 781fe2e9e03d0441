/* render.c -- lm_render: VPLs, G-buffer, oracle, then the method; see
 * render.h.  Owns the per-job state (struct lm_job) and the progressive
 * image composition shared by every method. */
#include "method_local.h"
#include "bvh.h"
#include "gl.h"
#include "params.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static const char *const method_names[LM_METHOD_COUNT] = {
	[LM_METHOD_REFERENCE] = "reference",
	[LM_METHOD_MRCS] = "mrcs",
	[LM_METHOD_IMPORTANCE] = "importance",
	[LM_METHOD_LIGHTSLICE] = "lightslice",
	[LM_METHOD_VISCLUST] = "visclust",
	[LM_METHOD_CLUSTVIS] = "clustvis",
	[LM_METHOD_LIGHTCUTS] = "lightcuts",
};

const char *lm_method_name(enum lm_method m)
{
	return (unsigned)m < LM_METHOD_COUNT ? method_names[m] : "?";
}

int lm_method_parse(const char *s)
{
	for (int m = 0; m < LM_METHOD_COUNT; m++)
		if (method_names[m] && !strcmp(s, method_names[m]))
			return m;
	return -1;
}

#define LM_MAX_PIXELS (16u << 20) /* ~300 bytes a pixel in flight: about 5 GB */
#define LM_MAX_REDUCED ((size_t)4 << 30) /* bytes of rows x VPLs x RGB floats */

/* Defaults and per-value ranges come from params.h's table; what depends
 * on several values (pixels, the reduced matrix) is checked here. */
int lm_render_params_resolve(struct lm_render_params *p, const struct lm_scene *s,
			     char *err, size_t errlen)
{
	size_t nq;
	const struct lm_param *q = lm_params(&nq);

	if (!p->passes)
		p->passes = p->time_limit > 0 ? 100000 : 1; /* a time limit alone: until it */
	if (p->dmin <= 0 && s)
		p->dmin = lm_scene_default_dmin(s);
	if ((unsigned)p->method >= LM_METHOD_COUNT) {
		lm_seterr(err, errlen, "method: unknown (%d)", (int)p->method);
		return -EINVAL;
	}
	for (size_t i = 0; i < nq; i++) {
		if (q[i].store == LM_STORE_NONE)
			continue;
		double v = lm_param_get(p, &q[i]);
		if (lm_param_unset_zero(p, &q[i])) {
			lm_param_set(p, &q[i], v = q[i].def); /* 0 not stored: the default */
		} else if (v == 0 && q[i].min > 0) { /* 0: the default */
			if (q[i].def == 0)
				continue; /* decided where it is used (threads: all cores) */
			lm_param_set(p, &q[i], v = q[i].def);
		}
		if (lm_param_check(&q[i], v, NULL, err, errlen))
			return -EINVAL;
	}
	if ((size_t)p->width * p->height > LM_MAX_PIXELS) {
		lm_seterr(err, errlen, "width/height: %dx%d is over %u pixels", p->width, p->height,
			  LM_MAX_PIXELS);
		return -EINVAL;
	}
	/* The reduced matrix of the row-based methods lives in memory; refuse
	 * one that cannot, rather than be killed touching it. */
	int nrows = p->method == LM_METHOD_LIGHTSLICE ? p->slices : p->rows;
	int uses_rows = p->method == LM_METHOD_MRCS || p->method == LM_METHOD_VISCLUST ||
			p->method == LM_METHOD_LIGHTSLICE;
	/* MRCS's probe adds its sketch's pseudo-rows. */
	size_t all = (size_t)nrows + (p->method == LM_METHOD_MRCS ? LM_PROBE_SKETCH : 0);
	if (uses_rows && all * p->vpls * 3 * sizeof(float) > LM_MAX_REDUCED) {
		lm_seterr(err, errlen,
			  "%s: %d %s x %zu VPLs is a %.1f GB reduced matrix (limit %.0f GB)",
			  p->method == LM_METHOD_LIGHTSLICE ? "slices" : "rows", nrows,
			  p->method == LM_METHOD_LIGHTSLICE ? "slices" : "rows", p->vpls,
			  (double)all * p->vpls * 12 / 1e9, (double)LM_MAX_REDUCED / 1e9);
		return -EINVAL;
	}
	if ((unsigned)p->visibility > LM_VIS_AUTO) {
		lm_seterr(err, errlen, "visibility: unknown (%d)", (int)p->visibility);
		return -EINVAL;
	}
	if (s && p->no_default_light && !lm_scene_has_light(s, p->sky)) {
		lm_seterr(err, errlen, "%s", LM_NO_LIGHT_MESSAGE);
		return -EINVAL;
	}
	return 0;
}

static int device_upload(struct lm_job *j)
{
	int rc;
	if ((rc = lm_oracle_set_gbuffer(j->oracle, j->gbuf)) != 0 ||
	    (rc = lm_oracle_set_vpls(j->oracle, j->vset->vpls, j->vset->count)) != 0 ||
	    (rc = lm_oracle_clear(j->oracle)) != 0)
		lm_seterr(j->err, j->errlen, "uploading gather points and VPLs failed (%d)", rc);
	return rc;
}

int lm_job_device_acquire(struct lm_job *j)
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

/* Counts the oracle's shadow maps since it was taken and, with a lease,
 * gives it back. */
static void device_release(struct lm_job *j)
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

int lm_job_cpu_stage(struct lm_job *j, const char *stage, double fraction)
{
	if (j->params->lease)
		device_release(j);
	return lm_job_report(j, stage, fraction);
}

int lm_job_report(struct lm_job *j, const char *stage, double fraction)
{
	if (!j->progress)
		return 0;
	struct lm_progress pr = { .stage = stage, .fraction = fraction };
	return j->progress(j->ud, &pr) ? -ECANCELED : 0;
}

int lm_job_publish(struct lm_job *j, const char *stage, double fraction, float scale,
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
				  .pass = pass };
	return j->progress(j->ud, &pr) ? -ECANCELED : 0;
}

int lm_job_end_pass(struct lm_job *j, float scale)
{
	size_t n = (size_t)j->gbuf->width * j->gbuf->height * 3;
	int rc = lm_oracle_read_image(j->oracle, j->scratch);
	if (rc)
		return rc;
	lm_gbuffer_resolve(j->gbuf, j->scratch, j->resolved);
	for (size_t k = 0; k < n; k++)
		j->pass_sum[k] += (double)scale * j->resolved[k];
	return 0;
}

#define COLUMN_BATCH 16

int lm_job_column_progress(struct lm_job *j, size_t done, size_t n, int pass, double frac0,
			   double frac1, double *last)
{
	if (done >= n)
		return 0;
	double now = lm_now(), every = j->params->progress_interval;
	double frac = frac0 + (frac1 - frac0) * (double)done / n;
	if (every < 0 || now - *last > (every > 0 ? every : 0.5)) {
		*last = now;
		return lm_job_publish(j, "columns", frac, (float)n / done, pass, pass);
	}
	return lm_job_report(j, "columns", frac);
}

int lm_job_columns(struct lm_job *j, const uint32_t *idx, const float *w, size_t n,
		   int pass, double frac0, double frac1, uint64_t seed)
{
	uint32_t *order = malloc((n ? n : 1) * sizeof(*order));
	uint32_t bi[COLUMN_BATCH];
	float bw[COLUMN_BATCH * 3];
	int rc = 0;
	double last = -INFINITY; /* the first batch publishes at once: a first image early */
	lm_rng rng;
	if (!order) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	lm_rng_seed(&rng, seed, 0xc0105u + (uint64_t)pass);
	lm_rng_permutation(&rng, order, n);
	if ((rc = lm_job_device_acquire(j)) != 0 || (rc = lm_oracle_clear(j->oracle)) != 0)
		goto out;
	for (size_t done = 0; done < n;) {
		size_t b = n - done < COLUMN_BATCH ? n - done : COLUMN_BATCH;
		for (size_t k = 0; k < b; k++) {
			uint32_t c = order[done + k];
			bi[k] = idx[c];
			bw[3 * k] = bw[3 * k + 1] = bw[3 * k + 2] = w[c];
		}
		if ((rc = lm_oracle_add_columns(j->oracle, bi, bw, b)) != 0) {
			lm_seterr(j->err, j->errlen, "rendering columns failed (%d)", rc);
			goto out;
		}
		done += b;
		j->stats->columns += b;
		if ((rc = lm_job_column_progress(j, done, n, pass, frac0, frac1, &last)) != 0)
			goto out;
	}
	rc = lm_job_end_pass(j, 1.0f);
out:
	free(order);
	return rc;
}

typedef int (*method_fn)(struct lm_job *);
static const method_fn methods[LM_METHOD_COUNT] = {
	[LM_METHOD_REFERENCE] = lm_method_reference,
	[LM_METHOD_MRCS] = lm_method_mrcs,
	[LM_METHOD_IMPORTANCE] = lm_method_importance,
	[LM_METHOD_LIGHTSLICE] = lm_method_lightslice,
	[LM_METHOD_VISCLUST] = lm_method_visclust,
	[LM_METHOD_CLUSTVIS] = lm_method_clustvis,
	[LM_METHOD_LIGHTCUTS] = lm_method_lightcuts,
};

int lm_render(const struct lm_scene *scene, const struct lm_bvh *bvh,
	      const struct lm_render_params *params, struct lm_image **out,
	      struct lm_render_stats *stats, lm_progress_fn progress, void *ud,
	      char *err, size_t errlen)
{
	struct lm_render_params p = *params;
	struct lm_render_stats local_stats;
	struct lm_vpl_set *own_vpls = NULL;
	struct lm_gbuffer *gbuf = NULL;
	struct lm_oracle *oracle = NULL;
	struct lm_job job = { 0 };
	int rc;
	double t0 = lm_now(), t;

	*out = NULL;
	if (!stats)
		stats = &local_stats;
	memset(stats, 0, sizeof(*stats));
	if ((rc = lm_render_params_resolve(&p, scene, err, errlen)) != 0)
		return rc;
	struct lm_sky env;
	if (!lm_scene_has_light(scene, p.sky)) { /* resolve refused it if not allowed */
		lm_scene_default_sky(scene, &env);
		p.sky = &env;
		stats->default_light = 1;
	}
	if (p.visibility == LM_VIS_AUTO)
		p.visibility = lm_visibility_choose(p.gl ? lm_gl_renderer(p.gl) : NULL,
						    stats->visibility_why,
						    sizeof(stats->visibility_why));
	if (p.method == LM_METHOD_LIGHTCUTS && p.visibility != LM_VIS_RAYTRACE) {
		/* One ray per cut node and gather point: no shadow map serves that. */
		p.visibility = LM_VIS_RAYTRACE;
		lm_seterr(stats->visibility_why, sizeof(stats->visibility_why),
			  "lightcuts traces one occlusion ray per cut node (Embree)");
	}
	stats->visibility = p.visibility;
	if (p.visibility == LM_VIS_SHADOWMAP && !p.gl && !p.oracle && !p.lease) {
		lm_seterr(err, errlen, "visibility shadowmap needs a GL context");
		return -EINVAL;
	}
	stats->dmin = p.dmin;
	job = (struct lm_job){ .scene = scene, .bvh = bvh, .params = &p, .stats = stats,
			       .progress = progress, .ud = ud, .err = err, .errlen = errlen,
			       .t_origin = p.t_origin > 0 ? p.t_origin : t0 };

	if ((rc = lm_job_report(&job, "vpls", 0.0)) != 0)
		goto out;
	t = lm_now();
	if (p.vpl_set) {
		job.vset = p.vpl_set;
	} else {
		struct lm_vpl_params vp = { .count = p.vpls, .seed = p.seed, .sky = p.sky };
		own_vpls = lm_vpl_trace(scene, bvh, &vp, err, errlen);
		if (!own_vpls) {
			rc = -EINVAL;
			goto out;
		}
		job.vset = own_vpls;
	}
	stats->t_vpls = lm_now() - t;
	stats->nvpls = job.vset->count;

	if ((rc = lm_job_report(&job, "gbuffer", 0.02)) != 0)
		goto out;
	t = lm_now();
	gbuf = lm_gbuffer_create_spp(scene, bvh, p.camera, p.sky, p.width, p.height, p.spp, err,
				     errlen);
	if (!gbuf) {
		rc = -EINVAL;
		goto out;
	}
	job.gbuf = gbuf;
	stats->t_gbuffer = lm_now() - t;
	stats->gather_points = gbuf->samples;
	stats->edge_pixels = gbuf->edge_pixels;

	/* Its own stage, so a wait for a leased device is not booked to the
	 * G-buffer by hosts that time stages from these reports. */
	if ((rc = lm_job_report(&job, "oracle_setup", 0.03)) != 0)
		goto out;
	t = lm_now();
	if (!p.lease) {
		struct lm_oracle_desc od = { .visibility = p.visibility, .scene = scene, .bvh = bvh,
					     .gl = p.gl, .shader_dir = p.shader_dir,
					     .cube_size = p.cube_size, .threads = p.threads,
					     .dmin = p.dmin };
		oracle = p.oracle ? p.oracle : lm_oracle_create(&od, err, errlen);
		if (!oracle) {
			rc = -EINVAL;
			goto out;
		}
		job.oracle = oracle;
	}
	if ((rc = lm_job_device_acquire(&job)) != 0)
		goto out;
	stats->t_oracle = lm_now() - t;

	size_t npix = (size_t)p.width * p.height;
	job.image = lm_image_create(p.width, p.height);
	job.scratch = malloc(gbuf->count * 3 * sizeof(float));
	job.resolved = malloc(npix * 3 * sizeof(float));
	job.emission = malloc(npix * 3 * sizeof(float));
	job.pass_sum = calloc(npix * 3, sizeof(double));
	if (!job.image || !job.scratch || !job.resolved || !job.emission || !job.pass_sum) {
		lm_seterr(err, errlen, "out of memory for a %dx%d image", p.width, p.height);
		rc = -ENOMEM;
		goto out;
	}
	lm_gbuffer_resolve(gbuf, gbuf->emission, job.emission);
	rc = methods[p.method](&job);
	if (rc == 0) {
		*out = job.image;
		job.image = NULL;
	}
out:
	device_release(&job);
	stats->t_total = lm_now() - t0;
	if (p.time_limit > 0)
		stats->time_overshoot = lm_now() - (job.t_origin + p.time_limit);
	lm_image_free(job.image);
	free(job.scratch);
	free(job.resolved);
	free(job.emission);
	free(job.pass_sum);
	if (oracle && oracle != p.oracle)
		lm_oracle_destroy(oracle);
	lm_gbuffer_free(gbuf);
	lm_vpl_set_free(own_vpls);
	return rc;
}
