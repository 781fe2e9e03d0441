/* http.c -- routes of the daemon's HTTP API; see http.h.
 *
 *   GET    /                          the web page
 *   GET    /NAME.js, /NAME.css        the page's other files, from the web folder
 *   GET    /healthz                   {"status": "ok", "visibility_auto": {...}}
 *   GET    /metrics                   Prometheus text
 *   GET    /v1/params                 each method's fields, defaults and ranges
 *   GET    /v1/scenes                 the library and uploads
 *   POST   /v1/scenes[?name=N]        a .glb body -> 201 {"id"}
 *   DELETE /v1/scenes/{id}            an upload
 *   POST   /v1/jobs                   JSON job -> 202 {job}, Location
 *   GET    /v1/jobs                   every job kept
 *   GET    /v1/jobs/{id}              the job
 *   DELETE /v1/jobs/{id}              cancel
 *   GET    /v1/jobs/{id}/image.png    latest version; ?after=V long-polls,
 *                                     ?exposure=E (stops) instead of the job's
 *   GET    /v1/jobs/{id}/image.exr    the same as EXR
 *   GET    /v1/jobs/{id}/image.f32    the same as raw float32 RGB (X-Image-Width, -Height)
 *   GET    /v1/jobs/{id}/stats.json   the job document as a download
 *   GET    /v1/jobs/{id}/stream       multipart/x-mixed-replace PNGs; ?exposure=E
 *   GET    /v1/jobs/{id}/events       Server-Sent Events
 *   POST   /v1/jobs/{id}/requeue      a finished job again, as it ran -> 202 {the new job}
 *   GET    /v1/jobs/{id}/frames.tar   a frames job's finished frames (EXR and PNG)
 *   GET    /v1/workers                the farm's workers (heartbeats); "local" without one
 *
 * Errors are JSON {"error": "...", "field": "..."} with a 4xx status.
 * Owns: the MHD daemon and per-request state (struct req).  The stream
 * and SSE feed are http_stream.c's, the /metrics text metrics.c's.
 */
#include "admission.h"
#include "http.h"
#include "auth.h"
#include "http_access.h"
#include "http_gate.h"
#include "http_park.h"
#include "http_stream.h"
#include "image.h"
#include "jobs.h"
#include "job_parse.h"
#include "queue.h"
#include "render_worker.h"
#include "scenes.h"
#include "split.h"
#include "log.h"
#include "metrics.h"
#include "util.h"
#include "utf8.h"

#include <arpa/inet.h>
#include <errno.h>
#include <microhttpd.h>
#include <sched.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>
#include <time.h>

struct lmd_http {
	struct lmd_http_config c;
	struct MHD_Daemon *d;
	struct lmd_gate *gate;
	struct lmd_park *park;
	atomic_int draining;     /* no new jobs; long-polls and streams end */
	atomic_int stopping;     /* SSE feeds send their last event and end */
	atomic_int readers;      /* streams and feeds not yet freed by MHD */
	struct lmd_streams streams; /* the above, for http_stream.c */
	atomic_ulong requests;
	double started;
};

struct req {
	char *body;
	size_t len, cap, limit;
	int too_big, rejected;
	double body_deadline;    /* monotonic: the body must be in by then */
	double wait_deadline;    /* a long-poll's end, 0 until it first waits */
};

/* --- responses --- */

static enum MHD_Result send_buf(struct MHD_Connection *conn, unsigned status, const char *type,
				void *buf, size_t len, enum MHD_ResponseMemoryMode mode,
				const char *const *headers)
{
	struct MHD_Response *r = MHD_create_response_from_buffer(len, buf, mode);
	if (!r)
		return MHD_NO;
	MHD_add_response_header(r, "Content-Type", type);
	MHD_add_response_header(r, "Cache-Control", "no-store");
	/* Every request passes the gate's checks (http_gate.h): none rides
	 * on a kept-alive connection past them. */
	MHD_add_response_header(r, MHD_HTTP_HEADER_CONNECTION, "close");
	for (; headers && headers[0]; headers += 2)
		MHD_add_response_header(r, headers[0], headers[1]);
	enum MHD_Result ret = MHD_queue_response(conn, status, r);
	MHD_destroy_response(r);
	return ret;
}

/* Sends j (takes the reference).  Always answers: when j is NULL or
 * cannot be serialised (jansson refuses strings that are not UTF-8), the
 * client gets a fixed 500 rather than a closed connection. */
static enum MHD_Result send_json(struct MHD_Connection *conn, unsigned status, json_t *j,
				 const char *const *headers)
{
	static const char broken[] = "{\"error\":\"internal error: the reply could not be built\"}";
	char *s = j ? json_dumps(j, JSON_COMPACT) : NULL;
	json_decref(j);
	if (!s) {
		lmd_log(LMD_LOG_WARN, "reply not built", "status=%u", status);
		return send_buf(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, "application/json",
				(void *)broken, sizeof(broken) - 1, MHD_RESPMEM_PERSISTENT, NULL);
	}
	size_t n = strlen(s);
	return send_buf(conn, status, "application/json", s, n, MHD_RESPMEM_MUST_FREE, headers);
}

/* A JSON string of any text: bytes that are not UTF-8 become \xHH
 * (utf8.h), so the reply can always be built.  NULL only out of memory. */
static json_t *text_json(const char *s)
{
	char clean[2048];
	lm_utf8_clean(clean, sizeof(clean), s);
	return json_string(clean);
}

/* {"error": message, "field": field} with status and extra headers (NULL
 * or name, value, ..., NULL); message and field may hold any bytes. */
static enum MHD_Result send_error_v(struct MHD_Connection *conn, unsigned status,
				    const char *field, const char *const *headers,
				    const char *fmt, va_list ap)
{
	char msg[1024];
	vsnprintf(msg, sizeof(msg), fmt, ap);
	json_t *j = json_object();
	if (j) {
		json_object_set_new(j, "error", text_json(msg));
		if (field)
			json_object_set_new(j, "field", text_json(field));
	}
	return send_json(conn, status, j, headers);
}

