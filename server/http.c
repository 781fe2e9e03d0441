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
 * Owns: the MHD daemon and per-request state (struct req, http_local.h).
 * The replies are http_reply.c's, POST /v1/jobs and requeue http_jobs.c's,
 * the image routes and their long-polls http_images.c's, the stream and
 * SSE feed http_stream.c's, the /metrics text metrics.c's.
 */
#include "http_local.h"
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
		return lmd_reply_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
	return lmd_reply_buf(conn, MHD_HTTP_OK, "text/plain; version=0.0.4", buf, len,
			     MHD_RESPMEM_MUST_FREE, NULL);
}

/* --- scenes --- */

static enum MHD_Result post_scene(struct lmd_http *h, struct MHD_Connection *conn,
				  struct req *rq)
{
	const char *arg = MHD_lookup_connection_value(conn, MHD_GET_ARGUMENT_KIND, "name");
	char id[64], err[1024], name[128];
	if (!rq->len)
		return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "body", "expected a .glb body");
	/* the name is echoed in JSON: bytes that are not UTF-8 become \xHH */
	if (!arg || !*arg || strlen(arg) > 100)
		arg = "upload";
	lm_utf8_clean(name, sizeof(name), arg);
	int rc = lmd_scenes_upload(h->c.scenes, rq->body, rq->len, name, id, sizeof(id), err,
				   sizeof(err));
	if (rc == -ENOSPC)
		return lmd_reply_error(conn, 507, NULL, "%s", err);
	if (rc)
		return lmd_reply_error(conn, rc == -EINVAL ? MHD_HTTP_UNPROCESSABLE_CONTENT
						      : MHD_HTTP_INTERNAL_SERVER_ERROR,
				       "body", "%s", err);
	if (lmd_queue_uploaded(h->c.queue, id, name, rq->body, rq->len)) {
		/* the farm could not store it for its workers: refused, not half kept */
		lmd_scenes_delete(h->c.scenes, id);
		lmd_queue_refusal(h->c.queue, err, sizeof(err));
		return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL, "%s",
				       err[0] ? err : "the farm could not store the upload; retry later");
	}
	char loc[128];
	snprintf(loc, sizeof(loc), "/v1/scenes/%s", id);
	const char *hdr[] = { "Location", loc, NULL };
	json_t *reply = json_pack("{s:s, s:s}", "id", id, "name", name);
	if (reply && err[0]) /* loaded with a problem: said (scenes.h) */
		json_object_set_new(reply, "warning", lmd_reply_text(err));
	enum MHD_Result ret = lmd_reply_json(conn, MHD_HTTP_CREATED, reply, hdr);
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
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "id", "no scene '%s'", id);
	if (rc == -EPERM)
		return lmd_reply_error(conn, MHD_HTTP_FORBIDDEN, "id",
				       "'%s' is a built-in scene and cannot be deleted", id);
	return lmd_reply_json(conn, MHD_HTTP_OK, json_pack("{s:s, s:b}", "id", id, "deleted", 1), NULL);
}

/* --- jobs --- */

/* GET /v1/workers: the farm's heartbeats, or this daemon as "local". */
static enum MHD_Result get_workers(struct lmd_http *h, struct MHD_Connection *conn)
{
	json_t *a = NULL;
	if (lmd_queue_workers(h->c.queue, &a)) {
		if (!a) {
			char why[512] = "";
			if (h->c.farm_error)
				h->c.farm_error(h->c.farm_ud, why, sizeof(why));
			return lmd_reply_error(conn, MHD_HTTP_SERVICE_UNAVAILABLE, NULL,
					       "Redis did not answer (%s); retry later",
					       why[0] ? why : "no reply");
		}
		return lmd_reply_json(conn, MHD_HTTP_OK, json_pack("{s:o}", "workers", a), NULL);
	}
	size_t counts[LMD_NSTATES];
	lmd_jobs_counts(h->c.jobs, counts);
	char host[256] = "localhost";
	gethostname(host, sizeof(host) - 1);
	json_t *o = json_pack("{s:s, s:s, s:i, s:s, s:I, s:I, s:f}", "name", "local", "host", host,
			      "pid", (int)getpid(), "state", counts[LMD_RUNNING] ? "rendering" : "idle",
			      "jobs_done", (json_int_t)counts[LMD_DONE], "jobs_failed",
			      (json_int_t)counts[LMD_FAILED], "seconds_since_heartbeat", 0.0);
	return lmd_reply_json(conn, MHD_HTTP_OK, json_pack("{s:[o]}", "workers", o), NULL);
}

