/* method_pathtrace.c -- a path tracer on the job's scene: the ground truth
 * the VPL methods are measured against (issue 37).
 *
 * DESIGN
 *   Same scene, BRDF, filter and oracle as the VPL methods: paths start at
 *   the G-buffer's gather points (gbuffer.h: their positions, normals,
 *   materials and filter weights, resolved into pixels the same way), the
 *   BRDF is shade.h's glTF metallic-roughness GGX (lm_brdf), and every ray
 *   is an Embree query (bvh.h).  What a gather point sees directly (its
 *   emission) is the G-buffer's, added by the job as for every method.
 *
 *   Lights: the definitions and units of vpl.c's emitters, sampled by
 *   next-event estimation at every path vertex (and only there: emission a
 *   bounce ray hits is not counted, so nothing is counted twice) --
 *     point / spot   intensity I (W/sr), spot falloff t^2 with
 *                    t = (cos - cos_outer) / (cos_inner - cos_outer);
 *     directional    irradiance E (W/m^2) on a surface facing it, and the
 *                    sky's sun alike;
 *     sky            radiance L over the +Y hemisphere, one
 *                    cosine-weighted direction per vertex (L f pi where it
 *                    points up and is unblocked);
 *     area           emissive triangles (front faces), one point per
 *                    vertex, triangles drawn in proportion to pi L A.
 *   No 1/d^2 clamp (dmin is the VPL methods' bias, not the light's).
 *
 *   Paths: the next direction is drawn from a mixture of the cosine lobe
 *   (diffuse) and GGX half-vector sampling (specular), the probability of
 *   the specular one its share of mean(ks) / (mean(kd) + mean(ks)) (kept
 *   in [0.1, 0.9] where both exist); the weight is f cos / (the mixture's
 *   pdf), so the estimator is unbiased.  From the third vertex on, Russian
 *   roulette continues with q = min(0.95, max(throughput)), throughput /=
 *   q; PT_MAX_DEPTH only bounds a pathological path.
 *
 *   Passes: each pass traces `paths` paths from every valid gather point
 *   (random streams from the pass seed and the point's index: the image
 *   does not depend on the thread count), resolves their mean into
 *   pixels and adds it to the pass sum; the job's pass loop
 *   (lmi_job_passes) averages the passes and stops them at passes,
 *   time_limit or target_error (its estimate from the passes' spread is
 *   unbiased here: the passes are independent).  Work goes in chunks of
 *   points with a progress report (and so a cancel check) between them;
 *   every pass ends with a published image.  Stage "columns": the stage
 *   of the methods' passes.
 */
#include "method_local.h"
#include "bvh.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PT_PI 3.14159265358979323846
#define PT_MAX_DEPTH 256
#define PT_RR_DEPTH 2 /* vertices before Russian roulette starts */
#define PT_CHUNK 8192 /* gather points between progress reports */
#define PT_SHORTEN 1e-4f

struct pt_vertex {
	float pos[3], ng[3], ns[3], wo[3];
	float kd[3], ks[3], alpha;
};

struct pt_ctx {
	const struct lm_scene *s;
	const struct lm_bvh *b;
	const struct lm_sky *sky;
	const struct lm_gbuffer *g;
	uint32_t *atri; /* emissive triangles drawn for NEE */
	double *acdf;   /* cumulative pi * mean(L) * A */
	size_t natri;
	float eps;
	int paths;      /* per gather point (the residual: its bounce rays) */
	float dmin;     /* the residual: the VPL methods' clamping distance */
	uint64_t seed;  /* the pass's */
	size_t first;   /* the chunk's first gather point */
	float *acc;     /* the pass: every gather point's mean, count * 3 */
};

static float mean3(const float v[3])
{
	return (v[0] + v[1] + v[2]) * (1.0f / 3.0f);
}

static float max3(const float v[3])
{
	float m = v[0] > v[1] ? v[0] : v[1];
	return m > v[2] ? m : v[2];
}

