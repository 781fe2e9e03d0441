/* redis_conn.c -- see redis_conn.h. */
#include "redis_conn.h"
#include "log.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <pthread.h>

atomic_long lmd_redis_reconnects;
atomic_int lmd_redis_up = 1;
atomic_long lmd_redis_errors, lmd_redis_oom_errors;
static atomic_long logged_at_ms, unlogged;

static pthread_mutex_t state_mu = PTHREAD_MUTEX_INITIALIZER;
static char state_why[512];        /* under state_mu: the last failure's cause */
static atomic_int state_logged = -1;    /* under state_mu: the state last logged (-1: none) */

/* Records a success (why NULL) or a failure and its cause; logs changes. */
static void set_state(const struct lmd_redis_url *u, const char *why)
{
	int up = why == NULL;
	if (up && atomic_load(&lmd_redis_up) && state_logged != 0)
		return; /* the usual case: no lock */
	pthread_mutex_lock(&state_mu);
	atomic_store(&lmd_redis_up, up);
	if (up && state_logged == 0) {
		lmd_log(LMD_LOG_INFO, "redis up", "redis=%s:%d after=\"%s\"", u->host, u->port,
			state_why);
		state_why[0] = 0;
		state_logged = 1;
	} else if (!up && (state_logged != 0 || strcmp(why, state_why))) {
		snprintf(state_why, sizeof(state_why), "%s", why);
		lmd_log(LMD_LOG_WARN, "redis down", "redis=%s:%d cause=\"%s\"", u->host, u->port,
			state_why);
		state_logged = 0;
	}
	pthread_mutex_unlock(&state_mu);
}

int lmd_redis_state(char *why, size_t whylen)
{
	pthread_mutex_lock(&state_mu);
	int up = atomic_load(&lmd_redis_up);
	snprintf(why, whylen, "%s", up ? "" : state_why);
	pthread_mutex_unlock(&state_mu);
	return up;
}

static struct timeval timeout_of(const struct lmd_redis *r, long cap_ms)
{
	long ms = r->timeout_ms > 0 ? r->timeout_ms : 15000;
	if (cap_ms && ms > cap_ms)
		ms = cap_ms;
	return (struct timeval){ ms / 1000, (ms % 1000) * 1000 };
}

int lmd_redis_url_parse(const char *url, struct lmd_redis_url *out, char *err, size_t errlen)
{
	memset(out, 0, sizeof(*out));
	out->port = 6379;
	if (url[0] == '/') {
		if (strlen(url) >= sizeof(out->host))
			goto bad;
		out->unix_socket = 1;
		snprintf(out->host, sizeof(out->host), "%s", url);
		return 0;
	}
	if (strncmp(url, "redis://", 8))
		goto bad;
	const char *p = url + 8, *at = strrchr(p, '@');
	if (at) {
		const char *colon = memchr(p, ':', (size_t)(at - p));
		if (!colon) { /* redis://password@host */
			if ((size_t)(at - p) >= sizeof(out->password))
				goto bad;
			memcpy(out->password, p, (size_t)(at - p));
		} else {
			if ((size_t)(colon - p) >= sizeof(out->user) ||
			    (size_t)(at - colon - 1) >= sizeof(out->password))
				goto bad;
			memcpy(out->user, p, (size_t)(colon - p));
			memcpy(out->password, colon + 1, (size_t)(at - colon - 1));
		}
		p = at + 1;
	}
	const char *slash = strchr(p, '/'), *end = slash ? slash : p + strlen(p);
	const char *colon = memchr(p, ':', (size_t)(end - p));
	const char *hend = colon ? colon : end;
	if (hend == p || (size_t)(hend - p) >= sizeof(out->host))
		goto bad;
	memcpy(out->host, p, (size_t)(hend - p));
	if (colon) {
		char *e;
		long port = strtol(colon + 1, &e, 10);
		if (e != end || port < 1 || port > 65535)
			goto bad;
		out->port = (int)port;
	}
	if (slash && slash[1]) {
		char *e;
		long db = strtol(slash + 1, &e, 10);
		if (*e || db < 0 || db > 1000000)
			goto bad;
		out->db = (int)db;
	}
	return 0;
bad:
	snprintf(err, errlen,
		 "expected redis://[user:password@]host:port[/db] or a socket path, got '%s'", url);
	return -EINVAL;
}

