/* http_gate.c -- accepting connections, the header deadline, connection
 * limits and the framing check; see http_gate.h.
 *
 * Owns: the listening socket, the epoll set, every held connection (struct
 * held) and the per-address counts.  Everything is touched by the gate
 * thread only, except the statistics (g->mu) and g->stop.  Held sockets
 * are edge-triggered: the gate only peeks at their bytes, so with level
 * triggering a partial header would wake it forever.  Deadlines are the
 * same length for all, so the list in accept order is also in deadline
 * order and the sweep stops at the first one not yet due.  What it reads
 * of a request's head (the framing check, a header's value) is
 * http_gate_check.c's.
 */
#include "http_gate_local.h"
#include "log.h"
#include "util.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <unistd.h>

#define IP_BUCKETS 1024
#define LINGER_SECONDS 1.0 /* draining a refused request before closing */

struct held {
	struct held *prev, *next;   /* accept order */
	int fd;
	int closing;                /* answered; draining until EOF or deadline */
	double deadline;
	struct sockaddr_in sa;
	struct client *peer;        /* counts it in held; NULL once refused */
};

/* One client address (IPv4 as ::ffff:a.b.c.d): what it holds in the gate
 * (as the peer) and in MHD (as the client, behind a trusted proxy the
 * address it forwarded).  Freed when all three counts are 0.  g->cmu. */
struct client {
	struct client *next;
	unsigned char addr[16];
	size_t held;                /* sending headers */
	size_t served[2];           /* in MHD: [0] requests, [1] watchers */
};

/* A connection handed to MHD: which client and class it counts in. */
struct ticket {
	struct client *c;
	int watcher;
};

struct lmd_gate {
	struct lmd_gate_config c;
	int lfd, ep;
	pthread_t tid;
	atomic_int stop;
	struct held *head, *tail;   /* waiting for headers, in deadline order */
	struct held *closing;       /* answered and draining (unordered) */
	size_t nclosing;
	pthread_mutex_t cmu;        /* guards the clients, totals and tickets */
	struct client *clients[IP_BUCKETS];
	size_t total[2];            /* in MHD: requests, watchers */
	struct ticket **tickets;    /* by fd: handed off, not yet started in MHD */
	size_t ntickets;
	unsigned char (*trusted)[16];
	size_t ntrusted;
	char *buf;                  /* peek buffer, max_header + 1 */
	double accept_paused;       /* out of descriptors: accept again after this */
	pthread_mutex_t mu;         /* guards st */
	struct lmd_gate_stats st;
};

/* --- held connections --- */

static void v4_key(uint32_t net, unsigned char key[16])
{
	static const unsigned char mapped[12] = { 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff };
	memcpy(key, mapped, 12);
	memcpy(key + 12, &net, 4);
}

/* A numeric IPv4 or IPv6 address s[0..n) as a key; 0, or -1 if it is
 * not one. */
static int addr_key(const char *s, size_t n, unsigned char key[16])
{
	char buf[INET6_ADDRSTRLEN + 1];
	struct in_addr a4;
	if (!n || n >= sizeof(buf))
		return -1;
	memcpy(buf, s, n);
	buf[n] = 0;
	if (inet_pton(AF_INET, buf, &a4) == 1) {
		v4_key(a4.s_addr, key);
		return 0;
	}
	return inet_pton(AF_INET6, buf, key) == 1 ? 0 : -1;
}

static int trusted(const struct lmd_gate *g, const unsigned char key[16])
{
	for (size_t i = 0; i < g->ntrusted; i++)
		if (!memcmp(g->trusted[i], key, 16))
			return 1;
	return 0;
}

static unsigned key_hash(const unsigned char key[16])
{
	unsigned h = 2166136261u;
	for (int i = 0; i < 16; i++)
		h = (h ^ key[i]) * 16777619u;
	return h % IP_BUCKETS;
}

/* g->cmu held.  The client of key, made when create; NULL if absent
 * (or out of memory). */
static struct client *client_get(struct lmd_gate *g, const unsigned char key[16], int create)
{
	struct client **l = &g->clients[key_hash(key)];
	for (struct client *c = *l; c; c = c->next)
		if (!memcmp(c->addr, key, 16))
			return c;
	if (!create)
		return NULL;
	struct client *c = calloc(1, sizeof(*c));
	if (c) {
		memcpy(c->addr, key, 16);
		c->next = *l;
		*l = c;
	}
	return c;
}

