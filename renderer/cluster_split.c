/* cluster_split.c -- MRCS clustering, phase 2's step: one segment split
 * in two along a projection (a random direction moved towards the
 * principal one), at the best position of one sorted sweep of the cost;
 * the zero-norm segment split into power strata instead.
 *
 * DESIGN: each call reorders its segment in place in the permutation
 * (left | right) and writes both halves' cost'; sequential apart from the
 * projection of large segments (lm_parallel_for, SPLIT_PAR_WORK).
 */
#include "cluster_local.h"

static void pass_project(void *ctx, size_t i0, size_t i1)
{
	struct proj *p = ctx;
	struct splitter *sp = p->sp;
	for (size_t i = i0; i < i1; i++) {
		uint32_t j = p->mem[i];
		float v = dot_ff(sp->reduced + (size_t)j * sp->dim, sp->dir, sp->dim);
		sp->keys[i].key = v / sp->anorm[j];
		sp->keys[i].idx = j;
	}
}

void lmi_cluster_gaussian_dir(lm_rng *r, float *d, size_t dim)
{
	for (size_t i = 0; i < dim; i += 2) {
		double u1 = 1.0 - lm_rng_double(r), u2 = lm_rng_double(r);
		double rad = sqrt(-2.0 * log(u1)), th = 6.283185307179586 * u2;
		d[i] = (float)(rad * cos(th));
		if (i + 1 < dim)
			d[i + 1] = (float)(rad * sin(th));
	}
}

/* Turns sp->dir (a random start) towards the principal direction of the
 * segment's normalised columns y_j = rho_j / w'_j, weighted by w'_j, with
 * mean m = S / W: SPLIT_POWER_ITERS steps of
 *     v <- sum_j w'_j (y_j - m)(y_j - m) . v
 *        = sum_j rho_j (rho_j . v) / w'_j - S (S . v) / W,
 * normalised.  acc: dim doubles of scratch.  Keeps the direction where the
 * spread vanishes (all members parallel). */
static void principal_dir(struct splitter *sp, const uint32_t *mem, size_t m, double W,
			  double *acc)
{
	size_t dim = sp->dim;
	for (int it = 0; it < SPLIT_POWER_ITERS; it++) {
		double sv = 0, q = 0;
		for (size_t d = 0; d < dim; d++)
			sv += sp->S[d] * sp->dir[d];
		memset(acc, 0, dim * sizeof(*acc));
		for (size_t i = 0; i < m; i++) {
			const float *x = sp->reduced + (size_t)mem[i] * dim;
			double t = dot_ff(x, sp->dir, dim) / sp->anorm[mem[i]];
			for (size_t d = 0; d < dim; d++)
				acc[d] += t * x[d];
		}
		for (size_t d = 0; d < dim; d++) {
			acc[d] -= sp->S[d] * sv / W;
			q += acc[d] * acc[d];
		}
		if (!(q > 0) || !isfinite(q))
			return;
		q = 1 / sqrt(q);
		for (size_t d = 0; d < dim; d++)
			sp->dir[d] = (float)(acc[d] * q);
	}
}

/* Splits segment *s (count >= 2) in place into *s (left) and *right, with
 * their costs. */
