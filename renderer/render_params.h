/* render_params.h -- what a render is asked and what it reports: the
 * parameter struct (its numeric fields' defaults and ranges are params.h's
 * table), the device lease, the stats and progress structs, the method
 * names, and the resolve (lm_render_params_resolve) that fills a
 * request's defaults.
 *
 * Layering: the low header of the renderer's public face.  It includes
 * only oracle.h (enum lm_visibility) and gbuffer.h (LM_MAX_SPP); the
 * entry points that render (render.h, frames.h) include it, and so may
 * any module below them (budget.h, job.h) without reaching up.
 * Pure declarations and pure functions: safe from any thread.
 */
#ifndef LM_RENDER_PARAMS_H
#define LM_RENDER_PARAMS_H

#include <stddef.h>
#include <stdint.h>
#include "gbuffer.h"
#include "oracle.h"

struct lm_gl;
struct lm_image;
struct lm_vpl_set;
struct lm_oracle;
struct lm_split;
struct lm_scene;
struct lm_camera;
struct lm_sky;

enum lm_method {
	LM_METHOD_REFERENCE = 0,
	LM_METHOD_MRCS,
	LM_METHOD_IMPORTANCE,
	LM_METHOD_LIGHTSLICE,
	LM_METHOD_VISCLUST,
	LM_METHOD_CLUSTVIS,
	LM_METHOD_LIGHTCUTS,
	LM_METHOD_TENSOR,          /* frames only: lm_render_frames (frames.h) */
	LM_METHOD_COMPLETION,      /* matrix completion (method_completion.c) */
	LM_METHOD_PATHTRACE,       /* the ground truth: a path tracer (method_pathtrace.c) */
	LM_METHOD_COUNT
};

/* A render device lent by the host (the daemon's render contexts): with
 * one, lm_render holds an oracle only for the stages that use it -- from
 * the oracle upload through the rows, and again for the columns -- and
 * gives it back for CPU-only stages (clustering), so another job can
 * render on that context meanwhile.
 *   acquire  blocks until a device is free, makes its GL context (if any)
 *            current on the calling thread and sets *oracle to its
 *            resident oracle for this job's scene and settings; *fresh is
 *            non-zero when that oracle may hold someone else's gather
 *            points and VPLs (lm_render uploads its own again).  Returns 0,
 *            -ECANCELED (the job was cancelled while it waited) or another
 *            negative errno with err set.
 *   release  gives it back, on the thread that acquired it.
 * The accumulation image is never carried across a release: methods give
 * the device back only between a published image and the next clear. */
struct lm_device_lease {
	int (*acquire)(void *ud, struct lm_oracle **oracle, int *fresh, char *err,
		       size_t errlen);
	void (*release)(void *ud);
	void *ud;
};

/* Seconds: the time limit a target_error given without passes or
 * time_limit gets (a target it never meets would add passes up to 100000). */
#define LM_TARGET_ERROR_TIME_LIMIT 600.0

/* The numeric fields' defaults and ranges are params.h's table (the CLI
 * and the daemon read it too); the defaults noted here are its. */
