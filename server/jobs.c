/* jobs.c -- the job table and job lifecycle; see jobs.h.
 *
 * Locks: t->mu guards the table list and id counter; j->mu guards a job's
 * mutable fields.  t->mu is never taken while holding a j->mu except in
 * lmd_jobs_list/counts/reap, which take j->mu inside t->mu (the only order
 * used).  Frames are immutable after creation except their cached
 * encodings (f->mu).
 */
#include "jobs_local.h"
#include "image.h"
#include "render_json.h"
#include "log.h"
#include "util.h"
#include "utf8.h"
#include "vpl.h"

#include <errno.h>
#include <malloc.h>
#include <stdarg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <time.h>
#include <unistd.h>

static const char *const state_names[LMD_NSTATES] = { "queued", "running", "done", "failed",
						     "cancelled" };
/* The job's stage clock: each stage runs from the progress report that
 * names it to the next report naming another.  While a job runs and after
 * it ends, its document shows these figures, so they only grow. */
static const char *const stage_names[LMD_NSTAGES] = { "load", "vpls", "gbuffer", "oracle_setup",
						     "preview", "rows", "clustering", "columns",
						     "encode" };

const char *lmd_job_stage_name(int k)
{
	return k >= 0 && k < LMD_NSTAGES ? stage_names[k] : NULL;
}

const char *lmd_job_state_name(enum lmd_job_state s)
{
	return (unsigned)s < LMD_NSTATES ? state_names[s] : "?";
}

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

/* Tells the table's listener that a job changed (no job's mu held). */
static void notify_table(struct lmd_jobs *t)
{
	pthread_mutex_lock(&t->notify_mu);
	if (t->notify)
		t->notify(t->notify_ud);
	pthread_mutex_unlock(&t->notify_mu);
}

void lmd_job_notify(struct lmd_job *j)
{
	if (j->table)
		notify_table(j->table);
}

/* --- frames --- */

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

/* --- jobs --- */

static void event_locked(struct lmd_job *j, const char *kind, const char *detail);

void lmd_job_get(struct lmd_job *j)
{
	atomic_fetch_add(&j->refs, 1);
}

void lmd_job_put(struct lmd_job *j)
{
	if (!j || atomic_fetch_sub(&j->refs, 1) != 1)
		return;
	lmd_frame_put(j->frame);
	lmd_job_anim_free(j);
	free(j->events);
	pthread_mutex_destroy(&j->mu);
	pthread_cond_destroy(&j->cv);
	free(j);
}

struct lmd_jobs *lmd_jobs_create(double retention)
{
	struct lmd_jobs *t = calloc(1, sizeof(*t));
	if (!t)
		return NULL;
	pthread_mutex_init(&t->mu, NULL);
	pthread_mutex_init(&t->notify_mu, NULL);
	t->next_id = 1;
	t->retention = retention;
	/* Ids must not repeat across restarts (an old link would show another
	 * job's image): each run draws 40 random bits, falling back on the
	 * clock and pid where getrandom fails. */
	unsigned char r[5];
	if (getrandom(r, sizeof(r), 0) != (ssize_t)sizeof(r)) {
		uint64_t x = (uint64_t)time(NULL) * 1000003u ^ (uint64_t)getpid() << 20 ^
			     (uint64_t)(lm_now() * 1e6);
		for (int i = 0; i < 5; i++)
			r[i] = (unsigned char)(x >> (8 * i));
	}
	snprintf(t->id_prefix, sizeof(t->id_prefix), "%02x%02x%02x%02x%02x", r[0], r[1], r[2],
		 r[3], r[4]);
	return t;
}

void lmd_jobs_destroy(struct lmd_jobs *t)
{
	if (!t)
		return;
	while (t->head) {
		struct lmd_job *j = t->head;
		t->head = j->next;
		lmd_job_put(j);
	}
	pthread_mutex_destroy(&t->mu);
	pthread_mutex_destroy(&t->notify_mu);
	free(t);
}

