/* oracle_shadowmap.c -- the GL visibility backend (docs/design.md, "The matrix").
 *
 * Owns, in the GL context current on the creating thread: the scene mesh
 * (shadowmap_maps.c: one VBO, one EBO whose triangles are sorted along a
 * Morton curve and cut into chunks with bounding boxes; a scene with alpha
 * materials also gets the alpha test's uv/material attribute, material
 * records and alpha texels, and its depth pass discards the cut-away
 * fragments, shaders/depth_alpha.frag), a depth cube map
 * with one FBO per face, an orthographic depth map for directional VPLs,
 * the accumulation image (RGBA32F) and the SSBOs of gather points, VPLs
 * and row results.
 *
 * Depth convention: reversed Z with an infinite far plane and
 * glClipControl(ZERO_TO_ONE) -- a face stores near / m, m the major-axis
 * distance -- so 32-bit float depth keeps its precision far away and
 * "nothing drawn" reads 0.  Each face draws only the chunks inside its
 * frustum and, for an oriented VPL or a gather point, in front of its
 * surface's plane (nothing behind it can block a segment that starts on
 * the lit side); faces wholly behind that plane are not drawn at all.
 * Shared columns (one map at a representative, a pass over the members
 * from an SSBO) and group columns (a per-pixel group SSBO and a weight
 * table) serve visclust/clustvis and lightslice.
 * Bias: the query point is moved off its surface by about one texel at its
 * distance (normal offset) and compared with 1.5 texels of slack.
 */
#include "oracle_local.h"
#include "shadowmap_local.h"
#include "gl.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define ROW_BATCH 16

