/* params.h -- the one table of a render's numeric parameters: name, type,
 * range, default and help.  Three readers take their limits from it, so
 * they cannot disagree:
 *   - the CLI's options (`--NAME`, with '-' for '_': `--cube-size`),
 *   - the daemon's job JSON (server/job_parse.c, the field NAME),
 *   - lm_render_params_resolve (render_params.h), which fills the defaults and
 *     refuses what is out of range.
 * Checks beyond one value (pixel count, the reduced matrix's size) stay in
 * lm_render_params_resolve.  Names that take words (method, visibility,
 * gl) are parsed by their own modules.
 *
 * Errors read the same from all three: "NAME: V out of range (MIN..MAX)",
 * integers printed as integers.  A value of 0 in struct lm_render_params
 * means "the default" for every parameter whose range excludes 0.
 *
 * Adding a parameter: one row in params.c (and the struct field it names);
 * the CLI, the job parser, GET /v1/params and the validation follow.
 * Pure data and pure functions: safe from any thread.
 */
#ifndef LM_PARAMS_H
#define LM_PARAMS_H

#include <stddef.h>
#include "render_params.h"

enum lm_param_type {
	LM_PARAM_INT,  /* whole numbers only: "1.5" and 1.5 are refused */
	LM_PARAM_REAL
};

/* Where a parameter lives in struct lm_render_params (NONE: a host-only
 * setting, such as the PNG exposure). */
enum lm_param_store {
	LM_STORE_NONE,
	LM_STORE_INT,
	LM_STORE_SIZE,
	LM_STORE_U64,
	LM_STORE_FLOAT,
	LM_STORE_DOUBLE
};

/* The farm's split (split.h): the most parts a job's column stage is
 * split into, the "split" row's maximum. */
#define LM_SPLIT_MAX 64

/* Who accepts it. */
#define LM_PARAM_CLI 1u  /* lumatrix render --NAME */
#define LM_PARAM_JOB 2u  /* a job field of lumatrixd */

struct lm_param {
	const char *name;          /* job field; the CLI's option is --name with '-' for '_' */
	enum lm_param_type type;
	double min, max;           /* inclusive */
	double def;                /* the default (0 with def_text: decided elsewhere) */
	const char *def_text;      /* the default in words, or NULL: def is the default */
	unsigned flags;            /* LM_PARAM_CLI | LM_PARAM_JOB */
	enum lm_param_store store;
	size_t offset;             /* in struct lm_render_params */
	const char *help;          /* one line for --help and forms */
};

/* The table: *n receives its length.  Never NULL. */
const struct lm_param *lm_params(size_t *n);
/* The parameter named name (a job field, "cube_size"), or NULL. */
const struct lm_param *lm_param_find(const char *name);
/* The parameter of a CLI option ("--cube-size"), or NULL. */
const struct lm_param *lm_param_find_option(const char *opt);

/* The table's default of the parameter named name (a module's 0 means
 * it: lm_vpl_trace's count, lm_oracle_create's cube_size), so no module
 * writes the number again.  name must be a row of the table. */
double lm_param_default(const char *name);

/* The automatic budget's constants (budget.c, budget.h), a row of the
 * table's own that the budget reads and GET /v1/params ("no_method"
 * "budget") and `lumatrix render --help` show, so none of them writes a
 * number again.  An MRCS job with a target error and no columns gets a
 * first guess
 *   columns = columns_ref (ref_error / target)^(2/3), in columns_min .. columns_max,
 *   rows (when not given) = columns / columns_per_row, in rows_min .. rows_max;
 * then the pilot (lm_budget_pilot) measures one pass on the scene and
 * may move the columns within pilot_min .. columns_max. */
struct lm_param_budget {
	double ref_error;       /* the target at which the guess is columns_ref */
	double columns_ref;
	double columns_min, columns_max;
	double columns_per_row;
	double rows_min, rows_max;
	double pilot_min;       /* the pilot's fewest columns */
};
const struct lm_param_budget *lm_param_budget(void);
/* The rule in words, with the numbers, into buf (for --help and
 * /v1/params: "columns 900 (0.01 / target)^(2/3) in 150..4000, ..."). */
void lm_param_budget_describe(char *buf, size_t len);

/* The range as text, "1..2000000" or "-64..64", into buf. */
void lm_param_range(const struct lm_param *q, char *buf, size_t len);
/* The CLI option, "--cube-size", into buf. */
void lm_param_option(const struct lm_param *q, char *buf, size_t len);

/* Checks v against q's type and range.  Returns 0, or -EINVAL with err
 * "LABEL: V out of range (MIN..MAX)" (or "LABEL: V is not an integer"),
 * where LABEL is label, or q->name when label is NULL. */
int lm_param_check(const struct lm_param *q, double v, const char *label, char *err,
		   size_t errlen);
/* Parses a CLI argument and checks it.  Returns 0 with *v set, or -EINVAL
 * with err as lm_param_check's, or "LABEL: expected an integer in
 * MIN..MAX, got 'TEXT'" when text is not a number of q's type. */
int lm_param_parse(const struct lm_param *q, const char *text, const char *label, double *v,
		   char *err, size_t errlen);

/* The value of q in p (0 for LM_STORE_NONE). */
double lm_param_get(const struct lm_render_params *p, const struct lm_param *q);
/* Stores v (already checked) into p; nothing for LM_STORE_NONE.  For a
 * parameter whose 0 is a value but not its default (cut_error: 0 is
 * "every leaf", the default 0.02) it also marks the value stored
 * (lm_render_params.cut_error_set). */
void lm_param_set(struct lm_render_params *p, const struct lm_param *q, double v);
/* Whether q's value in p is an unset 0 that stands for the default: a 0
 * in the range and not marked stored by lm_param_set (for the others,
 * lm_render_params_resolve's rule applies: 0 is the default where the
 * range excludes it). */
int lm_param_unset_zero(const struct lm_render_params *p, const struct lm_param *q);

#endif
