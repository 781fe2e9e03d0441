/* job_anim.c -- the animation frames of a frames job: one slot per frame
 * of the range, each with its state and chain of image versions; see
 * jobs.h ("animation frames").
 *
 * Owns the slots (j->anim, allocated once by lmd_job_anim_range, freed
 * with the job) and the versions they hold.  Everything here runs under
 * the job's mu, as the rest of the job; a change bumps j->seq and
 * broadcasts j->cv, so long-polls and streams wake for a frame's version
 * as for the main image's.
 */
#include "jobs_local.h"
#include "image.h"
#include "vpl.h"

#include <errno.h>
#include <stdlib.h>

static const char *const anim_state_names[] = { "pending", "rendering", "done" };

const char *lmd_anim_state_name(enum lmd_anim_state s)
{
	return (unsigned)s <= LMD_ANIM_DONE ? anim_state_names[s] : "?";
}

/* The slot of frame n, or NULL outside the range (j->mu held). */
static struct lmd_anim_slot *slot_locked(struct lmd_job *j, int n)
{
	if (!j->anim || n < j->anim_first || n - j->anim_first >= j->anim_count)
		return NULL;
	return &j->anim[n - j->anim_first];
}

int lmd_job_anim_range(struct lmd_job *j, int first, int count)
{
	int rc = 0;
	if (count < 1)
		return -EINVAL;
	pthread_mutex_lock(&j->mu);
	if (j->anim) {
		rc = j->anim_first == first && j->anim_count == count ? 0 : -EINVAL;
	} else if (!(j->anim = calloc((size_t)count, sizeof(*j->anim)))) {
		rc = -ENOMEM;
	} else {
		j->anim_first = first;
		j->anim_count = count;
		j->anim_current = -1;
		j->seq++;
		pthread_cond_broadcast(&j->cv);
	}
	pthread_mutex_unlock(&j->mu);
	if (!rc)
		lmd_job_notify(j);
	return rc;
}

int lmd_job_is_frames(struct lmd_job *j)
{
	pthread_mutex_lock(&j->mu);
	int r = j->spec.frames || j->spec.params.method == LM_METHOD_TENSOR;
	pthread_mutex_unlock(&j->mu);
	return r;
}

int lmd_job_anim_get_range(struct lmd_job *j, int *first, int *count)
{
	pthread_mutex_lock(&j->mu);
	int r = j->anim != NULL;
	if (r) {
		*first = j->anim_first;
		*count = j->anim_count;
	}
	pthread_mutex_unlock(&j->mu);
	return r;
}

void lmd_job_anim_begin(struct lmd_job *j, int n)
{
	pthread_mutex_lock(&j->mu);
	struct lmd_anim_slot *s = slot_locked(j, n);
	int changed = s && (j->anim_current != n || s->state == LMD_ANIM_PENDING);
	if (changed) {
		if (s->state == LMD_ANIM_PENDING)
			s->state = LMD_ANIM_RENDERING;
		j->anim_current = n;
		j->seq++;
		pthread_cond_broadcast(&j->cv);
	}
	pthread_mutex_unlock(&j->mu);
	if (changed)
		lmd_job_notify(j);
}

int lmd_job_anim_publish(struct lmd_job *j, int n, const struct lm_image *img, int final,
			 double estimated_error, const struct lm_render_stats *st)
{
	struct lmd_frame *f = lmd_frame_new(img, final), *m = lmd_frame_new(img, 0);
	struct lmd_frame *old = NULL, *old_main = NULL;
	int rc = 0;
	pthread_mutex_lock(&j->mu);
	struct lmd_anim_slot *s = slot_locked(j, n);
	if (!s) {
		rc = -ERANGE;
		goto out;
	}
	if (!f || !m) {
		rc = -ENOMEM;
		goto out;
	}
	f->exposure = m->exposure = j->spec.exposure;
	f->version = s->image ? s->image->version + 1 : s->dropped + 1;
	old = s->image;
	s->image = f;
	f = NULL;
	if (estimated_error >= 0) {
		s->estimated_error = estimated_error;
		s->has_estimate = 1;
	}
	if (final && s->state != LMD_ANIM_DONE) {
		s->state = LMD_ANIM_DONE;
		j->anim_done++;
	} else if (s->state == LMD_ANIM_PENDING) {
		s->state = LMD_ANIM_RENDERING;
	}
	if (final && st) {
		s->stats = *st;
		s->has_stats = 1;
		if (st->estimated_error >= 0) {
			s->estimated_error = st->estimated_error;
			s->has_estimate = 1;
		}
	}
	j->anim_current = n;
	/* the main image: final once every frame of the range is in */
	m->final = j->anim_done == j->anim_count;
	old_main = lmd_job_set_main_locked(j, m); /* bumps seq, broadcasts */
	m = NULL;
out:
	pthread_mutex_unlock(&j->mu);
	if (!rc)
		lmd_job_notify(j);
	lmd_frame_put(f);
	lmd_frame_put(m);
	lmd_frame_put(old);
	lmd_frame_put(old_main);
	return rc;
}

