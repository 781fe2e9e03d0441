/* test_daemon_cancel.c -- lumatrixd: a cancel taken inside the vpls and
 * gbuffer stages (issue 31, 6), and the VPL cache that several jobs share
 * (server/scenes_vpls.c).  Asserted on the work done -- the job's
 * progress inside the stage it was cancelled in, the stages it spent
 * time in, the VPL traces the scene lists -- never on timings.  The
 * daemon and the HTTP client: daemon_client.h. */
#include "daemon_client.h"

/* 1M VPLs: ~0.5 CPU s of trace on cornell, long enough to be seen in the
 * vpls stage and cheap to render with importance (40 draws, 32x32).
 * Each try its own seed: a set traced in full by a try that missed the
 * stage is cached. */
#define VJOB "{\"scene\":\"cornell\",\"method\":\"importance\",\"width\":32," \
	     "\"height\":32,\"vpls\":1000000,\"columns\":40,\"visibility\":\"raytrace\"," \
	     "\"seed\":%d}"
#define VCLI "--method importance --width 32 --height 32 --vpls 1000000 --columns 40 " \
	     "--visibility raytrace --seed %d"

/* The CLI's image for these arguments (cornell), or NULL with why set. */
static struct lm_image *cli_image(const char *cli_args, char *why, size_t whylen)
{
	char cmd[2048], exr[512], err[256];
	snprintf(exr, sizeof(exr), "%s/cli.exr", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "%s/lumatrix render cornell %s --quiet -o %s",
		 lm_test_builddir(), cli_args, exr);
	if (system(cmd) != 0) {
		snprintf(why, whylen, "CLI failed: %.400s", cmd);
		return NULL;
	}
	struct lm_image *ref = lm_image_read_exr(exr, err, sizeof(err));
	if (!ref)
		snprintf(why, whylen, "%s", err);
	return ref;
}

/* Whether done job id's EXR has exactly ref's pixels (why set if not). */
static int job_equals(struct daemon *d, const char *id, const struct lm_image *ref, char *why,
		      size_t whylen)
{
	char path[128], exr[512], err[256];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	if (http(d->port, "GET", path, NULL, 0, NULL, 10, &r) || r.status != 200) {
		snprintf(why, whylen, "GET %s failed", path);
		return 0;
	}
	snprintf(exr, sizeof(exr), "%s/daemon-%s.exr", lm_test_tmpdir(), id);
	FILE *f = fopen(exr, "wb");
	if (f) {
		fwrite(r.body, 1, r.len, f);
		fclose(f);
	}
	resp_free(&r);
	struct lm_image *img = lm_image_read_exr(exr, err, sizeof(err));
	int same = img && img->width == ref->width && img->height == ref->height &&
		   !memcmp(img->rgb, ref->rgb, (size_t)img->width * img->height * 3 * sizeof(float));
	if (!same)
		snprintf(why, whylen, "job %s's image is not the CLI's (%s)", id,
			 img ? "other pixels" : err);
	lm_image_free(img);
	return same;
}

/* The job's stage and state into st / state, and its progress; -1 when
 * the document cannot be read. */
static double job_stage(struct daemon *d, const char *id, char *st, char *state)
{
	json_t *j = get_job(d, id);
	if (!j)
		return -1;
	snprintf(st, 32, "%s", json_string_value(json_object_get(j, "stage")) ?: "");
	snprintf(state, 32, "%s", json_string_value(json_object_get(j, "state")) ?: "");
	double p = json_number_value(json_object_get(j, "progress"));
	json_decref(j);
	return p;
}

/* DELETE /v1/jobs/id: 0 on 200. */
static int cancel_job(struct daemon *d, const char *id)
{
	char path[96];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	int ok = http(d->port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200;
	if (ok || r.body)
		resp_free(&r);
	return ok ? 0 : -1;
}

/* The finished job's progress, and whether it spent time in stage. */
static double final_progress(struct daemon *d, const char *id, const char *stage, int *in_stage)
{
	json_t *j = get_job(d, id);
	double p = json_number_value(json_object_get(j, "progress"));
	*in_stage = json_object_get(json_object_get(j, "seconds"), stage) != NULL;
	json_decref(j);
	return p;
}

/* cornell's VPL sets cached and traces running (GET /v1/scenes). */
static int cornell_vpls(struct daemon *d, int *sets, int *traces)
{
	struct resp r;
	*sets = *traces = -1;
	if (http(d->port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) || r.status != 200)
		return -1;
	json_t *o = json_loads(r.body, 0, NULL), *e;
	size_t i;
	resp_free(&r);
	json_array_foreach(json_object_get(o, "scenes"), i, e)
		if (!strcmp(json_string_value(json_object_get(e, "id")) ?: "", "cornell")) {
			*sets = (int)json_integer_value(json_object_get(e, "vpl_sets"));
			*traces = (int)json_integer_value(json_object_get(e, "vpl_traces"));
		}
	json_decref(o);
	return *sets < 0 ? -1 : 0;
}

/* Waits until cornell has no VPL trace running (at most timeout s). */
static void wait_no_trace(struct daemon *d, double timeout, int *sets, int *traces)
{
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(20000))
		if (cornell_vpls(d, sets, traces) == 0 && *traces == 0)
			return;
}

