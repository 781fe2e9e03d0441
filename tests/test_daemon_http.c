/* test_daemon_http.c -- lumatrixd end to end: HTTP basics: the console's
 * endpoints, /metrics and /healthz, bad job bodies, the API's consistency
 * (the field named, HEAD, 405 with Allow), and replies that stay JSON
 * whatever bytes come in. The daemon and the HTTP client: daemon_client.h. */
#include "daemon_client.h"

/* What the web console reads: the served defaults, the float image, PNGs
 * at another exposure, the stats download, scene lights, the page's files. */
LM_TEST(daemon_console_endpoints)
{
	struct daemon d;
	struct resp r, e;
	char id[32], state[32], path[160], err[256];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(http(d.port, "GET", "/v1/params", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "GET /v1/params");
	json_t *pj = json_loadb(r.body, r.len, 0, NULL);
	json_t *mrcs = NULL, *ref = NULL, *v;
	size_t k;
	json_array_foreach(json_object_get(pj, "methods"), k, v) {
		const char *n = json_string_value(json_object_get(v, "name"));
		if (n && !strcmp(n, "mrcs"))
			mrcs = json_object_get(v, "params");
		if (n && !strcmp(n, "reference"))
			ref = json_object_get(v, "params");
	}
	LM_CHECK(json_array_size(json_object_get(pj, "methods")) == LM_METHOD_COUNT,
		 "methods: %s", r.body);
	LM_CHECK(mrcs && json_integer_value(json_object_get(json_object_get(mrcs, "rows"),
							     "default")) == 300 &&
			 json_integer_value(json_object_get(json_object_get(mrcs, "columns"),
							    "default")) == 900,
		 "mrcs defaults: %s", r.body);
	LM_CHECK(ref && json_object_size(ref) == 0, "reference has no parameters of its own");
	LM_CHECK(json_integer_value(json_object_get(json_object_get(json_object_get(pj, "common"),
								     "cube_size"), "default")) == 512,
		 "cube_size default: %s", r.body);
	json_t *spp = json_object_get(json_object_get(pj, "common"), "spp");
	LM_CHECK(json_integer_value(json_object_get(spp, "default")) == 4 &&
			 json_integer_value(json_object_get(spp, "max")) == LM_MAX_SPP,
		 "spp: %s", r.body);
	json_decref(pj);
	resp_free(&r);

	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.f32", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "f32");
	LM_CHECK(r.len == 64 * 64 * 12 && header(&r, "X-Image-Width") &&
			 atoi(header(&r, "X-Image-Width")) == 64,
		 "image.f32: %zu bytes", r.len);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &e) == 0 && e.status == 200, "exr");
	char exr[512];
	snprintf(exr, sizeof(exr), "%s/console.exr", lm_test_tmpdir());
	FILE *f = fopen(exr, "wb");
	LM_CHECK(f && fwrite(e.body, 1, e.len, f) == e.len && fclose(f) == 0, "write %s", exr);
	struct lm_image *img = lm_image_read_exr(exr, err, sizeof(err));
	LM_CHECK(img, "%s", err);
	LM_CHECK(!memcmp(img->rgb, r.body, r.len), "image.f32 differs from the EXR's pixels");
	lm_image_free(img);
	resp_free(&r);
	resp_free(&e);

	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && is_png(&r), "png");
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?exposure=2", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &e) == 0 && is_png(&e), "png +2");
	LM_CHECK(r.len != e.len || memcmp(r.body, e.body, r.len), "exposure=2 changed nothing");
	char tag1[256];
	snprintf(tag1, sizeof(tag1), "%s", header(&r, "ETag") ? header(&r, "ETag") : "");
	LM_CHECK(header(&e, "ETag") && strcmp(tag1, header(&e, "ETag")),
		 "same ETag at two exposures");
	resp_free(&r);
	resp_free(&e);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?exposure=x", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 400 &&
			 strstr(r.body, "\"field\":\"exposure\""), "exposure=x: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream?exposure=-1", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 memmem(r.body, r.len, "\x89PNG", 4), "stream?exposure=-1: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream?exposure=99", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 400,
		 "stream?exposure=99: %d", r.status);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/jobs/%s/stats.json", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 header(&r, "Content-Disposition") && strstr(r.body, "\"timeline\":[[") &&
			 strstr(r.body, "\"render_total\""), "stats.json: %d %s", r.status, r.body);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 &&
			 strstr(r.body, "\"emissive_triangles\":2"), "scene lights: %s", r.body);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/app.js", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(header(&r, "Content-Type"), "javascript"), "app.js: %d", r.status);
	resp_free(&r);
	/* the page's files: a CSP without inline script or style, no type
	 * sniffing, no framing */
	static const char *const page[] = { "/", "/index.html", "/app.js", "/app.css" };
	for (int i = 0; i < 4; i++) {
		LM_CHECK(http(d.port, "GET", page[i], NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
			 "%s: %d", page[i], r.status);
		const char *csp = header(&r, "Content-Security-Policy");
		LM_CHECK(csp && strstr(csp, "default-src 'none'") && strstr(csp, "script-src 'self'") &&
				 strstr(csp, "frame-ancestors 'none'") && !strstr(csp, "unsafe-inline"),
			 "%s: Content-Security-Policy %s", page[i], csp ? csp : "(none)");
		const char *nosniff = header(&r, "X-Content-Type-Options");
		LM_CHECK(nosniff && !strcmp(nosniff, "nosniff"), "%s: X-Content-Type-Options %s",
			 page[i], nosniff ? nosniff : "(none)");
		const char *xfo = header(&r, "X-Frame-Options");
		LM_CHECK(xfo && !strcmp(xfo, "DENY"), "%s: X-Frame-Options %s", page[i],
			 xfo ? xfo : "(none)");
		resp_free(&r);
	}
	LM_CHECK(http(d.port, "GET", "/..%2fMakefile.js", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404, "a name outside the web folder: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

LM_TEST(daemon_metrics_health)
{
	struct daemon d;
	struct resp r;
	char id[32], state[32];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 60, state, sizeof(state));
	/* the job reads done before its runner thread has counted it out of
	 * lumatrix_jobs_running (it trims the heap first): wait for the gauge */
	for (double t0 = now_s();; usleep(20000)) {
		LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
			 "metrics");
		if (strstr(r.body, "lumatrix_jobs_running 0") || now_s() - t0 > 10)
			break;
		resp_free(&r);
	}
	static const char *const names[] = {
		"lumatrix_jobs{state=\"done\"} 1", "lumatrix_queue_length 0",
		"lumatrix_stage_seconds_sum{stage=\"clustering\"}", "lumatrix_columns_per_second",
		"lumatrix_scene_resident_bytes", "# TYPE lumatrix_jobs gauge",
		/* mrcs takes the context twice: rows, then columns after clustering */
		"lumatrix_render_leases_total 2", "lumatrix_job_threads 2", "lumatrix_jobs_running 0"
	};
	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++)
		LM_CHECK(strstr(r.body, names[i]), "metrics lack '%s'", names[i]);
	resp_free(&r);
	/* the final version's encodings are made on the encoder pool */
	int encoded = 0;
	for (double t0 = now_s(); !encoded && now_s() - t0 < 5; usleep(50000)) {
		LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
		const char *e = strstr(r.body, "\nlumatrix_encodes_total ");
		encoded = e && atoi(e + strlen("\nlumatrix_encodes_total ")) >= 1;
		resp_free(&r);
	}
	LM_CHECK(encoded, "the encoder pool ran no task for the finished job");
	LM_CHECK(http(d.port, "GET", "/", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "<html"), "GET /: %d", r.status);
	resp_free(&r);
	daemon_stop(&d, 10);
	/* structured logs: logfmt lines with the job's id */
	FILE *f = fopen(d.log, "r");
	char line[2048];
	int found = 0;
	while (f && fgets(line, sizeof(line), f))
		found += strstr(line, "level=info msg=\"job finished\"") && strstr(line, id) &&
			 !strncmp(line, "ts=", 3);
	if (f)
		fclose(f);
	LM_CHECK(found == 1, "no structured 'job finished' log line for %s", id);
}

