/* farm_watch.c -- watch-and-store (farm_worker_local.h): a taken job
 * queued on this node's own table and render threads, watched with
 * lmd_job_wait_change, its progress, resolved spec, exposure and images
 * (a split part's estimates, a frames job's frames) written to Redis as
 * they come, its entry kept claimed, its end handed to farm_finish.c. */
#include "farm_worker_local.h"
#include "image.h"
#include "log.h"
#include "queue.h"
#include "util.h"

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* What the take thread renders now (NULL: nothing), for the heartbeat. */
static void set_current(struct lmd_farm_worker *w, const char *id, int part, int task)
{
	pthread_mutex_lock(&w->cur_mu);
	if (!id)
		w->cur_job[0] = 0;
	else if (part >= 0)
		snprintf(w->cur_job, sizeof(w->cur_job), "%s part %d", id, part);
	else if (task >= 0)
		snprintf(w->cur_job, sizeof(w->cur_job), "%s task %d", id, task);
	else
		snprintf(w->cur_job, sizeof(w->cur_job), "%s", id);
	pthread_mutex_unlock(&w->cur_mu);
}

/* HSET lm:job:ID field value ... only while the job's hash is there (a
 * late worker's progress must not make an expired job's hash again,
 * without a TTL).  args: field, value pairs (n strings). */
static void hset_live(struct lmd_farm_worker *w, const char *id, int n, const char **args)
{
	static const char lua[] =
		"if redis.call('EXISTS', KEYS[1]) == 0 then return 0 end "
		"return redis.call('HSET', KEYS[1], unpack(ARGV))";
	char key[96];
	snprintf(key, sizeof(key), "lm:job:%s", id);
	const char *argv[12] = { "EVAL", lua, "1", key };
	size_t lens[12] = { 4, strlen(lua), 1, strlen(key) };
	for (int i = 0; i < n && i < 8; i++)
		argv[4 + i] = args[i], lens[4 + i] = strlen(args[i]);
	reply_free(lmd_redis_cmdv(&w->r, 4 + (n < 8 ? n : 8), argv, lens));
}

/* A split part's estimate of the whole image: stored and combined (and
 * the test build's hooks, farm_intake.c: around it, and the lost part's
 * at its first). */
static void part_estimate(struct lmd_farm_worker *w, struct lmd_farm_split *split,
			  const struct lm_image *img, double fraction)
{
	if (split->around_estimate)
		split->around_estimate(split, &w->r, fraction, 0);
	lmd_farm_split_estimate(&w->r, split, img, fraction);
	if (split->around_estimate)
		split->around_estimate(split, &w->r, fraction, 1);
	if (split->before_store)
		split->before_store(split);
}

/* A frames job's frames stored as they come (fr); in the test build, a
 * frame task 1 of a job with seed 51966 kills its worker once its first
 * frame is stored final, on its first delivery (a worker lost mid-task). */
static void frames_push(struct lmd_farm_worker *w, struct lmd_farm_frames *fr,
			struct lmd_job *j, long long deliveries)
{
	lmd_farm_frames_push(fr, &w->r, j);
#ifdef LM_TEST_HOOKS
	if (lmd_job_spec(j)->params.seed == 51966 && fr->task == 1 && deliveries == 1 && fr->finals >= 1)
		kill(getpid(), SIGKILL);
#else
	(void)deliveries;
#endif
}

/* A job being watched: what lmd_farm_watch_job was given, and the
 * local job. */
struct watch {
	struct lmd_farm_worker *w;
	const char *entry, *id;
	const struct lmd_jobspec *spec0;
	unsigned long long base;
	struct lmd_farm_split *split;
	struct lmd_farm_frames *fr;
	long long deliveries;
	struct lmd_job *j;
	int part, task, sub;        /* a split part, a frame task: either */
};

/* The job taken: who renders it (part_worker, task_worker or the job's
 * state and worker), its event "taken", published. */
