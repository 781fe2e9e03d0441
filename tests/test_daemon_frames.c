/* test_daemon_frames.c -- frames jobs in the daemon (issue 23, item 3):
 * a frame range or method tensor on the animated `anim` scene renders one
 * image chain per animation frame, served at
 * /v1/jobs/{id}/frames/{n}/image.png|exr, equal to what
 * `lumatrix render anim --frames A:B -o out_%04d.exr` writes; the job
 * document's frames list and progress over all frames; the refusals.
 * Jobs are tiny (32x24, a few hundred VPLs) so each test takes seconds.
 */
#include "daemon_client.h"
#include "texture.h"

#define FR_SIZE "\"scene\":\"anim\",\"width\":32,\"height\":24,\"rows\":20,\"columns\":40"
#define FR_BASE FR_SIZE ",\"vpls\":300,\"visibility\":\"raytrace\""
#define FR_CLI "--width 32 --height 24 --vpls 300 --rows 20 --columns 40 --visibility raytrace"

/* Runs `lumatrix render anim ARGS -o DIR/out_%04d.exr -o DIR/out_%04d.png`;
 * 0, or -1 with why. */
static int cli_frames(const char *args, const char *dir, char *why, size_t wl)
{
	char cmd[2048];
	snprintf(cmd, sizeof(cmd), "%s/lumatrix render anim %s --quiet -o %s/out_%%04d.exr "
		 "-o %s/out_%%04d.png", lm_test_builddir(), args, dir, dir);
	if (system(cmd) != 0) {
		snprintf(why, wl, "CLI failed: %.400s", cmd);
		return -1;
	}
	return 0;
}

/* GET path into r; its status, or -1 with no response. */
static int get(struct daemon *d, const char *path, struct resp *r)
{
	if (http(d->port, "GET", path, NULL, 0, NULL, 30, r))
		return -1;
	return r->status;
}

/* Whether the daemon's frame n of job id is the CLI's file of that
 * frame: the EXR byte for byte, the PNG decoded pixel for pixel (the two
 * compress at different levels).  0, or -1 with why. */
static int frame_is_cli(struct daemon *d, const char *id, int n, const char *dir, char *why,
			size_t wl)
{
	char path[160], file[512], err[256];
	struct resp r;
	size_t len;
	int rc = -1;
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/%d/image.exr", id, n);
	snprintf(file, sizeof(file), "%s/out_%04d.exr", dir, n);
	char *cli = lm_read_file(file, &len, err, sizeof(err));
	if (!cli || get(d, path, &r) != 200) {
		snprintf(why, wl, "%s: %s", path, cli ? "not 200" : err);
		free(cli);
		return -1;
	}
	if (r.len != len || memcmp(r.body, cli, len))
		snprintf(why, wl, "frame %d: the daemon's EXR (%zu bytes) is not the CLI's (%zu)", n,
			 r.len, len);
	else if (strcmp(header(&r, "X-Image-Final") ? header(&r, "X-Image-Final") : "", "1"))
		snprintf(why, wl, "frame %d: EXR not final", n);
	else
		rc = 0;
	resp_free(&r);
	free(cli);
	if (rc)
		return rc;
	rc = -1;
	struct lm_texture a = { 0 }, b = { 0 };
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/%d/image.png", id, n);
	snprintf(file, sizeof(file), "%s/out_%04d.png", dir, n);
	cli = lm_read_file(file, &len, err, sizeof(err));
	if (!cli || get(d, path, &r) != 200)
		snprintf(why, wl, "%s: %s", path, cli ? "not 200" : err);
	else if (lm_texture_decode(r.body, r.len, &a, err, sizeof(err)) ||
		 lm_texture_decode(cli, len, &b, err, sizeof(err)))
		snprintf(why, wl, "frame %d PNG: %s", n, err);
	else if (a.width != b.width || a.height != b.height ||
		 memcmp(a.rgba, b.rgba, (size_t)a.width * a.height * 4))
		snprintf(why, wl, "frame %d: the daemon's PNG shows other pixels than the CLI's", n);
	else
		rc = 0;
	if (cli && r.body)
		resp_free(&r);
	free(a.rgba);
	free(b.rgba);
	free(cli);
	return rc;
}

