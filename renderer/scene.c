/* scene.c -- the scene struct and its finishing step, the default camera
 * and lights of scene.h (per-triangle queries: scene_tri.c; generated
 * tangents: scene_tangents.c; the built-in scene library and
 * lm_scene_open: scene_library.c).
 *
 * DESIGN
 * The glTF loader (scene_gltf.cc) fills a struct lm_scene and calls lm_scene_finish.
 * A scene is immutable once finished, so every query here may be called
 * from any number of threads.
 *
 * Rules fixed here:
 *  - default camera (no camera in the file): lm_scene_default_camera, the
 *    view a model viewer opens on: from above and to the front right
 *    (+X +Y +Z of the bounds' centre), up +Y, yfov 45 degrees, as close
 *    as the bounds' eight corners allow with a margin;
 *  - default clamping distance: the scene's dmin when > 0, else 1/100 of
 *    the bounds' diagonal.
 */
#include "scene.h"
#include "anim.h"
#include "texture.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void lm_scene_free(struct lm_scene *s)
{
	if (!s)
		return;
	free(s->positions);
	free(s->normals);
	free(s->uvs);
	free(s->uvs1);
	free(s->colors);
	free(s->tangents);
	free(s->indices);
	free(s->tri_material);
	free(s->materials);
	if (s->textures)
		for (size_t i = 0; i < s->ntextures; i++)
			lm_texture_release(&s->textures[i]);
	free(s->textures);
	free(s->lights);
	free(s->emissive_tris);
	free(s->cameras);
	lm_anim_free(s->anim);
	free(s);
}

void lm_texref_init(struct lm_texref *r)
{
	memset(r, 0, sizeof(*r));
	r->index = -1;
	r->mip = 2;
	r->xf[0] = r->xf[4] = 1.0f;
	r->scale = 1.0f;
}

/* A texref left zeroed (a material built by hand with memset) is none. */
static void texref_fix(struct lm_texref *r, size_t ntex)
{
	static const float zero[6];
	if (!memcmp(r->xf, zero, sizeof(zero)))
		lm_texref_init(r);
	if (r->index >= 0 && (size_t)r->index >= ntex)
		r->index = -1;
}


/* Texture references checked, mipmaps built, tangents generated where a
 * normal map needs them.  Returns 0 or -ENOMEM with err set. */
static int finish_materials(struct lm_scene *s, char *err, size_t errlen)
{
	int normal_set = -1;
	for (size_t i = 0; i < s->nmaterials; i++) {
		struct lm_material *m = &s->materials[i];
		texref_fix(&m->base, s->ntextures);
		texref_fix(&m->mr, s->ntextures);
		texref_fix(&m->normal, s->ntextures);
		texref_fix(&m->emission, s->ntextures);
		if (m->base.index < 0 && m->base_texture >= 0 && (size_t)m->base_texture < s->ntextures)
			m->base.index = m->base_texture;
		m->base_texture = m->base.index;
		if (m->normal.index >= 0 && normal_set < 0)
			normal_set = m->normal.texcoord;
	}
	for (size_t i = 0; i < s->ntextures; i++)
		if (lm_texture_mipmaps(&s->textures[i]) != 0) {
			lm_seterr(err, errlen, "out of memory (texture %zu mipmaps)", i);
			return -ENOMEM;
		}
	if (normal_set >= 0) {
		if (!s->tangents && !(s->tangents = calloc(s->nverts * 4, sizeof(float)))) {
			lm_seterr(err, errlen, "out of memory (tangents)");
			return -ENOMEM;
		}
		lm_scene_generate_tangents_for(s, normal_set);
	}
	return 0;
}

static int material_emits(const struct lm_material *m)
{
	return m->emissive[0] > 0 || m->emissive[1] > 0 || m->emissive[2] > 0;
}