void lmd_jobs_set_notify(struct lmd_jobs *t, void (*fn)(void *), void *ud)
{
	pthread_mutex_lock(&t->notify_mu);
	t->notify = fn;
	t->notify_ud = ud;
	pthread_mutex_unlock(&t->notify_mu);
}

const char *lmd_jobs_id_prefix(struct lmd_jobs *t)
{
	return t->id_prefix;
}

struct lmd_job *lmd_jobs_add(struct lmd_jobs *t, const struct lmd_jobspec *spec)
{
	return lmd_jobs_add_as(t, spec, NULL);
}

struct lmd_job *lmd_jobs_add_as(struct lmd_jobs *t, const struct lmd_jobspec *spec,
				const char *id)
{
	struct lmd_job *j = calloc(1, sizeof(*j));
	if (!j)
		return NULL;
	atomic_init(&j->refs, 2);
	atomic_init(&j->cancel, 0);
	j->spec = *spec;
	pthread_mutex_init(&j->mu, NULL);
	pthread_condattr_t ca;
	pthread_condattr_init(&ca);
	pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
	pthread_cond_init(&j->cv, &ca);
	pthread_condattr_destroy(&ca);
	j->state = LMD_QUEUED;
	snprintf(j->stage, sizeof(j->stage), "queued");
	struct timespec wall;
	clock_gettime(CLOCK_REALTIME, &wall);
	j->created = (double)wall.tv_sec + wall.tv_nsec * 1e-9;
	j->t_submit = lm_now();
	pthread_mutex_lock(&t->mu);
	if (id)
		snprintf(j->id, sizeof(j->id), "%s", id);
	else
		snprintf(j->id, sizeof(j->id), "j-%s-%llu", t->id_prefix,
			 (unsigned long long)t->next_id++);
	j->table = t;
	j->next = t->head;
	t->head = j;
	pthread_mutex_unlock(&t->mu);
	event_locked(j, "queued", NULL); /* not shared yet: no lock needed */
	return j;
}

struct lmd_job *lmd_jobs_get(struct lmd_jobs *t, const char *id)
{
	pthread_mutex_lock(&t->mu);
	struct lmd_job *j = t->head;
	while (j && strcmp(j->id, id))
		j = j->next;
	if (j)
		lmd_job_get(j);
	pthread_mutex_unlock(&t->mu);
	return j;
}

void lmd_jobs_remove(struct lmd_jobs *t, struct lmd_job *j)
{
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job **l = &t->head; *l; l = &(*l)->next)
		if (*l == j) {
			*l = j->next;
			lmd_job_put(j);
			break;
		}
	pthread_mutex_unlock(&t->mu);
}

json_t *lmd_jobs_list(struct lmd_jobs *t)
{
	json_t *a = json_array();
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job *j = t->head; j; j = j->next)
		json_array_append_new(a, lmd_job_json(j));
	pthread_mutex_unlock(&t->mu);
	return a;
}

static int finished_locked(const struct lmd_job *j)
{
	return j->state >= LMD_DONE;
}

int lmd_job_finished(struct lmd_job *j)
{
	pthread_mutex_lock(&j->mu);
	int r = finished_locked(j);
	pthread_mutex_unlock(&j->mu);
	return r;
}

enum lmd_job_state lmd_job_state(struct lmd_job *j, uint64_t *dropped)
{
	pthread_mutex_lock(&j->mu);
	enum lmd_job_state st = j->state;
	if (dropped)
		*dropped = j->dropped;
	pthread_mutex_unlock(&j->mu);
	return st;
}

void lmd_job_snapshot(struct lmd_job *j, struct lmd_job_snapshot *out)
{
	pthread_mutex_lock(&j->mu);
	out->state = j->state;
	snprintf(out->stage, sizeof(out->stage), "%s", j->stage);
	out->progress = j->progress;
	snprintf(out->error, sizeof(out->error), "%s", j->error);
	out->stats = j->stats;
	out->has_stats = j->has_stats;
	pthread_mutex_unlock(&j->mu);
}

