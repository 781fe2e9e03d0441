/* render_contexts.c -- the render contexts and their lease; see
 * render_contexts.h.
 *
 * Owns: the contexts, each a GL context (or none) with its oracle cache
 * (oracle_cache.h).  c->mu guards every context's busy flag and the
 * counters; a context's GL state and oracle cache are touched only by the
 * thread that holds its lease (the context is current there), or at
 * create and destroy when no job runs.
 */
#include "render_contexts.h"
#include "jobs.h"
#include "log.h"
#include "oracle_cache.h"
#include "scenes.h"
#include "util.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

struct lmd_context {
	int index;
	struct lm_gl *gl;
	char gl_err[512];
	struct lmd_ocache cache;
	int busy;                 /* under c->mu */
};

struct lmd_contexts {
	pthread_mutex_t mu;
	pthread_cond_t freed;     /* a context was given back */
	struct lmd_scenes *scenes;
	int n;
	struct lmd_context *ctx;
	struct lmd_contexts_stats st;
	uint64_t next_token;
	enum lm_visibility vis_auto; /* what "auto" means here, from the GL renderer */
	char vis_why[160];           /* and why (lm_visibility_choose) */
};

/* Contexts are made here, on the starting thread, and left current on
 * none: each job makes the one it leases current on its own thread. */
static void create_gl(struct lmd_contexts *c, enum lm_gl_api api)
{
	for (int i = 0; i < c->n; i++) {
		struct lmd_context *t = &c->ctx[i];
		t->index = i;
		t->gl = lm_gl_create(api, t->gl_err, sizeof(t->gl_err));
		if (t->gl) {
			lm_gl_release(t->gl);
			lmd_log(LMD_LOG_INFO, "render context ready",
				"context=%d gl_platform=%s gl_renderer=\"%s\"", i,
				lm_gl_platform(t->gl), lm_gl_renderer(t->gl));
			c->st.gl_ready++;
		} else {
			lmd_log(LMD_LOG_WARN, "render context without GL (raytrace only)",
				"context=%d error=\"%s\"", i, t->gl_err);
		}
	}
}

