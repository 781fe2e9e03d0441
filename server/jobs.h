/* jobs.h -- the job table: jobs, their states, progress and versions of
 * the progressive image.
 *
 * A job is reference-counted: the table holds one reference, and anyone
 * who finds it (the queue, a render thread, an HTTP handler) holds another
 * until lmd_job_put.  Everything mutable in a job is guarded by its own
 * mutex; its condition variable is broadcast on every change (state,
 * stage, progress, a new image version), which is what long-polls, the
 * multipart stream and the SSE feed wait on.  lmd_jobs_reap drops finished
 * jobs older than the retention time from the table.
 *
 * States: queued -> running -> done | failed | cancelled, or queued ->
 * cancelled.  A cancel of a running job sets job->cancel, which the render
 * thread's progress callback returns to lm_render.
 */
#ifndef LMD_JOBS_H
#define LMD_JOBS_H

#include <jansson.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include "job_parse.h"
#include "render.h"

enum lmd_job_state {
	LMD_QUEUED = 0, LMD_RUNNING, LMD_DONE, LMD_FAILED, LMD_CANCELLED, LMD_NSTATES
};
const char *lmd_job_state_name(enum lmd_job_state s);

/* One version of a job's image (an image version, not an animation
 * frame: those are struct lmd_anim_slot below, each with its own chain of
 * these): immutable pixels; PNG and EXR encodings made on first request
 * and cached.  Refcounted; lmd_frame_put frees. */
struct lmd_frame {
	atomic_int refs;
	uint64_t version;
	int final;
	float exposure;
	struct lm_image *img;
	pthread_mutex_t mu;
	void *png, *exr;
	size_t png_len, exr_len;
};
/* The encoding (owned by the frame, valid while a reference is held), or
 * NULL with err set. */
const void *lmd_frame_png(struct lmd_frame *f, size_t *len, char *err, size_t errlen);
const void *lmd_frame_exr(struct lmd_frame *f, size_t *len, char *err, size_t errlen);
/* The frame's PNG at exposure e stops when has_e (a new encoding, which
 * the caller frees: *owned set), else (or when e is the frame's own) its
 * cached one (*owned 0).  NULL with err set. */
const void *lmd_frame_png_at(struct lmd_frame *f, int has_e, float e, size_t *len, int *owned,
			     char *err, size_t errlen);
void lmd_frame_put(struct lmd_frame *f);
/* Bytes the frame holds: its float pixels and the encodings made so far. */
size_t lmd_frame_bytes(struct lmd_frame *f);

/* One animation frame of a frames job (a frame range or method tensor,
 * frames.h): the state of that frame and its own chain of image versions,
 * numbered from 1 per animation frame.  Held in the job, under its mu. */
enum lmd_anim_state { LMD_ANIM_PENDING = 0, LMD_ANIM_RENDERING, LMD_ANIM_DONE };
const char *lmd_anim_state_name(enum lmd_anim_state s);
struct lmd_anim_slot {
	enum lmd_anim_state state;
	struct lmd_frame *image;    /* latest image version, or NULL */
	uint64_t dropped;           /* version the result budget dropped, or 0 */
	double estimated_error;     /* if has_estimate */
	int has_estimate;
	struct lm_render_stats stats; /* the final version's, if has_stats */
	int has_stats;
};

#define LMD_NSTAGES 9 /* load vpls gbuffer oracle_setup preview rows clustering columns encode */
#define LMD_TIMELINE 96

