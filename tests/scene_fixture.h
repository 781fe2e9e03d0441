/* scene_fixture.h -- what the scene loading tests (tests/test_scene*.c)
 * share: float comparisons, files in the test's tmpdir, the Cornell box
 * generator's .glb in memory, and a .glb taken apart and put back
 * together to corrupt it. */
#ifndef LM_SCENE_FIXTURE_H
#define LM_SCENE_FIXTURE_H

#include <jansson.h>
#include <stddef.h>

#define ENGINE_GLB "/usr/share/assimp/models/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb"
#define ASSIMP_GLTF2 "/usr/share/assimp/models/glTF2"

int near(float a, float b, float eps);
int near3(const float *a, float x, float y, float z, float eps);
/* 0, or -1 when path cannot be written whole. */
int write_bytes(const char *path, const void *data, size_t len);
/* name in the test's tmpdir (one of 4 paths kept in turn). */
const char *tmp_path(const char *name);
/* The Cornell box as a .glb in memory (malloc'd). */
void *cornell_glb(size_t *len);
/* Splits a .glb into its JSON (parsed) and a copy of its binary chunk. */
json_t *glb_split(const unsigned char *d, size_t len, unsigned char **bin, size_t *binlen);
/* The .glb of j and bin (malloc'd), or NULL. */
void *glb_join(json_t *j, const void *bin, size_t binlen, size_t *len);
/* Byte offset in the binary chunk of an accessor's first element. */
size_t accessor_offset(json_t *j, int acc);
/* The first mesh's first primitive. */
json_t *prim0(json_t *j);

#endif
