/* render_contexts.h -- the render contexts and the lease that lends one
 * to a job.
 *
 * Render contexts (--render-threads): each a GL context made at start, on
 * the starting thread, then current nowhere (or none, where GL failed:
 * raytrace only), with its cache of resident oracles (oracle_cache.h).
 * A job renders through a lease (lm_device_lease, render.h): acquire
 * waits for a free context, makes it current on the job's thread and
 * hands over the context's oracle for the job's scene; release makes it
 * current nowhere and gives it back.  A context is current on one thread
 * at a time and moves with its lease; its GL state and oracle cache are
 * touched only by the lease's holder.  So a job holds a context only
 * while it renders (oracle upload, preview and rows, then its columns)
 * and gives it back for clustering.  A job waiting for a context looks at
 * its cancel flag 10 times a second.  A context prefers the job that held
 * it last (its gather points are still uploaded), else a job whose scene
 * is resident there.
 *
 * Threads: any job thread may lease; the pool's mutex guards the contexts'
 * busy flags and the counters.
 */
#ifndef LMD_RENDER_CONTEXTS_H
#define LMD_RENDER_CONTEXTS_H

#include <stddef.h>
#include <stdint.h>
#include "gl.h"
#include "oracle.h"
#include "render.h"

struct lmd_contexts;
struct lmd_job;
struct lmd_scenes;
struct lmd_scene_ref;
struct lmd_ocache_entry;
struct lmd_context;

struct lmd_contexts_stats {
	size_t threads, gl_ready;  /* contexts, and how many got GL */
	size_t busy;               /* lent to a job now */
	size_t leases;             /* times a context was lent */
};

/* n contexts (at least 1) on api; scenes tells which scene loads are
 * still resident.  A context whose GL fails is kept, for raytrace.  NULL
 * with err set when out of memory. */
struct lmd_contexts *lmd_contexts_create(int n, enum lm_gl_api api, struct lmd_scenes *scenes,
					 char *err, size_t errlen);
/* Destroys every context and its oracles; no lease may be held. */
void lmd_contexts_destroy(struct lmd_contexts *c);
/* What a job's visibility "auto" becomes here (decided at create from
 * the first context's GL renderer: lm_visibility_choose), and why
 * (*why: owned by c, valid until lmd_contexts_destroy). */
enum lm_visibility lmd_contexts_visibility_auto(const struct lmd_contexts *c, const char **why);
/* The first context's GL renderer, which "auto" is decided for
 * (lm_render_visibility), or NULL when it has no GL; owned by c. */
const char *lmd_contexts_gl_renderer(const struct lmd_contexts *c);
void lmd_contexts_stats(struct lmd_contexts *c, struct lmd_contexts_stats *s);

/* One job's claim on the contexts, on the job thread's stack.  Zero it
 * (LMD_CONTEXTS_LEASE_INIT), then lmd_contexts_lease_begin before
 * lm_render; lmd_contexts_lease_end when the job is over (also when it
 * never began).  The fields are render_contexts.c's. */
struct lmd_contexts_lease {
	struct lm_device_lease device;   /* for lm_render_params.lease */
	struct lmd_contexts *c;
	struct lmd_job *job;
	const struct lmd_scene_ref *ref;
	const struct lm_render_params *p;
	uint64_t token;
	struct lmd_context *held, *last;
	struct lmd_ocache_entry *last_entry;
};
#define LMD_CONTEXTS_LEASE_INIT { .c = NULL }

/* Readies l for the job's render of ref with p (both kept by pointer
 * until lmd_contexts_lease_end): l->device is what lm_render takes. */
void lmd_contexts_lease_begin(struct lmd_contexts *c, struct lmd_contexts_lease *l,
			      struct lmd_job *job, const struct lmd_scene_ref *ref,
			      const struct lm_render_params *p);
/* The render failed (not cancelled): the oracle it used last may be in a
 * bad state, so the next holder of that context drops it. */
void lmd_contexts_lease_failed(struct lmd_contexts_lease *l);
/* The job is over.  After a large job (4 Mpixels or more) the oracle it
 * used last is destroyed rather than cached (see render_contexts.c). */
void lmd_contexts_lease_end(struct lmd_contexts_lease *l);

#endif