/* Polls until every job of ids[0 .. n) shows stage "vpls" with some of
 * its VPLs traced (progress > 0) (1), or one left it or ended (0). */
static int all_in_vpls(struct daemon *d, char ids[][32], int n)
{
	for (double t0 = now_s(); now_s() - t0 < 120; usleep(5000)) {
		int in = 0;
		for (int k = 0; k < n; k++) {
			char st[32], state[32];
			double p = job_stage(d, ids[k], st, state);
			if (p < 0)
				continue;
			if (!strcmp(state, "running") && !strcmp(st, "vpls"))
				in += p > 0;
			else if (strcmp(state, "queued") && strcmp(st, "load"))
				return 0;
		}
		if (in == n)
			return 1;
	}
	return 0;
}

/* How the daemon's log says seed's trace ended: 1 stopped (no job waited
 * for it any more), 2 cached, 0 no line (yet). */
static int trace_end(struct daemon *d, int seed)
{
	char line[2048], key[48];
	int r = 0;
	snprintf(key, sizeof(key), " seed=%d ", seed);
	FILE *f = fopen(d->log, "r");
	while (f && fgets(line, sizeof(line), f))
		if (strstr(line, "\"vpls traced\"") && strstr(line, key))
			r = strstr(line, "result=stopped") ? 1 : strstr(line, "result=cached") ? 2 : r;
	if (f)
		fclose(f);
	return r;
}

static double cache_misses(struct daemon *d)
{
	struct resp r;
	if (http(d->port, "GET", "/metrics", NULL, 0, NULL, 10, &r))
		return -1;
	double m = metric(r.body, "lumatrix_vpl_cache_misses_total ");
	resp_free(&r);
	return m;
}

/* The CLI's image of VJOB at seed and whether job id's is the same. */
static int equals_cli(struct daemon *d, const char *id, int seed, char *why, size_t whylen)
{
	char args[256];
	snprintf(args, sizeof(args), VCLI, seed);
	struct lm_image *ref = cli_image(args, why, whylen);
	int same = ref && job_equals(d, id, ref, why, whylen);
	lm_image_free(ref);
	return same;
}

/* One job alone, cancelled while its 1M VPLs are traced: it ends
 * cancelled in the vpls stage with its progress below the stage's end
 * (0.02: not every VPL was traced), the trace stops (no trace runs, no
 * set is cached: nothing cut short is kept), and the same job submitted
 * again traces the set anew and renders the CLI's image. */
