/* scenes_vpls.c -- the scene registry's VPL-set cache; see scenes.h
 * (lmd_scene_ref_vpls) and scenes_local.h.
 *
 * A set not cached is traced on a thread of its own (a tracer), never on
 * a job's thread, so that several jobs can wait for one trace and any of
 * them can stop waiting: a job's cancel ends its wait at once, and the
 * trace goes on for the jobs still waiting (vpl_entry.refs counts them).
 * The tracer's poll (lm_vpl_params.poll, between particle batches) asks
 * whether any job still waits; when none does it unlinks the entry, so the
 * trace stops and no later job joins it: the next job asking for the set
 * starts a new trace, and nothing cut short is ever cached.  The tracer
 * pins the scene (one e->refs) until it ends.
 *
 * Owns: the tracers (s->tracers), joined by the next trace to start and by
 * lmd_scenes_vpls_stop.
 */
#include "scenes_local.h"
#include "log.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>


struct vpl_tracer {
	struct vpl_tracer *next;
	pthread_t tid;
	int done;               /* under s->mu: the thread is past its last use of s */
	int abandoned;          /* under s->mu: no job waited; v unlinked */
	struct lmd_scenes *s;
	struct entry *e;
	struct vpl_entry *v;
};

int lmd_scenes_vpls_init(struct lmd_scenes *s)
{
	return lmd_scenes_cond_init(&s->vpl_cv);
}

/* Unlinks v from e's list (s->mu held). */
static void vpl_unlink(struct entry *e, struct vpl_entry *v)
{
	for (struct vpl_entry **l = &e->vpls; *l; l = &(*l)->next)
		if (*l == v) {
			*l = v->next;
			return;
		}
}

/* The tracer's poll: records the share traced for the waiting jobs, and
 * gives the trace up (unlinked, so no job joins it any more) when no job
 * waits for it. */
static int tracer_poll(void *ud, double fraction)
{
	struct vpl_tracer *t = ud;
	struct lmd_scenes *s = t->s;
	pthread_mutex_lock(&s->mu);
	t->v->fraction = fraction;
	int stop = t->v->refs == 0;
	if (stop) {
		vpl_unlink(t->e, t->v);
		t->abandoned = 1;
	}
	pthread_mutex_unlock(&s->mu);
	return stop;
}

/* The trace's end, s->mu held: the set cached for the jobs waiting (or,
 * none left since the last batch, cached unreferenced for the next), a
 * failure told to them, or an abandoned trace dropped. */
static void tracer_end(struct vpl_tracer *t, struct lm_vpl_set *set, const char *err)
{
	struct lmd_scenes *s = t->s;
	struct vpl_entry *v = t->v;
	if (t->abandoned) {
		lm_vpl_set_free(set); /* NULL: the poll stopped it */
		free(v);
	} else if (set) {
		v->set = set;
		v->bytes = sizeof(*set) + set->count * sizeof(set->vpls[0]);
		v->last_used = ++s->clock;
		s->bytes += v->bytes;
	} else {
		vpl_unlink(t->e, v);
		v->failed = 1;
		snprintf(v->err, sizeof(v->err), "%s", err);
		if (v->refs == 0)
			free(v);
	}
	t->e->traces--;
	if (--t->e->refs == 0 && t->e->deleted)
		lmd_scenes_entry_free_locked(s, t->e);
	else
		lmd_scenes_evict_locked(s);
}

static void *tracer_main(void *arg)
{
	struct vpl_tracer *t = arg;
	struct lmd_scenes *s = t->s;
	char err[256] = "";
	double t0 = lm_now();
	struct lm_vpl_params vp = { .count = t->v->count, .seed = t->v->seed,
				    .poll = tracer_poll, .poll_ud = t };
	/* the scene and BVH stay resident: this thread holds a ref */
	struct lm_vpl_set *set = lm_vpl_trace(t->e->scene, t->e->bvh, &vp, err, sizeof(err));
	pthread_mutex_lock(&s->mu);
	lmd_log(t->abandoned || set ? LMD_LOG_INFO : LMD_LOG_WARN, "vpls traced",
		"scene=%s count=%zu seed=%llu seconds=%.3f result=%s%s%s", t->e->id, t->v->count,
		(unsigned long long)t->v->seed, lm_now() - t0,
		t->abandoned ? "stopped: no job waits for it" : set ? "cached" : "failed",
		set || t->abandoned ? "" : ": ", set || t->abandoned ? "" : err);
	tracer_end(t, set, err);
	t->done = 1;
	pthread_cond_broadcast(&s->vpl_cv);
	pthread_mutex_unlock(&s->mu);
	return NULL;
}