/* The job document's frames list checked against first..last, all done;
 * 0, or -1 with why. */
static int frames_list_done(json_t *doc, int first, int last, char *why, size_t wl)
{
	json_t *fr = json_object_get(doc, "frames");
	if (!json_is_array(fr) || (int)json_array_size(fr) != last - first + 1) {
		snprintf(why, wl, "frames list: %zu entries, expected %d",
			 json_is_array(fr) ? json_array_size(fr) : 0, last - first + 1);
		return -1;
	}
	for (int k = 0; k <= last - first; k++) {
		json_t *e = json_array_get(fr, (size_t)k);
		const char *st = json_string_value(json_object_get(e, "state"));
		if (json_integer_value(json_object_get(e, "frame")) != first + k || !st ||
		    strcmp(st, "done") || json_integer_value(json_object_get(e, "version")) < 1 ||
		    !json_is_object(json_object_get(e, "counts")) ||
		    !(json_real_value(json_object_get(e, "seconds")) > 0)) {
			char *s = json_dumps(e, 0);
			snprintf(why, wl, "frames[%d]: %s", k, s ? s : "?");
			free(s);
			return -1;
		}
	}
	json_t *p = json_object_get(doc, "params");
	if (json_integer_value(json_object_get(doc, "frames_done")) != last - first + 1 ||
	    json_real_value(json_object_get(doc, "progress")) != 1.0 ||
	    json_integer_value(json_object_get(p, "frame_start")) != first ||
	    json_integer_value(json_object_get(p, "frame_end")) != last) {
		snprintf(why, wl, "frames_done, progress or the params' range is wrong");
		return -1;
	}
	return 0;
}

/* POST body; the status, and the error's field in field (may be "") */
static int post_field(struct daemon *d, const char *body, char *field, size_t fl, char *msg,
		      size_t ml)
{
	struct resp r;
	field[0] = msg[0] = 0;
	if (http(d->port, "POST", "/v1/jobs", body, strlen(body), NULL, 30, &r))
		return -1;
	json_t *o = json_loads(r.body, 0, NULL);
	const char *f = json_string_value(json_object_get(o, "field"));
	const char *m = json_string_value(json_object_get(o, "error"));
	snprintf(field, fl, "%s", f ? f : "");
	snprintf(msg, ml, "%s", m ? m : "");
	json_decref(o);
	int st = r.status;
	resp_free(&r);
	return st;
}

