/* farm_intake.c -- a farm worker's intake (farm_worker_local.h): an
 * entry taken from the stream is acknowledged unrendered when its job is
 * gone or finished, ended with the reason when it is cancelled, over
 * --max-deliveries, queued by another build (the wire, lmd_farm_wire) or
 * not the split or tasked job it names, or its scene cannot be had;
 * else it is rendered (farm_watch.c) whole, as a split plan or part, or
 * as frame tasks. */
#include "farm_worker_local.h"
#include "log.h"
#include "scenes.h"

#include <signal.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#ifdef LM_TEST_HOOKS
static void die_now(struct lmd_farm_split *s)
{
	(void)s;
	kill(getpid(), SIGKILL);
}

/* Waits up to 30 s until the job's hash has field: 1 when it came. */
static int wait_field(struct lmd_redis *r, const char *id, const char *field)
{
	for (int i = 0; i < 3000; i++) {
		redisReply *x = lmd_redis_cmd(r, "HGET lm:job:%s %s", id, field);
		int have = str_of(x) != NULL; /* HGET: the farm's ACL has no HEXISTS */
		reply_free(x);
		if (have)
			return 1;
		usleep(10000);
	}
	return 0;
}

/* The late estimate: the part whose partial arrived last but one holds
 * its last estimate (all its columns) until the part that completed the
 * set has stored the final image, then stores it and says so
 * (hook_late_estimate: 1, or 0 when the final image never came). */
static void late_estimate(struct lmd_farm_split *s, struct lmd_redis *r, double fraction,
			  int after)
{
	if (fraction < 1)
		return;
	for (int i = 0; i < 3000 && !atomic_load(&s->arrived); i++)
		usleep(10000); /* the render thread stores the partial after this estimate */
	if (atomic_load(&s->arrived) != s->parts - 1)
		return;
	if (!after) {
		s->hook_waited = wait_field(r, s->id, "hook_final_stored");
		return;
	}
	reply_free(lmd_redis_cmd(r, "HSET lm:job:%s hook_late_estimate %d", s->id, s->hook_waited));
}

/* ... while the part that completed the set waits, its final image
 * stored, until that estimate is in before it stores the job's end. */
static void final_stored(const struct lmd_farm_split *s, struct lmd_redis *r)
{
	if (s->part < 0 || !s->reduced)
		return;
	reply_free(lmd_redis_cmd(r, "HSET lm:job:%s hook_final_stored 1", s->id));
	wait_field(r, s->id, "hook_late_estimate");
}
#endif

/* The test build's lost part: part 1 of a job with seed 48879, on its
 * first delivery, kills its worker at its first estimate, or (where the
 * part ends before it publishes one) just before its partial is stored,
 * so that the hook fires on every run.  A job with seed 47806 has a part's
 * last estimate come after the final image (late_estimate). */
static void part_hook(struct lmd_farm_split *split, const struct lmd_jobspec *js,
		      long long deliveries)
{
#ifdef LM_TEST_HOOKS
	if (js->params.seed == 48879 && split->part == 1 && deliveries == 1)
		split->before_store = die_now;
	if (js->params.seed == 47806) {
		split->around_estimate = late_estimate;
		split->final_stored = final_stored;
	}
#else
	(void)split;
	(void)js;
	(void)deliveries;
#endif
}

/* Makes an uploaded scene another node took resident here (first use).
 * 0, or -1 with err set. */
static int fetch_scene(struct lmd_farm_worker *w, const char *scene, char *err, size_t errlen)
{
	if (lmd_scenes_exists(w->c.scenes, scene))
		return 0;
	int rc = -1;
	redisReply *m = lmd_redis_cmd(&w->r, "HMGET lm:scene:%s blob name", scene), *b = NULL;
	const char *blob = m && m->type == REDIS_REPLY_ARRAY && m->elements == 2
				   ? str_of(m->element[0]) : NULL;
	if (blob)
		b = lmd_redis_cmd(&w->r, "GET lm:blob:%s", blob);
	if (!str_of(b)) {
		snprintf(err, errlen, "scene '%s' is neither in the library nor uploaded to the farm",
			 scene);
		goto out;
	}
	char id[64], lerr[512];
	const char *name = str_of(m->element[1]) ? m->element[1]->str : "upload";
	int r = lmd_scenes_upload_as(w->c.scenes, b->str, b->len, name, scene, id, sizeof(id),
				     lerr, sizeof(lerr));
	if (r && !lmd_scenes_exists(w->c.scenes, scene)) {
		snprintf(err, errlen, "scene '%s' from the farm: %.400s", scene, lerr);
		goto out;
	}
	lmd_log(LMD_LOG_INFO, "farm scene loaded", "scene=%s blob=%s bytes=%zu", scene, blob, b->len);
	rc = 0;
out:
	reply_free(m);
	reply_free(b);
	return rc;
}

