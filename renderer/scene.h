/* scene.h -- the in-memory scene: world-space triangles, materials,
 * textures, lights, camera and sky, as loaded from glTF 2.0.
 *
 * Layering: scene.c owns the struct and the built-in library lookup;
 * the glTF loader fills it from tinygltf (scene_gltf.cc, gltf_nodes.cc and
 * gltf_mesh.cc, the only C++ files; gltf_check.c and texture.c beside
 * them in C).  Nothing here
 * touches GL or Embree: see bvh.h and oracle.h for the resident parts.
 *
 * Units (stated in the README): KHR_lights_punctual intensities are used as
 * they are -- 1 cd counts as 1 W/sr for point and spot lights, 1 lux as
 * 1 W/m^2 for directional lights.  Emissive triangles are area lights with
 * radiance emissiveFactor * KHR_materials_emissive_strength (W/sr/m^2),
 * emitting from their front face (the side of the geometric normal).
 *
 * Sky and sun: the glTF scene's extras may carry
 *   "extras": { "lumatrix": {
 *       "sun": { "direction": [x,y,z],   (towards the sun, world space)
 *                "irradiance": [r,g,b] },  (W/m^2 on a surface facing it)
 *       "sky": { "radiance": [r,g,b] },   (uniform sky, W/sr/m^2)
 *       "exposure": e,                    (PNG exposure in stops, default 0)
 *       "dmin": d } }                     (default clamping distance)
 * A job may override these (struct lm_sky).
 */
#ifndef LM_SCENE_H
#define LM_SCENE_H

#include <stddef.h>
#include <stdint.h>

struct lm_anim;

struct lm_texture {
	int width, height;
	unsigned char *rgba; /* width*height*4 bytes, as stored (sRGB for colour) */
	/* The mip levels below the image (lm_texture_mipmaps, texture.h):
	 * level k (1..nlevels) of max(1, w >> k) x max(1, h >> k) texels, one
	 * after the other in mips; NULL/0: none yet. */
	unsigned char *mips;
	int nlevels;
};

/* A material's use of a texture (glTF textureInfo + sampler +
 * KHR_texture_transform).  Sampling (lm_texture_sample): uv' = xf * (u, v,
 * 1) in the texCoord set `texcoord`, wrapped per axis, bilinear (or
 * nearest) on the level the footprint picks (mipmaps), trilinear between
 * levels where the min filter asks for it. */
enum lm_wrap { LM_WRAP_REPEAT = 0, LM_WRAP_CLAMP = 1, LM_WRAP_MIRROR = 2 };
struct lm_texref {
	int index;          /* into scene->textures, or -1: none */
	int texcoord;       /* 0 or 1 (TEXCOORD_0 / TEXCOORD_1) */
	int wrap_s, wrap_t; /* enum lm_wrap */
	int mag_nearest;    /* magFilter NEAREST */
	int min_nearest;    /* minFilter NEAREST or NEAREST_MIPMAP_* */
	int mip;            /* 0 no mipmaps, 1 nearest level, 2 linear between levels */
	float xf[6];        /* u' = xf[0] u + xf[1] v + xf[2], v' = xf[3] u + xf[4] v + xf[5] */
	float scale;        /* normalTexture.scale (1 elsewhere) */
};

enum lm_alpha_mode { LM_ALPHA_OPAQUE = 0, LM_ALPHA_MASK = 1, LM_ALPHA_BLEND = 2 };

/* Material model: the glTF metallic-roughness BRDF (shade.h evaluates
 * it, lm_surface_material in gbuffer.h builds its parameters). */
struct lm_material {
	float base_color[4]; /* linear factor */
	int base_texture;    /* index into scene->textures, or -1 (= base.index) */
	float metallic, roughness;
	float emissive[3];   /* factor * strength: radiance of emitted light */
	/* Pure Lambert (kd / pi, no specular layer): for scenes built in code
	 * (the tests' analytic fixtures); the glTF loader never sets it. */
	int lambert;
	/* textures (index -1: none): baseColorTexture (sRGB, alpha = coverage),
	 * metallicRoughnessTexture (B metal, G rough, linear), normalTexture
	 * (tangent space, scale), emissiveTexture (sRGB); occlusionTexture is
	 * not read (the renderer computes occlusion) */
	struct lm_texref base, mr, normal, emission;
	/* alphaMode: MASK cuts where alpha < alpha_cutoff; BLEND is taken as
	 * a mask at 0.5 (so every ray, map and VPL path agrees) */
	int alpha_mode;
	float alpha_cutoff;
};

