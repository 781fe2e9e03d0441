/* scene_gltf.cc -- glTF 2.0 loading through tinygltf, behind the C API of
 * scene.h (lm_scene_load_file, lm_scene_load_memory).
 *
 * DESIGN
 * This is the only C++ file of the renderer.  Debian ships tinygltf as a
 * compiled library (-ltinygltf, built with its stb_image and nlohmann-json
 * support), so the header is included plainly: no TINYGLTF_IMPLEMENTATION,
 * no STB/JSON defines.  Every entry point catches every C++ exception; none
 * crosses into C.  What comes back is a struct lm_scene allocated with
 * malloc/calloc, freed by lm_scene_free (scene.c).
 *
 * tinygltf parses the JSON and resolves buffers and images; it is not
 * trusted with anything else.  (One exception: a file mentioning
 * KHR_draco_mesh_compression is first read with jansson, because tinygltf
 * fails on a Draco file's accessors before the extension can be seen.)  This file checks the .glb container itself,
 * and every accessor (count * stride inside its bufferView, the bufferView
 * inside its buffer), every index (below the vertex count) and every
 * position (finite) before using them.  Each failure is one line in err.
 *
 * What is taken from a file:
 *  - the default scene (or scene 0; with no scenes, every root node), its node
 *    hierarchy walked depth first with TRS / matrix transforms composed;
 *  - TRIANGLES primitives (indexed with uint8/16/32 or not); other modes are
 *    skipped with the rest loading.  Positions go to world space, normals by
 *    the inverse transpose (flat normals where NORMAL is absent; a mirroring
 *    transform flips the winding so the front face stays the front face);
 *  - the texture coordinate set the material's base colour texture names
 *    (TEXCOORD_0 by default), float or normalised integers;
 *  - materials: baseColorFactor, baseColorTexture (decoded to RGBA8; an image
 *    that cannot be decoded leaves base_texture = -1 and loading goes on),
 *    metallic/roughness factors, emissiveFactor times
 *    KHR_materials_emissive_strength.  Primitives without a material get a
 *    default one: grey 0.8, metallic 0, roughness 1 (not the glTF default
 *    of a fully metallic surface, which would render black here);
 *  - KHR_lights_punctual lights on nodes: position = the node's world
 *    translation, direction = its world -Z axis, colour * intensity;
 *  - the first perspective camera in the depth-first walk;
 *  - "extras": {"lumatrix": {...}} (see scene.h), read from the glTF scene's
 *    extras, or, when the scene has none, from the asset's extras.
 * Not supported (refused with an error): Draco-compressed meshes, sparse
 * accessors, accessors without a bufferView, and -- from memory, where the
 * data may be an upload -- any reference to an external file.  Skins, morph targets and
 * animations are ignored (the bind pose is loaded).
 */
#include <tiny_gltf.h>

#include <jansson.h>
#include <spng.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cerrno>
#include <cstdarg>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <string>
#include <vector>

extern "C" {
#include "scene.h"
#include "util.h"
}

namespace {

using tinygltf::Model;

/* Column-major 4x4, as glTF stores it. */
struct mat4 {
	double m[16];
};

mat4 mat_identity()
{
	mat4 r{};
	r.m[0] = r.m[5] = r.m[10] = r.m[15] = 1;
	return r;
}

mat4 mat_mul(const mat4 &a, const mat4 &b)
{
	mat4 r{};
	for (int c = 0; c < 4; c++)
		for (int row = 0; row < 4; row++) {
			double s = 0;
			for (int k = 0; k < 4; k++)
				s += a.m[k * 4 + row] * b.m[c * 4 + k];
			r.m[c * 4 + row] = s;
		}
	return r;
}

/* The node's local matrix: its "matrix" if given, else T * R * S. */
mat4 node_local(const tinygltf::Node &n)
{
	mat4 r = mat_identity();
	if (n.matrix.size() == 16) {
		for (int i = 0; i < 16; i++)
			r.m[i] = n.matrix[i];
		return r;
	}
	double t[3] = { 0, 0, 0 }, q[4] = { 0, 0, 0, 1 }, s[3] = { 1, 1, 1 };
	if (n.translation.size() == 3)
		for (int i = 0; i < 3; i++)
			t[i] = n.translation[i];
	if (n.rotation.size() == 4)
		for (int i = 0; i < 4; i++)
			q[i] = n.rotation[i];
	if (n.scale.size() == 3)
		for (int i = 0; i < 3; i++)
			s[i] = n.scale[i];
	double ql = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
	if (ql > 0)
		for (int i = 0; i < 4; i++)
			q[i] /= ql;
	double x = q[0], y = q[1], z = q[2], w = q[3];
	double rot[9] = { /* column-major */
		1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
		2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
		2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y),
	};
	for (int c = 0; c < 3; c++)
		for (int row = 0; row < 3; row++)
			r.m[c * 4 + row] = rot[c * 3 + row] * s[c];
	r.m[12] = t[0];
	r.m[13] = t[1];
	r.m[14] = t[2];
	return r;
}

/* Inverse transpose of the upper 3x3 (as a column-major 3x3), up to a
 * positive factor; returns the determinant. */
double normal_matrix(const mat4 &a, double out[9])
{
	const double *m = a.m;
	/* element (row r, col c) = m[c*4 + r] */
#define A(r, c) m[(c) * 4 + (r)]
	double cof[3][3];
	for (int r = 0; r < 3; r++)
		for (int c = 0; c < 3; c++) {
			int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
			cof[r][c] = A(r1, c1) * A(r2, c2) - A(r1, c2) * A(r2, c1);
		}
	double det = A(0, 0) * cof[0][0] + A(0, 1) * cof[0][1] + A(0, 2) * cof[0][2];
#undef A
	/* inverse = cof^T / det, so inverse transpose = cof / det: keep the sign. */
	double sg = det < 0 ? -1.0 : 1.0;
	for (int r = 0; r < 3; r++)
		for (int c = 0; c < 3; c++)
			out[c * 3 + r] = cof[r][c] * sg;
	return det;
}

/* A checked view of an accessor's elements. */
struct view {
	const unsigned char *base = nullptr;
	size_t stride = 0, count = 0;
	int ncomp = 0, ctype = 0;
	bool normalized = false;
};

int comp_size(int ctype)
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

