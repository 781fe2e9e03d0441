/* frames.c -- lm_render_frames: pose, trace and align VPLs per frame, then
 * lm_render per frame or the tensor method over the range; see frames.h.
 *
 * Owns the aligned VPL sets (one per frame of the range, all of the
 * union's size) for the length of a call, and, for the tensor method, the
 * per-frame jobs it opens and closes (frame_open / frame_close: posed
 * scene, BVH, G-buffer, oracle, job buffers, in f->slots; kept from the
 * rows visit to the columns visit within the cache's budget), the kept
 * BVH (kbvh, shared while the geometry holds still) and the animation's
 * particle start frame (anchor, dir).
 */
#include "frames.h"
#include "anim.h"
#include "bvh.h"
#include "frames_local.h"
#include "gl.h"
#include "image.h"
#include "render.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LM_FRAMES_MAX_REDUCED ((size_t)4 << 30) /* bytes of the tensor's rows x VPLs x frames */
#define LM_FRAMES_VPL_SHARE 0.1 /* of the sequence's progress: the VPL tracing (frames.h) */

int lm_frames_range(const struct lm_scene *scene, const struct lm_render_params *p, int *first,
		    int *last, char *err, size_t errlen)
{
	int n = scene->anim ? scene->anim->frames : 1;
	int a = p->frame_start, b = p->frame_end < 0 || (p->frame_end == 0 && !p->frame_end_set)
					    ? n - 1
					    : p->frame_end;
	if (a < 0 || b < a || b >= n) {
		lm_seterr(err, errlen, "frames %d..%d out of range: the scene has %d frame%s, 0..%d", a,
			  b, n, n == 1 ? "" : "s", n - 1);
		return -EINVAL;
	}
	*first = a;
	*last = b;
	return 0;
}

struct frames {
	const struct lm_scene *rest;
	struct lm_render_params p;  /* resolved */
	int first, count;
	int a_first, a_count;       /* the frames the particles' start is fixed over */
	struct lm_vpl_set **vsets;  /* count, aligned */
	size_t nvpls;
	/* the particles' start frame over the animation (vpl.h) */
	struct lm_vpl_anchor anchor;
	struct lm_vpl_dir_anchor *dir; /* nlights + 1 */
	lm_frame_fn on_frame;
	lm_progress_fn progress;
	void *ud;
	struct lm_render_stats *fstats; /* count: each frame's */
	char *err;
	size_t errlen;
	/* progress: frame `index` of the current visit maps its own fraction
	 * f to lo + span * (index + f) / count */
	double lo, span;
	int index, opens;
	/* the pose of the frame at hand (VPLs, per-frame methods) */
	struct lm_anim_frame frame;
	/* the kept BVH: shared by every frame whose posed positions equal
	 * kpos (nothing moved the geometry), users counting who holds it */
	struct lm_bvh *kbvh;
	float *kpos;
	size_t knverts;
	int kusers;
	/* tensor: each frame's job, open from its rows visit to its columns
	 * visit where the cache's budget allows (cache_bytes of cache_limit) */
	struct fslot *slots;
	size_t cache_bytes, cache_limit;
	double t_open;
	const struct lm_render_stats *cs; /* the tensor's: its clustering time */
	double t_tensor[3];        /* the tensor's rows, clustering and columns times */
};

struct fslot {
	int open;
	size_t bytes;              /* estimated, counted in cache_bytes */
	struct lm_anim_frame frame;
	struct lm_bvh *bvh;
	struct lm_gbuffer *gbuf;
	struct lm_oracle *oracle;
	struct lmi_job job;
};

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

static void frame_bvh_release(struct frames *f, struct lm_bvh *b)
{
	if (b && b == f->kbvh)
		f->kusers--;
	else
		lm_bvh_destroy(b);
}

/* The scene of frame `index` of the range posed in *fr (the rest scene
 * when there is no animation) and its BVH in *bvh (frame_bvh_release). */
