/* gltf_write.c -- see gltf_write.h.
 *
 * DESIGN
 * The JSON document is built as it goes (jansson arrays for accessors,
 * bufferViews, meshes, nodes, ...); vertex and index data are appended to
 * one growable byte buffer (doubling), each bufferView starting on a 4-byte
 * boundary.  Writing dumps the JSON once and packs the two chunks.  Floats
 * are written in their shortest decimal form that reads back as the same
 * float, so files are small, readable and deterministic.
 */
#include "gltf_write.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

struct gltfw {
	json_t *accessors, *views, *meshes, *nodes, *materials, *lights, *cameras, *roots, *anims;
	json_t *extras; /* the scene's extras, or NULL */
	int used_strength;
	unsigned char *bin;
	size_t binlen, bincap;
};

struct gltfw *gltfw_create(void)
{
	struct gltfw *w = calloc(1, sizeof(*w));
	if (!w)
		return NULL;
	w->accessors = json_array();
	w->views = json_array();
	w->meshes = json_array();
	w->nodes = json_array();
	w->materials = json_array();
	w->lights = json_array();
	w->cameras = json_array();
	w->roots = json_array();
	w->anims = json_array();
	if (!w->accessors || !w->views || !w->meshes || !w->nodes || !w->materials || !w->lights ||
	    !w->cameras || !w->roots || !w->anims) {
		gltfw_destroy(w);
		return NULL;
	}
	return w;
}

void gltfw_destroy(struct gltfw *w)
{
	if (!w)
		return;
	json_decref(w->accessors);
	json_decref(w->views);
	json_decref(w->meshes);
	json_decref(w->nodes);
	json_decref(w->materials);
	json_decref(w->lights);
	json_decref(w->cameras);
	json_decref(w->roots);
	json_decref(w->anims);
	json_decref(w->extras);
	free(w->bin);
	free(w);
}

/* The shortest decimal that reads back as f, as a JSON real. */
static json_t *jfloat(float f)
{
	char buf[32];
	if (!isfinite(f) || f == 0)
		f = 0.0f; /* also turns -0 into 0 */
	for (int prec = 6; prec <= 9; prec++) {
		snprintf(buf, sizeof(buf), "%.*g", prec, (double)f);
		if (strtof(buf, NULL) == f)
			break;
	}
	return json_real(strtod(buf, NULL));
}

static json_t *jvec(const float *v, int n)
{
	json_t *a = json_array();
	for (int i = 0; i < n; i++)
		json_array_append_new(a, jfloat(v[i]));
	return a;
}

static int arr_index(json_t *arr)
{
	return (int)json_array_size(arr) - 1;
}

/* Appends len bytes (4-byte aligned start) and a bufferView over them;
 * returns the view index or -ENOMEM.  src NULL: the caller fills *dst. */
static int add_view(struct gltfw *w, const void *src, size_t len, int target, unsigned char **dst)
{
	size_t off = (w->binlen + 3) & ~(size_t)3;
	if (off + len > w->bincap) {
		size_t cap = w->bincap ? w->bincap : 1 << 16;
		while (cap < off + len)
			cap *= 2;
		unsigned char *nb = realloc(w->bin, cap);
		if (!nb)
			return -ENOMEM;
		w->bin = nb;
		w->bincap = cap;
	}
	memset(w->bin + w->binlen, 0, off - w->binlen);
	if (src)
		memcpy(w->bin + off, src, len);
	if (dst)
		*dst = w->bin + off;
	w->binlen = off + len;
	json_t *v = json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset", (json_int_t)off,
			      "byteLength", (json_int_t)len);
	if (!v)
		return -ENOMEM;
	if (target)
		json_object_set_new(v, "target", json_integer(target));
	json_array_append_new(w->views, v);
	return arr_index(w->views);
}

static int add_accessor(struct gltfw *w, int view, int ctype, size_t count, const char *type)
{
	json_t *a = json_pack("{s:i, s:i, s:I, s:s}", "bufferView", view, "componentType", ctype,
			      "count", (json_int_t)count, "type", type);
	if (!a)
		return -ENOMEM;
	json_array_append_new(w->accessors, a);
	return arr_index(w->accessors);
}