static enum MHD_Result send_error(struct MHD_Connection *conn, unsigned status,
				  const char *field, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
static enum MHD_Result send_error(struct MHD_Connection *conn, unsigned status,
				  const char *field, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	enum MHD_Result r = send_error_v(conn, status, field, NULL, fmt, ap);
	va_end(ap);
	return r;
}

static enum MHD_Result send_error_hdr(struct MHD_Connection *conn, unsigned status,
				      const char *field, const char *const *headers,
				      const char *fmt, ...) __attribute__((format(printf, 5, 6)));
static enum MHD_Result send_error_hdr(struct MHD_Connection *conn, unsigned status,
				      const char *field, const char *const *headers,
				      const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	enum MHD_Result r = send_error_v(conn, status, field, headers, fmt, ap);
	va_end(ap);
	return r;
}

/* 405 with the Allow header RFC 9110 requires. */
static enum MHD_Result send_405(struct MHD_Connection *conn, const char *method,
				const char *allow)
{
	const char *hdr[] = { "Allow", allow, NULL };
	return send_error_hdr(conn, MHD_HTTP_METHOD_NOT_ALLOWED, NULL, hdr,
			      "%s is not allowed here (allowed: %s)", method, allow);
}

/* --- /metrics (the text: metrics.h) --- */

static enum MHD_Result send_metrics(struct lmd_http *h, struct MHD_Connection *conn)
{
	struct lmd_metrics_sources ms = { .jobs = h->c.jobs, .queue = h->c.queue,
					  .scenes = h->c.scenes, .workers = h->c.workers,
					  .requests_waiting = lmd_park_count(h->park),
					  .requests = (unsigned long)atomic_load(&h->requests),
					  .uptime = lm_now() - h->started,
					  .farm_metrics = h->c.farm_metrics,
					  .farm_ud = h->c.farm_ud };
	size_t len;
	lmd_gate_stats(h->gate, &ms.gate);
	char *buf = lmd_metrics_text(&ms, &len);
	if (!buf)
		return send_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
	return send_buf(conn, MHD_HTTP_OK, "text/plain; version=0.0.4", buf, len,
			MHD_RESPMEM_MUST_FREE, NULL);
}

/* --- scenes --- */

static enum MHD_Result post_scene(struct lmd_http *h, struct MHD_Connection *conn,
				  struct req *rq)
{
	const char *arg = MHD_lookup_connection_value(conn, MHD_GET_ARGUMENT_KIND, "name");
	char id[64], err[1024], name[128];
	if (!rq->len)
		return send_error(conn, MHD_HTTP_BAD_REQUEST, "body", "expected a .glb body");
	/* the name is echoed in JSON: bytes that are not UTF-8 become \xHH */
	if (!arg || !*arg || strlen(arg) > 100)
		arg = "upload";
	lm_utf8_clean(name, sizeof(name), arg);
	int rc = lmd_scenes_upload(h->c.scenes, rq->body, rq->len, name, id, sizeof(id), err,
				   sizeof(err));
	if (rc == -ENOSPC)
		return send_error(conn, 507, NULL, "%s", err);
	if (rc)
		return send_error(conn, rc == -EINVAL ? MHD_HTTP_UNPROCESSABLE_CONTENT
						      : MHD_HTTP_INTERNAL_SERVER_ERROR,
				  "body", "%s", err);
	if (lmd_queue_uploaded(h->c.queue, id, name, rq->body, rq->len)) {
		/* the farm could not store it for its workers: refused, not half kept */
		lmd_scenes_delete(h->c.scenes, id);
		lmd_queue_refusal(h->c.queue, err, sizeof(err));
		return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "%s",
				  err[0] ? err : "the farm could not store the upload; retry later");
	}
	char loc[128];
	snprintf(loc, sizeof(loc), "/v1/scenes/%s", id);
	const char *hdr[] = { "Location", loc, NULL };
	json_t *reply = json_pack("{s:s, s:s}", "id", id, "name", name);
	if (reply && err[0]) /* loaded with a problem: said (scenes.h) */
		json_object_set_new(reply, "warning", text_json(err));
	enum MHD_Result ret = send_json(conn, MHD_HTTP_CREATED, reply, hdr);
	if (ret != MHD_YES) { /* no reply queued: leave nothing behind */
		lmd_scenes_delete(h->c.scenes, id);
		return ret;
	}
	lmd_log(LMD_LOG_INFO, "scene uploaded", "scene=%s bytes=%zu", id, rq->len);
	return ret;
}

static enum MHD_Result delete_scene(struct lmd_http *h, struct MHD_Connection *conn,
				    const char *id)
{
	int rc = lmd_scenes_delete(h->c.scenes, id);
	if (rc == -ENOENT)
		return send_error(conn, MHD_HTTP_NOT_FOUND, "id", "no scene '%s'", id);
	if (rc == -EPERM)
		return send_error(conn, MHD_HTTP_FORBIDDEN, "id",
				  "'%s' is a built-in scene and cannot be deleted", id);
	return send_json(conn, MHD_HTTP_OK, json_pack("{s:s, s:b}", "id", id, "deleted", 1), NULL);
}

/* --- jobs --- */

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
		*ret = send_error(conn, MHD_HTTP_BAD_REQUEST, "visibility", "%s", err);
		return 1;
	}
	int n = lmd_scenes_frames(h->c.scenes, spec->scene);
	int last = p->frame_end >= 0 && p->frame_end_set ? p->frame_end : n - 1;
	if (n <= 0)
		return 0;
	if (p->frame_start >= n || last >= n) {
		int bad_start = p->frame_start >= n;
		*ret = send_error(conn, MHD_HTTP_BAD_REQUEST, bad_start ? "frame_start" : "frame_end",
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

/* GET /v1/workers: the farm's heartbeats, or this daemon as "local". */
static enum MHD_Result get_workers(struct lmd_http *h, struct MHD_Connection *conn)
{
	json_t *a = NULL;
	if (lmd_queue_workers(h->c.queue, &a)) {
		if (!a) {
			char why[512] = "";
			if (h->c.farm_error)
				h->c.farm_error(h->c.farm_ud, why, sizeof(why));
			return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL,
					  "Redis did not answer (%s); retry later",
					  why[0] ? why : "no reply");
		}
		return send_json(conn, MHD_HTTP_OK, json_pack("{s:o}", "workers", a), NULL);
	}
	size_t counts[LMD_NSTATES];
	lmd_jobs_counts(h->c.jobs, counts);
	char host[256] = "localhost";
	gethostname(host, sizeof(host) - 1);
	json_t *o = json_pack("{s:s, s:s, s:i, s:s, s:I, s:I, s:f}", "name", "local", "host", host,
			      "pid", (int)getpid(), "state", counts[LMD_RUNNING] ? "rendering" : "idle",
			      "jobs_done", (json_int_t)counts[LMD_DONE], "jobs_failed",
			      (json_int_t)counts[LMD_FAILED], "seconds_since_heartbeat", 0.0);
	return send_json(conn, MHD_HTTP_OK, json_pack("{s:[o]}", "workers", o), NULL);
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
		return send_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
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
			return send_error(conn, MHD_HTTP_TOO_MANY_REQUESTS, NULL,
					  "the queue is full (%zu jobs waiting); retry later",
					  lmd_queue_length(h->c.queue));
		if (rc == -ESHUTDOWN)
			return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "shutting down");
		/* only the farm's backend fails otherwise: Redis full, refusing, or away */
		char why[600];
		lmd_queue_refusal(h->c.queue, why, sizeof(why));
		if (why[0])
			return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "%s", why);
		return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL,
				  "Redis is unreachable (the farm's job queue, %s: %s); retry later",
				  lmd_queue_name(h->c.queue), farm_why(h));
	}
	lmd_log(LMD_LOG_INFO, "job queued", "job=%s scene=%s method=%s width=%d height=%d",
		lmd_job_id(j), spec->scene, lm_method_name(spec->params.method), spec->params.width,
		spec->params.height);
	char loc[96];
	snprintf(loc, sizeof(loc), "/v1/jobs/%s", lmd_job_id(j));
	const char *hdr[] = { "Location", loc, NULL };
	ret = send_json(conn, MHD_HTTP_ACCEPTED, lmd_job_json(j), hdr);
	if (ret != MHD_YES) { /* no reply queued: nobody knows the id, drop the job */
		lmd_job_cancel(j);
		lmd_jobs_remove(h->c.jobs, j);
	}
	lmd_job_put(j);
	return ret;
}

