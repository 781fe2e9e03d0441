/* cli_render.c -- `lumatrix render SCENE [options] -o OUT [-o ...]`.
 *
 * DESIGN: one render on the calling thread, in four steps: parse the
 * options (params.h's table for the numeric ones), check everything that
 * can be checked before any work (the renderer's limits, the scene
 * argument, every output path) -- these two in cli_render_args.c -- load
 * the scene and pick the visibility,
 * then render and write the outputs and the --stats JSON.  A bad argument
 * exits 2 before loading anything; a failed render exits 1.  The outputs
 * are written again at every --progress-every'th progressive image, from
 * lm_render's progress callback.  Owns every object it creates and frees
 * them at the one out: label of lm_cli_render.
 */
#include "budget.h"
#include "bvh.h"
#include "cli_args.h"
#include "anim.h"
#include "cli_local.h"
#include "cli_render_local.h"
#include "frames.h"
#include "gl.h"
#include "image.h"
#include "oracle.h"
#include "params.h"
#include "render.h"
#include "render_json.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

/* Keeps a copy of the latest error image (the final one may come with
 * the last progressive image only).  Returns 0, or -1 out of memory. */
static int keep_error_image(struct cli *c, const struct lm_image *e)
{
	if (!c->error_image || c->error_image->width != e->width ||
	    c->error_image->height != e->height) {
		lm_image_free(c->error_image);
		if (!(c->error_image = lm_image_create(e->width, e->height)))
			return -1;
	}
	memcpy(c->error_image->rgb, e->rgb, (size_t)e->width * e->height * 3 * sizeof(float));
	return 0;
}

/* The image to the image outputs, the error image to the error outputs
 * (skipped while there is none: fewer than 2 passes); numbered outputs
 * (cli_frames.c) with frame. */
static int write_outputs(struct cli *c, const struct lm_image *img, int frame)
{
	char err[512], path[4096];
	for (int i = 0; i < c->noutputs; i++) {
		const struct lm_image *w = c->is_error[i] ? c->error_image : img;
		const char *o = c->outputs[i];
		if (lm_cli_frame_pattern(o, NULL, 0) == 1) {
			if (lm_cli_frame_path(o, frame, path, sizeof(path))) {
				fprintf(stderr, "lumatrix: -o %s: frame %d's name is too long\n", o, frame);
				return -1;
			}
			o = path;
		}
		if (w && lm_image_write(w, o, c->exposure, &c->exr, err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return -1;
		}
	}
	return 0;
}

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct cli *c = ud;
	double now = lm_now();
	if (p->error_image && keep_error_image(c, p->error_image) != 0)
		c->write_failed = 1;
	if (p->image) {
		c->updates++;
		if (c->progress_every > 0 && c->updates % c->progress_every == 0 &&
		    write_outputs(c, p->image, p->frame) != 0)
			c->write_failed = 1;
	}
	/* the whole render's fraction, clamped to 0..1 and never going back
	 * (a stage's own estimate can: the clustering's), so it also only
	 * grows within each stage */
	double f = p->fraction > 1 ? 1 : p->fraction;
	if (!(f >= c->shown))
		f = c->shown;
	c->shown = f;
	/* a terminal: the line rewritten every 0.2 s; a pipe: a line at each
	 * new stage or whole percent */
	char key[48];
	snprintf(key, sizeof(key), "%.15s %d", p->stage ? p->stage : "?", (int)(100 * f));
	int due = c->isatty ? now - c->last_print > 0.2 || f >= 1.0 : strcmp(key, c->last_key) != 0;
	if (!c->quiet && due) {
		c->last_print = now;
		memcpy(c->last_key, key, sizeof(key));
		char line[160];
		lm_cli_progress_line(p->stage, f, now - c->t0, p->estimated_error, line,
				     sizeof(line));
		fprintf(stderr, c->isatty ? "\r%s  " : "%s\n", line);
		fflush(stderr);
	}
	return c->write_failed;
}