static GLuint depth_texture(GLenum target)
{
	GLuint t;
	glGenTextures(1, &t);
	glBindTexture(target, t);
	glTexParameteri(target, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
	glTexParameteri(target, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
	glTexParameteri(target, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
	glTexParameteri(target, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
	glTexParameteri(target, GL_TEXTURE_WRAP_R, GL_CLAMP_TO_EDGE);
	glTexParameteri(target, GL_TEXTURE_COMPARE_MODE, GL_COMPARE_REF_TO_TEXTURE);
	glTexParameteri(target, GL_TEXTURE_COMPARE_FUNC,
			target == GL_TEXTURE_CUBE_MAP ? GL_GEQUAL : GL_LEQUAL);
	return t;
}

static int depth_fbo(GLuint tex, GLenum textarget, GLuint *fbo, char *err, size_t errlen)
{
	glGenFramebuffers(1, fbo);
	glBindFramebuffer(GL_FRAMEBUFFER, *fbo);
	glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, textarget, tex, 0);
	glDrawBuffer(GL_NONE);
	glReadBuffer(GL_NONE);
	GLenum st = glCheckFramebufferStatus(GL_FRAMEBUFFER);
	if (st != GL_FRAMEBUFFER_COMPLETE) {
		lm_seterr(err, errlen, "shadowmap: depth framebuffer incomplete (0x%x)", st);
		return -EIO;
	}
	return 0;
}

static void sm_fini(struct lm_oracle *o)
{
	struct sm *m = o->impl;
	if (!m)
		return;
	glDeleteProgram(m->prog_depth);
	glDeleteProgram(m->prog_column);
	glDeleteProgram(m->prog_row);
	glDeleteProgram(m->prog_shared);
	glDeleteProgram(m->prog_group);
	glDeleteProgram(m->prog_depth_alpha);
	GLuint extra[] = { m->member_ssbo, m->weight_ssbo, m->group_ssbo, m->alpha_vbo,
			   m->alpha_mat_ssbo, m->alpha_tex_ssbo };
	glDeleteBuffers(6, extra);
	glDeleteFramebuffers(6, m->cube_fbo);
	glDeleteFramebuffers(1, &m->ortho_fbo);
	glDeleteFramebuffers(1, &m->accum_fbo);
	glDeleteTextures(1, &m->cube_tex);
	glDeleteTextures(1, &m->ortho_tex);
	glDeleteTextures(1, &m->accum_tex);
	glDeleteTextures(4, m->gbuf_tex);
	GLuint bufs[] = { m->vbo, m->ebo, m->vpl_ssbo, m->row_ssbo };
	glDeleteBuffers(4, bufs);
	glDeleteVertexArrays(1, &m->vao);
	free(m->chunks);
	free(m->draw_count);
	free(m->draw_offset);
	free(m->by_depth);
	free(m->readback);
	free(m);
	o->impl = NULL;
}

static int sm_init(struct lm_oracle *o, char *err, size_t errlen)
{
	const struct lm_scene *s = o->desc.scene;
	struct sm *m = calloc(1, sizeof(*m));
	int rc;
	if (!o->desc.gl) {
		lm_seterr(err, errlen, "shadowmap visibility needs a GL context");
		free(m);
		return -EINVAL;
	}
	if (!m) {
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	o->impl = m;
	m->cube_size = o->desc.cube_size;
	m->texel = 2.0f / m->cube_size;
	float diag = lm_scene_diagonal(s);
	m->near = 1e-5f * diag;
	for (int a = 0; a < 3; a++)
		m->centre[a] = 0.5f * (s->bounds_min[a] + s->bounds_max[a]);
	m->radius = 0.5f * diag * 1.01f + 1e-6f;

	glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE);
	glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
	if ((rc = lmi_sm_upload_mesh(m, s, err, errlen)) != 0)
		goto fail;
	const char *depth[] = { "depth.vert", "depth.frag" };
	const char *column[] = { "fullscreen.vert", "column.frag" };
	const char *row[] = { "row.comp" };
	m->prog_depth = lm_gl_program(o->desc.shader_dir, depth, 2, err, errlen);
	if (m->prog_depth)
		m->prog_column = lm_gl_program(o->desc.shader_dir, column, 2, err, errlen);
	if (m->prog_column)
		m->prog_row = lm_gl_program(o->desc.shader_dir, row, 1, err, errlen);
	const char *shared[] = { "fullscreen.vert", "shared.frag" };
	const char *group[] = { "fullscreen.vert", "group.frag" };
	if (m->prog_row)
		m->prog_shared = lm_gl_program(o->desc.shader_dir, shared, 2, err, errlen);
	if (m->prog_shared)
		m->prog_group = lm_gl_program(o->desc.shader_dir, group, 2, err, errlen);
	const char *depth_alpha[] = { "depth_alpha.vert", "depth_alpha.frag" };
	if (m->prog_group && m->alpha)
		m->prog_depth_alpha = lm_gl_program(o->desc.shader_dir, depth_alpha, 2, err, errlen);
	if (!m->prog_group || (m->alpha && !m->prog_depth_alpha)) {
		rc = -EINVAL;
		goto fail;
	}
	m->cube_tex = depth_texture(GL_TEXTURE_CUBE_MAP);
	for (int f = 0; f < 6; f++)
		glTexImage2D(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f, 0, GL_DEPTH_COMPONENT32F,
			     m->cube_size, m->cube_size, 0, GL_DEPTH_COMPONENT, GL_FLOAT, NULL);
	for (int f = 0; f < 6; f++)
		if ((rc = depth_fbo(m->cube_tex, GL_TEXTURE_CUBE_MAP_POSITIVE_X + f, &m->cube_fbo[f],
				    err, errlen)) != 0)
			goto fail;
	m->ortho_tex = depth_texture(GL_TEXTURE_2D);
	glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT32F, LMI_SM_ORTHO_SIZE, LMI_SM_ORTHO_SIZE, 0,
		     GL_DEPTH_COMPONENT, GL_FLOAT, NULL);
	if ((rc = depth_fbo(m->ortho_tex, GL_TEXTURE_2D, &m->ortho_fbo, err, errlen)) != 0)
		goto fail;
	glGenBuffers(1, &m->vpl_ssbo);
	glGenBuffers(1, &m->row_ssbo);
	glGenBuffers(1, &m->member_ssbo);
	glGenBuffers(1, &m->weight_ssbo);
	glGenBuffers(1, &m->group_ssbo);
	glBindFramebuffer(GL_FRAMEBUFFER, 0);
	GLenum e = glGetError();
	if (e != GL_NO_ERROR) {
		lm_seterr(err, errlen, "shadowmap: GL error 0x%x during set-up", e);
		rc = -EIO;
		goto fail;
	}
	return 0;
fail:
	sm_fini(o);
	return rc;
}

/* The packing shade.glsl's unpack_gather reads; an invalid pixel packs to
 * zeros (a zero normal shades to 0). */
static void pack_gather(const struct lm_gather *g, int valid, float out[16])
{
	if (!valid) {
		memset(out, 0, 16 * sizeof(float));
		return;
	}
	const float *src[4] = { g->pos, g->nrm, g->wo, g->kd };
	float w[4] = { g->alpha, g->ks[0], g->ks[1], g->ks[2] };
	for (int k = 0; k < 4; k++) {
		out[4 * k] = src[k][0];
		out[4 * k + 1] = src[k][1];
		out[4 * k + 2] = src[k][2];
		out[4 * k + 3] = w[k];
	}
}

static int sm_gbuffer_changed(struct lm_oracle *o)
{
	struct sm *m = o->impl;
	size_t n = (size_t)o->width * o->height;
	float *planes = malloc(n * 16 * sizeof(float));
	if (!planes)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		float packed[16];
		pack_gather(&o->points[i], o->valid[i], packed);
		for (int k = 0; k < 4; k++)
			memcpy(&planes[(k * n + i) * 4], &packed[4 * k], 4 * sizeof(float));
	}
	glDeleteTextures(4, m->gbuf_tex);
	glGenTextures(4, m->gbuf_tex);
	for (int k = 0; k < 4; k++) {
		glBindTexture(GL_TEXTURE_2D, m->gbuf_tex[k]);
		glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
		glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
		glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA32F, o->width, o->height, 0, GL_RGBA, GL_FLOAT,
			     &planes[k * n * 4]);
	}
	free(planes);
	if (m->accum_w != o->width || m->accum_h != o->height) {
		glDeleteFramebuffers(1, &m->accum_fbo);
		glDeleteTextures(1, &m->accum_tex);
		glGenTextures(1, &m->accum_tex);
		glBindTexture(GL_TEXTURE_2D, m->accum_tex);
		glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA32F, o->width, o->height);
		glGenFramebuffers(1, &m->accum_fbo);
		glBindFramebuffer(GL_FRAMEBUFFER, m->accum_fbo);
		glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D,
				       m->accum_tex, 0);
		glDrawBuffer(GL_COLOR_ATTACHMENT0);
		if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
			return -EIO;
		free(m->readback);
		m->readback = malloc(n * 4 * sizeof(float));
		if (!m->readback)
			return -ENOMEM;
		m->accum_w = o->width;
		m->accum_h = o->height;
	}
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