const char *lmd_job_id(const struct lmd_job *j)
{
	return j->id;
}

double lmd_job_created(const struct lmd_job *j)
{
	return j->created;
}

const struct lmd_jobspec *lmd_job_spec(const struct lmd_job *j)
{
	return &j->spec;
}

void lmd_job_watch(struct lmd_job *j)
{
	atomic_store(&j->watched, 1);
}

int lmd_job_watched(struct lmd_job *j)
{
	return atomic_load(&j->watched);
}

int lmd_job_cancel_requested(struct lmd_job *j)
{
	return atomic_load(&j->cancel);
}

void lmd_jobs_set_result_budget(struct lmd_jobs *t, size_t bytes)
{
	pthread_mutex_lock(&t->mu);
	t->result_budget = bytes;
	pthread_mutex_unlock(&t->mu);
}

size_t lmd_jobs_result_budget(struct lmd_jobs *t)
{
	pthread_mutex_lock(&t->mu);
	size_t b = t->result_budget;
	pthread_mutex_unlock(&t->mu);
	return b;
}

size_t lmd_jobs_enforce_budget(struct lmd_jobs *t)
{
	size_t total = 0, freed = 0;
	int dropped = 0;
	pthread_mutex_lock(&t->mu);
	/* newest first: running jobs' images, then finished ones until the
	 * budget is full; every older finished image is dropped */
	for (int pass = 0; pass < 2; pass++)
		for (struct lmd_job *j = t->head; j; j = j->next) {
			pthread_mutex_lock(&j->mu);
			struct lmd_frame *f = NULL;
			size_t anim = lmd_job_anim_bytes_locked(j);
			if ((j->frame || anim) && finished_locked(j) == pass) {
				size_t b = (j->frame ? lmd_frame_bytes(j->frame) : 0) + anim;
				if (pass && t->result_budget && total + b > t->result_budget) {
					if ((f = j->frame) != NULL)
						j->dropped = f->version;
					j->frame = NULL;
					lmd_job_anim_drop_locked(j);
					j->seq++;
					freed += b;
					dropped++;
				} else {
					total += b;
				}
			}
			pthread_mutex_unlock(&j->mu);
			lmd_frame_put(f);
		}
	pthread_mutex_unlock(&t->mu);
	if (dropped)
		lmd_log(LMD_LOG_INFO, "images dropped", "jobs=%d bytes=%zu kept=%zu budget=%zu",
			dropped, freed, total, t->result_budget);
	return total;
}

int lmd_jobs_delete(struct lmd_jobs *t, struct lmd_job *j)
{
	if (!lmd_job_finished(j)) {
		lmd_job_cancel(j);
		return 0;
	}
	lmd_jobs_remove(t, j);
	return 1;
}

double lmd_job_estimate(const struct lm_render_params *p)
{
	/* Per pixel, what a 1024x1024 importance job on the CLI peaks at over
	 * a 64x64 one (the gather points and their copy in the oracle, the
	 * accumulators, the progressive copies, the final image and both
	 * encodings); the row-based methods add their reduced matrix (float
	 * RGB per row and VPL, MRCS's probe sketch included), completion its
	 * slice of entries (lm_render_work_bytes). */
	double px = (double)p->width * p->height, rows = (double)lm_render_reduced_rows(p);
	return px * 256 + rows * (double)p->vpls * 12 + (double)p->vpls * sizeof(struct lm_vpl) +
	       lm_render_work_bytes(p);
}

