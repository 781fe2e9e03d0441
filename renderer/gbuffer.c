/* gbuffer.c -- gather points from camera rays; see gbuffer.h.
 *
 * DESIGN: one closest-hit ray per pixel centre through the shared lm_bvh,
 * rows split over lm_parallel_for threads (each row writes only its own
 * slice, so no locking).  The returned buffers belong to the caller
 * (lm_gbuffer_free).
 */
#include "gbuffer.h"
#include "bvh.h"
#include "scene.h"
#include "util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define GB_MAX_SIDE 16384
#define GB_MAX_PIXELS (64u * 1024u * 1024u)

float lm_surface_epsilon(const struct lm_scene *s)
{
	float d = lm_scene_diagonal(s);
	return d > 0.0f && isfinite(d) ? 1e-4f * d : 1e-4f;
}

/* The material of a triangle (scenes without tri_material use material 0). */
static const struct lm_material *tri_mat(const struct lm_scene *s, uint32_t tri)
{
	return &s->materials[s->tri_material ? s->tri_material[tri] : 0];
}

int lm_surface_frame(const struct lm_scene *s, const struct lm_hit *h, const float towards[3],
		     float pos[3], float ng[3], float ns[3])
{
	const uint32_t *ix = s->indices + 3 * (size_t)h->tri;
	float b0 = 1.0f - h->b1 - h->b2;
	for (int k = 0; k < 3; k++)
		pos[k] = b0 * s->positions[3 * ix[0] + k] + h->b1 * s->positions[3 * ix[1] + k] +
			 h->b2 * s->positions[3 * ix[2] + k];
	lm_scene_tri_geometry(s, h->tri, ng);
	int front = lm_dot(ng, towards) > 0.0f;
	if (!front)
		for (int k = 0; k < 3; k++)
			ng[k] = -ng[k];
	lm_scene_normal(s, h->tri, h->b1, h->b2, ns);
	if (lm_dot(ns, ng) < 0.0f)
		for (int k = 0; k < 3; k++)
			ns[k] = -ns[k];
	if (!(lm_dot(ns, towards) > 0.0f))
		memcpy(ns, ng, 3 * sizeof(float));
	return front;
}

void lm_surface_material(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			 float kd[3], float ks[3], float *exponent)
{
	const struct lm_material *m = tri_mat(s, tri);
	float base[3];
	lm_scene_base_color(s, tri, b1, b2, base);
	float metal = m->metallic < 0.0f ? 0.0f : m->metallic > 1.0f ? 1.0f : m->metallic;
	int lambert = m->roughness >= LM_LAMBERT_ROUGHNESS;
	for (int c = 0; c < 3; c++) {
		kd[c] = (1.0f - metal) * base[c];
		ks[c] = lambert ? 0.0f : 0.04f * (1.0f - metal) + base[c] * metal;
	}
	*exponent = lm_roughness_exponent(m->roughness);
}

struct gb_job {
	const struct lm_scene *s;
	const struct lm_bvh *b;
	const struct lm_camera *cam;
	const struct lm_sky *sky;
	struct lm_gbuffer *g;
	float fwd[3], up[3], right[3], tx, ty, eps;
};

