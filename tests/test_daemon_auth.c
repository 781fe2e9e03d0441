/* test_daemon_auth.c -- lumatrixd end to end: access control (--token-file,
 * auth.h): every route with no token, a read token and a submit token, and
 * the refusal to serve a public address without tokens. The daemon and the
 * HTTP client: daemon_client.h. */
#include "daemon_client.h"

/* The routes http.c's header comment lists ("GET /path" ...), read from
 * the source so that a route added there is walked here too.  Returns the
 * count; {id} becomes job, and a scene {id} u-none. */
static int route_table(const char *job, char methods[][8], char paths[][128], int max)
{
	char file[1024], line[512];
	int n = 0;
	snprintf(file, sizeof(file), "%s/server/http.c", lm_test_srcdir());
	FILE *f = fopen(file, "r");
	if (!f)
		return -1;
	while (n < max && fgets(line, sizeof(line), f)) {
		char m[8], p[100];
		if (!strncmp(line, " */", 3))
			break;
		if (sscanf(line, " * %7s %99s", m, p) != 2 ||
		    (strcmp(m, "GET") && strcmp(m, "POST") && strcmp(m, "DELETE")))
			continue;
		p[strcspn(p, "[,")] = 0;
		char *id = strstr(p, "{id}");
		if (id) {
			*id = 0;
			snprintf(paths[n], 128, "%s%s%s", p, strstr(p, "scenes") ? "u-none" : job,
				 id + 4);
		} else if (!strcmp(p, "/NAME.js")) {
			snprintf(paths[n], 128, "/app.js");
		} else {
			snprintf(paths[n], 128, "%s", p);
		}
		snprintf(methods[n], 8, "%s", m);
		n++;
	}
	fclose(f);
	return n;
}

/* Lines of the log at path that hold needle; -1 when unreadable. */
static int log_count(const char *path, const char *needle)
{
	size_t ll;
	char err[256];
	char *log = lm_read_file(path, &ll, err, sizeof(err));
	if (!log)
		return -1;
	int n = 0;
	for (char *p = log; (p = strstr(p, needle)) != NULL; p += strlen(needle))
		n++;
	free(log);
	return n;
}

