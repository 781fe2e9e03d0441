/* bench_rays.c -- how far the oracle's shadow rays are from Embree's best
 * rate on this CPU, for the exact rays of a scene's columns and rows.
 *
 * Usage: bench_rays [SCENE] [--width W] [--height H] [--spp S] [--vpls N]
 *                   [--columns C] [--rows R] [--runs K] [--quick] [--all]
 *                   [--oracle-only]
 *        (defaults: temple, 640x480, spp 4, 100000 VPLs, 32 columns,
 *        16 rows, 3 runs; --quick: 160x120, 10000 VPLs, 1 run)
 *
 * DESIGN: the rays are the ones the ray oracle traces: for a column, one
 * random VPL against every valid gather point that lm_shade lights (in
 * point order, so runs of 8 are the neighbouring pixels the oracle packs
 * into one packet); for a row, one random gather point against every VPL
 * it lights (in VPL order).  They are stored once (SoA) and replayed
 * through a BVH of each build quality, robust or not, in every way
 * Embree 3 offers: rtcOccluded1, 4/8/16-wide packets of consecutive rays,
 * the stream API (rtcOccluded1M, AoS, and rtcOccludedNp, SoA) with the
 * COHERENT and INCOHERENT context flags, and in three orders (as traced,
 * shuffled, and sorted by direction then origin).  Every replay counts the
 * blocked rays: the modes of one BVH must agree but for rays through edges
 * that packet and single-ray traversal round differently (a note names
 * them; over 1 in 100,000 exits 1), and robust against fast differs only
 * by such rays too.
 * Rates are rays per CPU second of the process (CLOCK_PROCESS_CPUTIME_ID,
 * all threads), medians over the runs: on a loaded shared machine the
 * wall time is not the cost.  Then the oracle itself (lm_oracle_add_columns,
 * lm_oracle_rows) traces the same VPLs and pixels, and its rate is given
 * against the best replay of the same rays.  Results are one line per
 * measurement and a closing summary; figures: bench/TUNING.md, "Ray rate".
 */
#include "bvh.h"
#include "cli_args.h"
#include "gbuffer.h"
#include "oracle.h"
#include "scene.h"
#include "shade.h"
#include "util.h"
#include "vpl.h"

#include <embree3/rtcore.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define SHORTEN 1e-4f /* as the ray oracle: tfar = dist * (1 - 1e-4) */
#define BLOCK 4096    /* rays a parallel chunk hands to one call sequence */

struct rays {
	size_t n;
	float *ox, *oy, *oz, *dx, *dy, *dz, *tf;
};

static double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void rays_alloc(struct rays *r, size_t cap)
{
	float **f[] = { &r->ox, &r->oy, &r->oz, &r->dx, &r->dy, &r->dz, &r->tf };
	r->n = 0;
	for (size_t i = 0; i < sizeof(f) / sizeof(f[0]); i++) {
		*f[i] = malloc((cap ? cap : 1) * sizeof(float));
		if (!*f[i]) {
			fprintf(stderr, "bench_rays: out of memory (%zu rays)\n", cap);
			exit(1);
		}
	}
}

static void rays_free(struct rays *r)
{
	free(r->ox), free(r->oy), free(r->oz), free(r->dx), free(r->dy), free(r->dz), free(r->tf);
}

static void rays_push(struct rays *r, const float o[3], const float d[3], float dist)
{
	size_t i = r->n++;
	r->ox[i] = o[0], r->oy[i] = o[1], r->oz[i] = o[2];
	r->dx[i] = d[0], r->dy[i] = d[1], r->dz[i] = d[2];
	r->tf[i] = isinf(dist) ? INFINITY : dist * (1.0f - SHORTEN);
}

/* r reordered by perm (perm[i]: the old index of new ray i). */
static void rays_permute(struct rays *r, const uint32_t *perm)
{
	float **f[] = { &r->ox, &r->oy, &r->oz, &r->dx, &r->dy, &r->dz, &r->tf };
	for (size_t a = 0; a < sizeof(f) / sizeof(f[0]); a++) {
		float *old = *f[a], *nw = malloc((r->n ? r->n : 1) * sizeof(float));
		if (!nw) {
			fprintf(stderr, "bench_rays: out of memory\n");
			exit(1);
		}
		for (size_t i = 0; i < r->n; i++)
			nw[i] = old[perm[i]];
		free(old);
		*f[a] = nw;
	}
}

