/* lighttree.c -- the lightcuts light tree and its node bounds; see
 * lighttree.h. */
#include "lighttree.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LT_PI 3.14159265358979323846f
/* Slack on every bound, for float rounding in the bound and in lm_shade:
 * a bound must never fall below the exact sum. */
#define LT_SLACK 1e-4f
/* Slack on a merged cone's half-angle (radians), for the same reason. */
#define LT_CONE_SLACK 1e-4f

/* An upper bound on the GGX specular term D V (shade.h) times n.l over
 * every n.l <= cmax, divided by cmax, for a fixed n.v = nv: D <= D(nh),
 * and V n.l <= 0.5 n.l / (n.l max(n.v, alpha) + n.v alpha), increasing in
 * n.l (each square root is at least alpha and at least its cosine).  The
 * Fresnel factor is bounded by 1 (grazing half vectors). */
static float ggx_bound(float alpha, float nh, float nv, float cmax)
{
	float a2 = alpha * alpha;
	float t = nh * nh * (a2 - 1.0f) + 1.0f;
	float d = a2 / (LT_PI * t * t);
	nv = nv < LM_BRDF_MIN_COS ? LM_BRDF_MIN_COS : nv;
	float m = nv > alpha ? nv : alpha;
	return d * 0.5f / (cmax * m + nv * alpha);
}

/* A VPL's intensity bound: power * max over w of f(wi, w) (n.w), so that
 * times a node's cos bound cy it bounds I(w).  The lobe's part is taken at
 * n.w -> 0 (ggx_bound with cmax -> 0: the largest per unit cosine). */
static void vpl_imax(const struct lm_vpl *v, float out[3])
{
	int type = (int)v->type;
	float lobe = 0.0f;
	if (type == LM_VPL_ORIENTED && (v->ks[0] > 0.0f || v->ks[1] > 0.0f || v->ks[2] > 0.0f))
		lobe = ggx_bound(v->alpha, 1.0f, lm_dot(v->nrm, v->wi), 0.0f);
	for (int c = 0; c < 3; c++) {
		out[c] = v->power[c];
		if (type == LM_VPL_ORIENTED)
			out[c] *= v->kd[c] / LT_PI + lobe;
		if (!(out[c] > 0.0f))
			out[c] = 0.0f;
	}
}

float lm_lighttree_intensity(const struct lm_vpl *v)
{
	float m[3];
	vpl_imax(v, m);
	return (m[0] + m[1] + m[2]) / 3.0f;
}

static void make_frame(const float a[3], float f[3][3]);

struct build {
	const struct lm_vpl *vpls;
	struct lm_lt_node *nodes;
	size_t nnodes;
	float nweight; /* the normals' weight in the oriented split */
	lm_rng rng;
};

/* Split coordinate k of VPL v in a tree of type type: oriented 0..5
 * (position, then weighted normal), omni 0..2, directional the direction. */
static float key(const struct build *b, int type, const struct lm_vpl *v, int k)
{
	if (type == LM_VPL_DIRECTIONAL)
		return v->nrm[k];
	return k < 3 ? v->pos[k] : v->nrm[k - 3] * b->nweight;
}

/* Reorders idx[0..n) so that idx[m] has the m-th smallest key, smaller
 * keys before it and larger after (quickselect). */
static void select_nth(const struct build *b, int type, int axis, uint32_t *idx, size_t n,
		       size_t m)
{
	size_t lo = 0, hi = n - 1;
	while (lo < hi) {
		float p = key(b, type, &b->vpls[idx[lo + (hi - lo) / 2]], axis);
		size_t i = lo, j = hi;
		while (i <= j) {
			while (key(b, type, &b->vpls[idx[i]], axis) < p)
				i++;
			while (key(b, type, &b->vpls[idx[j]], axis) > p)
				j--;
			if (i <= j) {
				uint32_t t = idx[i];
				idx[i] = idx[j];
				idx[j] = t;
				i++;
				if (j == 0)
					break;
				j--;
			}
		}
		if (m <= j)
			hi = j;
		else if (m >= i)
			lo = i;
		else
			return;
	}
}

