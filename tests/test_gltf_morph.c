/* test_gltf_morph.c -- glTF morph targets' TANGENT deltas (issue 34):
 * read as float or KHR_mesh_quantization bytes, applied in still files
 * and in animated and skinned frames, refused when malformed, and
 * counted in the scene's bytes.  Files are built with
 * tests/gltf_fixture.c. */
#include "test.h"
#include "gltf_fixture.h"
#include "anim.h"
#include "scene.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- morph targets' TANGENT deltas ---- */

/* The normal-mapped quad (normal +Y, the tilting map of map_quad) with
 * TANGENT base; with delta >= 0 also one morph target whose POSITION and
 * NORMAL deltas are zero and whose TANGENT delta is (-1, 0, -1), which
 * turns the tangent (1, 0, 0) by 90 degrees about the normal to
 * (0, 0, -1): delta 0 float VEC3, 1 normalised signed byte VEC3
 * (KHR_mesh_quantization), and malformed: 2 float VEC4, 3 three
 * elements for four vertices, 4 unsigned byte, not normalised (5: the
 * TANGENT delta float, the NORMAL delta unsigned byte).  weight:
 * the mesh's weights; how & 1 (anim): a weights channel from 0 at t = 0
 * to 1 at t = 1 instead; how & 2: skinned to one joint node that holds
 * still (the skinned run poses the morph, anim.c's pose_skin). */
static void skin_to_still_joint(struct glb *g, json_t *att, json_t *node)
{
	static const uint8_t j[4][4] = { { 0 } };
	static const float w[4][4] = { { 1, 0, 0, 0 }, { 1, 0, 0, 0 }, { 1, 0, 0, 0 }, { 1, 0, 0, 0 } };
	json_object_set_new(att, "JOINTS_0", json_integer(glb_acc(g, j, sizeof(j), UB, "VEC4", 4, 0)));
	json_object_set_new(att, "WEIGHTS_0", json_integer(glb_acc(g, w, sizeof(w), F, "VEC4", 4, 0)));
	json_object_set_new(node, "skin", json_integer(0));
}

static const char *morph_tangent_quad(const char *name, const float base[4], int delta,
				      float weight, int how)
{
	int anim = how & 1;
	json_t *node = json_object();
	struct glb g;
	int ai;
	json_t *att = indexed_quad(&g, &ai);
	map_quad(&g, att, 1);
	float tg[4][4], zero[4][3] = { { 0 } }, dt[4][4];
	int8_t db[4][4];
	uint8_t du[4][4];
	for (int v = 0; v < 4; v++) {
		memcpy(tg[v], base, sizeof(tg[v]));
		dt[v][0] = dt[v][2] = -1, dt[v][1] = dt[v][3] = 0;
		db[v][0] = db[v][2] = -127, db[v][1] = db[v][3] = 0;
		du[v][0] = du[v][2] = 1, du[v][1] = du[v][3] = 0;
	}
	json_object_set_new(att, "TANGENT", json_integer(glb_acc(&g, tg, sizeof(tg), F, "VEC4", 4, 0)));
	if (how & 2)
		skin_to_still_joint(&g, att, node);
	int mesh = glb_mesh(&g, att, ai, 4);
	json_t *jm = json_array_get(json_object_get(g.j, "meshes"), (size_t)mesh);
	json_t *prim = json_array_get(json_object_get(jm, "primitives"), 0);
	json_object_set_new(prim, "material", json_integer(0));
	if (delta >= 0) {
		/* VEC3 packed tightly (3 floats, or 3 bytes padded to 4: byteStride) */
		float d3[4][3];
		for (int v = 0; v < 4; v++)
			memcpy(d3[v], dt[v], sizeof(d3[v]));
		int az = glb_acc(&g, zero, sizeof(zero), F, "VEC3", 4, 0);
		int at = delta == 0   ? glb_acc(&g, d3, sizeof(d3), F, "VEC3", 4, 0)
			 : delta == 1 ? glb_acc(&g, db, sizeof(db), 5120, "VEC3", 4, 1)
			 : delta == 2 ? glb_acc(&g, dt, sizeof(dt), F, "VEC4", 4, 0)
			 : delta == 3 ? glb_acc(&g, d3, sizeof(d3), F, "VEC3", 3, 0)
			 : delta == 4 ? glb_acc(&g, du, sizeof(du), UB, "VEC3", 4, 0)
				      : glb_acc(&g, d3, sizeof(d3), F, "VEC3", 4, 0);
		int an0 = delta == 5 ? glb_acc(&g, du, sizeof(du), UB, "VEC3", 4, 0) : az;
		json_t *views = json_object_get(g.j, "bufferViews");
		if (delta == 1 || delta >= 4) /* 4-byte aligned elements of 3 bytes */
			json_object_set_new(json_array_get(views, json_array_size(views) - 1),
					    "byteStride", json_integer(4));
		json_object_set_new(prim, "targets", json_pack("[{s:i, s:i, s:i}]", "POSITION", az,
							       "NORMAL", an0, "TANGENT", at));
		if (!anim)
			json_object_set_new(jm, "weights", json_pack("[f]", (double)weight));
	}
	json_object_set_new(node, "mesh", json_integer(mesh));
	glb_node(&g, node, 1);
	if (how & 2)
		json_object_set_new(g.j, "skins", json_pack("[{s:[i]}]", "joints",
							    glb_node(&g, json_object(), 1)));
	if (anim) {
		float t[2] = { 0, 1 }, w[2] = { 0, 1 };
		int in = glb_acc(&g, t, sizeof(t), F, "SCALAR", 2, 0);
		int out = glb_acc(&g, w, sizeof(w), F, "SCALAR", 2, 0);
		json_object_set_new(g.j, "animations",
				    json_pack("[{s:[{s:i, s:{s:i, s:s}}], s:[{s:i, s:i}]}]", "channels",
					      "sampler", 0, "target", "node", 0, "path", "weights",
					      "samplers", "input", in, "output", out));
		json_t *acc = json_array_get(json_object_get(g.j, "accessors"), (size_t)in);
		json_object_set_new(acc, "min", json_pack("[f]", 0.0));
		json_object_set_new(acc, "max", json_pack("[f]", 1.0));
	}
	return glb_write(&g, name);
}

