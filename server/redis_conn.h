/* redis_conn.h -- one blocking hiredis connection to the farm's Redis,
 * with its URL, reconnection and backoff.
 *
 * URL: redis://[user:password@]host:port[/db], or a unix socket path
 * (anything starting with '/').  A connection belongs to one thread at a
 * time (callers that share one hold their own mutex).  When a command
 * fails on I/O (Redis restarted, network gone) the connection is dropped
 * and made again: lmd_redis_cmd retries, sleeping 50 ms doubling up to 2 s
 * between attempts (never spinning), until it gets a reply or the stop
 * flag it was given is set; lmd_redis_cmd_once tries one reconnect at
 * most, for callers that must not wait (HTTP handlers).  Every reply is
 * the caller's, freed with freeReplyObject.  The process-wide counters
 * (reconnects, error replies, and whether the last attempt anywhere
 * reached Redis) feed /healthz and /metrics.
 *
 * LOADING (Redis reading its AOF after a restart) and BUSY (a long
 * script) count as unreachable, not as replies.
 *
 * Error replies: every one is counted and logged (at most one line a
 * second, the rest counted in the next line), BUSYGROUP excepted (the
 * answer to creating a group that exists), and the connection keeps the
 * first since lmd_redis_clear (refused[]), so a caller that made many
 * writes asks once whether Redis refused any.  An OOM error (a write
 * refused at maxmemory under noeviction) is marked as such:
 * lmd_redis_why words it "Redis is out of memory (maxmemory ...)".
 */
#ifndef LMD_REDIS_CONN_H
#define LMD_REDIS_CONN_H

#include <hiredis/hiredis.h>
#include <stdatomic.h>
#include <stddef.h>

struct lmd_redis_url {
	char host[256];     /* or the socket path when unix */
	int port, db, unix_socket;
	char user[128], password[256];
};

/* Parses url.  0, or -EINVAL with err set. */
int lmd_redis_url_parse(const char *url, struct lmd_redis_url *out, char *err, size_t errlen);

struct lmd_redis {
	struct lmd_redis_url url;
	redisContext *c;           /* NULL while disconnected */
	const atomic_int *stop;    /* lmd_redis_cmd gives up once *stop (may be NULL) */
	int lost;                  /* the last connection failed: the next one is a reconnection */
	int timeout_ms;            /* a command's (and connect's) limit: 0: 15 s; < 0: none
				    * (a subscriber, whose reads wait for messages) */
	char refused[256];         /* "COMMAND: error" of the first error reply since lmd_redis_clear */
	int refused_oom;           /* that error was OOM */
};

/* Process-wide: reconnections made, and 1 while the last connection
 * attempt or command anywhere reached Redis. */
extern atomic_long lmd_redis_reconnects;
extern atomic_int lmd_redis_up;
/* Process-wide: error replies, and those that were OOM. */
extern atomic_long lmd_redis_errors, lmd_redis_oom_errors;

void lmd_redis_init(struct lmd_redis *r, const struct lmd_redis_url *url, const atomic_int *stop);
/* Connects (AUTH, SELECT, then a PING, so that a server wanting a
 * password says NOAUTH here) if not connected.  0, or -EIO with err set
 * to Redis's own words (WRONGPASS..., NOAUTH..., Connection refused).
 * Every failure and recovery goes to the process-wide state below. */
int lmd_redis_connect(struct lmd_redis *r, char *err, size_t errlen);
void lmd_redis_close(struct lmd_redis *r);
/* A reply (caller frees), retrying with backoff across reconnections
 * until one comes or *stop; NULL only when stopping.  An error reply
 * (REDIS_REPLY_ERROR) is a reply. */
redisReply *lmd_redis_cmdv(struct lmd_redis *r, int argc, const char **argv, const size_t *lens);
redisReply *lmd_redis_cmd(struct lmd_redis *r, const char *fmt, ...);
/* One attempt (reconnecting first if needed); NULL on failure. */
redisReply *lmd_redis_cmd_once(struct lmd_redis *r, const char *fmt, ...);
redisReply *lmd_redis_cmdv_once(struct lmd_redis *r, int argc, const char **argv,
				const size_t *lens);
/* Forgets r's refused error. */
void lmd_redis_clear(struct lmd_redis *r);
/* 1 if rep is an error reply, or no reply at all. */
int lmd_redis_failed(const redisReply *rep);
/* 1 if rep is an OOM error reply. */
int lmd_redis_is_oom(const redisReply *rep);
/* r's refused error in words, for a job's error and the log: "Redis is
 * out of memory (maxmemory 2.00M, used 2.10M, policy noeviction): ..."
 * (asked of Redis with INFO memory, one attempt) or "Redis refused a
 * write (CMD: error)".  0 when nothing was refused (buf ""), else 1. */
int lmd_redis_why(struct lmd_redis *r, char *buf, size_t len);
/* The OOM wording for a refusal on r just now (as lmd_redis_why). */
void lmd_redis_oom_words(struct lmd_redis *r, char *buf, size_t len);
/* Waits for the next reply on a subscribed connection; NULL on I/O error
 * (the connection is then closed: subscribe again). */
redisReply *lmd_redis_read(struct lmd_redis *r);
/* The process-wide state: 1 up, 0 down; the cause of the last failure
 * ("" while up) into why.  Each change of state (or of the cause, while
 * down) is logged once: "redis down" with its cause, "redis up". */
int lmd_redis_state(char *why, size_t whylen);
/* The backoff sleep before attempt n (0-based): 50 ms doubling, at most 2 s. */
void lmd_redis_backoff(int attempt);

#endif
