/* render_worker.c -- job threads and render contexts; see render_worker.h.
 *
 * Owns: the job threads; the render contexts, each a GL context (or none,
 * where GL failed: raytrace only) with its small cache of resident
 * oracles; the encoder pool; the metrics counters.  w->mu guards every
 * context's busy flag and lease token, and the metrics; a context's GL
 * state and oracle cache are touched only by the thread that holds its
 * lease (the context is current there), or at start and stop when no job
 * runs.  A job is handed over by the queue with one reference, which this
 * file drops when the job ends.
 */
#include "render_worker.h"
#include "bvh.h"
#include "image.h"
#include "jobs.h"
#include "log.h"
#include "oracle.h"
#include "pool.h"
#include "queue.h"
#include "render.h"
#include "scene.h"
#include "scenes.h"
#include "util.h"

#include <errno.h>
#include <malloc.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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
	uint64_t holder;          /* the lease whose gather points and VPLs it holds */
	atomic_int suspect;       /* a render failed on it: drop at next use */
};

struct context {
	int index;
	struct lm_gl *gl;
	char gl_err[512];
	struct cached_oracle cache[ORACLE_CACHE];
	uint64_t clock;
	int busy;                 /* under w->mu */
};

struct runner {
	struct lmd_workers *w;
	pthread_t tid;
	int index, started;
};

struct lmd_workers {
	struct lmd_workers_config c;
	pthread_mutex_t mu;
	pthread_cond_t freed;     /* a context was given back */
	struct lmd_worker_metrics m;
	int ncontexts, nrunners;
	struct context *contexts;
	struct runner *runners;
	struct lmd_pool *encoder;
	uint64_t next_token;
	enum lm_visibility vis_auto; /* what "auto" means here, from the GL renderer */
	char vis_why[160];           /* and why (lm_visibility_choose) */
};

/* One job's claim on the contexts (lm_device_lease's ud). */
struct lease {
	struct lmd_workers *w;
	struct lmd_job *job;
	struct lmd_scene_ref *ref;
	const struct lm_render_params *p;
	uint64_t token;
	struct context *held, *last;
	struct cached_oracle *last_entry;
};

static void drop_oracle(struct cached_oracle *c)
{
	lm_oracle_destroy(c->o);
	c->o = NULL;
	c->generation = c->last_used = c->holder = 0;
	atomic_store(&c->suspect, 0);
}

/* The context's resident oracle for the job, created on first use; the
 * context is current on this thread.  Stale entries (their scene load
 * evicted) and suspect ones are destroyed here. */