void lmi_cluster_split_seg(struct splitter *sp, struct seg *s, struct seg *right)
{
	size_t m = s->count, dim = sp->dim;
	uint32_t *mem = sp->perm + s->start;
	double W = 0, Ssq = 0, Q = 0;
	lmi_cluster_cost_of(sp->reduced, dim, mem, m, sp->anorm, sp->pn, sp->S, &W);
	for (size_t d = 0; d < dim; d++)
		Ssq += sp->S[d] * sp->S[d];
	for (size_t i = 0; i < m; i++)
		Q += sp->pn[mem[i]] * sp->pn[mem[i]];

	lmi_cluster_gaussian_dir(&sp->rng, sp->dir, dim);
	if (W > 0)
		principal_dir(sp, mem, m, W, sp->SL);
	struct proj pj = { sp, mem };
	if (m * dim > SPLIT_PAR_WORK)
		lm_parallel_for(m, sp->threads, pass_project, &pj);
	else
		pass_project(&pj, 0, m);
	qsort(sp->keys, m, sizeof(*sp->keys), lmi_cluster_cmp_keyed);

	/* The sweep: left = the first t sorted members. */
	double WL = 0, SLsq = 0, SSL = 0, QL = 0, best = INFINITY;
	size_t bt = 0;
	memset(sp->SL, 0, dim * sizeof(*sp->SL));
	for (size_t t = 0; t + 1 < m; t++) {
		uint32_t j = sp->keys[t].idx;
		double a = 0, b = 0, w = sp->norm[j];
		sweep_step(sp->SL, sp->S, sp->reduced + (size_t)j * dim, dim, &a, &b);
		SLsq += 2 * a + w * w;
		SSL += b;
		WL += sp->anorm[j];
		QL += sp->pn[j] * sp->pn[j];
		double WR = W - WL;
		double cl = WL * WL - SLsq - QL, cr = WR * WR - (Ssq - 2 * SSL + SLsq) - (Q - QL);
		if (cl + cr < best) {
			best = cl + cr;
			bt = t + 1;
		}
	}
	/* A gain below the rounding of W^2 - |S|^2 is no gain. */
	if (!(s->cost - best > 1e-9 * s->cost + 1e-13 * W * W) || bt == 0) {
		bt = m / 2; /* nothing to gain along this line: stratify */
		sp->nmedian++;
	}
	for (size_t i = 0; i < m; i++)
		mem[i] = sp->keys[i].idx;
	*right = (struct seg){ .start = s->start + (uint32_t)bt, .count = (uint32_t)(m - bt) };
	s->count = (uint32_t)bt;
	s->cost = lmi_cluster_cost_of(sp->reduced, dim, mem, bt, sp->anorm, sp->pn, sp->S, NULL);
	right->cost = lmi_cluster_cost_of(sp->reduced, dim, mem + bt, m - bt, sp->anorm, sp->pn, sp->S, NULL);
}

/* cost' of a segment of zero-norm columns: (sum pn)^2 - sum pn^2. */
double lmi_cluster_zero_cost(const uint32_t *mem, size_t m, const double *pn)
{
	double a = 0, q = 0;
	for (size_t i = 0; i < m; i++) {
		a += pn[mem[i]];
		q += pn[mem[i]] * pn[mem[i]];
	}
	double c = a * a - q;
	return c > 0 ? c : 0;
}

/* Splits a segment of zero-norm columns (count >= 2, in order of
 * decreasing power) into two contiguous strata at the position of least
 * cost'(left) + cost'(right); at the median of the count where the prior
 * is 0 throughout. */
void lmi_cluster_split_zero_seg(struct splitter *sp, struct seg *s, struct seg *right)
{
	size_t m = s->count, bt = 0;
	uint32_t *mem = sp->perm + s->start;
	double A = 0, Q = 0, AL = 0, QL = 0, best = INFINITY;
	for (size_t i = 0; i < m; i++) {
		A += sp->pn[mem[i]];
		Q += sp->pn[mem[i]] * sp->pn[mem[i]];
	}
	for (size_t t = 0; t + 1 < m; t++) {
		double x = sp->pn[mem[t]];
		AL += x;
		QL += x * x;
		double AR = A - AL, c = (AL * AL - QL) + (AR * AR - (Q - QL));
		if (c < best) {
			best = c;
			bt = t + 1;
		}
	}
	if (!(s->cost - best > 1e-9 * s->cost) || bt == 0) {
		bt = m / 2;
		sp->nmedian++;
	}
	*right = (struct seg){ .start = s->start + (uint32_t)bt, .count = (uint32_t)(m - bt),
			       .by_power = 1 };
	s->count = (uint32_t)bt;
	s->cost = lmi_cluster_zero_cost(mem, bt, sp->pn);
	right->cost = lmi_cluster_zero_cost(mem + bt, m - bt, sp->pn);
}
