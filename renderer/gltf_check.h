/* gltf_check.h -- the checks on a glTF file's bytes before tinygltf parses
 * them: the size, the framing (a .glb container or a JSON object), the glTF
 * version and animation channels tinygltf would drop.  Private to the glTF loader
 * (scene_gltf.cc).
 *
 * Each check returns 0 when the file passes, or a negative errno-style
 * code with one line in err naming the problem (the loader prefixes the
 * scene's name).
 */
#ifndef LM_GLTF_CHECK_H
#define LM_GLTF_CHECK_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Where the parts of a checked file lie (pointers into the caller's data). */
struct lm_gltf_frame {
	int binary;                /* a .glb container (else a JSON text) */
	int has_bin;               /* .glb: a binary chunk follows the JSON */
	size_t len;                /* bytes to parse: the .glb's declared length */
	const unsigned char *json; /* the JSON text (the .glb's JSON chunk) */
	size_t json_len;
};

/* Checks the size (tinygltf takes 32-bit lengths), the .glb header and
 * chunk lengths against len, or that a text file holds a JSON object
 * (after an optional BOM and white space).  Fills *f; -EINVAL on error. */
int lm_gltf_check_frame(const unsigned char *data, size_t len, struct lm_gltf_frame *f,
			char *err, size_t errlen);

/* tinygltf drops an animation channel without a sampler or a target
 * node (KHR_animation_pointer's channels name none) without a word, and
 * numbers the rest as if it were not there; so the JSON's channels are
 * checked first (read with jansson only when the text has "animations"):
 * each needs an integer "sampler" and a "target" with an integer "node"
 * and a string "path".  -ENOTSUP with the animation (and its name) and
 * the channel named. */
int lm_gltf_check_channels(const unsigned char *json, size_t len, char *err, size_t errlen);

/* A glTF 1.0 file parses badly or not at all as 2.0 (tinygltf says the
 * "asset" object is missing, or finds no meshes); this names what the file
 * is instead.  version: tinygltf's asset.version when it parsed the file,
 * else NULL, and then the JSON is read with jansson (asset.version "1.x" or
 * 1, or no asset and meshes as an object, as the oldest exporters wrote).
 * -ENOTSUP for a file that is not glTF 2.x. */
int lm_gltf_check_version(const unsigned char *json, size_t len, const char *version,
			  char *err, size_t errlen);

/* The glTF extensions the loader implements, NULL-terminated (README:
 * the glTF section lists them).  A file whose extensionsRequired names
 * another is refused; one it only uses is ignored and reported
 * (lm_scene.ignored_extensions). */
extern const char *const lm_gltf_extensions[];
int lm_gltf_extension_supported(const char *name);

#ifdef __cplusplus
}
#endif

#endif
