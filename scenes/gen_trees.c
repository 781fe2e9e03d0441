/* gen_trees.c -- writes trees and bunny: `gen_trees OUT.glb`.
 *
 * Complex, incoherent geometry after the notes' "trees and bunny": five
 * trees on a gently rolling ground (a 160 x 160 grid over 60 x 60 m), each
 * a recursive branching structure (6 levels, 3 children per branch,
 * tapered 8-sided tubes) ending in clusters of small leaves (0.12-0.2 m
 * quads, random orientation, each two back-to-back quads so both sides
 * have a front face), and a bunny-like blob (a noise-displaced body, a
 * head, two long ears and a tail, smooth spheres of 96 x 48 quads) in
 * front of them.  Lit by a uniform sky and a weak, fairly high sun.
 * About 400k triangles.  Deterministic (fixed seeds).  Units: metres.
 */
#include "gltf_write.h"
#include "mesh_build.h"

#include <math.h>
#include <stdio.h>

static float ground_h(float x, float z)
{
	return 0.4f * mb_noise3(x * 0.08f, 0, z * 0.08f, 7) + 0.1f * mb_noise3(x * 0.4f, 0, z * 0.4f, 8);
}

static void ground_fn(void *ctx, float u, float v, float p[3])
{
	(void)ctx;
	p[0] = -30 + 60 * u;
	p[2] = 30 - 60 * v;
	p[1] = ground_h(p[0], p[2]);
}

struct tube {
	float a[3], d[3], t[3], b[3]; /* base, axis (unit), frame */
	float len, r0, r1;
};

static void tube_fn(void *ctx, float u, float v, float p[3])
{
	const struct tube *T = ctx;
	float th = 2 * (float)M_PI * u, r = T->r0 + (T->r1 - T->r0) * v;
	float c = r * cosf(th), s = -r * sinf(th);
	for (int i = 0; i < 3; i++)
		p[i] = T->a[i] + v * T->len * T->d[i] + c * T->t[i] + s * T->b[i];
}

/* A leaf: a quad of size sz at p with random orientation, both faces. */
static void leaf(struct mb *m, struct mb_rng *rng, const float p[3], float sz)
{
	float n[3] = { mb_rng_range(rng, -1, 1), mb_rng_range(rng, -1, 1), mb_rng_range(rng, -1, 1) };
	if (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] < 1e-4f)
		n[1] = 1;
	mb_normalize(n);
	float t[3], b[3], q[4][3];
	mb_frame(n, t, b);
	static const float cs[4][2] = { { -0.5f, 0 }, { 0, -0.35f }, { 0.5f, 0 }, { 0, 0.35f } };
	for (int k = 0; k < 4; k++)
		for (int i = 0; i < 3; i++)
			q[k][i] = p[i] + sz * (cs[k][0] * t[i] + cs[k][1] * b[i]) + 0.002f * n[i];
	mb_quad(m, q[0], q[1], q[2], q[3]);
	for (int k = 0; k < 4; k++)
		for (int i = 0; i < 3; i++)
			q[k][i] -= 0.004f * n[i];
	mb_quad(m, q[3], q[2], q[1], q[0]);
}

static void branch(struct mb *wood, struct mb *leaves, struct mb_rng *rng, const float a[3],
		   const float d[3], float len, float r, int depth)
{
	struct tube T = { .len = len, .r0 = r, .r1 = r * 0.7f };
	for (int i = 0; i < 3; i++)
		T.a[i] = a[i], T.d[i] = d[i];
	mb_frame(T.d, T.t, T.b);
	/* (t, b, d) is right-handed, so cross(du, dv) points inwards: flip */
	mb_surface(wood, 8, 2, 1, 1, tube_fn, &T);
	float e[3] = { a[0] + len * d[0], a[1] + len * d[1], a[2] + len * d[2] };
	if (depth == 0) {
		for (int k = 0; k < 14; k++) {
			float p[3] = { e[0] + mb_rng_range(rng, -0.35f, 0.35f), e[1] + mb_rng_range(rng, -0.3f, 0.3f),
				       e[2] + mb_rng_range(rng, -0.35f, 0.35f) };
			leaf(leaves, rng, p, mb_rng_range(rng, 0.12f, 0.2f));
		}
		return;
	}
	int nchild = 3;
	float phase = mb_rng_range(rng, 0, 6.283f);
	for (int c = 0; c < nchild; c++) {
		float ang = mb_rng_range(rng, 0.35f, 0.75f), az = phase + c * 2.094f + mb_rng_range(rng, -0.3f, 0.3f);
		float nd[3];
		for (int i = 0; i < 3; i++)
			nd[i] = cosf(ang) * d[i] + sinf(ang) * (cosf(az) * T.t[i] + sinf(az) * T.b[i]);
		nd[1] += 0.15f; /* phototropism */
		mb_normalize(nd);
		branch(wood, leaves, rng, e, nd, len * mb_rng_range(rng, 0.62f, 0.78f), r * 0.62f, depth - 1);
	}
}

