/* mrcs_probe.c -- MRCS's light probe and its sketch (mrcs_probe.h): each
 * light's unshadowed light at its nearest gather points, mixed into the
 * clustering's light weights and sketched into MRCS_SKETCH_ROWS
 * pseudo-rows of the reduced matrix.
 *
 * The light probe, for what the rows cannot see, and why a sketch: see
 * lm_mrcs_probe_lights below.  Runs on the job's thread, the lights in
 * parallel (lm_parallel_for, joined before it returns); no state between
 * jobs. */
#include "mrcs_probe.h"
#include "kdtree.h"
#include "shade.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* The light probe's settings; the errors behind each: bench/TUNING.md. */
#define PROBE_NEIGHBOURS 256 /* gather points the light probe evaluates per light */
#define PROBE_LOCAL 1.0      /* kappa: the sketch's norm, in units of the probe's
			      * expected reduced norm */
#define PROBE_PIXELS 76800   /* gather points the probe chooses among (320x240;
			      * fewer is faster but less accurate) */
#define PROBE_SHARE 0.75     /* the probe's share of the lights' clustering weights */
#define PROBE_CHUNK 8192     /* lights the probe takes between progress reports */
#define PROBE_FINE 16        /* nearest probe points whose blocks are probed pixel
			      * by pixel (pass_probe) */
#define SKETCH_HASHES 4      /* buckets each probed pixel adds into (probe_add) */

/* The probe's gather points: the valid pixels on a grid of `step`, with a
 * kd-tree over their positions. */
struct probe_set {
	struct lm_gather *pts; /* tree index -> its gather point (a compact copy) */
	uint32_t *pix;         /* tree index -> its pixel */
	size_t nv;
	struct lm_kdtree *tree;
};

static void probe_set_free(struct probe_set *ps)
{
	lm_kdtree_destroy(ps->tree);
	free(ps->pts);
	free(ps->pix);
}

/* 0, or -ENOMEM (*ps freed).  A black image gives nv == 0 and no tree. */
static int probe_set_build(const struct lm_gbuffer *g, int step, struct probe_set *ps)
{
	size_t npix = (size_t)g->width * g->height;
	*ps = (struct probe_set){ 0 };
	ps->pts = malloc((npix ? npix : 1) * sizeof(*ps->pts));
	ps->pix = malloc((npix ? npix : 1) * sizeof(*ps->pix));
	if (!ps->pts || !ps->pix)
		goto oom;
	for (int y = 0; y < g->height; y += step)
		for (int x = 0; x < g->width; x += step) {
			size_t i = (size_t)y * g->width + x;
			if (!g->valid[i])
				continue;
			ps->pix[ps->nv] = (uint32_t)i;
			ps->pts[ps->nv++] = g->points[i];
		}
	/* The tree reads the positions out of the gather points (floats only,
	 * pos first). */
	_Static_assert(offsetof(struct lm_gather, pos) == 0 &&
			       sizeof(struct lm_gather) % sizeof(float) == 0,
		       "lm_gather as a float array");
	if (ps->nv && !(ps->tree = lm_kdtree_create((const float *)ps->pts, ps->nv,
						    sizeof(struct lm_gather) / sizeof(float))))
		goto oom;
	return 0;
oom:
	probe_set_free(ps);
	return -ENOMEM;
}

struct probe {
	const struct lm_vpl *vpls;
	const struct probe_set *set;
	const struct lm_gbuffer *g;
	int step;              /* of the set's grid */
	float dmin;
	const uint32_t *order; /* lights in the order to probe them */
	double *h;             /* out: h[v], the norm of light v's probed light */
	float *sketch;         /* NULL, or light v's sketch at sketch[v * stride] (3 D floats) */
	size_t stride, D;
	double w;              /* pixels each probe point stands for */
	double skscale;        /* of a sketch entry, per unit of sqrt(weight) */
};

/* The sketch's hash of (pixel, k): 64-bit multiply and xorshifts (splitmix64's
 * finaliser), so that nearby pixels get unrelated buckets and signs. */
static inline uint32_t sketch_hash(uint32_t pixel, uint32_t k)
{
	uint64_t z = ((uint64_t)pixel << 8 | k) * 0x9e3779b97f4a7c15ull;
	z ^= z >> 31;
	z *= 0xbf58476d1ce4e5b9ull;
	z ^= z >> 29;
	return (uint32_t)(z >> 32);
}

