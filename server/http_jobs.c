/* http_jobs.c -- job submissions (http_local.h): POST /v1/jobs parsed
 * (job_parse.c), checked against the scene, the split and frames rules
 * and the memory budgets, and queued with the request's token as owner;
 * POST /v1/jobs/{id}/requeue. */
#include "http_local.h"
#include "admission.h"
#include "auth.h"
#include "job_parse.h"
#include "log.h"
#include "queue.h"
#include "scenes.h"
#include "split.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

/* A frames job's checks at submission (the render thread repeats the
 * range's at its start, when the scene was never loaded here): visibility
 * shadowmap is refused (the render contexts hold the scene at rest), and
 * a range outside the scene's frames once the scene has been loaded.
 * Returns 1 with the 400 in *ret, else 0 with *nframes the range's length
 * (0: not a frames job, or not known yet). */
static int frames_refused(struct lmd_http *h, struct MHD_Connection *conn,
			  const struct lmd_jobspec *spec, int *nframes, enum MHD_Result *ret)
{
	const struct lm_render_params *p = &spec->params;
	*nframes = 0;
	if (!spec->frames && p->method != LM_METHOD_TENSOR)
		return 0;
	/* the renderer's rule on a copy, auto left to the job's start */
	struct lm_render_params vis = *p;
	struct lm_visibility_host vh = { .has_gl = 1, .frames_rays = 1, .auto_later = 1 };
	char why[160], err[512];
	if (lm_render_visibility(&vis, 1, &vh, why, sizeof(why), err, sizeof(err))) {
		*ret = lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "visibility", "%s", err);
		return 1;
	}
	int n = lmd_scenes_frames(h->c.scenes, spec->scene);
	int last = p->frame_end >= 0 && p->frame_end_set ? p->frame_end : n - 1;
	if (n <= 0)
		return 0;
	if (p->frame_start >= n || last >= n) {
		int bad_start = p->frame_start >= n;
		*ret = lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, bad_start ? "frame_start" : "frame_end",
				       "%s: frame %d is outside scene %s's frames 0..%d",
				       bad_start ? "frame_start" : "frame_end",
				       bad_start ? p->frame_start : last, spec->scene, n - 1);
		return 1;
	}
	*nframes = last - p->frame_start + 1;
	return 0;
}

/* The name of the token the request came with (access control let it
 * in), or NULL without tokens. */
static const char *token_name(struct lmd_http *h, struct MHD_Connection *conn)
{
	if (!h->c.auth)
		return NULL;
	const char *a = MHD_lookup_connection_value(conn, MHD_HEADER_KIND,
						    MHD_HTTP_HEADER_AUTHORIZATION);
	if (!a || strncasecmp(a, "Bearer ", 7))
		return NULL;
	a += 7;
	while (*a == ' ')
		a++;
	size_t n = strcspn(a, " \t");
	const struct lmd_token *t = lmd_auth_find(h->c.auth, a, n, NULL);
	return t ? t->name : NULL;
}

/* Why the farm's Redis is down, for a 503 (a static buffer per thread). */
static const char *farm_why(struct lmd_http *h)
{
	static __thread char why[512];
	why[0] = 0;
	if (h->c.farm_error)
		h->c.farm_error(h->c.farm_ud, why, sizeof(why));
	return why[0] ? why : "no reply";
}

/* Adds the job spec asks for, with the request's token as its owner,
 * to the table and the queue, and answers 202 with its document (a
 * requeue: requeue_of names the job it repeats). */