static int trees_build(struct gltfw *w)
{
	static const struct gltfw_material mats[] = {
		{ "grass", { 0.16f, 0.30f, 0.08f }, 0, 1, { 0, 0, 0 } },
		{ "bark", { 0.30f, 0.20f, 0.12f }, 0, 1, { 0, 0, 0 } },
		{ "leaves", { 0.18f, 0.42f, 0.10f }, 0, 0.7f, { 0, 0, 0 } },
		{ "bunny", { 0.72f, 0.70f, 0.66f }, 0, 0.8f, { 0, 0, 0 } },
	};
	int mat[4];
	for (int i = 0; i < 4; i++)
		if ((mat[i] = gltfw_add_material(w, &mats[i])) < 0)
			return mat[i];
	struct mb ground = MB_INIT, wood = MB_INIT, leaves = MB_INIT, bunny = MB_INIT;
	int rc = 0;
	mb_surface(&ground, 160, 160, 0, 0, ground_fn, NULL);
	static const float pos[5][2] = { { -6, -4 }, { 5, -7 }, { -1, -12 }, { 9, 1 }, { -10, 3 } };
	for (int t = 0; t < 5; t++) {
		struct mb_rng rng = { 1000u + (uint64_t)t };
		float a[3] = { pos[t][0], ground_h(pos[t][0], pos[t][1]) - 0.1f, pos[t][1] };
		float d[3] = { 0, 1, 0 };
		branch(&wood, &leaves, &rng, a, d, mb_rng_range(&rng, 2.2f, 3.0f), 0.28f, 6);
	}
	/* the bunny, facing +x, at the origin */
	float gy = ground_h(0, 0);
	struct mb_blob parts[] = {
		{ { 0, gy + 0.42f, 0 }, { 0.55f, 0.42f, 0.42f }, 0.12f, 11, 2.5f },       /* body */
		{ { 0.5f, gy + 0.75f, 0 }, { 0.24f, 0.22f, 0.2f }, 0.08f, 12, 2.5f },     /* head */
		{ { 0.45f, gy + 1.15f, 0.09f }, { 0.06f, 0.26f, 0.04f }, 0.05f, 13, 2.5f }, /* ears */
		{ { 0.45f, gy + 1.15f, -0.09f }, { 0.06f, 0.26f, 0.04f }, 0.05f, 14, 2.5f },
		{ { -0.55f, gy + 0.45f, 0 }, { 0.1f, 0.1f, 0.1f }, 0.1f, 15, 2.5f },      /* tail */
		{ { 0.25f, gy + 0.1f, 0.22f }, { 0.18f, 0.1f, 0.09f }, 0.05f, 16, 2.5f }, /* paws */
		{ { 0.25f, gy + 0.1f, -0.22f }, { 0.18f, 0.1f, 0.09f }, 0.05f, 17, 2.5f },
	};
	for (size_t i = 0; i < sizeof(parts) / sizeof(parts[0]); i++)
		mb_surface(&bunny, 96, 48, 1, 0, mb_blob_fn, &parts[i]);
	if ((rc = mb_emit(&ground, w, "ground", mat[0])) < 0 || (rc = mb_emit(&wood, w, "branches", mat[1])) < 0 ||
	    (rc = mb_emit(&leaves, w, "leaves", mat[2])) < 0 || (rc = mb_emit(&bunny, w, "bunny", mat[3])) < 0)
		goto out;
	struct gltfw_camera cam = {
		.name = "camera", .eye = { 5.5f, 1.6f, 7.5f }, .target = { -1.0f, 2.2f, -4.0f },
		.up = { 0, 1, 0 }, .yfov = 0.95f, .aspect = 4.0f / 3,
	};
	if ((rc = gltfw_add_camera(w, &cam)) < 0)
		goto out;
	float sd[3] = { -0.4f, 0.8f, 0.45f };
	mb_normalize(sd);
	struct gltfw_extras x = {
		.has_sun = 1, .has_sky = 1, .sun_direction = { sd[0], sd[1], sd[2] },
		.sun_irradiance = { 2.0f, 1.9f, 1.7f }, .sky_radiance = { 0.45f, 0.55f, 0.7f },
		.exposure = 0, .dmin = 0.05f,
	};
	rc = gltfw_set_extras(w, &x);
out:
	mb_release(&ground);
	mb_release(&wood);
	mb_release(&leaves);
	mb_release(&bunny);
	return rc < 0 ? rc : 0;
}

int main(int argc, char **argv)
{
	return mb_main(argc, argv, "trees", trees_build);
}
