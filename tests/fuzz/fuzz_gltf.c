/* fuzz_gltf.c -- libFuzzer target for the glTF loader behind scene.h
 * (lm_scene_load_memory_max: tinygltf plus our own bounds checks), the code
 * an uploaded .glb reaches.  The scene budget is 256 MB, not the 2 GB
 * default: under AddressSanitizer a load takes 2-4x its bytes (redzones,
 * quarantine), and the run's -rss_limit_mb is 2048, so a graph the
 * budget admits at 2 GB (legitimately: the daemon's budget is the
 * operator's) would read as an out-of-memory finding.  A scene that loads must be internally consistent
 * (indices in range).  Built with clang -fsanitize=fuzzer,address (the
 * loader's sources instrumented) into $(BUILD)/fuzz/ and run by
 * tests/test_daemon_fuzz.c over tests/fuzz/corpus_gltf. */
#include "scene.h"

#include <assert.h>
#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char err[512];
	struct lm_scene *s = lm_scene_load_memory_max(data, size, "fuzz", (size_t)256 << 20, err,
						      sizeof(err));
	if (s) {
		for (size_t i = 0; i < s->ntris * 3; i++)
			assert(s->indices[i] < s->nverts);
		for (size_t t = 0; t < s->ntris; t++)
			assert(s->tri_material[t] < s->nmaterials);
		lm_scene_free(s);
	}
	return 0;
}
