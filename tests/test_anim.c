/* test_anim.c -- animation sampling (anim.h) against hand-computed values:
 * LINEAR, STEP and CUBICSPLINE samplers, quaternion slerp, a node
 * hierarchy, a morph-weight channel moving vertices, the camera and
 * light nodes, sun_path, and the checks on bad animations. */
#include "test.h"
#include "fixtures.h"

#include "anim.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static float *dup_floats(const float *v, size_t n)
{
	float *p = malloc(n * sizeof(float));
	if (p)
		memcpy(p, v, n * sizeof(float));
	return p;
}

static int near3(const float *a, float x, float y, float z, float tol)
{
	return fabsf(a[0] - x) <= tol && fabsf(a[1] - y) <= tol && fabsf(a[2] - z) <= tol;
}

LM_TEST(anim_sampler_linear_step)
{
	float times[] = { 0, 2 }, vals[] = { 0, 0, 0, 2, 4, -6 }, out[3];
	struct lm_anim_sampler s = { LM_ANIM_LINEAR, 2, 3, times, vals };
	lm_anim_sample(&s, 0, 0.5f, out);
	LM_CHECK(near3(out, 0.5f, 1, -1.5f, 1e-6f), "linear at 0.5: %g %g %g", out[0], out[1], out[2]);
	lm_anim_sample(&s, 0, -1, out);
	LM_CHECK(near3(out, 0, 0, 0, 0), "before the first key: %g", out[0]);
	lm_anim_sample(&s, 0, 3, out);
	LM_CHECK(near3(out, 2, 4, -6, 0), "after the last key: %g", out[0]);

	float st[] = { 0, 1, 2 }, sv[] = { 1, 0, 0, 5, 0, 0, 9, 0, 0 };
	struct lm_anim_sampler step = { LM_ANIM_STEP, 3, 3, st, sv };
	float want[][2] = { { 0.99f, 1 }, { 1.0f, 5 }, { 1.5f, 5 }, { 1.999f, 5 }, { 2.0f, 9 } };
	for (size_t i = 0; i < sizeof(want) / sizeof(want[0]); i++) {
		lm_anim_sample(&step, 0, want[i][0], out);
		LM_CHECK(out[0] == want[i][1], "step at %g: %g, want %g", want[i][0], out[0], want[i][1]);
	}
}

/* Keys t = 0 (value 1, out-tangent 2) and t = 2 (value 3, in-tangent -1),
 * td = 2: p(u) = h00 + 4 h10 + 3 h01 + 2 h11; u = 1/2: 2.75, u = 1/4:
 * 0.84375 + 0.5625 + 0.46875 + 0.09375 = 1.96875. */
LM_TEST(anim_sampler_cubic)
{
	float times[] = { 0, 2 };
	/* per key: in-tangent, value, out-tangent (3 components each) */
	float vals[] = { 9, 9, 9, 1, 10, 0, 2, 0, 0, /**/ -1, 0, 0, 3, 10, 0, 9, 9, 9 };
	struct lm_anim_sampler s = { LM_ANIM_CUBIC, 2, 3, times, vals };
	float out[3];
	lm_anim_sample(&s, 0, 1.0f, out);
	LM_CHECK(near3(out, 2.75f, 10, 0, 1e-5f), "cubic at 1: %g %g %g", out[0], out[1], out[2]);
	lm_anim_sample(&s, 0, 0.5f, out);
	LM_CHECK(near3(out, 1.96875f, 10, 0, 1e-5f), "cubic at 0.5: %g %g %g", out[0], out[1],
		 out[2]);
	lm_anim_sample(&s, 0, 2.0f, out);
	LM_CHECK(near3(out, 3, 10, 0, 0), "cubic at the last key: %g (the value, not a tangent)",
		 out[0]);
	lm_anim_sample(&s, 0, 0.0f, out);
	LM_CHECK(near3(out, 1, 10, 0, 0), "cubic at the first key: %g", out[0]);
}

LM_TEST(anim_slerp)
{
	const float h = 0.70710678f;
	float id[4] = { 0, 0, 0, 1 }, y90[4] = { 0, h, 0, h }, ny90[4] = { 0, -h, 0, -h }, q[4];
	float times[] = { 0, 1 }, vals[8];
	memcpy(vals, id, sizeof(id));
	memcpy(vals + 4, y90, sizeof(y90));
	struct lm_anim_sampler s = { LM_ANIM_LINEAR, 2, 4, times, vals };
	/* 45 degrees about y: (0, sin 22.5, 0, cos 22.5) */
	lm_anim_sample(&s, 1, 0.5f, q);
	LM_CHECK(fabsf(q[0]) < 1e-6f && fabsf(q[1] - 0.38268343f) < 1e-6f && fabsf(q[2]) < 1e-6f &&
			 fabsf(q[3] - 0.92387953f) < 1e-6f,
		 "slerp at 1/2: %g %g %g %g", q[0], q[1], q[2], q[3]);
	/* a third of the way: 30 degrees, which a normalised lerp misses */
	lm_anim_sample(&s, 1, 1.0f / 3, q);
	LM_CHECK(fabsf(q[1] - 0.25881905f) < 1e-6f && fabsf(q[3] - 0.96592583f) < 1e-6f,
		 "slerp at 1/3: %g %g (want sin 15, cos 15)", q[1], q[3]);
	/* -q is the same rotation: the shorter arc gives the same answer */
	lm_anim_slerp(id, ny90, 0.5f, q);
	LM_CHECK(fabsf(q[1] - 0.38268343f) < 1e-6f && fabsf(q[3] - 0.92387953f) < 1e-6f,
		 "slerp to -q: %g %g", q[1], q[3]);
}

