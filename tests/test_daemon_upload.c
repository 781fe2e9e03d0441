/* test_daemon_upload.c -- lumatrixd end to end: scene uploads (POST
 * /v1/scenes) and the eviction of resident scenes under --memory-budget. The
 * daemon and the HTTP client: daemon_client.h. */
#include "daemon_client.h"

LM_TEST(daemon_scenes_upload_evict)
{
	struct daemon d;
	struct resp r;
	char path[1024], id[32], state[32], sid[32];
	size_t len;
	char *glb = built_scene("cornell", &len);
	LM_CHECK(glb, "no cornell.glb in the build");
	/* an 8 KiB budget: room for the stored upload (5 KB), so every scene
	 * is evicted as soon as no job uses it */
	LM_CHECK(daemon_start(&d, "--memory-budget", "8k", "--job-memory-budget", "1G", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	LM_CHECK(http(d.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
			 r.status == 201, "upload: %d %s", r.status, r.body);
	const char *p = strstr(r.body, "\"id\":\"");
	LM_CHECK(p, "no id");
	snprintf(sid, sizeof(sid), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	free(glb);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 && strstr(r.body, sid) &&
			 strstr(r.body, "\"id\":\"cornell\""), "list: %s", r.body);
	resp_free(&r);
	char json[512];
	snprintf(json, sizeof(json), "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":64,\"height\":64,"
		 "\"vpls\":2000,\"rows\":50,\"columns\":100,\"visibility\":\"raytrace\"}", sid);
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 202, "POST on upload");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job on the upload ended %s", state);
	/* and again: reloaded from the kept bytes after eviction */
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 202, "POST again");
	wait_job(&d, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "second job ended %s", state);
	LM_CHECK(http(d.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0, "metrics");
	p = strstr(r.body, "\nlumatrix_scene_evictions_total ");
	LM_CHECK(p && atoi(p + 32) >= 2, "evictions: %s", p ? p : "(none)");
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 &&
			 !strstr(r.body, "\"resident\":true"), "still resident: %s", r.body);
	resp_free(&r);
	snprintf(path, sizeof(path), "/v1/scenes/%s", sid);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200, "delete");
	resp_free(&r);
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 404, "delete twice");
	resp_free(&r);
	LM_CHECK(http(d.port, "DELETE", "/v1/scenes/cornell", NULL, 0, NULL, 10, &r) == 0 &&
			 r.status == 403, "delete a library scene: %d", r.status);
	resp_free(&r);
	LM_CHECK(post_job(&d, json, id, sizeof(id)) == 400, "a job on a deleted scene");
	daemon_stop(&d, 10);
}

/* The 2^40-instance DAG of issue 31 (tests/fuzz/corpus_gltf/dag_2pow40.gltf,
 * 1.2 KB: 40 nodes each listing the next twice) uploaded: 422 naming the
 * node-instance limit, with the daemon's memory flat (it took 32 s and
 * 2.6 GB before its 422), and the daemon still serving. */
LM_TEST(daemon_upload_node_graph_bomb)
{
	struct daemon d;
	struct resp r;
	char path[1024], err[256];
	size_t len;
	snprintf(path, sizeof(path), "%s/tests/fuzz/corpus_gltf/dag_2pow40.gltf", lm_test_srcdir());
	char *dag = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(dag, "%s", err);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	double t0 = now_s();
	int rc = http(d.port, "POST", "/v1/scenes?name=dag", dag, len, NULL, 60, &r);
	double dt = now_s() - t0;
	free(dag);
	LM_CHECK(rc == 0, "no answer to the upload");
	LM_CHECK(r.status == 422 && strstr(r.body, "instances 2.199e+12 nodes") &&
			 strstr(r.body, "10 million"), "the DAG upload: %d %s", r.status, r.body);
	resp_free(&r);
	char statm[64];
	snprintf(path, sizeof(path), "/proc/%d/status", (int)d.pid);
	FILE *f = fopen(path, "r");
	long hwm_kb = -1;
	while (f && fgets(statm, sizeof(statm), f))
		if (!strncmp(statm, "VmHWM:", 6))
			hwm_kb = atol(statm + 6);
	if (f)
		fclose(f);
	LM_CHECK(http(d.port, "GET", "/healthz", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "healthz after the DAG: %d", r.status);
	resp_free(&r);
	LM_CHECK(hwm_kb > 0 && hwm_kb < 1024 * 1024, "the daemon's peak resident memory %ld kB",
		 hwm_kb);
	LM_NOTE("2^40-instance DAG upload refused 422 in %.3f s; the daemon's peak resident memory "
		"%ld kB", dt, hwm_kb);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}

/* An upload whose texture cannot be decoded: 201 with the problem in a
 * "warning" member, and one line in the log. */
LM_TEST(daemon_upload_bad_texture_reported)
{
	struct daemon d;
	struct resp r;
	char path[1024], err[256];
	size_t len;
	snprintf(path, sizeof(path), "%s/tests/fuzz/corpus_gltf/BoxTextured.glb", lm_test_srcdir());
	unsigned char *glb = (unsigned char *)lm_read_file(path, &len, err, sizeof(err));
	unsigned char *png = glb ? memmem(glb, len, "\x89PNG\r\n\x1a\n", 8) : NULL;
	LM_CHECK(png, "no BoxTextured.glb with a PNG");
	memset(png + 16, 0xff, 16);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	int rc = http(d.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 20, &r);
	free(glb);
	LM_CHECK(rc == 0 && r.status == 201 && strstr(r.body, "\"warning\":\"image 0 not decoded"),
		 "upload with a bad texture: %d %s", r.status, rc ? "" : r.body);
	LM_NOTE("%s", r.body);
	resp_free(&r);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
	char *log = lm_read_file(d.log, &len, err, sizeof(err));
	LM_CHECK(log, "%s", err);
	int n = 0;
	for (char *p = log; (p = strstr(p, "scene uploaded with a problem")) != NULL; p++)
		n++;
	free(log);
	LM_CHECK(n == 1, "%d log lines about the problem (see %s)", n, d.log);
}