static int frame_pose(struct frames *f, int index, struct lm_anim_frame *fr,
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
	frame_bvh_release(f, b);
	f->anchor.dir = f->dir;
	f->anchor.ndir = nd;
	free(w);
	return 0;
}


static int frames_vpls(struct frames *f)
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
		if ((rc = frame_pose(f, i, &f->frame, &s, &bvh)) == 0) {
			struct lm_vpl_params vp = { .count = f->p.vpls,
						    .seed = f->p.vpl_seed ? f->p.vpl_seed : f->p.seed, .sky = f->p.sky,
						    .no_default_light = f->p.no_default_light,
						    .default_light_on = f->p.default_light_on,
						    .max_bounces = f->p.bounces,
						    .anchor = f->rest->anim ? &f->anchor : NULL };
			traced[i] = lm_vpl_trace(s, bvh, &vp, f->err, f->errlen);
			if (!traced[i])
				rc = -EINVAL;
			else if (!traced[i]->ids || !ids_ascend(traced[i]))
				rc = -EINVAL, lm_seterr(f->err, f->errlen, "vpl: path ids out of order");
		}
		frame_bvh_release(f, bvh);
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

/* ---- progress ---- */

static int frames_progress(void *ud, const struct lm_progress *pr)
{
	struct frames *f = ud;
	if (!f->progress)
		return 0;
	struct lm_progress q = *pr;
	q.fraction = LM_FRAMES_VPL_SHARE +
		     (1 - LM_FRAMES_VPL_SHARE) * (f->lo + f->span * (f->index + pr->fraction) / f->count);
	q.frame = f->first + f->index;
	return f->progress(f->ud, &q);
}

static void stats_add(struct lm_render_stats *t, const struct lm_render_stats *s)
{
	t->t_vpls += s->t_vpls;
	t->t_gbuffer += s->t_gbuffer;
	t->t_oracle += s->t_oracle;
	t->t_rows += s->t_rows;
	t->t_clustering += s->t_clustering;
	t->t_columns += s->t_columns;
	t->t_device_wait += s->t_device_wait;
	t->rows += s->rows;
	t->columns += s->columns;
	t->shadow_maps += s->shadow_maps;
	t->gather_points += s->gather_points;
	t->edge_pixels += s->edge_pixels;
	t->progress_updates += s->progress_updates;
	t->passes = s->passes;
	t->nvpls = s->nvpls;
	t->dmin = s->dmin;
	t->visibility = s->visibility;
	t->default_light |= s->default_light;
	if (s->passes >= 2 && s->estimated_error > t->estimated_error) /* the worst frame's */
		t->estimated_error = s->estimated_error;
	if (!t->visibility_why[0])
		memcpy(t->visibility_why, s->visibility_why, sizeof(t->visibility_why));
}

static int frame_hand(struct frames *f, int index, const struct lm_image *img)
{
	struct lm_frame_out o = { .frame = f->first + index, .index = index, .count = f->count,
				  .image = img, .stats = &f->fstats[index] };
	o.time = f->rest->anim ? lm_anim_frame_time(f->rest->anim, o.frame) : 0;
	return f->on_frame && f->on_frame(f->ud, &o) ? -ECANCELED : 0;
}

/* ---- every method but tensor: lm_render per frame ---- */

static int frames_each(struct frames *f)
{
	int rc = 0;
	f->lo = 0;
	f->span = 1;
	for (int i = 0; i < f->count && !rc; i++) {
		const struct lm_scene *s;
		struct lm_bvh *bvh = NULL;
		struct lm_image *img = NULL;
		f->index = i;
		if ((rc = frame_pose(f, i, &f->frame, &s, &bvh)) == 0) {
			struct lm_render_params q = f->p;
			q.vpl_set = f->vsets[i];
			rc = lm_render(s, bvh, &q, &img, &f->fstats[i], frames_progress, f, f->err,
				       f->errlen);
		}
		if (!rc)
			rc = frame_hand(f, i, img);
		lm_image_free(img);
		frame_bvh_release(f, bvh);
	}
	return rc;
}