struct bad {
	const char *body, *field;
};

LM_TEST(daemon_bad_input)
{
	static const struct bad bads[] = {
		{ "{\"scene\":\"cornell\",", "" },                       /* malformed */
		{ "[1,2]", "" },                                          /* not an object */
		{ "{}", "scene" },                                        /* missing */
		{ "{\"scene\":\"nowhere\"}", "scene" },
		{ "{\"scene\":7}", "scene" },
		{ "{\"scene\":\"cornell\",\"colour\":1}", "colour" },     /* unknown field */
		{ "{\"scene\":\"cornell\",\"method\":\"magic\"}", "method" },
		{ "{\"scene\":\"cornell\",\"method\":3}", "method" },
		{ "{\"scene\":\"cornell\",\"rows\":0}", "rows" },
		{ "{\"scene\":\"cornell\",\"rows\":\"300\"}", "rows" },
		{ "{\"scene\":\"cornell\",\"columns\":-4}", "columns" },
		{ "{\"scene\":\"cornell\",\"columns\":1.5}", "columns" },
		{ "{\"scene\":\"cornell\",\"width\":100000}", "width" },
		{ "{\"scene\":\"cornell\",\"height\":0}", "height" },
		{ "{\"scene\":\"cornell\",\"spp\":0}", "spp" },
		{ "{\"scene\":\"cornell\",\"spp\":65}", "spp" },
		{ "{\"scene\":\"cornell\",\"spp\":2.5}", "spp" },
		{ "{\"scene\":\"cornell\",\"vpls\":1e12}", "vpls" },
		{ "{\"scene\":\"cornell\",\"dmin\":-1}", "dmin" },
		{ "{\"scene\":\"cornell\",\"visibility\":\"xray\"}", "visibility" },
		{ "{\"scene\":\"cornell\",\"seed\":null}", "seed" },
		{ "{\"scene\":\"cornell\",\"seed\":1,\"seed\":2}", "" },  /* duplicate key */
		{ "{\"scene\":\"cornell\",\"method\":\"lightslice\",\"slices\":0}", "slices" },
		{ "{\"scene\":\"cornell\",\"neighbours\":\"8\"}", "neighbours" },
		{ "{\"scene\":\"cornell\",\"method\":\"visclust\",\"shadowmaps\":-3}", "shadowmaps" },
		{ "{\"scene\":\"cornell\",\"method\":\"clustvis\",\"clusters\":2.5}", "clusters" },
		{ "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"rows\":20000,\"vpls\":100000}", "rows" },
	};
	struct daemon d;
	struct resp r;
	char id[32];
	LM_CHECK(daemon_start(&d, "--max-queued", "2", "--max-upload", "1M", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	for (size_t i = 0; i < sizeof(bads) / sizeof(bads[0]); i++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", bads[i].body, strlen(bads[i].body), NULL, 10,
			      &r) == 0, "no answer to %s", bads[i].body);
		char want[64];
		snprintf(want, sizeof(want), "\"field\":\"%s\"", bads[i].field);
		LM_CHECK(r.status == 400 && strstr(r.body, "\"error\":") &&
				 (!*bads[i].field || strstr(r.body, want)),
			 "%s -> %d %s (want 400 naming '%s')", bads[i].body, r.status, r.body,
			 bads[i].field);
		resp_free(&r);
	}
	/* a raw NUL byte is not whitespace: 400 naming it, wherever it is */
	static const char nuls[][40] = { "{\"scene\":\"cornell\"}\0", "\0{\"scene\":\"cornell\"}",
					 "{\"scene\":\0\"cornell\"}", "{\"scene\":\"corn\0ell\"}" };
	for (int i = 0; i < 4; i++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", nuls[i], 20, NULL, 10, &r) == 0, "no answer");
		LM_CHECK(r.status == 400 && strstr(r.body, "NUL byte") &&
				 strstr(r.body, "\"field\":\"body\""),
			 "a body with a NUL byte (%d) -> %d %s", i, r.status, r.body);
		resp_free(&r);
	}
	/* oversize bodies: 413, announced and chunked */
	size_t big = 200000;
	char *blob = malloc(big);
	memset(blob, ' ', big);
	LM_CHECK(http(d.port, "POST", "/v1/jobs", blob, big, NULL, 10, &r) == 0 && r.status == 413,
		 "oversize job body: %d", r.status);
	resp_free(&r);
	free(blob);
	int fd = dial(d.port, 10);
	const char *chunked = "POST /v1/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
			      "Transfer-Encoding: chunked\r\n\r\n";
	send_all(fd, chunked, strlen(chunked));
	char chunk[8200];
	memset(chunk, ' ', sizeof(chunk));
	memcpy(chunk, "2000\r\n", 6);
	memcpy(chunk + 6 + 0x2000, "\r\n", 2);
	for (int i = 0; i < 10; i++)
		send_all(fd, chunk, 6 + 0x2000 + 2);
	send_all(fd, "0\r\n\r\n", 5);
	char got[512] = "";
	ssize_t gn = recv(fd, got, sizeof(got) - 1, MSG_WAITALL);
	close(fd);
	LM_CHECK(gn > 12 && !strncmp(got + 9, "413", 3), "chunked oversize: %.40s", got);
	/* invalid .glb uploads: 422 naming the body */
	static const char *const glbs[] = { "not a glb at all", "glTF\x02\0\0\0\xff\xff\xff\x7f", "" };
	for (int i = 0; i < 3; i++) {
		size_t n = i == 1 ? 12 : strlen(glbs[i]);
		LM_CHECK(http(d.port, "POST", "/v1/scenes", glbs[i], n, NULL, 10, &r) == 0, "upload");
		LM_CHECK((r.status == 422 || r.status == 400) && strstr(r.body, "\"field\":\"body\""),
			 "bad glb %d -> %d %s", i, r.status, r.body);
		resp_free(&r);
	}
	blob = calloc(1, 2u << 20);
	LM_CHECK(http(d.port, "POST", "/v1/scenes", blob, 2u << 20, NULL, 10, &r) == 0 &&
			 r.status == 413, "oversize upload: %d", r.status);
	resp_free(&r);
	free(blob);
	/* a full queue: 429 */
	int got429 = 0;
	for (int i = 0; i < 6 && !got429; i++)
		got429 = post_job(&d, "{" HUGE_SM "}", id, sizeof(id)) == 429;
	LM_CHECK(got429, "no 429 with --max-queued 2");
	LM_CHECK(http(d.port, "GET", "/v1/jobs/j-1/nothing", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404, "unknown route: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(d.port, "PUT", "/v1/jobs", "x", 1, NULL, 10, &r) == 0 && r.status == 405,
		 "PUT: %d", r.status);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/healthz", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "healthz after bad input: %d", r.status);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly after bad input");
}

