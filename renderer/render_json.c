/* render_json.c -- see render_json.h. */
#include "render_json.h"
#include "params.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *buf_g(float v, char b[32])
{
	snprintf(b, 32, "%.7g", (double)v);
	return b;
}

static void set_int(json_t *o, const char *k, long long v)
{
	json_object_set_new(o, k, json_integer(v));
}

json_t *lm_param_budget_json(void)
{
	const struct lm_param_budget *b = lm_param_budget();
	char help[512];
	lm_param_budget_describe(help, sizeof(help));
	return json_pack("{s:f, s:{s:f, s:f, s:f}, s:f, s:{s:f, s:f}, s:f, s:s}", "ref_error",
			 b->ref_error, "columns", "at_ref_error", b->columns_ref, "min",
			 b->columns_min, "max", b->columns_max, "columns_per_row",
			 b->columns_per_row, "rows", "min", b->rows_min, "max", b->rows_max,
			 "pilot_min_columns", b->pilot_min, "help", help);
}

json_t *lm_render_params_json(const struct lm_render_params *p)
{
	char b[32];
	json_t *o = json_pack("{s:s, s:s, s:i, s:i, s:I, s:I}", "method",
			      lm_method_name(p->method), "visibility",
			      lm_visibility_name(p->visibility), "width", p->width, "height",
			      p->height, "vpls", (json_int_t)p->vpls, "seed", (json_int_t)p->seed);
	if (!o)
		return NULL;
	set_int(o, "spp", p->spp);
	/* issue 37's options, where they differ from the old behaviour */
	if (p->bounces != (int)lm_param_default("bounces"))
		set_int(o, "bounces", p->bounces);
	if (p->fresh_vpls)
		set_int(o, "fresh_vpls", p->fresh_vpls);
	if (p->compensate)
		set_int(o, "compensate", p->compensate);
	if (p->shadow_edges)
		set_int(o, "shadow_edges", p->shadow_edges);
	switch (p->method) {
	case LM_METHOD_MRCS:
		set_int(o, "rows", p->rows);
		set_int(o, "columns", p->columns);
		if (p->alternate)
			set_int(o, "alternate", p->alternate);
		break;
	case LM_METHOD_IMPORTANCE:
		set_int(o, "columns", p->columns);
		break;
	case LM_METHOD_LIGHTSLICE:
		set_int(o, "slices", p->slices);
		set_int(o, "columns", p->columns);
		set_int(o, "neighbours", p->neighbours);
		break;
	case LM_METHOD_COMPLETION:
		set_int(o, "rows", p->rows);
		set_int(o, "columns", p->columns);
		set_int(o, "slices", p->slices);
		set_int(o, "basis_rows", p->basis_rows);
		json_object_set_new(o, "sample_fraction",
				    json_real(strtod(buf_g(p->sample_fraction, b), NULL)));
		json_object_set_new(o, "adaptive_fraction",
				    json_real(strtod(buf_g(p->adaptive_fraction, b), NULL)));
		set_int(o, "passes", p->passes);
		json_object_set_new(o, "time_limit", json_real(p->time_limit));
		break;
	case LM_METHOD_PATHTRACE:
		set_int(o, "paths", p->paths);
		set_int(o, "passes", p->passes);
		json_object_set_new(o, "time_limit", json_real(p->time_limit));
		break;
	case LM_METHOD_VISCLUST:
		set_int(o, "rows", p->rows);
		set_int(o, "shadowmaps", p->shadowmaps);
		break;
	case LM_METHOD_CLUSTVIS:
		set_int(o, "clusters", p->clusters);
		break;
	case LM_METHOD_LIGHTCUTS:
		/* the float's shortest decimal (0.02, not 0.0199999996) */
		json_object_set_new(o, "cut_error", json_real(strtod(buf_g(p->cut_error, b), NULL)));
		set_int(o, "max_cut", p->max_cut);
		break;
	default:
		break;
	}
	if (p->method == LM_METHOD_MRCS || p->method == LM_METHOD_IMPORTANCE ||
	    p->method == LM_METHOD_LIGHTSLICE) {
		set_int(o, "passes", p->passes);
		json_object_set_new(o, "time_limit", json_real(p->time_limit));
		json_object_set_new(o, "target_error", json_real(p->target_error));
	}
	if (p->visibility != LM_VIS_RAYTRACE) /* shadowmap, or auto: it may choose them */
		set_int(o, "cube_size", p->cube_size);
	json_object_set_new(o, "dmin", json_real(p->dmin));
	return o;
}

json_t *lm_render_alternate_json(const struct lm_render_stats *st)
{
	json_t *d = json_array();
	for (int i = 0; d && i < st->alternate_steps && i < LM_ALTERNATE_STEPS; i++) {
		const struct lm_alternate_step *a = &st->alternate_step[i];
		json_array_append_new(
			d, json_pack("{s:i, s:i, s:i, s:s, s:f, s:f, s:f, s:f, s:f, s:b, s:f, s:f, s:f}",
				     "pass", a->pass, "rows", a->rows, "new_rows", a->new_rows,
				     "chose", a->new_rows > a->rows ? "rows" : "passes", "t_row",
				     a->t_row, "t_cluster", a->t_cluster, "t_pass", a->t_pass,
				     "var_pass", a->var_pass, "gain", a->gain, "gain_is_prior",
				     a->prior, "horizon", isfinite(a->horizon) ? a->horizon : -1.0,
				     "err_passes", a->err_passes, "err_rows", a->err_rows));
	}
	return d ? json_pack("{s:I, s:I, s:o}", "row_rounds", (json_int_t)st->row_rounds, "rows",
			     (json_int_t)st->rows, "decisions", d)
		 : NULL;
}

json_t *lm_ignored_extensions_json(const char *list)
{
	json_t *a = json_array();
	while (a && list && *list) {
		const char *e = strstr(list, ", ");
		size_t n = e ? (size_t)(e - list) : strlen(list);
		json_array_append_new(a, json_stringn(list, n));
		list += n + (e ? 2 : 0);
	}
	return a;
}

json_t *lm_render_completion_json(const struct lm_render_stats *st)
{
	size_t traced = st->mc_traced_basis + st->mc_traced_random + st->mc_traced_adaptive;
	return json_pack("{s:I, s:{s:I, s:I, s:I}, s:f, s:f, s:I, s:{s:f, s:f, s:f}}", "lit",
			 (json_int_t)st->mc_lit, "traced", "basis", (json_int_t)st->mc_traced_basis,
			 "random", (json_int_t)st->mc_traced_random, "adaptive",
			 (json_int_t)st->mc_traced_adaptive, "sampled_fraction",
			 st->mc_lit ? (double)traced / (double)st->mc_lit : 0.0, "rank_mean",
			 st->mc_rank_mean, "rank_max", (json_int_t)st->mc_rank_max, "seconds", "rays",
			 st->t_mc_rays, "recovery", st->t_mc_recover, "shading", st->t_mc_shade);
}