static json_t *stats_json(const char *scene_name, const struct lm_scene *s,
			  const struct lm_render_params *p, const struct lm_render_stats *st,
			  const struct lm_gl *gl, double t_load, double t_bvh, double t_encode)
{
	json_t *params = lm_render_params_json(p);
	json_t *times = json_pack(
		"{s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f}", "load", t_load, "bvh", t_bvh,
		"vpls", st->t_vpls, "gbuffer", st->t_gbuffer, "oracle_setup", st->t_oracle, "rows",
		st->t_rows, "clustering", st->t_clustering, "columns", st->t_columns, "encode",
		t_encode);
	json_object_set_new(times, "render_total", json_real(st->t_total));
	if (p->time_limit > 0)
		json_object_set_new(times, "time_limit_overshoot", json_real(st->time_overshoot));
	if (p->compensate > 0)
		json_object_set_new(times, "compensate", json_real(st->t_compensate));
	json_t *glj = gl ? json_pack("{s:s, s:s, s:s}", "platform", lm_gl_platform(gl),
				     "renderer", lm_gl_renderer(gl), "version", lm_gl_version(gl))
			 : json_null();
	return json_pack("{s:s, s:I, s:I, s:s, s:o, s:s, s:f, s:o, s:o, s:{s:I, s:I, s:I, s:I, "
			 "s:I, s:f, s:I, s:I, s:I}}",
			 "scene", scene_name, "triangles", (json_int_t)s->ntris, "vpls",
			 (json_int_t)st->nvpls, "method", lm_method_name(p->method), "parameters",
			 params, "visibility", lm_visibility_name(p->visibility), "dmin",
			 (double)st->dmin, "gl", glj, "seconds", times, "counts", "rows",
			 (json_int_t)st->rows, "columns", (json_int_t)st->columns, "clusters",
			 (json_int_t)st->clusters, "passes", (json_int_t)st->passes,
			 "shadow_maps", (json_int_t)st->shadow_maps, "cluster_cost",
			 st->cluster_cost, "progress_updates", (json_int_t)st->progress_updates,
			 "gather_points", (json_int_t)st->gather_points, "edge_pixels",
			 (json_int_t)st->edge_pixels);
}

/* Frames mode: each finished frame to the outputs, numbered. */
static int on_frame(void *ud, const struct lm_frame_out *f)
{
	struct cli *c = ud;
	if (write_outputs(c, f->image, f->frame) != 0) {
		c->write_failed = 1;
		return 1;
	}
	if (c->frames)
		json_array_append_new(c->frames,
				      json_pack("{s:i, s:f, s:f, s:I, s:I}", "frame", f->frame, "time",
						(double)f->time, "seconds", f->stats->t_total,
						"columns", (json_int_t)f->stats->columns, "rows",
						(json_int_t)f->stats->rows));
	if (!c->quiet) {
		char est[64] = "";
		if (f->stats->passes >= 2 && f->stats->estimated_error >= 0)
			snprintf(est, sizeof(est), ", estimated error %.2f %%",
				 100.0 * f->stats->estimated_error);
		fprintf(stderr, "%slumatrix: frame %d (%d of %d) written%s\n", c->isatty ? "\r" : "",
			f->frame, f->index + 1, f->count, est);
	}
	return 0;
}

/* The frames the render covers, when it renders frames: an animated scene
 * with a numbered output or --frames, any scene with a numbered output or
 * method tensor.  Returns 1 (*first, *last set), 0 (one lm_render of the
 * scene as loaded), or -1 after printing why (exit 2). */
