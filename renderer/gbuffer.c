/* gbuffer.c -- gather points from camera rays; see gbuffer.h.
 *
 * DESIGN: one closest-hit ray per sample through the shared lm_bvh, in
 * three passes over image rows split over lm_parallel_for threads: the
 * pixel centres, then (spp > 1) each pixel's edge test against its
 * neighbours' centres, then the edge pixels' jittered samples, into slots
 * fixed beforehand by a prefix sum.  Every pass writes only its own rows'
 * pixels and slots, so no locking.  The returned buffers belong to the
 * caller (lm_gbuffer_free).
 */
#include "gbuffer.h"
#include "bvh.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define GB_MAX_SIDE 16384
#define GB_MAX_PIXELS (64u * 1024u * 1024u)
#define GB_MAX_POINTS (32u * 1024u * 1024u) /* twice render.c's pixel limit */

/* The edge test (gbuffer.h): neighbours differ when their shading normals
 * are more than acos(GB_EDGE_COS) apart, or one lies more than
 * GB_EDGE_DEPTH pixel footprints off the other's tangent plane. */
#define GB_EDGE_COS 0.9f
#define GB_EDGE_DEPTH 2.0f

float lm_surface_epsilon(const struct lm_scene *s)
{
	float d = lm_scene_diagonal(s);
	return d > 0.0f && isfinite(d) ? 1e-4f * d : 1e-4f;
}

/* The closest surface nearer than this fraction of the lift is taken to be
 * the point's own (float error of a ray starting on it), not a neighbour. */
#define LIFT_SELF 0.01f

void lm_surface_lift(const struct lm_bvh *b, const float pos[3], const float ng[3], float eps,
		     float out[3])
{
	struct lm_hit h;
	float d = eps;
	if (lm_bvh_intersect(b, pos, ng, LIFT_SELF * eps, eps, &h))
		d = 0.5f * h.t;
	for (int k = 0; k < 3; k++)
		out[k] = pos[k] + d * ng[k];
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
	lm_scene_normal_map(s, h->tri, h->b1, h->b2, ns);
	if (lm_dot(ns, ng) < 0.0f)
		for (int k = 0; k < 3; k++)
			ns[k] = -ns[k];
	if (!(lm_dot(ns, towards) > 0.0f))
		memcpy(ns, ng, 3 * sizeof(float));
	return front;
}

void lm_surface_material_lod(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			     float foot, float kd[3], float ks[3], float *alpha)
{
	const struct lm_material *m = tri_mat(s, tri);
	float base[4], metal, rough;
	lm_scene_base_color_lod(s, tri, b1, b2, foot, base);
	lm_scene_metal_rough(s, tri, b1, b2, foot, &metal, &rough);
	metal = metal < 0.0f ? 0.0f : metal > 1.0f ? 1.0f : metal;
	for (int c = 0; c < 3; c++) {
		kd[c] = (1.0f - metal) * base[c];
		ks[c] = m->lambert ? 0.0f : LM_DIELECTRIC_F0 * (1.0f - metal) + base[c] * metal;
	}
	*alpha = lm_roughness_alpha(rough);
}

void lm_surface_material(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			 float kd[3], float ks[3], float *alpha)
{
	lm_surface_material_lod(s, tri, b1, b2, 0.0f, kd, ks, alpha);
}

struct gb_job {
	const struct lm_scene *s;
	const struct lm_bvh *b;
	const struct lm_camera *cam;
	const struct lm_sky *sky;
	struct lm_gbuffer *g;
	float fwd[3], up[3], right[3], tx, ty, eps;
	float foot; /* a pixel's width at unit distance */
	int spp;
	uint32_t *mat;  /* per pixel: 1 + the centre sample's material, 0 for a miss */
	uint8_t *edge;  /* per pixel: the edge test's verdict */
};

/* Shoots the camera ray through image position (fx, fy) (pixels, (0, 0)
 * the top left corner) into point slot i; returns 1 + the hit's material
 * index, or 0 for a miss. */
