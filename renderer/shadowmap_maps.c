/* shadowmap_maps.c -- the shadow-map oracle's scene on the GPU and the
 * depth maps drawn from it (shadowmap_local.h): the mesh uploaded once,
 * its triangles sorted along a Morton curve and cut into chunks of
 * CHUNK_TRIS with bounding boxes (and the alpha test's inputs where the
 * scene has alpha materials); a cube map at a point, each face drawing
 * only the chunks inside its frustum and in front of a surface's plane,
 * front to back; an orthographic map along a direction.  The depth
 * convention and the bias are oracle_shadowmap.c's (its head comment).
 * GL calls: the thread with the oracle's context current.
 */
#include "gl.h"
#include "oracle_local.h"
#include "scene.h"
#include "shadowmap_local.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define CHUNK_TRIS 1024

/* The standard cube-face frames (forward, up), in GL's face order. */
static const float face_fwd[6][3] = { { 1, 0, 0 }, { -1, 0, 0 }, { 0, 1, 0 },
				      { 0, -1, 0 }, { 0, 0, 1 }, { 0, 0, -1 } };
static const float face_up[6][3] = { { 0, -1, 0 }, { 0, -1, 0 }, { 0, 0, 1 },
				     { 0, 0, -1 }, { 0, -1, 0 }, { 0, -1, 0 } };

struct keyed { uint32_t key, tri; };

static int cmp_near(const void *a, const void *b)
{
	const struct near_chunk *x = a, *y = b;
	if (x->depth != y->depth)
		return x->depth < y->depth ? -1 : 1;
	return x->chunk < y->chunk ? -1 : x->chunk > y->chunk;
}

static int cmp_keyed(const void *a, const void *b)
{
	const struct keyed *x = a, *y = b;
	if (x->key != y->key)
		return x->key < y->key ? -1 : 1;
	return x->tri < y->tri ? -1 : x->tri > y->tri;
}

/* The alpha test's inputs (shaders/depth_alpha.frag): per vertex its
 * material's base-colour uv, the material and COLOR_0's alpha (attribute
 * 1 of the bound VAO); per material a record of 16 floats; the alpha
 * bytes of the textures those materials use, one uint per texel.
 * Returns 0 or -ENOMEM. */
static int alpha_upload(struct sm *m, const struct lm_scene *s)
{
	size_t nv = s->nverts, nm = s->nmaterials, ntex = 0;
	float *va = calloc(nv * 4, sizeof(float)), *mat = calloc(nm * 16, sizeof(float));
	uint32_t *toff = calloc(s->ntextures + 1, sizeof(uint32_t));
	uint32_t *tex = NULL;
	int rc = -ENOMEM;
	if (!va || !mat || !toff)
		goto out;
	for (size_t t = 0; t < s->ntextures; t++) {
		toff[t] = (uint32_t)ntex;
		ntex += (size_t)s->textures[t].width * s->textures[t].height;
	}
	if (!(tex = malloc((ntex ? ntex : 1) * sizeof(uint32_t))))
		goto out;
	for (size_t t = 0; t < s->ntextures; t++) {
		const struct lm_texture *x = &s->textures[t];
		for (size_t i = 0; i < (size_t)x->width * x->height; i++)
			tex[toff[t] + i] = x->rgba ? x->rgba[4 * i + 3] : 255u;
	}
	for (size_t i = 0; i < nm; i++) {
		const struct lm_material *mt = &s->materials[i];
		float *r = mat + 16 * i;
		const struct lm_texref *b = &mt->base;
		r[0] = mt->alpha_mode != LM_ALPHA_OPAQUE;
		r[1] = mt->alpha_mode == LM_ALPHA_MASK ? mt->alpha_cutoff : 0.5f;
		r[2] = mt->base_color[3];
		if (b->index >= 0 && (size_t)b->index < s->ntextures && s->textures[b->index].rgba) {
			memcpy(&r[3], &toff[b->index], sizeof(float));
			r[4] = (float)s->textures[b->index].width;
			r[5] = (float)s->textures[b->index].height;
			r[6] = (float)b->wrap_s;
			r[7] = (float)b->wrap_t;
			r[8] = (float)b->mag_nearest;
			memcpy(&r[9], b->xf, 6 * sizeof(float));
			r[15] = 1;
		}
	}
	for (size_t t = 0; t < s->ntris; t++) {
		uint32_t mi = s->tri_material ? s->tri_material[t] : 0;
		const struct lm_texref *b = &s->materials[mi].base;
		const float *uv = b->texcoord == 1 && s->uvs1 ? s->uvs1 : s->uvs;
		for (int k = 0; k < 3; k++) {
			uint32_t v = s->indices[3 * t + k];
			float *o = va + 4 * (size_t)v;
			o[0] = uv ? uv[2 * v] : 0;
			o[1] = uv ? uv[2 * v + 1] : 0;
			o[2] = (float)mi;
			o[3] = s->colors ? s->colors[4 * v + 3] : 1;
		}
	}
	glGenBuffers(1, &m->alpha_vbo);
	glBindBuffer(GL_ARRAY_BUFFER, m->alpha_vbo);
	glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(nv * 4 * sizeof(float)), va, GL_STATIC_DRAW);
	glEnableVertexAttribArray(1);
	glVertexAttribPointer(1, 4, GL_FLOAT, GL_FALSE, 0, NULL);
	glGenBuffers(1, &m->alpha_mat_ssbo);
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->alpha_mat_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)(nm * 16 * sizeof(float)), mat, GL_STATIC_DRAW);
	glGenBuffers(1, &m->alpha_tex_ssbo);
	glBindBuffer(GL_SHADER_STORAGE_BUFFER, m->alpha_tex_ssbo);
	glBufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)((ntex ? ntex : 1) * sizeof(uint32_t)), tex,
		     GL_STATIC_DRAW);
	m->alpha = 1;
	rc = 0;
