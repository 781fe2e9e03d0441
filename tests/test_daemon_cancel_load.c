/* test_daemon_cancel_load.c -- lumatrixd: a cancel taken inside the
 * "load" stage (issue 31, 6), while the job's scene is parsed and its BVH
 * built on a thread of the registry's own (server/scenes_load.c): the job
 * ends cancelled while the load still runs, and the load goes on and
 * keeps the scene for the jobs after it.  Asserted on what the daemon
 * shows -- the scene's "loading" and "resident" in /v1/scenes, its
 * "scene loaded" log lines -- never on timings.  And the BVH build's stop
 * (lm_bvh_create_poll) that lets a daemon shutdown give a load up.
 *
 * The scene: a 980,000-triangle blob uploaded (23.5 MB, about 2.4 s of
 * load on the idle 2-core VM, 0.4 s parse and 2 s BVH).  An upload is
 * loaded when it is stored, so the test makes it leave memory first:
 * under a --memory-budget that holds it but not it and a second upload
 * both, uploading the second evicts the first (the least recently used),
 * and deleting the second leaves room for the first's next load.  The
 * daemon and the HTTP client: daemon_client.h. */
#include "daemon_client.h"
#include "bvh.h"
#include "../scenes/gltf_write.h"
#include "../scenes/mesh_build.h"

#include <stdatomic.h>

/* A .glb of one noise-displaced blob, an n x n grid (2 n^2 triangles),
 * lit by a point light; its vertex and triangle counts in *nv, *nt.  NULL
 * when it cannot be made. */
static void *blob_glb(int n, size_t *len, size_t *nv, size_t *nt)
{
	struct gltfw *w = gltfw_create();
	struct gltfw_material m = { .name = "grey", .base_color = { 0.6f, 0.6f, 0.6f },
				    .roughness = 1 };
	struct gltfw_light l = { .name = "bulb", .type = GLTFW_POINT, .color = { 1, 1, 1 },
				 .intensity = 50, .position = { 3, 4, 3 } };
	struct mb mesh = MB_INIT;
	struct mb_blob b = { .c = { 0, 1, 0 }, .r = { 1, 1, 1 }, .disp = 0.1f, .seed = 3,
			     .freq = 4 };
	void *data = NULL;
	char err[256];
	if (!w)
		return NULL;
	mb_surface(&mesh, n, n, 1, 0, mb_blob_fn, &b);
	*nv = mesh.nv;
	*nt = mesh.ni / 3;
	int mat = gltfw_add_material(w, &m);
	if (mat < 0 || mb_emit(&mesh, w, "blob", mat) < 0 || gltfw_add_light(w, &l) < 0 ||
	    gltfw_write_memory(w, &data, len, err, sizeof(err)) != 0)
		data = NULL;
	mb_release(&mesh);
	gltfw_destroy(w);
	return data;
}

/* What the registry counts for a resident scene of nv vertices and nt
 * triangles (server/scenes.c, scene_bytes: positions, normals and uvs,
 * indices, the BVH's 64 B a triangle), less its few fixed bytes. */
static double scene_bytes(size_t nv, size_t nt)
{
	return (double)nv * 8 * sizeof(float) + (double)nt * (4 * sizeof(uint32_t) + 64);
}

