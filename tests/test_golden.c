/* test_golden.c -- bit-exactness of every method against checksums
 * recorded before the issue-19 restructure (main at c3b7392).
 *
 * For fixed seeds, each method renders cornell and temple small (48x36,
 * 2000 VPLs, ray-traced visibility so no GL driver enters the result,
 * threads pinned) and the FNV-1a hash of the float pixels must equal the
 * recorded one; the CLI's EXR of two renders is read back and hashed the
 * same way.  A refactoring that changes a single bit of any image fails
 * here.  A deliberate change of the images records new values: the failure
 * message prints the hash it got.
 */
#include "test.h"

#include "bvh.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "vpl.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

/* FNV-1a over the float pixels' bytes. */
static uint64_t golden_hash(const struct lm_image *img)
{
	const unsigned char *p = (const unsigned char *)img->rgb;
	size_t n = (size_t)img->width * img->height * 3 * sizeof(float);
	uint64_t h = 14695981039346656037ull;
	for (size_t i = 0; i < n; i++) {
		h ^= p[i];
		h *= 1099511628211ull;
	}
	return h;
}

struct golden_case {
	const char *scene;
	enum lm_method method;
	uint64_t hash;
};

/* Recorded at c3b7392 with golden_params below; lightslice's re-recorded
 * with the slice probe (issue 25), which changes its images on purpose;
 * all re-recorded with the glTF BRDF (issue 34: GGX in place of
 * Blinn-Phong, rough dielectrics no longer pure Lambert). */
static const struct golden_case golden_cases[] = {
	{ "cornell", LM_METHOD_REFERENCE, 0xfa066d68cca7b9f3ull },
	{ "cornell", LM_METHOD_MRCS, 0xabb3d7092c482abaull },
	{ "cornell", LM_METHOD_IMPORTANCE, 0x81c96d394292b4edull },
	{ "cornell", LM_METHOD_LIGHTSLICE, 0x1cd49403d85a14abull },
	{ "cornell", LM_METHOD_VISCLUST, 0x694a64123b413dd1ull },
	{ "cornell", LM_METHOD_CLUSTVIS, 0xdd68311d89b127b3ull },
	{ "temple", LM_METHOD_REFERENCE, 0x67d8ba15cce2042dull },
	{ "temple", LM_METHOD_MRCS, 0xd52100ee44cc1f77ull },
	{ "temple", LM_METHOD_IMPORTANCE, 0xe192e3368ee5d6f2ull },
	{ "temple", LM_METHOD_LIGHTSLICE, 0x8a8e683941ba3222ull },
	{ "temple", LM_METHOD_VISCLUST, 0x649a68a6a6fdafd2ull },
	{ "temple", LM_METHOD_CLUSTVIS, 0x51e47351affd3ea9ull },
};

static struct lm_render_params golden_params(enum lm_method m, const struct lm_vpl_set *v,
					     int threads)
{
	struct lm_render_params p = {
		.method = m, .width = 48, .height = 36, .seed = 7,
		.visibility = LM_VIS_RAYTRACE, .rows = 40, .columns = 60,
		.passes = 2, .slices = 24, .neighbours = 4, .shadowmaps = 30,
		.clusters = 20, .threads = threads, .vpl_set = v, .vpls = v->count,
	};
	return p;
}

/* Renders every case of one scene with the given thread count; got[i] for
 * the cases of that scene.  Returns 0, or -1 with err set. */
static int golden_render_scene(const char *scene, int threads, uint64_t *got, char *err,
			       size_t errlen)
{
	int rc = -1;
	struct lm_scene *s = lm_scene_open(scene, NULL, err, errlen);
	struct lm_bvh *b = s ? lm_bvh_create(s, err, errlen) : NULL;
	struct lm_vpl_params vp = { .count = 2000, .seed = 3 };
	struct lm_vpl_set *v = b ? lm_vpl_trace(s, b, &vp, err, errlen) : NULL;
	if (!v)
		goto out;
	for (size_t i = 0; i < sizeof(golden_cases) / sizeof(golden_cases[0]); i++) {
		if (strcmp(golden_cases[i].scene, scene))
			continue;
		struct lm_render_params p = golden_params(golden_cases[i].method, v, threads);
		struct lm_image *img = NULL;
		if (lm_render(s, b, &p, &img, NULL, NULL, NULL, err, errlen) != 0)
			goto out;
		got[i] = golden_hash(img);
		lm_image_free(img);
	}
	rc = 0;
out:
	lm_vpl_set_free(v);
	lm_bvh_destroy(b);
	lm_scene_free(s);
	return rc;
}

static void golden_check_scene(const char *scene)
{
	char err[512] = "";
	uint64_t got[sizeof(golden_cases) / sizeof(golden_cases[0])] = { 0 };
	LM_CHECK(golden_render_scene(scene, 2, got, err, sizeof(err)) == 0, "%s", err);
	int bad = 0;
	for (size_t i = 0; i < sizeof(golden_cases) / sizeof(golden_cases[0]); i++) {
		if (strcmp(golden_cases[i].scene, scene))
			continue;
		if (got[i] != golden_cases[i].hash) {
			fprintf(stderr, "  golden %s %s: got 0x%016llxull, recorded 0x%016llxull\n",
				scene, lm_method_name(golden_cases[i].method),
				(unsigned long long)got[i],
				(unsigned long long)golden_cases[i].hash);
			bad++;
		}
	}
	LM_CHECK(bad == 0, "%d of %s's images differ from the recorded ones", bad, scene);
}