out:
	free(va);
	free(mat);
	free(toff);
	free(tex);
	return rc;
}

/* The depth pass's program, with the alpha test's buffers bound when the
 * scene has alpha; returns it. */
static GLuint depth_program(struct sm *m)
{
	if (!m->alpha)
		return m->prog_depth;
	glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 6, m->alpha_mat_ssbo);
	glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 7, m->alpha_tex_ssbo);
	return m->prog_depth_alpha;
}

int lmi_sm_upload_mesh(struct sm *m, const struct lm_scene *s, char *err, size_t errlen)
{
	struct keyed *k = malloc(s->ntris * sizeof(*k));
	uint32_t *idx = malloc(s->ntris * 3 * sizeof(*idx));
	int rc = -ENOMEM;
	if (!k || !idx) {
		lm_seterr(err, errlen, "shadowmap: out of memory for %zu triangles", s->ntris);
		goto out;
	}
	float ext[3];
	for (int a = 0; a < 3; a++) {
		ext[a] = s->bounds_max[a] - s->bounds_min[a];
		if (ext[a] <= 0)
			ext[a] = 1;
	}
	for (size_t t = 0; t < s->ntris; t++) {
		float c[3] = { 0, 0, 0 };
		for (int a = 0; a < 3; a++) {
			for (int v = 0; v < 3; v++)
				c[a] += s->positions[3 * s->indices[3 * t + v] + a];
			c[a] /= 3;
		}
		k[t] = (struct keyed){ lm_morton3(c, s->bounds_min, ext), (uint32_t)t };
	}
	qsort(k, s->ntris, sizeof(*k), cmp_keyed);
	m->nchunks = (s->ntris + CHUNK_TRIS - 1) / CHUNK_TRIS;
	m->chunks = calloc(m->nchunks, sizeof(*m->chunks));
	m->draw_count = calloc(m->nchunks, sizeof(*m->draw_count));
	m->draw_offset = calloc(m->nchunks, sizeof(*m->draw_offset));
	m->by_depth = calloc(m->nchunks, sizeof(*m->by_depth));
	if (!m->chunks || !m->draw_count || !m->draw_offset || !m->by_depth) {
		lm_seterr(err, errlen, "shadowmap: out of memory for chunks");
		goto out;
	}
	for (size_t c = 0; c < m->nchunks; c++) {
		struct chunk *ch = &m->chunks[c];
		size_t t0 = c * CHUNK_TRIS, t1 = t0 + CHUNK_TRIS < s->ntris ? t0 + CHUNK_TRIS : s->ntris;
		for (int a = 0; a < 3; a++) {
			ch->lo[a] = INFINITY;
			ch->hi[a] = -INFINITY;
		}
		for (size_t t = t0; t < t1; t++)
			for (int v = 0; v < 3; v++) {
				uint32_t vi = s->indices[3 * k[t].tri + v];
				idx[3 * t + v] = vi;
				for (int a = 0; a < 3; a++) {
					float p = s->positions[3 * vi + a];
					ch->lo[a] = fminf(ch->lo[a], p);
					ch->hi[a] = fmaxf(ch->hi[a], p);
				}
			}
		ch->first = 3 * t0;
		ch->count = (GLsizei)(3 * (t1 - t0));
	}
	glGenVertexArrays(1, &m->vao);
	glBindVertexArray(m->vao);
	glGenBuffers(1, &m->vbo);
	glBindBuffer(GL_ARRAY_BUFFER, m->vbo);
	glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(s->nverts * 3 * sizeof(float)), s->positions,
		     GL_STATIC_DRAW);
	glEnableVertexAttribArray(0);
	glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, NULL);
	glGenBuffers(1, &m->ebo);
	glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, m->ebo);
	glBufferData(GL_ELEMENT_ARRAY_BUFFER, (GLsizeiptr)(s->ntris * 3 * sizeof(uint32_t)), idx,
		     GL_STATIC_DRAW);
	if (lm_scene_has_alpha(s) && alpha_upload(m, s) != 0) {
		glBindVertexArray(0);
		lm_seterr(err, errlen, "shadowmap: out of memory for the alpha test");
		goto out;
	}
	glBindVertexArray(0);
	rc = 0;