/* g->cmu held.  Frees c once it counts nothing. */
static void client_tidy(struct lmd_gate *g, struct client *c)
{
	if (!c || c->held || c->served[0] || c->served[1])
		return;
	struct client **l = &g->clients[key_hash(c->addr)];
	while (*l != c)
		l = &(*l)->next;
	*l = c->next;
	free(c);
}

/* g->cmu held.  Gives t's place back and frees it. */
static void ticket_release(struct lmd_gate *g, struct ticket *t)
{
	if (!t)
		return;
	t->c->served[t->watcher]--;
	g->total[t->watcher]--;
	client_tidy(g, t->c);
	free(t);
}

static void peer_put(struct lmd_gate *g, struct held *h)
{
	if (!h->peer)
		return;
	pthread_mutex_lock(&g->cmu);
	h->peer->held--;
	client_tidy(g, h->peer);
	pthread_mutex_unlock(&g->cmu);
	h->peer = NULL;
}

static void unlink_held(struct lmd_gate *g, struct held *h)
{
	struct held **head = h->closing ? &g->closing : &g->head;
	if (h->prev)
		h->prev->next = h->next;
	else
		*head = h->next;
	if (h->next)
		h->next->prev = h->prev;
	else if (!h->closing)
		g->tail = h->prev;
	h->prev = h->next = NULL;
}

/* Forgets h; closes its socket unless it was handed off. */
static void drop(struct lmd_gate *g, struct held *h, int close_fd)
{
	unlink_held(g, h);
	epoll_ctl(g->ep, EPOLL_CTL_DEL, h->fd, NULL);
	if (close_fd)
		close(h->fd);
	if (h->closing)
		g->nclosing--;
	peer_put(g, h);
	pthread_mutex_lock(&g->mu);
	g->st.pending--;
	pthread_mutex_unlock(&g->mu);
	free(h);
}

/* Writes a small JSON error (best effort: the socket is non-blocking and
 * the reply fits a fresh send buffer) and ends the writing side. */
static void reply(int fd, int status, const char *reason, const char *msg)
{
	char body[512], out[1024];
	int bn = snprintf(body, sizeof(body), "{\"error\":\"%s\",\"field\":\"request\"}", msg);
	int n = snprintf(out, sizeof(out),
			 "HTTP/1.1 %d %s\r\nContent-Type: application/json\r\n"
			 "Cache-Control: no-store\r\nConnection: close\r\nContent-Length: %d\r\n\r\n%s",
			 status, reason, bn, body);
	if (n > 0 && send(fd, out, (size_t)n, MSG_NOSIGNAL | MSG_DONTWAIT) < 0) {
		/* the client is gone or not reading: nothing more to do */
	}
	shutdown(fd, SHUT_WR);
}

/* Answers h and moves it to the draining list. */
static void refuse(struct lmd_gate *g, struct held *h, int status, const char *reason,
		   const char *msg)
{
	reply(h->fd, status, reason, msg);
	unlink_held(g, h);
	peer_put(g, h); /* no longer sending headers */
	h->closing = 1;
	g->nclosing++;
	h->deadline = lm_now() + LINGER_SECONDS;
	h->next = g->closing;
	if (g->closing)
		g->closing->prev = h;
	g->closing = h;
}

static void count(struct lmd_gate *g, size_t *field)
{
	pthread_mutex_lock(&g->mu);
	(*field)++;
	pthread_mutex_unlock(&g->mu);
}

/* Reads what a draining socket sent (discarding it); closes at EOF. */
static void drain(struct lmd_gate *g, struct held *h)
{
	for (;;) {
		ssize_t n = recv(h->fd, g->buf, g->c.max_header + 1, 0);
		if (n > 0)
			continue;
		if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR))
			return;
		drop(g, h, 1);
		return;
	}
}

/* --- who the client is, and what it may hold --- */

