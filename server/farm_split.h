/* farm_split.h -- a farm worker's side of split jobs (private to server/;
 * the renderer's side is split.h).
 *
 * A job with "split": N is taken like any other; its render is a plan
 * call (split.h).  If the job splits, the plan goes to lm:job:JOB:plan
 * and N part entries {id: JOB, part: K} go on the stream, in one script
 * that runs once per job (the hash's `planned`), and the job's entry is
 * acknowledged; else the job rendered whole and ends as usual.  Any
 * worker takes a part entry, renders part K from the plan, and stores:
 *   lm:job:JOB:est:K     its latest estimate of the whole image (f32, as
 *                        lm:job:JOB:f32), with hash field est:K = columns
 *                        done; every store recombines the job's latest
 *                        image (split.h: sum_k d_k E_k / sum_k d_k) and
 *                        bumps its version (HINCRBY), until every part's
 *                        partial is in (then the final image is coming);
 *   lm:job:JOB:part:K    its partial sum when it ends (split.h's packing),
 *                        and K into the set lm:job:JOB:parts.
 * The part that completes the set reads every partial, and its render
 * forms the final image from their sum: that worker stores the job's end
 * as for a whole job; the split keys are deleted at the job's end.  A
 * part entry whose worker dies is taken over like a job entry and only
 * that part is rendered again; hash fields part_renders and plan_renders
 * count the renders, deliveries:K each part's deliveries.
 *
 * Threads: the plan and finished callbacks run on the render thread; the
 * finished one talks to Redis on its own connection (cb).  The rest runs
 * on the worker's take thread, on its connection.
 */
#ifndef LMD_FARM_SPLIT_H
#define LMD_FARM_SPLIT_H

#include "redis_conn.h"
#include "split.h"

struct lm_image;

struct lmd_farm_split {
	char id[32];
	int parts, part;            /* part: LM_SPLIT_PLAN for the plan call */
	struct lm_split ls;         /* what lm_render is given (ud: this) */
	struct lm_split_plan plan;  /* a part's */
	uint32_t c0, c1;            /* a part's columns of the plan */
	struct lmd_redis cb;        /* the render thread's connection */
	void *plan_buf;             /* after a plan call that split: the packed plan */
	size_t plan_len;
	int reduced;                /* finished had every part: the final image is the job's */
	void (*before_store)(struct lmd_farm_split *s); /* or NULL: called by the render
							 * thread before a part's partial is
							 * stored (the test build's fault hook) */
	atomic_int arrived;         /* a part's: 0, then its partial's rank in the set
				     * (1 .. parts) once stored */
	/* the test build's interleaving hooks (NULL in lumatrixd), on the take
	 * thread: before (after 0) and after (1) a part's estimate with
	 * fraction of its columns done is stored and combined, and once the
	 * final image of the part that completed the set is stored (before
	 * the job's end) */
	void (*around_estimate)(struct lmd_farm_split *s, struct lmd_redis *r, double fraction,
				int after);
	void (*final_stored)(const struct lmd_farm_split *s, struct lmd_redis *r);
	int hook_waited;
	struct lm_split_partial got[LM_SPLIT_MAX];
};

/* For a plan call of job id in parts. */
void lmd_farm_split_plan_init(struct lmd_farm_split *s, const char *id, int parts);
/* For part `part` of job id: reads the plan over r.  0, or -1 with err
 * set (no plan stored, or one this build cannot read). */
int lmd_farm_split_part_init(struct lmd_farm_split *s, struct lmd_redis *r, const char *id,
			     int parts, int part, const struct lmd_redis_url *url,
			     const atomic_int *stop, char *err, size_t errlen);
void lmd_farm_split_release(struct lmd_farm_split *s);

/* After a plan call that split: stores the plan and queues the parts,
 * once per job.  1 when queued here, 0 when another delivery had queued
 * them, -1 when Redis refused. */
int lmd_farm_split_queue(struct lmd_redis *r, struct lmd_farm_split *s);
/* A part's estimate img with fraction of its columns done: stored, the
 * job's image recombined from every part's latest (unless the job has
 * ended), its stage and progress set, and the change published. */
void lmd_farm_split_estimate(struct lmd_redis *r, struct lmd_farm_split *s,
			     const struct lm_image *img, double fraction);
/* The split keys of job id (parts of them) deleted: the job has ended. */
void lmd_farm_split_cleanup(struct lmd_redis *r, const char *id, int parts);

#endif
