/* method_lightcuts.c -- lightcuts (Walter et al. 2005): a cut of the
 * light tree (lighttree.h) per gather point, refined by error bounds.
 *
 * Each gather point starts from the roots of the three trees.  A cut
 * node's estimate is its representative's matrix entry (shade.h) times
 * one occlusion ray (Embree, as the raytrace oracle traces it), times
 * I_node / I_rep; a child that keeps its parent's representative reuses
 * the parent's ray.  The node with the largest bound (summed over RGB)
 * is replaced by its children while that bound is at least cut_error
 * times the point's total estimate (summed likewise), and the cut is
 * smaller than max_cut.  Leaves are exact and never refined.  With
 * cut_error 0 every node is refined: the cut is every leaf and the
 * image the reference (the same entries and rays, summed in another
 * order).
 *
 * The tree is the VPL set's (lm_lighttree_cached: built by the first
 * lightcuts job on a set, then reused by every job on it, as the
 * daemon's cached sets are); each job draws its representatives with its
 * own seed (lm_lighttree_draw_reps, the draw the build would make).  The
 * build costs about as much as sorting the VPLs a few times and the draw
 * one pass over the nodes, both reported as the "clustering" stage.
 *
 * Visibility is always rays: lm_render switches a shadow-map request to
 * raytrace for this method and says so.  No device is used: the method
 * gives a leased one back before the cuts.
 *
 * Progressive images: the image's rows of pixel-centre points go in a
 * bit-reversed order (0, h/2, h/4, 3h/4, ...), then the rows of extra
 * samples; every progress interval a whole image is published in which
 * each pixel row not done yet repeats the nearest done one (centre
 * samples only).  These previews are a coarse-to-fine picture, not an
 * unbiased estimate of the final image; the final image resolves every
 * gather point.
 */
#include "method_local.h"
#include "bvh.h"
#include "lighttree.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LC_SHORTEN 1e-4f /* as oracle_raytrace.c: the VPL sits off its surface */

struct cut_entry {
	float bound;      /* RGB sum */
	float est[3];
	uint32_t node;
	uint8_t type;
	uint8_t vis;      /* the representative's ray: 0 blocked, 1 clear, 2 none traced */
};

struct lc_ctx {
	const struct lmi_job *j;
	const struct lm_lighttree *tree;
	const uint32_t *rep;    /* per node: this job's representative */
	const uint32_t *points; /* gather point indices of this batch */
	float *value;           /* per gather point, RGB */
	uint32_t *cut_size;     /* per gather point */
	uint32_t *rays;         /* per gather point */
	float cut_error;
	size_t max_cut;
	size_t cap;             /* heap capacity */
};

static void heap_push(struct cut_entry *h, size_t *n, const struct cut_entry *e)
{
	size_t i = (*n)++;
	while (i > 0) {
		size_t p = (i - 1) / 2;
		if (h[p].bound >= e->bound)
			break;
		h[i] = h[p];
		i = p;
	}
	h[i] = *e;
}

static void heap_pop(struct cut_entry *h, size_t *n, struct cut_entry *top)
{
	*top = h[0];
	struct cut_entry last = h[--(*n)];
	size_t i = 0;
	for (;;) {
		size_t c = 2 * i + 1;
		if (c >= *n)
			break;
		if (c + 1 < *n && h[c + 1].bound > h[c].bound)
			c++;
		if (h[c].bound <= last.bound)
			break;
		h[i] = h[c];
		i = c;
	}
	if (*n)
		h[i] = last;
}

/* The entry of node n at g: its bound and its estimate, tracing a ray
 * unless vis (the parent's, same representative) is known. */