static void client_of(const struct lmd_gate *g, const char *head, size_t len, unsigned char key[16])
{
	size_t vn = 0;
	const char *v;
	unsigned char k[16];
	if (!trusted(g, key))
		return;
	if ((v = lmd_gate_last_header(head, len, "X-Forwarded-For", 15, &vn)) != NULL) {
		/* right to left: the rightmost entry is what the proxy saw; a
		 * trusted proxy before it forwarded for the one left of it */
		for (size_t end = vn; end > 0;) {
			size_t start = end;
			while (start > 0 && v[start - 1] != ',')
				start--;
			const char *e = v + start;
			size_t en = end - start;
			lmd_gate_trim(&e, &en);
			if (addr_key(e, en, k))
				return; /* not an address: counted as the proxy */
			memcpy(key, k, 16);
			if (!trusted(g, k))
				return;
			end = start ? start - 1 : 0;
		}
		return;
	}
	if ((v = lmd_gate_last_header(head, len, "X-Real-IP", 9, &vn)) != NULL && !addr_key(v, vn, k))
		memcpy(key, k, 16);
}

/* Counts h's request in its client's and the total's place of its class,
 * with its ticket kept by fd for lmd_gate_started: 0.  Past a limit, h is
 * answered 503 naming it: 1. */
static int admit(struct lmd_gate *g, struct held *h, const unsigned char key[16], int watcher)
{
	static const char *const what[2] = { "requests", "watchers (event feeds, streams and "
					     "long-polls)" };
	static const char *const opt_ip[2] = { "--max-connections-per-ip", "--max-watchers-per-ip" };
	static const char *const opt_all[2] = { "--max-connections", "--max-watchers" };
	size_t lim_ip = watcher ? g->c.max_watchers_per_ip : g->c.max_per_ip;
	size_t lim_all = watcher ? g->c.max_watchers : g->c.max_served;
	char msg[256];
	struct ticket *t = calloc(1, sizeof(*t));
	pthread_mutex_lock(&g->cmu);
	struct client *c = t ? client_get(g, key, 1) : NULL;
	int over_ip = c && c->served[watcher] >= lim_ip;
	int over_all = g->total[watcher] >= lim_all;
	if (c && !over_ip && !over_all && (size_t)h->fd < g->ntickets) {
		c->served[watcher]++;
		g->total[watcher]++;
		t->c = c;
		t->watcher = watcher;
		/* one left by a connection MHD never started: its place goes */
		ticket_release(g, g->tickets[h->fd]);
		g->tickets[h->fd] = t;
		pthread_mutex_unlock(&g->cmu);
		return 0;
	}
	client_tidy(g, c);
	pthread_mutex_unlock(&g->cmu);
	free(t);
	if (over_ip)
		snprintf(msg, sizeof(msg), "this client has %zu %s open, the most allowed (%s); "
			 "close one or retry later", lim_ip, what[watcher], opt_ip[watcher]);
	else if (over_all)
		snprintf(msg, sizeof(msg), "the server has %zu %s open, the most allowed (%s); "
			 "retry later", lim_all, what[watcher], opt_all[watcher]);
	else
		snprintf(msg, sizeof(msg), "out of memory; retry later");
	count(g, &g->st.refused_limit);
	char ip[INET6_ADDRSTRLEN];
	inet_ntop(AF_INET6, key, ip, sizeof(ip));
	lmd_log(LMD_LOG_INFO, "connection refused", "reason=\"%s\" client=%s", msg,
		!memcmp(key, "\0\0\0\0\0\0\0\0\0\0\xff\xff", 12) ? ip + 7 : ip);
	refuse(g, h, 503, "Service Unavailable", msg);
	return 1;
}

void lmd_gate_started(struct lmd_gate *g, int fd, void **ctx)
{
	pthread_mutex_lock(&g->cmu);
	*ctx = (size_t)fd < g->ntickets ? g->tickets[fd] : NULL;
	if ((size_t)fd < g->ntickets)
		g->tickets[fd] = NULL;
	pthread_mutex_unlock(&g->cmu);
}

void lmd_gate_closed(struct lmd_gate *g, void *ctx)
{
	pthread_mutex_lock(&g->cmu);
	ticket_release(g, ctx);
	pthread_mutex_unlock(&g->cmu);
}