/* ---- the BVHs ---- */

struct bvh {
	RTCDevice dev;
	RTCScene scene;
	double build_cpu;
};

static const char *quality_name[] = { "LOW", "MEDIUM", "HIGH" };
static const enum RTCBuildQuality quality_val[] = { RTC_BUILD_QUALITY_LOW,
						    RTC_BUILD_QUALITY_MEDIUM,
						    RTC_BUILD_QUALITY_HIGH };

static int bvh_build(struct bvh *b, RTCDevice dev, const struct lm_scene *s, int q, int robust)
{
	b->dev = dev;
	double t0 = cpu_now();
	RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
	float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
					   3 * sizeof(float), s->nverts);
	unsigned *ix = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
					       3 * sizeof(unsigned), s->ntris);
	if (!v || !ix)
		return -1;
	memcpy(v, s->positions, s->nverts * 3 * sizeof(float));
	memcpy(ix, s->indices, s->ntris * 3 * sizeof(unsigned));
	rtcSetGeometryBuildQuality(g, quality_val[q]);
	rtcCommitGeometry(g);
	b->scene = rtcNewScene(dev);
	if (robust)
		rtcSetSceneFlags(b->scene, RTC_SCENE_FLAG_ROBUST);
	rtcSetSceneBuildQuality(b->scene, quality_val[q]);
	rtcAttachGeometry(b->scene, g);
	rtcReleaseGeometry(g);
	rtcCommitScene(b->scene);
	b->build_cpu = cpu_now() - t0;
	return rtcGetDeviceError(dev) == RTC_ERROR_NONE ? 0 : -1;
}

/* ---- the replays ---- */

enum mode { M_1, M_P4, M_P8, M_P16, M_1M_COH, M_1M_INC, M_NP_COH, M_NP_INC, M_COUNT };
static const char *mode_name[] = { "occluded1", "packet4", "packet8", "packet16",
				   "stream1M coherent", "stream1M incoherent",
				   "streamNp coherent", "streamNp incoherent" };

struct replay {
	const struct rays *r;
	RTCScene scene;
	enum mode mode;
	size_t *blocked; /* one counter per block */
};

static void fill_ray(struct RTCRay *ray, const struct rays *r, size_t i)
{
	ray->org_x = r->ox[i], ray->org_y = r->oy[i], ray->org_z = r->oz[i];
	ray->dir_x = r->dx[i], ray->dir_y = r->dy[i], ray->dir_z = r->dz[i];
	ray->tnear = 0.0f, ray->tfar = r->tf[i], ray->time = 0.0f;
	ray->mask = 0xffffffffu, ray->id = (unsigned)i, ray->flags = 0;
}

/* Packets of width W: the same layout for RTCRay4/8/16 (SoA of W). */
#define PACKET_BODY(W, TYPE, FN)                                                         \
	do {                                                                             \
		struct TYPE p;                                                           \
		int valid[W];                                                            \
		for (size_t i0 = b0; i0 < b1; i0 += W) {                                 \
			for (int k = 0; k < W; k++) {                                    \
				size_t i = i0 + k;                                       \
				int on = i < b1;                                         \
				valid[k] = on ? -1 : 0;                                  \
				p.org_x[k] = on ? r->ox[i] : 0, p.org_y[k] = on ? r->oy[i] : 0; \
				p.org_z[k] = on ? r->oz[i] : 0, p.dir_x[k] = on ? r->dx[i] : 0; \
				p.dir_y[k] = on ? r->dy[i] : 0, p.dir_z[k] = on ? r->dz[i] : 1; \
				p.tnear[k] = 0, p.tfar[k] = on ? r->tf[i] : 0;           \
				p.time[k] = 0, p.mask[k] = 0xffffffffu, p.id[k] = 0, p.flags[k] = 0; \
			}                                                                \
			FN(valid, rp->scene, &ctx, &p);                                   \
			for (int k = 0; k < W; k++)                                      \
				nb += valid[k] && p.tfar[k] == -INFINITY;                \
		}                                                                        \
	} while (0)