static enum MHD_Result job_route(struct lmd_http *h, struct MHD_Connection *conn,
				 const char *method, const char *rest, struct req *rq)
{
	char id[40];
	const char *slash = strchr(rest, '/');
	size_t idlen = slash ? (size_t)(slash - rest) : strlen(rest);
	const char *sub = slash ? slash + 1 : "";
	if (idlen == 0 || idlen >= sizeof(id))
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "id", "no such job");
	memcpy(id, rest, idlen);
	id[idlen] = 0;
	struct lmd_job *j = lmd_jobs_get(h->c.jobs, id);
	if (!j && lmd_queue_lookup(h->c.queue, id)) /* the farm: another node's, not seen yet */
		j = lmd_jobs_get(h->c.jobs, id);
	if (!j)
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "id", "no job '%s'", id);
	enum MHD_Result ret;
	int get = !strcmp(method, "GET") || !strcmp(method, "HEAD");
	int head = !strcmp(method, "HEAD");
	if (head && (!strcmp(sub, "stream") || !strcmp(sub, "events"))) {
		/* the headers a GET would get, without starting the stream */
		ret = lmd_reply_buf(conn, MHD_HTTP_OK,
				    !strcmp(sub, "events") ? "text/event-stream"
							   : "multipart/x-mixed-replace; boundary=lmframe",
				    "", 0, MHD_RESPMEM_PERSISTENT, NULL);
	} else if (!*sub && get) {
		ret = lmd_reply_json(conn, MHD_HTTP_OK, lmd_job_json(j), NULL);
	} else if (!*sub && !strcmp(method, "DELETE")) {
		int removed = lmd_jobs_delete(h->c.jobs, j);
		lmd_queue_deleted(h->c.queue, j, removed);
		if (removed) { /* finished: gone, images freed */
			lmd_log(LMD_LOG_INFO, "job deleted", "job=%s", lmd_job_id(j));
			ret = lmd_reply_json(conn, MHD_HTTP_OK,
					     json_pack("{s:s, s:b}", "id", lmd_job_id(j), "deleted", 1), NULL);
		} else {
			lmd_log(LMD_LOG_INFO, "job cancel requested", "job=%s", lmd_job_id(j));
			ret = lmd_reply_json(conn, MHD_HTTP_OK, lmd_job_json(j), NULL);
		}
	} else if (get && !strcmp(sub, "image.png")) {
		lmd_job_watch(j); /* from now on its PNGs are encoded ahead */
		ret = lmd_http_get_image(h, conn, rq, j, -1, IMAGE_PNG);
	} else if (get && !strcmp(sub, "image.exr")) {
		ret = lmd_http_get_image(h, conn, rq, j, -1, IMAGE_EXR);
	} else if (get && !strcmp(sub, "image.f32")) {
		ret = lmd_http_get_image(h, conn, rq, j, -1, IMAGE_F32);
	} else if (get && !strcmp(sub, "stats.json")) {
		char cd[96];
		snprintf(cd, sizeof(cd), "attachment; filename=\"%s-stats.json\"", lmd_job_id(j));
		const char *hdr[] = { "Content-Disposition", cd, NULL };
		ret = lmd_reply_json(conn, MHD_HTTP_OK, lmd_job_json(j), hdr);
	} else if (get && !strcmp(sub, "stream")) {
		lmd_job_watch(j);
		ret = lmd_http_start_reader(h, conn, j, 0);
	} else if (get && !strcmp(sub, "events")) {
		ret = lmd_http_start_reader(h, conn, j, 1);
	} else if (!strcmp(sub, "requeue")) {
		ret = !strcmp(method, "POST") ? lmd_http_requeue_job(h, conn, j)
					      : lmd_reply_405(conn, method, "POST");
	} else if (!strcmp(sub, "frames.tar")) {
		ret = get ? lmd_http_frames_tar(conn, j) : lmd_reply_405(conn, method, "GET, HEAD");
	} else if (get && !strncmp(sub, "frames/", 7)) {
		ret = lmd_http_get_anim_image(h, conn, rq, j, sub + 7);
	} else if (!strncmp(sub, "frames/", 7)) {
		ret = lmd_reply_405(conn, method, "GET, HEAD");
	} else if (!*sub || !strcmp(sub, "image.png") || !strcmp(sub, "image.exr") ||
		   !strcmp(sub, "image.f32") || !strcmp(sub, "stats.json") ||
		   !strcmp(sub, "stream") || !strcmp(sub, "events")) {
		ret = lmd_reply_405(conn, method, *sub ? "GET, HEAD" : "GET, HEAD, DELETE");
	} else {
		ret = lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no route /v1/jobs/%s", rest);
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
	*ret = lmd_reply_error_hdr(conn, no.status, NULL, no.challenge ? hdr : NULL, "%s", no.message);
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
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no route %s", url);
	snprintf(path, sizeof(path), "%s/%s", h->c.web_dir, name);
	size_t len;
	char *data = lm_read_file(path, &len, err, sizeof(err));
	if (!data)
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no file %s", url);
	return lmd_reply_buf(conn, MHD_HTTP_OK, type, data, len, MHD_RESPMEM_MUST_FREE, page_headers);
}

