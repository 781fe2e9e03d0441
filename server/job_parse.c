/* job_parse.c -- JSON job requests through jansson; see job_parse.h.
 * One table lists every accepted field with its type and range, so the
 * unknown-field check and the range checks cannot drift apart. */
#include "job_parse.h"
#include "oracle.h"
#include "render_json.h"
#include "util.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

enum ftype { F_INT, F_NUM, F_STR };

struct field {
	const char *name;
	enum ftype type;
	double lo, hi;
};

static const struct field fields[] = {
	{ "scene", F_STR, 0, 0 },
	{ "method", F_STR, 0, 0 },
	{ "visibility", F_STR, 0, 0 },
	{ "rows", F_INT, 1, 100000 },
	{ "columns", F_INT, 1, 10000000 },
	{ "vpls", F_INT, 1, LM_JOB_MAX_VPLS },
	{ "width", F_INT, 1, LM_JOB_MAX_SIDE },
	{ "height", F_INT, 1, LM_JOB_MAX_SIDE },
	{ "seed", F_INT, 0, 0x7fffffff },
	{ "passes", F_INT, 1, 100000 },
	{ "cube_size", F_INT, 16, 8192 },
	{ "slices", F_INT, 1, 100000 },
	{ "neighbours", F_INT, 0, 1000 },
	{ "shadowmaps", F_INT, 1, 1000000 },
	{ "clusters", F_INT, 1, 1000000 },
	{ "dmin", F_NUM, 0, 1e9 },
	{ "time_limit", F_NUM, 0, 1e7 },
	{ "exposure", F_NUM, -64, 64 },
};

static int fail(char *field, size_t fieldlen, const char *name, char *err, size_t errlen,
		const char *msg)
{
	if (field && fieldlen)
		snprintf(field, fieldlen, "%s", name);
	lm_seterr(err, errlen, "%s%s%s", name, *name ? ": " : "", msg);
	return -EINVAL;
}

/* Checks one value against its table entry; *num receives it. */
static int check(const struct field *f, json_t *v, double *num, char *msg, size_t msglen)
{
	if (f->type == F_STR) {
		if (!json_is_string(v)) {
			snprintf(msg, msglen, "expected a string");
			return -1;
		}
		return 0;
	}
	if (f->type == F_INT && !json_is_integer(v)) {
		snprintf(msg, msglen, "expected an integer in %.0f..%.0f", f->lo, f->hi);
		return -1;
	}
	if (f->type == F_NUM && !json_is_number(v)) {
		snprintf(msg, msglen, "expected a number in %g..%g", f->lo, f->hi);
		return -1;
	}
	*num = json_number_value(v);
	if (!isfinite(*num) || *num < f->lo || *num > f->hi) {
		snprintf(msg, msglen, "%g out of range (%g..%g)", *num, f->lo, f->hi);
		return -1;
	}
	return 0;
}

int lm_jobspec_parse(const char *body, size_t len, struct lm_jobspec *out, char *field,
		     size_t fieldlen, char *err, size_t errlen)
{
	json_error_t je;
	json_t *root = NULL, *v;
	const char *key;
	char msg[320];
	int rc = -EINVAL;

	memset(out, 0, sizeof(*out));
	out->params.method = LM_METHOD_REFERENCE;
	out->params.seed = 1;
	out->params.visibility = LM_VIS_SHADOWMAP;
	out->exposure = NAN;
	if (field && fieldlen)
		field[0] = 0;

	root = json_loadb(body, len, JSON_REJECT_DUPLICATES, &je);
	if (!root) {
		snprintf(msg, sizeof(msg), "malformed JSON at line %d column %d: %s", je.line,
			 je.column, je.text);
		return fail(field, fieldlen, "", err, errlen, msg);
	}
	if (!json_is_object(root)) {
		rc = fail(field, fieldlen, "", err, errlen, "expected a JSON object");
		goto out;
	}
	json_object_foreach(root, key, v) {
		const struct field *f = NULL;
		double num = 0;
		for (size_t i = 0; i < sizeof(fields) / sizeof(fields[0]); i++)
			if (!strcmp(key, fields[i].name))
				f = &fields[i];
		if (!f) {
			rc = fail(field, fieldlen, key, err, errlen, "unknown field");
			goto out;
		}
		if (check(f, v, &num, msg, sizeof(msg))) {
			rc = fail(field, fieldlen, key, err, errlen, msg);
			goto out;
		}
		struct lm_render_params *p = &out->params;
		if (!strcmp(key, "scene")) {
			const char *s = json_string_value(v);
			if (!*s || strlen(s) >= sizeof(out->scene)) {
				rc = fail(field, fieldlen, key, err, errlen,
					  "expected a scene name of 1..127 characters");
				goto out;
			}
			memcpy(out->scene, s, strlen(s) + 1);
		} else if (!strcmp(key, "method")) {
			int m = lm_method_parse(json_string_value(v));
			if (m < 0) {
				snprintf(msg, sizeof(msg), "unknown method '%.60s'",
					 json_string_value(v));
				rc = fail(field, fieldlen, key, err, errlen, msg);
				goto out;
			}
			p->method = m;
		} else if (!strcmp(key, "visibility")) {
			int vis = lm_visibility_parse(json_string_value(v));
			if (vis < 0) {
				rc = fail(field, fieldlen, key, err, errlen,
					  "expected shadowmap or raytrace");
				goto out;
			}
			p->visibility = vis;
		} else if (!strcmp(key, "rows")) {
			p->rows = (int)num;
		} else if (!strcmp(key, "columns")) {
			p->columns = (int)num;
		} else if (!strcmp(key, "vpls")) {
			p->vpls = (size_t)num;
		} else if (!strcmp(key, "width")) {
			p->width = (int)num;
		} else if (!strcmp(key, "height")) {
			p->height = (int)num;
		} else if (!strcmp(key, "seed")) {
			p->seed = (uint64_t)num;
		} else if (!strcmp(key, "passes")) {
			p->passes = (int)num;
		} else if (!strcmp(key, "cube_size")) {
			p->cube_size = (int)num;
		} else if (!strcmp(key, "slices")) {
			p->slices = (int)num;
		} else if (!strcmp(key, "neighbours")) {
			p->neighbours = (int)num;
		} else if (!strcmp(key, "shadowmaps")) {
			p->shadowmaps = (int)num;
		} else if (!strcmp(key, "clusters")) {
			p->clusters = (int)num;
		} else if (!strcmp(key, "dmin")) {
			p->dmin = (float)num;
		} else if (!strcmp(key, "time_limit")) {
			p->time_limit = num;
		} else if (!strcmp(key, "exposure")) {
			out->exposure = (float)num;
		}
	}
	if (!out->scene[0]) {
		rc = fail(field, fieldlen, "scene", err, errlen, "required");
		goto out;
	}
	/* The renderer's own checks (pixel count, ...) on a copy: it fills
	 * defaults, which the job keeps unresolved until the scene is known. */
	struct lm_render_params r = out->params;
	char rerr[256];
	if (lm_render_params_resolve(&r, NULL, rerr, sizeof(rerr))) {
		const char *colon = strchr(rerr, ':');
		char name[32] = "";
		if (colon && colon - rerr < (int)sizeof(name))
			memcpy(name, rerr, (size_t)(colon - rerr)), name[colon - rerr] = 0;
		if (!strcmp(name, "width/height"))
			strcpy(name, "width");
		rc = fail(field, fieldlen, name, err, errlen,
			  colon ? colon + 2 : rerr);
		goto out;
	}
	rc = 0;
out:
	json_decref(root);
	return rc;
}

