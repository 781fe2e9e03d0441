/* scenes.h -- the daemon's resident scene registry.
 *
 * Entries: the built-in library (id = the name, loaded from libdir on first
 * use) and uploads (.glb bodies, id "u-N", validated by loading them on
 * upload; the bytes stay so an evicted upload can be reloaded).  A resident
 * entry holds the lm_scene, its Embree BVH and a cache of VPL sets keyed by
 * (count, seed).  Render threads keep their own GL oracles per scene and
 * ask lmd_scenes_current() whether a scene generation is still resident.
 *
 * Memory: every resident part is counted (lmd_scene_bytes); after each
 * load or VPL trace the least recently used unreferenced parts (whole
 * scenes, or VPL sets) are dropped until the total fits the budget.  A
 * scene or VPL set a job has acquired is never dropped, so the total may
 * exceed the budget while jobs hold more than it.
 *
 * Threads: every function is thread-safe.  Loads and VPL traces run with
 * the registry lock released, each on a thread of its own (scenes_load.c,
 * scenes_vpls.c): one load of an entry at a time, shared by every job
 * asking for it meanwhile.
 */
#ifndef LMD_SCENES_H
#define LMD_SCENES_H

#include <stddef.h>
#include <stdint.h>
#include <jansson.h>

struct lm_scene;
struct lm_bvh;
struct lm_vpl_set;
struct lmd_scenes;
struct lmd_scene_ref;

struct lmd_scenes_config {
	const char *libdir;     /* NULL: the build's scene folder */
	size_t memory_budget;   /* bytes; 0: unlimited */
	size_t max_uploads;     /* 0: 64 */
	const char *id_prefix;  /* uploads are "u-PREFIX-N" (a run's random part,
				 * so ids never repeat across restarts); NULL: "u-N" */
};

struct lmd_scenes *lmd_scenes_create(const struct lmd_scenes_config *c);
/* Frees everything; no ref may be outstanding. */
void lmd_scenes_destroy(struct lmd_scenes *s);

/* Loads a .glb from memory.  On success writes the new id into id and
 * returns 0, with err holding what was loaded with a problem (an image
 * not decoded: lm_scene's warning), "" when nothing, and logged; on a bad
 * file returns -EINVAL with the loader's message in err; -ENOSPC when
 * max_uploads are stored. */
int lmd_scenes_upload(struct lmd_scenes *s, const void *glb, size_t len, const char *name,
		      char *id, size_t idlen, char *err, size_t errlen);
/* The same with a given id (the farm: an upload another node took). */
int lmd_scenes_upload_as(struct lmd_scenes *s, const void *glb, size_t len, const char *name,
			 const char *want_id, char *id, size_t idlen, char *err, size_t errlen);
/* Removes an upload (it is freed when the last job using it ends).
 * Returns 0, -ENOENT, or -EPERM for a library scene. */
int lmd_scenes_delete(struct lmd_scenes *s, const char *id);
/* 1 if id names a library scene or a stored upload. */
int lmd_scenes_exists(struct lmd_scenes *s, const char *id);
/* The scene's default clamping distance (lm_scene_default_dmin) once it
 * has been loaded, even if evicted since; 0 before its first load or for
 * an unknown id. */
float lmd_scenes_default_dmin(struct lmd_scenes *s, const char *id);
/* The scene's animation frames (1 for a still scene) once it has been
 * loaded, even if evicted since; 0 before its first load or for an
 * unknown id. */
int lmd_scenes_frames(struct lmd_scenes *s, const char *id);

/* How a job waits for its scene's load or its VPL set: cancelled(ud) is
 * asked every 50 ms and non-zero ends the wait; progress(ud, fraction) is
 * told the share of the VPL set traced meanwhile (0..1; a load tells
 * none).  Either may be NULL. */
struct lmd_scene_wait {
	int (*cancelled)(void *ud);
	void (*progress)(void *ud, double fraction);
	void *ud;
};
/* Pins the scene into *out, loading it and building its BVH if it is not
 * resident.  A load runs on a thread of its own (scenes_load.c), which
 * every job asking for the scene meanwhile waits for: a job that stops
 * waiting (w says cancelled) returns at once while the load goes on, and
 * a load no job waits for any more still finishes and keeps the scene
 * (resident, evictable as any) -- one such load at a time: past that it
 * is given up, and the next job asking for the scene loads it anew.
 * Returns 0 with a ref the caller ends with lmd_scenes_release,
 * -ECANCELED (nothing pinned), or -ENOENT / -EINVAL (the load's error,
 * told to every job that waited for it) /
 * -ENOMEM with err set.  w may be NULL: wait until the load ends. */
int lmd_scenes_acquire(struct lmd_scenes *s, const char *id, const struct lmd_scene_wait *w,
		       struct lmd_scene_ref **out, char *err, size_t errlen);
const struct lm_scene *lmd_scene_ref_scene(const struct lmd_scene_ref *r);
const struct lm_bvh *lmd_scene_ref_bvh(const struct lmd_scene_ref *r);
/* A number unique to this load of the scene (changes when reloaded). */
uint64_t lmd_scene_ref_generation(const struct lmd_scene_ref *r);
/* The VPL set for (count, seed) with the scene's own sky, pinned by this
 * ref (one set per ref) into *out.  A set not cached is traced on a
 * thread of its own, which every job asking for it meanwhile waits for:
 * a job that stops waiting (cancelled) returns at once while the trace
 * goes on for the others, and a trace no job waits for any more stops at
 * its next batch and is dropped (the next job traces it again).  Returns
 * 0, -ECANCELED (w said so; nothing pinned), or -EINVAL / -ENOMEM with
 * err set.  *cached says whether the set was cached or being traced for
 * another job already. */
int lmd_scene_ref_vpls(struct lmd_scenes *s, struct lmd_scene_ref *r, size_t count,
		       uint64_t seed, const struct lmd_scene_wait *w, const struct lm_vpl_set **out,
		       int *cached, char *err, size_t errlen);
void lmd_scenes_release(struct lmd_scenes *s, struct lmd_scene_ref *r);

/* 1 while the scene load numbered generation is resident. */
int lmd_scenes_current(struct lmd_scenes *s, uint64_t generation);

/* [{"id", "name", "source": "library"|"upload", "resident", "loading", "bytes",
 *   "triangles", "vpl_sets", "vpl_traces", "in_use", "lights": {"point",
 *   "spot", "directional", "emissive_triangles", "sun", "sky"}}, ...]; a
 * new reference.  loading: a load of it runs; vpl_sets counts the traced
 * sets cached, vpl_traces the traces running.  triangles is 0 and lights absent until the scene's
 * first load. */
json_t *lmd_scenes_list(struct lmd_scenes *s);
/* Resident bytes, resident scene count, evictions so far. */
void lmd_scenes_stats(struct lmd_scenes *s, size_t *bytes, size_t *resident,
		      size_t *evictions);

#endif