struct lm_render_params {
	enum lm_method method;
	int width, height;         /* 0: 512 x 512 */
	int spp;                   /* samples in edge pixels, 1..LM_MAX_SPP (0: 4;
				    * gbuffer.h: every other pixel keeps one) */
	int shadow_edges;          /* 1: edge pixels also where the centres' shadow
				    * probes differ (gbuffer.h); 0 (default): not */
	size_t vpls;               /* 0: 100000 */
	uint64_t seed;
	uint64_t vpl_seed;         /* lm_render_frames: the VPLs' seed (0: seed), so
				    * that seeds of the sampling can vary over one
				    * set of lights (tests, benchmarks) */
	long frames_cache_mb;      /* lm_render_frames, method tensor: MB of frames
				    * (pose, G-buffer, oracle) kept open between
				    * its rows and columns visits (0: frames.h's
				    * LM_FRAMES_CACHE_MB; < 0: none, rebuilt) */
	enum lm_visibility visibility;
	float dmin;                /* 0: lm_scene_default_dmin */
	int rows;                  /* mrcs (0: 300) */
	int columns;               /* mrcs, importance (0: 900) */
	int passes;                /* mrcs: independent passes averaged (0: 1) */
	int slices;                /* lightslice: gather-point slices, one row each (0: 300) */
	int neighbours;            /* lightslice: nearest slices whose rows refine a slice (0: 8) */
	int shadowmaps;            /* visclust: visibility clusters (0: 300) */
	int clusters;              /* clustvis: k-means clusters (0: 100) */
	float cut_error;           /* lightcuts: a cut node is refined while its error
				    * bound is at least this times the gather point's
				    * total estimate (0: 0.02 unless cut_error_set;
				    * then 0: every leaf, the reference) */
	int max_cut;               /* lightcuts: most nodes in one cut (0: 1000) */
	float sample_fraction;     /* completion: share of each gather point's lit
				    * representative entries traced, its brightest
				    * (0: 0.15) */
	float adaptive_fraction;   /* completion: at most this share more, traced
				    * where the recovery is uncertain (0: 0.1) */
	int basis_rows;            /* completion: gather points per slice traced
				    * whole, the low-rank basis (0: 16) */
	int paths;                 /* pathtrace: paths from every gather point in
				    * each pass (0: 4) */
	int bounces;               /* most surface hits of a VPL particle path
				    * (0: 8; Russian roulette ends most sooner;
				    * 1024: roulette alone) */
	int fresh_vpls;            /* reference, importance: 1: every pass after
				    * the first traces a new, independent VPL
				    * set (job_truth.c) */
	int compensate;            /* bounce rays per gather point and pass that
				    * re-estimate the clamp's residual (Kollig
				    * and Keller 2004; job_truth.c); 0: none */
	int frame_start, frame_end; /* frames of an animation, inclusive (frames.h;
				    * lm_render renders the scene as given):
				    * frame_end -1 or unset 0: the last frame */
	int frame_end_set;         /* non-zero: a frame_end of 0 is meant (frame 0
				    * only), not the default; lm_param_set sets it */
	int cut_error_set;         /* non-zero: a cut_error of 0 is meant (every leaf),
				    * not the default; lm_param_set sets it */
	int budget_auto;           /* set by lm_budget_auto where it picked the
				    * columns for target_error: mrcs then measures
				    * the scene and may change them (budget.h) */
	int resolved;              /* set by lm_render_params_resolve: the defaults
				    * are filled; a later resolve (lm_render's,
				    * the daemon's job start) fills none again and
				    * only binds the scene and checks */
	double target_error;       /* mrcs, importance, lightslice: add passes until
				    * the estimated relative RMS error (estimate.h)
				    * is below this, or time_limit or passes end
				    * them; 0: none */
	int alternate;             /* mrcs: 1: between passes, spend the next
				    * seconds on more rows and a new clustering
				    * where that is expected to lower the error
				    * more than more passes would (alternate.h);
				    * 0: passes only */
	int alternate_min_rounds;  /* alternate: at least this many rounds where
				    * rows can grow, whatever the figures say
				    * (tests that need rounds; not a table
				    * parameter); 0: as the figures say */
	double time_limit;         /* seconds; 0: none.  Counted from t_origin; a
				    * pass starts only if, at the average pace
				    * of the passes so far, it ends in time */
	double t_origin;           /* lm_now() when the host's clock for
				    * time_limit started (the CLI: before loading
				    * the scene; the daemon: the job's start);
				    * 0: lm_render's own start */
	int cube_size;             /* 0: 512 */
	int threads;               /* 0: all cores */
	const struct lm_camera *camera; /* NULL: the scene's (camera_pick) */
	int camera_pick;           /* with camera NULL: lm_scene_pick_camera's pick
				    * (1 + index into the scene's cameras, posed
				    * in each frame); 0: the scene's camera */
	const struct lm_sky *sky;       /* NULL: the scene's */
	int no_default_light;      /* 0: a scene with no light is lit by
				    * lm_scene_default_sky (stats.default_light);
				    * 1: it fails with LM_NO_LIGHT_MESSAGE
				    * (default_light off) */
	int default_light_on;      /* 1: the default environment on top of the
				    * scene's lights (default_light on); neither
				    * this nor no_default_light: auto, the rule
				    * of lm_scene_default_light */
	struct lm_gl *gl;          /* shadowmap: current on this thread */
	const char *shader_dir;    /* NULL: built-in */
	const struct lm_vpl_set *vpl_set; /* optional cached VPLs for these params */
	/* optional resident oracle for this scene (the daemon keeps one per
	 * render thread and scene): created by the caller with this scene,
	 * bvh, gl, visibility, shader_dir, cube_size, threads and the resolved
	 * dmin; lm_render only sets its gather points and VPLs, and never
	 * destroys it.  NULL: one is created and destroyed per call. */
	struct lm_oracle *oracle;
	/* optional device lease (above); when set, gl and oracle are unused. */
	const struct lm_device_lease *lease;
	int preview_columns;       /* mrcs, lightslice, visclust, clustvis:
				    * power-sampled columns shown as the first
				    * image, before the rows (0: 16; < 0: none) */
	double progress_interval;  /* seconds between progressive images (0: 0.5;
				    * < 0: after every batch of columns) */
	/* optional: this call renders the plan or one part of a column stage
	 * split into parts (split.h: the farm's split jobs); NULL: whole */
	const struct lm_split *split;
};

