/* test_stage_cancel.c -- the cancel checks inside the two stages that were
 * one library call each (issue 31, 6): the G-buffer's bands
 * (lm_gbuffer_build's poll) and the VPL trace's particle batches
 * (lm_vpl_params.poll), and lm_render's and lm_render_frames' use of them.  A poll that says
 * stop at its n-th call ends the stage there: -ECANCELED (a NULL set),
 * no further call (so no further band or batch was traced), nothing left
 * allocated (run these under valgrind: see the report of i31-cancel), and
 * a poll that never says stop changes nothing, bit for bit. */
#include "test.h"

#include "bvh.h"
#include "frames.h"
#include "gbuffer.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

/* A poll that counts its calls and says stop at call stop_at (0: never),
 * checking its fraction stays in 0..1 and never falls. */
struct counter {
	int calls, stop_at, bad;
	double last;
};

static int count_poll(void *ud, double fraction)
{
	struct counter *c = ud;
	if (!(fraction >= c->last && fraction <= 1.0))
		c->bad++;
	c->last = fraction;
	return ++c->calls == c->stop_at;
}

/* 640x400 at spp 4 on cornell: 256,000 centre rays in 2 bands, the edge
 * test in 2, the edge pixels' samples in 8 (GB_BAND_SAMPLES 2^17). */
#define GB_W 640
#define GB_H 400

static int same_gbuffer(const struct lm_gbuffer *a, const struct lm_gbuffer *b)
{
	return a->count == b->count && a->samples == b->samples &&
	       a->edge_pixels == b->edge_pixels &&
	       !memcmp(a->points, b->points, a->count * sizeof(*a->points)) &&
	       !memcmp(a->valid, b->valid, a->count) &&
	       !memcmp(a->emission, b->emission, a->count * 3 * sizeof(float)) &&
	       !memcmp(a->pixel, b->pixel, a->count * sizeof(*a->pixel)) &&
	       !memcmp(a->weight, b->weight, a->count * sizeof(*a->weight)) &&
	       !memcmp(a->extra, b->extra, ((size_t)a->width * a->height + 1) * sizeof(uint32_t));
}