struct lmd_contexts *lmd_contexts_create(int n, enum lm_gl_api api, struct lmd_scenes *scenes,
					 char *err, size_t errlen)
{
	struct lmd_contexts *c = calloc(1, sizeof(*c));
	if (c)
		c->ctx = calloc((size_t)(n > 0 ? n : 1), sizeof(*c->ctx));
	if (!c || !c->ctx) {
		free(c);
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	c->n = n > 0 ? n : 1;
	c->scenes = scenes;
	c->st.threads = (size_t)c->n;
	pthread_mutex_init(&c->mu, NULL);
	pthread_cond_init(&c->freed, NULL);
	create_gl(c, api);
	c->vis_auto = lm_visibility_choose(c->ctx[0].gl ? lm_gl_renderer(c->ctx[0].gl) : NULL,
					   c->vis_why, sizeof(c->vis_why));
	return c;
}

void lmd_contexts_destroy(struct lmd_contexts *c)
{
	if (!c)
		return;
	for (int i = 0; i < c->n; i++) {
		struct lmd_context *t = &c->ctx[i];
		char err[256];
		int current = t->gl && lm_gl_make_current(t->gl, err, sizeof(err)) == 0;
		if (current || !t->gl)
			lmd_ocache_clear(&t->cache);
		lm_gl_destroy(t->gl); /* releases it too */
	}
	pthread_cond_destroy(&c->freed);
	pthread_mutex_destroy(&c->mu);
	free(c->ctx);
	free(c);
}

const char *lmd_contexts_gl_renderer(const struct lmd_contexts *c)
{
	return c->ctx[0].gl ? lm_gl_renderer(c->ctx[0].gl) : NULL;
}

enum lm_visibility lmd_contexts_visibility_auto(const struct lmd_contexts *c, const char **why)
{
	*why = c->vis_why;
	return c->vis_auto;
}

void lmd_contexts_stats(struct lmd_contexts *c, struct lmd_contexts_stats *s)
{
	pthread_mutex_lock(&c->mu);
	*s = c->st;
	pthread_mutex_unlock(&c->mu);
}

/* --- the lease --- */

/* A free context for the lease, under c->mu: the one it held last (its
 * gather points are still there), else one where the scene is resident,
 * else any that can serve the visibility.  NULL when all are busy. */
static struct lmd_context *pick_context(struct lmd_contexts_lease *l)
{
	struct lmd_contexts *c = l->c;
	uint64_t gen = lmd_scene_ref_generation(l->ref);
	struct lmd_context *best = NULL;
	int best_score = -1;
	for (int i = 0; i < c->n; i++) {
		struct lmd_context *t = &c->ctx[i];
		if (t->busy || (l->p->visibility == LM_VIS_SHADOWMAP && !t->gl))
			continue;
		int score = t == l->last ? 2 : lmd_ocache_has_scene(&t->cache, gen);
		if (score > best_score) {
			best = t;
			best_score = score;
		}
	}
	return best;
}

/* Gives t back (busy cleared under c->mu) and wakes a waiter; counted
 * tells whether its lending was counted as busy. */
static void give_back(struct lmd_contexts *c, struct lmd_context *t, int counted)
{
	pthread_mutex_lock(&c->mu);
	t->busy = 0;
	if (counted)
		c->st.busy--;
	pthread_cond_signal(&c->freed);
	pthread_mutex_unlock(&c->mu);
}

/* Waits for a context the lease can use and marks it busy; NULL (after
 * unlocking) when the job was cancelled meanwhile. */
static struct lmd_context *wait_context(struct lmd_contexts_lease *l)
{
	struct lmd_contexts *c = l->c;
	struct lmd_context *t;
	pthread_mutex_lock(&c->mu);
	while (!(t = pick_context(l))) {
		if (lmd_job_cancel_requested(l->job)) {
			pthread_mutex_unlock(&c->mu);
			return NULL;
		}
		struct timespec ts;
		clock_gettime(CLOCK_REALTIME, &ts);
		ts.tv_nsec += 100 * 1000 * 1000; /* look at the cancel flag 10 times a second */
		if (ts.tv_nsec >= 1000000000L) {
			ts.tv_sec++;
			ts.tv_nsec -= 1000000000L;
		}
		pthread_cond_timedwait(&c->freed, &c->mu, &ts);
	}
	t->busy = 1;
	c->st.busy++;
	c->st.leases++;
	pthread_mutex_unlock(&c->mu);
	return t;
}

static int lease_acquire(void *ud, struct lm_oracle **oracle, int *fresh, char *err,
			 size_t errlen)
{
	struct lmd_contexts_lease *l = ud;
	struct lmd_contexts *c = l->c;
	struct lmd_context *t;
	int usable = 0;
	for (int i = 0; i < c->n; i++)
		usable += l->p->visibility != LM_VIS_SHADOWMAP || c->ctx[i].gl;
	if (!usable) {
		lm_seterr(err, errlen, "visibility: shadowmap needs GL, which failed on every render context: %s",
			  c->ctx[0].gl_err);
		return -ENODEV;
	}
	if (!(t = wait_context(l)))
		return -ECANCELED;
	struct lmd_ocache_entry *e;
	int rc = 0;
	if (t->gl && (rc = lm_gl_make_current(t->gl, err, errlen)) != 0)
		goto fail;
	if (!(e = lmd_ocache_get(&t->cache, t->gl, c->scenes, l->ref, l->p, err, errlen))) {
		rc = -EINVAL;
		if (t->gl)
			lm_gl_release(t->gl);
		goto fail;
	}
	*fresh = e->holder != l->token;
	e->holder = l->token;
	lmd_log(LMD_LOG_DEBUG, "context lent", "job=%s context=%d fresh=%d", lmd_job_id(l->job),
		t->index, *fresh);
	l->held = l->last = t;
	l->last_entry = e;
	*oracle = e->o;
	return 0;
fail:
	give_back(c, t, 1);
	return rc;
}

static void lease_release(void *ud)
{
	struct lmd_contexts_lease *l = ud;
	struct lmd_context *t = l->held;
	if (!t)
		return;
	if (t->gl)
		lm_gl_release(t->gl);
	l->held = NULL;
	lmd_log(LMD_LOG_DEBUG, "context returned", "job=%s context=%d", lmd_job_id(l->job),
		t->index);
	give_back(l->c, t, 1);
}

void lmd_contexts_lease_begin(struct lmd_contexts *c, struct lmd_contexts_lease *l,
			      struct lmd_job *job, const struct lmd_scene_ref *ref,
			      const struct lm_render_params *p)
{
	*l = (struct lmd_contexts_lease){ .device = { .acquire = lease_acquire,
						      .release = lease_release, .ud = l },
					  .c = c, .job = job, .ref = ref, .p = p };
	pthread_mutex_lock(&c->mu);
	l->token = ++c->next_token;
	pthread_mutex_unlock(&c->mu);
}

/* If the entry has been reused meanwhile, the flag costs that oracle a
 * rebuild, no more. */
void lmd_contexts_lease_failed(struct lmd_contexts_lease *l)
{
	if (l->last_entry)
		lmd_ocache_suspect(l->last_entry);
}

/* After a job of at least SHED_PIXELS pixels, the oracle it used last is
 * destroyed rather than cached: a cached oracle keeps the job's gather
 * points and per-pixel buffers (a 4096x4096 job's held 1.5 GB after its
 * images were deleted), worth keeping for the next job on the scene only
 * while they are small.  The context is borrowed for it if free (GL must
 * be current to destroy a shadow-map oracle); if another job has it, or
 * has replaced the entry, nothing is done. */
#define SHED_PIXELS ((size_t)1 << 22)

void lmd_contexts_lease_end(struct lmd_contexts_lease *l)
{
	struct lmd_context *t = l->last;
	struct lmd_ocache_entry *e = l->last_entry;
	char err[256];
	if (!l->c || !t || !e || (size_t)l->p->width * l->p->height < SHED_PIXELS)
		return;
	pthread_mutex_lock(&l->c->mu);
	int mine = !t->busy && e->o && e->holder == l->token;
	if (mine)
		t->busy = 1;
	pthread_mutex_unlock(&l->c->mu);
	if (!mine)
		return;
	if (!t->gl || lm_gl_make_current(t->gl, err, sizeof(err)) == 0) {
		lmd_ocache_drop(e);
		if (t->gl)
			lm_gl_release(t->gl);
	}
	give_back(l->c, t, 0);
}
