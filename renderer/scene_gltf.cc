/* scene_gltf.cc -- glTF 2.0 loading through tinygltf, behind the C API of
 * scene.h (lm_scene_load_file, lm_scene_load_memory).
 *
 * DESIGN
 * The loader's C++ is the tinygltf glue alone: this file (the entry points
 * and load's steps), gltf_nodes.cc (the scene graph), gltf_mesh.cc
 * (primitives), gltf_access.cc (accessors) and gltf_material.cc (images
 * and materials), sharing gltf_local.hh.  What needs no tinygltf
 * is C: the checks on the file's bytes (gltf_check.c) and texture decoding
 * (texture.c).  Debian ships tinygltf as a compiled library (-ltinygltf,
 * built with its stb_image and nlohmann-json support), so the header is
 * included plainly: no TINYGLTF_IMPLEMENTATION, no STB/JSON defines.  Every
 * entry point catches every C++ exception; none crosses into C.  What comes
 * back is a struct lm_scene allocated with malloc/calloc, freed by
 * lm_scene_free (scene.c).
 *
 * tinygltf parses the JSON and resolves buffers and images; it is not
 * trusted with anything else.  The container and the glTF version are
 * checked before it parses; a Draco or meshopt file is rewritten first so
 * that tinygltf takes it (gltf_draco.cc, gltf_meshopt.cc) and decoded on
 * its model; extensionsRequired is checked, every buffer is loaded, and
 * every accessor, index and position is checked before use
 * (gltf_mesh.cc).  Each failure is one line in err.
 *
 * load's steps: check the bytes, parse, check the model, walk the scene
 * graph (gltf_nodes.cc, which reads each mesh through gltf_mesh.cc), then
 * build the lm_scene: materials, the geometry arrays, lights, camera,
 * extras, and lm_scene_finish.
 *
 * What is taken from a file:
 *  - the default scene (or scene 0; with no scenes, every root node), its node
 *    hierarchy walked depth first with TRS / matrix transforms composed;
 *  - TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN primitives, their positions,
 *    normals and texture coordinates, KHR_mesh_quantization's types, skins
 *    (see gltf_mesh.cc);
 *  - materials: baseColorFactor and baseColorTexture (its alpha too),
 *    metallic/roughness factors and metallicRoughnessTexture (B metal, G
 *    rough), normalTexture with its scale, emissiveFactor times
 *    KHR_materials_emissive_strength and emissiveTexture, alphaMode and
 *    alphaCutoff; each texture with its texCoord (sets 0 and 1), its
 *    sampler (wrap modes, min/mag filters) and KHR_texture_transform
 *    (offset, rotation, scale, texCoord).  Images are decoded to RGBA8; one
 *    that cannot be decoded leaves its texture out (index -1) and loading
 *    goes on.  occlusionTexture is not read: the renderer computes
 *    occlusion.  A material without pbrMetallicRoughness takes the spec's
 *    defaults (base 1, metallic 1, roughness 1: a rough white metal).
 *    Primitives without a material get a default one: grey 0.8, metallic
 *    0, roughness 1 (a neutral grey, not the spec's white metal);
 *  - KHR_lights_punctual lights and every perspective and orthographic
 *    camera, the first the scene's (see gltf_nodes.cc);
 *  - "extras": {"lumatrix": {...}} (see scene.h), read from the glTF scene's
 *    extras, or, when the scene has none, from the asset's extras.
 * Not supported (refused with an error): an extension in
 * extensionsRequired outside lm_gltf_extensions (gltf_check.c), sparse
 * accessors (but in animation samplers and morph targets), accessors
 * without a bufferView (the same exception), and -- from memory, where
 * the data may be an upload -- any reference to an external file.  Morph
 * targets are applied with the node's default weights (gltf_mesh.cc);
 * animations, morph weights included, go to s->anim (gltf_anim.cc).
 * Skins: linear blend skinning (anim.c); the still scene of a skinned
 * file is its pose at time 0 (gltf_anim.cc).  Extensions the file uses
 * but the loader does not implement are listed in s->ignored_extensions.
 */
#include "gltf_local.hh"

#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <memory>
#include <new>

extern "C" {
#include "gltf_check.h"
#include "texture.h"
#include "util.h"
}