int lm_scene_finish(struct lm_scene *s, char *err, size_t errlen)
{
	if (!s || s->ntris == 0 || !s->indices || !s->positions) {
		lm_seterr(err, errlen, "scene has no triangles");
		return -EINVAL;
	}
	if (s->nmaterials == 0 || !s->materials) {
		lm_seterr(err, errlen, "scene has no materials (at least one is required)");
		return -EINVAL;
	}
	float lo[3] = { INFINITY, INFINITY, INFINITY }, hi[3] = { -INFINITY, -INFINITY, -INFINITY };
	for (size_t i = 0; i < s->nverts; i++) {
		const float *p = s->positions + 3 * i;
		for (int c = 0; c < 3; c++) {
			if (!isfinite(p[c])) {
				lm_seterr(err, errlen, "vertex %zu has a non-finite position", i);
				return -EINVAL;
			}
			lo[c] = fminf(lo[c], p[c]);
			hi[c] = fmaxf(hi[c], p[c]);
		}
	}
	size_t nemit = 0;
	for (size_t t = 0; t < s->ntris; t++) {
		for (int k = 0; k < 3; k++)
			if (s->indices[3 * t + k] >= s->nverts) {
				lm_seterr(err, errlen, "triangle %zu: vertex index %u out of range (%zu vertices)",
					  t, s->indices[3 * t + k], s->nverts);
				return -EINVAL;
			}
		uint32_t m = s->tri_material ? s->tri_material[t] : 0;
		if (m >= s->nmaterials) {
			lm_seterr(err, errlen, "triangle %zu: material %u out of range", t, m);
			return -EINVAL;
		}
		nemit += material_emits(&s->materials[m]);
	}
	memcpy(s->bounds_min, lo, sizeof(lo));
	memcpy(s->bounds_max, hi, sizeof(hi));
	if (finish_materials(s, err, errlen) != 0)
		return -ENOMEM;

	free(s->emissive_tris);
	s->emissive_tris = NULL;
	s->nemissive = 0;
	if (nemit) {
		s->emissive_tris = malloc(nemit * sizeof(uint32_t));
		if (!s->emissive_tris) {
			lm_seterr(err, errlen, "out of memory (emissive triangle list)");
			return -ENOMEM;
		}
		for (size_t t = 0; t < s->ntris; t++)
			if (material_emits(&s->materials[s->tri_material ? s->tri_material[t] : 0]))
				s->emissive_tris[s->nemissive++] = (uint32_t)t;
	}

	if (!s->has_camera) {
		lm_scene_default_camera(s, &s->camera);
		s->has_camera = 1;
		s->camera_default = 1;
		s->camera_index = -1;
	}
	return 0;
}

/* The default view's direction from the bounds' centre towards the eye:
 * azimuth 35 degrees from +Z towards +X (the front stays the larger
 * face), elevation 30 degrees; and the part of the half field of view the
 * bounds may fill (0.85: a margin of about 15 % on each side). */
#define LM_VIEW_AZIMUTH 35.0
#define LM_VIEW_ELEVATION 30.0
#define LM_VIEW_FILL 0.85

void lm_scene_default_camera(const struct lm_scene *s, struct lm_camera *cam)
{
	const double az = LM_VIEW_AZIMUTH * M_PI / 180, el = LM_VIEW_ELEVATION * M_PI / 180;
	float c[3], back[3] = { (float)(sin(az) * cos(el)), (float)sin(el),
				(float)(cos(az) * cos(el)) };
	float fwd[3], right[3], up[3], y[3] = { 0, 1, 0 };
	memset(cam, 0, sizeof(*cam)); /* perspective, no name */
	for (int i = 0; i < 3; i++) {
		c[i] = 0.5f * (s->bounds_min[i] + s->bounds_max[i]);
		fwd[i] = -back[i];
	}
	lm_cross(fwd, y, right);
	lm_normalize(right);
	lm_cross(right, fwd, up);
	cam->yfov = (float)(M_PI / 4);
	/* Each corner p, relative to the centre, at depth D + z in front of
	 * an eye D back from it, stays within the filled half-angle t
	 * horizontally and vertically (an aspect of 1: wider images keep
	 * more margin at the sides): |x|, |y| <= t (D + z), so
	 * D >= max(|x|, |y|) / t - z. */
	double t = tan(0.5 * cam->yfov) * LM_VIEW_FILL, d = 0, r = 0.5 * lm_scene_diagonal(s);
	for (int k = 0; k < 8; k++) {
		float p[3];
		for (int i = 0; i < 3; i++)
			p[i] = ((k >> i) & 1 ? s->bounds_max[i] : s->bounds_min[i]) - c[i];
		double x = fabs(lm_dot(p, right)), yy = fabs(lm_dot(p, up)), z = lm_dot(p, fwd);
		d = fmax(d, fmax(x, yy) / t - z);
	}
	if (!(d > 0) || !isfinite(d)) /* an empty or degenerate box: a unit distance */
		d = r > 0 ? 2 * r : 1;
	d = fmax(d, 1.05 * r); /* the eye outside the bounding sphere, so nothing is behind it */
	for (int i = 0; i < 3; i++) {
		cam->eye[i] = c[i] + (float)d * back[i];
		cam->forward[i] = fwd[i];
		cam->up[i] = up[i];
	}
}

