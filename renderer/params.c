/* params.c -- the parameter table and its checks; see params.h.
 *
 * The limits: counts of VPLs or of groups of them (columns, shadow maps,
 * clusters) stop at the VPL limit, since every method caps them at the
 * VPL count anyway; 2M VPLs is what a reduced matrix of a few hundred
 * rows still holds in memory (render_params.c refuses larger matrices by
 * size).  A side stops at 8192 (the pixel count has its own limit,
 * render_params.c). */
#include "params.h"
#include "util.h"

#include <assert.h>
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LM_VPL_LIMIT 2000000

#define AT(f) LM_STORE_INT, offsetof(struct lm_render_params, f)
#define BOTH (LM_PARAM_CLI | LM_PARAM_JOB)

static const struct lm_param table[] = {
	{ "width", LM_PARAM_INT, 1, 8192, 512, NULL, BOTH, AT(width),
	  "image width in pixels" },
	{ "height", LM_PARAM_INT, 1, 8192, 512, NULL, BOTH, AT(height),
	  "image height in pixels" },
	{ "spp", LM_PARAM_INT, 1, LM_MAX_SPP, 4, NULL, BOTH, AT(spp),
	  "antialiasing: samples in each pixel at an edge (1: one per pixel)" },
	{ "shadow_edges", LM_PARAM_INT, 0, 1, 0, NULL, BOTH, AT(shadow_edges),
	  "antialiasing: also supersample where a shadow ray per pixel towards the sun and "
	  "strongest lights disagrees with a neighbour's (0: geometry edges only)" },
	{ "vpls", LM_PARAM_INT, 1, LM_VPL_LIMIT, 100000, NULL, BOTH, LM_STORE_SIZE,
	  offsetof(struct lm_render_params, vpls), "virtual point lights" },
	{ "seed", LM_PARAM_INT, 0, 2147483647, 1, NULL, BOTH, LM_STORE_U64,
	  offsetof(struct lm_render_params, seed),
	  "the seed of every random choice (VPLs, rows, representatives)" },
	{ "rows", LM_PARAM_INT, 1, 100000, 300, NULL, BOTH, AT(rows),
	  "mrcs, visclust, completion: exploration rows" },
	{ "columns", LM_PARAM_INT, 1, LM_VPL_LIMIT, 900, NULL, BOTH, AT(columns),
	  "mrcs, completion: clusters; importance: draws; lightslice: clusters per slice" },
	{ "passes", LM_PARAM_INT, 1, 100000, 1, "1, or as many as fit in time_limit", BOTH,
	  AT(passes), "mrcs, importance, lightslice, completion: independent passes averaged" },
	{ "slices", LM_PARAM_INT, 1, 100000, 300, NULL, BOTH, AT(slices),
	  "lightslice: gather-point slices, one row each; completion: slices recovered apart" },
	{ "neighbours", LM_PARAM_INT, 1, 1000, 8, NULL, BOTH, AT(neighbours),
	  "lightslice: neighbour slices whose rows refine a slice" },
	{ "shadowmaps", LM_PARAM_INT, 1, LM_VPL_LIMIT, 300, NULL, BOTH, AT(shadowmaps),
	  "visclust: shadow maps shared by all VPLs" },
	{ "clusters", LM_PARAM_INT, 1, LM_VPL_LIMIT, 100, NULL, BOTH, AT(clusters),
	  "clustvis: k-means VPL clusters" },
	{ "cube_size", LM_PARAM_INT, 16, 8192, 512, NULL, BOTH, AT(cube_size),
	  "shadowmap: cube face size in texels" },
	{ "threads", LM_PARAM_INT, 1, 64, 0, "all cores", LM_PARAM_CLI, AT(threads),
	  "CPU threads" },
	{ "dmin", LM_PARAM_REAL, 0, 1e6, 0, "the scene's, else 1/100 of its diagonal", BOTH,
	  LM_STORE_FLOAT, offsetof(struct lm_render_params, dmin),
	  "clamping distance of 1/d^2" },
	{ "time_limit", LM_PARAM_REAL, 0, 1e7, 0,
	  "none; 600 with a target_error and no passes", BOTH,
	  LM_STORE_DOUBLE,
	  offsetof(struct lm_render_params, time_limit),
	  "seconds: add passes while the next one fits (at most passes if given)" },
	{ "target_error", LM_PARAM_REAL, 0, 1, 0.03,
	  "0.03 when no method is named (the method is then mrcs, rows and columns "
	  "automatic); none with a method", BOTH, LM_STORE_DOUBLE,
	  offsetof(struct lm_render_params, target_error),
	  "mrcs, importance, lightslice: add passes until the estimated relative RMS "
	  "error is below this (0.02: 2 %)" },
	{ "alternate", LM_PARAM_INT, 0, 1, 0, NULL, BOTH, AT(alternate),
	  "mrcs: 1: between passes, spend time on new rows where the error is "
	  "(and a new clustering) when that is expected to lower the error faster than "
	  "passes" },
	{ "cut_error", LM_PARAM_REAL, 0, 1, 0.02, NULL, BOTH, LM_STORE_FLOAT,
	  offsetof(struct lm_render_params, cut_error),
	  "lightcuts: refine a cut node while its error bound is at least this times "
	  "the point's estimate (0: every leaf)" },
	{ "max_cut", LM_PARAM_INT, 1, LM_VPL_LIMIT, 1000, NULL, BOTH, AT(max_cut),
	  "lightcuts: most nodes in one gather point's cut" },
	{ "sample_fraction", LM_PARAM_REAL, 0.001, 1, 0.15, NULL, BOTH, LM_STORE_FLOAT,
	  offsetof(struct lm_render_params, sample_fraction),
	  "completion: share of each gather point's lit representative entries traced at "
	  "random, the rest recovered (1: every entry traced, as mrcs)" },
	{ "adaptive_fraction", LM_PARAM_REAL, 0.001, 1, 0.1, NULL, BOTH, LM_STORE_FLOAT,
	  offsetof(struct lm_render_params, adaptive_fraction),
	  "completion: at most this share more traced where the recovered visibility is "
	  "uncertain (between 0.2 and 0.8)" },
	{ "basis_rows", LM_PARAM_INT, 1, 1000, 16, NULL, BOTH, AT(basis_rows),
	  "completion: gather points per slice traced whole, the low-rank basis" },
	{ "paths", LM_PARAM_INT, 1, 4096, 4, NULL, BOTH, AT(paths),
	  "pathtrace: paths from every gather point in each pass" },
	{ "bounces", LM_PARAM_INT, 1, 1024, 8, NULL, BOTH, AT(bounces),
	  "most surface hits of a VPL particle path (Russian roulette ends most paths "
	  "sooner; 1024: roulette alone)" },
	{ "fresh_vpls", LM_PARAM_INT, 0, 1, 0, NULL, BOTH, AT(fresh_vpls),
	  "reference, importance: 1: every pass traces a new, independent VPL set, so that "
	  "passes converge beyond one set's error" },
	{ "compensate", LM_PARAM_INT, 0, 1024, 0, NULL, BOTH, AT(compensate),
	  "bounce rays per gather point and pass re-estimating what the dmin clamp cuts "
	  "(Kollig and Keller 2004; 0: none)" },
	{ "frame_start", LM_PARAM_INT, 0, 100000, 0, NULL, BOTH, AT(frame_start),
	  "animations: the first frame rendered" },
	{ "frame_end", LM_PARAM_INT, -1, 100000, -1, "the last frame", BOTH, AT(frame_end),
	  "animations: the last frame rendered (inclusive; -1: the last)" },
	{ "exposure", LM_PARAM_REAL, -64, 64, 0, "the scene's", BOTH, LM_STORE_NONE, 0,
	  "PNG exposure in stops" },
	/* the farm's, fields of the job (job_parse.h), not of the render */
	{ "split", LM_PARAM_INT, 1, LM_SPLIT_MAX, 1, NULL, LM_PARAM_JOB, LM_STORE_NONE, 0,
	  "the farm: render the columns in this many parts on any workers (mrcs, importance, "
	  "reference with raytrace and one pass; the same image)" },
	{ "frames_per_task", LM_PARAM_INT, 1, 100000, 0, "the range in 8 tasks", LM_PARAM_JOB,
	  LM_STORE_NONE, 0,
	  "the farm: a frames job of a per-frame method goes to the workers as tasks of this many "
	  "frames (the same images; a tensor job is one task)" },
};

