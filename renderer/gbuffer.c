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

/* A probed light (gbuffer.h, shadow_edges): towards it along dir from
 * anywhere (infinite: the sun, a directional light), or from pos with a
 * spot cone (cos_outer > -1) around axis, the way its light travels. */
struct gb_probe {
	int infinite;
	float dir[3], pos[3], axis[3], cos_outer;
};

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
	/* shadow_edges: the probed lights and each centre's visibility bits
	 * (bit k: probe k lights it); vis NULL: no probe */
	struct gb_probe probe[LM_GBUFFER_PROBES];
	int nprobe;
	uint8_t *vis;
	const struct lm_gbuffer_poll *poll; /* NULL: none */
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

/* The passes run over pixel indices [begin, end) (pixel i is x = i %
 * width, y = i / width), in bands of GB_BAND_SAMPLES camera rays: a
 * cancel check on the calling thread between bands, each band spread over
 * lm_parallel_for's threads.  Every pixel's result is the same however
 * the pixels are split. */
#define GB_BAND_SAMPLES ((size_t)1 << 17)

/* The visibility bits of point slot i (a valid one): bit k set when
 * probe k's light reaches it, in front of its shading normal, inside a
 * spot's cone and with no surface in between (one shadow ray). */
static uint8_t gb_visibility(const struct gb_job *j, size_t i)
{
	const struct lm_gather *p = &j->g->points[i];
	uint8_t bits = 0;
	for (int k = 0; k < j->nprobe; k++) {
		const struct gb_probe *q = &j->probe[k];
		float l[3], dist = INFINITY;
		for (int c = 0; c < 3; c++)
			l[c] = q->infinite ? q->dir[c] : q->pos[c] - p->pos[c];
		if (!q->infinite) {
			dist = sqrtf(lm_dot(l, l));
			if (!(dist > 0.0f))
				continue;
			for (int c = 0; c < 3; c++)
				l[c] /= dist;
			if (-lm_dot(l, q->axis) < q->cos_outer)
				continue;
			dist *= 1.0f - 1e-4f;
		}
		if (lm_dot(l, p->nrm) > 0.0f && !lm_bvh_occluded(j->b, p->pos, l, 0.0f, dist))
			bits |= (uint8_t)(1u << k);
	}
	return bits;
}

/* Pass 1: the pixel centres (and with shadow_edges their probes). */
static void gb_centres(void *ctx, size_t begin, size_t end)
{
	const struct gb_job *j = ctx;
	size_t W = (size_t)j->g->width;
	for (size_t i = begin; i < end; i++) {
		uint32_t m = gb_sample(j, (float)(i % W) + 0.5f, (float)(i / W) + 0.5f, i);
		if (j->mat)
			j->mat[i] = m;
		if (j->vis)
			j->vis[i] = m ? gb_visibility(j, i) : 0;
	}
}

/* The lights shadow_edges probes (gbuffer.h): the sun, then directional
 * lights, then point and spot lights, strongest (largest colour channel)
 * first within each kind, at most LM_GBUFFER_PROBES. */
static void gb_probes(struct gb_job *j)
{
	const struct lm_sky *sky = j->sky;
	const struct lm_scene *s = j->s;
	if (sky && sky->has_sun) {
		struct gb_probe *q = &j->probe[j->nprobe++];
		q->infinite = 1;
		memcpy(q->dir, sky->sun_direction, sizeof(q->dir));
		lm_normalize(q->dir);
	}
	uint8_t used[256] = { 0 }; /* the first 256 lights are ranked */
	size_t nl = s->nlights < 256 ? s->nlights : 256;
	while (j->nprobe < LM_GBUFFER_PROBES) {
		long best = -1;
		float bkey = -1.0f;
		for (size_t i = 0; i < nl; i++) {
			const struct lm_light *L = &s->lights[i];
			float m = fmaxf(L->color[0], fmaxf(L->color[1], L->color[2]));
			float key = m > 0.0f ? (L->type == LM_LIGHT_DIRECTIONAL ? 2.0f : 1.0f) +
						       m / (1.0f + m) : -1.0f;
			if (!used[i] && key > bkey) {
				bkey = key;
				best = (long)i;
			}
		}
		if (best < 0)
			break;
		used[best] = 1;
		const struct lm_light *L = &s->lights[best];
		struct gb_probe *q = &j->probe[j->nprobe++];
		q->infinite = L->type == LM_LIGHT_DIRECTIONAL;
		for (int c = 0; c < 3; c++) {
			q->dir[c] = -L->direction[c];
			q->pos[c] = L->position[c];
			q->axis[c] = L->direction[c];
		}
		lm_normalize(q->dir);
		lm_normalize(q->axis);
		q->cos_outer = L->type == LM_LIGHT_SPOT ? cosf(L->outer_cone) : -2.0f;
	}
}

