/* anim.c -- evaluates a struct lm_anim: samplers, node world matrices,
 * morph targets, lights, sun and camera of one frame; see anim.h.
 *
 * Matrices are column-major 4x4 (m[col * 4 + row]), as glTF stores them;
 * a node's local matrix is T * R * S, its world matrix parent * local.
 * Single-threaded; a frame costs O(nodes + animated vertices).
 */
#include "anim.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void lm_anim_slerp(const float a[4], const float b[4], float u, float out[4])
{
	double d = (double)a[0] * b[0] + (double)a[1] * b[1] + (double)a[2] * b[2] +
		   (double)a[3] * b[3];
	double sb = 1.0;
	if (d < 0) { /* the shorter arc: q and -q are one rotation */
		d = -d;
		sb = -1.0;
	}
	double wa, wb;
	if (d > 0.9995) { /* nearly parallel: lerp, then normalise */
		wa = 1.0 - u;
		wb = u;
	} else {
		double th = acos(d), s = sin(th);
		wa = sin((1.0 - u) * th) / s;
		wb = sin(u * th) / s;
	}
	double q[4], n = 0;
	for (int k = 0; k < 4; k++) {
		q[k] = wa * a[k] + sb * wb * b[k];
		n += q[k] * q[k];
	}
	n = n > 0 ? 1.0 / sqrt(n) : 0.0;
	for (int k = 0; k < 4; k++)
		out[k] = (float)(q[k] * n);
}

static void normalize4(float *q)
{
	double n = 0;
	for (int k = 0; k < 4; k++)
		n += (double)q[k] * q[k];
	if (n > 0) {
		n = 1.0 / sqrt(n);
		for (int k = 0; k < 4; k++)
			q[k] = (float)(q[k] * n);
	}
}

/* The key interval holding t: times[k] <= t < times[k + 1] (binary search). */
static size_t key_before(const struct lm_anim_sampler *s, float t)
{
	size_t lo = 0, hi = s->nkeys - 1;
	while (hi - lo > 1) {
		size_t mid = (lo + hi) / 2;
		if (s->times[mid] <= t)
			lo = mid;
		else
			hi = mid;
	}
	return lo;
}

/* Value (not tangent) of key k. */
static const float *key_value(const struct lm_anim_sampler *s, size_t k)
{
	size_t stride = (size_t)s->ncomp * (s->interp == LM_ANIM_CUBIC ? 3 : 1);
	return s->values + k * stride + (s->interp == LM_ANIM_CUBIC ? (size_t)s->ncomp : 0);
}

void lm_anim_sample(const struct lm_anim_sampler *s, int is_rotation, float t, float *out)
{
	int n = s->ncomp;
	if (s->nkeys == 0)
		return;
	if (s->nkeys == 1 || t <= s->times[0] || t >= s->times[s->nkeys - 1]) {
		const float *v = key_value(s, t <= s->times[0] ? 0 : s->nkeys - 1);
		memcpy(out, v, (size_t)n * sizeof(float));
		return;
	}
	size_t k = key_before(s, t);
	float td = s->times[k + 1] - s->times[k], u = (t - s->times[k]) / td;
	const float *a = key_value(s, k), *b = key_value(s, k + 1);
	switch (s->interp) {
	case LM_ANIM_STEP:
		memcpy(out, a, (size_t)n * sizeof(float));
		return;
	case LM_ANIM_LINEAR:
		if (is_rotation && n == 4) {
			lm_anim_slerp(a, b, u, out);
			return;
		}
		for (int c = 0; c < n; c++)
			out[c] = a[c] + u * (b[c] - a[c]);
		return;
	case LM_ANIM_CUBIC: {
		/* p(u) = (2u^3 - 3u^2 + 1) v_k + td (u^3 - 2u^2 + u) b_k
		 *      + (-2u^3 + 3u^2) v_k+1 + td (u^3 - u^2) a_k+1 */
		const float *bk = a + n, *ak1 = b - n; /* out-tangent of k, in-tangent of k+1 */
		float u2 = u * u, u3 = u2 * u;
		float h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2,
		      h11 = u3 - u2;
		for (int c = 0; c < n; c++)
			out[c] = h00 * a[c] + td * h10 * bk[c] + h01 * b[c] + td * h11 * ak1[c];
		if (is_rotation && n == 4)
			normalize4(out);
		return;
	}
	}
}