int type_comps(int type)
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

std::string fmt(const char *f, ...) __attribute__((format(printf, 1, 2)));
std::string fmt(const char *f, ...)
{
	char buf[512];
	va_list ap;
	va_start(ap, f);
	vsnprintf(buf, sizeof(buf), f, ap);
	va_end(ap);
	return buf;
}

/* Records the first file tinygltf failed to find, so that a missing
 * external buffer gets a clear message.  A scene loaded from memory (an
 * upload) may not reach into the file system at all: allow_files false. */
/* External files: only under the glTF file's folder.  tinygltf looks for
 * an external uri in the base folder and then in ".", so a buffer missing
 * beside the file was taken from whatever folder the process ran in (the
 * same file loaded or not depending on the caller's cwd). */
struct fs_state {
	bool allow_files = true;
	std::string base; /* the file's folder; "" for one in the cwd */
	std::string missing;
};

bool fs_allowed(const fs_state *st, const std::string &path)
{
	return st->allow_files &&
	       (st->base.empty() || path.compare(0, st->base.size(), st->base) == 0);
}

bool fs_exists(const std::string &path, void *user)
{
	fs_state *st = static_cast<fs_state *>(user);
	bool ok = fs_allowed(st, path) && tinygltf::FileExists(path, nullptr);
	if (!ok && st->missing.empty())
		st->missing = path;
	return ok;
}

std::string fs_expand(const std::string &path, void *)
{
	return tinygltf::ExpandFilePath(path, nullptr);
}

bool fs_read(std::vector<unsigned char> *out, std::string *err, const std::string &path, void *user)
{
	fs_state *st = static_cast<fs_state *>(user);
	bool ok = fs_allowed(st, path) && tinygltf::ReadWholeFile(out, err, path, nullptr);
	if (!ok && st->missing.empty())
		st->missing = path;
	return ok;
}

bool fs_write(std::string *err, const std::string &path, const std::vector<unsigned char> &data, void *)
{
	return tinygltf::WriteWholeFile(err, path, data, nullptr);
}

/* Image loader.  Not tinygltf's own path: the glTF fuzzer found it handing
 * the image decoder bufferView bytes past the end of their buffer
 * (the crash inputs in tests/fuzz/corpus_gltf), and a daemon decodes uploads.  glTF allows PNG and JPEG only; they are decoded
 * by libspng and libjpeg-turbo, with size limits, to RGBA8.  An image that
 * cannot be decoded is left empty (the material keeps its factor) instead
 * of failing the whole file. */
const int LM_MAX_TEXTURE_SIDE = 16384;
const size_t LM_MAX_TEXTURE_BYTES = (size_t)256 << 20;

bool decode_png(const unsigned char *bytes, int size, tinygltf::Image *img, std::string *e)
{
	spng_ctx *ctx = spng_ctx_new(0);
	struct spng_ihdr ihdr;
	size_t len = 0;
	int rc;
	if (!ctx) {
		*e = "out of memory";
		return false;
	}
	spng_set_image_limits(ctx, LM_MAX_TEXTURE_SIDE, LM_MAX_TEXTURE_SIDE);
	spng_set_chunk_limits(ctx, 1 << 24, 1 << 26);
	if ((rc = spng_set_png_buffer(ctx, bytes, (size_t)size)) == 0 &&
	    (rc = spng_get_ihdr(ctx, &ihdr)) == 0 &&
	    (rc = spng_decoded_image_size(ctx, SPNG_FMT_RGBA8, &len)) == 0) {
		if (len > LM_MAX_TEXTURE_BYTES) {
			*e = fmt("PNG of %ux%u is too large", ihdr.width, ihdr.height);
			spng_ctx_free(ctx);
			return false;
		}
		img->image.resize(len);
		rc = spng_decode_image(ctx, img->image.data(), len, SPNG_FMT_RGBA8, SPNG_DECODE_TRNS);
	}
	spng_ctx_free(ctx);
	if (rc) {
		*e = fmt("PNG: %s", spng_strerror(rc));
		return false;
	}
	img->width = (int)ihdr.width;
	img->height = (int)ihdr.height;
	return true;
}

bool decode_jpeg(const unsigned char *bytes, int size, tinygltf::Image *img, std::string *e)
{
	tjhandle tj = tjInitDecompress();
	int w = 0, h = 0, sub = 0, cs = 0;
	bool ok = false;
	if (!tj) {
		*e = "out of memory";
		return false;
	}
	if (tjDecompressHeader3(tj, bytes, (unsigned long)size, &w, &h, &sub, &cs) != 0) {
		*e = fmt("JPEG: %s", tjGetErrorStr2(tj));
	} else if (w <= 0 || h <= 0 || w > LM_MAX_TEXTURE_SIDE || h > LM_MAX_TEXTURE_SIDE ||
		   (size_t)w * h * 4 > LM_MAX_TEXTURE_BYTES) {
		*e = fmt("JPEG of %dx%d is too large", w, h);
	} else {
		img->image.resize((size_t)w * h * 4);
		if (tjDecompress2(tj, bytes, (unsigned long)size, img->image.data(), w, 0, h,
				  TJPF_RGBA, 0) != 0) {
			*e = fmt("JPEG: %s", tjGetErrorStr2(tj));
		} else {
			img->width = w;
			img->height = h;
			ok = true;
		}
	}
	tjDestroy(tj);
	return ok;
}

void decode_into(tinygltf::Image *img, size_t idx, const unsigned char *bytes, size_t size,
		 std::string *warn)
{
	std::string e;
	bool ok = false;
	if (size > (size_t)1 << 30)
		e = "larger than 1 GB";
	else if (size >= 8 && !memcmp(bytes, "\x89PNG\r\n\x1a\n", 8))
		ok = decode_png(bytes, (int)size, img, &e);
	else if (size >= 3 && bytes[0] == 0xff && bytes[1] == 0xd8 && bytes[2] == 0xff)
		ok = decode_jpeg(bytes, (int)size, img, &e);
	else
		e = "neither PNG nor JPEG";
	if (ok) {
		img->component = 4;
		img->bits = 8;
		img->pixel_type = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
	} else {
		img->image.clear();
		img->width = img->height = -1;
		if (warn)
			*warn += fmt("image %zu not decoded: %s\n", idx, e.c_str());
	}
}