/* The k nearest points of ps to q into idx/d2, bounded by the previous
 * light's neighbours where there were k of them (*prev_m): all k lie
 * within max_i |q - x_i| of q, so the k nearest to q do too, and a search
 * bounded by that radius returns the same neighbours, faster (kdtree.h).
 * Consecutive lights are close on the Morton curve, so the bound is tight;
 * after a jump of the curve it is loose, and the search falls back to the
 * heap on its own. */
static size_t probe_knn(const struct probe_set *ps, const float q[3], size_t k, size_t *prev_m,
			uint32_t *idx, float *d2)
{
	size_t m = 0;
	if (*prev_m == k) {
		float b2 = 0;
		for (size_t i = 0; i < k; i++) {
			const float *x = ps->pts[idx[i]].pos;
			float dd[3] = { x[0] - q[0], x[1] - q[1], x[2] - q[2] };
			float e = lm_dot(dd, dd);
			b2 = e > b2 ? e : b2;
		}
		m = lm_kdtree_knn_within(ps->tree, q, k, b2 * (1.0f + 1e-4f), idx, d2);
	}
	if (m < k)
		m = lm_kdtree_knn(ps->tree, q, k, idx, d2);
	*prev_m = m;
	return m;
}

/* Adds light l's unshadowed contribution at gather point x (pixel pixel),
 * standing for w pixels, to *sq and to the sketch sk (NULL: none). */
static void probe_add(const struct probe *pr, const struct lm_vpl *l, const struct lm_gather *x,
		      uint32_t pixel, double w, double *sq, float *sk)
{
	float out[3], dir[3], dist;
	if (!lm_shade(x, l, pr->dmin, out, dir, &dist))
		return;
	*sq += w * ((double)out[0] * out[0] + (double)out[1] * out[1] + (double)out[2] * out[2]);
	if (!sk)
		return;
	float sc = (float)(pr->skscale * sqrt(w));
	for (uint32_t s = 0; s < SKETCH_HASHES; s++) {
		uint32_t hh = sketch_hash(pixel, s);
		float *e = sk + 3 * ((size_t)(hh >> 1) % pr->D);
		float sg = (hh & 1) ? sc : -sc;
		e[0] += sg * out[0];
		e[1] += sg * out[1];
		e[2] += sg * out[2];
	}
}

/* The k-th smallest of a[0 .. n) (1 <= k <= n), reordering a. */
static float kth_smallest(float *a, size_t n, size_t k)
{
	size_t lo = 0, hi = n - 1, t = k - 1;
	while (lo < hi) {
		float piv = a[lo + (hi - lo) / 2];
		size_t i = lo, j = hi;
		while (i <= j) {
			while (a[i] < piv)
				i++;
			while (a[j] > piv)
				j--;
			if (i <= j) {
				float x = a[i];
				a[i] = a[j];
				a[j] = x;
				i++;
				if (j == 0)
					break;
				j--;
			}
		}
		if (t <= j)
			hi = j;
		else if (t >= i)
			lo = i;
		else
			break;
	}
	return a[t];
}

/* Where a serial run of the chain from chain0 would stand on reaching
 * light v0 of the order: the neighbours of the last light before v0 that
 * queried (not directional) in idx/d2, and its count (probe_knn's
 * *prev_m; 0 when none queried).  The set is the one that light's own
 * query found (bounded or not, the same k nearest), so v0's bound, and
 * with it the order its neighbours come in and the sums probe_add forms,
 * are the serial run's: the sketch and the weights do not depend on where
 * lm_parallel_for cut the lights, that is on the thread count. */
static size_t probe_chain_resume(const struct probe *pr, size_t chain0, size_t v0,
				 uint32_t *idx, float *d2)
{
	for (size_t o = v0; o-- > chain0;) {
		const struct lm_vpl *l = &pr->vpls[pr->order[o]];
		if ((int)l->type != LM_VPL_DIRECTIONAL)
			return lm_kdtree_knn(pr->set->tree, l->pos, PROBE_NEIGHBOURS, idx, d2);
	}
	return 0;
}

/* Lights v0 .. v1 of the order, continuing the chain of bounds that
 * starts at chain0 (probe_knn, probe_chain_resume). */