float lm_anim_frame_time(const struct lm_anim *a, int frame)
{
	return (float)frame / (a->fps > 0 ? a->fps : 24.0f);
}

/* ---- matrices ---- */

static void mat_mul(const float *a, const float *b, float *out)
{
	float r[16];
	for (int c = 0; c < 4; c++)
		for (int row = 0; row < 4; row++) {
			float v = 0;
			for (int k = 0; k < 4; k++)
				v += a[k * 4 + row] * b[c * 4 + k];
			r[c * 4 + row] = v;
		}
	memcpy(out, r, sizeof(r));
}

static void mat_trs(const float t[3], const float q[4], const float s[3], float *m)
{
	float x = q[0], y = q[1], z = q[2], w = q[3];
	float r[9] = {
		1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
		2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
		2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y),
	}; /* column-major 3x3 */
	for (int c = 0; c < 3; c++) {
		for (int row = 0; row < 3; row++)
			m[c * 4 + row] = r[c * 3 + row] * s[c];
		m[c * 4 + 3] = 0;
	}
	m[12] = t[0], m[13] = t[1], m[14] = t[2], m[15] = 1;
}

static void mat_point(const float *m, const float p[3], float out[3])
{
	for (int r = 0; r < 3; r++)
		out[r] = m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r];
}

static void mat_dir(const float *m, const float d[3], float out[3])
{
	for (int r = 0; r < 3; r++)
		out[r] = m[r] * d[0] + m[4 + r] * d[1] + m[8 + r] * d[2];
}

/* The inverse transpose of m's upper 3x3 (column-major 3x3), for normals;
 * the cofactor matrix serves, as normals are renormalised. */
static void mat_normal(const float *m, float n[9])
{
	float a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6],
	      i = m[10];
	/* rows of the 3x3 are (a b c), (d e f), (g h i); cof(M)[r][c] */
	float cof[3][3] = {
		{ e * i - f * h, f * g - d * i, d * h - e * g },
		{ c * h - b * i, a * i - c * g, b * g - a * h },
		{ b * f - c * e, c * d - a * f, a * e - b * d },
	};
	float det = a * cof[0][0] + b * cof[0][1] + c * cof[0][2];
	float sg = det < 0 ? -1.0f : 1.0f; /* a mirroring matrix keeps normals outward */
	for (int col = 0; col < 3; col++)
		for (int row = 0; row < 3; row++)
			n[col * 3 + row] = sg * cof[row][col];
}

/* ---- checks ---- */

static int check_channel(const struct lm_anim *a, size_t ci, char *err, size_t errlen)
{
	const struct lm_anim_channel *c = &a->channels[ci];
	const struct lm_anim_sampler *s = &c->s;
	if (c->node < 0 || (size_t)c->node >= a->nnodes) {
		lm_seterr(err, errlen, "animation channel %zu: node %d out of range (%zu nodes)", ci,
			  c->node, a->nnodes);
		return -EINVAL;
	}
	int want = c->path == LM_ANIM_ROTATION ? 4 : c->path == LM_ANIM_WEIGHTS
							     ? a->nodes[c->node].nweights
							     : 3;
	if (s->ncomp != want || s->nkeys == 0 || !s->times || !s->values ||
	    (unsigned)s->interp > LM_ANIM_CUBIC || (unsigned)c->path > LM_ANIM_WEIGHTS) {
		lm_seterr(err, errlen,
			  "animation channel %zu: %zu keys of %d components (want %d, at least one key)",
			  ci, s->nkeys, s->ncomp, want);
		return -EINVAL;
	}
	for (size_t k = 0; k < s->nkeys; k++)
		if (!isfinite(s->times[k]) || (k && !(s->times[k] > s->times[k - 1]))) {
			lm_seterr(err, errlen,
				  "animation channel %zu: key times must be finite and increasing "
				  "(key %zu)", ci, k);
			return -EINVAL;
		}
	size_t nv = s->nkeys * (size_t)s->ncomp * (s->interp == LM_ANIM_CUBIC ? 3 : 1);
	for (size_t k = 0; k < nv; k++)
		if (!isfinite(s->values[k])) {
			lm_seterr(err, errlen, "animation channel %zu: value %zu is not finite", ci, k);
			return -EINVAL;
		}
	return 0;
}

