/* fixtures.c -- see fixtures.h.  Arrays are grown with realloc one
 * primitive at a time: the scenes are tiny. */
#include "fixtures.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FIX_PI 3.14159265358979323846f

static int grow(void **p, size_t n, size_t size)
{
	void *q = realloc(*p, n * size);
	if (!q)
		return -1;
	*p = q;
	return 0;
}

struct lm_scene *lm_fix_scene_new(const char *name)
{
	struct lm_scene *s = calloc(1, sizeof(*s));
	if (s)
		snprintf(s->name, sizeof(s->name), "%s", name ? name : "fixture");
	return s;
}

int lm_fix_material(struct lm_scene *s, const float base[3], float metallic, float roughness,
		    const float emissive[3])
{
	if (grow((void **)&s->materials, s->nmaterials + 1, sizeof(*s->materials)))
		return -1;
	struct lm_material *m = &s->materials[s->nmaterials];
	memset(m, 0, sizeof(*m));
	memcpy(m->base_color, base, 3 * sizeof(float));
	m->base_color[3] = 1.0f;
	m->base_texture = -1;
	m->metallic = metallic;
	m->roughness = roughness;
	/* analytic fixtures: a rough dielectric is pure Lambert, rho / pi */
	m->lambert = metallic == 0.0f && roughness >= 0.99f;
	if (emissive)
		memcpy(m->emissive, emissive, sizeof(m->emissive));
	return (int)s->nmaterials++;
}

int lm_fix_quad(struct lm_scene *s, const float c[3], const float u[3], const float v[3],
		int material)
{
	static const float su[4] = { -1, 1, 1, -1 }, sv[4] = { -1, -1, 1, 1 };
	size_t nv = s->nverts + 4, nt = s->ntris + 2;
	if (grow((void **)&s->positions, nv * 3, sizeof(float)) ||
	    grow((void **)&s->normals, nv * 3, sizeof(float)) ||
	    grow((void **)&s->uvs, nv * 2, sizeof(float)) ||
	    grow((void **)&s->indices, nt * 3, sizeof(uint32_t)) ||
	    grow((void **)&s->tri_material, nt, sizeof(uint32_t)))
		return -1;
	float n[3];
	lm_cross(u, v, n);
	lm_normalize(n);
	for (int i = 0; i < 4; i++) {
		size_t k = s->nverts + i;
		for (int a = 0; a < 3; a++) {
			s->positions[3 * k + a] = c[a] + su[i] * u[a] + sv[i] * v[a];
			s->normals[3 * k + a] = n[a];
		}
		s->uvs[2 * k] = 0.5f * (su[i] + 1.0f);
		s->uvs[2 * k + 1] = 0.5f * (sv[i] + 1.0f);
	}
	uint32_t b = (uint32_t)s->nverts;
	uint32_t ix[6] = { b, b + 1, b + 2, b, b + 2, b + 3 };
	memcpy(s->indices + 3 * s->ntris, ix, sizeof(ix));
	s->tri_material[s->ntris] = s->tri_material[s->ntris + 1] = (uint32_t)material;
	s->nverts = nv;
	s->ntris = nt;
	return 0;
}

int lm_fix_light(struct lm_scene *s, const struct lm_light *l)
{
	if (grow((void **)&s->lights, s->nlights + 1, sizeof(*s->lights)))
		return -1;
	s->lights[s->nlights++] = *l;
	return 0;
}

int lm_fix_point_light(struct lm_scene *s, const float pos[3], float intensity)
{
	struct lm_light l = { .type = LM_LIGHT_POINT,
			      .position = { pos[0], pos[1], pos[2] },
			      .direction = { 0, -1, 0 },
			      .color = { intensity, intensity, intensity } };
	return lm_fix_light(s, &l);
}

