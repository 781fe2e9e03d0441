/* oracle.c -- dispatch to the visibility backends; see oracle.h.
 * Owns the copies of the gather points and VPLs that backends read. */
#include "oracle_local.h"
#include "gbuffer.h"
#include "params.h"
#include "util.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

const char *lm_visibility_name(enum lm_visibility v)
{
	return v == LM_VIS_RAYTRACE ? "raytrace" : v == LM_VIS_AUTO ? "auto" : "shadowmap";
}

int lm_visibility_parse(const char *s)
{
	if (!strcmp(s, "shadowmap"))
		return LM_VIS_SHADOWMAP;
	if (!strcmp(s, "raytrace"))
		return LM_VIS_RAYTRACE;
	if (!strcmp(s, "auto"))
		return LM_VIS_AUTO;
	return -1;
}

enum lm_visibility lm_visibility_choose(const char *gl_renderer, char *why, size_t whylen)
{
	static const char *const software[] = { "llvmpipe", "softpipe", "swrast",
						"software rasterizer", "swiftshader" };
	if (!gl_renderer || !*gl_renderer) {
		lm_seterr(why, whylen, "raytrace: no GL context");
		return LM_VIS_RAYTRACE;
	}
	for (size_t i = 0; i < sizeof(software) / sizeof(software[0]); i++)
		if (strcasestr(gl_renderer, software[i])) {
			lm_seterr(why, whylen,
				  "raytrace: the GL renderer (%.80s) is software, whose cube maps are "
				  "10-25x slower than rays on the CPU",
				  gl_renderer);
			return LM_VIS_RAYTRACE;
		}
	lm_seterr(why, whylen, "shadowmap: the GL renderer (%.80s) is hardware", gl_renderer);
	return LM_VIS_SHADOWMAP;
}

struct lm_oracle *lm_oracle_create(const struct lm_oracle_desc *d, char *err, size_t errlen)
{
	struct lm_oracle *o = calloc(1, sizeof(*o));
	if (!o) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	o->desc = *d;
	if (!o->desc.cube_size)
		o->desc.cube_size = (int)lm_param_default("cube_size");
	if (!o->desc.threads)
		o->desc.threads = lm_default_threads();
	o->ops = d->visibility == LM_VIS_RAYTRACE ? &lm_oracle_raytrace_ops
						  : &lm_oracle_shadowmap_ops;
	if (!d->scene) {
		lm_seterr(err, errlen, "oracle: no scene");
		free(o);
		return NULL;
	}
	if (o->ops->init(o, err, errlen) != 0) {
		free(o);
		return NULL;
	}
	return o;
}

void lm_oracle_destroy(struct lm_oracle *o)
{
	if (!o)
		return;
	o->ops->fini(o);
	free(o->points);
	free(o->valid);
	free(o->vpls);
	free(o->group);
	free(o);
}

void lm_oracle_set_poll(struct lm_oracle *o, int (*poll)(void *ud), void *ud)
{
	o->poll = poll;
	o->poll_ud = ud;
}

/* memcpy in chunks of 16 MiB with o's poll between them: 0, or -1 when
 * it asked to stop. */
static int copy_polled(struct lm_oracle *o, void *dst, const void *src, size_t n)
{
	const size_t chunk = (size_t)16 << 20;
	for (size_t off = 0; off < n; off += chunk) {
		if (o->poll && o->poll(o->poll_ud))
			return -1;
		memcpy((char *)dst + off, (const char *)src + off, n - off < chunk ? n - off : chunk);
	}
	return 0;
}

int lm_oracle_set_gbuffer(struct lm_oracle *o, const struct lm_gbuffer *g)
{
	size_t n = (size_t)g->width * g->grid_height;
	struct lm_gather *p = malloc(n * sizeof(*p));
	uint8_t *v = malloc(n);
	if (!p || !v) {
		free(p);
		free(v);
		return -ENOMEM;
	}
	if (copy_polled(o, p, g->points, n * sizeof(*p)) || copy_polled(o, v, g->valid, n)) {
		free(p);
		free(v);
		return -ECANCELED;
	}
	if ((size_t)o->width * o->height != n) { /* groups no longer fit */
		free(o->group);
		o->group = NULL;
		o->ngroups = 0;
	}
	free(o->points);
	free(o->valid);
	o->points = p;
	o->valid = v;
	o->width = g->width;
	o->height = g->grid_height;
	return o->ops->gbuffer_changed(o);
}

int lm_oracle_set_vpls(struct lm_oracle *o, const struct lm_vpl *v, size_t n)
{
	struct lm_vpl *c = malloc((n ? n : 1) * sizeof(*c));
	if (!c)
		return -ENOMEM;
	if (copy_polled(o, c, v, n * sizeof(*c))) {
		free(c);
		return -ECANCELED;
	}
	free(o->vpls);
	o->vpls = c;
	o->nvpls = n;
	return o->ops->vpls_changed(o);
}

