/* test_params.c -- the one parameter table (renderer/params.h): for every
 * parameter, the library (lm_render_params_resolve), the daemon's job
 * parser (server/job_parse.c) and the CLI (`lumatrix render --NAME`) all
 * accept its maximum and refuse maximum + 1 with the same range text, and
 * limits print as integers ("1..2000000", not "1..2e+06"). */
#include "test.h"

#include "params.h"
#include "render.h"
#include "../server/job_parse.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>

static void fmt(double v, char *buf, size_t len)
{
	snprintf(buf, len, "%.0f", v); /* every limit of the table is whole */
}

LM_TEST(params_limits_agree)
{
	size_t n;
	const struct lm_param *q = lm_params(&n);
	char err[512], range[80], want[128], body[256], field[64], val[40], args[512], out[4096];
	LM_CHECK(n >= 15, "only %zu parameters in the table", n);
	for (size_t i = 0; i < n; i++) {
		lm_param_range(&q[i], range, sizeof(range));
		LM_CHECK(!strchr(range, 'e'), "%s: range '%s' not printed as integers", q[i].name,
			 range);
		snprintf(want, sizeof(want), "(%s)", range);
		int passes_only = !strcmp(q[i].name, "target_error") || !strcmp(q[i].name, "alternate");
		for (int over = 0; over < 2; over++) {
			double v = q[i].max + over;
			fmt(v, val, sizeof(val));
			/* the library */
			if (q[i].store != LM_STORE_NONE) {
				/* target_error and alternate are refused by name on a
				 * method without passes or rows (render_params.c): their
				 * ranges are checked on mrcs */
				struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .seed = 1,
							      .visibility = LM_VIS_RAYTRACE };
				if (!strcmp(q[i].name, "target_error") || !strcmp(q[i].name, "alternate"))
					p.method = LM_METHOD_MRCS;
				lm_param_set(&p, &q[i], v);
				err[0] = 0;
				int rc = lm_render_params_resolve(&p, NULL, err, sizeof(err));
				LM_CHECK(over ? rc == -EINVAL : rc == 0,
					 "library, %s = %s: rc %d (%s)", q[i].name, val, rc, err);
				if (over)
					LM_CHECK(strstr(err, want) && !strncmp(err, q[i].name,
									       strlen(q[i].name)),
						 "library, %s = %s: '%s' lacks '%s'", q[i].name, val,
						 err, want);
			}
			/* the job parser */
			if (q[i].flags & LM_PARAM_JOB) {
				struct lmd_jobspec spec;
				/* a method named, as for the library: with none, the
				 * default (mrcs) refuses 2M VPLs by its reduced matrix */
				snprintf(body, sizeof(body),
					 "{\"scene\":\"cornell\",\"method\":\"%s\",\"%s\":%s}",
					 lm_method_name(passes_only ? LM_METHOD_MRCS
								    : LM_METHOD_REFERENCE),
					 q[i].name, val);
				err[0] = field[0] = 0;
				int rc = lmd_jobspec_parse(body, strlen(body), &spec, field,
							  sizeof(field), err, sizeof(err));
				LM_CHECK(over ? rc == -EINVAL : rc == 0, "job %s: rc %d (%s)", body,
					 rc, err);
				if (over) {
					LM_CHECK(!strcmp(field, q[i].name), "job %s: field '%s'", body,
						 field);
					LM_CHECK(strstr(err, want), "job %s: '%s' lacks '%s'", body, err,
						 want);
					/* the field's name once */
					LM_CHECK(!strstr(err + strlen(q[i].name), q[i].name),
						 "job %s: '%s' names the field twice", body, err);
				}
			}
			/* the CLI: a scene that does not exist, so that an accepted value
			 * ends in the scene's error and nothing renders */
			if (q[i].flags & LM_PARAM_CLI) {
				char opt[64];
				lm_param_option(&q[i], opt, sizeof(opt));
				snprintf(args, sizeof(args),
					 "render %s/no-such.glb --method %s %s %s --quiet -o %s/x.png",
					 lm_test_tmpdir(),
					 lm_method_name(passes_only ? LM_METHOD_MRCS
								    : LM_METHOD_REFERENCE),
					 opt, val, lm_test_tmpdir());
				int rc = lm_test_run_cli(args, out, sizeof(out));
				LM_CHECK(rc == 1 || rc == 2, "lumatrix %s: exit %d", args, rc);
				if (over) {
					snprintf(body, sizeof(body), "%s: %s out of range %s", opt, val,
						 want);
					LM_CHECK(strstr(out, body), "lumatrix %s printed '%s', not '%s'",
						 args, out, body);
				} else {
					LM_CHECK(strstr(out, "no-such.glb") && !strstr(out, opt),
						 "lumatrix %s refused the maximum: '%s'", args, out);
				}
			}
		}
	}
}