static int render_frames_range(const struct render_cmd *r, const struct lm_scene *s, int *first,
			       int *last)
{
	char err[512];
	if (!r->c.numbered && !r->c.frames_given && r->p.method != LM_METHOD_TENSOR) {
		if (s->anim && !r->c.quiet)
			fprintf(stderr, "lumatrix: %s has %d frames; this renders the scene as loaded "
					"(-o out_%%04d.png or --frames renders frames)\n",
				r->scene_name, s->anim->frames);
		return 0;
	}
	if (lm_frames_range(s, &r->p, first, last, err, sizeof(err))) {
		fprintf(stderr, "lumatrix: --frames: %s\n", err);
		return -1;
	}
	for (int i = 0; *last > *first && i < r->c.noutputs; i++)
		if (lm_cli_frame_pattern(r->c.outputs[i], NULL, 0) != 1) {
			fprintf(stderr, "lumatrix: -o %s: frames %d..%d need a numbered name, such as "
					"out_%%04d.png\n", r->c.outputs[i], *first, *last);
			return -1;
		}
	return 1;
}


/* The visibility the render uses, and the GL context for shadow maps, by
 * the renderer's rule (lm_render_visibility): first without GL, so that
 * a job the rule puts on rays (lightcuts) makes none; then with the GL
 * context's renderer for auto.  *gl is the caller's to destroy.  Returns
 * 0, or -1 after printing why. */
static int render_visibility(struct render_cmd *r, struct lm_gl **gl)
{
	char err[1024] = "";
	struct lm_visibility_host h = { .auto_later = 1 };
	lm_render_visibility(&r->p, 0, &h, r->vis_why, sizeof(r->vis_why), err, sizeof(err));
	if (r->vis_why[0] && !r->c.quiet)
		fprintf(stderr, "lumatrix: visibility: %s\n", r->vis_why);
	if (r->p.visibility == LM_VIS_RAYTRACE)
		return 0;
	int was_auto = r->p.visibility == LM_VIS_AUTO;
	*gl = lm_gl_create(r->gl_api, err, sizeof(err));
	if (!*gl && r->p.visibility == LM_VIS_SHADOWMAP) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return -1;
	}
	if (*gl && !r->c.quiet)
		fprintf(stderr, "lumatrix: GL %s: %s, %s\n", lm_gl_platform(*gl),
			lm_gl_renderer(*gl), lm_gl_version(*gl));
	h = (struct lm_visibility_host){ .gl_renderer = *gl ? lm_gl_renderer(*gl) : NULL,
					 .has_gl = *gl != NULL };
	if (lm_render_visibility(&r->p, 0, &h, r->vis_why, sizeof(r->vis_why), err, sizeof(err))) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return -1;
	}
	if (was_auto && !r->c.quiet)
		fprintf(stderr, "lumatrix: visibility auto: %s\n", r->vis_why);
	r->p.gl = r->p.visibility == LM_VIS_SHADOWMAP ? *gl : NULL;
	return 0;
}

/* The scene's summary line, and the default light (or the refusal of a
 * scene without one).  Returns 0, or -1 after printing why. */
static int render_scene_lights(const struct render_cmd *r, const struct lm_scene *s)
{
	if (!r->c.quiet)
		fprintf(stderr, "lumatrix: %s: %zu triangles, %zu lights%s%s, %zu emissive triangles\n",
			r->scene_name, s->ntris, s->nlights + !!s->sky.has_sun + !!s->sky.has_sky,
			s->sky.has_sun ? " (sun" : s->sky.has_sky ? " (sky" : "",
			s->sky.has_sun && s->sky.has_sky ? " and sky)" : s->sky.has_sun || s->sky.has_sky ? ")" : "",
			s->nemissive);
	if (!r->c.quiet && s->load_note[0])
		fprintf(stderr, "lumatrix: %s: %s\n", r->scene_name, s->load_note);
	if (!r->c.quiet && s->camera_default)
		fprintf(stderr, "lumatrix: the scene has no camera: a three-quarter view from above, "
				"fitted to its bounds\n");
	const char *why = NULL;
	if (!lm_scene_has_light(s, NULL) && r->p.no_default_light) {
		fprintf(stderr, "lumatrix: %s\n", LM_NO_LIGHT_MESSAGE);
		return -1;
	}
	if (lm_scene_default_light(s, NULL, lm_render_default_light(&r->p), &why)) {
		if (!lm_scene_has_light(s, NULL)) /* said even with --quiet, as before */
			fprintf(stderr, "lumatrix: the scene has no light: lit by a default sky and a sun "
					"over the camera's shoulder (--default-light off to refuse "
					"instead)\n");
		else if (!r->c.quiet)
			fprintf(stderr, "lumatrix: %s: a default sky and a sun over the camera's shoulder "
					"light it too (--default-light off: its own light only)\n", why);
	}
	return 0;
}

