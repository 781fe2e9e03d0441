/* http_gate.h -- the daemon's listening socket and the first thing every
 * connection meets, before libmicrohttpd sees it.
 *
 * The gate accepts connections on its own epoll thread and holds each one
 * until its request line and headers have arrived (it peeks, so nothing is
 * consumed), then checks the request's framing and hands the socket to
 * libmicrohttpd (the hand_off callback, MHD_add_connection).  What it
 * guarantees, and why it is not left to libmicrohttpd 0.9.75:
 *   - a deadline for the headers counted from accept, which more bytes do
 *     not extend (MHD's connection timeout restarts on every byte, so a
 *     client sending one header byte at a time held a connection forever);
 *   - a total and a per-client-address limit on connections still sending
 *     their headers, so a flood of slow clients cannot starve the rest
 *     (past the per-address limit a new connection is refused with 503;
 *     past the total, the oldest held one is closed to make room);
 *   - a total and a per-client limit on the connections MHD serves, in
 *     two classes counted apart: watchers (GET .../stream, .../events, and
 *     image long-polls with ?after=), which live as long as their job, and
 *     every other request, so watchers cannot starve short requests.  The
 *     client is the peer's address or, when the peer is a trusted proxy
 *     (trusted_proxies), the address its X-Forwarded-For ends with (right
 *     to left, past other trusted proxies), else its X-Real-IP; a peer not
 *     trusted cannot name another client.  Past a limit, 503 naming it.
 *     MHD reports each served connection's start and end (its
 *     NOTIFY_CONNECTION callback calls lmd_gate_started/closed);
 *   - framing that a proxy and this server could read differently is
 *     refused with 400 before MHD parses it: a Content-Length that is not
 *     a decimal number below 2^64 (MHD answers those itself, sending its
 *     error response's headers twice), two different Content-Lengths (MHD
 *     takes the first), Content-Length together with Transfer-Encoding,
 *     a Transfer-Encoding other than chunked, two Authorization headers
 *     (which one a proxy checked is anyone's guess), folded or malformed header
 *     lines, bare CR or LF, control bytes, and NUL (%00) in the target.
 * Refusals, the limits' included, are answered with a small JSON error
 * (Connection: close) and the socket is drained briefly before closing,
 * so the reply is not lost to a reset.  IPv4 only, like --listen (a
 * forwarded client may be IPv6).
 *
 * Threads: one gate thread owns every held socket; start and stop are
 * called from one thread; lmd_gate_started/closed from any (MHD's), the
 * counts they touch behind a mutex.  lmd_gate_check and
 * lmd_gate_is_watcher are pure and thread-safe (the HTTP fuzzer calls
 * lmd_gate_check).
 */
#ifndef LMD_HTTP_GATE_H
#define LMD_HTTP_GATE_H

#include <stddef.h>
#include <sys/socket.h>

struct lmd_gate;

struct lmd_gate_config {
	const char *host;        /* numeric IPv4 address */
	int port;
	size_t max_pending;      /* connections still sending headers (the default: options.c) */
	size_t max_per_ip;       /* of those, from one peer address; and requests served
				  * for one client, each (the default: options.c) */
	double header_timeout;   /* seconds from accept to the headers' end (the default: options.c) */
	size_t max_header;       /* bytes of request line and headers (0: 16 KiB) */
	size_t max_served;       /* requests other than watchers served at once (the default: options.c) */
	size_t max_watchers;     /* watchers served at once (the default: options.c) */
	size_t max_watchers_per_ip; /* of those, for one client (the default: options.c); requests: max_per_ip */
	const char *const *trusted_proxies; /* numeric IPv4/IPv6 addresses */
	size_t ntrusted;
	/* Takes the socket (closing it on failure).  Returns 0 or -1. */
	int (*hand_off)(void *ud, int fd, const struct sockaddr *sa, socklen_t len);
	void *ud;
};

struct lmd_gate_stats {
	size_t pending;          /* held now */
	size_t accepted, handed, refused_limit, refused_framing, timed_out;
	size_t served, watchers;  /* in MHD now, by class */
};

/* Binds, listens and starts the thread.  NULL with err set on failure. */
struct lmd_gate *lmd_gate_start(const struct lmd_gate_config *c, char *err, size_t errlen);
/* Closes the listening socket and every held connection, joins. */
void lmd_gate_stop(struct lmd_gate *g);
void lmd_gate_stats(struct lmd_gate *g, struct lmd_gate_stats *s);
/* MHD started serving the connection on fd: *ctx gets its ticket (its
 * place in the counts), to give to lmd_gate_closed when MHD closes it. */
void lmd_gate_started(struct lmd_gate *g, int fd, void **ctx);
void lmd_gate_closed(struct lmd_gate *g, void *ctx);
/* 1 if the request head is a watcher's (see above). */
int lmd_gate_is_watcher(const char *head, size_t len);

/* Checks the framing of a request head: buf[0..len) holds the request
 * line and header lines up to and including the blank line's CRLF.
 * Returns 0, or -EINVAL with why in err (plain ASCII). */
int lmd_gate_check(const char *buf, size_t len, char *err, size_t errlen);

#endif
