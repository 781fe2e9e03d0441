/* job_json.c -- a job's document and the job list (jobs.h): its
 * parameters as resolved, state, stage clock, timeline, event log,
 * estimate, frames and farm fields, as GET /v1/jobs/{id} and the feeds
 * serve it. */
#include "jobs_local.h"
#include "render_json.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

json_t *lmd_jobs_list(struct lmd_jobs *t)
{
	json_t *a = json_array();
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job *j = t->head; j; j = j->next)
		json_array_append_new(a, lmd_job_json(j));
	pthread_mutex_unlock(&t->mu);
	return a;
}

static json_t *seconds_json(struct lmd_job *j)
{
	json_t *o = json_object();
	for (int k = 0; k < LMD_NSTAGES; k++) {
		double v = j->stage_seconds[k];
		if (j->state == LMD_RUNNING && !strcmp(j->stage, lmd_job_stage_name(k)))
			v += lm_now() - j->t_stage_start;
		if (v > 0)
			json_object_set_new(o, lmd_job_stage_name(k), json_real(v));
	}
	if (j->has_stats) {
		const struct lm_render_stats *s = &j->stats;
		json_object_set_new(o, "render_total", json_real(s->t_total));
		json_object_set_new(o, "device_wait", json_real(s->t_device_wait));
		if (j->spec.params.time_limit > 0)
			json_object_set_new(o, "time_limit_overshoot", json_real(s->time_overshoot));
	}
	double end = j->t_end ? j->t_end : lm_now();
	json_object_set_new(o, "queued", json_real((j->t_start ? j->t_start : end) - j->t_submit));
	if (j->t_start)
		json_object_set_new(o, "running", json_real(end - j->t_start));
	if (j->first_image > 0)
		json_object_set_new(o, "first_image", json_real(j->first_image));
	return o;
}

/* The event log as [{"t", "event", "detail"}, ...] (j->mu held). */
static json_t *events_json(const struct lmd_job *j)
{
	json_t *a = json_array();
	const char *p = j->events, *end = j->events ? j->events + j->events_len : NULL;
	while (p && p < end) {
		const char *nl = memchr(p, '\n', (size_t)(end - p));
		if (!nl)
			nl = end;
		const char *t1 = memchr(p, '\t', (size_t)(nl - p));
		const char *t2 = t1 ? memchr(t1 + 1, '\t', (size_t)(nl - t1 - 1)) : NULL;
		if (t1 && t2) {
			char kind[64], detail[700];
			snprintf(kind, sizeof(kind), "%.*s", (int)(t2 - t1 - 1), t1 + 1);
			snprintf(detail, sizeof(detail), "%.*s", (int)(nl - t2 - 1), t2 + 1);
			json_t *e = json_pack("{s:f, s:s}", "t", atof(p), "event", kind);
			if (e && detail[0])
				json_object_set_new(e, "detail", json_string(detail));
			if (e)
				json_array_append_new(a, e);
		}
		p = nl + 1;
	}
	return a;
}

/* The timeline: [t, progress, version] points (j->mu held). */
static json_t *timeline_json(const struct lmd_job *j)
{
	json_t *tl = json_array();
	for (int k = 0; k < j->ntimeline; k++)
		json_array_append_new(tl, json_pack("[f, f, I]", (double)j->timeline[k].t,
						    (double)j->timeline[k].progress,
						    (json_int_t)j->timeline[k].version));
	return tl;
}

/* What the render's stats say, once it has them: counts, the error
 * estimate and what stopped the passes, and each method's own figures
 * (j->mu held). */
static void stats_json_locked(struct lmd_job *j, json_t *o)
{
	if (j->has_stats)
		json_object_set_new(o, "counts",
				    json_pack("{s:I, s:I, s:I, s:I, s:I}", "vpls",
					      (json_int_t)j->stats.nvpls, "columns",
					      (json_int_t)j->stats.columns, "clusters",
					      (json_int_t)j->stats.clusters, "passes",
					      (json_int_t)j->stats.passes, "progress_updates",
					      (json_int_t)j->stats.progress_updates));
	/* The estimate of the passes so far (null before the second pass, and
	 * for methods without passes); then what ended them. */
	json_object_set_new(o, "estimated_error",
			    j->has_estimate ? json_real(j->estimated_error) : json_null());
	if (j->has_stats && j->stats.stopped_by[0])
		json_object_set_new(o, "stopped_by", json_string(j->stats.stopped_by));
	if (j->has_stats && j->stats.vpls_short[0])
		json_object_set_new(o, "vpls_short", json_string(j->stats.vpls_short));
	if (j->has_stats && j->spec.params.alternate)
		json_object_set_new(o, "alternate", lm_render_alternate_json(&j->stats));
	if (j->has_stats && j->spec.params.method == LM_METHOD_COMPLETION)
		json_object_set_new(o, "completion", lm_render_completion_json(&j->stats));
	if (j->has_stats && j->spec.params.method == LM_METHOD_LIGHTCUTS)
		json_object_set_new(o, "lightcuts",
				    json_pack("{s:f, s:I, s:f}", "cut_mean", j->stats.cut_mean,
					      "cut_max", (json_int_t)j->stats.cut_max,
					      "rays_per_pixel", j->stats.rays_per_pixel));
}