static enum MHD_Result post_job(struct lmd_http *h, struct MHD_Connection *conn,
				struct req *rq)
{
	struct lmd_jobspec spec;
	char field[64], err[512];
	enum MHD_Result ret;
	if (atomic_load(&h->draining))
		return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "shutting down");
	/* JSON has no raw NUL (a string spells it \u0000); one in the body is
	 * a client's bug, not whitespace to skip */
	const char *nul = rq->body ? memchr(rq->body, 0, rq->len) : NULL;
	if (nul)
		return send_error(conn, MHD_HTTP_BAD_REQUEST, "body",
				  "the body holds a NUL byte (at byte %zu): JSON spells it \\u0000 "
				  "inside a string", (size_t)(nul - rq->body));
	if (lmd_jobspec_parse(rq->body ? rq->body : "", rq->len, &spec, field, sizeof(field), err,
			     sizeof(err)))
		return send_error(conn, MHD_HTTP_BAD_REQUEST, field, "%s", err);
	if (!lmd_scenes_exists(h->c.scenes, spec.scene) &&
	    !lmd_queue_scene_known(h->c.queue, spec.scene)) /* the farm: another node's upload */
		return send_error(conn, MHD_HTTP_BAD_REQUEST, "scene",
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
			return send_error(conn, MHD_HTTP_BAD_REQUEST, "split",
					  "split: a frames job does not split its columns; the farm "
					  "renders its frames as tasks (frames_per_task)");
		if (!lm_split_applies(&sp, why, sizeof(why)))
			return send_error(conn, MHD_HTTP_BAD_REQUEST, "split",
					  "split: method %s with these parameters renders whole: %s",
					  lm_method_name(sp.method), why);
	}
	/* Admission: a job that would need more than the result budget on
	 * its own is refused, with the estimate. */
	size_t budget = lmd_jobs_result_budget(h->c.jobs);
	if (budget && nframes && lmd_job_estimate_frames(rp, nframes) > (double)budget) {
		double need = lmd_job_estimate_frames(rp, nframes);
		return send_error(conn, 507, "frame_end",
				  "%d frames of %dx%d would need about %.1f MB (each frame's final "
				  "image kept, %.2f MB), over the result budget of %.1f MB "
				  "(--result-budget); render fewer frames or smaller images",
				  nframes, rp->width, rp->height, need / 1e6,
				  (need - lmd_job_estimate(rp)) / nframes / 1e6, (double)budget / 1e6);
	}
	if (budget && lmd_job_estimate(rp) > (double)budget) {
		double need = lmd_job_estimate(rp);
		return send_error(conn, 507, NULL,
				  "this job would need about %.3g %s while it runs (%dx%d pixels, "
				  "%zu VPLs), over the result budget of %.3g %s (--result-budget)",
				  need >= 1e9 ? need / 1e9 : need / 1e6, need >= 1e9 ? "GB" : "MB",
				  rp->width, rp->height, rp->vpls,
				  budget >= 1e9 ? budget / 1e9 : budget / 1e6, budget >= 1e9 ? "GB" : "MB");
	}
	/* Admission: what it would take while it runs, part by part, against
	 * the job memory budget (admission.h) */
	struct lmd_job_cost cost;
	lmd_job_cost(rp, nframes, &cost);
	if (h->c.job_budget && cost.total > (double)h->c.job_budget) {
		char est[400];
		lmd_job_cost_text(&cost, est, sizeof(est));
		return send_error(conn, 507, NULL,
				  "this job (%dx%d pixels, %zu VPLs, %zu reduced rows%s) would need %s, "
				  "over the job memory budget of %.3g GB (--job-memory-budget, by "
				  "default --memory-budget); render fewer pixels, VPLs or rows",
				  rp->width, rp->height, rp->vpls, lm_render_reduced_rows(rp),
				  nframes ? ", frames" : "", est, (double)h->c.job_budget / 1e9);
	}
	/* --max-job-seconds: the passes stop by then (the render's time_limit);
	 * a stage that runs on is cancelled by the daemon's watchdog */
	if (h->c.max_job_seconds > 0 &&
	    (!(spec.params.time_limit > 0) || spec.params.time_limit > h->c.max_job_seconds))
		spec.params.time_limit = h->c.max_job_seconds;
	return queue_job(h, conn, &spec, NULL);
}

enum image_kind { IMAGE_PNG, IMAGE_EXR, IMAGE_F32 };

/* ?exposure=E: 0 and *e set, 1 when absent, -1 when malformed. */
static int query_exposure(struct MHD_Connection *conn, float *e)
{
	const char *s = MHD_lookup_connection_value(conn, MHD_GET_ARGUMENT_KIND, "exposure");
	char *end;
	if (!s)
		return 1;
	double v = strtod(s, &end);
	if (end == s || *end || !(v >= -64 && v <= 64))
		return -1;
	*e = (float)v;
	return 0;
}

/* The frame's pixels as little-endian float32 RGB, rows top to bottom (a
 * copy the caller frees); NULL when out of memory. */
static void *frame_f32(const struct lmd_frame *f, size_t *len)
{
	*len = (size_t)f->img->width * f->img->height * 3 * sizeof(float);
	void *b = malloc(*len ? *len : 1);
	if (b)
		memcpy(b, f->img->rgb, *len); /* the hosts we build for are little-endian */
	return b;
}

/* A version number: decimal digits only (strtoull would read "-1" as
 * 2^64 - 1 and skip leading spaces). */
static int parse_version(const char *s, uint64_t *out)
{
	uint64_t v = 0;
	if (!*s)
		return -1;
	for (; *s; s++) {
		if (*s < '0' || *s > '9' || v > (UINT64_MAX - (uint64_t)(*s - '0')) / 10)
			return -1;
		v = v * 10 + (uint64_t)(*s - '0');
	}
	*out = v;
	return 0;
}

/* The latest image version of job j's main image (anim < 0) or of its
 * animation frame anim (a new reference), or NULL. */
static struct lmd_frame *job_image(struct lmd_job *j, int anim)
{
	return anim < 0 ? lmd_job_frame(j) : lmd_job_anim_image(j, anim, NULL, NULL, NULL);
}

/* ?after=V[&timeout=S]: the frame newer than V in *f (0), or the
 * request parked or answered (1, with *ret).  While nothing newer exists
 * the connection is parked (http_park.h) and the handler runs again at
 * each change of the job, until the wait's deadline; then 304. */