/* The automatic budget's first guess and the pilot's floor (params.h).
 * The figures behind them: bench/TUNING.md, "Automatic budget". */
static const struct lm_param_budget budget = {
	.ref_error = 0.01,
	.columns_ref = 900,
	.columns_min = 150,
	.columns_max = 4000,
	.columns_per_row = 3,
	.rows_min = 100,
	.rows_max = 600,
	.pilot_min = 50,
};

const struct lm_param_budget *lm_param_budget(void)
{
	return &budget;
}

void lm_param_budget_describe(char *buf, size_t len)
{
	const struct lm_param_budget *b = &budget;
	snprintf(buf, len,
		 "columns %g (%g / target)^(2/3) in %g..%g, rows columns / %g in %g..%g; "
		 "then a pilot measures one pass on the scene and may re-cluster at %g..%g columns",
		 b->columns_ref, b->ref_error, b->columns_min, b->columns_max, b->columns_per_row,
		 b->rows_min, b->rows_max, b->pilot_min, b->columns_max);
}

const struct lm_param *lm_params(size_t *n)
{
	*n = sizeof(table) / sizeof(table[0]);
	return table;
}

const struct lm_param *lm_param_find(const char *name)
{
	for (size_t i = 0; name && i < sizeof(table) / sizeof(table[0]); i++)
		if (!strcmp(table[i].name, name))
			return &table[i];
	return NULL;
}

double lm_param_default(const char *name)
{
	const struct lm_param *q = lm_param_find(name);
	assert(q); /* a programmer's error: every caller names a row */
	return q ? q->def : 0;
}

