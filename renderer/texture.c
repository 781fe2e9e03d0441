/* texture.c -- see texture.h.
 *
 * DESIGN
 * Owns: the decoding of texture images to RGBA8.  Not tinygltf's stb_image
 * path: the glTF fuzzer found tinygltf handing the decoder bufferView bytes
 * past the end of their buffer (the crash inputs in tests/fuzz/corpus_gltf),
 * and the daemon decodes uploads.  Here the caller passes bytes it has
 * checked; the decoders run with limits on the sides and the decoded size
 * (LM_TEXTURE_MAX_SIDE, LM_TEXTURE_MAX_BYTES) and on PNG chunk sizes.
 *
 * Threads: none; every function may run on any thread.
 */
#include "texture.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include <spng.h>
#include <turbojpeg.h>

/* Input larger than this is refused before looking at it. */
#define TEXTURE_MAX_INPUT ((size_t)1 << 30)

static int decode_png(const void *bytes, size_t size, struct lm_texture *out,
		      char *err, size_t errlen)
{
	spng_ctx *ctx = spng_ctx_new(0);
	struct spng_ihdr ihdr;
	unsigned char *px = NULL;
	size_t len = 0;
	int rc;
	if (!ctx) {
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	spng_set_image_limits(ctx, LM_TEXTURE_MAX_SIDE, LM_TEXTURE_MAX_SIDE);
	spng_set_chunk_limits(ctx, 1 << 24, 1 << 26);
	if ((rc = spng_set_png_buffer(ctx, bytes, size)) == 0 &&
	    (rc = spng_get_ihdr(ctx, &ihdr)) == 0 &&
	    (rc = spng_decoded_image_size(ctx, SPNG_FMT_RGBA8, &len)) == 0) {
		if (len > LM_TEXTURE_MAX_BYTES) {
			lm_seterr(err, errlen, "PNG of %ux%u is too large", ihdr.width, ihdr.height);
			spng_ctx_free(ctx);
			return -EINVAL;
		}
		if (!(px = malloc(len ? len : 1))) {
			lm_seterr(err, errlen, "out of memory");
			spng_ctx_free(ctx);
			return -ENOMEM;
		}
		rc = spng_decode_image(ctx, px, len, SPNG_FMT_RGBA8, SPNG_DECODE_TRNS);
	}
	spng_ctx_free(ctx);
	if (rc) {
		lm_seterr(err, errlen, "PNG: %s", spng_strerror(rc));
		free(px);
		return -EINVAL;
	}
	out->width = (int)ihdr.width;
	out->height = (int)ihdr.height;
	out->rgba = px;
	return 0;
}

static int decode_jpeg(const void *bytes, size_t size, struct lm_texture *out,
		       char *err, size_t errlen)
{
	tjhandle tj = tjInitDecompress();
	int w = 0, h = 0, sub = 0, cs = 0, rc = -EINVAL;
	unsigned char *px = NULL;
	if (!tj) {
		lm_seterr(err, errlen, "out of memory");
		return -ENOMEM;
	}
	if (tjDecompressHeader3(tj, bytes, (unsigned long)size, &w, &h, &sub, &cs) != 0) {
		lm_seterr(err, errlen, "JPEG: %s", tjGetErrorStr2(tj));
	} else if (w <= 0 || h <= 0 || w > LM_TEXTURE_MAX_SIDE || h > LM_TEXTURE_MAX_SIDE ||
		   (size_t)w * h * 4 > LM_TEXTURE_MAX_BYTES) {
		lm_seterr(err, errlen, "JPEG of %dx%d is too large", w, h);
	} else if (!(px = malloc((size_t)w * h * 4))) {
		lm_seterr(err, errlen, "out of memory");
		rc = -ENOMEM;
	} else if (tjDecompress2(tj, bytes, (unsigned long)size, px, w, 0, h, TJPF_RGBA, 0) != 0) {
		lm_seterr(err, errlen, "JPEG: %s", tjGetErrorStr2(tj));
		free(px);
	} else {
		out->width = w;
		out->height = h;
		out->rgba = px;
		rc = 0;
	}
	tjDestroy(tj);
	return rc;
}

int lm_texture_decode(const void *bytes, size_t size, struct lm_texture *out,
		      char *err, size_t errlen)
{
	const unsigned char *b = bytes;
	if (size > TEXTURE_MAX_INPUT) {
		lm_seterr(err, errlen, "larger than 1 GB");
		return -EINVAL;
	}
	if (size >= 8 && !memcmp(b, "\x89PNG\r\n\x1a\n", 8))
		return decode_png(bytes, size, out, err, errlen);
	if (size >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff)
		return decode_jpeg(bytes, size, out, err, errlen);
	lm_seterr(err, errlen, "neither PNG nor JPEG");
	return -EINVAL;
}

static float srgb_table[256];
static pthread_once_t srgb_once = PTHREAD_ONCE_INIT;

static void srgb_init(void)
{
	for (int i = 0; i < 256; i++) {
		float c = i / 255.0f;
		srgb_table[i] = c <= 0.04045f ? c / 12.92f : powf((c + 0.055f) / 1.055f, 2.4f);
	}
}

float lm_srgb_decode(unsigned char c)
{
	pthread_once(&srgb_once, srgb_init);
	return srgb_table[c];
}

static int level_side(int side, int k)
{
	int s = side >> k;
	return s < 1 ? 1 : s;
}

int lm_texture_mipmaps(struct lm_texture *t)
{
	if (t->mips || !t->rgba || t->width < 1 || t->height < 1)
		return 0;
	int n = 0;
	size_t total = 0;
	while (level_side(t->width, n) > 1 || level_side(t->height, n) > 1) {
		n++;
		total += (size_t)level_side(t->width, n) * level_side(t->height, n) * 4;
	}
	if (!n)
		return 0;
	unsigned char *m = malloc(total);
	if (!m)
		return -ENOMEM;
	const unsigned char *src = t->rgba;
	unsigned char *dst = m;
	for (int k = 1; k <= n; k++) {
		int sw = level_side(t->width, k - 1), sh = level_side(t->height, k - 1);
		int w = level_side(t->width, k), h = level_side(t->height, k);
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++)
				for (int c = 0; c < 4; c++) {
					int x0 = 2 * x < sw ? 2 * x : sw - 1, x1 = 2 * x + 1 < sw ? 2 * x + 1 : x0;
					int y0 = 2 * y < sh ? 2 * y : sh - 1, y1 = 2 * y + 1 < sh ? 2 * y + 1 : y0;
					unsigned sum = src[4 * ((size_t)y0 * sw + x0) + c] +
						       src[4 * ((size_t)y0 * sw + x1) + c] +
						       src[4 * ((size_t)y1 * sw + x0) + c] +
						       src[4 * ((size_t)y1 * sw + x1) + c];
					dst[4 * ((size_t)y * w + x) + c] = (unsigned char)((sum + 2) / 4);
				}
		src = dst;
		dst += (size_t)w * h * 4;
	}
	t->mips = m;
	t->nlevels = n;
	return 0;
}

