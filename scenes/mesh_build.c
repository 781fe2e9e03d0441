/* mesh_build.c -- see mesh_build.h.
 *
 * DESIGN
 * Arrays grow by doubling; the first failed allocation sets m->oom and every
 * later append is a no-op, so callers test once (mb_emit).  Parametric
 * surfaces evaluate f once per grid point into a scratch array, then take
 * normals from neighbouring grid points, which is cheap and good enough for
 * smooth and displaced shapes alike.
 */
#include "mesh_build.h"

#include "gltf_write.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void mb_release(struct mb *m)
{
	free(m->pos);
	free(m->nrm);
	free(m->idx);
	memset(m, 0, sizeof(*m));
}

static int grow(void **p, size_t *cap, size_t need, size_t elem)
{
	if (need <= *cap)
		return 0;
	size_t c = *cap ? *cap : 1024;
	while (c < need)
		c *= 2;
	void *q = realloc(*p, c * elem);
	if (!q)
		return -1;
	*p = q;
	*cap = c;
	return 0;
}

void mb_normalize(float v[3])
{
	float l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	if (l > 0)
		for (int i = 0; i < 3; i++)
			v[i] /= l;
}

void mb_cross(const float a[3], const float b[3], float o[3])
{
	o[0] = a[1] * b[2] - a[2] * b[1];
	o[1] = a[2] * b[0] - a[0] * b[2];
	o[2] = a[0] * b[1] - a[1] * b[0];
}

void mb_frame(const float n[3], float t[3], float b[3])
{
	float a[3] = { 0, 1, 0 };
	if (fabsf(n[1]) > 0.9f)
		a[0] = 1, a[1] = 0;
	mb_cross(a, n, t);
	mb_normalize(t);
	mb_cross(n, t, b);
}

uint32_t mb_vert(struct mb *m, const float p[3], const float n[3])
{
	if (m->oom)
		return 0;
	size_t capn = m->capv;
	if (grow((void **)&m->pos, &m->capv, m->nv + 1, 12) ||
	    grow((void **)&m->nrm, &capn, m->nv + 1, 12) || capn != m->capv) {
		m->oom = 1;
		return 0;
	}
	float nn[3] = { n[0], n[1], n[2] };
	mb_normalize(nn);
	memcpy(m->pos + 3 * m->nv, p, 12);
	memcpy(m->nrm + 3 * m->nv, nn, 12);
	return (uint32_t)m->nv++;
}

void mb_tri(struct mb *m, uint32_t a, uint32_t b, uint32_t c)
{
	if (m->oom)
		return;
	if (grow((void **)&m->idx, &m->capi, m->ni + 3, 4)) {
		m->oom = 1;
		return;
	}
	m->idx[m->ni++] = a;
	m->idx[m->ni++] = b;
	m->idx[m->ni++] = c;
}

void mb_quad(struct mb *m, const float p0[3], const float p1[3], const float p2[3],
	     const float p3[3])
{
	float e1[3], e2[3], n[3];
	for (int i = 0; i < 3; i++) {
		e1[i] = p2[i] - p0[i];
		e2[i] = p3[i] - p1[i];
	}
	mb_cross(e1, e2, n);
	uint32_t a = mb_vert(m, p0, n), b = mb_vert(m, p1, n), c = mb_vert(m, p2, n),
		 d = mb_vert(m, p3, n);
	mb_tri(m, a, b, c);
	mb_tri(m, a, c, d);
}

