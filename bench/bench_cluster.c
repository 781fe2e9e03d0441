/* bench_cluster.c -- time of the MRCS clustering core on synthetic low-rank
 * data: n columns x R rows (dim 3R) into k clusters, median of 3 runs, per
 * phase (sampling + assignment, splitting, representatives).
 *
 * Usage: bench_cluster [n [rows [clusters [threads]]]]   (100000 300 900 0)
 * OpenBLAS threads follow the environment, as in the renderer. */
#include "cli_args.h"
#include "cluster.h"
#include "util.h"

#include <cblas.h>
#include <stdio.h>
#include <stdlib.h>

#define RUNS 3
#define RANK 8

/* [N [ROWS [CLUSTERS [THREADS]]]], by the option table (cli_args.h) with
 * params.h's ranges.  Returns 0, 1 (--help: exit 0) or 2 (printed). */
static int bench_args(int argc, char **argv, size_t *n, size_t *rows, size_t *k, int *threads)
{
	const struct lm_cli_opt opts[] = {
		{ "N", LM_CLI_SIZE, 0, 0, n, "vpls", NULL, "columns (VPLs)" },
		{ "ROWS", LM_CLI_SIZE, 0, 0, rows, "rows", NULL, NULL },
		{ "CLUSTERS", LM_CLI_SIZE, 0, 0, k, "clusters", NULL, NULL },
		{ "THREADS", LM_CLI_INT, 0, 64, threads, NULL, NULL, "0: the default" },
	};
	const struct lm_cli_program pg = { "bench_cluster", "[N [ROWS [CLUSTERS [THREADS]]]]",
					   opts, sizeof(opts) / sizeof(opts[0]), NULL };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	return rc < 0 ? 2 : rc;
}

/* Low rank plus noise: column j = s_j * U v_j + noise, 2% unseen. */
static void make_data(size_t n, size_t dim, float *red, float *U, float *V, float *power)
{
	lm_rng g;
	lm_rng_seed(&g, 12345, 0);
	for (size_t i = 0; i < dim * RANK; i++) {
		float u = lm_rng_float(&g);
		U[i] = u * u;
	}
	for (size_t j = 0; j < n; j++) {
		float s = 0.2f + lm_rng_float(&g) * lm_rng_float(&g) * 5;
		power[j] = s;
		for (int f = 0; f < RANK; f++)
			V[j * RANK + f] = s * lm_rng_float(&g) * lm_rng_float(&g);
	}
	cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, (int)n, (int)dim, RANK, 1.0f, V, RANK,
		    U, RANK, 0.0f, red, (int)dim);
	for (size_t j = 0; j < n; j++) {
		float *x = red + j * dim;
		if (lm_rng_below(&g, 50) == 0) {
			for (size_t d = 0; d < dim; d++)
				x[d] = 0;
			continue;
		}
		for (size_t d = 0; d < dim; d++)
			x[d] += 0.05f * power[j] * lm_rng_float(&g);
	}
}

int main(int argc, char **argv)
{
	size_t n = 100000, rows = 300, k = 900;
	int threads = 0;
	int arc = bench_args(argc, argv, &n, &rows, &k, &threads);
	if (arc)
		return arc == 1 ? 0 : arc;
	size_t dim = 3 * rows;
	float *red = malloc(n * dim * sizeof(float));
	float *U = malloc(dim * RANK * sizeof(float)), *V = malloc(n * RANK * sizeof(float));
	float *power = malloc(n * sizeof(float));
	uint32_t *rep = malloc(k * sizeof(uint32_t));
	float *weight = malloc(k * sizeof(float));
	if (!red || !U || !V || !power || !rep || !weight) {
		fprintf(stderr, "bench_cluster: out of memory\n");
		return 1;
	}
	double t0 = lm_now();
	make_data(n, dim, red, U, V, power);
	printf("bench_cluster: n=%zu rows=%zu (dim %zu) clusters=%zu threads=%d (%d default); "
	       "data made in %.2f s\n", n, rows, dim, k, threads, lm_default_threads(), lm_now() - t0);
	printf("  %s, %d BLAS threads\n", openblas_get_config(), openblas_get_num_threads());

	double ts[RUNS], tsp[RUNS], tr[RUNS], tt[RUNS];
	for (int r = 0; r < RUNS; r++) {
		struct lm_clustering c = LM_CLUSTERING_INIT;
		char err[256] = "";
		double a = lm_now();
		int rc = lm_cluster_mrcs(red, n, dim, k, power, 100 + r, threads, &c, err, sizeof(err));
		double b = lm_now();
		if (rc) {
			fprintf(stderr, "bench_cluster: %s\n", err);
			return 1;
		}
		rc = lm_cluster_representatives(&c, red, dim, power, 200 + r, rep, weight);
		double e = lm_now();
		if (rc) {
			fprintf(stderr, "bench_cluster: representatives: %d\n", rc);
			return 1;
		}
		ts[r] = c.time_sample;
		tsp[r] = c.time_split;
		tr[r] = e - b;
		tt[r] = e - a;
		printf("  run %d: sampling+assignment %.3f s, splitting (phases 2-4) %.3f s, "
		       "representatives %.4f s, total %.3f s (%zu clusters: %zu sampled, %zu splits, "
		       "%zu median, %zu merge-and-splits, %zu sweeps moving %zu columns; cost %.4g -> "
		       "%.4g)\n",
		       r, ts[r], tsp[r], tr[r], tt[r], c.nclusters, c.nsampled,
		       c.ntrace - 1 - c.nmerged - c.nsweeps, c.nmedian, c.nmerged, c.nsweeps, c.nmoved,
		       c.trace[0], c.total_cost);
		lm_clustering_release(&c);
	}
	printf("median: sampling+assignment %.3f s, splitting %.3f s, representatives %.4f s, "
	       "total %.3f s\n", lm_sort_median(ts, RUNS), lm_sort_median(tsp, RUNS),
	       lm_sort_median(tr, RUNS), lm_sort_median(tt, RUNS));
	free(red);
	free(U);
	free(V);
	free(power);
	free(rep);
	free(weight);
	return 0;
}
