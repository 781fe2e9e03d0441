/* cli_args.c -- number parsing shared by the command-line programs.
 *
 * DESIGN: stateless; the only output besides *out is the refusal line on
 * stderr, so every program words a bad number the same way.
 */
#include "cli_args.h"
#include "params.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

int lm_cli_parse_long(const char *prog, const char *opt, const char *s, long lo, long hi,
		      long *out)
{
	char *end;
	errno = 0;
	long v = strtol(s, &end, 10);
	if (errno || end == s || *end || v < lo || v > hi) {
		fprintf(stderr, "%s: %s: expected an integer in %ld..%ld, got '%s'\n", prog, opt, lo,
			hi, s);
		return -1;
	}
	*out = v;
	return 0;
}

int lm_cli_parse_number(const char *prog, const char *opt, const char *s, double lo, double hi,
			double *out)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (errno || end == s || *end || !isfinite(v) || v < lo || v > hi) {
		fprintf(stderr, "%s: %s: expected a number in %g..%g, got '%s'\n", prog, opt, lo, hi,
			s);
		return -1;
	}
	*out = v;
	return 0;
}

int lm_cli_parse_param(const char *prog, const char *opt, const char *s,
		       struct lm_render_params *p)
{
	const struct lm_param *q = lm_param_find_option(opt);
	char err[256];
	double v;
	if (!q || q->store == LM_STORE_NONE)
		return 1;
	if (lm_param_parse(q, s, opt, &v, err, sizeof(err))) {
		fprintf(stderr, "%s: %s\n", prog, err);
		return -1;
	}
	lm_param_set(p, q, v);
	return 0;
}
