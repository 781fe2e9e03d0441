/* http_local.h -- what the daemon's HTTP files share (not for other
 * files: they go through http.h): the server's state, a request's, and
 * the replies (http_reply.c), job submissions (http_jobs.c) and image
 * routes (http_images.c) that http.c's routes call. */
#ifndef LMD_HTTP_LOCAL_H
#define LMD_HTTP_LOCAL_H

#include "http.h"
#include "http_gate.h"
#include "http_park.h"
#include "http_stream.h"
#include "jobs.h"

#include <jansson.h>
#include <microhttpd.h>
#include <stdatomic.h>
#include <stdarg.h>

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

/* --- replies (http_reply.c) --- */

/* buf (len bytes, type) with status and extra headers (NULL or name,
 * value, ..., NULL), mode as MHD takes it; Connection: close always. */
enum MHD_Result lmd_reply_buf(struct MHD_Connection *conn, unsigned status, const char *type,
			      void *buf, size_t len, enum MHD_ResponseMemoryMode mode,
			      const char *const *headers);
/* Sends j (takes the reference).  Always answers: when j is NULL or
 * cannot be serialised (jansson refuses strings that are not UTF-8), the
 * client gets a fixed 500 rather than a closed connection. */
enum MHD_Result lmd_reply_json(struct MHD_Connection *conn, unsigned status, json_t *j,
			       const char *const *headers);
/* A JSON string of any text: bytes that are not UTF-8 become \xHH
 * (utf8.h), so the reply can always be built.  NULL only out of memory. */
json_t *lmd_reply_text(const char *s);
/* {"error": message, "field": field} with status (and extra headers: the
 * _hdr form); message and field may hold any bytes. */
enum MHD_Result lmd_reply_error(struct MHD_Connection *conn, unsigned status, const char *field,
				const char *fmt, ...) __attribute__((format(printf, 4, 5)));
enum MHD_Result lmd_reply_error_hdr(struct MHD_Connection *conn, unsigned status,
				    const char *field, const char *const *headers,
				    const char *fmt, ...) __attribute__((format(printf, 5, 6)));
/* 405 with the Allow header RFC 9110 requires. */
enum MHD_Result lmd_reply_405(struct MHD_Connection *conn, const char *method,
			      const char *allow);

/* --- job submissions (http_jobs.c) --- */

/* POST /v1/jobs: the body parsed, checked and admitted, 202 with the job. */
enum MHD_Result lmd_http_post_job(struct lmd_http *h, struct MHD_Connection *conn,
				  struct req *rq);
/* POST /v1/jobs/{id}/requeue: a finished job submitted again as it ran
 * (its resolved parameters: the same image), a new job. */
enum MHD_Result lmd_http_requeue_job(struct lmd_http *h, struct MHD_Connection *conn,
				     struct lmd_job *j);

/* --- images (http_images.c) --- */

enum image_kind { IMAGE_PNG, IMAGE_EXR, IMAGE_F32 };

/* GET image.png, .exr, .f32 of the job (anim < 0) or of frame anim: the
 * latest version, or with ?after=V the next (a long-poll). */
enum MHD_Result lmd_http_get_image(struct lmd_http *h, struct MHD_Connection *conn,
				   struct req *rq, struct lmd_job *j, int anim,
				   enum image_kind kind);
/* GET frames/N/image.{png,exr,f32}: sub is what follows "frames/". */
enum MHD_Result lmd_http_get_anim_image(struct lmd_http *h, struct MHD_Connection *conn,
					struct req *rq, struct lmd_job *j, const char *sub);
/* GET stream (sse 0) or events (sse 1): ?exposure= checked here, the
 * rest is http_stream.c's. */
enum MHD_Result lmd_http_start_reader(struct lmd_http *h, struct MHD_Connection *conn,
				      struct lmd_job *j, int sse);
/* GET frames.tar: a frames job's finished frames (EXR and PNG). */
enum MHD_Result lmd_http_frames_tar(struct MHD_Connection *conn, struct lmd_job *j);

#endif