void lmd_redis_init(struct lmd_redis *r, const struct lmd_redis_url *url, const atomic_int *stop)
{
	memset(r, 0, sizeof(*r));
	r->url = *url;
	r->stop = stop;
}

void lmd_redis_close(struct lmd_redis *r)
{
	if (r->c)
		redisFree(r->c);
	r->c = NULL;
}

int lmd_redis_connect(struct lmd_redis *r, char *err, size_t errlen)
{
	if (r->c)
		return 0;
	struct timeval tv = timeout_of(r, 2000);
	redisContext *c = r->url.unix_socket ? redisConnectUnixWithTimeout(r->url.host, tv)
					     : redisConnectWithTimeout(r->url.host, r->url.port, tv);
	if (!c || c->err) {
		snprintf(err, errlen, "cannot reach redis at %s:%d: %s", r->url.host, r->url.port,
			 c ? c->errstr : "out of memory");
		goto fail;
	}
	/* a hung server costs a command its timeout, never a thread forever */
	redisSetTimeout(c, timeout_of(r, 0));
	redisReply *rep = NULL;
	if (r->url.password[0]) {
		rep = r->url.user[0] ? redisCommand(c, "AUTH %s %s", r->url.user, r->url.password)
				     : redisCommand(c, "AUTH %s", r->url.password);
		if (!rep || rep->type == REDIS_REPLY_ERROR) {
			snprintf(err, errlen, "redis AUTH as %s: %s", r->url.user[0] ? r->url.user
										: "default",
				 rep ? rep->str : c->errstr);
			goto fail_reply;
		}
		freeReplyObject(rep);
	}
	if (r->url.db) {
		rep = redisCommand(c, "SELECT %d", r->url.db);
		if (!rep || rep->type == REDIS_REPLY_ERROR) {
			snprintf(err, errlen, "redis SELECT: %s", rep ? rep->str : c->errstr);
			goto fail_reply;
		}
		freeReplyObject(rep);
	}
	/* NOAUTH here, not on the first real command; a PING the ACL refuses
	 * (NOPERM: the committed one gives the farm's user no PING) says the
	 * sign-in worked */
	rep = redisCommand(c, "PING");
	if (!rep || (rep->type == REDIS_REPLY_ERROR && strncmp(rep->str, "NOPERM", 6))) {
		snprintf(err, errlen, "redis PING: %s%s", rep ? rep->str : c->errstr,
			 rep && !strncmp(rep->str, "NOAUTH", 6)
				 ? " (give the farm's user and password: redis://USER:@host:port "
				   "with --redis-password-file)"
				 : "");
		goto fail_reply;
	}
	freeReplyObject(rep);
	if (r->timeout_ms < 0)
		redisSetTimeout(c, (struct timeval){ 0, 0 });
	r->c = c;
	set_state(&r->url, NULL);
	return 0;
fail_reply:
	if (rep)
		freeReplyObject(rep);
fail:
	if (c)
		redisFree(c);
	set_state(&r->url, err);
	return -EIO;
}

void lmd_redis_backoff(int attempt)
{
	long ms = 50L << (attempt < 6 ? attempt : 6);
	if (ms > 2000)
		ms = 2000;
	struct timespec ts = { ms / 1000, (ms % 1000) * 1000000L };
	nanosleep(&ts, NULL);
}

int lmd_redis_failed(const redisReply *rep)
{
	return !rep || rep->type == REDIS_REPLY_ERROR;
}

int lmd_redis_is_oom(const redisReply *rep)
{
	return rep && rep->type == REDIS_REPLY_ERROR && !strncmp(rep->str, "OOM", 3);
}