static float angle_between(const float a[3], const float b[3])
{
	float d = lm_dot(a, b);
	d = d > 1.0f ? 1.0f : d < -1.0f ? -1.0f : d;
	return acosf(d);
}

/* Node n from its children l and r. */
static void merge(struct build *b, int type, struct lm_lt_node *n, const struct lm_lt_node *l,
		  const struct lm_lt_node *r)
{
	for (int k = 0; k < 3; k++) {
		n->lo[k] = l->lo[k] < r->lo[k] ? l->lo[k] : r->lo[k];
		n->hi[k] = l->hi[k] > r->hi[k] ? l->hi[k] : r->hi[k];
		n->imax[k] = l->imax[k] + r->imax[k];
	}
	n->intensity = l->intensity + r->intensity;
	n->count = l->count + r->count;
	double u = lm_rng_double(&b->rng) * n->intensity;
	n->rep = (n->intensity > 0 ? u < l->intensity : 1) ? l->rep : r->rep;
	n->cos_half = -1.0f;
	n->axis[0] = n->axis[1] = 0.0f;
	n->axis[2] = 1.0f;
	if (type != LM_VPL_ORIENTED)
		return;
	float a[3] = { l->axis[0] + r->axis[0], l->axis[1] + r->axis[1], l->axis[2] + r->axis[2] };
	float len = sqrtf(lm_dot(a, a));
	if (l->cos_half <= -1.0f || r->cos_half <= -1.0f || len < 1e-6f)
		return;
	for (int k = 0; k < 3; k++)
		n->axis[k] = a[k] / len;
	float hl = angle_between(n->axis, l->axis) + acosf(l->cos_half);
	float hr = angle_between(n->axis, r->axis) + acosf(r->cos_half);
	float h = (hl > hr ? hl : hr) + LT_CONE_SLACK;
	n->cos_half = h >= LT_PI ? -1.0f : cosf(h);
	make_frame(n->axis, n->frame);
}

/* Builds the subtree over idx[0..n) (n > 0) and returns its node. */
static uint32_t build_rec(struct build *b, int type, uint32_t *idx, size_t n)
{
	uint32_t id = (uint32_t)b->nnodes++;
	struct lm_lt_node *node = &b->nodes[id];
	if (n == 1) {
		const struct lm_vpl *v = &b->vpls[idx[0]];
		const float *p = type == LM_VPL_DIRECTIONAL ? v->nrm : v->pos;
		memcpy(node->lo, p, sizeof(node->lo));
		memcpy(node->hi, p, sizeof(node->hi));
		memcpy(node->axis, v->nrm, sizeof(node->axis));
		node->cos_half = type == LM_VPL_ORIENTED ? 1.0f : -1.0f;
		make_frame(node->axis, node->frame);
		vpl_imax(v, node->imax);
		node->intensity = (node->imax[0] + node->imax[1] + node->imax[2]) / 3.0f;
		node->rep = idx[0];
		node->left = node->right = LM_LT_LEAF;
		node->count = 1;
		return id;
	}
	int naxes = type == LM_VPL_ORIENTED ? 6 : 3, axis = 0;
	float best = -1.0f;
	for (int k = 0; k < naxes; k++) {
		float lo = INFINITY, hi = -INFINITY;
		for (size_t i = 0; i < n; i++) {
			float x = key(b, type, &b->vpls[idx[i]], k);
			lo = x < lo ? x : lo;
			hi = x > hi ? x : hi;
		}
		if (hi - lo > best) {
			best = hi - lo;
			axis = k;
		}
	}
	size_t m = n / 2;
	select_nth(b, type, axis, idx, n, m);
	uint32_t l = build_rec(b, type, idx, m);
	uint32_t r = build_rec(b, type, idx + m, n - m);
	node = &b->nodes[id];
	node->left = l;
	node->right = r;
	merge(b, type, node, &b->nodes[l], &b->nodes[r]);
	return id;
}

