/* cluster_local.c -- the helpers the files of the MRCS clustering share
 * (cluster_local.h): the cost of a cluster, the segments' heap, the
 * keyed selection, the caller's poll, the polled parallel pass and the
 * segments' costs pass that the sampling and the driver run.  They
 * keep no state.  The dot kernels stay static inline in the header: they
 * are the inner loops of every phase.
 */
#include "cluster_local.h"

double lmi_cluster_cost_of(const float *reduced, size_t dim, const uint32_t *members, size_t m,
		      const double *norm, const double *pn, double *S, double *Wout)
{
	double W = 0, ss = 0, q = 0;
	memset(S, 0, dim * sizeof(*S));
	for (size_t i = 0; i < m; i++) {
		const float *x = reduced + (size_t)members[i] * dim;
		W += norm ? norm[members[i]] : col_norm(x, dim);
		if (pn)
			q += pn[members[i]] * pn[members[i]];
		add_df(S, x, dim);
	}
	for (size_t d = 0; d < dim; d++)
		ss += S[d] * S[d];
	if (Wout)
		*Wout = W;
	double c = W * W - ss - q;
	return c > 0 ? c : 0;
}

int lmi_cluster_seg_before(const struct seg *a, const struct seg *b)
{
	if (a->cost != b->cost)
		return a->cost > b->cost;
	if (a->count != b->count)
		return a->count > b->count;
	return a->start < b->start;
}

void lmi_cluster_heap_push(struct heap *hp, uint32_t s)
{
	size_t i = hp->n++;
	hp->h[i] = s;
	while (i > 0) {
		size_t p = (i - 1) / 2;
		if (!lmi_cluster_seg_before(&hp->segs[hp->h[i]], &hp->segs[hp->h[p]]))
			break;
		uint32_t t = hp->h[i];
		hp->h[i] = hp->h[p];
		hp->h[p] = t;
		i = p;
	}
}

uint32_t lmi_cluster_heap_pop(struct heap *hp)
{
	uint32_t top = hp->h[0];
	hp->h[0] = hp->h[--hp->n];
	size_t i = 0;
	for (;;) {
		size_t l = 2 * i + 1, r = l + 1, b = i;
		if (l < hp->n && lmi_cluster_seg_before(&hp->segs[hp->h[l]], &hp->segs[hp->h[b]]))
			b = l;
		if (r < hp->n && lmi_cluster_seg_before(&hp->segs[hp->h[r]], &hp->segs[hp->h[b]]))
			b = r;
		if (b == i)
			break;
		uint32_t t = hp->h[i];
		hp->h[i] = hp->h[b];
		hp->h[b] = t;
		i = b;
	}
	return top;
}

int lmi_cluster_cmp_keyed(const void *pa, const void *pb)
{
	const struct keyed *a = pa, *b = pb;
	if (a->key != b->key)
		return a->key < b->key ? -1 : 1;
	return a->idx < b->idx ? -1 : a->idx > b->idx;
}

static void swap_keyed(struct keyed *a, struct keyed *b)
{
	struct keyed t = *a;
	*a = *b;
	*b = t;
}

void lmi_cluster_select_smallest(struct keyed *v, size_t n, size_t k)
{
	if (k == 0 || k >= n)
		return;
	size_t lo = 0, hi = n, t = k - 1;
	while (hi - lo > 1) {
		swap_keyed(&v[lo + (hi - lo) / 2], &v[hi - 1]);
		size_t store = lo;
		for (size_t i = lo; i + 1 < hi; i++)
			if (lmi_cluster_cmp_keyed(&v[i], &v[hi - 1]) < 0)
				swap_keyed(&v[i], &v[store++]);
		swap_keyed(&v[store], &v[hi - 1]);
		if (store == t)
			return;
		if (t < store)
			hi = store;
		else
			lo = store + 1;
	}
}

int lmi_cluster_cmp_seg_start(const void *pa, const void *pb)
{
	const struct seg *a = pa, *b = pb;
	return a->start < b->start ? -1 : a->start > b->start;
}

int lmi_cluster_poll_now(struct poller *pl, double fraction)
{
	if (!pl || !pl->p || !pl->p->fn)
		return 0;
	if (pl->stop)
		return 1;
	double now = lm_now();
	if (now - pl->last < POLL_EVERY)
		return 0;
	pl->last = now;
	if (pl->p->fn(pl->p->ud, fraction < 0 ? 0 : fraction > 1 ? 1 : fraction))
		pl->stop = 1;
	return pl->stop;
}

static void offset_pass(void *ctx, size_t b, size_t e)
{
	const struct offset_for *o = ctx;
	o->fn(o->ctx, o->off + b, o->off + e);
}

int lmi_cluster_polled_for(size_t n, size_t chunk, int threads, void (*fn)(void *, size_t, size_t),
		      void *ctx, struct poller *pl, double f0, double f1)
{
	for (size_t b = 0; b < n; b += chunk) {
		if (lmi_cluster_poll_now(pl, f0 + (f1 - f0) * (double)b / n))
			return -ECANCELED;
		struct offset_for o = { fn, ctx, b };
		lm_parallel_for(n - b < chunk ? n - b : chunk, threads, offset_pass, &o);
	}
	return lmi_cluster_poll_now(pl, f1) ? -ECANCELED : 0;
}

/* The cost of segments s0..s1 of p (a struct seg_costs), each with its
 * own scratch; NAN where the scratch could not be had. */
void lmi_cluster_pass_seg_costs(void *ctx, size_t s0, size_t s1)
{
	struct seg_costs *p = ctx;
	double *S = malloc((p->dim ? p->dim : 1) * sizeof(*S));
	if (!S) {
		for (size_t s = s0; s < s1; s++)
			p->segs[s].cost = NAN; /* reported by the caller */
		return;
	}
	for (size_t s = s0; s < s1; s++)
		p->segs[s].cost = lmi_cluster_cost_of(p->reduced, p->dim, p->perm + p->segs[s].start,
					  p->segs[s].count, p->norm, p->pn, S, NULL);
	free(S);
}
