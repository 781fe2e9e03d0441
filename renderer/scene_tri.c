/* scene_tri.c -- the per-triangle queries of scene.h: materials and
 * textures at a barycentric point, alpha cut, normal maps, normals and
 * triangle geometry.  A finished scene is immutable, so every query may
 * be called from any number of threads.
 *
 * Rules fixed here:
 *  - base colour: material factor times the base texture (sampled as
 *    struct lm_texref says, sRGB decoded) times COLOR_0;
 *  - texture level of detail: a sample covering a world width `foot` on
 *    a triangle covers foot * sqrt(texels / area) texels, texels the
 *    triangle's area in texel units of the base level (its uv area times
 *    width * height): lod = log2 of that (the triangle's mean density, no
 *    anisotropy);
 *  - normal maps: tangent space from the interpolated tangent made
 *    orthogonal to the shading normal, the bitangent's sign from the
 *    first corner's tangent w.
 */
#include "scene.h"
#include "texture.h"
#include "util.h"

#include <math.h>
#include <string.h>

static const float *tri_uvs(const struct lm_scene *s, int set)
{
	return set == 1 && s->uvs1 ? s->uvs1 : s->uvs;
}

static const struct lm_material *tri_mat(const struct lm_scene *s, uint32_t tri)
{
	return &s->materials[s->tri_material ? s->tri_material[tri] : 0];
}

/* Samples texture reference r at the barycentric point: its uv set
 * interpolated, the level from the footprint (see the rules above).
 * Returns 0 (out untouched) when r has no texture. */
static int tri_sample(const struct lm_scene *s, const struct lm_texref *r, uint32_t tri, float b1,
		      float b2, float foot, int srgb, float out[4])
{
	if (r->index < 0 || (size_t)r->index >= s->ntextures)
		return 0;
	const struct lm_texture *t = &s->textures[r->index];
	const float *uv = tri_uvs(s, r->texcoord);
	if (!t->rgba || t->width <= 0 || t->height <= 0 || !uv)
		return 0;
	const uint32_t *v = s->indices + 3 * (size_t)tri;
	float b0 = 1 - b1 - b2, u[2];
	for (int k = 0; k < 2; k++)
		u[k] = b0 * uv[2 * v[0] + k] + b1 * uv[2 * v[1] + k] + b2 * uv[2 * v[2] + k];
	float lod = 0.0f;
	if (foot > 0.0f) {
		float du1 = uv[2 * v[1]] - uv[2 * v[0]], dv1 = uv[2 * v[1] + 1] - uv[2 * v[0] + 1];
		float du2 = uv[2 * v[2]] - uv[2 * v[0]], dv2 = uv[2 * v[2] + 1] - uv[2 * v[0] + 1];
		/* the transform's scale too: |det| of its 2x2 part */
		float xdet = fabsf(r->xf[0] * r->xf[4] - r->xf[1] * r->xf[3]);
		float tex_area = 0.5f * fabsf(du1 * dv2 - du2 * dv1) * xdet * t->width * t->height;
		float n[3];
		float area = lm_scene_tri_geometry(s, tri, n);
		if (area > 0.0f && tex_area > 0.0f)
			lod = log2f(foot * sqrtf(tex_area / area));
	}
	lm_texture_sample(t, r, u[0], u[1], lod, srgb, out);
	return 1;
}

void lm_scene_base_color_lod(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			     float foot, float out[4])
{
	const struct lm_material *m = tri_mat(s, tri);
	float t[4];
	for (int c = 0; c < 4; c++)
		out[c] = m->base_color[c];
	if (tri_sample(s, &m->base, tri, b1, b2, foot, 1, t))
		for (int c = 0; c < 4; c++)
			out[c] *= t[c];
	if (s->colors) {
		const uint32_t *v = s->indices + 3 * (size_t)tri;
		float b0 = 1 - b1 - b2;
		for (int c = 0; c < 4; c++)
			out[c] *= b0 * s->colors[4 * v[0] + c] + b1 * s->colors[4 * v[1] + c] +
				  b2 * s->colors[4 * v[2] + c];
	}
}

void lm_scene_base_color(const struct lm_scene *s, uint32_t tri, float b1, float b2, float out[3])
{
	float c[4];
	lm_scene_base_color_lod(s, tri, b1, b2, 0.0f, c);
	memcpy(out, c, 3 * sizeof(float));
}

void lm_scene_metal_rough(const struct lm_scene *s, uint32_t tri, float b1, float b2, float foot,
			  float *metal, float *rough)
{
	const struct lm_material *m = tri_mat(s, tri);
	float t[4];
	*metal = m->metallic;
	*rough = m->roughness;
	if (tri_sample(s, &m->mr, tri, b1, b2, foot, 0, t)) {
		*metal *= t[2];
		*rough *= t[1];
	}
}

