/* gen_anim.c -- writes the animated scene: `gen_anim OUT.glb`.
 *
 * For the tensor (lights x frames) method: 40 frames (24 fps) of a
 * deforming blob and a moving sun over a ground plane with a ring of
 * eight square pillars casting long shadows.
 *
 * What the file holds (valid glTF 2.0, written with gltfw_add_animation):
 *  - one animation "frames" with LINEAR node channels: the blob's node
 *    "scale" (squash and stretch, volume kept: s_y = 1 + 0.35 sin, s_x =
 *    s_z = 1 / sqrt(s_y)) and "rotation" (a turn about y), and the sun's
 *    node "rotation" (a KHR_lights_punctual directional light, 3 lux),
 *    one key per frame;
 *  - the scene's extras.lumatrix carries "frames": 40 and "sun_path": the
 *    per-frame direction towards the sun (elevation 12 -> 55 degrees,
 *    azimuth sweeping 110 degrees), so a method needs no animation
 *    evaluator.  The blob's per-frame deformation is only in the glTF
 *    animation (node scale/rotation at time f / 24 s).
 * The loader ignores animations for now: it sees frame 0 (the rest pose
 * and the sun's node as written).  Sky radiance in the extras.
 * About 70k triangles.  Deterministic.  Units: metres.
 */
#include "gltf_write.h"
#include "mesh_build.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>

#define AN_FRAMES 40

struct blob {
	float r;
	uint32_t seed;
};

static void blob_fn(void *ctx, float u, float v, float p[3])
{
	const struct blob *B = ctx;
	float th = 2 * (float)M_PI * u, ph = (float)M_PI * v;
	float dir[3] = { sinf(ph) * cosf(th), -cosf(ph), -sinf(ph) * sinf(th) };
	float k = 1 + 0.15f * mb_noise3(dir[0] * 2, dir[1] * 2, dir[2] * 2, B->seed);
	for (int i = 0; i < 3; i++)
		p[i] = k * B->r * dir[i];
}

static int anim_build(struct gltfw *w)
{
	static const struct gltfw_material mats[] = {
		{ "ground", { 0.5f, 0.48f, 0.44f }, 0, 1, { 0, 0, 0 } },
		{ "stone", { 0.65f, 0.62f, 0.55f }, 0, 0.8f, { 0, 0, 0 } },
		{ "blob", { 0.70f, 0.25f, 0.20f }, 0, 0.5f, { 0, 0, 0 } },
	};
	int mat[3];
	for (int i = 0; i < 3; i++)
		if ((mat[i] = gltfw_add_material(w, &mats[i])) < 0)
			return mat[i];
	struct mb ground = MB_INIT, stone = MB_INIT, blob = MB_INIT;
	int rc = 0;
	{
		float a[3] = { -20, 0, 20 }, b[3] = { 20, 0, 20 }, c[3] = { 20, 0, -20 }, d[3] = { -20, 0, -20 };
		mb_quad(&ground, a, b, c, d);
	}
	for (int k = 0; k < 8; k++) {
		float t = 2 * (float)M_PI * k / 8, x = 4.5f * cosf(t), z = 4.5f * sinf(t);
		float lo[3] = { x - 0.4f, 0, z - 0.4f }, hi[3] = { x + 0.4f, 3.5f, z + 0.4f };
		mb_box(&stone, lo, hi, 1);
	}
	struct blob B = { 1.0f, 5 };
	mb_surface(&blob, 256, 128, 1, 0, blob_fn, &B);
	int blob_node = -1;
	if ((rc = mb_emit(&ground, w, "ground", mat[0])) < 0 || (rc = mb_emit(&stone, w, "pillars", mat[1])) < 0)
		goto out;
	{
		struct gltfw_mesh mesh = {
			.name = "blob", .positions = blob.pos, .normals = blob.nrm, .nverts = blob.nv,
			.indices = blob.idx, .nindices = blob.ni, .material = mat[2],
		};
		int mi = blob.oom ? -ENOMEM : gltfw_add_mesh(w, &mesh);
		if ((rc = mi) < 0)
			goto out;
		struct gltfw_node n = GLTFW_NODE_INIT;
		n.name = "blob";
		n.mesh = mi;
		n.translation[1] = 1.2f;
		if ((rc = blob_node = gltfw_add_node(w, &n)) < 0)
			goto out;
	}
	float times[AN_FRAMES], sun_path[AN_FRAMES * 3], sun_rot[AN_FRAMES * 4];
	float bscale[AN_FRAMES * 3], brot[AN_FRAMES * 4];
	for (int f = 0; f < AN_FRAMES; f++) {
		float t = (float)f / (AN_FRAMES - 1);
		times[f] = f / 24.0f;
		float el = (12 + 43 * t) * (float)M_PI / 180, az = (200 + 110 * t) * (float)M_PI / 180;
		float *s = sun_path + 3 * f;
		s[0] = cosf(el) * cosf(az), s[1] = sinf(el), s[2] = cosf(el) * sinf(az);
		float travel[3] = { -s[0], -s[1], -s[2] };
		if ((rc = gltfw_look_rotation(travel, sun_rot + 4 * f)) < 0)
			goto out;
		float sy = 1 + 0.35f * sinf(2 * (float)M_PI * 2 * t), sxz = 1 / sqrtf(sy);
		bscale[3 * f] = sxz, bscale[3 * f + 1] = sy, bscale[3 * f + 2] = sxz;
		float ang = (float)M_PI * t;
		brot[4 * f] = 0, brot[4 * f + 1] = sinf(ang / 2), brot[4 * f + 2] = 0, brot[4 * f + 3] = cosf(ang / 2);
	}
	struct gltfw_light sun = {
		.name = "sun", .type = GLTFW_DIRECTIONAL, .color = { 1.0f, 0.92f, 0.8f }, .intensity = 3.0f,
		.direction = { -sun_path[0], -sun_path[1], -sun_path[2] },
	};
	int sun_node = gltfw_add_light(w, &sun);
	if ((rc = sun_node) < 0)
		goto out;
	struct gltfw_channel ch[3] = {
		{ blob_node, "scale", times, AN_FRAMES, bscale },
		{ blob_node, "rotation", times, AN_FRAMES, brot },
		{ sun_node, "rotation", times, AN_FRAMES, sun_rot },
	};
	if ((rc = gltfw_add_animation(w, "frames", ch, 3)) < 0)
		goto out;
	struct gltfw_camera cam = {
		.name = "camera", .eye = { 0, 3.0f, 10.0f }, .target = { 0, 1.0f, 0 },
		.up = { 0, 1, 0 }, .yfov = 0.9f, .aspect = 4.0f / 3,
	};
	if ((rc = gltfw_add_camera(w, &cam)) < 0)
		goto out;
	struct gltfw_extras x = {
		.has_sky = 1, .sky_radiance = { 0.12f, 0.16f, 0.24f }, .exposure = 0, .dmin = 0.05f,
		.frames = AN_FRAMES, .sun_path = sun_path,
	};
	rc = gltfw_set_extras(w, &x);
out:
	mb_release(&ground);
	mb_release(&stone);
	mb_release(&blob);
	return rc < 0 ? rc : 0;
}

int main(int argc, char **argv)
{
	return mb_main(argc, argv, "anim", anim_build);
}
