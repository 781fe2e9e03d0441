/* test_assimp_sweep.c -- the "Done when" sweep of issue 18: every glTF
 * file of Debian's assimp-testmodels through `lumatrix render ... --method
 * mrcs` (32x32, 500 VPLs, ray visibility, one sample a pixel: about 0.1 s
 * a file).  A file the loader takes has triangles, so it must render (a
 * lit image; unlit models get the default sky and sun); a file it refuses
 * must be refused with one line naming the file and the problem, never a
 * method's internal failure ("render failed", "(-22)"). */
#include "test.h"

#include "image.h"

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#define MODELS "/usr/share/assimp/models"
#define MAX_FILES 256

static int has_ext(const char *name, const char *ext)
{
	size_t n = strlen(name), e = strlen(ext);
	return n > e && !strcmp(name + n - e, ext);
}

/* Appends the .gltf and .glb files under dir (recursively) to files. */
static void find_models(const char *dir, char files[][512], int *n)
{
	DIR *d = opendir(dir);
	struct dirent *e;
	while (d && (e = readdir(d)) && *n < MAX_FILES) {
		char path[512];
		struct stat st;
		if (e->d_name[0] == '.')
			continue;
		snprintf(path, sizeof(path), "%s/%s", dir, e->d_name);
		if (stat(path, &st) != 0)
			continue;
		if (S_ISDIR(st.st_mode))
			find_models(path, files, n);
		else if (has_ext(e->d_name, ".gltf") || has_ext(e->d_name, ".glb"))
			snprintf(files[(*n)++], 512, "%s", path);
	}
	if (d)
		closedir(d);
}

LM_TEST(assimp_sweep_renders_or_refuses_in_one_line)
{
	static char files[MAX_FILES][512];
	int n = 0, rendered = 0, refused = 0;
	find_models(MODELS "/glTF2", files, &n);
	find_models(MODELS "/glTF", files, &n);
	LM_CHECK(n >= 40, "%d glTF files under %s (package assimp-testmodels)", n, MODELS);
	char out[4096], args[1200], exr[512], err[256];
	snprintf(exr, sizeof(exr), "%s/sweep.exr", lm_test_tmpdir());
	for (int i = 0; i < n; i++) {
		remove(exr);
		snprintf(args, sizeof(args),
			 "render '%s' --method mrcs --vpls 500 --rows 20 --columns 50 --width 32 "
			 "--height 32 --spp 1 --visibility raytrace --quiet -o %s",
			 files[i], exr);
		int rc = lm_test_run_cli(args, out, sizeof(out));
		const char *name = files[i] + strlen(MODELS) + 1;
		if (rc == 0) {
			struct lm_image *img = lm_image_read_exr(exr, err, sizeof(err));
			LM_CHECK(img, "%s: exit 0 but %s", name, err);
			double sum = 0;
			for (size_t k = 0; k < (size_t)img->width * img->height * 3; k++)
				sum += img->rgb[k];
			lm_image_free(img);
			LM_CHECK(sum > 0, "%s: a black image", name);
			rendered++;
			continue;
		}
		size_t len = strlen(out);
		int lines = 0;
		for (size_t k = 0; k < len; k++)
			lines += out[k] == '\n';
		LM_CHECK(rc == 1 || rc == 2, "%s: exit %d: %s", name, rc, out);
		LM_CHECK(lines == 1 && out[len - 1] == '\n' && !strncmp(out, "lumatrix: ", 10),
			 "%s: not one line: %s", name, out);
		LM_CHECK(strstr(out, files[i]), "%s: the line does not name the file: %s", name, out);
		LM_CHECK(!strstr(out, "render failed") && !strstr(out, "(-"),
			 "%s: loaded but did not render: %s", name, out);
		LM_NOTE("%s", out[len - 1] == '\n' ? (out[len - 1] = 0, out) : out);
		refused++;
	}
	LM_NOTE("%d files: %d rendered, %d refused", n, rendered, refused);
}
