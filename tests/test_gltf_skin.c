/* test_gltf_skin.c -- glTF skins (issue 34): a quad skinned to a turned
 * joint is the quad turned as a node (vertices, normals, tangents, the
 * image), in still files and in an animation's frames; joints blend
 * linearly; assimp's simple_skin loads and renders.  Files are built
 * with tests/gltf_fixture.c. */
#include "test.h"
#include "gltf_fixture.h"
#include "anim.h"
#include "image.h"
#include "scene.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- skins ---- */

/* The quad (with normals) as node 0, turned by theta about X: as a node
 * rotation (skinned 0), or skinned to joint node 1 carrying that rotation
 * (inverse bind matrix identity, every vertex weight 1 on it, given in
 * WEIGHTS_0 or, split 0.5 + 0.5 over two copies of the joint in
 * WEIGHTS_0 and WEIGHTS_1, when split).  anim: the joint (or node) turns
 * from 0 at t = 0 to theta at t = 1 instead. */
static const char *turned_quad_mapped(const char *name, int skinned, int split, int anim,
				      float theta, int mapped);

static const char *turned_quad(const char *name, int skinned, int split, int anim, float theta)
{
	return turned_quad_mapped(name, skinned, split, anim, theta, 0);
}

static const char *turned_quad_mapped(const char *name, int skinned, int split, int anim,
				      float theta, int mapped)
{
	struct glb g;
	int ai;
	json_t *att = indexed_quad(&g, &ai);
	if (skinned) {
		uint8_t j0[4][4] = { { 0 } }, j1[4][4];
		float w0[4][4] = { { 0 } }, w1[4][4] = { { 0 } };
		for (int v = 0; v < 4; v++) {
			w0[v][0] = split ? 0.5f : 1.0f;
			w1[v][0] = split ? 0.5f : 0.0f;
			j1[v][0] = 1, j1[v][1] = j1[v][2] = j1[v][3] = 0;
		}
		json_object_set_new(att, "JOINTS_0", json_integer(glb_acc(&g, j0, sizeof(j0), UB, "VEC4", 4, 0)));
		json_object_set_new(att, "WEIGHTS_0", json_integer(glb_acc(&g, w0, sizeof(w0), F, "VEC4", 4, 0)));
		if (split) {
			json_object_set_new(att, "JOINTS_1", json_integer(glb_acc(&g, j1, sizeof(j1), UB, "VEC4", 4, 0)));
			json_object_set_new(att, "WEIGHTS_1", json_integer(glb_acc(&g, w1, sizeof(w1), F, "VEC4", 4, 0)));
		}
	}
	if (mapped)
		map_quad(&g, att, mapped);
	int mesh = glb_mesh(&g, att, ai, 4);
	if (mapped)
		json_object_set_new(json_array_get(json_object_get(json_array_get(json_object_get(g.j,
			"meshes"), (size_t)mesh), "primitives"), 0), "material", json_integer(0));
	float q[4] = { sinf(theta / 2), 0, 0, cosf(theta / 2) };
	json_t *rot = json_pack("[f, f, f, f]", q[0], q[1], q[2], q[3]);
	json_t *node = json_pack("{s:i}", "mesh", mesh);
	if (!skinned && !anim)
		json_object_set_new(node, "rotation", json_incref(rot));
	if (skinned) {
		json_object_set_new(node, "skin", json_integer(0));
		/* the mesh node's own transform is ignored for a skinned mesh */
		json_object_set_new(node, "translation", json_pack("[f, f, f]", 5.0, 0.0, 0.0));
	}
	glb_node(&g, node, 1);
	if (skinned) {
		json_t *joint = json_object();
		if (!anim)
			json_object_set_new(joint, "rotation", json_incref(rot));
		int jn = glb_node(&g, joint, 1);
		json_t *joints = split ? json_pack("[i, i]", jn, jn) : json_pack("[i]", jn);
		json_object_set_new(g.j, "skins", json_pack("[{s:o}]", "joints", joints));
	}
	if (anim) {
		float t[2] = { 0, 1 }, r[2][4] = { { 0, 0, 0, 1 }, { q[0], q[1], q[2], q[3] } };
		int in = glb_acc(&g, t, sizeof(t), F, "SCALAR", 2, 0);
		int out = glb_acc(&g, r, sizeof(r), F, "VEC4", 2, 0);
		json_object_set_new(g.j, "animations",
				    json_pack("[{s:[{s:i, s:{s:i, s:s}}], s:[{s:i, s:i}]}]", "channels",
					      "sampler", 0, "target", "node", skinned ? 1 : 0, "path",
					      "rotation", "samplers", "input", in, "output", out));
		/* min/max on the input accessor, as the spec asks */
		json_t *acc = json_array_get(json_object_get(g.j, "accessors"), (size_t)in);
		json_object_set_new(acc, "min", json_pack("[f]", 0.0));
		json_object_set_new(acc, "max", json_pack("[f]", 1.0));
	}
	json_decref(rot);
	return glb_write(&g, name);
}