void lm_scene_emission(const struct lm_scene *s, uint32_t tri, float b1, float b2, float foot,
		       float out[3])
{
	const struct lm_material *m = tri_mat(s, tri);
	float t[4];
	memcpy(out, m->emissive, 3 * sizeof(float));
	if ((out[0] > 0 || out[1] > 0 || out[2] > 0) &&
	    tri_sample(s, &m->emission, tri, b1, b2, foot, 1, t))
		for (int c = 0; c < 3; c++)
			out[c] *= t[c];
}

int lm_scene_cut(const struct lm_scene *s, uint32_t tri, float b1, float b2)
{
	const struct lm_material *m = tri_mat(s, tri);
	if (m->alpha_mode == LM_ALPHA_OPAQUE)
		return 0;
	float c[4];
	lm_scene_base_color_lod(s, tri, b1, b2, 0.0f, c);
	float cut = m->alpha_mode == LM_ALPHA_MASK ? m->alpha_cutoff : 0.5f;
	return c[3] < cut;
}

int lm_scene_has_alpha(const struct lm_scene *s)
{
	for (size_t i = 0; i < s->nmaterials; i++)
		if (s->materials[i].alpha_mode != LM_ALPHA_OPAQUE)
			return 1;
	return 0;
}

void lm_scene_normal_map(const struct lm_scene *s, uint32_t tri, float b1, float b2, float ns[3])
{
	const struct lm_material *m = tri_mat(s, tri);
	float t[4];
	if (!s->tangents || !tri_sample(s, &m->normal, tri, b1, b2, 0.0f, 0, t))
		return;
	const uint32_t *v = s->indices + 3 * (size_t)tri;
	float b0 = 1 - b1 - b2, tg[3], w;
	for (int k = 0; k < 3; k++)
		tg[k] = b0 * s->tangents[4 * v[0] + k] + b1 * s->tangents[4 * v[1] + k] +
			b2 * s->tangents[4 * v[2] + k];
	w = s->tangents[4 * v[0] + 3] < 0.0f ? -1.0f : 1.0f;
	float d = lm_dot(tg, ns);
	for (int k = 0; k < 3; k++)
		tg[k] -= d * ns[k];
	if (!(lm_dot(tg, tg) > 1e-20f))
		return;
	lm_normalize(tg);
	float bt[3];
	lm_cross(ns, tg, bt);
	float x = (2.0f * t[0] - 1.0f) * m->normal.scale, y = (2.0f * t[1] - 1.0f) * m->normal.scale;
	float z = 2.0f * t[2] - 1.0f;
	float out[3];
	for (int k = 0; k < 3; k++)
		out[k] = x * tg[k] + y * w * bt[k] + z * ns[k];
	float l2 = lm_dot(out, out);
	if (!(l2 > 1e-20f) || !isfinite(l2))
		return;
	for (int k = 0; k < 3; k++)
		ns[k] = out[k] / sqrtf(l2);
}

void lm_scene_normal(const struct lm_scene *s, uint32_t tri, float b1, float b2, float out[3])
{
	const uint32_t *v = s->indices + 3 * (size_t)tri;
	float b0 = 1 - b1 - b2;
	if (!s->normals) {
		lm_scene_tri_geometry(s, tri, out);
		return;
	}
	for (int c = 0; c < 3; c++)
		out[c] = b0 * s->normals[3 * v[0] + c] + b1 * s->normals[3 * v[1] + c] +
			 b2 * s->normals[3 * v[2] + c];
	float l2 = lm_dot(out, out);
	if (l2 > 0 && isfinite(l2)) {
		float inv = 1 / sqrtf(l2);
		for (int c = 0; c < 3; c++)
			out[c] *= inv;
	} else {
		lm_scene_tri_geometry(s, tri, out);
	}
}

float lm_scene_tri_geometry(const struct lm_scene *s, uint32_t tri, float n[3])
{
	const uint32_t *v = s->indices + 3 * (size_t)tri;
	const float *p0 = s->positions + 3 * v[0], *p1 = s->positions + 3 * v[1],
		    *p2 = s->positions + 3 * v[2];
	float e1[3] = { p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2] };
	float e2[3] = { p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2] };
	lm_cross(e1, e2, n);
	float len = sqrtf(lm_dot(n, n));
	if (len > 0) {
		for (int c = 0; c < 3; c++)
			n[c] /= len;
	} else {
		n[0] = n[1] = 0;
		n[2] = 1;
	}
	return 0.5f * len;
}