int lmd_jobs_reap(struct lmd_jobs *t)
{
	double now = lm_now();
	int n = 0;
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job **l = &t->head; *l;) {
		struct lmd_job *j = *l;
		pthread_mutex_lock(&j->mu);
		int old = finished_locked(j) && now - j->t_end > t->retention;
		pthread_mutex_unlock(&j->mu);
		if (old) {
			*l = j->next;
			lmd_job_put(j);
			n++;
		} else {
			l = &j->next;
		}
	}
	pthread_mutex_unlock(&t->mu);
	return n;
}

void lmd_jobs_counts(struct lmd_jobs *t, size_t counts[LMD_NSTATES])
{
	memset(counts, 0, LMD_NSTATES * sizeof(counts[0]));
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job *j = t->head; j; j = j->next) {
		pthread_mutex_lock(&j->mu);
		counts[j->state]++;
		pthread_mutex_unlock(&j->mu);
	}
	pthread_mutex_unlock(&t->mu);
}

void lmd_jobs_cancel_running(struct lmd_jobs *t)
{
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job *j = t->head; j; j = j->next) {
		pthread_mutex_lock(&j->mu);
		if (j->state == LMD_RUNNING)
			atomic_store(&j->cancel, 1);
		j->seq++;
		pthread_cond_broadcast(&j->cv);
		pthread_mutex_unlock(&j->mu);
	}
	pthread_mutex_unlock(&t->mu);
	notify_table(t);
}

int lmd_jobs_cancel_overdue(struct lmd_jobs *t, double max_seconds)
{
	double now = lm_now();
	int n = 0;
	pthread_mutex_lock(&t->mu);
	for (struct lmd_job *j = t->head; j; j = j->next) {
		pthread_mutex_lock(&j->mu);
		if (j->state == LMD_RUNNING && j->t_start && now - j->t_start > max_seconds &&
		    !atomic_load(&j->cancel)) {
			atomic_store(&j->cancel, 1);
			j->seq++;
			pthread_cond_broadcast(&j->cv);
			lmd_log(LMD_LOG_WARN, "job cancelled: ran past --max-job-seconds",
				"job=%s seconds=%.1f max=%g", j->id, now - j->t_start, max_seconds);
			n++;
		}
		pthread_mutex_unlock(&j->mu);
	}
	pthread_mutex_unlock(&t->mu);
	if (n)
		notify_table(t);
	return n;
}

static json_t *seconds_json(struct lmd_job *j)
{
	json_t *o = json_object();
	for (int k = 0; k < LMD_NSTAGES; k++) {
		double v = j->stage_seconds[k];
		if (j->state == LMD_RUNNING && !strcmp(j->stage, stage_names[k]))
			v += lm_now() - j->t_stage_start;
		if (v > 0)
			json_object_set_new(o, stage_names[k], json_real(v));
	}
	if (j->has_stats) {
		const struct lm_render_stats *s = &j->stats;
		json_object_set_new(o, "render_total", json_real(s->t_total));
		json_object_set_new(o, "device_wait", json_real(s->t_device_wait));
		if (j->spec.params.time_limit > 0)
			json_object_set_new(o, "time_limit_overshoot", json_real(s->time_overshoot));
	}
	double end = j->t_end ? j->t_end : lm_now();
	json_object_set_new(o, "queued", json_real((j->t_start ? j->t_start : end) - j->t_submit));
	if (j->t_start)
		json_object_set_new(o, "running", json_real(end - j->t_start));
	if (j->first_image > 0)
		json_object_set_new(o, "first_image", json_real(j->first_image));
	return o;
}