/* tinygltf's image hook.  An image in a bufferView is left for
 * decode_buffer_images: tinygltf hands over bufferView bytes without
 * checking them against the buffer's size (the fuzzer read past a buffer
 * that way).  Images from URIs arrive as their own, correctly sized data. */
bool load_image(tinygltf::Image *img, const int idx, std::string *, std::string *warn, int, int,
		const unsigned char *bytes, int size, void *)
{
	if (img->bufferView >= 0) {
		img->image.clear();
		return true;
	}
	decode_into(img, (size_t)idx, bytes, size > 0 ? (size_t)size : 0, warn);
	return true;
}

/* Decodes the images stored in bufferViews, after checking each view lies
 * inside its buffer. */
void decode_buffer_images(tinygltf::Model &m, std::string *warn)
{
	for (size_t i = 0; i < m.images.size(); i++) {
		tinygltf::Image &im = m.images[i];
		if (im.bufferView < 0 || !im.image.empty())
			continue;
		im.width = im.height = -1;
		if ((size_t)im.bufferView >= m.bufferViews.size()) {
			*warn += fmt("image %zu: bufferView %d does not exist\n", i, im.bufferView);
			continue;
		}
		const tinygltf::BufferView &bv = m.bufferViews[(size_t)im.bufferView];
		if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size()) {
			*warn += fmt("image %zu: buffer %d does not exist\n", i, bv.buffer);
			continue;
		}
		const std::vector<unsigned char> &buf = m.buffers[(size_t)bv.buffer].data;
		if (bv.byteOffset > buf.size() || bv.byteLength > buf.size() - bv.byteOffset) {
			*warn += fmt("image %zu: bufferView %d runs past the end of its buffer\n", i,
				     im.bufferView);
			continue;
		}
		decode_into(&im, i, buf.data() + bv.byteOffset, bv.byteLength, warn);
	}
}

std::string first_line(const std::string &s)
{
	size_t b = s.find_first_not_of(" \t\r\n");
	if (b == std::string::npos)
		return "";
	size_t e = s.find_first_of("\r\n", b);
	return s.substr(b, e == std::string::npos ? std::string::npos : e - b);
}

bool num_array(const tinygltf::Value &v, int n, float *out)
{
	if (!v.IsArray() || (int)v.ArrayLen() != n)
		return false;
	for (int i = 0; i < n; i++) {
		const tinygltf::Value &e = v.Get(i);
		if (!e.IsNumber())
			return false;
		out[i] = (float)e.GetNumberAsDouble();
		if (!std::isfinite(out[i]))
			return false;
	}
	return true;
}

struct loader {
	const Model &m;
	std::string err;
	std::vector<float> pos, nrm, uv;
	std::vector<uint32_t> idx, trimat;
	std::vector<lm_light> lights;
	lm_camera camera{};
	bool has_camera = false;
	std::vector<int> tex_of_material; /* lm texture index per glTF material */
	std::vector<int> image_to_tex;
	std::vector<lm_texture> textures;
	int default_material = -1; /* appended after the glTF materials when used */
	size_t skipped_prims = 0, triangle_prims = 0, visits = 0;

	explicit loader(const Model &model) : m(model) {}

	bool get_view(int ai, const char *what, const std::string &where, view *v);
	bool primitive(const tinygltf::Mesh &mesh, size_t pi, const mat4 &world);
	bool node(int ni, const mat4 &parent, int depth);
	int texture_for(int texture_index);
};

bool loader::get_view(int ai, const char *what, const std::string &where, view *v)
{
	if (ai < 0 || (size_t)ai >= m.accessors.size()) {
		err = fmt("%s: %s accessor %d does not exist", where.c_str(), what, ai);
		return false;
	}
	const tinygltf::Accessor &a = m.accessors[ai];
	if (a.sparse.isSparse) {
		err = fmt("%s: %s accessor %d is sparse (sparse accessors are not supported)",
			  where.c_str(), what, ai);
		return false;
	}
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
	int cs = comp_size(a.componentType), nc = type_comps(a.type);
	if (!cs || !nc) {
		err = fmt("%s: %s accessor %d has an invalid component type or type", where.c_str(), what, ai);
		return false;
	}
	size_t elem = (size_t)cs * nc;
	size_t stride = bv.byteStride ? bv.byteStride : elem;
	if (stride < elem || stride % cs) {
		err = fmt("%s: %s accessor %d: byteStride %zu does not fit elements of %zu bytes",
			  where.c_str(), what, ai, stride, elem);
		return false;
	}
	if (a.count > 0) {
		/* byteOffset + (count-1)*stride + elem <= byteLength, overflow-safe */
		size_t len = bv.byteLength;
		bool ok = a.byteOffset <= len && elem <= len - a.byteOffset &&
			  (a.count - 1) <= (len - a.byteOffset - elem) / stride;
		if (!ok) {
			err = fmt("%s: %s accessor %d runs past the end of bufferView %d "
				  "(offset %zu, %zu elements of stride %zu, view is %zu bytes)",
				  where.c_str(), what, ai, a.bufferView, a.byteOffset, a.count, stride, len);
			return false;
		}
	}
	v->base = b.data.data() + bv.byteOffset + a.byteOffset;
	v->stride = stride;
	v->count = a.count;
	v->ncomp = nc;
	v->ctype = a.componentType;
	v->normalized = a.normalized;
	return true;
}

/* The scene texture for a glTF texture index, decoding on first use; -1
 * when it has no decoded image. */
