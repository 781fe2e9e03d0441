/* test_daemon_bookkeeping.c -- lumatrixd end to end: what a job's document
 * and /metrics say (issue 18): the parameters a queued job will run with,
 * stage clocks that only grow, the time limit, clustering progress and
 * cancel, visibility "auto" and the default light. The daemon and the HTTP
 * client: daemon_client.h. */
#include "daemon_client.h"

/* A queued job shows the defaults it will run with (and the scene's dmin
 * once the scene has been loaded); the VPL stage's metric adds up what
 * the jobs report. */
LM_TEST(daemon_queued_params_and_vpl_metric)
{
	struct daemon d;
	struct resp r;
	char id[32], id2[32], id3[32], state[32];
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job ended %s", state);
	json_t *j = get_job(&d, id);
	double vpls = json_real_value(json_object_get(json_object_get(j, "seconds"), "vpls"));
	json_decref(j);
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	double m = metric(r.body, "lumatrix_stage_seconds_sum{stage=\"vpls\"} ");
	resp_free(&r);
	LM_NOTE("vpls: job %.4f s, metric %.4f s", vpls, m);
	LM_CHECK(vpls > 0 && fabs(m - vpls) < 1e-5, "vpls metric %.6f, job says %.6f", m, vpls);

	/* one job thread: the second job waits behind the first */
	LM_CHECK(post_job(&d, "{" LONG_SM "}", id2, sizeof(id2)) == 202, "POST long");
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"vpls\":2000}", id3,
			  sizeof(id3)) == 202, "POST queued");
	j = get_job(&d, id3);
	json_t *p = json_object_get(j, "params");
	LM_CHECK(!strcmp(json_string_value(json_object_get(j, "state")), "queued"),
		 "the second job is not queued");
	static const struct { const char *k; long long v; } want[] = {
		{ "rows", 300 }, { "columns", 900 }, { "passes", 1 }, { "cube_size", 512 },
		{ "width", 512 }, { "height", 512 }, { "vpls", 2000 }, { "seed", 1 }
	};
	for (size_t k = 0; k < sizeof(want) / sizeof(want[0]); k++)
		LM_CHECK(json_integer_value(json_object_get(p, want[k].k)) == want[k].v,
			 "queued job's %s is %lld, not %lld", want[k].k,
			 json_integer_value(json_object_get(p, want[k].k)), want[k].v);
	double dmin = json_real_value(json_object_get(p, "dmin"));
	json_decref(j);
	snprintf(state, sizeof(state), "/v1/jobs/%s", id3);
	LM_CHECK(http(d.port, "DELETE", state, NULL, 0, NULL, 10, &r) == 0, "cancel");
	resp_free(&r);
	snprintf(state, sizeof(state), "/v1/jobs/%s", id2);
	LM_CHECK(http(d.port, "DELETE", state, NULL, 0, NULL, 10, &r) == 0, "cancel");
	resp_free(&r);
	/* cornell was loaded by the first job: its dmin is known at submission,
	 * and is the one the job renders with */
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	j = get_job(&d, id);
	double dmin_run = json_real_value(json_object_get(json_object_get(j, "params"), "dmin"));
	json_decref(j);
	LM_CHECK(dmin > 0 && fabs(dmin - dmin_run) < 1e-7, "queued dmin %g, rendered with %g", dmin,
		 dmin_run);
	daemon_stop(&d, 10);
}

/* Every stage's time only grows from poll to poll, the final document
 * included (it used to switch to another measure at the end). */