static void gb_pixel(const struct gb_job *j, int x, int y)
{
	struct lm_gbuffer *g = j->g;
	size_t i = (size_t)y * g->width + x;
	const struct lm_camera *c = j->cam;
	float sx = (2.0f * (x + 0.5f) / g->width - 1.0f) * j->tx;
	float sy = (1.0f - 2.0f * (y + 0.5f) / g->height) * j->ty;
	float dir[3];
	for (int k = 0; k < 3; k++)
		dir[k] = j->fwd[k] + sx * j->right[k] + sy * j->up[k];
	lm_normalize(dir);

	struct lm_gather *p = &g->points[i];
	float *em = &g->emission[3 * i];
	struct lm_hit h;
	memset(p, 0, sizeof(*p));
	em[0] = em[1] = em[2] = 0.0f;
	g->valid[i] = 0;
	if (!lm_bvh_intersect(j->b, c->eye, dir, 0.0f, INFINITY, &h)) {
		if (j->sky->has_sky)
			memcpy(em, j->sky->sky_radiance, 3 * sizeof(float));
		return;
	}
	const struct lm_scene *s = j->s;
	float wo[3] = { -dir[0], -dir[1], -dir[2] };
	float ng[3], ns[3], pos[3];
	int front = lm_surface_frame(s, &h, wo, pos, ng, ns);
	for (int k = 0; k < 3; k++) {
		p->pos[k] = pos[k] + j->eps * ng[k];
		p->nrm[k] = ns[k];
		p->wo[k] = wo[k];
	}
	lm_surface_material(s, h.tri, h.b1, h.b2, p->kd, p->ks, &p->exponent);
	if (front)
		memcpy(em, tri_mat(s, h.tri)->emissive, 3 * sizeof(float));
	g->valid[i] = 1;
}

static void gb_rows(void *ctx, size_t begin, size_t end)
{
	const struct gb_job *j = ctx;
	for (size_t y = begin; y < end; y++)
		for (int x = 0; x < j->g->width; x++)
			gb_pixel(j, x, (int)y);
}

struct lm_gbuffer *lm_gbuffer_create(const struct lm_scene *s, const struct lm_bvh *b,
				     const struct lm_camera *camera, const struct lm_sky *sky,
				     int width, int height, char *err, size_t errlen)
{
	if (width < 1 || height < 1 || width > GB_MAX_SIDE || height > GB_MAX_SIDE ||
	    (size_t)width * (size_t)height > GB_MAX_PIXELS) {
		lm_seterr(err, errlen,
			  "gbuffer: bad image size %dx%d (each side 1..%d, at most %u pixels)",
			  width, height, GB_MAX_SIDE, GB_MAX_PIXELS);
		return NULL;
	}
	if (!s || !b) {
		lm_seterr(err, errlen, "gbuffer: no scene or BVH");
		return NULL;
	}
	const struct lm_camera *cam = camera ? camera : &s->camera;
	if (!(cam->yfov > 0.0f && cam->yfov < 3.1f)) {
		lm_seterr(err, errlen, "gbuffer: camera yfov %g outside (0, pi)", (double)cam->yfov);
		return NULL;
	}
	struct gb_job j = { .s = s, .b = b, .cam = cam, .sky = sky ? sky : &s->sky };
	/* Re-orthonormalise: forward wins, up is made perpendicular to it. */
	memcpy(j.fwd, cam->forward, sizeof(j.fwd));
	lm_normalize(j.fwd);
	lm_cross(j.fwd, cam->up, j.right);
	if (!(lm_dot(j.right, j.right) > 1e-12f)) {
		lm_seterr(err, errlen, "gbuffer: camera forward and up are parallel or zero");
		return NULL;
	}
	lm_normalize(j.right);
	lm_cross(j.right, j.fwd, j.up);
	j.ty = tanf(0.5f * cam->yfov);
	j.tx = j.ty * (float)width / (float)height;
	j.eps = lm_surface_epsilon(s);

	size_t n = (size_t)width * height;
	struct lm_gbuffer *g = calloc(1, sizeof(*g));
	if (g) {
		g->width = width;
		g->height = height;
		g->points = malloc(n * sizeof(*g->points));
		g->valid = malloc(n);
		g->emission = malloc(n * 3 * sizeof(float));
	}
	if (!g || !g->points || !g->valid || !g->emission) {
		lm_gbuffer_free(g);
		lm_seterr(err, errlen, "gbuffer: out of memory for %dx%d", width, height);
		return NULL;
	}
	j.g = g;
	lm_parallel_for((size_t)height, 0, gb_rows, &j);
	return g;
}

void lm_gbuffer_free(struct lm_gbuffer *g)
{
	if (!g)
		return;
	free(g->points);
	free(g->valid);
	free(g->emission);
	free(g);
}