int loader::texture_for(int ti)
{
	if (ti < 0 || (size_t)ti >= m.textures.size())
		return -1;
	int ii = m.textures[ti].source;
	if (ii < 0 || (size_t)ii >= m.images.size())
		return -1;
	if (image_to_tex[ii] != -2)
		return image_to_tex[ii];
	image_to_tex[ii] = -1;
	const tinygltf::Image &img = m.images[ii];
	if (img.width <= 0 || img.height <= 0 || img.component < 1 || img.component > 4 ||
	    (img.bits != 8 && img.bits != 16))
		return -1;
	size_t npx = (size_t)img.width * img.height, bpc = img.bits / 8;
	if (img.image.size() < npx * img.component * bpc)
		return -1;
	lm_texture t;
	t.width = img.width;
	t.height = img.height;
	t.rgba = (unsigned char *)malloc(npx * 4);
	if (!t.rgba)
		throw std::bad_alloc();
	for (size_t p = 0; p < npx; p++) {
		unsigned char px[4] = { 0, 0, 0, 255 };
		for (int c = 0; c < img.component; c++) {
			size_t o = (p * img.component + c) * bpc;
			/* 16-bit: stb stores native-endian uint16; keep the high byte */
			unsigned char val = img.image[o];
			if (bpc == 2) {
				uint16_t u;
				memcpy(&u, &img.image[o], 2);
				val = (unsigned char)(u >> 8);
			}
			px[c] = val;
		}
		if (img.component == 1 || img.component == 2) { /* grey (+ alpha) */
			px[3] = img.component == 2 ? px[1] : 255;
			px[1] = px[2] = px[0];
		}
		memcpy(t.rgba + 4 * p, px, 4);
	}
	textures.push_back(t);
	image_to_tex[ii] = (int)textures.size() - 1;
	return image_to_tex[ii];
}

bool loader::primitive(const tinygltf::Mesh &mesh, size_t pi, const mat4 &world)
{
	const tinygltf::Primitive &p = mesh.primitives[pi];
	std::string where = fmt("mesh \"%s\" primitive %zu", mesh.name.c_str(), pi);
	if (p.mode != -1 && p.mode != TINYGLTF_MODE_TRIANGLES) {
		skipped_prims++;
		return true;
	}
	auto pit = p.attributes.find("POSITION");
	if (pit == p.attributes.end()) {
		skipped_prims++;
		return true;
	}
	view vp, vn, vt, vi;
	if (!get_view(pit->second, "POSITION", where, &vp))
		return false;
	if (vp.ncomp != 3 || vp.ctype != TINYGLTF_COMPONENT_TYPE_FLOAT) {
		err = where + ": POSITION must be float VEC3";
		return false;
	}
	bool has_n = false, has_t = false;
	auto nit = p.attributes.find("NORMAL");
	if (nit != p.attributes.end()) {
		if (!get_view(nit->second, "NORMAL", where, &vn))
			return false;
		if (vn.ncomp != 3 || vn.ctype != TINYGLTF_COMPONENT_TYPE_FLOAT || vn.count < vp.count) {
			err = where + ": NORMAL must be float VEC3 with one element per vertex";
			return false;
		}
		has_n = true;
	}
	int texcoord = 0, mat = p.material;
	if (mat >= (int)m.materials.size()) {
		err = fmt("%s: material %d does not exist", where.c_str(), mat);
		return false;
	}
	if (mat >= 0)
		texcoord = std::max(0, m.materials[mat].pbrMetallicRoughness.baseColorTexture.texCoord);
	auto tit = p.attributes.find(fmt("TEXCOORD_%d", texcoord));
	if (tit != p.attributes.end()) {
		if (!get_view(tit->second, "TEXCOORD", where, &vt))
			return false;
		if (vt.ncomp != 2 || vt.count < vp.count) {
			err = where + ": TEXCOORD must be VEC2 with one element per vertex";
			return false;
		}
		has_t = true;
	}
	size_t nv = vp.count;
	for (size_t i = 0; i < nv; i++)
		for (int c = 0; c < 3; c++)
			if (!std::isfinite(view_get(vp, i, c))) {
				err = fmt("%s: vertex %zu has a non-finite position (NaN or Inf)", where.c_str(), i);
				return false;
			}
	/* corners: vertex numbers of the triangles */
	std::vector<uint32_t> corners;
	if (p.indices >= 0) {
		if (!get_view(p.indices, "index", where, &vi))
			return false;
		if (vi.ncomp != 1 || (vi.ctype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
				      vi.ctype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
				      vi.ctype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)) {
			err = where + ": indices must be unsigned byte, short or int scalars";
			return false;
		}
		size_t n = vi.count / 3 * 3;
		corners.resize(n);
		for (size_t i = 0; i < n; i++) {
			uint32_t k = view_index(vi, i);
			if (k >= nv) {
				err = fmt("%s: index %u out of range (vertex count %zu) at position %zu",
					  where.c_str(), k, nv, i);
				return false;
			}
			corners[i] = k;
		}
	} else {
		size_t n = nv / 3 * 3;
		corners.resize(n);
		for (size_t i = 0; i < n; i++)
			corners[i] = (uint32_t)i;
	}
	if (corners.empty()) {
		skipped_prims++;
		return true;
	}
	triangle_prims++;

	int lm_mat = mat;
	if (mat < 0) {
		if (default_material < 0)
			default_material = (int)m.materials.size();
		lm_mat = default_material;
	}
	double nm[9];
	double det = normal_matrix(world, nm);
	bool flip = det < 0;
	const double *w = world.m;

	/* Without normals every triangle gets its own three vertices (flat). */
	size_t base = pos.size() / 3;
	size_t out_nv = has_n ? nv : corners.size();
	if (base + out_nv > UINT32_MAX) {
		err = "too many vertices (more than 2^32)";
		return false;
	}
	pos.resize((base + out_nv) * 3);
	nrm.resize((base + out_nv) * 3);
	uv.resize((base + out_nv) * 2);
	auto put_vertex = [&](size_t dst, size_t src) {
		double x = view_get(vp, src, 0), y = view_get(vp, src, 1), z = view_get(vp, src, 2);
		for (int r = 0; r < 3; r++)
			pos[dst * 3 + r] = (float)(w[r] * x + w[4 + r] * y + w[8 + r] * z + w[12 + r]);
		if (has_t) {
			uv[dst * 2] = view_get(vt, src, 0);
			uv[dst * 2 + 1] = view_get(vt, src, 1);
		} else {
			uv[dst * 2] = uv[dst * 2 + 1] = 0;
		}
		if (has_n) {
			double a = view_get(vn, src, 0), b = view_get(vn, src, 1), c = view_get(vn, src, 2);
			double o[3], l2 = 0;
			for (int r = 0; r < 3; r++) {
				o[r] = nm[r] * a + nm[3 + r] * b + nm[6 + r] * c;
				l2 += o[r] * o[r];
			}
			double l = std::sqrt(l2);
			for (int r = 0; r < 3; r++)
				nrm[dst * 3 + r] = (l > 0 && std::isfinite(l)) ? (float)(o[r] / l) : 0.0f;
		}
	};
	size_t ntri = corners.size() / 3;
	size_t ibase = idx.size();
	idx.resize(ibase + corners.size());
	trimat.resize(trimat.size() + ntri, (uint32_t)lm_mat);
	if (has_n) {
		for (size_t i = 0; i < nv; i++)
			put_vertex(base + i, i);
		for (size_t t = 0; t < ntri; t++) {
			uint32_t a = corners[3 * t], b = corners[3 * t + 1], c = corners[3 * t + 2];
			if (flip)
				std::swap(b, c);
			idx[ibase + 3 * t] = (uint32_t)base + a;
			idx[ibase + 3 * t + 1] = (uint32_t)base + b;
			idx[ibase + 3 * t + 2] = (uint32_t)base + c;
		}
	} else {
		for (size_t t = 0; t < ntri; t++) {
			size_t d = base + 3 * t;
			put_vertex(d, corners[3 * t]);
			put_vertex(d + 1, corners[3 * t + (flip ? 2 : 1)]);
			put_vertex(d + 2, corners[3 * t + (flip ? 1 : 2)]);
			for (int k = 0; k < 3; k++)
				idx[ibase + 3 * t + k] = (uint32_t)(d + k);
		}
	}
	/* Flat normals for vertices without one (no NORMAL, or a zero normal):
	 * area-weighted sum of the adjacent faces in world space. */
	std::vector<char> bad(out_nv, 0);
	bool any_bad = false;
	for (size_t i = 0; i < out_nv; i++) {
		const float *n = &nrm[(base + i) * 3];
		if (!has_n || (n[0] == 0 && n[1] == 0 && n[2] == 0)) {
			bad[i] = 1;
			any_bad = true;
			nrm[(base + i) * 3] = nrm[(base + i) * 3 + 1] = nrm[(base + i) * 3 + 2] = 0;
		}
	}
	if (any_bad) {
		for (size_t t = 0; t < ntri; t++) {
			const uint32_t *tri = &idx[ibase + 3 * t];
			const float *p0 = &pos[tri[0] * 3], *p1 = &pos[tri[1] * 3], *p2 = &pos[tri[2] * 3];
			float e1[3] = { p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2] };
			float e2[3] = { p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2] };
			float fn[3];
			lm_cross(e1, e2, fn);
			for (int k = 0; k < 3; k++)
				if (bad[tri[k] - base])
					for (int r = 0; r < 3; r++)
						nrm[tri[k] * 3 + r] += fn[r];
		}
		for (size_t i = 0; i < out_nv; i++)
			if (bad[i]) {
				float *n = &nrm[(base + i) * 3];
				float l = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
				if (l > 0 && std::isfinite(l)) {
					n[0] /= l;
					n[1] /= l;
					n[2] /= l;
				} else {
					n[0] = n[1] = 0;
					n[2] = 1;
				}
			}
	}
	return true;
}

