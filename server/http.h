/* http.h -- the daemon's HTTP API on libmicrohttpd (routes in http.c).
 *
 * Threads: the gate (http_gate.h) accepts connections and holds them
 * until their headers are in and well framed, then hands them to MHD,
 * which serves them from a pool of epoll threads (MHD_USE_EPOLL_INTERNAL_
 * THREAD with MHD_OPTION_THREAD_POOL_SIZE), each thread many connections.
 * So no handler blocks: they read job state and the latest image version,
 * and a long-poll, a multipart stream or an SSE feed with nothing to send
 * suspends its connection until the job changes (http_park.h).  Limits
 * (the gate's, http_gate.h): connections in total and per client, with
 * watchers (feeds, streams, long-polls) counted apart, an idle timeout,
 * and a deadline for each request's body counted from its headers.
 * Per-request state is allocated on the first call of the access handler
 * and freed in the completion callback.  Every response closes its
 * connection, so every request meets the gate.
 */
#ifndef LMD_HTTP_H
#define LMD_HTTP_H

#include <stddef.h>
#include <stdio.h>

struct lmd_jobs;
struct lmd_queue;
struct lmd_scenes;
struct lmd_workers;
struct lmd_http;
struct lmd_auth;

struct lmd_http_config {
	const char *host;         /* numeric IPv4 address to bind */
	int port;
	size_t max_body;          /* job request bodies (0: 64 KiB) */
	size_t max_upload;        /* .glb uploads (the default: options.c) */
	size_t job_budget;        /* a job's estimated memory (admission.h) above this: 507 (0: none) */
	double max_job_seconds;   /* a job's time_limit is at most this (0: none) */
	double longpoll_max;      /* seconds a ?after= request may wait (0: 30) */
	int threads;              /* MHD pool threads (the default: options.c) */
	size_t max_connections;   /* held by the gate, and requests served, each (the default: options.c) */
	size_t max_per_ip;        /* of those, from one address / client, each (the default: options.c) */
	size_t max_watchers;      /* feeds, streams, long-polls served (the default: options.c) */
	size_t max_watchers_per_ip; /* of those, for one client (the default: options.c) */
	const char *const *trusted_proxies; /* whose X-Forwarded-For names the client */
	size_t ntrusted;
	double header_timeout;    /* seconds for a request's line and headers (the default: options.c) */
	double body_timeout;      /* seconds for its body, from the headers' end (0: 60) */
	double idle_timeout;      /* seconds of silence before MHD closes (0: 30) */
	const char *index_html;   /* the page at / (caller keeps it alive) */
	size_t index_len;
	const char *web_dir;      /* the page's .js and .css files, read per request (NULL: none) */
	struct lmd_jobs *jobs;
	struct lmd_queue *queue;
	struct lmd_scenes *scenes;
	struct lmd_workers *workers;
	/* The farm (all NULL: embedded): farm_up(farm_ud) is 1 while Redis
	 * answers (else /healthz says "redis": "down" with 503), and
	 * farm_metrics(farm_ud, f) appends its /metrics lines. */
	int (*farm_up)(void *ud);
	void (*farm_error)(void *ud, char *buf, size_t len); /* why it is down ("" up) */
	void (*farm_metrics)(void *ud, FILE *f);
	void *farm_ud;
	/* Access control: the token table (auth.h; NULL: every request is
	 * served), with the rules of http_access.h (which routes need a
	 * token, the read scope, ?access_token= on the URLs a browser loads).
	 * The caller keeps the table alive until lmd_http_stop. */
	const struct lmd_auth *auth;
	/* 1: serve only /healthz and /metrics, with no token (--metrics-listen) */
	int metrics_only;
};

/* Binds and starts serving.  Returns NULL with err set (address in use,
 * ...). */
struct lmd_http *lmd_http_start(const struct lmd_http_config *c, char *err, size_t errlen);
/* Refuses new jobs from now on (503), answers waiting long-polls and ends
 * multipart streams; SSE feeds keep going until their job ends (shutdown
 * cancels every job), so each watcher gets the final event. */
void lmd_http_drain(struct lmd_http *h);
/* Sends every SSE feed still open its last event and waits (up to 3 s)
 * for the streams to end, then stops the gate and MHD (joining their
 * threads) and frees h. */
void lmd_http_stop(struct lmd_http *h);

#endif