static void make_entry(const struct lc_ctx *c, const struct lm_lt_query *q, uint32_t n, int type,
		       int vis, struct cut_entry *e, uint32_t *rays)
{
	const struct lm_gather *g = q->g;
	const struct lm_lt_node *node = &c->tree->nodes[n];
	const struct lm_vpl *rep = &c->tree->vpls[c->rep[n]];
	float b[3], out[3], dir[3], dist;
	e->node = n;
	e->type = (uint8_t)type;
	e->est[0] = e->est[1] = e->est[2] = 0.0f;
	e->vis = 2;
	if (node->left == LM_LT_LEAF) {
		e->bound = 0.0f;
	} else {
		lm_lighttree_bound_q(c->tree, n, type, q, b);
		e->bound = b[0] + b[1] + b[2];
	}
	if (!lm_shade(g, rep, c->j->params->dmin, out, dir, &dist))
		return;
	if (vis == 2) {
		float tfar = isinf(dist) ? INFINITY : dist * (1.0f - LC_SHORTEN);
		vis = !lm_bvh_occluded(c->j->bvh, g->pos, dir, 0.0f, tfar);
		(*rays)++;
	}
	e->vis = (uint8_t)vis;
	if (!vis)
		return;
	if (node->left == LM_LT_LEAF) {
		memcpy(e->est, out, sizeof(e->est));
		return;
	}
	float ir = lm_lighttree_intensity(rep);
	float w = ir > 0.0f ? node->intensity / ir : 0.0f;
	for (int k = 0; k < 3; k++)
		e->est[k] = out[k] * w;
}

/* The cut of one gather point: its value, cut size and rays. */
static void cut_point(const struct lc_ctx *c, const struct lm_gather *g, struct cut_entry *heap,
		      float value[3], uint32_t *size, uint32_t *rays)
{
	double total[3] = { 0, 0, 0 }, leaves[3] = { 0, 0, 0 };
	size_t n = 0, cut = 0;
	struct cut_entry e, top;
	int exact = c->cut_error <= 0.0f;
	struct lm_lt_query q;
	lm_lighttree_query_init(&q, g, c->j->params->dmin);
	*rays = 0;
	for (int type = 0; type < 3; type++) {
		uint32_t r = c->tree->root[type];
		if (r == LM_LT_LEAF)
			continue;
		make_entry(c, &q, r, type, 2, &e, rays);
		for (int k = 0; k < 3; k++)
			total[k] += e.est[k];
		cut++;
		if (c->tree->nodes[r].left == LM_LT_LEAF)
			for (int k = 0; k < 3; k++)
				leaves[k] += e.est[k];
		else
			heap_push(heap, &n, &e);
	}
	while (n > 0 && cut < c->max_cut) {
		double thr = c->cut_error * (total[0] + total[1] + total[2]);
		if (!exact && !(heap[0].bound > thr))
			break;
		heap_pop(heap, &n, &top);
		const struct lm_lt_node *node = &c->tree->nodes[top.node];
		for (int k = 0; k < 3; k++)
			total[k] -= top.est[k];
		uint32_t kids[2] = { node->left, node->right };
		for (int s = 0; s < 2; s++) {
			const struct lm_lt_node *kid = &c->tree->nodes[kids[s]];
			int vis = c->rep[kids[s]] == c->rep[top.node] ? top.vis : 2;
			make_entry(c, &q, kids[s], top.type, vis, &e, rays);
			for (int k = 0; k < 3; k++)
				total[k] += e.est[k];
			if (kid->left == LM_LT_LEAF)
				for (int k = 0; k < 3; k++)
					leaves[k] += e.est[k];
			else
				heap_push(heap, &n, &e);
		}
		cut++;
	}
	/* The value afresh: leaves, then what is left in the cut (the
	 * running total carries the refined nodes' rounding). */
	for (size_t i = 0; i < n; i++)
		for (int k = 0; k < 3; k++)
			leaves[k] += heap[i].est[k];
	for (int k = 0; k < 3; k++)
		value[k] = (float)leaves[k];
	*size = (uint32_t)cut;
}

static void lc_chunk(void *ctx, size_t begin, size_t end)
{
	const struct lc_ctx *c = ctx;
	const struct lm_gbuffer *gb = c->j->gbuf;
	struct cut_entry *heap = malloc(c->cap * sizeof(*heap));
	if (!heap) { /* the caller sees UINT32_MAX and fails */
		for (size_t i = begin; i < end; i++)
			c->cut_size[c->points[i]] = UINT32_MAX;
		return;
	}
	for (size_t i = begin; i < end; i++) {
		uint32_t p = c->points[i];
		if (!gb->valid[p]) {
			memset(&c->value[3 * (size_t)p], 0, 3 * sizeof(float));
			c->cut_size[p] = 0;
			c->rays[p] = 0;
			continue;
		}
		cut_point(c, &gb->points[p], heap, &c->value[3 * (size_t)p], &c->cut_size[p],
			  &c->rays[p]);
	}
	free(heap);
}

