/* http_images.c -- the image routes of a job (http_local.h): its latest
 * image as PNG, EXR or float32, the long-poll for the next version
 * (?after=V, parked in http_park.c), an animation frame's, the stream and
 * SSE feed's start (their bytes are http_stream.c's) and frames.tar. */
#include "http_local.h"
#include "image.h"
#include "log.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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
		*ret = lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "after",
				       "after: expected a version number (0 or more)");
		return 1;
	}
	double tmo = h->c.longpoll_max;
	if (tmo_s) {
		double t = strtod(tmo_s, &end);
		if (end == tmo_s || *end || !(t >= 0)) {
			*ret = lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "timeout",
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
		*ret = lmd_reply_buf(conn, MHD_HTTP_NOT_MODIFIED, "text/plain", "", 0,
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
		*ret = lmd_reply_error(conn, MHD_HTTP_GONE, NULL,
				       "the image of job %s was dropped to keep finished jobs' "
				       "images within --result-budget", lmd_job_id(j));
	else if (anim >= 0)
		*ret = lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "frame",
				       "frame %d not rendered yet (frame %s, job %s is %s); retry or "
				       "use ?after=0", anim, lmd_anim_state_name(as), lmd_job_id(j),
				       lmd_job_state_name(st));
	else
		*ret = lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL,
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
		return data ? lmd_reply_buf(conn, MHD_HTTP_OK, "application/octet-stream", data, len,
					    MHD_RESPMEM_MUST_FREE, hdr)
			    : lmd_reply_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
	}
	const void *data = exr ? lmd_frame_exr(f, &len, err, sizeof(err))
			       : lmd_frame_png_at(f, has_e, expo, &len, &owned, err, sizeof(err));
	if (!data)
		return lmd_reply_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "encoding failed: %s",
				       err);
	if (owned)
		return lmd_reply_buf(conn, MHD_HTTP_OK, "image/png", (void *)data, len,
				     MHD_RESPMEM_MUST_FREE, hdr);
	/* copied: the frame may be dropped before MHD sends */
	return lmd_reply_buf(conn, MHD_HTTP_OK, exr ? "image/x-exr" : "image/png", (void *)data, len,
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
		return lmd_reply_buf(conn, MHD_HTTP_NOT_MODIFIED, "text/plain", "", 0,
				     MHD_RESPMEM_PERSISTENT, hdr);
	return send_frame_body(conn, f, kind, has_e, expo, hdr);
}

/* GET image.png / image.exr / image.f32 (of the job, or anim >= 0: of
 * that animation frame), optionally long-polling with ?after=V;
 * image.png takes ?exposure=E. */
enum MHD_Result lmd_http_get_image(struct lmd_http *h, struct MHD_Connection *conn,
				   struct req *rq, struct lmd_job *j, int anim, enum image_kind kind)
{
	float expo = 0;
	int has_e = kind == IMAGE_PNG ? query_exposure(conn, &expo) : 1;
	if (has_e < 0)
		return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "exposure",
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
enum MHD_Result lmd_http_get_anim_image(struct lmd_http *h, struct MHD_Connection *conn,
					struct req *rq, struct lmd_job *j, const char *sub)
{
	size_t nd = strspn(sub, "0123456789");
	const char *file = sub + nd;
	enum image_kind kind = !strcmp(file, "/image.png")   ? IMAGE_PNG
			       : !strcmp(file, "/image.exr") ? IMAGE_EXR
			       : !strcmp(file, "/image.f32") ? IMAGE_F32 : (enum image_kind)-1;
	if (!nd || nd > 6 || (int)kind < 0)
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL,
				       "no route /v1/jobs/%s/frames/%s (frames/N/image.png, "
				       "image.exr or image.f32, N a frame number)", lmd_job_id(j), sub);
	int n = atoi(sub), first, count;
	if (!lmd_job_is_frames(j))
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "frame",
				       "job %s renders one image, not frames (a job with frame_start "
				       "or frame_end, or method tensor, renders frames)", lmd_job_id(j));
	if (lmd_job_anim_get_range(j, &first, &count)) {
		if (n < first || n >= first + count)
			return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "frame",
					       "frame %d is outside job %s's frames %d..%d", n,
					       lmd_job_id(j), first, first + count - 1);
	} else if (lmd_job_finished(j)) {
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, "frame",
				       "job %s ended before its frames were known (%s)", lmd_job_id(j),
				       lmd_job_state_name(lmd_job_state(j, NULL)));
	}
	if (kind == IMAGE_PNG)
		lmd_job_watch(j);
	return lmd_http_get_image(h, conn, rq, j, n, kind);
}

/* GET stream or events: ?exposure= checked here, the rest is
 * http_stream.c's. */
enum MHD_Result lmd_http_start_reader(struct lmd_http *h, struct MHD_Connection *conn,
				      struct lmd_job *j, int sse)
{
	float expo = 0;
	int has_e = sse ? 1 : query_exposure(conn, &expo);
	if (has_e < 0)
		return lmd_reply_error(conn, MHD_HTTP_BAD_REQUEST, "exposure",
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
enum MHD_Result lmd_http_frames_tar(struct MHD_Connection *conn, struct lmd_job *j)
{
	int first, count;
	if (!lmd_job_anim_get_range(j, &first, &count))
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL,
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
			return lmd_reply_error(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, NULL, "out of memory");
		}
		frames += exr || png;
	}
	if (!frames) {
		free(buf);
		return lmd_reply_error(conn, MHD_HTTP_NOT_FOUND, NULL, "job %s has no finished frame yet",
				       lmd_job_id(j));
	}
	memset(buf + len, 0, 1024); /* the end: two zero blocks */
	len += 1024;
	char cd[128];
	snprintf(cd, sizeof(cd), "attachment; filename=\"%s-frames.tar\"", lmd_job_id(j));
	const char *hdr[] = { "Content-Disposition", cd, NULL };
	return lmd_reply_buf(conn, MHD_HTTP_OK, "application/x-tar", buf, len, MHD_RESPMEM_MUST_FREE,
			     hdr);
}