enum lm_light_type { LM_LIGHT_POINT, LM_LIGHT_SPOT, LM_LIGHT_DIRECTIONAL };

struct lm_light {
	enum lm_light_type type;
	float position[3];  /* world space (point, spot) */
	float direction[3]; /* world space, the direction light travels (spot, directional) */
	float color[3];     /* colour times intensity: W/sr (point, spot) or W/m^2 (directional) */
	float inner_cone, outer_cone; /* spot, radians */
};

/* A camera.  Perspective: a pinhole with vertical field of view yfov.
 * Orthographic (ortho): parallel rays along forward from the plane
 * through eye, ymag the half height of the view.  Either way the image's
 * own aspect (width / height) sets the horizontal extent: the vertical
 * one (yfov, ymag) is kept, the file's aspectRatio and xmag are not used. */
struct lm_camera {
	float eye[3], forward[3], up[3]; /* orthonormal forward/up */
	float yfov;                      /* radians (perspective) */
	int ortho;                       /* 1: orthographic */
	float xmag, ymag;                /* orthographic half extents (xmag kept, unused) */
	char name[64];                   /* the glTF camera's name (else its node's), or "" */
};

struct lm_sky {
	int has_sun, has_sky;
	float sun_direction[3];  /* unit, towards the sun */
	float sun_irradiance[3];
	float sky_radiance[3];
};

struct lm_scene {
	char name[128];
	size_t nverts, ntris;
	float *positions; /* nverts*3, world space */
	float *normals;   /* nverts*3, world space, unit */
	float *uvs;       /* nverts*2 (zeros where absent): TEXCOORD_0 */
	float *uvs1;      /* nverts*2 TEXCOORD_1, or NULL when no material uses set 1 */
	float *colors;    /* nverts*4 linear COLOR_0 (1 where absent), or NULL: none */
	float *tangents;  /* nverts*4 world-space unit tangent and sign (glTF TANGENT,
			   * else generated from the uvs), or NULL: no normal map */
	uint32_t *indices;   /* ntris*3 */
	uint32_t *tri_material; /* ntris */
	struct lm_material *materials; size_t nmaterials; /* at least one */
	struct lm_texture *textures; size_t ntextures;
	struct lm_light *lights; size_t nlights;
	uint32_t *emissive_tris; size_t nemissive; /* triangles whose material emits */
	struct lm_camera camera; int has_camera;
	int camera_default; /* the file had no camera: camera is lm_scene_default_camera's */
	/* Every camera of the file, in the walk's order (a camera node met
	 * twice counts twice); camera_index: which of them camera is, or -1
	 * (the default view: none in the file).  lm_scene_pick_camera. */
	struct lm_camera *cameras; size_t ncameras;
	int camera_index;
	struct lm_sky sky;
	float exposure;   /* stops */
	float dmin;       /* from extras, or 0: lm_scene_default_dmin() */
	float bounds_min[3], bounds_max[3];
	struct lm_anim *anim; /* the glTF animation (anim.h), owned; NULL: static */
	char warning[256];    /* what was loaded without being fatal (an image not
			       * decoded, too large, ...: its material untextured),
			       * one line; "" when nothing */
	/* What the loader left out, as one line for a host to print ("" for
	 * nothing): skipped primitives (POINTS, LINES...) and the glTF
	 * extensions the file uses that the renderer ignores. */
	char load_note[512];
	/* Those extensions alone, comma-separated ("" for none): the stats'
	 * and the job document's "ignored_extensions". */
	char ignored_extensions[384];
};

/* Loads a .gltf or .glb file.  Returns a scene the caller frees with
 * lm_scene_free, or NULL with a one-line message naming the problem in err
 * (Draco, missing buffers, out-of-range indices, NaN positions, no
 * triangles, ...). */
struct lm_scene *lm_scene_load_file(const char *path, char *err, size_t errlen);
/* The same from a .glb (or .gltf JSON with embedded buffers) in memory. */
struct lm_scene *lm_scene_load_memory(const void *data, size_t len, const char *name,
				      char *err, size_t errlen);
