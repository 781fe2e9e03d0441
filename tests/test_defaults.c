/* test_defaults.c -- one default: every default and range is in one table
 * (renderer/params.c for a job's and the CLI's parameters, server/options.c
 * for the daemon's options), and what the programs say is read from it:
 * `lumatrixd --help`, `lumatrix --help` and GET /v1/params are compared
 * with the tables here, and the daemon's defaults as applied with the
 * defaults as written. */
#include "budget.h"
#include "daemon_client.h"
#include "job.h"
#include "params.h"
#include "util.h"
#include "../server/options.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Runs cmd, its stdout into a new string (the caller frees it), or NULL. */
static char *capture(const char *cmd)
{
	FILE *p = popen(cmd, "r");
	if (!p)
		return NULL;
	size_t n = 0, cap = 1 << 16;
	char *buf = malloc(cap);
	size_t got;
	while (buf && (got = fread(buf + n, 1, cap - 1 - n, p)) > 0)
		n += got;
	pclose(p);
	if (buf)
		buf[n] = 0;
	return buf;
}

struct help_check {
	const char *help;  /* lumatrixd --help */
	char bad[512];     /* the first option whose line disagrees */
	int n;
};

/* An option's --help line names it with its table default. */
static void check_option(void *ud, const char *name, const char *def, const char *def_text,
			 const char *help)
{
	struct help_check *c = ud;
	char want[160];
	const char *line = strstr(c->help, name);
	while (line && line[strlen(name)] != ' ')
		line = strstr(line + 1, name);
	if (def)
		snprintf(want, sizeof(want), "(default %s)", def);
	else if (def_text)
		snprintf(want, sizeof(want), "(default: %s)", def_text);
	else
		want[0] = 0;
	const char *end = line ? strstr(line, "\n  --") : NULL;
	size_t span = line ? (end ? (size_t)(end - line) : strlen(line)) : 0;
	char first[64];
	snprintf(first, sizeof(first), "%.*s", (int)strcspn(help, "\n"), help);
	int ok = line && memmem(line, span, first, strlen(first)) &&
		 (!want[0] || memmem(line, span, want, strlen(want)));
	c->n++;
	if (!ok && !c->bad[0])
		snprintf(c->bad, sizeof(c->bad), "%s: wants '%s' and '%s'", name, first, want);
}

struct apply_check {
	int n;
	char bad[256];
};

/* Giving an option its written default changes nothing: the default
 * applied (no argument) is the one --help writes. */
static void check_applied(void *ud, const char *name, const char *def, const char *def_text,
			  const char *help)
{
	struct apply_check *c = ud;
	(void)def_text, (void)help;
	if (!def)
		return;
	struct lmd_options a, b;
	char *none[] = { "lumatrixd", NULL };
	char *given[] = { "lumatrixd", (char *)name, (char *)def, NULL };
	int ra = lmd_options_parse(1, none, &a), rb = lmd_options_parse(3, given, &b);
	c->n++;
	if ((ra || rb || memcmp(&a, &b, sizeof(a))) && !c->bad[0])
		snprintf(c->bad, sizeof(c->bad), "%s %s: rc %d %d, or not the default applied",
			 name, def, ra, rb);
}

LM_TEST(defaults_daemon_help_is_the_table)
{
	char cmd[1024];
	snprintf(cmd, sizeof(cmd), "%s/lumatrixd --help", lm_test_builddir());
	char *help = capture(cmd);
	LM_CHECK(help && !strncmp(help, "usage: lumatrixd", 16), "lumatrixd --help: %s",
		 help ? help : "(nothing)");
	struct help_check hc = { .help = help };
	lmd_options_each(check_option, &hc);
	LM_CHECK(hc.n >= 25 && !hc.bad[0], "%d options; %s\n%s", hc.n, hc.bad, help);
	/* the binary's help is the table's, generated, not a text of its own */
	char *mine = NULL;
	size_t len = 0;
	FILE *f = open_memstream(&mine, &len);
	lmd_options_usage(f);
	fclose(f);
	LM_CHECK(mine && !strcmp(mine, help), "lumatrixd --help differs from the table's usage");
	free(mine);
	free(help);
	struct apply_check ac = { 0 };
	lmd_options_each(check_applied, &ac);
	LM_CHECK(ac.n >= 18 && !ac.bad[0], "%d defaults; %s", ac.n, ac.bad);
}