static int longpoll_frame(struct lmd_http *h, struct MHD_Connection *conn, struct req *rq,
			  struct lmd_job *j, int anim, const char *after_s, struct lmd_frame **f,
			  enum MHD_Result *ret)
{
	const char *tmo_s = MHD_lookup_connection_value(conn, MHD_GET_ARGUMENT_KIND, "timeout");
	uint64_t after;
	char *end;
	if (parse_version(after_s, &after)) {
		*ret = send_error(conn, MHD_HTTP_BAD_REQUEST, "after",
				  "after: expected a version number (0 or more)");
		return 1;
	}
	double tmo = h->c.longpoll_max;
	if (tmo_s) {
		double t = strtod(tmo_s, &end);
		if (end == tmo_s || *end || !(t >= 0)) {
			*ret = send_error(conn, MHD_HTTP_BAD_REQUEST, "timeout",
					  "timeout: expected seconds >= 0");
			return 1;
		}
		if (t < tmo)
			tmo = t;
	}
	double now = lm_now();
	if (!rq->wait_deadline)
		rq->wait_deadline = now + tmo;
	uint64_t seq = lmd_job_seq(j); /* before looking: no change is missed */
	*f = job_image(j, anim);
	if (*f && (*f)->version > after)
		return 0;
	if (!lmd_job_finished(j) && now < rq->wait_deadline && !atomic_load(&h->draining)) {
		lmd_park_add(h->park, conn, j, seq, rq->wait_deadline);
		*ret = MHD_YES;
	} else {
		char v[32];
		snprintf(v, sizeof(v), "%llu", (unsigned long long)(*f ? (*f)->version : 0));
		const char *hdr[] = { "X-Image-Version", v, NULL };
		*ret = send_buf(conn, MHD_HTTP_NOT_MODIFIED, "text/plain", "", 0,
				MHD_RESPMEM_PERSISTENT, hdr);
	}
	lmd_frame_put(*f);
	return 1;
}

/* The latest frame in *f (0), or 410 (dropped by the result budget) or
 * 404 (none yet) answered (1, with *ret).  anim >= 0: that animation
 * frame's (its range checked by the caller). */
static int latest_frame(struct MHD_Connection *conn, struct lmd_job *j, int anim,
			struct lmd_frame **f, enum MHD_Result *ret)
{
	uint64_t dropped = 0;
	enum lmd_anim_state as = LMD_ANIM_PENDING;
	if (anim < 0 ? (*f = lmd_job_frame(j)) != NULL
		     : (*f = lmd_job_anim_image(j, anim, &as, &dropped, NULL)) != NULL)
		return 0;
	uint64_t jdropped;
	enum lmd_job_state st = lmd_job_state(j, &jdropped);
	if (anim < 0)
		dropped = jdropped;
	if (dropped)
		*ret = send_error(conn, MHD_HTTP_GONE, NULL,
				  "the image of job %s was dropped to keep finished jobs' "
				  "images within --result-budget", lmd_job_id(j));
	else if (anim >= 0)
		*ret = send_error(conn, MHD_HTTP_NOT_FOUND, "frame",
				  "frame %d not rendered yet (frame %s, job %s is %s); retry or "
				  "use ?after=0", anim, lmd_anim_state_name(as), lmd_job_id(j),
				  lmd_job_state_name(st));
	else
		*ret = send_error(conn, MHD_HTTP_NOT_FOUND, NULL,
				  "no image yet (job %s is %s); retry or use ?after=0",
				  lmd_job_id(j), lmd_job_state_name(st));
	return 1;
}

/* The body of frame f as kind, with headers hdr; encoded or copied here. */
static enum MHD_Result send_frame_body(struct MHD_Connection *conn, struct lmd_frame *f,
				       enum image_kind kind, int has_e, float expo,
				       const char *const *hdr)
{
	char err[512];
	size_t len;
	int owned = 0, exr = kind == IMAGE_EXR;
	if (kind == IMAGE_F32) {
		void *data = frame_f32(f, &len);
		return data ? send_buf(conn, MHD_HTTP_OK, "application/octet-stream", data, len,
				       MHD_RESPMEM_MUST_FREE, hdr)
			    : send_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
	}
	const void *data = exr ? lmd_frame_exr(f, &len, err, sizeof(err))
			       : lmd_frame_png_at(f, has_e, expo, &len, &owned, err, sizeof(err));
	if (!data)
		return send_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "encoding failed: %s",
				  err);
	if (owned)
		return send_buf(conn, MHD_HTTP_OK, "image/png", (void *)data, len,
				MHD_RESPMEM_MUST_FREE, hdr);
	/* copied: the frame may be dropped before MHD sends */
	return send_buf(conn, MHD_HTTP_OK, exr ? "image/x-exr" : "image/png", (void *)data, len,
			MHD_RESPMEM_MUST_COPY, hdr);
}

/* Frame f of job j (anim >= 0: of that animation frame) as kind: its
 * ETag (304 when If-None-Match has it), version, finality and size in the
 * headers. */
static enum MHD_Result send_frame(struct MHD_Connection *conn, struct lmd_job *j, int anim,
				  struct lmd_frame *f, enum image_kind kind, int has_e, float expo)
{
	static const char *const kinds[] = { "png", "exr", "f32" };
	char etag[160], ver[32], w[16], hgt[16], tag[48] = "", cd[80], num[16] = "";
	if (anim >= 0) {
		snprintf(tag, sizeof(tag), "-f%d", anim);
		snprintf(num, sizeof(num), "_%04d", anim);
	}
	if (has_e)
		snprintf(etag, sizeof(etag), "\"%s%s-v%llu-png-e%g\"", lmd_job_id(j), tag,
			 (unsigned long long)f->version, expo);
	else
		snprintf(etag, sizeof(etag), "\"%s%s-v%llu-%s\"", lmd_job_id(j), tag,
			 (unsigned long long)f->version, kinds[kind]);
	snprintf(cd, sizeof(cd), "attachment; filename=\"lumatrix%s.exr\"", num);
	snprintf(ver, sizeof(ver), "%llu", (unsigned long long)f->version);
	snprintf(w, sizeof(w), "%d", f->img->width);
	snprintf(hgt, sizeof(hgt), "%d", f->img->height);
	const char *inm = MHD_lookup_connection_value(conn, MHD_HEADER_KIND, "If-None-Match");
	const char *hdr[] = { "ETag", etag, "X-Image-Version", ver, "X-Image-Final",
			      f->final ? "1" : "0", "X-Image-Width", w, "X-Image-Height", hgt,
			      kind == IMAGE_EXR ? "Content-Disposition" : NULL, cd, NULL };
	if (inm && !strcmp(inm, etag))
		return send_buf(conn, MHD_HTTP_NOT_MODIFIED, "text/plain", "", 0,
				MHD_RESPMEM_PERSISTENT, hdr);
	return send_frame_body(conn, f, kind, has_e, expo, hdr);
}

/* GET image.png / image.exr / image.f32 (of the job, or anim >= 0: of
 * that animation frame), optionally long-polling with ?after=V;
 * image.png takes ?exposure=E. */