struct lmd_job {
	atomic_int refs;
	atomic_int cancel;
	atomic_int watched;         /* someone asked for its image or stream */
	char id[32];
	struct lmd_jobspec spec;
	double created;             /* wall clock, seconds since the epoch */
	/* under mu: */
	pthread_mutex_t mu;
	pthread_cond_t cv;
	enum lmd_job_state state;
	char stage[16];
	double progress;
	double estimated_error;     /* the last progress report's (render.h), if has_estimate */
	int has_estimate;
	double t_start, t_end;      /* monotonic; 0 until it happens */
	double t_stage_start;
	double stage_seconds[LMD_NSTAGES];
	double first_image;         /* seconds from submission to version 1, 0 until then */
	double t_submit;            /* monotonic */
	char error[512];
	struct lm_render_stats stats;
	int has_stats;
	struct lmd_frame *frame;    /* latest version, or NULL */
	uint64_t dropped;           /* version whose image the result budget dropped, or 0 */
	/* progress over time for plots: (seconds since submission, progress,
	 * image version), at least timeline_gap apart; when full, every
	 * other point goes and the gap doubles */
	struct { float t, progress; uint32_t version; } timeline[LMD_TIMELINE];
	int ntimeline;
	double timeline_gap;
	/* animation frames (lmd_job_anim_*): anim_count 0 for a one-image job */
	int anim_first, anim_count; /* the scene's frame numbers anim_first .. + count - 1 */
	int anim_current;           /* the frame last reported or published, or -1 */
	int anim_done;              /* frames whose final version is in */
	struct lmd_anim_slot *anim; /* anim_count slots, frame anim_first + k at k */
	/* who and where (lmd_job_set_owner, lmd_job_farm_update): */
	char owner[64];             /* the submitting token's name; "" without tokens */
	char worker[128];           /* who renders it: "local", or a farm worker's name */
	long deliveries;            /* times it was handed to a render (a farm: to a worker) */
	char note[256];             /* a parameter it could not honour, or "" */
	char lost[128];             /* a farm job: the lost worker it waits to be taken
				     * from, or "" */
	int resolved;               /* lmd_job_resolve ran (the spec holds what runs) */
	/* the event log: lines "T\tEVENT\tDETAIL\n" (T: wall clock), appended
	 * by lmd_job_event, or a farm job's copied from Redis (events_remote:
	 * local appends are ignored from then on) */
	char *events;
	size_t events_len;
	int events_remote;
	uint64_t seq;               /* bumped on every change */
	struct lmd_job *next;       /* table list, under the table's lock */
	struct lmd_jobs *table;     /* told of every change (lmd_jobs_set_notify) */
};

struct lmd_jobs;

/* retention: seconds a finished job stays listed. */
struct lmd_jobs *lmd_jobs_create(double retention);
/* Drops the table's references. */
void lmd_jobs_destroy(struct lmd_jobs *t);
/* fn(ud) is called after every change of any job (state, stage, progress,
 * image, cancel), from the thread that made it, with no job lock held;
 * it must be quick.  NULL: none.  Returns after any call in progress. */
void lmd_jobs_set_notify(struct lmd_jobs *t, void (*fn)(void *), void *ud);
/* The result budget: bytes of images (pixels and encodings) the table's
 * jobs may hold.  When finished jobs' images exceed it, the oldest
 * finished jobs' images are dropped (their documents stay, with a note);
 * a running job's latest image always stays.  0: unlimited. */
void lmd_jobs_set_result_budget(struct lmd_jobs *t, size_t bytes);
size_t lmd_jobs_result_budget(struct lmd_jobs *t);
/* Drops images as above; returns the bytes the table's images hold after. */
size_t lmd_jobs_enforce_budget(struct lmd_jobs *t);
/* DELETE: a finished job is taken out of the table (its images are freed
 * with the last reference) and 1 returned; otherwise it is cancelled
 * (lmd_job_cancel) and 0 returned. */
int lmd_jobs_delete(struct lmd_jobs *t, struct lmd_job *j);
/* Bytes a job with these parameters needs while it runs, roughly (its
 * gather points, oracle buffers, accumulators, images and encodings, and
 * the reduced matrix of the row-based methods). */
double lmd_job_estimate(const struct lm_render_params *p);
/* The random part of this run's ids ("j-PREFIX-N"), 10 hex digits. */
const char *lmd_jobs_id_prefix(struct lmd_jobs *t);

/* A new queued job with a reference for the caller (and one for the
 * table); NULL when out of memory. */
struct lmd_job *lmd_jobs_add(struct lmd_jobs *t, const struct lmd_jobspec *spec);
/* The same with a given id (the farm: a job another node created), at
 * most 31 bytes. */
struct lmd_job *lmd_jobs_add_as(struct lmd_jobs *t, const struct lmd_jobspec *spec,
				const char *id);
/* Takes j out of the table (a submission the queue refused). */
void lmd_jobs_remove(struct lmd_jobs *t, struct lmd_job *j);
/* A new reference to the job, or NULL. */
struct lmd_job *lmd_jobs_get(struct lmd_jobs *t, const char *id);
void lmd_job_get(struct lmd_job *j);
void lmd_job_put(struct lmd_job *j);
/* [{job}, ...] newest first; a new reference. */
json_t *lmd_jobs_list(struct lmd_jobs *t);
/* Removes finished jobs older than the retention time; returns how many. */
int lmd_jobs_reap(struct lmd_jobs *t);
/* counts[state] over the table. */
void lmd_jobs_counts(struct lmd_jobs *t, size_t counts[LMD_NSTATES]);
/* Asks every running job to stop and wakes every waiter (shutdown). */
void lmd_jobs_cancel_running(struct lmd_jobs *t);
/* Asks every job running for more than max_seconds to stop (each logged
 * once, naming --max-job-seconds); how many. */