/* GET /healthz: ok, draining or redis down (503), uptime, what
 * visibility "auto" chooses here and why, Redis's state on a farm. */
static enum MHD_Result send_healthz(struct lmd_http *h, struct MHD_Connection *conn)
{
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
	return lmd_reply_json(conn, d || down ? MHD_HTTP_SERVICE_UNAVAILABLE : MHD_HTTP_OK, o,
			      NULL);
}

/* GET /v1/params: each method's fields, defaults and ranges, and the
 * stage names (the page's stage bar). */
static enum MHD_Result send_params(struct MHD_Connection *conn)
{
	json_t *d = lmd_jobspec_describe(), *st = json_array();
	for (int k = 0; d && st && lmd_job_stage_name(k); k++) /* the page's stage bar */
		json_array_append_new(st, json_string(lmd_job_stage_name(k)));
	if (d)
		json_object_set_new(d, "stages", st);
	else
		json_decref(st);
	return d ? lmd_reply_json(conn, MHD_HTTP_OK, d, NULL)
		 : lmd_reply_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
}

static enum MHD_Result route(struct lmd_http *h, struct MHD_Connection *conn, const char *url,
			     const char *method, struct req *rq)
{
	int get = !strcmp(method, "GET") || !strcmp(method, "HEAD");
	int post = !strcmp(method, "POST");
	if (!strcmp(url, "/") || !strcmp(url, "/index.html")) {
		if (!get)
			return lmd_reply_405(conn, method, "GET, HEAD");
		return lmd_reply_buf(conn, MHD_HTTP_OK, "text/html; charset=utf-8",
				     (void *)h->c.index_html, h->c.index_len, MHD_RESPMEM_PERSISTENT,
				     page_headers);
	}
	if (!strcmp(url, "/healthz"))
		return get ? send_healthz(h, conn) : lmd_reply_405(conn, method, "GET, HEAD");
	if (h->c.metrics_only && strcmp(url, "/metrics"))
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL,
				       "no route %s (this address serves /healthz and /metrics)", url);
	if (!strcmp(url, "/metrics"))
		return get ? send_metrics(h, conn) : lmd_reply_405(conn, method, "GET, HEAD");
	if (!strcmp(url, "/v1/params"))
		return get ? send_params(conn) : lmd_reply_405(conn, method, "GET, HEAD");
	if (get && !strchr(url + 1, '/') && (strstr(url, ".js") || strstr(url, ".css")))
		return send_web_file(h, conn, url);
	if (!strcmp(url, "/v1/scenes")) {
		if (get)
			return lmd_reply_json(conn, MHD_HTTP_OK,
					      json_pack("{s:o}", "scenes", lmd_scenes_list(h->c.scenes)),
					      NULL);
		if (post)
			return post_scene(h, conn, rq);
		return lmd_reply_405(conn, method, "GET, HEAD, POST");
	}
	if (!strncmp(url, "/v1/scenes/", 11)) {
		if (!strcmp(method, "DELETE"))
			return delete_scene(h, conn, url + 11);
		return lmd_reply_405(conn, method, "DELETE");
	}
	if (!strcmp(url, "/v1/jobs")) {
		if (get) {
			lmd_jobs_reap(h->c.jobs);
			return lmd_reply_json(conn, MHD_HTTP_OK,
					      json_pack("{s:o}", "jobs", lmd_jobs_list(h->c.jobs)), NULL);
		}
		if (post)
			return lmd_http_post_job(h, conn, rq);
		return lmd_reply_405(conn, method, "GET, HEAD, POST");
	}
	if (!strncmp(url, "/v1/jobs/", 9))
		return job_route(h, conn, method, url + 9, rq);
	if (!strcmp(url, "/v1/workers"))
		return get ? get_workers(h, conn) : lmd_reply_405(conn, method, "GET, HEAD");
	return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL, "no route %s", url);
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
			return lmd_reply_error(conn, MHD_HTTP_CONTENT_TOO_LARGE, "body",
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
		return lmd_reply_error(conn, MHD_HTTP_CONTENT_TOO_LARGE, "body",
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