/* ---- tensor: the frames' jobs ---- */

static void slot_free(struct frames *f, struct fslot *sl)
{
	lmi_job_device_release(&sl->job);
	lmi_job_buffers_free(&sl->job);
	if (sl->oracle && sl->oracle != f->p.oracle)
		lm_oracle_destroy(sl->oracle);
	lm_gbuffer_free(sl->gbuf);
	frame_bvh_release(f, sl->bvh);
	lm_anim_frame_release(&sl->frame);
	f->cache_bytes -= sl->bytes;
	memset(sl, 0, sizeof(*sl));
}

/* What an open frame holds, roughly: its pose (positions, normals), its
 * own BVH where the geometry moved (Embree's, about 64 bytes a triangle
 * with its vertex copy), the G-buffer and the job's buffers. */
static size_t slot_bytes(const struct frames *f, const struct fslot *sl)
{
	const struct lm_scene *s = sl->job.scene;
	size_t npix = (size_t)sl->gbuf->width * sl->gbuf->height, n = sl->gbuf->count;
	size_t b = f->rest->anim ? s->nverts * 6 * sizeof(float) : 0;
	if (sl->bvh != f->kbvh)
		b += s->ntris * 64 + s->nverts * 12;
	b += n * (sizeof(struct lm_gather) + 1 + 5 * sizeof(float)) + npix * 4;
	return b + npix * 3 * (3 * sizeof(float) + sizeof(double)) + n * 3 * sizeof(float);
}

/* The job of a slot whose pose, BVH, G-buffer and oracle are made: fresh
 * buffers and counters every visit. */
static int slot_job(struct frames *f, struct fslot *sl, int index, double t)
{
	lmi_job_device_release(&sl->job);
	lmi_job_buffers_free(&sl->job);
	const struct lm_scene *s = sl->job.scene;
	sl->job = (struct lmi_job){ .scene = s, .bvh = sl->bvh, .params = &f->p,
				   .vset = f->vsets[index], .gbuf = sl->gbuf, .oracle = sl->oracle,
				   .stats = &f->fstats[index], .progress = frames_progress, .ud = f,
				   .err = f->err, .errlen = f->errlen,
				   .t_origin = f->p.t_origin > 0 ? f->p.t_origin : t };
	return lmi_job_buffers(&sl->job);
}

static void frame_close(void *ud, int index, struct lmi_job *j)
{
	struct frames *f = ud;
	struct fslot *sl = &f->slots[index];
	(void)j;
	f->fstats[index].t_total += lm_now() - f->t_open;
	if (!sl->open)
		return;
	/* kept for the columns' visit where the budget allows */
	if (f->opens <= f->count && sl->bytes) {
		lmi_job_device_release(&sl->job);
		return;
	}
	slot_free(f, sl);
}