int lm_oracle_clear(struct lm_oracle *o)
{
	return o->ops->clear(o);
}

int lm_oracle_add_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n)
{
	if (!o->points || !o->vpls)
		return -EINVAL;
	for (size_t k = 0; k < n; k++)
		if (idx[k] >= o->nvpls)
			return -ERANGE;
	int rc = o->ops->add_columns(o, idx, w, n);
	if (rc == 0)
		o->stats.columns += n;
	return rc;
}

int lm_oracle_read_image(struct lm_oracle *o, float *rgb)
{
	if (!o->points)
		return -EINVAL;
	return o->ops->read_image(o, rgb);
}

int lm_oracle_read_sum(struct lm_oracle *o, double *hi, double *lo)
{
	if (!o->points)
		return -EINVAL;
	if (o->ops->read_sum)
		return o->ops->read_sum(o, hi, lo);
	size_t n = (size_t)o->width * o->height * 3;
	float *f = malloc((n ? n : 1) * sizeof(*f));
	if (!f)
		return -ENOMEM;
	int rc = o->ops->read_image(o, f);
	for (size_t i = 0; i < n && !rc; i++) {
		hi[i] = f[i];
		lo[i] = 0;
	}
	free(f);
	return rc;
}

int lm_oracle_load_sum(struct lm_oracle *o, const double *hi, const double *lo)
{
	if (!o->points)
		return -EINVAL;
	return o->ops->load_sum ? o->ops->load_sum(o, hi, lo) : -ENOTSUP;
}

int lm_oracle_rows(struct lm_oracle *o, const uint32_t *pixel, size_t n, float *out)
{
	if (!o->points || !o->vpls)
		return -EINVAL;
	for (size_t k = 0; k < n; k++)
		if (pixel[k] >= (size_t)o->width * o->height)
			return -ERANGE;
	int rc = o->ops->rows(o, pixel, n, out);
	if (rc == 0)
		o->stats.rows += n;
	return rc;
}

int lm_oracle_add_shared_columns(struct lm_oracle *o, uint32_t rep, const uint32_t *members,
				 const float *w, size_t n)
{
	if (!o->points || !o->vpls)
		return -EINVAL;
	if (rep >= o->nvpls)
		return -ERANGE;
	for (size_t k = 0; k < n; k++)
		if (members[k] >= o->nvpls)
			return -ERANGE;
	int rc = o->ops->add_shared_columns(o, rep, members, w, n);
	if (rc == 0)
		o->stats.columns += n;
	return rc;
}

int lm_oracle_set_pixel_groups(struct lm_oracle *o, const uint32_t *group, size_t ngroups)
{
	size_t n = (size_t)o->width * o->height;
	if (!o->points || !ngroups || ngroups > UINT32_MAX)
		return -EINVAL;
	for (size_t i = 0; i < n; i++)
		if (group[i] >= ngroups)
			return -ERANGE;
	uint32_t *c = malloc((n ? n : 1) * sizeof(*c));
	if (!c)
		return -ENOMEM;
	memcpy(c, group, n * sizeof(*c));
	free(o->group);
	o->group = c;
	o->ngroups = ngroups;
	return o->ops->groups_changed(o);
}

int lm_oracle_add_group_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n)
{
	if (!o->points || !o->vpls || !o->group)
		return -EINVAL;
	for (size_t k = 0; k < n; k++)
		if (idx[k] >= o->nvpls)
			return -ERANGE;
	int rc = o->ops->add_group_columns(o, idx, w, n);
	if (rc == 0)
		o->stats.columns += n;
	return rc;
}

int lm_oracle_visibility(struct lm_oracle *o, const uint32_t *point, const uint32_t *vpl,
			 size_t n, uint8_t *vis)
{
	size_t np = (size_t)o->width * o->height;
	if (!o->points || !o->vpls)
		return -EINVAL;
	if (!o->ops->visibility)
		return -ENOTSUP;
	for (size_t k = 0; k < n; k++)
		if (point[k] >= np || vpl[k] >= o->nvpls)
			return -ERANGE;
	return n ? o->ops->visibility(o, point, vpl, n, vis) : 0;
}

int lm_oracle_add_values(struct lm_oracle *o, const uint32_t *point, const float *rgb, size_t n)
{
	size_t np = (size_t)o->width * o->height;
	if (!o->points)
		return -EINVAL;
	if (!o->ops->add_values)
		return -ENOTSUP;
	for (size_t k = 0; k < n; k++)
		if (point[k] >= np)
			return -ERANGE;
	return n ? o->ops->add_values(o, point, rgb, n) : 0;
}

void lm_oracle_get_stats(const struct lm_oracle *o, struct lm_oracle_stats *st)
{
	*st = o->stats;
}
