/* gen_grandcentral.c -- writes the hall: `gen_grandcentral OUT.glb`.
 *
 * After the notes' Grand Central scene, the hard case for low-rank
 * methods: a hall 30 x 80 m (y up, long axis z), its four walls faced with
 * rough stone blocks (1.8 x 0.9 m faces, 0.4 m deep, 0.12 m joints; each
 * front face a displaced 6 x 3 grid), a barrel vault over it (radius 15 m,
 * 400 x 240 quads) and a tiled floor.  It is lit only by 416 small omni
 * lights (KHR_lights_punctual points, 25 cd each, warm) sitting in the
 * joint crossings between blocks, 0.15 m behind the block faces, so each
 * one lights the joint's sides and a small patch in front of it: light
 * contributions are local, the light matrix is far from low rank.
 * About 330k triangles.  The camera stands at one end, looking down the
 * hall.  dmin 0.05 m (lights sit centimetres from their blocks).
 * Deterministic (fixed seed).  Units: metres.
 */
#include "gltf_write.h"
#include "mesh_build.h"

#include <math.h>
#include <stdio.h>

#define GC_HX 15.0f
#define GC_HZ 40.0f
#define GC_WALLH 14.0f
#define GC_BW 1.8f   /* block face width */
#define GC_BH 0.9f   /* block face height */
#define GC_BD 0.4f   /* block depth */
#define GC_GAP 0.12f /* joint */

struct blockface {
	float o[3], a[3], b[3], n[3]; /* corner, edges along u and v, outward normal */
	uint32_t seed;
};

static void blockface_fn(void *ctx, float u, float v, float p[3])
{
	const struct blockface *B = ctx;
	float e = (u > 0 && u < 1 && v > 0 && v < 1) ? 1 : 0;
	float d = 0.025f * e * mb_noise3(u * 3, v * 2, (float)(B->seed % 1000), B->seed);
	for (int i = 0; i < 3; i++)
		p[i] = B->o[i] + u * B->a[i] + v * B->b[i] + d * B->n[i];
}

/* One block on a wall whose inward normal is n (unit, horizontal), right
 * vector r (unit, horizontal, r x up = n), wall plane point w0; face lower-left at
 * (s along r, y) on the wall. */
static void block(struct mb *m, const float w0[3], const float r[3], const float n[3], float s,
		  float y, uint32_t seed)
{
	struct blockface B = { .seed = seed };
	for (int i = 0; i < 3; i++) {
		B.o[i] = w0[i] + s * r[i] + GC_BD * n[i];
		B.a[i] = GC_BW * r[i];
		B.b[i] = 0;
		B.n[i] = n[i];
	}
	B.o[1] += y;
	B.b[1] = GC_BH;
	mb_surface(m, 6, 3, 0, 0, blockface_fn, &B);
	/* the four sides, between the wall plane and the face */
	float c[4][3], f[4][3];
	for (int k = 0; k < 4; k++) {
		float du = (k == 1 || k == 2) ? 1 : 0, dv = k >= 2 ? 1 : 0;
		for (int i = 0; i < 3; i++) {
			f[k][i] = B.o[i] + du * B.a[i] + dv * B.b[i];
			c[k][i] = f[k][i] - GC_BD * n[i];
		}
	}
	for (int k = 0; k < 4; k++) {
		int k1 = (k + 1) % 4;
		mb_quad(m, c[k], c[k1], f[k1], f[k]);
	}
}

struct vault {
	float r, y0, hz;
};

static void vault_fn(void *ctx, float u, float v, float p[3])
{
	const struct vault *V = ctx;
	float th = (float)M_PI * u;
	p[0] = V->r * cosf(th);
	p[1] = V->y0 + V->r * sinf(th);
	p[2] = -V->hz + 2 * V->hz * v;
}

