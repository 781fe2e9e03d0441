/* render_worker.c -- job threads; see render_worker.h.
 *
 * Owns: the job threads; the render contexts (render_contexts.h), which
 * the jobs lease; the encoder pool; the job metrics counters (w->mu).  A
 * job is handed over by the queue with one reference, which this file
 * drops when the job ends.
 */
#include "render_worker.h"
#include "bvh.h"
#include "frames.h"
#include "image.h"
#include "jobs.h"
#include "log.h"
#include "oracle.h"
#include "params.h"
#include "pool.h"
#include "render_contexts.h"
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

/* The job stages (jobs.c's list) that /metrics sums, in its order; its
 * label for oracle_setup is "oracle", and "total" follows them. */
static const char *const metric_job_stage[LMD_METRIC_STAGES - 1] = {
	"vpls", "gbuffer", "oracle_setup", "rows", "clustering", "columns"
};

const char *lmd_metric_stage_name(int k)
{
	if (k == LMD_METRIC_STAGES - 1)
		return "total";
	if (k < 0 || k >= LMD_METRIC_STAGES)
		return NULL;
	return strcmp(metric_job_stage[k], "oracle_setup") ? metric_job_stage[k] : "oracle";
}

struct runner {
	struct lmd_workers *w;
	pthread_t tid;
	int index, started;
};

struct lmd_workers {
	struct lmd_workers_config c;
	pthread_mutex_t mu;       /* guards m */
	struct lmd_worker_metrics m;
	int nrunners;
	struct lmd_contexts *contexts;
	struct runner *runners;
	struct lmd_pool *encoder;
};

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
	if (!final && !lmd_job_watched(j))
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
	int frames;               /* a frames job: images go to their animation frame */
	double worst_error;       /* the frames' largest estimated error so far, -1: none */
	int unestimated;          /* frames finished without an estimate */
};

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct progress_ctx *c = ud;
	lmd_job_error_estimate(c->job, p->estimated_error);
	/* a frames job's "vpls" reports name a frame being traced, not rendered */
	if (c->frames && strcmp(p->stage, "vpls") != 0)
		lmd_job_anim_begin(c->job, p->frame);
	lmd_job_stage(c->job, p->stage, p->fraction);
	if (p->image) {
		if (c->frames)
			lmd_job_anim_publish(c->job, p->frame, p->image, 0, p->estimated_error, NULL);
		else
			lmd_job_publish(c->job, p->image, 0);
		encode_latest(c->w, c->job, 0);
	}
	return lmd_job_cancel_requested(c->job);
}

/* lm_render_frames' final image of one animation frame: kept in the job
 * (a copy), the main image's encodings queued.  A frame that cannot be
 * kept (out of memory) fails the job rather than going missing. */
static int on_anim_frame(void *ud, const struct lm_frame_out *f)
{
	struct progress_ctx *c = ud;
	if (lmd_job_anim_publish(c->job, f->frame, f->image, 1, -1, f->stats) != 0)
		return 1;
	if (f->stats->estimated_error < 0)
		c->unestimated++;
	else if (f->stats->estimated_error > c->worst_error)
		c->worst_error = f->stats->estimated_error;
	pthread_mutex_lock(&c->w->mu);
	c->w->m.anim_frames++;
	pthread_mutex_unlock(&c->w->mu);
	encode_latest(c->w, c->job, f->index == f->count - 1);
	return lmd_job_cancel_requested(c->job);
}

/* The stage metrics add up what the finished jobs' documents show: their
 * stage clocks (jobs.h), which include the VPLs the daemon traces before
 * lm_render (its own t_vpls is 0 for a cached or pre-traced set). */