struct lm_lighttree *lm_lighttree_build(const struct lm_vpl_set *v, float diag, uint64_t seed,
					char *err, size_t errlen)
{
	struct lm_lighttree *t = calloc(1, sizeof(*t));
	uint32_t *idx = malloc((v->count ? v->count : 1) * sizeof(*idx));
	size_t n = v->count;
	if (!t || !idx || !(t->nodes = malloc((2 * n + 1) * sizeof(*t->nodes)))) {
		lm_seterr(err, errlen, "light tree: out of memory for %zu lights", n);
		free(idx);
		lm_lighttree_free(t);
		return NULL;
	}
	struct build b = { .vpls = v->vpls, .nodes = t->nodes,
			   .nweight = (diag > 0 ? diag : 1.0f) * 0.25f };
	lm_rng_seed(&b.rng, seed, 0x11c075u);
	t->vpls = v->vpls;
	for (int type = 0; type < 3; type++) {
		size_t m = 0;
		for (size_t i = 0; i < n; i++)
			if ((int)v->vpls[i].type == type)
				idx[m++] = (uint32_t)i;
		t->root[type] = m ? build_rec(&b, type, idx, m) : LM_LT_LEAF;
	}
	t->nnodes = b.nnodes;
	t->diag = diag;
	free(idx);
	return t;
}

/* The representatives of the subtree at n, children first (the order in
 * which build_rec merges): node n's from its children's, as merge draws. */
static void draw_rec(const struct lm_lighttree *t, uint32_t n, lm_rng *rng, uint32_t *rep)
{
	const struct lm_lt_node *node = &t->nodes[n];
	if (node->left == LM_LT_LEAF) {
		rep[n] = node->rep;
		return;
	}
	draw_rec(t, node->left, rng, rep);
	draw_rec(t, node->right, rng, rep);
	const struct lm_lt_node *l = &t->nodes[node->left];
	double u = lm_rng_double(rng) * node->intensity;
	rep[n] = (node->intensity > 0 ? u < l->intensity : 1) ? rep[node->left] : rep[node->right];
}

void lm_lighttree_draw_reps(const struct lm_lighttree *t, uint64_t seed, uint32_t *rep)
{
	lm_rng rng;
	lm_rng_seed(&rng, seed, 0x11c075u);
	for (int type = 0; type < 3; type++)
		if (t->root[type] != LM_LT_LEAF)
			draw_rec(t, t->root[type], &rng, rep);
}

const struct lm_lighttree *lm_lighttree_cached(const struct lm_vpl_set *v, float diag,
					       char *err, size_t errlen)
{
	/* The set is the caller's and const to it; its tree is a cache that
	 * only ever goes from NULL to a finished tree, atomically. */
	struct lm_lighttree **slot = (struct lm_lighttree **)&v->tree;
	struct lm_lighttree *t = __atomic_load_n(slot, __ATOMIC_ACQUIRE), *none = NULL;
	if (t)
		return t;
	if (!(t = lm_lighttree_build(v, diag, 0, err, errlen)))
		return NULL;
	if (__atomic_compare_exchange_n(slot, &none, t, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE))
		return t;
	lm_lighttree_free(t); /* another thread's build won: none holds it */
	return none;
}

void lm_lighttree_free(struct lm_lighttree *t)
{
	if (!t)
		return;
	free(t->nodes);
	free(t);
}