int lm_anim_check(const struct lm_anim *a, const struct lm_scene *rest, char *err,
		  size_t errlen)
{
	int rc;
	if (a->frames <= 0 || !(a->fps > 0)) {
		lm_seterr(err, errlen, "animation: %d frames at %g fps (both must be positive)",
			  a->frames, (double)a->fps);
		return -EINVAL;
	}
	for (size_t i = 0; i < a->nnodes; i++) {
		/* a parent chain longer than the node count is a cycle */
		int p = a->nodes[i].parent;
		for (size_t hops = 0; p >= 0; hops++, p = a->nodes[p].parent)
			if ((size_t)p >= a->nnodes || hops > a->nnodes) {
				lm_seterr(err, errlen, "animation: node %zu has a bad parent chain", i);
				return -EINVAL;
			}
		const struct lm_anim_node *n = &a->nodes[i];
		if (n->light >= 0 && (size_t)n->light >= rest->nlights) {
			lm_seterr(err, errlen, "animation: node %zu: light %d out of range", i, n->light);
			return -EINVAL;
		}
	}
	for (size_t i = 0; i < a->nchannels; i++)
		if ((rc = check_channel(a, i, err, errlen)) != 0)
			return rc;
	for (size_t i = 0; i < a->nmeshes; i++) {
		const struct lm_anim_mesh *m = &a->meshes[i];
		if (m->node < 0 || (size_t)m->node >= a->nnodes || m->vfirst > rest->nverts ||
		    m->vcount > rest->nverts - m->vfirst || !m->pos || !m->nrm ||
		    (m->ntargets && (m->ntargets != a->nodes[m->node].nweights || !m->dpos)) ||
		    (m->njoints && (m->njoints < 0 || !m->joints || !m->ibm || !m->vjoint ||
				    !m->vweight))) {
			lm_seterr(err, errlen,
				  "animation: mesh %zu (node %d, vertices %zu + %zu of %zu, %d targets) "
				  "is inconsistent", i, m->node, m->vfirst, m->vcount, rest->nverts,
				  m->ntargets);
			return -EINVAL;
		}
		for (int j = 0; j < m->njoints; j++)
			if (m->joints[j] < 0 || (size_t)m->joints[j] >= a->nnodes) {
				lm_seterr(err, errlen, "animation: mesh %zu: joint %d is node %d, out of "
					  "range (%zu nodes)", i, j, m->joints[j], a->nnodes);
				return -EINVAL;
			}
		for (size_t k = 0; m->njoints && k < m->vcount * LM_ANIM_INFLUENCES; k++)
			if (m->vjoint[k] >= (uint32_t)m->njoints || !(m->vweight[k] >= 0) ||
			    !isfinite(m->vweight[k])) {
				lm_seterr(err, errlen, "animation: mesh %zu: vertex %zu's influence %zu "
					  "(joint %u of %d, weight %g) is out of range", i,
					  k / LM_ANIM_INFLUENCES, k % LM_ANIM_INFLUENCES, m->vjoint[k],
					  m->njoints, (double)m->vweight[k]);
				return -EINVAL;
			}
	}
	return 0;
}

/* ---- posing ---- */

struct pose {
	float *world;   /* nnodes * 16 */
	float *weights; /* per node, nweights each: offsets in woff */
	size_t *woff;
	float *trs;     /* nnodes * 10: t, r, s */
	unsigned char *done;
	float *joints;  /* the largest skin's joint matrices */
};

