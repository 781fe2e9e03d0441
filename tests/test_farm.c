/* test_farm.c -- the farm end to end: a real redis-server on a free
 * loopback port in a scratch folder (appendonly, no snapshots), real
 * lumatrixd processes in their roles, talked to over HTTP as clients
 * would (daemon_client.h's HTTP client), and Redis read directly to count
 * deliveries and renders: a worker killed mid-job, many passes, two api
 * nodes, an upload, Redis restarted, a poison job, the CLI's submit and
 * jobs, Redis's ACL.  Behind nginx: test_farm_nginx.c; split jobs:
 * test_farm_split.c; the client calls: farm_jobs.c. */
#include "farm_jobs.h"
#include "image.h"
#include "test.h"
#include "texture.h"
#include "util.h"

#include <arpa/inet.h>
#include <errno.h>
#include <hiredis/hiredis.h>
#include <math.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdarg.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* One api, two workers, 20 jobs; the worker rendering the slow one is
 * SIGKILLed mid-job: the other takes it over after --claim-after, every
 * job ends done exactly once, and the images are the CLI's. */
LM_TEST(farm_worker_killed_mid_job)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char why[512], ids[20][32], state[32], worker[300];
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(farm_node(&w[0], &redis, "worker", "w0", NULL) == 0, "worker 0 did not start");
	LM_CHECK(farm_node(&w[1], &redis, "worker", "w1", NULL) == 0, "worker 1 did not start");
	LM_CHECK(farm_post_job(api.port, FARM_SLOW, ids[0], sizeof(ids[0])) == 202, "POST slow job");
	for (int i = 1; i < 20; i++) {
		char body[512];
		snprintf(body, sizeof(body), "{" FARM_SMALL ",\"seed\":%d}", i);
		LM_CHECK(farm_post_job(api.port, body, ids[i], sizeof(ids[i])) == 202, "POST job %d", i);
	}
	/* the slow job's worker, once it has published an image (mid-job) */
	pid_t victim = 0;
	for (double t0 = now_s(); !victim && now_s() - t0 < 30; usleep(10000))
		if (farm_job_field(&redis, ids[0], "version", NULL, 0) >= 1 &&
		    farm_job_field(&redis, ids[0], "worker", worker, sizeof(worker)) >= 0) {
			char state0[32] = "";
			farm_job_field(&redis, ids[0], "state", state0, sizeof(state0));
			const char *colon = strrchr(worker, ':');
			if (!strcmp(state0, "running") && colon)
				victim = (pid_t)atol(colon + 1);
		}
	LM_CHECK(victim == w[0].pid || victim == w[1].pid, "no worker seen rendering the slow job");
	struct proc *dead = victim == w[0].pid ? &w[0] : &w[1];
	farm_proc_kill(dead, SIGKILL);
	for (int i = 0; i < 20; i++) {
		farm_wait_job(api.port, ids[i], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "job %d (%s): %s", i, ids[i], state);
		LM_CHECK(farm_job_field(&redis, ids[i], "renders", NULL, 0) == 1,
			 "job %s stored %lld final images", ids[i],
			 farm_job_field(&redis, ids[i], "renders", NULL, 0));
	}
	LM_CHECK(farm_job_field(&redis, ids[0], "deliveries", NULL, 0) == 2,
		 "the slow job was delivered %lld times, expected 2 (killed once)",
		 farm_job_field(&redis, ids[0], "deliveries", NULL, 0));
	LM_CHECK(farm_same_as_cli(api.port, ids[0], FARM_SLOW_CLI, why, sizeof(why)) == 0, "%s", why);
	char cli[256];
	snprintf(cli, sizeof(cli), FARM_SMALL_CLI " --seed %d", 7);
	LM_CHECK(farm_same_as_cli(api.port, ids[7], cli, why, sizeof(why)) == 0, "%s", why);
	/* nothing left pending: every entry acknowledged */
	redisContext *c = farm_redis_connect(redis.port);
	redisReply *r = redisCommand(c, "XPENDING lm:stream lm:workers");
	LM_CHECK(r && r->type == REDIS_REPLY_ARRAY && r->element[0]->integer == 0,
		 "entries still pending");
	freeReplyObject(r);
	/* and deleted once acknowledged: the stream does not grow with every
	 * job ever submitted (20 here, and a take-over) */
	r = redisCommand(c, "XLEN lm:stream");
	LM_CHECK(r && r->type == REDIS_REPLY_INTEGER && r->integer == 0,
		 "the stream holds %lld entries after every job ended", r ? r->integer : -1);
	freeReplyObject(r);
	redisFree(c);
	for (int i = 0; i < 2; i++)
		farm_proc_kill(&w[i], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* A job of 32 passes on a worker of one thread is the CLI's render on
 * three, byte for byte: MRCS's light probe made the representatives'
 * weights depend on the thread count (renderer/mrcs_probe.c), and this
 * job's EXR differed from `lumatrix render --threads 3`'s in 12 of 3072
 * values. */
LM_TEST(farm_many_passes_equals_cli)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char id[32], state[32], path[128];
	struct resp r;
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(farm_node(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	LM_CHECK(farm_post_job(api.port, "{" FARM_SMALL ",\"passes\":32,\"seed\":1}", id, sizeof(id)) ==
			 202,
		 "POST");
	farm_wait_job(api.port, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s: %s", id, state);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(farm_http(api.port, "GET", path, NULL, 10, &r) == 0 && r.status == 200, "GET %s", path);
	int passes = strstr(r.body, "\"passes\":32,\"progress_updates\"") != NULL;
	resp_free(&r);
	LM_CHECK(passes, "the job did not render 32 passes");
	LM_CHECK(farm_same_as_cli(api.port, id, FARM_SMALL_CLI " --passes 32 --seed 1 --threads 3",
			     farm_why(), 512) == 0,
		 "%s", farm_why());
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* Two api nodes and a worker: a job submitted to one is watched from the
 * other (long-poll, /events, /stream), and a DELETE on the other cancels
 * it where it runs. */
LM_TEST(farm_two_api_nodes_watch_and_cancel)
{
	struct proc redis = { 0 }, a = { 0 }, b = { 0 }, w = { 0 };
	char id[32], id2[32], path[160], state[32];
	struct resp r;
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&a, &redis, "api", "api-a", NULL) == 0, "api a did not start");
	LM_CHECK(farm_node(&b, &redis, "api", "api-b", NULL) == 0, "api b did not start");
	LM_CHECK(farm_node(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	LM_CHECK(farm_post_job(a.port, FARM_SLOW, id, sizeof(id)) == 202, "POST on a");
	/* long-poll on b: answered by the first image, not the timeout */
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png?after=0&timeout=20", id);
	double t0 = now_s();
	LM_CHECK(farm_http(b.port, "GET", path, NULL, 30, &r) == 0, "long-poll on b");
	double waited = now_s() - t0;
	LM_CHECK(r.status == 200 && r.len > 8 && !memcmp(r.body, "\x89PNG", 4),
		 "long-poll on b: %d", r.status);
	LM_CHECK(strstr(r.head, "X-Image-Version:") != NULL, "no version header");
	resp_free(&r);
	LM_NOTE("long-poll on the other api node answered after %.2f s", waited);
	LM_CHECK(waited < 15, "long-poll waited %.1f s", waited);
	/* the event feed from b ends with the job's end */
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	LM_CHECK(farm_http(b.port, "GET", path, NULL, 30, &r) == 0 && r.status == 200, "events on b");
	LM_CHECK(strstr(r.body, "event: progress") && strstr(r.body, "event: end") &&
			 strstr(r.body, "\"done\""),
		 "events on b: %.300s", r.body);
	int progress = 0;
	for (const char *p = r.body; (p = strstr(p, "event: progress")); p++)
		progress++;
	resp_free(&r);
	LM_NOTE("SSE feed from the other api node: %d progress events", progress);
	farm_wait_job(a.port, id, 30, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job on a: %s", state);
	farm_wait_job(b.port, id, 30, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job on b: %s", state);
	LM_CHECK(farm_same_as_cli(b.port, id, FARM_SLOW_CLI, farm_why(), 512) == 0, "%s", farm_why());
	/* cancel across nodes: submitted on a, running on w, DELETE on b */
	LM_CHECK(farm_post_job(a.port, FARM_SLOW, id2, sizeof(id2)) == 202, "POST on a");
	for (t0 = now_s(); now_s() - t0 < 20; usleep(10000)) {
		farm_job_field(&redis, id2, "state", state, sizeof(state));
		if (!strcmp(state, "running") && farm_job_field(&redis, id2, "version", NULL, 0) >= 1)
			break;
	}
	LM_CHECK(!strcmp(state, "running"), "second job never ran: %s", state);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id2);
	LM_CHECK(farm_http(b.port, "DELETE", path, NULL, 10, &r) == 0 && r.status == 200, "DELETE on b");
	resp_free(&r);
	t0 = now_s();
	farm_wait_job(a.port, id2, 20, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "cancelled job on a: %s", state);
	LM_NOTE("cancel from the other api node took %.2f s", now_s() - t0);
	farm_wait_job(b.port, id2, 20, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "cancelled job on b: %s", state);
	/* a finished job deleted on b is gone from a too (Redis keys removed) */
	snprintf(path, sizeof(path), "/v1/jobs/%s", id2);
	LM_CHECK(farm_http(b.port, "DELETE", path, NULL, 10, &r) == 0 && r.status == 200, "2nd DELETE");
	resp_free(&r);
	LM_CHECK(farm_job_field(&redis, id2, "state", NULL, 0) == -1, "keys of a deleted job remain");
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&a, SIGTERM);
	farm_proc_kill(&b, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* An upload on one api node is stored once in Redis under its hash; a
 * job naming it is accepted by another api node, which never saw it, and
 * a worker that never saw it either loads it on first use and renders it.
 * A job queued by another build (its wire differs) ends failed, saying
 * so. */
LM_TEST(farm_upload_rendered_by_worker)
{
	struct proc redis = { 0 }, api = { 0 }, api2 = { 0 }, w = { 0 };
	char path[512], err[256], sid[64] = "", sid2[64] = "", id[32], state[32], body[512];
	struct resp r;
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(farm_node(&api2, &redis, "api", "api2", NULL) == 0, "api node 2 did not start");
	LM_CHECK(farm_node(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	size_t len = 0;
	char *glb = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(glb, "%s", err);
	for (int k = 0; k < 2; k++) {
		char *out = k ? sid2 : sid;
		LM_CHECK(http(api.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
				 r.status == 201,
			 "upload %d: %d", k, r.status);
		const char *p = strstr(r.body, "\"id\":\"");
		LM_CHECK(p, "no id: %s", r.body);
		snprintf(out, 64, "%.*s", (int)strcspn(p + 6, "\""), p + 6);
		resp_free(&r);
	}
	free(glb);
	/* the tests' user: the farm's may not list key names */
	redisContext *c = farm_redis_admin(redis.port);
	redisReply *rep = redisCommand(c, "SCAN 0 MATCH lm:blob:* COUNT 100000");
	LM_CHECK(rep && rep->type == REDIS_REPLY_ARRAY && rep->elements == 2 &&
			 rep->element[1]->elements == 1,
		 "two uploads of the same bytes: %zu blobs (%s)",
		 rep && rep->elements == 2 ? rep->element[1]->elements : 0,
		 rep && rep->type == REDIS_REPLY_ERROR ? rep->str : "");
	freeReplyObject(rep);
	redisFree(c);
	snprintf(body, sizeof(body),
		 "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":32,\"height\":32,"
		 "\"vpls\":1000,\"rows\":30,\"columns\":60,\"visibility\":\"raytrace\",\"seed\":4}",
		 sid2);
	LM_CHECK(farm_post_job(api2.port, body, id, sizeof(id)) == 202,
		 "POST on the other api node naming the upload");
	LM_CHECK(farm_post_job(api2.port, "{\"scene\":\"no-such-upload\"}", body, sizeof(body)) == 400,
		 "an unknown scene was accepted");
	farm_wait_job(api.port, id, 30, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job on the upload: %s", state);
	LM_CHECK(farm_same_as_cli(api.port, id, FARM_SMALL_CLI " --seed 4", farm_why(), 512) == 0, "%s",
		 farm_why());
	snprintf(path, sizeof(path), "%s/w.log", lm_test_tmpdir());
	char *log = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(log && strstr(log, "farm scene loaded"), "the worker did not load it from Redis");
	free(log);
	/* a job another build queued: its spec copied, its wire another's */
	c = farm_redis_connect(redis.port);
	rep = redisCommand(c, "HGET lm:job:%s spec", id);
	LM_CHECK(rep && rep->type == REDIS_REPLY_STRING, "no spec stored");
	redisReply *h = redisCommand(c, "HSET lm:job:j-other spec %b wire lmwire/1/old state queued "
					"stage queued", rep->str, rep->len);
	freeReplyObject(rep);
	freeReplyObject(h);
	freeReplyObject(redisCommand(c, "XADD lm:stream * id j-other"));
	redisFree(c);
	char error[512] = "";
	for (double t0 = now_s(); now_s() - t0 < 20; usleep(20000)) {
		farm_job_field(&redis, "j-other", "state", state, sizeof(state));
		if (!strcmp(state, "failed"))
			break;
	}
	farm_job_field(&redis, "j-other", "error", error, sizeof(error));
	LM_CHECK(!strcmp(state, "failed") && strstr(error, "another build of lumatrixd") &&
			 strstr(error, "lmwire/1/old"),
		 "a job from another build: %s (%s)", state, error);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api2, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* Redis SIGKILLed while a worker renders and started again on the same
 * port from its append-only file: /healthz says redis down (503)
 * meanwhile, a submission is refused rather than lost, and afterwards
 * every accepted job ends done. */
LM_TEST(farm_redis_restart_mid_run)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char ids[6][32], state[32];
	struct resp r;
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(farm_node(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	LM_CHECK(farm_post_job(api.port, FARM_SLOW, ids[0], sizeof(ids[0])) == 202, "POST slow");
	for (int i = 1; i < 6; i++) {
		char body[512];
		snprintf(body, sizeof(body), "{" FARM_SMALL ",\"seed\":%d}", 20 + i);
		LM_CHECK(farm_post_job(api.port, body, ids[i], sizeof(ids[i])) == 202, "POST %d", i);
	}
	for (double t0 = now_s(); now_s() - t0 < 20; usleep(10000)) {
		farm_job_field(&redis, ids[0], "state", state, sizeof(state));
		if (!strcmp(state, "running") && farm_job_field(&redis, ids[0], "version", NULL, 0) >= 1)
			break;
	}
	LM_CHECK(!strcmp(state, "running"), "slow job never ran: %s", state);
	int port = redis.port;
	farm_proc_kill(&redis, SIGKILL);
	int down = 0;
	for (double t0 = now_s(); !down && now_s() - t0 < 5; usleep(50000)) {
		if (farm_http(api.port, "GET", "/healthz", NULL, 5, &r) == 0) {
			down = r.status == 503 && strstr(r.body, "\"redis\":\"down\"");
			resp_free(&r);
		}
	}
	LM_CHECK(down, "api /healthz never said redis down");
	char extra[32];
	LM_CHECK(farm_post_job(api.port, "{" FARM_SMALL "}", extra, sizeof(extra)) == 503,
		 "a submission while Redis is down was not refused");
	LM_CHECK(farm_http(api.port, "POST", "/v1/jobs", "{" FARM_SMALL "}", 10, &r) == 0 &&
			 strstr(r.body, "Redis is unreachable"),
		 "the refusal does not say why: %s", r.body ? r.body : "");
	resp_free(&r);
	usleep(500000);
	LM_CHECK(farm_redis_start(&redis, port) == 0, "redis-server did not restart");
	for (int i = 0; i < 6; i++) {
		farm_wait_job(api.port, ids[i], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "job %d (%s) after the restart: %s", i, ids[i], state);
		LM_CHECK(farm_job_field(&redis, ids[i], "renders", NULL, 0) == 1, "job %s stored %lld times",
			 ids[i], farm_job_field(&redis, ids[i], "renders", NULL, 0));
	}
	LM_CHECK(farm_same_as_cli(api.port, ids[0], FARM_SLOW_CLI, farm_why(), 512) == 0, "%s", farm_why());
	int up = 0;
	for (double t0 = now_s(); !up && now_s() - t0 < 5; usleep(50000))
		if (farm_http(api.port, "GET", "/healthz", NULL, 5, &r) == 0) {
			up = r.status == 200 && strstr(r.body, "\"redis\":\"up\"");
			resp_free(&r);
		}
	LM_CHECK(up, "api /healthz did not recover");
	LM_CHECK(farm_http(w.port, "GET", "/metrics", NULL, 5, &r) == 0 && r.status == 200, "metrics");
	const char *m = strstr(r.body, "\nlumatrix_farm_reconnects_total ");
	LM_CHECK(m && atol(m + 32) >= 1, "worker reconnects: %.40s", m ? m : "absent");
	LM_CHECK(strstr(r.body, "lumatrix_farm_pending 0") && strstr(r.body, "lumatrix_farm_stream_length") &&
			 strstr(r.body, "lumatrix_farm_worker_jobs_total{worker="),
		 "farm metrics missing");
	LM_NOTE("worker reconnected %ld times", atol(m + 32));
	resp_free(&r);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* A poison job (the test build's fault hook: seed 57005 kills its worker
 * each time it is delivered) ends failed after --max-deliveries, with
 * that reason in its document; the worker restarted after each crash
 * goes on with the next job. */
LM_TEST(farm_poison_job_fails_after_max_deliveries)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char id[32], ok_id[32], state[32], path[128];
	struct resp r;
	farm_node_bin = "tests/lumatrixd-hooks";
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(farm_post_job(api.port, "{" FARM_SMALL ",\"seed\":57005}", id, sizeof(id)) == 202,
		 "POST poison");
	LM_CHECK(farm_post_job(api.port, "{" FARM_SMALL ",\"seed\":8}", ok_id, sizeof(ok_id)) == 202,
		 "POST healthy");
	int crashes = 0;
	double t0 = now_s();
	for (; now_s() - t0 < 40; usleep(50000)) {
		if (w.pid > 0 && waitpid(w.pid, NULL, WNOHANG) == w.pid) {
			w.pid = 0;
			crashes++;
		}
		/* a crashed worker comes back, as a supervisor would bring it; it
		 * may die again before its /healthz answers */
		if (w.pid <= 0 && farm_node(&w, &redis, "worker", "w", "2") != 0) {
			w.pid = 0;
			crashes++;
		}
		farm_job_field(&redis, id, "state", state, sizeof(state));
		if (!strcmp(state, "failed"))
			break;
	}
	LM_CHECK(!strcmp(state, "failed"), "poison job: %s after %d crashes", state, crashes);
	LM_NOTE("poison job failed after %d worker crashes, %.1f s", crashes, now_s() - t0);
	LM_CHECK(crashes == 2, "%d crashes with --max-deliveries 2", crashes);
	farm_wait_job(api.port, id, 10, state, sizeof(state));
	LM_CHECK(!strcmp(state, "failed"), "poison job on the api node: %s", state);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(farm_http(api.port, "GET", path, NULL, 5, &r) == 0 && strstr(r.body, "--max-deliveries 2"),
		 "its document does not say why: %s", r.body ? r.body : "");
	resp_free(&r);
	farm_wait_job(api.port, ok_id, 30, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job after the poison one: %s", state);
	farm_node_bin = "lumatrixd";
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* `lumatrix submit` against the farm writes the CLI's own image (a .glb
 * path is uploaded first), `lumatrix jobs` lists the jobs, and Ctrl-C
 * cancels the job it submitted. */
LM_TEST(farm_cli_submit_and_jobs)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char cmd[2048], out[512], ref[512], err[256], url[64], state[32];
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(farm_node(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	snprintf(url, sizeof(url), "http://127.0.0.1:%d", api.port);
	snprintf(out, sizeof(out), "%s/submit.exr", lm_test_tmpdir());
	snprintf(ref, sizeof(ref), "%s/render.exr", lm_test_tmpdir());
	const char *bd = lm_test_builddir();
	snprintf(cmd, sizeof(cmd), "%s/lumatrix submit --server %s %s/scenes/cornell.glb "
		 FARM_SMALL_CLI " --seed 9 -o %s -o %s/submit.png --quiet", bd, url, bd, out,
		 lm_test_tmpdir());
	LM_CHECK(system(cmd) == 0, "submit failed: %s", cmd);
	snprintf(cmd, sizeof(cmd), "%s/lumatrix render cornell " FARM_SMALL_CLI " --seed 9 "
		 "--quiet -o %s", bd, ref);
	LM_CHECK(system(cmd) == 0, "render failed");
	size_t na = 0, nb = 0;
	char *a = lm_read_file(out, &na, err, sizeof(err)), *b = lm_read_file(ref, &nb, err,
									  sizeof(err));
	LM_CHECK(a && b && na == nb && !memcmp(a, b, na), "submit's EXR differs from render's");
	free(a);
	free(b);
	snprintf(cmd, sizeof(cmd), "%s/lumatrix jobs --server %s > %s/jobs.txt", bd, url,
		 lm_test_tmpdir());
	LM_CHECK(system(cmd) == 0, "jobs failed");
	snprintf(out, sizeof(out), "%s/jobs.txt", lm_test_tmpdir());
	char *list = lm_read_file(out, &na, err, sizeof(err));
	LM_CHECK(list && strstr(list, " done ") && strstr(list, "mrcs"), "jobs: %s", list ? list : err);
	free(list);
	/* Ctrl-C: the job is cancelled on the farm, the client exits 130 */
	snprintf(out, sizeof(out), "%s/slow.exr", lm_test_tmpdir());
	char bin[600];
	snprintf(bin, sizeof(bin), "%s/lumatrix", bd);
	const char *argv[] = { bin, "submit", "--server", url, "cornell", "--method", "mrcs",
			       "--width", "64", "--height", "64", "--vpls", "4000", "--rows", "50",
			       "--columns", "100", "--passes", "8", "--seed", "5", "--visibility",
			       "raytrace", "-o", out, "--quiet", NULL };
	snprintf(err, sizeof(err), "%s/submit.log", lm_test_tmpdir());
	pid_t pid = farm_spawn(err, argv);
	char id[64] = "";
	for (double t0 = now_s(); now_s() - t0 < 20 && !id[0]; usleep(10000)) {
		redisContext *c = farm_redis_connect(redis.port);
		redisReply *r = redisCommand(c, "ZRANGE lm:jobs -1 -1");
		if (r && r->type == REDIS_REPLY_ARRAY && r->elements == 1) {
			char st[32] = "";
			farm_job_field(&redis, r->element[0]->str, "state", st, sizeof(st));
			if (!strcmp(st, "running") &&
			    farm_job_field(&redis, r->element[0]->str, "version", NULL, 0) >= 1)
				snprintf(id, sizeof(id), "%s", r->element[0]->str);
		}
		freeReplyObject(r);
		redisFree(c);
	}
	LM_CHECK(id[0], "the slow job never ran");
	kill(pid, SIGINT);
	int status = 0;
	waitpid(pid, &status, 0);
	LM_CHECK(WIFEXITED(status) && WEXITSTATUS(status) == 130, "submit after SIGINT: %d", status);
	farm_wait_job(api.port, id, 20, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "the interrupted job: %s", state);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* deploy/redis/lumatrix.conf as the farm tests run it: append-only, no
 * eviction, the default user off, and the farm's user held to lm: keys
 * and away from admin commands. */
LM_TEST(farm_redis_conf_acl)
{
	struct proc redis = { 0 };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start with the deploy conf");
	redisContext *anon = redisConnect("127.0.0.1", redis.port);
	redisReply *r = anon && !anon->err ? redisCommand(anon, "GET lm:jobs") : NULL;
	int refused = r && r->type == REDIS_REPLY_ERROR;
	if (r)
		freeReplyObject(r);
	if (anon)
		redisFree(anon);
	redisContext *c = farm_redis_connect(redis.port);
	struct { const char *cmd; int ok; } tries[] = {
		{ "SET lm:acl-test 1", 1 }, { "GET lm:acl-test", 1 },
		{ "SET other:acl-test 1", 0 }, { "GET other", 0 },
		{ "CONFIG SET maxmemory-policy allkeys-lru", 0 }, { "FLUSHALL", 0 },
		{ "KEYS *", 0 }, { "SHUTDOWN NOSAVE", 0 },
	};
	char info[8192] = "";
	int bad = -1;
	for (size_t i = 0; c && !c->err && i < sizeof(tries) / sizeof(tries[0]); i++) {
		r = redisCommand(c, tries[i].cmd);
		int ok = r && r->type != REDIS_REPLY_ERROR;
		if (r)
			freeReplyObject(r);
		if (ok != tries[i].ok && bad < 0)
			bad = (int)i;
	}
	r = c && !c->err ? redisCommand(c, "INFO") : NULL;
	if (r && r->type == REDIS_REPLY_STRING)
		snprintf(info, sizeof(info), "%s", r->str);
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
	farm_proc_kill(&redis, SIGKILL);
	LM_CHECK(refused, "the default user was let in");
	LM_CHECK(bad < 0, "as the farm's user, '%s' %s", bad >= 0 ? tries[bad].cmd : "",
		 bad >= 0 && tries[bad].ok ? "was refused" : "was allowed");
	LM_CHECK(strstr(info, "aof_enabled:1"), "append-only is off");
	LM_CHECK(strstr(info, "maxmemory_policy:noeviction"), "maxmemory policy is not noeviction");
}