void lmd_redis_clear(struct lmd_redis *r)
{
	r->refused[0] = 0;
	r->refused_oom = 0;
}

/* An error reply to the command named cmd (its first word). */
static void noted(struct lmd_redis *r, const char *cmd, size_t cmdlen, const redisReply *rep)
{
	if (!strncmp(rep->str, "BUSYGROUP", 9))
		return;
	if (cmdlen > 40)
		cmdlen = 40;
	atomic_fetch_add(&lmd_redis_errors, 1);
	int oom = lmd_redis_is_oom(rep);
	if (oom)
		atomic_fetch_add(&lmd_redis_oom_errors, 1);
	if (!r->refused[0]) {
		snprintf(r->refused, sizeof(r->refused), "%.*s: %.200s", (int)cmdlen, cmd, rep->str);
		r->refused_oom = oom;
	}
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	long ms = ts.tv_sec * 1000L + ts.tv_nsec / 1000000, last = atomic_load(&logged_at_ms);
	if (ms - last < 1000 || !atomic_compare_exchange_strong(&logged_at_ms, &last, ms)) {
		atomic_fetch_add(&unlogged, 1);
		return;
	}
	lmd_log(LMD_LOG_WARN, "redis refused a command", "command=%.*s error=\"%.200s\" "
		"errors_not_logged=%ld", (int)cmdlen, cmd, rep->str, atomic_exchange(&unlogged, 0));
}

void lmd_redis_oom_words(struct lmd_redis *r, char *buf, size_t len)
{
	char max[32] = "?", used[32] = "?", pol[32] = "?";
	redisReply *i = lmd_redis_cmd_once(r, "INFO memory");
	if (i && i->type == REDIS_REPLY_STRING) {
		const char *p;
		if ((p = strstr(i->str, "\nmaxmemory_human:")))
			sscanf(p + 17, "%31[^\r\n]", max);
		if ((p = strstr(i->str, "\nused_memory_human:")))
			sscanf(p + 19, "%31[^\r\n]", used);
		if ((p = strstr(i->str, "\nmaxmemory_policy:")))
			sscanf(p + 18, "%31[^\r\n]", pol);
	}
	if (i)
		freeReplyObject(i);
	snprintf(buf, len, "Redis is out of memory (maxmemory %s, used %s, policy %s): it refuses "
		 "writes until finished jobs expire (--retention) or are deleted, or maxmemory "
		 "grows", max, used, pol);
}

int lmd_redis_why(struct lmd_redis *r, char *buf, size_t len)
{
	if (!r->refused[0]) {
		if (len)
			buf[0] = 0;
		return 0;
	}
	if (r->refused_oom) {
		char saved[sizeof(r->refused)];
		memcpy(saved, r->refused, sizeof(saved));
		lmd_redis_oom_words(r, buf, len); /* its INFO must not count as the refusal */
		memcpy(r->refused, saved, sizeof(saved));
		r->refused_oom = 1;
	} else {
		snprintf(buf, len, "Redis refused a write (%s)", r->refused);
	}
	return 1;
}

/* One attempt: connect if needed, send, read.  NULL on I/O failure (the
 * connection is then closed). */
