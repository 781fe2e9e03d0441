/* cluster_sample.c -- MRCS clustering, phase 1: centres drawn in
 * proportion to alpha_j (cluster.h), every column assigned to its cheapest
 * centre, the scores computed in a subspace of the centres and the best
 * few scored again in full.
 *
 * DESIGN: called by the driver (cluster.c) once per clustering; parallel
 * over fixed blocks combined in block order (the result does not depend on
 * the thread count); its own rng streams (STREAM_CENTRES, STREAM_BASIS).
 * Also lm_cluster_assign, the public assignment step.
 */
#include "cluster_local.h"

#include <cblas.h>

static void pass_alpha(void *ctx, size_t j0, size_t j1)
{
	struct pass *p = ctx;
	for (size_t j = j0; j < j1; j++) {
		double a = 0, scale = p->anorm[j] * p->W;
		if (p->norm[j] > 0)
			a = scale - dot_df(p->S, p->reduced + j * p->dim, p->dim);
		p->alpha[j] = a > 1e-9 * scale ? a : 0; /* below: parallel to S up to rounding */
	}
}

struct assign {
	const float *score;   /* rows x k */
	const double *norm;
	size_t k, j0;
	uint32_t *label;
};

static void pass_argmax(void *ctx, size_t r0, size_t r1)
{
	struct assign *a = ctx;
	for (size_t r = r0; r < r1; r++) {
		if (!(a->norm[a->j0 + r] > 0))
			continue;
		const float *s = a->score + r * a->k;
		size_t best = 0;
		for (size_t c = 1; c < a->k; c++)
			if (s[c] > s[best])
				best = c;
		a->label[a->j0 + r] = (uint32_t)best;
	}
}


/* ---- phase 1's scores in a subspace ---- */

/* Q (q x dim, orthonormal rows) spanning about the top q right singular
 * vectors of the k centres C (k x dim): SAMPLE_BASIS_ITERS steps of
 * subspace iteration Q <- orth(C^T C Q^T)^T from a Gaussian start, each
 * orthonormalised by modified Gram-Schmidt in double.  Z: k x q floats of
 * scratch; on return it holds C Q^T, the centres in the basis.  Returns 0
 * or -ENOMEM. */
static int centre_basis(const float *C, size_t k, size_t dim, size_t q, lm_rng *r, float *Q,
			float *Z, struct poller *poll)
{
	double *Y = malloc(q * dim * sizeof(*Y));
	if (!Y)
		return -ENOMEM;
	for (size_t i = 0; i < q; i++)
		lmi_cluster_gaussian_dir(r, Q + i * dim, dim);
	for (int it = 0; it < SAMPLE_BASIS_ITERS; it++) {
		if (lmi_cluster_poll_now(poll, ASSIGN_FRACTION)) {
			free(Y);
			return -ECANCELED;
		}
		cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)k, (int)q, (int)dim, 1.0f,
			    C, (int)dim, Q, (int)dim, 0.0f, Z, (int)q);
		cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, (int)q, (int)dim, (int)k, 1.0f,
			    Z, (int)q, C, (int)dim, 0.0f, Q, (int)dim);
		for (size_t i = 0; i < q; i++) {
			double *y = Y + i * dim;
			for (size_t d = 0; d < dim; d++)
				y[d] = Q[i * dim + d];
			for (size_t l = 0; l < i; l++) {
				const double *b = Y + l * dim;
				double t = 0;
				for (size_t d = 0; d < dim; d++)
					t += y[d] * b[d];
				for (size_t d = 0; d < dim; d++)
					y[d] -= t * b[d];
			}
			double nn = 0;
			for (size_t d = 0; d < dim; d++)
				nn += y[d] * y[d];
			/* A direction the centres lack (rank below q) stays zero. */
			double inv = nn > 1e-24 ? 1.0 / sqrt(nn) : 0.0;
			for (size_t d = 0; d < dim; d++) {
				y[d] *= inv;
				Q[i * dim + d] = (float)y[d];
			}
		}
	}
	cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)k, (int)q, (int)dim, 1.0f, C,
		    (int)dim, Q, (int)dim, 0.0f, Z, (int)q);
	free(Y);
	return 0;
}

