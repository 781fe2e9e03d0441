/* cli_args.h -- number parsing shared by the command-line programs
 * (`lumatrix` and the benchmarks): one definition of what an integer
 * option accepts and of the line that refuses it.
 */
#ifndef LM_CLI_ARGS_H
#define LM_CLI_ARGS_H

/* Parses s as a base-10 integer in lo..hi into *out.  Returns 0, or -1
 * after printing "PROG: OPT: expected an integer in LO..HI, got 'S'" on
 * stderr (*out untouched). */
int lm_cli_parse_long(const char *prog, const char *opt, const char *s, long lo, long hi,
		      long *out);

/* The same for a finite floating-point number in lo..hi: "PROG: OPT:
 * expected a number in LO..HI, got 'S'". */
int lm_cli_parse_number(const char *prog, const char *opt, const char *s, double lo, double hi,
			double *out);

struct lm_render_params;

/* A render parameter of the table (params.h) given as option opt
 * ("--rows") with value s, parsed and range-checked by the table and
 * stored into *p: the benchmarks take their render options this way, so
 * their limits are the CLI's.  Returns 0; 1 when opt is no CLI option of
 * the table (nothing printed); or -1 after printing "PROG: OPT: ..." */
int lm_cli_parse_param(const char *prog, const char *opt, const char *s,
		       struct lm_render_params *p);

#endif