LM_TEST(defaults_cli_help_is_the_table)
{
	char cmd[1024];
	snprintf(cmd, sizeof(cmd), "%s/lumatrix --help", lm_test_builddir());
	char *help = capture(cmd);
	LM_CHECK(help && strstr(help, "usage: lumatrix render"), "lumatrix --help: %s",
		 help ? help : "(nothing)");
	size_t n;
	const struct lm_param *q = lm_params(&n);
	for (size_t i = 0; i < n; i++) {
		char opt[64], range[72], want[256], def[32];
		if (!(q[i].flags & LM_PARAM_CLI))
			continue;
		lm_param_option(&q[i], opt, sizeof(opt));
		lm_param_range(&q[i], range, sizeof(range));
		snprintf(def, sizeof(def), "%g", q[i].def);
		snprintf(want, sizeof(want), "  %s %s  %s (%s; default %s)\n", opt,
			 q[i].type == LM_PARAM_INT ? "N" : "X", q[i].help, range,
			 q[i].def_text ? q[i].def_text : def);
		LM_CHECK(strstr(help, want), "lumatrix --help lacks '%s'", want);
	}
	/* the budget's rule, one clause a line */
	char budget[512], *then;
	lm_param_budget_describe(budget, sizeof(budget));
	LM_CHECK((then = strstr(budget, "; ")) != NULL, "budget: '%s'", budget);
	*++then = 0, then++;
	LM_CHECK(strstr(help, budget) && strstr(help, then) && strstr(budget, "(0.01 / target)"),
		 "lumatrix --help lacks the budget's '%s' '%s'", budget, then);
	free(help);
}

/* Every field of /v1/params (pj: its common and per-method groups) is a
 * job row of the parameter table, with the table's range, help and
 * default. */
static void params_fields_are_the_table(json_t *pj)
{
	json_t *groups[LM_METHOD_COUNT + 1], *v;
	size_t ng = 0, k, seen = 0;
	groups[ng++] = json_object_get(pj, "common");
	json_array_foreach(json_object_get(pj, "methods"), k, v)
		if (ng < LM_METHOD_COUNT + 1)
			groups[ng++] = json_object_get(v, "params");
	for (size_t g = 0; g < ng; g++) {
		const char *name;
		json_t *f;
		json_object_foreach(groups[g], name, f) {
			const struct lm_param *q = lm_param_find(name);
			if (!q) {
				LM_CHECK(!strcmp(name, "visibility") || !strcmp(name, "default_light"),
					 "/v1/params field %s is not in the table", name);
				continue;
			}
			seen++;
			LM_CHECK(q->flags & LM_PARAM_JOB, "%s: not a job field of the table", name);
			LM_CHECK(json_number_value(json_object_get(f, "min")) == q->min &&
					 json_number_value(json_object_get(f, "max")) == q->max,
				 "%s: range %s differs from the table's", name, json_dumps(f, 0));
			LM_CHECK(!strcmp(json_string_value(json_object_get(f, "help")), q->help),
				 "%s: help differs from the table's", name);
			json_t *def = json_object_get(f, "default");
			const char *dt = json_string_value(json_object_get(f, "default_text"));
			LM_CHECK(!q->def_text || (dt && !strcmp(dt, q->def_text)),
				 "%s: default_text '%s', the table's '%s'", name, dt ? dt : "",
				 q->def_text);
			/* rows and columns: the method's own budget, resolved (budget.h) */
			if (!q->def_text && json_is_number(def) && strcmp(name, "rows") &&
			    strcmp(name, "columns") && strcmp(name, "passes"))
				LM_CHECK(json_number_value(def) == q->def, "%s: default %g, the table's %g",
					 name, json_number_value(def), q->def);
		}
	}
	LM_CHECK(seen >= 20, "only %zu table fields in /v1/params", seen);
}

/* GET /v1/params: every numeric field it describes has the table's
 * range and help, and its default where the table gives one. */
