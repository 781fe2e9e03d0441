/* job_parse.c -- JSON job requests through jansson; see job_parse.h.
 * The numeric fields, their types and ranges are params.h's table (the
 * CLI's and the renderer's too); the word-valued fields are listed here. */
#include "job_parse.h"
#include "budget.h"
#include "oracle.h"
#include "params.h"
#include "render_json.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const word_fields[] = { "scene", "method", "visibility" };

static int is_word_field(const char *name)
{
	for (size_t i = 0; i < sizeof(word_fields) / sizeof(word_fields[0]); i++)
		if (!strcmp(name, word_fields[i]))
			return 1;
	return 0;
}

/* A job field of the table, or NULL. */
static const struct lm_param *job_param(const char *name)
{
	const struct lm_param *q = lm_param_find(name);
	return q && (q->flags & LM_PARAM_JOB) ? q : NULL;
}

/* Sets field to name and err to msg (which names the field itself when
 * it should: messages from params.h do). */
static int fail(char *field, size_t fieldlen, const char *name, char *err, size_t errlen,
		const char *msg)
{
	if (field && fieldlen)
		snprintf(field, fieldlen, "%s", name);
	lm_seterr(err, errlen, "%s", msg);
	return -EINVAL;
}

/* Checks a numeric value against its table entry; *num receives it. */
static int check(const struct lm_param *q, json_t *v, double *num, char *msg, size_t msglen)
{
	char range[72];
	lm_param_range(q, range, sizeof(range));
	if (q->type == LM_PARAM_INT && !json_is_integer(v)) {
		snprintf(msg, msglen, "%s: expected an integer in %s", q->name, range);
		return -1;
	}
	if (!json_is_number(v)) {
		snprintf(msg, msglen, "%s: expected a number in %s", q->name, range);
		return -1;
	}
	*num = json_number_value(v);
	return lm_param_check(q, *num, NULL, msg, msglen) ? -1 : 0;
}

/* The body as a JSON object (a new reference), or NULL with field and err
 * set: malformed JSON, a duplicate key (named), or not an object. */
static json_t *load_object(const char *body, size_t len, char *field, size_t fieldlen,
			   char *err, size_t errlen)
{
	static const char *const types[] = { "an object", "an array", "a string", "an integer",
					     "a number", "true", "false", "null" };
	json_error_t je;
	char msg[320];
	json_t *root = json_loadb(body, len, JSON_REJECT_DUPLICATES, &je);
	if (!root && json_error_code(&je) == json_error_duplicate_key) {
		/* jansson names the key only in its "near" text: the key's
		 * JSON token, decoded here */
		const char *t = strstr(je.text, "near '");
		size_t n = t ? strlen(t + 6) : 0;
		json_t *k = n > 1 ? json_loadb(t + 6, n - 1, JSON_DECODE_ANY, NULL) : NULL;
		if (json_is_string(k)) {
			snprintf(msg, sizeof(msg), "duplicate field %s", json_string_value(k));
			fail(field, fieldlen, json_string_value(k), err, errlen, msg);
			json_decref(k);
			return NULL;
		}
		json_decref(k);
	}
	if (!root) {
		snprintf(msg, sizeof(msg), "malformed JSON at line %d column %d: %s", je.line,
			 je.column, je.text);
		fail(field, fieldlen, "body", err, errlen, msg);
		return NULL;
	}
	if (!json_is_object(root)) {
		snprintf(msg, sizeof(msg), "expected a JSON object, got %s",
			 types[json_typeof(root)]);
		fail(field, fieldlen, "body", err, errlen, msg);
		json_decref(root);
		return NULL;
	}
	return root;
}

/* A word-valued field (scene, method, visibility) into out; 0, or -1
 * with the message in msg. */
static int set_word(struct lmd_jobspec *out, const char *key, json_t *v, char *msg,
		    size_t msglen)
{
	const char *s = json_string_value(v);
	if (!s) {
		snprintf(msg, msglen, "%s: expected a string", key);
		return -1;
	}
	if (!strcmp(key, "scene")) {
		if (!*s || strlen(s) >= sizeof(out->scene)) {
			snprintf(msg, msglen, "scene: expected a scene name of 1..127 characters");
			return -1;
		}
		memcpy(out->scene, s, strlen(s) + 1);
	} else if (!strcmp(key, "method")) {
		int m = lm_method_parse(s);
		if (m < 0) {
			snprintf(msg, msglen, "method: unknown method '%.60s'", s);
			return -1;
		}
		out->params.method = m;
	} else if (!strcmp(key, "visibility")) {
		int vis = lm_visibility_parse(s);
		if (vis < 0) {
			snprintf(msg, msglen, "visibility: expected auto, shadowmap or raytrace");
			return -1;
		}
		out->params.visibility = vis;
	}
	return 0;
}

/* One member of the body into out: a numeric field of the table (split
 * and frames_per_task among them), default_light, or a word field.  0, or
 * -1 with the message in msg. */