LM_TEST(daemon_stage_seconds_only_grow)
{
	struct daemon d;
	char id[32];
	const char *jobs[] = { "{" SMALL_SM "}", "{" SMALL_RT "}" };
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (size_t k = 0; k < 2; k++) {
		json_t *last = NULL;
		int polls = 0, fin = 0;
		LM_CHECK(post_job(&d, jobs[k], id, sizeof(id)) == 202, "POST");
		for (double t0 = now_s(); !fin && now_s() - t0 < 60; usleep(5000)) {
			json_t *j = get_job(&d, id);
			if (!j)
				continue;
			const char *st = json_string_value(json_object_get(j, "state"));
			fin = st && strcmp(st, "queued") && strcmp(st, "running");
			json_t *sec = json_object_get(j, "seconds"), *v;
			const char *key;
			polls++;
			json_object_foreach(json_object_get(last, "seconds"), key, v) {
				if (!strcmp(key, "queued"))
					continue;
				double a = json_real_value(v), b = json_real_value(json_object_get(sec, key));
				if (b < a - 1e-9) {
					json_decref(last);
					json_decref(j);
					LM_CHECK(0, "%s: %s fell from %.4f to %.4f s (%s)", jobs[k], key, a,
						 b, fin ? "final" : "running");
				}
			}
			json_decref(last);
			last = j;
		}
		LM_CHECK(fin && !strcmp(json_string_value(json_object_get(last, "state")), "done"),
			 "%s did not finish", jobs[k]);
		json_t *sec = json_object_get(last, "seconds");
		LM_CHECK(json_real_value(json_object_get(sec, "gbuffer")) > 0 &&
				 json_real_value(json_object_get(sec, "columns")) > 0,
			 "%s: final seconds lack gbuffer or columns", jobs[k]);
		LM_NOTE("%s: %d polls, final gbuffer %.3f oracle_setup %.3f columns %.3f s", jobs[k],
			polls, json_real_value(json_object_get(sec, "gbuffer")),
			json_real_value(json_object_get(sec, "oracle_setup")),
			json_real_value(json_object_get(sec, "columns")));
		json_decref(last);
	}
	daemon_stop(&d, 10);
}

/* time_limit counts from the job's start and a pass starts only if it
 * fits at the pace so far: a job with cheap passes ends close to the
 * limit, and says by how much it missed it. */
LM_TEST(daemon_time_limit_kept)
{
	struct daemon d;
	char id[32], state[32];
	const double limit = 1.5;
	char job[512];
	snprintf(job, sizeof(job),
		 "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
		 "\"vpls\":2000,\"rows\":50,\"columns\":100,\"visibility\":\"raytrace\","
		 "\"time_limit\":%g}", limit);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	/* the first job loads the scene; both count */
	for (int k = 0; k < 2; k++) {
		LM_CHECK(post_job(&d, job, id, sizeof(id)) == 202, "POST");
		wait_job(&d, id, 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "job ended %s", state);
		json_t *j = get_job(&d, id), *sec = json_object_get(j, "seconds");
		double running = json_real_value(json_object_get(sec, "running"));
		double cols = json_real_value(json_object_get(sec, "columns"));
		json_t *over = json_object_get(sec, "time_limit_overshoot");
		long long passes = json_integer_value(json_object_get(json_object_get(j, "counts"),
								       "passes"));
		double per = passes ? cols / passes : 0;
		json_decref(j);
		LM_NOTE("time_limit %.1f s: ran %.3f s, %lld passes of %.3f s, overshoot %.3f s", limit,
			running, passes, per, over ? json_real_value(over) : NAN);
		LM_CHECK(over, "no time_limit_overshoot in the job's seconds");
		LM_CHECK(passes >= 2, "only %lld passes", passes);
		/* ends before the limit plus one pass's time (noise) and the
		 * final encode's margin */
		LM_CHECK(running < limit + per + 0.1, "ran %.3f s for a %.1f s limit (passes of %.3f s)",
			 running, limit, per);
		LM_CHECK(running > limit - 2 * per - 0.1, "stopped early: %.3f s", running);
	}
	daemon_stop(&d, 10);
}

/* Clustering reports progress and hears a cancel (cluster.h's poll): the
 * job's progress moves while it clusters, and a DELETE then ends the job
 * within a second (it used to wait for the whole clustering). */