/* Local TRS of every node at time t into world (as locals), weights. */
static void pose_locals(const struct lm_anim *a, float t, struct pose *p)
{
	float *tt = p->trs;
	for (size_t i = 0; i < a->nnodes; i++) {
		const struct lm_anim_node *n = &a->nodes[i];
		if (n->nweights)
			memcpy(p->weights + p->woff[i], n->weights, (size_t)n->nweights * sizeof(float));
	}
	/* start from the rest TRS, overwrite what channels animate */
	for (size_t i = 0; i < a->nnodes; i++) {
		memcpy(tt + 10 * i, a->nodes[i].t, 3 * sizeof(float));
		memcpy(tt + 10 * i + 3, a->nodes[i].r, 4 * sizeof(float));
		memcpy(tt + 10 * i + 7, a->nodes[i].s, 3 * sizeof(float));
	}
	for (size_t c = 0; c < a->nchannels; c++) {
		const struct lm_anim_channel *ch = &a->channels[c];
		float *x = tt + 10 * ch->node;
		switch (ch->path) {
		case LM_ANIM_TRANSLATION: lm_anim_sample(&ch->s, 0, t, x); break;
		case LM_ANIM_ROTATION: lm_anim_sample(&ch->s, 1, t, x + 3); break;
		case LM_ANIM_SCALE: lm_anim_sample(&ch->s, 0, t, x + 7); break;
		case LM_ANIM_WEIGHTS: lm_anim_sample(&ch->s, 0, t, p->weights + p->woff[ch->node]); break;
		}
	}
	for (size_t i = 0; i < a->nnodes; i++) {
		const struct lm_anim_node *n = &a->nodes[i];
		if (n->has_matrix)
			memcpy(p->world + 16 * i, n->matrix, 16 * sizeof(float));
		else
			mat_trs(tt + 10 * i, tt + 10 * i + 3, tt + 10 * i + 7, p->world + 16 * i);
	}
}

/* world[i] = world[parent] * local[i], parents first (memoised by done). */
static void pose_world(const struct lm_anim *a, struct pose *p, size_t i)
{
	if (p->done[i])
		return;
	int par = a->nodes[i].parent;
	if (par >= 0) {
		pose_world(a, p, (size_t)par);
		mat_mul(p->world + 16 * par, p->world + 16 * i, p->world + 16 * i);
	}
	p->done[i] = 1;
}

/* Vertex v of m in mesh space under morph weights w: lp, ln. */
static void morph_vertex(const struct lm_anim_mesh *m, size_t v, const float *w, float lp[3],
			 float ln[3])
{
	memcpy(lp, m->pos + 3 * v, 3 * sizeof(float));
	memcpy(ln, m->nrm + 3 * v, 3 * sizeof(float));
	for (int k = 0; k < m->ntargets; k++) {
		if (w[k] == 0.0f)
			continue;
		const float *dp = m->dpos + ((size_t)k * m->vcount + v) * 3;
		for (int c = 0; c < 3; c++)
			lp[c] += w[k] * dp[c];
		if (m->dnrm) {
			const float *dn = m->dnrm + ((size_t)k * m->vcount + v) * 3;
			for (int c = 0; c < 3; c++)
				ln[c] += w[k] * dn[c];
		}
	}
}

/* Vertex v's tangent under morph weights w and matrix mat into the frame
 * s (which owns its tangents): the mesh-space one plus the targets'
 * weighted TANGENT deltas, turned by mat (a tangent is a surface
 * direction) and normalised, its sign (never morphed) flipped by a
 * mirroring mat; w 0 where the file had none (or the morph cancels it),
 * for lm_scene_generate_tangents to make from the posed uvs.  Returns
 * whether it left one to make. */
static int pose_tangent(const struct lm_anim_mesh *m, size_t v, const float *w, const float *mat,
			struct lm_scene *s)
{
	if (!s->tangents)
		return 0;
	float *ot = s->tangents + 4 * (m->vfirst + v);
	const float *lt = m->tan ? m->tan + 4 * v : NULL;
	float mt[3] = { 0, 0, 0 };
	for (int c = 0; lt && c < 3; c++)
		mt[c] = lt[c];
	for (int k = 0; lt && m->dtan && k < m->ntargets; k++)
		for (int c = 0; c < 3 && w[k] != 0.0f; c++)
			mt[c] += w[k] * m->dtan[((size_t)k * m->vcount + v) * 3 + c];
	mat_dir(mat, mt, ot);
	if (!lt || lt[3] == 0.0f || !(lm_dot(ot, ot) > 0)) {
		ot[0] = ot[1] = ot[2] = ot[3] = 0.0f;
		return 1;
	}
	lm_normalize(ot);
	float det = mat[0] * (mat[5] * mat[10] - mat[9] * mat[6]) -
		    mat[4] * (mat[1] * mat[10] - mat[9] * mat[2]) +
		    mat[8] * (mat[1] * mat[6] - mat[5] * mat[2]);
	ot[3] = det < 0 ? -lt[3] : lt[3];
	return 0;
}