static enum MHD_Result get_image(struct lmd_http *h, struct MHD_Connection *conn,
				 struct req *rq, struct lmd_job *j, int anim, enum image_kind kind)
{
	float expo = 0;
	int has_e = kind == IMAGE_PNG ? query_exposure(conn, &expo) : 1;
	if (has_e < 0)
		return send_error(conn, MHD_HTTP_BAD_REQUEST, "exposure",
				  "exposure: expected stops in -64..64");
	has_e = !has_e;
	const char *after_s = MHD_lookup_connection_value(conn, MHD_GET_ARGUMENT_KIND, "after");
	struct lmd_frame *f;
	enum MHD_Result ret;
	if (after_s ? longpoll_frame(h, conn, rq, j, anim, after_s, &f, &ret)
		    : latest_frame(conn, j, anim, &f, &ret))
		return ret;
	ret = send_frame(conn, j, anim, f, kind, has_e, expo);
	lmd_frame_put(f);
	return ret;
}

/* GET frames/N/image.png|exr|f32 (sub is what follows "frames/"): N is
 * the scene's frame number, inside the job's range; a job that renders
 * one image, or a frame outside the range, is 404 with the reason. */
static enum MHD_Result get_anim_image(struct lmd_http *h, struct MHD_Connection *conn,
				      struct req *rq, struct lmd_job *j, const char *sub)
{
	size_t nd = strspn(sub, "0123456789");
	const char *file = sub + nd;
	enum image_kind kind = !strcmp(file, "/image.png")   ? IMAGE_PNG
			       : !strcmp(file, "/image.exr") ? IMAGE_EXR
			       : !strcmp(file, "/image.f32") ? IMAGE_F32 : (enum image_kind)-1;
	if (!nd || nd > 6 || (int)kind < 0)
		return send_error(conn, MHD_HTTP_NOT_FOUND, NULL,
				  "no route /v1/jobs/%s/frames/%s (frames/N/image.png, "
				  "image.exr or image.f32, N a frame number)", lmd_job_id(j), sub);
	int n = atoi(sub), first, count;
	if (!lmd_job_is_frames(j))
		return send_error(conn, MHD_HTTP_NOT_FOUND, "frame",
				  "job %s renders one image, not frames (a job with frame_start "
				  "or frame_end, or method tensor, renders frames)", lmd_job_id(j));
	if (lmd_job_anim_get_range(j, &first, &count)) {
		if (n < first || n >= first + count)
			return send_error(conn, MHD_HTTP_NOT_FOUND, "frame",
					  "frame %d is outside job %s's frames %d..%d", n,
					  lmd_job_id(j), first, first + count - 1);
	} else if (lmd_job_finished(j)) {
		return send_error(conn, MHD_HTTP_NOT_FOUND, "frame",
				  "job %s ended before its frames were known (%s)", lmd_job_id(j),
				  lmd_job_state_name(lmd_job_state(j, NULL)));
	}
	if (kind == IMAGE_PNG)
		lmd_job_watch(j);
	return get_image(h, conn, rq, j, n, kind);
}

/* GET stream or events: ?exposure= checked here, the rest is
 * http_stream.c's. */
static enum MHD_Result start_reader(struct lmd_http *h, struct MHD_Connection *conn,
				    struct lmd_job *j, int sse)
{
	float expo = 0;
	int has_e = sse ? 1 : query_exposure(conn, &expo);
	if (has_e < 0)
		return send_error(conn, MHD_HTTP_BAD_REQUEST, "exposure",
				  "exposure: expected stops in -64..64");
	return lmd_stream_start(&h->streams, conn, j, sse, !has_e, expo);
}

/* One ustar entry (header, data, padding) appended to *buf. */
static int tar_add(char **buf, size_t *len, const char *name, const void *data, size_t n,
		   time_t mtime)
{
	size_t add = 512 + (n + 511) / 512 * 512;
	char *b = realloc(*buf, *len + add + 1024);
	if (!b)
		return -1;
	*buf = b;
	char *hd = b + *len;
	memset(hd, 0, add);
	snprintf(hd, 100, "%s", name);
	snprintf(hd + 100, 8, "%07o", 0644);
	snprintf(hd + 108, 8, "%07o", 0);
	snprintf(hd + 116, 8, "%07o", 0);
	snprintf(hd + 124, 12, "%011llo", (unsigned long long)n);
	snprintf(hd + 136, 12, "%011llo", (unsigned long long)mtime);
	hd[156] = '0';
	memcpy(hd + 257, "ustar", 6);
	memcpy(hd + 263, "00", 2);
	memset(hd + 148, ' ', 8);
	unsigned sum = 0;
	for (int i = 0; i < 512; i++)
		sum += (unsigned char)hd[i];
	snprintf(hd + 148, 8, "%06o", sum);
	hd[155] = ' ';
	memcpy(hd + 512, data, n);
	*len += add;
	return 0;
}

/* GET /v1/jobs/{id}/frames.tar: every finished animation frame's EXR and
 * PNG in one archive (ID/frame_NNNN.exr, .png). */
static enum MHD_Result send_frames_tar(struct MHD_Connection *conn, struct lmd_job *j)
{
	int first, count;
	if (!lmd_job_anim_get_range(j, &first, &count))
		return send_error(conn, MHD_HTTP_NOT_FOUND, NULL,
				  "job %s is not a frames job (frame_start/frame_end or method tensor)",
				  lmd_job_id(j));
	char *buf = NULL, name[128], err[256];
	size_t len = 0;
	int frames = 0;
	time_t now = time(NULL);
	for (int n = first; n < first + count; n++) {
		enum lmd_anim_state st;
		int rc;
		struct lmd_frame *f = lmd_job_anim_image(j, n, &st, NULL, &rc);
		if (!f || st != LMD_ANIM_DONE) {
			lmd_frame_put(f);
			continue;
		}
		size_t el = 0, pl = 0;
		const void *exr = lmd_frame_exr(f, &el, err, sizeof(err));
		const void *png = lmd_frame_png(f, &pl, err, sizeof(err));
		int bad = 0;
		snprintf(name, sizeof(name), "%s/frame_%04d.exr", lmd_job_id(j), n);
		if (exr)
			bad |= tar_add(&buf, &len, name, exr, el, now);
		snprintf(name, sizeof(name), "%s/frame_%04d.png", lmd_job_id(j), n);
		if (png)
			bad |= tar_add(&buf, &len, name, png, pl, now);
		lmd_frame_put(f);
		if (bad) {
			free(buf);
			return send_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
		}
		frames += exr || png;
	}
	if (!frames) {
		free(buf);
		return send_error(conn, MHD_HTTP_NOT_FOUND, NULL, "job %s has no finished frame yet",
				  lmd_job_id(j));
	}
	memset(buf + len, 0, 1024); /* the end: two zero blocks */
	len += 1024;
	char cd[128];
	snprintf(cd, sizeof(cd), "attachment; filename=\"%s-frames.tar\"", lmd_job_id(j));
	const char *hdr[] = { "Content-Disposition", cd, NULL };
	return send_buf(conn, MHD_HTTP_OK, "application/x-tar", buf, len, MHD_RESPMEM_MUST_FREE,
			hdr);
}

