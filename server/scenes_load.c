/* scenes_load.c -- the scene registry's loads; see scenes.h
 * (lmd_scenes_acquire) and scenes_local.h.
 *
 * A scene not resident is loaded (its .glb parsed, its Embree BVH built)
 * on a thread of its own, never on a job's thread, so that several jobs
 * can wait for one load and any of them can stop waiting: a job's cancel
 * ends its wait within a slice (50 ms), and the load goes on.  A load
 * that no job waits for any more (an orphan) still finishes and keeps the
 * scene, resident and evictable as any: it costs what the upload itself
 * cost to check, and the job cancelled, or the next one, finds it loaded.
 * But only MAX_ORPHANS of them run on at once: past that, the load just
 * left is given up (its BVH build stops, as at shutdown), so that
 * submitting and cancelling jobs on many scenes cannot run more loads at
 * once than the job threads and MAX_ORPHANS; a job asking for the scene
 * meanwhile takes the load back, or loads anew once it has given up.  A
 * failed load tells its message to every job that waited for it (each
 * job asking later tries again).  The thread pins the entry (one e->refs)
 * until it ends, so neither eviction nor a DELETE frees it underneath.
 *
 * At the registry's end (daemon shutdown) the threads are joined, not
 * detached: s->stopping gives up a BVH build under way (Embree's progress
 * monitor, lm_bvh_create_poll) and the BVH not yet started, so the join
 * waits out at most the parse (about a third of a 2M triangle load).
 *
 * Owns: the load threads (s->loads), joined by the next load to start and
 * by lmd_scenes_loads_stop.
 */
#include "scenes_local.h"
#include "bvh.h"
#include "log.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* Loads no job waits for that still run on. */
#define MAX_ORPHANS 1

struct scene_load {
	struct scene_load *next;
	pthread_t tid;
	struct lmd_scenes *s;
	struct entry *e;
	/* under s->mu: */
	int waiters;            /* jobs waiting for it */
	int orphan;             /* none waits and it runs on: counted in s->orphan_loads */
	int done;               /* the thread is past its last use of s and e */
	int failed;             /* done without a scene: why in err */
	int gave_up;            /* failed because no job waited (give_up) */
	char err[1024];
	atomic_int give_up;     /* set under s->mu, read by the BVH build's poll */
	atomic_int abandoned;   /* the thread acted on give_up: no scene comes */
};

int lmd_scenes_loads_init(struct lmd_scenes *s)
{
	return lmd_scenes_cond_init(&s->load_cv);
}

/* The BVH build's poll: the registry ends, or the load is given up
 * (then abandoned for good: a job taking it back later loads anew). */
static int load_stopping(void *ud)
{
	struct scene_load *l = ud;
	if (atomic_load(&l->s->stopping))
		return 1;
	if (!atomic_load(&l->give_up))
		return 0;
	atomic_store(&l->abandoned, 1);
	return 1;
}

/* The load's end, s->mu held: the scene made resident, or why not kept
 * for the jobs waiting; the thread's pin dropped. */
static void load_end(struct scene_load *l, struct lm_scene *sc, struct lm_bvh *bvh, double t0)
{
	struct lmd_scenes *s = l->s;
	struct entry *e = l->e;
	if (bvh) {
		lmd_scenes_entry_fill(e, sc, bvh);
		e->generation = s->next_generation++;
		e->last_used = ++s->clock;
		s->bytes += e->bytes;
		lmd_log(LMD_LOG_INFO, "scene loaded",
			"scene=%s triangles=%zu bytes=%zu seconds=%.3f waiting=%d", e->id, sc->ntris,
			e->bytes, lm_now() - t0, l->waiters);
		if (sc->warning[0])
			lmd_log(LMD_LOG_WARN, "scene loaded with a problem", "scene=%s problem=\"%s\"",
				e->id, sc->warning);
	} else {
		lm_scene_free(sc);
		l->failed = 1;
		l->gave_up = atomic_load(&l->abandoned);
		if (l->gave_up)
			snprintf(l->err, sizeof(l->err), "given up: no job waited for it and %d "
				 "other load%s ran for no job", MAX_ORPHANS, MAX_ORPHANS > 1 ? "s" : "");
		lmd_log(LMD_LOG_WARN, "scene load failed", "scene=%s seconds=%.3f waiting=%d "
			"error=\"%s\"", e->id, lm_now() - t0, l->waiters, l->err);
	}
	if (l->orphan)
		s->orphan_loads--;
	l->orphan = 0;
	e->load = NULL;
	if (--e->refs == 0 && e->deleted)
		lmd_scenes_entry_free_locked(s, e);
	else
		lmd_scenes_evict_locked(s);
}

