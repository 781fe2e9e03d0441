/* render.c -- lm_render: VPLs, G-buffer, oracle, then the method; see
 * render.h.  Builds the job (job.h) that the method renders with; the
 * parameters it resolves first are render_params.c's. */
#include "render.h"
#include "method_local.h"
#include "frames_local.h"
#include "bvh.h"
#include "gl.h"
#include "scene.h"
#include "split.h"
#include "util.h"

#include <errno.h>
#include <string.h>

typedef int (*method_fn)(struct lmi_job *);
static const method_fn methods[LM_METHOD_COUNT] = {
	[LM_METHOD_REFERENCE] = lmi_method_reference,
	[LM_METHOD_MRCS] = lmi_method_mrcs,
	[LM_METHOD_IMPORTANCE] = lmi_method_importance,
	[LM_METHOD_LIGHTSLICE] = lmi_method_lightslice,
	[LM_METHOD_VISCLUST] = lmi_method_visclust,
	[LM_METHOD_CLUSTVIS] = lmi_method_clustvis,
	[LM_METHOD_LIGHTCUTS] = lmi_method_lightcuts,
	[LM_METHOD_TENSOR] = lmi_method_tensor,
	[LM_METHOD_COMPLETION] = lmi_method_completion,
	[LM_METHOD_PATHTRACE] = lmi_method_pathtrace,
};

int lm_render_default_light(const struct lm_render_params *p)
{
	return p->no_default_light ? LM_DEFAULT_LIGHT_OFF
	       : p->default_light_on ? LM_DEFAULT_LIGHT_ON
				     : LM_DEFAULT_LIGHT_AUTO;
}

/* What lm_render decides once the parameters are resolved, recorded in
 * stats: the default light (env) where the scene has none (resolve refused
 * that if it is not allowed), and the visibility by the one rule
 * (lm_render_visibility: auto from the GL renderer, lightcuts on rays; a
 * host that decided it already leaves nothing to decide).  -EINVAL when
 * shadow maps are asked for with no GL context. */
static int render_choose(struct lm_render_params *p, const struct lm_scene *scene,
			 struct lm_sky *env, struct lm_render_stats *stats, char *err,
			 size_t errlen)
{
	if (lm_scene_default_light(scene, p->sky, lm_render_default_light(p), NULL)) {
		lm_scene_default_sky(scene, env);
		p->sky = env;
		stats->default_light = 1;
	}
	struct lm_visibility_host h = { .gl_renderer = p->gl ? lm_gl_renderer(p->gl) : NULL,
					.has_gl = p->gl || p->oracle || p->lease };
	int rc = lm_render_visibility(p, 0, &h, stats->visibility_why,
				      sizeof(stats->visibility_why), err, errlen);
	stats->visibility = p->visibility;
	if (rc)
		return rc;
	stats->dmin = p->dmin;
	return 0;
}

/* What lm_render made for the job and frees at its end (NULL: not made,
 * or the host's). */
struct render_own {
	struct lm_vpl_set *vpls;
	struct lm_gbuffer *gbuf;
	struct lm_oracle *oracle;
};

/* A stage of lm_render: run by run_stage after its progress report, and
 * timed.  0, or a negative errno with the job's err set. */
typedef int (*stage_fn)(struct lmi_job *j, struct render_own *own);

static int run_stage(struct lmi_job *j, struct render_own *own, const char *name,
		     double fraction, stage_fn fn, double *seconds)
{
	int rc = lmi_job_report(j, name, fraction);
	if (rc)
		return rc;
	double t = lm_now();
	if ((rc = fn(j, own)) == 0)
		*seconds = lm_now() - t;
	return rc;
}

/* The cancel check of a stage that runs from fraction f0 to f1 of the
 * job (the VPL trace's batches, the G-buffer's bands): its progress
 * reported, and the host's answer kept. */
struct stage_poll {
	struct lmi_job *j;
	double f0, f1;
	int rc;
};

static int stage_poll(void *ud, double fraction)
{
	struct stage_poll *sp = ud;
	sp->j->fraction = sp->f0 + (sp->f1 - sp->f0) * fraction;
	sp->rc = lmi_job_poll(sp->j);
	return sp->rc != 0;
}

/* The job's VPLs: the host's set, or traced from the parameters. */
static int stage_vpls(struct lmi_job *j, struct render_own *own)
{
	const struct lm_render_params *p = j->params;
	static const struct lm_vpl_set none = { 0 }; /* pathtrace samples the lights itself */
	if (p->method == LM_METHOD_PATHTRACE) {
		j->vset = &none;
		return 0;
	}
	if (p->vpl_set) {
		j->vset = p->vpl_set;
	} else {
		struct stage_poll sp = { j, 0.0, 0.02, 0 };
		struct lm_vpl_params vp = { .count = p->vpls, .seed = p->seed, .sky = p->sky,
					    .max_bounces = p->bounces, .poll = stage_poll, .poll_ud = &sp };
		own->vpls = lm_vpl_trace(j->scene, j->bvh, &vp, j->err, j->errlen);
		if (!own->vpls)
			return sp.rc ? sp.rc : -EINVAL; /* the poll's -ECANCELED */
		j->vset = own->vpls;
	}
	j->stats->nvpls = j->vset->count;
	lm_vpl_shortfall(j->vset, p->vpls, j->stats->vpls_short, sizeof(j->stats->vpls_short));
	return 0;
}

