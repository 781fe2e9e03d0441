/* job_frames.c -- a job's image versions (jobs.h, jobs_local.h): a
 * version's encodings (PNG, EXR, cached) and references, the job's main
 * image set and published, its timeline point, the waits on a new
 * version, and the change notice to the table's listener. */
#include "jobs_local.h"
#include "image.h"
#include "util.h"

#include <errno.h>
#include <malloc.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* Tells the table's listener that a job changed (no job's mu held). */
void lmd_jobs_notify_listener(struct lmd_jobs *t)
{
	pthread_mutex_lock(&t->notify_mu);
	if (t->notify)
		t->notify(t->notify_ud);
	pthread_mutex_unlock(&t->notify_mu);
}

void lmd_job_notify(struct lmd_job *j)
{
	if (j->table)
		lmd_jobs_notify_listener(j->table);
}

const void *lmd_frame_png(struct lmd_frame *f, size_t *len, char *err, size_t errlen)
{
	pthread_mutex_lock(&f->mu);
	if (!f->png &&
	    lm_image_encode_png(f->img, f->exposure, 1, &f->png, &f->png_len, err, errlen))
		f->png = NULL;
	*len = f->png_len;
	const void *p = f->png;
	pthread_mutex_unlock(&f->mu);
	return p;
}

const void *lmd_frame_exr(struct lmd_frame *f, size_t *len, char *err, size_t errlen)
{
	pthread_mutex_lock(&f->mu);
	if (!f->exr && lm_image_encode_exr(f->img, NULL, &f->exr, &f->exr_len, err, errlen))
		f->exr = NULL;
	*len = f->exr_len;
	const void *p = f->exr;
	pthread_mutex_unlock(&f->mu);
	return p;
}

const void *lmd_frame_png_at(struct lmd_frame *f, int has_e, float e, size_t *len, int *owned,
			     char *err, size_t errlen)
{
	void *data;
	*owned = 0;
	if (!has_e || e == f->exposure)
		return lmd_frame_png(f, len, err, errlen);
	if (lm_image_encode_png(f->img, e, 1, &data, len, err, errlen))
		return NULL;
	*owned = 1;
	return data;
}

size_t lmd_frame_bytes(struct lmd_frame *f)
{
	pthread_mutex_lock(&f->mu);
	size_t b = sizeof(*f) + (size_t)f->img->width * f->img->height * 3 * sizeof(float) +
		   f->png_len + f->exr_len;
	pthread_mutex_unlock(&f->mu);
	return b;
}

void lmd_frame_put(struct lmd_frame *f)
{
	if (!f || atomic_fetch_sub(&f->refs, 1) != 1)
		return;
	/* a large image freed (a dropped or deleted result): hand the memory
	 * back to the kernel, which glibc's arenas would keep */
	int big = (size_t)f->img->width * f->img->height >= (size_t)1 << 20;
	lm_image_free(f->img);
	free(f->png);
	free(f->exr);
	pthread_mutex_destroy(&f->mu);
	free(f);
	if (big)
		malloc_trim(0);
}

void lmd_job_timeline_locked(struct lmd_job *j, int force)
{
	double t = lm_now() - j->t_submit;
	uint32_t v = j->frame ? (uint32_t)j->frame->version : 0;
	int n = j->ntimeline;
	if (n && !force && t - j->timeline[n - 1].t < j->timeline_gap &&
	    v == j->timeline[n - 1].version)
		return;
	if (n == LMD_TIMELINE) {
		for (int k = 1; 2 * k < n; k++)
			j->timeline[k] = j->timeline[2 * k];
		n = j->ntimeline = n / 2;
		j->timeline_gap = j->timeline_gap > 0 ? 2 * j->timeline_gap : 0.05;
	}
	j->timeline[n].t = (float)t;
	j->timeline[n].progress = (float)j->progress;
	j->timeline[n].version = v;
	j->ntimeline = n + 1;
}

struct lmd_frame *lmd_frame_new(const struct lm_image *img, int final)
{
	struct lmd_frame *f = calloc(1, sizeof(*f));
	struct lm_image *copy = f ? lm_image_create(img->width, img->height) : NULL;
	if (!copy) {
		free(f);
		return NULL;
	}
	memcpy(copy->rgb, img->rgb, (size_t)img->width * img->height * 3 * sizeof(float));
	atomic_init(&f->refs, 1);
	pthread_mutex_init(&f->mu, NULL);
	f->img = copy;
	f->final = final;
	return f;
}

struct lmd_frame *lmd_job_set_main_locked(struct lmd_job *j, struct lmd_frame *f)
{
	f->version = j->frame ? j->frame->version + 1 : j->dropped + 1;
	if (f->version == 1)
		j->first_image = lm_now() - j->t_submit;
	struct lmd_frame *old = j->frame;
	j->frame = f;
	lmd_job_timeline_locked(j, 0);
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	return old;
}

void lmd_job_publish(struct lmd_job *j, const struct lm_image *img, int final)
{
	struct lmd_frame *f = lmd_frame_new(img, final);
	if (!f)
		return; /* a skipped progressive version is harmless */
	pthread_mutex_lock(&j->mu);
	f->exposure = j->spec.exposure;
	struct lmd_frame *old = lmd_job_set_main_locked(j, f);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
	lmd_frame_put(old);
}

struct lmd_frame *lmd_job_frame(struct lmd_job *j)
{
	pthread_mutex_lock(&j->mu);
	struct lmd_frame *f = j->frame;
	if (f)
		atomic_fetch_add(&f->refs, 1);
	pthread_mutex_unlock(&j->mu);
	return f;
}

struct timespec lmd_job_deadline(double timeout)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	double s = floor(timeout);
	ts.tv_sec += (time_t)s;
	ts.tv_nsec += (long)((timeout - s) * 1e9);
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	return ts;
}

struct lmd_frame *lmd_job_wait_frame(struct lmd_job *j, uint64_t after, double timeout)
{
	struct timespec ts = lmd_job_deadline(timeout);
	pthread_mutex_lock(&j->mu);
	while (!finished_locked(j) &&
	       (!j->frame || j->frame->version <= after))
		if (pthread_cond_timedwait(&j->cv, &j->mu, &ts) == ETIMEDOUT)
			break;
	struct lmd_frame *f = j->frame;
	if (f)
		atomic_fetch_add(&f->refs, 1);
	pthread_mutex_unlock(&j->mu);
	return f;
}