LM_TEST(daemon_cancel_in_vpls)
{
	struct daemon d;
	char id[1][32], why[512] = "", state[32], job[512];
	int seen = 0, seed = 0, cached = 0;
	LM_CHECK(daemon_start(&d, "--job-threads", "2", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	for (int attempt = 0; attempt < 3 && !seen; attempt++) {
		seed = 21 + 100 * attempt;
		snprintf(job, sizeof(job), VJOB, seed);
		LM_CHECK(post_job(&d, job, id[0], sizeof(id[0])) == 202, "POST");
		seen = all_in_vpls(&d, id, 1);
		LM_CHECK(cancel_job(&d, id[0]) == 0, "DELETE");
		wait_job(&d, id[0], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "cancelled"), "job ended %s", state);
		int gb, sets, traces;
		double p = final_progress(&d, id[0], "gbuffer", &gb);
		wait_no_trace(&d, 60, &sets, &traces);
		int end = trace_end(&d, seed);
		LM_NOTE("try %d: %s the vpls stage; cancelled at progress %.5f (vpls end 0.02)%s; "
			"the trace %s", attempt, seen ? "seen in" : "missed", p,
			gb ? ", after entering gbuffer" : "",
			end == 1 ? "stopped" : end == 2 ? "ended and was cached" : "not logged");
		if (seen)
			LM_CHECK(!gb && p > 0 && p < 0.02, "the cancel was not taken in vpls: progress "
				 "%.5f%s", p, gb ? ", the job entered gbuffer" : "");
		/* Missed: the trace ended before the DELETE (an idle machine), or
		 * the DELETE came during its last batch, which then ends and is
		 * kept, whole: again with another seed. */
		if (!seen || end != 1) {
			cached += end == 2;
			seen = 0;
			continue;
		}
		LM_CHECK(traces == 0 && sets == cached, "after the cancel cornell lists %d VPL "
			 "traces running and %d sets cached (want 0 and %d: the trace stopped, not "
			 "kept)", traces, sets, cached);
	}
	LM_CHECK(seen, "never saw the job in its vpls stage in 3 tries");
	/* the next job asking for the set traces it again, in full */
	double miss0 = cache_misses(&d);
	LM_CHECK(post_job(&d, job, id[0], sizeof(id[0])) == 202, "POST again");
	wait_job(&d, id[0], 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job after the cancel ended %s", state);
	LM_CHECK(cache_misses(&d) == miss0 + 1, "VPL cache misses %g -> %g: the job after the "
		 "cancel did not trace anew", miss0, cache_misses(&d));
	LM_CHECK(equals_cli(&d, id[0], seed, why, sizeof(why)), "%s", why);
	daemon_stop(&d, 10);
}

/* Two jobs wait for one VPL trace; the one whose thread started it is
 * cancelled: it ends cancelled at once in vpls, while the trace goes on
 * for the other, which renders the CLI's image; the set is then cached. */
LM_TEST(daemon_cancel_vpls_shared_trace)
{
	struct daemon d;
	char id[2][32], why[512] = "", state[32], job[512];
	int seen = 0, seed = 0;
	LM_CHECK(daemon_start(&d, "--job-threads", "2", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	for (int attempt = 0; attempt < 3 && !seen; attempt++) {
		seed = 22 + 100 * attempt;
		snprintf(job, sizeof(job), VJOB, seed);
		for (int k = 0; k < 2; k++)
			LM_CHECK(post_job(&d, job, id[k], sizeof(id[k])) == 202, "POST %d", k);
		seen = all_in_vpls(&d, id, 2);
		LM_CHECK(cancel_job(&d, id[0]) == 0, "DELETE");
		wait_job(&d, id[0], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "cancelled"), "the cancelled job ended %s", state);
		int gb;
		double p = final_progress(&d, id[0], "gbuffer", &gb);
		char st[32], st2[32];
		job_stage(&d, id[1], st, st2);
		LM_NOTE("try %d: both %s in vpls; the cancelled one ended at progress %.5f%s, the "
			"other is %s in %s", attempt, seen ? "seen" : "not seen", p,
			gb ? " after entering gbuffer" : "", st2, st);
		if (seen)
			LM_CHECK(!gb && p > 0 && p < 0.02, "the cancel was not taken in vpls "
				 "(progress %.5f%s)", p, gb ? ", it entered gbuffer" : "");
		wait_job(&d, id[1], 120, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "the job still waiting ended %s", state);
	}
	LM_CHECK(seen, "never saw both jobs in their vpls stage in 3 tries");
	LM_CHECK(equals_cli(&d, id[1], seed, why, sizeof(why)), "%s", why);
	int sets, traces;
	wait_no_trace(&d, 60, &sets, &traces);
	LM_CHECK(sets >= 1 && traces == 0, "cornell lists %d VPL sets, %d traces", sets, traces);
	daemon_stop(&d, 10);
}

/* A 2048x2048 spp 4 job cancelled while its G-buffer is made: it ends
 * cancelled in gbuffer (never entering oracle_setup) with its progress
 * inside the stage (0.02 .. 0.03: part of the camera rays traced). */
LM_TEST(daemon_cancel_in_gbuffer)
{
	struct daemon d;
	char id[32], state[32], st[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":2048,"
			      "\"height\":2048,\"spp\":4,\"vpls\":1000,\"rows\":20,\"columns\":40,"
			      "\"visibility\":\"raytrace\"}", id, sizeof(id)) == 202, "POST");
	int seen = 0;
	for (double t0 = now_s(); now_s() - t0 < 120 && !seen; usleep(5000)) {
		job_stage(&d, id, st, state);
		seen = !strcmp(st, "gbuffer");
		LM_CHECK(!strcmp(state, "running") || !strcmp(state, "queued"),
			 "the job ended (%s) before it was cancelled", state);
	}
	LM_CHECK(seen, "never saw the gbuffer stage");
	LM_CHECK(cancel_job(&d, id) == 0, "DELETE");
	wait_job(&d, id, 120, state, sizeof(state));
	int oracle, gb;
	double p = final_progress(&d, id, "oracle_setup", &oracle);
	final_progress(&d, id, "gbuffer", &gb);
	LM_NOTE("cancelled in gbuffer at progress %.5f (its rays %.0f %% done)%s", p,
		100 * (p - 0.02) / 0.01, oracle ? ", after entering oracle_setup" : "");
	LM_CHECK(!strcmp(state, "cancelled"), "job ended %s", state);
	LM_CHECK(gb && !oracle && p > 0.02 && p < 0.03, "the cancel was not taken in gbuffer: "
		 "progress %.5f%s", p, oracle ? ", the job entered oracle_setup" : "");
	daemon_stop(&d, 10);
}