/* pass_argmax on scores from the subspace, made exact: with Q the basis,
 * rho . c = (Q rho) . (Q c) + rho_perp . c_perp, and the second term is at
 * most |rho_perp| |c_perp| (both known: |rho_perp|^2 = |rho|^2 - |Q rho|^2).
 * The SAMPLE_REFINE best centres by subspace score are scored in full;
 * then every other centre whose subspace score plus that bound (and a
 * margin for the float products) still beats the best so far is too.  So
 * the label is the exact argmax up to rounding, at the price of a few
 * full products where the subspace holds the columns (low rank) and of
 * more where it does not. */
struct refine {
	const float *score;   /* rows x k, in the subspace */
	const float *proj;    /* rows x q: the columns in the basis */
	const float *reduced, *centres;
	const float *cperp;   /* k: |c_perp| */
	const float *cnorm;   /* k: |c| */
	const double *norm;
	size_t k, q, dim, j0;
	uint32_t *label;
};

static void pass_argmax_refine(void *ctx, size_t r0, size_t r1)
{
	struct refine *a = ctx;
	for (size_t r = r0; r < r1; r++) {
		size_t j = a->j0 + r;
		if (!(a->norm[j] > 0))
			continue;
		const float *s = a->score + r * a->k;
		uint32_t top[SAMPLE_REFINE] = { 0 };
		size_t nt = 0;
		for (size_t c = 0; c < a->k; c++) {
			if (nt == SAMPLE_REFINE && !(s[c] > s[top[nt - 1]]))
				continue;
			size_t i = nt < SAMPLE_REFINE ? nt++ : nt - 1;
			for (; i > 0 && s[c] > s[top[i - 1]]; i--)
				top[i] = top[i - 1];
			top[i] = (uint32_t)c;
		}
		const float *x = a->reduced + j * a->dim;
		size_t best = top[0];
		float bs = dot_ff(x, a->centres + (size_t)top[0] * a->dim, a->dim);
		for (size_t i = 1; i < nt; i++) {
			float v = dot_ff(x, a->centres + (size_t)top[i] * a->dim, a->dim);
			if (v > bs || (v == bs && top[i] < best)) {
				bs = v;
				best = top[i];
			}
		}
		double w = a->norm[j], pp = dot_ff(a->proj + r * a->q, a->proj + r * a->q, a->q);
		float xperp = (float)sqrt(fmax(0.0, w * w - pp)), slack = (float)(SAMPLE_SLACK * w);
		for (size_t c = 0; c < a->k; c++) {
			if (!(s[c] + xperp * a->cperp[c] + slack * a->cnorm[c] >= bs))
				continue;
			int done = 0;
			for (size_t i = 0; i < nt; i++)
				done |= top[i] == c;
			if (done)
				continue;
			float v = dot_ff(x, a->centres + c * a->dim, a->dim);
			if (v > bs || (v == bs && c < best)) {
				bs = v;
				best = c;
			}
		}
		a->label[j] = (uint32_t)best;
	}
}

/* label[j] = argmax_c rho_j . centres_c (ties: the lower c) for every j
 * with norm[j] > 0 (the others are left alone): one dense product
 * (n x dim)(dim x k) by cblas_sgemm in blocks whose score buffer stays
 * under SCORE_FLOATS (with unit centres, the argmax of x_j . c too).  With
 * k >= 2 q and dim >= 2 q (q = SAMPLE_BASIS) it scores in the centres' top
 * q-dimensional subspace instead (centre_basis: n x dim x q + n x q x k
 * instead of n x dim x k), then in full the centres that could still win
 * (pass_argmax_refine).  Returns 0 or -ENOMEM. */
