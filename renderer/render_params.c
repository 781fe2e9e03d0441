/* render_params.c -- lm_render_params_resolve and the method names
 * (render.h): the defaults of params.h's table filled in, each value
 * checked against its range, then what depends on several values (the
 * pixel count, the reduced matrix's size, the lights) checked together;
 * and the size of each method's reduced matrix. */
#include "budget.h"
#include "method_local.h"
#include "params.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <string.h>

static const char *const method_names[LM_METHOD_COUNT] = {
	[LM_METHOD_REFERENCE] = "reference",
	[LM_METHOD_MRCS] = "mrcs",
	[LM_METHOD_IMPORTANCE] = "importance",
	[LM_METHOD_LIGHTSLICE] = "lightslice",
	[LM_METHOD_VISCLUST] = "visclust",
	[LM_METHOD_CLUSTVIS] = "clustvis",
	[LM_METHOD_LIGHTCUTS] = "lightcuts",
	[LM_METHOD_TENSOR] = "tensor",
	[LM_METHOD_COMPLETION] = "completion",
	[LM_METHOD_PATHTRACE] = "pathtrace",
};

const char *lm_method_name(enum lm_method m)
{
	return (unsigned)m < LM_METHOD_COUNT ? method_names[m] : "?";
}

int lm_method_parse(const char *s)
{
	for (int m = 0; m < LM_METHOD_COUNT; m++)
		if (method_names[m] && !strcmp(s, method_names[m]))
			return m;
	return -1;
}

#define LM_MAX_PIXELS (16u << 20) /* ~300 bytes a pixel in flight: about 5 GB */
#define LM_MAX_REDUCED ((size_t)4 << 30) /* bytes of rows x VPLs x RGB floats */

void lm_render_params_init(struct lm_render_params *p)
{
	memset(p, 0, sizeof(*p));
	p->method = LM_METHOD_REFERENCE;
	p->seed = (uint64_t)lm_param_default("seed");
	p->visibility = LM_VIS_AUTO;
}

/* The defaults of an unresolved request: the budget for a target error,
 * the passes, and every 0 of the table that stands for its default. */
static void params_fill(struct lm_render_params *p)
{
	size_t nq;
	const struct lm_param *q = lm_params(&nq);
	lm_budget_auto(p); /* rows and columns for a target error, if not given */
	/* a target error alone would add passes until it is met, up to 100000
	 * (1e-9 never is): it gets a time limit too (params.c's time_limit) */
	if (p->target_error > 0 && !p->passes && !(p->time_limit > 0))
		p->time_limit = LM_TARGET_ERROR_TIME_LIMIT;
	if (!p->passes)
		/* a time limit or a target error alone: until it */
		p->passes = p->time_limit > 0 || p->target_error > 0 ? 100000 : 1;
	for (size_t i = 0; i < nq; i++) {
		if (q[i].store == LM_STORE_NONE)
			continue;
		double v = lm_param_get(p, &q[i]);
		if (lm_param_unset_zero(p, &q[i]) || (v == 0 && q[i].min > 0 && q[i].def != 0))
			lm_param_set(p, &q[i], q[i].def); /* 0: the default */
	}
}

/* The path tracer's and the convergence options' rules (issue 37). */
static int truth_check(const struct lm_render_params *p, char *err, size_t errlen)
{
	if (p->fresh_vpls && p->method != LM_METHOD_REFERENCE &&
	    p->method != LM_METHOD_IMPORTANCE) {
		lm_seterr(err, errlen,
			  "fresh_vpls: %s's passes share what it computed from one VPL set "
			  "(reference, importance)", lm_method_name(p->method));
		return -EINVAL;
	}
	if (p->method == LM_METHOD_PATHTRACE && p->visibility == LM_VIS_SHADOWMAP) {
		lm_seterr(err, errlen,
			  "visibility: pathtrace traces rays from every path vertex in every "
			  "direction, and a shadow map serves only rays towards its own light: use "
			  "raytrace or auto");
		return -EINVAL;
	}
	return 0;
}