/* Integers in messages print as integers, the field's name once. */
LM_TEST(params_error_text)
{
	char err[256];
	const struct lm_param *v = lm_param_find("vpls");
	LM_CHECK(v, "no vpls parameter");
	LM_CHECK(lm_param_check(v, 3e6, NULL, err, sizeof(err)) == -EINVAL, "3e6 accepted");
	LM_CHECK(!strcmp(err, "vpls: 3000000 out of range (1..2000000)"), "'%s'", err);
	LM_CHECK(lm_param_check(v, 2.5, NULL, err, sizeof(err)) == -EINVAL, "2.5 accepted");
	LM_CHECK(strstr(err, "integer"), "'%s'", err);
	double d;
	LM_CHECK(lm_param_parse(v, "12abc", "--vpls", &d, err, sizeof(err)) == -EINVAL &&
			 !strcmp(err, "--vpls: expected an integer in 1..2000000, got '12abc'"),
		 "'%s'", err);
	struct lmd_jobspec spec;
	char field[64];
	const char *body = "{\"scene\":\"cornell\",\"vpls\":3000000}";
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
				  sizeof(err)) == -EINVAL, "accepted");
	LM_CHECK(!strcmp(err, "vpls: 3000000 out of range (1..2000000)"), "job: '%s'", err);
	body = "{\"scene\":\"cornell\",\"vpls\":2.5}";
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
				  sizeof(err)) == -EINVAL, "accepted");
	LM_CHECK(!strcmp(err, "vpls: expected an integer in 1..2000000"), "job: '%s'", err);
	body = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"rows\":20000,\"vpls\":1000000}";
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
				  sizeof(err)) == -EINVAL, "accepted");
	LM_CHECK(!strcmp(field, "rows") && !strncmp(err, "rows: ", 6) && !strstr(err + 6, "rows:"),
		 "job: field '%s', '%s'", field, err);
}

/* "split" (the farm's column parts): an integer 1..64, refused otherwise
 * with the field named; kept in the spec. */
LM_TEST(params_split_field)
{
	struct lmd_jobspec spec;
	char field[64], err[256];
	const char *bad[] = { "0", "65", "2.5", "\"4\"" };
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		char body[128];
		snprintf(body, sizeof(body), "{\"scene\":\"cornell\",\"split\":%s}", bad[i]);
		LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
					  sizeof(err)) == -EINVAL,
			 "split %s accepted", bad[i]);
		LM_CHECK(!strcmp(field, "split") && strstr(err, "split: ") && strstr(err, "1..64"),
			 "split %s: field '%s', '%s'", bad[i], field, err);
	}
	const char *ok = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"split\":4}";
	LM_CHECK(lmd_jobspec_parse(ok, strlen(ok), &spec, field, sizeof(field), err, sizeof(err)) == 0 &&
			 spec.split == 4,
		 "split 4: %s (%d)", err, spec.split);
}

/* The visibility rule (lm_render_visibility) that lm_render,
 * lm_render_frames, the daemon's job start and the CLI all call: each
 * case is one caller's situation. */
