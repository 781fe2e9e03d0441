/* util.c -- see util.h. */
#include "util.h"
#include "utf8.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

void lm_seterr(char *err, size_t errlen, const char *fmt, ...)
{
	va_list ap;
	if (!err || !errlen)
		return;
	va_start(ap, fmt);
	int n = vsnprintf(err, errlen, fmt, ap);
	va_end(ap);
	if (n >= 0 && (size_t)n >= errlen)
		lm_utf8_trim(err); /* cut on a character boundary */
}

double lm_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

char *lm_read_file(const char *path, size_t *len, char *err, size_t errlen)
{
	FILE *f = fopen(path, "rb");
	char *buf = NULL;
	long size;
	if (!f) {
		lm_seterr(err, errlen, "%s: %s", path, strerror(errno));
		return NULL;
	}
	if (fseek(f, 0, SEEK_END) != 0 || (size = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
		lm_seterr(err, errlen, "%s: cannot determine size", path);
		goto out;
	}
	buf = malloc((size_t)size + 1);
	if (!buf) {
		lm_seterr(err, errlen, "%s: out of memory (%ld bytes)", path, size);
		goto out;
	}
	if (fread(buf, 1, (size_t)size, f) != (size_t)size) {
		lm_seterr(err, errlen, "%s: read error", path);
		free(buf);
		buf = NULL;
		goto out;
	}
	buf[size] = 0;
	if (len)
		*len = (size_t)size;
out:
	fclose(f);
	return buf;
}

/* PCG32 (O'Neill), XSH RR variant. */
void lm_rng_seed(lm_rng *r, uint64_t seed, uint64_t stream)
{
	r->state = 0;
	r->inc = (stream << 1) | 1u;
	lm_rng_u32(r);
	r->state += seed;
	lm_rng_u32(r);
}

uint32_t lm_rng_u32(lm_rng *r)
{
	uint64_t old = r->state;
	r->state = old * 6364136223846793005ULL + r->inc;
	uint32_t xorshifted = (uint32_t)(((old >> 18u) ^ old) >> 27u);
	uint32_t rot = (uint32_t)(old >> 59u);
	return (xorshifted >> rot) | (xorshifted << ((-rot) & 31));
}

float lm_rng_float(lm_rng *r)
{
	return (lm_rng_u32(r) >> 8) * (1.0f / 16777216.0f);
}

double lm_rng_double(lm_rng *r)
{
	uint64_t hi = lm_rng_u32(r) >> 5, lo = lm_rng_u32(r) >> 6;
	return (hi * 67108864.0 + lo) * (1.0 / 9007199254740992.0);
}

uint32_t lm_rng_below(lm_rng *r, uint32_t n)
{
	/* Lemire's nearly divisionless method, with rejection for exactness. */
	uint64_t m = (uint64_t)lm_rng_u32(r) * n;
	uint32_t l = (uint32_t)m;
	if (l < n) {
		uint32_t t = (-n) % n;
		while (l < t) {
			m = (uint64_t)lm_rng_u32(r) * n;
			l = (uint32_t)m;
		}
	}
	return (uint32_t)(m >> 32);
}

void lm_rng_permutation(lm_rng *r, uint32_t *order, size_t n)
{
	for (size_t k = 0; k < n; k++)
		order[k] = (uint32_t)k;
	for (size_t k = n; k > 1; k--) {
		uint32_t i = lm_rng_below(r, (uint32_t)k);
		uint32_t t = order[k - 1];
		order[k - 1] = order[i];
		order[i] = t;
	}
}

size_t lm_cdf_find(const double *cdf, size_t n, double u)
{
	size_t lo = 0, hi = n - 1;
	while (lo < hi) {
		size_t mid = lo + (hi - lo) / 2;
		if (cdf[mid] > u)
			hi = mid;
		else
			lo = mid + 1;
	}
	return lo;
}

int lm_default_threads(void)
{
	long n = sysconf(_SC_NPROCESSORS_ONLN);
	if (n < 1)
		n = 1;
	if (n > 64)
		n = 64;
	return (int)n;
}

struct pf_task {
	void (*fn)(void *, size_t, size_t);
	void *ctx;
	size_t n, chunk;
	size_t next; /* guarded by lock */
	pthread_mutex_t lock;
};

static void *pf_worker(void *arg)
{
	struct pf_task *t = arg;
	for (;;) {
		pthread_mutex_lock(&t->lock);
		size_t b = t->next;
		t->next = b + t->chunk;
		pthread_mutex_unlock(&t->lock);
		if (b >= t->n)
			break;
		size_t e = b + t->chunk < t->n ? b + t->chunk : t->n;
		t->fn(t->ctx, b, e);
	}
	return NULL;
}

void lm_parallel_for(size_t n, int nthreads, void (*fn)(void *, size_t, size_t), void *ctx)
{
	if (n == 0)
		return;
	if (nthreads <= 0)
		nthreads = lm_default_threads();
	if (nthreads == 1 || n == 1) {
		fn(ctx, 0, n);
		return;
	}
	struct pf_task t = { .fn = fn, .ctx = ctx, .n = n, .next = 0 };
	/* Several chunks per thread balance uneven work. */
	t.chunk = n / ((size_t)nthreads * 8);
	if (t.chunk < 1)
		t.chunk = 1;
	pthread_mutex_init(&t.lock, NULL);
	pthread_t th[64];
	int started = 0;
	for (int i = 1; i < nthreads; i++)
		if (pthread_create(&th[started], NULL, pf_worker, &t) == 0)
			started++;
	pf_worker(&t);
	for (int i = 0; i < started; i++)
		pthread_join(th[i], NULL);
	pthread_mutex_destroy(&t.lock);
}

void lm_cross(const float *a, const float *b, float *out)
{
	float x = a[1] * b[2] - a[2] * b[1];
	float y = a[2] * b[0] - a[0] * b[2];
	float z = a[0] * b[1] - a[1] * b[0];
	out[0] = x;
	out[1] = y;
	out[2] = z;
}

static uint32_t spread10(uint32_t x)
{
	x &= 0x3ff;
	x = (x | (x << 16)) & 0x030000ff;
	x = (x | (x << 8)) & 0x0300f00f;
	x = (x | (x << 4)) & 0x030c30c3;
	x = (x | (x << 2)) & 0x09249249;
	return x;
}

uint32_t lm_morton3(const float p[3], const float lo[3], const float ext[3])
{
	uint32_t code = 0;
	for (int a = 0; a < 3; a++) {
		float u = (p[a] - lo[a]) / (ext[a] > 0 ? ext[a] : 1.0f);
		uint32_t q = (uint32_t)fminf(fmaxf(u * 1023.0f, 0.0f), 1023.0f);
		code |= spread10(q) << a;
	}
	return code;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

double lm_sort_median(double *v, size_t n)
{
	if (n == 0)
		return 0.0;
	qsort(v, n, sizeof(*v), cmp_double);
	return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* ---- scratch buffers (util.h) ---- */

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
