/* cli_args.h -- argument parsing shared by the command-line programs
 * (`lumatrix` and the benchmarks): one definition of what a number
 * option accepts and of the line that refuses it, and the benchmarks'
 * option tables (struct lm_cli_opt, lm_cli_opts_parse).
 */
#ifndef LM_CLI_ARGS_H
#define LM_CLI_ARGS_H

#include <stddef.h>
#include <stdio.h>

/* Parses s as a base-10 integer in lo..hi into *out.  Returns 0, or -1
 * after printing "PROG: OPT: expected an integer in LO..HI, got 'S'" on
 * stderr (*out untouched). */
int lm_cli_parse_long(const char *prog, const char *opt, const char *s, long lo, long hi,
		      long *out);

struct lm_render_params;

/* A render parameter of the table (params.h) given as option opt
 * ("--rows") with value s, parsed and range-checked by the table and
 * stored into *p: the benchmarks take their render options this way, so
 * their limits are the CLI's.  Returns 0; 1 when opt is no CLI option of
 * the table (nothing printed); or -1 after printing "PROG: OPT: ..." */
int lm_cli_parse_param(const char *prog, const char *opt, const char *s,
		       struct lm_render_params *p);

/* A program's own options (a benchmark's --seeds, --ref, its scene) as
 * a table: each row names the option, what it takes, its range and
 * where the value goes, so the ranges are written once, in the table,
 * and every bad value is refused with the same words:
 *   "PROG: --seeds: 0 out of range (1..256)",
 *   "PROG: --seeds: expected an integer in 1..256, got 'x'".
 * Rows whose value is a render quantity name its params.h row (param),
 * whose range they take instead of min..max. */
enum lm_cli_opt_type {
	LM_CLI_INT,   /* int *dst: an integer in the range */
	LM_CLI_LONG,  /* long *dst */
	LM_CLI_SIZE,  /* size_t *dst */
	LM_CLI_REAL,  /* double *dst: a finite number in the range */
	LM_CLI_TEXT,  /* const char **dst: a path, a name (no check) */
	LM_CLI_WORD,  /* word(prog, name, value, dst): a choice of words, a list */
	LM_CLI_FLAG   /* no value: word(prog, name, NULL, dst) when given, else
		       * *(int *)dst = 1 */
};

struct lm_cli_opt {
	const char *name;  /* "--seeds"; a name without '-' ("SCENE", "WIDTH")
			    * is positional: the free arguments fill these rows
			    * in table order */
	enum lm_cli_opt_type type;
	double min, max;   /* inclusive; unused when param is set */
	void *dst;         /* where the value goes; its value before parsing
			    * is the default --help shows */
	const char *param; /* NULL, or the params.h row whose range it has */
	/* LM_CLI_WORD, LM_CLI_FLAG: parses value into dst; 0, or -1 after
	 * printing "PROG: NAME: ..." */
	int (*word)(const char *prog, const char *name, const char *value, void *dst);
	const char *help;  /* a few words for --help, or NULL */
};

/* A program's table: its name (the errors' PROG), its synopsis for
 * --help, its rows, and where its render options go (NULL: it takes
 * none). */
struct lm_cli_program {
	const char *name;                /* "bench_error" */
	const char *synopsis;            /* "SCENE [options]" */
	const struct lm_cli_opt *opts;
	size_t nopts;
	struct lm_render_params *render; /* params.h's options into it, or NULL */
};

/* Takes argv[*i] if it is an option of pg's table (and its value, moving
 * *i past it).  Returns 1 taken, 0 not an option of the table (nothing
 * printed; positional rows are not matched), or -1 after printing why
 * (a bad value, or no value). */
int lm_cli_opt_take(const struct lm_cli_program *pg, int argc, char **argv, int *i);

/* A whole command line argv[1..argc-1]: the options of the table, then
 * the render options of params.h into pg->render (lm_cli_parse_param),
 * then the positional rows in order; --help or -h prints
 * lm_cli_opts_usage on stdout.  Returns 0; 1 after the help (the caller
 * exits 0); or -1 after printing why on stderr (the caller exits 2): a
 * bad value, a missing value, "PROG: unknown option '--x' (PROG --help)",
 * "PROG: unexpected argument 'A'". */
int lm_cli_opts_parse(const struct lm_cli_program *pg, int argc, char **argv);

/* The help: "usage: PROG SYNOPSIS", then a line for each row of the
 * table, "  --seeds N  help (1..256; default 8)", and with pg->render a
 * line saying that the render options are lumatrix render's, with the
 * table's ranges and these defaults. */
void lm_cli_opts_usage(const struct lm_cli_program *pg, FILE *f);

/* An LM_CLI_WORD parser for --method NAME (int *dst, enum lm_method). */
int lm_cli_word_method(const char *prog, const char *name, const char *value, void *dst);
/* An LM_CLI_WORD parser for --visibility NAME (int *dst, enum lm_visibility). */
int lm_cli_word_visibility(const char *prog, const char *name, const char *value, void *dst);

#endif