static int assign_centres(const float *reduced, size_t n, size_t dim, const float *centres,
			  size_t k, const double *norm, int threads, uint64_t seed, uint32_t *label,
			  struct poller *poll)
{
	/* At most 1024 columns a block: the poll comes between blocks, and a
	 * block of 3000 columns x 1333 centres took 0.3 s on a busy machine. */
	size_t rows = SCORE_FLOATS / k;
	rows = rows < 16 ? 16 : rows > 1024 ? 1024 : rows;
	size_t q = SAMPLE_BASIS;
	int sub = k >= 2 * q && dim >= 2 * q, rc = -ENOMEM;
	float *score = malloc(rows * k * sizeof(*score)), *basis = NULL, *cq = NULL, *proj = NULL;
	float *cperp = NULL;
	if (!score)
		goto out;
	if (sub) {
		lm_rng r;
		lm_rng_seed(&r, seed, STREAM_BASIS);
		basis = malloc(q * dim * sizeof(*basis));
		cq = malloc(k * q * sizeof(*cq));
		proj = malloc(rows * q * sizeof(*proj));
		cperp = malloc(2 * k * sizeof(*cperp)); /* |c_perp|, then |c| */
		if (!basis || !cq || !proj || !cperp ||
		    (rc = centre_basis(centres, k, dim, q, &r, basis, cq, poll)) != 0) {
			rc = rc == -ECANCELED ? rc : -ENOMEM;
			goto out;
		}
		for (size_t c = 0; c < k; c++) {
			double cc = dot_ff(centres + c * dim, centres + c * dim, dim);
			double pc = dot_ff(cq + c * q, cq + c * q, q);
			cperp[c] = (float)sqrt(fmax(0.0, cc - pc));
			cperp[k + c] = (float)sqrt(cc);
		}
	}
	for (size_t j0 = 0; j0 < n; j0 += rows) {
		size_t m = n - j0 < rows ? n - j0 : rows;
		if (lmi_cluster_poll_now(poll, ASSIGN_FRACTION +
					   (SPLIT_FRACTION - ASSIGN_FRACTION) * (double)j0 / n)) {
			rc = -ECANCELED;
			goto out;
		}
		if (!sub) {
			cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)k, (int)dim,
				    1.0f, reduced + j0 * dim, (int)dim, centres, (int)dim, 0.0f,
				    score, (int)k);
			struct assign a = { score, norm, k, j0, label };
			lm_parallel_for(m, threads, pass_argmax, &a);
			continue;
		}
		cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)q, (int)dim, 1.0f,
			    reduced + j0 * dim, (int)dim, basis, (int)dim, 0.0f, proj, (int)q);
		cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)m, (int)k, (int)q, 1.0f,
			    proj, (int)q, cq, (int)q, 0.0f, score, (int)k);
		struct refine a = { score, proj, reduced, centres, cperp, cperp + k, norm, k, q, dim, j0,
				    label };
		lm_parallel_for(m, threads, pass_argmax_refine, &a);
	}
	rc = 0;
out:
	free(score);
	free(basis);
	free(cq);
	free(proj);
	free(cperp);
	return rc;
}

int lm_cluster_assign(const float *reduced, size_t n, size_t dim, const float *centres, size_t k,
		      int threads, uint32_t *label)
{
	if (!k || !centres || (n && (!label || !reduced)) || k > UINT32_MAX || dim > INT_MAX ||
	    n >= ((size_t)1 << 32))
		return -EINVAL;
	double *norm = malloc((n ? n : 1) * sizeof(*norm));
	if (!norm)
		return -ENOMEM;
	for (size_t j = 0; j < n; j++) {
		norm[j] = col_norm(reduced + j * dim, dim);
		label[j] = 0;
	}
	int rc = n ? assign_centres(reduced, n, dim, centres, k, norm, threads, 0, label, NULL) : 0;
	free(norm);
	return rc;
}

/* Phase 1's centres: alpha_j = w'_j W' - rho_j . S = sum_k cost'({j, k}) / 2
 * (W' = sum w'), then the ks smallest exponential keys E_j / alpha_j, in
 * key order, into keys.  Returns how many (at most ks) or -ECANCELED. */
static long draw_centres(const float *reduced, size_t n, size_t dim, size_t ks, const double *S,
			 double W, uint64_t seed, int threads, double *norm, const double *anorm,
			 double *alpha, struct keyed *keys, struct poller *poll)
{
	struct pass p = { .reduced = reduced, .dim = dim, .n = n, .norm = norm, .anorm = anorm,
			  .S = S, .W = W, .alpha = alpha };
	if (lmi_cluster_polled_for(n, POLL_COLUMNS, threads, pass_alpha, &p, poll, NORM_FRACTION,
				   ASSIGN_FRACTION))
		return -ECANCELED;
	lm_rng r;
	lm_rng_seed(&r, seed, STREAM_CENTRES);
	size_t ncand = 0;
	for (size_t j = 0; j < n; j++) {
		double u = lm_rng_double(&r);
		if (alpha[j] > 0)
			keys[ncand++] = (struct keyed){ -log1p(-u) / alpha[j], (uint32_t)j };
	}
	size_t k = ncand < ks ? ncand : ks;
	lmi_cluster_select_smallest(keys, ncand, k);
	qsort(keys, k, sizeof(*keys), lmi_cluster_cmp_keyed);
	return (long)k;
}