static uint32_t gb_sample(const struct gb_job *j, float fx, float fy, size_t i)
{
	struct lm_gbuffer *g = j->g;
	const struct lm_camera *c = j->cam;
	float sx = (2.0f * fx / g->width - 1.0f) * j->tx;
	float sy = (1.0f - 2.0f * fy / g->height) * j->ty;
	float dir[3], org[3];
	for (int k = 0; k < 3; k++) {
		if (c->ortho) { /* parallel rays from the plane through the eye */
			dir[k] = j->fwd[k];
			org[k] = c->eye[k] + sx * j->right[k] + sy * j->up[k];
		} else {
			dir[k] = j->fwd[k] + sx * j->right[k] + sy * j->up[k];
			org[k] = c->eye[k];
		}
	}
	lm_normalize(dir);

	struct lm_gather *p = &g->points[i];
	float *em = &g->emission[3 * i];
	struct lm_hit h;
	memset(p, 0, sizeof(*p));
	em[0] = em[1] = em[2] = 0.0f;
	g->valid[i] = 0;
	if (!lm_bvh_intersect(j->b, org, dir, 0.0f, INFINITY, &h)) {
		if (j->sky->has_sky)
			memcpy(em, j->sky->sky_radiance, 3 * sizeof(float));
		return 0;
	}
	const struct lm_scene *s = j->s;
	float wo[3] = { -dir[0], -dir[1], -dir[2] };
	float ng[3], ns[3], pos[3];
	int front = lm_surface_frame(s, &h, wo, pos, ng, ns);
	lm_surface_lift(j->b, pos, ng, j->eps, p->pos);
	for (int k = 0; k < 3; k++) {
		p->nrm[k] = ns[k];
		p->wo[k] = wo[k];
	}
	/* the texture footprint: a pixel's width at distance t, over the
	 * cosine at which the ray meets the surface */
	float cosi = fabsf(lm_dot(ng, dir));
	float foot = h.t * j->foot / (cosi > 0.05f ? cosi : 0.05f);
	lm_surface_material_lod(s, h.tri, h.b1, h.b2, foot, p->kd, p->ks, &p->alpha);
	if (front)
		lm_scene_emission(s, h.tri, h.b1, h.b2, foot, em);
	g->valid[i] = 1;
	return 1 + (s->tri_material ? s->tri_material[h.tri] : 0);
}

/* Pass 1: the pixel centres. */
static void gb_rows(void *ctx, size_t begin, size_t end)
{
	const struct gb_job *j = ctx;
	int W = j->g->width;
	for (size_t y = begin; y < end; y++)
		for (int x = 0; x < W; x++) {
			size_t i = y * W + x;
			uint32_t m = gb_sample(j, x + 0.5f, y + 0.5f, i);
			if (j->mat)
				j->mat[i] = m;
		}
}

/* Whether pixel a's centre sample and its neighbour b's differ (gbuffer.h). */
static int gb_differ(const struct gb_job *j, size_t a, size_t b)
{
	const struct lm_gbuffer *g = j->g;
	if (j->mat[a] != j->mat[b])
		return 1;
	if (!j->mat[a])
		return 0; /* both misses */
	const struct lm_gather *pa = &g->points[a], *pb = &g->points[b];
	if (lm_dot(pa->nrm, pb->nrm) < GB_EDGE_COS)
		return 1;
	float d[3], ea[3], eb[3];
	for (int k = 0; k < 3; k++) {
		d[k] = pb->pos[k] - pa->pos[k];
		ea[k] = pa->pos[k] - j->cam->eye[k];
		eb[k] = pb->pos[k] - j->cam->eye[k];
	}
	/* A pixel's footprint at distance t is about t * 2 ty / height. */
	float foot = 2.0f * j->ty / g->height * GB_EDGE_DEPTH;
	float ta = sqrtf(lm_dot(ea, ea)), tb = sqrtf(lm_dot(eb, eb));
	return fabsf(lm_dot(d, pa->nrm)) > foot * ta || fabsf(lm_dot(d, pb->nrm)) > foot * tb;
}

/* Pass 2: the edge test of every pixel against its 4 neighbours. */
static void gb_edges(void *ctx, size_t begin, size_t end)
{
	const struct gb_job *j = ctx;
	int W = j->g->width, H = j->g->height;
	for (size_t y = begin; y < end; y++)
		for (int x = 0; x < W; x++) {
			size_t i = y * W + x;
			j->edge[i] = (x > 0 && gb_differ(j, i, i - 1)) ||
				     (x + 1 < W && gb_differ(j, i, i + 1)) ||
				     (y > 0 && gb_differ(j, i, i - W)) ||
				     (y + 1 < (size_t)H && gb_differ(j, i, i + W));
		}
}