/* One triangle in a child node under a rotating parent, with a morph
 * target lifting vertex 0; a camera node and a point light node. */
struct rig {
	struct lm_scene *s;
	struct lm_anim *a;
};

static int rig_build(struct rig *r, char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("rig");
	float base[3] = { 0.5f, 0.5f, 0.5f };
	if (!s || lm_fix_material(s, base, 0, 1, NULL) < 0)
		return -1;
	float c[3] = { 0, 0, 0 }, u[3] = { 0.5f, 0, 0 }, v[3] = { 0, 0, -0.5f };
	if (lm_fix_quad(s, c, u, v, 0) || lm_fix_point_light(s, (float[3]){ 0, 5, 0 }, 1))
		return -1;
	if (!(r->s = lm_fix_finish(s, err, errlen)))
		return -1;
	struct lm_anim *a = calloc(1, sizeof(*a));
	r->a = a;
	if (!a)
		return -1;
	a->frames = 3;
	a->fps = 1;
	a->nnodes = 4;
	a->nodes = calloc(4, sizeof(*a->nodes));
	a->nchannels = 3;
	a->channels = calloc(3, sizeof(*a->channels));
	a->nmeshes = 1;
	a->meshes = calloc(1, sizeof(*a->meshes));
	if (!a->nodes || !a->channels || !a->meshes)
		return -1;
	for (int i = 0; i < 4; i++) {
		struct lm_anim_node *n = &a->nodes[i];
		n->parent = -1;
		n->r[3] = 1;
		n->s[0] = n->s[1] = n->s[2] = 1;
		n->light = -1;
	}
	/* node 0: parent, turning about y; node 1: the mesh, at x = 1 */
	a->nodes[1].parent = 0;
	a->nodes[1].t[0] = 1;
	a->nodes[1].nweights = 1;
	a->nodes[1].weights = calloc(1, sizeof(float));
	/* node 2: camera, translated; node 3: the light */
	a->nodes[2].camera = 1;
	a->nodes[3].light = 0;
	a->nodes[3].t[1] = 5;
	const float h = 0.70710678f;
	float rt[] = { 0, 1 }, rv[] = { 0, 0, 0, 1, 0, h, 0, h };
	float wt[] = { 0, 1 }, wv[] = { 0, 1 };
	float ct[] = { 0, 2 }, cv[] = { 0, 1, 4, 2, 1, 4 };
	struct lm_anim_channel ch[3] = {
		{ 0, LM_ANIM_ROTATION, { LM_ANIM_LINEAR, 2, 4, dup_floats(rt, 2), dup_floats(rv, 8) } },
		{ 1, LM_ANIM_WEIGHTS, { LM_ANIM_LINEAR, 2, 1, dup_floats(wt, 2), dup_floats(wv, 2) } },
		{ 2, LM_ANIM_TRANSLATION, { LM_ANIM_LINEAR, 2, 3, dup_floats(ct, 2), dup_floats(cv, 6) } },
	};
	memcpy(a->channels, ch, sizeof(ch));
	/* the mesh: the quad's 4 vertices in mesh space as the fixture wrote
	 * them; target 0 lifts vertex 0 by 1 */
	struct lm_anim_mesh *m = &a->meshes[0];
	m->node = 1;
	m->vfirst = 0;
	m->vcount = r->s->nverts;
	m->pos = dup_floats(r->s->positions, m->vcount * 3);
	m->nrm = dup_floats(r->s->normals, m->vcount * 3);
	m->ntargets = 1;
	m->dpos = calloc(m->vcount * 3, sizeof(float));
	if (!m->pos || !m->nrm || !m->dpos)
		return -1;
	m->dpos[1] = 1;
	return 0;
}