/* One decision of row/column alternation (alternate.h), made after the
 * second pass of each clustering: the figures it measured and what it
 * predicted for the horizon it looked over. */
#define LM_ALTERNATE_STEPS 8
struct lm_alternate_step {
	int pass;                  /* passes finished when it decided */
	int rows, new_rows;        /* the clustering's rows; after the round
				    * (== rows: it chose passes) */
	double t_row, t_cluster;   /* measured seconds per row, and of the
				    * clustering it replaces */
	double t_pass;             /* measured seconds of one pass */
	double var_pass;           /* the clustering's measured variance of one
				    * pass (sum over pixels and channels) */
	double gain;               /* the predicted variance ratio of a round
				    * (new / old): measured by the last round,
				    * or the prior before any (see prior) */
	int prior;                 /* 1: gain is the prior (no round measured) */
	double horizon;            /* seconds ahead it compared over */
	double err_passes, err_rows; /* predicted error at the horizon: passes
				    * only; a round first (-1: cannot fit) */
};

/* Wall time of each stage, in seconds, and what the method did. */
struct lm_render_stats {
	double t_vpls, t_gbuffer, t_oracle, t_rows, t_clustering, t_columns, t_total;
	double t_compensate;       /* of t_total: the clamp's residual (job_truth.c) */
	double t_device_wait;      /* of those, waiting for a leased device */
	size_t nvpls, rows, columns, clusters, passes, shadow_maps;
	size_t gather_points, edge_pixels; /* the G-buffer's samples and supersampled pixels */
	double cluster_cost;       /* mrcs: final total cluster cost of the last pass */
	double budget_pass_error;  /* mrcs, automatic budget: one pass's expected
				    * relative RMS error at the hold-out rows (budget.h;
				    * 0: no pilot) */
	int budget_clusterings;    /* mrcs, automatic budget: clusterings it ran */
	double cut_mean;           /* lightcuts: mean cut size over valid gather points */
	size_t cut_max;            /* lightcuts: largest cut */
	double rays_per_pixel;     /* lightcuts: occlusion rays / image pixels */
	/* completion (method_completion.c), summed over its passes: entries
	 * (gather point, representative) lit, traced (basis rows, sampled,
	 * adaptive), and the recovered ranks' mean and largest; the process
	 * CPU seconds of its column stage spent tracing, recovering and
	 * shading (CPU: on a loaded machine wall seconds say little) */
	size_t mc_lit, mc_traced_basis, mc_traced_random, mc_traced_adaptive;
	double mc_rank_mean;
	size_t mc_rank_max;
	double t_mc_rays, t_mc_recover, t_mc_shade;
	float dmin;
	double estimated_error;    /* the final image's estimated relative RMS error
				    * from the spread of its passes (estimate.h);
				    * -1: fewer than 2 passes */
	char stopped_by[16];       /* what ended the passes: "passes",
				    * "time_limit", "target_error"; empty for a
				    * method without passes (an array, not a
				    * pointer: the farm copies stats as bytes) */
	size_t progress_updates;
	double t_pass_max;         /* the longest pass of the pass loop, seconds */
	size_t row_rounds;         /* alternate: rounds of new rows and clustering */
	int alternate_steps;       /* alternate: decisions in alternate_step[] */
	struct lm_alternate_step alternate_step[LM_ALTERNATE_STEPS];
	double time_overshoot;     /* with a time limit: seconds past it at the
				    * end (negative: finished early); else 0 */
	int default_light;         /* 1: the scene had no light; lit by
				    * lm_scene_default_sky */
	enum lm_visibility visibility; /* the oracle used (LM_VIS_AUTO resolved) */
	char vpls_short[224];      /* fewer VPLs than asked: why (lm_vpl_shortfall);
				    * else empty */
	char visibility_why[160];  /* for LM_VIS_AUTO: lm_visibility_choose's
				    * reason; else empty */
};