static int frame_open(void *ud, int index, struct lmi_job **out)
{
	struct frames *f = ud;
	const struct lm_render_params *p = &f->p;
	struct lm_render_stats *st = &f->fstats[index];
	struct fslot *sl = &f->slots[index];
	const struct lm_scene *s;
	int rc;
	double t = f->t_open = lm_now();
	f->index = index;
	/* the rows' visit maps to 0 .. 0.4 of the sequence, the columns' to 0.45 .. 1 */
	f->opens++;
	f->lo = f->opens <= f->count ? 0 : 0.45;
	f->span = f->opens <= f->count ? 0.4 : 0.55;
	if (sl->open) {
		if ((rc = slot_job(f, sl, index, t)) != 0)
			goto fail;
		*out = &sl->job;
		return 0;
	}
	sl->open = 1;
	if ((rc = frame_pose(f, index, &sl->frame, &s, &sl->bvh)) != 0)
		goto fail;
	sl->gbuf = lm_gbuffer_create_spp(s, sl->bvh,
					 p->camera ? p->camera : lm_scene_pick_camera(s, p->camera_pick),
					 p->sky, p->width, p->height,
					 p->spp, f->err, f->errlen);
	if (!sl->gbuf) {
		rc = -EINVAL;
		goto fail;
	}
	st->t_gbuffer += lm_now() - t;
	st->gather_points = sl->gbuf->samples;
	st->edge_pixels = sl->gbuf->edge_pixels;
	st->nvpls = f->nvpls;
	st->dmin = p->dmin;
	st->visibility = p->visibility;
	double to = lm_now();
	struct lm_oracle_desc od = { .visibility = p->visibility, .scene = s, .bvh = sl->bvh,
				     .gl = p->gl, .shader_dir = p->shader_dir,
				     .cube_size = p->cube_size, .threads = p->threads,
				     .dmin = p->dmin };
	if (!(sl->oracle = lm_oracle_create(&od, f->err, f->errlen))) {
		rc = -EINVAL;
		goto fail;
	}
	sl->job.scene = s;
	if ((rc = slot_job(f, sl, index, t)) != 0)
		goto fail;
	st->t_oracle += lm_now() - to;
	size_t b = slot_bytes(f, sl);
	if (f->opens <= f->count && f->count > 1 && f->cache_bytes + b <= f->cache_limit) {
		sl->bytes = b;
		f->cache_bytes += b;
	}
	*out = &sl->job;
	return 0;
fail:
	slot_free(f, sl);
	return rc;
}

static int frame_done(void *ud, int index, struct lmi_job *j)
{
	struct frames *f = ud;
	/* the frame's time: both its visits and its share of the clustering */
	double t = lm_now();
	f->fstats[index].t_total += t - f->t_open + f->cs->t_clustering / f->count;
	f->t_open = t;
	return frame_hand(ud, index, j->image);
}

static int frames_tensor(struct frames *f, struct lm_render_stats *total)
{
	size_t R = 0;
	/* the reduced tensor: rows (and the grid's rounding, up to 2x) x 3 x VPLs x frames */
	R = (size_t)f->p.rows * 3 * sizeof(float) * f->nvpls * (size_t)f->count;
	if (R > LM_FRAMES_MAX_REDUCED) {
		lm_seterr(f->err, f->errlen,
			  "tensor: %d rows x %zu VPLs x %d frames is a %.1f GB reduced tensor (limit %.0f GB)",
			  f->p.rows, f->nvpls, f->count, (double)R / 1e9,
			  (double)LM_FRAMES_MAX_REDUCED / 1e9);
		return -EINVAL;
	}
	if (f->p.lease) {
		lm_seterr(f->err, f->errlen, "tensor: a job with a device lease is not supported yet");
		return -EINVAL;
	}
	long mb = f->p.frames_cache_mb ? f->p.frames_cache_mb : LM_FRAMES_CACHE_MB;
	f->cache_limit = mb > 0 ? (size_t)mb << 20 : 0;
	if (!(f->slots = calloc((size_t)f->count, sizeof(*f->slots)))) {
		lm_seterr(f->err, f->errlen, "out of memory for %d frames", f->count);
		return -ENOMEM;
	}
	struct lm_render_stats cs = { 0 };
	struct lm_tensor_src src = { .count = f->count, .open = frame_open, .close = frame_close,
				     .done = frame_done, .ud = f, .params = &f->p, .nvpls = f->nvpls,
				     .err = f->err, .errlen = f->errlen, .stats = &cs };
	f->cs = &cs;
	int rc = lmi_tensor_run(&src);
	total->clusters = cs.clusters;
	total->cluster_cost = cs.cluster_cost;
	f->t_tensor[0] = cs.t_rows;
	f->t_tensor[1] = cs.t_clustering;
	f->t_tensor[2] = cs.t_columns;
	for (int i = 0; i < f->count; i++)
		if (f->slots[i].open) /* a visit cut short */
			slot_free(f, &f->slots[i]);
	free(f->slots);
	f->slots = NULL;
	return rc;
}