/* Appends one event line (j->mu held); see lmd_job_event. */
static void event_locked(struct lmd_job *j, const char *kind, const char *detail)
{
	if (j->events_remote)
		return;
	int end = !strcmp(kind, "done") || !strcmp(kind, "failed") || !strcmp(kind, "cancelled");
	struct timespec wall;
	clock_gettime(CLOCK_REALTIME, &wall);
	char line[700], clean[600] = "";
	if (detail)
		lm_utf8_clean(clean, sizeof(clean), detail);
	for (char *c = clean; *c; c++)
		if (*c == '\n' || *c == '\t')
			*c = ' ';
	int n = snprintf(line, sizeof(line), "%.3f\t%s\t%s\n",
			 (double)wall.tv_sec + wall.tv_nsec * 1e-9, kind, clean);
	if (n < 0 || (size_t)n >= sizeof(line))
		n = (int)strlen(line);
	if (j->events_len + (size_t)n > LMD_EVENTS_MAX && !end)
		return;
	char *e = realloc(j->events, j->events_len + (size_t)n + 1);
	if (!e)
		return;
	memcpy(e + j->events_len, line, (size_t)n + 1);
	j->events = e;
	j->events_len += (size_t)n;
}

void lmd_job_event(struct lmd_job *j, const char *kind, const char *fmt, ...)
{
	char detail[600] = "";
	if (fmt) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(detail, sizeof(detail), fmt, ap);
		va_end(ap);
	}
	pthread_mutex_lock(&j->mu);
	event_locked(j, kind, detail);
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
}

void lmd_job_set_owner(struct lmd_job *j, const char *owner)
{
	pthread_mutex_lock(&j->mu);
	snprintf(j->owner, sizeof(j->owner), "%s", owner ? owner : "");
	pthread_mutex_unlock(&j->mu);
}

void lmd_job_set_note(struct lmd_job *j, const char *note)
{
	pthread_mutex_lock(&j->mu);
	lm_utf8_clean(j->note, sizeof(j->note), note ? note : "");
	event_locked(j, "note", note);
	pthread_mutex_unlock(&j->mu);
}

void lmd_job_farm_update(struct lmd_job *j, const char *worker, long deliveries,
			 const char *owner, const char *events, const char *note,
			 const char *lost, double created)
{
	pthread_mutex_lock(&j->mu);
	int changed = 0;
	if (lost && strcmp(lost, j->lost)) {
		lm_utf8_clean(j->lost, sizeof(j->lost), lost);
		changed = 1;
	}
	if (worker && strcmp(worker, j->worker)) {
		lm_utf8_clean(j->worker, sizeof(j->worker), worker);
		changed = 1;
	}
	if (deliveries >= 0 && deliveries != j->deliveries) {
		j->deliveries = deliveries;
		changed = 1;
	}
	if (owner)
		lm_utf8_clean(j->owner, sizeof(j->owner), owner);
	if (note)
		lm_utf8_clean(j->note, sizeof(j->note), note);
	if (created > 0)
		j->created = created;
	if (events) {
		size_t n = strlen(events);
		if (!j->events_remote || n != j->events_len || memcmp(events, j->events, n)) {
			char *e = malloc(n + 1);
			if (e) {
				memcpy(e, events, n + 1);
				free(j->events);
				j->events = e;
				j->events_len = n;
				changed = 1;
			}
		}
		j->events_remote = 1;
	}
	if (changed) {
		j->seq++;
		pthread_cond_broadcast(&j->cv);
	}
	pthread_mutex_unlock(&j->mu);
	if (changed)
		lmd_job_notify(j);
}

int lmd_job_spec_copy(struct lmd_job *j, struct lmd_jobspec *out)
{
	pthread_mutex_lock(&j->mu);
	*out = j->spec;
	int r = j->resolved;
	pthread_mutex_unlock(&j->mu);
	return r;
}

