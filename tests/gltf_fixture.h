/* gltf_fixture.h -- what the glTF geometry tests (tests/test_gltf_*.c)
 * share: a tiny .glb builder (jansson for the JSON, scenes/gltf_write.c's
 * packer), the CLI's render of a file, image comparisons, and the
 * up-facing quad in its forms.  Files go to the test's tmpdir. */
#ifndef LM_GLTF_FIXTURE_H
#define LM_GLTF_FIXTURE_H

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

struct lm_image;
struct lm_scene;

/* glTF component types */
#define F 5126
#define UB 5121
#define US 5123
#define B 5120
#define S 5122

struct glb {
	json_t *j;
	unsigned char bin[65536];
	size_t len;
};

void glb_init(struct glb *g);
/* Appends count elements of type ("VEC3"...) and component type ctype
 * from data; returns the accessor index. */
int glb_acc(struct glb *g, const void *data, size_t bytes, int ctype, const char *type,
	    size_t count, int normalized);
/* Appends a mesh of one primitive (attributes stolen, indices -1: none);
 * returns the mesh index. */
int glb_mesh(struct glb *g, json_t *attributes, int indices, int mode);
/* Appends a node (stolen), listed in the scene when root; its index. */
int glb_node(struct glb *g, json_t *node, int root);
/* Writes the file to the test's tmpdir as name and frees the builder;
 * the path (one of 8 kept in turn). */
const char *glb_write(struct glb *g, const char *name);

/* The CLI's render of path (small, seeded, deterministic; extra: more
 * arguments or NULL); NULL with the CLI's output in err when it fails. */
struct lm_image *render(const char *path, const char *extra, char *err, size_t errlen);
/* Whether two images are equal bit for bit. */
int same_image(const struct lm_image *a, const struct lm_image *b);
/* Sum |a - b| over sum |a|. */
double image_rel_diff(const struct lm_image *a, const struct lm_image *b);
double image_sum(const struct lm_image *a);

/* The quad A B C D in the y = 0 plane facing +Y, in strip order, and its
 * normals. */
extern const float quad_pos[4][3];
extern const float up_nrm[4][3];
/* A quad file: positions in the order perm, mode, indices (NULL: none). */
const char *quad_file(const char *name, const int perm[4], int mode, const uint8_t *ind,
		      int nind);
/* g started with the up-facing quad's positions, normals and 6 indices
 * (accessor *ai); its attributes object, for the caller's primitive. */
json_t *indexed_quad(struct glb *g, int *ai);
/* The quad's uvs and tilting normal map (mapped 1), also TANGENT (2). */
void map_quad(struct glb *g, json_t *att, int mapped);
/* Tangents (and three mapped shading normals) of two scenes agree within
 * tol; else 0 with why. */
int same_tangents(const struct lm_scene *a, const struct lm_scene *b, float tol, char *why,
		  size_t whylen);

#endif