/* POST /v1/jobs/{id}/requeue: a finished job submitted again as it ran
 * (its resolved parameters: the same image), a new job. */
static enum MHD_Result requeue_job(struct lmd_http *h, struct MHD_Connection *conn,
				   struct lmd_job *j)
{
	if (atomic_load(&h->draining))
		return send_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "shutting down");
	if (!lmd_job_finished(j))
		return send_error(conn, MHD_HTTP_CONFLICT, NULL,
				  "job %s is still %s: cancel it first (DELETE), then requeue it",
				  lmd_job_id(j), lmd_job_state_name(lmd_job_state(j, NULL)));
	struct lmd_jobspec sp;
	lmd_job_spec_copy(j, &sp);
	struct lm_render_params *p = &sp.params; /* what its render set: not the request's */
	p->camera = NULL;
	p->sky = NULL;
	p->gl = NULL;
	p->shader_dir = NULL;
	p->vpl_set = NULL;
	p->oracle = NULL;
	p->lease = NULL;
	p->split = NULL;
	sp.visibility_why[0] = 0;
	sp.default_light = 0;
	return queue_job(h, conn, &sp, lmd_job_id(j));
}

static enum MHD_Result job_route(struct lmd_http *h, struct MHD_Connection *conn,
				 const char *method, const char *rest, struct req *rq)
{
	char id[40];
	const char *slash = strchr(rest, '/');
	size_t idlen = slash ? (size_t)(slash - rest) : strlen(rest);
	const char *sub = slash ? slash + 1 : "";
	if (idlen == 0 || idlen >= sizeof(id))
		return send_error(conn, MHD_HTTP_NOT_FOUND, "id", "no such job");
	memcpy(id, rest, idlen);
	id[idlen] = 0;
	struct lmd_job *j = lmd_jobs_get(h->c.jobs, id);
	if (!j && lmd_queue_lookup(h->c.queue, id)) /* the farm: another node's, not seen yet */
		j = lmd_jobs_get(h->c.jobs, id);
	if (!j)
		return send_error(conn, MHD_HTTP_NOT_FOUND, "id", "no job '%s'", id);
	enum MHD_Result ret;
	int get = !strcmp(method, "GET") || !strcmp(method, "HEAD");
	int head = !strcmp(method, "HEAD");
	if (head && (!strcmp(sub, "stream") || !strcmp(sub, "events"))) {
		/* the headers a GET would get, without starting the stream */
		ret = send_buf(conn, MHD_HTTP_OK,
			       !strcmp(sub, "events") ? "text/event-stream"
						      : "multipart/x-mixed-replace; boundary=lmframe",
			       "", 0, MHD_RESPMEM_PERSISTENT, NULL);
	} else if (!*sub && get) {
		ret = send_json(conn, MHD_HTTP_OK, lmd_job_json(j), NULL);
	} else if (!*sub && !strcmp(method, "DELETE")) {
		int removed = lmd_jobs_delete(h->c.jobs, j);
		lmd_queue_deleted(h->c.queue, j, removed);
		if (removed) { /* finished: gone, images freed */
			lmd_log(LMD_LOG_INFO, "job deleted", "job=%s", lmd_job_id(j));
			ret = send_json(conn, MHD_HTTP_OK,
					json_pack("{s:s, s:b}", "id", lmd_job_id(j), "deleted", 1), NULL);
		} else {
			lmd_log(LMD_LOG_INFO, "job cancel requested", "job=%s", lmd_job_id(j));
			ret = send_json(conn, MHD_HTTP_OK, lmd_job_json(j), NULL);
		}
	} else if (get && !strcmp(sub, "image.png")) {
		lmd_job_watch(j); /* from now on its PNGs are encoded ahead */
		ret = get_image(h, conn, rq, j, -1, IMAGE_PNG);
	} else if (get && !strcmp(sub, "image.exr")) {
		ret = get_image(h, conn, rq, j, -1, IMAGE_EXR);
	} else if (get && !strcmp(sub, "image.f32")) {
		ret = get_image(h, conn, rq, j, -1, IMAGE_F32);
	} else if (get && !strcmp(sub, "stats.json")) {
		char cd[96];
		snprintf(cd, sizeof(cd), "attachment; filename=\"%s-stats.json\"", lmd_job_id(j));
		const char *hdr[] = { "Content-Disposition", cd, NULL };
		ret = send_json(conn, MHD_HTTP_OK, lmd_job_json(j), hdr);
	} else if (get && !strcmp(sub, "stream")) {
		lmd_job_watch(j);
		ret = start_reader(h, conn, j, 0);
	} else if (get && !strcmp(sub, "events")) {
		ret = start_reader(h, conn, j, 1);
	} else if (!strcmp(sub, "requeue")) {
		ret = !strcmp(method, "POST") ? requeue_job(h, conn, j) : send_405(conn, method, "POST");
	} else if (!strcmp(sub, "frames.tar")) {
		ret = get ? send_frames_tar(conn, j) : send_405(conn, method, "GET, HEAD");
	} else if (get && !strncmp(sub, "frames/", 7)) {
		ret = get_anim_image(h, conn, rq, j, sub + 7);
	} else if (!strncmp(sub, "frames/", 7)) {
		ret = send_405(conn, method, "GET, HEAD");
	} else if (!*sub || !strcmp(sub, "image.png") || !strcmp(sub, "image.exr") ||
		   !strcmp(sub, "image.f32") || !strcmp(sub, "stats.json") ||
		   !strcmp(sub, "stream") || !strcmp(sub, "events")) {
		ret = send_405(conn, method, *sub ? "GET, HEAD" : "GET, HEAD, DELETE");
	} else {
		ret = send_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no route /v1/jobs/%s", rest);
	}
	lmd_job_put(j);
	return ret;
}

/* Access control (http_access.h).  Returns 1 when the request may go
 * on; else 0 with the 401 or 403 queued in *ret. */
static int authorise(struct lmd_http *h, struct MHD_Connection *conn, const char *url,
		     const char *method, enum MHD_Result *ret)
{
	struct lmd_access_refusal no;
	const char *authz = MHD_lookup_connection_value(conn, MHD_HEADER_KIND,
							MHD_HTTP_HEADER_AUTHORIZATION);
	const char *qtok = MHD_lookup_connection_value(conn, MHD_GET_ARGUMENT_KIND,
						       "access_token");
	if (lmd_access_check(h->c.auth, url, method, authz, qtok, &no))
		return 1;
	const char *hdr[] = { "WWW-Authenticate", no.challenge, NULL };
	*ret = send_error_hdr(conn, no.status, NULL, no.challenge ? hdr : NULL, "%s", no.message);
	return 0;
}

/* The page's own files: they load nothing from elsewhere (index.html), run
 * no inline script or style, and are never framed, so a browser is told
 * to refuse anything else (an injected script or style, a clickjacking
 * frame) and not to guess a type other than the one sent. */
static const char *const page_headers[] = {
	"Content-Security-Policy",
	"default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
	"connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
	"X-Content-Type-Options", "nosniff",
	"X-Frame-Options", "DENY",
	NULL
};

