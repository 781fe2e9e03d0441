/* scenes.c -- the resident scene registry; see scenes.h.
 *
 * Owns: the entry list (library names and uploads), each entry's lm_scene,
 * lm_bvh (loaded by scenes_load.c) and VPL sets (traced by scenes_vpls.c).
 * The structures and locks: scenes_local.h.  Eviction runs under s->mu
 * and only frees unreferenced parts.
 */
#include "scenes.h"
#include "scenes_local.h"
#include "anim.h"
#include "bvh.h"
#include "log.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* {"point", "spot", "directional", "emissive_triangles", "sun", "sky"}:
 * the counts a scenes list shows; NULL when out of memory. */
static json_t *lights_json(const struct lm_scene *sc)
{
	json_int_t n[3] = { 0, 0, 0 };
	for (size_t i = 0; i < sc->nlights; i++)
		if ((unsigned)sc->lights[i].type < 3)
			n[sc->lights[i].type]++;
	return json_pack("{s:I, s:I, s:I, s:I, s:b, s:b}", "point", n[LM_LIGHT_POINT], "spot",
			 n[LM_LIGHT_SPOT], "directional", n[LM_LIGHT_DIRECTIONAL],
			 "emissive_triangles", (json_int_t)sc->nemissive, "sun", sc->sky.has_sun,
			 "sky", sc->sky.has_sky);
}

void lmd_scenes_entry_fill(struct entry *e, struct lm_scene *sc, struct lm_bvh *bvh)
{
	e->scene = sc;
	e->bvh = bvh;
	e->ntris = sc->ntris;
	if (!e->lights) /* kept from its first load */
		e->lights = lights_json(sc);
	e->dmin = lm_scene_default_dmin(sc);
	e->frames = sc->anim ? sc->anim->frames : 1;
	e->bytes = lm_scene_bytes(sc);
}

static struct entry *entry_new(const char *id, const char *name)
{
	struct entry *e = calloc(1, sizeof(*e));
	if (!e)
		return NULL;
	snprintf(e->id, sizeof(e->id), "%s", id);
	snprintf(e->name, sizeof(e->name), "%s", name);
	return e;
}

static void vpl_free_all(struct lmd_scenes *s, struct entry *e)
{
	while (e->vpls) {
		struct vpl_entry *v = e->vpls;
		e->vpls = v->next;
		s->bytes -= v->bytes;
		lm_vpl_set_free(v->set);
		free(v);
	}
}

/* Drops the resident parts of e (s->mu held, e unreferenced). */
static void unload(struct lmd_scenes *s, struct entry *e)
{
	vpl_free_all(s, e);
	lm_bvh_destroy(e->bvh);
	lm_scene_free(e->scene);
	e->bvh = NULL;
	e->scene = NULL;
	s->bytes -= e->bytes;
	e->bytes = 0;
	e->generation = 0;
}

void lmd_scenes_entry_free_locked(struct lmd_scenes *s, struct entry *e)
{
	unload(s, e);
	if (e->upload && e->glb) {
		s->bytes -= e->glb_len;
		s->upload_bytes -= e->glb_len;
	}
	json_decref(e->lights);
	free(e->glb);
	free(e);
}

void lmd_scenes_evict_locked(struct lmd_scenes *s)
{
	while (s->budget && s->bytes > s->budget) {
		struct entry *best_e = NULL;
		struct vpl_entry *best_v = NULL, **best_link = NULL;
		uint64_t best = UINT64_MAX;
		for (struct entry *e = s->entries; e; e = e->next) {
			if (!e->scene)
				continue;
			if (e->refs == 0 && e->last_used < best) {
				best = e->last_used;
				best_e = e;
				best_v = NULL;
			}
			for (struct vpl_entry **l = &e->vpls; *l; l = &(*l)->next)
				if ((*l)->set && (*l)->refs == 0 && (*l)->last_used < best) {
					best = (*l)->last_used;
					best_e = NULL;
					best_v = *l;
					best_link = l;
				}
		}
		if (best_v) {
			*best_link = best_v->next;
			s->bytes -= best_v->bytes;
			lm_vpl_set_free(best_v->set);
			free(best_v);
		} else if (best_e) {
			lmd_log(LMD_LOG_INFO, "scene evicted", "scene=%s bytes=%zu", best_e->id,
				best_e->bytes);
			unload(s, best_e);
		} else {
			break; /* everything left is in use */
		}
		s->evictions++;
	}
}

