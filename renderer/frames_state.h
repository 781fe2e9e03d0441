/* frames_state.h -- the state of one lm_render_frames call (private to
 * renderer/), shared by frames.c, which renders the frames (lm_render per
 * frame, or the tensor method's jobs), and frames_vpls.c below it, which
 * poses the frames, keeps their BVH and traces and aligns their VPLs.
 * One thread: lm_render_frames'.
 */
#ifndef LM_FRAMES_STATE_H
#define LM_FRAMES_STATE_H

#include "anim.h"
#include "render_params.h"
#include "vpl.h"

#include <stddef.h>

/* Of the sequence's progress: the VPL tracing (frames.h). */
#define LM_FRAMES_VPL_SHARE 0.1

struct lm_bvh;
struct lm_frame_out;
struct fslot;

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
	/* the host's lm_frame_fn (frames.h, not included: it is above) */
	int (*on_frame)(void *ud, const struct lm_frame_out *out);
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

/* Poses, traces and (tensor) aligns every frame's VPLs into f->vsets,
 * with progress "vpls" over the first LM_FRAMES_VPL_SHARE of the
 * sequence.  0, -ECANCELED, or a negative errno with f->err set. */
int lmi_frames_vpls(struct frames *f);

/* The scene of frame `index` of the range posed in *fr (the rest scene
 * when there is no animation) and its BVH in *bvh, the kept one where the
 * geometry has not moved; give it back with lmi_frames_bvh_release.
 * 0, or -EINVAL with f->err set. */
int lmi_frames_pose(struct frames *f, int index, struct lm_anim_frame *fr,
		    const struct lm_scene **s, struct lm_bvh **bvh);
void lmi_frames_bvh_release(struct frames *f, struct lm_bvh *b);

#endif