static void mark_taken(const struct watch *x)
{
	struct lmd_farm_worker *w = x->w;
	const char *id = x->id;
	struct lmd_farm_split *split = x->split;
	struct lmd_farm_frames *fr = x->fr;
	int part = x->part, task = x->task;
	long long deliveries = x->deliveries;
	set_current(w, id, part ? split->part : -1, task ? fr->task : -1);
	if (part) {
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s part_worker:%d %s", id, split->part,
					 w->me));
		lmd_farm_event(&w->r, id, NULL, "taken", "part %d by %s (delivery %lld)", split->part,
			       w->me, deliveries);
	} else if (task) { /* a tasked job's worker: the one that took a task last */
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s task_worker:%d %s worker %s", id,
					 fr->task, w->me, w->me));
		lmd_farm_event(&w->r, id, NULL, "taken", "task %d (frames %d..%d) by %s (delivery %lld)",
			       fr->task, fr->t_first, fr->t_first + fr->t_count - 1, w->me, deliveries);
	} else {
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s state running stage load progress 0 "
						"worker %s error %s",
					 id, w->me, ""));
		lmd_farm_event(&w->r, id, NULL, "taken", "by %s (delivery %lld)", w->me, deliveries);
	}
	reply_free(lmd_redis_cmd(&w->r, "HDEL lm:job:%s lost", id));
	if (split || task)
		reply_free(lmd_redis_cmd(&w->r, "HINCRBY lm:job:%s %s 1", id,
					 task ? "task_renders" : part ? "part_renders" : "plan_renders"));
	lmd_farm_publish(w, id);
	lmd_log(LMD_LOG_INFO, "farm job taken", "job=%s entry=%s worker=%s part=%d task=%d", id,
		x->entry, w->me, split ? split->part : -2, fr ? fr->task : -2);
}

/* What it runs with (visibility, dmin...), for the api nodes, once the
 * job reads resolved: 1 when sent. */
static int send_rspec(const struct watch *x)
{
	struct lmd_farm_worker *w = x->w;
	const struct lmd_jobspec *spec0 = x->spec0;
	const char *id = x->id;
	struct lmd_jobspec rs;
	if (!lmd_job_spec_copy(x->j, &rs))
		return 0;
	rs.params.split = NULL;
	if (x->task) { /* the job's range, not this task's; the first task's stays */
		rs.params.frame_start = spec0->params.frame_start;
		rs.params.frame_end = spec0->params.frame_end;
		rs.params.frame_end_set = spec0->params.frame_end_set;
	}
	reply_free(lmd_redis_cmd(&w->r, "%s lm:job:%s rspec %b", x->task ? "HSETNX" : "HSET",
				 id, (const char *)&rs, sizeof(rs)));
	char why[256];
	if (spec0->split >= 2 && !lm_split_applies(&rs.params, why, sizeof(why))) {
		char note[400];
		snprintf(note, sizeof(note), "split %d: rendered whole (%s)", spec0->split,
			 why);
		reply_free(lmd_redis_cmd(&w->r, "HSET lm:job:%s note %s", id, note));
		lmd_farm_event(&w->r, id, NULL, "note", "%s", note);
	}
	return 1;
}

/* The job's exposure (once) and its new image versions, stored as they
 * come (fin: the job has ended); 1 when an image was. */
