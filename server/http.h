/* http.h -- the daemon's HTTP API on libmicrohttpd (routes in http.c).
 *
 * Threads: MHD runs a listening thread and one thread per connection
 * (MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_THREAD_PER_CONNECTION), so a
 * long-poll, a multipart stream or an SSE feed blocks only its own
 * connection.  Handlers never wait on a render: they read job state and
 * the latest image version, and wait (bounded) on a job's condition
 * variable at most.  Per-request state is allocated on the first call of
 * the access handler and freed in the completion callback.
 */
#ifndef LMD_HTTP_H
#define LMD_HTTP_H

#include <stddef.h>

struct lmd_jobs;
struct lmd_queue;
struct lmd_scenes;
struct lmd_workers;
struct lmd_http;

struct lmd_http_config {
	const char *host;         /* numeric IPv4 address to bind */
	int port;
	size_t max_body;          /* job request bodies (0: 64 KiB) */
	size_t max_upload;        /* .glb uploads (0: 64 MiB) */
	double longpoll_max;      /* seconds a ?after= request may wait (0: 30) */
	const char *index_html;   /* the page at / (caller keeps it alive) */
	size_t index_len;
	const char *web_dir;      /* the page's .js and .css files, read per request (NULL: none) */
	struct lmd_jobs *jobs;
	struct lmd_queue *queue;
	struct lmd_scenes *scenes;
	struct lmd_workers *workers;
};

/* Binds and starts serving.  Returns NULL with err set (address in use,
 * ...). */
struct lmd_http *lmd_http_start(const struct lmd_http_config *c, char *err, size_t errlen);
/* Refuses new jobs from now on (503) and ends streams at their next wake. */
void lmd_http_drain(struct lmd_http *h);
/* Stops MHD (joins its threads) and frees h. */
void lmd_http_stop(struct lmd_http *h);

#endif