static void *load_main(void *arg)
{
	struct scene_load *l = arg;
	struct lmd_scenes *s = l->s;
	struct entry *e = l->e;
	char err[sizeof(l->err)] = "";
	double t0 = lm_now();
	/* e's id, name and file stay as they are while this thread pins it */
	struct lm_scene *sc =
		e->upload ? lm_scene_load_memory_max(e->glb, e->glb_len, e->name, s->budget, err,
						     sizeof(err))
			  : lm_scene_open(e->id, s->has_libdir ? s->libdir : NULL, err, sizeof(err));
	struct lm_bvh *bvh = NULL;
	if (sc && atomic_load(&s->stopping))
		lm_seterr(err, sizeof(err), "the daemon shut down while the scene was loaded");
	else if (sc && !load_stopping(l))
		bvh = lm_bvh_create_poll(sc, load_stopping, l, err, sizeof(err));
	pthread_mutex_lock(&s->mu);
	snprintf(l->err, sizeof(l->err), "%s", err);
	load_end(l, sc, bvh, t0);
	l->done = 1;
	pthread_cond_broadcast(&s->load_cv);
	pthread_mutex_unlock(&s->mu);
	return NULL;
}

/* Joins and frees the loads that are done and that no job waits on any
 * more (s->mu held: a done one no longer needs it). */
static void loads_reap(struct lmd_scenes *s)
{
	for (struct scene_load **p = &s->loads; *p;) {
		struct scene_load *l = *p;
		if (!l->done || l->waiters) {
			p = &l->next;
			continue;
		}
		pthread_join(l->tid, NULL);
		*p = l->next;
		free(l);
	}
}

/* e's load started (s->mu held), or NULL with err set. */
static struct scene_load *load_start(struct lmd_scenes *s, struct entry *e, char *err,
				     size_t errlen)
{
	loads_reap(s);
	struct scene_load *l = calloc(1, sizeof(*l));
	if (!l) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	*l = (struct scene_load){ .next = s->loads, .s = s, .e = e };
	int rc = pthread_create(&l->tid, NULL, load_main, l);
	if (rc) {
		lm_seterr(err, errlen, "cannot start loading scene '%s': %s", e->id, strerror(rc));
		free(l);
		return NULL;
	}
	s->loads = l;
	e->load = l;
	e->refs++;
	return l;
}

/* Waits (s->mu held) until l is done or w says stop: 0, or -ECANCELED. */
static int load_wait(struct lmd_scenes *s, struct scene_load *l, const struct lmd_scene_wait *w)
{
	while (!l->done) {
		if (w && w->cancelled && w->cancelled(w->ud))
			return -ECANCELED;
		lmd_scenes_wait_slice(&s->load_cv, &s->mu);
	}
	return 0;
}

/* A job waits on l (s->mu held): an orphan taken back. */
static void load_join(struct lmd_scenes *s, struct scene_load *l)
{
	l->waiters++;
	if (l->orphan)
		s->orphan_loads--;
	l->orphan = 0;
	atomic_store(&l->give_up, 0); /* too late once abandoned: then loaded anew */
}

/* A job stops waiting on l (s->mu held): the last one leaves it an
 * orphan, or gives it up past MAX_ORPHANS. */
static void load_leave(struct lmd_scenes *s, struct scene_load *l)
{
	if (--l->waiters || l->done) /* a done one: the next load to start joins it */
		return;
	if (s->orphan_loads < MAX_ORPHANS) {
		l->orphan = 1;
		s->orphan_loads++;
	} else {
		atomic_store(&l->give_up, 1);
	}
}

int lmd_scenes_load_locked(struct lmd_scenes *s, struct entry *e,
			   const struct lmd_scene_wait *w, char *err, size_t errlen)
{
	for (;;) {
		struct scene_load *l = e->load ? e->load : load_start(s, e, err, errlen);
		if (!l)
			return -ENOMEM;
		load_join(s, l);
		int rc = load_wait(s, l, w);
		load_leave(s, l); /* l stays listed while s->mu is held */
		if (rc == 0 && l->gave_up)
			continue; /* given up before this job came: load it anew */
		if (rc == 0 && l->failed) {
			lm_seterr(err, errlen, "%s", l->err);
			rc = -EINVAL;
		}
		return rc;
	}
}

void lmd_scenes_loads_stop(struct lmd_scenes *s)
{
	atomic_store(&s->stopping, 1);
	pthread_mutex_lock(&s->mu);
	for (;;) {
		loads_reap(s);
		if (!s->loads)
			break;
		pthread_cond_wait(&s->load_cv, &s->mu);
	}
	pthread_mutex_unlock(&s->mu);
}