/* GET /NAME.js or /NAME.css: a file of the web folder, read per request
 * (NAME is letters, digits, '-' and '_' only, so nothing outside it). */
static enum MHD_Result send_web_file(struct lmd_http *h, struct MHD_Connection *conn,
				     const char *url)
{
	const char *name = url + 1, *dot = strrchr(name, '.');
	size_t n = dot ? (size_t)(dot - name) : 0;
	const char *type = !dot ? NULL : !strcmp(dot, ".js") ? "text/javascript; charset=utf-8"
				 : !strcmp(dot, ".css") ? "text/css; charset=utf-8" : NULL;
	char path[2048], err[512];
	if (!type || !n || n > 64 || strspn(name, "abcdefghijklmnopqrstuvwxyz"
						  "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_") != n ||
	    !h->c.web_dir)
		return send_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no route %s", url);
	snprintf(path, sizeof(path), "%s/%s", h->c.web_dir, name);
	size_t len;
	char *data = lm_read_file(path, &len, err, sizeof(err));
	if (!data)
		return send_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no file %s", url);
	return send_buf(conn, MHD_HTTP_OK, type, data, len, MHD_RESPMEM_MUST_FREE, page_headers);
}

static enum MHD_Result route(struct lmd_http *h, struct MHD_Connection *conn, const char *url,
			     const char *method, struct req *rq)
{
	int get = !strcmp(method, "GET") || !strcmp(method, "HEAD");
	int post = !strcmp(method, "POST");
	if (!strcmp(url, "/") || !strcmp(url, "/index.html")) {
		if (!get)
			return send_405(conn, method, "GET, HEAD");
		return send_buf(conn, MHD_HTTP_OK, "text/html; charset=utf-8",
				(void *)h->c.index_html, h->c.index_len, MHD_RESPMEM_PERSISTENT,
				page_headers);
	}
	if (!strcmp(url, "/healthz")) {
		if (!get)
			return send_405(conn, method, "GET, HEAD");
		int d = atomic_load(&h->draining);
		const char *why = "";
		enum lm_visibility vis = lmd_workers_visibility_auto(h->c.workers, &why);
		int down = h->c.farm_up && !h->c.farm_up(h->c.farm_ud);
		json_t *o = json_pack("{s:s, s:f, s:{s:s, s:s}}",
				      "status", d ? "draining" : down ? "redis down" : "ok",
				      "uptime", lm_now() - h->started, "visibility_auto",
				      "chosen", lm_visibility_name(vis), "why", why);
		if (o && h->c.farm_up)
			json_object_set_new(o, "redis", json_string(down ? "down" : "up"));
		if (o && down && h->c.farm_error) {
			char rwhy[512] = "";
			h->c.farm_error(h->c.farm_ud, rwhy, sizeof(rwhy));
			json_object_set_new(o, "redis_error", json_string(rwhy));
		}
		return send_json(conn, d || down ? MHD_HTTP_SERVICE_UNAVAILABLE : MHD_HTTP_OK, o,
				 NULL);
	}
	if (h->c.metrics_only && strcmp(url, "/metrics"))
		return send_error(conn, MHD_HTTP_NOT_FOUND, NULL,
				  "no route %s (this address serves /healthz and /metrics)", url);
	if (!strcmp(url, "/metrics"))
		return get ? send_metrics(h, conn) : send_405(conn, method, "GET, HEAD");
	if (!strcmp(url, "/v1/params")) {
		if (!get)
			return send_405(conn, method, "GET, HEAD");
		json_t *d = lmd_jobspec_describe(), *st = json_array();
		for (int k = 0; d && st && lmd_job_stage_name(k); k++) /* the page's stage bar */
			json_array_append_new(st, json_string(lmd_job_stage_name(k)));
		if (d)
			json_object_set_new(d, "stages", st);
		else
			json_decref(st);
		return d ? send_json(conn, MHD_HTTP_OK, d, NULL)
			 : send_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
	}
	if (get && !strchr(url + 1, '/') && (strstr(url, ".js") || strstr(url, ".css")))
		return send_web_file(h, conn, url);
	if (!strcmp(url, "/v1/scenes")) {
		if (get)
			return send_json(conn, MHD_HTTP_OK,
					 json_pack("{s:o}", "scenes", lmd_scenes_list(h->c.scenes)),
					 NULL);
		if (post)
			return post_scene(h, conn, rq);
		return send_405(conn, method, "GET, HEAD, POST");
	}
	if (!strncmp(url, "/v1/scenes/", 11)) {
		if (!strcmp(method, "DELETE"))
			return delete_scene(h, conn, url + 11);
		return send_405(conn, method, "DELETE");
	}
	if (!strcmp(url, "/v1/jobs")) {
		if (get) {
			lmd_jobs_reap(h->c.jobs);
			return send_json(conn, MHD_HTTP_OK,
					 json_pack("{s:o}", "jobs", lmd_jobs_list(h->c.jobs)), NULL);
		}
		if (post)
			return post_job(h, conn, rq);
		return send_405(conn, method, "GET, HEAD, POST");
	}
	if (!strncmp(url, "/v1/jobs/", 9))
		return job_route(h, conn, method, url + 9, rq);
	if (!strcmp(url, "/v1/workers"))
		return get ? get_workers(h, conn) : send_405(conn, method, "GET, HEAD");
	return send_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no route %s", url);
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *conn, const char *url,
				  const char *method, const char *version,
				  const char *upload_data, size_t *upload_data_size,
				  void **con_cls)
{
	struct lmd_http *h = cls;
	struct req *rq = *con_cls;
	(void)version;
	if (!rq) {
		rq = calloc(1, sizeof(*rq));
		if (!rq)
			return MHD_NO;
		*con_cls = rq;
		atomic_fetch_add(&h->requests, 1);
		rq->body_deadline = lm_now() + h->c.body_timeout;
		enum MHD_Result aret;
		if (!authorise(h, conn, url, method, &aret)) {
			rq->rejected = 1; /* its body is never read */
			return aret;
		}
		rq->limit = !strcmp(url, "/v1/scenes") ? h->c.max_upload : h->c.max_body;
		const char *cl = MHD_lookup_connection_value(conn, MHD_HEADER_KIND,
							     MHD_HTTP_HEADER_CONTENT_LENGTH);
		if (cl && strtoull(cl, NULL, 10) > rq->limit) {
			rq->rejected = 1; /* answer now; MHD closes after it */
			return send_error(conn, MHD_HTTP_CONTENT_TOO_LARGE, "body",
					  "body of %s bytes is over the limit of %zu", cl,
					  rq->limit);
		}
		return MHD_YES;
	}
	if (rq->rejected)
		return MHD_YES;
	if (*upload_data_size) {
		size_t n = *upload_data_size;
		*upload_data_size = 0;
		/* MHD's timeout restarts with every byte; this one does not. */
		if (lm_now() > rq->body_deadline) {
			lmd_log(LMD_LOG_INFO, "request body too slow", "url=%s bytes=%zu", url,
				rq->len);
			return MHD_NO; /* closes the connection */
		}
		if (rq->too_big || rq->len + n > rq->limit) {
			rq->too_big = 1;
			return MHD_YES;
		}
		if (rq->len + n + 1 > rq->cap) {
			size_t cap = rq->cap ? rq->cap : 4096;
			while (cap < rq->len + n + 1)
				cap *= 2;
			char *b = realloc(rq->body, cap);
			if (!b)
				return MHD_NO;
			rq->body = b;
			rq->cap = cap;
		}
		memcpy(rq->body + rq->len, upload_data, n);
		rq->len += n;
		rq->body[rq->len] = 0;
		return MHD_YES;
	}
	if (rq->too_big)
		return send_error(conn, MHD_HTTP_CONTENT_TOO_LARGE, "body",
				  "body is over the limit of %zu bytes", rq->limit);
	return route(h, conn, url, method, rq);
}