static const struct field *field_named(const char *name)
{
	for (size_t i = 0; i < sizeof(fields) / sizeof(fields[0]); i++)
		if (!strcmp(name, fields[i].name))
			return &fields[i];
	return NULL;
}

/* {"type", "default", "min", "max"} for a numeric field of the table. */
static json_t *describe_field(const char *name, json_t *def)
{
	const struct field *f = field_named(name);
	json_t *o = json_pack("{s:s, s:o}", "type", f && f->type == F_INT ? "int" : "number",
			      "default", def ? def : json_null());
	if (f && o) {
		json_object_set_new(o, "min", f->type == F_INT ? json_integer((json_int_t)f->lo)
							       : json_real(f->lo));
		json_object_set_new(o, "max", f->type == F_INT ? json_integer((json_int_t)f->hi)
							       : json_real(f->hi));
	}
	return o;
}

json_t *lm_jobspec_describe(void)
{
	static const char *const common[] = { "width", "height", "vpls", "seed", "cube_size" };
	struct lm_render_params p = { .method = LM_METHOD_REFERENCE, .seed = 1,
				      .visibility = LM_VIS_SHADOWMAP };
	json_t *out = json_object(), *c = json_object(), *methods = json_array(), *d = NULL;
	if (!out || !c || !methods || lm_render_params_resolve(&p, NULL, NULL, 0))
		goto fail;
	/* What lm_render_params_json reports for a method is its own budget:
	 * the same function decides the fields of stats files and job
	 * documents, so the form shows exactly those. */
	d = lm_render_params_json(&p);
	if (!d)
		goto fail;
	json_object_set_new(out, "default_method", json_string(lm_method_name(p.method)));
	json_object_set_new(c, "visibility",
			    json_pack("{s:s, s:[s, s], s:s}", "type", "enum", "values",
				      lm_visibility_name(LM_VIS_SHADOWMAP),
				      lm_visibility_name(LM_VIS_RAYTRACE), "default",
				      lm_visibility_name(p.visibility)));
	for (size_t i = 0; i < sizeof(common) / sizeof(common[0]); i++)
		json_object_set_new(c, common[i],
				    describe_field(common[i], json_incref(json_object_get(d, common[i]))));
	json_object_set_new(json_object_get(c, "cube_size"), "visibility",
			    json_string(lm_visibility_name(LM_VIS_SHADOWMAP)));
	json_object_set_new(c, "dmin", describe_field("dmin", NULL));
	json_object_set_new(c, "exposure", describe_field("exposure", NULL));
	json_decref(d);
	d = NULL;
	for (int m = 0; m < LM_METHOD_COUNT; m++) {
		struct lm_render_params q = { .method = m, .seed = 1,
					      .visibility = LM_VIS_RAYTRACE };
		const char *key;
		json_t *v, *mp = json_object();
		if (!mp || lm_render_params_resolve(&q, NULL, NULL, 0) ||
		    !(d = lm_render_params_json(&q))) {
			json_decref(mp);
			goto fail;
		}
		json_object_foreach(d, key, v) {
			const struct field *f = field_named(key);
			if (!f || f->type == F_STR || json_object_get(c, key))
				continue; /* method, visibility, the common fields */
			json_object_set_new(mp, key, describe_field(key, json_incref(v)));
		}
		json_decref(d);
		d = NULL;
		json_array_append_new(methods, json_pack("{s:s, s:o}", "name", lm_method_name(m),
							 "params", mp));
	}
	json_object_set_new(out, "common", c);
	json_object_set_new(out, "methods", methods);
	return out;
fail:
	json_decref(d);
	json_decref(c);
	json_decref(methods);
	json_decref(out);
	return NULL;
}
