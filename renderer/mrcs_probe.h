/* mrcs_probe.h -- MRCS's light probe and sketch (private to method_mrcs.c,
 * mrcs_probe.c and method_tensor.c, which probes every frame).
 *
 * The reduced matrix of MRCS holds, after the R rows of each light's
 * column, MRCS_SKETCH_ROWS pseudo-rows (3 values each) that the probe
 * fills: a count sketch of each light's light near it, which the rows
 * miss.  The clustering and the representatives see them as rows. */
#ifndef LM_MRCS_PROBE_H
#define LM_MRCS_PROBE_H

#include "job.h"

#include <stddef.h>

#define MRCS_SKETCH_ROWS 64

/* Zeroes values from .. dim of each of the n columns of reduced (columns
 * dim floats apart): the sketch's part, which the probe adds into. */
void lm_mrcs_probe_zero_sketch(float *reduced, size_t n, size_t dim, size_t from, int threads);

/* Probes the job's lights (R: the rows sampled), mixes what it finds into
 * power (n lights) and, with sketch non-NULL, adds light v's sketch into
 * sketch[v * stride .. + 3 D).  Reports "clustering" progress from frac0
 * over span.  Returns 0, -ECANCELED or -ENOMEM (power unchanged; no
 * message set). */
int lm_mrcs_probe_lights(struct lmi_job *j, size_t R, float *power, float *sketch, size_t stride,
			 size_t D, double frac0, double span);

#endif
