/* http_reply.c -- the daemon's HTTP replies (http_local.h): a buffer, a
 * JSON document, an error {"error", "field"} and a 405, every one with
 * Connection: close. */
#include "http_local.h"
#include "log.h"
#include "utf8.h"

#include <stdio.h>
#include <string.h>

enum MHD_Result lmd_reply_buf(struct MHD_Connection *conn, unsigned status, const char *type,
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
enum MHD_Result lmd_reply_json(struct MHD_Connection *conn, unsigned status, json_t *j,
			       const char *const *headers)
{
	static const char broken[] = "{\"error\":\"internal error: the reply could not be built\"}";
	char *s = j ? json_dumps(j, JSON_COMPACT) : NULL;
	json_decref(j);
	if (!s) {
		lmd_log(LMD_LOG_WARN, "reply not built", "status=%u", status);
		return lmd_reply_buf(conn, MHD_HTTP_INTERNAL_SERVER_ERROR, "application/json",
				     (void *)broken, sizeof(broken) - 1, MHD_RESPMEM_PERSISTENT, NULL);
	}
	size_t n = strlen(s);
	return lmd_reply_buf(conn, status, "application/json", s, n, MHD_RESPMEM_MUST_FREE, headers);
}

/* A JSON string of any text: bytes that are not UTF-8 become \xHH
 * (utf8.h), so the reply can always be built.  NULL only out of memory. */
json_t *lmd_reply_text(const char *s)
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
		json_object_set_new(j, "error", lmd_reply_text(msg));
		if (field)
			json_object_set_new(j, "field", lmd_reply_text(field));
	}
	return lmd_reply_json(conn, status, j, headers);
}


enum MHD_Result lmd_reply_error(struct MHD_Connection *conn, unsigned status,
				const char *field, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	enum MHD_Result r = send_error_v(conn, status, field, NULL, fmt, ap);
	va_end(ap);
	return r;
}


enum MHD_Result lmd_reply_error_hdr(struct MHD_Connection *conn, unsigned status,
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
enum MHD_Result lmd_reply_405(struct MHD_Connection *conn, const char *method,
			      const char *allow)
{
	const char *hdr[] = { "Allow", allow, NULL };
	return lmd_reply_error_hdr(conn, MHD_HTTP_METHOD_NOT_ALLOWED, NULL, hdr,
				   "%s is not allowed here (allowed: %s)", method, allow);
}
