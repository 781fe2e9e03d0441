/* http_gate_local.h -- what http_gate.c takes from http_gate_check.c
 * besides http_gate.h's checks (not for other files). */
#ifndef LMD_HTTP_GATE_LOCAL_H
#define LMD_HTTP_GATE_LOCAL_H

#include "http_gate.h"

#include <stddef.h>

/* *v, *n without leading and trailing spaces and tabs. */
void lmd_gate_trim(const char **v, size_t *n);
/* The value of the last header line named name (len n) in head, or NULL. */
const char *lmd_gate_last_header(const char *head, size_t len, const char *name, size_t n,
				 size_t *vlen);

#endif