/* POST /v1/scenes: the new id in id; 0 on 201. */
static int upload(struct daemon *d, const void *glb, size_t len, char *id, size_t idlen)
{
	struct resp r;
	if (http(d->port, "POST", "/v1/scenes?name=blob", glb, len, NULL, 120, &r))
		return -1;
	const char *p = r.status == 201 ? strstr(r.body, "\"id\":\"") : NULL;
	if (p)
		snprintf(id, idlen, "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	return p ? 0 : -1;
}

static int delete_path(struct daemon *d, const char *what, const char *id)
{
	char path[128];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/%s/%s", what, id);
	int ok = http(d->port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200;
	if (ok || r.body)
		resp_free(&r);
	return ok ? 0 : -1;
}

/* Scene id's "resident" and "loading" in /v1/scenes; -1 when not listed. */
static int scene_state(struct daemon *d, const char *id, int *resident, int *loading)
{
	struct resp r;
	json_t *o = NULL, *e;
	size_t i;
	*resident = *loading = -1;
	if (http(d->port, "GET", "/v1/scenes", NULL, 0, NULL, 10, &r) == 0 && r.status == 200)
		o = json_loads(r.body, 0, NULL);
	if (r.body)
		resp_free(&r);
	json_array_foreach(json_object_get(o, "scenes"), i, e)
		if (!strcmp(json_string_value(json_object_get(e, "id")) ?: "", id)) {
			*resident = json_is_true(json_object_get(e, "resident"));
			*loading = json_is_true(json_object_get(e, "loading"));
		}
	json_decref(o);
	return *resident < 0 ? -1 : 0;
}

/* The daemon's "scene loaded" lines for scene id so far; with the last
 * one's waiting=N in *waiting (-1: none). */
static int loaded_lines(struct daemon *d, const char *id, int *waiting)
{
	char line[2048], key[96];
	int n = 0;
	snprintf(key, sizeof(key), " scene=%s ", id);
	*waiting = -1;
	FILE *f = fopen(d->log, "r");
	while (f && fgets(line, sizeof(line), f)) {
		const char *w = strstr(line, " waiting=");
		if (strstr(line, "\"scene loaded\"") && strstr(line, key)) {
			n++;
			*waiting = w ? atoi(w + 9) : -1;
		}
	}
	if (f)
		fclose(f);
	return n;
}

struct big {
	struct daemon d;
	int copies;
	char a[2][32];        /* the big uploads (copies of one file) */
	void *small;          /* the upload that evicts them */
	size_t small_len;
};

/* The daemon with the big scene uploaded copies times (1 or 2), under a
 * budget that holds the files and one big scene resident, and not with
 * the small one's too (nor two big ones): 0, or -1 with why set. */
static int big_start(struct big *b, int copies, const char *threads, char *why, size_t whylen)
{
	size_t len, nv, nt, snv, snt;
	char budget[32];
	void *glb = blob_glb(700, &len, &nv, &nt);
	b->small = blob_glb(300, &b->small_len, &snv, &snt);
	if (!glb || !b->small) {
		snprintf(why, whylen, "cannot make the scenes");
		free(glb);
		return -1;
	}
	/* half the small scene's bytes to spare: the estimate's error is a
	 * few hundred bytes */
	snprintf(budget, sizeof(budget), "%.0f", (double)copies * len + scene_bytes(nv, nt) +
		 ((double)b->small_len + scene_bytes(snv, snt)) / 2);
	b->copies = copies;
	int rc = daemon_start(&b->d, "--memory-budget", budget, "--job-memory-budget", "1G",
			      "--job-threads", threads, NULL);
	if (rc)
		snprintf(why, whylen, "daemon did not start (see %.400s)", b->d.log);
	for (int k = 0; k < copies && !rc; k++)
		if ((rc = upload(&b->d, glb, len, b->a[k], sizeof(b->a[k]))) != 0)
			snprintf(why, whylen, "the big upload (%zu bytes) failed", len);
	LM_NOTE("the big scene: %zu triangles, %zu bytes; budget %s bytes", nt, len, budget);
	free(glb);
	return rc;
}

/* The big scenes out of memory: the small one uploaded (evicting the
 * one resident) and deleted.  0, or -1 with why set. */
static int big_evict(struct big *b, char *why, size_t whylen)
{
	char sid[32];
	int res, loading;
	if (upload(&b->d, b->small, b->small_len, sid, sizeof(sid))) {
		snprintf(why, whylen, "the small upload failed");
		return -1;
	}
	for (int k = 0; k < b->copies; k++)
		if (scene_state(&b->d, b->a[k], &res, &loading) || res || loading) {
			snprintf(why, whylen, "big scene %d is still resident (%d) or loading (%d) "
				 "after the small upload: the budget does not evict it", k, res,
				 loading);
			return -1;
		}
	if (delete_path(&b->d, "scenes", sid)) {
		snprintf(why, whylen, "DELETE /v1/scenes/%s failed", sid);
		return -1;
	}
	return 0;
}

#define BIG_JOB "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":32,\"height\":32," \
		"\"vpls\":1000,\"rows\":20,\"columns\":40,\"visibility\":\"raytrace\"}"

/* Polls until every job of ids[0 .. n) runs in stage "load" (1), or one
 * left it (0). */
static int all_in_load(struct daemon *d, char ids[][32], int n)
{
	for (double t0 = now_s(); now_s() - t0 < 120; usleep(5000)) {
		int in = 0;
		for (int k = 0; k < n; k++) {
			json_t *j = get_job(d, ids[k]);
			const char *st = json_string_value(json_object_get(j, "stage")) ?: "";
			const char *state = json_string_value(json_object_get(j, "state")) ?: "";
			int queued = !strcmp(state, "queued");
			int loading = !strcmp(state, "running") && !strcmp(st, "load");
			json_decref(j);
			in += loading;
			if (j && !queued && !loading)
				return 0;
		}
		if (in == n)
			return 1;
	}
	return 0;
}

/* One try: n jobs on the big scene (out of memory), the first cancelled
 * once all are in "load".  1 when it ended cancelled while the load still
 * ran (the scene loading, not resident, no "scene loaded" line yet), 0
 * when the load had ended by then (a missed try), -1 on a failure (why). */
static int cancel_in_load(struct big *b, char ids[][32], int n, char *why, size_t whylen)
{
	char job[256], state[32];
	int res, loading, w;
	if (big_evict(b, why, whylen))
		return -1;
	int lines = loaded_lines(&b->d, b->a[0], &w);
	snprintf(job, sizeof(job), BIG_JOB, b->a[0]);
	for (int k = 0; k < n; k++)
		if (post_job(&b->d, job, ids[k], sizeof(ids[k])) != 202) {
			snprintf(why, whylen, "POST %d refused", k);
			return -1;
		}
	int seen = all_in_load(&b->d, ids, n);
	if (delete_path(&b->d, "jobs", ids[0])) {
		snprintf(why, whylen, "DELETE of job %s failed", ids[0]);
		return -1;
	}
	wait_job(&b->d, ids[0], 60, state, sizeof(state));
	int st = scene_state(&b->d, b->a[0], &res, &loading);
	struct resp r; /* no lock held across the load keeps /healthz from answering */
	int health = http(b->d.port, "GET", "/healthz", NULL, 0, NULL, 10, &r) == 0 ? r.status : -1;
	if (health > 0)
		resp_free(&r);
	int after = loaded_lines(&b->d, b->a[0], &w);
	LM_NOTE("%d job(s) %s in load; the cancelled one ended %s with the scene %s, %s, "
		"%d \"scene loaded\" line(s) since the try began", n, seen ? "seen" : "not seen",
		state, res ? "resident" : "not resident", loading ? "loading" : "not loading",
		after - lines);
	if (strcmp(state, "cancelled")) {
		snprintf(why, whylen, "the cancelled job ended %s", state);
		return -1;
	}
	if (st) {
		snprintf(why, whylen, "the big scene is not listed");
		return -1;
	}
	if (health != 200) {
		snprintf(why, whylen, "/healthz answered %d while the scene loaded", health);
		return -1;
	}
	return seen && loading == 1 && res == 0 && after == lines;
}

/* Waits (at most 120 s) until the big scene's load has ended. */
static void wait_loaded(struct big *b)
{
	int res, loading;
	for (double t0 = now_s(); now_s() - t0 < 120; usleep(20000))
		if (scene_state(&b->d, b->a[0], &res, &loading) == 0 && !loading)
			return;
}

/* A job alone on a scene being loaded, cancelled in its load stage: it
 * ends cancelled while the load runs on; the load then finishes with no
 * job waiting and keeps the scene, so the next job on it renders without
 * loading it again (one "scene loaded" line, logged with waiting=0).
 * Then the daemon is stopped while a load runs for no job: it gives the
 * load up rather than running it out (logged), and exits 0. */
LM_TEST(daemon_cancel_in_load)
{
	struct big b = { 0 };
	char ids[1][32], why[512] = "", state[32];
	int got = 0, res, loading, w;
	LM_CHECK(big_start(&b, 1, "1", why, sizeof(why)) == 0, "%s", why);
	for (int attempt = 0; attempt < 3 && got != 1; attempt++) {
		got = cancel_in_load(&b, ids, 1, why, sizeof(why));
		LM_CHECK(got >= 0, "%s", why);
		wait_loaded(&b);
	}
	LM_CHECK(got == 1, "the job was never cancelled while its scene loaded in 3 tries");
	int lines = loaded_lines(&b.d, b.a[0], &w);
	LM_CHECK(scene_state(&b.d, b.a[0], &res, &loading) == 0 && res == 1 && loading == 0,
		 "after the load nobody waited for, the scene is resident %d, loading %d (want "
		 "1, 0: the load finished and was kept)", res, loading);
	LM_CHECK(w == 0, "the load ended with waiting=%d (want 0: its only job was cancelled)", w);
	char job[256];
	snprintf(job, sizeof(job), BIG_JOB, b.a[0]);
	LM_CHECK(post_job(&b.d, job, ids[0], sizeof(ids[0])) == 202, "POST after the cancel");
	wait_job(&b.d, ids[0], 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job after the cancel ended %s", state);
	LM_CHECK(loaded_lines(&b.d, b.a[0], &w) == lines, "the job after the cancel loaded the "
		 "scene again: the cancelled job's load was not kept");
	/* SIGTERM while the scene loads for no job: the load is given up (its
	 * BVH build stops, or is not begun) and the daemon exits 0 */
	got = 0;
	for (int attempt = 0; attempt < 3 && got != 1; attempt++) {
		got = cancel_in_load(&b, ids, 1, why, sizeof(why));
		LM_CHECK(got >= 0, "%s", why);
		if (got != 1)
			wait_loaded(&b);
	}
	LM_CHECK(got == 1, "the job was never cancelled while its scene loaded in 3 tries");
	LM_CHECK(daemon_stop(&b.d, 60) == 0, "the daemon did not stop cleanly");
	char line[2048];
	int stopped = 0;
	FILE *f = fopen(b.d.log, "r");
	while (f && fgets(line, sizeof(line), f))
		stopped += strstr(line, "\"scene load failed\"") && strstr(line, b.a[0]) &&
			   (strstr(line, "build stopped") || strstr(line, "shut down"));
	if (f)
		fclose(f);
	LM_CHECK(stopped == 1, "the log does not say the load was given up at shutdown (see "
		 "%s)", b.d.log);
	free(b.small);
}

/* Two jobs wait for one load; the first submitted is cancelled: it ends
 * cancelled while the load runs, and the other job gets the scene from
 * that same load (one "scene loaded" line, logged with waiting=1) and
 * ends done. */
LM_TEST(daemon_cancel_load_shared)
{
	struct big b = { 0 };
	char ids[2][32], why[512] = "", state[32];
	int got = 0, w = -1, lines = 0;
	LM_CHECK(big_start(&b, 1, "2", why, sizeof(why)) == 0, "%s", why);
	for (int attempt = 0; attempt < 3 && got != 1; attempt++) {
		lines = loaded_lines(&b.d, b.a[0], &w);
		got = cancel_in_load(&b, ids, 2, why, sizeof(why));
		LM_CHECK(got >= 0, "%s", why);
		wait_job(&b.d, ids[1], 120, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "the job still waiting ended %s", state);
	}
	LM_CHECK(got == 1, "the job was never cancelled while the scene loaded in 3 tries");
	LM_CHECK(loaded_lines(&b.d, b.a[0], &w) == lines + 1 && w == 1, "the scene was loaded %d "
		 "times for the two jobs, the last with waiting=%d (want once, waiting=1)",
		 loaded_lines(&b.d, b.a[0], &w) - lines, w);
	LM_CHECK(daemon_stop(&b.d, 30) == 0, "the daemon did not stop cleanly");
	free(b.small);
}

/* The daemon's "scene load failed" lines for scene id that say the load
 * was given up. */
static int given_up_lines(struct daemon *d, const char *id)
{
	char line[2048], key[96];
	int n = 0;
	snprintf(key, sizeof(key), " scene=%s ", id);
	FILE *f = fopen(d->log, "r");
	while (f && fgets(line, sizeof(line), f))
		n += strstr(line, "\"scene load failed\"") && strstr(line, key) &&
		     strstr(line, "given up");
	if (f)
		fclose(f);
	return n;
}

/* Two loads, each left by its only job (cancelled in load): the first
 * runs on for no job and keeps its scene, the second is given up (one
 * load at most runs for no job, server/scenes_load.c MAX_ORPHANS), so
 * cancelled jobs cannot pile up loads; a job on the second scene then
 * loads it anew and ends done. */
LM_TEST(daemon_cancel_load_orphans_capped)
{
	struct big b = { 0 };
	char ids[2][32], why[512] = "", state[32], job[256];
	int got = 0, w, l1 = 0;
	LM_CHECK(big_start(&b, 2, "2", why, sizeof(why)) == 0, "%s", why);
	for (int attempt = 0; attempt < 3 && !got; attempt++) {
		LM_CHECK(big_evict(&b, why, sizeof(why)) == 0, "%s", why);
		int l0 = loaded_lines(&b.d, b.a[0], &w), g1 = given_up_lines(&b.d, b.a[1]);
		l1 = loaded_lines(&b.d, b.a[1], &w);
		for (int k = 0; k < 2; k++) {
			snprintf(job, sizeof(job), BIG_JOB, b.a[k]);
			LM_CHECK(post_job(&b.d, job, ids[k], sizeof(ids[k])) == 202, "POST %d", k);
		}
		int seen = all_in_load(&b.d, ids, 2);
		for (int k = 0; k < 2; k++) {
			LM_CHECK(delete_path(&b.d, "jobs", ids[k]) == 0, "DELETE %d", k);
			wait_job(&b.d, ids[k], 60, state, sizeof(state));
			LM_CHECK(!strcmp(state, "cancelled"), "job %d ended %s", k, state);
		}
		int res, loading[2];
		for (double t0 = now_s(); now_s() - t0 < 120; usleep(20000))
			if (!scene_state(&b.d, b.a[0], &res, &loading[0]) &&
			    !scene_state(&b.d, b.a[1], &res, &loading[1]) && !loading[0] &&
			    !loading[1])
				break;
		int kept0 = loaded_lines(&b.d, b.a[0], &w) - l0, w0 = w;
		int kept1 = loaded_lines(&b.d, b.a[1], &w) - l1;
		int gave1 = given_up_lines(&b.d, b.a[1]) - g1;
		LM_NOTE("try %d: both %s in load; the first scene loaded %d time(s) (waiting=%d), "
			"the second loaded %d, given up %d", attempt, seen ? "seen" : "not seen",
			kept0, w0, kept1, gave1);
		/* missed: a load ended before its job's cancel, so at most one ran
		 * for no job at a time */
		if (!seen || (kept1 == 1 && gave1 == 0))
			continue;
		LM_CHECK(kept0 == 1 && w0 == 0 && kept1 == 0 && gave1 == 1, "with two loads left "
			 "by their jobs, the first was loaded %d time(s) (waiting=%d), the second "
			 "loaded %d and given up %d (want 1 with waiting=0; 0 and 1)", kept0, w0,
			 kept1, gave1);
		got = 1;
	}
	LM_CHECK(got, "never had two loads left by their jobs at once in 3 tries");
	snprintf(job, sizeof(job), BIG_JOB, b.a[1]);
	LM_CHECK(post_job(&b.d, job, ids[1], sizeof(ids[1])) == 202, "POST after the give-up");
	wait_job(&b.d, ids[1], 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job on the scene given up ended %s", state);
	LM_CHECK(loaded_lines(&b.d, b.a[1], &w) == l1 + 1 && w == 1, "the scene given up was "
		 "not loaded anew for the next job");
	LM_CHECK(daemon_stop(&b.d, 30) == 0, "the daemon did not stop cleanly");
	free(b.small);
}

struct stop_after {
	atomic_int calls;
	int after;             /* stop from this call on; 0: never */
};

static int stop_after(void *ud)
{
	struct stop_after *p = ud;
	int n = atomic_fetch_add(&p->calls, 1) + 1;
	return p->after && n >= p->after;
}

/* lm_bvh_create_poll, which the daemon's loads build with: its stop is
 * asked as the build goes, and a stop gives the build up (NULL, "build
 * stopped"); never stopping, it builds the BVH lm_bvh_create does (a ray
 * at the blob hits it at the same point). */
LM_TEST(bvh_create_poll_stops)
{
	size_t len, nv, nt;
	char err[256];
	void *glb = blob_glb(300, &len, &nv, &nt);
	LM_CHECK(glb, "cannot make the scene");
	struct lm_scene *sc = lm_scene_load_memory(glb, len, "blob", err, sizeof(err));
	free(glb);
	LM_CHECK(sc, "%s", err);
	struct stop_after never = { .after = 0 }, soon = { .after = 2 };
	struct lm_bvh *a = lm_bvh_create_poll(sc, stop_after, &never, err, sizeof(err));
	LM_CHECK(a, "%s", err);
	struct lm_bvh *b = lm_bvh_create(sc, err, sizeof(err));
	LM_CHECK(b, "%s", err);
	const float org[3] = { 0.05f, 1.1f, 5 }, dir[3] = { 0, 0, -1 };
	struct lm_hit ha, hb;
	LM_CHECK(lm_bvh_intersect(a, org, dir, 0, 100, &ha) && lm_bvh_intersect(b, org, dir, 0, 100,
										 &hb) &&
			 ha.tri == hb.tri && ha.t == hb.t,
		 "the polled BVH and lm_bvh_create's disagree on a ray at the blob");
	LM_CHECK(atomic_load(&never.calls) > 0, "the build never asked its stop");
	lm_bvh_destroy(a);
	lm_bvh_destroy(b);
	err[0] = 0;
	struct lm_bvh *c = lm_bvh_create_poll(sc, stop_after, &soon, err, sizeof(err));
	LM_NOTE("the build asked its stop %d times; a stop at the 2nd gave %s (%s)",
		atomic_load(&never.calls), c ? "a BVH" : "none", err);
	LM_CHECK(!c && strstr(err, "build stopped"), "a stop at the 2nd poll did not give the "
		 "build up: %s", c ? "a BVH was built" : err);
	lm_bvh_destroy(c);
	lm_scene_free(sc);
}

/* A scene whose load fails late (a library file, through --scene-dir:
 * the big blob with its last index out of range, found after the whole
 * file is parsed): every job asking for it ends failed with the loader's
 * message, the failure logged with every job that waited for it counted
 * (one load for both, or one each), and the daemon goes on serving (a
 * job on a good upload ends done). */
LM_TEST(daemon_load_error_fails_every_job)
{
	struct daemon d;
	char dir[1024], path[1100], ids[3][32], state[32], line[2048];
	snprintf(dir, sizeof(dir), "%s/lib", lm_test_tmpdir());
	LM_CHECK(mkdir(dir, 0755) == 0, "mkdir %s", dir);
	snprintf(path, sizeof(path), "%s/cornell.glb", dir);
	size_t blen, nv, nt;
	char *bad = blob_glb(700, &blen, &nv, &nt);
	LM_CHECK(bad, "cannot make the scene");
	uint32_t oob = 0x7ffffff0u; /* the index array is the buffer's last */
	memcpy(bad + blen - 4, &oob, 4);
	FILE *out = fopen(path, "wb");
	int wrote = out && fwrite(bad, 1, blen, out) == blen;
	if (out)
		wrote &= fclose(out) == 0;
	free(bad);
	LM_CHECK(wrote, "write %s", path);
	LM_CHECK(daemon_start(&d, "--scene-dir", dir, "--job-threads", "2", NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	for (int k = 0; k < 2; k++)
		LM_CHECK(post_job(&d, "{" SMALL_RT "}", ids[k], sizeof(ids[k])) == 202, "POST %d", k);
	for (int k = 0; k < 2; k++) {
		wait_job(&d, ids[k], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "failed"), "job %d on the bad scene ended %s", k, state);
		json_t *j = get_job(&d, ids[k]);
		const char *e = json_string_value(json_object_get(j, "error")) ?: "";
		int named = strstr(e, "cornell.glb") && strstr(e, "out of range");
		LM_NOTE("job %d: %s", k, e);
		json_decref(j);
		LM_CHECK(named, "job %d's error is not the loader's: %s", k, e);
	}
	int failed = 0, waited = 0;
	FILE *f = fopen(d.log, "r");
	while (f && fgets(line, sizeof(line), f)) {
		const char *w = strstr(line, " waiting=");
		if (strstr(line, "\"scene load failed\"") && strstr(line, "scene=cornell ") && w) {
			failed++;
			waited += atoi(w + 9);
		}
	}
	if (f)
		fclose(f);
	LM_NOTE("%d failed load(s) for the 2 jobs", failed);
	LM_CHECK(failed >= 1 && waited == 2, "%d \"scene load failed\" lines counting %d jobs "
		 "waiting (want 2)", failed, waited);
	/* and it goes on: the same scene's good bytes uploaded render */
	size_t len;
	char *glb = built_scene("cornell", &len), sid[32], job[512];
	LM_CHECK(glb, "no cornell.glb in the build");
	int up = upload(&d, glb, len, sid, sizeof(sid));
	free(glb);
	LM_CHECK(up == 0, "upload of the good cornell.glb failed");
	snprintf(job, sizeof(job), "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":64,"
		 "\"height\":64,\"vpls\":2000,\"rows\":50,\"columns\":100,"
		 "\"visibility\":\"raytrace\"}", sid);
	LM_CHECK(post_job(&d, job, ids[2], sizeof(ids[2])) == 202, "POST on the upload");
	wait_job(&d, ids[2], 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job on the good upload ended %s", state);
	daemon_stop(&d, 30);
}