LM_TEST(daemon_frames_equal_cli)
{
	struct daemon d;
	struct resp r;
	char id[32], id1[32], path[200], state[32], why[512] = "", dir[512];
	snprintf(dir, sizeof(dir), "%s", lm_test_tmpdir());
	LM_CHECK(cli_frames("--method mrcs " FR_CLI " --frames 2:4", dir, why, sizeof(why)) == 0,
		 "%s", why);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" FR_BASE ",\"method\":\"mrcs\",\"frame_start\":2,\"frame_end\":4}",
			  id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s", state);
	for (int n = 2; n <= 4; n++)
		LM_CHECK(frame_is_cli(&d, id, n, dir, why, sizeof(why)) == 0, "%s", why);
	json_t *doc = get_job(&d, id);
	LM_CHECK(doc && frames_list_done(doc, 2, 4, why, sizeof(why)) == 0, "%s", why);
	json_decref(doc);

	/* the main image is the last frame rendered: frame 4 */
	size_t len;
	char file[600], err[256];
	snprintf(file, sizeof(file), "%s/out_0004.exr", dir);
	char *cli4 = lm_read_file(file, &len, err, sizeof(err));
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	LM_CHECK(cli4 && get(&d, path, &r) == 200 && r.len == len && !memcmp(r.body, cli4, len) &&
			 !strcmp(header(&r, "X-Image-Final"), "1"),
		 "the job's image.exr is not frame 4's");
	resp_free(&r);
	free(cli4);

	/* caching: a frame's ETag names the frame; If-None-Match gives 304;
	 * ?exposure re-encodes */
	char etag[160], inm[200];
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/3/image.png", id);
	LM_CHECK(get(&d, path, &r) == 200, "frame 3 PNG");
	snprintf(etag, sizeof(etag), "%s", header(&r, "ETag"));
	size_t plain = r.len;
	char *plain_body = malloc(r.len);
	memcpy(plain_body, r.body, r.len);
	resp_free(&r);
	LM_CHECK(strstr(etag, "-f3-"), "ETag %s does not name the frame", etag);
	snprintf(inm, sizeof(inm), "If-None-Match: %s\r\n", etag);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, inm, 10, &r) == 0 && r.status == 304,
		 "If-None-Match: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/3/image.png?exposure=2", id);
	LM_CHECK(get(&d, path, &r) == 200 && is_png(&r) &&
			 (r.len != plain || memcmp(r.body, plain_body, plain)) &&
			 strstr(header(&r, "ETag"), "-e2"),
		 "?exposure=2 gave the same PNG or no exposure in its ETag");
	resp_free(&r);
	free(plain_body);
	/* a finished frame's long-poll past its version: 304 at once */
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/3/image.png?after=999&timeout=5", id);
	double t0 = now_s();
	LM_CHECK(get(&d, path, &r) == 304 && now_s() - t0 < 4, "after=999 on a done job: %d",
		 r.status);
	resp_free(&r);

	/* the 404s: outside the range, not a number, a one-image job */
	static const char *const outside[] = { "1", "5", "40", "0004x" };
	for (size_t k = 0; k < 4; k++) {
		snprintf(path, sizeof(path), "/v1/jobs/%s/frames/%s/image.exr", id, outside[k]);
		LM_CHECK(get(&d, path, &r) == 404 && (k == 3 ? strstr(r.body, "no route")
							     : strstr(r.body, "outside job")),
			 "frame %s: %d %s", outside[k], r.status, r.body);
		resp_free(&r);
	}
	LM_CHECK(post_job(&d, "{" FR_BASE ",\"method\":\"mrcs\"}", id1, sizeof(id1)) == 202,
		 "POST one image");
	wait_job(&d, id1, 60, state, sizeof(state));
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/0/image.png", id1);
	LM_CHECK(get(&d, path, &r) == 404 && strstr(r.body, "renders one image"), "one-image job: %d %s",
		 r.status, r.body);
	resp_free(&r);
	doc = get_job(&d, id1);
	LM_CHECK(doc && !json_object_get(doc, "frames"), "a one-image job lists frames");
	json_decref(doc);
	LM_CHECK(get(&d, "/metrics", &r) == 200 && metric(r.body, "\nlumatrix_anim_frames_total") == 3,
		 "lumatrix_anim_frames_total %g", metric(r.body, "\nlumatrix_anim_frames_total"));
	resp_free(&r);
	daemon_stop(&d, 10);
}

LM_TEST(daemon_frames_bad_ranges)
{
	struct daemon d;
	char field[64], msg[512], id[32], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	int st = post_field(&d, "{" FR_BASE ",\"frame_start\":5,\"frame_end\":2}", field,
			    sizeof(field), msg, sizeof(msg));
	LM_CHECK(st == 400 && !strcmp(field, "frame_end") && strstr(msg, "before frame_start 5"),
		 "5..2: %d %s %s", st, field, msg);
	st = post_field(&d, "{" FR_BASE ",\"frame_start\":-1}", field, sizeof(field), msg,
			sizeof(msg));
	LM_CHECK(st == 400 && !strcmp(field, "frame_start"), "-1: %d %s %s", st, field, msg);
	st = post_field(&d, "{" FR_SIZE ",\"method\":\"tensor\",\"visibility\":\"shadowmap\"}",
			field, sizeof(field), msg, sizeof(msg));
	LM_CHECK(st == 400 && !strcmp(field, "visibility") && strstr(msg, "frames job"),
		 "tensor shadowmap: %d %s %s", st, field, msg);
	/* the scene never loaded here: the range is checked at the job's start */
	LM_CHECK(post_job(&d, "{" FR_BASE ",\"frame_start\":38,\"frame_end\":45}", id,
			  sizeof(id)) == 202, "POST 38..45");
	wait_job(&d, id, 60, state, sizeof(state));
	json_t *doc = get_job(&d, id);
	const char *e = json_string_value(json_object_get(doc, "error"));
	LM_CHECK(!strcmp(state, "failed") && e && strstr(e, "40 frames, 0..39"), "38..45: %s %s",
		 state, e ? e : "");
	json_decref(doc);
	/* now known: refused at submission, naming the field */
	st = post_field(&d, "{" FR_BASE ",\"frame_start\":38,\"frame_end\":45}", field,
			sizeof(field), msg, sizeof(msg));
	LM_CHECK(st == 400 && !strcmp(field, "frame_end") && strstr(msg, "0..39"),
		 "38..45 once loaded: %d %s %s", st, field, msg);
	st = post_field(&d, "{" FR_BASE ",\"frame_start\":40}", field, sizeof(field), msg,
			sizeof(msg));
	LM_CHECK(st == 400 && !strcmp(field, "frame_start") && strstr(msg, "frame 40"),
		 "40: %d %s %s", st, field, msg);
	daemon_stop(&d, 10);
}

