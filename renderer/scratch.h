/* scratch.h -- large scratch buffers that outlive a job.  A freed buffer of
 * hundreds of MB goes back to the kernel, and faulting it in again page by
 * page is dear (a large share of an MRCS job's rows: bench/TUNING.md,
 * "Scratch buffers").  So lm_scratch_free keeps the last buffer freed (one,
 * the larger of two, at most LM_SCRATCH_KEEP bytes) for the next
 * lm_scratch_alloc that fits in it; the process holds that memory until
 * lm_scratch_release.  Contents are undefined: the caller initialises what
 * it reads.  Thread-safe. */
#ifndef LM_SCRATCH_H
#define LM_SCRATCH_H

#include <stddef.h>

#define LM_SCRATCH_KEEP ((size_t)1 << 30)
void *lm_scratch_alloc(size_t bytes);     /* NULL when out of memory */
void lm_scratch_free(void *p);            /* NULL: nothing */
void lm_scratch_release(void);            /* frees the kept buffer */

#endif
