/* gltf_write.h -- a small glTF 2.0 .glb writer for the scene generators.
 *
 * A writer (struct gltfw) collects materials, meshes, nodes, lights, one or
 * more cameras and the scene's "lumatrix" extras (see renderer/scene.h),
 * then writes one .glb: a JSON chunk (built with jansson) and one binary
 * buffer holding every vertex and index array, each 4-byte aligned.  Vertex
 * data is copied into the binary buffer when it is added, so the caller may
 * free its arrays at once; nothing is re-encoded at write time, which keeps
 * a million-triangle scene to a few memcpy's.  The output is deterministic:
 * the same calls give the same bytes.
 *
 * Handles: every add function returns the new item's index (>= 0) or a
 * negative errno-style code (-EINVAL for bad input, -ENOMEM).  Indices are
 * glTF indices, so they can be used in node descriptors.  GLTFW_NONE (-1)
 * means "no such item" in descriptor fields.
 *
 * Not thread-safe: one writer per thread.
 */
#ifndef LM_GLTF_WRITE_H
#define LM_GLTF_WRITE_H

#include <stddef.h>
#include <stdint.h>

#define GLTFW_NONE (-1)

struct gltfw;

/* emission is the radiance (W/sr/m^2) the surface emits; it is stored as
 * emissiveFactor (largest component 1) times KHR_materials_emissive_strength
 * when that largest component exceeds 1, as a plain emissiveFactor otherwise. */
struct gltfw_material {
	const char *name;    /* may be NULL */
	float base_color[3]; /* linear; alpha is 1 */
	float metallic, roughness;
	float emission[3];
};

/* One triangle primitive.  normals and uvs may be NULL (the loader then
 * computes flat normals); indices NULL means non-indexed (nverts a multiple
 * of 3).  Indices are stored as uint16 when nverts <= 65536, else uint32. */
struct gltfw_mesh {
	const char *name;
	const float *positions; /* nverts * 3, all finite */
	const float *normals;   /* nverts * 3, or NULL */
	const float *uvs;       /* nverts * 2, or NULL */
	size_t nverts;
	const uint32_t *indices; /* nindices (a multiple of 3), or NULL */
	size_t nindices;
	int material; /* index from gltfw_add_material, or GLTFW_NONE */
};

/* A node.  Start from GLTFW_NODE_INIT: identity transform, no parent (a root
 * of the scene), no mesh, camera or light.  A non-NULL matrix (16 floats,
 * column-major) replaces translation/rotation/scale. */
struct gltfw_node {
	const char *name;
	int parent; /* an earlier node, or GLTFW_NONE */
	int mesh, camera, light;
	float translation[3];
	float rotation[4]; /* quaternion x, y, z, w */
	float scale[3];
	const float *matrix;
};
#define GLTFW_NODE_INIT                                                                   \
	{                                                                                 \
		.parent = GLTFW_NONE, .mesh = GLTFW_NONE, .camera = GLTFW_NONE,           \
		.light = GLTFW_NONE, .rotation = { 0, 0, 0, 1 }, .scale = { 1, 1, 1 }     \
	}

enum gltfw_light_type { GLTFW_POINT, GLTFW_SPOT, GLTFW_DIRECTIONAL };

/* A KHR_lights_punctual light on a root node of its own placed at position
 * with its -Z axis along direction (spot, directional).  intensity is in
 * cd (point, spot) or lux (directional); the renderer reads 1 cd as 1 W/sr. */
struct gltfw_light {
	const char *name;
	enum gltfw_light_type type;
	float color[3];
	float intensity;
	float position[3];
	float direction[3];           /* the direction light travels */
	float inner_cone, outer_cone; /* spot, radians; 0, 0: 0 and pi/4 */
};

/* A perspective camera on a root node of its own. */
struct gltfw_camera {
	const char *name;
	float eye[3], target[3], up[3];
	float yfov;   /* radians */
	float aspect; /* 0: not written */
	float znear;  /* 0: 0.01 */
};

/* The scene's extras.lumatrix (see renderer/scene.h); dmin <= 0 and
 * exposure == 0 are not written. */
struct gltfw_extras {
	int has_sun, has_sky;
	float sun_direction[3]; /* towards the sun */
	float sun_irradiance[3];
	float sky_radiance[3];
	float exposure;
	float dmin;
	int frames;             /* > 0: written as "frames" with "sun_path" */
	const float *sun_path;  /* frames * 3: per-frame direction towards the sun */
};

/* One animation channel: node TRS keyframes (LINEAR interpolation).
 * path: "translation", "rotation" (quaternions x y z w) or "scale";
 * values holds ntimes * (4 for rotation, else 3) floats. */
struct gltfw_channel {
	int node;
	const char *path;
	const float *times; /* seconds, increasing */
	size_t ntimes;
	const float *values;
};

/* Returns a new, empty writer, or NULL when out of memory. */
struct gltfw *gltfw_create(void);
void gltfw_destroy(struct gltfw *w);

int gltfw_add_material(struct gltfw *w, const struct gltfw_material *m);
/* Copies the arrays; returns the mesh index. */
int gltfw_add_mesh(struct gltfw *w, const struct gltfw_mesh *m);
/* Returns the node index. */
int gltfw_add_node(struct gltfw *w, const struct gltfw_node *n);
/* gltfw_add_mesh plus a root node with the identity transform; returns the
 * node index. */
int gltfw_add_mesh_node(struct gltfw *w, const struct gltfw_mesh *m);
/* Returns the index of the light's node. */
int gltfw_add_light(struct gltfw *w, const struct gltfw_light *l);
/* Returns the index of the camera's node. */
int gltfw_add_camera(struct gltfw *w, const struct gltfw_camera *c);
/* Sets (replaces) the scene's lumatrix extras; returns 0 or -EINVAL. */
int gltfw_set_extras(struct gltfw *w, const struct gltfw_extras *x);

/* Adds an animation of nch channels (data copied); returns its index. */
int gltfw_add_animation(struct gltfw *w, const char *name, const struct gltfw_channel *ch,
			size_t nch);
/* The rotation (quaternion x y z w) that takes -Z to direction (a light's
 * or camera's node rotation); returns 0 or -EINVAL. */
int gltfw_look_rotation(const float direction[3], float q[4]);

/* Writes the .glb into a malloc'd buffer the caller frees.  Returns 0, or a
 * negative code with err set; the writer stays usable either way. */
int gltfw_write_memory(struct gltfw *w, void **data, size_t *len, char *err, size_t errlen);
/* Writes the .glb to path (through a temporary file renamed into place). */
int gltfw_write_file(struct gltfw *w, const char *path, char *err, size_t errlen);

/* Packs a JSON text and a binary blob (binlen 0: none) into a .glb with the
 * chunk padding the format requires.  Returns 0 or -ENOMEM; *out is
 * malloc'd, the caller frees it.  Used by the writer and by tests that
 * build unusual files by hand. */
int gltfw_pack_glb(const char *json, size_t jsonlen, const void *bin, size_t binlen,
		   void **out, size_t *outlen);

#endif