/* A frames job of a per-frame method whose range makes several tasks:
 * its tasks queued (farm_frames.h), 1; 0 when it renders whole; -1 with
 * err set when its range is not the scene's. */
static int frames_tasks(struct lmd_farm_worker *w, const char *id, const struct lmd_jobspec *js,
			char *err, size_t errlen)
{
	int first, count, per, tasks;
	if (!js->frames || js->params.method == LM_METHOD_TENSOR)
		return 0;
	struct lmd_scene_ref *ref;
	if (lmd_scenes_acquire(w->c.scenes, js->scene, NULL, &ref, err, errlen))
		return -1;
	int rc = lmd_farm_frames_plan(js, lmd_scene_ref_scene(ref), &first, &count, &per, &tasks,
				      err, errlen);
	lmd_scenes_release(w->c.scenes, ref);
	if (rc == 1 && lmd_farm_frames_queue(&w->r, id, first, count, per, tasks) >= 0) {
		lmd_farm_publish(w, id);
		lmd_log(LMD_LOG_INFO, "farm frames job queued as tasks", "job=%s frames=%d..%d "
			"tasks=%d frames_per_task=%d", id, first, first + count - 1, tasks, per);
	} else if (rc == 1 && lmd_redis_why(&w->r, err, errlen)) {
		return -1; /* its tasks could not be queued: it ends failed, saying why */
	}
	return rc;
}

/* The refusals of an entry delivered n times (r: its job's fields, as
 * lmd_farm_intake reads them; parts: its split's): cancelled, over
 * --max-deliveries, another build's, a task or part entry of a job not
 * split so.  1 when it ended unrendered (saying why), else 0. */
static int refused(struct lmd_farm_worker *w, const redisReply *r, const char *id, int part,
		   int task, long long n, int parts)
{
	char wire[64];
	lmd_farm_wire(wire, sizeof(wire));
	int max = w->c.max_deliveries; /* options.c: >= 1 */
	const char *cancel = str_of(r->element[1]), *spec = str_of(r->element[2]);
	if (cancel && !strcmp(cancel, "1")) {
		lmd_farm_end_unrendered(w, id, "cancelled", "");
	} else if (n > max) {
		char why[200], what[32] = "";
		if (part >= 0)
			snprintf(what, sizeof(what), "split part %d ", part);
		else if (task >= 0)
			snprintf(what, sizeof(what), "frame task %d ", task);
		snprintf(why, sizeof(why),
			 "%sdelivered %lld times, over --max-deliveries %d (its workers kept dying)",
			 what, n, max);
		atomic_fetch_add(&w->exceeded, 1);
		lmd_farm_end_unrendered(w, id, "failed", why);
		lmd_log(LMD_LOG_WARN, "farm job over its deliveries", "job=%s part=%d deliveries=%lld",
			id, part, n);
	} else if (!spec || r->element[2]->len != sizeof(struct lmd_jobspec) ||
		   !str_of(r->element[4]) || strcmp(r->element[4]->str, wire)) {
		char why[256];
		snprintf(why, sizeof(why),
			 "the job was queued by another build of lumatrixd (wire %.80s, this "
			 "worker's %s): run the same build on every node",
			 str_of(r->element[4]) ? r->element[4]->str : "none", wire);
		lmd_farm_end_unrendered(w, id, "failed", why);
	} else if (task >= 0 && !str_of(r->element[7])) {
		lmd_farm_end_unrendered(w, id, "failed", "a frame task entry of a job that is not "
					"split into frame tasks");
	} else if (part >= 0 && (parts < 2 || parts > LM_SPLIT_MAX || part >= parts)) {
		lmd_farm_end_unrendered(w, id, "failed", "a split part entry of a job that is not split");
	} else {
		return 0;
	}
	return 1;
}

/* Renders the entry (its job's fields r, delivered n times): whole, as a
 * frame task, as frame tasks queued, as a split plan or part.  1 when
 * rendered (the entry handled), 0 when it ended unrendered here (the
 * caller acknowledges it). */
