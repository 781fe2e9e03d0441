/* oracle.h -- the matrix oracle: columns and rows of A (docs/design.md, "The matrix")
 * from one of two visibility backends behind one fixed set of functions.
 *
 *   shadowmap  GL depth cube maps (orthographic maps for directional
 *              lights), per-face culling of a chunked mesh; needs a GL
 *              context current on the calling thread.  Its GL objects
 *              belong to that context, so it follows the context's rule
 *              (gl.h): it is used only on the one thread where its
 *              context is current, and moves to another thread with the
 *              context (the daemon's render lease hands over both), never
 *              used from two threads at once.
 *   raytrace   Embree occlusion rays on lm_parallel_for threads.
 *
 * The oracle's "pixels" are the G-buffer's gather points, its grid of
 * width x grid_height slots (gbuffer.h; one per image pixel at spp 1):
 * the "image" it accumulates is per point, resolved into the image's
 * pixels by the caller.  A column is one VPL's contribution to every
 * gather point; add_columns accumulates weighted columns into the
 * oracle's image, read_image reads it back.  A row is every VPL's
 * contribution to one gather point.  Entry
 * (i, j) from a row equals entry (i, j) from a column up to visibility
 * discretisation (shadow maps) -- tests measure the agreement.
 */
#ifndef LM_ORACLE_H
#define LM_ORACLE_H

#include <stddef.h>
#include <stdint.h>

struct lm_scene;
struct lm_bvh;
struct lm_gl;
struct lm_gbuffer;
struct lm_vpl;

/* LM_VIS_AUTO is a request, never an oracle's backend: lm_render (or the
 * host, which knows its GL renderer) replaces it by lm_visibility_choose. */
enum lm_visibility { LM_VIS_SHADOWMAP = 0, LM_VIS_RAYTRACE, LM_VIS_AUTO };

struct lm_oracle_desc {
	enum lm_visibility visibility;
	const struct lm_scene *scene;
	const struct lm_bvh *bvh;    /* raytrace */
	struct lm_gl *gl;            /* shadowmap: current on this thread */
	const char *shader_dir;      /* NULL: LM_SHADER_DIR */
	int cube_size;               /* shadow cube face size (0: the table's, params.h) */
	int face_culling;            /* shadowmap: cull chunks per face (0: default on, -1: off) */
	int threads;                 /* raytrace (0: lm_default_threads()) */
	float dmin;                  /* clamping distance */
};

struct lm_oracle_stats {
	size_t columns, rows, shadow_maps;
	size_t chunks_drawn, chunks_total; /* shadowmap culling */
};

struct lm_oracle;

struct lm_oracle *lm_oracle_create(const struct lm_oracle_desc *d, char *err, size_t errlen);
void lm_oracle_destroy(struct lm_oracle *o);

/* The gather points and lights every later call uses (copied or uploaded;
 * the caller keeps its own). */
int lm_oracle_set_gbuffer(struct lm_oracle *o, const struct lm_gbuffer *g);
/* A check lm_oracle_set_gbuffer and lm_oracle_set_vpls call between the
 * chunks of their copies (a 2048^2 G-buffer's took 3.5 s on a loaded
 * 2-core VM): nonzero stops them with -ECANCELED, the oracle as it was.
 * NULL: none.  The job that holds the oracle sets it and clears it. */
void lm_oracle_set_poll(struct lm_oracle *o, int (*poll)(void *ud), void *ud);
int lm_oracle_set_vpls(struct lm_oracle *o, const struct lm_vpl *v, size_t n);

/* Zeroes the accumulated image. */
int lm_oracle_clear(struct lm_oracle *o);
/* image += sum_k weights[3k..3k+2] * column(vpl_index[k]). */
int lm_oracle_add_columns(struct lm_oracle *o, const uint32_t *vpl_index,
			  const float *weights_rgb, size_t count);
