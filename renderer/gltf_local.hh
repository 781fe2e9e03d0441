/* gltf_local.hh -- private to the glTF loader: what its three C++ files
 * share (tinygltf's model, transforms, checked accessor views, and the
 * loader that walks the scene graph into world-space triangles).
 *
 *   scene_gltf.cc  the C entry points and load's steps: checks, parse,
 *                  images, materials, extras, the finished lm_scene;
 *   gltf_nodes.cc  the scene graph: roots, node transforms, lights, camera;
 *   gltf_mesh.cc   primitives: vertices, indices, normals;
 *   gltf_morph.cc  morph targets, node weights, the runs' per-vertex
 *                  records for the animation;
 *   gltf_anim.cc   animations, after the walk (anim.h).
 *
 * Nothing here crosses into C: every exception is caught in scene_gltf.cc.
 */
#ifndef LM_GLTF_LOCAL_HH
#define LM_GLTF_LOCAL_HH

#include <tiny_gltf.h>

#include <jansson.h>

#include <cstdint>
#include <set>
#include <string>
#include <vector>

extern "C" {
#include "anim.h"
#include "gltf_check.h"
#include "scene.h"
}

namespace lm_gltf {

/* The most camera instances a file lists (scene.cameras). */
#define LM_MAX_CAMERAS 1024

using tinygltf::Model;

/* printf into a std::string (at most 511 characters). */
std::string fmt(const char *f, ...) __attribute__((format(printf, 1, 2)));

/* Column-major 4x4, as glTF stores it. */
struct mat4 {
	double m[16];
};

mat4 mat_identity();
mat4 mat_mul(const mat4 &a, const mat4 &b);
/* The node's local matrix: its "matrix" if given, else T * R * S. */
mat4 node_local(const tinygltf::Node &n);

/* The root nodes of the default scene (or scene 0; with no scenes, every
 * node that is nobody's child).  *scene: that glTF scene, or NULL. */
std::vector<int> scene_roots(const Model &model, const tinygltf::Scene **scene);

/* The file's images decoded to RGBA8 (texture.c), one per glTF image
 * (rgba NULL where it could not be decoded), and the scene textures taken
 * from them in the order materials use them.  Owns every pixel buffer
 * until released to the scene. */
struct textures {
	std::vector<lm_texture> decoded;  /* per glTF image */
	std::vector<int> image_to_tex;    /* scene texture per image; -2 not looked up */
	std::vector<lm_texture> used;     /* the scene's textures */
	std::vector<std::string> problems; /* images left without pixels, and why */