static void on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
			 enum MHD_RequestTerminationCode toe)
{
	struct req *rq = *con_cls;
	(void)cls;
	(void)conn;
	(void)toe;
	if (rq) {
		free(rq->body);
		free(rq);
	}
	*con_cls = NULL;
}

static void on_mhd_log(void *cls, const char *fmt, va_list ap)
{
	char msg[512];
	(void)cls;
	vsnprintf(msg, sizeof(msg), fmt, ap);
	msg[strcspn(msg, "\n")] = 0;
	lmd_log(LMD_LOG_WARN, "http", "detail=\"%s\"", msg);
}

/* Each connection MHD serves holds its place in the gate's counts from
 * start to close. */
static void on_connection(void *cls, struct MHD_Connection *conn, void **socket_context,
			  enum MHD_ConnectionNotificationCode toe)
{
	struct lmd_http *h = cls;
	if (toe == MHD_CONNECTION_NOTIFY_STARTED) {
		const union MHD_ConnectionInfo *ci =
			MHD_get_connection_info(conn, MHD_CONNECTION_INFO_CONNECTION_FD);
		*socket_context = NULL;
		if (ci)
			lmd_gate_started(h->gate, ci->connect_fd, socket_context);
	} else if (toe == MHD_CONNECTION_NOTIFY_CLOSED) {
		lmd_gate_closed(h->gate, *socket_context);
		*socket_context = NULL;
	}
}

static int hand_off(void *ud, int fd, const struct sockaddr *sa, socklen_t len)
{
	struct lmd_http *h = ud;
	/* The gate's thread can accept its first connection before
	 * lmd_gate_start has returned and h->gate is set; on_connection needs
	 * it (it was NULL there: a SIGSEGV in pthread_mutex_lock, 8 times in
	 * the farm tests' start-up polls under load).  It is set a moment
	 * later. */
	while (!__atomic_load_n(&h->gate, __ATOMIC_ACQUIRE))
		sched_yield();
	/* MHD closes fd itself when it cannot take it (its limits) */
	return MHD_add_connection(h->d, fd, sa, len) == MHD_YES ? 0 : -1;
}

struct lmd_http *lmd_http_start(const struct lmd_http_config *c, char *err, size_t errlen)
{
	struct lmd_http *h = calloc(1, sizeof(*h));
	if (!h) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	h->c = *c;
	if (!h->c.max_body)
		h->c.max_body = 64 * 1024;
	if (!(h->c.longpoll_max > 0))
		h->c.longpoll_max = 30;
	/* threads, max_upload and the connection limits have no default here:
	 * lumatrixd's options table (options.c) gives them */
	if (!(h->c.body_timeout > 0))
		h->c.body_timeout = 60;
	if (!(h->c.idle_timeout > 0))
		h->c.idle_timeout = 30;
	h->started = lm_now();
	if (!(h->park = lmd_park_start(err, errlen))) {
		free(h);
		return NULL;
	}
	h->streams = (struct lmd_streams){ .park = h->park, .draining = &h->draining,
					   .stopping = &h->stopping, .readers = &h->readers };
	/* The gate owns the listening socket; MHD only gets sockets whose
	 * headers have arrived and passed its checks. */
	h->d = MHD_start_daemon(MHD_USE_EPOLL_INTERNAL_THREAD | MHD_USE_NO_LISTEN_SOCKET |
					MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG,
				0, NULL, NULL, on_request, h,
				MHD_OPTION_EXTERNAL_LOGGER, on_mhd_log, h,
				MHD_OPTION_NOTIFY_COMPLETED, on_completed, h,
				MHD_OPTION_NOTIFY_CONNECTION, on_connection, h,
				MHD_OPTION_THREAD_POOL_SIZE, (unsigned)h->c.threads,
				/* the gate keeps the limits (and answers 503): MHD's
				 * would close sockets without a reply */
				MHD_OPTION_CONNECTION_LIMIT,
				(unsigned)(h->c.max_connections + h->c.max_watchers + 64),
				MHD_OPTION_CONNECTION_TIMEOUT,
				(unsigned)(h->c.idle_timeout + 0.999),
				MHD_OPTION_END);
	if (!h->d) {
		lm_seterr(err, errlen, "cannot start libmicrohttpd");
		lmd_park_stop(h->park);
		free(h);
		return NULL;
	}
	struct lmd_gate_config gc = { .host = c->host, .port = c->port,
				      .max_pending = h->c.max_connections,
				      .max_per_ip = h->c.max_per_ip,
				      .max_served = h->c.max_connections,
				      .max_watchers = h->c.max_watchers,
				      .max_watchers_per_ip = h->c.max_watchers_per_ip,
				      .trusted_proxies = h->c.trusted_proxies,
				      .ntrusted = h->c.ntrusted,
				      .header_timeout = h->c.header_timeout,
				      .hand_off = hand_off, .ud = h };
	struct lmd_gate *gate = lmd_gate_start(&gc, err, errlen);
	__atomic_store_n(&h->gate, gate, __ATOMIC_RELEASE); /* hand_off waits for it */
	if (!gate) {
		MHD_stop_daemon(h->d);
		lmd_park_stop(h->park);
		free(h);
		return NULL;
	}
	if (!h->c.metrics_only) /* it parks nothing: the main table keeps the notifier */
		lmd_jobs_set_notify(h->c.jobs, lmd_park_kick, h->park);
	return h;
}

void lmd_http_drain(struct lmd_http *h)
{
	atomic_store(&h->draining, 1);
	lmd_park_flush(h->park);
}

void lmd_http_stop(struct lmd_http *h)
{
	if (!h)
		return;
	atomic_store(&h->draining, 1);
	atomic_store(&h->stopping, 1);
	lmd_park_close(h->park);
	/* Give every stream and feed time to send its last bytes: MHD closes
	 * the sockets of whatever is left. */
	for (double t0 = lm_now(); atomic_load(&h->readers) > 0 && lm_now() - t0 < 3;) {
		struct timespec ts = { 0, 10 * 1000 * 1000 };
		nanosleep(&ts, NULL);
	}
	lmd_gate_stop(h->gate);
	lmd_jobs_set_notify(h->c.jobs, NULL, NULL);
	MHD_stop_daemon(h->d);
	lmd_park_stop(h->park);
	free(h);
}