LM_TEST(defaults_v1_params_is_the_table)
{
	struct daemon d;
	struct resp r;
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "GET", "/v1/params", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "GET /v1/params");
	json_t *pj = json_loadb(r.body, r.len, 0, NULL);
	params_fields_are_the_table(pj);
	if (lm_test_failed)
		return;
	/* the automatic budget's constants: the table's row, served */
	const struct lm_param_budget *b = lm_param_budget();
	json_t *bj = json_object_get(json_object_get(pj, "no_method"), "budget");
	json_t *bc = json_object_get(bj, "columns"), *br = json_object_get(bj, "rows");
	char words[512];
	lm_param_budget_describe(words, sizeof(words));
	LM_CHECK(json_number_value(json_object_get(bj, "ref_error")) == b->ref_error &&
			 json_number_value(json_object_get(bc, "at_ref_error")) == b->columns_ref &&
			 json_number_value(json_object_get(bc, "min")) == b->columns_min &&
			 json_number_value(json_object_get(bc, "max")) == b->columns_max &&
			 json_number_value(json_object_get(bj, "columns_per_row")) == b->columns_per_row &&
			 json_number_value(json_object_get(br, "min")) == b->rows_min &&
			 json_number_value(json_object_get(br, "max")) == b->rows_max &&
			 json_number_value(json_object_get(bj, "pilot_min_columns")) == b->pilot_min &&
			 !strcmp(json_string_value(json_object_get(bj, "help")), words),
		 "/v1/params no_method.budget %s differs from the table's", json_dumps(bj, 0));
	LM_CHECK(lm_param_find("split") && lm_param_find("frames_per_task"),
		 "split and frames_per_task are not rows of the table");
	/* the stage names: one list (jobs.c), served for the page; /metrics
	 * labels its stages from it ("oracle" for oracle_setup, and "total") */
	json_t *stages = json_object_get(pj, "stages");
	LM_CHECK(json_array_size(stages) == 9 &&
			 !strcmp(json_string_value(json_array_get(stages, 0)), "load") &&
			 !strcmp(json_string_value(json_array_get(stages, 8)), "encode"),
		 "stages: %s", json_dumps(stages, 0));
	struct resp m;
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &m) == 0 && m.status == 200,
		 "GET /metrics");
	int labels = 0;
	for (const char *p = m.body; (p = strstr(p, "lumatrix_stage_seconds_sum{stage=\"")) != NULL;
	     labels++) {
		char name[32] = "";
		p += strlen("lumatrix_stage_seconds_sum{stage=\"");
		snprintf(name, sizeof(name), "%.*s", (int)strcspn(p, "\""), p);
		int found = !strcmp(name, "total") || !strcmp(name, "oracle");
		for (size_t s = 0; !found && s < json_array_size(stages); s++)
			found = !strcmp(name, json_string_value(json_array_get(stages, s)));
		LM_CHECK(found, "/metrics stage %s is not in /v1/params stages", name);
	}
	LM_CHECK(labels == 7, "%d stage labels in /metrics", labels);
	resp_free(&m);
	/* the page keeps no list of its own */
	char path[1024];
	size_t len;
	snprintf(path, sizeof(path), "%s/server/web/app.js", lm_test_srcdir());
	char *js = lm_read_file(path, &len, NULL, 0);
	LM_CHECK(js && strstr(js, "paramsDesc.stages") && !strstr(js, "\"oracle_setup\", \"rows\""),
		 "app.js does not read the stages from /v1/params");
	free(js);
	json_decref(pj);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 30) == 0, "daemon did not stop");
}

/* The benchmarks take the render options through the table: a value out
 * of the table's range is refused with its words, not read by atoi. */