/* Says what a render that names no method runs, and, before a long
 * brute-force render, how long it will take and what is faster. */
static void render_method_note(const struct render_cmd *r, const struct lm_scene *s)
{
	struct lm_render_params p = r->p;
	if (r->c.quiet || lm_render_params_resolve(&p, s, NULL, 0))
		return;
	if (!r->method_given)
		fprintf(stderr, "lumatrix: no --method: mrcs%s%.3g %% estimated error (rows and "
				"columns %s; --method reference for brute force)\n",
			p.target_error > 0 ? " until a " : "", 100 * p.target_error,
			p.budget_auto ? "picked for it" : "as given");
	int threads = p.threads > 0 ? p.threads : lm_default_threads();
	double t = lm_budget_reference_seconds(&p, threads);
	if (p.method == LM_METHOD_REFERENCE && p.visibility == LM_VIS_RAYTRACE && t > 30)
		fprintf(stderr, "lumatrix: reference is brute force: %dx%d pixels x %zu VPLs = %.2g "
				"shadow rays, about %.0f %s on %d threads here; mrcs (no --method: "
				"to a %g %% estimated error) is typically 30x faster or more\n",
			p.width, p.height, p.vpls, (double)p.width * p.height * p.vpls,
			t > 5400 ? t / 3600 : t > 90 ? t / 60 : t,
			t > 5400 ? "hours" : t > 90 ? "minutes" : "seconds", threads,
			100 * lm_param_find("target_error")->def);
}

/* The closing lines on stderr: what ran and how long each stage took. */
static void render_report(const struct render_cmd *r, const struct lm_render_stats *st)
{
	const struct lm_render_params *p = &r->p;
	if (r->c.quiet)
		return;
	fprintf(stderr, "lumatrix: %s %dx%d, spp %d (%zu gather points), %zu VPLs, %s: %.3f s (vpls %.3f, gbuffer %.3f, rows %.3f, clustering %.3f, columns %.3f)\n",
		lm_method_name(p->method), p->width, p->height, p->spp, st->gather_points, st->nvpls,
		lm_visibility_name(p->visibility), st->t_total, st->t_vpls, st->t_gbuffer,
		st->t_rows, st->t_clustering, st->t_columns);
	if (p->method == LM_METHOD_LIGHTCUTS)
		fprintf(stderr, "lumatrix: lightcuts: cut size mean %.1f, max %zu; %.1f rays per pixel\n",
			st->cut_mean, st->cut_max, st->rays_per_pixel);
	if (p->method == LM_METHOD_COMPLETION) {
		size_t tr = st->mc_traced_basis + st->mc_traced_random + st->mc_traced_adaptive;
		fprintf(stderr, "lumatrix: completion: %.1f%% of %zu lit entries traced (basis %zu, "
				"random %zu, adaptive %zu), rank mean %.1f, max %zu; rays %.3f s, "
				"recovery %.3f s, shading %.3f s (CPU)\n",
			st->mc_lit ? 100.0 * (double)tr / (double)st->mc_lit : 0.0, st->mc_lit,
			st->mc_traced_basis, st->mc_traced_random, st->mc_traced_adaptive,
			st->mc_rank_mean, st->mc_rank_max, st->t_mc_rays, st->t_mc_recover,
			st->t_mc_shade);
	}
	if (p->time_limit > 0)
		fprintf(stderr, "lumatrix: time limit %.3g s: %zu passes, ended %.3f s %s it\n",
			p->time_limit, st->passes, fabs(st->time_overshoot),
			st->time_overshoot > 0 ? "after" : "before");
	if (p->alternate)
		fprintf(stderr, "lumatrix: alternation: %zu row rounds, %zu rows in the end\n",
			st->row_rounds, st->rows);
	if (st->vpls_short[0])
		fprintf(stderr, "lumatrix: %s\n", st->vpls_short);
	if (st->estimated_error >= 0 && r->frames)
		fprintf(stderr, "lumatrix: estimated error of the worst frame %.3f%%\n",
			100.0 * st->estimated_error);
	else if (st->estimated_error >= 0)
		fprintf(stderr, "lumatrix: estimated error %.3f%% after %zu passes (ended by %s)\n",
			100.0 * st->estimated_error, st->passes,
			st->stopped_by[0] ? st->stopped_by : "the method");
}

