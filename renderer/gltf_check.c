/* gltf_check.c -- see gltf_check.h.
 *
 * DESIGN
 * Owns: what is decided from a glTF file's raw bytes, before tinygltf
 * sees them.  The .glb container is 12 bytes of header (magic "glTF",
 * version 2, total length), then chunks of (length, type, data): JSON
 * first, an optional BIN chunk after it; every length is checked against
 * what is present.  JSON is read with jansson only for the questions
 * tinygltf answers badly (Draco, glTF 1.0, animation channels it drops).
 *
 * Threads: none; every function may run on any thread.
 */
#include "gltf_check.h"
#include "util.h"

#include <errno.h>
#include <stdint.h>
#include <string.h>

#include <jansson.h>

#define GLB_CHUNK_JSON 0x4E4F534Au

static int is_json_space(unsigned char c)
{
	return c == ' ' || c == '\t' || c == '\r' || c == '\n';
}

/* A text file must hold a JSON object: '{' after an optional UTF-8 BOM and
 * white space. */
static int check_json_text(const unsigned char *data, size_t len, char *err, size_t errlen)
{
	size_t i = 0;
	if (len >= 3 && memcmp(data, "\xEF\xBB\xBF", 3) == 0)
		i = 3;
	while (i < len && is_json_space(data[i]))
		i++;
	if (i >= len || data[i] != '{') {
		lm_seterr(err, errlen, "not a glTF file (neither .glb magic nor a JSON object)");
		return -EINVAL;
	}
	return 0;
}

/* The 12-byte header: version 2 and a declared length that is present. */
static int check_glb_header(const unsigned char *d, size_t len, size_t *total,
			    char *err, size_t errlen)
{
	uint32_t h[3];
	if (len < 12) {
		lm_seterr(err, errlen, "truncated .glb: %zu bytes, less than its 12-byte header", len);
		return -EINVAL;
	}
	memcpy(h, d, 12);
	if (h[1] == 1) {
		lm_seterr(err, errlen,
			  "glTF 1.0 is not supported (.glb container version 1; need glTF 2.0)");
		return -EINVAL;
	}
	if (h[1] != 2) {
		lm_seterr(err, errlen, "unsupported .glb container version %u (need 2)", h[1]);
		return -EINVAL;
	}
	if (h[2] > len) {
		lm_seterr(err, errlen, "truncated .glb: header declares %u bytes, only %zu present",
			  h[2], len);
		return -EINVAL;
	}
	*total = h[2];
	return 0;
}

/* The JSON chunk, then the binary chunk if there is room for its header. */
static int check_glb_chunks(const unsigned char *d, struct lm_gltf_frame *f,
			    char *err, size_t errlen)
{
	size_t total = f->len;
	uint32_t c[2];
	if (total < 20) {
		lm_seterr(err, errlen, "truncated .glb: no JSON chunk");
		return -EINVAL;
	}
	memcpy(c, d + 12, 8);
	if (c[1] != GLB_CHUNK_JSON) {
		lm_seterr(err, errlen, "malformed .glb: the first chunk is not JSON");
		return -EINVAL;
	}
	if ((size_t)c[0] > total - 20) {
		lm_seterr(err, errlen, "truncated .glb: JSON chunk of %u bytes runs past the end", c[0]);
		return -EINVAL;
	}
	f->json = d + 20;
	f->json_len = c[0];
	size_t off = 20 + (size_t)c[0];
	f->has_bin = total - off >= 8;
	if (f->has_bin) {
		memcpy(c, d + off, 8);
		if ((size_t)c[0] > total - off - 8) {
			lm_seterr(err, errlen,
				  "truncated .glb: binary chunk of %u bytes runs past the end", c[0]);
			return -EINVAL;
		}
	}
	return 0;
}

int lm_gltf_check_frame(const unsigned char *data, size_t len, struct lm_gltf_frame *f,
			char *err, size_t errlen)
{
	memset(f, 0, sizeof(*f));
	if (len > 0xFFFFFFF0u) {
		lm_seterr(err, errlen, "file too large for tinygltf (more than 4 GiB)");
		return -EINVAL;
	}
	f->binary = len >= 4 && memcmp(data, "glTF", 4) == 0;
	if (!f->binary) {
		f->len = f->json_len = len;
		f->json = data;
		return check_json_text(data, len, err, errlen);
	}
	int rc = check_glb_header(data, len, &f->len, err, errlen);
	return rc ? rc : check_glb_chunks(data, f, err, errlen);
}

