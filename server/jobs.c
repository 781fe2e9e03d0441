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

double lmd_job_estimate_frames(const struct lm_render_params *p, int count)
{
	/* a final frame kept: float RGB, its PNG (8-bit RGB, 3 bytes a pixel
	 * uncompressed) and EXR (float RGB, 12 bytes a pixel stored raw where
	 * ZIP does not shrink it): at worst 27 bytes a pixel */
	double px = (double)p->width * p->height, kept = px * (12 + 3 + 12);
	return lmd_job_estimate(p) + (double)count * (kept + (double)p->vpls * sizeof(struct lm_vpl));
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
	lmd_jobs_notify_listener(t);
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
		lmd_jobs_notify_listener(t);
	return n;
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
	lmd_job_timeline_locked(j, 1);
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
	lmd_job_timeline_locked(j, 0);
	j->seq++;
	pthread_cond_broadcast(&j->cv);
	pthread_mutex_unlock(&j->mu);
	lmd_job_notify(j);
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
		lmd_job_timeline_locked(j, 1);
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