/* The same with the geometry its node graph instances bounded before any
 * is made: refused (NULL, err naming the limit) past 10 million node
 * instances, or when the instanced triangles would take more than
 * max_bytes while loading (0: 2 GB), as a graph that lists one node as a
 * child more than once at each level can ask for (2^40 instances from 40
 * nodes). */
struct lm_scene *lm_scene_load_memory_max(const void *data, size_t len, const char *name,
					  size_t max_bytes, char *err, size_t errlen);
/* A built-in name (see lm_scene_library) or a file path.  libdir is the
 * folder holding the built-in .glb files (NULL: LM_SCENE_DIR, set at build). */
struct lm_scene *lm_scene_open(const char *name_or_path, const char *libdir,
			       char *err, size_t errlen);
void lm_scene_free(struct lm_scene *s);

/* The built-in scene names, NULL-terminated. */
const char *const *lm_scene_library(void);
/* The same listing for any folder: the NAMEs of its NAME.glb files,
 * sorted, NULL-terminated; an unreadable folder gives an empty list.
 * Returns NULL on allocation failure; the caller frees the list with
 * lm_scene_list_free. */
char **lm_scene_list(const char *dir);
void lm_scene_list_free(char **names);

/* Fills bounds, emissive_tris and a default camera when none was given.
 * Called by the loader; exposed for generators and tests building scenes
 * by hand.  Returns 0 or -EINVAL with err set (no triangles, NaN). */
int lm_scene_finish(struct lm_scene *s, char *err, size_t errlen);

/* The view of a scene without a camera, as a model viewer opens on one: a
 * three-quarter view from above (from the front right, +X +Y +Z of the
 * bounds' centre, looking at it, up +Y, yfov 45 degrees), as close as
 * fits the bounds' corners in a square image with a margin.  Needs the
 * bounds (lm_scene_finish).  lm_scene_finish gives it to a scene with no
 * camera, so every method, the CLI and the daemon render that view, and
 * lm_scene_default_sky's sun follows it. */
void lm_scene_default_camera(const struct lm_scene *s, struct lm_camera *out);
/* The camera a render uses: cameras[pick - 1] for pick in 1..ncameras,
 * else the scene's camera. */
const struct lm_camera *lm_scene_pick_camera(const struct lm_scene *s, int pick);
/* The pick (as above) that sel names: "auto" (or NULL, ""): the file's
 * first camera, else the default view (0); a whole number: that camera's
 * index (0-based); anything else: the camera of that name.  Returns 0, or
 * -EINVAL with err listing the file's cameras. */
int lm_scene_find_camera(const struct lm_scene *s, const char *sel, int *pick, char *err,
			 size_t errlen);

/* Scene diagonal length. */
float lm_scene_diagonal(const struct lm_scene *s);
/* The clamping distance used when the job gives none: the scene's own, or
 * 1/100 of its diagonal... see scene.c for the rule. */
float lm_scene_default_dmin(const struct lm_scene *s);

/* About what s holds in memory, in bytes: geometry, the material
 * attributes, textures with their mip levels, its animation (rest
 * vertices, morph deltas, skins, channels) and Embree's BVH (roughly 64
 * bytes a triangle); what the daemon counts against --memory-budget. */
size_t lm_scene_bytes(const struct lm_scene *s);

/* Whether anything lights the scene: a KHR_lights_punctual light, an
 * emissive triangle, or a sun or sky of non-zero power in sky (NULL: the
 * scene's own). */
int lm_scene_has_light(const struct lm_scene *s, const struct lm_sky *sky);
/* The default environment of a scene that has no light, as model viewers
 * light a model: a pale blue uniform sky over the upper (+Y) hemisphere
 * and a white sun over the camera's shoulder (up, behind and to the left
 * of the scene's camera), the values of the README's extras example. */
void lm_scene_default_sky(const struct lm_scene *s, struct lm_sky *out);
/* The default light's modes (lm_render_params: no_default_light is off,
 * default_light_on is on, neither is auto). */
enum lm_default_light { LM_DEFAULT_LIGHT_AUTO, LM_DEFAULT_LIGHT_ON, LM_DEFAULT_LIGHT_OFF };
/* "auto", "on", "off"; parse: -1 for anything else. */
const char *lm_default_light_name(int mode);
int lm_default_light_parse(const char *s);
/* The emissive surfaces' power, W (mean over RGB of pi L A, front faces),
 * and their area in *area (may be NULL). */