/* The emissive triangles' CDF for NEE.  Returns 0 or -ENOMEM. */
static int pt_area_lights(struct pt_ctx *c)
{
	const struct lm_scene *s = c->s;
	size_t n = s->nemissive ? s->nemissive : 1;
	c->atri = malloc(n * sizeof(*c->atri));
	c->acdf = malloc(n * sizeof(*c->acdf));
	if (!c->atri || !c->acdf)
		return -ENOMEM;
	double acc = 0.0;
	for (size_t i = 0; i < s->nemissive; i++) {
		uint32_t t = s->emissive_tris[i];
		const struct lm_material *m = &s->materials[s->tri_material ? s->tri_material[t] : 0];
		float nrm[3];
		double w = PT_PI * mean3(m->emissive) * lm_scene_tri_geometry(s, t, nrm);
		if (!(w > 0.0) || !isfinite(w))
			continue;
		acc += w;
		c->atri[c->natri] = t;
		c->acdf[c->natri++] = acc;
	}
	return 0;
}

/* Adds f(dir) * scale * cos to out where dir (unit) is lit and unblocked
 * over (0, tfar). */
static void pt_add_light(const struct pt_ctx *c, const struct pt_vertex *v, const float dir[3],
			 float tfar, const float scale[3], float out[3])
{
	float cx = lm_dot(v->ns, dir);
	if (!(cx > 0.0f) || !(lm_dot(v->ng, dir) > 0.0f))
		return;
	if (lm_bvh_occluded(c->b, v->pos, dir, 0.0f, tfar))
		return;
	float f[3];
	lm_brdf(v->ns, dir, v->wo, v->kd, v->ks, v->alpha, f);
	for (int k = 0; k < 3; k++)
		out[k] += f[k] * scale[k] * cx;
}

/* The scene's punctual and directional lights, and the sun, at v. */
static void pt_punctual(const struct pt_ctx *c, const struct pt_vertex *v, float out[3])
{
	const struct lm_scene *s = c->s;
	for (size_t i = 0; i < s->nlights; i++) {
		const struct lm_light *l = &s->lights[i];
		float axis[3] = { l->direction[0], l->direction[1], l->direction[2] }, dir[3];
		lm_normalize(axis);
		if (l->type == LM_LIGHT_DIRECTIONAL) {
			if (!(lm_dot(axis, axis) > 0.0f))
				continue;
			float back[3] = { -axis[0], -axis[1], -axis[2] };
			pt_add_light(c, v, back, INFINITY, l->color, out);
			continue;
		}
		float d[3] = { l->position[0] - v->pos[0], l->position[1] - v->pos[1],
			       l->position[2] - v->pos[2] };
		float d2 = lm_dot(d, d), len = sqrtf(d2), att = 1.0f;
		if (!(len > 0.0f))
			continue;
		for (int k = 0; k < 3; k++)
			dir[k] = d[k] / len;
		if (l->type == LM_LIGHT_SPOT) {
			float outer = l->outer_cone > 0.0f ? fminf(l->outer_cone, (float)PT_PI) : 1e-3f;
			float inner = fminf(fmaxf(l->inner_cone, 0.0f), outer);
			float co = cosf(outer), ci = cosf(inner);
			float t = (-lm_dot(axis, dir) - co) / fmaxf(0.001f, ci - co);
			t = t < 0.0f ? 0.0f : t > 1.0f ? 1.0f : t;
			att = t * t;
		}
		float sc[3];
		for (int k = 0; k < 3; k++)
			sc[k] = l->color[k] * att / d2;
		if (att > 0.0f)
			pt_add_light(c, v, dir, len * (1.0f - PT_SHORTEN), sc, out);
	}
	if (c->sky->has_sun) {
		float dir[3] = { c->sky->sun_direction[0], c->sky->sun_direction[1],
				 c->sky->sun_direction[2] };
		lm_normalize(dir);
		if (lm_dot(dir, dir) > 0.0f)
			pt_add_light(c, v, dir, INFINITY, c->sky->sun_irradiance, out);
	}
}