/* An orthonormal frame whose third axis is a (unit): f[0], f[1], f[2] = a. */
static void make_frame(const float a[3], float f[3][3])
{
	float h[3] = { 1.0f, 0.0f, 0.0f };
	if (fabsf(a[0]) > 0.9f)
		h[0] = 0.0f, h[1] = 1.0f;
	lm_cross(a, h, f[0]);
	lm_normalize(f[0]);
	lm_cross(a, f[0], f[1]);
	memcpy(f[2], a, sizeof(f[2]));
}

/* An upper bound of a.v / |v| over v in the box [lo, hi], a = f[2]: the
 * box turned into the frame f, then the largest z against the smallest
 * distance from the z axis (the paper's cosine bound). */
static float cos_bound_box(const float f[3][3], const float lo[3], const float hi[3])
{
	/* the turned box's extent: centre and half-size through |R| */
	float cen[3], half[3], c[3], h[3];
	for (int k = 0; k < 3; k++) {
		cen[k] = 0.5f * (lo[k] + hi[k]);
		half[k] = 0.5f * (hi[k] - lo[k]);
	}
	for (int r = 0; r < 3; r++) {
		c[r] = lm_dot(cen, f[r]);
		h[r] = fabsf(f[r][0]) * half[0] + fabsf(f[r][1]) * half[1] + fabsf(f[r][2]) * half[2];
	}
	/* widened by a rounding's worth of the box's size */
	float eps = 1e-6f * (fabsf(c[0]) + fabsf(c[1]) + fabsf(c[2]) + h[0] + h[1] + h[2]);
	float xlo = c[0] - h[0] - eps, xhi = c[0] + h[0] + eps;
	float ylo = c[1] - h[1] - eps, yhi = c[1] + h[1] + eps;
	float zhi = c[2] + h[2] + eps;
	float xmin = xlo > 0 ? xlo : xhi < 0 ? -xhi : 0.0f;
	float ymin = ylo > 0 ? ylo : yhi < 0 ? -yhi : 0.0f;
	float rmin2 = xmin * xmin + ymin * ymin;
	if (zhi > 0.0f)
		return rmin2 > 0.0f ? zhi / sqrtf(zhi * zhi + rmin2) + LT_SLACK : 1.0f;
	float xm = fmaxf(fabsf(xlo), fabsf(xhi)), ym = fmaxf(fabsf(ylo), fabsf(yhi));
	float rmax2 = xm * xm + ym * ym;
	if (rmax2 <= 0.0f)
		return 1.0f; /* a degenerate box: say nothing */
	return zhi / sqrtf(zhi * zhi + rmax2) + LT_SLACK;
}

/* The gather point's BRDF bound over incoming directions whose n.wi is
 * at most cx and wi.wo at least wiwo (per channel), into f: f times cx
 * bounds f(wi) n.wi (the caller multiplies by cx).  The diffuse part is at
 * most kd / pi; the lobe is GGX's D at the largest n.h, V by ggx_bound,
 * Fresnel by 1. */
static void brdf_bound(const struct lm_gather *g, float cx, float wiwo, float f[3])
{
	float lobe = 0.0f;
	int glossy = g->ks[0] > 0.0f || g->ks[1] > 0.0f || g->ks[2] > 0.0f;
	if (glossy) {
		/* n.h = (n.wi + n.wo) / |wi + wo|, |wi + wo|^2 = 2 + 2 wi.wo */
		float nv = lm_dot(g->nrm, g->wo);
		float num = cx + nv;
		float den2 = 2.0f + 2.0f * wiwo;
		float nh = num <= 0.0f ? 0.0f : den2 <= 1e-8f ? 1.0f : num / sqrtf(den2);
		nh = nh > 1.0f ? 1.0f : nh;
		/* D grows with n.h up to 1; with n.h <= 0 the lobe is 0 */
		if (nh > 0.0f)
			lobe = ggx_bound(g->alpha, nh, nv, cx);
	}
	for (int c = 0; c < 3; c++)
		f[c] = g->kd[c] / LT_PI + (glossy ? lobe : 0.0f);
}

