/* gltf_meshopt.cc -- EXT_meshopt_compression through Debian's
 * libmeshoptimizer (see gltf_local.hh).
 *
 * DESIGN
 * A compressed bufferView names, in its extension, the buffer range that
 * holds the meshopt stream and how to decode it (count elements of
 * byteStride bytes, mode ATTRIBUTES, TRIANGLES or INDICES, filter NONE,
 * OCTAHEDRAL, QUATERNION or EXPONENTIAL); the view itself lies in a
 * fallback buffer, which may have no data at all (a buffer without uri,
 * marked "fallback": true).  tinygltf refuses such a buffer, so it gets
 * zeros before the parse (meshopt_prepare, as Draco's accessors do); after
 * it, meshopt_decode writes each view's decoded bytes into the view, and
 * the accessors read them as any others.  A stream the library cannot
 * decode, a count * byteStride that does not fit the view, an unknown
 * mode or filter is an error naming the bufferView.
 */
#include "gltf_local.hh"

#include <meshoptimizer.h>

#include <jansson.h>

#include <cstring>

namespace lm_gltf {

namespace {

const char MESHOPT[] = "EXT_meshopt_compression";

} /* namespace */

bool meshopt_prepare(const unsigned char *data, const lm_gltf_frame &f,
		     std::vector<unsigned char> *out, std::string *)
{
	out->clear();
	if (!memmem(f.json, f.json_len, MESHOPT, sizeof(MESHOPT) - 1))
		return true;
	json_t *root = json_loadb((const char *)f.json, f.json_len, 0, nullptr);
	if (!json_is_object(root)) {
		json_decref(root);
		return true;
	}
	size_t i;
	json_t *b;
	bool any = false;
	json_array_foreach(json_object_get(root, "buffers"), i, b) {
		json_t *ext = json_object_get(json_object_get(b, "extensions"), MESHOPT);
		json_int_t len = json_integer_value(json_object_get(b, "byteLength"));
		if (!ext || json_object_get(b, "uri") || (f.binary && i == 0) || len <= 0 ||
		    len > ((json_int_t)1 << 31))
			continue;
		std::string uri = zeros_uri((size_t)len);
		json_object_set_new(b, "uri", json_stringn(uri.data(), uri.size()));
		any = true;
	}
	if (any)
		reframe(data, f, root, out);
	json_decref(root);
	return true;
}

bool meshopt_decode(Model *model, std::string *err)
{
	Model &m = *model;
	for (size_t vi = 0; vi < m.bufferViews.size(); vi++) {
		tinygltf::BufferView &bv = m.bufferViews[vi];
		auto it = bv.extensions.find(MESHOPT);
		if (it == bv.extensions.end())
			continue;
		const tinygltf::Value &e = it->second;
		std::string where = fmt("bufferView %zu (EXT_meshopt_compression)", vi);
		auto num = [&](const char *k, double def) {
			return e.Has(k) && e.Get(k).IsNumber() ? e.Get(k).GetNumberAsDouble() : def;
		};
		auto str = [&](const char *k, const char *def) {
			return e.Has(k) && e.Get(k).IsString() ? e.Get(k).Get<std::string>() : std::string(def);
		};
		double sb = num("buffer", -1), so = num("byteOffset", 0), sl = num("byteLength", -1),
		       st = num("byteStride", -1), cn = num("count", -1);
		std::string mode = str("mode", ""), filter = str("filter", "NONE");
		if (sb < 0 || (size_t)sb >= m.buffers.size() || so < 0 || sl < 0 || st < 1 || st > 256 ||
		    cn < 0 || cn > (double)(1u << 28)) {
			*err = where + ": buffer, byteOffset, byteLength, byteStride or count is missing or "
				       "out of range";
			return false;
		}
		const std::vector<unsigned char> &src = m.buffers[(size_t)sb].data;
		if ((size_t)so > src.size() || (size_t)sl > src.size() - (size_t)so) {
			*err = where + ": its compressed range runs past the end of its buffer";
			return false;
		}
		size_t count = (size_t)cn, stride = (size_t)st;
		if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size() ||
		    bv.byteOffset > m.buffers[bv.buffer].data.size() ||
		    bv.byteLength > m.buffers[bv.buffer].data.size() - bv.byteOffset ||
		    count * stride > bv.byteLength) {
			*err = where + fmt(": %zu elements of %zu bytes do not fit the view (%zu bytes in "
					   "its buffer)", count, stride, bv.byteLength);
			return false;
		}
		unsigned char *dst = m.buffers[bv.buffer].data.data() + bv.byteOffset;
		const unsigned char *in = src.data() + (size_t)so;
		int rc;
		if (mode == "ATTRIBUTES")
			rc = stride % 4 ? -1 : meshopt_decodeVertexBuffer(dst, count, stride, in, (size_t)sl);
		else if (mode == "TRIANGLES")
			rc = (stride != 2 && stride != 4) || count % 3
				     ? -1 : meshopt_decodeIndexBuffer(dst, count, stride, in, (size_t)sl);
		else if (mode == "INDICES")
			rc = stride != 2 && stride != 4
				     ? -1 : meshopt_decodeIndexSequence(dst, count, stride, in, (size_t)sl);
		else {
			*err = where + fmt(": unknown mode \"%.40s\"", mode.c_str());
			return false;
		}
		if (rc != 0) {
			*err = where + fmt(": libmeshoptimizer cannot decode it (mode %s, %zu elements of "
					   "%zu bytes)", mode.c_str(), count, stride);
			return false;
		}
		if (filter == "OCTAHEDRAL" && (stride == 4 || stride == 8))
			meshopt_decodeFilterOct(dst, count, stride);
		else if (filter == "QUATERNION" && stride == 8)
			meshopt_decodeFilterQuat(dst, count, stride);
		else if (filter == "EXPONENTIAL" && stride % 4 == 0)
			meshopt_decodeFilterExp(dst, count, stride);
		else if (filter != "NONE") {
			*err = where + fmt(": filter \"%.40s\" with byteStride %zu is not valid",
					   filter.c_str(), stride);
			return false;
		}
	}
	return true;
}

} /* namespace lm_gltf */
