/* util.h -- the helpers every part of Lumatrix uses (the renderer, the
 * daemon, the CLI, the benchmarks): errors, the clock, whole files.
 *
 * Errors travel in a caller-supplied buffer (err, errlen); lm_seterr writes
 * into it with printf formatting and tolerates err == NULL.  lm_now() is a
 * monotonic clock in seconds.
 *
 * The renderer's other helpers have a file and a header each, by subject:
 * rng.h (the seeded generator), parallel.h (lm_parallel_for), scratch.h
 * (scratch buffers kept between jobs), vecmath.h (3-vectors, Morton codes,
 * medians).  util.h still includes them, so that the files that reach
 * them through util.h (most of renderer/, and branches in flight) build
 * unchanged; a file that needs only one of them includes that one.
 */
#ifndef LM_UTIL_H
#define LM_UTIL_H

#include <stddef.h>

#include "parallel.h"
#include "rng.h"
#include "scratch.h"
#include "vecmath.h"

void lm_seterr(char *err, size_t errlen, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
double lm_now(void);

/* Reads a whole file; *len receives its size.  Returns a malloc'd buffer
 * (one extra NUL byte appended) the caller frees, or NULL with err set. */
char *lm_read_file(const char *path, size_t *len, char *err, size_t errlen);

#endif