void lm_lighttree_query_init(struct lm_lt_query *q, const struct lm_gather *g, float dmin)
{
	float wo_neg[3] = { -g->wo[0], -g->wo[1], -g->wo[2] };
	q->g = g;
	q->dmin = dmin;
	q->glossy = g->ks[0] > 0.0f || g->ks[1] > 0.0f || g->ks[2] > 0.0f;
	make_frame(g->nrm, q->nframe);
	make_frame(wo_neg, q->woframe);
}

void lm_lighttree_bound_q(const struct lm_lighttree *t, uint32_t n, int type,
			  const struct lm_lt_query *q, float out[3])
{
	const struct lm_lt_node *node = &t->nodes[n];
	const struct lm_gather *g = q->g;
	float f[3], cx, geo;
	out[0] = out[1] = out[2] = 0.0f;
	if (type == LM_VPL_DIRECTIONAL) {
		float cmax = 0.0f, wmin = 0.0f;
		for (int k = 0; k < 3; k++) {
			float a = g->nrm[k] * node->lo[k], b = g->nrm[k] * node->hi[k];
			cmax += a > b ? a : b;
			a = g->wo[k] * node->lo[k], b = g->wo[k] * node->hi[k];
			wmin += a < b ? a : b;
		}
		cx = cmax + LT_SLACK;
		if (cx <= 0.0f)
			return;
		cx = cx > 1.0f ? 1.0f : cx;
		brdf_bound(g, cx, wmin - LT_SLACK, f);
		geo = cx;
	} else {
		float vlo[3], vhi[3], d2 = 0.0f;
		for (int k = 0; k < 3; k++) {
			vlo[k] = node->lo[k] - g->pos[k];
			vhi[k] = node->hi[k] - g->pos[k];
			float e = vlo[k] > 0 ? vlo[k] : vhi[k] < 0 ? -vhi[k] : 0.0f;
			d2 += e * e;
		}
		cx = cos_bound_box(q->nframe, vlo, vhi);
		if (cx <= 0.0f)
			return;
		cx = cx > 1.0f ? 1.0f : cx;
		float cy = 1.0f;
		if (type == LM_VPL_ORIENTED && node->cos_half > -1.0f) {
			/* cos(phi - theta) for the smallest angle phi between the
			 * axis and the directions from the box to the point
			 * (cos phi <= c), theta the cone's half-angle; 1 once
			 * phi <= theta, 0 past 90 degrees */
			float nlo[3] = { -vhi[0], -vhi[1], -vhi[2] };
			float nhi[3] = { -vlo[0], -vlo[1], -vlo[2] };
			float c = cos_bound_box(node->frame, nlo, nhi);
			c = c > 1.0f ? 1.0f : c < -1.0f ? -1.0f : c;
			float ct = node->cos_half, st = sqrtf(fmaxf(0.0f, 1.0f - ct * ct));
			float sp = sqrtf(fmaxf(0.0f, 1.0f - c * c));
			if (c < ct) {
				cy = c * ct + sp * st;
				if (cy <= 0.0f)
					return;
				cy += LT_SLACK;
			}
		}
		float wiwo = -1.0f; /* only the lobe needs it */
		if (q->glossy)
			wiwo = -cos_bound_box(q->woframe, vlo, vhi);
		brdf_bound(g, cx, wiwo, f);
		float d2c = q->dmin * q->dmin;
		geo = cx * cy / (d2 > d2c ? d2 : d2c);
	}
	for (int c = 0; c < 3; c++)
		out[c] = node->imax[c] * f[c] * geo * (1.0f + LT_SLACK);
}

void lm_lighttree_bound(const struct lm_lighttree *t, uint32_t n, int type,
			const struct lm_gather *g, float dmin, float out[3])
{
	struct lm_lt_query q;
	lm_lighttree_query_init(&q, g, dmin);
	lm_lighttree_bound_q(t, n, type, &q, out);
}