void lm_param_option(const struct lm_param *q, char *buf, size_t len)
{
	snprintf(buf, len, "--%s", q->name);
	for (char *c = buf; *c; c++)
		if (*c == '_')
			*c = '-';
}

const struct lm_param *lm_param_find_option(const char *opt)
{
	char o[64];
	for (size_t i = 0; opt && i < sizeof(table) / sizeof(table[0]); i++) {
		lm_param_option(&table[i], o, sizeof(o));
		if ((table[i].flags & LM_PARAM_CLI) && !strcmp(o, opt))
			return &table[i];
	}
	return NULL;
}

/* Whole numbers as whole numbers (2000000, not 2e+06). */
static void fmt_num(double v, char *buf, size_t len)
{
	if (v == floor(v) && fabs(v) < 1e15)
		snprintf(buf, len, "%.0f", v);
	else
		snprintf(buf, len, "%g", v);
}

void lm_param_range(const struct lm_param *q, char *buf, size_t len)
{
	char lo[32], hi[32];
	fmt_num(q->min, lo, sizeof(lo));
	fmt_num(q->max, hi, sizeof(hi));
	snprintf(buf, len, "%s..%s", lo, hi);
}

int lm_param_check(const struct lm_param *q, double v, const char *label, char *err,
		   size_t errlen)
{
	char range[72], val[40];
	lm_param_range(q, range, sizeof(range));
	fmt_num(v, val, sizeof(val));
	if (!label)
		label = q->name;
	if (!isfinite(v)) {
		lm_seterr(err, errlen, "%s: expected a finite number in %s", label, range);
		return -EINVAL;
	}
	if (q->type == LM_PARAM_INT && v != floor(v)) {
		lm_seterr(err, errlen, "%s: expected an integer in %s, got %s", label, range, val);
		return -EINVAL;
	}
	if (!(v >= q->min && v <= q->max)) {
		lm_seterr(err, errlen, "%s: %s out of range (%s)", label, val, range);
		return -EINVAL;
	}
	return 0;
}

int lm_param_parse(const struct lm_param *q, const char *text, const char *label, double *v,
		   char *err, size_t errlen)
{
	char range[72], *end;
	double d;
	lm_param_range(q, range, sizeof(range));
	if (!label)
		label = q->name;
	errno = 0;
	if (q->type == LM_PARAM_INT) {
		long long n = strtoll(text, &end, 10);
		d = (double)n;
	} else {
		d = strtod(text, &end);
	}
	if (end == text || *end || (errno && errno != ERANGE)) {
		lm_seterr(err, errlen, "%s: expected %s in %s, got '%.40s'", label,
			  q->type == LM_PARAM_INT ? "an integer" : "a number", range, text);
		return -EINVAL;
	}
	if (errno == ERANGE) {
		lm_seterr(err, errlen, "%s: %.40s out of range (%s)", label, text, range);
		return -EINVAL;
	}
	if (lm_param_check(q, d, label, err, errlen))
		return -EINVAL;
	*v = d;
	return 0;
}

double lm_param_get(const struct lm_render_params *p, const struct lm_param *q)
{
	const char *b = (const char *)p + q->offset;
	switch (q->store) {
	case LM_STORE_INT:
		return *(const int *)b;
	case LM_STORE_SIZE:
		return (double)*(const size_t *)b;
	case LM_STORE_U64:
		return (double)*(const uint64_t *)b;
	case LM_STORE_FLOAT:
		return *(const float *)b;
	case LM_STORE_DOUBLE:
		return *(const double *)b;
	case LM_STORE_NONE:
		break;
	}
	return 0;
}

void lm_param_set(struct lm_render_params *p, const struct lm_param *q, double v)
{
	char *b = (char *)p + q->offset;
	if (q->store != LM_STORE_NONE && q->offset == offsetof(struct lm_render_params, cut_error))
		p->cut_error_set = 1;
	if (q->store != LM_STORE_NONE && q->offset == offsetof(struct lm_render_params, frame_end))
		p->frame_end_set = 1;
	switch (q->store) {
	case LM_STORE_INT:
		*(int *)b = (int)v;
		break;
	case LM_STORE_SIZE:
		*(size_t *)b = (size_t)v;
		break;
	case LM_STORE_U64:
		*(uint64_t *)b = (uint64_t)v;
		break;
	case LM_STORE_FLOAT:
		*(float *)b = (float)v;
		break;
	case LM_STORE_DOUBLE:
		*(double *)b = v;
		break;
	case LM_STORE_NONE:
		break;
	}
}

int lm_param_unset_zero(const struct lm_render_params *p, const struct lm_param *q)
{
	if (q->store != LM_STORE_NONE && q->offset == offsetof(struct lm_render_params, frame_end))
		return p->frame_end == 0 && !p->frame_end_set;
	if (q->store == LM_STORE_NONE || q->offset != offsetof(struct lm_render_params, cut_error))
		return 0;
	return p->cut_error == 0 && !p->cut_error_set;
}
