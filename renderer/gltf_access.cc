/* gltf_access.cc -- glTF accessors read and checked (see gltf_local.hh):
 * component types, views of a bufferView checked against its buffer,
 * dense and sparse float reads; and the loader's messages (fmt).
 *
 * Every accessor is checked before use: it exists, its bufferView lies
 * inside its buffer, count * stride lies inside the bufferView.  Sparse
 * accessors are read (read_floats: the base view or zeros, then the
 * substitutions, their indices increasing and below the count) for
 * animation samplers and morph targets only; elsewhere they are refused.
 */
#include "gltf_local.hh"

#include <algorithm>
#include <cstdarg>
#include <cmath>
#include <cstring>

extern "C" {
#include "util.h"
}

namespace lm_gltf {

/* The loader's messages (gltf_local.hh): here, in the leaf every step
 * uses, so that no step calls back into scene_gltf.cc. */
std::string fmt(const char *f, ...)
{
	char buf[512];
	va_list ap;
	va_start(ap, f);
	vsnprintf(buf, sizeof(buf), f, ap);
	va_end(ap);
	return buf;
}

static int comp_size(int ctype)
{
	switch (ctype) {
	case TINYGLTF_COMPONENT_TYPE_BYTE:
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
		return 1;
	case TINYGLTF_COMPONENT_TYPE_SHORT:
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
		return 2;
	case TINYGLTF_COMPONENT_TYPE_INT:
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
	case TINYGLTF_COMPONENT_TYPE_FLOAT:
		return 4;
	default:
		return 0;
	}
}

static int type_comps(int type)
{
	switch (type) {
	case TINYGLTF_TYPE_SCALAR: return 1;
	case TINYGLTF_TYPE_VEC2: return 2;
	case TINYGLTF_TYPE_VEC3: return 3;
	case TINYGLTF_TYPE_VEC4: return 4;
	case TINYGLTF_TYPE_MAT2: return 4;
	case TINYGLTF_TYPE_MAT3: return 9;
	case TINYGLTF_TYPE_MAT4: return 16;
	default: return 0;
	}
}

/* Component c of element i as a float (normalised integers mapped to
 * [0,1] / [-1,1] when the accessor says so). */
float view_get(const view &v, size_t i, int c)
{
	const unsigned char *p = v.base + i * v.stride;
	switch (v.ctype) {
	case TINYGLTF_COMPONENT_TYPE_FLOAT: {
		float f;
		memcpy(&f, p + 4 * c, 4);
		return f;
	}
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
		float f = p[c];
		return v.normalized ? f / 255.0f : f;
	}
	case TINYGLTF_COMPONENT_TYPE_BYTE: {
		float f = (signed char)p[c];
		return v.normalized ? std::fmax(f / 127.0f, -1.0f) : f;
	}
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
		uint16_t u;
		memcpy(&u, p + 2 * c, 2);
		return v.normalized ? u / 65535.0f : (float)u;
	}
	case TINYGLTF_COMPONENT_TYPE_SHORT: {
		int16_t s;
		memcpy(&s, p + 2 * c, 2);
		return v.normalized ? std::fmax(s / 32767.0f, -1.0f) : (float)s;
	}
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
		uint32_t u;
		memcpy(&u, p + 4 * c, 4);
		return (float)u;
	}
	case TINYGLTF_COMPONENT_TYPE_INT: {
		int32_t s;
		memcpy(&s, p + 4 * c, 4);
		return (float)s;
	}
	}
	return 0;
}

uint32_t view_index(const view &v, size_t i)
{
	const unsigned char *p = v.base + i * v.stride;
	switch (v.ctype) {
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
		return p[0];
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
		uint16_t u;
		memcpy(&u, p, 2);
		return u;
	}
	default: {
		uint32_t u;
		memcpy(&u, p, 4);
		return u;
	}
	}
}