int gltfw_add_material(struct gltfw *w, const struct gltfw_material *m)
{
	float e = fmaxf(m->emission[0], fmaxf(m->emission[1], m->emission[2]));
	for (int c = 0; c < 3; c++)
		if (!isfinite(m->emission[c]) || m->emission[c] < 0 || !isfinite(m->base_color[c]))
			return -EINVAL;
	json_t *mat = json_object();
	float bc[4] = { m->base_color[0], m->base_color[1], m->base_color[2], 1 };
	json_t *pbr = json_object();
	json_object_set_new(pbr, "baseColorFactor", jvec(bc, 4));
	json_object_set_new(pbr, "metallicFactor", jfloat(m->metallic));
	json_object_set_new(pbr, "roughnessFactor", jfloat(m->roughness));
	if (m->name)
		json_object_set_new(mat, "name", json_string(m->name));
	json_object_set_new(mat, "pbrMetallicRoughness", pbr);
	if (e > 0) {
		float f[3];
		float scale = e > 1 ? e : 1;
		for (int c = 0; c < 3; c++)
			f[c] = m->emission[c] / scale;
		json_object_set_new(mat, "emissiveFactor", jvec(f, 3));
		if (e > 1) {
			json_object_set_new(mat, "extensions",
					    json_pack("{s:{s:o}}", "KHR_materials_emissive_strength",
						      "emissiveStrength", jfloat(scale)));
			w->used_strength = 1;
		}
	}
	json_array_append_new(w->materials, mat);
	return arr_index(w->materials);
}

int gltfw_add_mesh(struct gltfw *w, const struct gltfw_mesh *m)
{
	size_t nv = m->nverts;
	if (!m->positions || nv == 0 || nv > UINT32_MAX || (m->indices ? m->nindices % 3 : nv % 3) ||
	    (m->indices && m->nindices == 0) || m->material < GLTFW_NONE ||
	    m->material >= (int)json_array_size(w->materials))
		return -EINVAL;
	float lo[3] = { INFINITY, INFINITY, INFINITY }, hi[3] = { -INFINITY, -INFINITY, -INFINITY };
	for (size_t i = 0; i < nv; i++)
		for (int c = 0; c < 3; c++) {
			float p = m->positions[3 * i + c];
			if (!isfinite(p))
				return -EINVAL;
			lo[c] = fminf(lo[c], p);
			hi[c] = fmaxf(hi[c], p);
		}
	if (m->indices)
		for (size_t i = 0; i < m->nindices; i++)
			if (m->indices[i] >= nv)
				return -EINVAL;

	json_t *attrs = json_object();
	int v = add_view(w, m->positions, nv * 12, 34962, NULL);
	int a = v < 0 ? v : add_accessor(w, v, 5126, nv, "VEC3");
	if (a < 0)
		goto fail;
	json_t *acc = json_array_get(w->accessors, a);
	json_object_set_new(acc, "min", jvec(lo, 3));
	json_object_set_new(acc, "max", jvec(hi, 3));
	json_object_set_new(attrs, "POSITION", json_integer(a));
	if (m->normals) {
		v = add_view(w, m->normals, nv * 12, 34962, NULL);
		a = v < 0 ? v : add_accessor(w, v, 5126, nv, "VEC3");
		if (a < 0)
			goto fail;
		json_object_set_new(attrs, "NORMAL", json_integer(a));
	}
	if (m->uvs) {
		v = add_view(w, m->uvs, nv * 8, 34962, NULL);
		a = v < 0 ? v : add_accessor(w, v, 5126, nv, "VEC2");
		if (a < 0)
			goto fail;
		json_object_set_new(attrs, "TEXCOORD_0", json_integer(a));
	}
	json_t *prim = json_pack("{s:o, s:i}", "attributes", attrs, "mode", 4);
	attrs = NULL;
	if (!prim) {
		a = -ENOMEM;
		goto fail;
	}
	if (m->indices) {
		int small = nv <= 65536;
		unsigned char *dst = NULL;
		v = add_view(w, small ? NULL : m->indices, m->nindices * (small ? 2 : 4), 34963, &dst);
		if (v >= 0 && small)
			for (size_t i = 0; i < m->nindices; i++) {
				uint16_t u = (uint16_t)m->indices[i];
				memcpy(dst + 2 * i, &u, 2);
			}
		a = v < 0 ? v : add_accessor(w, v, small ? 5123 : 5125, m->nindices, "SCALAR");
		if (a < 0) {
			json_decref(prim);
			goto fail;
		}
		json_object_set_new(prim, "indices", json_integer(a));
	}
	if (m->material >= 0)
		json_object_set_new(prim, "material", json_integer(m->material));
	json_t *mesh = json_pack("{s:[o]}", "primitives", prim);
	if (!mesh)
		return -ENOMEM;
	if (m->name)
		json_object_set_new(mesh, "name", json_string(m->name));
	json_array_append_new(w->meshes, mesh);
	return arr_index(w->meshes);
fail:
	json_decref(attrs);
	return a;
}