/* The mixture pdf of direction wi at v (spec: the specular lobe's share). */
static float pt_pdf(const struct pt_vertex *v, const float wi[3], float spec)
{
	float cz = lm_dot(v->ns, wi), pd = cz > 0.0f ? cz / (float)PT_PI : 0.0f, ps = 0.0f;
	if (spec > 0.0f) {
		float h[3] = { wi[0] + v->wo[0], wi[1] + v->wo[1], wi[2] + v->wo[2] };
		lm_normalize(h);
		float nh = lm_dot(v->ns, h), vh = lm_dot(v->wo, h);
		if (nh > 0.0f && vh > 0.0f) {
			float a2 = v->alpha * v->alpha, t = nh * nh * (a2 - 1.0f) + 1.0f;
			float D = a2 / ((float)PT_PI * t * t);
			ps = D * nh / (4.0f * vh);
		}
	}
	return (1.0f - spec) * pd + spec * ps;
}

/* The specular lobe's share of the direction sampling at v (DESIGN). */
static float pt_spec(const struct pt_vertex *v)
{
	float md = mean3(v->kd), ms = mean3(v->ks);
	if (!(ms > 0.0f))
		return 0.0f;
	return md > 0.0f ? fminf(0.9f, fmaxf(0.1f, ms / (md + ms))) : 1.0f;
}

/* The power heuristic's weight of a sample drawn with pdf a against b. */
static float pt_mis(float a, float b)
{
	return a * a / (a * a + b * b);
}

/* One point on an emissive triangle (drawn by power) at v, weighted by
 * the power heuristic against the direction sampling, which counts the
 * emission its rays hit (pt_path_from): corners near an emitter would
 * otherwise be fireflies of cos / d^2. */
static void pt_area(const struct pt_ctx *c, const struct pt_vertex *v, lm_rng *r, float out[3])
{
	const struct lm_scene *s = c->s;
	double total = c->acdf[c->natri - 1];
	size_t i = lm_cdf_find(c->acdf, c->natri, lm_rng_double(r) * total);
	double w = c->acdf[i] - (i ? c->acdf[i - 1] : 0.0);
	uint32_t t = c->atri[i];
	const uint32_t *ix = s->indices + 3 * (size_t)t;
	float n[3], p[3], L[3], d[3], dir[3];
	float area = lm_scene_tri_geometry(s, t, n);
	float su = sqrtf(lm_rng_float(r)), u2 = lm_rng_float(r);
	float b1 = su * (1.0f - u2), b2 = su * u2, b0 = 1.0f - su;
	for (int k = 0; k < 3; k++) {
		p[k] = b0 * s->positions[3 * ix[0] + k] + b1 * s->positions[3 * ix[1] + k] +
		       b2 * s->positions[3 * ix[2] + k] + c->eps * n[k];
		d[k] = p[k] - v->pos[k];
	}
	float d2 = lm_dot(d, d), len = sqrtf(d2);
	if (!(len > 0.0f) || !(area > 0.0f))
		return;
	for (int k = 0; k < 3; k++)
		dir[k] = d[k] / len;
	float cl = -lm_dot(n, dir);
	if (!(cl > 0.0f))
		return;
	lm_scene_emission(s, t, b1, b2, 0.0f, L);
	/* L cos_l / d^2 over the area pdf (w / total) / area, times MIS */
	float pl = (float)(w / total / area * d2 / cl);
	float g = (float)(cl / d2 * area * total / w) * pt_mis(pl, pt_pdf(v, dir, pt_spec(v)));
	float sc[3] = { L[0] * g, L[1] * g, L[2] * g };
	if (max3(sc) > 0.0f)
		pt_add_light(c, v, dir, len * (1.0f - PT_SHORTEN), sc, out);
}