/* Peeks at h's bytes: hands it off once its head is complete and sound.
 * hup: the client has shut its sending side (EPOLLRDHUP), so a head not
 * complete now never will be. */
static void inspect(struct lmd_gate *g, struct held *h, int hup)
{
	char why[160];
	ssize_t n = recv(h->fd, g->buf, g->c.max_header + 1, MSG_PEEK);
	if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR))
		return;
	if (n <= 0) {
		drop(g, h, 1); /* closed before a whole request */
		return;
	}
	/* Leading blank lines before a request are allowed (RFC 9112 2.2),
	 * but nothing in this API sends them: treat them as malformed. */
	const char *e = memmem(g->buf, (size_t)n, "\r\n\r\n", 4);
	if (!e) {
		if ((size_t)n > g->c.max_header) {
			count(g, &g->st.refused_framing);
			refuse(g, h, 431, "Request Header Fields Too Large",
			       "the request line and headers are over the limit");
		} else if (hup) {
			count(g, &g->st.refused_framing);
			refuse(g, h, 400, "Bad Request",
			       "the connection was shut before the headers ended");
		}
		return;
	}
	size_t hl = (size_t)(e - g->buf) + 4;
	if (lmd_gate_check(g->buf, hl, why, sizeof(why))) {
		count(g, &g->st.refused_framing);
		lmd_log(LMD_LOG_INFO, "request refused", "reason=\"%s\" client=%s", why,
			inet_ntoa(h->sa.sin_addr));
		refuse(g, h, 400, "Bad Request", why);
		return;
	}
	unsigned char key[16];
	int watcher = lmd_gate_is_watcher(g->buf, hl);
	v4_key(h->sa.sin_addr.s_addr, key);
	client_of(g, g->buf, hl, key);
	if (admit(g, h, key, watcher))
		return;
	int fd = h->fd;
	struct sockaddr_in sa = h->sa;
	drop(g, h, 0);
	count(g, &g->st.handed);
	if (g->c.hand_off(g->c.ud, fd, (const struct sockaddr *)&sa, sizeof(sa))) {
		/* MHD did not take it: its place goes back */
		pthread_mutex_lock(&g->cmu);
		if ((size_t)fd < g->ntickets) {
			ticket_release(g, g->tickets[fd]);
			g->tickets[fd] = NULL;
		}
		pthread_mutex_unlock(&g->cmu);
	}
}

/* Answers a connection refused at accept and keeps it, draining, until
 * the client has read the reply (a close with unread bytes would send a
 * reset instead); closed at once when too many are draining already. */
static void refuse_at_accept(struct lmd_gate *g, int fd, const struct sockaddr_in *sa,
			     const char *msg)
{
	count(g, &g->st.refused_limit);
	reply(fd, 503, "Service Unavailable", msg);
	struct held *h = g->nclosing < g->c.max_pending ? calloc(1, sizeof(*h)) : NULL;
	if (!h) {
		close(fd);
		return;
	}
	h->fd = fd;
	h->sa = *sa;
	h->closing = 1;
	h->deadline = lm_now() + LINGER_SECONDS;
	h->next = g->closing;
	if (g->closing)
		g->closing->prev = h;
	g->closing = h;
	g->nclosing++;
	pthread_mutex_lock(&g->mu);
	g->st.pending++;
	pthread_mutex_unlock(&g->mu);
	struct epoll_event ev = { .events = EPOLLIN | EPOLLRDHUP | EPOLLET, .data.ptr = h };
	if (epoll_ctl(g->ep, EPOLL_CTL_ADD, fd, &ev))
		drop(g, h, 1);
}

/* Whether the held connections are at --max-pending; when they are and
 * one is held, the oldest goes (408), not the new one, so slow clients
 * spread over many addresses cannot lock out a client whose headers come
 * at once.  Returns 1 when still full. */
static int make_room(struct lmd_gate *g)
{
	pthread_mutex_lock(&g->mu);
	int full = g->st.pending >= g->c.max_pending;
	pthread_mutex_unlock(&g->mu);
	if (full && (g->closing || g->head)) {
		struct held *old = g->closing ? g->closing : g->head;
		if (!old->closing) {
			count(g, &g->st.timed_out);
			reply(old->fd, 408, "Request Timeout",
			      "too many connections are sending headers; this one "
			      "was the oldest");
		}
		drop(g, old, 1);
		full = 0;
	}
	return full;
}