LM_TEST(defaults_bench_options_are_the_table)
{
	static const char *const benches[] = { "bench_error", "bench_budget", "bench_seeds" };
	static const char *const opts[] = { "--rows", "--columns", "--vpls", "--width" };
	for (size_t b = 0; b < sizeof(benches) / sizeof(benches[0]); b++)
		for (size_t o = 0; o < sizeof(opts) / sizeof(opts[0]); o++) {
			const struct lm_param *q = lm_param_find_option(opts[o]);
			char cmd[1024], range[72], want[160];
			LM_CHECK(q, "%s is no option of the table", opts[o]);
			lm_param_range(q, range, sizeof(range));
			snprintf(want, sizeof(want), "%s: %s: %.0f out of range (%s)", benches[b],
				 opts[o], q->max + 1, range);
			snprintf(cmd, sizeof(cmd), "%s/bench/%s cornell %s %.0f 2>&1; echo rc=$?",
				 lm_test_builddir(), benches[b], opts[o], q->max + 1);
			char *out = capture(cmd);
			LM_CHECK(out && strstr(out, want) && strstr(out, "rc=2"), "%s: '%s', got '%s'",
				 cmd, want, out ? out : "");
			free(out);
		}
}

/* The benchmarks parse their own options through one option table each
 * (cli/cli_args.h's lm_cli_opts_parse), whose ranges --help prints: no
 * atoi, strtol or strcmp chain on an option's name left in their sources
 * (bench_completion.c and bench_budget.c aside: another branch merges
 * them), and every numeric row refuses its range's end + 1 and a word
 * with the table's words and exit status 2. */
static const char *const table_benches[] = { "bench_anim", "bench_cluster", "bench_error",
					     "bench_gl", "bench_oracle", "bench_rays",
					     "bench_seeds", "bench_table" };

/* Whether src parses an argument by hand: a number converter, or an
 * option's name compared. */
static const char *hand_parsed(const char *src)
{
	static const char *const calls[] = { "atoi(", "atol(", "atof(", "strtol(", "strtoul(",
					     "strtod(", "strtoll(", "sscanf(",
					     "lm_cli_parse_long(", "lm_cli_parse_number(" };
	for (size_t k = 0; k < sizeof(calls) / sizeof(calls[0]); k++)
		if (strstr(src, calls[k]))
			return calls[k];
	for (const char *p = src; (p = strstr(p, "strcmp(")) != NULL; p++) {
		size_t n = strcspn(p, ")");
		if (memmem(p, n, "\"-", 2))
			return "strcmp on an option";
	}
	return NULL;
}

LM_TEST(defaults_bench_sources_parse_through_the_table)
{
	for (size_t b = 0; b < sizeof(table_benches) / sizeof(table_benches[0]); b++) {
		char path[1024];
		size_t len;
		snprintf(path, sizeof(path), "%s/bench/%s.c", lm_test_srcdir(), table_benches[b]);
		char *src = lm_read_file(path, &len, NULL, 0);
		LM_CHECK(src, "cannot read %s", path);
		const char *how = hand_parsed(src);
		LM_CHECK(!how, "%s parses an argument by hand (%s)", path, how);
		LM_CHECK(strstr(src, "lm_cli_opts_parse("), "%s does not parse through its table", path);
		free(src);
	}
	/* the checker itself: a hand-parsed option is caught */
	LM_CHECK(hand_parsed("seeds = atoi(v);") && hand_parsed("if (!strcmp(a, \"--seeds\"))") &&
			 !hand_parsed("strcmp(b->set.scene_dir, LM_SCENE_DIR)"),
		 "hand_parsed misses a case");
}

/* One row of a --help listing: "  NAME[ N|X]  help (LO..HI; default D)". */
struct help_row {
	char name[64], lo[32], hi[32], def[64];
	int real;
};

static int help_row(const char *line, struct help_row *r)
{
	memset(r, 0, sizeof(*r));
	if (strncmp(line, "  ", 2) || line[2] == ' ' || !strncmp(line, "  and ", 6))
		return -1;
	snprintf(r->name, sizeof(r->name), "%.*s", (int)strcspn(line + 2, " \n"), line + 2);
	const char *rest = line + 2 + strlen(r->name);
	r->real = !strncmp(rest, " X ", 3);
	const char *eol = line + strcspn(line, "\n"), *open = NULL;
	for (const char *p = rest; p < eol; p++) /* the last parenthesis of the line */
		if (*p == '(')
			open = p;
	const char *dots = open ? strstr(open, "..") : NULL;
	if (open && dots && dots < eol) {
		snprintf(r->lo, sizeof(r->lo), "%.*s", (int)(dots - open - 1), open + 1);
		snprintf(r->hi, sizeof(r->hi), "%.*s", (int)strcspn(dots + 2, ";)"), dots + 2);
	}
	const char *d = open ? strstr(open, "default ") : NULL;
	if (d && d < eol)
		snprintf(r->def, sizeof(r->def), "%.*s", (int)strcspn(d + 8, ")"), d + 8);
	return 0;
}