bool loader::node(int ni, const mat4 &parent, int depth)
{
	if (ni < 0 || (size_t)ni >= m.nodes.size()) {
		err = fmt("node %d does not exist", ni);
		return false;
	}
	if (depth > 128) {
		err = fmt("node hierarchy deeper than 128 levels at node %d (a cycle?)", ni);
		return false;
	}
	if (++visits > 10000000) {
		err = "more than 10 million node instances in the hierarchy";
		return false;
	}
	const tinygltf::Node &n = m.nodes[ni];
	mat4 world = mat_mul(parent, node_local(n));
	const double *w = world.m;
	if (n.mesh >= 0) {
		if ((size_t)n.mesh >= m.meshes.size()) {
			err = fmt("node %d names mesh %d, which does not exist", ni, n.mesh);
			return false;
		}
		const tinygltf::Mesh &mesh = m.meshes[n.mesh];
		for (size_t pi = 0; pi < mesh.primitives.size(); pi++)
			if (!primitive(mesh, pi, world))
				return false;
	}
	float t[3] = { (float)w[12], (float)w[13], (float)w[14] };
	float mz[3] = { (float)-w[8], (float)-w[9], (float)-w[10] };
	float y[3] = { (float)w[4], (float)w[5], (float)w[6] };
	auto lit = n.extensions.find("KHR_lights_punctual");
	if (lit != n.extensions.end() && lit->second.IsObject() && lit->second.Has("light")) {
		const tinygltf::Value &li = lit->second.Get("light");
		int k = li.IsNumber() ? li.GetNumberAsInt() : -1;
		if (k < 0 || (size_t)k >= m.lights.size()) {
			err = fmt("node %d names light %d, which does not exist", ni, k);
			return false;
		}
		const tinygltf::Light &gl = m.lights[k];
		lm_light l{};
		float col[3] = { 1, 1, 1 };
		if (gl.color.size() == 3)
			for (int i = 0; i < 3; i++)
				col[i] = (float)gl.color[i];
		for (int i = 0; i < 3; i++) {
			l.color[i] = col[i] * (float)gl.intensity;
			l.position[i] = t[i];
			l.direction[i] = mz[i];
		}
		lm_normalize(l.direction);
		bool known = true;
		if (gl.type == "point") {
			l.type = LM_LIGHT_POINT;
		} else if (gl.type == "spot") {
			l.type = LM_LIGHT_SPOT;
			l.inner_cone = (float)gl.spot.innerConeAngle;
			l.outer_cone = (float)gl.spot.outerConeAngle;
		} else if (gl.type == "directional") {
			l.type = LM_LIGHT_DIRECTIONAL;
		} else {
			known = false;
		}
		for (int i = 0; i < 3; i++)
			if (!std::isfinite(l.color[i]) || !std::isfinite(l.position[i]) ||
			    !std::isfinite(l.direction[i]))
				known = false;
		if (known)
			lights.push_back(l);
	}
	if (n.camera >= 0 && !has_camera && (size_t)n.camera < m.cameras.size() &&
	    m.cameras[n.camera].type == "perspective") {
		lm_camera &c = camera;
		for (int i = 0; i < 3; i++) {
			c.eye[i] = t[i];
			c.forward[i] = mz[i];
			c.up[i] = y[i];
		}
		lm_normalize(c.forward);
		float d = lm_dot(c.up, c.forward);
		for (int i = 0; i < 3; i++)
			c.up[i] -= d * c.forward[i];
		lm_normalize(c.up);
		c.yfov = (float)m.cameras[n.camera].perspective.yfov;
		if (!(c.yfov > 0 && c.yfov < 3.1f))
			c.yfov = 0.785398f;
		bool ok = std::isfinite(lm_dot(c.forward, c.forward)) && std::isfinite(lm_dot(c.up, c.up)) &&
			  std::isfinite(lm_dot(c.eye, c.eye)) && lm_dot(c.up, c.up) > 0.5f;
		has_camera = ok;
	}
	for (int child : n.children)
		if (!node(child, world, depth + 1))
			return false;
	return true;
}