/* Joins the tracers that are done (s->mu held: a done one no longer
 * needs it). */
static void tracers_reap(struct lmd_scenes *s)
{
	for (struct vpl_tracer **l = &s->tracers; *l;) {
		struct vpl_tracer *t = *l;
		if (!t->done) {
			l = &t->next;
			continue;
		}
		pthread_join(t->tid, NULL);
		*l = t->next;
		free(t);
	}
}

/* A new entry for (count, seed) in e's list, its trace started, with
 * one waiter (the caller).  NULL with err set (s->mu held). */
static struct vpl_entry *trace_start(struct lmd_scenes *s, struct entry *e, size_t count,
				     uint64_t seed, char *err, size_t errlen)
{
	tracers_reap(s);
	struct vpl_entry *v = calloc(1, sizeof(*v));
	struct vpl_tracer *t = v ? calloc(1, sizeof(*t)) : NULL;
	if (!t) {
		free(v);
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	*v = (struct vpl_entry){ .next = e->vpls, .count = count, .seed = seed, .refs = 1 };
	*t = (struct vpl_tracer){ .next = s->tracers, .s = s, .e = e, .v = v };
	int rc = pthread_create(&t->tid, NULL, tracer_main, t);
	if (rc) {
		lm_seterr(err, errlen, "cannot start a VPL trace: %s", strerror(rc));
		free(t);
		free(v);
		return NULL;
	}
	e->vpls = v;
	s->tracers = t;
	e->refs++;
	e->traces++;
	return v;
}

/* Waits (s->mu held) until v is traced or has failed, or w says stop:
 * 0, or -ECANCELED with the wait given up. */
static int trace_wait(struct lmd_scenes *s, struct vpl_entry *v, const struct lmd_scene_wait *w)
{
	while (!v->set && !v->failed) {
		if (w && w->cancelled && w->cancelled(w->ud)) {
			v->refs--; /* the tracer's next poll sees whether anyone is left */
			return -ECANCELED;
		}
		lmd_scenes_wait_slice(&s->vpl_cv, &s->mu);
		if (w && w->progress && !v->set && !v->failed) {
			double f = v->fraction;
			pthread_mutex_unlock(&s->mu); /* the job's own lock is taken inside */
			w->progress(w->ud, f);
			pthread_mutex_lock(&s->mu);
		}
	}
	return 0;
}

int lmd_scene_ref_vpls(struct lmd_scenes *s, struct lmd_scene_ref *r, size_t count,
		       uint64_t seed, const struct lmd_scene_wait *w, const struct lm_vpl_set **out,
		       int *cached, char *err, size_t errlen)
{
	struct entry *e = r->e;
	struct vpl_entry *v;
	*cached = 1;
	if (r->v) {
		*out = r->v->set;
		return 0;
	}
	*out = NULL;
	pthread_mutex_lock(&s->mu);
	for (v = e->vpls; v; v = v->next)
		if (v->count == count && v->seed == seed)
			break;
	if (v) {
		v->refs++;
	} else if ((v = trace_start(s, e, count, seed, err, errlen)) != NULL) {
		*cached = 0;
	} else {
		pthread_mutex_unlock(&s->mu);
		return -ENOMEM;
	}
	int rc = trace_wait(s, v, w);
	if (rc == 0 && v->failed) {
		lm_seterr(err, errlen, "%s", v->err);
		if (--v->refs == 0)
			free(v); /* unlinked by its tracer */
		rc = -EINVAL;
	} else if (rc == 0) {
		v->last_used = ++s->clock;
		r->v = v;
		*out = v->set;
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

void lmd_scenes_vpls_stop(struct lmd_scenes *s)
{
	pthread_mutex_lock(&s->mu);
	for (;;) {
		tracers_reap(s);
		if (!s->tracers)
			break;
		pthread_cond_wait(&s->vpl_cv, &s->mu);
	}
	pthread_mutex_unlock(&s->mu);
}