/* What a method refuses of the other values (target_error, visibility,
 * alternate, the truth options): 0, or -EINVAL with err set. */
static int method_check(const struct lm_render_params *p, char *err, size_t errlen)
{
	if (p->method == LM_METHOD_COMPLETION && p->target_error > 0) {
		lm_seterr(err, errlen,
			  "target_error: completion's passes do not measure its bias (the "
			  "recovery's), so no estimate can stop it: use passes or time_limit");
		return -EINVAL;
	}
	if (truth_check(p, err, errlen))
		return -EINVAL;
	if (p->target_error > 0 && p->method != LM_METHOD_MRCS &&
	    p->method != LM_METHOD_IMPORTANCE && p->method != LM_METHOD_LIGHTSLICE &&
	    p->method != LM_METHOD_PATHTRACE &&
	    !(p->method == LM_METHOD_REFERENCE && p->fresh_vpls)) {
		lm_seterr(err, errlen,
			  "target_error: %s has no passes to add (mrcs, importance, lightslice, "
			  "pathtrace, reference with fresh_vpls)",
			  lm_method_name(p->method));
		return -EINVAL;
	}
	if (p->method == LM_METHOD_COMPLETION && p->visibility == LM_VIS_SHADOWMAP) {
		lm_seterr(err, errlen,
			  "visibility: completion traces single (gather point, light) entries, "
			  "and a shadow map costs one whole map per light whatever entries it "
			  "serves (no saving over mrcs): use raytrace or auto");
		return -EINVAL;
	}
	if (p->alternate && p->method != LM_METHOD_MRCS) {
		lm_seterr(err, errlen, "alternate: %s has no rows and columns to alternate (mrcs)",
			  lm_method_name(p->method));
		return -EINVAL;
	}
	return 0;
}

/* Defaults and per-value ranges come from params.h's table; what depends
 * on several values (pixels, the reduced matrix) is checked here. */
int lm_render_params_resolve(struct lm_render_params *p, const struct lm_scene *s,
			     char *err, size_t errlen)
{
	size_t nq;
	const struct lm_param *q = lm_params(&nq);

	if ((unsigned)p->method >= LM_METHOD_COUNT) {
		lm_seterr(err, errlen, "method: unknown (%d)", (int)p->method);
		return -EINVAL;
	}
	if (!p->resolved)
		params_fill(p);
	if (p->dmin <= 0 && s)
		p->dmin = lm_scene_default_dmin(s);
	for (size_t i = 0; i < nq; i++) {
		if (q[i].store == LM_STORE_NONE)
			continue;
		double v = lm_param_get(p, &q[i]);
		if (v == 0 && q[i].min > 0 && q[i].def == 0)
			continue; /* decided where it is used (threads: all cores) */
		if (lm_param_check(&q[i], v, NULL, err, errlen))
			return -EINVAL;
	}
	if (method_check(p, err, errlen))
		return -EINVAL;
	if ((size_t)p->width * p->height > LM_MAX_PIXELS) {
		lm_seterr(err, errlen, "width/height: %dx%d is over %u pixels", p->width, p->height,
			  LM_MAX_PIXELS);
		return -EINVAL;
	}
	/* The reduced matrix of the row-based methods lives in memory; refuse
	 * one that cannot, rather than be killed touching it. */
	int nrows = p->method == LM_METHOD_LIGHTSLICE ? p->slices : p->rows;
	size_t all = lm_render_reduced_rows(p);
	if (all * p->vpls * 3 * sizeof(float) > LM_MAX_REDUCED) {
		lm_seterr(err, errlen,
			  "%s: %d %s x %zu VPLs is a %.1f GB reduced matrix (limit %.0f GB)",
			  p->method == LM_METHOD_LIGHTSLICE ? "slices" : "rows", nrows,
			  p->method == LM_METHOD_LIGHTSLICE ? "slices" : "rows", p->vpls,
			  (double)all * p->vpls * 12 / 1e9, (double)LM_MAX_REDUCED / 1e9);
		return -EINVAL;
	}
	if ((unsigned)p->visibility > LM_VIS_AUTO) {
		lm_seterr(err, errlen, "visibility: unknown (%d)", (int)p->visibility);
		return -EINVAL;
	}
	if (s && p->no_default_light && !lm_scene_has_light(s, p->sky)) {
		lm_seterr(err, errlen, "%s", LM_NO_LIGHT_MESSAGE);
		return -EINVAL;
	}
	p->resolved = 1;
	return 0;
}