/* Copies the accumulated image (width*grid_height*3 floats: per point). */
int lm_oracle_read_image(struct lm_oracle *o, float *rgb);
/* The accumulated image at the precision it is kept in, as hi + lo per
 * value (width*grid_height*3 each): raytrace keeps a compensated double
 * sum, whose value does not depend on the order its batches came in;
 * shadowmap gives its floats (lo all 0).  0, -EINVAL, -ENOMEM, -EIO. */
int lm_oracle_read_sum(struct lm_oracle *o, double *hi, double *lo);
/* Replaces the accumulation by hi + lo (a sum of parts read with
 * lm_oracle_read_sum and added: the farm's split jobs); read_image then
 * gives what the oracle would have accumulated whole.  raytrace only:
 * -ENOTSUP for shadowmap. */
int lm_oracle_load_sum(struct lm_oracle *o, const double *hi, const double *lo);
/* out[k*nvpl*3 + 3j + c] = A(pixel[k], j) channel c. */
int lm_oracle_rows(struct lm_oracle *o, const uint32_t *pixel, size_t count, float *out);

/* Shared visibility (visclust, clustvis): image += sum_k weights[3k..3k+2]
 * * S(., members[k]) * V(., rep), i.e. every member's unshadowed column
 * (shade.h) times the visibility of VPL `rep`: one shadow map rendered at
 * rep (all six faces, no culling behind its surface, since the members'
 * surfaces differ; an orthographic map for a directional rep), queried
 * once per pixel; raytrace: one ray from each gather point towards rep.
 * Costs one shadow map whatever count is.  Returns 0, -ERANGE for an index
 * out of range, -ENOMEM, -EIO. */
int lm_oracle_add_shared_columns(struct lm_oracle *o, uint32_t rep, const uint32_t *members,
				 const float *weights_rgb, size_t count);
/* Pixel groups (lightslice): group[i] in [0, ngroups) for every pixel i
 * (width*height values, copied).  Replaces earlier groups. */
int lm_oracle_set_pixel_groups(struct lm_oracle *o, const uint32_t *group, size_t ngroups);
/* image(i) += sum_k weights[k*ngroups + group(i)] * column(vpl_index[k]):
 * one shadow map per column serves every group, each with its own scalar
 * weight (0: the column adds nothing there).  -EINVAL without groups. */
int lm_oracle_add_group_columns(struct lm_oracle *o, const uint32_t *vpl_index,
				const float *weights, size_t count);

/* Sparse visibility (completion): vis[k] = 1 where VPL vpl[k] lights
 * gather point point[k] (lm_shade gives non-zero) and the shadow ray
 * add_columns would trace for that entry is clear, else 0 -- entry
 * (point[k], vpl[k]) of A is lm_shade times vis[k].  Rays go in packets of
 * consecutive entries (sort by light, then point, for coherence).
 * raytrace only: -ENOTSUP on shadow maps, where the cost is one map per
 * light whatever entries are asked.  Counts no column.  0, -ERANGE (an
 * index out of range), -EINVAL, -ENOTSUP. */
int lm_oracle_visibility(struct lm_oracle *o, const uint32_t *point, const uint32_t *vpl,
			 size_t n, uint8_t *vis);
/* image(point[k]) += rgb[3k..3k+2]: values the caller shaded itself
 * (completion).  raytrace only (-ENOTSUP).  0, -ERANGE, -EINVAL. */
int lm_oracle_add_values(struct lm_oracle *o, const uint32_t *point, const float *rgb,
			 size_t n);

void lm_oracle_get_stats(const struct lm_oracle *o, struct lm_oracle_stats *st);
const char *lm_visibility_name(enum lm_visibility v);
int lm_visibility_parse(const char *s); /* "shadowmap", "raytrace", "auto"; -1 if unknown */
/* What LM_VIS_AUTO means with this GL renderer (GL_RENDERER, or NULL when
 * there is no GL context): shadow maps on a hardware GPU; Embree rays on a
 * software rasteriser (llvmpipe, softpipe, swrast, SwiftShader), whose
 * cube maps are 10-25x slower than rays on the same CPU, and without GL.
 * why (may be NULL) receives the reason in one line. */
enum lm_visibility lm_visibility_choose(const char *gl_renderer, char *why, size_t whylen);

#endif