void mb_obox(struct mb *m, const float c[3], const float ax[3], const float ay[3],
	     const float az[3], const float h[3])
{
	float v[8][3];
	for (int k = 0; k < 8; k++) {
		float sx = k & 1 ? h[0] : -h[0], sy = k & 2 ? h[1] : -h[1], sz = k & 4 ? h[2] : -h[2];
		for (int i = 0; i < 3; i++)
			v[k][i] = c[i] + sx * ax[i] + sy * ay[i] + sz * az[i];
	}
	/* faces counter-clockwise seen from outside (right-handed frame) */
	static const int f[6][4] = {
		{ 1, 3, 7, 5 }, /* +x */
		{ 0, 4, 6, 2 }, /* -x */
		{ 2, 6, 7, 3 }, /* +y */
		{ 0, 1, 5, 4 }, /* -y */
		{ 4, 5, 7, 6 }, /* +z */
		{ 0, 2, 3, 1 }, /* -z */
	};
	for (int q = 0; q < 6; q++)
		mb_quad(m, v[f[q][0]], v[f[q][1]], v[f[q][2]], v[f[q][3]]);
}

void mb_box(struct mb *m, const float lo[3], const float hi[3], int skip_bottom)
{
	float v[8][3];
	for (int k = 0; k < 8; k++) {
		v[k][0] = k & 1 ? hi[0] : lo[0];
		v[k][1] = k & 2 ? hi[1] : lo[1];
		v[k][2] = k & 4 ? hi[2] : lo[2];
	}
	static const int f[6][4] = {
		{ 1, 3, 7, 5 }, { 0, 4, 6, 2 }, { 2, 6, 7, 3 }, { 0, 1, 5, 4 }, { 4, 5, 7, 6 }, { 0, 2, 3, 1 },
	};
	for (int q = 0; q < 6; q++)
		if (!(skip_bottom && q == 3))
			mb_quad(m, v[f[q][0]], v[f[q][1]], v[f[q][2]], v[f[q][3]]);
}

void mb_surface(struct mb *m, int nu, int nv, int wrap_u, int flip, mb_surface_fn f, void *ctx)
{
	if (m->oom || nu < 1 || nv < 1)
		return;
	size_t W = (size_t)nu + 1, H = (size_t)nv + 1;
	float *g = malloc(W * H * 12);
	if (!g) {
		m->oom = 1;
		return;
	}
	for (size_t j = 0; j < H; j++)
		for (size_t i = 0; i < W; i++)
			f(ctx, (float)i / nu, (float)j / nv, g + 3 * (j * W + i));
	uint32_t base = (uint32_t)m->nv;
	for (size_t j = 0; j < H; j++)
		for (size_t i = 0; i < W; i++) {
			size_t i0, i1, j0 = j > 0 ? j - 1 : j, j1 = j + 1 < H ? j + 1 : j;
			if (wrap_u) {
				i0 = i > 0 ? i - 1 : W - 2;
				i1 = i + 1 < W ? i + 1 : 1;
			} else {
				i0 = i > 0 ? i - 1 : i;
				i1 = i + 1 < W ? i + 1 : i;
			}
			float du[3], dv[3], n[3];
			for (int c = 0; c < 3; c++) {
				du[c] = g[3 * (j * W + i1) + c] - g[3 * (j * W + i0) + c];
				dv[c] = g[3 * (j1 * W + i) + c] - g[3 * (j0 * W + i) + c];
			}
			mb_cross(du, dv, n);
			if (!(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 1e-30f)) {
				/* a pole: use the neighbouring row's normal direction */
				size_t jj = j == 0 ? 1 : j - 1;
				for (int c = 0; c < 3; c++) {
					du[c] = g[3 * (jj * W + i1) + c] - g[3 * (jj * W + i0) + c];
					dv[c] = g[3 * (j1 * W + i) + c] - g[3 * (j0 * W + i) + c];
				}
				mb_cross(du, dv, n);
				if (!(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 1e-30f))
					n[0] = 0, n[1] = 1, n[2] = 0;
			}
			if (flip)
				n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
			mb_vert(m, g + 3 * (j * W + i), n);
		}
	free(g);
	for (size_t j = 0; j < (size_t)nv; j++)
		for (size_t i = 0; i < (size_t)nu; i++) {
			uint32_t a = base + (uint32_t)(j * W + i), b = a + 1, c = a + (uint32_t)W + 1,
				 d = a + (uint32_t)W;
			if (flip) {
				mb_tri(m, a, c, b);
				mb_tri(m, a, d, c);
			} else {
				mb_tri(m, a, b, c);
				mb_tri(m, a, c, d);
			}
		}
}

