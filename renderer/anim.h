/* anim.h -- glTF animation: samplers, node channels, morph weights, the
 * moving sun and camera, and the scene posed at a frame time.
 *
 * Layering: a struct lm_anim is plain data (this header owns its layout);
 * the glTF loader fills one beside the flattened scene (lm_anim_*_add
 * below), tests build one by hand.  anim.c evaluates it: lm_anim_sample
 * is the glTF 2.0 sampler (section "Animations", appendix C of the
 * spec), lm_anim_pose writes a whole frame into a struct lm_anim_frame,
 * a scene view that shares the rest scene's triangles, materials and
 * textures and owns only what moves (positions, normals, lights).
 * Nothing here touches GL or Embree: a host builds the frame's BVH.
 *
 * Skins: a skinned mesh's run is posed by linear blend skinning of its
 * joints' world matrices (struct lm_anim_mesh); the loader poses a
 * skinned file at time 0 for its still scene.
 *
 * Frames: frame f of an animation is at time (f + frame_offset) / fps;
 * fps and frames come from extras.lumatrix ("fps", default 24; "frames",
 * default: the last key time, rounded up, times fps, plus one).
 *
 * Sun: extras.lumatrix.sun_path holds the direction towards the sun in
 * each frame (frames * 3 numbers); between frames it is normalised-linear.
 * It moves the extras sun when there is one, else the scene's first
 * directional light, unless a channel already animates that light's node
 * (the node's rotation then rules; the anim scene writes both, agreeing).
 */
#ifndef LM_ANIM_H
#define LM_ANIM_H

#include <stddef.h>
#include <stdint.h>
#include "scene.h"

enum lm_anim_path { LM_ANIM_TRANSLATION, LM_ANIM_ROTATION, LM_ANIM_SCALE, LM_ANIM_WEIGHTS };
enum lm_anim_interp { LM_ANIM_LINEAR, LM_ANIM_STEP, LM_ANIM_CUBIC };

/* A glTF sampler.  values holds nkeys * ncomp numbers (LINEAR, STEP) or
 * nkeys * 3 * ncomp (CUBICSPLINE: in-tangent, value, out-tangent per key,
 * as the spec stores them).  Rotations are quaternions x, y, z, w. */
struct lm_anim_sampler {
	enum lm_anim_interp interp;
	size_t nkeys;
	int ncomp;
	float *times;  /* nkeys, strictly increasing (the loader checks) */
	float *values;
};

struct lm_anim_channel {
	int node;
	enum lm_anim_path path;
	struct lm_anim_sampler s;
};

/* A node of the glTF scene graph, as the loader saw it. */
struct lm_anim_node {
	int parent;                 /* -1: a root */
	float t[3], r[4], s[3];     /* rest TRS (r: x, y, z, w) */
	float matrix[16];           /* column-major; used when has_matrix (not animatable) */
	int has_matrix;
	int nweights;               /* morph weights of the node's mesh (0: none) */
	float *weights;             /* rest weights (node.weights, else mesh.weights) */
	int light;                  /* index into scene->lights, or -1 */
	int camera;                 /* 1 + the index in the scene's cameras of the
				     * camera this node carries (the scene's
				     * camera when it is camera_index; a scene
				     * without a cameras list: any non-zero is
				     * the scene's camera); 0: none */
};

/* A run of the flattened scene's vertices placed by one node: positions
 * vfirst .. vfirst + vcount, with their mesh-space rest positions and
 * normals and, per morph target, position, normal and tangent offsets
 * (ntargets * vcount * 3 each; dnrm and dtan may be NULL; dtan moves the
 * xyz of tan, whose w stays). */
struct lm_anim_mesh {
	int node;
	size_t vfirst, vcount;
	float *pos, *nrm;
	/* mesh-space tangents and signs (vcount * 4) where the file has
	 * TANGENT, or NULL; a w of 0: none, generated from the posed uvs
	 * (lm_scene_generate_tangents) */
	float *tan;
	int ntargets;
	float *dpos, *dnrm, *dtan;
	/* Linear blend skinning (njoints > 0), after the morph targets: the
	 * skin's joint nodes (joints, njoints node indices) and inverse bind
	 * matrices (ibm, njoints * 16, column-major), and per vertex
	 * LM_ANIM_INFLUENCES (vjoint: index into joints, vweight) pairs.  A
	 * vertex's skin matrix is sum_k vweight_k * world(joint) * ibm; the
	 * mesh node's own matrix is not used (the spec's rule), but for a
	 * vertex whose weights are all 0.  Normals go by the skin matrix's
	 * inverse transpose. */
	int njoints;
	int *joints;
	float *ibm;
	uint32_t *vjoint;
	float *vweight;
};

#define LM_ANIM_INFLUENCES 8 /* JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1 */

struct lm_anim {
	struct lm_anim_node *nodes; size_t nnodes;
	struct lm_anim_channel *channels; size_t nchannels;
	struct lm_anim_mesh *meshes; size_t nmeshes;
	int frames;                 /* > 0 */
	float fps;                  /* > 0 */
	float *sun_path;            /* frames * 3, unit, or NULL */
};

/* The sampler's value at time t into out (ncomp floats): clamped to the
 * first and last keys outside them; LINEAR: component-wise lerp, or, for
 * a rotation (is_rotation != 0), the shortest-arc slerp; STEP: the last
 * key at or before t; CUBICSPLINE: the spec's Hermite spline with the
 * keys' tangents scaled by the key interval; rotations come out unit. */
void lm_anim_sample(const struct lm_anim_sampler *s, int is_rotation, float t, float *out);

/* Shortest-arc spherical interpolation of unit quaternions a, b (x,y,z,w). */
void lm_anim_slerp(const float a[4], const float b[4], float u, float out[4]);

/* A frame: a scene view at one time.  scene shares the rest scene's
 * indices, materials, textures and emissive list; positions, normals,
 * lights, camera, sky and bounds are the frame's own.  Release with
 * lm_anim_frame_release (never lm_scene_free on frame.scene). */
struct lm_anim_frame {
	struct lm_scene scene;
	float time;
};

/* Time of frame f. */
float lm_anim_frame_time(const struct lm_anim *a, int frame);

/* Poses rest (the loader's scene, frame 0 as written) at time t into
 * *out, allocating its moving arrays (reused when *out already holds a
 * frame of the same scene).  Node world matrices from the channels'
 * TRS, morph weights applied in mesh space before the node's matrix,
 * normals by the inverse transpose, renormalised.  Returns 0, -ENOMEM or
 * -EINVAL (a channel naming a node out of range, a mesh out of the
 * scene's vertices) with err set; on error *out is released. */
int lm_anim_pose(const struct lm_anim *a, const struct lm_scene *rest, float t,
		 struct lm_anim_frame *out, char *err, size_t errlen);
void lm_anim_frame_release(struct lm_anim_frame *f);

/* Checks what a loader or a test built: nodes, parents (no cycles),
 * channels (node in range, ncomp 3/4/nweights, increasing times, finite
 * values), meshes inside the scene's nverts.  Returns 0 or -EINVAL with
 * err naming the problem. */
int lm_anim_check(const struct lm_anim *a, const struct lm_scene *rest, char *err,
		  size_t errlen);

void lm_anim_free(struct lm_anim *a);

#endif