static int gc_build(struct gltfw *w)
{
	static const struct gltfw_material mats[] = {
		{ "stone", { 0.60f, 0.52f, 0.42f }, 0, 0.9f, { 0, 0, 0 } },
		{ "mortar", { 0.35f, 0.32f, 0.28f }, 0, 1, { 0, 0, 0 } },
		{ "vault", { 0.55f, 0.60f, 0.55f }, 0, 0.9f, { 0, 0, 0 } },
		{ "floor", { 0.45f, 0.40f, 0.34f }, 0.1f, 0.5f, { 0, 0, 0 } },
	};
	int mat[4];
	for (int i = 0; i < 4; i++)
		if ((mat[i] = gltfw_add_material(w, &mats[i])) < 0)
			return mat[i];
	struct mb blocks = MB_INIT, back = MB_INIT, vault = MB_INIT, floor = MB_INIT;
	int rc = 0, nlights = 0;
	const float pw = GC_BW + GC_GAP, ph = GC_BH + GC_GAP;

	/* four walls: origin at the left end seen from inside, right vector, inward normal */
	struct {
		float w0[3], r[3], n[3], len;
	} walls[4] = {
		{ { GC_HX, 0, -GC_HZ }, { 0, 0, 1 }, { -1, 0, 0 }, 2 * GC_HZ },
		{ { -GC_HX, 0, GC_HZ }, { 0, 0, -1 }, { 1, 0, 0 }, 2 * GC_HZ },
		{ { -GC_HX, 0, -GC_HZ }, { 1, 0, 0 }, { 0, 0, 1 }, 2 * GC_HX },
		{ { GC_HX, 0, GC_HZ }, { -1, 0, 0 }, { 0, 0, -1 }, 2 * GC_HX },
	};
	uint32_t seed = 1;
	for (int wi = 0; wi < 4; wi++) {
		int ncol = (int)((walls[wi].len - GC_GAP) / pw), nrow = (int)(GC_WALLH / ph);
		float s0 = 0.5f * (walls[wi].len - ncol * pw + GC_GAP);
		for (int j = 0; j < nrow; j++)
			for (int i = 0; i < ncol; i++)
				block(&blocks, walls[wi].w0, walls[wi].r, walls[wi].n, s0 + i * pw, GC_GAP + j * ph, seed++);
		/* the wall behind the blocks (seen in the joints) */
		float a[3], b[3], c[3], d[3];
		for (int i = 0; i < 3; i++) {
			a[i] = walls[wi].w0[i];
			b[i] = walls[wi].w0[i] + walls[wi].len * walls[wi].r[i];
			c[i] = b[i];
			d[i] = a[i];
		}
		c[1] = d[1] = wi < 2 ? GC_WALLH + 0.2f : GC_WALLH + GC_HX + 0.2f;
		mb_quad(&back, a, b, c, d);
		/* lights in joint crossings: every second column, rows 1, 2, 4, 5, 7, 8, 10, 11 */
		const int step = 2;
		for (int j = 1; j < nrow; j++) {
			if (j % 3 == 0)
				continue;
			for (int i = 1; i < ncol; i += step) {
				if (wi >= 2 && (i < 2 || i > ncol - 2))
					continue;
				struct gltfw_light L = {
					.type = GLTFW_POINT, .color = { 1.0f, 0.78f, 0.52f }, .intensity = 25.0f,
				};
				float s = s0 + i * pw - 0.5f * GC_GAP, y = j * ph + 0.5f * GC_GAP;
				for (int k = 0; k < 3; k++)
					L.position[k] = walls[wi].w0[k] + s * walls[wi].r[k] + (GC_BD - 0.15f) * walls[wi].n[k];
				L.position[1] = y;
				if ((rc = gltfw_add_light(w, &L)) < 0)
					goto out;
				nlights++;
			}
		}
	}
	/* end walls reach up into the vault: a lunette above the blocks */
	struct vault V = { GC_HX, GC_WALLH, GC_HZ };
	mb_surface(&vault, 240, 400, 0, 1, vault_fn, &V);
	for (int e = -1; e <= 1; e += 2) { /* the lunettes, a fan facing inwards */
		float z = e * GC_HZ;
		float cen[3] = { 0, GC_WALLH, z }, nn[3] = { 0, 0, (float)-e };
		uint32_t c0 = mb_vert(&back, cen, nn);
		for (int k = 0; k < 64; k++) {
			float t0 = (float)M_PI * k / 64, t1 = (float)M_PI * (k + 1) / 64;
			float p0[3] = { GC_HX * cosf(t0), GC_WALLH + GC_HX * sinf(t0), z };
			float p1[3] = { GC_HX * cosf(t1), GC_WALLH + GC_HX * sinf(t1), z };
			uint32_t i0 = mb_vert(&back, p0, nn), i1 = mb_vert(&back, p1, nn);
			if (e > 0)
				mb_tri(&back, c0, i1, i0);
			else
				mb_tri(&back, c0, i0, i1);
		}
	}
	for (float x = -GC_HX; x < GC_HX - 0.5f; x += 1.0f)
		for (float z = -GC_HZ; z < GC_HZ - 0.5f; z += 1.0f) {
			float lo[3] = { x + 0.01f, 0, z + 0.01f }, hi[3] = { x + 0.99f, 0.02f, z + 0.99f };
			mb_box(&floor, lo, hi, 1);
		}
	{
		float a[3] = { -GC_HX, 0, GC_HZ }, b[3] = { GC_HX, 0, GC_HZ }, c[3] = { GC_HX, 0, -GC_HZ },
		      d[3] = { -GC_HX, 0, -GC_HZ };
		mb_quad(&floor, a, b, c, d);
	}
	if ((rc = mb_emit(&blocks, w, "blocks", mat[0])) < 0 || (rc = mb_emit(&back, w, "mortar", mat[1])) < 0 ||
	    (rc = mb_emit(&vault, w, "vault", mat[2])) < 0 || (rc = mb_emit(&floor, w, "floor", mat[3])) < 0)
		goto out;
	struct gltfw_camera cam = {
		.name = "camera", .eye = { 0, 2.0f, 37.0f }, .target = { 3.0f, 6.0f, -40.0f },
		.up = { 0, 1, 0 }, .yfov = 1.05f, .aspect = 4.0f / 3,
	};
	if ((rc = gltfw_add_camera(w, &cam)) < 0)
		goto out;
	struct gltfw_extras x = { .exposure = -3.0f, .dmin = 0.05f };
	rc = gltfw_set_extras(w, &x);
out:
	mb_release(&blocks);
	mb_release(&back);
	mb_release(&vault);
	mb_release(&floor);
	return rc < 0 ? rc : 0;
}

int main(int argc, char **argv)
{
	return mb_main(argc, argv, "grandcentral", gc_build);
}