static int sm_vpls_changed(struct lm_oracle *o)
{
	struct sm *m = o->impl;
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->vpl_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER,
		     (GLsizeiptr)((o->nvpls ? o->nvpls : 1) * sizeof(struct lm_vpl)), o->vpls,
		     GL_STATIC_DRAW);
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

/* Uniforms and textures that shade.glsl's visibility functions read. */
static void bind_visibility(struct sm *m, GLuint prog)
{
	glActiveTexture(GL_TEXTURE0);
	glBindTexture(GL_TEXTURE_CUBE_MAP, m->cube_tex);
	glActiveTexture(GL_TEXTURE1);
	glBindTexture(GL_TEXTURE_2D, m->ortho_tex);
	glUniform1i(glGetUniformLocation(prog, "cube_map"), 0);
	glUniform1i(glGetUniformLocation(prog, "ortho_map"), 1);
	glUniform1f(glGetUniformLocation(prog, "cube_near"), m->near);
	glUniform1f(glGetUniformLocation(prog, "texel"), m->texel);
	glUniformMatrix4fv(glGetUniformLocation(prog, "ortho_matrix"), 1, GL_FALSE,
			   m->ortho_matrix);
	glUniform1f(glGetUniformLocation(prog, "ortho_texel"), m->ortho_texel);
	glUniform1f(glGetUniformLocation(prog, "ortho_bias"), m->ortho_bias);
}

static int sm_clear(struct lm_oracle *o)
{
	struct sm *m = o->impl;
	if (!m->accum_fbo)
		return -EINVAL;
	glBindFramebuffer(GL_FRAMEBUFFER, m->accum_fbo);
	glClearColor(0, 0, 0, 0);
	glClear(GL_COLOR_BUFFER_BIT);
	return 0;
}

static void bind_gbuffer(struct sm *m, GLuint p)
{
	static const char *const gnames[4] = { "gbuf0", "gbuf1", "gbuf2", "gbuf3" };
	for (int t = 0; t < 4; t++) {
		glActiveTexture(GL_TEXTURE2 + t);
		glBindTexture(GL_TEXTURE_2D, m->gbuf_tex[t]);
		glUniform1i(glGetUniformLocation(p, gnames[t]), 2 + t);
	}
}

