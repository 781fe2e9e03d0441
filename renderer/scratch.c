/* scratch.c -- large scratch buffers kept between jobs; see scratch.h. */
#include "scratch.h"

#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define SCRATCH_HEADER 64 /* holds the capacity; keeps malloc's alignment */

static pthread_mutex_t scratch_mu = PTHREAD_MUTEX_INITIALIZER;
static unsigned char *scratch_kept; /* a header, or NULL */

static size_t scratch_capacity(const unsigned char *h)
{
	size_t c;
	memcpy(&c, h, sizeof(c));
	return c;
}

void *lm_scratch_alloc(size_t bytes)
{
	unsigned char *h = NULL;
	pthread_mutex_lock(&scratch_mu);
	if (scratch_kept && scratch_capacity(scratch_kept) >= bytes) {
		h = scratch_kept;
		scratch_kept = NULL;
	}
	pthread_mutex_unlock(&scratch_mu);
	if (!h) {
		if (bytes > SIZE_MAX - SCRATCH_HEADER)
			return NULL;
		h = malloc(SCRATCH_HEADER + bytes);
		if (!h)
			return NULL;
		memcpy(h, &bytes, sizeof(bytes));
	}
	return h + SCRATCH_HEADER;
}

void lm_scratch_free(void *p)
{
	if (!p)
		return;
	unsigned char *h = (unsigned char *)p - SCRATCH_HEADER, *drop = h;
	if (scratch_capacity(h) <= LM_SCRATCH_KEEP) {
		pthread_mutex_lock(&scratch_mu);
		if (!scratch_kept || scratch_capacity(scratch_kept) < scratch_capacity(h)) {
			drop = scratch_kept;
			scratch_kept = h;
		}
		pthread_mutex_unlock(&scratch_mu);
	}
	free(drop);
}

void lm_scratch_release(void)
{
	pthread_mutex_lock(&scratch_mu);
	unsigned char *h = scratch_kept;
	scratch_kept = NULL;
	pthread_mutex_unlock(&scratch_mu);
	free(h);
}
