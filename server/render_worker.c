/* render_worker.c -- render threads; see render_worker.h.
 *
 * Owns: the threads, each thread's GL context and its small cache of
 * resident oracles (used only on that thread, destroyed on it), and the
 * metrics counters (under w->mu).  A job is handed over by the queue with
 * one reference, which this file drops when the job ends.
 */
#include "render_worker.h"
#include "bvh.h"
#include "image.h"
#include "jobs.h"
#include "log.h"
#include "oracle.h"
#include "queue.h"
#include "render.h"
#include "scene.h"
#include "scenes.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const lmd_metric_stage_names[LMD_METRIC_STAGES] = {
	"vpls", "gbuffer", "oracle", "rows", "clustering", "columns", "total"
};

#define ORACLE_CACHE 4

struct cached_oracle {
	struct lm_oracle *o;
	uint64_t generation;
	enum lm_visibility visibility;
	int cube_size;
	float dmin;
	uint64_t last_used;
};

struct thread {
	struct lmd_workers *w;
	pthread_t tid;
	int index, started;
	struct lm_gl *gl;
	char gl_err[512];
	struct cached_oracle cache[ORACLE_CACHE];
	uint64_t clock;
};

struct lmd_workers {
	struct lmd_workers_config c;
	pthread_mutex_t mu;
	struct lmd_worker_metrics m;
	int nthreads;
	struct thread *threads;
};

static void drop_oracle(struct cached_oracle *c)
{
	lm_oracle_destroy(c->o);
	memset(c, 0, sizeof(*c));
}

/* This thread's resident oracle for the job, created on first use.  Stale
 * entries (their scene load evicted) are destroyed here, on the thread
 * whose context owns them. */
static struct lm_oracle *thread_oracle(struct thread *t, const struct lmd_scene_ref *ref,
				       const struct lm_render_params *p, char *err,
				       size_t errlen)
{
	uint64_t gen = lmd_scene_ref_generation(ref);
	struct cached_oracle *slot = NULL;
	for (int k = 0; k < ORACLE_CACHE; k++) {
		struct cached_oracle *c = &t->cache[k];
		if (c->o && c->generation != gen && !lmd_scenes_current(t->w->c.scenes, c->generation))
			drop_oracle(c);
		if (c->o && c->generation == gen && c->visibility == p->visibility &&
		    c->cube_size == p->cube_size && c->dmin == p->dmin) {
			c->last_used = ++t->clock;
			return c->o;
		}
		if (!slot || !c->o || (slot->o && c->last_used < slot->last_used))
			slot = slot && !slot->o ? slot : c;
	}
	if (slot->o)
		drop_oracle(slot);
	struct lm_oracle_desc d = { .visibility = p->visibility,
				    .scene = lmd_scene_ref_scene(ref),
				    .bvh = lmd_scene_ref_bvh(ref),
				    .gl = t->gl,
				    .shader_dir = p->shader_dir,
				    .cube_size = p->cube_size,
				    .threads = p->threads,
				    .dmin = p->dmin };
	slot->o = lm_oracle_create(&d, err, errlen);
	if (!slot->o)
		return NULL;
	slot->generation = gen;
	slot->visibility = p->visibility;
	slot->cube_size = p->cube_size;
	slot->dmin = p->dmin;
	slot->last_used = ++t->clock;
	return slot->o;
}

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct lmd_job *j = ud;
	lmd_job_stage(j, p->stage, p->fraction);
	if (p->image)
		lmd_job_publish(j, p->image, 0);
	return atomic_load(&j->cancel);
}

static void count_metrics(struct lmd_workers *w, const struct lm_render_stats *st)
{
	double v[LMD_METRIC_STAGES] = { st->t_vpls, st->t_gbuffer, st->t_oracle, st->t_rows,
					st->t_clustering, st->t_columns, st->t_total };
	pthread_mutex_lock(&w->mu);
	for (int k = 0; k < LMD_METRIC_STAGES; k++)
		w->m.stage_seconds[k] += v[k];
	w->m.stage_count++;
	w->m.columns += st->columns;
	w->m.column_seconds += st->t_columns;
	pthread_mutex_unlock(&w->mu);
}