static enum MHD_Result queue_job(struct lmd_http *h, struct MHD_Connection *conn,
				 const struct lmd_jobspec *spec, const char *requeue_of)
{
	enum MHD_Result ret;
	struct lmd_job *j = lmd_jobs_add(h->c.jobs, spec);
	if (!j)
		return lmd_reply_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
	lmd_job_set_owner(j, token_name(h, conn));
	if (requeue_of) {
		char note[96];
		snprintf(note, sizeof(note), "requeue of %s", requeue_of);
		lmd_job_set_note(j, note);
	}
	int rc = lmd_queue_push(h->c.queue, j);
	if (rc) {
		lmd_jobs_remove(h->c.jobs, j);
		lmd_job_put(j);
		if (rc == -EAGAIN)
			return lmd_reply_error(conn, MHD_HTTP_TOO_MANY_REQUESTS, NULL,
					       "the queue is full (%zu jobs waiting); retry later",
					       lmd_queue_length(h->c.queue));
		if (rc == -ESHUTDOWN)
			return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "shutting down");
		/* only the farm's backend fails otherwise: Redis full, refusing, or away */
		char why[600];
		lmd_queue_refusal(h->c.queue, why, sizeof(why));
		if (why[0])
			return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "%s", why);
		return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL,
				       "Redis is unreachable (the farm's job queue, %s: %s); retry later",
				       lmd_queue_name(h->c.queue), farm_why(h));
	}
	lmd_log(LMD_LOG_INFO, "job queued", "job=%s scene=%s method=%s width=%d height=%d",
		lmd_job_id(j), spec->scene, lm_method_name(spec->params.method), spec->params.width,
		spec->params.height);
	char loc[96];
	snprintf(loc, sizeof(loc), "/v1/jobs/%s", lmd_job_id(j));
	const char *hdr[] = { "Location", loc, NULL };
	ret = lmd_reply_json(conn, MHD_HTTP_ACCEPTED, lmd_job_json(j), hdr);
	if (ret != MHD_YES) { /* no reply queued: nobody knows the id, drop the job */
		lmd_job_cancel(j);
		lmd_jobs_remove(h->c.jobs, j);
	}
	lmd_job_put(j);
	return ret;
}

/* Admission by memory: 1 with the 507 in *ret when the job p (nframes
 * frames, 0: one image) needs more than the result budget or the job
 * memory budget, else 0. */
static int budget_refused(struct lmd_http *h, struct MHD_Connection *conn,
			  const struct lm_render_params *rp, int nframes, enum MHD_Result *ret)
{
	/* Admission: a job that would need more than the result budget on
	 * its own is refused, with the estimate. */
	size_t budget = lmd_jobs_result_budget(h->c.jobs);
	if (budget && nframes && lmd_job_estimate_frames(rp, nframes) > (double)budget) {
		double need = lmd_job_estimate_frames(rp, nframes);
		*ret = lmd_reply_error(conn, 507, "frame_end",
				       "%d frames of %dx%d would need about %.1f MB (each frame's final "
				       "image kept, %.2f MB), over the result budget of %.1f MB "
				       "(--result-budget); render fewer frames or smaller images",
				       nframes, rp->width, rp->height, need / 1e6,
				       (need - lmd_job_estimate(rp)) / nframes / 1e6, (double)budget / 1e6);
		return 1;
	}
	if (budget && lmd_job_estimate(rp) > (double)budget) {
		double need = lmd_job_estimate(rp);
		*ret = lmd_reply_error(conn, 507, NULL,
				       "this job would need about %.3g %s while it runs (%dx%d pixels, "
				       "%zu VPLs), over the result budget of %.3g %s (--result-budget)",
				       need >= 1e9 ? need / 1e9 : need / 1e6, need >= 1e9 ? "GB" : "MB",
				       rp->width, rp->height, rp->vpls,
				       budget >= 1e9 ? budget / 1e9 : budget / 1e6, budget >= 1e9 ? "GB" : "MB");
		return 1;
	}
	/* Admission: what it would take while it runs, part by part, against
	 * the job memory budget (admission.h) */
	struct lmd_job_cost cost;
	lmd_job_cost(rp, nframes, &cost);
	if (h->c.job_budget && cost.total > (double)h->c.job_budget) {
		char est[400];
		lmd_job_cost_text(&cost, est, sizeof(est));
		*ret = lmd_reply_error(conn, 507, NULL,
				       "this job (%dx%d pixels, %zu VPLs, %zu reduced rows%s) would need %s, "
				       "over the job memory budget of %.3g GB (--job-memory-budget, by "
				       "default --memory-budget); render fewer pixels, VPLs or rows",
				       rp->width, rp->height, rp->vpls, lm_render_reduced_rows(rp),
				       nframes ? ", frames" : "", est, (double)h->c.job_budget / 1e9);
		return 1;
	}
	return 0;
}

