/* render.h -- the renderer's public entry point: one job, one scene, one
 * method, from VPLs to the final float image.  The CLI and the daemon both
 * call lm_render; nothing else in renderer/ is needed by a host except
 * scene.h (loading), bvh.h (the resident BVH), gl.h (contexts) and image.h.
 *
 * Threads: lm_render runs on the calling thread; with shadowmap visibility
 * that thread must have the GL context in params->gl current, or the
 * params' lease makes one current while the render holds it.  CPU work
 * (ray oracle, clustering) fans out on lm_parallel_for threads.
 *
 * Progress: the callback receives the stage, a fraction 0..1 and, when a
 * new progressive image is ready, that whole image: its expected value is
 * the final image (never a dark partial sum).  Returning non-zero from the
 * callback cancels the render (-ECANCELED) within one batch of columns.
 *
 * What a render is asked (struct lm_render_params), what it reports
 * (struct lm_render_stats, struct lm_progress) and the resolve that fills
 * a request's defaults are render_params.h's, the low header that modules
 * below the entry point include.
 */
#ifndef LM_RENDER_H
#define LM_RENDER_H

#include <stddef.h>
#include "render_params.h"
#include "scene.h"

struct lm_bvh;

/* Renders into *out (allocated, caller frees with lm_image_free).  Returns
 * 0, -ECANCELED when the callback asked to stop, or another negative errno
 * with err set.  stats may be NULL. */
int lm_render(const struct lm_scene *scene, const struct lm_bvh *bvh,
	      const struct lm_render_params *params, struct lm_image **out,
	      struct lm_render_stats *stats, lm_progress_fn progress, void *ud,
	      char *err, size_t errlen);

#endif
