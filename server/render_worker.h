/* render_worker.h -- the render threads.
 *
 * Each thread creates its own GL context (lm_gl_create on that thread; it
 * never moves), then pops jobs from the queue and runs them: pins the
 * scene (scenes.h), takes the cached VPL set, reuses its own resident
 * oracle for (scene load, visibility, cube size, dmin) so the mesh is
 * uploaded to its context once, and calls lm_render with a progress
 * callback that publishes every progressive image as a new version of the
 * job and returns the job's cancel flag.  Clustering inside lm_render fans
 * out on lm_parallel_for threads, so with two or more render threads one
 * job clusters on the CPU while another renders columns on its context.
 *
 * Metrics (counters since start) are kept here and read by the HTTP
 * layer's /metrics.
 */
#ifndef LMD_RENDER_WORKER_H
#define LMD_RENDER_WORKER_H

#include <stddef.h>
#include "gl.h"

struct lmd_queue;
struct lmd_scenes;
struct lmd_workers;

struct lmd_workers_config {
	int threads;              /* render threads (0: 1) */
	enum lm_gl_api gl_api;
	const char *shader_dir;   /* NULL: built-in */
	int cpu_threads;          /* lm_render's threads (0: all cores) */
	struct lmd_queue *queue;
	struct lmd_scenes *scenes;
};

#define LMD_METRIC_STAGES 7   /* vpls gbuffer oracle rows clustering columns total */
extern const char *const lmd_metric_stage_names[LMD_METRIC_STAGES];

struct lmd_worker_metrics {
	double stage_seconds[LMD_METRIC_STAGES];
	size_t stage_count;       /* jobs whose stages were summed */
	size_t columns;           /* columns rendered */
	double column_seconds;    /* time spent in the columns stage */
	size_t busy;              /* threads running a job now */
	size_t threads, gl_ready; /* threads, and how many got a GL context */
	size_t vpl_cache_hits, vpl_cache_misses;
};

/* Starts the threads.  Returns NULL with err set on failure. */
struct lmd_workers *lmd_workers_start(const struct lmd_workers_config *c, char *err,
				      size_t errlen);
/* Joins the threads: the queue must be closed first, and running jobs
 * asked to cancel (lmd_jobs_cancel_running) for a prompt return. */
void lmd_workers_stop(struct lmd_workers *w);
void lmd_workers_metrics(struct lmd_workers *w, struct lmd_worker_metrics *m);

#endif