static void accept_all(struct lmd_gate *g)
{
	for (;;) {
		struct sockaddr_in sa;
		socklen_t sl = sizeof(sa);
		int fd = accept4(g->lfd, (struct sockaddr *)&sa, &sl, SOCK_NONBLOCK | SOCK_CLOEXEC);
		if (fd < 0) {
			if (errno == EMFILE || errno == ENFILE || errno == ENOBUFS ||
			    errno == ENOMEM) {
				/* The listening socket stays readable: stop watching
				 * it for a moment rather than spin. */
				struct epoll_event ev = { .events = 0, .data.ptr = NULL };
				epoll_ctl(g->ep, EPOLL_CTL_MOD, g->lfd, &ev);
				g->accept_paused = lm_now() + 0.1;
				lmd_log(LMD_LOG_WARN, "accept failed", "error=\"%s\"",
					strerror(errno));
			}
			return;
		}
		count(g, &g->st.accepted);
		unsigned char key[16];
		v4_key(sa.sin_addr.s_addr, key);
		/* a trusted proxy is many clients: only the total bounds it here */
		pthread_mutex_lock(&g->cmu);
		struct client *peer = client_get(g, key, 1);
		int over = !peer || (!trusted(g, key) && peer->held >= g->c.max_per_ip);
		if (!over)
			peer->held++;
		else
			client_tidy(g, peer);
		pthread_mutex_unlock(&g->cmu);
		if (over) {
			refuse_at_accept(g, fd, &sa, "too many connections from this address are "
				"sending their headers (--max-connections-per-ip); retry later");
			continue;
		}
		int full = make_room(g);
		struct held *h = full ? NULL : calloc(1, sizeof(*h));
		if (!h) {
			pthread_mutex_lock(&g->cmu);
			peer->held--;
			client_tidy(g, peer);
			pthread_mutex_unlock(&g->cmu);
			refuse_at_accept(g, fd, &sa, "too many connections; retry later");
			continue;
		}
		h->fd = fd;
		h->sa = sa;
		h->peer = peer;
		h->deadline = lm_now() + g->c.header_timeout;
		h->prev = g->tail;
		if (g->tail)
			g->tail->next = h;
		else
			g->head = h;
		g->tail = h;
		pthread_mutex_lock(&g->mu);
		g->st.pending++;
		pthread_mutex_unlock(&g->mu);
		struct epoll_event ev = { .events = EPOLLIN | EPOLLRDHUP | EPOLLET, .data.ptr = h };
		if (epoll_ctl(g->ep, EPOLL_CTL_ADD, fd, &ev))
			drop(g, h, 1);
		/* an edge for bytes already there comes with the ADD */
	}
}

static void sweep(struct lmd_gate *g)
{
	double now = lm_now();
	if (g->accept_paused > 0 && now >= g->accept_paused) {
		struct epoll_event ev = { .events = EPOLLIN, .data.ptr = NULL };
		epoll_ctl(g->ep, EPOLL_CTL_MOD, g->lfd, &ev);
		g->accept_paused = 0;
	}
	while (g->head && g->head->deadline <= now) {
		count(g, &g->st.timed_out);
		refuse(g, g->head, 408, "Request Timeout",
		       "the request line and headers did not arrive in time");
	}
	for (struct held *h = g->closing, *next; h; h = next) {
		next = h->next;
		if (h->deadline <= now)
			drop(g, h, 1);
	}
}

static void *gate_main(void *arg)
{
	struct lmd_gate *g = arg;
	struct epoll_event evs[64];
	while (!atomic_load(&g->stop)) {
		int n = epoll_wait(g->ep, evs, 64, 100);
		for (int i = 0; i < n; i++) {
			struct held *h = evs[i].data.ptr;
			if (!h)
				accept_all(g);
			else if (h->closing)
				drain(g, h);
			else
				inspect(g, h, (evs[i].events & (EPOLLRDHUP | EPOLLHUP)) != 0);
		}
		sweep(g);
	}
	return NULL;
}