struct lm_progress {
	const char *stage;         /* "vpls", "gbuffer", "oracle_setup", "preview",
				    * "rows", "clustering", "columns", "done" */
	double fraction;           /* of the whole render, 0..1 */
	const struct lm_image *image; /* a new progressive image, or NULL */
	int pass;                  /* 1-based; 0 for an mrcs preview */
	double estimated_error;    /* the estimate (estimate.h) for the mean of the
				    * passes finished so far, -1 before the second:
				    * within a pass, the image shown is noisier */
	const struct lm_image *error_image; /* with an image: the per-pixel
				    * standard deviation of that mean (RGB), or
				    * NULL before the second pass */
	int frame;                 /* lm_render_frames: the animation frame being
				    * rendered (image is that frame's); else 0 */
	int poll;                  /* 1: a cancel check inside a long step that
				    * repeats the last report (lmi_job_poll), not
				    * a new one: the job may meanwhile hold the
				    * device again after its clustering */
};

typedef int (*lm_progress_fn)(void *ud, const struct lm_progress *p);

const char *lm_method_name(enum lm_method m);
int lm_method_parse(const char *s); /* -1 if unknown */
/* p's default-light mode (scene.h, enum lm_default_light) from
 * no_default_light and default_light_on (render.c). */
int lm_render_default_light(const struct lm_render_params *p);

/* A request with nothing given: every field 0 ("the default") but those
 * whose 0 is a value of their own -- the seed (the table's default),
 * visibility auto, and the method reference until a host's method rule
 * (budget.h, lm_budget_default_method) picks one.  The CLI and the job
 * parser start from it, so neither writes these defaults again. */
void lm_render_params_init(struct lm_render_params *p);

/* The one resolve, called once where a request is admitted (the CLI's
 * argument step, the daemon's job parser; lm_render and
 * lm_render_frames for a library caller that did not): fills the
 * defaults of a params struct (0 -> default; lm_budget_auto's budget)
 * without touching the rest, checks every value, and marks p->resolved.
 * On parameters already resolved it fills nothing: it binds the scene
 * (s: dmin 0 becomes the scene's) and checks again, which is what
 * lm_render and the daemon's job start do with a resolved request; a
 * value changed to 0 after the resolve is then refused, not defaulted.
 * s may be NULL (no scene yet: dmin stays 0, the scene's).  Returns 0, or
 * -EINVAL with err naming the out-of-range field first ("vpls: 3000000
 * out of range (1..2000000)", params.h). */
int lm_render_params_resolve(struct lm_render_params *p, const struct lm_scene *s,
			     char *err, size_t errlen);

/* Where a render's visibility is decided, for lm_render_visibility. */
struct lm_visibility_host {
	const char *gl_renderer;   /* GL_RENDERER of the context "auto" decides
				    * for (lm_visibility_choose); NULL: no GL */
	int has_gl;                /* a GL context, resident oracle or lent device
				    * can hold shadow maps */
	int frames_rays;           /* frames render only with rays here (the
				    * daemon: its contexts hold oracles of the
				    * scene at rest, not of each posed frame) */
	int auto_later;            /* leave "auto" (and the GL check) to a later
				    * call: the CLI, before it makes a GL context
				    * that a lightcuts job would not need */
};

/* The visibility rule, the one every host and lm_render use: what
 * p->visibility becomes, in this order --
 *   1. a frames job where h->frames_rays: shadowmap is refused, auto
 *      becomes raytrace;
 *   2. auto: lm_visibility_choose(h->gl_renderer) (unless h->auto_later);
 *   3. lightcuts traces rays, whatever was asked: it traces one occlusion
 *      ray per cut node and gather point, which no shadow map serves;
 *   4. shadowmap without h->has_gl is refused (unless h->auto_later).
 * A call on decided parameters decides nothing again.  why receives the
 * reason of the last decision ("" when none); err the refusal.  Returns
 * 0, or -EINVAL. */
int lm_render_visibility(struct lm_render_params *p, int frames,
			 const struct lm_visibility_host *h, char *why, size_t whylen, char *err,
			 size_t errlen);

/* The rows of the reduced matrix the method keeps in memory (float RGB per
 * row and VPL): MRCS's rows and its light probe's sketch, visclust's rows,
 * lightslice's slices; 0 for the methods without one. */
size_t lm_render_reduced_rows(const struct lm_render_params *p);
/* Bytes a method holds besides its reduced matrix and the per-pixel
 * buffers: completion's one slice of entries (at most width * height *
 * spp / slices gather points x columns, 17 bytes each: shading RGB,
 * visibility, state; 0 for the others.  The daemon's memory estimate adds
 * it. */
double lm_render_work_bytes(const struct lm_render_params *p);

#endif