void lm_texture_release(struct lm_texture *t)
{
	free(t->rgba);
	free(t->mips);
	t->rgba = t->mips = NULL;
	t->nlevels = 0;
}

/* Texel index along one axis of size n under a wrap mode. */
static int wrap_index(int i, int n, int mode)
{
	if (mode == LM_WRAP_CLAMP)
		return i < 0 ? 0 : i >= n ? n - 1 : i;
	if (mode == LM_WRAP_MIRROR) {
		int p = 2 * n;
		int k = i % p;
		if (k < 0)
			k += p;
		return k < n ? k : p - 1 - k;
	}
	int k = i % n;
	return k < 0 ? k + n : k;
}

static void texel(const unsigned char *px, int w, int h, int x, int y, const struct lm_texref *r,
		  int srgb, float out[4])
{
	x = wrap_index(x, w, r->wrap_s);
	y = wrap_index(y, h, r->wrap_t);
	const unsigned char *p = px + 4 * ((size_t)y * w + x);
	for (int c = 0; c < 4; c++)
		out[c] = srgb && c < 3 ? lm_srgb_decode(p[c]) : p[c] * (1.0f / 255.0f);
}

void lm_texture_texel(const struct lm_texture *t, const struct lm_texref *r, int x, int y,
		      int srgb, float out[4])
{
	if (!t->rgba || t->width <= 0 || t->height <= 0) {
		out[0] = out[1] = out[2] = out[3] = 1.0f;
		return;
	}
	texel(t->rgba, t->width, t->height, x, y, r, srgb, out);
}

