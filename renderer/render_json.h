/* render_json.h -- a job's parameters as JSON (jansson), one description
 * shared by the CLI's stats file and the daemon's job documents. */
#ifndef LM_RENDER_JSON_H
#define LM_RENDER_JSON_H

#include <jansson.h>
#include "render_params.h"

/* A new object (the caller owns the reference): method, visibility, size,
 * VPLs, seed, then the method's own budget (rows, columns, slices, ...)
 * and, for shadow maps (or "auto", which may pick them), the cube size.
 * NULL when out of memory. */
json_t *lm_render_params_json(const struct lm_render_params *p);

/* The automatic budget's constants (params.h, struct lm_param_budget) as
 * a new object: {"ref_error", "columns": {"at_ref_error", "min", "max"},
 * "columns_per_row", "rows": {"min", "max"}, "pilot_min_columns", "help":
 * lm_param_budget_describe's words}.  NULL when out of memory. */
json_t *lm_param_budget_json(void);

/* What row/column alternation did (render.h, lm_alternate_step): a new
 * object {"row_rounds": N, "rows": final rows, "decisions": [...]}, each
 * decision with its measured figures and predictions.  NULL when out of
 * memory. */
json_t *lm_render_alternate_json(const struct lm_render_stats *st);

/* A scene's ignored glTF extensions (lm_scene.ignored_extensions, "A, B")
 * as a new array ["A", "B"] (empty for none); NULL when out of memory. */
json_t *lm_ignored_extensions_json(const char *list);

/* What completion sampled and recovered (render.h's mc_ fields): a new
 * object {"lit": entries lit, "traced": {basis, random, adaptive},
 * "sampled_fraction": traced / lit, "rank_mean", "rank_max", "seconds":
 * {rays, recovery, shading}}.  NULL when out of memory. */
json_t *lm_render_completion_json(const struct lm_render_stats *st);

#endif