static void replay_chunk(void *ctx_, size_t begin, size_t end)
{
	const struct replay *rp = ctx_;
	const struct rays *r = rp->r;
	struct RTCIntersectContext ctx;
	static _Thread_local struct RTCRay aos[BLOCK];
	static _Thread_local float tfar[BLOCK], zero[BLOCK], tnear0[BLOCK];
	static _Thread_local unsigned mask[BLOCK], ids[BLOCK], flags[BLOCK];
	for (size_t blk = begin; blk < end; blk++) {
		size_t b0 = blk * BLOCK, b1 = b0 + BLOCK < r->n ? b0 + BLOCK : r->n, nb = 0;
		rtcInitIntersectContext(&ctx);
		switch (rp->mode) {
		case M_1:
			for (size_t i = b0; i < b1; i++) {
				struct RTCRay ray;
				fill_ray(&ray, r, i);
				rtcOccluded1(rp->scene, &ctx, &ray);
				nb += ray.tfar == -INFINITY;
			}
			break;
		case M_P4:
			ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
			PACKET_BODY(4, RTCRay4, rtcOccluded4);
			break;
		case M_P8:
			ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
			PACKET_BODY(8, RTCRay8, rtcOccluded8);
			break;
		case M_P16:
			ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
			PACKET_BODY(16, RTCRay16, rtcOccluded16);
			break;
		case M_1M_COH:
		case M_1M_INC:
			ctx.flags = rp->mode == M_1M_COH ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT
							 : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
			for (size_t i = b0; i < b1; i++)
				fill_ray(&aos[i - b0], r, i);
			rtcOccluded1M(rp->scene, &ctx, aos, (unsigned)(b1 - b0), sizeof(struct RTCRay));
			for (size_t i = 0; i < b1 - b0; i++)
				nb += aos[i].tfar == -INFINITY;
			break;
		case M_NP_COH:
		case M_NP_INC: {
			ctx.flags = rp->mode == M_NP_COH ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT
							 : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
			memcpy(tfar, r->tf + b0, (b1 - b0) * sizeof(float));
			for (size_t i = 0; i < b1 - b0; i++)
				mask[i] = 0xffffffffu;
			struct RTCRayNp np = {
				.org_x = r->ox + b0, .org_y = r->oy + b0, .org_z = r->oz + b0,
				.dir_x = r->dx + b0, .dir_y = r->dy + b0, .dir_z = r->dz + b0,
				.tnear = tnear0, .tfar = tfar, .time = zero, .mask = mask,
				.id = ids, .flags = flags,
			};
			rtcOccludedNp(rp->scene, &ctx, &np, (unsigned)(b1 - b0));
			for (size_t i = 0; i < b1 - b0; i++)
				nb += tfar[i] == -INFINITY;
			break;
		}
		default:
			break;
		}
		rp->blocked[blk] = nb;
	}
}

/* Replays r through scene in mode; returns the median CPU seconds over
 * runs and stores the blocked count in *blocked. */
static double replay(const struct rays *r, RTCScene scene, enum mode mode, int runs,
		     size_t *blocked)
{
	size_t nblk = (r->n + BLOCK - 1) / BLOCK;
	size_t *cnt = calloc(nblk ? nblk : 1, sizeof(size_t));
	double t[16];
	struct replay rp = { r, scene, mode, cnt };
	for (int k = 0; k < runs; k++) {
		double t0 = cpu_now();
		lm_parallel_for(nblk, 0, replay_chunk, &rp);
		t[k] = cpu_now() - t0;
	}
	size_t nb = 0;
	for (size_t i = 0; i < nblk; i++)
		nb += cnt[i];
	*blocked = nb;
	free(cnt);
	return lm_sort_median(t, runs);
}

/* ---- the ray sets ---- */

static uint32_t pick_vpl(const struct lm_vpl_set *v, lm_rng *rng)
{
	return lm_rng_below(rng, (uint32_t)v->count);
}

static uint32_t pick_point(const struct lm_gbuffer *g, lm_rng *rng)
{
	for (;;) {
		uint32_t i = lm_rng_below(rng, (uint32_t)g->count);
		if (g->valid[i])
			return i;
	}
}

