/* cluster.c -- MRCS clustering: the driver.
 *
 * DESIGN: see cluster.h for the algorithm and the guarantees, and
 * cluster_local.h for how the phases are split over files.  This file
 * checks the arguments, computes the column norms and the prior, splits
 * the budget, seeds the segments (phase 1 or one segment per column), runs
 * the split loop (phase 2) and phases 3 and 4, and hands the segments out
 * in order.  No state between calls; every call allocates its working
 * memory, frees it at the one `out:` label, and hands the result arrays to
 * the caller's struct lm_clustering.  Parallel loops go through
 * lm_parallel_for over fixed blocks whose results are combined in block
 * order, so the result does not depend on the thread count; the splitting
 * phase is sequential (one random stream).
 */
#include "cluster_local.h"

double lm_cluster_cost(const float *reduced, size_t dim, const uint32_t *members, size_t m)
{
	double *S = malloc((dim ? dim : 1) * sizeof(*S));
	if (!S)
		return -1;
	double c = lmi_cluster_cost_of(reduced, dim, members, m, NULL, NULL, S, NULL);
	free(S);
	return c;
}

void lm_clustering_release(struct lm_clustering *c)
{
	free(c->offsets);
	free(c->members);
	free(c->by_power);
	free(c->cost);
	free(c->norm);
	free(c->prior);
	free(c->trace);
	*c = (struct lm_clustering)LM_CLUSTERING_INIT;
}

/* ---- parallel passes over all columns ---- */


static void pass_norms(void *ctx, size_t b0, size_t b1)
{
	struct pass *p = ctx;
	for (size_t b = b0; b < b1; b++) {
		size_t j0 = b * BLOCK_COLS, j1 = j0 + BLOCK_COLS < p->n ? j0 + BLOCK_COLS : p->n;
		double *acc = p->partial + b * p->dim;
		memset(acc, 0, p->dim * sizeof(*acc));
		for (size_t j = j0; j < j1; j++) {
			const float *x = p->reduced + j * p->dim;
			double w = col_norm(x, p->dim);
			p->norm[j] = w;
			if (w > 0 && isfinite(w))
				add_df(acc, x, p->dim);
		}
	}
}


static int finite_nonneg(const float *a, size_t n, const char *name, char *err, size_t errlen)
{
	for (size_t j = 0; a && j < n; j++)
		if (!(a[j] >= 0) || !isfinite(a[j])) {
			lm_seterr(err, errlen, "cluster: %s[%zu] = %g is not a finite value >= 0", name, j,
				  (double)a[j]);
			return 0;
		}
	return 1;
}

int lm_cluster_mrcs(const float *reduced, size_t n, size_t dim, size_t nclusters,
		    const float *power, uint64_t seed, int threads,
		    struct lm_clustering *out, char *err, size_t errlen)
{
	return lm_cluster_mrcs_local(reduced, n, dim, nclusters, power, NULL, seed, threads, out,
				     err, errlen);
}

int lm_cluster_mrcs_local(const float *reduced, size_t n, size_t dim, size_t nclusters,
			  const float *power, const float *local, uint64_t seed, int threads,
			  struct lm_clustering *out, char *err, size_t errlen)
{
	return lm_cluster_mrcs_poll(reduced, n, dim, nclusters, power, local, seed, threads, NULL,
				    out, err, errlen);
}

/* One clustering's working state, from the arguments to the output. */
struct run {
	const float *reduced, *power, *local;
	size_t n, dim, k;
	uint64_t seed;
	int threads;
	char *err;
	size_t errlen;
	struct poller pl;
	struct lm_clustering c;
	struct seg *segs;
	size_t nseg;
	struct heap hp;
	struct splitter sp;
	double *S, *anorm;    /* sum rho (dim); the augmented norms w'_j */
	size_t nn, nz;        /* non-zero and zero-norm columns */
	double W, Wa, ptot;   /* sum w_j, sum w'_j over nn, sum P_j */
	double total;         /* the running total cost' */
};

/* Norms and per-block sums in one parallel pass, summed in block order;
 * the non-zero columns counted.  0, -ECANCELED, -EINVAL or -ENOMEM. */
