/* jobs_local.h -- what jobs.c (the table and a job's life), job_anim.c
 * (the animation frames), job_frames.c (image versions, the change
 * notice) and job_json.c (the documents) share about a job's insides
 * (not for other files: they go through jobs.h).  jobs.c calls job_anim.c,
 * both call job_frames.c, job_json.c calls jobs.c and job_anim.c; none
 * calls back. */
#ifndef LMD_JOBS_LOCAL_H
#define LMD_JOBS_LOCAL_H

#include <time.h>
#include "jobs.h"

/* The job table (jobs.c; job_frames.c tells its listener of changes,
 * job_json.c lists it). */
struct lmd_jobs {
	pthread_mutex_t mu;
	struct lmd_job *head;
	uint64_t next_id;
	char id_prefix[16];         /* this run's random part of every id */
	double retention;
	size_t result_budget;       /* 0: unlimited */
	pthread_mutex_t notify_mu;  /* guards notify, notify_ud */
	void (*notify)(void *);
	void *notify_ud;
};

/* j->mu held. */
static inline int finished_locked(const struct lmd_job *j)
{
	return j->state >= LMD_DONE;
}

/* The table's listener told that a job changed (no job's mu held). */
void lmd_jobs_notify_listener(struct lmd_jobs *t);
/* The table's listener told of a change of j (no job lock held). */
void lmd_job_notify(struct lmd_job *j);
/* A CLOCK_MONOTONIC deadline timeout seconds from now. */
struct timespec lmd_job_deadline(double timeout);
/* j->mu held: a new image version f (one reference passes to the job)
 * becomes the main image; returns the replaced one for the caller to put
 * after unlocking. */
struct lmd_frame *lmd_job_set_main_locked(struct lmd_job *j, struct lmd_frame *f);
/* A new image version of img (a copy), exposure and version set by the
 * caller; NULL when out of memory. */
struct lmd_frame *lmd_frame_new(const struct lm_image *img, int final);
/* Adds a timeline point unless the last is under the gap old (j->mu
 * held); force: the job's end, always kept as the last point. */
void lmd_job_timeline_locked(struct lmd_job *j, int force);

/* job_anim.c, each with j->mu held: */
/* Bytes the animation frames' images hold. */
size_t lmd_job_anim_bytes_locked(struct lmd_job *j);
/* Drops every animation frame's image (the result budget: each slot
 * keeps the dropped version's number); returns the bytes freed. */
size_t lmd_job_anim_drop_locked(struct lmd_job *j);
/* Adds frames, frames_done and frame_current to the document o. */
void lmd_job_anim_json_locked(struct lmd_job *j, json_t *o);
/* Frees the slots (the job's last reference). */
void lmd_job_anim_free(struct lmd_job *j);

#endif