int lm_render_frames(const struct lm_scene *scene, const struct lm_render_params *params,
		     lm_frame_fn on_frame, lm_progress_fn progress, void *ud,
		     struct lm_render_stats *total, char *err, size_t errlen)
{
	struct frames f = { .rest = scene, .p = *params, .on_frame = on_frame, .progress = progress,
			    .ud = ud, .err = err, .errlen = errlen };
	struct lm_render_stats local;
	int last, rc;
	double t0 = lm_now();
	if (!total)
		total = &local;
	memset(total, 0, sizeof(*total));
	total->estimated_error = -1; /* none unless a frame has one (stats_add) */
	if ((rc = lm_render_params_resolve(&f.p, scene, err, errlen)) != 0 ||
	    (rc = lm_frames_range(scene, &f.p, &f.first, &last, err, errlen)) != 0)
		return rc;
	f.count = last - f.first + 1;
	struct lm_visibility_host h = { .gl_renderer = f.p.gl ? lm_gl_renderer(f.p.gl) : NULL,
					.has_gl = f.p.gl || f.p.oracle || f.p.lease };
	if ((rc = lm_render_visibility(&f.p, 1, &h, total->visibility_why,
				       sizeof(total->visibility_why), err, errlen)) != 0)
		return rc;
	f.vsets = calloc((size_t)f.count, sizeof(*f.vsets));
	f.fstats = calloc((size_t)f.count, sizeof(*f.fstats));
	if (!f.vsets || !f.fstats) {
		lm_seterr(err, errlen, "out of memory for %d frames", f.count);
		rc = -ENOMEM;
		goto out;
	}
	double t = lm_now();
	if ((rc = frames_vpls(&f)) != 0)
		goto out;
	total->t_vpls = lm_now() - t;
	if (f.p.method == LM_METHOD_TENSOR)
		rc = frames_tensor(&f, total);
	else
		rc = frames_each(&f);
	for (int i = 0; i < f.count; i++)
		stats_add(total, &f.fstats[i]);
	if (f.p.method == LM_METHOD_TENSOR) { /* the frames' stats hold none of these */
		total->t_rows = f.t_tensor[0];
		total->t_clustering = f.t_tensor[1];
		total->t_columns = f.t_tensor[2];
	}
	total->nvpls = f.nvpls;
out:
	total->t_total = lm_now() - t0;
	lm_anim_frame_release(&f.frame);
	lm_bvh_destroy(f.kbvh);
	free(f.kpos);
	for (int i = 0; f.vsets && i < f.count; i++)
		lm_vpl_set_free(f.vsets[i]);
	free(f.vsets);
	free(f.fstats);
	free(f.dir);
	return rc;
}

double lm_frames_flicker(const struct lm_image *const *img, const struct lm_image *const *ref,
			 int n)
{
	double num = 0, den = 0;
	if (n < 2)
		return -1;
	for (int f = 0; f < n; f++)
		if (img[f]->width != ref[0]->width || img[f]->height != ref[0]->height ||
		    ref[f]->width != ref[0]->width || ref[f]->height != ref[0]->height)
			return -1;
	size_t m = (size_t)ref[0]->width * ref[0]->height * 3;
	for (int f = 1; f < n; f++)
		for (size_t k = 0; k < m; k++) {
			double d1 = (double)img[f]->rgb[k] - ref[f]->rgb[k];
			double d0 = (double)img[f - 1]->rgb[k] - ref[f - 1]->rgb[k];
			num += fabs(d1 - d0);
			den += 0.5 * (fabs(ref[f]->rgb[k]) + fabs(ref[f - 1]->rgb[k]));
		}
	return den > 0 ? num / den : 0;
}
