/* kdtree.c -- a static kd-tree for k nearest neighbours (kdtree.h).
 *
 * DESIGN: an implicit balanced tree over a permutation of the points: the
 * range [lo, hi) has its node at mid = (lo + hi) / 2, split along the axis
 * of largest extent (axis[mid]), with [lo, mid) on the low side and
 * (mid, hi) on the high side; the build is quickselect by the coordinate,
 * recursively, down to buckets of at most LEAF points, which queries scan.
 * A query descends the near side first and visits a far side only while
 * its cell is closer than the k-th best so far (a max-heap of the k
 * candidates, sorted when the query ends).  A bounded query
 * (lm_kdtree_knn_within) prunes by its bound from the start and collects
 * every point within it into a buffer, then quickselects the k nearest:
 * with a tight bound it visits the bound's ball and little else, where an
 * unbounded one starts with an empty heap and sifts every point on its way
 * down into it.
 */
#include "kdtree.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LEAF 16      /* points per bucket: ranges this small are scanned, not split
			* (the probe's 256-neighbour queries: 1.45 s -> 1.16 s at 1 -> 16) */
#define COLLECT 4096 /* candidates a bounded query gathers before it falls back to the heap */

struct lm_kdtree {
	size_t n;
	float *p;         /* n x 3, in tree order */
	uint32_t *id;     /* n: original index of each tree slot */
	unsigned char *axis;
	float lo[3], hi[3]; /* the points' bounding box */
};

static void swap_slot(struct lm_kdtree *t, size_t a, size_t b)
{
	float q[3];
	memcpy(q, t->p + 3 * a, sizeof(q));
	memcpy(t->p + 3 * a, t->p + 3 * b, sizeof(q));
	memcpy(t->p + 3 * b, q, sizeof(q));
	uint32_t i = t->id[a];
	t->id[a] = t->id[b];
	t->id[b] = i;
}

/* (coordinate, index) order, a total order. */
static int slot_less(const struct lm_kdtree *t, size_t a, size_t b, int ax)
{
	float x = t->p[3 * a + ax], y = t->p[3 * b + ax];
	return x < y || (x == y && t->id[a] < t->id[b]);
}

/* Puts the element of rank k - lo of [lo, hi) at k: quickselect. */
static void select_slot(struct lm_kdtree *t, size_t lo, size_t hi, size_t k, int ax)
{
	while (hi - lo > 1) {
		swap_slot(t, lo + (hi - lo) / 2, hi - 1);
		size_t store = lo;
		for (size_t i = lo; i + 1 < hi; i++)
			if (slot_less(t, i, hi - 1, ax))
				swap_slot(t, i, store++);
		swap_slot(t, store, hi - 1);
		if (store == k)
			return;
		if (k < store)
			hi = store;
		else
			lo = store + 1;
	}
}

static void build(struct lm_kdtree *t, size_t lo, size_t hi)
{
	while (hi - lo > LEAF) {
		float mn[3] = { FLT_MAX, FLT_MAX, FLT_MAX }, mx[3] = { -FLT_MAX, -FLT_MAX, -FLT_MAX };
		for (size_t i = lo; i < hi; i++)
			for (int a = 0; a < 3; a++) {
				float v = t->p[3 * i + a];
				mn[a] = v < mn[a] ? v : mn[a];
				mx[a] = v > mx[a] ? v : mx[a];
			}
		int ax = 0;
		for (int a = 1; a < 3; a++)
			if (mx[a] - mn[a] > mx[ax] - mn[ax])
				ax = a;
		size_t mid = lo + (hi - lo) / 2;
		select_slot(t, lo, hi, mid, ax);
		t->axis[mid] = (unsigned char)ax;
		build(t, lo, mid);
		lo = mid + 1; /* the high side, iteratively */
	}
}

struct lm_kdtree *lm_kdtree_create(const float *pos, size_t n, size_t stride)
{
	if (n >= UINT32_MAX || stride < 3)
		return NULL;
	struct lm_kdtree *t = calloc(1, sizeof(*t));
	if (!t)
		return NULL;
	t->n = n;
	t->p = malloc((n ? n : 1) * 3 * sizeof(*t->p));
	t->id = malloc((n ? n : 1) * sizeof(*t->id));
	t->axis = calloc(n ? n : 1, 1);
	if (!t->p || !t->id || !t->axis) {
		lm_kdtree_destroy(t);
		return NULL;
	}
	for (size_t i = 0; i < n; i++) {
		memcpy(t->p + 3 * i, pos + stride * i, 3 * sizeof(float));
		t->id[i] = (uint32_t)i;
	}
	for (int a = 0; a < 3; a++) {
		t->lo[a] = n ? FLT_MAX : 0.0f;
		t->hi[a] = n ? -FLT_MAX : 0.0f;
	}
	for (size_t i = 0; i < n; i++)
		for (int a = 0; a < 3; a++) {
			float v = t->p[3 * i + a];
			t->lo[a] = v < t->lo[a] ? v : t->lo[a];
			t->hi[a] = v > t->hi[a] ? v : t->hi[a];
		}
	build(t, 0, n);
	return t;
}

void lm_kdtree_destroy(struct lm_kdtree *t)
{
	if (!t)
		return;
	free(t->p);
	free(t->id);
	free(t->axis);
	free(t);
}

struct query {
	const struct lm_kdtree *t;
	float q[3];
	size_t k, m;      /* wanted, found so far */
	float bound;      /* only points with d^2 <= bound count (INFINITY: all) */
	uint32_t *idx;
	float *d2;
	size_t cap;       /* > 0: collect every point within the bound into idx/d2
			   * (room for cap), no heap; overflow when more */
	int overflow;
};

/* (d, id) before (e, jd): the order of the results. */
static int cand_less(float d, uint32_t id, float e, uint32_t jd)
{
	return d < e || (d == e && id < jd);
}

/* Puts (d, id) into the max-heap d2/idx of m entries at the hole i, moving
 * larger children up until it fits. */
static void sift_down(float *d2, uint32_t *idx, size_t m, size_t i, float d, uint32_t id)
{
	for (;;) {
		size_t c = 2 * i + 1;
		if (c >= m)
			break;
		if (c + 1 < m && cand_less(d2[c], idx[c], d2[c + 1], idx[c + 1]))
			c++;
		if (!cand_less(d, id, d2[c], idx[c]))
			break;
		d2[i] = d2[c];
		idx[i] = idx[c];
		i = c;
	}
	d2[i] = d;
	idx[i] = id;
}

/* The candidates are a max-heap on (d2, id) while the query runs (the k-th
 * best at d2[0]); offer is O(log k), which matters for the light probe's
 * hundreds of neighbours. */
static void offer(struct query *qu, size_t s)
{
	const float *p = qu->t->p + 3 * s;
	float dx = p[0] - qu->q[0], dy = p[1] - qu->q[1], dz = p[2] - qu->q[2];
	float d = dx * dx + dy * dy + dz * dz;
	if (d > qu->bound)
		return;
	uint32_t id = qu->t->id[s];
	if (qu->cap) {
		if (qu->m == qu->cap) {
			qu->overflow = 1;
			return;
		}
		qu->d2[qu->m] = d;
		qu->idx[qu->m++] = id;
		return;
	}
	if (qu->m == qu->k) {
		/* replace the worst */
		if (cand_less(d, id, qu->d2[0], qu->idx[0]))
			sift_down(qu->d2, qu->idx, qu->m, 0, d, id);
		return;
	}
	size_t i;
	for (i = qu->m++; i > 0; i = (i - 1) / 2) { /* sift up */
		size_t up = (i - 1) / 2;
		if (!cand_less(qu->d2[up], qu->idx[up], d, id))
			break;
		qu->d2[i] = qu->d2[up];
		qu->idx[i] = qu->idx[up];
	}
	qu->d2[i] = d;
	qu->idx[i] = id;
}

/* Heap to ascending order, in place: the largest goes to the end. */
static void sort_heap_out(struct query *qu)
{
	for (size_t end = qu->m; end > 1; end--) {
		float d = qu->d2[end - 1];
		uint32_t id = qu->idx[end - 1];
		qu->d2[end - 1] = qu->d2[0];
		qu->idx[end - 1] = qu->idx[0];
		sift_down(qu->d2, qu->idx, end - 1, 0, d, id);
	}
}

/* rd: a lower bound on the squared distance from the query to every point
 * of [lo, hi), the sum of off[a]^2, off[a] the query's offset from the
 * cell's bounding plane along axis a (0 inside): the far side's bound
 * replaces the offset along the splitting axis (incremental distance,
 * Arya and Mount), so queries far from every point prune whole subtrees
 * instead of visiting every node whose single plane is near. */
static void search(struct query *qu, size_t lo, size_t hi, float rd, float off[3])
{
	while (hi > lo) {
		if (hi - lo <= LEAF) { /* a bucket: its points in a row */
			for (size_t s = lo; s < hi; s++)
				offer(qu, s);
			return;
		}
		size_t mid = lo + (hi - lo) / 2;
		int ax = qu->t->axis[mid];
		offer(qu, mid);
		float diff = qu->q[ax] - qu->t->p[3 * mid + ax];
		size_t nlo = lo, nhi = mid, flo = mid + 1, fhi = hi;
		if (diff >= 0) {
			nlo = mid + 1, nhi = hi, flo = lo, fhi = mid;
		}
		float near_off[3] = { off[0], off[1], off[2] };
		search(qu, nlo, nhi, rd, near_off);
		/* the far side, only where its cell is within the k-th best and
		 * the bound (with a margin for the rounding of rd) */
		float far_rd = rd - off[ax] * off[ax] + diff * diff;
		float lim = !qu->cap && qu->m == qu->k && qu->d2[0] < qu->bound ? qu->d2[0] : qu->bound;
		if (far_rd > lim * (1.0f + 1e-5f))
			return;
		rd = far_rd;
		off[ax] = diff;
		lo = flo;
		hi = fhi;
	}
}

static size_t knn(const struct lm_kdtree *t, const float q[3], size_t k, float bound2,
		  size_t cap, uint32_t *idx, float *d2, int *overflow)
{
	if (!t || k == 0 || t->n == 0)
		return 0;
	struct query qu = { .t = t, .q = { q[0], q[1], q[2] }, .k = k < t->n ? k : t->n,
			    .bound = bound2, .idx = idx, .d2 = d2, .cap = cap };
	float off[3];
	for (int a = 0; a < 3; a++)
		off[a] = q[a] < t->lo[a] ? t->lo[a] - q[a] : q[a] > t->hi[a] ? q[a] - t->hi[a] : 0.0f;
	search(&qu, 0, t->n, off[0] * off[0] + off[1] * off[1] + off[2] * off[2], off);
	if (!cap)
		sort_heap_out(&qu);
	if (overflow)
		*overflow = qu.overflow;
	return qu.m;
}

size_t lm_kdtree_knn(const struct lm_kdtree *t, const float q[3], size_t k, uint32_t *idx,
		     float *d2)
{
	return knn(t, q, k, INFINITY, 0, idx, d2, NULL);
}

static void swap_cand(float *d, uint32_t *id, size_t a, size_t b)
{
	float x = d[a];
	d[a] = d[b];
	d[b] = x;
	uint32_t i = id[a];
	id[a] = id[b];
	id[b] = i;
}

/* Reorders (d, id)[0..m) so that its k smallest come first: quickselect. */
static void select_smallest(float *d, uint32_t *id, size_t m, size_t k)
{
	size_t lo = 0, hi = m;
	while (hi - lo > 1) {
		swap_cand(d, id, lo + (hi - lo) / 2, hi - 1);
		size_t store = lo;
		for (size_t i = lo; i + 1 < hi; i++)
			if (cand_less(d[i], id[i], d[hi - 1], id[hi - 1]))
				swap_cand(d, id, i, store++);
		swap_cand(d, id, store, hi - 1);
		if (store + 1 == k || store == k)
			return;
		if (k < store)
			hi = store;
		else
			lo = store + 1;
	}
}

/* Every point within the bound into a buffer, then the k smallest by
 * quickselect: no heap, whose sift per accepted point costs more than the
 * whole selection; a bound that takes in more than COLLECT points falls
 * back to the heap (same answer, in order). */
size_t lm_kdtree_knn_within(const struct lm_kdtree *t, const float q[3], size_t k, float bound2,
			    uint32_t *idx, float *d2)
{
	uint32_t bi[COLLECT];
	float bd[COLLECT];
	int overflow = 0;
	if (!(bound2 >= 0))
		bound2 = 0;
	size_t m = knn(t, q, k, bound2, COLLECT, bi, bd, &overflow);
	if (overflow)
		return knn(t, q, k, bound2, 0, idx, d2, NULL);
	if (m > k) {
		select_smallest(bd, bi, m, k);
		m = k;
	}
	memcpy(idx, bi, m * sizeof(*idx));
	memcpy(d2, bd, m * sizeof(*d2));
	return m;
}
