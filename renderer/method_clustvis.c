/* method_clustvis.c -- clustered visibility (Dong et al. 2009; the course
 * notes; docs/design.md, "The methods"): no matrix, k-means on the VPLs.
 *
 *   1. features: position / scene diagonal and NORMAL_SCALE * normal
 *      (directional VPLs: direction, plus a flag far from every point-like
 *      feature, so the two kinds never share a cluster);
 *   2. k-means with `clusters` centres: k-means++ seeding, then
 *      KMEANS_ITERS Lloyd iterations (assignment on lm_parallel_for
 *      threads, sums in a fixed order: results depend on the seed only);
 *      empty clusters are dropped;
 *   3. each cluster is a virtual area light with a soft shadow: the
 *      average of up to SOFT_MAPS shadow maps at members spread over it
 *      (the member nearest the centroid, then farthest-point picks), each
 *      shared by every member (lmi_job_shared_clusters); every VPL shades
 *      every pixel.  Biased (visibility approximation), one pass.
 */
#include "method_local.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define DIM 7
#define NORMAL_SCALE 0.25f
#define KMEANS_ITERS 8
#define SOFT_MAPS 4

struct km {
	const float *x; /* n * DIM */
	const float *c; /* k * DIM */
	size_t k;
	uint32_t *label;
};

static float dist2(const float *a, const float *b)
{
	float s = 0;
	for (int d = 0; d < DIM; d++)
		s += (a[d] - b[d]) * (a[d] - b[d]);
	return s;
}

static void assign_chunk(void *ctx, size_t begin, size_t end)
{
	const struct km *m = ctx;
	for (size_t j = begin; j < end; j++) {
		float best = FLT_MAX;
		uint32_t bi = 0;
		for (size_t c = 0; c < m->k; c++) {
			float d = dist2(&m->x[j * DIM], &m->c[c * DIM]);
			if (d < best) {
				best = d;
				bi = (uint32_t)c;
			}
		}
		m->label[j] = bi;
	}
}

/* k-means++ seeding then Lloyd; labels into label[0..n).  Returns the
 * number of centres (<= k) or -ENOMEM. */
static long kmeans(const float *x, size_t n, size_t k, uint64_t seed, int threads,
		   uint32_t *label, float *cen)
{
	double *d2 = malloc(n * sizeof(*d2)), *sum = malloc(k * DIM * sizeof(*sum));
	size_t *cnt = malloc(k * sizeof(*cnt));
	lm_rng rng;
	long rc = -ENOMEM;
	if (!d2 || !sum || !cnt)
		goto out;
	lm_rng_seed(&rng, seed, 0x6b3au);
	size_t first = lm_rng_below(&rng, (uint32_t)n);
	memcpy(cen, &x[first * DIM], DIM * sizeof(float));
	double tot = 0;
	for (size_t j = 0; j < n; j++)
		tot += d2[j] = dist2(&x[j * DIM], cen);
	size_t kk = 1;
	while (kk < k && tot > 0) {
		double u = lm_rng_double(&rng) * tot, acc = 0;
		size_t pick = n - 1;
		for (size_t j = 0; j < n; j++) {
			acc += d2[j];
			if (acc > u && d2[j] > 0) {
				pick = j;
				break;
			}
		}
		memcpy(&cen[kk * DIM], &x[pick * DIM], DIM * sizeof(float));
		tot = 0;
		for (size_t j = 0; j < n; j++) {
			double d = dist2(&x[j * DIM], &cen[kk * DIM]);
			if (d < d2[j])
				d2[j] = d;
			tot += d2[j];
		}
		kk++;
	}
	struct km m = { x, cen, kk, label };
	for (int it = 0; it < KMEANS_ITERS; it++) {
		lm_parallel_for(n, threads, assign_chunk, &m);
		memset(sum, 0, kk * DIM * sizeof(*sum));
		memset(cnt, 0, kk * sizeof(*cnt));
		for (size_t j = 0; j < n; j++) {
			cnt[label[j]]++;
			for (int d = 0; d < DIM; d++)
				sum[label[j] * DIM + d] += x[j * DIM + d];
		}
		for (size_t c = 0; c < kk; c++)
			if (cnt[c])
				for (int d = 0; d < DIM; d++)
					cen[c * DIM + d] = (float)(sum[c * DIM + d] / cnt[c]);
	}
	lm_parallel_for(n, threads, assign_chunk, &m);
	rc = (long)kk;
out:
	free(d2);
	free(sum);
	free(cnt);
	return rc;
}

/* Each light's k-means features into x (DIM floats a light): position
 * over the scene's diagonal and scaled normal, or for a directional light
 * its direction, far from every point-like light. */
static void clustvis_features(const struct lmi_job *j, float *x)
{
	const struct lm_vpl *vp = j->vset->vpls;
	float diag = lm_scene_diagonal(j->scene);
	if (!(diag > 0))
		diag = 1;
	for (size_t i = 0; i < j->vset->count; i++) {
		float *f = &x[i * DIM];
		if ((int)vp[i].type == LM_VPL_DIRECTIONAL) {
			for (int a = 0; a < 3; a++)
				f[a] = vp[i].nrm[a], f[3 + a] = 0;
			f[6] = 100.0f;
		} else {
			for (int a = 0; a < 3; a++)
				f[a] = vp[i].pos[a] / diag, f[3 + a] = NORMAL_SCALE * vp[i].nrm[a];
			f[6] = 0;
		}
	}
}