enum MHD_Result lmd_http_post_job(struct lmd_http *h, struct MHD_Connection *conn,
				  struct req *rq)
{
	struct lmd_jobspec spec;
	char field[64], err[512];
	enum MHD_Result ret;
	if (atomic_load(&h->draining))
		return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "shutting down");
	/* JSON has no raw NUL (a string spells it \u0000); one in the body is
	 * a client's bug, not whitespace to skip */
	const char *nul = rq->body ? memchr(rq->body, 0, rq->len) : NULL;
	if (nul)
		return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "body",
				       "the body holds a NUL byte (at byte %zu): JSON spells it \\u0000 "
				       "inside a string", (size_t)(nul - rq->body));
	if (lmd_jobspec_parse(rq->body ? rq->body : "", rq->len, &spec, field, sizeof(field), err,
			     sizeof(err)))
		return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, field, "%s", err);
	if (!lmd_scenes_exists(h->c.scenes, spec.scene) &&
	    !lmd_queue_scene_known(h->c.queue, spec.scene)) /* the farm: another node's upload */
		return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "scene",
				       "scene: unknown scene '%s' (GET /v1/scenes lists them)", spec.scene);
	/* The job shows what will run from its submission: the parser resolved
	 * lm_render's defaults; the scene's dmin once the scene has been
	 * loaded (the job thread binds the same, so nothing changes at its
	 * start). */
	if (spec.params.dmin <= 0)
		spec.params.dmin = lmd_scenes_default_dmin(h->c.scenes, spec.scene);
	const struct lm_render_params *rp = &spec.params;
	int nframes = 0;
	if (frames_refused(h, conn, &spec, &nframes, &ret))
		return ret;
	if (spec.split >= 2) { /* refused where it could never split, whatever runs it */
		char why[256];
		struct lm_render_params sp = spec.params;
		if (sp.visibility == LM_VIS_AUTO) /* decided at the start: a note then */
			sp.visibility = LM_VIS_RAYTRACE;
		if (spec.frames)
			return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "split",
					       "split: a frames job does not split its columns; the farm "
					       "renders its frames as tasks (frames_per_task)");
		if (!lm_split_applies(&sp, why, sizeof(why)))
			return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "split",
					       "split: method %s with these parameters renders whole: %s",
					       lm_method_name(sp.method), why);
	}
	if (budget_refused(h, conn, rp, nframes, &ret))
		return ret;
	/* --max-job-seconds: the passes stop by then (the render's time_limit);
	 * a stage that runs on is cancelled by the daemon's watchdog */
	if (h->c.max_job_seconds > 0 &&
	    (!(spec.params.time_limit > 0) || spec.params.time_limit > h->c.max_job_seconds))
		spec.params.time_limit = h->c.max_job_seconds;
	return queue_job(h, conn, &spec, NULL);
}

/* POST /v1/jobs/{id}/requeue: a finished job submitted again as it ran
 * (its resolved parameters: the same image), a new job. */
enum MHD_Result lmd_http_requeue_job(struct lmd_http *h, struct MHD_Connection *conn,
				     struct lmd_job *j)
{
	if (atomic_load(&h->draining))
		return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "shutting down");
	if (!lmd_job_finished(j))
		return lmd_reply_error(conn, MHD_HTTP_CONFLICT, NULL,
				       "job %s is still %s: cancel it first (DELETE), then requeue it",
				       lmd_job_id(j), lmd_job_state_name(lmd_job_state(j, NULL)));
	struct lmd_jobspec sp;
	lmd_job_spec_copy(j, &sp);
	lmd_jobspec_unbind(&sp); /* what its render set: not the request's */
	sp.visibility_why[0] = 0;
	sp.default_light = 0;
	return queue_job(h, conn, &sp, lmd_job_id(j));
}