LM_TEST(daemon_clustering_progress_and_cancel)
{
	struct daemon d;
	struct resp r;
	char id[32], path[96], state[32];
	double seen[64];
	int nseen = 0;
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
			      "\"vpls\":100000,\"rows\":100,\"columns\":900,\"visibility\":\"raytrace\"}",
			  id, sizeof(id)) == 202, "POST");
	double t_clu = 0;
	for (double t0 = now_s(); now_s() - t0 < 120; usleep(30000)) {
		json_t *j = get_job(&d, id);
		const char *st = json_string_value(json_object_get(j, "stage"));
		const char *s = json_string_value(json_object_get(j, "state"));
		double pr = json_real_value(json_object_get(j, "progress"));
		int clu = st && !strcmp(st, "clustering"), fin = s && strcmp(s, "running") &&
								  strcmp(s, "queued");
		json_decref(j);
		LM_CHECK(!fin, "the job ended (%s) before it was cancelled", s);
		if (!clu)
			continue;
		if (!t_clu)
			t_clu = now_s();
		if (nseen < 64 && (!nseen || pr != seen[nseen - 1]))
			seen[nseen++] = pr;
		if (nseen >= 3 && now_s() - t_clu > 0.5)
			break;
	}
	LM_CHECK(t_clu > 0, "never saw the clustering stage");
	LM_NOTE("progress during clustering: %d values, %.3f .. %.3f", nseen, seen[0],
		seen[nseen - 1]);
	LM_CHECK(nseen >= 3 && seen[nseen - 1] > seen[0], "progress frozen at %.3f while clustering",
		 seen[0]);
	double t0 = now_s();
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "DELETE");
	resp_free(&r);
	wait_job(&d, id, 60, state, sizeof(state));
	double dt = now_s() - t0;
	/* where the cancel found it: the stages the job spent time in (a
	 * stage read after the DELETE races the cancel itself) */
	json_t *j = get_job(&d, id), *sec = json_object_get(j, "seconds");
	int still = json_object_get(sec, "clustering") && !json_object_get(sec, "columns");
	json_decref(j);
	LM_NOTE("cancelled during clustering: ended %.3f s after DELETE", dt);
	LM_CHECK(still, "the job had left the clustering when the DELETE came");
	LM_CHECK(!strcmp(state, "cancelled"), "job ended %s", state);
	LM_CHECK(dt < 1.0, "cancel during clustering took %.2f s", dt);
	daemon_stop(&d, 10);
}

/* Issue 18: visibility "auto" is the default; /healthz and the job say
 * what it chose and why; a scene with no light gets the default sky and
 * sun ("default_light": true in the job), or fails in words with
 * "default_light": false. */