/* Blending full-screen pass into the accumulation image with program p. */
static void begin_accum_pass(struct lm_oracle *o, GLuint p)
{
	struct sm *m = o->impl;
	glBindFramebuffer(GL_FRAMEBUFFER, m->accum_fbo);
	glViewport(0, 0, o->width, o->height);
	glDisable(GL_DEPTH_TEST);
	glEnable(GL_BLEND);
	glBlendFunc(GL_ONE, GL_ONE);
	glUseProgram(p);
	bind_visibility(m, p);
	bind_gbuffer(m, p);
	glUniform1f(glGetUniformLocation(p, "dmin"), o->desc.dmin);
	glUniform1i(glGetUniformLocation(p, "width"), o->width);
	glUniform1i(glGetUniformLocation(p, "height"), o->height);
	glBindVertexArray(m->vao);
}

/* VPL v's shadow map: orthographic for a directional light, else a cube
 * map, with the faces behind an oriented light's surface culled when
 * cull_behind (a shared map serves members facing elsewhere: all faces). */
static void render_vpl_map(struct lm_oracle *o, const struct lm_vpl *v, int cull_behind)
{
	int type = (int)v->type;
	if (type == LM_VPL_DIRECTIONAL)
		lmi_sm_render_ortho(o, v->nrm);
	else
		lmi_sm_render_cube(o, v->pos, cull_behind && type == LM_VPL_ORIENTED ? v->nrm : NULL);
}

static int sm_add_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n)
{
	struct sm *m = o->impl;
	for (size_t k = 0; k < n; k++) {
		const float *wk = &w[3 * k];
		if (wk[0] == 0 && wk[1] == 0 && wk[2] == 0)
			continue;
		const struct lm_vpl *v = &o->vpls[idx[k]];
		render_vpl_map(o, v, 1);
		GLuint p = m->prog_column;
		begin_accum_pass(o, p);
		glUniform4fv(glGetUniformLocation(p, "vpl_u"), 6, (const float *)v);
		glUniform3f(glGetUniformLocation(p, "weight"), wk[0], wk[1], wk[2]);
		glDrawArrays(GL_TRIANGLES, 0, 3);
		glDisable(GL_BLEND);
	}
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

static int sm_read_image(struct lm_oracle *o, float *rgb)
{
	struct sm *m = o->impl;
	int w = o->width, h = o->height;
	glBindFramebuffer(GL_READ_FRAMEBUFFER, m->accum_fbo);
	glReadBuffer(GL_COLOR_ATTACHMENT0);
	glPixelStorei(GL_PACK_ALIGNMENT, 4);
	glReadPixels(0, 0, w, h, GL_RGBA, GL_FLOAT, m->readback);
	glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
	for (int y = 0; y < h; y++) {
		const float *src = &m->readback[(size_t)(h - 1 - y) * w * 4];
		float *dst = &rgb[(size_t)y * w * 3];
		for (int x = 0; x < w; x++) {
			dst[3 * x] = src[4 * x];
			dst[3 * x + 1] = src[4 * x + 1];
			dst[3 * x + 2] = src[4 * x + 2];
		}
	}
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

static int sm_rows(struct lm_oracle *o, const uint32_t *pixel, size_t n, float *out)
{
	struct sm *m = o->impl;
	size_t row_floats = o->nvpls * 3;
	size_t batch = ROW_BATCH < n ? ROW_BATCH : n;
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->row_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)(batch * row_floats * sizeof(float)),
		     NULL, GL_DYNAMIC_READ);
	for (size_t b0 = 0; b0 < n; b0 += batch) {
		size_t b1 = b0 + batch < n ? b0 + batch : n;
		for (size_t k = b0; k < b1; k++) {
			uint32_t i = pixel[k];
			if (!o->valid[i])
				continue;
			const struct lm_gather *g = &o->points[i];
			lmi_sm_render_cube(o, g->pos, g->nrm);
			GLuint p = m->prog_row;
			glUseProgram(p);
			bind_visibility(m, p);
			glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, m->vpl_ssbo);
			glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, m->row_ssbo);
			float packed[16];
			pack_gather(g, 1, packed);
			glUniform4fv(glGetUniformLocation(p, "gather_u"), 4, packed);
			glUniform1ui(glGetUniformLocation(p, "out_offset"),
				     (GLuint)((k - b0) * row_floats));
			glUniform1ui(glGetUniformLocation(p, "nvpl"), (GLuint)o->nvpls);
			glUniform1f(glGetUniformLocation(p, "dmin"), o->desc.dmin);
			glDispatchCompute((GLuint)((o->nvpls + 63) / 64), 1, 1);
		}
		glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT | GL_SHADER_STORAGE_BARRIER_BIT);
		glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->row_ssbo);
		glGetBufferSubData(GL_SHADER_STORAGE_BUFFER, 0,
				   (GLsizeiptr)((b1 - b0) * row_floats * sizeof(float)),
				   &out[b0 * row_floats]);
		for (size_t k = b0; k < b1; k++)
			if (!o->valid[pixel[k]])
				memset(&out[k * row_floats], 0, row_floats * sizeof(float));
	}
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