void lm_fix_camera(struct lm_scene *s, const float eye[3], const float forward[3],
		   const float up[3], float yfov)
{
	memcpy(s->camera.eye, eye, sizeof(s->camera.eye));
	memcpy(s->camera.forward, forward, sizeof(s->camera.forward));
	memcpy(s->camera.up, up, sizeof(s->camera.up));
	s->camera.yfov = yfov;
	s->has_camera = 1;
}

struct lm_scene *lm_fix_finish(struct lm_scene *s, char *err, size_t errlen)
{
	if (!s) {
		lm_seterr(err, errlen, "fixture: out of memory");
		return NULL;
	}
	if (lm_scene_finish(s, err, errlen) != 0) {
		lm_scene_free(s);
		return NULL;
	}
	return s;
}

/* The plane, the camera above it, a white Lambert material. */
static struct lm_scene *plane_scene(const char *name, float half, float rho, float h)
{
	struct lm_scene *s = lm_fix_scene_new(name);
	if (!s)
		return NULL;
	float grey[3] = { rho, rho, rho };
	float c[3] = { 0, 0, 0 }, u[3] = { 0, 0, half }, v[3] = { half, 0, 0 };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
	if (m < 0 || lm_fix_quad(s, c, u, v, m)) {
		lm_scene_free(s);
		return NULL;
	}
	float eye[3] = { 0, LM_FIX_CAM_FRAC * h, 0 }, fwd[3] = { 0, -1, 0 }, up[3] = { 0, 0, -1 };
	lm_fix_camera(s, eye, fwd, up, 0.5f * FIX_PI);
	return s;
}

struct lm_scene *lm_fix_plane_point(float half, float rho, float h, float intensity,
				    int occluder, char *err, size_t errlen)
{
	struct lm_scene *s = plane_scene(occluder ? "plane-point-occluded" : "plane-point",
					 half, rho, h);
	float pos[3] = { 0, h, 0 };
	if (s && lm_fix_point_light(s, pos, intensity)) {
		lm_scene_free(s);
		s = NULL;
	}
	if (s && occluder) {
		float black[3] = { 0, 0, 0 }, a = LM_FIX_OCCLUDER_FRAC * h;
		float c[3] = { 0, 0.5f * h, 0 }, u[3] = { a, 0, 0 }, v[3] = { 0, 0, a };
		int m = lm_fix_material(s, black, 0.0f, 1.0f, NULL);
		if (m < 0 || lm_fix_quad(s, c, u, v, m)) {
			lm_scene_free(s);
			s = NULL;
		}
	}
	return lm_fix_finish(s, err, errlen);
}

struct lm_scene *lm_fix_plane_area(float half, float rho, float h, float a, float L,
				   char *err, size_t errlen)
{
	struct lm_scene *s = plane_scene("plane-area", half, rho, h);
	if (s) {
		float black[3] = { 0, 0, 0 }, em[3] = { L, L, L };
		float c[3] = { 0, h, 0 }, u[3] = { a, 0, 0 }, v[3] = { 0, 0, a }; /* u x v = -Y */
		int m = lm_fix_material(s, black, 0.0f, 1.0f, em);
		if (m < 0 || lm_fix_quad(s, c, u, v, m)) {
			lm_scene_free(s);
			s = NULL;
		}
	}
	return lm_fix_finish(s, err, errlen);
}

