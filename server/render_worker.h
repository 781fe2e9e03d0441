/* render_worker.h -- job threads and the encoder.
 *
 * Job threads (--job-threads, default one more than the render contexts)
 * pop jobs from the queue and run them: pin the scene (scenes.h), take
 * the cached VPL set, and call lm_render with a lease on the render
 * contexts (--render-threads; render_contexts.h, each with its cache of
 * resident oracles, oracle_cache.h).  A job holds a context only while it
 * renders and gives it back for clustering, which runs on the job's own
 * thread (fanning out on lm_parallel_for threads): so one job clusters on
 * the CPU while another renders on the context.
 *
 * Progressive images are published as new versions of the job from the
 * progress callback; their PNG (once anyone has asked for the job's image
 * or stream) and, for the final version, the EXR too, are encoded on the
 * encoder pool (pool.h), so neither the render nor the HTTP handlers wait
 * for it; a version replaced before its turn is skipped.
 *
 * A frames job (frame_start/frame_end named, or method tensor) runs
 * lm_render_frames (frames.h) instead, with visibility raytrace and no
 * render context (each posed frame gets its own ray oracle; the contexts'
 * resident oracles hold the scene at rest): its progressive and final
 * images go to their animation frame in the job (jobs.h,
 * lmd_job_anim_publish), which also makes each the job's latest image.
 *
 * Metrics (counters since start) are kept here and read by /metrics
 * (metrics.h).
 */
#ifndef LMD_RENDER_WORKER_H
#define LMD_RENDER_WORKER_H

#include <stddef.h>
#include "gl.h"
#include "oracle.h"

struct lmd_queue;
struct lmd_scenes;
struct lmd_workers;

struct lmd_workers_config {
	int threads;              /* render contexts (0: 1) */
	int job_threads;          /* jobs run at once (0: threads + 1) */
	int encode_threads;       /* encoder pool (0: 1) */
	enum lm_gl_api gl_api;
	const char *shader_dir;   /* NULL: built-in */
	int cpu_threads;          /* lm_render's threads (0: all cores) */
	struct lmd_queue *queue;
	struct lmd_scenes *scenes;
};

#define LMD_METRIC_STAGES 7   /* vpls gbuffer oracle rows clustering columns total */
/* Stage k's label in /metrics (k in 0..LMD_METRIC_STAGES-1), or NULL. */
const char *lmd_metric_stage_name(int k);

struct lmd_worker_metrics {
	double stage_seconds[LMD_METRIC_STAGES];
	size_t stage_count;       /* jobs whose stages were summed */
	size_t columns;           /* columns rendered */
	double column_seconds;    /* time spent in the columns stage */
	size_t busy;              /* contexts lent to a job now */
	size_t threads, gl_ready; /* contexts, and how many got GL */
	size_t job_threads, jobs_running;
	size_t leases;            /* times a context was lent */
	double device_wait_seconds; /* jobs' time waiting for a context */
	size_t encodes_pending, encodes_done;
	size_t vpl_cache_hits, vpl_cache_misses;
	size_t anim_frames;       /* animation frames finished by frames jobs */
};

/* Starts the threads.  Returns NULL with err set on failure. */
struct lmd_workers *lmd_workers_start(const struct lmd_workers_config *c, char *err,
				      size_t errlen);
/* Joins the threads: the queue must be closed first, and running jobs
 * asked to cancel (lmd_jobs_cancel_running) for a prompt return. */
void lmd_workers_stop(struct lmd_workers *w);
/* w NULL: all zero. */
void lmd_workers_metrics(struct lmd_workers *w, struct lmd_worker_metrics *m);
/* What a job's visibility "auto" becomes here (decided once at start from
 * the first context's GL renderer: lm_visibility_choose), and why
 * (*why: owned by w, valid until lmd_workers_stop). */
enum lm_visibility lmd_workers_visibility_auto(const struct lmd_workers *w, const char **why);

#endif
