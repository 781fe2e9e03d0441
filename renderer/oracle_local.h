/* oracle_local.h -- the backend interface behind oracle.h (private).
 * Each backend fills a struct lm_oracle_ops; oracle.c dispatches and
 * keeps the shared state (gbuffer copy, VPL copy, stats). */
#ifndef LM_ORACLE_LOCAL_H
#define LM_ORACLE_LOCAL_H

#include "oracle.h"
#include "shade.h"

struct lm_oracle;

struct lm_oracle_ops {
	const char *name;
	/* Allocates o->impl.  Returns 0 or a negative errno with err set. */
	int (*init)(struct lm_oracle *o, char *err, size_t errlen);
	void (*fini)(struct lm_oracle *o);
	/* Called after o->width/height/points/valid changed. */
	int (*gbuffer_changed)(struct lm_oracle *o);
	/* Called after o->vpls/nvpls changed. */
	int (*vpls_changed)(struct lm_oracle *o);
	int (*clear)(struct lm_oracle *o);
	int (*add_columns)(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n);
	int (*read_image)(struct lm_oracle *o, float *rgb);
	/* Optional (oracle.h's lm_oracle_read_sum, load_sum): NULL reads
	 * read_image's floats (lo 0) and cannot load. */
	int (*read_sum)(struct lm_oracle *o, double *hi, double *lo);
	int (*load_sum)(struct lm_oracle *o, const double *hi, const double *lo);
	int (*rows)(struct lm_oracle *o, const uint32_t *pixel, size_t n, float *out);
	int (*add_shared_columns)(struct lm_oracle *o, uint32_t rep, const uint32_t *members,
				  const float *w, size_t n);
	/* Called after o->group/ngroups changed. */
	int (*groups_changed)(struct lm_oracle *o);
	int (*add_group_columns)(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n);
	/* Optional (NULL: -ENOTSUP): oracle.h's lm_oracle_visibility and
	 * lm_oracle_add_values, indices checked. */
	int (*visibility)(struct lm_oracle *o, const uint32_t *point, const uint32_t *vpl, size_t n,
			  uint8_t *vis);
	int (*add_values)(struct lm_oracle *o, const uint32_t *point, const float *rgb, size_t n);
};

struct lm_oracle {
	const struct lm_oracle_ops *ops;
	struct lm_oracle_desc desc;
	int width, height;
	struct lm_gather *points; /* owned copy */
	uint8_t *valid;           /* owned copy */
	struct lm_vpl *vpls;      /* owned copy */
	size_t nvpls;
	uint32_t *group;          /* owned copy, width*height, or NULL */
	size_t ngroups;
	struct lm_oracle_stats stats;
	void *impl;
	int (*poll)(void *ud);    /* lm_oracle_set_poll's, or NULL */
	void *poll_ud;
};

extern const struct lm_oracle_ops lm_oracle_raytrace_ops;
extern const struct lm_oracle_ops lm_oracle_shadowmap_ops;

#endif