double lm_scene_emissive_power(const struct lm_scene *s, double *area);
/* The power the default sun would bring through the scene's bounding
 * sphere's cross-section, W (mean irradiance times pi R^2). */
double lm_scene_default_sun_power(const struct lm_scene *s);
/* Weak emissive surfaces (auto mode): their mean radiance under this
 * many times that of a white surface in the default sun (E / pi), and
 * their power under this share of the default sun's.  Glowing labels and
 * indicators (glTF's unit emissiveFactor: ClearCoatTest's labels, 1.07
 * times, 0.13 of the power) are weak; lamps are not (the Cornell box's
 * light: 11.8 times, 0.22 of the power). */
#define LM_WEAK_EMISSIVE_RADIANCE 3.0
#define LM_WEAK_EMISSIVE_POWER 0.5
/* The default-light rule: whether the scene, lit by sky (NULL: its own),
 * gets lm_scene_default_sky's environment.  off: never (a scene with no
 * light then fails); on: always, on top of its lights; auto: when it has
 * no light, or when its only light is weak emissive surfaces (above:
 * labels, indicator lamps), which then keep their glow.  *why (may be NULL) receives a static phrase. */
int lm_scene_default_light(const struct lm_scene *s, const struct lm_sky *sky, int mode,
			   const char **why);

/* What every method says when a scene has no light and the default
 * environment is turned off. */
#define LM_NO_LIGHT_MESSAGE                                                    \
	"the scene has no light; add KHR_lights_punctual, an emissive material, " \
	"or extras.lumatrix sun/sky"

/* Tangents for s's vertices whose tangent has w == 0 (none), from the
 * uvs the first normal map reads, as lm_scene_finish makes them; a posed
 * frame (anim.c) calls it for the vertices it moved.  Nothing without
 * s->tangents or a normal map. */
void lm_scene_generate_tangents(struct lm_scene *s);
/* The same for the uv set `set` alone (lm_scene_finish's per material). */
void lm_scene_generate_tangents_for(struct lm_scene *s, int set);

/* Linear base colour at a triangle's barycentric point: factor times the
 * base texture (sRGB decoded) times COLOR_0, alpha dropped. */
void lm_scene_base_color(const struct lm_scene *s, uint32_t tri, float b1, float b2, float out[3]);
/* The same with the texture footprint: foot is the world-space width a
 * sample covers on the surface (0: the finest level), for mipmapping;
 * out[3] = alpha (factor, texture and COLOR_0). */
void lm_scene_base_color_lod(const struct lm_scene *s, uint32_t tri, float b1, float b2,
			     float foot, float out[4]);
/* metallic and roughness: factors times the metallicRoughness texture. */
void lm_scene_metal_rough(const struct lm_scene *s, uint32_t tri, float b1, float b2, float foot,
			  float *metal, float *rough);
/* Emitted radiance: emissive factor * strength * the emissive texture. */
void lm_scene_emission(const struct lm_scene *s, uint32_t tri, float b1, float b2, float foot,
		       float out[3]);
/* Whether the point is cut away by its material's alpha (MASK below the
 * cutoff, BLEND below 0.5); 0 for opaque materials. */
int lm_scene_cut(const struct lm_scene *s, uint32_t tri, float b1, float b2);
/* Whether any material of s is MASK or BLEND (the BVH installs its alpha
 * filter only then). */
int lm_scene_has_alpha(const struct lm_scene *s);
/* The shading normal ns (unit, interpolated, any side) bent by the
 * material's normal map, if any, in place. */
void lm_scene_normal_map(const struct lm_scene *s, uint32_t tri, float b1, float b2, float ns[3]);
/* The identity texture reference (no texture, texcoord 0, repeat,
 * linear mipmapped, identity transform, scale 1). */
void lm_texref_init(struct lm_texref *r);
/* Interpolated shading normal (unit), world space. */
void lm_scene_normal(const struct lm_scene *s, uint32_t tri, float b1, float b2, float out[3]);
/* Geometric normal (unit) and area of a triangle. */
float lm_scene_tri_geometry(const struct lm_scene *s, uint32_t tri, float n[3]);

#endif