/* --stats: the job's parameters, timings and counts as JSON.  Returns 0,
 * or -1 after printing why. */
static int render_write_stats(const struct render_cmd *r, const struct lm_scene *s,
			      const struct lm_render_stats *st, const struct lm_gl *gl)
{
	json_t *j = stats_json(r->scene_name, s, &r->p, st, gl, r->t_load, r->t_bvh, r->t_encode);
	json_object_set_new(j, "default_light", json_boolean(st->default_light));
	json_object_set_new(j, "vpls_asked", json_integer((json_int_t)r->p.vpls));
	if (st->vpls_short[0])
		json_object_set_new(j, "vpls_short", json_string(st->vpls_short));
	json_object_set_new(j, "ignored_extensions", lm_ignored_extensions_json(s->ignored_extensions));
	json_object_set_new(j, "estimated_error", st->estimated_error >= 0
							  ? json_real(st->estimated_error)
							  : json_null());
	if (st->stopped_by[0])
		json_object_set_new(j, "stopped_by", json_string(st->stopped_by));
	if (st->budget_clusterings > 0) /* the automatic budget's pilot (budget.h) */
		json_object_set_new(j, "budget",
				    json_pack("{s:f, s:i, s:I}", "pass_error", st->budget_pass_error,
					      "clusterings", st->budget_clusterings, "columns",
					      (json_int_t)st->clusters));
	if (r->p.alternate)
		json_object_set_new(j, "alternate", lm_render_alternate_json(st));
	if (r->p.method == LM_METHOD_LIGHTCUTS)
		json_object_set_new(j, "lightcuts",
				    json_pack("{s:f, s:I, s:f}", "cut_mean", st->cut_mean,
					      "cut_max", (json_int_t)st->cut_max,
					      "rays_per_pixel", st->rays_per_pixel));
	if (r->p.method == LM_METHOD_COMPLETION)
		json_object_set_new(j, "completion", lm_render_completion_json(st));
	if (r->vis_why[0])
		json_object_set_new(j, "visibility_why", json_string(r->vis_why));
	if (r->c.frames)
		json_object_set_new(j, "frames", json_incref(r->c.frames));
	if (!j || json_dump_file(j, r->stats_path, JSON_INDENT(2)) != 0) {
		fprintf(stderr, "lumatrix: cannot write stats to %s\n", r->stats_path);
		json_decref(j);
		return -1;
	}
	json_decref(j);
	return 0;
}

/* Loads the scene (--time-limit counts from here: loading is part of the
 * wait), picks its camera, builds the BVH, picks the visibility (*gl, the
 * caller's) and says what runs.  *s and *bvh are the caller's to free,
 * also on error.  Returns 0, 1 (failed: printed) or 2 (a --camera the
 * scene lacks). */