static void pass_probe(struct probe *pr, size_t chain0, size_t v0, size_t v1)
{
	const struct probe_set *ps = pr->set;
	const struct lm_gbuffer *g = pr->g;
	uint32_t idx[PROBE_NEIGHBOURS];
	float d2[PROBE_NEIGHBOURS], tmp[PROBE_NEIGHBOURS];
	size_t prev_m = probe_chain_resume(pr, chain0, v0, idx, d2);
	for (size_t o = v0; o < v1; o++) {
		size_t v = pr->order[o];
		const struct lm_vpl *l = &pr->vpls[v];
		double sq = 0;
		float *sk = pr->sketch ? pr->sketch + v * pr->stride : NULL;
		if ((int)l->type != LM_VPL_DIRECTIONAL) {
			size_t m = probe_knn(ps, l->pos, PROBE_NEIGHBOURS, &prev_m, idx, d2);
			/* The PROBE_FINE nearest grid points stand for their whole
			 * step x step blocks, pixel by pixel; the rest for
			 * themselves. */
			float r2 = -1.0f;
			if (pr->step > 1 && m > 0) {
				memcpy(tmp, d2, m * sizeof(*tmp));
				r2 = kth_smallest(tmp, m, m < PROBE_FINE ? m : PROBE_FINE);
			}
			for (size_t k = 0; k < m; k++) {
				uint32_t p0 = ps->pix[idx[k]];
				if (d2[k] > r2) {
					probe_add(pr, l, &ps->pts[idx[k]], p0, pr->w, &sq, sk);
					continue;
				}
				int x0 = (int)(p0 % (uint32_t)g->width), y0 = (int)(p0 / (uint32_t)g->width);
				int x1 = x0 + pr->step < g->width ? x0 + pr->step : g->width;
				int y1 = y0 + pr->step < g->height ? y0 + pr->step : g->height;
				int b = 0;
				for (int y = y0; y < y1; y++)
					for (int x = x0; x < x1; x++)
						b += g->valid[(size_t)y * g->width + x] != 0;
				for (int y = y0; y < y1; y++)
					for (int x = x0; x < x1; x++) {
						size_t i = (size_t)y * g->width + x;
						if (g->valid[i])
							probe_add(pr, l, &g->points[i], (uint32_t)i,
								  pr->w / b, &sq, sk);
					}
			}
		}
		pr->h[v] = sqrt(sq);
	}
}

/* pass_probe over lights off .. off + n of the Morton order, one chain
 * of bounds from off on. */
struct probe_chunk {
	struct probe *pr;
	size_t off;
};

static void pass_probe_chunk(void *ctx, size_t b, size_t e)
{
	const struct probe_chunk *c = ctx;
	pass_probe(c->pr, c->off, c->off + b, c->off + e);
}

/* The light probe, for what the rows cannot see: a light whose light is
 * local (a VPL close to a surface, a lamp in a recess) lights pixels no
 * sampled row hits, so its reduced column is zero or small and it is drawn
 * with a tiny probability and a huge weight (splotches), or shares a
 * cluster with lights that light other pixels.  Its strongest pixels are
 * the gather points nearest to it, so its unshadowed contributions (no
 * rays) there measure that local part: at its PROBE_NEIGHBOURS nearest
 * points of a grid of about PROBE_PIXELS pixels (none for directional
 * lights), where the PROBE_FINE nearest of them stand for every pixel of
 * their grid block.  The grid covers a wide neighbourhood for little work;
 * the blocks resolve what is closest, where a lamp in a joint lights one
 * or two pixels from centimetres, which a grid point sees one time in
 * four (the grid alone, every pixel, and the blocks compared:
 * bench/TUNING.md).
 *
 * The clustering's light weights (cluster.h's `power`: the prior, the
 * strata and the draws of the zero-norm columns) become
 *     power'_j = sum P ((1 - s) P_j / sum P + s h_j / sum h),  s = PROBE_SHARE,
 * h_j the norm of those contributions, each weighted by the pixels its
 * point stands for; every light keeps a share of its power, so every
 * light that may contribute can still be drawn: the estimate stays
 * unbiased whatever h is.
 *
 * The local part goes into the reduced matrix itself, as MRCS_SKETCH_ROWS
 * pseudo-rows (3 channels each) after the R real ones: light j's
 * contribution at a probe point is added, with a random sign, into
 * SKETCH_HASHES of them chosen by hashing the point's pixel (a sparse
 * random projection, the count sketch), scaled so that the sketch's norm
 * is on average kappa (PROBE_LOCAL) times the norm R rows would see of
 * those contributions.  Dot products survive the projection on average:
 * two lights that light the same pixels (a lamp and the bounces in its
 * joint) get parallel sketches and may share a cluster; two that light
 * different pixels (lamps in different joints, which no row sees) get
 * nearly orthogonal ones, so clustering them together costs about what
 * mixing their true columns would, and the clustering splits them.  The
 * earlier local part, a private component orthogonal to every other
 * column (cluster.h's local_j), could not tell the two cases apart.  The
 * clustering, the representatives and their weights see the sketch as
 * rows like any other, so the estimate stays unbiased (what the sketch
 * gained, and what it costs in memory: bench/TUNING.md). */