json_t *lmd_job_json(struct lmd_job *j)
{
	const struct lm_render_params *p = &j->spec.params;
	pthread_mutex_lock(&j->mu);
	json_t *o = json_pack("{s:s, s:s, s:s, s:s, s:f, s:I, s:o, s:f}", "id", j->id, "state",
			      lmd_job_state_name(j->state), "stage", j->stage, "scene",
			      j->spec.scene, "progress", j->progress, "version",
			      (json_int_t)(j->frame ? j->frame->version : 0), "seconds",
			      seconds_json(j), "created", j->created);
	json_t *params = lm_render_params_json(p);
	if (params && p->dmin <= 0) /* the scene's, not known before its first load */
		json_object_set_new(params, "dmin", json_null());
	json_object_set_new(o, "params", params);
	if (!isnan(j->spec.exposure))
		json_object_set_new(o, "exposure", json_real(j->spec.exposure));
	if (j->spec.visibility_why[0])
		json_object_set_new(o, "visibility_why", json_string(j->spec.visibility_why));
	char when[40];
	time_t cs = (time_t)j->created;
	struct tm tm;
	gmtime_r(&cs, &tm);
	strftime(when, sizeof(when), "%Y-%m-%dT%H:%M:%SZ", &tm);
	json_object_set_new(o, "submitted", json_string(when));
	json_object_set_new(o, "owner", j->owner[0] ? json_string(j->owner) : json_null());
	json_object_set_new(o, "worker", j->worker[0] ? json_string(j->worker) : json_null());
	json_object_set_new(o, "deliveries", json_integer(j->deliveries));
	if (j->lost[0] && j->state == LMD_RUNNING)
		json_object_set_new(o, "worker_lost", json_string(j->lost));
	if (j->note[0])
		json_object_set_new(o, "params_note", json_string(j->note));
	json_object_set_new(o, "events", events_json(j));
	if (p->no_default_light)
		json_object_set_new(params, "default_light", json_false());
	else if (p->default_light_on)
		json_object_set_new(params, "default_light", json_string("on"));
	if (j->spec.frames && params) { /* as asked, until the job's range is known */
		json_object_set_new(params, "frame_start", json_integer(p->frame_start));
		json_object_set_new(params, "frame_end", json_integer(p->frame_end_set ? p->frame_end : -1));
	}
	if (j->spec.split > 1)
		json_object_set_new(params, "split", json_integer(j->spec.split));
	if (j->spec.frames_per_task > 0)
		json_object_set_new(params, "frames_per_task", json_integer(j->spec.frames_per_task));
	if (j->spec.default_light)
		json_object_set_new(o, "default_light", json_true());
	if (j->spec.camera[0])
		json_object_set_new(o, "camera", json_string(j->spec.camera));
	if (j->spec.ignored_extensions[0])
		json_object_set_new(o, "ignored_extensions",
				    lm_ignored_extensions_json(j->spec.ignored_extensions));
	json_object_set_new(o, "timeline", timeline_json(j));
	if (j->state == LMD_FAILED)
		json_object_set_new(o, "error", json_string(j->error));
	lmd_job_anim_json_locked(j, o);
	if (j->dropped) {
		json_object_set_new(o, "version", json_integer((json_int_t)j->dropped));
		json_object_set_new(o, "note", json_string("image dropped: finished jobs' images "
							   "are kept within --result-budget, "
							   "oldest first out"));
	}
	if (atomic_load(&j->cancel) && j->state == LMD_RUNNING)
		json_object_set_new(o, "cancel_requested", json_true());
	stats_json_locked(j, o);
	pthread_mutex_unlock(&j->mu);
	return o;
}