LM_TEST(daemon_tokens_every_route)
{
	struct daemon d;
	struct resp r;
	char tokens[1024], mlisten[64], id[32], path[256];
	char methods[40][8], paths[40][128];
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "# who may call\nalice submit " TOK_ALICE "\n"
			    "  # dashboards\nbob read " TOK_BOB "\n") == 0, "write %s", tokens);
	int mport = lm_test_free_port();
	snprintf(mlisten, sizeof(mlisten), "127.0.0.1:%d", mport);
	LM_CHECK(daemon_start(&d, "--token-file", tokens, "--metrics-listen", mlisten,
			      "--log-level", "debug", NULL) == 0,
		 "daemon did not start (see %s)", d.log);

	const char *alice = "Authorization: Bearer " TOK_ALICE "\r\n";
	const char *bob = "Authorization: Bearer " TOK_BOB "\r\n";
	const char *job = "{" SMALL_RT "}";
	LM_CHECK(http(d.port, "POST", "/v1/jobs", job, strlen(job), alice, 10, &r) == 0 &&
			 r.status == 202, "POST with a submit token: %d %s", r.status, r.body);
	snprintf(id, sizeof(id), "%s", header(&r, "Location") + 9);
	resp_free(&r);

	int n = route_table(id, methods, paths, 40);
	LM_CHECK(n >= 15, "only %d routes read from http.c", n);
	const char *creds[] = { NULL, "Authorization: Bearer wrong-0123456789abcdef\r\n",
				"Authorization: Basic YTpi\r\n",
				"Authorization: Bearer " TOK_ALICE "x\r\n" };
	for (int i = 0; i < n; i++) {
		int open = !strcmp(paths[i], "/healthz") || !strcmp(paths[i], "/") ||
			   !strcmp(paths[i], "/app.js");
		for (int c = 0; c < 4; c++) {
			LM_CHECK(http(d.port, methods[i], paths[i], NULL, 0, creds[c], 10, &r) == 0,
				 "%s %s: no answer", methods[i], paths[i]);
			if (open) {
				LM_CHECK(r.status == 200, "%s %s (credentials %d): %d", methods[i],
					 paths[i], c, r.status);
			} else {
				const char *w = header(&r, "WWW-Authenticate");
				LM_CHECK(r.status == 401 && w && !strncmp(w, "Bearer", 6),
					 "%s %s (credentials %d): %d, WWW-Authenticate %s", methods[i],
					 paths[i], c, r.status, w ? w : "(none)");
			}
			resp_free(&r);
		}
		/* a read token reads, and nothing else */
		LM_CHECK(http(d.port, methods[i], paths[i], NULL, 0, bob, 10, &r) == 0, "no answer");
		int reads = !strcmp(methods[i], "GET");
		LM_CHECK(reads ? r.status != 401 && r.status != 403 : r.status == 403,
			 "%s %s with a read token: %d %s", methods[i], paths[i], r.status, r.body);
		resp_free(&r);
	}
	LM_NOTE("%d routes walked: 401 without a valid token, 403 for a read token's writes", n);

	/* what an EventSource or <img> loads takes ?access_token=, nothing else does */
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(50000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, bob, 10, &r) == 0 && r.status == 200,
			 "GET the job with a read token: %d", r.status);
		int done = strstr(r.body, "\"state\":\"done\"") != NULL;
		resp_free(&r);
		if (done)
			break;
	}
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 is_png(&r), "image.png?access_token=: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/events?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "event: end"), "events?access_token=: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 401,
		 "the job document took ?access_token=: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, alice, 10, &r) == 0 && r.status == 200,
		 "DELETE with a submit token: %d %s", r.status, r.body);
	resp_free(&r);

	/* lumatrix jobs sends $LUMATRIX_TOKEN */
	char cli[2048];
	snprintf(cli, sizeof(cli), "LUMATRIX_TOKEN=%s %s/lumatrix jobs --server http://127.0.0.1:%d "
		 ">/dev/null 2>&1", TOK_BOB, lm_test_builddir(), d.port);
	int with = system(cli);
	snprintf(cli, sizeof(cli), "env -u LUMATRIX_TOKEN %s/lumatrix jobs --server "
		 "http://127.0.0.1:%d >/dev/null 2>&1", lm_test_builddir(), d.port);
	int without = system(cli);
	LM_CHECK(with == 0 && without != 0, "lumatrix jobs: %d with $LUMATRIX_TOKEN, %d without",
		 with, without);

	/* --metrics-listen: /metrics open there, nothing else served */
	LM_CHECK(http(mport, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "lumatrix_"), "/metrics on --metrics-listen: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(mport, "GET", "/v1/jobs", NULL, 0, NULL, 10, &r) == 0 && r.status == 404,
		 "/v1/jobs on --metrics-listen: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");

	/* the log names tokens, never shows them */
	size_t ll;
	char err[256];
	char *log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log, "%s", err);
	int leaked = strstr(log, "0123456789abcdef") != NULL;
	int named = strstr(log, "token=alice") && strstr(log, "token=bob");
	free(log);
	LM_CHECK(!leaked, "a token reached the log %s", d.log);
	LM_CHECK(named, "the log does not name the tokens (%s)", d.log);
}