/* One level, nearest or bilinear. */
static void sample_level(const struct lm_texture *t, int k, const struct lm_texref *r, float u,
			 float v, int nearest, int srgb, float out[4])
{
	const unsigned char *px = t->rgba;
	int w = t->width, h = t->height;
	if (k > 0) {
		px = t->mips;
		for (int i = 1; i < k; i++)
			px += (size_t)level_side(t->width, i) * level_side(t->height, i) * 4;
		w = level_side(t->width, k);
		h = level_side(t->height, k);
	}
	float fx = u * w, fy = v * h;
	if (nearest) {
		texel(px, w, h, (int)floorf(fx), (int)floorf(fy), r, srgb, out);
		return;
	}
	fx -= 0.5f;
	fy -= 0.5f;
	float x0 = floorf(fx), y0 = floorf(fy), ax = fx - x0, ay = fy - y0;
	float a[4], b[4], c[4], d[4];
	int ix = (int)x0, iy = (int)y0;
	texel(px, w, h, ix, iy, r, srgb, a);
	texel(px, w, h, ix + 1, iy, r, srgb, b);
	texel(px, w, h, ix, iy + 1, r, srgb, c);
	texel(px, w, h, ix + 1, iy + 1, r, srgb, d);
	for (int q = 0; q < 4; q++)
		out[q] = (1 - ay) * ((1 - ax) * a[q] + ax * b[q]) + ay * ((1 - ax) * c[q] + ax * d[q]);
}

void lm_texture_sample(const struct lm_texture *t, const struct lm_texref *r, float u, float v,
		       float lod, int srgb, float out[4])
{
	float tu = r->xf[0] * u + r->xf[1] * v + r->xf[2];
	float tv = r->xf[3] * u + r->xf[4] * v + r->xf[5];
	if (!isfinite(tu) || !isfinite(tv) || !t->rgba) {
		out[0] = out[1] = out[2] = out[3] = 1.0f;
		return;
	}
	/* keep the coordinates small so that float texel indices stay exact */
	if (r->wrap_s != LM_WRAP_CLAMP)
		tu -= 2.0f * floorf(0.5f * tu);
	if (r->wrap_t != LM_WRAP_CLAMP)
		tv -= 2.0f * floorf(0.5f * tv);
	if (!(lod > 0.0f) || !r->mip || !t->nlevels) {
		int nearest = lod > 0.0f ? r->min_nearest : r->mag_nearest;
		sample_level(t, 0, r, tu, tv, nearest, srgb, out);
		return;
	}
	if (lod > (float)t->nlevels)
		lod = (float)t->nlevels;
	if (r->mip == 1) {
		sample_level(t, (int)(lod + 0.5f), r, tu, tv, r->min_nearest, srgb, out);
		return;
	}
	int k = (int)lod;
	float f = lod - k;
	float a[4], b[4];
	sample_level(t, k, r, tu, tv, r->min_nearest, srgb, a);
	if (f > 0.0f && k < t->nlevels) {
		sample_level(t, k + 1, r, tu, tv, r->min_nearest, srgb, b);
		for (int q = 0; q < 4; q++)
			a[q] = (1 - f) * a[q] + f * b[q];
	}
	memcpy(out, a, sizeof(a));
}