LM_TEST(params_visibility_rule)
{
	static const struct {
		enum lm_visibility asked;
		enum lm_method method;
		int frames;
		struct lm_visibility_host host;
		int rc;
		enum lm_visibility got;
		const char *why, *err; /* substrings; "" for an empty why */
	} cases[] = {
		/* lm_render, auto on a software GL renderer */
		{ LM_VIS_AUTO, LM_METHOD_MRCS, 0, { "llvmpipe (LLVM 15.0.6, 256 bits)", 1, 0, 0 }, 0,
		  LM_VIS_RAYTRACE, "software", NULL },
		/* lm_render, auto on a hardware renderer */
		{ LM_VIS_AUTO, LM_METHOD_MRCS, 0, { "NVIDIA GeForce RTX 4090/PCIe/SSE2", 1, 0, 0 }, 0,
		  LM_VIS_SHADOWMAP, NULL, NULL },
		/* lightcuts asked for shadow maps: rays */
		{ LM_VIS_SHADOWMAP, LM_METHOD_LIGHTCUTS, 0, { "NVIDIA", 1, 0, 0 }, 0, LM_VIS_RAYTRACE,
		  "lightcuts traces", NULL },
		/* the CLI's first call: lightcuts decided before any GL, auto left */
		{ LM_VIS_AUTO, LM_METHOD_LIGHTCUTS, 0, { NULL, 0, 0, 1 }, 0, LM_VIS_RAYTRACE,
		  "lightcuts traces", NULL },
		{ LM_VIS_AUTO, LM_METHOD_MRCS, 0, { NULL, 0, 0, 1 }, 0, LM_VIS_AUTO, "", NULL },
		{ LM_VIS_SHADOWMAP, LM_METHOD_MRCS, 0, { NULL, 0, 0, 1 }, 0, LM_VIS_SHADOWMAP, "", NULL },
		/* the daemon: a frames job on rays */
		{ LM_VIS_SHADOWMAP, LM_METHOD_MRCS, 1, { "NVIDIA", 1, 1, 0 }, -EINVAL, LM_VIS_SHADOWMAP,
		  "", "not available for a frames job" },
		{ LM_VIS_AUTO, LM_METHOD_TENSOR, 1, { "NVIDIA", 1, 1, 0 }, 0, LM_VIS_RAYTRACE,
		  "posed frame", NULL },
		/* the daemon, one image: its contexts' auto */
		{ LM_VIS_AUTO, LM_METHOD_REFERENCE, 0, { NULL, 1, 1, 0 }, 0, LM_VIS_RAYTRACE,
		  "no GL context", NULL },
		/* lm_render_frames (the CLI's frames): shadow maps allowed */
		{ LM_VIS_AUTO, LM_METHOD_TENSOR, 1, { "NVIDIA", 1, 0, 0 }, 0, LM_VIS_SHADOWMAP, NULL,
		  NULL },
		/* shadow maps with nothing to hold them */
		{ LM_VIS_SHADOWMAP, LM_METHOD_MRCS, 0, { NULL, 0, 0, 0 }, -EINVAL, LM_VIS_SHADOWMAP, "",
		  "needs a GL context" },
		/* decided parameters: nothing decided again */
		{ LM_VIS_RAYTRACE, LM_METHOD_LIGHTCUTS, 1, { "NVIDIA", 1, 1, 0 }, 0, LM_VIS_RAYTRACE, "",
		  NULL },
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		struct lm_render_params p = { .method = cases[i].method,
					      .visibility = cases[i].asked };
		char why[160] = "stale", err[512] = "";
		int rc = lm_render_visibility(&p, cases[i].frames, &cases[i].host, why, sizeof(why),
					      err, sizeof(err));
		LM_CHECK(rc == cases[i].rc, "case %zu: rc %d (%s)", i, rc, err);
		LM_CHECK(rc || p.visibility == cases[i].got, "case %zu: %s, not %s", i,
			 lm_visibility_name(p.visibility), lm_visibility_name(cases[i].got));
		if (cases[i].why)
			LM_CHECK(*cases[i].why ? strstr(why, cases[i].why) != NULL : !why[0],
				 "case %zu: why '%s', expected '%s'", i, why, cases[i].why);
		if (cases[i].err)
			LM_CHECK(strstr(err, cases[i].err), "case %zu: err '%s'", i, err);
	}
}

/* One resolve: the parser resolves a job at admission and marks it; a
 * resolved request is not defaulted again by lm_render (a 0 put into it
 * afterwards is refused, where an unresolved 0 is the default), and a
 * second resolve changes nothing. */