int lm_mrcs_probe_lights(struct lmi_job *j, size_t R, float *power, float *sketch, size_t stride,
			 size_t D, double frac0, double span)
{
	const struct lm_gbuffer *g = j->gbuf;
	const struct lm_vpl_set *vs = j->vset;
	size_t n = vs->count, npix = (size_t)g->width * g->height;
	struct probe_set coarse = { 0 };
	double *h = calloc(n ? n : 1, sizeof(*h));
	uint32_t *order = malloc((n ? n : 1) * sizeof(*order));
	int rc = -ENOMEM;
	if (!h || !order || lm_vpl_spatial_order(vs, order) != 0)
		goto out;
	/* Every step-th pixel in x and y, so the probe sees about as many
	 * gather points at any image size (its neighbours cover the same part
	 * of the image) and costs about as much. */
	int step = (int)lround(sqrt((double)npix / PROBE_PIXELS));
	if (step < 1)
		step = 1;
	if (probe_set_build(g, step, &coarse) != 0)
		goto out;
	rc = 0;
	if (!coarse.nv)
		goto out;
	/* Lights along a Morton curve: consecutive queries touch the same part
	 * of the tree and the same gather points, and each bounds the next
	 * (probe_knn; timings: bench/TUNING.md). */
	struct probe pr = { vs->vpls, &coarse, g, step, j->params->dmin, order, h, sketch, stride, D,
			    (double)npix / coarse.nv,
			    PROBE_LOCAL * sqrt((double)R / npix) / sqrt((double)SKETCH_HASHES) };
	/* In chunks of lights, reporting between them: the job's progress
	 * moves and a cancel is heard within a chunk (tens of ms). */
	for (size_t o0 = 0; o0 < n; o0 += PROBE_CHUNK) {
		struct probe_chunk pc = { &pr, o0 };
		lm_parallel_for(n - o0 < PROBE_CHUNK ? n - o0 : PROBE_CHUNK, j->params->threads,
				pass_probe_chunk, &pc);
		if ((rc = lmi_job_report(j, "clustering",
					frac0 + span * (double)(n - o0 < PROBE_CHUNK ? n : o0 + PROBE_CHUNK) /
							n)) != 0)
			goto out;
	}
	double hs = 0, ps = 0;
	for (size_t v = 0; v < n; v++) {
		hs += h[v];
		ps += power[v];
	}
	if (hs > 0 && isfinite(hs) && ps > 0)
		for (size_t v = 0; v < n; v++)
			power[v] = (float)(ps * ((1 - PROBE_SHARE) * power[v] / ps +
						 PROBE_SHARE * h[v] / hs));
out:
	probe_set_free(&coarse);
	free(order);
	free(h);
	return rc;
}

struct zero_sketch {
	float *reduced;
	size_t dim, from;
};

static void pass_zero_sketch(void *ctx, size_t c0, size_t c1)
{
	const struct zero_sketch *z = ctx;
	for (size_t c = c0; c < c1; c++)
		memset(z->reduced + c * z->dim + z->from, 0, (z->dim - z->from) * sizeof(float));
}
void lm_mrcs_probe_zero_sketch(float *reduced, size_t n, size_t dim, size_t from, int threads)
{
	struct zero_sketch zs = { reduced, dim, from };
	lm_parallel_for(n, threads, pass_zero_sketch, &zs);
}