static int run_norms(struct run *r)
{
	size_t n = r->n, dim = r->dim;
	size_t nblocks = (n + BLOCK_COLS - 1) / BLOCK_COLS;
	double *partial = malloc(nblocks * (dim ? dim : 1) * sizeof(double));
	r->S = calloc(dim ? dim : 1, sizeof(*r->S));
	if (!partial || !r->S) {
		free(partial);
		return -ENOMEM;
	}
	struct pass p = { .reduced = r->reduced, .dim = dim, .n = n, .norm = r->c.norm,
			  .partial = partial };
	if (lmi_cluster_polled_for(nblocks, POLL_COLUMNS / BLOCK_COLS ? POLL_COLUMNS / BLOCK_COLS : 1,
		       r->threads, pass_norms, &p, &r->pl, 0, NORM_FRACTION)) {
		free(partial);
		return -ECANCELED;
	}
	for (size_t b = 0; b < nblocks; b++)
		for (size_t d = 0; d < dim; d++)
			r->S[d] += partial[b * dim + d];
	free(partial);
	if (lmi_cluster_poll_now(&r->pl, NORM_FRACTION))
		return -ECANCELED;
	for (size_t j = 0; j < n; j++) {
		if (!isfinite(r->c.norm[j])) {
			lm_seterr(r->err, r->errlen,
				  "cluster: column %zu of the reduced matrix is not finite", j);
			return -EINVAL;
		}
		r->nn += r->c.norm[j] > 0;
		r->W += r->c.norm[j];
	}
	r->nz = n - r->nn;
	return 0;
}

/* The prior (cluster.h): pn_j = sqrt((beta P_j)^2 + local_j^2),
 * beta = gamma W / sum P, and the augmented norms
 * w'_j = sqrt(w_j^2 + pn_j^2).  0 or -ENOMEM. */
static int run_prior(struct run *r)
{
	const float *power = r->power, *local = r->local;
	struct lm_clustering *c = &r->c;
	c->prior = malloc(r->n * sizeof(*c->prior));
	r->anorm = malloc(r->n * sizeof(*r->anorm));
	if (!c->prior || !r->anorm)
		return -ENOMEM;
	for (size_t j = 0; j < r->n; j++)
		r->ptot += power ? power[j] : 1.0;
	double ptot = r->ptot, W = r->W;
	double beta = !(ptot > 0) ? 0 : W > 0 ? LM_CLUSTER_PRIOR * W / ptot : 1.0 / ptot;
	for (size_t j = 0; j < r->n; j++) {
		double pl = beta * (power ? power[j] : 1.0), lo = local ? local[j] : 0.0;
		c->prior[j] = sqrt(pl * pl + lo * lo);
		r->anorm[j] = sqrt(c->norm[j] * c->norm[j] + c->prior[j] * c->prior[j]);
		if (c->norm[j] > 0)
			r->Wa += r->anorm[j];
	}
	return 0;
}

/* The budget: the non-zero columns' share kn of the k clusters (the
 * sampling phase gets about two thirds of it; the rest is decided by
 * cost').  *all_by_power: one cluster for everything, drawn by power. */
static size_t run_budget(const struct run *r, int *all_by_power)
{
	size_t k = r->k;
	*all_by_power = 0;
	if (k == r->n || r->nz == 0)
		return k;
	if (r->nn == 0)
		return 0;
	if (k == 1) {
		*all_by_power = 1;
		return 0;
	}
	/* The zero columns' share of the power, at least 1, at most half. */
	double pz = 0;
	for (size_t j = 0; j < r->n; j++)
		pz += r->c.norm[j] > 0 ? 0 : r->power ? r->power[j] : 1.0;
	size_t kz = r->ptot > 0 ? (size_t)llround((double)k * pz / r->ptot) : 1;
	kz = kz < 1 ? 1 : kz > k / 2 ? k / 2 : kz;
	return k - kz;
}

/* The zero-norm columns: one segment after the others, in order of
 * decreasing power, split into contiguous strata later.  0 or -ENOMEM. */
static int run_zero_segment(struct run *r)
{
	struct lm_clustering *c = &r->c;
	size_t nz = r->nz, nn = r->nn;
	uint32_t *zm = c->members + nn;
	struct keyed *zk = malloc(nz * sizeof(*zk));
	if (!zk)
		return -ENOMEM;
	size_t i = 0;
	for (size_t j = 0; j < r->n; j++)
		if (!(c->norm[j] > 0))
			zk[i++] = (struct keyed){ -(r->power ? (double)r->power[j] : 1.0), (uint32_t)j };
	qsort(zk, nz, sizeof(*zk), lmi_cluster_cmp_keyed);
	for (i = 0; i < nz; i++)
		zm[i] = zk[i].idx;
	free(zk);
	r->segs[r->nseg] = (struct seg){ .start = (uint32_t)nn, .count = (uint32_t)nz,
					 .by_power = 1 };
	r->segs[r->nseg].cost = lmi_cluster_zero_cost(zm, nz, c->prior);
	r->nseg++;
	return 0;
}

/* The first segments: everything in one by-power cluster, one per
 * non-zero column when the budget has room, or phase 1's clusters; then
 * the zero-norm segment.  0 or a negative errno. */
