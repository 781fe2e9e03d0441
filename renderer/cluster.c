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
	double c = cost_of(reduced, dim, members, m, NULL, NULL, S, NULL);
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


void cluster_pass_seg_costs(void *ctx, size_t s0, size_t s1)
{
	struct seg_costs *p = ctx;
	double *S = malloc((p->dim ? p->dim : 1) * sizeof(*S));
	if (!S) {
		for (size_t s = s0; s < s1; s++)
			p->segs[s].cost = NAN; /* reported by the caller */
		return;
	}
	for (size_t s = s0; s < s1; s++)
		p->segs[s].cost = cost_of(p->reduced, p->dim, p->perm + p->segs[s].start,
					  p->segs[s].count, p->norm, p->pn, S, NULL);
	free(S);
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

int lm_cluster_mrcs_poll(const float *reduced, size_t n, size_t dim, size_t nclusters,
			 const float *power, const float *local, uint64_t seed, int threads,
			 const struct lm_cluster_poll *poll, struct lm_clustering *out, char *err,
			 size_t errlen)
{
	struct poller pl = { .p = poll, .last = -INFINITY };
	struct lm_clustering c = LM_CLUSTERING_INIT;
	struct seg *segs = NULL;
	struct heap hp = { 0 };
	struct splitter sp = { 0 };
	double *S = NULL, *anorm = NULL;
	int ret = -ENOMEM;
	double t0 = lm_now();

	*out = (struct lm_clustering)LM_CLUSTERING_INIT;
	if (n == 0) {
		c.offsets = calloc(1, sizeof(*c.offsets));
		if (!c.offsets)
			return -ENOMEM;
		*out = c;
		return 0;
	}
	if (nclusters == 0 || n >= UINT32_MAX || dim > INT_MAX || (dim && !reduced)) {
		lm_seterr(err, errlen, "cluster: bad arguments (n=%zu, nclusters=%zu)", n, nclusters);
		return -EINVAL;
	}
	if (!finite_nonneg(power, n, "power", err, errlen) ||
	    !finite_nonneg(local, n, "local", err, errlen))
		return -EINVAL;
	size_t k = nclusters < n ? nclusters : n;
	c.n = n;
	c.norm = malloc(n * sizeof(*c.norm));
	c.members = malloc(n * sizeof(*c.members));
	segs = malloc(k * sizeof(*segs));
	if (!c.norm || !c.members || !segs) {
		lm_seterr(err, errlen, "cluster: out of memory (n=%zu)", n);
		goto out;
	}

	/* Norms and per-block sums in one parallel pass, summed in block order. */
	size_t nblocks = (n + BLOCK_COLS - 1) / BLOCK_COLS;
	double *partial = malloc(nblocks * (dim ? dim : 1) * sizeof(double));
	S = calloc(dim ? dim : 1, sizeof(*S));
	if (!partial || !S) {
		free(partial);
		goto out;
	}
	struct pass p = { .reduced = reduced, .dim = dim, .n = n, .norm = c.norm, .partial = partial };
	if (polled_for(nblocks, POLL_COLUMNS / BLOCK_COLS ? POLL_COLUMNS / BLOCK_COLS : 1, threads,
		       pass_norms, &p, &pl, 0, NORM_FRACTION)) {
		free(partial);
		ret = -ECANCELED;
		goto out;
	}
	for (size_t b = 0; b < nblocks; b++)
		for (size_t d = 0; d < dim; d++)
			S[d] += partial[b * dim + d];
	free(partial);
	if (poll_now(&pl, NORM_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
	size_t nn = 0;
	double W = 0;
	for (size_t j = 0; j < n; j++) {
		if (!isfinite(c.norm[j])) {
			lm_seterr(err, errlen, "cluster: column %zu of the reduced matrix is not finite", j);
			ret = -EINVAL;
			goto out;
		}
		nn += c.norm[j] > 0;
		W += c.norm[j];
	}
	size_t nz = n - nn;

	/* The prior (cluster.h): pn_j = sqrt((beta P_j)^2 + local_j^2),
	 * beta = gamma W / sum P, and the augmented norms
	 * w'_j = sqrt(w_j^2 + pn_j^2). */
	c.prior = malloc(n * sizeof(*c.prior));
	anorm = malloc(n * sizeof(*anorm));
	if (!c.prior || !anorm)
		goto out;
	double ptot = 0, Wa = 0;
	for (size_t j = 0; j < n; j++)
		ptot += power ? power[j] : 1.0;
	double beta = !(ptot > 0) ? 0 : W > 0 ? LM_CLUSTER_PRIOR * W / ptot : 1.0 / ptot;
	for (size_t j = 0; j < n; j++) {
		double pl = beta * (power ? power[j] : 1.0), lo = local ? local[j] : 0.0;
		c.prior[j] = sqrt(pl * pl + lo * lo);
		anorm[j] = sqrt(c.norm[j] * c.norm[j] + c.prior[j] * c.prior[j]);
		if (c.norm[j] > 0)
			Wa += anorm[j];
	}

	/* The budget: the sampling phase gets about two thirds of an estimate of
	 * the non-zero columns' share kn (the rest is decided by cost'). */
	size_t kn, nseg = 0;
	int all_by_power = 0;
	if (k == n || nz == 0) {
		kn = k;
	} else if (nn == 0) {
		kn = 0;
	} else if (k == 1) {
		kn = 0;
		all_by_power = 1;
	} else {
		/* The zero columns' share of the power, at least 1, at most half. */
		double pz = 0;
		for (size_t j = 0; j < n; j++)
			pz += c.norm[j] > 0 ? 0 : power ? power[j] : 1.0;
		size_t kz = ptot > 0 ? (size_t)llround((double)k * pz / ptot) : 1;
		kz = kz < 1 ? 1 : kz > k / 2 ? k / 2 : kz;
		kn = k - kz;
	}

	if (all_by_power) {
		for (size_t j = 0; j < n; j++)
			c.members[j] = (uint32_t)j;
		segs[nseg++] = (struct seg){ .start = 0, .count = (uint32_t)n, .by_power = 1 };
		segs[0].cost = lm_cluster_cost(reduced, dim, c.members, n);
		if (segs[0].cost < 0)
			goto out;
	} else if (kn >= nn) {
		size_t i = 0;
		for (size_t j = 0; j < n; j++)
			if (c.norm[j] > 0) {
				c.members[i] = (uint32_t)j;
				segs[nseg++] = (struct seg){ .start = (uint32_t)i++, .count = 1 };
			}
	} else {
		size_t ks = (2 * kn + 2) / 3;
		long r = cluster_sample_phase(reduced, n, dim, ks, S, Wa, seed, threads, c.norm, anorm,
				      c.prior, c.members, segs, &pl, err, errlen);
		if (r < 0) {
			ret = (int)r;
			goto out;
		}
		nseg = (size_t)r;
	}
	c.nsampled = nseg;
	/* The zero-norm columns: one segment after the others, in order of
	 * decreasing power, split into contiguous strata below. */
	if (nz > 0 && !all_by_power) {
		uint32_t *zm = c.members + nn;
		struct keyed *zk = malloc(nz * sizeof(*zk));
		if (!zk)
			goto out;
		size_t i = 0;
		for (size_t j = 0; j < n; j++)
			if (!(c.norm[j] > 0))
				zk[i++] = (struct keyed){ -(power ? (double)power[j] : 1.0), (uint32_t)j };
		qsort(zk, nz, sizeof(*zk), cmp_keyed);
		for (i = 0; i < nz; i++)
			zm[i] = zk[i].idx;
		free(zk);
		segs[nseg] = (struct seg){ .start = (uint32_t)nn, .count = (uint32_t)nz, .by_power = 1 };
		segs[nseg].cost = cluster_zero_cost(zm, nz, c.prior);
		nseg++;
	}
	c.time_sample = lm_now() - t0;

	/* Phase 2: split the costliest (by cost') until k clusters. */
	double t1 = lm_now(), total = 0;
	for (size_t s = 0; s < nseg; s++)
		total += segs[s].cost;
	size_t cap_trace = (k > nseg ? k - nseg : 0) + 1 + k / MERGE_SPLIT_SHARE + LOCAL_SWEEPS;
	c.trace = malloc(cap_trace * sizeof(*c.trace));
	if (!c.trace)
		goto out;
	c.trace[c.ntrace++] = total;
	if (nseg < k) {
		size_t maxm = 0;
		for (size_t s = 0; s < nseg; s++)
			maxm = segs[s].count > maxm ? segs[s].count : maxm;
		hp.h = malloc(k * sizeof(*hp.h));
		hp.segs = segs;
		sp = (struct splitter){ .reduced = reduced, .norm = c.norm, .anorm = anorm,
					.pn = c.prior, .dim = dim, .threads = threads,
					.perm = c.members, .poll = &pl };
		lm_rng_seed(&sp.rng, seed, STREAM_SPLIT);
		sp.S = malloc((dim ? dim : 1) * sizeof(*sp.S));
		sp.SL = malloc((dim ? dim : 1) * sizeof(*sp.SL));
		sp.dir = malloc((dim + 1) * sizeof(*sp.dir));
		sp.keys = malloc(maxm * sizeof(*sp.keys));
		if (!hp.h || !sp.S || !sp.SL || !sp.dir || !sp.keys) {
			lm_seterr(err, errlen, "cluster: out of memory");
			goto out;
		}
		for (size_t s = 0; s < nseg; s++)
			heap_push(&hp, (uint32_t)s);
		size_t nseg0 = nseg;
		while (nseg < k) {
			if (poll_now(&pl, SPLIT_FRACTION + (MERGE_FRACTION - SPLIT_FRACTION) *
							       (double)(nseg - nseg0) / (k - nseg0))) {
				ret = -ECANCELED;
				goto out;
			}
			uint32_t s = heap_pop(&hp);
			if (segs[s].count < 2)
				break; /* every cluster is a single column */
			double before = segs[s].cost;
			if (segs[s].by_power)
				cluster_split_zero_seg(&sp, &segs[s], &segs[nseg]);
			else
				cluster_split_seg(&sp, &segs[s], &segs[nseg]);
			total += segs[s].cost + segs[nseg].cost - before;
			c.trace[c.ntrace++] = total;
			heap_push(&hp, s);
			heap_push(&hp, (uint32_t)nseg);
			nseg++;
		}
		c.nmedian = sp.nmedian;
		if ((ret = cluster_merge_split(&sp, segs, nseg, &c, &total)) != 0)
			goto out;
		if ((ret = cluster_local_moves(&sp, segs, nseg, n, &c, &total)) != 0)
			goto out;
		ret = -ENOMEM; /* again the default of the failures below */
	}
	c.time_split = lm_now() - t1;

	/* Hand out the segments in order of position. */
	qsort(segs, nseg, sizeof(*segs), cmp_seg_start);
	c.nclusters = nseg;
	c.offsets = malloc((nseg + 1) * sizeof(*c.offsets));
	c.by_power = malloc(nseg ? nseg : 1);
	c.cost = malloc((nseg ? nseg : 1) * sizeof(*c.cost));
	if (!c.offsets || !c.by_power || !c.cost)
		goto out;
	/* cost[] and total_cost report cost(C) of the reduced columns alone. */
	struct seg_costs sc = { reduced, c.norm, NULL, dim, c.members, segs };
	if (polled_for(nseg, POLL_SEGS, threads, cluster_pass_seg_costs, &sc, &pl, 1, 1)) {
		ret = -ECANCELED;
		goto out;
	}
	c.total_cost = 0;
	for (size_t s = 0; s < nseg; s++) {
		if (isnan(segs[s].cost))
			goto out;
		c.offsets[s] = segs[s].start;
		c.by_power[s] = segs[s].by_power;
		c.cost[s] = segs[s].cost;
		c.total_cost += segs[s].cost;
	}
	c.offsets[nseg] = (uint32_t)n;
	ret = 0;
out:
	free(S);
	free(anorm);
	free(segs);
	free(hp.h);
	free(sp.S);
	free(sp.SL);
	free(sp.dir);
	free(sp.keys);
	if (ret == 0) {
		*out = c;
	} else {
		if (ret == -ENOMEM && err && !err[0])
			lm_seterr(err, errlen, "cluster: out of memory");
		if (ret == -ECANCELED)
			lm_seterr(err, errlen, "cluster: cancelled");
		lm_clustering_release(&c);
	}
	return ret;
}