/* The event log as [{"t", "event", "detail"}, ...] (j->mu held). */
static json_t *events_json(const struct lmd_job *j)
{
	json_t *a = json_array();
	const char *p = j->events, *end = j->events ? j->events + j->events_len : NULL;
	while (p && p < end) {
		const char *nl = memchr(p, '\n', (size_t)(end - p));
		if (!nl)
			nl = end;
		const char *t1 = memchr(p, '\t', (size_t)(nl - p));
		const char *t2 = t1 ? memchr(t1 + 1, '\t', (size_t)(nl - t1 - 1)) : NULL;
		if (t1 && t2) {
			char kind[64], detail[700];
			snprintf(kind, sizeof(kind), "%.*s", (int)(t2 - t1 - 1), t1 + 1);
			snprintf(detail, sizeof(detail), "%.*s", (int)(nl - t2 - 1), t2 + 1);
			json_t *e = json_pack("{s:f, s:s}", "t", atof(p), "event", kind);
			if (e && detail[0])
				json_object_set_new(e, "detail", json_string(detail));
			if (e)
				json_array_append_new(a, e);
		}
		p = nl + 1;
	}
	return a;
}

json_t *lmd_job_json(struct lmd_job *j)
{
	const struct lm_render_params *p = &j->spec.params;
	pthread_mutex_lock(&j->mu);
	json_t *o = json_pack("{s:s, s:s, s:s, s:s, s:f, s:I, s:o, s:f}", "id", j->id, "state",
			      lmd_job_state_name(j->state), "stage", j->stage, "scene",
			      j->spec.scene, "progress", j->progress, "version",
			      (json_int_t)(j->frame ? j->frame->version : 0), "seconds",
			      seconds_json(j), "created", j->created);
	json_t *params = lm_render_params_json(p);
	if (params && p->dmin <= 0) /* the scene's, not known before its first load */
		json_object_set_new(params, "dmin", json_null());
	json_object_set_new(o, "params", params);
	if (!isnan(j->spec.exposure))
		json_object_set_new(o, "exposure", json_real(j->spec.exposure));
	if (j->spec.visibility_why[0])
		json_object_set_new(o, "visibility_why", json_string(j->spec.visibility_why));
	char when[40];
	time_t cs = (time_t)j->created;
	struct tm tm;
	gmtime_r(&cs, &tm);
	strftime(when, sizeof(when), "%Y-%m-%dT%H:%M:%SZ", &tm);
	json_object_set_new(o, "submitted", json_string(when));
	json_object_set_new(o, "owner", j->owner[0] ? json_string(j->owner) : json_null());
	json_object_set_new(o, "worker", j->worker[0] ? json_string(j->worker) : json_null());
	json_object_set_new(o, "deliveries", json_integer(j->deliveries));
	if (j->lost[0] && j->state == LMD_RUNNING)
		json_object_set_new(o, "worker_lost", json_string(j->lost));
	if (j->note[0])
		json_object_set_new(o, "params_note", json_string(j->note));
	json_object_set_new(o, "events", events_json(j));
	if (p->no_default_light)
		json_object_set_new(params, "default_light", json_false());
	else if (p->default_light_on)
		json_object_set_new(params, "default_light", json_string("on"));
	if (j->spec.frames && params) { /* as asked, until the job's range is known */
		json_object_set_new(params, "frame_start", json_integer(p->frame_start));
		json_object_set_new(params, "frame_end", json_integer(p->frame_end_set ? p->frame_end : -1));
	}
	if (j->spec.split > 1)
		json_object_set_new(params, "split", json_integer(j->spec.split));
	if (j->spec.frames_per_task > 0)
		json_object_set_new(params, "frames_per_task", json_integer(j->spec.frames_per_task));
	if (j->spec.default_light)
		json_object_set_new(o, "default_light", json_true());
	if (j->spec.camera[0])
		json_object_set_new(o, "camera", json_string(j->spec.camera));
	if (j->spec.ignored_extensions[0])
		json_object_set_new(o, "ignored_extensions",
				    lm_ignored_extensions_json(j->spec.ignored_extensions));
	json_t *tl = json_array();
	for (int k = 0; k < j->ntimeline; k++)
		json_array_append_new(tl, json_pack("[f, f, I]", (double)j->timeline[k].t,
						    (double)j->timeline[k].progress,
						    (json_int_t)j->timeline[k].version));
	json_object_set_new(o, "timeline", tl);
	if (j->state == LMD_FAILED)
		json_object_set_new(o, "error", json_string(j->error));
	lmd_job_anim_json_locked(j, o);
	if (j->dropped) {
		json_object_set_new(o, "version", json_integer((json_int_t)j->dropped));
		json_object_set_new(o, "note", json_string("image dropped: finished jobs' images "
							   "are kept within --result-budget, "
							   "oldest first out"));
	}
	if (atomic_load(&j->cancel) && j->state == LMD_RUNNING)
		json_object_set_new(o, "cancel_requested", json_true());
	if (j->has_stats)
		json_object_set_new(o, "counts",
				    json_pack("{s:I, s:I, s:I, s:I, s:I}", "vpls",
					      (json_int_t)j->stats.nvpls, "columns",
					      (json_int_t)j->stats.columns, "clusters",
					      (json_int_t)j->stats.clusters, "passes",
					      (json_int_t)j->stats.passes, "progress_updates",
					      (json_int_t)j->stats.progress_updates));
	/* The estimate of the passes so far (null before the second pass, and
	 * for methods without passes); then what ended them. */
	json_object_set_new(o, "estimated_error",
			    j->has_estimate ? json_real(j->estimated_error) : json_null());
	if (j->has_stats && j->stats.stopped_by[0])
		json_object_set_new(o, "stopped_by", json_string(j->stats.stopped_by));
	if (j->has_stats && j->stats.vpls_short[0])
		json_object_set_new(o, "vpls_short", json_string(j->stats.vpls_short));
	if (j->has_stats && j->spec.params.alternate)
		json_object_set_new(o, "alternate", lm_render_alternate_json(&j->stats));
	if (j->has_stats && j->spec.params.method == LM_METHOD_COMPLETION)
		json_object_set_new(o, "completion", lm_render_completion_json(&j->stats));
	if (j->has_stats && j->spec.params.method == LM_METHOD_LIGHTCUTS)
		json_object_set_new(o, "lightcuts",
				    json_pack("{s:f, s:I, s:f}", "cut_mean", j->stats.cut_mean,
					      "cut_max", (json_int_t)j->stats.cut_max,
					      "rays_per_pixel", j->stats.rays_per_pixel));
	pthread_mutex_unlock(&j->mu);
	return o;
}