LM_TEST(daemon_visibility_auto_and_default_light)
{
	struct daemon d;
	struct resp r;
	char id[32], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "GET", "/healthz", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "healthz");
	json_t *h = json_loadb(r.body, r.len, 0, NULL);
	resp_free(&r);
	const char *chosen = json_string_value(json_object_get(json_object_get(h, "visibility_auto"), "chosen"));
	const char *why = json_string_value(json_object_get(json_object_get(h, "visibility_auto"), "why"));
	LM_CHECK(chosen && why && (!strcmp(chosen, "raytrace") || !strcmp(chosen, "shadowmap")) &&
			 !strncmp(why, chosen, strlen(chosen)),
		 "healthz visibility_auto: %s / %s", chosen ? chosen : "-", why ? why : "-");
	LM_NOTE("auto here: %s", why);
	char want[32];
	snprintf(want, sizeof(want), "%s", chosen);
	json_decref(h);

	static const char job[] = "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":32,"
				  "\"height\":32,\"vpls\":500,\"rows\":20,\"columns\":40,"
				  "\"cube_size\":64}";
	LM_CHECK(post_job(&d, job, id, sizeof(id)) == 202, "submit");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);
	json_t *j = get_job(&d, id);
	const char *vis = json_string_value(json_object_get(json_object_get(j, "params"), "visibility"));
	const char *jwhy = json_string_value(json_object_get(j, "visibility_why"));
	LM_CHECK(vis && !strcmp(vis, want) && jwhy && !strncmp(jwhy, want, strlen(want)),
		 "job visibility %s (%s), healthz %s", vis ? vis : "-", jwhy ? jwhy : "-", want);
	LM_CHECK(!json_object_get(j, "default_light"), "cornell got the default light");
	json_decref(j);

	/* an unlit upload: lit by default, or refused */
	size_t len = 0;
	char *glb = lm_read_file("/usr/share/assimp/models/glTF2/BoxTextured-glTF-Binary/BoxTextured.glb",
				 &len, NULL, 0);
	LM_CHECK(glb, "BoxTextured.glb (package assimp-testmodels)");
	int ok = http(d.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
		 r.status == 201;
	free(glb);
	json_t *up = ok ? json_loadb(r.body, r.len, 0, NULL) : NULL;
	resp_free(&r);
	LM_CHECK(up, "upload");
	char body[512], sid[64];
	snprintf(sid, sizeof(sid), "%s", json_string_value(json_object_get(up, "id")));
	json_decref(up);
	for (int off = 0; off < 2; off++) {
		snprintf(body, sizeof(body),
			 "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":16,\"height\":16,"
			 "\"vpls\":500,\"rows\":20,\"columns\":40%s}",
			 sid, off ? ",\"default_light\":false" : "");
		LM_CHECK(post_job(&d, body, id, sizeof(id)) == 202, "submit %s", body);
		wait_job(&d, id, 60, state, sizeof(state));
		j = get_job(&d, id);
		const char *e = json_string_value(json_object_get(j, "error"));
		if (!off)
			LM_CHECK(!strcmp(state, "done") && json_is_true(json_object_get(j, "default_light")),
				 "default light: %s, %s", state, e ? e : "");
		else
			LM_CHECK(!strcmp(state, "failed") && e && strstr(e, LM_NO_LIGHT_MESSAGE) &&
					 json_is_false(json_object_get(json_object_get(j, "params"),
								      "default_light")),
				 "no default light: %s, %s", state, e ? e : "");
		json_decref(j);
	}
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* The tests' metric(): the sample line, not the # HELP line that names
 * the metric first, nor a longer metric's name that starts with it. */
LM_TEST(daemon_client_metric_reads_samples)
{
	const char *body = "# HELP x_total Things x_total counted 9.\n# TYPE x_total counter\n"
			   "x_total_bytes 7\nx_total 3\ny{a=\"b\"} 2.5\n";
	LM_CHECK(metric(body, "x_total") == 3 && metric(body, "\nx_total") == 3,
		 "x_total read as %g / %g", metric(body, "x_total"), metric(body, "\nx_total"));
	LM_CHECK(metric(body, "x_total_bytes ") == 7, "x_total_bytes %g", metric(body, "x_total_bytes "));
	LM_CHECK(metric(body, "y{a=\"b\"} ") == 2.5, "y %g", metric(body, "y{a=\"b\"} "));
	LM_CHECK(metric(body, "z") == -1 && metric(body, "x_tot") == -1, "absent metrics found");
}

/* A cancel is taken inside oracle_setup (job.h's lmi_job_poll between the
 * oracle's steps and the pixel buffers, each touching the whole image's
 * memory): a 2048x2048 job cancelled there ends cancelled without
 * entering its rows (it used to finish the whole stage, allocate its
 * buffers and only stop at the rows' first report: 12-24 s at 4096^2).
 * Asserted on the stages it spent time in, not on timings. */
LM_TEST(daemon_cancel_in_oracle_setup)
{
	struct daemon d;
	struct resp r;
	char id[32], path[96], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":2048,"
			      "\"height\":2048,\"spp\":1,\"vpls\":1000,\"rows\":20,\"columns\":40,"
			      "\"visibility\":\"raytrace\"}", id, sizeof(id)) == 202, "POST");
	int seen = 0;
	for (double t0 = now_s(); now_s() - t0 < 120 && !seen; usleep(10000)) {
		json_t *j = get_job(&d, id);
		const char *st = json_string_value(json_object_get(j, "stage"));
		const char *s = json_string_value(json_object_get(j, "state"));
		seen = st && !strcmp(st, "oracle_setup");
		int fin = s && strcmp(s, "running") && strcmp(s, "queued");
		json_decref(j);
		LM_CHECK(!fin, "the job ended (%s) before it was cancelled", s);
	}
	LM_CHECK(seen, "never saw the oracle_setup stage");
	double t0 = now_s();
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "DELETE");
	resp_free(&r);
	wait_job(&d, id, 120, state, sizeof(state));
	double dt = now_s() - t0;
	json_t *j = get_job(&d, id), *sec = json_object_get(j, "seconds");
	double t_or = json_number_value(json_object_get(sec, "oracle_setup"));
	int rows = json_object_get(sec, "rows") != NULL;
	json_decref(j);
	LM_NOTE("cancelled in oracle_setup (%.3f s in it): ended %s %.3f s after the DELETE%s", t_or,
		state, dt, rows ? ", after entering its rows" : "");
	LM_CHECK(!strcmp(state, "cancelled"), "job ended %s", state);
	LM_CHECK(t_or > 0 && !rows, "the cancel was not taken in oracle_setup: the job went on to "
		 "its rows");
	daemon_stop(&d, 10);
}
