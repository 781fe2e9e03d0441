/* test_daemon_error.c -- lumatrixd and the error estimate (issue 24): a
 * job of only a scene and a target error (small: size and VPLs) runs as
 * MRCS with passes, its document carries the estimate while it runs and
 * says what ended it; a job without passes has a null estimate.  The
 * daemon and the HTTP client: daemon_client.h. */
#include "daemon_client.h"

LM_TEST(daemon_job_with_a_target_error)
{
	struct daemon d;
	char id[32], ref[32], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	const char *job = "{\"scene\": \"cornell\", \"target_error\": 0.01, \"width\": 32, "
			  "\"height\": 32, \"vpls\": 2000, \"visibility\": \"raytrace\"}";
	LM_CHECK(post_job(&d, job, id, sizeof(id)) == 202, "POST %s", job);
	wait_job(&d, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);
	json_t *j = get_job(&d, id);
	LM_CHECK(j, "GET job %s", id);
	json_t *p = json_object_get(j, "params");
	const char *m = json_string_value(json_object_get(p, "method"));
	double est = json_number_value(json_object_get(j, "estimated_error"));
	const char *by = json_string_value(json_object_get(j, "stopped_by"));
	json_int_t passes = json_integer_value(json_object_get(json_object_get(j, "counts"), "passes"));
	LM_NOTE("scene + target 1 %%: %s %lld+%lld, %lld passes, estimate %.4f, ended by %s",
		m ? m : "?", (long long)json_integer_value(json_object_get(p, "rows")),
		(long long)json_integer_value(json_object_get(p, "columns")), (long long)passes, est,
		by ? by : "?");
	LM_CHECK(m && !strcmp(m, "mrcs"), "method %s", m ? m : "(none)");
	LM_CHECK(json_number_value(json_object_get(p, "target_error")) == 0.01, "target in params");
	LM_CHECK(json_is_number(json_object_get(j, "estimated_error")) && est > 0 && est < 0.01,
		 "estimated_error %g", est);
	LM_CHECK(by && !strcmp(by, "target_error") && passes >= 4, "%lld passes, ended by %s",
		 (long long)passes, by ? by : "(none)");
	json_decref(j);
	/* a reference job: no passes, no estimate */
	const char *rj = "{\"scene\": \"cornell\", \"method\": \"reference\", \"width\": 8, "
			 "\"height\": 8, \"vpls\": 100, "
			 "\"visibility\": \"raytrace\"}";
	LM_CHECK(post_job(&d, rj, ref, sizeof(ref)) == 202, "POST %s", rj);
	wait_job(&d, ref, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", ref, state);
	j = get_job(&d, ref);
	LM_CHECK(j && json_is_null(json_object_get(j, "estimated_error")) &&
			 !json_object_get(j, "stopped_by"),
		 "reference job: estimate or stopped_by present");
	json_decref(j);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}