/* The order of the grid's rows: the image's rows bit-reversed (each
 * power-of-two level fills the gaps of the last), then the extra rows. */
static void row_order(int height, int grid_height, uint32_t *order)
{
	int bits = 0, k = 0;
	while ((1 << bits) < height)
		bits++;
	for (uint32_t i = 0; i < (1u << bits); i++) {
		uint32_t r = 0;
		for (int b = 0; b < bits; b++)
			if (i & (1u << b))
				r |= 1u << (bits - 1 - b);
		if ((int)r < height)
			order[k++] = r;
	}
	for (int r = height; r < grid_height; r++)
		order[k++] = (uint32_t)r;
}

/* A whole preview: each image row is the centre samples of the nearest
 * done row; the final image instead resolves every gather point. */
static int publish_preview(struct lmi_job *j, const float *value, const uint8_t *row_done,
			   double frac)
{
	int w = j->gbuf->width, h = j->gbuf->height;
	for (int y = 0; y < h; y++) {
		int src = -1;
		for (int d = 0; d < h && src < 0; d++) {
			if (y - d >= 0 && row_done[y - d])
				src = y - d;
			else if (y + d < h && row_done[y + d])
				src = y + d;
		}
		for (int x = 0; x < w; x++)
			for (int k = 0; k < 3; k++) {
				size_t o = ((size_t)y * w + x) * 3 + k;
				float v = src < 0 ? 0.0f : value[((size_t)src * w + x) * 3 + k];
				j->image->rgb[o] = j->emission[o] + v;
			}
	}
	j->stats->progress_updates++;
	if (!j->progress)
		return 0;
	struct lm_progress pr = { .stage = "columns", .fraction = frac, .image = j->image,
				  .pass = 1 };
	return j->progress(j->ud, &pr) ? -ECANCELED : 0;
}

/* The job's tree (the set's, or *own where the set's has another
 * diagonal) and its representatives (*rep, the job's to free) drawn with
 * the job's seed.  0 or -ENOMEM with the job's err set. */
static int job_tree(struct lmi_job *j, const struct lm_lighttree **tree, struct lm_lighttree **own,
		    uint32_t **rep)
{
	float diag = lm_scene_diagonal(j->scene);
	*tree = lm_lighttree_cached(j->vset, diag, j->err, j->errlen);
	if (*tree && (*tree)->diag != diag)
		*tree = *own = lm_lighttree_build(j->vset, diag, 0, j->err, j->errlen);
	if (!*tree)
		return -ENOMEM;
	if (!(*rep = malloc(((*tree)->nnodes ? (*tree)->nnodes : 1) * sizeof(**rep)))) {
		lm_seterr(j->err, j->errlen, "out of memory");
		return -ENOMEM;
	}
	lm_lighttree_draw_reps(*tree, j->params->seed, *rep);
	return 0;
}

/* The stats over valid points (cut sizes, rays per image pixel), then the
 * final image as lmi_job_publish composes one pass, published "done". */
static int finish(struct lmi_job *j, const float *value, const uint32_t *cut_size,
		  const uint32_t *rays)
{
	const struct lm_gbuffer *gb = j->gbuf;
	size_t count = gb->count, npix = (size_t)gb->width * gb->height;
	int rc = 0;
	double sum = 0, nrays = 0;
	size_t nvalid = 0, mx = 0;
	for (size_t i = 0; i < count; i++) {
		if (!gb->valid[i])
			continue;
		nvalid++;
		sum += cut_size[i];
		nrays += rays[i];
		mx = cut_size[i] > mx ? cut_size[i] : mx;
	}
	j->stats->cut_mean = nvalid ? sum / nvalid : 0;
	j->stats->cut_max = mx;
	j->stats->rays_per_pixel = npix ? nrays / npix : 0;
	j->stats->passes = 1;

	lm_gbuffer_resolve(gb, value, j->resolved);
	for (size_t k = 0; k < npix * 3; k++) {
		j->pass_sum[k] = j->resolved[k];
		j->image->rgb[k] = j->emission[k] + (float)j->pass_sum[k];
	}
	j->stats->progress_updates++;
	if (j->progress) {
		struct lm_progress pr = { .stage = "done", .fraction = 1.0, .image = j->image,
					  .pass = 1 };
		rc = j->progress(j->ud, &pr) ? -ECANCELED : 0;
	}
	return rc;
}