	textures() = default;
	textures(const textures &) = delete;
	textures &operator=(const textures &) = delete;
	~textures()
	{
		for (lm_texture &t : decoded)
			free(t.rgba);
		for (lm_texture &t : used)
			free(t.rgba);
	}
	void decode(size_t i, const unsigned char *bytes, size_t size, std::string *warn);
	int texture_for(const Model &m, int texture_index);
};

/* gltf_material.cc: tinygltf's image hook (PNG and JPEG decoded by
 * texture.c; images in bufferViews left for decode_buffer_images), the
 * images stored in bufferViews decoded after their views are checked,
 * n finite numbers of a JSON array, and the scene's materials (the glTF
 * ones, then the default one when a primitive had none). */
bool load_image(tinygltf::Image *img, const int idx, std::string *, std::string *warn, int, int,
		const unsigned char *bytes, int size, void *user);
void decode_buffer_images(const Model &m, textures *tex, std::string *warn);
bool num_array(const tinygltf::Value &v, int n, float *out);
bool build_materials(lm_scene *s, const Model &m, bool with_default, textures *tex,
		     std::string *err);

/* A checked view of an accessor's elements. */
struct view {
	const unsigned char *base = nullptr;
	size_t stride = 0, count = 0;
	int ncomp = 0, ctype = 0;
	bool normalized = false;
};

/* Component c of element i as a float (normalised integers mapped),
 * gltf_access.cc. */
float view_get(const view &v, size_t i, int c);
/* Element i of an index view (unsigned byte, short or int), gltf_access.cc. */
uint32_t view_index(const view &v, size_t i);

/* The scene graph's bounds (gltf_nodes.cc, loader::check_cost): node
 * instances, and the bytes one instanced triangle costs while loading
 * (3 vertices of position, normal and uv, 96 bytes, its indices and
 * material, 16) plus what one instanced mesh costs (its loader::mesh_run
 * record, counted twice for the vector's growth) against the caller's
 * max_bytes, 2 GB by default. */
#define LM_SCENE_MAX_INSTANCES 10000000
#define LM_SCENE_TRIANGLE_BYTES 112.0
#define LM_SCENE_DEFAULT_MAX_BYTES 2147483648.0

/* One primitive's checked inputs (gltf_mesh.cc reads and emits them,
 * gltf_morph.cc its morph targets). */
struct prim {
	std::string where; /* "mesh \"name\" primitive N", for messages */
	view vp, vn, vt;
	bool has_n = false, has_t = false;
	/* skinned: JOINTS_n / WEIGHTS_n views, nsets of them (0: not skinned) */
	view vj[2], vw[2];
	int nsets = 0;
	/* material attributes (prim_material_attributes): TEXCOORD_1, COLOR_0,
	 * TANGENT */
	view vt1, vc, vtan;
	bool has_t1 = false, has_c = false, has_tan = false;
	int mat = -1;
	std::vector<uint32_t> corners; /* vertex numbers of the triangles */
	/* morph targets: the node's weights (one per target), each target's
	 * POSITION, NORMAL and TANGENT deltas (vp.count * 3, empty where
	 * absent; TANGENT's are xyz, the sign is not morphed) */
	const std::vector<float> *weights = nullptr;
	std::vector<std::vector<float>> tpos, tnrm, ttan;
	bool record = false; /* the node's run keeps them (a mesh with targets) */
};

struct xform;  /* a primitive's world transform (gltf_mesh.cc) */

/* KHR_draco_mesh_compression (gltf_draco.cc): the file rewritten so that
 * tinygltf takes it (each Draco accessor given a view in an extra buffer
 * of zeros, the last buffer; *out left empty when no accessor needs one),
 * then, after the parse, every Draco primitive decoded into those views
 * (placeholder: draco_prepare added that buffer). */
bool draco_prepare(const unsigned char *data, const struct lm_gltf_frame &f,
		   std::vector<unsigned char> *out, std::string *err);
bool draco_decode(Model *model, bool placeholder, std::string *err);
/* EXT_meshopt_compression (gltf_meshopt.cc, libmeshoptimizer): the
 * fallback buffers without data given zeros the same way (*out empty when
 * there is none), then every compressed bufferView decoded into its own
 * bytes, filters applied. */
bool meshopt_prepare(const unsigned char *data, const struct lm_gltf_frame &f,
		     std::vector<unsigned char> *out, std::string *err);
bool meshopt_decode(Model *model, std::string *err);
/* gltf_draco.cc's helpers for both: a data: URI of n zero bytes; root
 * dumped into *out as a JSON text, or as a .glb around data's binary
 * chunk when f is one. */
std::string zeros_uri(size_t n);
void reframe(const unsigned char *data, const struct lm_gltf_frame &f, json_t *root,
	     std::vector<unsigned char> *out);

/* Walks the scene graph depth first and gathers world-space geometry,
 * lights and the camera.  On failure a method returns false with err set
 * (one line naming the node, mesh or accessor). */
struct loader {
	const Model &m;
	std::string err;
	std::vector<float> pos, nrm, uv;
	/* TEXCOORD_1, COLOR_0 (RGBA), TANGENT (xyz, sign) per vertex, and
	 * whether any primitive had them (else they are not kept) */
	std::vector<float> uv1, col, tan;
	bool any_uv1 = false, any_color = false, any_tangent = false;
	std::vector<uint32_t> idx, trimat;
	std::vector<lm_light> lights;
	lm_camera camera{};
	bool has_camera = false;
	std::vector<lm_camera> cameras;        /* every camera node met, in walk order */
	std::vector<int> camera_nodes;         /* the node of each */
	int default_material = -1; /* appended after the glTF materials when used */
	size_t skipped_prims = 0, triangle_prims = 0, visits = 0;
	std::set<int> skipped_modes; /* the modes of primitives skipped (POINTS, LINES...) */
	size_t max_bytes = 0; /* what the instanced geometry may take (0: the default) */
	/* what the animation needs of the walk (gltf_anim.cc): each mesh
	 * node's run of vertices and world matrix, each light's node and the
	 * camera's */
	struct mesh_run {
		int node;
		size_t vfirst, vcount;
		mat4 world;
		/* a mesh with morph targets: per vertex of the run, its
		 * mesh-space rest position and normal (before any weight) and
		 * each target's deltas (dpos[k], dnrm[k], dtan[k]: vcount * 3) */
		int ntargets;
		bool any_dnrm, any_dtan = false;
		std::vector<float> mpos, mnrm;
		std::vector<float> mtan; /* vcount * 4 where any has TANGENT */
		bool any_mtan = false;
		std::vector<std::vector<float>> dpos, dnrm, dtan;
		/* a skinned mesh (skin >= 0): emitted in mesh space; per vertex
		 * LM_ANIM_INFLUENCES joint numbers (into the skin's joints) and
		 * weights (summing to 1, or all 0) */
		int skin = -1;
		std::vector<uint32_t> sj;
		std::vector<float> sw;
	};
	std::vector<mesh_run> runs;
	std::vector<std::pair<int, int>> light_nodes; /* (index in lights, node) */
	int camera_node = -1;
	/* the skin of the mesh node being walked, or -1 */
	int cur_skin = -1;
	bool any_skin = false;

