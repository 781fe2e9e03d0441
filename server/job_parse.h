/* job_parse.h -- a job request's JSON body into render parameters.
 *
 *   {"scene": "cornell", "method": "mrcs", "rows": 300, "columns": 900,
 *    "vpls": 100000, "width": 512, "height": 512, "seed": 1,
 *    "visibility": "shadowmap", "dmin": 0.01, "passes": 1,
 *    "time_limit": 0, "cube_size": 512, "exposure": 0, "split": 1}
 *
 * Only "scene" is required; absent fields take lm_render's defaults (the
 * CLI's, so the same request renders the same image as `lumatrix render`),
 * but for one: with "target_error" and no "method" the method is mrcs (a
 * scene and a target error are a whole job), as with the CLI.
 * Parsing goes through jansson.  The numeric fields and their ranges are
 * params.h's table, shared with the CLI and the renderer.  Unknown fields,
 * wrong types and out-of-range values are rejected with the field's name, so the HTTP
 * layer can answer 400 {"error": ..., "field": ...}.  Whether the scene
 * exists is the caller's question (scenes.h).  Pure: no I/O, no state, safe
 * from any thread; the libFuzzer target tests/fuzz/fuzz_job.c drives it.
 */
#ifndef LM_JOB_PARSE_H
#define LM_JOB_PARSE_H

#include <stddef.h>
#include <jansson.h>
#include "render.h"

#define LM_JOBSPEC_NAME 128

struct lmd_jobspec {
	char scene[LM_JOBSPEC_NAME];
	struct lm_render_params params; /* gl, oracle, vpl_set left NULL */
	float exposure;                 /* PNG stops; NAN: the scene's */
	char camera[64];                /* "camera": NAME, INDEX or "auto" ("": auto),
					 * resolved against the scene at the start */
	int frames;                     /* "frame_start" or "frame_end" named: a frames
					 * job (jobs.h, animation frames), as is any
					 * job of method tensor */
	/* Set when the job starts: */
	char visibility_why[160];       /* visibility "auto": what it chose, why */
	int default_light;              /* the scene had no light: lm_scene_default_sky */
	char ignored_extensions[384];   /* the scene's glTF extensions ignored ("A, B") */
	int split;                      /* "split": the farm renders the column stage in
					 * this many parts on any workers (split.h);
					 * 0 or 1: whole.  Elsewhere it renders whole,
					 * which is the same image. */
	int frames_per_task;            /* "frames_per_task": the farm renders a frames
					 * job of a per-frame method as tasks of this
					 * many frames on any workers (farm_frames.h);
					 * 0: the range in 8 tasks.  Elsewhere the
					 * range renders as one job: the same images. */
};

/* Parses body[0..len).  Returns 0, or -EINVAL with field set to the
 * offending field ("" for the body as a whole) and a message in err. */
int lmd_jobspec_parse(const char *body, size_t len, struct lmd_jobspec *out, char *field,
		     size_t fieldlen, char *err, size_t errlen);

/* Clears the pointers a render sets in s->params (camera, sky, GL,
 * shader folder, VPL set, oracle, lease, split): a spec copied from a job
 * that ran, or read from another process, before it is queued or
 * resolved again. */
void lmd_jobspec_unbind(struct lmd_jobspec *s);

/* What a job may say, for forms (GET /v1/params): a new object the caller
 * owns, or NULL when out of memory:
 *   {"default_method": "reference",
 *    "common":  {"width": {"type": "int", "default": 512, "min": 1, "max": 4096}, ...},
 *    "methods": [{"name": "mrcs", "params": {"rows": {...}, ...}}, ...]}
 * Types are "int", "number" or "enum" (with "values"); numeric fields add
 * params.h's "help" and, where the default is decided elsewhere, its
 * "default_text"; a "default" of null means the scene's (dmin, exposure).  "common" fields apply to every
 * method, except that cube_size says "visibility": "shadowmap".  The
 * defaults are lm_render_params_resolve's and the ranges this parser's, so
 * a form built from it submits what the CLI would render. */
json_t *lmd_jobspec_describe(void);

#endif