static int set_field(struct lmd_jobspec *out, const char *key, json_t *v, char *msg,
		     size_t msglen)
{
	const struct lm_param *q = job_param(key);
	double num = 0;
	if (q) {
		if (check(q, v, &num, msg, msglen))
			return -1;
		if (!strcmp(key, "exposure"))
			out->exposure = (float)num;
		else if (!strcmp(key, "split"))
			out->split = (int)num;
		else if (!strcmp(key, "frames_per_task"))
			out->frames_per_task = (int)num;
		else
			lm_param_set(&out->params, q, num);
		return 0;
	}
	if (!strcmp(key, "camera")) { /* NAME, INDEX or "auto": checked against the scene */
		if (json_is_integer(v) && json_integer_value(v) >= 0 &&
		    json_integer_value(v) < 1000000) {
			snprintf(out->camera, sizeof(out->camera), "%lld",
				 (long long)json_integer_value(v));
			return 0;
		}
		if (!json_is_string(v) || !json_string_length(v) ||
		    json_string_length(v) >= sizeof(out->camera)) {
			snprintf(msg, msglen, "camera: expected a camera's name (1..%zu bytes), its "
				 "index or \"auto\"", sizeof(out->camera) - 1);
			return -1;
		}
		snprintf(out->camera, sizeof(out->camera), "%s", json_string_value(v));
		return 0;
	}
	if (!strcmp(key, "default_light")) {
		/* auto, on, off (scene.h); true is auto, false off */
		int mode = json_is_boolean(v) ? (json_is_true(v) ? LM_DEFAULT_LIGHT_AUTO
								 : LM_DEFAULT_LIGHT_OFF)
			   : json_is_string(v) ? lm_default_light_parse(json_string_value(v))
					       : -1;
		if (mode < 0) {
			snprintf(msg, msglen, "default_light: expected \"auto\", \"on\" or \"off\" "
				 "(true: auto, false: off)");
			return -1;
		}
		out->params.no_default_light = mode == LM_DEFAULT_LIGHT_OFF;
		out->params.default_light_on = mode == LM_DEFAULT_LIGHT_ON;
		return 0;
	}
	if (!is_word_field(key)) {
		if (*key)
			snprintf(msg, msglen, "%.60s: unknown field", key);
		else
			snprintf(msg, msglen, "unknown field \"\" (an empty name)");
		return -1;
	}
	return set_word(out, key, v, msg, msglen);
}

/* The one resolve of a daemon's job (render_params.h): the defaults
 * filled and the renderer's own checks (pixel count, ...) made here, at
 * admission; the job's start only binds the scene.  Its message names the
 * field first ("rows: ..."). */
static int resolve(struct lmd_jobspec *out, char *field, size_t fieldlen, char *err,
		   size_t errlen)
{
	char rerr[256];
	if (!lm_render_params_resolve(&out->params, NULL, rerr, sizeof(rerr)))
		return 0;
	const char *colon = strchr(rerr, ':');
	char name[32] = "";
	if (colon && colon - rerr < (int)sizeof(name))
		memcpy(name, rerr, (size_t)(colon - rerr)), name[colon - rerr] = 0;
	if (!strcmp(name, "width/height"))
		strcpy(name, "width");
	return fail(field, fieldlen, name, err, errlen, rerr);
}

int lmd_jobspec_parse(const char *body, size_t len, struct lmd_jobspec *out, char *field,
		     size_t fieldlen, char *err, size_t errlen)
{
	json_t *root, *v;
	const char *key;
	char msg[320];
	int rc = 0;

	memset(out, 0, sizeof(*out));
	lm_render_params_init(&out->params);
	out->exposure = NAN;
	if (field && fieldlen)
		field[0] = 0;
	if (!(root = load_object(body, len, field, fieldlen, err, errlen)))
		return -EINVAL;
	json_object_foreach(root, key, v) {
		if (set_field(out, key, v, msg, sizeof(msg))) {
			rc = fail(field, fieldlen, key, err, errlen, msg);
			break;
		}
	}
	if (!rc && !out->scene[0])
		rc = fail(field, fieldlen, "scene", err, errlen, "scene: required");
	out->frames = json_object_get(root, "frame_start") || json_object_get(root, "frame_end");
	if (!rc && out->params.frame_end >= 0 && out->params.frame_end_set &&
	    out->params.frame_end < out->params.frame_start) {
		snprintf(msg, sizeof(msg), "frame_end: %d is before frame_start %d (the range is "
			 "inclusive)", out->params.frame_end, out->params.frame_start);
		rc = fail(field, fieldlen, "frame_end", err, errlen, msg);
	}
	/* A scene is a whole job: no method is MRCS at the default target
	 * error (budget.h; alternation is MRCS's too). */
	if (!rc && !json_object_get(root, "method"))
		lm_budget_default_method(&out->params, json_object_get(root, "target_error") != NULL);
	if (!rc)
		rc = resolve(out, field, fieldlen, err, errlen);
	json_decref(root);
	return rc;
}

