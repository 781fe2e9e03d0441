/* frames_vpls.c -- the frames of one lm_render_frames call posed, with
 * their BVHs (one kept while the geometry holds still), and their VPLs:
 * the particles' start fixed over the animation (the anchor), each frame
 * traced, and for the tensor method the sets aligned on their path ids
 * (frames_state.h).  frames.c renders the frames from these; nothing here
 * calls back into it.  Runs on lm_render_frames' thread.
 */
#include "anim.h"
#include "bvh.h"
#include "frames_state.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A BVH of s: the kept one where s's positions are those it was built
 * from, else a new one (kept in its place when no one holds the old). */
static struct lm_bvh *frame_bvh(struct frames *f, const struct lm_scene *s)
{
	size_t bytes = s->nverts * 3 * sizeof(float);
	if (f->kbvh && s->nverts == f->knverts && !memcmp(s->positions, f->kpos, bytes)) {
		f->kusers++;
		return f->kbvh;
	}
	struct lm_bvh *b = lm_bvh_create(s, f->err, f->errlen);
	if (!b || f->kusers)
		return b;
	float *kp = realloc(f->kpos, bytes + 1);
	if (!kp)
		return b; /* not kept: its user frees it */
	lm_bvh_destroy(f->kbvh);
	memcpy(kp, s->positions, bytes);
	f->kpos = kp;
	f->knverts = s->nverts;
	f->kbvh = b;
	f->kusers = 1;
	return b;
}

void lmi_frames_bvh_release(struct frames *f, struct lm_bvh *b)
{
	if (b && b == f->kbvh)
		f->kusers--;
	else
		lm_bvh_destroy(b);
}

/* The scene of frame `index` of the range posed in *fr (the rest scene
 * when there is no animation) and its BVH in *bvh (frame_bvh_release). */
int lmi_frames_pose(struct frames *f, int index, struct lm_anim_frame *fr,
		    const struct lm_scene **s, struct lm_bvh **bvh)
{
	const struct lm_anim *a = f->rest->anim;
	*s = f->rest;
	if (a) {
		float t = lm_anim_frame_time(a, f->first + index);
		if (lm_anim_pose(a, f->rest, t, fr, f->err, f->errlen))
			return -EINVAL;
		*s = &fr->scene;
	}
	*bvh = frame_bvh(f, *s);
	return *bvh ? 0 : -EINVAL;
}

/* ---- VPLs: traced per frame, aligned on their path ids ---- */

