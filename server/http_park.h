/* http_park.h -- requests waiting on a job without holding an HTTP thread.
 *
 * libmicrohttpd runs a small pool of threads, each serving many
 * connections, so a handler must not block: a long-poll (?after=V), the
 * multipart stream and the SSE feed suspend their connection here
 * (MHD_suspend_connection) until the job changes, a deadline passes or
 * the HTTP layer stops; then the park thread resumes it and MHD calls the
 * handler (or the content reader) again, which looks afresh and answers,
 * sends, or parks once more.
 *
 * Threads: lmd_park_add is called from MHD's threads (in an access
 * handler or a content reader, the only places MHD allows a suspend);
 * lmd_park_kick from any thread (the job table calls it on every change,
 * see lmd_jobs_set_notify); one park thread resumes.  A connection is
 * resumed exactly once per add.
 */
#ifndef LMD_HTTP_PARK_H
#define LMD_HTTP_PARK_H

#include <stddef.h>
#include <stdint.h>

struct MHD_Connection;
struct lmd_job;
struct lmd_park;

/* NULL with err set when the thread cannot start. */
struct lmd_park *lmd_park_start(char *err, size_t errlen);
/* Suspends conn until j's change counter differs from seq (read it with
 * lmd_job_seq before looking at the job, so no change is missed), the
 * monotonic time deadline passes, or lmd_park_close.  After close it
 * resumes at once.  Holds a reference to j meanwhile. */
void lmd_park_add(struct lmd_park *p, struct MHD_Connection *conn, struct lmd_job *j,
		  uint64_t seq, double deadline);
/* Something changed: the park thread looks at every waiter. */
void lmd_park_kick(void *p);
/* Resumes every waiter now (they look again: the daemon is draining). */
void lmd_park_flush(struct lmd_park *p);
/* Resumes every waiter now and every later one at once. */
void lmd_park_close(struct lmd_park *p);
/* Connections suspended now. */
size_t lmd_park_count(struct lmd_park *p);
/* Closes, joins and frees. */
void lmd_park_stop(struct lmd_park *p);

#endif
