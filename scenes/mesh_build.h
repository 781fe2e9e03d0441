/* mesh_build.h -- a growable triangle mesh and the few shapes the scene
 * generators are made of (quads, boxes, parametric surfaces), plus a small
 * deterministic random number generator.
 *
 * A struct mb collects positions, normals and indices; shapes append to it
 * with per-shape vertices (no sharing between shapes).  Out of memory is
 * sticky: the shape functions do nothing once an allocation has failed and
 * mb_emit reports -ENOMEM, so the generators check once at the end.
 *
 * Winding: every shape winds counter-clockwise seen from the side its
 * normals point to (glTF's front face), so the geometric and the shading
 * normals agree.
 *
 * Not thread-safe; each generator uses its own meshes.
 */
#ifndef LM_MESH_BUILD_H
#define LM_MESH_BUILD_H

#include <stddef.h>
#include <stdint.h>

struct gltfw;

struct mb {
	float *pos, *nrm; /* nv * 3 */
	uint32_t *idx;    /* ni */
	size_t nv, ni, capv, capi;
	int oom;
};
#define MB_INIT { 0 }

void mb_release(struct mb *m);

/* Appends a vertex (the normal is normalised); returns its index. */
uint32_t mb_vert(struct mb *m, const float p[3], const float n[3]);
void mb_tri(struct mb *m, uint32_t a, uint32_t b, uint32_t c);
/* A planar quad p0 p1 p2 p3, counter-clockwise seen from its front; flat
 * normal from the winding. */
void mb_quad(struct mb *m, const float p0[3], const float p1[3], const float p2[3],
	     const float p3[3]);
/* An axis-aligned box, normals outwards; skip_bottom leaves out the -y face
 * (boxes standing on a floor). */
void mb_box(struct mb *m, const float lo[3], const float hi[3], int skip_bottom);
/* A box with its own frame: centre c, half-sizes h along the unit axes
 * ax, ay, az (right-handed), normals outwards. */
void mb_obox(struct mb *m, const float c[3], const float ax[3], const float ay[3],
	     const float az[3], const float h[3]);

/* A parametric surface sampled on a (nu+1) x (nv+1) grid of (u, v) in
 * [0,1]^2; f writes the point.  Normals are the normalised cross product
 * dP/du x dP/dv by central differences (one-sided at open edges; wrapped
 * when wrap_u), so the front face is the side that cross product points to.
 * flip reverses the facing. */
typedef void (*mb_surface_fn)(void *ctx, float u, float v, float p[3]);
/* A noise-displaced ellipsoid for mb_surface: centre c, radii r, the radius
 * scaled by 1 + disp * noise(freq * direction, seed). */
struct mb_blob {
	float c[3], r[3];
	float disp;
	uint32_t seed;
	float freq;
};
void mb_blob_fn(void *ctx, float u, float v, float p[3]);
void mb_surface(struct mb *m, int nu, int nv, int wrap_u, int flip, mb_surface_fn f, void *ctx);

/* Adds the mesh with material mat as a root node; returns the node index
 * or a negative code (-ENOMEM when an append failed, -EINVAL when empty). */
int mb_emit(struct mb *m, struct gltfw *w, const char *name, int mat);

/* splitmix64: deterministic, seeded by the caller. */
struct mb_rng {
	uint64_t s;
};
uint64_t mb_rng_next(struct mb_rng *r);
/* Uniform in [0, 1). */
float mb_rng_float(struct mb_rng *r);
/* Uniform in [a, b). */
float mb_rng_range(struct mb_rng *r, float a, float b);

/* Value noise in 3-D, smooth, in about [-1, 1]; seed picks the lattice. */
float mb_noise3(float x, float y, float z, uint32_t seed);

/* Small vector helpers. */
void mb_cross(const float a[3], const float b[3], float o[3]);
void mb_normalize(float v[3]);
/* Two unit vectors completing the unit vector n to a right-handed frame. */
void mb_frame(const float n[3], float t[3], float b[3]);


/* The generators' main: checks argv (one output path), calls build on a
 * new writer, writes the file and prints "name: N triangles" on stderr.
 * Returns the process exit status (0, 1 on failure, 2 on bad usage). */
int mb_main(int argc, char **argv, const char *name, int (*build)(struct gltfw *w));

#endif