/* Bodies that are JSON but not a job name where the problem is;
 * duplicate keys name the key; HEAD answers wherever GET does, with no
 * body; 405 says what is allowed. */
LM_TEST(daemon_api_consistency)
{
	static const struct bad bads[] = {
		{ "[1]", "body" }, { "\"cornell\"", "body" }, { "7", "body" }, { "null", "body" },
		{ "true", "body" }, { "{\"\":0}", "" },
		{ "{\"scene\":\"cornell\",\"seed\":1,\"seed\":2}", "seed" },
	};
	struct daemon d;
	struct resp r, g;
	char id[64], path[160], want[64];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	for (size_t i = 0; i < sizeof(bads) / sizeof(bads[0]); i++) {
		LM_CHECK(http(d.port, "POST", "/v1/jobs", bads[i].body, strlen(bads[i].body), NULL, 10,
			      &r) == 0, "no answer to %s", bads[i].body);
		snprintf(want, sizeof(want), "\"field\":\"%s\"", bads[i].field);
		LM_CHECK(r.status == 400 && strstr(r.body, want), "%s -> %d %s (want 400 naming '%s')",
			 bads[i].body, r.status, r.body, bads[i].field);
		LM_CHECK(i != 6 || strstr(r.body, "duplicate field seed"), "duplicate: %s", r.body);
		resp_free(&r);
	}
	LM_CHECK(post_job(&d, "{" SMALL_RT "}", id, sizeof(id)) == 202, "POST");
	char state[32];
	wait_job(&d, id, 60, state, sizeof(state));
	const char *gets[] = { "/", "/healthz", "/metrics", "/v1/scenes", "/v1/jobs", "/v1/params",
			       "/v1/jobs/%s", "/v1/jobs/%s/image.png", "/v1/jobs/%s/image.exr",
			       "/v1/jobs/%s/events", "/v1/jobs/%s/stream" };
	for (size_t i = 0; i < sizeof(gets) / sizeof(gets[0]); i++) {
		snprintf(path, sizeof(path), gets[i], id);
		LM_CHECK(http(d.port, "HEAD", path, NULL, 0, NULL, 10, &r) == 0, "HEAD %s", path);
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &g) == 0, "GET %s", path);
		const char *ht = header(&r, "Content-Type");
		char htype[256];
		snprintf(htype, sizeof(htype), "%s", ht ? ht : "");
		const char *gt = header(&g, "Content-Type");
		LM_CHECK(r.status == g.status && r.status == 200 && r.len == 0 && gt &&
				 !strcmp(htype, gt), "HEAD %s: %d, %zu body bytes, %s (GET: %d, %s)",
			 path, r.status, r.len, htype, g.status, gt ? gt : "");
		resp_free(&r);
		resp_free(&g);
	}
	static const char *const nots[][3] = {
		{ "PUT", "/v1/jobs", "GET, HEAD, POST" }, { "DELETE", "/healthz", "GET, HEAD" },
		{ "POST", "/v1/jobs/%s", "GET, HEAD, DELETE" },
		{ "POST", "/v1/jobs/%s/image.png", "GET, HEAD" }, { "GET", "/v1/scenes/cornell", "DELETE" },
		{ "PATCH", "/metrics", "GET, HEAD" },
	};
	for (size_t i = 0; i < sizeof(nots) / sizeof(nots[0]); i++) {
		snprintf(path, sizeof(path), nots[i][1], id);
		LM_CHECK(http(d.port, nots[i][0], path, NULL, 0, NULL, 10, &r) == 0, "%s %s",
			 nots[i][0], path);
		const char *allow = header(&r, "Allow");
		LM_CHECK(r.status == 405 && allow && !strcmp(allow, nots[i][2]),
			 "%s %s: %d, Allow: %s", nots[i][0], path, r.status, allow ? allow : "(none)");
		resp_free(&r);
	}
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* A .glb holding only the JSON chunk json (padded with spaces); the
 * caller frees it. */
