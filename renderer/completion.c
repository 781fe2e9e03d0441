/* completion.c -- the low-rank recovery; see completion.h. */
#include "completion.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

/* LAPACK through OpenBLAS (already linked): the Fortran entry points. */
void dgesvd_(const char *jobu, const char *jobvt, const int *m, const int *n, double *a,
	     const int *lda, double *s, double *u, const int *ldu, double *vt, const int *ldvt,
	     double *work, const int *lwork, int *info);
void dposv_(const char *uplo, const int *n, const int *nrhs, double *a, const int *lda,
	    double *b, const int *ldb, int *info);

int lm_completion_basis(const double *rows, size_t B, size_t K, double tol, double *vt,
			double *sv, int *k)
{
	*k = 0;
	if (!rows || !vt || !B || !K || B > 1u << 20 || K > 1u << 24)
		return -EINVAL;
	int m = (int)B, n = (int)K, mn = m < n ? m : n, info = 0, lwork = -1;
	/* Column-major m x n: the transpose of rows read as n x m. */
	double *a = malloc((size_t)m * n * sizeof(double)), *s = malloc((size_t)mn * sizeof(double));
	double *v = malloc((size_t)mn * n * sizeof(double)), q = 0, *work = NULL;
	int rc = -ENOMEM;
	if (!a || !s || !v)
		goto out;
	for (size_t i = 0; i < B; i++)
		for (size_t c = 0; c < K; c++)
			a[c * B + i] = rows[i * K + c];
	dgesvd_("N", "S", &m, &n, a, &m, s, NULL, &m, v, &mn, &q, &lwork, &info);
	lwork = (int)q + 1;
	if (!(work = malloc((size_t)lwork * sizeof(double))))
		goto out;
	dgesvd_("N", "S", &m, &n, a, &m, s, NULL, &m, v, &mn, work, &lwork, &info);
	if (info != 0) {
		rc = -EIO;
		goto out;
	}
	int kk = 0;
	while (kk < mn && s[kk] > 0 && s[kk] >= tol * s[0])
		kk++;
	/* v is mn x n column-major: v[r + c * mn] is vector r at column c. */
	for (size_t c = 0; c < K; c++)
		for (int r = 0; r < kk; r++)
			vt[c * kk + r] = v[(size_t)r + c * mn];
	if (sv)
		memcpy(sv, s, (size_t)mn * sizeof(double));
	*k = kk;
	rc = 0;
out:
	free(a);
	free(s);
	free(v);
	free(work);
	return rc;
}

int lm_completion_row(const double *vt, int k, const uint32_t *cols, const double *vals,
		      size_t m, double *coef, double *scratch)
{
	double *g = scratch, tr = 0;
	memset(coef, 0, (size_t)k * sizeof(double));
	if (k <= 0)
		return 0;
	memset(g, 0, (size_t)k * k * sizeof(double));
	for (size_t e = 0; e < m; e++) {
		const double *x = &vt[(size_t)cols[e] * k];
		for (int r = 0; r < k; r++) {
			coef[r] += x[r] * vals[e];
			for (int t = r; t < k; t++) /* upper triangle, column-major: g[r + t k] */
				g[r + (size_t)t * k] += x[r] * x[t];
		}
	}
	for (int r = 0; r < k; r++)
		tr += g[r + (size_t)r * k];
	double ridge = 1e-9 * (tr > 0 ? tr : 1);
	for (int r = 0; r < k; r++)
		g[r + (size_t)r * k] += ridge;
	int n = k, one = 1, info = 0;
	dposv_("U", &n, &one, g, &n, coef, &n, &info);
	if (info != 0) {
		memset(coef, 0, (size_t)k * sizeof(double));
		return -EIO;
	}
	return 0;
}