static int pose_mesh(const struct lm_anim_mesh *m, const float *world, const float *w,
		     struct lm_scene *s)
{
	int gen = 0;
	float nm[9];
	mat_normal(world, nm);
	for (size_t v = 0; v < m->vcount; v++) {
		float lp[3], ln[3];
		morph_vertex(m, v, w, lp, ln);
		float *op = s->positions + 3 * (m->vfirst + v), *on = s->normals + 3 * (m->vfirst + v);
		mat_point(world, lp, op);
		for (int r = 0; r < 3; r++)
			on[r] = nm[r] * ln[0] + nm[3 + r] * ln[1] + nm[6 + r] * ln[2];
		lm_normalize(on);
		gen |= pose_tangent(m, v, w, world, s);
	}
	return gen;
}

/* A skinned run: jm (njoints * 16) receives the joint matrices
 * world(joint) * ibm, then every vertex its blend of them.  Returns
 * whether it left tangents to generate (pose_tangent). */
static int pose_skin(const struct lm_anim_mesh *m, const float *worlds, const float *w,
		     float *jm, struct lm_scene *s)
{
	int gen = 0;
	for (int j = 0; j < m->njoints; j++)
		mat_mul(worlds + 16 * (size_t)m->joints[j], m->ibm + 16 * (size_t)j, jm + 16 * (size_t)j);
	const float *node = worlds + 16 * (size_t)m->node;
	for (size_t v = 0; v < m->vcount; v++) {
		float lp[3], ln[3], sk[16] = { 0 }, nm[9], wsum = 0;
		morph_vertex(m, v, w, lp, ln);
		const uint32_t *vj = m->vjoint + v * LM_ANIM_INFLUENCES;
		const float *vw = m->vweight + v * LM_ANIM_INFLUENCES;
		for (int k = 0; k < LM_ANIM_INFLUENCES; k++) {
			if (vw[k] == 0.0f)
				continue;
			const float *a = jm + 16 * (size_t)vj[k];
			for (int e = 0; e < 16; e++)
				sk[e] += vw[k] * a[e];
			wsum += vw[k];
		}
		const float *mat = wsum > 0 ? sk : node;
		float *op = s->positions + 3 * (m->vfirst + v), *on = s->normals + 3 * (m->vfirst + v);
		mat_point(mat, lp, op);
		mat_normal(mat, nm);
		for (int r = 0; r < 3; r++)
			on[r] = nm[r] * ln[0] + nm[3 + r] * ln[1] + nm[6 + r] * ln[2];
		lm_normalize(on);
		gen |= pose_tangent(m, v, w, mat, s);
	}
	return gen;
}

static void pose_light(const float *world, struct lm_light *l)
{
	static const float o[3] = { 0, 0, 0 }, fwd[3] = { 0, 0, -1 };
	mat_point(world, o, l->position);
	mat_dir(world, fwd, l->direction);
	lm_normalize(l->direction);
}

static void pose_camera(const float *world, struct lm_camera *c)
{
	static const float o[3] = { 0, 0, 0 }, fwd[3] = { 0, 0, -1 }, up[3] = { 0, 1, 0 };
	float f[3], u[3], r[3];
	mat_point(world, o, c->eye);
	mat_dir(world, fwd, f);
	mat_dir(world, up, u);
	lm_normalize(f);
	lm_cross(f, u, r); /* Gram-Schmidt through the right vector */
	lm_normalize(r);
	lm_cross(r, f, u);
	memcpy(c->forward, f, sizeof(f));
	memcpy(c->up, u, sizeof(u));
}

/* The sun_path direction at time t (normalised lerp between frames). */
static void sun_at(const struct lm_anim *a, float t, float out[3])
{
	float x = t * a->fps;
	if (!(x > 0))
		x = 0;
	int f = (int)floorf(x);
	if (f >= a->frames - 1) {
		f = a->frames - 1;
		x = (float)f;
	}
	float u = x - f;
	const float *p = a->sun_path + 3 * f, *q = a->sun_path + 3 * (f + (u > 0 ? 1 : 0));
	for (int k = 0; k < 3; k++)
		out[k] = p[k] + u * (q[k] - p[k]);
	lm_normalize(out);
}