struct lmd_frame *lmd_job_anim_image(struct lmd_job *j, int n, enum lmd_anim_state *state,
				     uint64_t *dropped, int *rc)
{
	struct lmd_frame *f = NULL;
	pthread_mutex_lock(&j->mu);
	struct lmd_anim_slot *s = slot_locked(j, n);
	if (rc)
		*rc = s ? 0 : -ERANGE;
	if (s) {
		if ((f = s->image) != NULL)
			atomic_fetch_add(&f->refs, 1);
		if (state)
			*state = s->state;
		if (dropped)
			*dropped = s->dropped;
	}
	pthread_mutex_unlock(&j->mu);
	return f;
}

struct lmd_frame *lmd_job_anim_wait(struct lmd_job *j, int n, uint64_t after, double timeout)
{
	struct timespec ts = lmd_job_deadline(timeout);
	struct lmd_frame *f = NULL;
	pthread_mutex_lock(&j->mu);
	struct lmd_anim_slot *s;
	while ((s = slot_locked(j, n)) != NULL && j->state < LMD_DONE &&
	       (!s->image || s->image->version <= after))
		if (pthread_cond_timedwait(&j->cv, &j->mu, &ts) == ETIMEDOUT)
			break;
	if (s && (f = s->image) != NULL)
		atomic_fetch_add(&f->refs, 1);
	pthread_mutex_unlock(&j->mu);
	return f;
}

size_t lmd_job_anim_bytes_locked(struct lmd_job *j)
{
	size_t b = 0;
	for (int k = 0; k < j->anim_count; k++)
		if (j->anim[k].image)
			b += lmd_frame_bytes(j->anim[k].image);
	return b;
}

size_t lmd_job_anim_drop_locked(struct lmd_job *j)
{
	size_t b = 0;
	for (int k = 0; k < j->anim_count; k++) {
		struct lmd_anim_slot *s = &j->anim[k];
		if (!s->image)
			continue;
		b += lmd_frame_bytes(s->image);
		s->dropped = s->image->version;
		lmd_frame_put(s->image);
		s->image = NULL;
	}
	return b;
}

/* One frame's entry in the job document. */
static json_t *slot_json(const struct lmd_anim_slot *s, int n)
{
	uint64_t v = s->image ? s->image->version : s->dropped;
	json_t *o = json_pack("{s:i, s:s, s:I, s:o}", "frame", n, "state",
			      lmd_anim_state_name(s->state), "version", (json_int_t)v,
			      "estimated_error",
			      s->has_estimate ? json_real(s->estimated_error) : json_null());
	if (s->dropped && !s->image)
		json_object_set_new(o, "dropped", json_true());
	if (s->has_stats) {
		const struct lm_render_stats *st = &s->stats;
		if (st->t_total > 0) /* 0: not timed */
			json_object_set_new(o, "seconds", json_real(st->t_total));
		json_object_set_new(o, "counts",
				    json_pack("{s:I, s:I, s:I}", "columns", (json_int_t)st->columns,
					      "shadow_maps", (json_int_t)st->shadow_maps, "passes",
					      (json_int_t)st->passes));
		if (st->stopped_by[0])
			json_object_set_new(o, "stopped_by", json_string(st->stopped_by));
	}
	return o;
}

void lmd_job_anim_json_locked(struct lmd_job *j, json_t *o)
{
	if (!j->anim)
		return;
	json_t *params = json_object_get(o, "params");
	if (params) { /* the resolved range (the renderer's params JSON has none) */
		json_object_set_new(params, "frame_start", json_integer(j->anim_first));
		json_object_set_new(params, "frame_end",
				    json_integer(j->anim_first + j->anim_count - 1));
	}
	json_t *a = json_array();
	for (int k = 0; k < j->anim_count; k++)
		json_array_append_new(a, slot_json(&j->anim[k], j->anim_first + k));
	json_object_set_new(o, "frames", a);
	json_object_set_new(o, "frames_done", json_integer(j->anim_done));
	json_object_set_new(o, "frame_current",
			    j->anim_current >= 0 ? json_integer(j->anim_current) : json_null());
}

void lmd_job_anim_free(struct lmd_job *j)
{
	for (int k = 0; k < j->anim_count; k++)
		lmd_frame_put(j->anim[k].image);
	free(j->anim);
	j->anim = NULL;
	j->anim_count = 0;
}