/* Pass 3: an edge pixel's spp samples by N-rooks sampling, the first into
 * the pixel's own slot, the rest into its extra slots; weights 1/spp. */
static void gb_supersample(void *ctx, size_t begin, size_t end)
{
	const struct gb_job *j = ctx;
	struct lm_gbuffer *g = j->g;
	int W = g->width, n = j->spp;
	uint32_t perm[LM_MAX_SPP];
	for (size_t y = begin; y < end; y++)
		for (int x = 0; x < W; x++) {
			size_t i = y * W + x;
			if (!j->edge[i])
				continue;
			lm_rng rng;
			lm_rng_seed(&rng, 0x5a3b1e, i); /* fixed jitter (gbuffer.h) */
			lm_rng_permutation(&rng, perm, (size_t)n);
			for (int k = 0; k < n; k++) {
				size_t slot = k ? g->extra[i] + (size_t)(k - 1) : i;
				float fx = x + (perm[k] + lm_rng_float(&rng)) / n;
				float fy = y + (k + lm_rng_float(&rng)) / n;
				gb_sample(j, fx, fy, slot);
				g->pixel[slot] = (uint32_t)i;
				g->weight[slot] = 1.0f / n;
			}
		}
}

/* Grows the point arrays from width*height to count slots (the new ones
 * invalid padding until pass 3 fills them).  Returns 0 or -ENOMEM. */
static int gb_grow(struct lm_gbuffer *g, size_t npix)
{
	size_t n = g->count;
	struct lm_gather *p = realloc(g->points, n * sizeof(*p));
	if (p)
		g->points = p;
	uint8_t *v = realloc(g->valid, n);
	if (v)
		g->valid = v;
	float *e = realloc(g->emission, n * 3 * sizeof(float));
	if (e)
		g->emission = e;
	if (!p || !v || !e)
		return -ENOMEM;
	memset(p + npix, 0, (n - npix) * sizeof(*p));
	memset(v + npix, 0, n - npix);
	memset(e + 3 * npix, 0, (n - npix) * 3 * sizeof(float));
	return 0;
}

struct lm_gbuffer *lm_gbuffer_create(const struct lm_scene *s, const struct lm_bvh *b,
				     const struct lm_camera *camera, const struct lm_sky *sky,
				     int width, int height, char *err, size_t errlen)
{
	return lm_gbuffer_create_spp(s, b, camera, sky, width, height, 1, err, errlen);
}