/* Adds a timeline point unless the last is under the gap old (j->mu
 * held); force: the job's end, always kept as the last point. */
static void timeline_note(struct lmd_job *j, int force)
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

/* Closes the current stage's clock and opens stage (j->mu held). */
static void enter_stage(struct lmd_job *j, const char *stage)
{
	double now = lm_now();
	if (!strcmp(j->stage, stage))
		return;
	for (int k = 0; k < LMD_NSTAGES; k++)
		if (!strcmp(j->stage, stage_names[k]))
			j->stage_seconds[k] += now - j->t_stage_start;
	snprintf(j->stage, sizeof(j->stage), "%s", stage);
	j->t_stage_start = now;
}

double lmd_job_start(struct lmd_job *j)
{
	pthread_mutex_lock(&j->mu);
	j->state = LMD_RUNNING;
	double t = j->t_start = j->t_stage_start = lm_now();
	snprintf(j->stage, sizeof(j->stage), "load");
	timeline_note(j, 1);
	event_locked(j, "started", NULL);
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
	return t;
}

void lmd_job_resolve(struct lmd_job *j, const struct lm_render_params *p, const char *why,
		     int default_light, float scene_exposure)
{
	pthread_mutex_lock(&j->mu);
	if (why)
		snprintf(j->spec.visibility_why, sizeof(j->spec.visibility_why), "%s", why);
	j->spec.default_light = default_light;
	j->spec.params = *p;
	if (isnan(j->spec.exposure))
		j->spec.exposure = scene_exposure;
	j->resolved = 1;
	if (!j->worker[0]) { /* rendered in this process (a farm's mirror is told who) */
		snprintf(j->worker, sizeof(j->worker), "local");
		j->deliveries = 1;
	}
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
}