LM_TEST(daemon_refuses_public_listen)
{
	struct daemon d;
	char tokens[1024];
	size_t ll;
	char err[256], *log;
	LM_CHECK(daemon_start_on(&d, "0.0.0.0", NULL) != 0, "served 0.0.0.0 without tokens");
	log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log && strstr(log, "not a loopback address") && strstr(log, "--insecure"),
		 "no reason given: %s", log ? log : err);
	free(log);

	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\nbob reads " TOK_BOB "\n") == 0,
		 "write");
	LM_CHECK(daemon_start(&d, "--token-file", tokens, NULL) != 0, "bad token file accepted");
	log = lm_read_file(d.log, &ll, err, sizeof(err));
	LM_CHECK(log && strstr(log, ":2: the scope (second field) is neither submit nor read"),
		 "error: %s", log ? log : err);
	LM_CHECK(!strstr(log, "0123456789abcdef") && !strstr(log, "reads"),
		 "the error shows a field: %s", log);
	free(log);

	/* an open door is said once, as a warning */
	LM_CHECK(daemon_start_on(&d, "0.0.0.0", "--insecure", NULL) == 0,
		 "--insecure did not start (see %s)", d.log);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	LM_CHECK(log_count(d.log, "level=warn msg=\"serving without access control") == 1,
		 "--insecure: not one warning line (see %s)", d.log);
	char mlisten[64];
	snprintf(mlisten, sizeof(mlisten), "0.0.0.0:%d", lm_test_free_port());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\n") == 0, "write");
	LM_CHECK(daemon_start(&d, "--token-file", tokens, "--metrics-listen", mlisten, NULL) == 0,
		 "--metrics-listen %s did not start (see %s)", mlisten, d.log);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	LM_CHECK(log_count(d.log, "level=warn msg=\"metrics on a public address") == 1,
		 "--metrics-listen %s: not one warning line (see %s)", mlisten, d.log);
	LM_CHECK(log_count(d.log, "serving without access control") == 0,
		 "a warning about --insecure without it (see %s)", d.log);
	/* and none at all for a loopback daemon with tokens and a loopback
	 * metrics address */
	snprintf(mlisten, sizeof(mlisten), "127.0.0.1:%d", lm_test_free_port());
	LM_CHECK(daemon_start(&d, "--token-file", tokens, "--metrics-listen", mlisten, NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	LM_CHECK(log_count(d.log, "serving without access control") == 0 &&
			 log_count(d.log, "metrics on a public address") == 0,
		 "an open-door warning on a closed daemon (see %s)", d.log);
}

/* Two Authorization headers: which one counts is not defined (a proxy may
 * check the first and the daemon read the other), so neither does: 400. */
LM_TEST(daemon_tokens_two_authorization_headers)
{
	struct daemon d;
	struct resp r;
	char tokens[1024];
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\nbob read " TOK_BOB "\n") == 0,
		 "write %s", tokens);
	LM_CHECK(daemon_start(&d, "--token-file", tokens, NULL) == 0, "daemon did not start");
	const char *both[] = { "Authorization: Bearer " TOK_BOB "\r\nAuthorization: Bearer " TOK_ALICE
			       "\r\n",
			       "Authorization: Bearer " TOK_ALICE "\r\nauthorization: Bearer " TOK_ALICE
			       "\r\n" };
	const char *job = "{" SMALL_RT "}";
	for (int k = 0; k < 2; k++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", job, strlen(job), both[k], 10, &r) == 0,
			 "no answer");
		LM_CHECK(r.status == 400 && strstr(r.body, "more than one Authorization header"),
			 "two Authorization headers (%d): %d %s", k, r.status, r.body);
		resp_free(&r);
	}
	LM_CHECK(http(d.port, "GET", "/v1/jobs", NULL, 0, "Authorization: Bearer " TOK_BOB "\r\n",
		      10, &r) == 0 && r.status == 200, "one Authorization header: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* An animation frame's images (frames/N/image.*) take ?access_token= as
 * the job's own images do: the console's <img> and download links load
 * them.  Other frames/ paths do not. */
LM_TEST(daemon_tokens_frames_query_token)
{
	struct daemon d;
	struct resp r;
	char tokens[1024], id[32], path[256], state[32];
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\nbob read " TOK_BOB "\n") == 0,
		 "write %s", tokens);
	LM_CHECK(daemon_start(&d, "--token-file", tokens, NULL) == 0, "daemon did not start");
	const char *alice = "Authorization: Bearer " TOK_ALICE "\r\n";
	const char *job = "{\"scene\":\"anim\",\"width\":32,\"height\":24,\"rows\":20,"
			  "\"columns\":40,\"vpls\":300,\"visibility\":\"raytrace\","
			  "\"method\":\"mrcs\",\"frame_start\":0,\"frame_end\":1}";
	LM_CHECK(http(d.port, "POST", "/v1/jobs", job, strlen(job), alice, 10, &r) == 0 &&
			 r.status == 202, "POST a frames job: %d %s", r.status, r.body);
	snprintf(id, sizeof(id), "%s", header(&r, "Location") + 9);
	resp_free(&r);
	snprintf(state, sizeof(state), "timeout");
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < 120; usleep(100000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, alice, 10, &r) == 0 && r.status == 200,
			 "GET the job: %d", r.status);
		json_t *doc = json_loadb(r.body, r.len, 0, NULL);
		const char *st = json_string_value(json_object_get(doc, "state"));
		int ended = st && strcmp(st, "queued") && strcmp(st, "running");
		if (ended)
			snprintf(state, sizeof(state), "%s", st);
		json_decref(doc);
		resp_free(&r);
		if (ended)
			break;
	}
	LM_CHECK(!strcmp(state, "done"), "the frames job ended %s", state);
	static const char *const kinds[] = { "png", "exr", "f32" };
	for (int k = 0; k < 3; k++) {
		snprintf(path, sizeof(path), "/v1/jobs/%s/frames/1/image.%s?access_token=%s", id,
			 kinds[k], TOK_BOB);
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
				 r.len > 100, "frames/1/image.%s?access_token=: %d", kinds[k], r.status);
		resp_free(&r);
		snprintf(path, sizeof(path), "/v1/jobs/%s/frames/1/image.%s", id, kinds[k]);
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 401,
			 "frames/1/image.%s without a token: %d", kinds[k], r.status);
		resp_free(&r);
	}
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/1/image.png?access_token=wrong-0123456789abc",
		 id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 401,
		 "a wrong query token: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/x/image.png?access_token=%s", id, TOK_BOB);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 401,
		 "frames/x/ took a query token: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}
