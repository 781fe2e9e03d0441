/* frames_local.h -- what frames.c hands the tensor method (private to
 * renderer/): a source of per-frame jobs.
 *
 * The tensor method (method_tensor.c) visits the frames twice, once for
 * the rows and once for the columns, and holds one frame's job at a
 * time: the source opens a frame's job (posed scene, BVH, the frame's
 * aligned VPLs -- column j is one light path in every frame --, G-buffer,
 * oracle, buffers) and closes it (frames.c may keep what it closed after
 * the rows visit for the columns visit; a reopened job has fresh buffers
 * and counters).  After a frame's columns the method
 * publishes its final image (stage "done") and calls done(), which hands
 * it to the host.  lm_render's one-frame case (method=tensor on a still
 * scene) is a source of one frame: its own job.
 */
#ifndef LM_FRAMES_LOCAL_H
#define LM_FRAMES_LOCAL_H

#include "method_local.h"

struct lm_tensor_src {
	int count;            /* frames */
	/* 0 with *j ready (device acquirable, buffers allocated), or a
	 * negative errno with err set. */
	int (*open)(void *ud, int index, struct lmi_job **j);
	void (*close)(void *ud, int index, struct lmi_job *j);
	/* The frame's image is in j->image: 0, or -ECANCELED to stop. */
	int (*done)(void *ud, int index, struct lmi_job *j);
	void *ud;
	const struct lm_render_params *params; /* resolved: rows, columns, seed, threads */
	size_t nvpls;         /* every frame's VPL count (aligned sets) */
	char *err;
	size_t errlen;
	struct lm_render_stats *stats; /* the whole sequence's clustering figures */
};

/* The tensor method over src's frames (method_tensor.c). */
int lmi_tensor_run(const struct lm_tensor_src *src);

/* method=tensor through lm_render: one frame, this job. */
int lmi_method_tensor(struct lmi_job *j);

#endif