/* Channel k of animation an (number i): a sampler, a target node, a path. */
static int check_channel(json_t *an, size_t i, size_t k, json_t *ch, char *err, size_t errlen)
{
	const char *name = json_string_value(json_object_get(an, "name"));
	char where[160];
	if (name)
		snprintf(where, sizeof(where), "animation %zu (\"%.80s\") channel %zu", i, name, k);
	else
		snprintf(where, sizeof(where), "animation %zu channel %zu", i, k);
	json_t *target = json_object_get(ch, "target");
	json_t *path = json_object_get(target, "path");
	if (!json_is_integer(json_object_get(ch, "sampler"))) {
		lm_seterr(err, errlen, "%s has no sampler", where);
	} else if (!json_is_object(target)) {
		lm_seterr(err, errlen, "%s has no target", where);
	} else if (!json_is_integer(json_object_get(target, "node"))) {
		lm_seterr(err, errlen, "%s: no target node (path \"%.40s\"; channels without a node, "
			  "as KHR_animation_pointer writes them, are not supported)", where,
			  json_is_string(path) ? json_string_value(path) : "");
	} else if (!json_is_string(path)) {
		lm_seterr(err, errlen, "%s: the target has no path", where);
	} else {
		return 0;
	}
	return -ENOTSUP;
}

int lm_gltf_check_channels(const unsigned char *json, size_t len, char *err, size_t errlen)
{
	static const char key[] = "\"animations\"";
	if (!memmem(json, len, key, sizeof(key) - 1))
		return 0;
	json_t *root = json_loadb((const char *)json, len, 0, NULL);
	int rc = 0;
	size_t i, k;
	json_t *an, *ch;
	json_array_foreach(json_object_get(root, "animations"), i, an) {
		json_array_foreach(json_object_get(an, "channels"), k, ch) {
			if ((rc = check_channel(an, i, k, ch, err, errlen)) != 0)
				break;
		}
		if (rc)
			break;
	}
	json_decref(root);
	return rc;
}

/* The version check on the JSON itself, when tinygltf could not parse it. */
static int check_version_json(const unsigned char *json, size_t len, char *err, size_t errlen)
{
	json_t *root = json_loadb((const char *)json, len, 0, NULL);
	json_t *v = json_object_get(json_object_get(root, "asset"), "version");
	int rc = -ENOTSUP;
	if (json_is_string(v) && json_string_value(v)[0] != '2')
		lm_seterr(err, errlen, "glTF %.20s is not supported (asset.version \"%.20s\"; need 2.0)",
			  json_string_value(v), json_string_value(v));
	else if (json_is_number(v) && json_number_value(v) < 2)
		lm_seterr(err, errlen, "glTF 1.0 is not supported (asset.version %g; need 2.0)",
			  json_number_value(v));
	else if (!v && json_is_object(json_object_get(root, "meshes")))
		lm_seterr(err, errlen, "glTF 1.0 is not supported (no asset.version, meshes as an "
			  "object; need 2.0)");
	else
		rc = 0;
	json_decref(root);
	return rc;
}

int lm_gltf_check_version(const unsigned char *json, size_t len, const char *version,
			  char *err, size_t errlen)
{
	if (!version)
		return check_version_json(json, len, err, errlen);
	if (version[0] == '2' && (version[1] == '\0' || version[1] == '.'))
		return 0;
	lm_seterr(err, errlen, "glTF %.20s is not supported (asset.version \"%.20s\"; need 2.0)",
		  version, version);
	return -ENOTSUP;
}

const char *const lm_gltf_extensions[] = {
	"KHR_lights_punctual",
	"KHR_materials_emissive_strength",
	"KHR_texture_transform",
	"KHR_mesh_quantization",
	"KHR_draco_mesh_compression",
	"EXT_meshopt_compression",
	NULL,
};

int lm_gltf_extension_supported(const char *name)
{
	for (const char *const *e = lm_gltf_extensions; name && *e; e++)
		if (!strcmp(*e, name))
			return 1;
	return 0;
}