static int stage_gbuffer(struct lmi_job *j, struct render_own *own)
{
	const struct lm_render_params *p = j->params;
	struct stage_poll sp = { j, 0.02, 0.03, 0 };
	struct lm_gbuffer_poll gp = { stage_poll, &sp };
	int rc = lm_gbuffer_build_opt(j->scene, j->bvh,
				  p->camera ? p->camera : lm_scene_pick_camera(j->scene, p->camera_pick),
				  p->sky, p->width, p->height, p->spp, p->shadow_edges, &gp, &own->gbuf, j->err,
				  j->errlen);
	if (rc)
		return rc == -ECANCELED ? rc : -EINVAL;
	j->gbuf = own->gbuf;
	j->stats->gather_points = own->gbuf->samples;
	j->stats->edge_pixels = own->gbuf->edge_pixels;
	return 0;
}

/* The oracle: the host's lease, its oracle, or one made here; then taken
 * (gather points and VPLs uploaded).  Its own stage, so a wait for a
 * leased device is not booked to the G-buffer by hosts that time stages
 * from these reports. */
static int stage_oracle(struct lmi_job *j, struct render_own *own)
{
	const struct lm_render_params *p = j->params;
	if (!p->lease && p->oracle) {
		j->oracle = p->oracle;
	} else if (!p->lease) {
		struct lm_oracle_desc od = { .visibility = p->visibility, .scene = j->scene,
					     .bvh = j->bvh, .gl = p->gl, .shader_dir = p->shader_dir,
					     .cube_size = p->cube_size, .threads = p->threads,
					     .dmin = p->dmin };
		if (!(j->oracle = own->oracle = lm_oracle_create(&od, j->err, j->errlen)))
			return -EINVAL;
	}
	int rc = lmi_job_poll(j);
	return rc ? rc : lmi_job_device_acquire(j);
}

int lm_render(const struct lm_scene *scene, const struct lm_bvh *bvh,
	      const struct lm_render_params *params, struct lm_image **out,
	      struct lm_render_stats *stats, lm_progress_fn progress, void *ud,
	      char *err, size_t errlen)
{
	struct lm_render_params p = *params;
	struct lm_render_stats local_stats;
	struct lm_sky env;
	struct render_own own = { 0 };
	double t0 = lm_now();
	int rc;

	*out = NULL;
	if (!stats)
		stats = &local_stats;
	memset(stats, 0, sizeof(*stats));
	stats->estimated_error = -1;
	if ((rc = lm_render_params_resolve(&p, scene, err, errlen)) != 0 ||
	    (rc = render_choose(&p, scene, &env, stats, err, errlen)) != 0)
		return rc;
	struct lmi_job job = { .scene = scene, .bvh = bvh, .params = &p, .stats = stats,
			      .progress = progress, .ud = ud, .err = err, .errlen = errlen,
			      .t_origin = p.t_origin > 0 ? p.t_origin : t0,
			      .plan_columns = lmi_job_split_planning(&p) ? lmi_job_split_plan : NULL,
			      .pass_start = lmi_job_pass_start };
	rc = run_stage(&job, &own, "vpls", 0.0, stage_vpls, &stats->t_vpls);
	if (!rc)
		rc = run_stage(&job, &own, "gbuffer", 0.02, stage_gbuffer, &stats->t_gbuffer);
	if (!rc)
		rc = run_stage(&job, &own, "oracle_setup", 0.03, stage_oracle, &stats->t_oracle);
	if (!rc)
		rc = lmi_job_buffers(&job);
	if (!rc)
		rc = lmi_job_compensate(&job, 1);
	/* The method, or one part of a split job (split.h); a plan call's plan
	 * handed over is a success, its image the last published. */
	if (!rc)
		rc = p.split && p.split->part >= 0 ? lmi_job_split_part(&job) : methods[p.method](&job);
	if (rc == LM_SPLIT_PLANNED)
		rc = 0;
	if (!rc) {
		*out = job.image;
		job.image = NULL;
	}
	lmi_job_device_release(&job);
	stats->t_total = lm_now() - t0;
	if (p.time_limit > 0)
		stats->time_overshoot = lm_now() - (job.t_origin + p.time_limit);
	lmi_job_buffers_free(&job);
	lmi_job_truth_free(&job);
	lm_oracle_destroy(own.oracle);
	lm_gbuffer_free(own.gbuf);
	lm_vpl_set_free(own.vpls);
	return rc;
}