int gltfw_add_node(struct gltfw *w, const struct gltfw_node *n)
{
	int nn = (int)json_array_size(w->nodes);
	if (n->parent < GLTFW_NONE || n->parent >= nn || n->mesh < GLTFW_NONE ||
	    n->mesh >= (int)json_array_size(w->meshes) || n->camera < GLTFW_NONE ||
	    n->camera >= (int)json_array_size(w->cameras) || n->light < GLTFW_NONE ||
	    n->light >= (int)json_array_size(w->lights))
		return -EINVAL;
	json_t *node = json_object();
	if (!node)
		return -ENOMEM;
	if (n->name)
		json_object_set_new(node, "name", json_string(n->name));
	if (n->mesh >= 0)
		json_object_set_new(node, "mesh", json_integer(n->mesh));
	if (n->camera >= 0)
		json_object_set_new(node, "camera", json_integer(n->camera));
	if (n->light >= 0)
		json_object_set_new(node, "extensions",
				    json_pack("{s:{s:i}}", "KHR_lights_punctual", "light", n->light));
	if (n->matrix) {
		json_object_set_new(node, "matrix", jvec(n->matrix, 16));
	} else {
		const float *t = n->translation, *r = n->rotation, *s = n->scale;
		if (t[0] || t[1] || t[2])
			json_object_set_new(node, "translation", jvec(t, 3));
		if (r[0] || r[1] || r[2] || r[3] != 1)
			json_object_set_new(node, "rotation", jvec(r, 4));
		if (s[0] != 1 || s[1] != 1 || s[2] != 1)
			json_object_set_new(node, "scale", jvec(s, 3));
	}
	json_array_append_new(w->nodes, node);
	if (n->parent >= 0) {
		json_t *p = json_array_get(w->nodes, n->parent);
		json_t *ch = json_object_get(p, "children");
		if (!ch) {
			ch = json_array();
			json_object_set_new(p, "children", ch);
		}
		json_array_append_new(ch, json_integer(nn));
	} else {
		json_array_append_new(w->roots, json_integer(nn));
	}
	return nn;
}

int gltfw_add_mesh_node(struct gltfw *w, const struct gltfw_mesh *m)
{
	int mesh = gltfw_add_mesh(w, m);
	if (mesh < 0)
		return mesh;
	struct gltfw_node n = GLTFW_NODE_INIT;
	n.name = m->name;
	n.mesh = mesh;
	return gltfw_add_node(w, &n);
}

static void norm3(float *v)
{
	float l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	if (l > 0)
		for (int i = 0; i < 3; i++)
			v[i] /= l;
}

static void cross3(const float *a, const float *b, float *o)
{
	o[0] = a[1] * b[2] - a[2] * b[1];
	o[1] = a[2] * b[0] - a[0] * b[2];
	o[2] = a[0] * b[1] - a[1] * b[0];
}

/* Quaternion (x, y, z, w) of the rotation whose columns are X, Y, Z. */
static void quat_from_axes(const float *X, const float *Y, const float *Z, float q[4])
{
	float m00 = X[0], m10 = X[1], m20 = X[2];
	float m01 = Y[0], m11 = Y[1], m21 = Y[2];
	float m02 = Z[0], m12 = Z[1], m22 = Z[2];
	float tr = m00 + m11 + m22;
	if (tr > 0) {
		float s = sqrtf(tr + 1) * 2;
		q[3] = 0.25f * s;
		q[0] = (m21 - m12) / s;
		q[1] = (m02 - m20) / s;
		q[2] = (m10 - m01) / s;
	} else if (m00 > m11 && m00 > m22) {
		float s = sqrtf(1 + m00 - m11 - m22) * 2;
		q[3] = (m21 - m12) / s;
		q[0] = 0.25f * s;
		q[1] = (m01 + m10) / s;
		q[2] = (m02 + m20) / s;
	} else if (m11 > m22) {
		float s = sqrtf(1 + m11 - m00 - m22) * 2;
		q[3] = (m02 - m20) / s;
		q[0] = (m01 + m10) / s;
		q[1] = 0.25f * s;
		q[2] = (m12 + m21) / s;
	} else {
		float s = sqrtf(1 + m22 - m00 - m11) * 2;
		q[3] = (m10 - m01) / s;
		q[0] = (m02 + m20) / s;
		q[1] = (m12 + m21) / s;
		q[2] = 0.25f * s;
	}
	float l = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
	for (int i = 0; i < 4; i++)
		q[i] /= l;
}