static int run_seed(struct run *r)
{
	struct lm_clustering *c = &r->c;
	int all_by_power;
	size_t kn = run_budget(r, &all_by_power);
	if (all_by_power) {
		for (size_t j = 0; j < r->n; j++)
			c->members[j] = (uint32_t)j;
		r->segs[r->nseg++] = (struct seg){ .start = 0, .count = (uint32_t)r->n, .by_power = 1 };
		r->segs[0].cost = lm_cluster_cost(r->reduced, r->dim, c->members, r->n);
		if (r->segs[0].cost < 0)
			return -ENOMEM;
	} else if (kn >= r->nn) {
		size_t i = 0;
		for (size_t j = 0; j < r->n; j++)
			if (c->norm[j] > 0) {
				c->members[i] = (uint32_t)j;
				r->segs[r->nseg++] = (struct seg){ .start = (uint32_t)i++, .count = 1 };
			}
	} else {
		size_t ks = (2 * kn + 2) / 3;
		long s = lmi_cluster_sample_phase(r->reduced, r->n, r->dim, ks, r->S, r->Wa, r->seed,
					      r->threads, c->norm, r->anorm, c->prior, c->members,
					      r->segs, &r->pl, r->err, r->errlen);
		if (s < 0)
			return (int)s;
		r->nseg = (size_t)s;
	}
	c->nsampled = r->nseg;
	if (r->nz > 0 && !all_by_power)
		return run_zero_segment(r);
	return 0;
}

/* The splitter's scratch and the heap of every segment.  0 or -ENOMEM. */
static int run_splitter(struct run *r)
{
	size_t maxm = 0, dim = r->dim;
	for (size_t s = 0; s < r->nseg; s++)
		maxm = r->segs[s].count > maxm ? r->segs[s].count : maxm;
	r->hp.h = malloc(r->k * sizeof(*r->hp.h));
	r->hp.segs = r->segs;
	r->sp = (struct splitter){ .reduced = r->reduced, .norm = r->c.norm, .anorm = r->anorm,
				   .pn = r->c.prior, .dim = dim, .threads = r->threads,
				   .perm = r->c.members, .poll = &r->pl };
	lm_rng_seed(&r->sp.rng, r->seed, STREAM_SPLIT);
	r->sp.S = malloc((dim ? dim : 1) * sizeof(*r->sp.S));
	r->sp.SL = malloc((dim ? dim : 1) * sizeof(*r->sp.SL));
	r->sp.dir = malloc((dim + 1) * sizeof(*r->sp.dir));
	r->sp.keys = malloc(maxm * sizeof(*r->sp.keys));
	if (!r->hp.h || !r->sp.S || !r->sp.SL || !r->sp.dir || !r->sp.keys) {
		lm_seterr(r->err, r->errlen, "cluster: out of memory");
		return -ENOMEM;
	}
	for (size_t s = 0; s < r->nseg; s++)
		lmi_cluster_heap_push(&r->hp, (uint32_t)s);
	return 0;
}

/* Phase 2: split the costliest (by cost') until k clusters, then phases 3
 * and 4.  0 or a negative errno. */
static int run_split(struct run *r)
{
	struct seg *segs = r->segs;
	size_t k = r->k, nseg0 = r->nseg;
	int ret = run_splitter(r);
	if (ret)
		return ret;
	while (r->nseg < k) {
		if (lmi_cluster_poll_now(&r->pl, SPLIT_FRACTION + (MERGE_FRACTION - SPLIT_FRACTION) *
						      (double)(r->nseg - nseg0) / (k - nseg0)))
			return -ECANCELED;
		uint32_t s = lmi_cluster_heap_pop(&r->hp);
		if (segs[s].count < 2)
			break; /* every cluster is a single column */
		double before = segs[s].cost;
		if (segs[s].by_power)
			lmi_cluster_split_zero_seg(&r->sp, &segs[s], &segs[r->nseg]);
		else
			lmi_cluster_split_seg(&r->sp, &segs[s], &segs[r->nseg]);
		r->total += segs[s].cost + segs[r->nseg].cost - before;
		r->c.trace[r->c.ntrace++] = r->total;
		lmi_cluster_heap_push(&r->hp, s);
		lmi_cluster_heap_push(&r->hp, (uint32_t)r->nseg);
		r->nseg++;
	}
	r->c.nmedian = r->sp.nmedian;
	if ((ret = lmi_cluster_merge_split(&r->sp, segs, r->nseg, &r->c, &r->total)) != 0)
		return ret;
	return lmi_cluster_local_moves(&r->sp, segs, r->nseg, r->n, &r->c, &r->total);
}

/* Hand out the segments in order of position; cost[] and total_cost
 * report cost(C) of the reduced columns alone.  0, -ECANCELED or -ENOMEM. */