/* 30-bit key: direction octant-folded to a 32x32 grid, then origin. */
static uint64_t dir_key(const struct rays *r, size_t i, const float lo[3], const float ext[3])
{
	float d[3] = { r->dx[i], r->dy[i], r->dz[i] };
	float l1 = fabsf(d[0]) + fabsf(d[1]) + fabsf(d[2]);
	float u = d[0] / l1, v = d[1] / l1;
	if (d[2] < 0) {
		float uu = (1 - fabsf(v)) * (u >= 0 ? 1 : -1), vv = (1 - fabsf(u)) * (v >= 0 ? 1 : -1);
		u = uu, v = vv;
	}
	uint32_t du = (uint32_t)fminf(31, fmaxf(0, (u * 0.5f + 0.5f) * 32));
	uint32_t dv = (uint32_t)fminf(31, fmaxf(0, (v * 0.5f + 0.5f) * 32));
	float p[3] = { r->ox[i], r->oy[i], r->oz[i] };
	return ((uint64_t)(du << 5 | dv) << 30) | lm_morton3(p, lo, ext);
}

struct keyed { uint64_t key; uint32_t idx; };
static int keyed_cmp(const void *a, const void *b)
{
	const struct keyed *x = a, *y = b;
	return x->key < y->key ? -1 : x->key > y->key ? 1 : (x->idx > y->idx) - (x->idx < y->idx);
}

/* order 0: as traced; 1: shuffled; 2: sorted by direction then origin. */
static struct rays reorder(const struct rays *src, int order, const struct lm_scene *s)
{
	struct rays r;
	rays_alloc(&r, src->n);
	r.n = src->n;
	memcpy(r.ox, src->ox, r.n * 4), memcpy(r.oy, src->oy, r.n * 4), memcpy(r.oz, src->oz, r.n * 4);
	memcpy(r.dx, src->dx, r.n * 4), memcpy(r.dy, src->dy, r.n * 4), memcpy(r.dz, src->dz, r.n * 4);
	memcpy(r.tf, src->tf, r.n * 4);
	if (order == 0)
		return r;
	uint32_t *perm = malloc((r.n ? r.n : 1) * sizeof(uint32_t));
	if (order == 1) {
		lm_rng rng;
		lm_rng_seed(&rng, 7, 0);
		for (size_t i = 0; i < r.n; i++)
			perm[i] = (uint32_t)i;
		for (size_t i = r.n; i > 1; i--) {
			uint32_t j = lm_rng_below(&rng, (uint32_t)i), t = perm[i - 1];
			perm[i - 1] = perm[j], perm[j] = t;
		}
	} else {
		float lo[3], ext[3];
		for (int a = 0; a < 3; a++)
			lo[a] = s->bounds_min[a], ext[a] = fmaxf(1e-6f, s->bounds_max[a] - s->bounds_min[a]);
		struct keyed *k = malloc((r.n ? r.n : 1) * sizeof(*k));
		for (size_t i = 0; i < r.n; i++)
			k[i].key = dir_key(&r, i, lo, ext), k[i].idx = (uint32_t)i;
		qsort(k, r.n, sizeof(*k), keyed_cmp);
		for (size_t i = 0; i < r.n; i++)
			perm[i] = k[i].idx;
		free(k);
	}
	rays_permute(&r, perm);
	free(perm);
	return r;
}

static const char *order_name[] = { "as traced", "shuffled", "sorted" };

struct best {
	double rate, traced; /* the best over everything, and over the rays as traced */
	char what[128], what_traced[128];
};