/* Positions and normals of two scenes agree within tol. */
static int same_geometry(const struct lm_scene *a, const struct lm_scene *b, float tol, char *why,
			 size_t whylen)
{
	if (a->nverts != b->nverts || a->ntris != b->ntris) {
		snprintf(why, whylen, "%zu/%zu vertices, %zu/%zu triangles", a->nverts, b->nverts,
			 a->ntris, b->ntris);
		return 0;
	}
	for (size_t i = 0; i < a->nverts * 3; i++)
		if (fabsf(a->positions[i] - b->positions[i]) > tol ||
		    fabsf(a->normals[i] - b->normals[i]) > tol) {
			snprintf(why, whylen, "vertex %zu: position %g %g %g vs %g %g %g, normal %g %g %g "
				 "vs %g %g %g", i / 3, a->positions[i / 3 * 3], a->positions[i / 3 * 3 + 1],
				 a->positions[i / 3 * 3 + 2], b->positions[i / 3 * 3],
				 b->positions[i / 3 * 3 + 1], b->positions[i / 3 * 3 + 2],
				 a->normals[i / 3 * 3], a->normals[i / 3 * 3 + 1], a->normals[i / 3 * 3 + 2],
				 b->normals[i / 3 * 3], b->normals[i / 3 * 3 + 1], b->normals[i / 3 * 3 + 2]);
			return 0;
		}
	return 1;
}

/* A skinned quad turned by its joint is the quad turned as a node: the
 * same vertices and normals (the mesh node's own translation ignored, as
 * the spec says), the same image within float rounding; weights split
 * over JOINTS_0 and JOINTS_1 give the same. */