/* The n lights' labels (kk clusters) as runs of members (offsets[0 .. nc]),
 * empty clusters dropped and their centres (cen) moved down with them;
 * fill: scratch for kk counts.  Returns nc. */
static size_t clustvis_group(const uint32_t *label, size_t n, long kk, uint32_t *offsets,
			     uint32_t *members, uint32_t *fill, float *cen)
{
	/* Members grouped by cluster (counting sort). */
	memset(offsets, 0, ((size_t)kk + 1) * sizeof(uint32_t));
	for (size_t i = 0; i < n; i++)
		offsets[label[i] + 1]++;
	for (long c = 0; c < kk; c++)
		offsets[c + 1] += offsets[c];
	memcpy(fill, offsets, (size_t)kk * sizeof(uint32_t));
	for (size_t i = 0; i < n; i++)
		members[fill[label[i]]++] = (uint32_t)i;
	size_t nc = 0;
	for (long c = 0; c < kk; c++) {
		uint32_t b = offsets[c], e = offsets[c + 1];
		if (b == e)
			continue;
		memmove(&members[offsets[nc]], &members[b], (e - b) * sizeof(uint32_t));
		offsets[nc + 1] = offsets[nc] + (e - b);
		memmove(&cen[nc * DIM], &cen[c * DIM], DIM * sizeof(float));
		nc++;
	}
	return nc;
}

/* Soft shadow: up to SOFT_MAPS members spread over cluster c
 * (members[b .. e)) into r: the member nearest the centre, then each
 * farthest from those picked (mind: scratch, indexed like members).
 * Unused slots are UINT32_MAX.  Returns the members picked. */
static size_t clustvis_spread(const float *x, const float *cen, const uint32_t *members,
			      uint32_t b, uint32_t e, uint32_t *r, float *mind)
{
	size_t maps = 0;
	for (int s = 0; s < SOFT_MAPS; s++)
		r[s] = UINT32_MAX;
	float best = FLT_MAX;
	for (uint32_t q = b; q < e; q++) {
		float d = dist2(&x[(size_t)members[q] * DIM], cen);
		if (d < best) {
			best = d;
			r[0] = members[q];
		}
	}
	for (uint32_t q = b; q < e; q++)
		mind[q] = dist2(&x[(size_t)members[q] * DIM], &x[(size_t)r[0] * DIM]);
	for (int s = 1; s < SOFT_MAPS && (uint32_t)s < e - b; s++) {
		float far = 0;
		uint32_t fq = UINT32_MAX;
		for (uint32_t q = b; q < e; q++)
			if (mind[q] > far) {
				far = mind[q];
				fq = q;
			}
		if (fq == UINT32_MAX)
			break; /* every member coincides with a pick */
		r[s] = members[fq];
		for (uint32_t q = b; q < e; q++) {
			float d = dist2(&x[(size_t)members[q] * DIM], &x[(size_t)r[s] * DIM]);
			if (d < mind[q])
				mind[q] = d;
		}
	}
	for (int s = 0; s < SOFT_MAPS; s++)
		maps += r[s] != UINT32_MAX;
	return maps;
}

int lmi_method_clustvis(struct lmi_job *j)
{
	int first = lmi_method_preview(j); /* a first image before the rows (method_local.h) */
	if (first)
		return first;
	const struct lm_render_params *p = j->params;
	size_t n = j->vset->count, k = (size_t)p->clusters < n ? (size_t)p->clusters : n;
	float *x = malloc((n ? n : 1) * DIM * sizeof(float));
	float *cen = malloc((k ? k : 1) * DIM * sizeof(float));
	uint32_t *label = malloc((n ? n : 1) * sizeof(uint32_t));
	uint32_t *offsets = malloc(((k ? k : 1) + 1) * sizeof(uint32_t));
	uint32_t *members = malloc((n ? n : 1) * sizeof(uint32_t));
	uint32_t *reps = malloc((k ? k : 1) * SOFT_MAPS * sizeof(uint32_t));
	float *mind = malloc((n ? n : 1) * sizeof(float));
	int rc = 0;
	double t = lm_now();
	if (!x || !cen || !label || !offsets || !members || !reps || !mind) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	clustvis_features(j, x);
	if ((rc = lmi_job_cpu_stage(j, "clustering", 0.05)) != 0)
		goto out;
	long kk = n ? kmeans(x, n, k, p->seed, p->threads, label, cen) : 0;
	if (kk < 0) {
		lm_seterr(j->err, j->errlen, "out of memory for k-means");
		rc = -ENOMEM;
		goto out;
	}
	/* reps is the counting sort's scratch first: kk <= k * SOFT_MAPS. */
	size_t nc = clustvis_group(label, n, kk, offsets, members, reps, cen), maps = 0;
	for (size_t c = 0; c < nc; c++)
		maps += clustvis_spread(x, &cen[c * DIM], members, offsets[c], offsets[c + 1],
					&reps[c * SOFT_MAPS], mind);
	j->stats->t_clustering = lm_now() - t;
	j->stats->clusters = maps; /* distinct shadow-map sources */
	rc = lmi_job_shared_pass(j, offsets, members, nc, reps, SOFT_MAPS, 0.1);
out:
	free(x);
	free(cen);
	free(label);
	free(offsets);
	free(members);
	free(reps);
	free(mind);
	return rc;
}