LM_TEST(params_resolved_once)
{
	struct lmd_jobspec spec;
	char field[64], err[512] = "";
	const char *body = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"target_error\":0.05}";
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
				  sizeof(err)) == 0, "%s", err);
	LM_CHECK(spec.params.resolved && spec.params.width == 512 && spec.params.passes == 100000 &&
			 spec.params.columns > 0 && spec.params.budget_auto,
		 "parsed job not resolved: resolved %d width %d passes %d columns %d",
		 spec.params.resolved, spec.params.width, spec.params.passes, spec.params.columns);
	struct lm_render_params again = spec.params;
	LM_CHECK(lm_render_params_resolve(&again, NULL, err, sizeof(err)) == 0 &&
			 !memcmp(&again, &spec.params, sizeof(again)),
		 "a second resolve changed the parameters (%s)", err);

	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_image *img = NULL;
	struct lm_render_params p = spec.params;
	p.visibility = LM_VIS_RAYTRACE;
	p.width = 0; /* after the resolve: a value, not "the default" */
	int rc = lm_render(s, NULL, &p, &img, NULL, NULL, NULL, err, sizeof(err));
	LM_CHECK(rc == -EINVAL && strstr(err, "width: 0 out of range (1..8192)") && !img,
		 "lm_render defaulted a resolved request: rc %d '%s'", rc, err);
	/* a library caller's unresolved 0 is still the default */
	struct lm_render_params u = { .method = LM_METHOD_MRCS, .seed = 1 };
	LM_CHECK(lm_render_params_resolve(&u, s, err, sizeof(err)) == 0 && u.width == 512 &&
			 u.resolved && u.dmin > 0,
		 "unresolved: width %d resolved %d dmin %g (%s)", u.width, u.resolved, u.dmin, err);
	lm_scene_free(s);
}

/* A target error alone gets a time limit (LM_TARGET_ERROR_TIME_LIMIT, the
 * time_limit row's default text says so): target_error 1e-9 without
 * passes meant up to 100000 passes.  Given passes or a time limit, it
 * gets none and keeps its own. */
LM_TEST(params_target_error_gets_a_time_limit)
{
	char err[256];
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .target_error = 1e-9 };
	LM_CHECK(lm_render_params_resolve(&p, NULL, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(p.time_limit == LM_TARGET_ERROR_TIME_LIMIT && LM_TARGET_ERROR_TIME_LIMIT == 600,
		 "target_error alone: time_limit %g", p.time_limit);
	struct lm_render_params q = { .method = LM_METHOD_MRCS, .target_error = 0.02, .passes = 50 };
	LM_CHECK(lm_render_params_resolve(&q, NULL, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(q.time_limit == 0 && q.passes == 50, "with passes: time_limit %g, passes %d",
		 q.time_limit, q.passes);
	struct lm_render_params t = { .method = LM_METHOD_MRCS, .target_error = 0.02,
				      .time_limit = 5 };
	LM_CHECK(lm_render_params_resolve(&t, NULL, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(t.time_limit == 5, "with a time limit: %g", t.time_limit);
	struct lm_render_params n = { .method = LM_METHOD_MRCS };
	LM_CHECK(lm_render_params_resolve(&n, NULL, err, sizeof(err)) == 0, "%s", err);
	LM_CHECK(n.time_limit == 0, "no target error: time_limit %g", n.time_limit);
	size_t nq;
	const struct lm_param *tab = lm_params(&nq);
	const char *def = NULL;
	for (size_t i = 0; i < nq; i++)
		if (!strcmp(tab[i].name, "time_limit"))
			def = tab[i].def_text;
	LM_CHECK(def && strstr(def, "600") && strstr(def, "target_error"),
		 "the table's time_limit default does not say it: %s", def ? def : "(none)");
}

/* One start for a request: lm_render_params_init gives the defaults whose
 * 0 is a value (the seed from the table, visibility auto), and the job
 * parser starts from it. */
LM_TEST(params_init_is_the_table)
{
	struct lm_render_params p;
	struct lmd_jobspec spec;
	char field[64], err[256] = "";
	lm_render_params_init(&p);
	LM_CHECK(p.seed == (uint64_t)lm_param_find("seed")->def && p.visibility == LM_VIS_AUTO &&
			 !p.resolved && p.width == 0,
		 "init: seed %llu visibility %d", (unsigned long long)p.seed, (int)p.visibility);
	const char *body = "{\"scene\":\"cornell\",\"method\":\"reference\"}";
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &spec, field, sizeof(field), err,
				  sizeof(err)) == 0, "%s", err);
	LM_CHECK(spec.params.seed == p.seed && spec.params.visibility == p.visibility,
		 "the parser's seed %llu / visibility %d differ from lm_render_params_init's",
		 (unsigned long long)spec.params.seed, (int)spec.params.visibility);
}
