/* test_gltf_validator.c -- the project's own scenes (every build/scenes .glb,
 * written by scenes/gen_*.c) pass Khronos's glTF validator (npm
 * gltf-validator, installed into tests/gltf-validator by
 * deploy/install-deps.sh) with no error and no warning; and the
 * validator, run the same way, does catch a broken file (the Cornell box
 * with its POSITION bounds removed), so a pass means something. */
#include "test.h"
#include "../scenes/gltf_write.h"

#include <dirent.h>
#include <jansson.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

/* Runs the validator over the files in list (shell words); its output
 * into out.  Returns its exit status (0: no error, no warning). */
static int validate(const char *list, char *out, size_t outlen)
{
	char cmd[8192];
	snprintf(cmd, sizeof(cmd), "node %s/tests/gltf-validator/validate.js %s 2>&1", lm_test_srcdir(),
		 list);
	FILE *p = popen(cmd, "r");
	size_t n = p ? fread(out, 1, outlen - 1, p) : 0;
	out[n] = 0;
	int st = p ? pclose(p) : -1;
	return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

LM_TEST(gltf_validator_passes_the_project_scenes)
{
	char path[1024], list[6000] = "", out[16384];
	snprintf(path, sizeof(path), "%s/tests/gltf-validator/node_modules/gltf-validator",
		 lm_test_srcdir());
	LM_CHECK(access(path, R_OK) == 0, "no %s (deploy/install-deps.sh: npm ci --prefix "
		 "tests/gltf-validator)", path);
	snprintf(path, sizeof(path), "%s/scenes", lm_test_builddir());
	DIR *d = opendir(path);
	LM_CHECK(d, "no %s", path);
	struct dirent *e;
	int n = 0;
	while ((e = readdir(d))) {
		size_t l = strlen(e->d_name);
		if (l > 4 && !strcmp(e->d_name + l - 4, ".glb")) {
			size_t k = strlen(list);
			snprintf(list + k, sizeof(list) - k, " '%s/%s'", path, e->d_name);
			n++;
		}
	}
	closedir(d);
	LM_CHECK(n >= 5, "%d scenes in %s", n, path);
	int rc = validate(list, out, sizeof(out));
	LM_CHECK(rc == 0, "the validator (exit %d) on the project's scenes:\n%s", rc, out);
	LM_NOTE("%d scenes, no error and no warning", n);

	/* the same run catches a broken file: Cornell without POSITION bounds */
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	FILE *f = fopen(path, "rb");
	LM_CHECK(f, "no %s", path);
	static unsigned char glb[1 << 20];
	size_t len = fread(glb, 1, sizeof(glb), f);
	fclose(f);
	uint32_t h[5], c[2];
	memcpy(h, glb, 20);
	json_t *j = json_loadb((const char *)glb + 20, h[3], 0, NULL);
	memcpy(c, glb + 20 + h[3], 8);
	LM_CHECK(j && 28 + h[3] + c[0] <= len, "cannot split %s", path);
	json_t *prim = json_array_get(json_object_get(json_array_get(json_object_get(j, "meshes"), 0),
						      "primitives"), 0);
	int pa = (int)json_integer_value(json_object_get(json_object_get(prim, "attributes"), "POSITION"));
	json_object_del(json_array_get(json_object_get(j, "accessors"), (size_t)pa), "max");
	char *text = json_dumps(j, JSON_COMPACT);
	void *bad;
	size_t badlen;
	LM_CHECK(gltfw_pack_glb(text, strlen(text), glb + 28 + h[3], c[0], &bad, &badlen) == 0, "pack");
	free(text);
	json_decref(j);
	snprintf(path, sizeof(path), "%s/no_bounds.glb", lm_test_tmpdir());
	f = fopen(path, "wb");
	LM_CHECK(f, "cannot write %s", path);
	fwrite(bad, 1, badlen, f);
	fclose(f);
	free(bad);
	snprintf(list, sizeof(list), "'%s'", path);
	rc = validate(list, out, sizeof(out));
	LM_CHECK(rc == 1 && strstr(out, "MESH_PRIMITIVE_POSITION_ACCESSOR_WITHOUT_BOUNDS"),
		 "the broken file passed (exit %d):\n%s", rc, out);
}
