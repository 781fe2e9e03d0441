/* jobs_local.h -- what jobs.c and job_anim.c share about a job's
 * insides (not for other files: they go through jobs.h). */
#ifndef LMD_JOBS_LOCAL_H
#define LMD_JOBS_LOCAL_H

#include <time.h>
#include "jobs.h"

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