void lmd_job_ignored_extensions(struct lmd_job *j, const char *list)
{
	pthread_mutex_lock(&j->mu);
	snprintf(j->spec.ignored_extensions, sizeof(j->spec.ignored_extensions), "%s",
		 list ? list : "");
	pthread_mutex_unlock(&j->mu);
}

void lmd_job_exposure(struct lmd_job *j, float exposure)
{
	pthread_mutex_lock(&j->mu);
	if (isnan(j->spec.exposure))
		j->spec.exposure = exposure;
	pthread_mutex_unlock(&j->mu);
}

void lmd_job_error_estimate(struct lmd_job *j, double estimated_error)
{
	pthread_mutex_lock(&j->mu);
	j->has_estimate = estimated_error >= 0;
	j->estimated_error = estimated_error;
	pthread_mutex_unlock(&j->mu);
}

void lmd_job_stage(struct lmd_job *j, const char *stage, double progress)
{
	pthread_mutex_lock(&j->mu);
	enter_stage(j, stage);
	if (progress > j->progress)
		j->progress = progress < 1 ? progress : 1;
	timeline_note(j, 0);
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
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
	timeline_note(j, 0);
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

void lmd_job_finish(struct lmd_job *j, enum lmd_job_state s, const char *error,
		    const struct lm_render_stats *st)
{
	pthread_mutex_lock(&j->mu);
	if (!finished_locked(j)) {
		enter_stage(j, lmd_job_state_name(s));
		j->state = s;
		j->t_end = lm_now();
		if (s == LMD_DONE)
			j->progress = 1;
		if (error) /* shown in JSON: must be UTF-8 whatever it quotes */
			lm_utf8_clean(j->error, sizeof(j->error), error);
		event_locked(j, lmd_job_state_name(s), error);
		if (st) {
			j->stats = *st;
			j->has_stats = 1;
			/* the final estimate (a farm's api node has no other) */
			j->has_estimate = st->estimated_error >= 0;
			j->estimated_error = st->estimated_error;
		}
		timeline_note(j, 1);
	}
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
	if (j->table) /* the final image may push older ones out */
		lmd_jobs_enforce_budget(j->table);
}

int lmd_job_cancel(struct lmd_job *j)
{
	int r = 0;
	pthread_mutex_lock(&j->mu);
	atomic_store(&j->cancel, 1);
	if (j->state == LMD_QUEUED) {
		pthread_mutex_unlock(&j->mu);
		lmd_job_finish(j, LMD_CANCELLED, NULL, NULL);
		return 1;
	}
	r = j->state == LMD_RUNNING;
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
	return r;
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

uint64_t lmd_job_seq(struct lmd_job *j)
{
	pthread_mutex_lock(&j->mu);
	uint64_t s = j->seq;
	pthread_mutex_unlock(&j->mu);
	return s;
}

uint64_t lmd_job_wait_change(struct lmd_job *j, uint64_t seq, double timeout)
{
	struct timespec ts = lmd_job_deadline(timeout);
	pthread_mutex_lock(&j->mu);
	while (j->seq == seq)
		if (pthread_cond_timedwait(&j->cv, &j->mu, &ts) == ETIMEDOUT)
			break;
	uint64_t s = j->seq;
	pthread_mutex_unlock(&j->mu);
	return s;
}

double lmd_job_stage_seconds(struct lmd_job *j, const char *stage)
{
	double v = 0;
	pthread_mutex_lock(&j->mu);
	for (int k = 0; k < LMD_NSTAGES; k++)
		if (!strcmp(stage, stage_names[k])) {
			v = j->stage_seconds[k];
			if (j->state == LMD_RUNNING && !strcmp(j->stage, stage))
				v += lm_now() - j->t_stage_start;
		}
	pthread_mutex_unlock(&j->mu);
	return v;
}