static int render_load(struct render_cmd *r, struct lm_scene **s, struct lm_bvh **bvh,
		       struct lm_gl **gl)
{
	char err[1024] = "";
	double t = lm_now();
	r->p.t_origin = t;
	r->c.t0 = t;
	*s = lm_scene_open(r->scene_name, NULL, err, sizeof(err));
	if (!*s) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 1;
	}
	r->t_load = lm_now() - t;
	if (lm_scene_find_camera(*s, r->camera, &r->p.camera_pick, err, sizeof(err))) {
		fprintf(stderr, "lumatrix: --camera: %s: %s\n", r->scene_name, err);
		return 2;
	}
	t = lm_now();
	*bvh = lm_bvh_create(*s, err, sizeof(err));
	if (!*bvh) {
		fprintf(stderr, "lumatrix: %s\n", err);
		return 1;
	}
	r->t_bvh = lm_now() - t;
	if (render_visibility(r, gl))
		return 1;
	if (isnan(r->c.exposure))
		r->c.exposure = (*s)->exposure;
	if (render_scene_lights(r, *s))
		return 1;
	render_method_note(r, *s);
	return 0;
}

int lm_cli_render(int argc, char **argv)
{
	struct render_cmd r = {
		.c = { .exposure = NAN, .isatty = isatty(2) },
		.gl_api = LM_GL_AUTO,
	};
	lm_render_params_init(&r.p); /* the defaults whose 0 is a value */
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("render", stdout);
		return 0;
	}
	for (int i = 0; i < argc; i++)
		if (lm_cli_render_option(&r, argc, argv, &i))
			return 2;
	if (!r.method_given) /* MRCS at the default target error (budget.h) */
		lm_budget_default_method(&r.p, r.target_given);
	if (lm_cli_render_check(&r))
		return 2;

	struct lm_scene *s = NULL;
	struct lm_bvh *bvh = NULL;
	struct lm_gl *gl = NULL;
	struct lm_image *img = NULL;
	struct lm_render_stats st;
	char err[1024] = "";
	int rc = render_load(&r, &s, &bvh, &gl);
	if (rc)
		goto out;
	rc = 1;
	int first = 0, last = 0, frames = render_frames_range(&r, s, &first, &last), ret;
	if (frames < 0) {
		rc = 2;
		goto out;
	}
	if (frames && r.stats_path)
		r.c.frames = json_array();
	r.frames = frames;
	if (frames)
		ret = lm_render_frames(s, &r.p, on_frame, on_progress, &r.c, &st, err, sizeof(err));
	else
		ret = lm_render(s, bvh, &r.p, &img, &st, on_progress, &r.c, err, sizeof(err));
	if (!r.c.quiet && r.c.isatty)
		fputc('\n', stderr);
	if (ret) {
		fprintf(stderr, "lumatrix: render failed: %s\n",
			ret == -ECANCELED ? "cancelled (an output could not be written)" : err);
		goto out;
	}
	for (int i = 0; i < r.c.noutputs; i++)
		if (r.c.is_error[i] && !r.c.error_image) {
			fprintf(stderr, "lumatrix: -o %s: only %zu pass ran: no error estimate\n",
				r.c.outputs[i], st.passes);
			goto out;
		}
	double t = lm_now();
	if (!frames && write_outputs(&r.c, img, 0))
		goto out;
	r.t_encode = lm_now() - t;
	lm_render_params_resolve(&r.p, s, NULL, 0); /* resolved: binds the scene's dmin only */
	render_report(&r, &st);
	if (r.stats_path && render_write_stats(&r, s, &st, gl))
		goto out;
	rc = 0;
out:
	json_decref(r.c.frames);
	lm_image_free(img);
	lm_image_free(r.c.error_image);
	lm_gl_destroy(gl);
	lm_bvh_destroy(bvh);
	lm_scene_free(s);
	return rc;
}