LM_TEST(anim_pose_hierarchy_morph)
{
	char err[256] = "";
	struct rig r = { 0 };
	LM_CHECK(rig_build(&r, err, sizeof(err)) == 0, "rig: %s", err);
	struct lm_anim_frame f = { 0 };
	const float *p0 = r.s->positions;
	/* t = 0: parent at rest, weight 0: vertices moved by the child's x = 1 only */
	LM_CHECK(lm_anim_pose(r.a, r.s, 0, &f, err, sizeof(err)) == 0, "pose 0: %s", err);
	for (size_t v = 0; v < r.s->nverts; v++)
		LM_CHECK(near3(f.scene.positions + 3 * v, p0[3 * v] + 1, p0[3 * v + 1], p0[3 * v + 2], 1e-6f),
			 "t=0 vertex %zu: %g %g %g", v, f.scene.positions[3 * v],
			 f.scene.positions[3 * v + 1], f.scene.positions[3 * v + 2]);
	/* t = 1/4: weight 1/4 lifts vertex 0 by 0.25 in mesh space; the
	 * parent has turned 22.5 degrees about y: (x, y, z) -> (x c + z s, y, -x s + z c) */
	LM_CHECK(lm_anim_pose(r.a, r.s, 0.25f, &f, err, sizeof(err)) == 0, "pose 1/4: %s", err);
	float c = cosf((float)M_PI / 8), sn = sinf((float)M_PI / 8);
	for (size_t v = 0; v < r.s->nverts; v++) {
		float x = p0[3 * v] + 1, y = p0[3 * v + 1] + (v == 0 ? 0.25f : 0), z = p0[3 * v + 2];
		LM_CHECK(near3(f.scene.positions + 3 * v, x * c + z * sn, y, -x * sn + z * c, 1e-5f),
			 "t=1/4 vertex %zu: %g %g %g, want %g %g %g", v, f.scene.positions[3 * v],
			 f.scene.positions[3 * v + 1], f.scene.positions[3 * v + 2], x * c + z * sn, y,
			 -x * sn + z * c);
	}
	/* t = 1: 90 degrees, x = 1 -> z = -1; the normal (0, 1, 0) stays up */
	LM_CHECK(lm_anim_pose(r.a, r.s, 1, &f, err, sizeof(err)) == 0, "pose 1: %s", err);
	float x1 = p0[3] + 1, z1 = p0[5];
	LM_CHECK(near3(f.scene.positions + 3, z1, p0[4], -x1, 1e-5f), "t=1 vertex 1: %g %g %g",
		 f.scene.positions[3], f.scene.positions[4], f.scene.positions[5]);
	LM_CHECK(near3(f.scene.normals, 0, 1, 0, 1e-5f) && near3(r.s->normals, 0, 1, 0, 1e-6f),
		 "normal %g %g %g", f.scene.normals[0], f.scene.normals[1], f.scene.normals[2]);
	/* rest z in [-0.5, 0.5], x in [0.5, 1.5] after the child's offset: turned, z = -x */
	LM_CHECK(fabsf(f.scene.bounds_min[2] + 1.5f) < 1e-5f && fabsf(f.scene.bounds_max[2] + 0.5f) < 1e-5f,
		 "bounds follow the frame: z %g .. %g", f.scene.bounds_min[2], f.scene.bounds_max[2]);
	/* the camera moved 1/2 along x at t = 1 (keys 0 -> 2 over 2 s) */
	LM_CHECK(near3(f.scene.camera.eye, 1, 1, 4, 1e-6f) && near3(f.scene.camera.forward, 0, 0, -1, 1e-6f),
		 "camera eye %g %g %g", f.scene.camera.eye[0], f.scene.camera.eye[1],
		 f.scene.camera.eye[2]);
	LM_CHECK(near3(f.scene.lights[0].position, 0, 5, 0, 1e-6f), "light %g %g %g",
		 f.scene.lights[0].position[0], f.scene.lights[0].position[1],
		 f.scene.lights[0].position[2]);
	/* the rest scene is untouched */
	LM_CHECK(f.scene.positions != r.s->positions && r.s->positions[0] == p0[0], "rest scene moved");
	lm_anim_frame_release(&f);
	lm_anim_free(r.a);
	lm_scene_free(r.s);
}

LM_TEST(anim_sun_path)
{
	char err[256] = "";
	struct rig r = { 0 };
	LM_CHECK(rig_build(&r, err, sizeof(err)) == 0, "rig: %s", err);
	r.s->sky.has_sun = 1;
	float path[] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
	r.a->sun_path = dup_floats(path, 9);
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(r.a, r.s, 1, &f, err, sizeof(err)) == 0, "pose: %s", err);
	LM_CHECK(near3(f.scene.sky.sun_direction, 0, 1, 0, 1e-6f), "sun at frame 1: %g %g %g",
		 f.scene.sky.sun_direction[0], f.scene.sky.sun_direction[1],
		 f.scene.sky.sun_direction[2]);
	LM_CHECK(lm_anim_pose(r.a, r.s, 1.5f, &f, err, sizeof(err)) == 0, "pose: %s", err);
	LM_CHECK(near3(f.scene.sky.sun_direction, 0, 0.70710678f, 0.70710678f, 1e-6f),
		 "sun between frames 1 and 2: %g %g %g", f.scene.sky.sun_direction[0],
		 f.scene.sky.sun_direction[1], f.scene.sky.sun_direction[2]);
	LM_CHECK(lm_anim_pose(r.a, r.s, 7, &f, err, sizeof(err)) == 0 &&
			 near3(f.scene.sky.sun_direction, 0, 0, 1, 1e-6f),
		 "sun past the last frame: %g", f.scene.sky.sun_direction[2]);
	lm_anim_frame_release(&f);
	lm_anim_free(r.a);
	lm_scene_free(r.s);
}

