/* lightslice_local.h -- LightSlice's pieces (private to renderer/):
 * lightslice_slices.c cuts the gather points into slices
 * (lmi_lightslice_slices, method_local.h, completion's too) and builds
 * the slice probe; method_lightslice.c clusters, refines per slice and
 * renders. */
#ifndef LM_LIGHTSLICE_LOCAL_H
#define LM_LIGHTSLICE_LOCAL_H

#include "method_local.h"

#include <stddef.h>
#include <stdint.h>

/* The slice probe's pseudo-rows per slice.  What they buy:
 * bench/TUNING.md. */
#define LMI_PROBE_BUCKETS 8

/* What the rows miss of local light: a light next to a surface lights a
 * few pixels brightly (the 1/d^2 of its nearest points, clamped at dmin)
 * that none of a slice's rows is likely to be, and drawn through its
 * small row norm it is a splotch of a huge weight.  So each light is
 * evaluated, unshadowed (shade.h), at its nearest valid gather points
 * (PROBE_K, lightslice_slices.c) (kd-tree; every sample, not only pixel centres), and each value
 * goes to the slice of its point as a pseudo-row entry of that light:
 * one of LMI_PROBE_BUCKETS buckets by a hash of the point (lights that light
 * different points point different ways), in the units of the slice's
 * rows (a point is weight / npix of the slice, a row L / npix: times
 * weight L / npix).
 * Directional lights are not local and get none.  Stored per slice (CSR
 * over slices) for the per-slice refinement (method_lightslice.c). */
struct lmi_slice_probe {
	uint32_t *start;  /* S + 1: slice s's entries are [start[s], start[s+1]) */
	uint32_t *light;  /* per entry, in light order within a slice */
	uint8_t *slot;    /* per entry: its bucket */
	float *val;       /* per entry */
	float *norm;      /* n: the light's probe norm in the units of the reduced
			   * matrix (one row per slice), lm_cluster_mrcs_local's */
};

/* The probe of the lights at the gather points sliced by group (S slices,
 * L rows per slice): see struct lmi_slice_probe.  Returns 0, or -ENOMEM
 * (then the caller frees *sp).  lmi_slice_probe_free frees its arrays
 * (also of a zeroed or failed probe). */
int lmi_slice_probe_build(const struct lmi_job *j, const uint32_t *group, size_t S, size_t L,
			  struct lmi_slice_probe *sp);
void lmi_slice_probe_free(struct lmi_slice_probe *sp);

#endif
