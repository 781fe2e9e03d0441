/* admission.c -- a job's cost before it runs; see admission.h. */
#include "admission.h"
#include "render.h"
#include "shade.h"

#include <stdio.h>

void lmd_job_cost(const struct lm_render_params *p, int nframes, struct lmd_job_cost *c)
{
	double px = (double)p->width * p->height, v = (double)p->vpls;
	double rows = (double)lm_render_reduced_rows(p);
	c->gbuffer = px * 96;
	c->oracle = px * 32 + v * sizeof(struct lm_vpl);
	c->matrix = rows * v * 12;
	c->vpls = v * sizeof(struct lm_vpl) + (rows > 0 ? v * 400 : 0);
	/* a final frame kept: float RGB, PNG and EXR at worst, 27 B a pixel */
	c->result = px * 128 + (double)nframes * (px * 27 + v * sizeof(struct lm_vpl));
	c->total = c->gbuffer + c->oracle + c->matrix + c->vpls + c->result;
}

static const char *unit(double b, double *v)
{
	*v = b >= 1e9 ? b / 1e9 : b / 1e6;
	return b >= 1e9 ? "GB" : "MB";
}

void lmd_job_cost_text(const struct lmd_job_cost *c, char *buf, size_t len)
{
	double t, g, o, m, vp, r;
	const char *ut = unit(c->total, &t), *ug = unit(c->gbuffer, &g), *uo = unit(c->oracle, &o);
	const char *um = unit(c->matrix, &m), *uv = unit(c->vpls, &vp), *ur = unit(c->result, &r);
	snprintf(buf, len,
		 "about %.3g %s while it runs (G-buffer %.3g %s, oracle %.3g %s, reduced matrix "
		 "%.3g %s, VPLs and clustering %.3g %s, result %.3g %s)",
		 t, ut, g, ug, o, uo, m, um, vp, uv, r, ur);
}
