/* queue.h -- where submitted jobs wait for a render thread.
 *
 * One fixed set of operations behind struct lmd_queue, so the daemon runs
 * the same over different backends: queue_local.c (in-process FIFO,
 * bounded) and queue_redis.c (the farm: a Redis stream consumer group).  The
 * queue holds a job reference from push until pop hands it over.
 *
 * Threads: every operation is thread-safe; pop blocks the calling render
 * thread until a job arrives or the queue is closed.
 */
#ifndef LMD_QUEUE_H
#define LMD_QUEUE_H

#include <jansson.h>
#include <stddef.h>

struct lmd_job;

struct lmd_queue_ops {
	const char *name;
	/* Takes a reference to j.  0, -EAGAIN when full, -ESHUTDOWN when closed. */
	int (*push)(void *impl, struct lmd_job *j);
	/* The next job (the caller owns the reference), or NULL once closed. */
	struct lmd_job *(*pop)(void *impl);
	size_t (*length)(void *impl);
	/* Wakes every pop with NULL; later pushes fail. */
	void (*close)(void *impl);
	/* After close: the jobs still waiting, one at a time (caller owns it);
	 * NULL when empty. */
	struct lmd_job *(*drain)(void *impl);
	void (*destroy)(void *impl);
	/* Optional (NULL: nothing to do): DELETE of j went through
	 * lmd_jobs_delete here; removed says the finished job was taken out
	 * of the table, else it was cancelled.  The farm backend tells the
	 * other nodes. */
	void (*deleted)(void *impl, struct lmd_job *j, int removed);
	/* Optional: a scene was uploaded here as id (the farm stores it for
	 * its workers).  0, or a negative errno (-ENOSPC: the backend is
	 * full) with refusal's words. */
	int (*uploaded)(void *impl, const char *id, const char *name, const void *glb,
			size_t len);
	/* Optional: a job id the table does not know; returns 1 if the
	 * backend added it to the table (the farm: a job another api node
	 * took, before this node's mirror heard of it). */
	int (*lookup)(void *impl, const char *id);
	/* Optional: 1 if scene id is known to the backend though not to this
	 * node (the farm: an upload another api node took). */
	int (*scene_known)(void *impl, const char *id);
	/* Optional: GET /v1/workers, the farm's workers as a JSON array (a
	 * new reference), or NULL when the backend cannot say now (Redis
	 * down).  NULL op: the daemon renders its jobs itself. */
	json_t *(*workers)(void *impl);
	/* Optional: why this thread's last push or upload failed, in words
	 * for the client (the farm: "Redis is out of memory (maxmemory
	 * ...)"); "" when it has none to say. */
	void (*refusal)(void *impl, char *buf, size_t len);
};

struct lmd_queue {
	const struct lmd_queue_ops *ops;
	void *impl;
};

/* The in-process backend holding at most max_queued jobs (at least 1:
 * lumatrixd's --max-queued).  Returns 0 and fills *q, -EINVAL for 0, or
 * -ENOMEM. */
int lmd_queue_local_init(struct lmd_queue *q, size_t max_queued);

static inline int lmd_queue_push(struct lmd_queue *q, struct lmd_job *j)
{
	return q->ops->push(q->impl, j);
}
static inline struct lmd_job *lmd_queue_pop(struct lmd_queue *q)
{
	return q->ops->pop(q->impl);
}
static inline size_t lmd_queue_length(struct lmd_queue *q)
{
	return q->ops->length(q->impl);
}
/* The backend's name ("local", "redis"), for logs and messages. */
static inline const char *lmd_queue_name(const struct lmd_queue *q)
{
	return q->ops->name;
}
static inline void lmd_queue_close(struct lmd_queue *q)
{
	q->ops->close(q->impl);
}
static inline struct lmd_job *lmd_queue_drain(struct lmd_queue *q)
{
	return q->ops->drain(q->impl);
}
static inline void lmd_queue_deleted(struct lmd_queue *q, struct lmd_job *j, int removed)
{
	if (q->ops->deleted)
		q->ops->deleted(q->impl, j, removed);
}
static inline int lmd_queue_uploaded(struct lmd_queue *q, const char *id, const char *name,
				     const void *glb, size_t len)
{
	return q->ops->uploaded ? q->ops->uploaded(q->impl, id, name, glb, len) : 0;
}
static inline void lmd_queue_refusal(struct lmd_queue *q, char *buf, size_t len)
{
	if (len)
		buf[0] = 0;
	if (q->ops->refusal)
		q->ops->refusal(q->impl, buf, len);
}
static inline int lmd_queue_lookup(struct lmd_queue *q, const char *id)
{
	return q->ops->lookup ? q->ops->lookup(q->impl, id) : 0;
}
static inline int lmd_queue_scene_known(struct lmd_queue *q, const char *id)
{
	return q->ops->scene_known ? q->ops->scene_known(q->impl, id) : 0;
}
/* 1 with *out set (a new reference; NULL: the backend cannot say now)
 * when the backend knows workers; 0 when it has none of its own. */
static inline int lmd_queue_workers(struct lmd_queue *q, json_t **out)
{
	if (!q->ops->workers)
		return 0;
	*out = q->ops->workers(q->impl);
	return 1;
}
static inline void lmd_queue_release(struct lmd_queue *q)
{
	if (q->ops)
		q->ops->destroy(q->impl);
	q->ops = NULL;
	q->impl = NULL;
}

#endif