int lmd_jobs_cancel_overdue(struct lmd_jobs *t, double max_seconds);

/* The job as JSON (id, state, stage, progress, seconds, error, exposure,
 * timeline [[t, progress, version], ...], ...). */
json_t *lmd_job_json(struct lmd_job *j);
/* Transitions; each broadcasts.  lmd_job_finish takes the stats (may be
 * NULL) and, for done, the final image (ownership passes to the job). */
/* lmd_job_start returns the job's start (monotonic seconds). */
double lmd_job_start(struct lmd_job *j);
/* At the job's start, what it will run with, which GET /v1/jobs/{id}
 * shows from then on: the resolved parameters, why visibility is what it
 * is (NULL: unchanged), whether the scene got the default light, and the
 * scene's exposure where the job named none. */
void lmd_job_resolve(struct lmd_job *j, const struct lm_render_params *p, const char *why,
		     int default_light, float scene_exposure);
/* A copy of the job's spec, read under its lock; returns 1 once
 * lmd_job_resolve ran (the copy holds what it runs with), else 0. */
int lmd_job_spec_copy(struct lmd_job *j, struct lmd_jobspec *out);
/* The submitting token's name (NULL or "": none). */
void lmd_job_set_owner(struct lmd_job *j, const char *owner);
/* Appends an event (kind: queued, started, taken, lost, taken_over,
 * split, part_done, requeued, done, failed, cancelled, note...) with a
 * printf detail (may be NULL) to the job's log, at the wall clock now;
 * ignored for a farm job whose log comes from Redis.  The log holds at
 * most LMD_EVENTS_MAX bytes; past that only the job's end is added. */