const struct lm_camera *lm_scene_pick_camera(const struct lm_scene *s, int pick)
{
	if (s->cameras && pick >= 1 && (size_t)pick <= s->ncameras)
		return &s->cameras[pick - 1];
	return &s->camera;
}

int lm_scene_find_camera(const struct lm_scene *s, const char *sel, int *pick, char *err,
			 size_t errlen)
{
	*pick = 0;
	if (!sel || !*sel || !strcmp(sel, "auto")) {
		*pick = s->ncameras ? 1 : 0;
		return 0;
	}
	char *end;
	long k = strtol(sel, &end, 10);
	if (end != sel && !*end) {
		if (k >= 0 && (size_t)k < s->ncameras) {
			*pick = (int)k + 1;
			return 0;
		}
	} else {
		for (size_t i = 0; i < s->ncameras; i++)
			if (!strcmp(s->cameras[i].name, sel)) {
				*pick = (int)i + 1;
				return 0;
			}
	}
	char list[256] = "";
	size_t n = 0;
	for (size_t i = 0; i < s->ncameras && n < sizeof(list) - 1; i++)
		n += (size_t)snprintf(list + n, sizeof(list) - n, "%s%zu \"%.40s\"", i ? ", " : "", i,
				      s->cameras[i].name);
	if (n >= sizeof(list))
		n = sizeof(list) - 1;
	lm_seterr(err, errlen, "camera: no camera '%.64s' in the scene (%s%s)", sel,
		  s->ncameras ? "its cameras: " : "it has none; auto takes the default view",
		  list);
	return -EINVAL;
}

float lm_scene_diagonal(const struct lm_scene *s)
{
	float d[3];
	for (int i = 0; i < 3; i++)
		d[i] = s->bounds_max[i] - s->bounds_min[i];
	return sqrtf(lm_dot(d, d));
}

/* What an animation keeps beside the rest scene (lm_anim_free's arrays). */
static size_t anim_bytes(const struct lm_anim *a)
{
	size_t b = sizeof(*a) + a->nnodes * sizeof(*a->nodes) +
		   a->nchannels * sizeof(*a->channels) + a->nmeshes * sizeof(*a->meshes);
	for (size_t i = 0; i < a->nnodes; i++)
		b += a->nodes[i].weights ? (size_t)(a->nodes[i].nweights + 1) * sizeof(float) : 0;
	for (size_t i = 0; i < a->nchannels; i++) {
		const struct lm_anim_sampler *sm = &a->channels[i].s;
		b += sm->nkeys * sizeof(float) *
		     (1 + (size_t)sm->ncomp * (sm->interp == LM_ANIM_CUBIC ? 3 : 1));
	}
	for (size_t i = 0; i < a->nmeshes; i++) {
		const struct lm_anim_mesh *m = &a->meshes[i];
		size_t per_target = (m->dpos ? 3 : 0) + (m->dnrm ? 3 : 0) + (m->dtan ? 3 : 0);
		b += m->vcount * sizeof(float) *
		     ((m->pos ? 3 : 0) + (m->nrm ? 3 : 0) + (m->tan ? 4 : 0) +
		      (size_t)m->ntargets * per_target);
		b += (size_t)m->njoints * (sizeof(int) + 16 * sizeof(float));
		if (m->vjoint)
			b += m->vcount * LM_ANIM_INFLUENCES * (sizeof(uint32_t) + sizeof(float));
	}
	return b + (a->sun_path ? (size_t)a->frames * 3 * sizeof(float) : 0);
}

size_t lm_scene_bytes(const struct lm_scene *sc)
{
	size_t b = sizeof(*sc) + sc->nverts * 8 * sizeof(float) + sc->ntris * 4 * sizeof(uint32_t) +
		   sc->nmaterials * sizeof(struct lm_material) +
		   sc->nlights * sizeof(struct lm_light) + sc->nemissive * sizeof(uint32_t);
	/* the material attributes where present: TEXCOORD_1, COLOR_0, tangents */
	b += sc->nverts * sizeof(float) * ((sc->uvs1 ? 2 : 0) + (sc->colors ? 4 : 0) +
					   (sc->tangents ? 4 : 0));
	/* each texture and its mip levels (a third more) */
	for (size_t i = 0; i < sc->ntextures; i++)
		b += (size_t)sc->textures[i].width * sc->textures[i].height * 4 * 4 / 3;
	if (sc->anim)
		b += anim_bytes(sc->anim);
	return b + sc->ntris * 64; /* Embree BVH: roughly 64 bytes a triangle */
}

float lm_scene_default_dmin(const struct lm_scene *s)
{
	if (s->dmin > 0)
		return s->dmin;
	return 0.01f * lm_scene_diagonal(s);
}