/* Next-event estimation at v: every light's direct contribution. */
static void pt_nee(const struct pt_ctx *c, const struct pt_vertex *v, lm_rng *r, float out[3])
{
	out[0] = out[1] = out[2] = 0.0f;
	pt_punctual(c, v, out);
	if (c->sky->has_sky && max3(c->sky->sky_radiance) > 0.0f) {
		float dir[3];
		lm_around(v->ns, sqrtf(lm_rng_float(r)), 2.0f * (float)PT_PI * lm_rng_float(r), dir);
		if (dir[1] > 0.0f) {
			/* L f cos / (cos / pi): pt_add_light multiplies by f cos */
			float cx = lm_dot(v->ns, dir), sc[3];
			for (int k = 0; k < 3; k++)
				sc[k] = cx > 0.0f ? c->sky->sky_radiance[k] * (float)PT_PI / cx : 0.0f;
			pt_add_light(c, v, dir, INFINITY, sc, out);
		}
	}
	if (c->natri)
		pt_area(c, v, r, out);
}

/* Draws the next direction wi at v; w = f cos / pdf, *pdf its solid-angle
 * pdf.  0: the path ends. */
static int pt_sample(const struct pt_vertex *v, lm_rng *r, float wi[3], float w[3], float *pdf_out)
{
	float spec = pt_spec(v);
	float u = lm_rng_float(r), u1 = lm_rng_float(r), u2 = lm_rng_float(r);
	float phi = 2.0f * (float)PT_PI * u2;
	if (u < spec) {
		float a2 = v->alpha * v->alpha;
		float cz = sqrtf((1.0f - u1) / (1.0f + (a2 - 1.0f) * u1)), h[3];
		lm_around(v->ns, cz, phi, h);
		float vh = lm_dot(v->wo, h);
		for (int k = 0; k < 3; k++)
			wi[k] = 2.0f * vh * h[k] - v->wo[k];
		lm_normalize(wi);
	} else {
		lm_around(v->ns, sqrtf(u1), phi, wi);
	}
	float cz = lm_dot(v->ns, wi);
	if (!(cz > 0.0f) || !(lm_dot(v->ng, wi) > 0.0f))
		return 0;
	float pdf = pt_pdf(v, wi, spec), f[3];
	if (!(pdf > 0.0f))
		return 0;
	*pdf_out = pdf;
	lm_brdf(v->ns, wi, v->wo, v->kd, v->ks, v->alpha, f);
	for (int k = 0; k < 3; k++)
		w[k] = f[k] * cz / pdf;
	return max3(w) > 0.0f;
}

/* The vertex where the ray from v along wi hits before tfar; 0 when none.  t:
 * the hit's distance, le: what the hit point emits towards v (front
 * faces; where not NULL), tri: its triangle. */
static int pt_next(const struct pt_ctx *c, struct pt_vertex *v, const float wi[3], float tfar,
		   float *t, float le[3], uint32_t *tri)
{
	struct lm_hit h;
	if (!lm_bvh_intersect(c->b, v->pos, wi, 0.0f, tfar, &h))
		return 0;
	float wo[3] = { -wi[0], -wi[1], -wi[2] }, p[3];
	int front = lm_surface_frame(c->s, &h, wo, p, v->ng, v->ns);
	lm_surface_lift(c->b, p, v->ng, c->eps, v->pos);
	memcpy(v->wo, wo, sizeof(wo));
	lm_surface_material(c->s, h.tri, h.b1, h.b2, v->kd, v->ks, &v->alpha);
	*t = h.t;
	*tri = h.tri;
	if (le && front)
		lm_scene_emission(c->s, h.tri, h.b1, h.b2, 0.0f, le);
	else if (le)
		le[0] = le[1] = le[2] = 0.0f;
	return 1;
}

/* The solid-angle pdf with which pt_area would have drawn the emitter
 * point a ray from v hit at distance t (v: the hit's vertex, wo towards
 * where the ray came from; tri its triangle). */
static float pt_light_pdf(const struct pt_ctx *c, const struct pt_vertex *v, uint32_t tri, float t)
{
	const struct lm_scene *s = c->s;
	const struct lm_material *m = &s->materials[s->tri_material ? s->tri_material[tri] : 0];
	float cl = lm_dot(v->ng, v->wo), em = mean3(m->emissive);
	if (!c->natri || !(cl > 0.0f) || !(em > 0.0f))
		return 0.0f;
	return (float)(PT_PI * em / c->acdf[c->natri - 1] * t * t / cl);
}