static int cmp_u64(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

/* Replaces each traced set by one of the union's n ids, in id order. */
static int vpls_align(struct frames *f, struct lm_vpl_set **traced)
{
	size_t tot = 0, n = 0;
	for (int i = 0; i < f->count; i++)
		tot += traced[i]->count;
	uint64_t *ids = malloc((tot + 1) * sizeof(*ids));
	if (!ids)
		return -ENOMEM;
	for (int i = 0; i < f->count; i++) {
		memcpy(ids + n, traced[i]->ids, traced[i]->count * sizeof(*ids));
		n += traced[i]->count;
	}
	qsort(ids, n, sizeof(*ids), cmp_u64);
	size_t u = 0;
	for (size_t k = 0; k < n; k++)
		if (!u || ids[k] != ids[u - 1])
			ids[u++] = ids[k];
	for (int i = 0; i < f->count; i++) {
		struct lm_vpl_set *t = traced[i], *a = calloc(1, sizeof(*a));
		if (!a || !(a->vpls = calloc(u + 1, sizeof(*a->vpls))) ||
		    !(a->ids = malloc((u + 1) * sizeof(*a->ids)))) {
			lm_vpl_set_free(a);
			free(ids);
			return -ENOMEM;
		}
		memcpy(a->ids, ids, u * sizeof(*ids));
		/* both id lists ascend (vpl.h): one merge */
		size_t k = 0;
		for (size_t m = 0; m < u; m++) {
			struct lm_vpl *v = &a->vpls[m];
			if (k < t->count && t->ids[k] == ids[m]) {
				*v = t->vpls[k++];
			} else { /* this path lights nothing in this frame */
				v->type = LM_VPL_ORIENTED;
				v->nrm[1] = 1;
			}
			a->ndirect += ids[m] < LM_VPL_PATH_BIT;
		}
		a->count = u;
		a->particles = t->particles;
		a->emitted_power = t->emitted_power;
		f->vsets[i] = a;
	}
	f->nvpls = u;
	free(ids);
	return 0;
}

static int ids_ascend(const struct lm_vpl_set *v)
{
	for (size_t k = 1; k < v->count; k++)
		if (!(v->ids[k] > v->ids[k - 1]))
			return 0;
	return 1;
}

/* Stage "vpls" of the tracing phase: frame `index` of the range about to
 * be traced, its own share done (done < 1: the poses of frames_anchor
 * before frame 0's trace).  -ECANCELED where the callback asks to stop. */
static int vpls_report(struct frames *f, int index, double done)
{
	if (!f->progress)
		return 0;
	struct lm_progress pr = { .stage = "vpls", .estimated_error = -1,
				  .fraction = LM_FRAMES_VPL_SHARE * (index + done) / f->count,
				  .frame = f->first + index };
	return f->progress(f->ud, &pr) ? -ECANCELED : 0;
}

/* The cancel check inside frame index's trace (lm_vpl_params.poll): the
 * frame's share done moves from d0, where its last report left it (frame
 * 0: past frames_anchor's poses), to 1 with the trace's fraction; a check
 * that would not move it is skipped (the report before it just asked). */
struct trace_poll {
	struct frames *f;
	int index, rc;
	double done;
};

static int trace_poll(void *ud, double fraction)
{
	struct trace_poll *tp = ud;
	double done = tp->done + (1 - tp->done) * fraction;
	if (!(done > tp->done))
		return 0;
	tp->done = done;
	return (tp->rc = vpls_report(tp->f, tp->index, done)) != 0;
}

/* ---- the particles' start frame, fixed over the animation ---- */

#define ANCHOR_MIN_COS 0.05f

/* Towards directional light k (scene->lights' index; nlights: the sun)
 * in scene s, or zero where there is none. */
static void light_towards(const struct frames *f, const struct lm_scene *s, size_t k, float w[3])
{
	const struct lm_sky *sky = f->p.sky ? f->p.sky : &s->sky;
	w[0] = w[1] = w[2] = 0;
	if (k < s->nlights && s->lights[k].type == LM_LIGHT_DIRECTIONAL) {
		for (int q = 0; q < 3; q++)
			w[q] = -s->lights[k].direction[q];
	} else if (k == s->nlights && sky->has_sun) {
		memcpy(w, sky->sun_direction, 3 * sizeof(float));
	}
	if (lm_dot(w, w) > 0)
		lm_normalize(w);
}

#define ANCHOR_PROBE 48 /* rays a side of the floor probe's grid */

static int cmp_f(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return x < y ? -1 : x > y;
}

/* The height most of the light's first hits on level surfaces share, in
 * scene s along its mean direction w (unit, towards the light): a grid
 * of rays over the sphere's shadow, the hits whose triangle faces up,
 * and the densest window of their heights (width 1e-3 R).  The bounds'
 * lowest y where no ray lands on a level surface. */
static float anchor_floor(const struct frames *f, const struct lm_scene *s,
			  const struct lm_bvh *b, const float w[3])
{
	float *y = malloc(ANCHOR_PROBE * ANCHOR_PROBE * sizeof(float)), t1[3], t2[3], a[3] = { 1, 0, 0 };
	float R = f->anchor.radius, best = s->bounds_min[1];
	size_t n = 0;
	if (!y)
		return best;
	if (fabsf(w[0]) > 0.7f)
		a[0] = 0, a[1] = 1;
	lm_cross(w, a, t1);
	lm_normalize(t1);
	lm_cross(w, t1, t2);
	for (int i = 0; i < ANCHOR_PROBE; i++)
		for (int k = 0; k < ANCHOR_PROBE; k++) {
			float u = R * (2 * (i + 0.5f) / ANCHOR_PROBE - 1), v = R * (2 * (k + 0.5f) / ANCHOR_PROBE - 1);
			float o[3], d[3], nrm[3];
			struct lm_hit h;
			for (int q = 0; q < 3; q++) {
				o[q] = f->anchor.centre[q] + 2 * R * w[q] + u * t1[q] + v * t2[q];
				d[q] = -w[q];
			}
			if (u * u + v * v > R * R || !lm_bvh_intersect(b, o, d, 0, INFINITY, &h))
				continue;
			lm_scene_tri_geometry(s, h.tri, nrm);
			if (fabsf(nrm[1]) > 0.95f)
				y[n++] = o[1] + h.t * d[1];
		}
	qsort(y, n, sizeof(*y), cmp_f);
	size_t most = 0;
	for (size_t i = 0, j = 0; j < n; j++) {
		while (y[j] - y[i] > 1e-3f * R)
			i++;
		if (j - i + 1 > most) {
			most = j - i + 1;
			best = y[(i + j) / 2];
		}
	}
	free(y);
	return best;
}

/* Light k's disk from its directions over the frames (wk: count x 3).
 * Where the light stays above the horizon (+y, the sky's up) in every
 * frame: the level plane most of its first hits share (anchor_floor: the
 * ground, a floor, a roof), so that a path's hits there stay put while
 * the light moves (elsewhere they move with the light's slope); else the plane through the
 * sphere's centre perpendicular to the directions' mean.  The radius
 * covers the sphere's shadow along each direction (vpl.h); none where a
 * direction is missing or grazes the plane (cos < ANCHOR_MIN_COS). */
static void anchor_light(struct frames *f, const float *wk, const struct lm_scene *s,
			 const struct lm_bvh *b, struct lm_vpl_dir_anchor *d)
{
	float a[3] = { 0, 0, 0 }, up_min = 1;
	memset(d, 0, sizeof(*d));
	for (int i = 0; i < f->a_count; i++) {
		if (!(lm_dot(wk + 3 * i, wk + 3 * i) > 0))
			return;
		for (int q = 0; q < 3; q++)
			a[q] += wk[3 * i + q];
		up_min = fminf(up_min, wk[3 * i + 1]);
	}
	if (!(lm_dot(a, a) > 0))
		return;
	lm_normalize(a);
	float h = 0;
	if (up_min >= ANCHOR_MIN_COS) {
		h = f->anchor.centre[1] - (b ? anchor_floor(f, s, b, a) : s->bounds_min[1]);
		a[0] = a[2] = 0;
		a[1] = 1;
	}
	float rad = 0, csum = 0;
	for (int i = 0; i < f->a_count; i++) {
		float cw = lm_dot(a, wk + 3 * i);
		if (!(cw >= ANCHOR_MIN_COS))
			return;
		rad = fmaxf(rad, f->anchor.radius / cw + fabsf(h) * sqrtf(fmaxf(0, 1 - cw * cw)) / cw);
		csum += cw;
	}
	memcpy(d->axis, a, sizeof(a));
	d->offset = h;
	d->radius = rad;
	d->cos_sel = csum / f->a_count;
}

/* Poses every frame once for the union of their bounds and their
 * directional lights' directions; fills f->anchor.  An animation only:
 * a still scene keeps vpl.c's own start (lm_render's images). */
static int frames_anchor(struct frames *f)
{
	const struct lm_scene *rest = f->rest;
	size_t nd = rest->nlights + 1;
	float lo[3] = { INFINITY, INFINITY, INFINITY }, hi[3] = { -INFINITY, -INFINITY, -INFINITY };
	if (!rest->anim)
		return 0;
	/* the tensor's over its range; a per-frame method's over the whole
	 * animation, so that a frame's VPLs do not depend on the range
	 * (frames.h) */
	f->a_first = f->p.method == LM_METHOD_TENSOR ? f->first : 0;
	f->a_count = f->p.method == LM_METHOD_TENSOR ? f->count : rest->anim->frames;
	float *w = calloc(nd * (size_t)f->a_count * 3 + 1, sizeof(float));
	if (!w || !(f->dir = calloc(nd, sizeof(*f->dir)))) {
		free(w);
		return -ENOMEM;
	}
	for (int i = 0; i < f->a_count; i++) {
		float t = lm_anim_frame_time(rest->anim, f->a_first + i);
		int rc = i ? vpls_report(f, 0, (double)i / f->a_count) : 0;
		if (rc) {
			free(w);
			return rc;
		}
		if (lm_anim_pose(rest->anim, rest, t, &f->frame, f->err, f->errlen)) {
			free(w);
			return -EINVAL;
		}
		const struct lm_scene *s = &f->frame.scene;
		for (int q = 0; q < 3; q++) {
			lo[q] = fminf(lo[q], s->bounds_min[q]);
			hi[q] = fmaxf(hi[q], s->bounds_max[q]);
		}
		for (size_t k = 0; k < nd; k++)
			light_towards(f, s, k, w + 3 * (k * (size_t)f->a_count + (size_t)i));
	}
	float dg[3];
	for (int q = 0; q < 3; q++) {
		f->anchor.centre[q] = 0.5f * (lo[q] + hi[q]);
		dg[q] = hi[q] - lo[q];
	}
	f->anchor.radius = 0.5f * sqrtf(lm_dot(dg, dg));
	if (!(f->anchor.radius > 0))
		f->anchor.radius = 1;
	/* the floor probe runs in the last frame posed, with its BVH (kept) */
	struct lm_bvh *b = frame_bvh(f, &f->frame.scene);
	for (size_t k = 0; k < nd; k++)
		anchor_light(f, w + 3 * k * (size_t)f->a_count, &f->frame.scene, b, &f->dir[k]);
	lmi_frames_bvh_release(f, b);
	f->anchor.dir = f->dir;
	f->anchor.ndir = nd;
	free(w);
	return 0;
}


int lmi_frames_vpls(struct frames *f)
{
	struct lm_vpl_set **traced = calloc((size_t)f->count, sizeof(*traced));
	int rc = 0;
	if (!traced)
		return -ENOMEM;
	if ((rc = vpls_report(f, 0, 0)) != 0 || (rc = frames_anchor(f)) != 0) {
		if (rc == -ENOMEM)
			lm_seterr(f->err, f->errlen, "out of memory for the frames' lights");
		free(traced);
		return rc;
	}
	for (int i = 0; i < f->count && !rc; i++) {
		const struct lm_scene *s;
		struct lm_bvh *bvh = NULL;
		if (i > 0 && (rc = vpls_report(f, i, 0)) != 0)
			break;
		if ((rc = lmi_frames_pose(f, i, &f->frame, &s, &bvh)) == 0) {
			struct lm_vpl_params vp = { .count = f->p.vpls,
						    .seed = f->p.vpl_seed ? f->p.vpl_seed : f->p.seed, .sky = f->p.sky,
						    .no_default_light = f->p.no_default_light,
						    .default_light_on = f->p.default_light_on,
						    .max_bounces = f->p.bounces,
						    .anchor = f->rest->anim ? &f->anchor : NULL };
			struct trace_poll tp = { f, i, 0, 0 };
			if (i == 0 && f->rest->anim && f->a_count > 1)
				tp.done = (double)(f->a_count - 1) / f->a_count;
			vp.poll = trace_poll;
			vp.poll_ud = &tp;
			traced[i] = lm_vpl_trace(s, bvh, &vp, f->err, f->errlen);
			if (!traced[i])
				rc = tp.rc ? tp.rc : -EINVAL;
			else if (!traced[i]->ids || !ids_ascend(traced[i]))
				rc = -EINVAL, lm_seterr(f->err, f->errlen, "vpl: path ids out of order");
		}
		lmi_frames_bvh_release(f, bvh);
	}
	if (!rc && f->p.method != LM_METHOD_TENSOR) {
		/* per-frame methods keep each frame's own set: frames.h */
		for (int i = 0; i < f->count; i++) {
			f->vsets[i] = traced[i];
			f->nvpls = traced[i]->count > f->nvpls ? traced[i]->count : f->nvpls;
			traced[i] = NULL;
		}
	} else if (!rc && (rc = vpls_align(f, traced)) != 0) {
		lm_seterr(f->err, f->errlen, "out of memory aligning the frames' VPLs");
	}
	for (int i = 0; i < f->count; i++)
		lm_vpl_set_free(traced[i]);
	free(traced);
	return rc;
}