static void measure_set(const char *label, const struct rays *traced, const struct lm_scene *s,
			struct bvh *bv, int nbvh, int runs, int modes_all_bvh, struct best *best)
{
	best->rate = best->traced = 0;
	for (int order = 0; order < 3; order++) {
		struct rays r = reorder(traced, order, s);
		for (int bi = 0; bi < nbvh; bi++) {
			/* All modes on MEDIUM (the renderer's quality) non-robust; only
			 * occluded1, packet8 and the coherent stream on the others,
			 * unless asked, to bound the run's time. */
			size_t ref_blocked = (size_t)-1;
			for (int m = 0; m < M_COUNT; m++) {
				if (!modes_all_bvh && bi != 2 && m != M_1 && m != M_P8 && m != M_1M_COH)
					continue;
				if (order != 0 && bi != 2 && !modes_all_bvh)
					continue;
				size_t blocked;
				double t = replay(&r, bv[bi].scene, (enum mode)m, runs, &blocked);
				double rate = t > 0 ? r.n / t : 0;
				if (ref_blocked == (size_t)-1)
					ref_blocked = blocked;
				else if (blocked != ref_blocked) {
					/* packet and single-ray traversal may round a ray
					 * through an edge differently: a few in millions */
					size_t diff = blocked > ref_blocked ? blocked - ref_blocked
									   : ref_blocked - blocked;
					printf("note: %s %s %s: %s blocked %zu rays, occluded1 %zu (%zu differ)\n",
					       label, order_name[order], quality_name[bi / 2], mode_name[m],
					       blocked, ref_blocked, diff);
					if (diff > 1 + r.n / 100000) {
						fprintf(stderr, "bench_rays: %s %s: %s blocked %zu rays, occluded1 %zu\n",
							label, order_name[order], mode_name[m], blocked, ref_blocked);
						exit(1);
					}
				}
				printf("%-7s %-9s %-6s %-6s %-20s %8.2f M rays/CPU s  blocked %5.1f %%\n",
				       label, order_name[order], quality_name[bi / 2],
				       bi % 2 ? "robust" : "fast", mode_name[m], rate / 1e6,
				       r.n ? 100.0 * blocked / r.n : 0.0);
				if (order == 0 && rate > best->traced) {
					best->traced = rate;
					snprintf(best->what_traced, sizeof(best->what_traced), "%s, %s %s",
						 mode_name[m], quality_name[bi / 2], bi % 2 ? "robust" : "fast");
				}
				if (rate > best->rate) {
					best->rate = rate;
					snprintf(best->what, sizeof(best->what), "%s, %s, %s %s",
						 mode_name[m], order_name[order], quality_name[bi / 2],
						 bi % 2 ? "robust" : "fast");
				}
			}
		}
		rays_free(&r);
	}
}

/* bench_rays's arguments. */
struct args {
	const char *scene;
	long W, H, spp, nv, ncol, nrow, runs;
	int all, oracle_only;
};

/* --quick: a small run (what comes after it on the line still counts). */
static int quick(const char *prog, const char *name, const char *value, void *dst)
{
	struct args *g = dst;
	(void)prog, (void)name, (void)value;
	g->W = 160, g->H = 120, g->nv = 10000, g->runs = 1, g->spp = 1;
	return 0;
}

/* The arguments, by the option table (cli_args.h).  Returns 0, 1
 * (--help: exit 0) or 2 (printed). */
static int bench_args(int argc, char **argv, struct args *g)
{
	const struct lm_cli_opt opts[] = {
		{ "SCENE", LM_CLI_TEXT, 0, 0, &g->scene, NULL, NULL, "a built-in name or a file" },
		{ "--width", LM_CLI_LONG, 1, 8192, &g->W, NULL, NULL, NULL },
		{ "--height", LM_CLI_LONG, 1, 8192, &g->H, NULL, NULL, NULL },
		{ "--spp", LM_CLI_LONG, 1, 16, &g->spp, NULL, NULL, NULL },
		{ "--vpls", LM_CLI_LONG, 1, 1000000, &g->nv, NULL, NULL, NULL },
		{ "--columns", LM_CLI_LONG, 1, 4096, &g->ncol, NULL, NULL, "column rays' VPLs" },
		{ "--rows", LM_CLI_LONG, 1, 4096, &g->nrow, NULL, NULL, "row rays' points" },
		{ "--runs", LM_CLI_LONG, 1, 15, &g->runs, NULL, NULL, "medians of" },
		{ "--quick", LM_CLI_FLAG, 0, 0, g, NULL, quick,
		  "160x120, 10000 VPLs, spp 1, 1 run" },
		{ "--all", LM_CLI_FLAG, 0, 0, &g->all, NULL, NULL,
		  "every mode on every BVH and order (default: all modes on MEDIUM fast, and "
		  "occluded1, packet8 and the coherent stream on the others, as traced)" },
		{ "--oracle-only", LM_CLI_FLAG, 0, 0, &g->oracle_only, NULL, NULL,
		  "only the oracle's own rate" },
	};
	const struct lm_cli_program pg = { "bench_rays", "[SCENE] [options]", opts,
					   sizeof(opts) / sizeof(opts[0]), NULL };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	return rc < 0 ? 2 : rc;
}

/* The column and row rays, as the ray oracle traces them: ncol VPLs
 * (into cols) to every valid point, nrow points (into rows) to every
 * VPL. */