LM_TEST(gbuffer_poll_cancels_between_bands)
{
	char err[256] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	struct lm_gbuffer *plain = lm_gbuffer_create_spp(s, b, NULL, NULL, GB_W, GB_H, 4, err,
							 sizeof(err));
	LM_CHECK(plain, "%s", err);
	/* a poll that never stops it: the same G-buffer, and how many bands */
	struct counter all = { 0 };
	struct lm_gbuffer_poll p = { count_poll, &all };
	struct lm_gbuffer *g = NULL;
	LM_CHECK(lm_gbuffer_build(s, b, NULL, NULL, GB_W, GB_H, 4, &p, &g, err, sizeof(err)) == 0,
		 "%s", err);
	LM_CHECK(same_gbuffer(plain, g), "the polled G-buffer differs from the plain one");
	LM_NOTE("640x400 spp 4: %d polls, %zu edge pixels", all.calls, g->edge_pixels);
	LM_CHECK(all.calls >= 12 && !all.bad, "%d polls (at least 12 bands expected), %d bad "
		 "fractions", all.calls, all.bad);
	lm_gbuffer_free(g);
	/* stopped at the first call, inside pass 1, pass 2 and pass 3 */
	int at[] = { 1, 2, 3, all.calls - 1, all.calls };
	for (size_t k = 0; k < sizeof(at) / sizeof(at[0]); k++) {
		struct counter c = { .stop_at = at[k] };
		p.ud = &c;
		g = (struct lm_gbuffer *)1;
		err[0] = 0;
		int rc = lm_gbuffer_build(s, b, NULL, NULL, GB_W, GB_H, 4, &p, &g, err, sizeof(err));
		LM_CHECK(rc == -ECANCELED && !g && strstr(err, "cancelled"),
			 "stopped at poll %d: rc %d, G-buffer %p, err '%s'", at[k], rc, (void *)g, err);
		LM_CHECK(c.calls == at[k] && c.last < 1.0, "stopped at poll %d, it was called %d "
			 "times (fraction %.3f): bands went on after the stop", at[k], c.calls, c.last);
	}
	/* spp 1: one pass, every call before a band of it */
	struct counter one = { 0 };
	p.ud = &one;
	LM_CHECK(lm_gbuffer_build(s, b, NULL, NULL, GB_W, GB_H, 1, &p, &g, err, sizeof(err)) == 0,
		 "%s", err);
	LM_CHECK(one.calls == 2 && g->samples == (size_t)GB_W * GB_H, "spp 1: %d polls, %zu "
		 "samples", one.calls, g->samples);
	lm_gbuffer_free(g);
	lm_gbuffer_free(plain);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

static int same_set(const struct lm_vpl_set *a, const struct lm_vpl_set *b)
{
	return a->count == b->count && a->ndirect == b->ndirect && a->particles == b->particles &&
	       !memcmp(a->vpls, b->vpls, a->count * sizeof(*a->vpls)) &&
	       !memcmp(a->ids, b->ids, a->count * sizeof(*a->ids));
}

LM_TEST(vpl_poll_cancels_between_batches)
{
	char err[256] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	struct lm_vpl_params vp = { .count = 400000, .seed = 5 };
	struct lm_vpl_set *plain = lm_vpl_trace(s, b, &vp, err, sizeof(err));
	LM_CHECK(plain, "%s", err);
	struct counter all = { 0 };
	vp.poll = count_poll;
	vp.poll_ud = &all;
	struct lm_vpl_set *v = lm_vpl_trace(s, b, &vp, err, sizeof(err));
	LM_CHECK(v && same_set(plain, v), "the polled set differs from the plain one");
	LM_NOTE("400000 VPLs: %d polls, %zu particles", all.calls, v->particles);
	LM_CHECK(all.calls >= 5 && !all.bad, "%d polls (batches), %d bad fractions", all.calls,
		 all.bad);
	lm_vpl_set_free(v);
	int at[] = { 1, all.calls / 2, all.calls };
	for (size_t k = 0; k < sizeof(at) / sizeof(at[0]); k++) {
		struct counter c = { .stop_at = at[k] };
		vp.poll_ud = &c;
		errno = 0;
		err[0] = 0;
		v = lm_vpl_trace(s, b, &vp, err, sizeof(err));
		int e = errno;
		LM_CHECK(!v && e == ECANCELED && strstr(err, "cancelled"),
			 "stopped at poll %d: set %p, errno %d, err '%s'", at[k], (void *)v, e, err);
		LM_CHECK(c.calls == at[k] && c.last < 1.0, "stopped at poll %d, it was called %d "
			 "times (fraction %.3f): batches went on after the stop", at[k], c.calls,
			 c.last);
	}
	lm_vpl_set_free(plain);
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* lm_render's progress callback says stop at the first cancel check
 * inside a stage (a poll report of that stage): the render ends
 * -ECANCELED with no image, no report after the stop, never reaching
 * the next stage; the fraction it saw lies inside the stage. */
struct stage_stop {
	const char *stage;
	int polls, after_stop, stopped;
	double fraction;
	char last[32];
};

static int stop_in_stage(void *ud, const struct lm_progress *p)
{
	struct stage_stop *t = ud;
	if (t->stopped) {
		t->after_stop++;
		return 1;
	}
	snprintf(t->last, sizeof(t->last), "%s", p->stage);
	if (p->poll && !strcmp(p->stage, t->stage) && ++t->polls == 2) {
		t->stopped = 1;
		t->fraction = p->fraction;
	}
	return t->stopped;
}

LM_TEST(render_cancel_inside_vpls_and_gbuffer)
{
	char err[256] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_bvh *b = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	static const struct { const char *stage; double f0, f1; } cases[] = {
		{ "vpls", 0.0, 0.02 }, { "gbuffer", 0.02, 0.03 } };
	for (size_t k = 0; k < 2; k++) {
		struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 640, .height = 400,
					      .spp = 4, .vpls = 200000, .rows = 20, .columns = 40,
					      .seed = 3, .visibility = LM_VIS_RAYTRACE };
		struct stage_stop t = { .stage = cases[k].stage };
		struct lm_image *img = (struct lm_image *)1;
		int rc = lm_render(s, b, &p, &img, NULL, stop_in_stage, &t, err, sizeof(err));
		LM_NOTE("%s: stopped at fraction %.5f after %d polls", cases[k].stage, t.fraction,
			t.polls);
		LM_CHECK(rc == -ECANCELED && !img, "%s: rc %d (%s)", cases[k].stage, rc, err);
		LM_CHECK(t.stopped && t.after_stop == 0 && !strcmp(t.last, cases[k].stage),
			 "%s: stopped %d, %d reports after the stop, last stage %s", cases[k].stage,
			 t.stopped, t.after_stop, t.last);
		LM_CHECK(t.fraction > cases[k].f0 && t.fraction < cases[k].f1,
			 "%s: stopped at fraction %.5f, outside the stage's %.2f..%.2f",
			 cases[k].stage, t.fraction, cases[k].f0, cases[k].f1);
	}
	lm_bvh_destroy(b);
	lm_scene_free(s);
}

/* A frames job traces its frames' VPLs first (stage "vpls",
 * frames_vpls.c), reporting each frame's share as its trace goes: a stop
 * asked at the second "vpls" report (the first inside the trace of the
 * still scene's one frame) ends the job -ECANCELED there, with no report
 * after it, no frame rendered and no other stage reached. */
struct frames_stop {
	int vpls_reports, after_stop, stopped, frames_out;
	double fraction;
	char last[32];
};

static int stop_in_frame_trace(void *ud, const struct lm_progress *p)
{
	struct frames_stop *t = ud;
	if (t->stopped) {
		t->after_stop++;
		return 1;
	}
	snprintf(t->last, sizeof(t->last), "%s", p->stage);
	if (!strcmp(p->stage, "vpls") && ++t->vpls_reports == 2) {
		t->stopped = 1;
		t->fraction = p->fraction;
	}
	return t->stopped;
}

static int count_frames(void *ud, const struct lm_frame_out *f)
{
	(void)f;
	((struct frames_stop *)ud)->frames_out++;
	return 0;
}

LM_TEST(frames_cancel_inside_a_frames_trace)
{
	char err[256] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 16, .height = 12, .spp = 1,
				      .vpls = 300000, .seed = 1, .rows = 8, .columns = 16,
				      .visibility = LM_VIS_RAYTRACE, .preview_columns = -1,
				      .frame_start = 0, .frame_end = 0, .frame_end_set = 1 };
	struct frames_stop t = { 0 };
	int rc = lm_render_frames(s, &p, count_frames, stop_in_frame_trace, &t, NULL, err,
				  sizeof(err));
	LM_NOTE("stopped inside the frame's trace at fraction %.5f: rc %d, %d reports after",
		t.fraction, rc, t.after_stop);
	LM_CHECK(rc == -ECANCELED && t.stopped, "rc %d (%s) after %d vpls reports: no check "
		 "inside the trace", rc, err, t.vpls_reports);
	LM_CHECK(t.fraction > 0 && !strcmp(t.last, "vpls") && t.after_stop == 0 &&
			 t.frames_out == 0,
		 "stopped at %.5f in %s, %d reports and %d frames after the stop", t.fraction,
		 t.last, t.after_stop, t.frames_out);
	lm_scene_free(s);
}

/* ... and between the bands of each frame's G-buffer (frames.c), as
 * lm_render does: stopped at the second "gbuffer" check of the one frame,
 * the job ends -ECANCELED there without reaching its rows. */
LM_TEST(frames_cancel_inside_a_frames_gbuffer)
{
	char err[256] = "";
	struct lm_scene *s = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(s, "%s", err);
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 640, .height = 400,
				      .spp = 4, .vpls = 1000, .seed = 1, .rows = 8, .columns = 16,
				      .visibility = LM_VIS_RAYTRACE, .preview_columns = -1,
				      .frame_start = 0, .frame_end = 0, .frame_end_set = 1 };
	struct stage_stop t = { .stage = "gbuffer" };
	int rc = lm_render_frames(s, &p, NULL, stop_in_stage, &t, NULL, err, sizeof(err));
	LM_NOTE("stopped in the frame's gbuffer after %d polls: rc %d", t.polls, rc);
	LM_CHECK(rc == -ECANCELED && t.stopped && t.after_stop == 0 && !strcmp(t.last, "gbuffer"),
		 "rc %d (%s), stopped %d, %d reports after, last stage %s", rc, err, t.stopped,
		 t.after_stop, t.last);
	lm_scene_free(s);
}