struct lmd_scenes *lmd_scenes_create(const struct lmd_scenes_config *c)
{
	struct lmd_scenes *s = calloc(1, sizeof(*s));
	if (!s)
		return NULL;
	if (lmd_scenes_vpls_init(s) != 0) {
		free(s);
		return NULL;
	}
	if (lmd_scenes_loads_init(s) != 0) {
		pthread_cond_destroy(&s->vpl_cv);
		free(s);
		return NULL;
	}
	pthread_mutex_init(&s->mu, NULL);
	if (c->libdir) {
		snprintf(s->libdir, sizeof(s->libdir), "%s", c->libdir);
		s->has_libdir = 1;
	}
	s->budget = c->memory_budget;
	s->max_uploads = c->max_uploads ? c->max_uploads : 64;
	s->next_generation = 1;
	s->next_upload = 1;
	if (c->id_prefix)
		snprintf(s->id_prefix, sizeof(s->id_prefix), "%.16s-", c->id_prefix);
	struct entry **tail = &s->entries;
	for (const char *const *n = lm_scene_library(); n && *n; n++) {
		struct entry *e = entry_new(*n, *n);
		if (!e)
			continue;
		*tail = e;
		tail = &e->next;
	}
	return s;
}

void lmd_scenes_destroy(struct lmd_scenes *s)
{
	if (!s)
		return;
	lmd_scenes_loads_stop(s);
	lmd_scenes_vpls_stop(s);
	while (s->entries) {
		struct entry *e = s->entries;
		s->entries = e->next;
		lmd_scenes_entry_free_locked(s, e);
	}
	pthread_cond_destroy(&s->vpl_cv);
	pthread_cond_destroy(&s->load_cv);
	pthread_mutex_destroy(&s->mu);
	free(s);
}

static struct entry *find(struct lmd_scenes *s, const char *id)
{
	for (struct entry *e = s->entries; e; e = e->next)
		if (!strcmp(e->id, id))
			return e;
	return NULL;
}

int lmd_scenes_upload(struct lmd_scenes *s, const void *glb, size_t len, const char *name,
		      char *id, size_t idlen, char *err, size_t errlen)
{
	return lmd_scenes_upload_as(s, glb, len, name, NULL, id, idlen, err, errlen);
}

/* Whether one more upload of len bytes may be stored: 0, or -ENOSPC
 * with err set. */
static int upload_room(struct lmd_scenes *s, size_t len, char *err, size_t errlen)
{
	pthread_mutex_lock(&s->mu);
	int full = s->nuploads >= s->max_uploads;
	size_t stored = s->upload_bytes;
	pthread_mutex_unlock(&s->mu);
	if (full) {
		lm_seterr(err, errlen, "at most %zu uploaded scenes are stored", s->max_uploads);
		return -ENOSPC;
	}
	/* the stored files cannot be evicted: they count in the budget */
	if (s->budget && stored + len > s->budget) {
		lm_seterr(err, errlen,
			  "storing %zu more bytes would put uploads at %zu bytes, over the memory "
			  "budget of %zu (--memory-budget); delete an upload first",
			  len, stored + len, s->budget);
		return -ENOSPC;
	}
	return 0;
}

/* A new upload entry (not listed yet) for the file and its loaded scene
 * and BVH, which it takes; NULL when out of memory (both freed). */
static struct entry *upload_entry(struct lmd_scenes *s, const void *glb, size_t len,
				  const char *name, struct lm_scene *sc, struct lm_bvh *bvh)
{
	struct entry *e = entry_new("", name);
	if (e)
		e->glb = malloc(len ? len : 1);
	if (!e || !e->glb) {
		if (e)
			lmd_scenes_entry_free_locked(s, e);
		lm_bvh_destroy(bvh);
		lm_scene_free(sc);
		return NULL;
	}
	memcpy(e->glb, glb, len);
	e->glb_len = len;
	e->upload = 1;
	lmd_scenes_entry_fill(e, sc, bvh);
	return e;
}