/* Runs "BENCH ARGS 2>&1; echo rc=$?" and checks the output holds want
 * and rc=2. */
static void refused(const char *bench, const char *args, const char *want)
{
	char cmd[2048];
	snprintf(cmd, sizeof(cmd), "%s/bench/%s %s 2>&1; echo rc=$?", lm_test_builddir(), bench,
		 args);
	char *out = capture(cmd);
	LM_CHECK(out && strstr(out, want) && strstr(out, "rc=2"), "%s: wants '%s', got '%s'", cmd,
		 want, out ? out : "");
	free(out);
}

LM_TEST(defaults_bench_own_options_refuse_out_of_range)
{
	int checked = 0;
	for (size_t b = 0; b < sizeof(table_benches) / sizeof(table_benches[0]); b++) {
		const char *bench = table_benches[b];
		char cmd[1024], prefix[512] = "", args[1024], want[256];
		int words = 0;
		snprintf(cmd, sizeof(cmd), "%s/bench/%s --help; echo rc=$?", lm_test_builddir(), bench);
		char *help = capture(cmd);
		char usage[64];
		snprintf(usage, sizeof(usage), "usage: %s ", bench);
		LM_CHECK(help && !strncmp(help, usage, strlen(usage)) && strstr(help, "rc=0"),
			 "%s --help: %s", bench, help ? help : "");
		for (const char *line = strchr(help, '\n'); line && line[1]; line = strchr(line + 1, '\n')) {
			struct help_row r;
			if (help_row(line + 1, &r))
				continue;
			int positional = r.name[0] != '-';
			if (r.hi[0]) { /* a number: its range's end + 1, and a word */
				double hi = atof(r.hi), over = r.real ? hi + 1 : floor(hi) + 1;
				snprintf(args, sizeof(args), "%s %s%s%.0f", prefix,
					 positional ? "" : r.name, positional ? "" : " ", over);
				snprintf(want, sizeof(want), "%s: %s: %.0f out of range (%s..%s)", bench,
					 r.name, over, r.lo, r.hi);
				refused(bench, args, want);
				if (!words++) { /* a word for a number: once a bench */
					snprintf(args, sizeof(args), "%s %s%swords", prefix,
						 positional ? "" : r.name, positional ? "" : " ");
					snprintf(want, sizeof(want),
						 "%s: %s: expected %s in %s..%s, got 'words'", bench,
						 r.name, r.real ? "a number" : "an integer", r.lo, r.hi);
					refused(bench, args, want);
				}
				checked++;
			}
			if (positional) { /* the next positional rows come after this one */
				size_t n = strlen(prefix);
				snprintf(prefix + n, sizeof(prefix) - n, " %s",
					 r.hi[0] ? r.def : "cornell");
			}
		}
		free(help);
		/* an option of no table */
		snprintf(want, sizeof(want), "%s: unknown option '--no-such-option' (%s --help)", bench,
			 bench);
		refused(bench, "--no-such-option", want);
	}
	LM_NOTE("%d numeric options of %zu benchmarks refused their range's end + 1", checked,
		sizeof(table_benches) / sizeof(table_benches[0]));
	LM_CHECK(checked >= 35, "only %d numeric options checked", checked);
}

/* The numeric literals of a C file outside comments and strings, into v
 * (at most cap); returns the count. */
static size_t literals(const char *src, double *v, size_t cap)
{
	size_t n = 0;
	for (const char *c = src; *c && n < cap;) {
		if (c[0] == '/' && c[1] == '*') {
			const char *e = strstr(c + 2, "*/");
			c = e ? e + 2 : c + strlen(c);
		} else if (c[0] == '/' && c[1] == '/') {
			c += strcspn(c, "\n");
		} else if (*c == '"' || *c == '\'') {
			char q = *c++;
			while (*c && *c != q)
				c += c[0] == '\\' && c[1] ? 2 : 1;
			c += *c != 0;
		} else if (isdigit((unsigned char)*c) && (c == src || (!isalnum((unsigned char)c[-1]) &&
								     c[-1] != '_' && c[-1] != '.'))) {
			char *end;
			v[n++] = strtod(c, &end);
			c = end > c ? end : c + 1;
			while (isalnum((unsigned char)*c) || *c == '_' || *c == '.')
				c++;
		} else {
			c++;
		}
	}
	return n;
}