int lm_render_visibility(struct lm_render_params *p, int frames,
			 const struct lm_visibility_host *h, char *why, size_t whylen, char *err,
			 size_t errlen)
{
	if (why && whylen)
		why[0] = 0;
	if (frames && h->frames_rays && p->visibility == LM_VIS_SHADOWMAP) {
		lm_seterr(err, errlen, "visibility: shadowmap is not available for a frames job "
			  "(frame_start/frame_end or method tensor): each frame is a posed scene "
			  "with its own oracle, and the render contexts hold shadow maps of the "
			  "scene at rest; use visibility raytrace or auto");
		return -EINVAL;
	}
	if (frames && h->frames_rays && p->visibility == LM_VIS_AUTO) {
		p->visibility = LM_VIS_RAYTRACE;
		lm_seterr(why, whylen, "a frames job renders each posed frame with its own ray "
			  "oracle (the render contexts hold oracles of the scene at rest)");
	} else if (p->visibility == LM_VIS_AUTO && !h->auto_later) {
		p->visibility = lm_visibility_choose(h->gl_renderer, why, whylen);
	}
	if (p->method == LM_METHOD_LIGHTCUTS && p->visibility != LM_VIS_RAYTRACE) {
		p->visibility = LM_VIS_RAYTRACE;
		lm_seterr(why, whylen, "lightcuts traces one occlusion ray per cut node (Embree)");
	}
	if (p->method == LM_METHOD_COMPLETION && p->visibility != LM_VIS_RAYTRACE) {
		p->visibility = LM_VIS_RAYTRACE; /* auto: an explicit shadowmap is refused */
		lm_seterr(why, whylen,
			  "completion traces single (gather point, light) entries (Embree)");
	}
	if (p->method == LM_METHOD_PATHTRACE && p->visibility != LM_VIS_RAYTRACE) {
		p->visibility = LM_VIS_RAYTRACE; /* auto: an explicit shadowmap is refused */
		lm_seterr(why, whylen, "pathtrace traces its paths' rays (Embree)");
	}
	if (p->visibility == LM_VIS_SHADOWMAP && !h->has_gl && !h->auto_later) {
		lm_seterr(err, errlen, "visibility shadowmap needs a GL context");
		return -EINVAL;
	}
	return 0;
}

size_t lm_render_reduced_rows(const struct lm_render_params *p)
{
	switch (p->method) {
	case LM_METHOD_MRCS:
	case LM_METHOD_TENSOR: /* per frame; frames.c checks the whole tensor */
		return lmi_mrcs_reduced_rows((size_t)p->rows);
	case LM_METHOD_COMPLETION: /* MRCS's clustering */
		return lmi_mrcs_reduced_rows((size_t)p->rows);
	case LM_METHOD_VISCLUST:
		return (size_t)p->rows;
	case LM_METHOD_LIGHTSLICE:
		return (size_t)p->slices;
	default:
		return 0;
	}
}

double lm_render_work_bytes(const struct lm_render_params *p)
{
	if (p->method != LM_METHOD_COMPLETION || p->slices <= 0)
		return 0;
	double pts = (double)p->width * p->height * (p->spp > 0 ? p->spp : 1) / p->slices + 1;
	return pts * (double)p->columns * 17;
}
