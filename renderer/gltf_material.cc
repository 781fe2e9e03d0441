/* gltf_material.cc -- a glTF file's images and materials (see
 * scene_gltf.cc's DESIGN for what is read): images decoded to RGBA8 by
 * texture.c as tinygltf meets them (or, in bufferViews, once the views
 * are checked), the scene's textures in the order materials use them, and
 * each material's factors, textures, samplers and texture transforms.
 */
#include "gltf_local.hh"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>

extern "C" {
#include "texture.h"
#include "util.h"
}

namespace lm_gltf {

/* Decodes image i; a failure is a warning and leaves it without pixels. */
void textures::decode(size_t i, const unsigned char *bytes, size_t size, std::string *warn)
{
	if (decoded.size() <= i)
		decoded.resize(i + 1, lm_texture{ 0, 0, nullptr, nullptr, 0 });
	free(decoded[i].rgba);
	decoded[i] = lm_texture{ 0, 0, nullptr, nullptr, 0 };
	char e[512] = "";
	if (lm_texture_decode(bytes, size, &decoded[i], e, sizeof(e)) != 0) {
		problems.push_back(fmt("image %zu not decoded: %s", i, e));
		if (warn)
			*warn += problems.back() + "\n";
	}
}

/* The scene texture for a glTF texture index, moved from the decoded
 * images on first use; -1 when it has no decoded image. */
int textures::texture_for(const Model &m, int ti)
{
	if (ti < 0 || (size_t)ti >= m.textures.size())
		return -1;
	int ii = m.textures[ti].source;
	if (ii < 0 || (size_t)ii >= m.images.size())
		return -1;
	if (image_to_tex[ii] != -2)
		return image_to_tex[ii];
	image_to_tex[ii] = -1;
	if (!decoded[ii].rgba)
		return -1;
	used.push_back(decoded[ii]);
	decoded[ii].rgba = nullptr;
	image_to_tex[ii] = (int)used.size() - 1;
	return image_to_tex[ii];
}

/* tinygltf's image hook: PNG and JPEG go to texture.c, not to tinygltf's
 * own decoder.  An image in a bufferView is left for decode_buffer_images:
 * tinygltf hands over bufferView bytes without checking them against the
 * buffer's size (the fuzzer read past a buffer that way).  Images from
 * URIs arrive as their own, correctly sized data. */
bool load_image(tinygltf::Image *img, const int idx, std::string *, std::string *warn, int, int,
		const unsigned char *bytes, int size, void *user)
{
	img->image.clear();
	if (img->bufferView < 0)
		static_cast<textures *>(user)->decode((size_t)idx, bytes, size > 0 ? (size_t)size : 0,
						      warn);
	return true;
}

/* Decodes the images stored in bufferViews, after checking each view lies
 * inside its buffer. */
void decode_buffer_images(const Model &m, textures *tex, std::string *warn)
{
	tex->decoded.resize(m.images.size(), lm_texture{ 0, 0, nullptr, nullptr, 0 });
	tex->image_to_tex.assign(m.images.size(), -2);
	for (size_t i = 0; i < m.images.size(); i++) {
		const tinygltf::Image &im = m.images[i];
		if (im.bufferView < 0 || tex->decoded[i].rgba)
			continue;
		if ((size_t)im.bufferView >= m.bufferViews.size()) {
			tex->problems.push_back(fmt("image %zu: bufferView %d does not exist", i,
						    im.bufferView));
			*warn += tex->problems.back() + "\n";
			continue;
		}
		const tinygltf::BufferView &bv = m.bufferViews[(size_t)im.bufferView];
		if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size()) {
			tex->problems.push_back(fmt("image %zu: buffer %d does not exist", i, bv.buffer));
			*warn += tex->problems.back() + "\n";
			continue;
		}
		const std::vector<unsigned char> &buf = m.buffers[(size_t)bv.buffer].data;
		if (bv.byteOffset > buf.size() || bv.byteLength > buf.size() - bv.byteOffset) {
			tex->problems.push_back(fmt("image %zu: bufferView %d runs past the end of "
						    "its buffer", i, im.bufferView));
			*warn += tex->problems.back() + "\n";
			continue;
		}
		tex->decode(i, buf.data() + bv.byteOffset, bv.byteLength, warn);
	}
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

/* A glTF sampler's wrap mode. */
static int wrap_mode(int w)
{
	return w == TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE ? LM_WRAP_CLAMP
	       : w == TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT ? LM_WRAP_MIRROR : LM_WRAP_REPEAT;
}

/* A texture reference: the scene texture, the sampler's wrap modes and
 * filters (no sampler or no filter: LINEAR / LINEAR_MIPMAP_LINEAR), the
 * texCoord set and KHR_texture_transform (offset, rotation, scale,
 * texCoord override), uv' = T R S uv as the extension defines. */
static void texref_from(const Model &m, textures *tex, int index, int texcoord,
			const tinygltf::ExtensionMap &ext, lm_texref *r)
{
	lm_texref_init(r);
	r->index = tex->texture_for(m, index);
	r->texcoord = texcoord == 1 ? 1 : 0;
	if (r->index < 0)
		return;
	int si = m.textures[index].sampler;
	if (si >= 0 && (size_t)si < m.samplers.size()) {
		const tinygltf::Sampler &sm = m.samplers[si];
		r->wrap_s = wrap_mode(sm.wrapS);
		r->wrap_t = wrap_mode(sm.wrapT);
		r->mag_nearest = sm.magFilter == TINYGLTF_TEXTURE_FILTER_NEAREST;
		switch (sm.minFilter) {
		case TINYGLTF_TEXTURE_FILTER_NEAREST:
			r->min_nearest = 1, r->mip = 0;
			break;
		case TINYGLTF_TEXTURE_FILTER_LINEAR:
			r->mip = 0;
			break;
		case TINYGLTF_TEXTURE_FILTER_NEAREST_MIPMAP_NEAREST:
			r->min_nearest = 1, r->mip = 1;
			break;
		case TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_NEAREST:
			r->mip = 1;
			break;
		case TINYGLTF_TEXTURE_FILTER_NEAREST_MIPMAP_LINEAR:
			r->min_nearest = 1, r->mip = 2;
			break;
		default:
			r->mip = 2;
		}
	}
	auto it = ext.find("KHR_texture_transform");
	if (it == ext.end() || !it->second.IsObject())
		return;
	const tinygltf::Value &x = it->second;
	float off[2] = { 0, 0 }, sc[2] = { 1, 1 }, rot = 0;
	num_array(x.Get("offset"), 2, off);
	num_array(x.Get("scale"), 2, sc);
	if (x.Has("rotation") && x.Get("rotation").IsNumber())
		rot = (float)x.Get("rotation").GetNumberAsDouble();
	if (x.Has("texCoord") && x.Get("texCoord").IsInt())
		r->texcoord = x.Get("texCoord").GetNumberAsInt() == 1 ? 1 : 0;
	float c = std::cos(rot), sn = std::sin(rot);
	float xf[6] = { c * sc[0], sn * sc[1], off[0], -sn * sc[0], c * sc[1], off[1] };
	bool ok = true;
	for (float v : xf)
		ok = ok && std::isfinite(v);
	if (ok)
		memcpy(r->xf, xf, sizeof(xf));
}

/* One glTF material; false when a factor is non-finite or an emission
 * negative.  A material without pbrMetallicRoughness has tinygltf's
 * defaults, the specification's: base colour 1, metallic 1, roughness 1. */
static bool material_from(const tinygltf::Material &gm, const Model &m, textures *tex,
			  lm_material *out)
{
	lm_material &o = *out;
	const tinygltf::PbrMetallicRoughness &pbr = gm.pbrMetallicRoughness;
	for (int c = 0; c < 4; c++)
		o.base_color[c] = pbr.baseColorFactor.size() == 4 ? (float)pbr.baseColorFactor[c] : 1.0f;
	o.metallic = (float)pbr.metallicFactor;
	o.roughness = (float)pbr.roughnessFactor;
	texref_from(m, tex, pbr.baseColorTexture.index, pbr.baseColorTexture.texCoord,
		    pbr.baseColorTexture.extensions, &o.base);
	o.base_texture = o.base.index;
	texref_from(m, tex, pbr.metallicRoughnessTexture.index, pbr.metallicRoughnessTexture.texCoord,
		    pbr.metallicRoughnessTexture.extensions, &o.mr);
	texref_from(m, tex, gm.normalTexture.index, gm.normalTexture.texCoord,
		    gm.normalTexture.extensions, &o.normal);
	o.normal.scale = std::isfinite(gm.normalTexture.scale) ? (float)gm.normalTexture.scale : 1.0f;
	texref_from(m, tex, gm.emissiveTexture.index, gm.emissiveTexture.texCoord,
		    gm.emissiveTexture.extensions, &o.emission);
	o.alpha_mode = gm.alphaMode == "MASK" ? LM_ALPHA_MASK
		       : gm.alphaMode == "BLEND" ? LM_ALPHA_BLEND : LM_ALPHA_OPAQUE;
	o.alpha_cutoff = std::isfinite(gm.alphaCutoff) ? (float)gm.alphaCutoff : 0.5f;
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
	return finite && std::isfinite(o.metallic) && std::isfinite(o.roughness);
}

/* The glTF materials, then the default one when a primitive had none (at
 * least one material in all). */
bool build_materials(lm_scene *s, const Model &m, bool with_default, textures *tex,
		     std::string *err)
{
	size_t nmat = m.materials.size() + (with_default ? 1 : 0);
	if (nmat == 0)
		nmat = 1;
	s->materials = (lm_material *)calloc(nmat, sizeof(lm_material));
	if (!s->materials)
		throw std::bad_alloc();
	s->nmaterials = nmat;
	for (size_t i = 0; i < nmat; i++) {
		lm_material &o = s->materials[i];
		o = lm_material{};
		o.base_color[0] = o.base_color[1] = o.base_color[2] = 0.8f;
		o.base_color[3] = 1;
		o.base_texture = -1;
		o.roughness = 1;
		lm_texref_init(&o.base);
		lm_texref_init(&o.mr);
		lm_texref_init(&o.normal);
		lm_texref_init(&o.emission);
		o.alpha_cutoff = 0.5f;
		if (i < m.materials.size() && !material_from(m.materials[i], m, tex, &o)) {
			*err = fmt("material %zu (\"%s\") has non-finite or negative factors", i,
				   m.materials[i].name.c_str());
			return false;
		}
	}
	return true;
}

} /* namespace lm_gltf */