static int render_entry(struct lmd_farm_worker *w, const char *entry, const char *id,
			const redisReply *r, int part, int task, long long n, int parts)
{
	struct lmd_jobspec js;
	struct lmd_farm_split split;
	char err[600];
	int rc;
	memcpy(&js, r->element[2]->str, sizeof(js));
	js.params.split = NULL; /* another process's pointer */
#ifdef LM_TEST_HOOKS
	/* test build only: the poison job (seed 57005) kills its worker
	 * every time it is delivered, as a crashing render would */
	if (js.params.seed == 57005)
		kill(getpid(), SIGKILL);
#endif
	if (fetch_scene(w, js.scene, err, sizeof(err))) {
		lmd_farm_end_unrendered(w, id, "failed", err);
		return 0;
	}
	const char *vs = str_of(r->element[3]);
	unsigned long long base = vs ? strtoull(vs, NULL, 10) : 0;
	long ttl = lmd_farm_ttl(w->c.retention);
	struct lmd_farm_frames fr;
	int frames = js.frames || js.params.method == LM_METHOD_TENSOR;
	if (frames)
		js.split = 0; /* a frames job's tasks are its frames (farm_frames.h) */
	if (task >= 0) {
		if (lmd_farm_frames_task_init(&fr, &w->r, id, task, ttl, err, sizeof(err))) {
			lmd_farm_frames_release(&fr);
			lmd_farm_end_unrendered(w, id, "failed", err);
			return 0;
		}
		lmd_farm_watch_job(w, entry, id, &js, base, NULL, &fr, n);
		lmd_farm_frames_release(&fr);
	} else if (frames && (rc = frames_tasks(w, id, &js, err, sizeof(err))) != 0) {
		if (rc < 0)
			lmd_farm_end_unrendered(w, id, "failed", err);
		return 0; /* its tasks render it */
	} else if (frames) {
		lmd_farm_frames_whole_init(&fr, id, ttl);
		lmd_farm_watch_job(w, entry, id, &js, base, NULL, &fr, n);
		lmd_farm_frames_release(&fr);
	} else if (part >= 0) {
		if (lmd_farm_split_part_init(&split, &w->r, id, parts, part, &w->url, &w->stop,
					     err, sizeof(err))) {
			lmd_farm_split_release(&split);
			lmd_farm_end_unrendered(w, id, "failed", err);
			return 0;
		}
		part_hook(&split, &js, n);
		lmd_farm_watch_job(w, entry, id, &js, base, &split, NULL, n);
		lmd_farm_split_release(&split);
	} else if (js.split >= 2) {
		lmd_farm_split_plan_init(&split, id, js.split);
		lmd_farm_watch_job(w, entry, id, &js, base, &split, NULL, n);
		lmd_farm_split_release(&split);
	} else {
		lmd_farm_watch_job(w, entry, id, &js, base, NULL, NULL, n);
	}
	return 1;
}

void lmd_farm_intake(struct lmd_farm_worker *w, const char *entry, const char *id, int part,
		     int task)
{
	atomic_fetch_add(&w->taken, 1);
	lmd_redis_clear(&w->r); /* what Redis refuses from here is this job's */
	redisReply *r = lmd_redis_cmd(&w->r, "HMGET lm:job:%s state cancel spec version wire "
					     "planned parts tasks",
				      id);
	if (!r)
		return; /* stopping */
	const char *state = r->type == REDIS_REPLY_ARRAY && r->elements == 8
				    ? str_of(r->element[0]) : NULL;
	if (!state || !strcmp(state, "done") || !strcmp(state, "failed") ||
	    !strcmp(state, "cancelled") ||
	    (part < 0 && task < 0 && (str_of(r->element[5]) || str_of(r->element[7])))) {
		/* gone, finished already, or split already (its parts or
		 * tasks are on the stream): never rendered twice */
		lmd_farm_ack(w, entry);
		goto out;
	}
	char dfield[32] = "deliveries";
	if (part >= 0)
		snprintf(dfield, sizeof(dfield), "deliveries:%d", part);
	else if (task >= 0)
		snprintf(dfield, sizeof(dfield), "tdeliveries:%d", task);
	redisReply *d = lmd_redis_cmd(&w->r, "HINCRBY lm:job:%s %s 1", id, dfield);
	long long n = d && d->type == REDIS_REPLY_INTEGER ? d->integer : 0;
	reply_free(d);
	int parts = str_of(r->element[6]) ? atoi(r->element[6]->str) : 0;
	if (!refused(w, r, id, part, task, n, parts) &&
	    render_entry(w, entry, id, r, part, task, n, parts))
		goto out;
	if (parts >= 2) /* ended without rendering: its split keys go */
		lmd_farm_split_cleanup(&w->r, id, parts);
	lmd_farm_ack(w, entry);
out:
	reply_free(r);
}

void lmd_farm_wire(char *buf, size_t len)
{
	snprintf(buf, len, "lmwire/%d/spec=%zu/params=%zu/stats=%zu/at=%zu,%zu,%zu",
		 LMD_FARM_WIRE_FORMAT, sizeof(struct lmd_jobspec), sizeof(struct lm_render_params),
		 sizeof(struct lm_render_stats), offsetof(struct lmd_jobspec, exposure),
		 offsetof(struct lm_render_params, seed),
		 offsetof(struct lm_render_params, preview_columns));
}