static redisReply *attempt(struct lmd_redis *r, const char *fmt, va_list ap, int argc,
			   const char **argv, const size_t *lens)
{
	char err[700];
	int was_down = !r->c;
	if (lmd_redis_connect(r, err, sizeof(err)))
		return NULL;
	if (was_down && r->lost)
		atomic_fetch_add(&lmd_redis_reconnects, 1);
	r->lost = 0;
	redisReply *rep = fmt ? redisvCommand(r->c, fmt, ap)
			      : redisCommandArgv(r->c, argc, argv, lens);
	if (rep && rep->type == REDIS_REPLY_ERROR &&
	    (!strncmp(rep->str, "NOAUTH", 6) || !strncmp(rep->str, "WRONGPASS", 9))) {
		/* signed out under us (an ACL reload, a restart with another
		 * password): down, and sign in again */
		snprintf(err, sizeof(err), "%s", rep->str);
		freeReplyObject(rep);
		rep = NULL;
	} else if (rep && rep->type == REDIS_REPLY_ERROR &&
		   (!strncmp(rep->str, "LOADING", 7) || !strncmp(rep->str, "BUSY ", 5))) {
		/* Redis restarting (reading its AOF) or busy in a script: not a
		 * refusal, as if unreachable (the caller retries or answers 503) */
		snprintf(err, sizeof(err), "redis at %s:%d: %.600s", r->url.host, r->url.port,
			 rep->str);
		freeReplyObject(rep);
		rep = NULL;
	} else if (!rep) {
		snprintf(err, sizeof(err), "redis at %s:%d: %s", r->url.host, r->url.port,
			 r->c->err == REDIS_ERR_IO && (errno == EAGAIN || errno == EWOULDBLOCK)
				 ? "no reply within the command timeout (server hung?)"
				 : r->c->errstr[0] ? r->c->errstr : "connection lost");
	}
	if (!rep) {
		set_state(&r->url, err);
		lmd_redis_close(r);
		r->lost = 1;
	} else {
		set_state(&r->url, NULL);
		if (rep->type == REDIS_REPLY_ERROR) {
			const char *cmd = fmt ? fmt : argv[0];
			noted(r, cmd, fmt ? strcspn(fmt, " ") : lens[0], rep);
		}
	}
	return rep;
}

static redisReply *retrying(struct lmd_redis *r, const char *fmt, va_list ap, int argc,
			    const char **argv, const size_t *lens)
{
	for (int n = 0;; n++) {
		va_list aq;
		if (fmt)
			va_copy(aq, ap);
		redisReply *rep = attempt(r, fmt, aq, argc, argv, lens);
		if (fmt)
			va_end(aq);
		if (rep)
			return rep;
		if (r->stop && atomic_load(r->stop))
			return NULL;
		/* the backoff in 50 ms slices, so that a stop is seen at once */
		long ms = 50L << (n < 6 ? n : 6);
		for (long slept = 0; slept < (ms > 2000 ? 2000 : ms); slept += 50) {
			if (r->stop && atomic_load(r->stop))
				return NULL;
			lmd_redis_backoff(0);
		}
		if (r->stop && atomic_load(r->stop))
			return NULL;
	}
}

redisReply *lmd_redis_cmd(struct lmd_redis *r, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	redisReply *rep = retrying(r, fmt, ap, 0, NULL, NULL);
	va_end(ap);
	return rep;
}

redisReply *lmd_redis_cmdv(struct lmd_redis *r, int argc, const char **argv, const size_t *lens)
{
	va_list ap;
	memset(&ap, 0, sizeof(ap));
	return retrying(r, NULL, ap, argc, argv, lens);
}

redisReply *lmd_redis_cmd_once(struct lmd_redis *r, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	redisReply *rep = attempt(r, fmt, ap, 0, NULL, NULL);
	va_end(ap);
	if (!rep) { /* a connection dropped since the last command: one more try */
		va_start(ap, fmt);
		rep = attempt(r, fmt, ap, 0, NULL, NULL);
		va_end(ap);
	}
	return rep;
}

redisReply *lmd_redis_cmdv_once(struct lmd_redis *r, int argc, const char **argv,
				const size_t *lens)
{
	va_list ap;
	memset(&ap, 0, sizeof(ap));
	return attempt(r, NULL, ap, argc, argv, lens);
}

redisReply *lmd_redis_read(struct lmd_redis *r)
{
	void *rep = NULL;
	if (!r->c || redisGetReply(r->c, &rep) != REDIS_OK) {
		char err[700];
		snprintf(err, sizeof(err), "redis at %s:%d: %s", r->url.host, r->url.port,
			 r->c && r->c->errstr[0] ? r->c->errstr : "connection lost");
		set_state(&r->url, err);
		lmd_redis_close(r);
		r->lost = 1;
		return NULL;
	}
	return rep;
}