static void trace_rays(const struct lm_gbuffer *g, const struct lm_vpl_set *v, float dmin,
		       long ncol, long nrow, uint32_t *cols, uint32_t *rows, struct rays *cr,
		       struct rays *rr)
{
	lm_rng rng;
	lm_rng_seed(&rng, 11, 0);
	for (long k = 0; k < ncol; k++) {
		const struct lm_vpl *l = &v->vpls[cols[k] = pick_vpl(v, &rng)];
		for (size_t p = 0; p < g->count; p++) {
			float val[3], dir[3], dist;
			if (g->valid[p] && lm_shade(&g->points[p], l, dmin, val, dir, &dist))
				rays_push(cr, g->points[p].pos, dir, dist);
		}
	}
	for (long k = 0; k < nrow; k++) {
		const struct lm_gather *pt = &g->points[rows[k] = pick_point(g, &rng)];
		for (size_t j = 0; j < v->count; j++) {
			float val[3], dir[3], dist;
			if (lm_shade(pt, &v->vpls[j], dmin, val, dir, &dist))
				rays_push(rr, pt->pos, dir, dist);
		}
	}
}

/* The BVHs: quality x robust, into bv[6], after the device's line.
 * Returns 0, or 1 after printing why. */
static int build_bvhs(RTCDevice dev, const struct lm_scene *s, struct bvh *bv)
{
	printf("embree %ld.%ld.%ld: native packets 4/8/16: %ld/%ld/%ld; stream API: %s\n",
	       (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_VERSION_MAJOR),
	       (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_VERSION_MINOR),
	       (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_VERSION_PATCH),
	       (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED),
	       (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED),
	       (long)rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED),
	       rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_RAY_STREAM_SUPPORTED) ? "yes" : "no");
	for (int q = 0; q < 3; q++)
		for (int rob = 0; rob < 2; rob++) {
			if (bvh_build(&bv[2 * q + rob], dev, s, q, rob)) {
				fprintf(stderr, "bench_rays: Embree build failed (%d)\n",
					(int)rtcGetDeviceError(dev));
				return 1;
			}
			printf("bvh %-6s %-6s build %6.2f CPU s\n", quality_name[q], rob ? "robust" : "fast",
			       bv[2 * q + rob].build_cpu);
		}
	return 0;
}

/* The oracle itself on the same VPLs and points: its column and row
 * rates (rays a CPU second, shading included, medians of runs) into *rc
 * and *rrw.  Returns 0, or 1 after printing why. */
static int oracle_rates(const struct lm_scene *s, const struct lm_bvh *lb,
			const struct lm_gbuffer *g, const struct lm_vpl_set *v, float dmin,
			const uint32_t *cols, long ncol, const uint32_t *rows, long nrow, long runs,
			const struct rays *cr, const struct rays *rr, double *rc, double *rrw)
{
	char err[512];
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = s, .bvh = lb, .dmin = dmin };
	struct lm_oracle *o = lm_oracle_create(&d, err, sizeof(err));
	if (!o || lm_oracle_set_gbuffer(o, g) || lm_oracle_set_vpls(o, v->vpls, v->count)) {
		fprintf(stderr, "bench_rays: oracle: %s\n", err);
		return 1;
	}
	float *w = malloc(ncol * 3 * sizeof(float)), *out = malloc((size_t)nrow * v->count * 3 * sizeof(float));
	for (long k = 0; k < 3 * ncol; k++)
		w[k] = 1.0f;
	double tc[16], tr[16];
	for (long k = 0; k < runs; k++) {
		double t0 = cpu_now();
		lm_oracle_add_columns(o, cols, w, (size_t)ncol);
		tc[k] = cpu_now() - t0;
		t0 = cpu_now();
		lm_oracle_rows(o, rows, (size_t)nrow, out);
		tr[k] = cpu_now() - t0;
	}
	*rc = cr->n / lm_sort_median(tc, (int)runs);
	*rrw = rr->n / lm_sort_median(tr, (int)runs);
	free(w), free(out);
	lm_oracle_destroy(o);
	return 0;
}