	explicit loader(const Model &model) : m(model) {}

	/* gltf_nodes.cc: the scene graph */
	bool walk(const std::vector<int> &roots);
	bool check_cost(const std::vector<int> &roots);
	/* per node: whether its subtree holds a mesh, a camera or a node with
	 * extensions (a light); the walk skips the others (check_cost) */
	std::vector<char> has_content;
	/* per node: the mesh instances its subtree makes (check_cost) */
	std::vector<double> mesh_instances;
	bool subtree_cost(int ni, int depth, std::vector<signed char> &state,
			  std::vector<double> &nodes, std::vector<double> &tris);
	bool node(int ni, const mat4 &parent, int depth);
	bool node_check(int ni, int depth);
	bool node_mesh(int ni, const tinygltf::Node &n, const mat4 &world);
	bool node_light(int ni, const tinygltf::Node &n, const mat4 &world);
	void node_camera(int ni, const tinygltf::Node &n, const mat4 &world);

	/* gltf_access.cc: accessors; gltf_mesh.cc: primitives */
	bool get_view(int ai, const char *what, const std::string &where, view *v);
	bool view_bytes(int ai, const char *what, const std::string &where,
			const unsigned char **bytes, size_t *len);
	bool dense_view(int ai, const char *what, const std::string &where, view *v);
	bool read_floats(int ai, int comps, const char *what, const std::string &where,
			 std::vector<float> *out);
	bool sparse_floats(int ai, int comps, const char *what, const std::string &where,
			   std::vector<float> *out);
	bool sparse_part(int bvi, size_t off, size_t len, const char *what, const std::string &where,
			 const unsigned char **p);
	bool primitive(const tinygltf::Mesh &mesh, size_t pi, const mat4 &world,
		       const std::vector<float> &weights);
	bool prim_attributes(const tinygltf::Primitive &p, prim &q);
	bool prim_skin(const tinygltf::Primitive &p, prim &q);
	bool prim_material_attributes(const tinygltf::Primitive &p, prim &q);
	void put_material_vertex(const prim &q, const xform &x, size_t dst, size_t src);
	bool prim_positions(const prim &q);
	bool prim_listed(const tinygltf::Primitive &p, const prim &q, std::vector<uint32_t> *out);
	bool prim_corners(const tinygltf::Primitive &p, prim &q);
	int material_slot(int mat);
	bool emit(const prim &q, const mat4 &world);
	void put_vertex(const prim &q, const xform &x, size_t dst, size_t src);
	void flat_normals(size_t base, size_t nv, size_t ibase, size_t ntri, bool has_n);
	/* gltf_morph.cc: a primitive's morph targets, the run's records of a
	 * vertex (rest attributes and deltas, skin influences), flat normals
	 * back to mesh space, the number of a mesh's targets (the same in
	 * every primitive), a node's weights (node.weights, else
	 * mesh.weights, else zeros; one per target) */
	bool prim_targets(const tinygltf::Primitive &p, prim &q);
	bool target_delta(int ai, const char *what, const std::string &where, size_t nv,
			  std::vector<float> *d);
	void morph_record(const prim &q, size_t src);
	void skin_record(const prim &q, size_t src);
	void morph_flat_normals(size_t base, size_t nv, const mat4 &world);
	bool mesh_targets(int mi, int *n);
	bool node_weights(int ni, std::vector<float> *w);

	/* gltf_anim.cc: the animations into s->anim (none: left NULL), from
	 * the walk and s's moved geometry; extras is the lumatrix extras'
	 * parent (the scene's or the asset's) */
	bool animation(const tinygltf::Value &extras, lm_scene *s);
	bool anim_floats(int ai, int comps, const char *what, const std::string &where,
			 std::vector<float> *out);
	bool anim_channels(size_t ai, lm_anim *a, float *tmax);
	bool anim_channel(size_t ai, size_t ci, lm_anim *a, float *tmax);
	bool anim_keys(const std::string &where, const tinygltf::AnimationSampler &sm, int nweights,
		       lm_anim_channel *c, std::vector<float> *t, std::vector<float> *v);
	bool anim_target(const std::string &where, const tinygltf::AnimationChannel &ch,
			 lm_anim *a, lm_anim_channel *c);
	bool anim_nodes(lm_anim *a);
	bool anim_skin_mesh(const mesh_run &r, lm_anim_mesh *d);
	bool skin_pose(lm_scene *s);
	bool anim_meshes(lm_anim *a, const lm_scene *s);
	void anim_morph_mesh(const mesh_run &r, lm_anim_mesh *d);
	void anim_tangents(const mesh_run &r, const mat4 &inv, const lm_scene *s, lm_anim_mesh *d);
	bool anim_extras(const tinygltf::Value &ex, lm_anim *a, float tmax);
};

} /* namespace lm_gltf */

#endif