namespace {

using namespace lm_gltf;

/* Records the first file tinygltf failed to find, so that a missing
 * external buffer gets a clear message.  A scene loaded from memory (an
 * upload) may not reach into the file system at all: allow_files false.
 * External files: only under the glTF file's folder.  tinygltf looks for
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


std::string first_line(const std::string &s)
{
	size_t b = s.find_first_not_of(" \t\r\n");
	if (b == std::string::npos)
		return "";
	size_t e = s.find_first_of("\r\n", b);
	return s.substr(b, e == std::string::npos ? std::string::npos : e - b);
}

/* Why tinygltf failed, in one line: a missing or refused external file, a
 * .glb without its binary chunk, or tinygltf's own first line. */
std::string parse_error(const fs_state &fst, const lm_gltf_frame &f, const std::string &terr,
			const std::string &twarn)
{
	if (!fst.missing.empty() && !fst.allow_files)
		return fmt("external file \"%.200s\" referenced: a scene loaded from memory must embed "
			   "its buffers", fst.missing.c_str());
	if (!fst.missing.empty())
		return fmt("external file not found: %s", fst.missing.c_str());
	if (f.binary && !f.has_bin && terr.find("Buffer") != std::string::npos)
		return "buffer 0 is missing: the .glb has no binary chunk";
	return "glTF parse error: " + first_line(terr.empty() ? twarn : terr);
}

/* tinygltf parses the checked bytes into *model, its images decoded into
 * *tex.  base_dir NULL: loaded from memory, external files refused. */
bool parse(const unsigned char *data, const lm_gltf_frame &f, const char *base_dir, Model *model,
	   textures *tex, std::string *err)
{
	tinygltf::TinyGLTF tg;
	fs_state fst;
	fst.allow_files = base_dir != nullptr;
	std::string dir = base_dir ? base_dir : "";
	fst.base = dir;
	tinygltf::FsCallbacks cb = { fs_exists, fs_expand, fs_read, fs_write, &fst };
	tg.SetFsCallbacks(cb);
	tg.SetImageLoader(load_image, tex);
	std::string terr, twarn;
	bool ok = f.binary ? tg.LoadBinaryFromMemory(model, &terr, &twarn, data, (unsigned)f.len, dir)
			   : tg.LoadASCIIFromString(model, &terr, &twarn, (const char *)data,
						    (unsigned)f.len, dir);
	char e[512] = "";
	if (lm_gltf_check_version(f.json, f.json_len, ok ? model->asset.version.c_str() : nullptr, e,
				  sizeof(e)) != 0) {
		*err = e;
		return false;
	}
	if (!ok) {
		*err = parse_error(fst, f, terr, twarn);
		return false;
	}
	decode_buffer_images(*model, tex, &twarn);
	return true;
}

/* Every buffer loaded, then the meshopt and Draco data decoded into the
 * views the rewrite gave them. */
bool check_model(Model &model, bool draco_placeholder, std::string *err)
{
	for (const tinygltf::Buffer &b : model.buffers)
		if (b.data.empty()) {
			size_t bi = &b - model.buffers.data();
			*err = b.uri.empty() ? fmt("buffer %zu is missing (no binary chunk or uri)", bi)
					     : fmt("buffer %zu (\"%.200s\") could not be loaded", bi, b.uri.c_str());
			return false;
		}
	return meshopt_decode(&model, err) && draco_decode(&model, draco_placeholder, err);
}

/* extensionsRequired naming an extension the loader does not implement
 * is refused, naming it; the used ones it does not implement go to
 * *ignored (comma-separated), to be reported. */
bool check_extensions(const Model &model, std::string *ignored, std::string *err)
{
	for (const std::string &e : model.extensionsRequired)
		if (!lm_gltf_extension_supported(e.c_str())) {
			std::string all;
			for (const char *const *x = lm_gltf_extensions; *x; x++)
				all += std::string(all.empty() ? "" : ", ") + *x;
			*err = fmt("the file requires the glTF extension %.100s, which is not supported "
				   "(supported: %.300s)", e.c_str(), all.c_str());
			return false;
		}
	ignored->clear();
	for (const std::string &e : model.extensionsUsed)
		if (!lm_gltf_extension_supported(e.c_str()) &&
		    ignored->find(e) == std::string::npos)
			*ignored += (ignored->empty() ? "" : ", ") + e;
	return true;
}

/* The skipped primitives, "N primitive(s) skipped (not triangles: POINTS,
 * LINES)", or "" for none. */
std::string skipped_note(const loader &L)
{
	static const char *const modes[] = { "POINTS", "LINES", "LINE_LOOP", "LINE_STRIP" };
	if (!L.skipped_prims)
		return "";
	std::string which;
	for (int md : L.skipped_modes)
		which += std::string(which.empty() ? "" : ", ") +
			 (md >= 0 && md < 4 ? modes[md] : fmt("mode %d", md));
	return fmt("%zu primitive(s) skipped (%s)", L.skipped_prims,
		   which.empty() ? "no positions or empty" : ("not triangles: " + which).c_str());
}

/* The scene's one-line note: skipped primitives with their modes, and
 * the ignored extensions. */
void load_note(const loader &L, const std::string &ignored, lm_scene *s)
{
	std::string note = skipped_note(L);
	if (!ignored.empty())
		note += std::string(note.empty() ? "" : "; ") + "glTF extensions ignored: " + ignored;
	snprintf(s->load_note, sizeof(s->load_note), "%s", note.c_str());
	snprintf(s->ignored_extensions, sizeof(s->ignored_extensions), "%s", ignored.c_str());
}

bool check_triangles(const loader &L, std::string *err)
{
	if (!L.idx.empty())
		return true;
	if (L.skipped_prims)
		*err = "no triangles: " + skipped_note(L);
	else
		*err = "no triangles: the scene has no mesh primitives";
	return false;
}

/* The "lumatrix" extras' sun: direction (normalised, not zero) and
 * irradiance, 3 numbers each. */
bool extras_sun(const tinygltf::Value &sun, lm_scene *s, std::string *err)
{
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
	return true;
}

/* A finite number into *out; min: the smallest allowed (or -INFINITY). */
bool extras_number(const tinygltf::Value &v, double min, float *out)
{
	if (!v.IsNumber() || !(v.GetNumberAsDouble() >= min) || !std::isfinite(v.GetNumberAsDouble()))
		return false;
	*out = (float)v.GetNumberAsDouble();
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
	if (lx.Has("sun") && !extras_sun(lx.Get("sun"), s, err))
		return false;
	if (lx.Has("sky")) {
		const tinygltf::Value &sky = lx.Get("sky");
		if (!sky.IsObject() || !num_array(sky.Get("radiance"), 3, s->sky.sky_radiance)) {
			*err = "extras.lumatrix.sky needs \"radiance\", 3 numbers";
			return false;
		}
		s->sky.has_sky = 1;
	}
	if (lx.Has("exposure") && !extras_number(lx.Get("exposure"), -INFINITY, &s->exposure)) {
		*err = "extras.lumatrix.exposure must be a number";
		return false;
	}
	if (lx.Has("dmin") && !extras_number(lx.Get("dmin"), 0, &s->dmin)) {
		*err = "extras.lumatrix.dmin must be a non-negative number";
		return false;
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

/* The loader's geometry, lights and camera, and the used textures, move
 * into s (each vector is released as soon as it is copied). */
void move_geometry(lm_scene *s, loader &L, textures *tex)
{
	s->nverts = L.pos.size() / 3;
	s->ntris = L.idx.size() / 3;
	s->positions = to_c_array(L.pos);
	std::vector<float>().swap(L.pos);
	s->normals = to_c_array(L.nrm);
	std::vector<float>().swap(L.nrm);
	s->uvs = to_c_array(L.uv);
	std::vector<float>().swap(L.uv);
	if (L.any_uv1)
		s->uvs1 = to_c_array(L.uv1);
	std::vector<float>().swap(L.uv1);
	if (L.any_color)
		s->colors = to_c_array(L.col);
	std::vector<float>().swap(L.col);
	if (L.any_tangent)
		s->tangents = to_c_array(L.tan);
	std::vector<float>().swap(L.tan);
	s->indices = to_c_array(L.idx);
	std::vector<uint32_t>().swap(L.idx);
	s->tri_material = to_c_array(L.trimat);
	s->textures = to_c_array(tex->used);
	s->ntextures = tex->used.size();
	tex->used.clear();
	s->lights = to_c_array(L.lights);
	s->nlights = L.lights.size();
	s->camera = L.camera;
	s->has_camera = L.has_camera;
	s->camera_index = L.has_camera ? 0 : -1;
	if (!L.cameras.empty()) {
		s->cameras = to_c_array(L.cameras);
		s->ncameras = L.cameras.size();
	}
}

/* The lm_scene from a walked model: materials, geometry, extras (from the
 * glTF scene, else the asset), then lm_scene_finish.  NULL with err. */
lm_scene *build_scene(loader &L, const Model &model, const tinygltf::Scene *scene, textures *tex,
		      const char *name, const std::string &ignored, std::string *err)
{
	lm_scene *s = (lm_scene *)calloc(1, sizeof(*s));
	if (!s)
		throw std::bad_alloc();
	try {
		snprintf(s->name, sizeof(s->name), "%s", name ? name : "");
		load_note(L, ignored, s);
		const tinygltf::Value &ex = scene && scene->extras.IsObject() && scene->extras.Has("lumatrix")
						    ? scene->extras : model.asset.extras;
		if (!build_materials(s, model, L.default_material >= 0, tex, err)) {
			lm_scene_free(s);
			return nullptr;
		}
		move_geometry(s, L, tex);
		/* an image that could not be decoded leaves its material plain:
		 * said, not dropped silently */
		if (!tex->problems.empty())
			snprintf(s->warning, sizeof(s->warning), "%s%s (its material renders "
				 "untextured)", tex->problems[0].c_str(),
				 tex->problems.size() > 1
					 ? fmt(", and %zu more image%s", tex->problems.size() - 1,
					       tex->problems.size() > 2 ? "s" : "").c_str()
					 : "");
		if (!parse_extras(ex, s, err)) {
			lm_scene_free(s);
			return nullptr;
		}
		if (!L.animation(ex, s)) {
			*err = L.err;
			lm_scene_free(s);
			return nullptr;
		}
	} catch (...) {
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

/* base_dir NULL: loaded from memory, external files refused. */
lm_scene *load(const unsigned char *data, size_t len, const char *name, const char *base_dir,
	       size_t max_bytes, std::string *err)
{
	lm_gltf_frame f;
	char e[512] = "";
	if (lm_gltf_check_frame(data, len, &f, e, sizeof(e)) != 0 ||
	    lm_gltf_check_channels(f.json, f.json_len, e, sizeof(e)) != 0) {
		*err = e;
		return nullptr;
	}
	std::vector<unsigned char> redone; /* a Draco file, rewritten for tinygltf */
	if (!draco_prepare(data, f, &redone, err))
		return nullptr;
	if (!redone.empty() &&
	    lm_gltf_check_frame(redone.data(), redone.size(), &f, e, sizeof(e)) != 0) {
		*err = fmt("Draco: the rewritten file does not frame: %s", e);
		return nullptr;
	}
	if (!redone.empty())
		data = redone.data();
	std::vector<unsigned char> unpacked; /* a meshopt file's fallback buffers, given zeros */
	if (!meshopt_prepare(data, f, &unpacked, err))
		return nullptr;
	if (!unpacked.empty() &&
	    lm_gltf_check_frame(unpacked.data(), unpacked.size(), &f, e, sizeof(e)) != 0) {
		*err = fmt("EXT_meshopt_compression: the rewritten file does not frame: %s", e);
		return nullptr;
	}
	if (!unpacked.empty())
		data = unpacked.data();
	Model model;
	textures tex;
	std::string ignored;
	if (!parse(data, f, base_dir, &model, &tex, err) || !check_model(model, !redone.empty(), err) ||
	    !check_extensions(model, &ignored, err))
		return nullptr;
	const tinygltf::Scene *scene = nullptr;
	loader L(model);
	L.max_bytes = max_bytes;
	if (!L.walk(scene_roots(model, &scene))) {
		*err = L.err;
		return nullptr;
	}
	if (!check_triangles(L, err))
		return nullptr;
	return build_scene(L, model, scene, &tex, name, ignored, err);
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

/* Runs load_fn, turning any C++ exception into one line in err that
 * starts with who (the path, or the scene's name). */
template <class F> lm_scene *guarded(const char *who, char *err, size_t errlen, F load_fn)
{
	try {
		return load_fn();
	} catch (const std::bad_alloc &) {
		lm_seterr(err, errlen, "%s: out of memory loading the scene", who);
	} catch (const std::exception &ex) {
		lm_seterr(err, errlen, "%s: glTF load failed: %s", who, ex.what());
	} catch (...) {
		lm_seterr(err, errlen, "%s: glTF load failed (unknown exception)", who);
	}
	return nullptr;
}

} /* namespace */

extern "C" struct lm_scene *lm_scene_load_memory_max(const void *data, size_t len,
						      const char *name, size_t max_bytes,
						      char *err, size_t errlen)
{
	const char *who = name ? name : "(memory)";
	return guarded(who, err, errlen, [&]() -> lm_scene * {
		std::string e;
		lm_scene *s = load((const unsigned char *)data, len, name, nullptr, max_bytes, &e);
		if (!s)
			lm_seterr(err, errlen, "%s: %s", who, e.c_str());
		return s;
	});
}

extern "C" struct lm_scene *lm_scene_load_memory(const void *data, size_t len, const char *name,
						  char *err, size_t errlen)
{
	return lm_scene_load_memory_max(data, len, name, 0, err, errlen);
}

extern "C" struct lm_scene *lm_scene_load_file(const char *path, char *err, size_t errlen)
{
	return guarded(path, err, errlen, [&]() -> lm_scene * {
		size_t len = 0;
		char rerr[512] = "";
		std::unique_ptr<char, void (*)(void *)> buf(lm_read_file(path, &len, rerr, sizeof(rerr)),
							    free);
		if (!buf) {
			lm_seterr(err, errlen, "cannot read scene file %s", rerr);
			return nullptr;
		}
		std::string dir = ".";
		const char *sl = strrchr(path, '/');
		if (sl)
			dir = std::string(path, sl - path + (sl == path ? 1 : 0));
		std::string e;
		lm_scene *s = load((const unsigned char *)buf.get(), len, base_name(path).c_str(),
				   dir.c_str(), 0, &e);
		if (!s)
			lm_seterr(err, errlen, "%s: %s", path, e.c_str());
		return s;
	});
}
