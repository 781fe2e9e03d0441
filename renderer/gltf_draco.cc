/* gltf_draco.cc -- KHR_draco_mesh_compression through Debian's libdraco
 * (see gltf_local.hh).
 *
 * DESIGN
 * tinygltf (Debian's build, without Draco) refuses an accessor without a
 * bufferView, which is what a Draco primitive's accessors are.  So the
 * file is rewritten before tinygltf parses it (draco_prepare): every such
 * accessor gets a bufferView of its own size in one extra buffer of
 * zeros (a data: URI, so that a file loaded from memory needs no file),
 * the .glb re-framed around the new JSON with its binary chunk as it
 * was.  After the parse (draco_decode) each Draco primitive's compressed
 * bufferView is decoded and its points and faces written into those
 * views, converted to each accessor's component type; from there the
 * primitive reads as any other (gltf_mesh.cc).  A count that disagrees
 * with the decoded mesh, an attribute id the mesh lacks, or a stream
 * libdraco cannot decode is an error naming the mesh and primitive.
 */
#include "gltf_local.hh"

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include <jansson.h>

#include <cstring>
#include <memory>

namespace lm_gltf {

namespace {

const char DRACO[] = "KHR_draco_mesh_compression";

size_t comp_bytes(int ctype)
{
	switch (ctype) {
	case 5120: case 5121: return 1;
	case 5122: case 5123: return 2;
	case 5125: case 5126: return 4;
	default: return 0;
	}
}

size_t type_count(const char *t)
{
	static const char *const names[] = { "SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4" };
	static const size_t n[] = { 1, 2, 3, 4, 4, 9, 16 };
	for (int i = 0; t && i < 7; i++)
		if (!strcmp(t, names[i]))
			return n[i];
	return 0;
}

/* Gives accessor ai (when it has no bufferView) a view at *off in buffer
 * nb; false when it cannot be sized. */
bool place(json_t *root, json_int_t ai, json_int_t nb, size_t *off)
{
	json_t *a = json_array_get(json_object_get(root, "accessors"), (size_t)ai);
	if (!json_is_object(a) || json_object_get(a, "bufferView"))
		return true;
	size_t cb = comp_bytes((int)json_integer_value(json_object_get(a, "componentType")));
	size_t nc = type_count(json_string_value(json_object_get(a, "type")));
	json_int_t count = json_integer_value(json_object_get(a, "count"));
	if (!cb || !nc || count < 0 || count > (1 << 26))
		return false;
	size_t len = cb * nc * (size_t)count;
	json_t *views = json_object_get(root, "bufferViews");
	if (!json_is_array(views)) {
		views = json_array();
		json_object_set_new(root, "bufferViews", views);
	}
	json_array_append_new(views, json_pack("{s:I, s:I, s:I}", "buffer", nb, "byteOffset",
					       (json_int_t)*off, "byteLength", (json_int_t)len));
	json_object_set_new(a, "bufferView", json_integer((json_int_t)json_array_size(views) - 1));
	json_object_set_new(a, "byteOffset", json_integer(0));
	*off = (*off + len + 3) & ~(size_t)3;
	return true;
}

template <class T> void put(unsigned char *dst, size_t i, const T &v)
{
	memcpy(dst + i * sizeof(T), &v, sizeof(T));
}

/* Point attribute att's values for points 0..n-1 into the accessor's
 * view at dst, as nc components of ctype each. */
bool write_attribute(const draco::PointAttribute *att, size_t n, int nc, int ctype,
		     unsigned char *dst)
{
	for (size_t i = 0; i < n; i++) {
		draco::AttributeValueIndex avi = att->mapped_index(draco::PointIndex((uint32_t)i));
		bool ok = false;
		switch (ctype) {
		case 5126: {
			float v[16] = { 0 };
			ok = att->ConvertValue<float>(avi, (int8_t)nc, v);
			for (int c = 0; c < nc; c++)
				put(dst, i * nc + c, v[c]);
			break;
		}
		case 5121: {
			uint8_t v[16] = { 0 };
			ok = att->ConvertValue<uint8_t>(avi, (int8_t)nc, v);
			memcpy(dst + i * nc, v, (size_t)nc);
			break;
		}
		case 5120: {
			int8_t v[16] = { 0 };
			ok = att->ConvertValue<int8_t>(avi, (int8_t)nc, v);
			memcpy(dst + i * nc, v, (size_t)nc);
			break;
		}
		case 5123: {
			uint16_t v[16] = { 0 };
			ok = att->ConvertValue<uint16_t>(avi, (int8_t)nc, v);
			for (int c = 0; c < nc; c++)
				put(dst, i * nc + c, v[c]);
			break;
		}
		case 5122: {
			int16_t v[16] = { 0 };
			ok = att->ConvertValue<int16_t>(avi, (int8_t)nc, v);
			for (int c = 0; c < nc; c++)
				put(dst, i * nc + c, v[c]);
			break;
		}
		case 5125: {
			uint32_t v[16] = { 0 };
			ok = att->ConvertValue<uint32_t>(avi, (int8_t)nc, v);
			for (int c = 0; c < nc; c++)
				put(dst, i * nc + c, v[c]);
			break;
		}
		}
		if (!ok)
			return false;
	}
	return true;
}

} /* namespace */

bool draco_prepare(const unsigned char *data, const lm_gltf_frame &f,
		   std::vector<unsigned char> *out, std::string *err)
{
	out->clear();
	if (!memmem(f.json, f.json_len, DRACO, sizeof(DRACO) - 1))
		return true;
	json_t *root = json_loadb((const char *)f.json, f.json_len, 0, nullptr);
	if (!json_is_object(root)) {
		json_decref(root);
		return true; /* tinygltf names the JSON's problem */
	}
	json_t *buffers = json_object_get(root, "buffers");
	if (!json_is_array(buffers)) {
		buffers = json_array();
		json_object_set_new(root, "buffers", buffers);
	}
	json_int_t nb = (json_int_t)json_array_size(buffers);
	size_t off = 0, i, k;
	json_t *mesh, *prim;
	bool any = false;
	json_array_foreach(json_object_get(root, "meshes"), i, mesh) {
		json_array_foreach(json_object_get(mesh, "primitives"), k, prim) {
			json_t *ext = json_object_get(json_object_get(prim, "extensions"), DRACO);
			if (!ext)
				continue;
			any = true;
			json_t *atts = json_object_get(prim, "attributes"), *idx = json_object_get(prim, "indices");
			const char *name;
			json_t *id;
			bool ok = !idx || place(root, json_integer_value(idx), nb, &off);
			json_object_foreach(json_object_get(ext, "attributes"), name, id) {
				json_t *acc = json_object_get(atts, name);
				if (acc && json_is_integer(acc))
					ok = ok && place(root, json_integer_value(acc), nb, &off);
			}
			if (!ok) {
				*err = fmt("mesh %zu primitive %zu: a Draco accessor has no valid "
					   "componentType, type and count", i, k);
				json_decref(root);
				return false;
			}
		}
	}
	if (!any || off == 0) { /* every accessor has its view (the file's own data) */
		json_decref(root);
		return true;
	}
	std::string uri = zeros_uri(off);
	json_array_append_new(buffers, json_pack("{s:I, s:s%}", "byteLength", (json_int_t)off, "uri",
						 uri.data(), uri.size()));
	reframe(data, f, root, out);
	json_decref(root);
	return true;
}

std::string zeros_uri(size_t n)
{
	std::string uri = "data:application/octet-stream;base64,";
	uri.append(n / 3 * 4, 'A');
	if (n % 3)
		uri += n % 3 == 1 ? "AA==" : "AAA=";
	return uri;
}

void reframe(const unsigned char *data, const lm_gltf_frame &f, json_t *root,
	     std::vector<unsigned char> *out)
{
	char *text = json_dumps(root, JSON_COMPACT);
	if (!text)
		throw std::bad_alloc();
	size_t tl = strlen(text);
	if (!f.binary) {
		out->assign(text, text + tl);
		free(text);
		return;
	}
	/* the .glb: header, the new JSON chunk (padded with spaces), then the
	 * old binary chunk as it was */
	uint32_t old_json;
	memcpy(&old_json, data + 12, 4);
	size_t rest = 20 + (size_t)old_json <= f.len ? f.len - 20 - old_json : 0;
	size_t padded = (tl + 3) & ~(size_t)3;
	uint32_t h[5] = { 0x46546C67u, 2, (uint32_t)(20 + padded + rest), (uint32_t)padded, 0x4E4F534Au };
	out->resize(20 + padded + rest, ' ');
	memcpy(out->data(), h, 20);
	memcpy(out->data() + 20, text, tl);
	if (rest)
		memcpy(out->data() + 20 + padded, data + 20 + old_json, rest);
	free(text);
}

/* Accessor ai as a placeholder the decoded data goes into: 1 with its
 * bytes (dst) and component count (nc), 0 when it is not one (the file's
 * own data: left alone), -1 with err when its count or layout does not
 * fit the decoded mesh's want elements. */
static int draco_target(Model &m, bool placeholder, int ai, size_t want, const char *what,
			const std::string &where, unsigned char **dst, int *nc, std::string *err)
{
	if (ai < 0 || (size_t)ai >= m.accessors.size())
		return 0;
	const tinygltf::Accessor &a = m.accessors[ai];
	if (a.bufferView < 0 || (size_t)a.bufferView >= m.bufferViews.size())
		return 0;
	const tinygltf::BufferView &v = m.bufferViews[a.bufferView];
	size_t cb = comp_bytes(a.componentType);
	int n = a.type == TINYGLTF_TYPE_SCALAR ? 1 : a.type == TINYGLTF_TYPE_VEC2 ? 2
		: a.type == TINYGLTF_TYPE_VEC3 ? 3 : a.type == TINYGLTF_TYPE_VEC4 ? 4 : 0;
	if (!placeholder || v.buffer != (int)m.buffers.size() - 1)
		return 0; /* not a placeholder: the file's own data */
	if (a.count != want || !cb || !n || v.byteStride || v.byteLength < cb * n * want ||
	    a.byteOffset != 0) {
		*err = where + fmt(": %s accessor %d has %zu elements, the decoded mesh %zu (or it is "
				   "not a Draco accessor)", what, ai, a.count, want);
		return -1;
	}
	*dst = m.buffers[v.buffer].data.data() + v.byteOffset;
	*nc = n;
	return 1;
}

/* The decoded faces into the index accessor's placeholder (if it is one). */
static bool draco_indices(Model &m, const tinygltf::Primitive &p, const draco::Mesh &dm,
			  bool placeholder, const std::string &where, std::string *err)
{
	unsigned char *dst;
	int nc;
	size_t nf = dm.num_faces();
	int r = draco_target(m, placeholder, p.indices, nf * 3, "index", where, &dst, &nc, err);
	if (r <= 0)
		return r == 0;
	int ct = m.accessors[p.indices].componentType;
	for (size_t fi = 0; fi < nf; fi++)
		for (int c = 0; c < 3; c++) {
			uint32_t v = dm.face(draco::FaceIndex((uint32_t)fi))[c].value();
			size_t at = fi * 3 + c;
			if (ct == 5121)
				dst[at] = (uint8_t)v;
			else if (ct == 5123)
				put(dst, at, (uint16_t)v);
			else
				put(dst, at, v);
		}
	return true;
}

/* Each attribute the extension maps to a Draco id into its accessor's
 * placeholder, converted to the accessor's type. */
static bool draco_attributes(Model &m, const tinygltf::Primitive &p, const tinygltf::Value &ext,
			     const draco::Mesh &dm, bool placeholder, const std::string &where,
			     std::string *err)
{
	if (!ext.Has("attributes") || !ext.Get("attributes").IsObject()) {
		*err = where + ": no attributes";
		return false;
	}
	const tinygltf::Value &atts = ext.Get("attributes");
	size_t np = dm.num_points();
	for (const std::string &name : atts.Keys()) {
		auto ait = p.attributes.find(name);
		if (ait == p.attributes.end())
			continue;
		const tinygltf::Value &id = atts.Get(name);
		const draco::PointAttribute *att =
			id.IsNumber() ? dm.GetAttributeByUniqueId((uint32_t)id.GetNumberAsInt()) : nullptr;
		if (!att) {
			*err = where + fmt(": attribute %s names Draco id %d, which the compressed mesh "
					   "lacks", name.c_str(), id.IsNumber() ? id.GetNumberAsInt() : -1);
			return false;
		}
		unsigned char *dst;
		int nc;
		int r = draco_target(m, placeholder, ait->second, np, name.c_str(), where, &dst, &nc, err);
		if (r < 0)
			return false;
		if (r > 0 && !write_attribute(att, np, nc, m.accessors[ait->second].componentType, dst)) {
			*err = where + fmt(": attribute %s cannot be converted to its accessor's type",
					   name.c_str());
			return false;
		}
	}
	return true;
}

/* One Draco primitive: its bufferView checked and decoded by libdraco,
 * then its indices and attributes written. */
static bool draco_primitive(Model &m, const tinygltf::Primitive &p, const tinygltf::Value &ext,
			    bool placeholder, const std::string &where, std::string *err)
{
	int bvi = ext.Has("bufferView") && ext.Get("bufferView").IsNumber()
			  ? ext.Get("bufferView").GetNumberAsInt() : -1;
	if (bvi < 0 || (size_t)bvi >= m.bufferViews.size()) {
		*err = where + ": no valid bufferView";
		return false;
	}
	const tinygltf::BufferView &bv = m.bufferViews[bvi];
	if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size() ||
	    bv.byteOffset > m.buffers[bv.buffer].data.size() ||
	    bv.byteLength > m.buffers[bv.buffer].data.size() - bv.byteOffset) {
		*err = where + fmt(": bufferView %d lies outside its buffer", bvi);
		return false;
	}
	draco::DecoderBuffer buf;
	buf.Init((const char *)m.buffers[bv.buffer].data.data() + bv.byteOffset, bv.byteLength);
	draco::Decoder dec;
	auto res = dec.DecodeMeshFromBuffer(&buf);
	if (!res.ok()) {
		*err = where + ": libdraco cannot decode it: " + res.status().error_msg_string();
		return false;
	}
	std::unique_ptr<draco::Mesh> dm = std::move(res).value();
	return draco_indices(m, p, *dm, placeholder, where, err) &&
	       draco_attributes(m, p, ext, *dm, placeholder, where, err);
}

bool draco_decode(Model *model, bool placeholder, std::string *err)
{
	Model &m = *model;
	for (size_t mi = 0; mi < m.meshes.size(); mi++)
		for (size_t pi = 0; pi < m.meshes[mi].primitives.size(); pi++) {
			tinygltf::Primitive &p = m.meshes[mi].primitives[pi];
			auto it = p.extensions.find(DRACO);
			if (it == p.extensions.end())
				continue;
			std::string where = fmt("mesh \"%s\" primitive %zu (Draco)",
						m.meshes[mi].name.c_str(), pi);
			if (!draco_primitive(m, p, it->second, placeholder, where, err))
				return false;
		}
	return true;
}

} /* namespace lm_gltf */
