/* frames.h -- rendering an animation's frames: the scene posed at each
 * frame time (anim.h), VPLs traced per frame with the same light-path
 * seeds, and either one lm_render per frame (every method but tensor) or
 * the tensor method over all of them (method_tensor.c).
 *
 * VPLs: each frame's set is traced with the job's seed; particle i draws
 * from stream (seed, i) in every frame, so its k-th hit is "the same
 * light moved" (vpl.h, ids).  The sets are then aligned on the union of
 * their path ids: column j is one light path in every frame, a zero-power
 * light in a frame where that path ended earlier (or the particle was not
 * needed).  The tensor method needs that alignment (one representative
 * is one light path in all its cluster's frames); the per-frame methods
 * do not (a zero-power light adds nothing to a frame's estimate, but
 * changes MRCS's draws and costs its clustering: the union of a moving
 * scene's ids is up to twice one frame's set), so they render each frame
 * with its own traced set: under a per-frame method, frame n's image
 * depends on n and the parameters only, never on the range it was
 * rendered in (--frames 3:3 gives --frames 0:39's frame 3 byte for byte).
 * The farm's frame-range tasks rely on that (farm.h; checked by
 * tests/test_farm_frames.c): anything else computed over the range (a
 * particle start shared by the frames) must be range-independent for
 * the per-frame methods too, or the farm's images depend on its split.
 *
 * The particles of an animation start from a frame fixed over the range
 * (vpl.h, lm_vpl_anchor; frames.c poses every frame once for it): the
 * union of the frames' bounding spheres, and a directional light's disk
 * in the level plane most of its first hits share (the ground, a roof)
 * while the light stays above the horizon, so a light path's hits there
 * stay put as the sun moves.  A scene without
 * an animation keeps lm_render's VPLs.
 *
 * Cache: frames whose posed positions equal those of the kept BVH share
 * it (an animation that moves only lights and camera builds one); the
 * tensor keeps each frame open (pose, BVH where its own, G-buffer,
 * oracle) from its rows visit to its columns visit while the estimated
 * bytes stay within p->frames_cache_mb (LM_FRAMES_CACHE_MB), else
 * rebuilds it; the images are the same either way.
 *
 * Frames: p->frame_start .. p->frame_end (inclusive; -1 or unset: the
 * last) of scene->anim's frames; a scene without an animation has one
 * frame, 0, the scene as loaded.
 *
 * Threads: the calling thread, as lm_render (its GL rules apply; the
 * tensor method creates an oracle per frame and takes no device lease:
 * a leased job refuses method tensor with a clear error).
 */
#ifndef LM_FRAMES_H
#define LM_FRAMES_H

#include "render_params.h"

/* The tensor's frames kept open between its two visits (MB), unless
 * p->frames_cache_mb says otherwise. */
#define LM_FRAMES_CACHE_MB 2048

struct lm_frame_out {
	int frame;                 /* the animation's frame number */
	int index, count;          /* position in the job's range, 0-based, and its length */
	float time;                /* seconds */
	const struct lm_image *image; /* the final image (the callee copies it to keep it) */
	const struct lm_render_stats *stats; /* this frame's */
};

/* Called once per frame, in frame order, when its image is final.
 * Non-zero stops the render (-ECANCELED). */
typedef int (*lm_frame_fn)(void *ud, const struct lm_frame_out *f);

/* The resolved range of p for scene: 0, or -EINVAL with err naming the
 * frames the scene has ("frames 3..50 out of range: the scene has 40
 * frames, 0..39"). */
int lm_frames_range(const struct lm_scene *scene, const struct lm_render_params *p, int *first,
		    int *last, char *err, size_t errlen);

/* Renders frames first..last of scene (p's range) with p's method.
 * progress (may be NULL) sees fractions of the whole sequence and each
 * progressive image with lm_progress.frame set: first stage "vpls" once
 * per frame of the range, before that frame's VPLs are traced (the first
 * frame's also before each pose of the particles' start frame), over
 * 0 .. 0.1 of the sequence, then the frames' renders over 0.1 .. 1; a non-zero return
 * stops either phase (-ECANCELED, before the next frame's tracing in the
 * first).  on_frame (may be NULL) each final image.  total (may be NULL) receives the sums of the frames'
 * times and counts (rows, columns, shadow maps) and the clustering's
 * figures.  Returns 0, -ECANCELED, or a negative errno with err set. */
int lm_render_frames(const struct lm_scene *scene, const struct lm_render_params *p,
		     lm_frame_fn on_frame, lm_progress_fn progress, void *ud,
		     struct lm_render_stats *total, char *err, size_t errlen);

/* Temporal flicker of a sequence against its references (n frames each,
 * all one size): the mean absolute frame-to-frame change of the
 * difference image D_f = img_f - ref_f, relative to the references' mean
 * absolute value,
 *     sum_{f>0} sum_px |D_f - D_{f-1}| / sum_{f>0} sum_px (|ref_f| + |ref_{f-1}|) / 2,
 * over pixels and channels: 0 for an error that holds still (or none),
 * whatever its size.  -1 when n < 2 or sizes differ. */
double lm_frames_flicker(const struct lm_image *const *img, const struct lm_image *const *ref,
			 int n);

#endif
