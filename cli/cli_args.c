/* cli_args.c -- number parsing shared by the command-line programs.
 *
 * DESIGN: stateless; the only output besides *out is the refusal line on
 * stderr, so every program words a bad number the same way.  The option
 * tables (struct lm_cli_opt) of the benchmarks parse here too, their
 * numbers through params.h's lm_param_parse: one wording for the CLI,
 * the job fields and the benchmarks.
 */
#include "cli_args.h"
#include "oracle.h"
#include "params.h"
#include "render.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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

/* The row's range as params.h writes it: its param's, or min..max. */
static struct lm_param opt_param(const struct lm_cli_opt *o)
{
	const struct lm_param *t = o->param ? lm_param_find(o->param) : NULL;
	struct lm_param q = { .name = o->name, .min = o->min, .max = o->max };
	if (t)
		q.min = t->min, q.max = t->max;
	q.type = o->type == LM_CLI_REAL ? LM_PARAM_REAL : LM_PARAM_INT;
	return q;
}

/* One value of row o.  Returns 0, or -1 after printing why. */
static int opt_value(const char *prog, const struct lm_cli_opt *o, const char *s)
{
	if (o->type == LM_CLI_TEXT) {
		*(const char **)o->dst = s;
		return 0;
	}
	if (o->type == LM_CLI_WORD || o->type == LM_CLI_FLAG)
		return o->word(prog, o->name, s, o->dst);
	struct lm_param q = opt_param(o);
	char err[256];
	double v;
	if (lm_param_parse(&q, s, o->name, &v, err, sizeof(err))) {
		fprintf(stderr, "%s: %s\n", prog, err);
		return -1;
	}
	if (o->type == LM_CLI_INT)
		*(int *)o->dst = (int)v;
	else if (o->type == LM_CLI_LONG)
		*(long *)o->dst = (long)v;
	else if (o->type == LM_CLI_SIZE)
		*(size_t *)o->dst = (size_t)v;
	else
		*(double *)o->dst = v;
	return 0;
}

int lm_cli_opt_take(const struct lm_cli_program *pg, int argc, char **argv, int *i)
{
	const char *a = argv[*i];
	for (size_t k = 0; k < pg->nopts; k++) {
		const struct lm_cli_opt *o = &pg->opts[k];
		if (o->name[0] != '-' || strcmp(o->name, a))
			continue;
		if (o->type == LM_CLI_FLAG) {
			if (o->word)
				return o->word(pg->name, o->name, NULL, o->dst) ? -1 : 1;
			*(int *)o->dst = 1;
			return 1;
		}
		if (*i + 1 >= argc) {
			fprintf(stderr, "%s: %s needs a value\n", pg->name, a);
			return -1;
		}
		(*i)++;
		return opt_value(pg->name, o, argv[*i]) ? -1 : 1;
	}
	return 0;
}

/* A free argument into the next positional row from *next on.  Returns
 * 0, or -1 after printing why. */
static int opt_positional(const struct lm_cli_program *pg, const char *a, size_t *next)
{
	for (; *next < pg->nopts; (*next)++) {
		const struct lm_cli_opt *o = &pg->opts[*next];
		if (o->name[0] != '-') {
			(*next)++;
			return opt_value(pg->name, o, a);
		}
	}
	fprintf(stderr, "%s: unexpected argument '%s' (%s --help)\n", pg->name, a, pg->name);
	return -1;
}

int lm_cli_opts_parse(const struct lm_cli_program *pg, int argc, char **argv)
{
	size_t next = 0;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
			lm_cli_opts_usage(pg, stdout);
			return 1;
		}
		int rc = lm_cli_opt_take(pg, argc, argv, &i);
		if (rc < 0)
			return -1;
		if (rc > 0)
			continue;
		if (pg->render && lm_param_find_option(a)) {
			if (!v) {
				fprintf(stderr, "%s: %s needs a value\n", pg->name, a);
				return -1;
			}
			rc = lm_cli_parse_param(pg->name, a, v, pg->render);
			if (rc < 0)
				return -1;
			if (rc == 0) {
				i++;
				continue;
			}
		}
		if (a[0] == '-' && a[1]) {
			fprintf(stderr, "%s: unknown option '%s' (%s --help)\n", pg->name, a, pg->name);
			return -1;
		}
		if (opt_positional(pg, a, &next))
			return -1;
	}
	return 0;
}