out:
	free(k);
	free(idx);
	return rc;
}

/* max over the box of dot(corner - c, n) */
static float box_max_dot(const struct chunk *ch, const float c[3], const float n[3])
{
	float s = 0;
	for (int a = 0; a < 3; a++)
		s += (n[a] >= 0 ? ch->hi[a] - c[a] : ch->lo[a] - c[a]) * n[a];
	return s;
}

/* One face of a cube map at c (frame fw, sx, u): the chunks inside its
 * frustum (and in front of plane_n, where given, with culling on), front
 * to back. */
static void draw_face(struct lm_oracle *o, const float c[3], const float *plane_n,
		      const float fw[3], const float sx[3], const float u[3])
{
	struct sm *m = o->impl;
	int cull = o->desc.face_culling >= 0;
	float planes[4][3];
	for (int a = 0; a < 3; a++) {
		planes[0][a] = fw[a] - sx[a];
		planes[1][a] = fw[a] + sx[a];
		planes[2][a] = fw[a] - u[a];
		planes[3][a] = fw[a] + u[a];
	}
	GLsizei nd = 0;
	for (size_t ci = 0; ci < m->nchunks; ci++) {
		const struct chunk *ch = &m->chunks[ci];
		if (cull) {
			int out = 0;
			for (int p = 0; p < 4 && !out; p++)
				out = box_max_dot(ch, c, planes[p]) < 0;
			if (!out && plane_n)
				out = box_max_dot(ch, c, plane_n) < 0;
			if (out)
				continue;
		}
		float mid[3];
		for (int a = 0; a < 3; a++)
			mid[a] = 0.5f * (ch->lo[a] + ch->hi[a]) - c[a];
		m->by_depth[nd++] = (struct near_chunk){ lm_dot(mid, fw), (uint32_t)ci };
	}
	/* Front to back, so early depth tests reject hidden fragments. */
	qsort(m->by_depth, (size_t)nd, sizeof(*m->by_depth), cmp_near);
	for (GLsizei k = 0; k < nd; k++) {
		const struct chunk *ch = &m->chunks[m->by_depth[k].chunk];
		m->draw_count[k] = ch->count;
		m->draw_offset[k] = (const void *)(ch->first * sizeof(uint32_t));
	}
	o->stats.chunks_drawn += (size_t)nd;
	o->stats.chunks_total += m->nchunks;
	if (nd)
		glMultiDrawElements(GL_TRIANGLES, m->draw_count, GL_UNSIGNED_INT,
				    m->draw_offset, nd);
}

/* Renders the cube map centred at c; plane_n (may be NULL) is the normal
 * of the surface whose front half-space alone matters. */