/* {"type", "default", "min", "max"} for a numeric field of the table. */
static json_t *describe_field(const char *name, json_t *def)
{
	const struct lm_param *f = job_param(name);
	json_t *o = json_pack("{s:s, s:o}", "type", f && f->type == LM_PARAM_INT ? "int" : "number",
			      "default", def ? def : json_null());
	if (f && o) {
		int i = f->type == LM_PARAM_INT;
		json_object_set_new(o, "min", i ? json_integer((json_int_t)f->min) : json_real(f->min));
		json_object_set_new(o, "max", i ? json_integer((json_int_t)f->max) : json_real(f->max));
		json_object_set_new(o, "help", json_string(f->help));
		if (f->def_text)
			json_object_set_new(o, "default_text", json_string(f->def_text));
	}
	return o;
}

void lmd_jobspec_unbind(struct lmd_jobspec *s)
{
	struct lm_render_params *p = &s->params;
	p->camera = NULL;
	p->sky = NULL;
	p->gl = NULL;
	p->shader_dir = NULL;
	p->vpl_set = NULL;
	p->oracle = NULL;
	p->lease = NULL;
	p->split = NULL;
}

/* Each method's own fields (what is not in c, the common ones) with
 * their defaults for that method, appended to methods: 0, or -1. */
static int describe_methods(json_t *c, json_t *methods)
{
	json_t *d = NULL;
	for (int m = 0; m < LM_METHOD_COUNT; m++) {
		struct lm_render_params q;
		lm_render_params_init(&q);
		q.method = m;
		q.visibility = LM_VIS_RAYTRACE;
		const char *key;
		json_t *v, *mp = json_object();
		if (!mp || lm_render_params_resolve(&q, NULL, NULL, 0) ||
		    !(d = lm_render_params_json(&q))) {
			json_decref(mp);
			return -1;
		}
		json_object_foreach(d, key, v) {
			if (!job_param(key) || json_object_get(c, key))
				continue; /* method, visibility, the common fields */
			json_object_set_new(mp, key, describe_field(key, json_incref(v)));
		}
		json_decref(d);
		d = NULL;
		json_array_append_new(methods, json_pack("{s:s, s:o}", "name", lm_method_name(m),
							 "params", mp));
	}
	return 0;
}

json_t *lmd_jobspec_describe(void)
{
	static const char *const common[] = { "width", "height", "spp", "vpls", "seed",
					      "cube_size" };
	struct lm_render_params p;
	lm_render_params_init(&p);
	json_t *out = json_object(), *c = json_object(), *methods = json_array(), *d = NULL;
	if (!out || !c || !methods || lm_render_params_resolve(&p, NULL, NULL, 0))
		goto fail;
	/* What lm_render_params_json reports for a method is its own budget:
	 * the same function decides the fields of stats files and job
	 * documents, so the form shows exactly those. */
	d = lm_render_params_json(&p);
	if (!d)
		goto fail;
	/* A job that names no method (lm_budget_default_method): the form
	 * opens on it and shows these fields' defaults for that method. */
	struct lm_render_params nm = p;
	lm_budget_default_method(&nm, 0);
	json_object_set_new(out, "default_method", json_string(lm_method_name(nm.method)));
	json_object_set_new(
		out, "no_method",
		json_pack("{s:s, s:f, s:n, s:n, s:n, s:s, s:o}", "method", lm_method_name(nm.method),
			  "target_error", nm.target_error, "rows", "columns", "passes", "help",
			  "a job that names no method: mrcs, passes until target_error, rows and "
			  "columns picked for it on the scene (the automatic budget) unless given",
			  "budget", lm_param_budget_json()));
	json_object_set_new(c, "visibility",
			    json_pack("{s:s, s:[s, s, s], s:s}", "type", "enum", "values",
				      lm_visibility_name(LM_VIS_AUTO),
				      lm_visibility_name(LM_VIS_SHADOWMAP),
				      lm_visibility_name(LM_VIS_RAYTRACE), "default",
				      lm_visibility_name(p.visibility)));
	json_object_set_new(c, "default_light",
			    json_pack("{s:s, s:[s, s, s], s:s, s:s}", "type", "enum", "values",
				      "auto", "on", "off", "default", "auto", "help",
				      "a sky and a sun over the camera's shoulder: auto: for a scene "
				      "with no light, or lit only by weak emissive surfaces (labels); "
				      "on: always, with the scene's lights; off: never (a scene with "
				      "no light fails); true is auto, false off"));
	for (size_t i = 0; i < sizeof(common) / sizeof(common[0]); i++)
		json_object_set_new(c, common[i],
				    describe_field(common[i], json_incref(json_object_get(d, common[i]))));
	json_object_set_new(json_object_get(c, "cube_size"), "visibility",
			    json_string(lm_visibility_name(LM_VIS_SHADOWMAP)));
	json_object_set_new(c, "dmin", describe_field("dmin", NULL));
	json_object_set_new(c, "split", describe_field("split", json_integer((json_int_t)job_param("split")->def)));
	json_object_set_new(c, "frames_per_task", describe_field("frames_per_task", NULL));
	json_object_set_new(c, "exposure", describe_field("exposure", NULL));
	json_decref(d);
	d = NULL;
	if (describe_methods(c, methods))
		goto fail;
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