/* The bytes of accessor ai's bufferView, checked against its buffer. */
bool loader::view_bytes(int ai, const char *what, const std::string &where,
			const unsigned char **bytes, size_t *len)
{
	if (ai < 0 || (size_t)ai >= m.accessors.size()) {
		err = fmt("%s: %s accessor %d does not exist", where.c_str(), what, ai);
		return false;
	}
	const tinygltf::Accessor &a = m.accessors[ai];
	if (a.bufferView < 0 || (size_t)a.bufferView >= m.bufferViews.size()) {
		err = fmt("%s: %s accessor %d has no bufferView", where.c_str(), what, ai);
		return false;
	}
	const tinygltf::BufferView &bv = m.bufferViews[a.bufferView];
	if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size()) {
		err = fmt("%s: bufferView %d names buffer %d, which does not exist",
			  where.c_str(), a.bufferView, bv.buffer);
		return false;
	}
	const tinygltf::Buffer &b = m.buffers[bv.buffer];
	if (b.data.empty()) {
		err = fmt("buffer %d is missing (no data loaded%s%s)", bv.buffer,
			  b.uri.empty() ? "" : " from ", b.uri.size() > 200 ? "a data URI" : b.uri.c_str());
		return false;
	}
	size_t bsize = b.data.size();
	if (bv.byteOffset > bsize || bv.byteLength > bsize - bv.byteOffset) {
		err = fmt("bufferView %d runs past the end of buffer %d (offset %zu + length %zu > %zu bytes)",
			  a.bufferView, bv.buffer, bv.byteOffset, bv.byteLength, bsize);
		return false;
	}
	*bytes = b.data.data() + bv.byteOffset;
	*len = bv.byteLength;
	return true;
}

/* A dense accessor; a sparse one is refused (only animation samplers and
 * morph targets read sparse accessors, through read_floats). */
bool loader::get_view(int ai, const char *what, const std::string &where, view *v)
{
	if (ai >= 0 && (size_t)ai < m.accessors.size() && m.accessors[ai].sparse.isSparse) {
		err = fmt("%s: %s accessor %d is sparse (sparse accessors are supported only for "
			  "animation samplers and morph targets)", where.c_str(), what, ai);
		return false;
	}
	return dense_view(ai, what, where, v);
}

/* The accessor's own bufferView, checked, whether or not it is sparse. */
bool loader::dense_view(int ai, const char *what, const std::string &where, view *v)
{
	const unsigned char *bytes;
	size_t len;
	if (!view_bytes(ai, what, where, &bytes, &len))
		return false;
	const tinygltf::Accessor &a = m.accessors[ai];
	int cs = comp_size(a.componentType), nc = type_comps(a.type);
	if (!cs || !nc) {
		err = fmt("%s: %s accessor %d has an invalid component type or type", where.c_str(), what, ai);
		return false;
	}
	size_t elem = (size_t)cs * nc;
	size_t bstride = m.bufferViews[a.bufferView].byteStride;
	size_t stride = bstride ? bstride : elem;
	if (stride < elem || stride % cs) {
		err = fmt("%s: %s accessor %d: byteStride %zu does not fit elements of %zu bytes",
			  where.c_str(), what, ai, stride, elem);
		return false;
	}
	/* byteOffset + (count-1)*stride + elem <= len, overflow-safe */
	if (a.count > 0 && !(a.byteOffset <= len && elem <= len - a.byteOffset &&
			     (a.count - 1) <= (len - a.byteOffset - elem) / stride)) {
		err = fmt("%s: %s accessor %d runs past the end of bufferView %d "
			  "(offset %zu, %zu elements of stride %zu, view is %zu bytes)",
			  where.c_str(), what, ai, a.bufferView, a.byteOffset, a.count, stride, len);
		return false;
	}
	v->base = bytes + a.byteOffset;
	v->stride = stride;
	v->count = a.count;
	v->ncomp = nc;
	v->ctype = a.componentType;
	v->normalized = a.normalized;
	return true;
}

/* v's elements into out (v.count * comps floats). */
static void view_floats(const view &v, int comps, float *out)
{
	for (size_t i = 0; i < v.count; i++)
		for (int c = 0; c < comps; c++)
			out[i * comps + c] = view_get(v, i, c);
}

/* The accessor's elements as floats, comps components each (normalised
 * integers mapped); a sparse accessor is expanded: its bufferView (or
 * zeros without one), then the substituted elements. */