static char *glb_of_json(const char *json, size_t *len)
{
	size_t jn = strlen(json), pad = (4 - jn % 4) % 4, total = 12 + 8 + jn + pad;
	char *b = malloc(total);
	uint32_t h[5] = { 0x46546c67, 2, (uint32_t)total, (uint32_t)(jn + pad), 0x4e4f534a };
	memcpy(b, h, sizeof(h));
	memcpy(b + 20, json, jn);
	memset(b + 20 + jn, ' ', pad);
	*len = total;
	return b;
}

/* The reply is JSON whose every string is UTF-8 (jansson checks). */
static int reply_is_json(const struct resp *r)
{
	json_t *j = json_loadb(r->body, r->len, 0, NULL);
	int ok = j != NULL;
	json_decref(j);
	return ok;
}

/* Error texts that quote bytes which are not UTF-8, or cut a multibyte
 * character, still make a JSON reply (before, jansson refused the string
 * and the client got a closed connection); an upload whose name is not
 * UTF-8 is answered and listed (it used to be stored without a reply and
 * left out of the list). */
LM_TEST(daemon_utf8_errors)
{
	struct daemon d;
	struct resp r;
	char body[1024], sid[64];
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	/* 'unknown method' quotes the value cut to 60 bytes: mid-character here */
	strcpy(body, "{\"scene\":\"cornell\",\"method\":\"a");
	for (int i = 0; i < 40; i++)
		strcat(body, "\xc3\xa9");
	strcat(body, "\"}");
	static const char *const bodies[] = {
		NULL,                              /* the one above */
		"[\"\\\xf0\x9f\x8c\x80\"]",        /* JSONTestSuite n_string_escaped_emoji */
		"{\"scene\":\"\xff\xfe\"}",        /* bytes that are not UTF-8 at all */
		"{\"scene\":\"cornell\",\"\xe6\x97\xa5\xe6\x9c\xac\":1}",
	};
	for (size_t i = 0; i < sizeof(bodies) / sizeof(bodies[0]); i++) {
		const char *b = bodies[i] ? bodies[i] : body;
		LM_CHECK(http(d.port, "POST", "/v1/jobs", b, strlen(b), NULL, 10, &r) == 0,
			 "no reply to body %zu", i);
		LM_CHECK(r.status == 400 && reply_is_json(&r), "body %zu -> %d %s", i, r.status, r.body);
		resp_free(&r);
	}
	LM_CHECK(http(d.port, "GET", "/v1/jobs/%ff%fe", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 404 && reply_is_json(&r), "GET /v1/jobs/%%ff%%fe: %d %s", r.status,
		 r.body ? r.body : "");
	resp_free(&r);
	/* a glTF URI error, its message cut at 200 bytes mid-character */
	char json[1024] = "{\"asset\":{\"version\":\"2.0\"},\"buffers\":[{\"byteLength\":4,\"uri\":\"a";
	for (int i = 0; i < 150; i++)
		strcat(json, "\xc3\xa9");
	strcat(json, ".bin\"}]}");
	size_t glen;
	char *glb = glb_of_json(json, &glen);
	LM_CHECK(http(d.port, "POST", "/v1/scenes", glb, glen, NULL, 10, &r) == 0, "no reply to the glTF");
	free(glb);
	LM_CHECK((r.status == 422 || r.status == 400) && reply_is_json(&r), "glTF URI: %d %s",
		 r.status, r.body);
	resp_free(&r);
	/* an upload named %ff: answered, listed, deletable */
	size_t clen;
	char *cornell = built_scene("cornell", &clen);
	LM_CHECK(cornell, "no cornell.glb in the build");
	int sent = http(d.port, "POST", "/v1/scenes?name=%ff", cornell, clen, NULL, 10, &r);
	free(cornell);
	LM_CHECK(sent == 0, "no reply to the upload named %%ff");
	LM_CHECK(r.status == 201 && reply_is_json(&r), "upload named %%ff: %d %s", r.status, r.body);
	const char *p = strstr(r.body, "\"id\":\"");
	LM_CHECK(p, "no id");
	snprintf(sid, sizeof(sid), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 && reply_is_json(&r) &&
			 strstr(r.body, sid), "the list lacks %s: %s", sid, r.body);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}