void lmi_sm_render_cube(struct lm_oracle *o, const float c[3], const float *plane_n)
{
	struct sm *m = o->impl;
	int cull = o->desc.face_culling >= 0;
	GLuint prog = depth_program(m);
	glUseProgram(prog);
	glBindVertexArray(m->vao);
	glViewport(0, 0, m->cube_size, m->cube_size);
	glEnable(GL_DEPTH_TEST);
	glDepthFunc(GL_GREATER);
	glDepthMask(GL_TRUE);
	glDisable(GL_BLEND);
	glClearDepth(0.0);
	GLint loc = glGetUniformLocation(prog, "mvp");
	for (int f = 0; f < 6; f++) {
		glBindFramebuffer(GL_FRAMEBUFFER, m->cube_fbo[f]);
		glClear(GL_DEPTH_BUFFER_BIT);
		const float *fw = face_fwd[f], *up = face_up[f];
		float sx[3];
		lm_cross(fw, up, sx);
		lm_normalize(sx);
		float u[3];
		lm_cross(sx, fw, u);
		if (plane_n && cull) {
			/* Skip a face whose whole frustum lies behind the plane. */
			int any = 0;
			for (int k = 0; k < 4 && !any; k++) {
				float d[3];
				float ss = (k & 1) ? 1 : -1, us = (k & 2) ? 1 : -1;
				for (int a = 0; a < 3; a++)
					d[a] = fw[a] + ss * sx[a] + us * u[a];
				any = lm_dot(d, plane_n) > 0;
			}
			if (!any)
				continue;
		}
		float mvp[16] = { 0 };
		for (int a = 0; a < 3; a++) {
			mvp[4 * a + 0] = sx[a];
			mvp[4 * a + 1] = u[a];
			mvp[4 * a + 2] = 0;
			mvp[4 * a + 3] = fw[a];
		}
		mvp[12] = -lm_dot(sx, c);
		mvp[13] = -lm_dot(u, c);
		mvp[14] = m->near;
		mvp[15] = -lm_dot(fw, c);
		glUniformMatrix4fv(loc, 1, GL_FALSE, mvp);
		draw_face(o, c, plane_n, fw, sx, u);
	}
	o->stats.shadow_maps++;
}

/* Orthographic map along w (unit, towards the light) over the scene's
 * bounding sphere. */
void lmi_sm_render_ortho(struct lm_oracle *o, const float w[3])
{
	struct sm *m = o->impl;
	float sx[3], u[3], helper[3] = { 0, 1, 0 };
	if (fabsf(w[1]) > 0.9f) {
		helper[0] = 1;
		helper[1] = 0;
	}
	lm_cross(helper, w, sx);
	lm_normalize(sx);
	lm_cross(w, sx, u);
	float R = m->radius, depth = 2.1f * R;
	float eye[3];
	for (int a = 0; a < 3; a++)
		eye[a] = m->centre[a] + w[a] * 1.05f * R;
	/* Clip space: x = (p-C).s/R, y = (p-C).u/R, z = (eye-p).w/depth. */
	float mvp[16] = { 0 };
	for (int a = 0; a < 3; a++) {
		mvp[4 * a + 0] = sx[a] / R;
		mvp[4 * a + 1] = u[a] / R;
		mvp[4 * a + 2] = -w[a] / depth;
	}
	mvp[12] = -lm_dot(sx, m->centre) / R;
	mvp[13] = -lm_dot(u, m->centre) / R;
	mvp[14] = lm_dot(eye, w) / depth;
	mvp[15] = 1;
	/* Texture space: xy * 0.5 + 0.5. */
	for (int col = 0; col < 4; col++) {
		m->ortho_matrix[4 * col + 0] = 0.5f * mvp[4 * col + 0] + (col == 3 ? 0.5f : 0);
		m->ortho_matrix[4 * col + 1] = 0.5f * mvp[4 * col + 1] + (col == 3 ? 0.5f : 0);
		m->ortho_matrix[4 * col + 2] = mvp[4 * col + 2];
		m->ortho_matrix[4 * col + 3] = mvp[4 * col + 3];
	}
	m->ortho_texel = 2 * R / LMI_SM_ORTHO_SIZE;
	m->ortho_bias = 1.5f * m->ortho_texel / depth;
	GLuint prog = depth_program(m);
	glUseProgram(prog);
	glBindVertexArray(m->vao);
	glBindFramebuffer(GL_FRAMEBUFFER, m->ortho_fbo);
	glViewport(0, 0, LMI_SM_ORTHO_SIZE, LMI_SM_ORTHO_SIZE);
	glEnable(GL_DEPTH_TEST);
	glDepthFunc(GL_LESS);
	glDepthMask(GL_TRUE);
	glDisable(GL_BLEND);
	glClearDepth(1.0);
	glClear(GL_DEPTH_BUFFER_BIT);
	glUniformMatrix4fv(glGetUniformLocation(prog, "mvp"), 1, GL_FALSE, mvp);
	glDrawElements(GL_TRIANGLES, (GLsizei)(o->desc.scene->ntris * 3), GL_UNSIGNED_INT, NULL);
	o->stats.shadow_maps++;
}