/* The cuts of every gather point of image rows rows[0 .. nb) (grid rows
 * w points wide), their indices listed in points.  0, or -ENOMEM with the
 * job's err set. */
static int cut_rows(struct lc_ctx *c, uint32_t *points, const uint32_t *rows, int nb, int w)
{
	const struct lmi_job *j = c->j;
	size_t np = 0;
	for (int r = 0; r < nb; r++)
		for (int x = 0; x < w; x++)
			points[np++] = rows[r] * (uint32_t)w + (uint32_t)x;
	c->points = points;
	lm_parallel_for(np, j->params->threads, lc_chunk, c);
	for (size_t i = 0; i < np; i++)
		if (c->cut_size[points[i]] == UINT32_MAX) {
			lm_seterr(j->err, j->errlen, "lightcuts: out of memory for a cut");
			return -ENOMEM;
		}
	return 0;
}

int lmi_method_lightcuts(struct lmi_job *j)
{
	const struct lm_gbuffer *gb = j->gbuf;
	const struct lm_render_params *p = j->params;
	size_t count = gb->count;
	int w = gb->width, gh = gb->grid_height;
	const struct lm_lighttree *tree = NULL;
	struct lm_lighttree *own = NULL; /* a tree of another diagonal than the set's */
	uint32_t *rep = NULL;
	float *value = malloc(count * 3 * sizeof(float));
	uint32_t *cut_size = malloc(count * sizeof(uint32_t));
	uint32_t *rays = malloc(count * sizeof(uint32_t));
	uint32_t *order = malloc((size_t)(2 * gh + 2) * sizeof(uint32_t));
	uint32_t *points = malloc(count * sizeof(uint32_t));
	uint8_t *row_done = calloc((size_t)gh + 1, 1);
	int rc;
	double t0 = lm_now();

	if (!value || !cut_size || !rays || !order || !points || !row_done) {
		lm_seterr(j->err, j->errlen, "out of memory");
		rc = -ENOMEM;
		goto out;
	}
	if ((rc = lmi_job_cpu_stage(j, "clustering", 0.05)) != 0)
		goto out;
	if ((rc = job_tree(j, &tree, &own, &rep)) != 0)
		goto out;
	j->stats->t_clustering = lm_now() - t0;
	j->stats->clusters = tree->nnodes;

	double t1 = lm_now(), last = -INFINITY, every = p->progress_interval;
	struct lc_ctx c = { .j = j, .tree = tree, .rep = rep, .points = points, .value = value,
			    .cut_size = cut_size, .rays = rays, .cut_error = p->cut_error,
			    .max_cut = (size_t)p->max_cut };
	c.cap = c.max_cut + 4;
	row_order(gb->height, gh, order);
	/* Batches of rows sized to about a tenth of a progress interval, from
	 * the pace so far (a first batch of one row). */
	int done = 0, batch = 1;
	while (done < gh) {
		int nb = gh - done < batch ? gh - done : batch;
		double tb = lm_now();
		if ((rc = cut_rows(&c, points, order + done, nb, w)) != 0)
			goto out;
		for (int r = 0; r < nb; r++)
			row_done[order[done + r]] = 1;
		done += nb;
		double dt = lm_now() - tb, want = (every > 0 ? every : 0.5) * 0.1;
		batch = dt > 0 ? (int)(nb * want / dt) : batch * 2;
		batch = batch < 1 ? 1 : batch > 64 ? 64 : batch;
		double frac = 0.1 + 0.9 * (double)done / gh, now = lm_now();
		if (done < gh && (every < 0 || now - last > (every > 0 ? every : 0.5))) {
			last = now;
			rc = publish_preview(j, value, row_done, frac);
		} else {
			rc = lmi_job_report(j, "columns", frac);
		}
		if (rc)
			goto out;
	}
	j->stats->t_columns = lm_now() - t1;

	rc = finish(j, value, cut_size, rays);
out:
	lm_lighttree_free(own);
	free(rep);
	free(value);
	free(cut_size);
	free(rays);
	free(order);
	free(points);
	free(row_done);
	return rc;
}