/* The light one path from vertex v brings back, into out (added). */
static void pt_path_from(const struct pt_ctx *c, struct pt_vertex *v, lm_rng *r, float out[3])
{
	float beta[3] = { 1, 1, 1 };
	for (int depth = 0; depth < PT_MAX_DEPTH; depth++) {
		float l[3], wi[3], w[3], pdf, t, le[3];
		uint32_t tri;
		pt_nee(c, v, r, l);
		for (int k = 0; k < 3; k++)
			out[k] += beta[k] * l[k];
		if (!pt_sample(v, r, wi, w, &pdf))
			return;
		for (int k = 0; k < 3; k++)
			beta[k] *= w[k];
		if (!pt_next(c, v, wi, INFINITY, &t, le, &tri))
			return;
		if (max3(le) > 0.0f) { /* the other half of pt_area's MIS */
			float mw = pt_mis(pdf, pt_light_pdf(c, v, tri, t));
			for (int k = 0; k < 3; k++)
				out[k] += beta[k] * le[k] * mw;
		}
		if (depth + 1 >= PT_RR_DEPTH) {
			float q = fminf(0.95f, max3(beta));
			if (!(q > 0.0f) || lm_rng_float(r) >= q)
				return;
			for (int k = 0; k < 3; k++)
				beta[k] /= q;
		}
	}
}

static void pt_vertex_of(struct pt_vertex *v, const struct lm_gather *g)
{
	memcpy(v->pos, g->pos, sizeof(v->pos));
	memcpy(v->ns, g->nrm, sizeof(v->ns));
	memcpy(v->ng, g->nrm, sizeof(v->ng)); /* a gather point keeps only its shading normal */
	memcpy(v->wo, g->wo, sizeof(v->wo));
	memcpy(v->kd, g->kd, sizeof(v->kd));
	memcpy(v->ks, g->ks, sizeof(v->ks));
	v->alpha = g->alpha;
}

/* One path from gather point g, into out (added). */
static void pt_path(const struct pt_ctx *c, const struct lm_gather *g, lm_rng *r, float out[3])
{
	struct pt_vertex v;
	pt_vertex_of(&v, g);
	pt_path_from(c, &v, r, out);
}

/* The points first + [begin, end) of c->g: each valid one's c->paths
 * samples of point(), averaged into c->acc (non-finite: 0). */
static void pt_points(const struct pt_ctx *c, size_t begin, size_t end,
		      void (*point)(const struct pt_ctx *, const struct lm_gather *, lm_rng *,
				    float *))
{
	for (size_t n = begin; n < end; n++) {
		size_t i = c->first + n;
		float *dst = c->acc + 3 * i;
		dst[0] = dst[1] = dst[2] = 0.0f;
		if (!c->g->valid[i])
			continue;
		lm_rng r;
		lm_rng_seed(&r, c->seed, i);
		point(c, &c->g->points[i], &r, dst);
		for (int k = 0; k < 3; k++)
			dst[k] = isfinite(dst[k]) ? dst[k] / (float)c->paths : 0.0f;
	}
}

static void pt_paths_point(const struct pt_ctx *c, const struct lm_gather *g, lm_rng *r,
			   float out[3])
{
	for (int k = 0; k < c->paths; k++)
		pt_path(c, g, r, out);
}

static void pt_chunk(void *ud, size_t begin, size_t end)
{
	pt_points(ud, begin, end, pt_paths_point);
}

/* The clamp's residual at gather point g (Kollig and Keller 2004): the
 * VPL sum's geometry term cos cos / max(d^2, dmin^2) keeps only d^2 /
 * dmin^2 of the true cos cos / d^2 where a light path's last surface y is
 * nearer than dmin.  Bounce rays drawn from g's BRDF (c->paths of them,
 * weight f cos / pdf) that hit a surface y at t < dmin add (1 - t^2 /
 * dmin^2) of the light y sends back: its emission and one path traced
 * from it. */
