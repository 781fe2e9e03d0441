/* cli_compare.c -- `lumatrix compare A.exr REFERENCE.exr`: prints the
 * relative RMS error of A against the reference (image.h's
 * lm_image_rel_rms, the figure every test and benchmark quotes).
 *
 * DESIGN: reads both files, prints one number on stdout; exit 2 for a
 * wrong argument count or a file that is not there (or not readable), 1
 * for a file that is not an EXR or different sizes.
 */
#include "cli_local.h"
#include "image.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

int lm_cli_compare(int argc, char **argv)
{
	char err[512];
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("compare", stdout);
		return 0;
	}
	if (argc != 2) {
		fprintf(stderr, "lumatrix: compare needs two EXR files: IMAGE REFERENCE\n");
		return 2;
	}
	for (int i = 0; i < 2; i++) /* a missing input is a bad argument, as in render */
		if (access(argv[i], R_OK) != 0) {
			fprintf(stderr, "lumatrix: compare: %s: %s\n", argv[i], strerror(errno));
			return 2;
		}
	struct lm_image *a = lm_image_read_exr(argv[0], err, sizeof(err));
	if (!a) {
		fprintf(stderr, "lumatrix: compare: %s\n", err);
		return 1;
	}
	struct lm_image *b = lm_image_read_exr(argv[1], err, sizeof(err));
	if (!b) {
		fprintf(stderr, "lumatrix: compare: %s\n", err);
		lm_image_free(a);
		return 1;
	}
	double e = lm_image_rel_rms(a, b);
	int rc = 0;
	if (e < 0) {
		fprintf(stderr, "lumatrix: compare: sizes differ (%dx%d vs %dx%d)\n", a->width,
			a->height, b->width, b->height);
		rc = 1;
	} else {
		printf("%.6f\n", e);
	}
	lm_image_free(a);
	lm_image_free(b);
	return rc;
}
