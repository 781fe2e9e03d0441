/* util.c -- errors, the clock and whole files; see util.h. */
#include "util.h"
#include "utf8.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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