/* Which light sun_path moves: -2 the extras sun, a light index, or -1. */
static int sun_target(const struct lm_anim *a, const struct lm_scene *rest)
{
	if (!a->sun_path)
		return -1;
	if (rest->sky.has_sun)
		return -2;
	for (size_t i = 0; i < rest->nlights; i++) {
		if (rest->lights[i].type != LM_LIGHT_DIRECTIONAL)
			continue;
		for (size_t n = 0; n < a->nnodes; n++)
			if (a->nodes[n].light == (int)i)
				for (size_t c = 0; c < a->nchannels; c++)
					if (a->channels[c].node == (int)n)
						return -1; /* its node's channels rule */
		return (int)i;
	}
	return -1;
}

static int frame_alloc(const struct lm_scene *rest, struct lm_anim_frame *out)
{
	struct lm_scene *s = &out->scene;
	if (s->positions && s->nverts == rest->nverts && s->nlights == rest->nlights &&
	    s->indices == rest->indices && !s->tangents == !rest->tangents)
		return 0; /* a frame of this scene already: reuse its arrays */
	lm_anim_frame_release(out);
	*s = *rest;
	s->positions = malloc(rest->nverts * 3 * sizeof(float));
	s->normals = malloc(rest->nverts * 3 * sizeof(float));
	s->tangents = rest->tangents ? malloc(rest->nverts * 4 * sizeof(float)) : NULL;
	s->lights = rest->nlights ? malloc(rest->nlights * sizeof(*rest->lights)) : NULL;
	s->cameras = rest->ncameras ? malloc(rest->ncameras * sizeof(*rest->cameras)) : NULL;
	if (!s->positions || !s->normals || (rest->tangents && !s->tangents) ||
	    (rest->nlights && !s->lights) ||
	    (rest->ncameras && !s->cameras)) {
		lm_anim_frame_release(out);
		return -ENOMEM;
	}
	return 0;
}

static void frame_bounds(struct lm_scene *s)
{
	for (int k = 0; k < 3; k++) {
		s->bounds_min[k] = INFINITY;
		s->bounds_max[k] = -INFINITY;
	}
	for (size_t v = 0; v < s->nverts; v++)
		for (int k = 0; k < 3; k++) {
			float x = s->positions[3 * v + k];
			s->bounds_min[k] = fminf(s->bounds_min[k], x);
			s->bounds_max[k] = fmaxf(s->bounds_max[k], x);
		}
}

/* p's arrays for a's nodes, weights and largest skin.  Returns 0 or
 * -ENOMEM (what was allocated stays in p for the caller to free). */
static int pose_alloc(const struct lm_anim *a, struct pose *p)
{
	size_t nw = 0;
	p->woff = malloc((a->nnodes + 1) * sizeof(size_t));
	for (size_t i = 0; p->woff && i < a->nnodes; i++) {
		p->woff[i] = nw;
		nw += (size_t)a->nodes[i].nweights;
	}
	p->world = malloc((a->nnodes + 1) * 16 * sizeof(float));
	p->weights = malloc((nw + 1) * sizeof(float));
	p->trs = malloc((a->nnodes + 1) * 10 * sizeof(float));
	p->done = calloc(a->nnodes + 1, 1);
	size_t maxj = 0;
	for (size_t i = 0; i < a->nmeshes; i++)
		if ((size_t)a->meshes[i].njoints > maxj)
			maxj = (size_t)a->meshes[i].njoints;
	p->joints = malloc((maxj + 1) * 16 * sizeof(float));
	if (!p->woff || !p->world || !p->weights || !p->trs || !p->done || !p->joints)
		return -ENOMEM;
	return 0;
}

/* The frame starts as the rest scene: vertices, lights, cameras, sky. */
static void frame_from_rest(const struct lm_scene *rest, struct lm_scene *s)
{
	memcpy(s->positions, rest->positions, rest->nverts * 3 * sizeof(float));
	memcpy(s->normals, rest->normals, rest->nverts * 3 * sizeof(float));
	if (rest->tangents)
		memcpy(s->tangents, rest->tangents, rest->nverts * 4 * sizeof(float));
	if (rest->nlights)
		memcpy(s->lights, rest->lights, rest->nlights * sizeof(*rest->lights));
	s->camera = rest->camera;
	if (rest->ncameras)
		memcpy(s->cameras, rest->cameras, rest->ncameras * sizeof(*rest->cameras));
	s->sky = rest->sky;
}