static void count_metrics(struct lmd_workers *w, struct lmd_job *j,
			  const struct lm_render_stats *st)
{
	double v[LMD_METRIC_STAGES];
	for (int k = 0; k < LMD_METRIC_STAGES - 1; k++)
		v[k] = lmd_job_stage_seconds(j, metric_job_stage[k]);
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

/* What the job will run with on this daemon, shown in its document from
 * now on: its parameters were resolved at admission (job_parse.c, on
 * whichever node took the request), so here the scene is bound (its
 * dmin, the light check: lm_render_params_resolve fills nothing again)
 * and visibility "auto" decided for these contexts; the render's own
 * settings (shaders, threads, clock) added after.  0, or -EINVAL with err
 * set. */
static int resolve_job(struct lmd_workers *w, struct lmd_job *j, const struct lm_scene *scene,
		       double t_start, int frames, struct lm_render_params *p, char *err,
		       size_t errlen)
{
	char why[160];
	/* the leased contexts decide shadow maps: every job may get one */
	struct lm_visibility_host h = { .gl_renderer = lmd_contexts_gl_renderer(w->contexts),
					.has_gl = 1, .frames_rays = 1 };
	if (lm_render_params_resolve(p, scene, err, errlen) ||
	    lm_render_visibility(p, frames, &h, why, sizeof(why), err, errlen))
		return -EINVAL;
	if (lm_scene_find_camera(scene, j->spec.camera, &p->camera_pick, err, errlen))
		return -EINVAL;
	/* before the resolve: a farm worker sends the spec once it reads resolved */
	lmd_job_ignored_extensions(j, scene->ignored_extensions);
	lmd_job_resolve(j, p, why[0] ? why : NULL,
			lm_scene_default_light(scene, p->sky, lm_render_default_light(p), NULL),
			scene->exposure);
	p->shader_dir = w->c.shader_dir;
	p->threads = w->c.cpu_threads;
	p->t_origin = t_start; /* a time limit counts from the job's start, loading included */
	return 0;
}

/* a wait for the scene's load or VPL set ends once the job is cancelled */
static int job_cancelled(void *ud)
{
	return lmd_job_cancel_requested(ud);
}

/* the share traced, in the job's progress: the "vpls" stage is lm_render's
 * 0 .. 0.02 (render.c) */
static void vpls_progress(void *ud, double fraction)
{
	lmd_job_stage(ud, "vpls", 0.02 * fraction);
}

/* The job's VPL set, from the scene's cache or traced now (counted in
 * the metrics), waited for until the job is cancelled.  0, -ECANCELED,
 * or a negative errno with err set. */
static int job_vpls(struct lmd_workers *w, struct lmd_job *j, struct lmd_scene_ref *ref,
		    struct lm_render_params *p, int *cached, char *err, size_t errlen)
{
	struct lmd_scene_wait wait = { job_cancelled, vpls_progress, j };
	int rc = lmd_scene_ref_vpls(w->c.scenes, ref, p->vpls, p->seed, &wait, &p->vpl_set, cached,
				    err, errlen);
	if (rc)
		return rc;
	pthread_mutex_lock(&w->mu);
	if (*cached)
		w->m.vpl_cache_hits++;
	else
		w->m.vpl_cache_misses++;
	pthread_mutex_unlock(&w->mu);
	return 0;
}

/* The job's end in its document, the metrics and the log. */
static void end_job(struct lmd_workers *w, struct lmd_job *j, int rc, const char *err,
		    const struct lm_render_stats *st, int cached, double t0)
{
	if (rc == 0) {
		lmd_job_finish(j, LMD_DONE, NULL, st);
		count_metrics(w, j, st); /* after finish: its stage clock is closed */
	} else if (rc == -ECANCELED)
		lmd_job_finish(j, LMD_CANCELLED, NULL, NULL);
	else
		lmd_job_finish(j, LMD_FAILED, err, NULL);
	lmd_log(rc == 0 || rc == -ECANCELED ? LMD_LOG_INFO : LMD_LOG_WARN, "job finished",
		"job=%s state=%s seconds=%.3f vpl_cache=%s error=\"%s\"", lmd_job_id(j),
		rc == 0 ? "done" : rc == -ECANCELED ? "cancelled" : "failed", lm_now() - t0,
		cached ? "hit" : "miss", rc && rc != -ECANCELED ? err : "");
}

/* A frames job's range on this scene, kept in the job (all frames
 * pending), after the memory check: its frames' images stay until the job
 * is dropped, so a range whose images cannot fit the result budget is
 * refused with the figures.  0, or -EINVAL / -ENOMEM with err set. */
static int frames_setup(struct lmd_job *j, const struct lm_scene *scene,
			const struct lm_render_params *p, char *err, size_t errlen)
{
	int first, last;
	if (lm_frames_range(scene, p, &first, &last, err, errlen))
		return -EINVAL;
	int n = last - first + 1;
	double need = lmd_job_estimate_frames(p, n);
	size_t budget = lmd_jobs_result_budget(j->table);
	if (budget && need > (double)budget) {
		lm_seterr(err, errlen, "frames %d..%d: %d frames of %dx%d would need about %.1f MB "
			  "(each frame's final image kept, %.2f MB), over the result budget of "
			  "%.1f MB (--result-budget); render fewer frames or smaller images",
			  first, last, n, p->width, p->height, need / 1e6,
			  (need - lmd_job_estimate(p)) / n / 1e6, (double)budget / 1e6);
		return -EINVAL;
	}
	if (lmd_job_anim_range(j, first, n)) {
		lm_seterr(err, errlen, "out of memory for %d frames", n);
		return -ENOMEM;
	}
	return 0;
}

/* A frames job: lm_render_frames traces each frame's VPLs and makes each
 * posed frame's oracle itself (raytrace, resolve_job), so it takes
 * neither the scene's cached VPLs nor a render context. */
static int run_frames(struct lmd_job *j, const struct lm_scene *scene,
		      struct lm_render_params *p, struct progress_ctx *pc,
		      struct lm_render_stats *st, char *err, size_t errlen)
{
	int rc = frames_setup(j, scene, p, err, errlen);
	if (rc)
		return rc;
	lmd_job_stage(j, "vpls", 0);
	p->vpl_set = NULL;
	p->lease = NULL;
	pc->worst_error = -1;
	rc = lm_render_frames(scene, p, on_anim_frame, on_progress, pc, st, err, errlen);
	/* the job's estimate: its worst frame's, when every frame has one */
	st->estimated_error = pc->unestimated ? -1 : pc->worst_error;
	return rc;
}

/* One image: the scene's cached VPL set, a leased render context. */
static int run_image(struct lmd_workers *w, struct lmd_job *j, struct lmd_scene_ref *ref,
		     struct lm_render_params *p, struct progress_ctx *pc,
		     struct lmd_contexts_lease *l, struct lm_render_stats *st, int *cached,
		     char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	int rc;
	lmd_job_stage(j, "vpls", 0);
	/* the cache holds sets of the default bounce rule; pathtrace traces none */
	if (p->method == LM_METHOD_PATHTRACE || p->bounces != (int)lm_param_default("bounces")) {
		p->vpl_set = NULL;
	} else if ((rc = job_vpls(w, j, ref, p, cached, err, errlen))) {
		return rc;
	}
	if (lmd_job_cancel_requested(j))
		return -ECANCELED;
	lmd_contexts_lease_begin(w->contexts, l, j, ref, p);
	p->lease = &l->device;
	rc = lm_render(lmd_scene_ref_scene(ref), lmd_scene_ref_bvh(ref), p, &img, st,
			   on_progress, pc, err, errlen);
	if (rc && rc != -ECANCELED)
		lmd_contexts_lease_failed(l);
	if (rc == 0) {
		lmd_job_publish(j, img, 1);
		encode_latest(w, j, 1);
	}
	lm_image_free(img);
	return rc;
}

static void run_job(struct runner *r, struct lmd_job *j)
{
	struct lmd_workers *w = r->w;
	struct lmd_scene_ref *ref = NULL;
	struct lm_render_stats st;
	const struct lmd_jobspec *spec = lmd_job_spec(j);
	struct lm_render_params p = spec->params;
	struct lmd_contexts_lease l = LMD_CONTEXTS_LEASE_INIT;
	int frames = spec->frames || p.method == LM_METHOD_TENSOR;
	struct progress_ctx pc = { .w = w, .job = j, .frames = frames };
	char err[1024] = "";
	int rc = -EINVAL, cached = 0;
	double t0 = lm_now();

	memset(&st, 0, sizeof(st));
	double t_start = lmd_job_start(j);
	lmd_log(LMD_LOG_INFO, "job started", "job=%s thread=%d scene=%s method=%s",
		lmd_job_id(j), r->index, spec->scene, lm_method_name(p.method));
	/* the "load" stage: the scene's load waited for until the job is cancelled */
	struct lmd_scene_wait lw = { job_cancelled, NULL, j };
	if ((rc = lmd_scenes_acquire(w->c.scenes, spec->scene, &lw, &ref, err, sizeof(err))) != 0)
		goto out;
	const struct lm_scene *scene = lmd_scene_ref_scene(ref);
	if ((rc = resolve_job(w, j, scene, t_start, frames, &p, err, sizeof(err))) != 0)
		goto out;
	if (frames)
		rc = run_frames(j, scene, &p, &pc, &st, err, sizeof(err));
	else
		rc = run_image(w, j, ref, &p, &pc, &l, &st, &cached, err, sizeof(err));
out:
	end_job(w, j, rc, err, &st, cached, t0);
	lmd_contexts_lease_end(&l);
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

struct lmd_workers *lmd_workers_start(const struct lmd_workers_config *c, char *err,
				      size_t errlen)
{
	struct lmd_workers *w = calloc(1, sizeof(*w));
	if (!w) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	w->c = *c;
	int ncontexts = c->threads > 0 ? c->threads : 1;
	w->nrunners = c->job_threads > 0 ? c->job_threads : ncontexts + 1;
	w->m.job_threads = (size_t)w->nrunners;
	pthread_mutex_init(&w->mu, NULL);
	w->runners = calloc((size_t)w->nrunners, sizeof(*w->runners));
	if (!w->runners) {
		lm_seterr(err, errlen, "out of memory");
		goto fail;
	}
	if (!(w->encoder = lmd_pool_start(c->encode_threads, err, errlen)))
		goto fail;
	if (!(w->contexts = lmd_contexts_create(ncontexts, c->gl_api, c->scenes, err, errlen))) {
		lmd_pool_stop(w->encoder);
		goto fail;
	}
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
	free(w->runners);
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
	lmd_contexts_destroy(w->contexts);
	pthread_mutex_destroy(&w->mu);
	free(w->runners);
	free(w);
}

enum lm_visibility lmd_workers_visibility_auto(const struct lmd_workers *w, const char **why)
{
	if (!w) {
		*why = "raytrace: no render contexts";
		return LM_VIS_RAYTRACE;
	}
	return lmd_contexts_visibility_auto(w->contexts, why);
}

void lmd_workers_metrics(struct lmd_workers *w, struct lmd_worker_metrics *m)
{
	struct lmd_contexts_stats cs;
	if (!w) { /* no render threads (the HTTP fuzzer): all zero */
		memset(m, 0, sizeof(*m));
		return;
	}
	pthread_mutex_lock(&w->mu);
	*m = w->m;
	pthread_mutex_unlock(&w->mu);
	lmd_contexts_stats(w->contexts, &cs);
	m->threads = cs.threads;
	m->gl_ready = cs.gl_ready;
	m->busy = cs.busy;
	m->leases = cs.leases;
	m->encodes_pending = lmd_pool_pending(w->encoder);
	m->encodes_done = lmd_pool_done(w->encoder);
}