struct lm_scene *lm_fix_box(float rho, float intensity, float L, char *err, size_t errlen)
{
	/* centre, u, v with u x v pointing into the box */
	static const float walls[6][3][3] = {
		{ { 0, -1, 0 }, { 0, 0, 1 }, { 1, 0, 0 } },  /* floor, +Y */
		{ { 0, 1, 0 }, { 1, 0, 0 }, { 0, 0, 1 } },   /* ceiling, -Y */
		{ { -1, 0, 0 }, { 0, 1, 0 }, { 0, 0, 1 } },  /* +X */
		{ { 1, 0, 0 }, { 0, 0, 1 }, { 0, 1, 0 } },   /* -X */
		{ { 0, 0, -1 }, { 1, 0, 0 }, { 0, 1, 0 } },  /* +Z */
		{ { 0, 0, 1 }, { 0, 1, 0 }, { 1, 0, 0 } },   /* -Z */
	};
	struct lm_scene *s = lm_fix_scene_new("box");
	if (!s)
		return lm_fix_finish(NULL, err, errlen);
	float grey[3] = { rho, rho, rho };
	int m = lm_fix_material(s, grey, 0.0f, 1.0f, NULL);
	int fail = m < 0;
	for (int i = 0; i < 6 && !fail; i++)
		fail = lm_fix_quad(s, walls[i][0], walls[i][1], walls[i][2], m) != 0;
	if (!fail && L > 0.0f) {
		float black[3] = { 0, 0, 0 }, em[3] = { L, L, L };
		float c[3] = { 0, 0.99f, 0 }, u[3] = { 0.25f, 0, 0 }, v[3] = { 0, 0, 0.25f };
		int me = lm_fix_material(s, black, 0.0f, 1.0f, em);
		fail = me < 0 || lm_fix_quad(s, c, u, v, me) != 0;
	}
	if (!fail && intensity > 0.0f) {
		float o[3] = { 0, 0, 0 };
		fail = lm_fix_point_light(s, o, intensity) != 0;
	}
	if (fail) {
		lm_scene_free(s);
		return lm_fix_finish(NULL, err, errlen);
	}
	float eye[3] = { 0, 0, 0.9f }, fwd[3] = { 0, 0, -1 }, up[3] = { 0, 1, 0 };
	lm_fix_camera(s, eye, fwd, up, FIX_PI / 3.0f);
	return lm_fix_finish(s, err, errlen);
}

void lm_fix_pixel_point(float h, int width, int height, int x, int y, float out[3])
{
	float c = LM_FIX_CAM_FRAC * h;
	out[0] = c * (2.0f * (x + 0.5f) / width - 1.0f) * (float)width / (float)height;
	out[1] = 0.0f;
	out[2] = -c * (1.0f - 2.0f * (y + 0.5f) / height);
}

void lm_fix_gather(struct lm_gather *g, const float pos[3], const float nrm[3],
		   const float wo[3], float rho)
{
	memset(g, 0, sizeof(*g));
	memcpy(g->pos, pos, sizeof(g->pos));
	memcpy(g->nrm, nrm, sizeof(g->nrm));
	memcpy(g->wo, wo ? wo : nrm, sizeof(g->wo));
	lm_normalize(g->nrm);
	lm_normalize(g->wo);
	g->kd[0] = g->kd[1] = g->kd[2] = rho;
	g->alpha = lm_roughness_alpha(1.0f);
}

struct lm_gbuffer *lm_fix_gbuffer(const struct lm_gather *points, size_t n)
{
	struct lm_gbuffer *g = calloc(1, sizeof(*g));
	if (!g)
		return NULL;
	g->width = (int)n;
	g->height = g->grid_height = 1;
	g->count = g->samples = n;
	g->points = malloc(n * sizeof(*points));
	g->valid = malloc(n);
	g->emission = calloc(n * 3, sizeof(float));
	g->pixel = malloc(n * sizeof(*g->pixel));
	g->weight = malloc(n * sizeof(*g->weight));
	g->extra = malloc((n + 1) * sizeof(*g->extra));
	if (!g->points || !g->valid || !g->emission || !g->pixel || !g->weight || !g->extra) {
		lm_gbuffer_free(g);
		return NULL;
	}
	memcpy(g->points, points, n * sizeof(*points));
	memset(g->valid, 1, n);
	for (size_t i = 0; i < n; i++) { /* one point per pixel (gbuffer.h's layout) */
		g->pixel[i] = (uint32_t)i;
		g->weight[i] = 1.0f;
		g->extra[i] = (uint32_t)n;
	}
	g->extra[n] = (uint32_t)n;
	return g;
}