/* Rotation taking -Z to forward, +Y as close to up as possible. */
static int look_rotation(const float *forward, const float *up_hint, float q[4])
{
	float f[3] = { forward[0], forward[1], forward[2] }, up[3], X[3], Y[3], Z[3];
	norm3(f);
	if (!(f[0] * f[0] + f[1] * f[1] + f[2] * f[2] > 0.5f))
		return -EINVAL;
	if (up_hint && up_hint[0] * up_hint[0] + up_hint[1] * up_hint[1] + up_hint[2] * up_hint[2] > 0) {
		memcpy(up, up_hint, sizeof(up));
	} else {
		up[0] = 0, up[1] = 1, up[2] = 0;
	}
	norm3(up);
	if (fabsf(f[0] * up[0] + f[1] * up[1] + f[2] * up[2]) > 0.999f) {
		float alt[3] = { 1, 0, 0 };
		if (fabsf(f[0]) > 0.9f)
			alt[0] = 0, alt[2] = 1;
		memcpy(up, alt, sizeof(up));
	}
	cross3(f, up, X);
	norm3(X);
	cross3(X, f, Y);
	for (int i = 0; i < 3; i++)
		Z[i] = -f[i];
	quat_from_axes(X, Y, Z, q);
	return 0;
}

int gltfw_add_light(struct gltfw *w, const struct gltfw_light *l)
{
	static const char *types[] = { "point", "spot", "directional" };
	if ((unsigned)l->type > GLTFW_DIRECTIONAL || !isfinite(l->intensity))
		return -EINVAL;
	json_t *lj = json_pack("{s:s, s:o, s:o}", "type", types[l->type], "color", jvec(l->color, 3),
			       "intensity", jfloat(l->intensity));
	if (!lj)
		return -ENOMEM;
	if (l->name)
		json_object_set_new(lj, "name", json_string(l->name));
	if (l->type == GLTFW_SPOT) {
		float inner = l->inner_cone, outer = l->outer_cone;
		if (inner == 0 && outer == 0)
			outer = (float)(M_PI / 4);
		json_object_set_new(lj, "spot", json_pack("{s:o, s:o}", "innerConeAngle", jfloat(inner),
							  "outerConeAngle", jfloat(outer)));
	}
	struct gltfw_node n = GLTFW_NODE_INIT;
	n.name = l->name;
	memcpy(n.translation, l->position, sizeof(n.translation));
	if (l->type != GLTFW_POINT && look_rotation(l->direction, NULL, n.rotation) < 0) {
		json_decref(lj);
		return -EINVAL;
	}
	json_array_append_new(w->lights, lj);
	n.light = arr_index(w->lights);
	int r = gltfw_add_node(w, &n);
	if (r < 0)
		json_array_remove(w->lights, (size_t)n.light);
	return r;
}

int gltfw_add_camera(struct gltfw *w, const struct gltfw_camera *c)
{
	float f[3] = { c->target[0] - c->eye[0], c->target[1] - c->eye[1], c->target[2] - c->eye[2] };
	struct gltfw_node n = GLTFW_NODE_INIT;
	if (!(c->yfov > 0 && c->yfov < 3.14f) || look_rotation(f, c->up, n.rotation) < 0)
		return -EINVAL;
	json_t *persp = json_pack("{s:o, s:o}", "yfov", jfloat(c->yfov), "znear",
				  jfloat(c->znear > 0 ? c->znear : 0.01f));
	if (c->aspect > 0)
		json_object_set_new(persp, "aspectRatio", jfloat(c->aspect));
	json_t *cj = json_pack("{s:s, s:o}", "type", "perspective", "perspective", persp);
	if (!cj)
		return -ENOMEM;
	if (c->name)
		json_object_set_new(cj, "name", json_string(c->name));
	json_array_append_new(w->cameras, cj);
	n.name = c->name;
	n.camera = arr_index(w->cameras);
	memcpy(n.translation, c->eye, sizeof(n.translation));
	int r = gltfw_add_node(w, &n);
	if (r < 0)
		json_array_remove(w->cameras, (size_t)n.camera);
	return r;
}