/* A number as params.h writes it: integers without a decimal point. */
static void opt_num(double v, char *buf, size_t len)
{
	if (v == floor(v) && fabs(v) < 1e15)
		snprintf(buf, len, "%.0f", v);
	else
		snprintf(buf, len, "%g", v);
}

/* Row o's default, its dst's value before parsing, into buf ("" none). */
static void opt_default(const struct lm_cli_opt *o, char *buf, size_t len)
{
	buf[0] = 0;
	if (o->type == LM_CLI_INT)
		opt_num(*(const int *)o->dst, buf, len);
	else if (o->type == LM_CLI_LONG)
		opt_num((double)*(const long *)o->dst, buf, len);
	else if (o->type == LM_CLI_SIZE)
		opt_num((double)*(const size_t *)o->dst, buf, len);
	else if (o->type == LM_CLI_REAL && !isnan(*(const double *)o->dst)) /* NaN: none */
		opt_num(*(const double *)o->dst, buf, len);
	else if (o->type == LM_CLI_TEXT && *(const char *const *)o->dst)
		snprintf(buf, len, "%s", *(const char *const *)o->dst);
}

void lm_cli_opts_usage(const struct lm_cli_program *pg, FILE *f)
{
	fprintf(f, "usage: %s %s\n", pg->name, pg->synopsis);
	for (size_t k = 0; k < pg->nopts; k++) {
		const struct lm_cli_opt *o = &pg->opts[k];
		int number = o->type <= LM_CLI_REAL;
		char range[72] = "", def[160], paren[260] = "";
		if (number) {
			struct lm_param q = opt_param(o);
			lm_param_range(&q, range, sizeof(range));
		}
		opt_default(o, def, sizeof(def));
		if (number && o->type != LM_CLI_REAL) { /* a default outside the range: "not given" */
			struct lm_param q = opt_param(o);
			double d = atof(def);
			if (d < q.min || d > q.max)
				def[0] = 0;
		}
		if (range[0] || def[0])
			snprintf(paren, sizeof(paren), " (%s%s%s%s)", range, range[0] && def[0] ? "; " : "",
				 def[0] ? "default " : "", def);
		const char *arg = o->name[0] != '-' || o->type == LM_CLI_FLAG ? ""
				  : !number ? " VALUE" : o->type == LM_CLI_REAL ? " X" : " N";
		fprintf(f, "  %s%s  %s%s\n", o->name, arg, o->help ? o->help : "",
			o->help ? paren : paren + !!paren[0]);
	}
	if (pg->render)
		fprintf(f, "  and the render options of `lumatrix render --help`, with their ranges "
			   "(here --width %d --height %d --vpls %zu by default)\n",
			pg->render->width, pg->render->height, pg->render->vpls);
}

int lm_cli_word_method(const char *prog, const char *name, const char *value, void *dst)
{
	int m = lm_method_parse(value);
	if (m < 0) {
		fprintf(stderr, "%s: %s: unknown method '%s'\n", prog, name, value);
		return -1;
	}
	*(int *)dst = m;
	return 0;
}

int lm_cli_word_visibility(const char *prog, const char *name, const char *value, void *dst)
{
	int v = lm_visibility_parse(value);
	if (v < 0) {
		fprintf(stderr, "%s: %s: expected auto, shadowmap or raytrace, got '%s'\n", prog, name,
			value);
		return -1;
	}
	*(int *)dst = v;
	return 0;
}