/* The automatic budget reads its constants from the table's row
 * (params.h, struct lm_param_budget): budget.c's first guess follows
 * every one of them at their clamps, the pilot's rule its floor and
 * ceiling, and neither budget.c nor budget.h writes one of the numbers
 * again (a second copy fails here). */
LM_TEST(defaults_budget_is_the_table)
{
	const struct lm_param_budget *b = lm_param_budget();
	static const double targets[] = { 0.5, 0.05, 0.02, 0.01, 0.003, 1e-4 };
	int low = 0, high = 0;
	for (size_t k = 0; k < sizeof(targets) / sizeof(targets[0]); k++) {
		struct lm_render_params p = { .method = LM_METHOD_MRCS, .target_error = targets[k] };
		lm_budget_auto(&p);
		double c = b->columns_ref * pow(b->ref_error / targets[k], 2.0 / 3.0);
		long want_c = lround(fmin(b->columns_max, fmax(b->columns_min, c)));
		long want_r = lround(fmin(b->rows_max, fmax(b->rows_min, want_c / b->columns_per_row)));
		LM_CHECK(p.columns == want_c && p.rows == want_r && p.budget_auto,
			 "target %g: %d rows %d columns, the table's rule gives %ld %ld", targets[k],
			 p.rows, p.columns, want_r, want_c);
		low += p.columns == (int)b->columns_min && p.rows == (int)b->rows_min;
		high += p.columns == (int)b->columns_max && p.rows == (int)b->rows_max;
	}
	LM_CHECK(low && high, "the targets reach neither clamp (%d, %d)", low, high);
	struct lm_render_params at = { .method = LM_METHOD_MRCS, .target_error = b->ref_error };
	lm_budget_auto(&at);
	LM_CHECK(at.columns == (int)b->columns_ref, "at the reference target: %d columns",
		 at.columns);
	/* the pilot: at most columns_max, at least pilot_min, where a
	 * re-clustering costs nothing */
	struct lm_budget_probe pr = { .target = 0.02, .columns = b->columns_max / 2, .alpha = 1.0,
				      .pass_error = 1.0, .t_cluster = 0, .t_column = 0.01 };
	LM_CHECK(lm_budget_columns(&pr) == (size_t)b->columns_max, "pilot ceiling: %zu",
		 lm_budget_columns(&pr));
	pr.columns = b->pilot_min * 2;
	pr.pass_error = 1e-6;
	LM_CHECK(lm_budget_columns(&pr) == (size_t)b->pilot_min, "pilot floor: %zu",
		 lm_budget_columns(&pr));
	/* no second copy */
	static const char *const files[] = { "renderer/budget.c", "renderer/budget.h" };
	const double consts[] = { b->ref_error, b->columns_ref, b->columns_min, b->columns_max,
				  b->rows_min, b->rows_max, b->pilot_min };
	for (size_t f = 0; f < sizeof(files) / sizeof(files[0]); f++) {
		char path[1024];
		size_t len;
		snprintf(path, sizeof(path), "%s/%s", lm_test_srcdir(), files[f]);
		char *src = lm_read_file(path, &len, NULL, 0);
		LM_CHECK(src, "cannot read %s", path);
		static double v[4096];
		size_t n = literals(src, v, sizeof(v) / sizeof(v[0]));
		free(src);
		LM_CHECK(n >= 5 || f == 1, "%s: only %zu literals read", files[f], n);
		for (size_t i = 0; i < n; i++)
			for (size_t k = 0; k < sizeof(consts) / sizeof(consts[0]); k++)
				LM_CHECK(v[i] != consts[k],
					 "%s writes %g, a number of the table's budget row (params.c)",
					 files[f], v[i]);
	}
}