LM_TEST(golden_cornell_every_method_bit_exact)
{
	golden_check_scene("cornell");
}

LM_TEST(golden_temple_every_method_bit_exact)
{
	golden_check_scene("temple");
}

/* The same image with one thread and with three: the hashes above do not
 * depend on the machine's core count. */
LM_TEST(golden_independent_of_thread_count)
{
	char err[512] = "";
	uint64_t a[sizeof(golden_cases) / sizeof(golden_cases[0])] = { 0 };
	uint64_t b[sizeof(golden_cases) / sizeof(golden_cases[0])] = { 0 };
	LM_CHECK(golden_render_scene("cornell", 1, a, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(golden_render_scene("cornell", 3, b, err, sizeof(err)) == 0, "%s", err);
	for (size_t i = 0; i < sizeof(golden_cases) / sizeof(golden_cases[0]); i++)
		LM_CHECK(a[i] == b[i], "%s %s: 1 thread 0x%016llx, 3 threads 0x%016llx",
			 golden_cases[i].scene, lm_method_name(golden_cases[i].method),
			 (unsigned long long)a[i], (unsigned long long)b[i]);
}

/* MRCS over several passes on 1, 2 and 3 threads: each pass draws
 * representatives whose weights come from the light probe's sketch, and
 * the probe's chain of nearest-neighbour bounds used to restart at every
 * lm_parallel_for chunk, so the sketch's sums (and, a few passes in, a
 * weight's float) depended on the thread count.  A farm worker with
 * --threads 1 then rendered other floats than `lumatrix render` on 2
 * cores. */
LM_TEST(golden_mrcs_passes_independent_of_thread_count)
{
	char err[512] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	struct lm_bvh *b = s ? lm_bvh_create(s, err, sizeof(err)) : NULL;
	LM_CHECK(b, "%s", err);
	uint64_t h[3] = { 0 };
	for (int t = 1; t <= 3; t++) {
		struct lm_render_params p = {
			.method = LM_METHOD_MRCS, .width = 32, .height = 32, .seed = 1,
			.visibility = LM_VIS_RAYTRACE, .vpls = 1000, .rows = 30, .columns = 60,
			.passes = 8, .threads = t,
		};
		struct lm_image *img = NULL;
		LM_CHECK(lm_render_params_resolve(&p, s, err, sizeof(err)) == 0, "%s", err);
		LM_CHECK(lm_render(s, b, &p, &img, NULL, NULL, NULL, err, sizeof(err)) == 0, "%s",
			 err);
		h[t - 1] = golden_hash(img);
		lm_image_free(img);
	}
	lm_bvh_destroy(b);
	lm_scene_free(s);
	LM_CHECK(h[0] == h[1] && h[0] == h[2],
		 "mrcs, 8 passes: 1 thread 0x%016llx, 2 threads 0x%016llx, 3 threads 0x%016llx",
		 (unsigned long long)h[0], (unsigned long long)h[1], (unsigned long long)h[2]);
}

/* The CLI end to end: its float EXR read back hashes as recorded. */
static const struct {
	const char *args;
	uint64_t hash;
} golden_cli[] = {
	{ "cornell --method mrcs --rows 40 --columns 60 --passes 2", 0xb32d6ff3fb5e564cull },
	{ "temple --method lightslice --slices 24 --neighbours 4 --columns 60", 0x3cc67f21126104ecull },
};

LM_TEST(golden_cli_exr_bit_exact)
{
	char cmd[1024], path[512], err[512] = "";
	int bad = 0;
	for (size_t i = 0; i < sizeof(golden_cli) / sizeof(golden_cli[0]); i++) {
		snprintf(path, sizeof(path), "%s/g%zu.exr", lm_test_tmpdir(), i);
		snprintf(cmd, sizeof(cmd),
			 "%s/lumatrix render %s --width 48 --height 36 --vpls 2000 --seed 7 "
			 "--visibility raytrace --threads 2 -o %s 2>/dev/null",
			 lm_test_builddir(), golden_cli[i].args, path);
		int st = system(cmd);
		LM_CHECK(WIFEXITED(st) && WEXITSTATUS(st) == 0, "%s: exit %d", cmd, st);
		struct lm_image *img = lm_image_read_exr(path, err, sizeof(err));
		LM_CHECK(img, "%s", err);
		uint64_t h = golden_hash(img);
		lm_image_free(img);
		if (h != golden_cli[i].hash) {
			fprintf(stderr, "  golden cli '%s': got 0x%016llxull, recorded 0x%016llxull\n",
				golden_cli[i].args, (unsigned long long)h,
				(unsigned long long)golden_cli[i].hash);
			bad++;
		}
	}
	LM_CHECK(bad == 0, "%d CLI images differ from the recorded ones", bad);
}