/* The "lumatrix" extras object (see scene.h).  Returns false with err set
 * when a present field has the wrong shape. */
bool parse_extras(const tinygltf::Value &ex, lm_scene *s, std::string *err)
{
	if (!ex.IsObject() || !ex.Has("lumatrix"))
		return true;
	const tinygltf::Value &lx = ex.Get("lumatrix");
	if (!lx.IsObject()) {
		*err = "extras.lumatrix must be an object";
		return false;
	}
	if (lx.Has("sun")) {
		const tinygltf::Value &sun = lx.Get("sun");
		if (!sun.IsObject() || !num_array(sun.Get("direction"), 3, s->sky.sun_direction) ||
		    !num_array(sun.Get("irradiance"), 3, s->sky.sun_irradiance)) {
			*err = "extras.lumatrix.sun needs \"direction\" and \"irradiance\", 3 numbers each";
			return false;
		}
		float l2 = lm_dot(s->sky.sun_direction, s->sky.sun_direction);
		if (!(l2 > 0)) {
			*err = "extras.lumatrix.sun.direction is a zero vector";
			return false;
		}
		lm_normalize(s->sky.sun_direction);
		s->sky.has_sun = 1;
	}
	if (lx.Has("sky")) {
		const tinygltf::Value &sky = lx.Get("sky");
		if (!sky.IsObject() || !num_array(sky.Get("radiance"), 3, s->sky.sky_radiance)) {
			*err = "extras.lumatrix.sky needs \"radiance\", 3 numbers";
			return false;
		}
		s->sky.has_sky = 1;
	}
	if (lx.Has("exposure")) {
		const tinygltf::Value &e = lx.Get("exposure");
		if (!e.IsNumber() || !std::isfinite(e.GetNumberAsDouble())) {
			*err = "extras.lumatrix.exposure must be a number";
			return false;
		}
		s->exposure = (float)e.GetNumberAsDouble();
	}
	if (lx.Has("dmin")) {
		const tinygltf::Value &d = lx.Get("dmin");
		if (!d.IsNumber() || !(d.GetNumberAsDouble() >= 0) || !std::isfinite(d.GetNumberAsDouble())) {
			*err = "extras.lumatrix.dmin must be a non-negative number";
			return false;
		}
		s->dmin = (float)d.GetNumberAsDouble();
	}
	return true;
}

template <class T> T *to_c_array(const std::vector<T> &v)
{
	T *p = (T *)malloc(v.empty() ? 1 : v.size() * sizeof(T));
	if (!p)
		throw std::bad_alloc();
	if (!v.empty())
		memcpy(p, v.data(), v.size() * sizeof(T));
	return p;
}

/* Checks the .glb container; returns its declared length or 0 with err.
 * *has_bin tells whether a binary chunk follows the JSON. */
size_t check_glb(const unsigned char *d, size_t len, bool *has_bin, std::string *err)
{
	uint32_t h[5] = { 0 };
	if (len < 12) {
		*err = fmt("truncated .glb: %zu bytes, less than its 12-byte header", len);
		return 0;
	}
	memcpy(h, d, 12);
	if (h[1] == 1) {
		*err = "glTF 1.0 is not supported (.glb container version 1; need glTF 2.0)";
		return 0;
	}
	if (h[1] != 2) {
		*err = fmt("unsupported .glb container version %u (need 2)", h[1]);
		return 0;
	}
	if (h[2] > len) {
		*err = fmt("truncated .glb: header declares %u bytes, only %zu present", h[2], len);
		return 0;
	}
	size_t total = h[2];
	if (total < 20) {
		*err = "truncated .glb: no JSON chunk";
		return 0;
	}
	memcpy(h + 3, d + 12, 8);
	if (h[4] != 0x4E4F534Au) {
		*err = "malformed .glb: the first chunk is not JSON";
		return 0;
	}
	if ((size_t)h[3] > total - 20) {
		*err = fmt("truncated .glb: JSON chunk of %u bytes runs past the end", h[3]);
		return 0;
	}
	size_t off = 20 + (size_t)h[3];
	*has_bin = total - off >= 8;
	if (*has_bin) {
		uint32_t c[2];
		memcpy(c, d + off, 8);
		if ((size_t)c[0] > total - off - 8) {
			*err = fmt("truncated .glb: binary chunk of %u bytes runs past the end", c[0]);
			return 0;
		}
	}
	return total;
}

/* tinygltf (built without Draco) rejects a Draco file's accessors before we
 * could see the extension, so look for it in the JSON first (jansson, only
 * when the text mentions the extension).  Returns true with err set when a
 * mesh uses it. */
bool find_draco(const unsigned char *json, size_t len, std::string *err)
{
	static const char ext[] = "KHR_draco_mesh_compression";
	if (!memmem(json, len, ext, sizeof(ext) - 1))
		return false;
	json_t *root = json_loadb((const char *)json, len, 0, nullptr);
	bool found = false;
	size_t i, k;
	json_t *mesh, *prim;
	json_array_foreach(json_object_get(root, "meshes"), i, mesh) {
		json_array_foreach(json_object_get(mesh, "primitives"), k, prim) {
			if (json_object_get(json_object_get(prim, "extensions"), ext)) {
				const char *name = json_string_value(json_object_get(mesh, "name"));
				*err = fmt("Draco-compressed meshes are not supported (mesh \"%s\")", name ? name : "");
				found = true;
				break;
			}
		}
		if (found)
			break;
	}
	json_decref(root);
	return found;
}