int main(int argc, char **argv)
{
	struct args ga = { .scene = "temple", .W = 640, .H = 480, .spp = 4, .nv = 100000,
			   .ncol = 32, .nrow = 16, .runs = 3 };
	int arc = bench_args(argc, argv, &ga);
	if (arc)
		return arc == 1 ? 0 : arc;
	const char *scene = ga.scene;
	long W = ga.W, H = ga.H, spp = ga.spp, nv = ga.nv, ncol = ga.ncol, nrow = ga.nrow,
	     runs = ga.runs;
	char err[512];
	struct lm_scene *s = lm_scene_open(scene, NULL, err, sizeof(err));
	if (!s) {
		fprintf(stderr, "bench_rays: %s\n", err);
		return 2;
	}
	struct lm_bvh *lb = lm_bvh_create(s, err, sizeof(err));
	struct lm_vpl_params vp = { .count = (size_t)nv, .seed = 1 };
	struct lm_vpl_set *v = lb ? lm_vpl_trace(s, lb, &vp, err, sizeof(err)) : NULL;
	struct lm_gbuffer *g = v ? lm_gbuffer_create_spp(s, lb, NULL, NULL, (int)W, (int)H, (int)spp,
							  err, sizeof(err)) : NULL;
	if (!g) {
		fprintf(stderr, "bench_rays: %s\n", err);
		return 1;
	}
	float dmin = lm_scene_default_dmin(s);
	size_t nvalid = 0;
	for (size_t i = 0; i < g->count; i++)
		nvalid += g->valid[i];
	printf("scene %s: %zu triangles, %zu VPLs, %ldx%ld spp %ld (%zu gather points), %d threads, %ld runs\n",
	       scene, s->ntris, v->count, W, H, spp, nvalid, lm_default_threads(), runs);

	uint32_t *cols = malloc(ncol * sizeof(uint32_t)), *rows = malloc(nrow * sizeof(uint32_t));
	struct rays cr, rr;
	rays_alloc(&cr, (size_t)ncol * nvalid);
	rays_alloc(&rr, (size_t)nrow * v->count);
	trace_rays(g, v, dmin, ncol, nrow, cols, rows, &cr, &rr);
	printf("rays: %zu column rays (%ld VPLs x %zu points, %.1f %% lit), %zu row rays (%ld points x %zu VPLs, %.1f %% lit)\n",
	       cr.n, ncol, nvalid, 100.0 * cr.n / ((double)ncol * nvalid), rr.n, nrow, v->count,
	       100.0 * rr.n / ((double)nrow * v->count));

	RTCDevice dev = rtcNewDevice(NULL);
	struct bvh bv[6];
	int nbv = ga.oracle_only ? 0 : 6; /* --oracle-only: no replays, no BVHs for them */
	if (nbv && build_bvhs(dev, s, bv))
		return 1;
	struct best bc = { 0 }, br = { 0 };
	if (!ga.oracle_only) {
		measure_set("columns", &cr, s, bv, 6, (int)runs, ga.all, &bc);
		measure_set("rows", &rr, s, bv, 6, (int)runs, ga.all, &br);
	}
	double rc, rrw;
	if (oracle_rates(s, lb, g, v, dmin, cols, ncol, rows, nrow, runs, &cr, &rr, &rc, &rrw))
		return 1;
	printf("oracle  columns %8.2f M rays/CPU s (shading included)\n", rc / 1e6);
	printf("oracle  rows    %8.2f M rays/CPU s (shading included)\n", rrw / 1e6);
	if (!ga.oracle_only) {
		printf("summary: columns best %.2f M rays/CPU s (%s); oracle %.2f = %.0f %% of it\n",
		       bc.rate / 1e6, bc.what, rc / 1e6, 100.0 * rc / bc.rate);
		printf("summary: columns best in the oracle's order %.2f M rays/CPU s (%s); oracle = %.0f %% of it\n",
		       bc.traced / 1e6, bc.what_traced, 100.0 * rc / bc.traced);
		printf("summary: rows    best %.2f M rays/CPU s (%s); oracle %.2f = %.0f %% of it\n",
		       br.rate / 1e6, br.what, rrw / 1e6, 100.0 * rrw / br.rate);
		printf("summary: rows    best in the oracle's order %.2f M rays/CPU s (%s); oracle = %.0f %% of it\n",
		       br.traced / 1e6, br.what_traced, 100.0 * rrw / br.traced);
	}
	free(cols), free(rows);
	for (int i = 0; i < nbv; i++)
		rtcReleaseScene(bv[i].scene);
	rtcReleaseDevice(dev);
	rays_free(&cr), rays_free(&rr);
	lm_gbuffer_free(g);
	lm_vpl_set_free(v);
	lm_bvh_destroy(lb);
	lm_scene_free(s);
	return 0;
}