LM_TEST(anim_check_refuses)
{
	char err[256] = "";
	struct rig r = { 0 };
	LM_CHECK(rig_build(&r, err, sizeof(err)) == 0, "rig: %s", err);
	struct lm_anim_frame f = { 0 };
	r.a->channels[2].node = 9;
	LM_CHECK(lm_anim_pose(r.a, r.s, 0, &f, err, sizeof(err)) == -EINVAL && strstr(err, "node 9"),
		 "a channel on node 9: %s", err);
	r.a->channels[2].node = 2;
	r.a->channels[0].s.times[1] = 0;
	LM_CHECK(lm_anim_check(r.a, r.s, err, sizeof(err)) == -EINVAL && strstr(err, "increasing"),
		 "equal key times: %s", err);
	r.a->channels[0].s.times[1] = 1;
	r.a->channels[1].s.ncomp = 2;
	LM_CHECK(lm_anim_check(r.a, r.s, err, sizeof(err)) == -EINVAL && strstr(err, "want 1"),
		 "two weights for one target: %s", err);
	r.a->channels[1].s.ncomp = 1;
	r.a->nodes[0].parent = 1; /* 0 -> 1 -> 0 */
	LM_CHECK(lm_anim_check(r.a, r.s, err, sizeof(err)) == -EINVAL && strstr(err, "parent"),
		 "a cycle: %s", err);
	r.a->nodes[0].parent = -1;
	r.a->meshes[0].vcount = r.s->nverts + 1;
	LM_CHECK(lm_anim_check(r.a, r.s, err, sizeof(err)) == -EINVAL && strstr(err, "mesh 0"),
		 "a mesh past the vertices: %s", err);
	r.a->meshes[0].vcount = r.s->nverts;
	LM_CHECK(lm_anim_check(r.a, r.s, err, sizeof(err)) == 0, "the rig again: %s", err);
	lm_anim_free(r.a);
	lm_scene_free(r.s);
}

/* The loader's animation (gltf_anim.cc) on the built-in anim scene: 40
 * frames, the blob's scale and rotation and the sun's rotation channels;
 * posed at a frame, the blob's height is its rest height times the
 * scale channel's s_y = 1 + 0.35 sin(4 pi f / 39) (its turn about y
 * keeps the height), and the sun light travels against sun_path. */