/* Every mesh, light and camera of the frame under the posed nodes p. */
static void frame_nodes(const struct lm_anim *a, const struct lm_scene *rest, struct pose *p,
			struct lm_scene *s)
{
	int gen = 0;
	for (size_t i = 0; i < a->nmeshes; i++) {
		const struct lm_anim_mesh *m = &a->meshes[i];
		if (m->njoints)
			gen |= pose_skin(m, p->world, p->weights + p->woff[m->node], p->joints, s);
		else
			gen |= pose_mesh(m, p->world + 16 * m->node, p->weights + p->woff[m->node], s);
	}
	if (gen)
		lm_scene_generate_tangents(s);
	for (size_t i = 0; i < a->nnodes; i++) {
		if (a->nodes[i].light >= 0)
			pose_light(p->world + 16 * i, &s->lights[a->nodes[i].light]);
		int k = a->nodes[i].camera - 1;
		if (k < 0)
			continue;
		if (!rest->ncameras || k == rest->camera_index)
			pose_camera(p->world + 16 * i, &s->camera);
		if ((size_t)k < rest->ncameras)
			pose_camera(p->world + 16 * i, &s->cameras[k]);
	}
}

int lm_anim_pose(const struct lm_anim *a, const struct lm_scene *rest, float t,
		 struct lm_anim_frame *out, char *err, size_t errlen)
{
	struct pose p = { 0 };
	int rc = lm_anim_check(a, rest, err, errlen);
	if (rc)
		goto fail;
	if ((rc = frame_alloc(rest, out)) != 0 || (rc = pose_alloc(a, &p)) != 0)
		goto oom;
	struct lm_scene *s = &out->scene;
	frame_from_rest(rest, s);
	pose_locals(a, t, &p);
	for (size_t i = 0; i < a->nnodes; i++)
		pose_world(a, &p, i);
	frame_nodes(a, rest, &p, s);
	int st = sun_target(a, rest);
	if (st != -1) {
		float d[3];
		sun_at(a, t, d);
		if (st == -2) {
			memcpy(s->sky.sun_direction, d, sizeof(d));
		} else {
			for (int k = 0; k < 3; k++)
				s->lights[st].direction[k] = -d[k]; /* lights store the travel direction */
		}
	}
	frame_bounds(s);
	out->time = t;
	rc = 0;
	goto out;
oom:
	lm_seterr(err, errlen, "out of memory posing a frame of %zu vertices", rest->nverts);
	rc = -ENOMEM;
fail:
	lm_anim_frame_release(out);
out:
	free(p.world);
	free(p.weights);
	free(p.woff);
	free(p.trs);
	free(p.done);
	free(p.joints);
	return rc;
}

void lm_anim_frame_release(struct lm_anim_frame *f)
{
	if (!f)
		return;
	free(f->scene.positions);
	free(f->scene.normals);
	free(f->scene.tangents);
	free(f->scene.lights);
	free(f->scene.cameras);
	memset(f, 0, sizeof(*f));
}

void lm_anim_free(struct lm_anim *a)
{
	if (!a)
		return;
	for (size_t i = 0; i < a->nnodes; i++)
		free(a->nodes[i].weights);
	for (size_t i = 0; i < a->nchannels; i++) {
		free(a->channels[i].s.times);
		free(a->channels[i].s.values);
	}
	for (size_t i = 0; i < a->nmeshes; i++) {
		free(a->meshes[i].pos);
		free(a->meshes[i].nrm);
		free(a->meshes[i].tan);
		free(a->meshes[i].dpos);
		free(a->meshes[i].dnrm);
		free(a->meshes[i].dtan);
		free(a->meshes[i].joints);
		free(a->meshes[i].ibm);
		free(a->meshes[i].vjoint);
		free(a->meshes[i].vweight);
	}
	free(a->nodes);
	free(a->channels);
	free(a->meshes);
	free(a->sun_path);
	free(a);
}
