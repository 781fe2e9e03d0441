/* pool.h -- a fixed set of CPU worker threads running queued tasks in
 * submission order: the daemon encodes progressive images on it, off both
 * the render path and the HTTP handlers.
 *
 * Threads: submit is thread-safe and never blocks on a task; stop runs
 * what is still queued, then joins.
 */
#ifndef LMD_POOL_H
#define LMD_POOL_H

#include <stddef.h>

struct lmd_pool;
typedef void (*lmd_task_fn)(void *arg);

/* threads < 1 means 1.  NULL with err set on failure. */
struct lmd_pool *lmd_pool_start(int threads, char *err, size_t errlen);
/* Queues fn(arg).  0, -ENOMEM or -ESHUTDOWN (after stop began); on error
 * the caller still owns arg. */
int lmd_pool_submit(struct lmd_pool *p, lmd_task_fn fn, void *arg);
/* Tasks queued or running now. */
size_t lmd_pool_pending(struct lmd_pool *p);
/* Tasks finished since start. */
size_t lmd_pool_done(struct lmd_pool *p);
void lmd_pool_stop(struct lmd_pool *p);

#endif