static int run_emit(struct run *r)
{
	struct lm_clustering *c = &r->c;
	size_t nseg = r->nseg;
	struct seg *segs = r->segs;
	qsort(segs, nseg, sizeof(*segs), lmi_cluster_cmp_seg_start);
	c->nclusters = nseg;
	c->offsets = malloc((nseg + 1) * sizeof(*c->offsets));
	c->by_power = malloc(nseg ? nseg : 1);
	c->cost = malloc((nseg ? nseg : 1) * sizeof(*c->cost));
	if (!c->offsets || !c->by_power || !c->cost)
		return -ENOMEM;
	struct seg_costs sc = { r->reduced, c->norm, NULL, r->dim, c->members, segs };
	if (lmi_cluster_polled_for(nseg, POLL_SEGS, r->threads, lmi_cluster_pass_seg_costs, &sc, &r->pl, 1, 1))
		return -ECANCELED;
	c->total_cost = 0;
	for (size_t s = 0; s < nseg; s++) {
		if (isnan(segs[s].cost))
			return -ENOMEM;
		c->offsets[s] = segs[s].start;
		c->by_power[s] = segs[s].by_power;
		c->cost[s] = segs[s].cost;
		c->total_cost += segs[s].cost;
	}
	c->offsets[nseg] = (uint32_t)r->n;
	return 0;
}

/* Everything but the time stamps and the trace's buffer: norms, prior,
 * seed segments, splits, output.  0 or a negative errno. */
static int run_phases(struct run *r)
{
	int ret;
	double t0 = lm_now();
	if ((ret = run_norms(r)) || (ret = run_prior(r)) || (ret = run_seed(r)))
		return ret;
	r->c.time_sample = lm_now() - t0;
	double t1 = lm_now();
	for (size_t s = 0; s < r->nseg; s++)
		r->total += r->segs[s].cost;
	size_t k = r->k, nseg = r->nseg;
	size_t cap_trace = (k > nseg ? k - nseg : 0) + 1 + k / MERGE_SPLIT_SHARE + LOCAL_SWEEPS;
	r->c.trace = malloc(cap_trace * sizeof(*r->c.trace));
	if (!r->c.trace)
		return -ENOMEM;
	r->c.trace[r->c.ntrace++] = r->total;
	if (r->nseg < k && (ret = run_split(r)) != 0)
		return ret;
	r->c.time_split = lm_now() - t1;
	return run_emit(r);
}

int lm_cluster_mrcs_poll(const float *reduced, size_t n, size_t dim, size_t nclusters,
			 const float *power, const float *local, uint64_t seed, int threads,
			 const struct lm_cluster_poll *poll, struct lm_clustering *out, char *err,
			 size_t errlen)
{
	*out = (struct lm_clustering)LM_CLUSTERING_INIT;
	if (n == 0) {
		out->offsets = calloc(1, sizeof(*out->offsets));
		return out->offsets ? 0 : -ENOMEM;
	}
	if (nclusters == 0 || n >= UINT32_MAX || dim > INT_MAX || (dim && !reduced)) {
		lm_seterr(err, errlen, "cluster: bad arguments (n=%zu, nclusters=%zu)", n, nclusters);
		return -EINVAL;
	}
	if (!finite_nonneg(power, n, "power", err, errlen) ||
	    !finite_nonneg(local, n, "local", err, errlen))
		return -EINVAL;
	struct run r = { .reduced = reduced, .power = power, .local = local, .n = n, .dim = dim,
			 .k = nclusters < n ? nclusters : n, .seed = seed, .threads = threads,
			 .err = err, .errlen = errlen, .pl = { .p = poll, .last = -INFINITY },
			 .c = LM_CLUSTERING_INIT };
	int ret = -ENOMEM;
	r.c.n = n;
	r.c.norm = malloc(n * sizeof(*r.c.norm));
	r.c.members = malloc(n * sizeof(*r.c.members));
	r.segs = malloc(r.k * sizeof(*r.segs));
	if (!r.c.norm || !r.c.members || !r.segs)
		lm_seterr(err, errlen, "cluster: out of memory (n=%zu)", n);
	else
		ret = run_phases(&r);
	free(r.S);
	free(r.anorm);
	free(r.segs);
	free(r.hp.h);
	free(r.sp.S);
	free(r.sp.SL);
	free(r.sp.dir);
	free(r.sp.keys);
	if (ret == 0) {
		*out = r.c;
	} else {
		if (ret == -ENOMEM && err && !err[0])
			lm_seterr(err, errlen, "cluster: out of memory");
		if (ret == -ECANCELED)
			lm_seterr(err, errlen, "cluster: cancelled");
		lm_clustering_release(&r.c);
	}
	return ret;
}
