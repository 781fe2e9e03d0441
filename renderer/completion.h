/* completion.h -- the low-rank recovery of matrix completion (the method
 * is method_completion.c): a basis from rows known whole, and every other
 * row completed from a few of its entries.
 *
 * A slice's visibility matrix (gather points x representatives) is close
 * to low rank: neighbouring points see the lights alike.  B rows traced
 * whole span its row space; their SVD (LAPACK dgesvd, through OpenBLAS)
 * keeps the right singular vectors above tol times the largest (rank k),
 * and a row of which m >= k entries are known is the least-squares
 * combination of those vectors through its known entries (LAPACK dposv on
 * the k x k normal equations, a ridge of 1e-9 times their trace).  Exact
 * (to rounding) when the matrix has rank <= k and the basis rows span it:
 * tests/test_completion.c. */
#ifndef LM_COMPLETION_H
#define LM_COMPLETION_H

#include <stddef.h>
#include <stdint.h>

/* rows: B x K, row-major.  Writes the kept right singular vectors as K x k
 * row-major into vt (room for K * min(B, K)), their singular values into
 * sv (room for min(B, K); may be NULL), and *k.  tol: relative to the
 * largest singular value (a zero matrix gives k = 0).  0, -EINVAL, -ENOMEM,
 * -EIO (the SVD did not converge). */
int lm_completion_basis(const double *rows, size_t B, size_t K, double tol, double *vt,
			double *sv, int *k);

/* The coefficients coef[0..k) of the row whose entries cols[0..m) are
 * vals[0..m): argmin |vt[cols] coef - vals|^2 (+ the ridge).  scratch has
 * room for k * (k + 1) doubles.  0, or -EIO where the system is singular
 * (coef then 0). */
int lm_completion_row(const double *vt, int k, const uint32_t *cols, const double *vals,
		      size_t m, double *coef, double *scratch);

/* The row's prediction at column c: vt[c] . coef. */
static inline double lm_completion_at(const double *vt, int k, uint32_t c, const double *coef)
{
	double s = 0;
	for (int r = 0; r < k; r++)
		s += vt[(size_t)c * k + r] * coef[r];
	return s;
}

#endif
