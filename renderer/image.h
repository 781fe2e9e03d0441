/* image.h -- float RGB images and their files: EXR through OpenEXR's C
 * API, PNG through libspng, and the relative RMS error of docs/design.md ("The matrix").
 * Row 0 is the top of the image. */
#ifndef LM_IMAGE_H
#define LM_IMAGE_H

#include <stddef.h>

struct lm_image {
	int width, height;
	float *rgb; /* width*height*3, linear radiance */
};

enum lm_exr_compression { LM_EXR_ZIP = 0, LM_EXR_PIZ, LM_EXR_NONE };

struct lm_exr_options {
	int half;                          /* 0: float channels, 1: half */
	enum lm_exr_compression compression;
};

/* NULL on allocation failure or a bad size; pixels are zero. */
struct lm_image *lm_image_create(int width, int height);
void lm_image_free(struct lm_image *img);

/* Writes R, G, B channels.  opts NULL: float, ZIP. */
int lm_image_write_exr(const struct lm_image *img, const char *path,
		       const struct lm_exr_options *opts, char *err, size_t errlen);
/* The same into a malloc'd buffer (*data, *len) the caller frees. */
int lm_image_encode_exr(const struct lm_image *img, const struct lm_exr_options *opts,
			void **data, size_t *len, char *err, size_t errlen);
/* Reads R, G, B (half or float) of a scanline or tiled EXR. */
struct lm_image *lm_image_read_exr(const char *path, char *err, size_t errlen);

/* 8-bit sRGB PNG after scaling by 2^exposure; level: zlib level (1 fast). */
int lm_image_write_png(const struct lm_image *img, const char *path, float exposure,
		       char *err, size_t errlen);
int lm_image_encode_png(const struct lm_image *img, float exposure, int level,
			void **data, size_t *len, char *err, size_t errlen);

/* sqrt(sum (a - ref)^2) / sqrt(sum ref^2) over pixels and channels;
 * -1 if the sizes differ, 0 if both are black, INFINITY if only ref is. */
double lm_image_rel_rms(const struct lm_image *a, const struct lm_image *ref);

/* Writes a file by extension (.exr or .png). */
int lm_image_write(const struct lm_image *img, const char *path, float exposure,
		   const struct lm_exr_options *opts, char *err, size_t errlen);

#endif