struct lm_gbuffer *lm_gbuffer_create_spp(const struct lm_scene *s, const struct lm_bvh *b,
					 const struct lm_camera *camera, const struct lm_sky *sky,
					 int width, int height, int spp, char *err, size_t errlen)
{
	if (width < 1 || height < 1 || width > GB_MAX_SIDE || height > GB_MAX_SIDE ||
	    (size_t)width * (size_t)height > GB_MAX_PIXELS) {
		lm_seterr(err, errlen,
			  "gbuffer: bad image size %dx%d (each side 1..%d, at most %u pixels)",
			  width, height, GB_MAX_SIDE, GB_MAX_PIXELS);
		return NULL;
	}
	if (spp < 1 || spp > LM_MAX_SPP) {
		lm_seterr(err, errlen, "gbuffer: spp %d out of range (1..%d)", spp, LM_MAX_SPP);
		return NULL;
	}
	if (!s || !b) {
		lm_seterr(err, errlen, "gbuffer: no scene or BVH");
		return NULL;
	}
	const struct lm_camera *cam = camera ? camera : &s->camera;
	if (cam->ortho && !(cam->ymag > 0.0f && isfinite(cam->ymag))) {
		lm_seterr(err, errlen, "gbuffer: orthographic camera ymag %g is not positive",
			  (double)cam->ymag);
		return NULL;
	}
	if (!cam->ortho && !(cam->yfov > 0.0f && cam->yfov < 3.1f)) {
		lm_seterr(err, errlen, "gbuffer: camera yfov %g outside (0, pi)", (double)cam->yfov);
		return NULL;
	}
	struct gb_job j = { .s = s, .b = b, .cam = cam, .sky = sky ? sky : &s->sky, .spp = spp };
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
	/* the vertical extent is kept, the horizontal follows the image */
	j.ty = cam->ortho ? cam->ymag : tanf(0.5f * cam->yfov);
	j.tx = j.ty * (float)width / (float)height;
	j.foot = 2.0f * j.ty / (float)height;
	j.eps = lm_surface_epsilon(s);

	size_t n = (size_t)width * height;
	struct lm_gbuffer *g = calloc(1, sizeof(*g));
	if (g) {
		g->width = width;
		g->height = height;
		g->grid_height = height;
		g->count = n;
		g->points = malloc(n * sizeof(*g->points));
		g->valid = malloc(n);
		g->emission = malloc(n * 3 * sizeof(float));
		g->extra = malloc((n + 1) * sizeof(*g->extra));
	}
	if (spp > 1) {
		j.mat = malloc(n * sizeof(*j.mat));
		j.edge = malloc(n);
	}
	if (!g || !g->points || !g->valid || !g->emission || !g->extra ||
	    (spp > 1 && (!j.mat || !j.edge)))
		goto oom;
	j.g = g;
	lm_parallel_for((size_t)height, 0, gb_rows, &j);
	size_t total = n;
	g->extra[0] = (uint32_t)n;
	if (spp > 1) {
		lm_parallel_for((size_t)height, 0, gb_edges, &j);
		for (size_t i = 0; i < n; i++) {
			if (j.edge[i]) {
				g->edge_pixels++;
				total += (size_t)spp - 1;
			}
			if (total > GB_MAX_POINTS) {
				lm_seterr(err, errlen,
					  "gbuffer: %dx%d at spp %d needs more than %u gather points",
					  width, height, spp, GB_MAX_POINTS);
				goto fail;
			}
			g->extra[i + 1] = (uint32_t)total;
		}
	} else {
		for (size_t i = 0; i < n; i++)
			g->extra[i + 1] = (uint32_t)n;
	}
	size_t gh = (total + width - 1) / width;
	if (gh > GB_MAX_SIDE) {
		lm_seterr(err, errlen, "gbuffer: %zu gather points do not fit a %dx%d grid", total,
			  width, GB_MAX_SIDE);
		goto fail;
	}
	g->grid_height = (int)gh;
	g->count = (size_t)width * gh;
	g->samples = total;
	g->pixel = malloc(g->count * sizeof(*g->pixel));
	g->weight = malloc(g->count * sizeof(*g->weight));
	if (!g->pixel || !g->weight || (g->count > n && gb_grow(g, n) != 0))
		goto oom;
	for (size_t i = 0; i < g->count; i++) {
		g->pixel[i] = i < n ? (uint32_t)i : 0;
		g->weight[i] = i < n ? 1.0f : 0.0f;
	}
	if (g->edge_pixels)
		lm_parallel_for((size_t)height, 0, gb_supersample, &j);
	free(j.mat);
	free(j.edge);
	return g;
oom:
	lm_seterr(err, errlen, "gbuffer: out of memory for %dx%d", width, height);
fail:
	free(j.mat);
	free(j.edge);
	lm_gbuffer_free(g);
	return NULL;
}

void lm_gbuffer_resolve(const struct lm_gbuffer *g, const float *src, float *dst)
{
	size_t npix = (size_t)g->width * g->height;
	for (size_t i = 0; i < npix; i++) {
		uint32_t e0 = g->extra[i], e1 = g->extra[i + 1];
		float w = g->weight[i];
		if (e0 == e1) {
			for (int c = 0; c < 3; c++)
				dst[3 * i + c] = w * src[3 * i + c];
			continue;
		}
		double acc[3];
		for (int c = 0; c < 3; c++)
			acc[c] = (double)w * src[3 * i + c];
		for (uint32_t k = e0; k < e1; k++)
			for (int c = 0; c < 3; c++)
				acc[c] += (double)g->weight[k] * src[3 * (size_t)k + c];
		for (int c = 0; c < 3; c++)
			dst[3 * i + c] = (float)acc[c];
	}
}

void lm_gbuffer_free(struct lm_gbuffer *g)
{
	if (!g)
		return;
	free(g->points);
	free(g->valid);
	free(g->emission);
	free(g->pixel);
	free(g->weight);
	free(g->extra);
	free(g);
}