static const float tan_x[4] = { 1, 0, 0, 1 }, tan_turned[4] = { 0, 0, -1, 1 };

/* A target's TANGENT delta turns the normal-mapped quad's tangent by 90
 * degrees: at weight 1 (float, or KHR_mesh_quantization's normalised
 * bytes) its tangents and mapped shading normals are those of the quad
 * whose TANGENT is the turned one, at weight 0 those of the unturned
 * quad, in a still file and in an animation's frames (t = 0, 1, and 0.5:
 * the normalised half-way tangent, w kept).  Before, the delta was
 * ignored and every weight shaded as the unturned quad. */
LM_TEST(geom_morph_tangent_delta_turns_the_tangent)
{
	char err[4096], why[512];
	struct lm_scene *r0 = lm_scene_load_file(morph_tangent_quad("mt_r0.glb", tan_x, -1, 0, 0),
						 err, sizeof(err));
	LM_CHECK(r0, "%s", err);
	struct lm_scene *r1 =
		lm_scene_load_file(morph_tangent_quad("mt_r1.glb", tan_turned, -1, 0, 0), err, sizeof(err));
	LM_CHECK(r1, "%s", err);
	LM_CHECK(!same_tangents(r0, r1, 1e-3f, why, sizeof(why)),
		 "the turned and unturned quads shade alike: the test would show nothing");
	static const struct { int delta; float weight; int turned, skin; } still[] = {
		{ 0, 1, 1, 0 }, { 1, 1, 1, 0 }, { 0, 0, 0, 0 }, { 1, 0, 0, 0 }, { 0, 1, 1, 2 },
	};
	for (size_t i = 0; i < sizeof(still) / sizeof(still[0]); i++) {
		struct lm_scene *s = lm_scene_load_file(
			morph_tangent_quad("mt_still.glb", tan_x, still[i].delta, still[i].weight,
					   still[i].skin), err, sizeof(err));
		LM_CHECK(s, "%s", err);
		LM_CHECK(same_tangents(s, still[i].turned ? r1 : r0, 1e-5f, why, sizeof(why)),
			 "still%s, %s delta, weight %g vs the %s quad: %s", still[i].skin ? " skinned" : "",
			 still[i].delta ? "quantized" : "float", (double)still[i].weight,
			 still[i].turned ? "turned" : "unturned", why);
		lm_scene_free(s);
	}
	for (int how = 1; how <= 3; how += 2) { /* animated weights; then skinned too */
		struct lm_scene *a = lm_scene_load_file(
			morph_tangent_quad("mt_anim.glb", tan_x, 0, 0, how), err, sizeof(err));
		LM_CHECK(a && a->anim, "%s", a ? "no animation" : err);
		LM_CHECK(same_tangents(a, r0, 1e-5f, why, sizeof(why)), "how %d: still: %s", how, why);
		struct lm_anim_frame f = { 0 };
		LM_CHECK(lm_anim_pose(a->anim, a, 1.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&f.scene, r1, 1e-5f, why, sizeof(why)), "how %d: frame at t = 1: "
			 "%s", how, why);
		LM_CHECK(lm_anim_pose(a->anim, a, 0.0f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK(same_tangents(&f.scene, r0, 1e-5f, why, sizeof(why)), "how %d: frame at t = 0: "
			 "%s", how, why);
		LM_CHECK(lm_anim_pose(a->anim, a, 0.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
		for (size_t v = 0; v < f.scene.nverts; v++) {
			const float *t = f.scene.tangents + 4 * v;
			LM_CHECK(fabsf(t[0] - (float)M_SQRT1_2) < 1e-5f && fabsf(t[1]) < 1e-5f &&
					 fabsf(t[2] + (float)M_SQRT1_2) < 1e-5f && t[3] == 1.0f,
				 "how %d: frame at t = 0.5: vertex %zu tangent %g %g %g %g (want 0.7071 0 "
				 "-0.7071 1)", how, v, t[0], t[1], t[2], t[3]);
		}
		lm_anim_frame_release(&f);
		lm_scene_free(a);
	}
	LM_NOTE("TANGENT deltas: weight 1 shades as the turned quad, 0 as the unturned, within 1e-5 "
		"(still, animated, skinned)");
	lm_scene_free(r0);
	lm_scene_free(r1);
}

/* What the daemon counts for a scene against --memory-budget
 * (lm_scene_bytes) includes its animation: the rest vertices and the
 * morph deltas of an animated, skinned, morphing quad, its skin's
 * influences, and its channels' keys. */
LM_TEST(geom_scene_bytes_count_the_animation)
{
	char err[4096];
	struct lm_scene *a = lm_scene_load_file(morph_tangent_quad("mt_bytes.glb", tan_x, 0, 0, 3),
						err, sizeof(err));
	LM_CHECK(a && a->anim && a->anim->nmeshes == 1, "%s", a ? "no animated mesh" : err);
	const struct lm_anim_mesh *m = &a->anim->meshes[0];
	LM_CHECK(m->ntargets >= 1 && m->dpos && m->dtan && m->vjoint, "targets %d, deltas %p %p, "
		 "skin %p", m->ntargets, (void *)m->dpos, (void *)m->dtan, (void *)m->vjoint);
	size_t with = lm_scene_bytes(a);
	struct lm_anim *anim = a->anim;
	a->anim = NULL;
	size_t without = lm_scene_bytes(a);
	a->anim = anim;
	size_t keys = 0;
	for (size_t i = 0; i < anim->nchannels; i++)
		keys += anim->channels[i].s.nkeys * (1 + (size_t)anim->channels[i].s.ncomp);
	size_t least = sizeof(float) * (m->vcount * (3 + 3 + 4 + (size_t)m->ntargets * 6) + keys) +
		       m->vcount * LM_ANIM_INFLUENCES * 8;
	LM_NOTE("animated quad: %zu bytes counted, %zu without its animation (%zu at least for "
		"%zu vertices, %d targets, %zu channels)", with, without, least, m->vcount,
		m->ntargets, anim->nchannels);
	LM_CHECK(with >= without + least, "the animation counts %zu bytes, under the %zu it holds",
		 with - without, least);
	lm_scene_free(a);
}
/* A TANGENT delta accessor of the wrong type, count or component type is
 * refused naming the target and TANGENT, as a bad NORMAL delta is (a
 * NORMAL delta of unsigned bytes too). */
LM_TEST(geom_morph_tangent_delta_refused)
{
	static const struct { int delta; const char *want; } cases[] = {
		{ 2, "has 4 components, not 3" },
		{ 3, "TANGENT has 3 elements, the primitive 4 vertices" },
		{ 4, "has component type 5121 (a TANGENT delta must be float, or normalised byte or "
		     "short with KHR_mesh_quantization)" },
		{ 5, "has component type 5121 (a NORMAL delta must be float, or normalised byte or "
		     "short with KHR_mesh_quantization)" },
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		char err[4096] = "";
		struct lm_scene *s = lm_scene_load_file(
			morph_tangent_quad("mt_bad.glb", tan_x, cases[i].delta, 1, 0), err, sizeof(err));
		LM_CHECK(!s, "case %zu loaded", i);
		const char *attr = cases[i].delta == 5 ? "NORMAL" : "TANGENT";
		char head[128];
		snprintf(head, sizeof(head), "mesh \"\" primitive 0 morph target 0: %s", attr);
		LM_CHECK(strstr(err, head) && strstr(err, cases[i].want),
			 "case %zu: '%s' (want '%s' and '%s')", i, err, head, cases[i].want);
	}
}