int mb_emit(struct mb *m, struct gltfw *w, const char *name, int mat)
{
	if (m->oom)
		return -ENOMEM;
	if (!m->ni)
		return -EINVAL;
	struct gltfw_mesh mesh = {
		.name = name, .positions = m->pos, .normals = m->nrm, .nverts = m->nv,
		.indices = m->idx, .nindices = m->ni, .material = mat,
	};
	return gltfw_add_mesh_node(w, &mesh);
}

uint64_t mb_rng_next(struct mb_rng *r)
{
	uint64_t z = (r->s += 0x9E3779B97F4A7C15ull);
	z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
	z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
	return z ^ (z >> 31);
}

float mb_rng_float(struct mb_rng *r)
{
	return (float)(mb_rng_next(r) >> 40) * (1.0f / 16777216.0f);
}

float mb_rng_range(struct mb_rng *r, float a, float b)
{
	return a + (b - a) * mb_rng_float(r);
}

static float lattice(int x, int y, int z, uint32_t seed)
{
	uint32_t h = (uint32_t)x * 374761393u + (uint32_t)y * 668265263u + (uint32_t)z * 2147483647u +
		     seed * 144665u;
	h = (h ^ (h >> 13)) * 1274126177u;
	h ^= h >> 16;
	return (float)(h & 0xffffff) * (2.0f / 16777215.0f) - 1.0f;
}

float mb_noise3(float x, float y, float z, uint32_t seed)
{
	float fx = floorf(x), fy = floorf(y), fz = floorf(z);
	int ix = (int)fx, iy = (int)fy, iz = (int)fz;
	float tx = x - fx, ty = y - fy, tz = z - fz;
	tx = tx * tx * (3 - 2 * tx);
	ty = ty * ty * (3 - 2 * ty);
	tz = tz * tz * (3 - 2 * tz);
	float r = 0;
	for (int k = 0; k < 8; k++) {
		int dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
		float wgt = (dx ? tx : 1 - tx) * (dy ? ty : 1 - ty) * (dz ? tz : 1 - tz);
		r += wgt * lattice(ix + dx, iy + dy, iz + dz, seed);
	}
	return r;
}

void mb_blob_fn(void *ctx, float u, float v, float p[3])
{
	const struct mb_blob *B = ctx;
	float th = 2 * (float)M_PI * u, ph = (float)M_PI * v;
	float dir[3] = { sinf(ph) * cosf(th), -cosf(ph), -sinf(ph) * sinf(th) };
	float f = B->freq;
	float k = 1 + B->disp * mb_noise3(dir[0] * f, dir[1] * f, dir[2] * f, B->seed);
	for (int i = 0; i < 3; i++)
		p[i] = B->c[i] + k * B->r[i] * dir[i];
}

int mb_main(int argc, char **argv, const char *name, int (*build)(struct gltfw *w))
{
	char err[256] = "";
	if (argc != 2) {
		fprintf(stderr, "usage: %s OUT.glb\n", argv[0]);
		return 2;
	}
	struct gltfw *w = gltfw_create();
	if (!w) {
		fprintf(stderr, "gen_%s: out of memory\n", name);
		return 1;
	}
	int rc = build(w);
	if (rc < 0)
		snprintf(err, sizeof(err), "building the scene failed (code %d)", rc);
	else
		rc = gltfw_write_file(w, argv[1], err, sizeof(err));
	gltfw_destroy(w);
	if (rc < 0) {
		fprintf(stderr, "gen_%s: %s\n", name, err);
		return 1;
	}
	return 0;
}