static int store_images(const struct watch *x, const struct lmd_job_snapshot *snap, int fin,
			const char *stage, double progress, int *exposure_sent, uint64_t *last_v)
{
	struct lmd_farm_worker *w = x->w;
	struct lmd_farm_split *split = x->split;
	const char *id = x->id;
	int part = x->part, changed = 0;
	struct lmd_frame *f = lmd_job_frame(x->j);
	/* a part's last estimate comes just before its end: kept */
	int keep = !fin || (part && !split->reduced && snap->state == LMD_DONE);
	if (f && !*exposure_sent && !isnan(f->exposure)) { /* before the image: see queue_redis.c */
		char ex[32];
		snprintf(ex, sizeof(ex), "%.9g", (double)f->exposure);
		const char *kv[] = { "exposure", ex };
		hset_live(w, id, 2, kv);
		*exposure_sent = 1;
	}
	if (f && f->version > *last_v && keep) {
		if (part) /* the part's share done: its progress in "columns" */
			part_estimate(w, split, f->img,
				      fin ? 1.0 : strcmp(stage, "columns") ? 0 : progress);
		else if (!x->fr) /* a frames job's images go by frame */
			lmd_farm_store_image(w, id, f->img, x->base + f->version);
		*last_v = f->version;
		changed = 1;
	}
	lmd_frame_put(f);
	return changed;
}

/* Resets the entry's idle time (nobody takes it over) and cancels the job
 * when Redis says so (DELETE, or a task of a job that ended). */
static void keep_claimed(const struct watch *x)
{
	struct lmd_farm_worker *w = x->w;
	reply_free(lmd_redis_cmd(&w->r, "XCLAIM " LMD_FARM_STREAM " " LMD_FARM_GROUP
					" %s 0 %s JUSTID",
				 w->me, x->entry));
	redisReply *c = lmd_redis_cmd(&w->r, "HMGET lm:job:%s cancel state", x->id);
	if (c && c->type == REDIS_REPLY_ARRAY && c->elements == 2 &&
	    ((str_of(c->element[0]) && !strcmp(c->element[0]->str, "1")) ||
	     (x->task && str_of(c->element[1]) && (!strcmp(c->element[1]->str, "failed") ||
	      !strcmp(c->element[1]->str, "cancelled")))))
		lmd_job_cancel(x->j); /* a task of a job that ended: no use going on */
	reply_free(c);
}

/* Watches the job until it ends (stored as it goes); 1 when this worker
 * is stopping (the job cancelled here, left for another worker), else
 * 0 with *progress its last. */
static int watch(const struct watch *x, double *progress_out)
{
	struct lmd_farm_worker *w = x->w;
	struct lmd_job *j = x->j;
	double claim = w->c.claim_after, last_claim = lm_now(); /* options.c: > 0 */
	uint64_t seq = 0, last_v = 0;
	char stage[16] = "";
	struct lmd_job_snapshot snap;
	double progress = -1;
	int stopped = 0, exposure_sent = 0, rspec_sent = x->part;
	for (;;) {
		seq = lmd_job_wait_change(j, seq, 0.25);
		if (atomic_load(&w->stop) && !stopped) {
			stopped = 1;
			lmd_job_cancel(j);
		}
		if (w->r.refused[0] && !stopped && snap.state < LMD_DONE)
			lmd_job_cancel(j); /* Redis refuses its writes: no use going on (below) */
		lmd_job_snapshot(j, &snap);
		int fin = snap.state >= LMD_DONE;
		int changed = strcmp(stage, snap.stage) || snap.progress != progress;
		snprintf(stage, sizeof(stage), "%s", snap.stage);
		progress = snap.progress;
		if (stopped) {
			if (fin)
				break;
			continue;
		}
		if (!rspec_sent && send_rspec(x))
			rspec_sent = changed = 1;
		if (store_images(x, &snap, fin, stage, progress, &exposure_sent, &last_v))
			changed = 1;
		if (x->fr) /* after the exposure: the api node encodes with it */
			frames_push(w, x->fr, j, x->deliveries);
		if (fin)
			break;
		if (changed && !x->sub) {
			char ps[32];
			snprintf(ps, sizeof(ps), "%.6f", progress);
			const char *kv[] = { "stage", stage, "progress", ps };
			hset_live(w, x->id, 4, kv);
			lmd_farm_publish(w, x->id);
		}
		if (lm_now() - last_claim > claim / 3) {
			keep_claimed(x);
			last_claim = lm_now();
		}
	}
	*progress_out = progress;
	return stopped;
}