int gltfw_set_extras(struct gltfw *w, const struct gltfw_extras *x)
{
	json_t *lx = json_object();
	if (!lx)
		return -ENOMEM;
	if (x->has_sun)
		json_object_set_new(lx, "sun", json_pack("{s:o, s:o}", "direction", jvec(x->sun_direction, 3),
							 "irradiance", jvec(x->sun_irradiance, 3)));
	if (x->has_sky)
		json_object_set_new(lx, "sky", json_pack("{s:o}", "radiance", jvec(x->sky_radiance, 3)));
	if (x->exposure != 0)
		json_object_set_new(lx, "exposure", jfloat(x->exposure));
	if (x->dmin > 0)
		json_object_set_new(lx, "dmin", jfloat(x->dmin));
	if (x->frames > 0 && x->sun_path) {
		json_t *path = json_array();
		for (int f = 0; f < x->frames; f++)
			json_array_append_new(path, jvec(x->sun_path + 3 * f, 3));
		json_object_set_new(lx, "frames", json_integer(x->frames));
		json_object_set_new(lx, "sun_path", path);
	}
	json_decref(w->extras);
	w->extras = json_pack("{s:o}", "lumatrix", lx);
	return w->extras ? 0 : -ENOMEM;
}

int gltfw_look_rotation(const float direction[3], float q[4])
{
	return look_rotation(direction, NULL, q);
}

int gltfw_add_animation(struct gltfw *w, const char *name, const struct gltfw_channel *ch,
			size_t nch)
{
	json_t *samplers = json_array(), *channels = json_array();
	int rc = -ENOMEM;
	if (!samplers || !channels)
		goto fail;
	for (size_t c = 0; c < nch; c++) {
		int ncomp = !strcmp(ch[c].path, "rotation") ? 4 : 3;
		if ((strcmp(ch[c].path, "translation") && strcmp(ch[c].path, "rotation") &&
		     strcmp(ch[c].path, "scale")) || ch[c].ntimes == 0 || ch[c].node < 0 ||
		    ch[c].node >= (int)json_array_size(w->nodes)) {
			rc = -EINVAL;
			goto fail;
		}
		int v = add_view(w, ch[c].times, ch[c].ntimes * 4, 0, NULL);
		int ti = v < 0 ? v : add_accessor(w, v, 5126, ch[c].ntimes, "SCALAR");
		if (ti < 0) {
			rc = ti;
			goto fail;
		}
		json_t *acc = json_array_get(w->accessors, ti); /* input accessors need min/max */
		json_object_set_new(acc, "min", json_pack("[o]", jfloat(ch[c].times[0])));
		json_object_set_new(acc, "max", json_pack("[o]", jfloat(ch[c].times[ch[c].ntimes - 1])));
		v = add_view(w, ch[c].values, ch[c].ntimes * 4 * ncomp, 0, NULL);
		int vi = v < 0 ? v : add_accessor(w, v, 5126, ch[c].ntimes, ncomp == 4 ? "VEC4" : "VEC3");
		if (vi < 0) {
			rc = vi;
			goto fail;
		}
		json_array_append_new(samplers, json_pack("{s:i, s:i, s:s}", "input", ti, "output", vi,
							  "interpolation", "LINEAR"));
		json_array_append_new(channels, json_pack("{s:i, s:{s:i, s:s}}", "sampler", (int)c,
							  "target", "node", ch[c].node, "path", ch[c].path));
	}
	json_t *a = json_pack("{s:o, s:o}", "samplers", samplers, "channels", channels);
	if (!a)
		return -ENOMEM;
	if (name)
		json_object_set_new(a, "name", json_string(name));
	json_array_append_new(w->anims, a);
	return arr_index(w->anims);
fail:
	json_decref(samplers);
	json_decref(channels);
	return rc;
}

