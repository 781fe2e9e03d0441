/* kdtree.h -- k nearest neighbours among 3-D points (a static kd-tree).
 *
 * Built once over n points (copied), queried from any number of threads at
 * once (queries only read the tree).  MRCS uses it to find, for every light,
 * the gather points nearest to it (method_mrcs.c, the light probe).
 *
 * Errors: lm_kdtree_create returns NULL (out of memory, n >= 2^32); the
 * tree is freed with lm_kdtree_destroy (NULL is fine).
 */
#ifndef LM_KDTREE_H
#define LM_KDTREE_H

#include <stddef.h>
#include <stdint.h>

struct lm_kdtree;

/* pos: n points, xyz at pos[stride * i .. +2] (stride >= 3 floats). */
struct lm_kdtree *lm_kdtree_create(const float *pos, size_t n, size_t stride);
void lm_kdtree_destroy(struct lm_kdtree *t);

/* The min(k, n) points nearest to q: their indices into idx and squared
 * distances into d2 (caller-owned, room for k), nearest first; ties in
 * distance go to the lower index.  Returns the count written. */
size_t lm_kdtree_knn(const struct lm_kdtree *t, const float q[3], size_t k, uint32_t *idx,
		     float *d2);

/* The same among the points within sqrt(bound2) of q only (d^2 <= bound2):
 * the min(k, that many) nearest (ties to the lower index), in NO
 * particular order.  With a bound at or above the k-th distance (known
 * from a nearby query: d_k(q) <= d_k(p) + |q - p|) the set is
 * lm_kdtree_knn's, found faster. */
size_t lm_kdtree_knn_within(const struct lm_kdtree *t, const float q[3], size_t k, float bound2,
			    uint32_t *idx, float *d2);

#endif
