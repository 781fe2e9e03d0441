/* scenes_local.h -- what scenes.c (the registry), scenes_load.c (the
 * threads that load its scenes) and scenes_vpls.c (its VPL-set cache and
 * the threads that trace it) share about its insides; other files go
 * through scenes.h.
 *
 * Locks: s->mu guards the lists, refcounts, byte totals, LRU stamps, every
 * vpl_entry field and every scene_load field but the thread's own; no
 * lock is held while a scene is loaded or a set traced. */
#ifndef LMD_SCENES_LOCAL_H
#define LMD_SCENES_LOCAL_H

#include "scenes.h"

#include <pthread.h>
#include <stdatomic.h>

/* One VPL set of an entry, keyed by (count, seed).  While it is traced
 * set is NULL and refs counts the jobs waiting for it; once traced, the
 * jobs holding it.  A trace no job waits for any more is unlinked and
 * dropped by its thread; one that failed is unlinked, and freed by the
 * last job to read why. */
struct vpl_entry {
	struct vpl_entry *next;
	size_t count;
	uint64_t seed;
	struct lm_vpl_set *set; /* NULL while traced */
	int refs;
	uint64_t last_used;
	size_t bytes;
	double fraction;        /* while traced: the share done */
	int failed;             /* the trace ended without a set: why in err */
	char err[256];
};

/* A thread loading one entry (scenes_load.c), listed in s->loads until
 * joined: by the next load to start once it is done and no job waits on
 * it any more, and by lmd_scenes_loads_stop. */
struct scene_load;

struct entry {
	struct entry *next;
	char id[64], name[128];
	int upload, deleted;
	void *glb;           /* uploads: the file, kept for reloads */
	size_t glb_len;
	/* under s->mu: */
	struct lm_scene *scene;
	struct lm_bvh *bvh;
	size_t bytes;        /* scene + BVH estimate */
	size_t ntris;
	json_t *lights;      /* what lights it, kept from its first load (NULL before) */
	float dmin;          /* its default clamping distance, from its first load (0 before) */
	int frames;          /* its animation's frames (1: none), from its first load (0 before) */
	uint64_t generation;
	int refs;            /* refs from lmd_scene_ref, one per running trace, one
			      * while it is loaded */
	uint64_t last_used;
	struct vpl_entry *vpls;
	int traces;          /* trace threads running for it */
	struct scene_load *load; /* its load running, NULL when none */
};

struct lmd_scene_ref {
	struct entry *e;
	struct vpl_entry *v;
};

/* A thread tracing one VPL set (scenes_vpls.c); joined once done. */
struct vpl_tracer;

struct lmd_scenes {
	pthread_mutex_t mu;
	struct entry *entries;
	char libdir[1024];
	int has_libdir;
	size_t budget, max_uploads, nuploads;
	size_t bytes, evictions;
	size_t upload_bytes;    /* stored .glb files, counted in bytes too */
	uint64_t clock, next_generation, next_upload;
	char id_prefix[24];     /* "PREFIX-" or "" */
	pthread_cond_t vpl_cv;  /* (CLOCK_MONOTONIC) a trace ended */
	struct vpl_tracer *tracers;
	pthread_cond_t load_cv; /* (CLOCK_MONOTONIC) a load ended */
	struct scene_load *loads;
	int orphan_loads;       /* loads running that no job waits for */
	atomic_int stopping;    /* the registry ends: a load gives its BVH build up */
};

/* scenes.c, s->mu held: frees least recently used unreferenced parts
 * until the budget fits; frees an entry and everything it holds. */
void lmd_scenes_evict_locked(struct lmd_scenes *s);
void lmd_scenes_entry_free_locked(struct lmd_scenes *s, struct entry *e);
/* scenes.c: e takes the loaded scene and BVH (its counts, lights, dmin,
 * frames and bytes set; s's totals and e's generation left to the
 * caller).  s->mu held, or e not listed yet. */
void lmd_scenes_entry_fill(struct entry *e, struct lm_scene *sc, struct lm_bvh *bvh);

/* scenes_load.c: the condition variable set up (0 or an errno); e made
 * resident, waited for until w says cancelled (s->mu held, e pinned by
 * the caller: 0, -ECANCELED, or -EINVAL / -ENOMEM with err set); and, at
 * the registry's end, every load thread joined (a BVH build under way is
 * given up: s->stopping). */
int lmd_scenes_loads_init(struct lmd_scenes *s);
int lmd_scenes_load_locked(struct lmd_scenes *s, struct entry *e,
			   const struct lmd_scene_wait *w, char *err, size_t errlen);
void lmd_scenes_loads_stop(struct lmd_scenes *s);

/* scenes.c: a condition variable on the monotonic clock (0 or an
 * errno), and one slice of a job's wait on one (mu held): a waiting job
 * looks at its cancel this often, LMD_SCENES_WAIT_SLICE seconds. */
#define LMD_SCENES_WAIT_SLICE 0.05
int lmd_scenes_cond_init(pthread_cond_t *cv);
void lmd_scenes_wait_slice(pthread_cond_t *cv, pthread_mutex_t *mu);

/* scenes_vpls.c: the cache's condition variable set up (0 or an errno),
 * and, at the registry's end, every trace thread waited for and joined
 * (no job waits by then, so each stops at its next batch). */
int lmd_scenes_vpls_init(struct lmd_scenes *s);
void lmd_scenes_vpls_stop(struct lmd_scenes *s);

#endif