/* Whether pixel a's centre sample and its neighbour b's differ (gbuffer.h). */
static int gb_differ(const struct gb_job *j, size_t a, size_t b)
{
	const struct lm_gbuffer *g = j->g;
	if (j->mat[a] != j->mat[b] || (j->vis && j->vis[a] != j->vis[b]))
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
	size_t W = (size_t)j->g->width, H = (size_t)j->g->height;
	for (size_t i = begin; i < end; i++) {
		size_t x = i % W, y = i / W;
		j->edge[i] = (x > 0 && gb_differ(j, i, i - 1)) ||
			     (x + 1 < W && gb_differ(j, i, i + 1)) ||
			     (y > 0 && gb_differ(j, i, i - W)) ||
			     (y + 1 < H && gb_differ(j, i, i + W));
	}
}

/* Pass 3: an edge pixel's spp samples by N-rooks sampling, the first into
 * the pixel's own slot, the rest into its extra slots; weights 1/spp. */
static void gb_supersample(void *ctx, size_t begin, size_t end)
{
	const struct gb_job *j = ctx;
	struct lm_gbuffer *g = j->g;
	size_t W = (size_t)g->width;
	int n = j->spp;
	uint32_t perm[LM_MAX_SPP];
	for (size_t i = begin; i < end; i++) {
		if (!j->edge[i])
			continue;
		float x = (float)(i % W), y = (float)(i / W);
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

struct gb_band {
	struct gb_job *j;
	size_t first;
	void (*fn)(void *, size_t, size_t);
};

static void gb_band_run(void *ctx, size_t begin, size_t end)
{
	const struct gb_band *b = ctx;
	b->fn(b->j, b->first + begin, b->first + end);
}

/* One pass over every pixel in bands of about GB_BAND_SAMPLES / per_pixel
 * pixels, the poll asked before each with the share f0 .. f1 of the
 * G-buffer done.  0, or -ECANCELED when the poll said stop. */
static int gb_pass(struct gb_job *j, void (*fn)(void *, size_t, size_t), size_t per_pixel,
		   double f0, double f1)
{
	size_t n = (size_t)j->g->width * j->g->height;
	size_t band = GB_BAND_SAMPLES / per_pixel;
	if (band < 4096)
		band = 4096;
	for (size_t i = 0; i < n; i += band) {
		if (j->poll && j->poll->fn && j->poll->fn(j->poll->ud, f0 + (f1 - f0) * i / n))
			return -ECANCELED;
		struct gb_band b = { j, i, fn };
		lm_parallel_for(i + band < n ? band : n - i, 0, gb_band_run, &b);
	}
	return 0;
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

/* The size, spp and camera checked, and the job's camera frame.  0, or
 * -EINVAL with err set. */
static int gb_setup(struct gb_job *j, const struct lm_scene *s, const struct lm_camera *camera,
		    int width, int height, int spp, char *err, size_t errlen)
{
	if (width < 1 || height < 1 || width > GB_MAX_SIDE || height > GB_MAX_SIDE ||
	    (size_t)width * (size_t)height > GB_MAX_PIXELS) {
		lm_seterr(err, errlen,
			  "gbuffer: bad image size %dx%d (each side 1..%d, at most %u pixels)",
			  width, height, GB_MAX_SIDE, GB_MAX_PIXELS);
		return -EINVAL;
	}
	if (spp < 1 || spp > LM_MAX_SPP) {
		lm_seterr(err, errlen, "gbuffer: spp %d out of range (1..%d)", spp, LM_MAX_SPP);
		return -EINVAL;
	}
	if (!s || !j->b) {
		lm_seterr(err, errlen, "gbuffer: no scene or BVH");
		return -EINVAL;
	}
	const struct lm_camera *cam = j->cam = camera ? camera : &s->camera;
	if (cam->ortho && !(cam->ymag > 0.0f && isfinite(cam->ymag))) {
		lm_seterr(err, errlen, "gbuffer: orthographic camera ymag %g is not positive",
			  (double)cam->ymag);
		return -EINVAL;
	}
	if (!cam->ortho && !(cam->yfov > 0.0f && cam->yfov < 3.1f)) {
		lm_seterr(err, errlen, "gbuffer: camera yfov %g outside (0, pi)", (double)cam->yfov);
		return -EINVAL;
	}
	/* Re-orthonormalise: forward wins, up is made perpendicular to it. */
	memcpy(j->fwd, cam->forward, sizeof(j->fwd));
	lm_normalize(j->fwd);
	lm_cross(j->fwd, cam->up, j->right);
	if (!(lm_dot(j->right, j->right) > 1e-12f)) {
		lm_seterr(err, errlen, "gbuffer: camera forward and up are parallel or zero");
		return -EINVAL;
	}
	lm_normalize(j->right);
	lm_cross(j->right, j->fwd, j->up);
	/* the vertical extent is kept, the horizontal follows the image */
	j->ty = cam->ortho ? cam->ymag : tanf(0.5f * cam->yfov);
	j->tx = j->ty * (float)width / (float)height;
	j->foot = 2.0f * j->ty / (float)height;
	j->eps = lm_surface_epsilon(s);
	return 0;
}

/* The G-buffer's pixel-sized arrays, and with spp > 1 the job's
 * per-pixel material and edge arrays.  0 or -ENOMEM (g left for
 * lm_gbuffer_free). */
static int gb_alloc(struct gb_job *j, int width, int height)
{
	size_t n = (size_t)width * height;
	struct lm_gbuffer *g = j->g = calloc(1, sizeof(*g));
	if (!g)
		return -ENOMEM;
	g->width = width;
	g->height = height;
	g->grid_height = height;
	g->count = n;
	g->points = malloc(n * sizeof(*g->points));
	g->valid = malloc(n);
	g->emission = malloc(n * 3 * sizeof(float));
	g->extra = malloc((n + 1) * sizeof(*g->extra));
	if (j->spp > 1) {
		j->mat = malloc(n * sizeof(*j->mat));
		j->edge = malloc(n);
	}
	if (j->nprobe)
		j->vis = malloc(n);
	return !g->points || !g->valid || !g->emission || !g->extra ||
			       (j->spp > 1 && (!j->mat || !j->edge)) || (j->nprobe && !j->vis)
		       ? -ENOMEM
		       : 0;
}

/* The extra slots of the edge pixels (g->extra, a prefix sum), and the
 * point grid and its pixel and weight arrays for them (extra samples'
 * slots filled by pass 3).  0, -EINVAL (too many points) or -ENOMEM,
 * with err set. */
static int gb_layout(struct gb_job *j, char *err, size_t errlen)
{
	struct lm_gbuffer *g = j->g;
	size_t n = (size_t)g->width * g->height, total = n;
	g->extra[0] = (uint32_t)n;
	for (size_t i = 0; i < n; i++) {
		if (j->edge && j->edge[i]) {
			g->edge_pixels++;
			total += (size_t)j->spp - 1;
		}
		if (j->edge && total > GB_MAX_POINTS) {
			lm_seterr(err, errlen, "gbuffer: %dx%d at spp %d needs more than %u gather "
				  "points", g->width, g->height, j->spp, GB_MAX_POINTS);
			return -EINVAL;
		}
		g->extra[i + 1] = (uint32_t)total;
	}
	size_t gh = (total + g->width - 1) / g->width;
	if (gh > GB_MAX_SIDE) {
		lm_seterr(err, errlen, "gbuffer: %zu gather points do not fit a %dx%d grid", total,
			  g->width, GB_MAX_SIDE);
		return -EINVAL;
	}
	g->grid_height = (int)gh;
	g->count = (size_t)g->width * gh;
	g->samples = total;
	g->pixel = malloc(g->count * sizeof(*g->pixel));
	g->weight = malloc(g->count * sizeof(*g->weight));
	if (!g->pixel || !g->weight || (g->count > n && gb_grow(g, n) != 0)) {
		lm_seterr(err, errlen, "gbuffer: out of memory for %dx%d", g->width, g->height);
		return -ENOMEM;
	}
	for (size_t i = 0; i < g->count; i++) {
		g->pixel[i] = i < n ? (uint32_t)i : 0;
		g->weight[i] = i < n ? 1.0f : 0.0f;
	}
	return 0;
}

int lm_gbuffer_build(const struct lm_scene *s, const struct lm_bvh *b,
		     const struct lm_camera *camera, const struct lm_sky *sky, int width,
		     int height, int spp, const struct lm_gbuffer_poll *poll,
		     struct lm_gbuffer **out, char *err, size_t errlen)
{
	return lm_gbuffer_build_opt(s, b, camera, sky, width, height, spp, 0, poll, out, err,
				    errlen);
}

int lm_gbuffer_build_opt(const struct lm_scene *s, const struct lm_bvh *b,
			 const struct lm_camera *camera, const struct lm_sky *sky, int width,
			 int height, int spp, int shadow_edges, const struct lm_gbuffer_poll *poll,
			 struct lm_gbuffer **out, char *err, size_t errlen)
{
	struct gb_job j = { .s = s, .b = b, .sky = sky ? sky : s ? &s->sky : NULL, .spp = spp,
			    .poll = poll };
	*out = NULL;
	int rc = gb_setup(&j, s, camera, width, height, spp, err, errlen);
	if (rc)
		return rc;
	if (shadow_edges && spp > 1)
		gb_probes(&j);
	if ((rc = gb_alloc(&j, width, height)) != 0) {
		lm_seterr(err, errlen, "gbuffer: out of memory for %dx%d", width, height);
		goto out;
	}
	/* the share of the work: pass 1 first, then (spp > 1) the edge test
	 * and the edge pixels' samples */
	double f1 = spp > 1 ? 0.6 : 1.0, f2 = 0.7;
	if ((rc = gb_pass(&j, gb_centres, 1, 0.0, f1)) != 0 ||
	    (spp > 1 && (rc = gb_pass(&j, gb_edges, 1, f1, f2)) != 0) ||
	    (rc = gb_layout(&j, err, errlen)) != 0 ||
	    (j.g->edge_pixels && (rc = gb_pass(&j, gb_supersample, (size_t)spp, f2, 1.0)) != 0))
		goto out;
	*out = j.g;
	j.g = NULL;
out:
	if (rc == -ECANCELED)
		lm_seterr(err, errlen, "gbuffer: cancelled");
	free(j.mat);
	free(j.edge);
	free(j.vis);
	lm_gbuffer_free(j.g);
	return rc;
}

struct lm_gbuffer *lm_gbuffer_create_spp(const struct lm_scene *s, const struct lm_bvh *b,
					 const struct lm_camera *camera, const struct lm_sky *sky,
					 int width, int height, int spp, char *err, size_t errlen)
{
	struct lm_gbuffer *g;
	lm_gbuffer_build(s, b, camera, sky, width, height, spp, NULL, &g, err, errlen);
	return g;
}

struct lm_gbuffer *lm_gbuffer_create(const struct lm_scene *s, const struct lm_bvh *b,
				     const struct lm_camera *camera, const struct lm_sky *sky,
				     int width, int height, char *err, size_t errlen)
{
	return lm_gbuffer_create_spp(s, b, camera, sky, width, height, 1, err, errlen);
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
