/* texture.h -- a scene's texture images decoded to RGBA8: PNG through
 * libspng, JPEG through libjpeg-turbo (the two formats glTF allows), with
 * size limits, so that a daemon can decode uploaded files.
 *
 * The glTF loader (scene_gltf.cc) hands over the image bytes it found; an
 * image that fails here is reported as a warning and leaves its material
 * with the factor alone (texture index -1), the rest of the file loads.
 * Sampling (lm_texture_sample): wrap modes, nearest or bilinear, and
 * mipmaps (box-filtered levels of the stored values) with nearest or
 * linear blending between levels, as a glTF sampler asks.
 */
#ifndef LM_TEXTURE_H
#define LM_TEXTURE_H

#include <stddef.h>

#include "scene.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Largest side and largest decoded size (RGBA8 bytes) accepted. */
#define LM_TEXTURE_MAX_SIDE 16384
#define LM_TEXTURE_MAX_BYTES ((size_t)256 << 20)

/* Decodes the PNG or JPEG in bytes[0, size) to RGBA8 (alpha 255 where the
 * image has none).  On success fills *out: width, height and rgba, a
 * malloc'd width*height*4 buffer the caller frees, and returns 0.  On
 * error returns -EINVAL (not PNG or JPEG, corrupt, too large) or -ENOMEM,
 * writes the reason to err, and leaves *out untouched. */
int lm_texture_decode(const void *bytes, size_t size, struct lm_texture *out,
		      char *err, size_t errlen);

/* Builds t's mip levels (scene.h), each texel the mean of the 2x2 (or
 * 2x1) texels above it, in the stored values.  Returns 0 or -ENOMEM (then
 * t has none and samples its base level only). */
int lm_texture_mipmaps(struct lm_texture *t);
/* Frees the pixels and levels of t. */
void lm_texture_release(struct lm_texture *t);

/* The texel values at (u, v) (after r's transform, wrap and filters; see
 * struct lm_texref) on level lod (log2 of the texels one sample covers on
 * the base level; <= 0: magnified), RGBA in [0, 1]; srgb: RGB decoded from
 * sRGB to linear before filtering. */
void lm_texture_sample(const struct lm_texture *t, const struct lm_texref *r, float u, float v,
		       float lod, int srgb, float out[4]);
/* The sRGB decoding of one 8-bit value. */
/* Texel (x, y) of t's base level under r's wrap modes (no transform, no
 * filter), decoded from sRGB where srgb is set: what a nearest sample
 * inside that texel returns (1s for a texture without pixels). */
void lm_texture_texel(const struct lm_texture *t, const struct lm_texref *r, int x, int y,
		      int srgb, float out[4]);
float lm_srgb_decode(unsigned char c);

#ifdef __cplusplus
}
#endif

#endif