LM_TEST(anim_loader_anim_scene)
{
	char err[512] = "";
	struct lm_scene *s = lm_scene_open("anim", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	const struct lm_anim *a = s->anim;
	LM_CHECK(a && a->frames == 40 && a->nchannels == 3 && a->nmeshes == 1 && a->sun_path,
		 "anim: %p, %d frames, %zu channels, %zu meshes", (const void *)a, a ? a->frames : 0,
		 a ? a->nchannels : 0, a ? a->nmeshes : 0);
	const struct lm_anim_mesh *m = &a->meshes[0];
	struct lm_anim_frame fr = { 0 };
	double h[2];
	int frames[2] = { 0, 10 };
	for (int k = 0; k < 2; k++) {
		LM_CHECK(lm_anim_pose(a, s, lm_anim_frame_time(a, frames[k]), &fr, err, sizeof(err)) == 0,
			 "pose: %s", err);
		float lo = INFINITY, hi = -INFINITY;
		for (size_t v = m->vfirst; v < m->vfirst + m->vcount; v++) {
			lo = fminf(lo, fr.scene.positions[3 * v + 1]);
			hi = fmaxf(hi, fr.scene.positions[3 * v + 1]);
		}
		h[k] = hi - lo;
	}
	double sy = 1 + 0.35 * sin(2 * M_PI * 2 * 10.0 / 39);
	LM_CHECK(fabs(h[1] / h[0] - sy) < 1e-4, "blob height ratio %g, want %g", h[1] / h[0], sy);
	const struct lm_light *sun = NULL;
	for (size_t i = 0; i < fr.scene.nlights; i++)
		if (fr.scene.lights[i].type == LM_LIGHT_DIRECTIONAL)
			sun = &fr.scene.lights[i];
	LM_CHECK(sun, "no sun light");
	const float *want = a->sun_path + 3 * 10;
	LM_CHECK(near3(sun->direction, -want[0], -want[1], -want[2], 1e-4f),
		 "sun at frame 10 travels %g %g %g, sun_path says towards %g %g %g", sun->direction[0],
		 sun->direction[1], sun->direction[2], want[0], want[1], want[2]);
	lm_anim_frame_release(&fr);
	lm_scene_free(s);

	/* the animated temple: a sun path only, moving the extras' sun */
	s = lm_scene_open("temple_anim", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->anim && s->anim->frames == 40 && s->anim->nchannels == 0 && s->anim->sun_path,
		 "temple_anim has no sun path");
	LM_CHECK(lm_anim_pose(s->anim, s, lm_anim_frame_time(s->anim, 39), &fr, err, sizeof(err)) == 0,
		 "pose: %s", err);
	want = s->anim->sun_path + 3 * 39;
	LM_CHECK(near3(fr.scene.sky.sun_direction, want[0], want[1], want[2], 1e-5f) &&
			 !near3(s->sky.sun_direction, want[0], want[1], want[2], 1e-2f),
		 "temple_anim's sun at frame 39: %g %g %g", fr.scene.sky.sun_direction[0],
		 fr.scene.sky.sun_direction[1], fr.scene.sky.sun_direction[2]);
	lm_anim_frame_release(&fr);
	lm_scene_free(s);
}

/* ---- morph targets from a file (gltf_mesh.cc, gltf_anim.cc) ----
 * tests/data/morph_anim.gltf, written by hand (its asset.extras.buffer
 * lists the buffer's numbers): mesh "tri" (3 vertices with normals, mesh
 * weights 0.5 0) with target 0 = v0 + (0,0,1), normal of v2 + (1,0,0),
 * and target 1 = v1 + (0,0,2) (a sparse accessor); mesh "quad" (4
 * vertices, no normals, indexed 0 1 2 0 2 3) with target 0 = v2 +
 * (0,0,1).  Nodes, in walk order (3 vertices each, the quad 6):
 *   0 "linear" LINEAR weights, keys t = 0 (0 0), t = 1 (1 0.5);
 *   1 "cubic" at x + 5, CUBICSPLINE keys t = 0, 2: in-tangents, values,
 *     out-tangents (9 9)(1 0)(2 0) and (-1 4)(3 1)(9 9);
 *   2 "still" at y + 5, node weights 0 1, no channel;
 *   3 "step" at y - 5, STEP keys t = 0 (0 0), t = 1 (1 1);
 *   4 "quad" at x + 10, LINEAR keys t = 0 (0), t = 1 (1).
 * fps 4: frame f is at f / 4 s, 9 frames (the last key, 2 s, and 0). */

static char *morph_file_text(size_t *len)
{
	char path[1024], err[256];
	snprintf(path, sizeof(path), "%s/tests/data/morph_anim.gltf", lm_test_srcdir());
	return lm_read_file(path, len, err, sizeof(err));
}

/* Vertex v of the (posed) scene s equals (x, y, z) within tol. */
static int vert_is(const struct lm_scene *s, size_t v, float x, float y, float z, float tol)
{
	return v < s->nverts && near3(s->positions + 3 * v, x, y, z, tol);
}

#define VERT_CHECK(s, v, x, y, z, what)                                                          \
	LM_CHECK(vert_is(s, v, x, y, z, 1e-5f), "%s: vertex %d is %g %g %g, want %g %g %g", what, \
		 (int)(v), (s)->positions[3 * (v)], (s)->positions[3 * (v) + 1],                  \
		 (s)->positions[3 * (v) + 2], (double)(x), (double)(y), (double)(z))

static struct lm_scene *morph_load(char *err, size_t errlen)
{
	char path[1024];
	snprintf(path, sizeof(path), "%s/tests/data/morph_anim.gltf", lm_test_srcdir());
	return lm_scene_load_file(path, err, errlen);
}

LM_TEST(anim_morph_file_rest_pose)
{
	char err[512] = "";
	struct lm_scene *s = morph_load(err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(s->nverts == 18 && s->anim && s->anim->frames == 9 && s->anim->fps == 4 &&
			 s->anim->nchannels == 4 && s->anim->nmeshes == 4,
		 "%zu vertices, anim %p: %d frames, %zu channels, %zu moving meshes", s->nverts,
		 (void *)s->anim, s->anim ? s->anim->frames : 0, s->anim ? s->anim->nchannels : 0,
		 s->anim ? s->anim->nmeshes : 0);
	/* the scene as loaded: the mesh's default weights 0.5 0 ... */
	VERT_CHECK(s, 0, 0, 0, 0.5f, "linear at rest");
	VERT_CHECK(s, 1, 1, 0, 0, "linear at rest");
	VERT_CHECK(s, 3, 5, 0, 0.5f, "cubic at rest");
	/* (0,0,1) + 0.5 (1,0,0) = (0.5,0,1), normalised */
	LM_CHECK(near3(s->normals + 6, 0.44721360f, 0, 0.89442719f, 1e-5f),
		 "linear's v2 normal at rest: %g %g %g", s->normals[6], s->normals[7], s->normals[8]);
	/* ... the still node's own weights 0 1 (target 1, the sparse accessor) */
	VERT_CHECK(s, 6, 0, 5, 0, "still");
	VERT_CHECK(s, 7, 1, 5, 2, "still");
	VERT_CHECK(s, 8, 0, 6, 0, "still");
	const struct lm_anim *a = s->anim;
	LM_CHECK(a->nodes[2].nweights == 2 && a->nodes[2].weights[1] == 1 &&
			 a->nodes[0].nweights == 2 && a->nodes[0].weights[0] == 0.5f &&
			 a->nodes[4].nweights == 1 && a->nodes[4].weights[0] == 0 &&
			 a->nodes[5].nweights == 0,
		 "node weights: %d %d %d %d", a->nodes[0].nweights, a->nodes[2].nweights,
		 a->nodes[4].nweights, a->nodes[5].nweights);
	for (size_t i = 0; i < a->nmeshes; i++)
		LM_CHECK(a->meshes[i].node != 2, "the still node is posed as if it moved");
	/* a frame leaves the still node where it was */
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(a, s, lm_anim_frame_time(a, 4), &f, err, sizeof(err)) == 0, "pose: %s",
		 err);
	VERT_CHECK(&f.scene, 7, 1, 5, 2, "still at frame 4");
	lm_anim_frame_release(&f);
	lm_scene_free(s);
}

/* Posed at frames 1, 2 and 4 (t = 0.25, 0.5, 1):
 *   linear: w = (t, t/2): v0 z = t, v1 z = 2 * t/2;
 *   cubic (td = 2): u = 1/4: h00 0.84375, h10 0.140625, h01 0.15625,
 *     h11 -0.046875: w0 = 0.84375 + 2 (0.140625 * 2) + 3 * 0.15625 +
 *     2 (-0.046875 * -1) = 1.96875, w1 = 0.15625 + 2 (-0.046875 * 4) =
 *     -0.21875; u = 1/2: w0 = 2.75, w1 = 0.5 - 1 = -0.5;
 *   step: (0 0) before t = 1, (1 1) at it;
 *   quad: w = t on the de-indexed vertices 2 and 4 (both its v2). */
LM_TEST(anim_morph_file_frames)
{
	char err[512] = "";
	struct lm_scene *s = morph_load(err, sizeof(err));
	LM_CHECK(s, "%s", err);
	const struct lm_anim *a = s->anim;
	struct lm_anim_frame f = { 0 };
	const struct lm_scene *p = &f.scene;
	LM_CHECK(lm_anim_pose(a, s, lm_anim_frame_time(a, 1), &f, err, sizeof(err)) == 0, "%s", err);
	VERT_CHECK(p, 0, 0, 0, 0.25f, "linear, frame 1");
	VERT_CHECK(p, 1, 1, 0, 0.25f, "linear, frame 1");
	LM_CHECK(near3(p->normals + 6, 0.24253563f, 0, 0.97014250f, 1e-5f),
		 "linear's v2 normal at frame 1 (want (0.25,0,1) normalised): %g %g %g",
		 p->normals[6], p->normals[7], p->normals[8]);
	LM_CHECK(lm_anim_pose(a, s, lm_anim_frame_time(a, 2), &f, err, sizeof(err)) == 0, "%s", err);
	VERT_CHECK(p, 3, 5, 0, 1.96875f, "cubic, frame 2");
	VERT_CHECK(p, 4, 6, 0, -0.4375f, "cubic, frame 2");
	VERT_CHECK(p, 9, 0, -5, 0, "step, frame 2");
	VERT_CHECK(p, 10, 1, -5, 0, "step, frame 2");
	VERT_CHECK(p, 12 + 2, 11, 1, 0.5f, "quad, frame 2");
	VERT_CHECK(p, 12 + 4, 11, 1, 0.5f, "quad, frame 2");
	VERT_CHECK(p, 12 + 5, 10, 1, 0, "quad, frame 2");
	LM_CHECK(lm_anim_pose(a, s, lm_anim_frame_time(a, 4), &f, err, sizeof(err)) == 0, "%s", err);
	VERT_CHECK(p, 0, 0, 0, 1, "linear, frame 4");
	VERT_CHECK(p, 1, 1, 0, 1, "linear, frame 4");
	VERT_CHECK(p, 3, 5, 0, 2.75f, "cubic, frame 4");
	VERT_CHECK(p, 4, 6, 0, -1, "cubic, frame 4");
	VERT_CHECK(p, 9, 0, -5, 1, "step, frame 4");
	VERT_CHECK(p, 10, 1, -5, 2, "step, frame 4");
	VERT_CHECK(p, 12 + 2, 11, 1, 1, "quad, frame 4");
	/* frame 8 (t = 2): cubic at its last key, the value (3 1), not a tangent */
	LM_CHECK(lm_anim_pose(a, s, lm_anim_frame_time(a, 8), &f, err, sizeof(err)) == 0, "%s", err);
	VERT_CHECK(p, 3, 5, 0, 3, "cubic, frame 8");
	VERT_CHECK(p, 4, 6, 0, 2, "cubic, frame 8");
	lm_anim_frame_release(&f);
	lm_scene_free(s);
}

/* The same file through the memory path (an upload) loads the same
 * scene. */
LM_TEST(anim_morph_file_from_memory)
{
	char err[512] = "";
	size_t len = 0;
	char *text = morph_file_text(&len);
	LM_CHECK(text, "cannot read tests/data/morph_anim.gltf");
	struct lm_scene *m = lm_scene_load_memory(text, len, "morph", err, sizeof(err));
	free(text);
	LM_CHECK(m, "from memory: %s", err);
	struct lm_scene *s = morph_load(err, sizeof(err));
	LM_CHECK(s, "%s", err);
	LM_CHECK(m->nverts == s->nverts && m->anim && m->anim->nchannels == s->anim->nchannels &&
			 !memcmp(m->positions, s->positions, s->nverts * 3 * sizeof(float)),
		 "memory and file loads differ");
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(m->anim, m, lm_anim_frame_time(m->anim, 2), &f, err, sizeof(err)) == 0,
		 "%s", err);
	VERT_CHECK(&f.scene, 3, 5, 0, 1.96875f, "cubic, frame 2, from memory");
	lm_anim_frame_release(&f);
	lm_scene_free(m);
	lm_scene_free(s);
}