static void pt_residual_point(const struct pt_ctx *c, const struct lm_gather *g, lm_rng *r,
			      float out[3])
{
	float d2c = c->dmin * c->dmin;
	for (int k = 0; k < c->paths; k++) {
		struct pt_vertex v;
		float wi[3], w[3], t, le[3], pdf;
		uint32_t tri;
		pt_vertex_of(&v, g);
		if (!pt_sample(&v, r, wi, w, &pdf) || !pt_next(c, &v, wi, c->dmin, &t, le, &tri))
			continue;
		pt_path_from(c, &v, r, le);
		float frac = 1.0f - t * t / d2c;
		for (int q = 0; q < 3 && frac > 0.0f; q++)
			out[q] += w[q] * frac * le[q];
	}
}

static void pt_residual_chunk(void *ud, size_t begin, size_t end)
{
	pt_points(ud, begin, end, pt_residual_point);
}

int lmi_pathtrace_residual(struct lmi_job *j, int rays, uint64_t seed, float *out)
{
	const struct lm_render_params *p = j->params;
	struct pt_ctx c = { .s = j->scene, .b = j->bvh, .g = j->gbuf,
			    .sky = p->sky ? p->sky : &j->scene->sky,
			    .eps = lm_surface_epsilon(j->scene), .paths = rays, .dmin = p->dmin,
			    .seed = seed, .acc = out };
	int rc = 0;
	if (pt_area_lights(&c) != 0) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
	}
	for (c.first = 0; !rc && rays > 0 && c.dmin > 0.0f && c.first < c.g->count;
	     c.first += PT_CHUNK) {
		size_t n = c.g->count - c.first < PT_CHUNK ? c.g->count - c.first : PT_CHUNK;
		lm_parallel_for(n, p->threads, pt_residual_chunk, &c);
		rc = lmi_job_poll(j);
	}
	free(c.atri);
	free(c.acdf);
	return rc;
}

/* One pass (lmi_job_pass_fn): `paths` paths from every gather point. */
static int pt_pass(void *ud, struct lmi_job *j, int pass, uint64_t seed, double f0, double f1)
{
	struct pt_ctx *c = ud;
	size_t count = c->g->count;
	int rc;
	c->seed = seed;
	for (c->first = 0; c->first < count; c->first += PT_CHUNK) {
		size_t n = count - c->first < PT_CHUNK ? count - c->first : PT_CHUNK;
		lm_parallel_for(n, j->params->threads, pt_chunk, c);
		double f = f0 + (f1 - f0) * (double)(c->first + n) / count;
		if ((rc = lmi_job_report(j, "columns", f)) != 0)
			return rc;
	}
	lm_gbuffer_resolve(c->g, c->acc, j->resolved);
	size_t npix = (size_t)c->g->width * c->g->height * 3;
	for (size_t k = 0; k < npix; k++)
		j->pass_sum[k] += j->resolved[k];
	lmi_job_error_pass(j, 1.0f);
	/* the oracle's accumulation is clear (scale 0): the image is the passes' mean */
	return lmi_job_publish(j, "columns", f1, 0.0f, pass, pass);
}

int lmi_method_pathtrace(struct lmi_job *j)
{
	const struct lm_render_params *p = j->params;
	struct pt_ctx c = { .s = j->scene, .b = j->bvh, .g = j->gbuf,
			    .sky = p->sky ? p->sky : &j->scene->sky,
			    .eps = lm_surface_epsilon(j->scene), .paths = p->paths };
	int rc;
	if (c.paths <= 0)
		c.paths = 1;
	c.acc = malloc(j->gbuf->count * 3 * sizeof(float));
	if (!c.acc || pt_area_lights(&c) != 0) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	if ((rc = lmi_job_device_acquire(j)) != 0 || (rc = lm_oracle_clear(j->oracle)) != 0)
		goto out;
	rc = lmi_job_passes(j, 0.05, pt_pass, &c, NULL);
out:
	free(c.acc);
	free(c.atri);
	free(c.acdf);
	return rc;
}