#define LMD_EVENTS_MAX 16384
void lmd_job_event(struct lmd_job *j, const char *kind, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
/* A farm job's fields as Redis holds them (each may be NULL: unchanged):
 * worker, deliveries (< 0: unchanged), owner, the event log's text
 * (replacing the local one), a note, the lost worker it waits to be
 * taken from ("" once taken over), and the submission time (> 0). */
void lmd_job_farm_update(struct lmd_job *j, const char *worker, long deliveries,
			 const char *owner, const char *events, const char *note,
			 const char *lost, double created);
/* A note on the job (a parameter it could not honour), shown as
 * "params_note" and logged as an event. */
void lmd_job_set_note(struct lmd_job *j, const char *note);
/* The glTF extensions the job's scene uses and the renderer ignores
 * (lm_scene.ignored_extensions), listed in its document from then on as
 * "ignored_extensions". */
void lmd_job_ignored_extensions(struct lmd_job *j, const char *list);
/* The scene's exposure, for a job that named none and whose scene this
 * process never loads (a farm api node learns it from the worker that
 * resolved it): the frames published from then on use it.  A job that
 * named an exposure keeps its own. */
void lmd_job_exposure(struct lmd_job *j, float exposure);
void lmd_job_stage(struct lmd_job *j, const char *stage, double progress);
/* The render's estimated error (render.h's lm_progress.estimated_error;
 * < 0: none yet), shown as the document's estimated_error from the next
 * change on. */
void lmd_job_error_estimate(struct lmd_job *j, double estimated_error);
void lmd_job_publish(struct lmd_job *j, const struct lm_image *img, int final);
void lmd_job_finish(struct lmd_job *j, enum lmd_job_state s, const char *error,
		    const struct lm_render_stats *st);
/* Cancels: a queued job becomes cancelled at once, a running one is asked
 * to stop.  Returns 1 if the job was still queued or running. */
int lmd_job_cancel(struct lmd_job *j);
/* The latest frame (a new reference) or NULL. */
struct lmd_frame *lmd_job_frame(struct lmd_job *j);
/* Waits until the job's latest version is newer than after, the job has
 * finished, or timeout seconds pass.  Returns the latest frame (a new
 * reference) or NULL if there is none. */
struct lmd_frame *lmd_job_wait_frame(struct lmd_job *j, uint64_t after, double timeout);
/* j->seq now. */
uint64_t lmd_job_seq(struct lmd_job *j);
/* Waits until j->seq differs from seq or timeout passes; returns the new seq. */
uint64_t lmd_job_wait_change(struct lmd_job *j, uint64_t seq, double timeout);
int lmd_job_finished(struct lmd_job *j);
/* The job's state and, when dropped is not NULL, the version whose image
 * the result budget dropped (0: none), read together. */
enum lmd_job_state lmd_job_state(struct lmd_job *j, uint64_t *dropped);
/* What a job's watcher (a farm worker storing it in Redis, an api node's
 * mirror) reads of its mutable fields, read together under its lock:
 * a copy, the caller's. */
struct lmd_job_snapshot {
	enum lmd_job_state state;
	char stage[16];
	double progress;
	char error[512];
	struct lm_render_stats stats;
	int has_stats;
};
void lmd_job_snapshot(struct lmd_job *j, struct lmd_job_snapshot *out);
/* The job's id (fixed at creation; valid while a reference is held). */
const char *lmd_job_id(const struct lmd_job *j);
/* When it was submitted: wall clock, seconds since the epoch (fixed). */
double lmd_job_created(const struct lmd_job *j);
/* The job's request.  Fixed at creation, except the fields that
 * lmd_job_resolve fills at the start, on the job's own thread: that
 * thread may read it without the lock, any other through lmd_job_json. */
const struct lmd_jobspec *lmd_job_spec(const struct lmd_job *j);
/* Someone asked for the job's image or stream: from now on its PNGs are
 * encoded ahead (render_worker.h); lmd_job_watched says whether. */
void lmd_job_watch(struct lmd_job *j);
int lmd_job_watched(struct lmd_job *j);
/* 1 once the job was asked to stop (lmd_job_cancel, shutdown): what the
 * render thread's progress callback returns to lm_render. */
int lmd_job_cancel_requested(struct lmd_job *j);
/* Seconds the job has spent in stage (one of the names above) by its own
 * stage clock -- the measure its document shows, running or finished --
 * or 0 for a stage it never entered. */
double lmd_job_stage_seconds(struct lmd_job *j, const char *stage);
/* The stage names, the one list (the renderer's progress stages between
 * "load" and "encode"): stage k's name, k in 0..LMD_NSTAGES-1, or NULL.
 * GET /v1/params serves them as "stages", for the page. */
const char *lmd_job_stage_name(int k);

/* --- animation frames of a frames job (job_anim.c) ---
 * A frames job renders the scene's frames first .. first + count - 1
 * (frame_start..frame_end, or method tensor).  Each animation frame n has
 * its own chain of image versions (struct lmd_frame, versions from 1 per
 * frame) besides the job's main chain: every version published for a
 * frame is also published as a new version of the main image, so the
 * main image shows the frame rendered last (while running: the frame in
 * progress; once done: the range's last frame).  "n" below is always the
 * scene's frame number, never an index into the range. */

/* Makes j a frames job over first .. first + count - 1 (all pending);
 * once, before any lmd_job_anim_publish (the render thread at the job's
 * start; a farm api node when it mirrors such a job).  0, -EINVAL (count
 * < 1, or already set to another range) or -ENOMEM. */
int lmd_job_anim_range(struct lmd_job *j, int first, int count);
/* 1 for a frames job (frame_start or frame_end in its request, or method
 * tensor), known from its submission on. */
int lmd_job_is_frames(struct lmd_job *j);
/* 1 with *first and *count set for a frames job; 0 (both untouched)
 * for a one-image job or one whose range is not known yet. */
int lmd_job_anim_get_range(struct lmd_job *j, int *first, int *count);
/* Frame n is being rendered (state pending -> rendering; the document's
 * frame_current becomes n).  Out of range: ignored. */
void lmd_job_anim_begin(struct lmd_job *j, int n);
/* A new version of frame n's image (a copy of img is kept), and of the
 * job's main image.  final: n's last version (state done); st (may be
 * NULL) is then its stats.  estimated_error < 0: none.  Returns 0,
 * -ERANGE (n outside the range, or not a frames job) or -ENOMEM (a
 * progressive version skipped; a final one is retried by the caller). */
int lmd_job_anim_publish(struct lmd_job *j, int n, const struct lm_image *img, int final,
			 double estimated_error, const struct lm_render_stats *st);
/* Frame n's latest image version (a new reference) or NULL; *state
 * (may be NULL) its state and *dropped (may be NULL) the version the
 * result budget dropped, 0 if none.  Returns NULL with *state
 * untouched and -ERANGE in *rc (may be NULL) when n is outside the
 * range; else *rc 0. */
struct lmd_frame *lmd_job_anim_image(struct lmd_job *j, int n, enum lmd_anim_state *state,
				     uint64_t *dropped, int *rc);
/* Waits until frame n has a version newer than after, the job has
 * finished, or timeout seconds pass; returns its latest version (a new
 * reference) or NULL (none, or n out of range). */
struct lmd_frame *lmd_job_anim_wait(struct lmd_job *j, int n, uint64_t after, double timeout);
/* Bytes a frames job of count frames with p needs: lmd_job_estimate's
 * working set, plus the frames' VPL sets, plus every frame's final image
 * kept with its encodings (float RGB, PNG and EXR). */
double lmd_job_estimate_frames(const struct lm_render_params *p, int count);

#endif