int gltfw_pack_glb(const char *json, size_t jsonlen, const void *bin, size_t binlen, void **out,
		   size_t *outlen)
{
	size_t jpad = (jsonlen + 3) & ~(size_t)3, bpad = (binlen + 3) & ~(size_t)3;
	size_t total = 12 + 8 + jpad + (binlen ? 8 + bpad : 0);
	if (total > UINT32_MAX)
		return -EINVAL;
	unsigned char *p = malloc(total);
	if (!p)
		return -ENOMEM;
	uint32_t h[5] = { 0x46546C67u, 2, (uint32_t)total, (uint32_t)jpad, 0x4E4F534Au };
	memcpy(p, h, 20);
	memcpy(p + 20, json, jsonlen);
	memset(p + 20 + jsonlen, ' ', jpad - jsonlen);
	if (binlen) {
		uint32_t c[2] = { (uint32_t)bpad, 0x004E4942u };
		unsigned char *b = p + 20 + jpad;
		memcpy(b, c, 8);
		memcpy(b + 8, bin, binlen);
		memset(b + 8 + binlen, 0, bpad - binlen);
	}
	*out = p;
	*outlen = total;
	return 0;
}

int gltfw_write_memory(struct gltfw *w, void **data, size_t *len, char *err, size_t errlen)
{
	json_t *root = json_object();
	json_t *scene = json_pack("{s:O}", "nodes", w->roots);
	int rc = -ENOMEM;
	char *text = NULL;
	if (!root || !scene)
		goto out;
	json_object_set_new(root, "asset", json_pack("{s:s, s:s}", "version", "2.0", "generator",
						     "lumatrix gltf_write"));
	json_t *used = json_array();
	if (json_array_size(w->lights))
		json_array_append_new(used, json_string("KHR_lights_punctual"));
	if (w->used_strength)
		json_array_append_new(used, json_string("KHR_materials_emissive_strength"));
	if (json_array_size(used))
		json_object_set_new(root, "extensionsUsed", used);
	else
		json_decref(used);
	json_object_set_new(root, "scene", json_integer(0));
	if (w->extras)
		json_object_set(scene, "extras", w->extras);
	json_object_set_new(root, "scenes", json_pack("[O]", scene));
	json_object_set(root, "nodes", w->nodes);
	if (json_array_size(w->meshes))
		json_object_set(root, "meshes", w->meshes);
	if (json_array_size(w->materials))
		json_object_set(root, "materials", w->materials);
	if (json_array_size(w->cameras))
		json_object_set(root, "cameras", w->cameras);
	if (json_array_size(w->anims))
		json_object_set(root, "animations", w->anims);
	if (json_array_size(w->lights))
		json_object_set_new(root, "extensions",
				    json_pack("{s:{s:O}}", "KHR_lights_punctual", "lights", w->lights));
	if (w->binlen) {
		json_object_set(root, "accessors", w->accessors);
		json_object_set(root, "bufferViews", w->views);
		json_object_set_new(root, "buffers",
				    json_pack("[{s:I}]", "byteLength", (json_int_t)w->binlen));
	}
	text = json_dumps(root, JSON_COMPACT | JSON_REAL_PRECISION(9));
	if (!text)
		goto out;
	rc = gltfw_pack_glb(text, strlen(text), w->bin, w->binlen, data, len);
out:
	if (rc < 0 && err && errlen)
		snprintf(err, errlen, "glTF writer: out of memory or invalid data (code %d)", rc);
	free(text);
	json_decref(scene);
	json_decref(root);
	return rc;
}

int gltfw_write_file(struct gltfw *w, const char *path, char *err, size_t errlen)
{
	void *data = NULL;
	size_t len = 0;
	int rc = gltfw_write_memory(w, &data, &len, err, errlen);
	if (rc < 0)
		return rc;
	char tmp[4096];
	snprintf(tmp, sizeof(tmp), "%s.tmp%ld", path, (long)getpid());
	FILE *f = fopen(tmp, "wb");
	if (!f) {
		rc = -errno;
		if (err && errlen)
			snprintf(err, errlen, "%s: %s", tmp, strerror(errno));
		goto out;
	}
	size_t wrote = fwrite(data, 1, len, f);
	if (fclose(f) != 0 || wrote != len) {
		rc = -EIO;
		if (err && errlen)
			snprintf(err, errlen, "%s: write error", tmp);
		unlink(tmp);
		goto out;
	}
	if (rename(tmp, path) != 0) {
		rc = -errno;
		if (err && errlen)
			snprintf(err, errlen, "cannot rename %s to %s: %s", tmp, path, strerror(errno));
		unlink(tmp);
	}
out:
	free(data);
	return rc;
}