/* A glTF 1.0 file (asset.version "1.x" or 1, or no asset and an object of
 * meshes, as the oldest exporters wrote) parses badly or not at all as
 * 2.0: tinygltf says "asset" object not found, or finds no meshes.  Tell
 * the user what the file is instead.  Returns true with err set for a
 * file that is not glTF 2.x; version is tinygltf's asset.version when it
 * parsed the file, else NULL (then the JSON is read with jansson). */
bool not_gltf2(const unsigned char *json, size_t len, const std::string *version, std::string *err)
{
	if (version) {
		if (!version->empty() && (*version)[0] == '2' &&
		    (version->size() == 1 || (*version)[1] == '.'))
			return false;
		*err = fmt("glTF %.20s is not supported (asset.version \"%.20s\"; need 2.0)",
			   version->c_str(), version->c_str());
		return true;
	}
	json_t *root = json_loadb((const char *)json, len, 0, nullptr);
	json_t *v = json_object_get(json_object_get(root, "asset"), "version");
	bool old = false;
	if (json_is_string(v) && json_string_value(v)[0] != '2') {
		*err = fmt("glTF %.20s is not supported (asset.version \"%.20s\"; need 2.0)",
			   json_string_value(v), json_string_value(v));
		old = true;
	} else if (json_is_number(v) && json_number_value(v) < 2) {
		*err = fmt("glTF 1.0 is not supported (asset.version %g; need 2.0)", json_number_value(v));
		old = true;
	} else if (!v && json_is_object(json_object_get(root, "meshes"))) {
		*err = "glTF 1.0 is not supported (no asset.version, meshes as an object; need 2.0)";
		old = true;
	}
	json_decref(root);
	return old;
}

/* base_dir NULL: loaded from memory, external files refused. */
lm_scene *load(const unsigned char *data, size_t len, const char *name, const char *base_dir,
	       std::string *err)
{
	if (len > 0xFFFFFFF0u) {
		*err = "file too large for tinygltf (more than 4 GiB)";
		return nullptr;
	}
	bool binary = len >= 4 && memcmp(data, "glTF", 4) == 0, has_bin = false;
	if (binary) {
		len = check_glb(data, len, &has_bin, err);
		if (!len)
			return nullptr;
	} else {
		size_t i = 0;
		if (len >= 3 && memcmp(data, "\xEF\xBB\xBF", 3) == 0)
			i = 3;
		while (i < len && (data[i] == ' ' || data[i] == '\t' || data[i] == '\r' || data[i] == '\n'))
			i++;
		if (i >= len || data[i] != '{') {
			*err = "not a glTF file (neither .glb magic nor a JSON object)";
			return nullptr;
		}
	}

	uint32_t jlen = 0;
	if (binary)
		memcpy(&jlen, data + 12, 4);
	if (binary ? find_draco(data + 20, jlen, err) : find_draco(data, len, err))
		return nullptr;

	Model model;
	tinygltf::TinyGLTF tg;
	fs_state fst;
	fst.allow_files = base_dir != nullptr;
	std::string dir = base_dir ? base_dir : "";
	fst.base = dir;
	tinygltf::FsCallbacks cb = { fs_exists, fs_expand, fs_read, fs_write, &fst };
	tg.SetFsCallbacks(cb);
	tg.SetImageLoader(load_image, nullptr);
	std::string terr, twarn;
	bool ok = binary ? tg.LoadBinaryFromMemory(&model, &terr, &twarn, data, (unsigned)len, dir)
			 : tg.LoadASCIIFromString(&model, &terr, &twarn, (const char *)data, (unsigned)len, dir);
	const unsigned char *json = binary ? data + 20 : data;
	size_t json_len = binary ? jlen : len;
	if (not_gltf2(json, json_len, ok ? &model.asset.version : nullptr, err))
		return nullptr;
	if (!ok) {
		if (!fst.missing.empty() && !fst.allow_files)
			*err = fmt("external file \"%.200s\" referenced: a scene loaded from memory must embed "
				   "its buffers", fst.missing.c_str());
		else if (!fst.missing.empty())
			*err = fmt("external file not found: %s", fst.missing.c_str());
		else if (binary && !has_bin && terr.find("Buffer") != std::string::npos)
			*err = "buffer 0 is missing: the .glb has no binary chunk";
		else
			*err = "glTF parse error: " + first_line(terr.empty() ? twarn : terr);
		return nullptr;
	}

	decode_buffer_images(model, &twarn);

	/* Draco first: its accessors have no data, which would be misreported. */
	for (const tinygltf::Mesh &mesh : model.meshes)
		for (const tinygltf::Primitive &p : mesh.primitives)
			if (p.extensions.count("KHR_draco_mesh_compression")) {
				*err = fmt("Draco-compressed meshes are not supported (mesh \"%s\")",
					   mesh.name.c_str());
				return nullptr;
			}
	for (const tinygltf::Buffer &b : model.buffers)
		if (b.data.empty()) {
			size_t bi = &b - model.buffers.data();
			*err = b.uri.empty() ? fmt("buffer %zu is missing (no binary chunk or uri)", bi)
					     : fmt("buffer %zu (\"%.200s\") could not be loaded", bi, b.uri.c_str());
			return nullptr;
		}

	loader L(model);
	L.image_to_tex.assign(model.images.size(), -2);
	std::vector<int> roots;
	int si = model.defaultScene >= 0 ? model.defaultScene : 0;
	const tinygltf::Scene *scene = nullptr;
	if ((size_t)si < model.scenes.size()) {
		scene = &model.scenes[si];
		roots = scene->nodes;
	} else {
		std::vector<char> child(model.nodes.size(), 0);
		for (const tinygltf::Node &n : model.nodes)
			for (int c : n.children)
				if (c >= 0 && (size_t)c < child.size())
					child[c] = 1;
		for (size_t i = 0; i < model.nodes.size(); i++)
			if (!child[i])
				roots.push_back((int)i);
	}
	mat4 id = mat_identity();
	for (int r : roots)
		if (!L.node(r, id, 0)) {
			*err = L.err;
			return nullptr;
		}
	if (L.idx.empty()) {
		if (L.skipped_prims)
			*err = fmt("no triangles: %zu primitive(s) skipped (unsupported mode, no positions or empty)",
				   L.skipped_prims);
		else
			*err = "no triangles: the scene has no mesh primitives";
		return nullptr;
	}

	lm_scene *s = (lm_scene *)calloc(1, sizeof(*s));
	if (!s)
		throw std::bad_alloc();
	try {
		snprintf(s->name, sizeof(s->name), "%s", name ? name : "");
		size_t nmat = model.materials.size() + (L.default_material >= 0 ? 1 : 0);
		if (nmat == 0)
			nmat = 1;
		s->materials = (lm_material *)calloc(nmat, sizeof(lm_material));
		if (!s->materials)
			throw std::bad_alloc();
		s->nmaterials = nmat;
		for (size_t i = 0; i < nmat; i++) {
			lm_material &o = s->materials[i];
			o = lm_material{ { 0.8f, 0.8f, 0.8f, 1 }, -1, 0, 1, { 0, 0, 0 } };
			if (i >= model.materials.size())
				continue;
			const tinygltf::Material &gm = model.materials[i];
			const tinygltf::PbrMetallicRoughness &pbr = gm.pbrMetallicRoughness;
			for (int c = 0; c < 4; c++)
				o.base_color[c] = pbr.baseColorFactor.size() == 4 ? (float)pbr.baseColorFactor[c] : 1.0f;
			o.metallic = (float)pbr.metallicFactor;
			o.roughness = (float)pbr.roughnessFactor;
			o.base_texture = L.texture_for(pbr.baseColorTexture.index);
			double strength = 1.0;
			auto it = gm.extensions.find("KHR_materials_emissive_strength");
			if (it != gm.extensions.end() && it->second.IsObject() &&
			    it->second.Has("emissiveStrength") && it->second.Get("emissiveStrength").IsNumber())
				strength = it->second.Get("emissiveStrength").GetNumberAsDouble();
			for (int c = 0; c < 3; c++)
				o.emissive[c] = gm.emissiveFactor.size() == 3 ? (float)(gm.emissiveFactor[c] * strength) : 0.0f;
			bool finite = true;
			for (int c = 0; c < 4; c++)
				finite = finite && std::isfinite(o.base_color[c]);
			for (int c = 0; c < 3; c++)
				finite = finite && std::isfinite(o.emissive[c]) && o.emissive[c] >= 0;
			if (!finite || !std::isfinite(o.metallic) || !std::isfinite(o.roughness)) {
				*err = fmt("material %zu (\"%s\") has non-finite or negative factors", i, gm.name.c_str());
				for (lm_texture &t : L.textures)
					free(t.rgba);
				lm_scene_free(s);
				return nullptr;
			}
		}
		s->nverts = L.pos.size() / 3;
		s->ntris = L.idx.size() / 3;
		s->positions = to_c_array(L.pos);
		std::vector<float>().swap(L.pos);
		s->normals = to_c_array(L.nrm);
		std::vector<float>().swap(L.nrm);
		s->uvs = to_c_array(L.uv);
		std::vector<float>().swap(L.uv);
		s->indices = to_c_array(L.idx);
		std::vector<uint32_t>().swap(L.idx);
		s->tri_material = to_c_array(L.trimat);
		s->textures = to_c_array(L.textures);
		s->ntextures = L.textures.size();
		L.textures.clear();
		s->lights = to_c_array(L.lights);
		s->nlights = L.lights.size();
		s->camera = L.camera;
		s->has_camera = L.has_camera;

		std::string xerr;
		const tinygltf::Value &ex = scene && scene->extras.IsObject() && scene->extras.Has("lumatrix")
						    ? scene->extras : model.asset.extras;
		if (!parse_extras(ex, s, &xerr)) {
			*err = xerr;
			lm_scene_free(s);
			return nullptr;
		}
	} catch (...) {
		for (lm_texture &t : L.textures)
			free(t.rgba);
		lm_scene_free(s);
		throw;
	}
	char ferr[256] = "";
	if (lm_scene_finish(s, ferr, sizeof(ferr)) != 0) {
		*err = ferr;
		lm_scene_free(s);
		return nullptr;
	}
	return s;
}

