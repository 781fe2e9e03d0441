/* farm_frames.h -- frames jobs on the farm (private to server/): a
 * worker's frame-range tasks and per-frame images, and the api node's
 * mirror of them.
 *
 * A frames job (frame_start/frame_end named, or method tensor: jobs.h,
 * "animation frames") of a per-frame method (every method but tensor)
 * whose range makes more than one task of frames_per_task frames (the job
 * field; unset: LMD_FARM_FRAMES_TASKS tasks) becomes tasks: the worker that takes the job's
 * entry resolves the range on the scene and, in one script that runs
 * once per job (the hash's `tasks`), sets `frames` ("FIRST COUNT"),
 * `frames_per_task`, `tasks` and the state running, and XADDs one entry
 * {id: JOB, task: K} per task; the job's entry is acknowledged.  Task K
 * renders frames FIRST + K * per .. FIRST + (K + 1) * per - 1 (the last
 * one fewer) on any worker, as a local job of that sub-range.  Frame n's
 * image does not depend on the range it is rendered in (frames.h), so
 * the farm's images are `lumatrix render --frames A:B`'s, however the
 * range is split.  A tensor job (its clustering needs every frame's
 * rows), or a range of at most frames_per_task frames, is one task: the
 * job's own entry, rendered whole, which publishes every frame the same
 * way.
 *
 * Redis (beside farm.h's keys):
 *   lm:job:JOB fields    frames ("FIRST COUNT", set before any frame's
 *                        image), frames_per_task, tasks, fv:N (frame N's
 *                        latest image version), fdone:N (1 once its final
 *                        image is stored), fstats:N (its stats), frames_done,
 *                        tp:K (task K's frames done, fractional),
 *                        tdeliveries:K, task_renders, task_worker:K,
 *                        tstats:K (task K's stats, summed at the end)
 *   lm:job:JOB:frame:N:f32  frame N's latest image (as lm:job:JOB:f32)
 *   lm:job:JOB:frame:N:exr  frame N's final EXR
 *   lm:job:JOB:tdone     set of the tasks that ended done
 * A frame's final image is stored once (a script refuses a second: a task
 * taken over from a worker presumed dead re-renders only frames still
 * missing their final image, and an api node publishes each frame's final
 * version once).  The task whose end completes the tdone set ends the
 * job: stats summed over the tasks, the range's last frame copied to the
 * job's f32 and EXR, state done, `renders` counted, in one script.  Every
 * key of the job expires with it.
 *
 * The api node (queue_redis.c) mirrors every frame: a job whose hash
 * names `frames` gets that range (lmd_job_anim_range) and each frame's
 * versions as they come (lmd_job_anim_publish, final once fdone:N), so
 * /v1/jobs/{id}/frames/{n}/image.png|.exr serve there as on a lone
 * daemon; the job's progress is over all its frames.
 *
 * Threads: everything runs on the caller's thread and connection (the
 * worker's take thread, the api node's sync thread).
 */
#ifndef LMD_FARM_FRAMES_H
#define LMD_FARM_FRAMES_H

#include <stdint.h>
#include "redis_conn.h"

struct lmd_jobspec;
struct lm_render_stats;
struct lm_scene;
struct lmd_job;

/* frames_per_task when the job names none: the range in this many tasks
 * (ceil(count / LMD_FARM_FRAMES_TASKS) frames each).  A task's own cost
 * is a stream entry, a local job and, for the particles' start fixed
 * over the whole animation (frames.c), one pose of every frame of the
 * scene (anim: 0.2 s, temple_anim: about 2.5 s on this machine), so one
 * frame a task would pay that per frame; 8 tasks keep that to a few
 * poses a frame of the range while still spreading over several workers
 * and re-rendering at most an eighth after a lost worker.  (The workers
 * are not counted: a dead worker's consumer stays in the group.) */
#define LMD_FARM_FRAMES_TASKS 8

struct lmd_farm_frames {
	char id[32];
	int task;                   /* this task, or -1: the job rendered whole */
	int tasks;
	int first, count;           /* the job's range (count 0: not known yet) */
	int t_first, t_count;       /* this task's (the job's range when whole) */
	uint64_t *sent;             /* t_count: the latest local version stored */
	int finals;                 /* final frames stored by this render */
	int ranged;                 /* `frames` is in the hash */
	double last_done;           /* a task's progress last stored (frames) */
	char last_stage[16];
	long ttl;
};

/* Whether job js on scene sc becomes frame tasks: 1 with *first, *count,
 * *per and *tasks set; 0 when it renders whole (one image, a tensor job,
 * or one task's worth of frames); -1 with err set for a range the scene
 * does not have. */
int lmd_farm_frames_plan(const struct lmd_jobspec *js, const struct lm_scene *sc, int *first,
			 int *count, int *per, int *tasks, char *err, size_t errlen);
/* Queues the tasks of job id once.  1 when queued here, 0 when another
 * delivery had (or the job ended meanwhile), -1 when Redis refused. */
int lmd_farm_frames_queue(struct lmd_redis *r, const char *id, int first, int count, int per,
			  int tasks);

/* For task `task` of job id: its frames, read from the hash.  0, or -1
 * with err set (not a job split into tasks, or no such task). */
int lmd_farm_frames_task_init(struct lmd_farm_frames *t, struct lmd_redis *r, const char *id,
			      int task, long ttl, char *err, size_t errlen);
/* For a frames job rendered whole (its range known from the local job). */
void lmd_farm_frames_whole_init(struct lmd_farm_frames *t, const char *id, long ttl);
void lmd_farm_frames_release(struct lmd_farm_frames *t);

/* The local job j's new frame versions stored (a final one once per
 * frame of the job), a task's progress folded into the job's, and the
 * change published.  Returns the number of versions stored. */
int lmd_farm_frames_push(struct lmd_farm_frames *t, struct lmd_redis *r, struct lmd_job *j);
/* Task t ended done with stats st by worker me (its event task_end
 * appended with it): 1 when other tasks are still to come, 2 when this
 * one completed the set and ended the job (done, with the event done in
 * the same step), 0 when the job had ended already; -1 when Redis
 * refused (the entry stays). */
int lmd_farm_frames_task_done(struct lmd_farm_frames *t, struct lmd_redis *r,
			      const struct lm_render_stats *st, const char *me);
/* The job of task t ends failed or cancelled (state) with error, unless
 * it has ended already; the event task_end (by worker me) in the same
 * step, whichever. */
void lmd_farm_frames_task_failed(struct lmd_farm_frames *t, struct lmd_redis *r,
				 const char *state, const char *error, const char *me);
/* Every frame key of job id gets the retention time ttl, and its task
 * set goes: the job has ended (any way).  Nothing for a one-image job. */
void lmd_farm_frames_expire(struct lmd_redis *r, const char *id, long ttl);

/* The api node: frames job j (id) mirrored over c from its hash's
 * `frames` field value fr; *fv (count entries, allocated here on first
 * use, freed by the caller) the frame versions applied so far. */
void lmd_farm_frames_mirror(struct lmd_redis *c, const char *id, struct lmd_job *j,
			    const char *fr, unsigned long long **fv);

#endif