static struct cached_oracle *context_oracle(struct context *t, struct lmd_workers *w,
					const struct lmd_scene_ref *ref,
					const struct lm_render_params *p, char *err, size_t errlen)
{
	uint64_t gen = lmd_scene_ref_generation(ref);
	struct cached_oracle *slot = NULL;
	for (int k = 0; k < ORACLE_CACHE; k++) {
		struct cached_oracle *c = &t->cache[k];
		if (c->o && (atomic_load(&c->suspect) || (c->generation != gen &&
					    !lmd_scenes_current(w->c.scenes, c->generation))))
			drop_oracle(c);
		if (c->o && c->generation == gen && c->visibility == p->visibility &&
		    c->cube_size == p->cube_size && c->dmin == p->dmin) {
			c->last_used = ++t->clock;
			return c;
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
	slot->holder = 0;
	return slot;
}

static int context_has_scene(const struct context *t, uint64_t gen)
{
	for (int k = 0; k < ORACLE_CACHE; k++)
		if (t->cache[k].o && t->cache[k].generation == gen)
			return 1;
	return 0;
}

/* A free context for the lease, under w->mu: the one it held last (its
 * gather points are still there), else one where the scene is resident,
 * else any that can serve the visibility.  NULL when all are busy. */
static struct context *pick_context(struct lease *l)
{
	struct lmd_workers *w = l->w;
	uint64_t gen = lmd_scene_ref_generation(l->ref);
	struct context *best = NULL;
	int best_score = -1;
	for (int i = 0; i < w->ncontexts; i++) {
		struct context *t = &w->contexts[i];
		if (t->busy || (l->p->visibility == LM_VIS_SHADOWMAP && !t->gl))
			continue;
		int score = t == l->last ? 2 : context_has_scene(t, gen);
		if (score > best_score) {
			best = t;
			best_score = score;
		}
	}
	return best;
}

static int lease_acquire(void *ud, struct lm_oracle **oracle, int *fresh, char *err,
			 size_t errlen)
{
	struct lease *l = ud;
	struct lmd_workers *w = l->w;
	struct context *t;
	int usable = 0;
	for (int i = 0; i < w->ncontexts; i++)
		usable += l->p->visibility != LM_VIS_SHADOWMAP || w->contexts[i].gl;
	if (!usable) {
		lm_seterr(err, errlen, "visibility: shadowmap needs GL, which failed on every render context: %s",
			  w->ncontexts ? w->contexts[0].gl_err : "no contexts");
		return -ENODEV;
	}
	pthread_mutex_lock(&w->mu);
	while (!(t = pick_context(l))) {
		if (atomic_load(&l->job->cancel)) {
			pthread_mutex_unlock(&w->mu);
			return -ECANCELED;
		}
		struct timespec ts;
		clock_gettime(CLOCK_REALTIME, &ts);
		ts.tv_nsec += 100 * 1000 * 1000; /* look at the cancel flag 10 times a second */
		if (ts.tv_nsec >= 1000000000L) {
			ts.tv_sec++;
			ts.tv_nsec -= 1000000000L;
		}
		pthread_cond_timedwait(&w->freed, &w->mu, &ts);
	}
	t->busy = 1;
	w->m.busy++;
	w->m.leases++;
	pthread_mutex_unlock(&w->mu);

	struct cached_oracle *e;
	int rc = 0;
	if (t->gl && (rc = lm_gl_make_current(t->gl, err, errlen)) != 0)
		goto fail;
	if (!(e = context_oracle(t, w, l->ref, l->p, err, errlen))) {
		rc = -EINVAL;
		if (t->gl)
			lm_gl_release(t->gl);
		goto fail;
	}
	*fresh = e->holder != l->token;
	e->holder = l->token;
	lmd_log(LMD_LOG_DEBUG, "context lent", "job=%s context=%d fresh=%d", l->job->id, t->index,
		*fresh);
	l->held = l->last = t;
	l->last_entry = e;
	*oracle = e->o;
	return 0;
fail:
	pthread_mutex_lock(&w->mu);
	t->busy = 0;
	w->m.busy--;
	pthread_cond_signal(&w->freed);
	pthread_mutex_unlock(&w->mu);
	return rc;
}

static void lease_release(void *ud)
{
	struct lease *l = ud;
	struct lmd_workers *w = l->w;
	struct context *t = l->held;
	if (!t)
		return;
	if (t->gl)
		lm_gl_release(t->gl);
	l->held = NULL;
	lmd_log(LMD_LOG_DEBUG, "context returned", "job=%s context=%d", l->job->id, t->index);
	pthread_mutex_lock(&w->mu);
	t->busy = 0;
	w->m.busy--;
	pthread_cond_signal(&w->freed);
	pthread_mutex_unlock(&w->mu);
}

/* After a failed render the oracle it used last may be in a bad state:
 * flag it, so the next holder of that context drops it (if the entry has
 * been reused meanwhile, the flag costs that oracle a rebuild, no more). */
static void lease_suspect(struct lease *l)
{
	if (l->last_entry)
		atomic_store(&l->last_entry->suspect, 1);
}

/* After a job of at least SHED_PIXELS pixels, the oracle it used last is
 * destroyed rather than cached: a cached oracle keeps the job's gather
 * points and per-pixel buffers (a 4096x4096 job's held 1.5 GB after its
 * images were deleted), worth keeping for the next job on the scene only
 * while they are small.  The context is borrowed for it if free (GL must
 * be current to destroy a shadow-map oracle); if another job has it, or
 * has replaced the entry, nothing is done. */
#define SHED_PIXELS ((size_t)1 << 22)

static void shed_oracle(struct lease *l)
{
	struct lmd_workers *w = l->w;
	struct context *t = l->last;
	struct cached_oracle *e = l->last_entry;
	char err[256];
	if (!t || !e)
		return;
	pthread_mutex_lock(&w->mu);
	int mine = !t->busy && e->o && e->holder == l->token;
	if (mine)
		t->busy = 1;
	pthread_mutex_unlock(&w->mu);
	if (!mine)
		return;
	if (!t->gl || lm_gl_make_current(t->gl, err, sizeof(err)) == 0) {
		drop_oracle(e);
		if (t->gl)
			lm_gl_release(t->gl);
	}
	pthread_mutex_lock(&w->mu);
	t->busy = 0;
	pthread_cond_signal(&w->freed);
	pthread_mutex_unlock(&w->mu);
}

/* --- encoding on the pool --- */

struct encode_task {
	struct lmd_job *job;
	struct lmd_frame *frame;
};

static void encode_frame(void *arg)
{
	struct encode_task *e = arg;
	struct lmd_frame *cur = lmd_job_frame(e->job);
	char err[256];
	size_t len;
	/* A version already replaced is skipped: whoever asks for it gets the
	 * newer one. */
	if (cur == e->frame) {
		lmd_frame_png(e->frame, &len, err, sizeof(err));
		if (e->frame->final)
			lmd_frame_exr(e->frame, &len, err, sizeof(err));
	}
	lmd_frame_put(cur);
	lmd_frame_put(e->frame);
	lmd_job_put(e->job);
	free(e);
}

/* Queues the encodings of the job's newest version: the PNG once someone
 * has watched the job's image, and both encodings of the final one. */
static void encode_latest(struct lmd_workers *w, struct lmd_job *j, int final)
{
	if (!final && !atomic_load(&j->watched))
		return;
	struct encode_task *e = malloc(sizeof(*e));
	if (!e)
		return; /* the handlers encode on demand */
	e->frame = lmd_job_frame(j);
	if (!e->frame) {
		free(e);
		return;
	}
	e->job = j;
	lmd_job_get(j);
	if (lmd_pool_submit(w->encoder, encode_frame, e) != 0) {
		lmd_frame_put(e->frame);
		lmd_job_put(j);
		free(e);
	}
}

struct progress_ctx {
	struct lmd_workers *w;
	struct lmd_job *job;
};

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct progress_ctx *c = ud;
	lmd_job_stage(c->job, p->stage, p->fraction);
	if (p->image) {
		lmd_job_publish(c->job, p->image, 0);
		encode_latest(c->w, c->job, 0);
	}
	return atomic_load(&c->job->cancel);
}

/* The stage metrics add up what the finished jobs' documents show: their
 * stage clocks (jobs.h), which include the VPLs the daemon traces before
 * lm_render (its own t_vpls is 0 for a cached or pre-traced set). */
static void count_metrics(struct lmd_workers *w, struct lmd_job *j,
			  const struct lm_render_stats *st)
{
	static const char *const job_stage[LMD_METRIC_STAGES - 1] = {
		"vpls", "gbuffer", "oracle_setup", "rows", "clustering", "columns"
	};
	double v[LMD_METRIC_STAGES];
	for (int k = 0; k < LMD_METRIC_STAGES - 1; k++)
		v[k] = lmd_job_stage_seconds(j, job_stage[k]);
	v[LMD_METRIC_STAGES - 1] = st->t_total;
	pthread_mutex_lock(&w->mu);
	for (int k = 0; k < LMD_METRIC_STAGES; k++)
		w->m.stage_seconds[k] += v[k];
	w->m.stage_count++;
	w->m.columns += st->columns;
	w->m.column_seconds += st->t_columns;
	w->m.device_wait_seconds += st->t_device_wait;
	pthread_mutex_unlock(&w->mu);
}

static void run_job(struct runner *r, struct lmd_job *j)
{
	struct lmd_workers *w = r->w;
	struct lmd_scene_ref *ref = NULL;
	struct lm_image *img = NULL;
	struct lm_render_stats st;
	struct lm_render_params p = j->spec.params;
	struct lease l = { .w = w, .job = j };
	struct lm_device_lease dl = { .acquire = lease_acquire, .release = lease_release,
				      .ud = &l };
	struct progress_ctx pc = { .w = w, .job = j };
	char err[1024] = "";
	int rc = -EINVAL, cached = 0;
	double t0 = lm_now();

	lmd_job_start(j);
	lmd_log(LMD_LOG_INFO, "job started", "job=%s thread=%d scene=%s method=%s", j->id,
		r->index, j->spec.scene, lm_method_name(p.method));
	ref = lmd_scenes_acquire(w->c.scenes, j->spec.scene, err, sizeof(err));
	if (!ref)
		goto out;
	const struct lm_scene *scene = lmd_scene_ref_scene(ref);
	if (lm_render_params_resolve(&p, scene, err, sizeof(err)))
		goto out;
	if (p.visibility == LM_VIS_AUTO)
		p.visibility = w->vis_auto;
	pthread_mutex_lock(&j->mu); /* GET /v1/jobs/{id} shows the resolved values */
	if (p.method == LM_METHOD_LIGHTCUTS && p.visibility != LM_VIS_RAYTRACE) {
		p.visibility = LM_VIS_RAYTRACE; /* as lm_render does: one ray per cut node */
		snprintf(j->spec.visibility_why, sizeof(j->spec.visibility_why),
			 "lightcuts traces one occlusion ray per cut node (Embree)");
	} else if (j->spec.params.visibility == LM_VIS_AUTO) {
		snprintf(j->spec.visibility_why, sizeof(j->spec.visibility_why), "%s", w->vis_why);
	}
	j->spec.default_light = !lm_scene_has_light(scene, p.sky);
	j->spec.params = p;
	pthread_mutex_unlock(&j->mu);
	p.shader_dir = w->c.shader_dir;
	p.threads = w->c.cpu_threads;
	p.t_origin = j->t_start; /* a time limit counts from the job's start, loading included */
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
	pthread_mutex_lock(&w->mu);
	l.token = ++w->next_token;
	pthread_mutex_unlock(&w->mu);
	l.ref = ref;
	l.p = &p;
	p.lease = &dl;
	rc = lm_render(scene, lmd_scene_ref_bvh(ref), &p, &img, &st, on_progress, &pc, err,
		       sizeof(err));
	if (rc && rc != -ECANCELED)
		lease_suspect(&l);
	if (rc == 0) {
		lmd_job_publish(j, img, 1);
		encode_latest(w, j, 1);
	}
out:
	if (rc == 0) {
		lmd_job_finish(j, LMD_DONE, NULL, &st);
		count_metrics(w, j, &st); /* after finish: its stage clock is closed */
	} else if (rc == -ECANCELED)
		lmd_job_finish(j, LMD_CANCELLED, NULL, NULL);
	else
		lmd_job_finish(j, LMD_FAILED, err, NULL);
	lmd_log(rc == 0 || rc == -ECANCELED ? LMD_LOG_INFO : LMD_LOG_WARN, "job finished",
		"job=%s state=%s seconds=%.3f vpl_cache=%s error=\"%s\"", j->id,
		rc == 0 ? "done" : rc == -ECANCELED ? "cancelled" : "failed", lm_now() - t0,
		cached ? "hit" : "miss", rc && rc != -ECANCELED ? err : "");
	if ((size_t)p.width * p.height >= SHED_PIXELS)
		shed_oracle(&l);
	lm_image_free(img);
	lmd_scenes_release(w->c.scenes, ref);
	/* Give the job's working set back to the kernel: glibc keeps freed
	 * memory in its arenas (a 4096x4096 job left 1.6 GB resident after
	 * its images were freed). */
	malloc_trim(0);
}

static void *runner_main(void *arg)
{
	struct runner *r = arg;
	struct lmd_workers *w = r->w;
	struct lmd_job *j;
	while ((j = lmd_queue_pop(w->c.queue)) != NULL) {
		if (!lmd_job_finished(j)) { /* a queued job cancelled meanwhile is skipped */
			pthread_mutex_lock(&w->mu);
			w->m.jobs_running++;
			pthread_mutex_unlock(&w->mu);
			run_job(r, j);
			pthread_mutex_lock(&w->mu);
			w->m.jobs_running--;
			pthread_mutex_unlock(&w->mu);
		}
		lmd_job_put(j);
	}
	return NULL;
}

/* Contexts are made here, on the starting thread, and left current on
 * none: each job makes the one it leases current on its own thread. */
static void create_contexts(struct lmd_workers *w)
{
	for (int i = 0; i < w->ncontexts; i++) {
		struct context *t = &w->contexts[i];
		t->index = i;
		t->gl = lm_gl_create(w->c.gl_api, t->gl_err, sizeof(t->gl_err));
		if (t->gl) {
			lm_gl_release(t->gl);
			lmd_log(LMD_LOG_INFO, "render context ready",
				"context=%d gl_platform=%s gl_renderer=\"%s\"", i,
				lm_gl_platform(t->gl), lm_gl_renderer(t->gl));
			w->m.gl_ready++;
		} else {
			lmd_log(LMD_LOG_WARN, "render context without GL (raytrace only)",
				"context=%d error=\"%s\"", i, t->gl_err);
		}
	}
}

static void destroy_contexts(struct lmd_workers *w)
{
	for (int i = 0; i < w->ncontexts; i++) {
		struct context *t = &w->contexts[i];
		char err[256];
		int current = t->gl && lm_gl_make_current(t->gl, err, sizeof(err)) == 0;
		for (int k = 0; k < ORACLE_CACHE; k++)
			if (t->cache[k].o && (current || !t->gl))
				drop_oracle(&t->cache[k]);
		lm_gl_destroy(t->gl); /* releases it too */
	}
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
	w->ncontexts = c->threads > 0 ? c->threads : 1;
	w->nrunners = c->job_threads > 0 ? c->job_threads : w->ncontexts + 1;
	w->m.threads = (size_t)w->ncontexts;
	w->m.job_threads = (size_t)w->nrunners;
	pthread_mutex_init(&w->mu, NULL);
	pthread_cond_init(&w->freed, NULL);
	w->contexts = calloc((size_t)w->ncontexts, sizeof(*w->contexts));
	w->runners = calloc((size_t)w->nrunners, sizeof(*w->runners));
	if (!w->contexts || !w->runners) {
		lm_seterr(err, errlen, "out of memory");
		goto fail;
	}
	if (!(w->encoder = lmd_pool_start(c->encode_threads, err, errlen)))
		goto fail;
	create_contexts(w);
	w->vis_auto = lm_visibility_choose(w->ncontexts && w->contexts[0].gl
						   ? lm_gl_renderer(w->contexts[0].gl)
						   : NULL,
					   w->vis_why, sizeof(w->vis_why));
	for (int i = 0; i < w->nrunners; i++) {
		struct runner *r = &w->runners[i];
		r->w = w;
		r->index = i;
		int rc = pthread_create(&r->tid, NULL, runner_main, r);
		if (rc) {
			lm_seterr(err, errlen, "cannot start job thread %d: %s", i, strerror(rc));
			w->nrunners = i; /* the caller closes the queue, then stops */
			break;
		}
		r->started = 1;
	}
	return w;
fail:
	free(w->contexts);
	free(w->runners);
	pthread_cond_destroy(&w->freed);
	pthread_mutex_destroy(&w->mu);
	free(w);
	return NULL;
}

void lmd_workers_stop(struct lmd_workers *w)
{
	if (!w)
		return;
	for (int i = 0; i < w->nrunners; i++)
		if (w->runners[i].started)
			pthread_join(w->runners[i].tid, NULL);
	lmd_pool_stop(w->encoder); /* finishes the encodings queued */
	destroy_contexts(w);
	pthread_cond_destroy(&w->freed);
	pthread_mutex_destroy(&w->mu);
	free(w->contexts);
	free(w->runners);
	free(w);
}

enum lm_visibility lmd_workers_visibility_auto(const struct lmd_workers *w, const char **why)
{
	if (!w) {
		*why = "raytrace: no render contexts";
		return LM_VIS_RAYTRACE;
	}
	*why = w->vis_why;
	return w->vis_auto;
}

void lmd_workers_metrics(struct lmd_workers *w, struct lmd_worker_metrics *m)
{
	if (!w) { /* no render threads (the HTTP fuzzer): all zero */
		memset(m, 0, sizeof(*m));
		return;
	}
	pthread_mutex_lock(&w->mu);
	*m = w->m;
	pthread_mutex_unlock(&w->mu);
	m->encodes_pending = lmd_pool_pending(w->encoder);
	m->encodes_done = lmd_pool_done(w->encoder);
}