struct lmd_gate *lmd_gate_start(const struct lmd_gate_config *c, char *err, size_t errlen)
{
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)c->port) };
	struct lmd_gate *g = calloc(1, sizeof(*g));
	if (!g) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	g->c = *c;
	/* the connection limits and header_timeout have no default here:
	 * lumatrixd's options table (options.c) gives them, through http.c */
	if (!g->c.max_header)
		g->c.max_header = 16 * 1024;
	g->lfd = g->ep = -1;
	pthread_mutex_init(&g->mu, NULL);
	pthread_mutex_init(&g->cmu, NULL);
	if (inet_pton(AF_INET, c->host, &sa.sin_addr) != 1) {
		lm_seterr(err, errlen, "--listen: '%s' is not an IPv4 address", c->host);
		goto fail;
	}
	g->trusted = calloc(c->ntrusted ? c->ntrusted : 1, 16);
	for (size_t i = 0; g->trusted && i < c->ntrusted; i++, g->ntrusted++)
		if (addr_key(c->trusted_proxies[i], strlen(c->trusted_proxies[i]), g->trusted[i])) {
			lm_seterr(err, errlen, "--trusted-proxy: '%s' is not an IP address",
				  c->trusted_proxies[i]);
			goto fail;
		}
	/* a ticket per descriptor the process may hold */
	struct rlimit rl;
	g->ntickets = getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY &&
			      rl.rlim_cur < (1u << 22) ? (size_t)rl.rlim_cur : (1u << 22);
	g->tickets = calloc(g->ntickets, sizeof(*g->tickets));
	if (!g->trusted || !g->tickets) {
		lm_seterr(err, errlen, "out of memory");
		goto fail;
	}
	g->buf = malloc(g->c.max_header + 1);
	g->lfd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	g->ep = epoll_create1(EPOLL_CLOEXEC);
	int one = 1;
	if (!g->buf || g->lfd < 0 || g->ep < 0 ||
	    setsockopt(g->lfd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one)) ||
	    bind(g->lfd, (struct sockaddr *)&sa, sizeof(sa)) || listen(g->lfd, 4096)) {
		lm_seterr(err, errlen, "cannot listen on %s:%d: %s", c->host, c->port,
			  strerror(errno));
		goto fail;
	}
	struct epoll_event ev = { .events = EPOLLIN, .data.ptr = NULL };
	if (epoll_ctl(g->ep, EPOLL_CTL_ADD, g->lfd, &ev) ||
	    pthread_create(&g->tid, NULL, gate_main, g)) {
		lm_seterr(err, errlen, "cannot start the accept thread");
		goto fail;
	}
	return g;
fail:
	if (g->lfd >= 0)
		close(g->lfd);
	if (g->ep >= 0)
		close(g->ep);
	free(g->buf);
	free(g->trusted);
	free(g->tickets);
	pthread_mutex_destroy(&g->mu);
	pthread_mutex_destroy(&g->cmu);
	free(g);
	return NULL;
}

void lmd_gate_stop(struct lmd_gate *g)
{
	if (!g)
		return;
	atomic_store(&g->stop, 1);
	pthread_join(g->tid, NULL);
	while (g->head)
		drop(g, g->head, 1);
	while (g->closing)
		drop(g, g->closing, 1);
	close(g->lfd);
	close(g->ep);
	free(g->buf);
	/* MHD has stopped (lmd_http_stop): every connection it started has
	 * been closed and its ticket released; what is left was never
	 * started */
	for (size_t i = 0; i < g->ntickets; i++)
		ticket_release(g, g->tickets[i]);
	for (size_t i = 0; i < IP_BUCKETS; i++)
		for (struct client *c = g->clients[i], *next; c; c = next) {
			next = c->next;
			free(c);
		}
	free(g->tickets);
	free(g->trusted);
	pthread_mutex_destroy(&g->mu);
	pthread_mutex_destroy(&g->cmu);
	free(g);
}

void lmd_gate_stats(struct lmd_gate *g, struct lmd_gate_stats *s)
{
	pthread_mutex_lock(&g->mu);
	*s = g->st;
	pthread_mutex_unlock(&g->mu);
	pthread_mutex_lock(&g->cmu);
	s->served = g->total[0];
	s->watchers = g->total[1];
	pthread_mutex_unlock(&g->cmu);
}
