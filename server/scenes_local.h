/* scenes_local.h -- what scenes.c (the registry) and scenes_vpls.c (its
 * VPL-set cache and the threads that trace it) share about its insides;
 * other files go through scenes.h.
 *
 * Locks: s->mu guards the lists, refcounts, byte totals, LRU stamps and
 * every vpl_entry field; e->load_mu serialises loading one entry (never
 * taken while holding s->mu, which is taken inside it). */
#ifndef LMD_SCENES_LOCAL_H
#define LMD_SCENES_LOCAL_H

#include "scenes.h"

#include <pthread.h>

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

struct entry {
	struct entry *next;
	char id[64], name[128];
	int upload, deleted;
	void *glb;           /* uploads: the file, kept for reloads */
	size_t glb_len;
	pthread_mutex_t load_mu;
	/* under s->mu: */
	struct lm_scene *scene;
	struct lm_bvh *bvh;
	size_t bytes;        /* scene + BVH estimate */
	size_t ntris;
	json_t *lights;      /* what lights it, kept from its first load (NULL before) */
	float dmin;          /* its default clamping distance, from its first load (0 before) */
	int frames;          /* its animation's frames (1: none), from its first load (0 before) */
	uint64_t generation;
	int refs;            /* refs from lmd_scene_ref, and one per running trace */
	uint64_t last_used;
	struct vpl_entry *vpls;
	int traces;          /* trace threads running for it */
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
};

/* scenes.c, s->mu held: frees least recently used unreferenced parts
 * until the budget fits; frees an entry and everything it holds. */
void lmd_scenes_evict_locked(struct lmd_scenes *s);
void lmd_scenes_entry_free_locked(struct lmd_scenes *s, struct entry *e);

/* scenes_vpls.c: the cache's condition variable set up (0 or an errno),
 * and, at the registry's end, every trace thread waited for and joined
 * (no job waits by then, so each stops at its next batch). */
int lmd_scenes_vpls_init(struct lmd_scenes *s);
void lmd_scenes_vpls_stop(struct lmd_scenes *s);

#endif
