/* admission.h -- what a job will cost before it runs, for the 507 at
 * submission (http.c post_job): its memory, part by part, against the
 * job memory budget (--job-memory-budget, by default --memory-budget).
 *
 * The model, per pixel and per VPL (the commit that brought it has the
 * runs it comes from):
 *   G-buffer and gather points  96 B a pixel
 *   oracle                       32 B a pixel (its copy of the gather
 *                                points) + 96 B a VPL (its copy)
 *   reduced matrix               12 B a row and VPL (float RGB)
 *   VPLs and clustering          96 B a VPL, and for the row-based
 *                                methods 400 B more (the clustering's
 *                                per-VPL state)
 *   result                      128 B a pixel (accumulators, images,
 *                                encodings), and for a frames job each
 *                                frame's kept image and VPLs
 * Pure: any thread.
 */
#ifndef LMD_ADMISSION_H
#define LMD_ADMISSION_H

#include <stddef.h>

struct lm_render_params;

struct lmd_job_cost {
	double gbuffer, oracle, matrix, vpls, result; /* bytes */
	double total;
};

/* The cost of a job with resolved parameters p rendering nframes frames
 * (0: one image). */
void lmd_job_cost(const struct lm_render_params *p, int nframes, struct lmd_job_cost *c);
/* Writes "about T GB while it runs (G-buffer ..., oracle ..., ...)" into
 * buf. */
void lmd_job_cost_text(const struct lmd_job_cost *c, char *buf, size_t len);

#endif