/* 40 frames of 640x480 keep 40 final images: over a 150 MiB budget, where
 * one 640x480 image fits. */
LM_TEST(daemon_frames_memory_refused)
{
	struct daemon d;
	char field[64], msg[512], id[32], state[32];
	const char *big = "{\"scene\":\"anim\",\"method\":\"mrcs\",\"width\":640,\"height\":480,"
			  "\"vpls\":100,\"rows\":20,\"columns\":40,\"frame_end\":39}";
	LM_CHECK(daemon_start(&d, "--result-budget", "150M", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	/* the scene's frames unknown at submission: refused at the start */
	LM_CHECK(post_job(&d, big, id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	json_t *doc = get_job(&d, id);
	const char *e = json_string_value(json_object_get(doc, "error"));
	LM_NOTE("refused at its start: %s", e ? e : "");
	LM_CHECK(!strcmp(state, "failed") && e && strstr(e, "40 frames of 640x480") &&
			 strstr(e, "over the result budget of 157.3 MB"),
		 "%s: %s", state, e ? e : "");
	json_decref(doc);
	/* known now: refused at submission with the same figures */
	int st = post_field(&d, big, field, sizeof(field), msg, sizeof(msg));
	LM_NOTE("refused at submission: %d %s", st, msg);
	LM_CHECK(st == 507 && strstr(msg, "40 frames of 640x480") && strstr(msg, "over the result budget of 157.3 MB"),
		 "%d %s", st, msg);
	/* one frame of it fits */
	st = post_field(&d, "{\"scene\":\"anim\",\"method\":\"mrcs\",\"width\":640,\"height\":480,"
			    "\"vpls\":100,\"rows\":20,\"columns\":40,\"frame_start\":3,"
			    "\"frame_end\":3}", field, sizeof(field), msg, sizeof(msg));
	LM_CHECK(st == 202, "one frame: %d %s", st, msg);
	daemon_stop(&d, 10);
}

/* The events feed of a running frames job: documents whose frames_done
 * and progress only grow, with progress at least frames_done / count (per
 * frame methods map frame k's fraction f to (k + f) / count), and frames
 * in every state on the way. */
static int check_feed(const char *body, int count, char *why, size_t wl)
{
	double last_p = -1;
	int last_done = -1, between = 0;
	for (const char *p = body; (p = strstr(p, "data: ")) != NULL; p++) {
		const char *end = strchr(p, '\n');
		json_t *o = end ? json_loadb(p + 6, (size_t)(end - p - 6), 0, NULL) : NULL;
		if (!o)
			continue;
		double prog = json_real_value(json_object_get(o, "progress"));
		json_t *fd = json_object_get(o, "frames_done");
		int done = fd ? (int)json_integer_value(fd) : 0;
		json_decref(o);
		if (prog < last_p || done < last_done || prog + 1e-9 < (double)done / count) {
			snprintf(why, wl, "progress %g after %g, frames_done %d after %d", prog, last_p,
				 done, last_done);
			return -1;
		}
		between += done > 0 && done < count;
		last_p = prog;
		last_done = done;
	}
	if (last_done != count || last_p != 1.0 || !between) {
		snprintf(why, wl, "feed ended at %d of %d frames, progress %g, %d documents between",
			 last_done, count, last_p, between);
		return -1;
	}
	return 0;
}

LM_TEST(daemon_frames_pending_progress)
{
	struct daemon d;
	struct resp r, e;
	char busy[32], id[32], path[200], state[32], why[512] = "";
	/* one job thread: the frames job waits behind a longer one */
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", busy, sizeof(busy)) == 202, "POST busy");
	LM_CHECK(post_job(&d, "{" FR_SIZE ",\"method\":\"mrcs\",\"vpls\":800,\"passes\":2,"
			      "\"frame_start\":0,\"frame_end\":3}", id, sizeof(id)) == 202,
		 "POST frames");
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/2/image.png", id);
	LM_CHECK(get(&d, path, &r) == 404 && strstr(r.body, "frame 2 not rendered yet") &&
			 strstr(r.body, "queued"),
		 "a queued job's frame: %d %s", r.status, r.body);
	resp_free(&r);
	/* the feed from queued to the end */
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 120, &e) == 0 && e.status == 200,
		 "events");
	LM_CHECK(check_feed(e.body, 4, why, sizeof(why)) == 0, "%s", why);
	resp_free(&e);
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s", state);
	/* two passes: frame 2 had a progressive version before its final one */
	json_t *doc = get_job(&d, id);
	json_t *f2 = json_array_get(json_object_get(doc, "frames"), 2);
	LM_CHECK(json_integer_value(json_object_get(f2, "version")) >= 2 &&
			 json_is_real(json_object_get(f2, "estimated_error")),
		 "frame 2: version %lld, estimated_error %s",
		 (long long)json_integer_value(json_object_get(f2, "version")),
		 json_is_real(json_object_get(f2, "estimated_error")) ? "set" : "null");
	json_decref(doc);
	daemon_stop(&d, 10);
}

LM_TEST(daemon_frames_tensor)
{
	struct daemon d;
	char id[32], state[32], why[512] = "", dir[512];
	snprintf(dir, sizeof(dir), "%s", lm_test_tmpdir());
	LM_CHECK(cli_frames("--method tensor " FR_CLI " --frames 0:3", dir, why, sizeof(why)) == 0,
		 "%s", why);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" FR_BASE ",\"method\":\"tensor\",\"frame_end\":3}", id,
			  sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	json_t *doc = get_job(&d, id);
	LM_CHECK(!strcmp(state, "done"), "tensor job %s: %s", state,
		 json_string_value(json_object_get(doc, "error")));
	LM_CHECK(frames_list_done(doc, 0, 3, why, sizeof(why)) == 0, "%s", why);
	json_decref(doc);
	for (int n = 0; n <= 3; n++)
		LM_CHECK(frame_is_cli(&d, id, n, dir, why, sizeof(why)) == 0, "%s", why);
	daemon_stop(&d, 10);
}

/* Cancelled mid-range: the job ends cancelled, the frames it finished are
 * still served, the rest answer "not rendered yet". */
LM_TEST(daemon_frames_cancel_keeps_finished)
{
	struct daemon d;
	struct resp r;
	char id[32], path[200], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" FR_SIZE ",\"method\":\"mrcs\",\"vpls\":1500,\"frame_start\":0,"
			      "\"frame_end\":15}", id, sizeof(id)) == 202, "POST");
	int done = 0;
	for (double t0 = now_s(); now_s() - t0 < 60 && done < 1; usleep(20000)) {
		json_t *doc = get_job(&d, id);
		done = (int)json_integer_value(json_object_get(doc, "frames_done"));
		json_decref(doc);
	}
	LM_CHECK(done >= 1, "no frame finished");
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "DELETE");
	resp_free(&r);
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "job %s", state);
	json_t *doc = get_job(&d, id);
	done = (int)json_integer_value(json_object_get(doc, "frames_done"));
	json_decref(doc);
	LM_NOTE("cancelled after %d of 16 frames", done);
	LM_CHECK(done >= 1 && done < 16, "%d frames done", done);
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/0/image.exr", id);
	LM_CHECK(get(&d, path, &r) == 200 && !strcmp(header(&r, "X-Image-Final"), "1"),
		 "finished frame 0: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/15/image.png", id);
	LM_CHECK(get(&d, path, &r) == 404 && strstr(r.body, "not rendered yet") &&
			 strstr(r.body, "cancelled"),
		 "frame 15: %d %s", r.status, r.body);
	resp_free(&r);
	daemon_stop(&d, 10);
}