/* text with from (which must occur exactly once) replaced by to; NULL
 * with err set otherwise.  Frees text. */
static char *substitute(char *text, size_t *len, const char *from, const char *to, char *err,
			size_t errlen)
{
	char *at = text ? strstr(text, from) : NULL;
	if (!at || strstr(at + 1, from)) {
		snprintf(err, errlen, "test bug: \"%s\" is not in the file exactly once", from);
		free(text);
		return NULL;
	}
	size_t fl = strlen(from), tl = strlen(to), pre = (size_t)(at - text);
	char *out = malloc(*len - fl + tl + 1);
	if (out) {
		memcpy(out, text, pre);
		memcpy(out + pre, to, tl);
		memcpy(out + pre + tl, at + fl, *len - pre - fl);
		*len = *len - fl + tl;
		out[*len] = 0;
	}
	free(text);
	return out;
}

/* The file with one or two substitutions (from2 may be NULL), loaded
 * from memory: the scene, or NULL with the message in err. */
static struct lm_scene *morph_variant(const char *from, const char *to, const char *from2,
				      const char *to2, char *err, size_t errlen)
{
	size_t len = 0;
	char *text = substitute(morph_file_text(&len), &len, from, to, err, errlen);
	if (text && from2)
		text = substitute(text, &len, from2, to2, err, errlen);
	if (!text)
		return NULL;
	struct lm_scene *s = lm_scene_load_memory(text, len, "variant", err, errlen);
	free(text);
	return s;
}