int lmd_scenes_upload_as(struct lmd_scenes *s, const void *glb, size_t len, const char *name,
			 const char *want_id, char *id, size_t idlen, char *err, size_t errlen)
{
	char ebuf[512];
	int rc = upload_room(s, len, err, errlen);
	if (rc)
		return rc;
	/* its node graph is costed before anything is instanced */
	struct lm_scene *sc = lm_scene_load_memory_max(glb, len, name, s->budget, ebuf,
						       sizeof(ebuf));
	if (!sc) {
		lm_seterr(err, errlen, "invalid glTF: %s", ebuf);
		return -EINVAL;
	}
	struct lm_bvh *bvh = lm_bvh_create(sc, ebuf, sizeof(ebuf));
	if (!bvh) {
		lm_seterr(err, errlen, "BVH: %s", ebuf);
		lm_scene_free(sc);
		return -EINVAL;
	}
	/* loaded, but not all of it: the caller says so in its reply */
	if (sc->warning[0])
		lmd_log(LMD_LOG_WARN, "scene uploaded with a problem", "name=\"%s\" problem=\"%s\"",
			name, sc->warning);
	lm_seterr(err, errlen, "%s", sc->warning);
	struct entry *e = upload_entry(s, glb, len, name, sc, bvh);
	if (!e) {
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	pthread_mutex_lock(&s->mu);
	if (want_id)
		snprintf(e->id, sizeof(e->id), "%s", want_id);
	else
		snprintf(e->id, sizeof(e->id), "u-%s%llu", s->id_prefix,
			 (unsigned long long)s->next_upload++);
	e->generation = s->next_generation++;
	e->last_used = ++s->clock;
	s->bytes += e->bytes + len;
	s->upload_bytes += len;
	s->nuploads++;
	struct entry **tail = &s->entries;
	while (*tail)
		tail = &(*tail)->next;
	*tail = e;
	snprintf(id, idlen, "%s", e->id);
	lmd_scenes_evict_locked(s);
	pthread_mutex_unlock(&s->mu);
	return 0;
}

int lmd_scenes_delete(struct lmd_scenes *s, const char *id)
{
	int rc = 0;
	pthread_mutex_lock(&s->mu);
	struct entry **l = &s->entries;
	while (*l && strcmp((*l)->id, id))
		l = &(*l)->next;
	struct entry *e = *l;
	if (!e) {
		rc = -ENOENT;
	} else if (!e->upload) {
		rc = -EPERM;
	} else {
		*l = e->next;
		s->nuploads--;
		e->deleted = 1;
		if (e->refs == 0)
			lmd_scenes_entry_free_locked(s, e);
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

int lmd_scenes_exists(struct lmd_scenes *s, const char *id)
{
	pthread_mutex_lock(&s->mu);
	int r = find(s, id) != NULL;
	pthread_mutex_unlock(&s->mu);
	return r;
}

float lmd_scenes_default_dmin(struct lmd_scenes *s, const char *id)
{
	pthread_mutex_lock(&s->mu);
	struct entry *e = find(s, id);
	float d = e ? e->dmin : 0;
	pthread_mutex_unlock(&s->mu);
	return d;
}

int lmd_scenes_frames(struct lmd_scenes *s, const char *id)
{
	pthread_mutex_lock(&s->mu);
	struct entry *e = find(s, id);
	int n = e ? e->frames : 0;
	pthread_mutex_unlock(&s->mu);
	return n;
}

int lmd_scenes_acquire(struct lmd_scenes *s, const char *id, const struct lmd_scene_wait *w,
		       struct lmd_scene_ref **out, char *err, size_t errlen)
{
	struct lmd_scene_ref *r = calloc(1, sizeof(*r));
	*out = NULL;
	if (!r) {
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	pthread_mutex_lock(&s->mu);
	struct entry *e = find(s, id);
	if (!e) {
		pthread_mutex_unlock(&s->mu);
		lm_seterr(err, errlen, "scene: unknown scene '%s'", id);
		free(r);
		return -ENOENT;
	}
	e->refs++; /* pins it: evict() and delete leave it alone */
	e->last_used = ++s->clock;
	r->e = e;
	int rc = e->scene ? 0 : lmd_scenes_load_locked(s, e, w, err, errlen);
	pthread_mutex_unlock(&s->mu);
	if (rc) {
		lmd_scenes_release(s, r);
		return rc;
	}
	*out = r;
	return 0;
}

const struct lm_scene *lmd_scene_ref_scene(const struct lmd_scene_ref *r)
{
	return r->e->scene;
}

const struct lm_bvh *lmd_scene_ref_bvh(const struct lmd_scene_ref *r)
{
	return r->e->bvh;
}

uint64_t lmd_scene_ref_generation(const struct lmd_scene_ref *r)
{
	return r->e->generation;
}

void lmd_scenes_release(struct lmd_scenes *s, struct lmd_scene_ref *r)
{
	if (!r)
		return;
	pthread_mutex_lock(&s->mu);
	if (r->v)
		r->v->refs--;
	struct entry *e = r->e;
	if (--e->refs == 0 && e->deleted)
		lmd_scenes_entry_free_locked(s, e);
	else
		lmd_scenes_evict_locked(s);
	pthread_mutex_unlock(&s->mu);
	free(r);
}

int lmd_scenes_current(struct lmd_scenes *s, uint64_t generation)
{
	int r = 0;
	pthread_mutex_lock(&s->mu);
	for (struct entry *e = s->entries; e && !r; e = e->next)
		r = e->scene && e->generation == generation;
	pthread_mutex_unlock(&s->mu);
	return r;
}

json_t *lmd_scenes_list(struct lmd_scenes *s)
{
	json_t *a = json_array();
	pthread_mutex_lock(&s->mu);
	for (struct entry *e = s->entries; e; e = e->next) {
		size_t nv = 0, bytes = e->bytes;
		for (struct vpl_entry *v = e->vpls; v; v = v->next)
			if (v->set)
				nv++, bytes += v->bytes;
		json_t *o = json_pack("{s:s, s:s, s:s, s:b, s:b, s:I, s:I, s:I, s:i, s:i}", "id",
				      e->id, "name", e->name, "source",
				      e->upload ? "upload" : "library", "resident", e->scene != NULL,
				      "loading", e->load != NULL, "bytes", (json_int_t)bytes,
				      "triangles", (json_int_t)e->ntris, "vpl_sets", (json_int_t)nv,
				      "vpl_traces", e->traces,
				      "in_use", e->refs - e->traces - (e->load != NULL));
		if (o && e->lights)
			json_object_set(o, "lights", e->lights);
		json_array_append_new(a, o);
	}
	pthread_mutex_unlock(&s->mu);
	return a;
}

void lmd_scenes_stats(struct lmd_scenes *s, size_t *bytes, size_t *resident, size_t *evictions)
{
	pthread_mutex_lock(&s->mu);
	*bytes = s->bytes;
	*resident = 0;
	for (struct entry *e = s->entries; e; e = e->next)
		*resident += e->scene != NULL;
	*evictions = s->evictions;
	pthread_mutex_unlock(&s->mu);
}

int lmd_scenes_cond_init(pthread_cond_t *cv)
{
	pthread_condattr_t a;
	int rc = pthread_condattr_init(&a);
	if (rc)
		return rc;
	pthread_condattr_setclock(&a, CLOCK_MONOTONIC);
	rc = pthread_cond_init(cv, &a);
	pthread_condattr_destroy(&a);
	return rc;
}

void lmd_scenes_wait_slice(pthread_cond_t *cv, pthread_mutex_t *mu)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	ts.tv_nsec += (long)(LMD_SCENES_WAIT_SLICE * 1e9);
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	pthread_cond_timedwait(cv, mu, &ts);
}
