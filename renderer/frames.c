/* frames.c -- lm_render_frames: pose, trace and align VPLs per frame, then
 * lm_render per frame or the tensor method over the range; see frames.h.
 *
 * Owns the aligned VPL sets (one per frame of the range, all of the
 * union's size) for the length of a call, and, for the tensor method, the
 * per-frame jobs it opens and closes (frame_open / frame_close: posed
 * scene, BVH, G-buffer, oracle, job buffers, in f->slots; kept from the
 * rows visit to the columns visit within the cache's budget), the kept
 * BVH (kbvh, shared while the geometry holds still) and the animation's
 * particle start frame (anchor, dir).  The state is struct frames
 * (frames_state.h); the poses, the kept BVH and the VPLs are
 * frames_vpls.c's, which this file calls and which calls nothing here.
 */
#include "frames.h"
#include "anim.h"
#include "bvh.h"
#include "frames_local.h"
#include "frames_state.h"
#include "gl.h"
#include "image.h"
#include "render.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LM_FRAMES_MAX_REDUCED ((size_t)4 << 30) /* bytes of the tensor's rows x VPLs x frames */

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

struct fslot {
	int open;
	size_t bytes;              /* estimated, counted in cache_bytes */
	struct lm_anim_frame frame;
	struct lm_bvh *bvh;
	struct lm_gbuffer *gbuf;
	struct lm_oracle *oracle;
	struct lmi_job job;
};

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

/* The cancel check between the bands of a frame's G-buffer (gbuffer.h),
 * as lm_render's: stage "gbuffer", 0.02 .. 0.03 of the frame's visit. */
static int gbuffer_poll(void *ud, double fraction)
{
	struct lm_progress pr = { .stage = "gbuffer", .fraction = 0.02 + 0.01 * fraction,
				  .estimated_error = -1, .poll = 1 };
	return frames_progress(ud, &pr) != 0;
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
		if ((rc = lmi_frames_pose(f, i, &f->frame, &s, &bvh)) == 0) {
			struct lm_render_params q = f->p;
			q.vpl_set = f->vsets[i];
			rc = lm_render(s, bvh, &q, &img, &f->fstats[i], frames_progress, f, f->err,
				       f->errlen);
		}
		if (!rc)
			rc = frame_hand(f, i, img);
		lm_image_free(img);
		lmi_frames_bvh_release(f, bvh);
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
	lmi_frames_bvh_release(f, sl->bvh);
	lm_anim_frame_release(&sl->frame);
	f->cache_bytes -= sl->bytes;
	memset(sl, 0, sizeof(*sl));
}

/* What an open frame holds, roughly: its pose (positions, normals and,
 * where the scene has them, tangents), its own BVH where the geometry
 * moved (Embree's, about 64 bytes a triangle with its vertex copy), the
 * G-buffer and the job's buffers. */
static size_t slot_bytes(const struct frames *f, const struct fslot *sl)
{
	const struct lm_scene *s = sl->job.scene;
	size_t npix = (size_t)sl->gbuf->width * sl->gbuf->height, n = sl->gbuf->count;
	size_t b = f->rest->anim ? s->nverts * (s->tangents ? 10 : 6) * sizeof(float) : 0;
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
	if ((rc = lmi_frames_pose(f, index, &sl->frame, &s, &sl->bvh)) != 0)
		goto fail;
	struct lm_gbuffer_poll gp = { gbuffer_poll, f };
	if ((rc = lm_gbuffer_build_opt(s, sl->bvh,
				   p->camera ? p->camera : lm_scene_pick_camera(s, p->camera_pick),
				   p->sky, p->width, p->height, p->spp, p->shadow_edges, &gp, &sl->gbuf, f->err,
				   f->errlen)) != 0) {
		rc = rc == -ECANCELED ? rc : -EINVAL;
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
	if ((rc = lmi_frames_vpls(&f)) != 0)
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