/* The watched job's end: a plan's parts queued, a frame task's end, a
 * part done while others are still to come, or the job's end stored. */
static void end_of(const struct watch *x, double progress)
{
	struct lmd_farm_worker *w = x->w;
	const char *entry = x->entry, *id = x->id;
	struct lmd_farm_split *split = x->split;
	struct lmd_farm_frames *fr = x->fr;
	struct lmd_job *j = x->j;
	int part = x->part;
	struct lmd_job_snapshot snap;
	lmd_job_snapshot(j, &snap);
	int done = snap.state == LMD_DONE;
	if (done && split && !part && split->plan_buf) {
		/* the plan: the parts go on the stream, the job's entry is done */
		if (lmd_farm_split_queue(&w->r, split) >= 0) {
			lmd_farm_event(&w->r, id, NULL, "split", "into %d parts (%zu columns) by %s",
				       split->parts, snap.stats.columns, w->me);
			lmd_farm_publish(w, id);
			lmd_farm_ack(w, entry);
			lmd_log(LMD_LOG_INFO, "farm job split", "job=%s parts=%d columns=%zu", id,
				split->parts, snap.stats.columns);
		} else if (w->r.refused[0]) {
			lmd_farm_fail_refused(w, entry, id, split->parts);
		}
		return;
	}
	if (x->task) {
		frames_push(w, fr, j, x->deliveries); /* the last frames */
		lmd_farm_task_end(w, entry, j, fr);
		return;
	}
	if (fr)
		frames_push(w, fr, j, x->deliveries);
	if (done && part && !split->reduced) { /* other parts still to come */
		lmd_farm_event(&w->r, id, NULL, "part_done", "part %d by %s", split->part, w->me);
		lmd_farm_publish(w, id);
		lmd_farm_ack(w, entry);
		lmd_log(LMD_LOG_INFO, "farm split part done", "job=%s part=%d", id, split->part);
		return;
	}
	lmd_farm_store_end(w, entry, id, j, x->base, progress,
			   split && (part || split->plan_buf) ? split : NULL);
}

void lmd_farm_watch_job(struct lmd_farm_worker *w, const char *entry, const char *id,
			const struct lmd_jobspec *spec0, unsigned long long base,
			struct lmd_farm_split *split, struct lmd_farm_frames *fr,
			long long deliveries)
{
	struct lmd_jobspec spec = *spec0;
	spec.params.split = split ? &split->ls : NULL;
	int task = fr && fr->task >= 0;
	if (task) { /* the task's frames, as a frames job of its own */
		spec.frames = 1;
		spec.params.frame_start = fr->t_first;
		spec.params.frame_end = fr->t_first + fr->t_count - 1;
		spec.params.frame_end_set = 1;
	}
	struct lmd_job *j = lmd_jobs_add_as(w->c.jobs, &spec, id);
	int part = split && split->part >= 0;
	if (!j)
		return;
	if (lmd_queue_push(w->c.queue, j)) {
		lmd_jobs_remove(w->c.jobs, j);
		lmd_job_put(j);
		return;
	}
	struct watch x = { .w = w, .entry = entry, .id = id, .spec0 = spec0, .base = base,
			   .split = split, .fr = fr, .deliveries = deliveries, .j = j,
			   .part = part, .task = task, .sub = part || task };
	mark_taken(&x);
	double progress;
	if (watch(&x, &progress)) /* left pending: another worker renders it */
		lmd_log(LMD_LOG_INFO, "farm job left for another worker", "job=%s", id);
	else if (w->r.refused[0])
		lmd_farm_fail_refused(w, entry, id, split ? split->parts : 0);
	else
		end_of(&x, progress);
	set_current(w, NULL, -1, -1);
	lmd_jobs_remove(w->c.jobs, j);
	lmd_job_put(j);
}