/* Counting sort of the non-zero columns by label (of k), in column order,
 * into perm, and one segment per non-empty label; count: k + 1 zeros.
 * Returns the number of segments. */
static long tile_by_label(const uint32_t *label, const double *norm, size_t n, size_t k,
			  uint32_t *count, uint32_t *perm, struct seg *segs)
{
	long nseg = 0;
	for (size_t j = 0; j < n; j++)
		if (norm[j] > 0)
			count[label[j] + 1]++;
	for (size_t c = 0; c < k; c++) {
		if (count[c + 1])
			segs[nseg++] = (struct seg){ .start = count[c], .count = count[c + 1] };
		count[c + 1] += count[c];
	}
	for (size_t j = 0; j < n; j++)
		if (norm[j] > 0)
			perm[count[label[j]]++] = (uint32_t)j;
	return nseg;
}

/* Phase 1 for the non-zero columns: fills the start of perm and segs with
 * ks centres' clusters, returns the number of segments or a negative errno.
 * S, W: the sums of all columns and norms. */
long lmi_cluster_sample_phase(const float *reduced, size_t n, size_t dim, size_t ks,
			 const double *S, double W, uint64_t seed, int threads, double *norm,
			 const double *anorm, const double *pn, uint32_t *perm, struct seg *segs,
			 struct poller *poll, char *err, size_t errlen)
{
	double *alpha = malloc(n * sizeof(*alpha));
	struct keyed *keys = malloc(n * sizeof(*keys));
	uint32_t *label = calloc(n, sizeof(*label));
	uint32_t *count = NULL;
	float *centres = NULL;
	long ret = -ENOMEM, nseg = 0;
	if (!alpha || !keys || !label) {
		lm_seterr(err, errlen, "cluster: out of memory (n=%zu)", n);
		goto out;
	}

	long nk = draw_centres(reduced, n, dim, ks, S, W, seed, threads, norm, anorm, alpha, keys,
			       poll);
	if (nk < 0) {
		ret = nk;
		goto out;
	}
	size_t k = (size_t)nk;

	if (k >= 2) {
		centres = malloc(k * dim * sizeof(*centres));
		if (!centres) {
			lm_seterr(err, errlen, "cluster: out of memory (%zu centres)", k);
			goto out;
		}
		for (size_t c = 0; c < k; c++) {
			const float *x = reduced + (size_t)keys[c].idx * dim;
			double inv = 1.0 / anorm[keys[c].idx];
			for (size_t d = 0; d < dim; d++)
				centres[c * dim + d] = (float)(x[d] * inv);
		}
		int rc = assign_centres(reduced, n, dim, centres, k, norm, threads, seed, label,
					poll);
		if (rc == -ECANCELED) {
			ret = rc;
			goto out;
		}
		if (rc != 0) {
			lm_seterr(err, errlen, "cluster: out of memory (%zu centres)", k);
			goto out;
		}
	} else {
		k = 1; /* every label stays 0 */
	}

	count = calloc(k + 1, sizeof(*count));
	if (!count)
		goto out;
	nseg = tile_by_label(label, norm, n, k, count, perm, segs);
	struct seg_costs sc = { reduced, anorm, pn, dim, perm, segs };
	if (lmi_cluster_polled_for((size_t)nseg, POLL_SEGS, threads, lmi_cluster_pass_seg_costs, &sc, poll, SPLIT_FRACTION,
		       SPLIT_FRACTION)) {
		ret = -ECANCELED;
		goto out;
	}
	for (long s = 0; s < nseg; s++)
		if (isnan(segs[s].cost)) {
			lm_seterr(err, errlen, "cluster: out of memory");
			goto out;
		}
	ret = nseg;
out:
	free(alpha);
	free(keys);
	free(label);
	free(count);
	free(centres);
	return ret;
}

/* Whether a (n values, NULL: none) is finite and >= 0; else err names the
 * first bad value as name[j]. */