static void run_job(struct thread *t, struct lmd_job *j)
{
	struct lmd_workers *w = t->w;
	struct lmd_scene_ref *ref = NULL;
	struct lm_image *img = NULL;
	struct lm_render_stats st;
	struct lm_render_params p = j->spec.params;
	char err[1024] = "";
	int rc = -EINVAL, cached = 0;
	double t0 = lm_now();

	lmd_job_start(j);
	lmd_log(LMD_LOG_INFO, "job started", "job=%s thread=%d scene=%s method=%s", j->id,
		t->index, j->spec.scene, lm_method_name(p.method));
	ref = lmd_scenes_acquire(w->c.scenes, j->spec.scene, err, sizeof(err));
	if (!ref)
		goto out;
	const struct lm_scene *scene = lmd_scene_ref_scene(ref);
	if (lm_render_params_resolve(&p, scene, err, sizeof(err)))
		goto out;
	pthread_mutex_lock(&j->mu); /* GET /v1/jobs/{id} shows the resolved values */
	j->spec.params = p;
	pthread_mutex_unlock(&j->mu);
	if (p.visibility == LM_VIS_SHADOWMAP && !t->gl) {
		snprintf(err, sizeof(err), "visibility: shadowmap needs GL, which failed on this render thread: %s",
			 t->gl_err);
		goto out;
	}
	p.gl = t->gl;
	p.shader_dir = w->c.shader_dir;
	p.threads = w->c.cpu_threads;
	if (isnan(j->spec.exposure))
		j->spec.exposure = scene->exposure; /* only this thread writes it */
	lmd_job_stage(j, "vpls", 0);
	p.vpl_set = lmd_scene_ref_vpls(w->c.scenes, ref, p.vpls, p.seed, &cached, err, sizeof(err));
	if (!p.vpl_set)
		goto out;
	pthread_mutex_lock(&w->mu);
	if (cached)
		w->m.vpl_cache_hits++;
	else
		w->m.vpl_cache_misses++;
	pthread_mutex_unlock(&w->mu);
	if (atomic_load(&j->cancel)) {
		rc = -ECANCELED;
		goto out;
	}
	p.oracle = thread_oracle(t, ref, &p, err, sizeof(err));
	if (!p.oracle)
		goto out;
	rc = lm_render(scene, lmd_scene_ref_bvh(ref), &p, &img, &st, on_progress, j, err,
		       sizeof(err));
	if (rc && rc != -ECANCELED) {
		/* the oracle may be in a bad state: drop it */
		for (int k = 0; k < ORACLE_CACHE; k++)
			if (t->cache[k].o == p.oracle)
				drop_oracle(&t->cache[k]);
	}
	if (rc == 0) {
		lmd_job_publish(j, img, 1);
		count_metrics(w, &st);
	}
out:
	if (rc == 0)
		lmd_job_finish(j, LMD_DONE, NULL, &st);
	else if (rc == -ECANCELED)
		lmd_job_finish(j, LMD_CANCELLED, NULL, NULL);
	else
		lmd_job_finish(j, LMD_FAILED, err, NULL);
	lmd_log(rc == 0 || rc == -ECANCELED ? LMD_LOG_INFO : LMD_LOG_WARN, "job finished",
		"job=%s state=%s seconds=%.3f vpl_cache=%s error=\"%s\"", j->id,
		rc == 0 ? "done" : rc == -ECANCELED ? "cancelled" : "failed", lm_now() - t0,
		cached ? "hit" : "miss", rc && rc != -ECANCELED ? err : "");
	lm_image_free(img);
	lmd_scenes_release(w->c.scenes, ref);
}

static void *thread_main(void *arg)
{
	struct thread *t = arg;
	struct lmd_workers *w = t->w;
	struct lmd_job *j;

	t->gl = lm_gl_create(w->c.gl_api, t->gl_err, sizeof(t->gl_err));
	if (t->gl)
		lmd_log(LMD_LOG_INFO, "render thread ready",
			"thread=%d gl_platform=%s gl_renderer=\"%s\"", t->index,
			lm_gl_platform(t->gl), lm_gl_renderer(t->gl));
	else
		lmd_log(LMD_LOG_WARN, "render thread without GL (raytrace only)",
			"thread=%d error=\"%s\"", t->index, t->gl_err);
	pthread_mutex_lock(&w->mu);
	w->m.gl_ready += t->gl != NULL;
	pthread_mutex_unlock(&w->mu);

	while ((j = lmd_queue_pop(w->c.queue)) != NULL) {
		if (!lmd_job_finished(j)) { /* a queued job cancelled meanwhile is skipped */
			pthread_mutex_lock(&w->mu);
			w->m.busy++;
			pthread_mutex_unlock(&w->mu);
			run_job(t, j);
			pthread_mutex_lock(&w->mu);
			w->m.busy--;
			pthread_mutex_unlock(&w->mu);
		}
		lmd_job_put(j);
	}
	for (int k = 0; k < ORACLE_CACHE; k++)
		if (t->cache[k].o)
			drop_oracle(&t->cache[k]);
	lm_gl_destroy(t->gl);
	return NULL;
}

struct lmd_workers *lmd_workers_start(const struct lmd_workers_config *c, char *err,
				      size_t errlen)
{
	struct lmd_workers *w = calloc(1, sizeof(*w));
	if (!w) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	w->c = *c;
	w->nthreads = c->threads > 0 ? c->threads : 1;
	w->m.threads = (size_t)w->nthreads;
	pthread_mutex_init(&w->mu, NULL);
	w->threads = calloc((size_t)w->nthreads, sizeof(*w->threads));
	if (!w->threads) {
		lm_seterr(err, errlen, "out of memory");
		free(w);
		return NULL;
	}
	for (int i = 0; i < w->nthreads; i++) {
		struct thread *t = &w->threads[i];
		t->w = w;
		t->index = i;
		int rc = pthread_create(&t->tid, NULL, thread_main, t);
		if (rc) {
			lm_seterr(err, errlen, "cannot start render thread %d: %s", i, strerror(rc));
			w->nthreads = i; /* the caller closes the queue, then stops */
			break;
		}
		t->started = 1;
	}
	return w;
}

void lmd_workers_stop(struct lmd_workers *w)
{
	if (!w)
		return;
	for (int i = 0; i < w->nthreads; i++)
		if (w->threads[i].started)
			pthread_join(w->threads[i].tid, NULL);
	pthread_mutex_destroy(&w->mu);
	free(w->threads);
	free(w);
}

void lmd_workers_metrics(struct lmd_workers *w, struct lmd_worker_metrics *m)
{
	pthread_mutex_lock(&w->mu);
	*m = w->m;
	pthread_mutex_unlock(&w->mu);
}
