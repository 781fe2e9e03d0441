/* gen_glossy.c -- writes the glossy-floor statue: `gen_glossy OUT.glb`.
 *
 * For the visibility-clustering method: a seated-Buddha-like statue (a
 * stack of noise-displaced ellipsoids -- pedestal, crossed legs, body,
 * arms, head, topknot -- each 128 x 64 quads, about 164k triangles in all) on a
 * glossy floor (metallic 0.35, roughness 0.3, so reflections of the
 * statue and the walls matter) in a closed 10 x 5 x 10 m room with matte
 * walls.  Lit by a 1.5 x 1.5 m area light in the ceiling (emissive quad,
 * facing down) and a spot light from a high corner aimed at the statue.
 * The camera looks at the statue from a low angle so the floor's
 * reflections fill the lower half.  Deterministic.  Units: metres.
 */
#include "gltf_write.h"
#include "mesh_build.h"

#include <math.h>
#include <stdio.h>

/* A room wall: quad corners counter-clockwise seen from inside. */
static void wall(struct mb *m, float x0, float y0, float z0, float x1, float y1, float z1, int axis)
{
	float a[3], b[3], c[3], d[3];
	if (axis == 1) { /* floor (y0 == y1 == 0) or ceiling */
		int up = y0 == 0;
		float p[4][3] = { { x0, y0, z1 }, { x1, y0, z1 }, { x1, y0, z0 }, { x0, y0, z0 } };
		if (up)
			mb_quad(m, p[0], p[1], p[2], p[3]);
		else
			mb_quad(m, p[3], p[2], p[1], p[0]);
		return;
	}
	a[0] = x0, a[1] = y0, a[2] = z0;
	b[0] = x1, b[1] = y0, b[2] = z1;
	c[0] = x1, c[1] = y1, c[2] = z1;
	d[0] = x0, d[1] = y1, d[2] = z0;
	mb_quad(m, a, b, c, d);
}

static int glossy_build(struct gltfw *w)
{
	static const struct gltfw_material mats[] = {
		{ "floor", { 0.55f, 0.55f, 0.55f }, 0.35f, 0.3f, { 0, 0, 0 } },
		{ "walls", { 0.70f, 0.66f, 0.60f }, 0, 1, { 0, 0, 0 } },
		{ "bronze", { 0.60f, 0.42f, 0.22f }, 0.2f, 0.5f, { 0, 0, 0 } },
		{ "light", { 0.78f, 0.78f, 0.78f }, 0, 1, { 30, 28, 24 } },
		{ "red_wall", { 0.55f, 0.12f, 0.08f }, 0, 1, { 0, 0, 0 } },
	};
	int mat[5];
	for (int i = 0; i < 5; i++)
		if ((mat[i] = gltfw_add_material(w, &mats[i])) < 0)
			return mat[i];
	struct mb floor = MB_INIT, walls = MB_INIT, red = MB_INIT, statue = MB_INIT, light = MB_INIT;
	int rc = 0;
	const float H = 5, X = 5, Z = 5;
	wall(&floor, -X, 0, -Z, X, 0, Z, 1);
	wall(&walls, -X, H, -Z, X, H, Z, 1);
	wall(&walls, -X, 0, -Z, X, H, -Z, 0);  /* back (z = -Z), faces +z */
	wall(&walls, X, 0, Z, -X, H, Z, 0);    /* front, faces -z */
	wall(&red, -X, 0, Z, -X, H, -Z, 0);    /* left (x = -X), faces +x */
	wall(&walls, X, 0, -Z, X, H, Z, 0);    /* right, faces -x */
	{
		float a[3] = { -0.75f, H - 0.01f, -0.75f }, b[3] = { 0.75f, H - 0.01f, -0.75f },
		      c[3] = { 0.75f, H - 0.01f, 0.75f }, d[3] = { -0.75f, H - 0.01f, 0.75f };
		mb_quad(&light, a, b, c, d); /* counter-clockwise seen from below */
	}
	struct mb_blob parts[] = {
		{ { 0, 0.25f, 0 }, { 1.1f, 0.25f, 0.9f }, 0.03f, 21, 4 },        /* pedestal */
		{ { 0, 0.62f, 0.1f }, { 0.95f, 0.2f, 0.6f }, 0.06f, 22, 4 },     /* crossed legs */
		{ { 0, 1.25f, -0.05f }, { 0.55f, 0.65f, 0.4f }, 0.05f, 23, 4 },  /* body */
		{ { 0.55f, 1.2f, 0.05f }, { 0.16f, 0.5f, 0.18f }, 0.08f, 24, 4 }, /* arms */
		{ { -0.55f, 1.2f, 0.05f }, { 0.16f, 0.5f, 0.18f }, 0.08f, 25, 4 },
		{ { 0, 0.85f, 0.38f }, { 0.35f, 0.12f, 0.18f }, 0.06f, 26, 4 },  /* hands in lap */
		{ { 0, 2.18f, 0 }, { 0.3f, 0.36f, 0.3f }, 0.04f, 27, 4 },        /* head */
		{ { 0, 2.58f, -0.02f }, { 0.12f, 0.14f, 0.12f }, 0.15f, 28, 4 }, /* topknot */
		{ { 0.31f, 2.1f, 0 }, { 0.05f, 0.18f, 0.07f }, 0.05f, 29, 4 },  /* ears */
		{ { -0.31f, 2.1f, 0 }, { 0.05f, 0.18f, 0.07f }, 0.05f, 30, 4 },
	};
	for (size_t i = 0; i < sizeof(parts) / sizeof(parts[0]); i++)
		mb_surface(&statue, 128, 64, 1, 0, mb_blob_fn, &parts[i]);
	if ((rc = mb_emit(&floor, w, "floor", mat[0])) < 0 || (rc = mb_emit(&walls, w, "walls", mat[1])) < 0 ||
	    (rc = mb_emit(&red, w, "red_wall", mat[4])) < 0 || (rc = mb_emit(&statue, w, "statue", mat[2])) < 0 ||
	    (rc = mb_emit(&light, w, "area_light", mat[3])) < 0)
		goto out;
	float sp[3] = { 4.2f, 4.6f, 4.2f }, sd[3] = { -4.2f, -3.4f, -4.2f };
	mb_normalize(sd);
	struct gltfw_light spot = {
		.name = "spot", .type = GLTFW_SPOT, .color = { 1.0f, 0.85f, 0.65f }, .intensity = 60,
		.position = { sp[0], sp[1], sp[2] }, .direction = { sd[0], sd[1], sd[2] },
		.inner_cone = 0.15f, .outer_cone = 0.35f,
	};
	if ((rc = gltfw_add_light(w, &spot)) < 0)
		goto out;
	struct gltfw_camera cam = {
		.name = "camera", .eye = { 1.2f, 1.2f, 4.6f }, .target = { 0, 1.3f, 0 },
		.up = { 0, 1, 0 }, .yfov = 0.9f, .aspect = 4.0f / 3,
	};
	if ((rc = gltfw_add_camera(w, &cam)) < 0)
		goto out;
	struct gltfw_extras x = { .exposure = 0, .dmin = 0.05f };
	rc = gltfw_set_extras(w, &x);
out:
	mb_release(&floor);
	mb_release(&walls);
	mb_release(&red);
	mb_release(&statue);
	mb_release(&light);
	return rc < 0 ? rc : 0;
}

int main(int argc, char **argv)
{
	return mb_main(argc, argv, "glossy", glossy_build);
}
