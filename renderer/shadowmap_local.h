/* shadowmap_local.h -- the shadow-map oracle's state (private to
 * renderer/), shared by oracle_shadowmap.c (the oracle's operations: set-up,
 * gather points and VPLs, accumulation, rows, shared and group columns)
 * and shadowmap_maps.c below it (the mesh on the GPU, the cube and
 * orthographic depth maps).  Everything here is used on the thread with
 * the oracle's GL context current.
 */
#ifndef LM_SHADOWMAP_LOCAL_H
#define LM_SHADOWMAP_LOCAL_H

#include "gl.h"

#include <stddef.h>
#include <stdint.h>

struct lm_oracle;
struct lm_scene;

/* Texels a side of the orthographic map (directional lights). */
#define LMI_SM_ORTHO_SIZE 2048

/* A visible chunk and its depth along a face's axis. */
struct near_chunk { float depth; uint32_t chunk; };

struct chunk {
	float lo[3], hi[3];
	GLsizei count;
	size_t first; /* index into the EBO (in indices) */
};

struct sm {
	GLuint vao, vbo, ebo;
	struct chunk *chunks;
	size_t nchunks;
	GLsizei *draw_count;
	const void **draw_offset;
	struct near_chunk *by_depth; /* scratch: the visible chunks of a face, by depth */
	GLuint prog_depth, prog_column, prog_row;
	GLuint cube_tex, cube_fbo[6];
	int cube_size;
	GLuint ortho_tex, ortho_fbo;
	GLuint accum_tex, accum_fbo;
	int accum_w, accum_h;
	GLuint gbuf_tex[4]; /* gather points: (pos, e) (nrm, ks.r) (wo, ks.g) (kd, ks.b) */
	GLuint vpl_ssbo, row_ssbo;
	float near, texel;
	float centre[3], radius;
	float ortho_matrix[16]; /* column-major, world -> [0,1]^3 */
	float ortho_texel, ortho_bias;
	float *readback;
	/* Shared and group columns (visclust, clustvis, lightslice). */
	GLuint prog_shared, prog_group;
	GLuint member_ssbo, weight_ssbo, group_ssbo;
	/* Alpha (a scene with MASK or BLEND materials, else all 0): the depth
	 * pass with the alpha test, its vertex attribute (u, v, material,
	 * COLOR_0 alpha), the materials' records and alpha texels. */
	int alpha;
	GLuint prog_depth_alpha, alpha_vbo, alpha_mat_ssbo, alpha_tex_ssbo;
};

/* Uploads s's mesh into m (VAO, VBO, the chunked EBO, the alpha test's
 * inputs).  0, or a negative errno with err set. */
int lmi_sm_upload_mesh(struct sm *m, const struct lm_scene *s, char *err, size_t errlen);
/* Renders the cube map centred at c; plane_n (may be NULL) is the normal
 * of the surface whose front half-space alone matters. */
void lmi_sm_render_cube(struct lm_oracle *o, const float c[3], const float *plane_n);
/* The orthographic map along w (unit, towards the light) over the
 * scene's bounding sphere; sets m->ortho_matrix, ortho_texel, ortho_bias. */
void lmi_sm_render_ortho(struct lm_oracle *o, const float w[3]);

#endif