/* Binds the G-buffer textures to units 2..5 of program p. */
/* One shadow map at rep (all faces: the members' surfaces differ from
 * rep's), then one pass shading the members from an SSBO. */
static int sm_add_shared_columns(struct lm_oracle *o, uint32_t rep, const uint32_t *members,
				 const float *w, size_t n)
{
	struct sm *m = o->impl;
	if (!n)
		return 0;
	float *packed = malloc(n * 4 * sizeof(float));
	if (!packed)
		return -ENOMEM;
	for (size_t k = 0; k < n; k++) {
		memcpy(&packed[4 * k], &members[k], sizeof(uint32_t));
		memcpy(&packed[4 * k + 1], &w[3 * k], 3 * sizeof(float));
	}
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->member_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)(n * 4 * sizeof(float)), packed,
		     GL_STREAM_DRAW);
	free(packed);
	const struct lm_vpl *v = &o->vpls[rep];
	render_vpl_map(o, v, 0);
	GLuint p = m->prog_shared;
	begin_accum_pass(o, p);
	glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, m->vpl_ssbo);
	glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, m->member_ssbo);
	glUniform4fv(glGetUniformLocation(p, "rep_u"), 6, (const float *)v);
	glUniform1ui(glGetUniformLocation(p, "member_count"), (GLuint)n);
	glDrawArrays(GL_TRIANGLES, 0, 3);
	glDisable(GL_BLEND);
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

static int sm_groups_changed(struct lm_oracle *o)
{
	struct sm *m = o->impl;
	size_t n = (size_t)o->width * o->height;
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->group_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)((n ? n : 1) * sizeof(uint32_t)),
		     o->group, GL_STATIC_DRAW);
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

/* The weight table of the call goes up once; each column reads its row. */
static int sm_add_group_columns(struct lm_oracle *o, const uint32_t *idx, const float *w, size_t n)
{
	struct sm *m = o->impl;
	size_t ng = o->ngroups;
	if (!n)
		return 0;
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->weight_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)(n * ng * sizeof(float)), w,
		     GL_STREAM_DRAW);
	for (size_t k = 0; k < n; k++) {
		int any = 0;
		for (size_t g = 0; g < ng && !any; g++)
			any = w[k * ng + g] != 0;
		if (!any)
			continue;
		const struct lm_vpl *v = &o->vpls[idx[k]];
		render_vpl_map(o, v, 1);
		GLuint p = m->prog_group;
		begin_accum_pass(o, p);
		glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, m->weight_ssbo);
		glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 4, m->group_ssbo);
		glUniform4fv(glGetUniformLocation(p, "vpl_u"), 6, (const float *)v);
		glUniform1ui(glGetUniformLocation(p, "weight_offset"), (GLuint)(k * ng));
		glDrawArrays(GL_TRIANGLES, 0, 3);
		glDisable(GL_BLEND);
	}
	return glGetError() == GL_NO_ERROR ? 0 : -EIO;
}

const struct lm_oracle_ops lm_oracle_shadowmap_ops = {
	.name = "shadowmap",
	.init = sm_init,
	.fini = sm_fini,
	.gbuffer_changed = sm_gbuffer_changed,
	.vpls_changed = sm_vpls_changed,
	.clear = sm_clear,
	.add_columns = sm_add_columns,
	.read_image = sm_read_image,
	.rows = sm_rows,
	.add_shared_columns = sm_add_shared_columns,
	.groups_changed = sm_groups_changed,
	.add_group_columns = sm_add_group_columns,
};