static int positive3(const float v[3])
{
	return v[0] > 0.0f || v[1] > 0.0f || v[2] > 0.0f;
}

int lm_scene_has_light(const struct lm_scene *s, const struct lm_sky *sky)
{
	if (!sky)
		sky = &s->sky;
	return s->nlights > 0 || s->nemissive > 0 ||
	       (sky->has_sun && positive3(sky->sun_irradiance)) ||
	       (sky->has_sky && positive3(sky->sky_radiance));
}

void lm_scene_default_sky(const struct lm_scene *s, struct lm_sky *out)
{
	const struct lm_camera *c = &s->camera;
	float fwd[3], right[3], up[3], d[3];
	memcpy(fwd, c->forward, sizeof(fwd));
	lm_normalize(fwd);
	lm_cross(fwd, c->up, right);
	if (!(lm_dot(right, right) > 1e-12f)) /* degenerate camera: the sun straight up */
		right[0] = 1, right[1] = right[2] = 0;
	lm_normalize(right);
	lm_cross(right, fwd, up);
	for (int k = 0; k < 3; k++)
		d[k] = up[k] - 0.5f * fwd[k] - 0.4f * right[k];
	if (!(lm_dot(d, d) > 1e-12f))
		d[0] = 0, d[1] = 1, d[2] = 0;
	lm_normalize(d);
	memset(out, 0, sizeof(*out));
	out->has_sun = out->has_sky = 1;
	memcpy(out->sun_direction, d, sizeof(d));
	out->sun_irradiance[0] = 3.0f, out->sun_irradiance[1] = 3.0f, out->sun_irradiance[2] = 2.8f;
	out->sky_radiance[0] = 0.3f, out->sky_radiance[1] = 0.35f, out->sky_radiance[2] = 0.45f;
}

const char *lm_default_light_name(int mode)
{
	return mode == LM_DEFAULT_LIGHT_ON ? "on" : mode == LM_DEFAULT_LIGHT_OFF ? "off" : "auto";
}

int lm_default_light_parse(const char *s)
{
	return !strcmp(s, "auto") ? LM_DEFAULT_LIGHT_AUTO
	       : !strcmp(s, "on") ? LM_DEFAULT_LIGHT_ON
	       : !strcmp(s, "off") ? LM_DEFAULT_LIGHT_OFF
				   : -1;
}

double lm_scene_emissive_power(const struct lm_scene *s, double *area_out)
{
	double p = 0, a = 0;
	for (size_t i = 0; i < s->nemissive; i++) {
		uint32_t t = s->emissive_tris[i];
		const struct lm_material *m = &s->materials[s->tri_material ? s->tri_material[t] : 0];
		float n[3];
		double area = lm_scene_tri_geometry(s, t, n);
		p += M_PI * area * (m->emissive[0] + m->emissive[1] + m->emissive[2]) / 3.0;
		a += area;
	}
	if (area_out)
		*area_out = a;
	return p;
}

double lm_scene_default_sun_power(const struct lm_scene *s)
{
	struct lm_sky d;
	lm_scene_default_sky(s, &d);
	double r = 0.5 * lm_scene_diagonal(s);
	return (d.sun_irradiance[0] + d.sun_irradiance[1] + d.sun_irradiance[2]) / 3.0 * M_PI * r *
	       r;
}

int lm_scene_default_light(const struct lm_scene *s, const struct lm_sky *sky, int mode,
			   const char **why)
{
	const char *w = NULL;
	if (!sky)
		sky = &s->sky;
	int punctual = s->nlights > 0 || (sky->has_sun && positive3(sky->sun_irradiance)) ||
		       (sky->has_sky && positive3(sky->sky_radiance));
	if (mode == LM_DEFAULT_LIGHT_ON)
		w = "asked for (default_light on)";
	else if (mode == LM_DEFAULT_LIGHT_OFF || punctual)
		w = NULL;
	else if (!s->nemissive)
		w = "the scene has no light";
	else {
		struct lm_sky d;
		double area, p = lm_scene_emissive_power(s, &area);
		lm_scene_default_sky(s, &d);
		double white = (d.sun_irradiance[0] + d.sun_irradiance[1] + d.sun_irradiance[2]) /
			       (3.0 * M_PI);
		if (area > 0 && p / (M_PI * area) < LM_WEAK_EMISSIVE_RADIANCE * white &&
		    p < LM_WEAK_EMISSIVE_POWER * lm_scene_default_sun_power(s))
			w = "the scene's only light is weak emissive surfaces";
	}
	if (why)
		*why = w;
	return w != NULL;
}

/* ---- the built-in library ---- */
