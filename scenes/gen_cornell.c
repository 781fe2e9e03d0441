/* gen_cornell.c -- writes the Cornell box: `gen_cornell OUT.glb`.
 *
 * Geometry: the published Cornell box data (Cornell University Program of
 * Computer Graphics, "Cornell Box Data"), converted from millimetres to
 * metres: a room of about 0.556 x 0.5488 x 0.5592 m, open towards -z, the
 * short and tall blocks at their published coordinates, and the light, a
 * 0.13 x 0.105 m quad (x 0.213..0.343, z 0.227..0.332), 1 mm below the
 * ceiling, facing down.  Camera at (0.278, 0.273, -0.800) looking along +z,
 * vertical field of view 2 atan(12.5 / 35) = 39.3 degrees (the published
 * 35 mm lens and 25 mm film), square image.
 *
 * Materials (Lambertian: metallic 0, roughness 1), the reflectances most
 * renderers use for this scene: white 0.73, red (0.63, 0.065, 0.05), green
 * (0.14, 0.45, 0.09); the light emits radiance (17, 12, 4) W/sr/m^2 from
 * its lower face, stored as emissiveFactor (1, 12/17, 4/17) times
 * KHR_materials_emissive_strength 17.
 *
 * Every quad is two triangles with four vertices of its own and one flat
 * normal; the winding (and normal) faces into the room for the walls, out
 * of the blocks for the blocks, down for the light.  16 quads: 32
 * triangles, 2 of them emissive.  The output is deterministic.
 *
 * Built by the Makefile into build/scenes/gen_cornell; tests include this
 * file with LM_GEN_NO_MAIN defined to call cornell_build() directly.
 */
#include "gltf_write.h"
#include "mesh_build.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define CORNELL_NQUADS 16

enum { CB_WHITE, CB_RED, CB_GREEN, CB_LIGHT, CB_NMAT };

struct cb_quad {
	int material;
	float p[4][3];  /* millimetres, as published */
	int block;      /* 0: room (normal towards its inside), 1/2: block (outwards), 3: light (down) */
};

static const struct cb_quad cb_quads[CORNELL_NQUADS] = {
	/* floor */
	{ CB_WHITE, { { 552.8f, 0, 0 }, { 0, 0, 0 }, { 0, 0, 559.2f }, { 549.6f, 0, 559.2f } }, 0 },
	/* ceiling */
	{ CB_WHITE, { { 556.0f, 548.8f, 0 }, { 556.0f, 548.8f, 559.2f }, { 0, 548.8f, 559.2f }, { 0, 548.8f, 0 } }, 0 },
	/* back wall */
	{ CB_WHITE, { { 549.6f, 0, 559.2f }, { 0, 0, 559.2f }, { 0, 548.8f, 559.2f }, { 556.0f, 548.8f, 559.2f } }, 0 },
	/* right wall (green, x = 0) */
	{ CB_GREEN, { { 0, 0, 559.2f }, { 0, 0, 0 }, { 0, 548.8f, 0 }, { 0, 548.8f, 559.2f } }, 0 },
	/* left wall (red, x = 556) */
	{ CB_RED, { { 552.8f, 0, 0 }, { 549.6f, 0, 559.2f }, { 556.0f, 548.8f, 559.2f }, { 556.0f, 548.8f, 0 } }, 0 },
	/* light, 1 mm below the ceiling */
	{ CB_LIGHT, { { 343.0f, 547.8f, 227.0f }, { 343.0f, 547.8f, 332.0f }, { 213.0f, 547.8f, 332.0f }, { 213.0f, 547.8f, 227.0f } }, 3 },
	/* short block */
	{ CB_WHITE, { { 130.0f, 165.0f, 65.0f }, { 82.0f, 165.0f, 225.0f }, { 240.0f, 165.0f, 272.0f }, { 290.0f, 165.0f, 114.0f } }, 1 },
	{ CB_WHITE, { { 290.0f, 0, 114.0f }, { 290.0f, 165.0f, 114.0f }, { 240.0f, 165.0f, 272.0f }, { 240.0f, 0, 272.0f } }, 1 },
	{ CB_WHITE, { { 130.0f, 0, 65.0f }, { 130.0f, 165.0f, 65.0f }, { 290.0f, 165.0f, 114.0f }, { 290.0f, 0, 114.0f } }, 1 },
	{ CB_WHITE, { { 82.0f, 0, 225.0f }, { 82.0f, 165.0f, 225.0f }, { 130.0f, 165.0f, 65.0f }, { 130.0f, 0, 65.0f } }, 1 },
	{ CB_WHITE, { { 240.0f, 0, 272.0f }, { 240.0f, 165.0f, 272.0f }, { 82.0f, 165.0f, 225.0f }, { 82.0f, 0, 225.0f } }, 1 },
	/* tall block */
	{ CB_WHITE, { { 423.0f, 330.0f, 247.0f }, { 265.0f, 330.0f, 296.0f }, { 314.0f, 330.0f, 456.0f }, { 472.0f, 330.0f, 406.0f } }, 2 },
	{ CB_WHITE, { { 423.0f, 0, 247.0f }, { 423.0f, 330.0f, 247.0f }, { 472.0f, 330.0f, 406.0f }, { 472.0f, 0, 406.0f } }, 2 },
	{ CB_WHITE, { { 472.0f, 0, 406.0f }, { 472.0f, 330.0f, 406.0f }, { 314.0f, 330.0f, 456.0f }, { 314.0f, 0, 456.0f } }, 2 },
	{ CB_WHITE, { { 314.0f, 0, 456.0f }, { 314.0f, 330.0f, 456.0f }, { 265.0f, 330.0f, 296.0f }, { 265.0f, 0, 296.0f } }, 2 },
	{ CB_WHITE, { { 265.0f, 0, 296.0f }, { 265.0f, 330.0f, 296.0f }, { 423.0f, 330.0f, 247.0f }, { 423.0f, 0, 247.0f } }, 2 },
};