/* A sparse sampler output: the step channel's values (0 0, 1 1) with
 * element 1 replaced by the float at byte 368 (2): (0 2, 1 1), so before
 * t = 1 the step node's v1 is lifted by 2 * 2. */
LM_TEST(anim_morph_file_sparse_sampler)
{
	char err[512] = "";
	struct lm_scene *s = morph_variant(
		"\"byteOffset\": 332, \"componentType\": 5126, \"count\": 4, \"type\": \"SCALAR\"}",
		"\"byteOffset\": 332, \"componentType\": 5126, \"count\": 4, \"type\": \"SCALAR\", "
		"\"sparse\": {\"count\": 1, \"indices\": {\"bufferView\": 0, \"byteOffset\": 356, "
		"\"componentType\": 5123}, \"values\": {\"bufferView\": 0, \"byteOffset\": 368}}}",
		NULL, NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_anim_frame f = { 0 };
	LM_CHECK(lm_anim_pose(s->anim, s, lm_anim_frame_time(s->anim, 2), &f, err, sizeof(err)) == 0,
		 "%s", err);
	VERT_CHECK(&f.scene, 9, 0, -5, 0, "step, frame 2, sparse output");
	VERT_CHECK(&f.scene, 10, 1, -5, 4, "step, frame 2, sparse output");
	LM_CHECK(lm_anim_pose(s->anim, s, lm_anim_frame_time(s->anim, 4), &f, err, sizeof(err)) == 0,
		 "%s", err);
	VERT_CHECK(&f.scene, 10, 1, -5, 2, "step, frame 4, sparse output");
	lm_anim_frame_release(&f);
	lm_scene_free(s);
}

#define CH2 "{\"node\": 3, \"path\": \"weights\"}"
#define CH3 "{\"node\": 4, \"path\": \"weights\"}"
#define S0 "{\"input\": 8, \"output\": 9, \"interpolation\": \"LINEAR\"}"
#define SCENE "\"scene\": 0,"
#define QUAD "{\"name\": \"quad\", \"mesh\": 1,"
#define STEP_T "\"translation\": [0, -5, 0]}"
#define STEP_M "\"matrix\": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -5, 0, 1]}"
#define WHERE(ch) "animation 0 (\"morph\") channel " #ch ": "

/* Every sampler and path combination the loader refuses, each by one or
 * two edits of the file, with the message it gives; and the neighbouring
 * cases it accepts (want NULL). */
LM_TEST(anim_morph_file_refusals)
{
	static const struct {
		const char *from, *to, *from2, *to2, *want;
	} cases[] = {
		{ CH2, "{\"node\": 42, \"path\": \"weights\"}", NULL, NULL,
		  WHERE(2) "target node 42 does not exist (6 nodes)" },
		{ CH2, "{\"path\": \"pointer\", \"extensions\": {\"KHR_animation_pointer\": "
		       "{\"pointer\": \"/nodes/3/weights\"}}}", NULL, NULL,
		  WHERE(2) "no target node (path \"pointer\"; channels without a node, as "
			   "KHR_animation_pointer writes them, are not supported)" },
		{ "{\"sampler\": 2, \"target\"", "{\"target\"", NULL, NULL, "animation 0 (\"morph\") channel 2 has no sampler" },
		{ "{\"sampler\": 2, \"target\": " CH2 "}", "{\"sampler\": 2}", NULL, NULL,
		  "animation 0 (\"morph\") channel 2 has no target" },
		{ CH2, "{\"node\": 1, \"path\": \"weights\"}", NULL, NULL,
		  WHERE(2) "node 1's weights is animated by an earlier channel of this animation" },
		{ CH3, "{\"node\": 5, \"path\": \"weights\"}", NULL, NULL,
		  WHERE(3) "weights of node 5, which has no mesh with morph targets" },
		{ CH3, "{\"node\": 4, \"path\": \"pointer\"}", NULL, NULL,
		  WHERE(3) "path \"pointer\" is not supported (translation, rotation, scale and "
			   "weights are)" },
		{ "{\"sampler\": 3,", "{\"sampler\": 7,", NULL, NULL,
		  WHERE(3) "sampler 7 does not exist" },
		{ S0, "{\"input\": 8, \"output\": 9, \"interpolation\": \"SMOOTH\"}", NULL, NULL,
		  WHERE(0) "unknown interpolation 'SMOOTH'" },
		{ S0, "{\"input\": 14, \"output\": 9, \"interpolation\": \"LINEAR\"}", NULL, NULL,
		  WHERE(0) "input key times must be finite and strictly increasing (key 2: 0.5 after "
			   "0.5)" },
		{ S0, "{\"input\": 8, \"output\": 13, \"interpolation\": \"LINEAR\"}", NULL, NULL,
		  WHERE(0) "2 key times but 1 output values of 2 component(s) (want 2, one component "
			   "per morph target)" },
		{ S0, "{\"input\": 8, \"output\": 9, \"interpolation\": \"CUBICSPLINE\"}", NULL, NULL,
		  WHERE(0) "2 key times but 2 output values of 2 component(s) (want 6: in-tangent, "
			   "value, out-tangent per key, one component per morph target)" },
		{ S0, "{\"input\": 8, \"output\": 0, \"interpolation\": \"LINEAR\"}", NULL, NULL,
		  WHERE(0) "output accessor 0 has 3 components, not 1" },
		{ CH2, "{\"node\": 3, \"path\": \"translation\"}", NULL, NULL,
		  WHERE(2) "output accessor 12 has 1 components, not 3" },
		{ CH2, "{\"node\": 3, \"path\": \"translation\"}", STEP_T, STEP_M,
		  WHERE(2) "translation of node 3, which is given by a matrix (an animated node must "
			   "use translation, rotation and scale)" },
		{ STEP_T, STEP_M, NULL, NULL, NULL /* weights of a node given by a matrix: fine */ },
		{ SCENE, SCENE " \"skins\": [{\"joints\": [0]}],", QUAD, QUAD " \"skin\": 0,",
		  NULL /* an animated joint of a skin: skinned (it was refused before issue 34) */ },
		{ SCENE, SCENE " \"skins\": [{\"joints\": [5]}],", QUAD, QUAD " \"skin\": 0,",
		  NULL /* a skin whose joints nothing animates: the bind pose */ },
		{ "\"weights\": [0, 1]}", "\"weights\": [0, 1, 0]}", NULL, NULL,
		  "node 2: \"weights\" holds 3 numbers but its mesh \"tri\" has 2 morph targets" },
		{ "\"weights\": [0.5, 0],", "\"weights\": [0.5],", NULL, NULL,
		  "mesh \"tri\": \"weights\" holds 1 numbers but the mesh has 2 morph targets" },
		{ "\"POSITION\": 0, \"NORMAL\": 1}", "\"POSITION\": 4, \"NORMAL\": 1}", NULL, NULL,
		  "mesh \"tri\" primitive 0: POSITION accessor 4 is sparse (sparse accessors are "
		  "supported only for animation samplers and morph targets)" },
		{ "\"byteOffset\": 356,", "\"byteOffset\": 270,", NULL, NULL,
		  "mesh \"tri\" primitive 0 morph target 1: POSITION accessor 4 (sparse): sparse index 0 "
		  "is 16256 (indices must increase and stay below the count 3)" },
		{ "\"byteOffset\": 360}", "\"byteOffset\": 380}", NULL, NULL,
		  "mesh \"tri\" primitive 0 morph target 1: POSITION accessor 4 (sparse): sparse values "
		  "run past the end of bufferView 0 (offset 380 + 12 bytes > 384)" },
		{ "\"byteOffset\": 204, \"componentType\": 5126, \"count\": 4,",
		  "\"byteOffset\": 204, \"componentType\": 5126, \"count\": 3,", NULL, NULL,
		  "mesh \"quad\" primitive 0 morph target 0: POSITION has 3 elements, the primitive 4 "
		  "vertices" },
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		char err[512] = "";
		struct lm_scene *s = morph_variant(cases[i].from, cases[i].to, cases[i].from2,
						   cases[i].to2, err, sizeof(err));
		LM_CHECK(!strstr(err, "test bug"), "case %zu: %s", i, err);
		if (!cases[i].want) {
			LM_CHECK(s, "case %zu (%s) should load: %s", i, cases[i].to, err);
			lm_scene_free(s);
			continue;
		}
		if (getenv("LM_TEST_SHOW")) LM_NOTE("case %zu: %s", i, err);
		LM_CHECK(!s && strstr(err, cases[i].want), "case %zu (%s): %s, want \"%s\"", i,
			 cases[i].to, s ? "loaded" : err, cases[i].want);
	}
}