std::string base_name(const char *path)
{
	std::string p(path);
	size_t sl = p.find_last_of('/');
	if (sl != std::string::npos)
		p = p.substr(sl + 1);
	size_t dot = p.find_last_of('.');
	if (dot != std::string::npos && dot > 0)
		p = p.substr(0, dot);
	return p;
}

} /* namespace */

extern "C" struct lm_scene *lm_scene_load_memory(const void *data, size_t len, const char *name,
						  char *err, size_t errlen)
{
	try {
		std::string e;
		lm_scene *s = load((const unsigned char *)data, len, name, nullptr, &e);
		if (!s)
			lm_seterr(err, errlen, "%s: %s", name ? name : "(memory)", e.c_str());
		return s;
	} catch (const std::bad_alloc &) {
		lm_seterr(err, errlen, "%s: out of memory loading the scene", name ? name : "(memory)");
	} catch (const std::exception &ex) {
		lm_seterr(err, errlen, "%s: glTF load failed: %s", name ? name : "(memory)", ex.what());
	} catch (...) {
		lm_seterr(err, errlen, "%s: glTF load failed (unknown exception)", name ? name : "(memory)");
	}
	return nullptr;
}

extern "C" struct lm_scene *lm_scene_load_file(const char *path, char *err, size_t errlen)
{
	try {
		size_t len = 0;
		char rerr[512] = "";
		char *buf = lm_read_file(path, &len, rerr, sizeof(rerr));
		if (!buf) {
			lm_seterr(err, errlen, "cannot read scene file %s", rerr);
			return nullptr;
		}
		std::string dir = ".";
		const char *sl = strrchr(path, '/');
		if (sl)
			dir = std::string(path, sl - path + (sl == path ? 1 : 0));
		std::string e;
		lm_scene *s = nullptr;
		try {
			s = load((const unsigned char *)buf, len, base_name(path).c_str(), dir.c_str(), &e);
		} catch (...) {
			free(buf);
			throw;
		}
		free(buf);
		if (!s)
			lm_seterr(err, errlen, "%s: %s", path, e.c_str());
		return s;
	} catch (const std::bad_alloc &) {
		lm_seterr(err, errlen, "%s: out of memory loading the scene", path);
	} catch (const std::exception &ex) {
		lm_seterr(err, errlen, "%s: glTF load failed: %s", path, ex.what());
	} catch (...) {
		lm_seterr(err, errlen, "%s: glTF load failed (unknown exception)", path);
	}
	return nullptr;
}