bool loader::read_floats(int ai, int comps, const char *what, const std::string &where,
			 std::vector<float> *out)
{
	if (ai < 0 || (size_t)ai >= m.accessors.size()) {
		err = fmt("%s: %s accessor %d does not exist", where.c_str(), what, ai);
		return false;
	}
	const tinygltf::Accessor &a = m.accessors[ai];
	if (type_comps(a.type) != comps) {
		err = fmt("%s: %s accessor %d has %d components, not %d", where.c_str(), what, ai,
			  type_comps(a.type), comps);
		return false;
	}
	if (a.sparse.isSparse)
		return sparse_floats(ai, comps, what, where, out);
	view v;
	if (!dense_view(ai, what, where, &v))
		return false;
	out->resize(v.count * (size_t)comps);
	view_floats(v, comps, out->data());
	return true;
}

/* len bytes at off in bufferView bvi, checked against the view and its
 * buffer (a sparse accessor's indices or values). */
bool loader::sparse_part(int bvi, size_t off, size_t len, const char *what,
			 const std::string &where, const unsigned char **p)
{
	if (bvi < 0 || (size_t)bvi >= m.bufferViews.size()) {
		err = fmt("%s: %s: bufferView %d does not exist", where.c_str(), what, bvi);
		return false;
	}
	const tinygltf::BufferView &bv = m.bufferViews[bvi];
	if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size() ||
	    bv.byteOffset > m.buffers[bv.buffer].data.size() ||
	    bv.byteLength > m.buffers[bv.buffer].data.size() - bv.byteOffset) {
		err = fmt("%s: %s: bufferView %d lies outside its buffer", where.c_str(), what, bvi);
		return false;
	}
	if (off > bv.byteLength || len > bv.byteLength - off) {
		err = fmt("%s: %s run past the end of bufferView %d (offset %zu + %zu bytes > %zu)",
			  where.c_str(), what, bvi, off, len, bv.byteLength);
		return false;
	}
	*p = m.buffers[bv.buffer].data.data() + bv.byteOffset + off;
	return true;
}

bool loader::sparse_floats(int ai, int comps, const char *what, const std::string &where,
			   std::vector<float> *out)
{
	const tinygltf::Accessor &a = m.accessors[ai];
	std::string w = fmt("%s: %s accessor %d (sparse)", where.c_str(), what, ai);
	int cs = comp_size(a.componentType), ics = comp_size(a.sparse.indices.componentType);
	size_t n = (size_t)a.sparse.count;
	if (!cs || a.sparse.count < 1 || n > a.count || a.count > (1u << 24) ||
	    a.sparse.indices.byteOffset < 0 || a.sparse.values.byteOffset < 0 ||
	    (a.sparse.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
	     a.sparse.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
	     a.sparse.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)) {
		err = w + fmt(": %d substitutions of %zu elements with index type %d: need 1..count "
			      "(count at most 2^24) and unsigned byte, short or int indices",
			      a.sparse.count, a.count, a.sparse.indices.componentType);
		return false;
	}
	out->assign(a.count * (size_t)comps, 0.0f);
	view base;
	if (a.bufferView >= 0 && !dense_view(ai, what, where, &base))
		return false;
	if (a.bufferView >= 0)
		view_floats(base, comps, out->data());
	const unsigned char *ip, *vp;
	if (!sparse_part(a.sparse.indices.bufferView, (size_t)a.sparse.indices.byteOffset,
			 n * (size_t)ics, "sparse indices", w, &ip) ||
	    !sparse_part(a.sparse.values.bufferView, (size_t)a.sparse.values.byteOffset,
			 n * (size_t)cs * (size_t)comps, "sparse values", w, &vp))
		return false;
	view iv{ ip, (size_t)ics, n, 1, a.sparse.indices.componentType, false };
	view vv{ vp, (size_t)cs * (size_t)comps, n, comps, a.componentType, a.normalized };
	for (size_t k = 0; k < n; k++) {
		uint32_t e = view_index(iv, k);
		if (e >= a.count || (k && e <= view_index(iv, k - 1))) {
			err = w + fmt(": sparse index %zu is %u (indices must increase and stay below "
				      "the count %zu)", k, e, a.count);
			return false;
		}
		for (int c = 0; c < comps; c++)
			(*out)[(size_t)e * comps + c] = view_get(vv, k, c);
	}
	return true;
}

} /* namespace lm_gltf */