LM_TEST(geom_skinned_quad_shades_like_the_node_turned)
{
	const float theta = 0.6f;
	const char *node = turned_quad("turned_node.glb", 0, 0, 0, theta);
	const char *skin = turned_quad("turned_skin.glb", 1, 0, 0, theta);
	const char *split = turned_quad("turned_split.glb", 1, 1, 0, theta);
	char err[4096], why[512];
	struct lm_scene *a = lm_scene_load_file(node, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_scene *b = lm_scene_load_file(skin, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	struct lm_scene *c = lm_scene_load_file(split, err, sizeof(err));
	LM_CHECK(c, "%s", err);
	LM_CHECK(fabsf(a->normals[1] - cosf(theta)) < 1e-6f && fabsf(a->normals[2] - sinf(theta)) < 1e-6f,
		 "the node-turned quad's normal %g %g %g", a->normals[0], a->normals[1], a->normals[2]);
	LM_CHECK(same_geometry(a, b, 1e-6f, why, sizeof(why)), "skinned vs node: %s", why);
	LM_CHECK(same_geometry(a, c, 1e-6f, why, sizeof(why)), "split weights vs node: %s", why);
	LM_CHECK(!b->anim && !c->anim, "a still skinned file keeps an animation");
	lm_scene_free(a);
	lm_scene_free(b);
	lm_scene_free(c);
	struct lm_image *ia = render(node, NULL, err, sizeof(err));
	LM_CHECK(ia, "%s", err);
	struct lm_image *ib = render(skin, NULL, err, sizeof(err));
	LM_CHECK(ib, "%s", err);
	double d = image_rel_diff(ia, ib);
	LM_NOTE("skinned vs node-turned quad: relative image difference %.2e", d);
	LM_CHECK(image_sum(ia) > 0 && d < 1e-4, "the skinned quad shades differently: %g", d);
	lm_image_free(ia);
	lm_image_free(ib);
}

/* An animation turning the joint: the still scene is the pose at t = 0
 * (unturned), a frame at t = 1 the node turned by theta; the file loads
 * (it was refused: "skinned animation is not supported"). */
LM_TEST(geom_skinned_animation_poses_every_frame)
{
	const float theta = 0.6f;
	const char *anim = turned_quad("skin_anim.glb", 1, 0, 1, theta);
	const char *node = turned_quad("skin_anim_node.glb", 0, 0, 0, theta);
	const char *flat = turned_quad("skin_anim_flat.glb", 0, 0, 0, 0);
	char err[4096], why[512];
	struct lm_scene *s = lm_scene_load_file(anim, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_scene *a = lm_scene_load_file(node, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_scene *z = lm_scene_load_file(flat, err, sizeof(err));
	LM_CHECK(z, "%s", err);
	LM_CHECK(s->anim && s->anim->nmeshes == 1 && s->anim->meshes[0].njoints == 1,
		 "no skinned mesh in the animation");
	LM_CHECK(same_geometry(s, z, 1e-6f, why, sizeof(why)), "still scene vs t = 0: %s", why);
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(s->anim, s, 1.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	LM_CHECK(same_geometry(&f.scene, a, 1e-5f, why, sizeof(why)), "frame at t = 1: %s", why);
	LM_CHECK(lm_anim_pose(s->anim, s, 0.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	LM_CHECK(fabsf(f.scene.normals[1] - cosf(theta / 2)) < 1e-5f &&
			 fabsf(f.scene.normals[2] - sinf(theta / 2)) < 1e-5f,
		 "normal at t = 0.5: %g %g %g, want 0 %g %g", f.scene.normals[0], f.scene.normals[1],
		 f.scene.normals[2], cosf(theta / 2), sinf(theta / 2));
	lm_anim_frame_release(&f);
	lm_scene_free(s);
	lm_scene_free(a);
	lm_scene_free(z);
}

/* A normal-mapped skinned quad turned by its joint, in a still file and
 * in an animation's frame at t = 1, has the tangents (and the mapped
 * shading normal) of the same quad turned as a node: generated from the
 * uvs (mapped 1) and from TANGENT (2).  Before, a frame kept the rest
 * tangents and a still skinned TANGENT stayed unturned. */
LM_TEST(geom_skinned_tangents_follow_the_joint)
{
	const float theta = 0.6f;
	char err[4096], why[512];
	for (int mapped = 1; mapped <= 2; mapped++) {
		const char *node = turned_quad_mapped("tan_node.glb", 0, 0, 0, theta, mapped);
		const char *still = turned_quad_mapped("tan_skin.glb", 1, 0, 0, theta, mapped);
		const char *anim = turned_quad_mapped("tan_anim.glb", 1, 0, 1, theta, mapped);
		const char *nanim = turned_quad_mapped("tan_nanim.glb", 0, 0, 1, theta, mapped);
		struct lm_scene *a = lm_scene_load_file(node, err, sizeof(err));
		LM_CHECK(a, "%s", err);
		struct lm_scene *b = lm_scene_load_file(still, err, sizeof(err));
		LM_CHECK(b, "%s", err);
		struct lm_scene *c = lm_scene_load_file(anim, err, sizeof(err));
		LM_CHECK(c && c->anim, "%s", c ? "no animation" : err);
		struct lm_scene *d = lm_scene_load_file(nanim, err, sizeof(err));
		LM_CHECK(d && d->anim, "%s", d ? "no animation" : err);
		LM_CHECK(a->tangents && fabsf(a->tangents[1] - sinf(theta)) < 1e-5f &&
				 fabsf(a->tangents[2] + cosf(theta)) < 1e-5f, "node quad's tangent %g %g %g",
			 a->tangents ? a->tangents[0] : 0, a->tangents ? a->tangents[1] : 0,
			 a->tangents ? a->tangents[2] : 0);
		LM_CHECK(same_tangents(a, b, 1e-5f, why, sizeof(why)), "mapped %d: still skin vs node: %s",
			 mapped, why);
		struct lm_anim_frame f = { 0 }, g = { 0 };
		LM_CHECK(lm_anim_pose(c->anim, c, 1.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&f.scene, a, 1e-5f, why, sizeof(why)),
			 "mapped %d: skin frame at t = 1 vs node: %s", mapped, why);
		LM_CHECK(lm_anim_pose(d->anim, d, 1.0f, &g, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&g.scene, a, 1e-5f, why, sizeof(why)),
			 "mapped %d: node frame at t = 1 vs node: %s", mapped, why);
		LM_CHECK(lm_anim_pose(c->anim, c, 0.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(fabsf(f.scene.tangents[2] + 1) < 1e-6f && fabsf(f.scene.tangents[1]) < 1e-6f,
			 "frame at t = 0: tangent %g %g %g", f.scene.tangents[0], f.scene.tangents[1],
			 f.scene.tangents[2]);
		LM_NOTE("mapped %d: skinned and node-animated frames' tangents match the node-turned "
			"quad's within 1e-5", mapped);
		lm_anim_frame_release(&f);
		lm_anim_frame_release(&g);
		lm_scene_free(a);
		lm_scene_free(b);
		lm_scene_free(c);
		lm_scene_free(d);
	}
}

/* Two joints, one translated by (0, 2, 0), weights 0.25 / 0.75 on them
 * (as normalised unsigned bytes 64 / 192): every vertex rises 1.5. */
LM_TEST(geom_skin_blends_joints_linearly)
{
	struct glb g;
	glb_init(&g);
	int ap = glb_acc(&g, quad_pos, sizeof(quad_pos), F, "VEC3", 4, 0);
	uint8_t j[4][4], w[4][4];
	for (int v = 0; v < 4; v++) {
		j[v][0] = 0, j[v][1] = 1, j[v][2] = j[v][3] = 0;
		w[v][0] = 85, w[v][1] = 255 - 85, w[v][2] = w[v][3] = 0;
	}
	int aj = glb_acc(&g, j, sizeof(j), UB, "VEC4", 4, 0);
	int aw = glb_acc(&g, w, sizeof(w), UB, "VEC4", 4, 1);
	static const uint8_t ind[6] = { 0, 1, 2, 1, 3, 2 };
	int ai = glb_acc(&g, ind, 6, UB, "SCALAR", 6, 0);
	int mesh = glb_mesh(&g, json_pack("{s:i, s:i, s:i}", "POSITION", ap, "JOINTS_0", aj,
					  "WEIGHTS_0", aw), ai, 4);
	glb_node(&g, json_pack("{s:i, s:i}", "mesh", mesh, "skin", 0), 1);
	int j0 = glb_node(&g, json_object(), 1);
	int j1 = glb_node(&g, json_pack("{s:[f, f, f]}", "translation", 0.0, 2.0, 0.0), 1);
	json_object_set_new(g.j, "skins", json_pack("[{s:[i, i]}]", "joints", j0, j1));
	const char *path = glb_write(&g, "skin_blend.glb");
	char err[512];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	float want = 2.0f * (255 - 85) / 255.0f;
	for (size_t v = 0; v < s->nverts; v++)
		LM_CHECK(fabsf(s->positions[3 * v + 1] - want) < 1e-5f, "vertex %zu at y %g, want %g", v,
			 s->positions[3 * v + 1], want);
	lm_scene_free(s);
}

/* The assimp model that rendered before animations were read, refused
 * since ("node 2 is a joint of skin 0"), loads and renders again. */
LM_TEST(geom_simple_skin_renders)
{
	const char *path = "/usr/share/assimp/models/glTF2/simple_skin/simple_skin.gltf";
	char err[4096];
	struct lm_scene *s = lm_scene_load_file(path, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->anim && s->anim->nmeshes >= 1 && s->anim->meshes[0].njoints == 2,
		 "simple_skin: no skinned mesh of 2 joints");
	/* the animation bends the upper joint: a later frame moves vertices */
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(s->anim, s, 1.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	double moved = 0;
	for (size_t i = 0; i < s->nverts * 3; i++)
		moved = fmax(moved, fabs(f.scene.positions[i] - s->positions[i]));
	LM_CHECK(moved > 0.05, "frame at t = 1.5 moves no vertex by more than %g", moved);
	lm_anim_frame_release(&f);
	lm_scene_free(s);
	struct lm_image *img = render(path, NULL, err, sizeof(err));
	LM_CHECK(img && image_sum(img) > 0, "simple_skin does not render: %s", err);
	lm_image_free(img);
}