/* Centre of the room or of a block (mm), the reference for normal facing. */
static void cb_centre(int block, float c[3])
{
	int n = 0;
	c[0] = c[1] = c[2] = 0;
	for (int q = 0; q < CORNELL_NQUADS; q++) {
		if (cb_quads[q].block != block)
			continue;
		for (int k = 0; k < 4; k++, n++)
			for (int i = 0; i < 3; i++)
				c[i] += cb_quads[q].p[k][i];
	}
	for (int i = 0; i < 3; i++)
		c[i] /= (float)n;
}

/* Appends quad q to the arrays (4 vertices, 6 indices), oriented. */
static void cb_emit(int q, float *pos, float *nrm, uint32_t *idx, uint32_t base)
{
	const struct cb_quad *Q = &cb_quads[q];
	float n[3] = { 0, 0, 0 }, cen[3] = { 0, 0, 0 }, ref[3], want[3];
	for (int k = 0; k < 4; k++) { /* Newell's normal */
		const float *a = Q->p[k], *b = Q->p[(k + 1) % 4];
		n[0] += (a[1] - b[1]) * (a[2] + b[2]);
		n[1] += (a[2] - b[2]) * (a[0] + b[0]);
		n[2] += (a[0] - b[0]) * (a[1] + b[1]);
		for (int i = 0; i < 3; i++)
			cen[i] += 0.25f * a[i];
	}
	if (Q->block == 3) {
		want[0] = 0, want[1] = -1, want[2] = 0;
	} else {
		cb_centre(Q->block, ref);
		for (int i = 0; i < 3; i++) /* room: towards its centre; block: away */
			want[i] = Q->block == 0 ? ref[i] - cen[i] : cen[i] - ref[i];
	}
	int flip = n[0] * want[0] + n[1] * want[1] + n[2] * want[2] < 0;
	float l = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
	for (int i = 0; i < 3; i++)
		n[i] = (flip ? -n[i] : n[i]) / l;
	for (int k = 0; k < 4; k++) {
		const float *p = Q->p[flip ? 3 - k : k];
		for (int i = 0; i < 3; i++) {
			pos[3 * k + i] = p[i] * 0.001f;
			nrm[3 * k + i] = n[i];
		}
	}
	static const uint32_t tri[6] = { 0, 1, 2, 0, 2, 3 };
	for (int k = 0; k < 6; k++)
		idx[k] = base + tri[k];
}

/* Adds the whole Cornell box to w; returns 0 or a negative code. */
static int cornell_build(struct gltfw *w)
{
	static const struct gltfw_material mats[CB_NMAT] = {
		[CB_WHITE] = { "white", { 0.73f, 0.73f, 0.73f }, 0, 1, { 0, 0, 0 } },
		[CB_RED] = { "red", { 0.63f, 0.065f, 0.05f }, 0, 1, { 0, 0, 0 } },
		[CB_GREEN] = { "green", { 0.14f, 0.45f, 0.09f }, 0, 1, { 0, 0, 0 } },
		[CB_LIGHT] = { "light", { 0.78f, 0.78f, 0.78f }, 0, 1, { 17, 12, 4 } },
	};
	int mat[CB_NMAT];
	for (int m = 0; m < CB_NMAT; m++)
		if ((mat[m] = gltfw_add_material(w, &mats[m])) < 0)
			return mat[m];
	for (int m = 0; m < CB_NMAT; m++) {
		float pos[CORNELL_NQUADS * 12], nrm[CORNELL_NQUADS * 12];
		uint32_t idx[CORNELL_NQUADS * 6];
		uint32_t nq = 0;
		for (int q = 0; q < CORNELL_NQUADS; q++)
			if (cb_quads[q].material == m) {
				cb_emit(q, pos + 12 * nq, nrm + 12 * nq, idx + 6 * nq, 4 * nq);
				nq++;
			}
		struct gltfw_mesh mesh = {
			.name = mats[m].name, .positions = pos, .normals = nrm, .nverts = 4 * nq,
			.indices = idx, .nindices = 6 * nq, .material = mat[m],
		};
		int r = gltfw_add_mesh_node(w, &mesh);
		if (r < 0)
			return r;
	}
	struct gltfw_camera cam = {
		.name = "camera",
		.eye = { 0.278f, 0.273f, -0.800f },
		.target = { 0.278f, 0.273f, 0.0f },
		.up = { 0, 1, 0 },
		.yfov = 2 * atanf(12.5f / 35.0f),
		.aspect = 1,
	};
	int r = gltfw_add_camera(w, &cam);
	return r < 0 ? r : 0;
}

#ifndef LM_GEN_NO_MAIN
int main(int argc, char **argv)
{
	return mb_main(argc, argv, "cornell", cornell_build);
}
#endif
