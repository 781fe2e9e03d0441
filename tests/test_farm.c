/* test_farm.c -- the farm end to end: a real redis-server on a free
 * loopback port in a scratch folder (appendonly, no snapshots), real
 * lumatrixd processes in their roles, talked to over HTTP as clients
 * would (daemon_client.h's HTTP client), and Redis read directly to count
 * deliveries and renders. */
#include "daemon_client.h"
#include "farm_fixture.h"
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

/* One request with a NUL-terminated body (or none) through
 * daemon_client.h's client. */
static int farm_http(int port, const char *method, const char *path, const char *body,
		     double timeout, struct resp *r)
{
	return http(port, method, path, body, body ? strlen(body) : 0, NULL, timeout, r);
}

/* The daemon binary node_start runs, under the build folder. */
static const char *node_bin = "lumatrixd";

/* lumatrixd --role ROLE against redis (farm_fixture.h), node_bin's. */
static int node_start(struct proc *p, const struct proc *redis, const char *role, const char *name,
		      const char *extra)
{
	return farm_node_start(p, redis, node_bin, role, name, extra);
}

static int farm_post_job(int port, const char *json, char *id, size_t idlen)
{
	struct resp r;
	if (farm_http(port, "POST", "/v1/jobs", json, 10, &r))
		return -1;
	const char *p = strstr(r.body, "\"id\":\"");
	if (r.status == 202 && p)
		snprintf(id, idlen, "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	int st = r.status;
	resp_free(&r);
	return st;
}

/* The job's state as one api node reports it, waiting up to timeout
 * seconds for it to finish. */
static void farm_wait_job(int port, const char *id, double timeout, char *state, size_t n)
{
	char path[128];
	snprintf(path, sizeof(path), "/v1/jobs/%.100s", id);
	snprintf(state, n, "timeout");
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(30000)) {
		struct resp r;
		if (farm_http(port, "GET", path, NULL, 5, &r))
			continue;
		const char *p = strstr(r.body, "\"state\":\"");
		int fin = p && (!strncmp(p + 9, "done", 4) || !strncmp(p + 9, "failed", 6) ||
				!strncmp(p + 9, "cancelled", 9));
		if (fin) {
			snprintf(state, n, "%.*s", (int)strcspn(p + 9, "\""), p + 9);
			if (strcmp(state, "done"))
				LM_NOTE("job %s: %s", id, r.body);
		}
		resp_free(&r);
		if (fin)
			return;
	}
}

/* HGET lm:job:ID field as a number (-1 when absent). */
static long long job_field(const struct proc *redis, const char *id, const char *field,
			   char *str, size_t slen)
{
	redisContext *c = farm_redis_connect(redis->port);
	redisReply *r = c && !c->err ? redisCommand(c, "HGET lm:job:%s %s", id, field) : NULL;
	long long v = -1;
	if (r && r->type == REDIS_REPLY_STRING) {
		v = atoll(r->str);
		if (str)
			snprintf(str, slen, "%s", r->str);
	}
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
	return v;
}

/* Fetches the job's EXR from an api node and compares it byte for byte
 * with the CLI's for cli_args.  0 equal, else -1 with why. */
/* Whether the api node's image.png of job id shows the pixels of png
 * (the CLI's file of the same render): decoded and compared, because the
 * daemon and the CLI compress at different levels.  A job that named no
 * exposure is the case that matters: the api node never loads the scene
 * whose exposure the worker resolved. */
static int same_png(int port, const char *id, const char *png, char *why, size_t wl)
{
	char path[128], err[256];
	size_t n = 0;
	char *cli = lm_read_file(png, &n, err, sizeof(err));
	struct lm_texture a = { 0 }, b = { 0 };
	struct resp r = { 0 };
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", id);
	int rc = -1;
	if (!cli)
		snprintf(why, wl, "%s", err);
	else if (farm_http(port, "GET", path, NULL, 10, &r) || r.status != 200)
		snprintf(why, wl, "GET %s failed", path);
	else if (lm_texture_decode(r.body, r.len, &a, err, sizeof(err)) ||
		 lm_texture_decode(cli, n, &b, err, sizeof(err)))
		snprintf(why, wl, "job %s: PNG: %s", id, err);
	else if (a.width != b.width || a.height != b.height ||
		 memcmp(a.rgba, b.rgba, (size_t)a.width * a.height * 4))
		snprintf(why, wl, "job %s: the api node's PNG shows other pixels than the CLI's", id);
	else
		rc = 0;
	if (r.body)
		resp_free(&r);
	free(a.rgba);
	free(b.rgba);
	free(cli);
	return rc;
}

/* Whether job id's final EXR on the api node is the CLI's byte for byte,
 * and its PNG the CLI's pixels. */
static int same_as_cli(int port, const char *id, const char *cli_args, char *why, size_t wl)
{
	char cmd[2048], exr[512], png[512], path[128];
	snprintf(exr, sizeof(exr), "%s/cli-%s.exr", lm_test_tmpdir(), id);
	snprintf(png, sizeof(png), "%s/cli-%s.png", lm_test_tmpdir(), id);
	snprintf(cmd, sizeof(cmd), "%s/lumatrix render cornell %s --quiet -o %s -o %s",
		 lm_test_builddir(), cli_args, exr, png);
	if (system(cmd) != 0) {
		snprintf(why, wl, "CLI failed: %.400s", cmd);
		return -1;
	}
	size_t n = 0;
	char err[256];
	char *cli = lm_read_file(exr, &n, err, sizeof(err));
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	int rc = -1;
	if (!cli)
		snprintf(why, wl, "%s", err);
	else if (farm_http(port, "GET", path, NULL, 10, &r) || r.status != 200)
		snprintf(why, wl, "GET %s failed", path);
	else if (r.len != n || memcmp(r.body, cli, n))
		snprintf(why, wl, "job %s: its EXR (%zu bytes) differs from the CLI's (%zu)", id,
			 r.len, n);
	else
		rc = same_png(port, id, png, why, wl);
	if (r.body)
		resp_free(&r);
	free(cli);
	return rc;
}

static char *why_buf(void)
{
	static char why[512];
	return why;
}

#define FARM_SMALL "\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":32,\"height\":32," \
		   "\"vpls\":1000,\"rows\":30,\"columns\":60,\"visibility\":\"raytrace\""
#define FARM_SMALL_CLI "--method mrcs --width 32 --height 32 --vpls 1000 --rows 30 --columns 60 " \
		       "--visibility raytrace"
#define FARM_SLOW "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":96,\"height\":96," \
		  "\"vpls\":4000,\"rows\":50,\"columns\":100,\"passes\":8,\"seed\":5," \
		  "\"visibility\":\"raytrace\"}"
#define FARM_SLOW_CLI "--method mrcs --width 96 --height 96 --vpls 4000 --rows 50 --columns 100 " \
		      "--passes 8 --seed 5 --visibility raytrace"

/* One api, two workers, 20 jobs; the worker rendering the slow one is
 * SIGKILLed mid-job: the other takes it over after --claim-after, every
 * job ends done exactly once, and the images are the CLI's. */
LM_TEST(farm_worker_killed_mid_job)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char why[512], ids[20][32], state[32], worker[300];
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&w[0], &redis, "worker", "w0", NULL) == 0, "worker 0 did not start");
	LM_CHECK(node_start(&w[1], &redis, "worker", "w1", NULL) == 0, "worker 1 did not start");
	LM_CHECK(farm_post_job(api.port, FARM_SLOW, ids[0], sizeof(ids[0])) == 202, "POST slow job");
	for (int i = 1; i < 20; i++) {
		char body[512];
		snprintf(body, sizeof(body), "{" FARM_SMALL ",\"seed\":%d}", i);
		LM_CHECK(farm_post_job(api.port, body, ids[i], sizeof(ids[i])) == 202, "POST job %d", i);
	}
	/* the slow job's worker, once it has published an image (mid-job) */
	pid_t victim = 0;
	for (double t0 = now_s(); !victim && now_s() - t0 < 30; usleep(10000))
		if (job_field(&redis, ids[0], "version", NULL, 0) >= 1 &&
		    job_field(&redis, ids[0], "worker", worker, sizeof(worker)) >= 0) {
			char state0[32] = "";
			job_field(&redis, ids[0], "state", state0, sizeof(state0));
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
		LM_CHECK(job_field(&redis, ids[i], "renders", NULL, 0) == 1,
			 "job %s stored %lld final images", ids[i],
			 job_field(&redis, ids[i], "renders", NULL, 0));
	}
	LM_CHECK(job_field(&redis, ids[0], "deliveries", NULL, 0) == 2,
		 "the slow job was delivered %lld times, expected 2 (killed once)",
		 job_field(&redis, ids[0], "deliveries", NULL, 0));
	LM_CHECK(same_as_cli(api.port, ids[0], FARM_SLOW_CLI, why, sizeof(why)) == 0, "%s", why);
	char cli[256];
	snprintf(cli, sizeof(cli), FARM_SMALL_CLI " --seed %d", 7);
	LM_CHECK(same_as_cli(api.port, ids[7], cli, why, sizeof(why)) == 0, "%s", why);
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
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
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
	LM_CHECK(same_as_cli(api.port, id, FARM_SMALL_CLI " --passes 32 --seed 1 --threads 3",
			     why_buf(), 512) == 0,
		 "%s", why_buf());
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
	LM_CHECK(node_start(&a, &redis, "api", "api-a", NULL) == 0, "api a did not start");
	LM_CHECK(node_start(&b, &redis, "api", "api-b", NULL) == 0, "api b did not start");
	LM_CHECK(node_start(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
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
	LM_CHECK(same_as_cli(b.port, id, FARM_SLOW_CLI, why_buf(), 512) == 0, "%s", why_buf());
	/* cancel across nodes: submitted on a, running on w, DELETE on b */
	LM_CHECK(farm_post_job(a.port, FARM_SLOW, id2, sizeof(id2)) == 202, "POST on a");
	for (t0 = now_s(); now_s() - t0 < 20; usleep(10000)) {
		job_field(&redis, id2, "state", state, sizeof(state));
		if (!strcmp(state, "running") && job_field(&redis, id2, "version", NULL, 0) >= 1)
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
	LM_CHECK(job_field(&redis, id2, "state", NULL, 0) == -1, "keys of a deleted job remain");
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
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&api2, &redis, "api", "api2", NULL) == 0, "api node 2 did not start");
	LM_CHECK(node_start(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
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
	LM_CHECK(same_as_cli(api.port, id, FARM_SMALL_CLI " --seed 4", why_buf(), 512) == 0, "%s",
		 why_buf());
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
		job_field(&redis, "j-other", "state", state, sizeof(state));
		if (!strcmp(state, "failed"))
			break;
	}
	job_field(&redis, "j-other", "error", error, sizeof(error));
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
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	LM_CHECK(farm_post_job(api.port, FARM_SLOW, ids[0], sizeof(ids[0])) == 202, "POST slow");
	for (int i = 1; i < 6; i++) {
		char body[512];
		snprintf(body, sizeof(body), "{" FARM_SMALL ",\"seed\":%d}", 20 + i);
		LM_CHECK(farm_post_job(api.port, body, ids[i], sizeof(ids[i])) == 202, "POST %d", i);
	}
	for (double t0 = now_s(); now_s() - t0 < 20; usleep(10000)) {
		job_field(&redis, ids[0], "state", state, sizeof(state));
		if (!strcmp(state, "running") && job_field(&redis, ids[0], "version", NULL, 0) >= 1)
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
		LM_CHECK(job_field(&redis, ids[i], "renders", NULL, 0) == 1, "job %s stored %lld times",
			 ids[i], job_field(&redis, ids[i], "renders", NULL, 0));
	}
	LM_CHECK(same_as_cli(api.port, ids[0], FARM_SLOW_CLI, why_buf(), 512) == 0, "%s", why_buf());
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
	node_bin = "tests/lumatrixd-hooks";
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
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
		if (w.pid <= 0 && node_start(&w, &redis, "worker", "w", "2") != 0) {
			w.pid = 0;
			crashes++;
		}
		job_field(&redis, id, "state", state, sizeof(state));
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
	node_bin = "lumatrixd";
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
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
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
			job_field(&redis, r->element[0]->str, "state", st, sizeof(st));
			if (!strcmp(st, "running") &&
			    job_field(&redis, r->element[0]->str, "version", NULL, 0) >= 1)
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

/* --- nginx in front (deploy/nginx/lumatrix.conf) --- */

/* Connects to port and sends GET path; the socket, or -1. */
static int open_get(int port, const char *path)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port) };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	struct timeval tv = { 0, 200000 };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	char head[512];
	int hn = snprintf(head, sizeof(head), "GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", path);
	if (connect(fd, (struct sockaddr *)&sa, sizeof(sa)) ||
	    send(fd, head, (size_t)hn, MSG_NOSIGNAL) != hn) {
		close(fd);
		return -1;
	}
	return fd;
}

/* Reads fd until needle has arrived (binary-safe) or timeout seconds
 * pass; 1 if it came. */
static int read_until(int fd, const char *needle, size_t nlen, double timeout)
{
	size_t cap = 1 << 20, len = 0;
	char *buf = malloc(cap);
	int found = 0;
	for (double t0 = now_s(); !found && now_s() - t0 < timeout && len < cap;) {
		ssize_t n = recv(fd, buf + len, cap - len, 0);
		if (n == 0)
			break;
		if (n > 0)
			len += (size_t)n;
		found = memmem(buf, len, needle, nlen) != NULL;
	}
	free(buf);
	return found;
}

static int job_finished(int port, const char *id)
{
	char path[128];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	if (farm_http(port, "GET", path, NULL, 10, &r))
		return -1;
	int done = strstr(r.body, "\"state\":\"done\"") || strstr(r.body, "\"state\":\"failed\"") ||
		   strstr(r.body, "\"state\":\"cancelled\"");
	resp_free(&r);
	return done;
}

/* What fd sends within secs seconds (SO_RCVTIMEO paces the loop), appended
 * to a growing buffer; eof set when the peer closes. */
struct sink {
	char *buf;
	size_t len, cap;
	int eof;
};

static void sink_read(int fd, struct sink *s, double secs)
{
	for (double t0 = now_s(); !s->eof && now_s() - t0 < secs;) {
		if (s->cap - s->len < 65536) {
			char *b = realloc(s->buf, s->cap + (1 << 20));
			if (!b)
				return;
			s->buf = b;
			s->cap += 1 << 20;
		}
		ssize_t n = recv(fd, s->buf + s->len, s->cap - s->len, 0);
		if (n == 0)
			s->eof = 1;
		else if (n > 0)
			s->len += (size_t)n;
	}
}

/* Bytes of the last whole PNG part in s: from the IEND before the last one
 * (or the start) to the last; 0 while there is none. */
static size_t sink_last_part(const struct sink *s)
{
	const char *prev = s->buf, *last = NULL, *end = s->buf + s->len;
	for (const char *p = s->buf; p && (p = memmem(p, (size_t)(end - p), "IEND", 4)); p += 4) {
		if (last)
			prev = last;
		last = p;
	}
	return last ? (size_t)(last - prev) : 0;
}

static int sink_count(const struct sink *s, const char *needle, size_t nlen)
{
	int n = 0;
	for (const char *p = s->buf, *end = s->buf + s->len;
	     p && (p = memmem(p, (size_t)(end - p), needle, nlen)); p += nlen)
		n++;
	return n;
}

/* FARM_SLOW at 192x144: parts of more than 8 KiB, past nginx's 4 KiB
 * buffers (the exposure is given, as it was when a job without one showed
 * black frames on api nodes: same_png checks that case now). */
#define FARM_STREAM "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":192,\"height\":144," \
		    "\"exposure\":0,\"vpls\":4000,\"rows\":50,\"columns\":100,\"passes\":8," \
		    "\"seed\":5,\"visibility\":\"raytrace\"}"

/* Debian's nginx, as a normal user (nobody, when the tests run as root),
 * with the committed conf in front of two api nodes: only the upstream's
 * ports, the log folder and the TLS lines (listen 443 ssl, certificates)
 * are replaced (farm_nginx_start; its files live outside the checkout,
 * so the test passes wherever the checkout is).  Nothing on /events and /stream may wait in nginx: with the
 * worker stopped (SIGSTOP) the api nodes write nothing more, so whatever
 * they wrote must already be through nginx -- the first SSE event of a
 * queued job, and every multipart part a direct connection to an api node
 * got.  With proxy_buffering on, nginx holds the tail of a part that spans
 * its buffers until more comes, which fails the stream check (a 0.9 KB SSE
 * event fits one buffer and goes on even then).  A .glb upload passes. */
LM_TEST(farm_behind_nginx)
{
	struct proc redis = { 0 }, api[2] = { { 0 } }, w = { 0 };
	struct farm_nginx nginx;
	struct proc *const ngx = &nginx.p;
	char id[32], path[1100], err[512];
	struct resp r;
	if (access("/usr/sbin/nginx", X_OK)) {
		LM_NOTE("no /usr/sbin/nginx (deploy/install-deps.sh installs nginx-light): skipped");
		return;
	}
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(node_start(&api[0], &redis, "api", "api0", NULL) == 0, "api node 0 did not start");
	LM_CHECK(node_start(&api[1], &redis, "api", "api1", NULL) == 0, "api node 1 did not start");
	LM_CHECK(node_start(&w, &redis, "worker", "w", NULL) == 0, "worker did not start");
	LM_CHECK(farm_nginx_start(&nginx, api[0].port, api[1].port, 0, err, sizeof(err)) == 0,
		 "%s", err);
	int up = 0;
	for (int i = 0; i < 100 && !up; i++, usleep(50000))
		if (farm_http(ngx->port, "GET", "/healthz", NULL, 2, &r) == 0) {
			up = r.status == 200;
			resp_free(&r);
		}
	LM_CHECK(up, "nginx did not answer /healthz (see %s)", nginx.error_log);

	/* the worker stopped: the job stays queued, its feed says so once
	 * (the next write would be a keep-alive, SSE_KEEPALIVE = 15 s later) */
	LM_CHECK(kill(w.pid, SIGSTOP) == 0, "SIGSTOP the worker");
	LM_CHECK(farm_post_job(ngx->port, FARM_STREAM, id, sizeof(id)) == 202, "POST through nginx");
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	int fd = open_get(ngx->port, path);
	LM_CHECK(fd >= 0, "no event feed");
	double t0 = now_s();
	int ev = read_until(fd, "event: progress", 15, 5);
	double t_event = now_s() - t0;
	close(fd);
	LM_CHECK(ev, "the queued job's first SSE event did not come through nginx in 5 s "
		     "(nothing else is written: does nginx buffer /events?)");

	/* the stream, through nginx and straight from an api node, until the
	 * direct one has a whole part of more than 8 KiB (the preview is
	 * smaller); then the worker stops again */
	snprintf(path, sizeof(path), "/v1/jobs/%s/stream", id);
	int fdn = open_get(ngx->port, path), fdd = open_get(api[1].port, path);
	LM_CHECK(fdn >= 0 && fdd >= 0, "no stream");
	struct sink sn = { 0 }, sd = { 0 };
	LM_CHECK(kill(w.pid, SIGCONT) == 0, "SIGCONT the worker");
	t0 = now_s();
	while (sink_last_part(&sd) <= 8192 && !sd.eof && now_s() - t0 < 60)
		sink_read(fdd, &sd, 0.01);
	kill(w.pid, SIGSTOP);
	double t_direct = now_s() - t0;
	int finished = job_finished(api[1].port, id);
	size_t part_bytes = sink_last_part(&sd);
	/* what the api nodes wrote before the stop, read for up to 5 s more */
	double t1 = now_s();
	int nd = 0, nn = 0;
	do {
		sink_read(fdd, &sd, 0.2);
		sink_read(fdn, &sn, 0.2);
		nd = sink_count(&sd, "IEND", 4);
		nn = sink_count(&sn, "IEND", 4);
	} while (nn < nd && now_s() - t1 < 5);
	close(fdn);
	close(fdd);
	free(sn.buf);
	free(sd.buf);
	kill(w.pid, SIGCONT);
	LM_CHECK(part_bytes > 8192, "no PNG part of more than 8 KiB came straight from the api node "
		 "in 60 s (the last: %zu bytes)", part_bytes);
	LM_CHECK(finished == 0, "the job had ended when the part came (%.2f s)", t_direct);
	LM_CHECK(nn == nd,
		 "with the worker stopped, %d whole PNG parts came straight from the api node "
		 "but %d through nginx in 5 s (does nginx buffer /stream?)", nd, nn);
	LM_NOTE("through nginx: the queued job's first event %.2f s after the feed opened; "
		"with the worker stopped %.2f s after the stream opened, %d whole part(s) (the last "
		"%zu bytes), as many as straight from the api node", t_event, t_direct, nn, part_bytes);
	char state[32];
	farm_wait_job(ngx->port, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s through nginx ended %s", id, state);

	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	size_t len = 0;
	char *glb = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(glb, "%s", err);
	int st = http(ngx->port, "POST", "/v1/scenes?name=viaproxy", glb, len, NULL, 20, &r) == 0
			 ? r.status : -1;
	if (st >= 0)
		resp_free(&r);
	free(glb);
	LM_CHECK(st == 201, "upload of %zu bytes through nginx: %d", len, st);
	farm_nginx_stop(&nginx);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api[0], SIGTERM);
	farm_proc_kill(&api[1], SIGTERM);
	farm_proc_kill(&redis, SIGKILL);
}

/* --- split jobs --- */

#define FARM_SPLIT "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":96,\"height\":96," \
		   "\"vpls\":4000,\"rows\":50,\"columns\":400,\"visibility\":\"raytrace\"," \
		   "\"split\":4,\"seed\":%d}"
#define FARM_SPLIT_CLI "--method mrcs --width 96 --height 96 --vpls 4000 --rows 50 " \
		       "--columns 400 --visibility raytrace --seed %d"

/* EXISTS of every key of a split job that should be gone once it ended. */
static long long split_keys_left(redisContext *c, const char *id)
{
	redisReply *r = redisCommand(c, "EXISTS lm:job:%s:plan lm:job:%s:parts lm:job:%s:part:0 "
					"lm:job:%s:part:3 lm:job:%s:est:0 lm:job:%s:est:3",
				     id, id, id, id, id, id);
	long long n = r && r->type == REDIS_REPLY_INTEGER ? r->integer : -1;
	if (r)
		freeReplyObject(r);
	return n;
}

/* The mean of a stored f32 image (int32 width, height, then floats). */
static double f32_mean(const char *buf, size_t len)
{
	int32_t wh[2];
	if (len < 8)
		return -1;
	memcpy(wh, buf, 8);
	size_t n = (size_t)wh[0] * wh[1] * 3;
	if (len != 8 + n * sizeof(float))
		return -1;
	const float *px = (const float *)(const void *)(buf + 8);
	double s = 0;
	for (size_t i = 0; i < n; i++)
		s += px[i];
	return s / (double)n;
}

/* A job with "split": 4 on two workers: rows and clustering once (one
 * plan render), four part renders taken by any worker, and the image the
 * CLI renders unsplit, byte for byte; the split keys are gone after. */
LM_TEST(farm_split_job_equals_unsplit)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char id[32], state[32], body[512], cli[256], who[4][300];
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&w[0], &redis, "worker", "w0", NULL) == 0, "worker 0 did not start");
	LM_CHECK(node_start(&w[1], &redis, "worker", "w1", NULL) == 0, "worker 1 did not start");
	snprintf(body, sizeof(body), FARM_SPLIT, 3);
	LM_CHECK(farm_post_job(api.port, body, id, sizeof(id)) == 202, "POST split job");
	farm_wait_job(api.port, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "split job: %s", state);
	char path[128];
	struct resp doc;
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(farm_http(api.port, "GET", path, NULL, 5, &doc) == 0 && strstr(doc.body, "\"split\":4"),
		 "the document does not show the split: %s", doc.body ? doc.body : "");
	resp_free(&doc);
	snprintf(cli, sizeof(cli), FARM_SPLIT_CLI, 3);
	LM_CHECK(same_as_cli(api.port, id, cli, why_buf(), 512) == 0, "%s", why_buf());
	LM_CHECK(job_field(&redis, id, "plan_renders", NULL, 0) == 1 &&
			 job_field(&redis, id, "part_renders", NULL, 0) == 4 &&
			 job_field(&redis, id, "renders", NULL, 0) == 1 &&
			 job_field(&redis, id, "deliveries", NULL, 0) == 1,
		 "plan renders %lld, part renders %lld, final images %lld, deliveries %lld",
		 job_field(&redis, id, "plan_renders", NULL, 0),
		 job_field(&redis, id, "part_renders", NULL, 0),
		 job_field(&redis, id, "renders", NULL, 0), job_field(&redis, id, "deliveries", NULL, 0));
	int distinct = 0;
	for (int k = 0; k < 4; k++) {
		char f[32];
		snprintf(f, sizeof(f), "part_worker:%d", k);
		who[k][0] = 0;
		job_field(&redis, id, f, who[k], sizeof(who[k]));
		LM_CHECK(who[k][0], "part %d: no worker recorded", k);
		int seen = 0;
		for (int q = 0; q < k; q++)
			seen |= !strcmp(who[q], who[k]);
		distinct += !seen;
	}
	LM_NOTE("split 4: the parts rendered on %d distinct workers", distinct);
	/* the same through `lumatrix submit --split 4`: the CLI's bytes */
	char cmd[1024], out[512], ref[512], err[256];
	snprintf(out, sizeof(out), "%s/split-submit.exr", lm_test_tmpdir());
	snprintf(ref, sizeof(ref), "%s/cli-%s.exr", lm_test_tmpdir(), id);
	snprintf(cmd, sizeof(cmd), "%s/lumatrix submit --server http://127.0.0.1:%d cornell %s "
		 "--split 4 -o %s --quiet", lm_test_builddir(), api.port, cli, out);
	LM_CHECK(system(cmd) == 0, "submit --split failed: %s", cmd);
	size_t na = 0, nb = 0;
	char *a = lm_read_file(out, &na, err, sizeof(err)), *b = lm_read_file(ref, &nb, err,
									  sizeof(err));
	LM_CHECK(a && b && na == nb && !memcmp(a, b, na), "submit --split 4: not the CLI's EXR");
	free(a);
	free(b);
	redisContext *c = farm_redis_connect(redis.port);
	LM_CHECK(split_keys_left(c, id) == 0, "split keys left after the job ended");
	redisReply *r = redisCommand(c, "XLEN lm:stream");
	LM_CHECK(r && r->integer == 0, "the stream holds %lld entries", r ? r->integer : -1);
	freeReplyObject(r);
	redisFree(c);
	for (int i = 0; i < 2; i++)
		farm_proc_kill(&w[i], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* A worker killed while it renders a part of a split job (the test
 * build's hook: part 1 of seed 48879, at its first estimate, on its
 * first delivery): only that part is rendered again, by the other worker
 * after --claim-after; the image is still the unsplit one.  While the
 * lost part waits, the job's image combines the parts that arrived and
 * estimates the whole (its mean near the final's, not 3/4 of it). */
LM_TEST(farm_split_lost_part_rerendered)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char id[32], state[32], body[512], cli[256];
	node_bin = "tests/lumatrixd-hooks";
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(node_start(&api, &redis, "api", "api", NULL) == 0, "api node did not start");
	LM_CHECK(node_start(&w[0], &redis, "worker", "w0", NULL) == 0, "worker 0 did not start");
	LM_CHECK(node_start(&w[1], &redis, "worker", "w1", NULL) == 0, "worker 1 did not start");
	snprintf(body, sizeof(body), FARM_SPLIT, 48879);
	LM_CHECK(farm_post_job(api.port, body, id, sizeof(id)) == 202, "POST split job");
	/* the job's image and its parts in, read at one instant */
	redisContext *c = farm_redis_connect(redis.port);
	double mean3 = -1;
	int dead = 0;
	for (double t0 = now_s(); now_s() - t0 < 30 && mean3 < 0; usleep(5000)) {
		for (int i = 0; i < 2; i++)
			if (w[i].pid > 0 && waitpid(w[i].pid, NULL, WNOHANG) == w[i].pid)
				w[i].pid = 0, dead++;
		redisReply *r = redisCommand(c, "EVAL %s 2 lm:job:%s:parts lm:job:%s:f32",
					     "return {redis.call('SCARD', KEYS[1]), "
					     "redis.call('GET', KEYS[2])}", id, id);
		if (r && r->type == REDIS_REPLY_ARRAY && r->elements == 2 &&
		    r->element[0]->integer == 3 && r->element[1]->type == REDIS_REPLY_STRING)
			mean3 = f32_mean(r->element[1]->str, r->element[1]->len);
		if (r)
			freeReplyObject(r);
	}
	farm_wait_job(api.port, id, 60, state, sizeof(state));
	for (int i = 0; i < 2; i++)
		if (w[i].pid > 0 && waitpid(w[i].pid, NULL, WNOHANG) == w[i].pid)
			w[i].pid = 0, dead++;
	LM_CHECK(!strcmp(state, "done"), "split job with a lost part: %s", state);
	LM_CHECK(dead == 1, "%d workers died (the hook kills one)", dead);
	snprintf(cli, sizeof(cli), FARM_SPLIT_CLI, 48879);
	LM_CHECK(same_as_cli(api.port, id, cli, why_buf(), 512) == 0, "%s", why_buf());
	LM_CHECK(job_field(&redis, id, "plan_renders", NULL, 0) == 1 &&
			 job_field(&redis, id, "part_renders", NULL, 0) == 5 &&
			 job_field(&redis, id, "deliveries:1", NULL, 0) == 2 &&
			 job_field(&redis, id, "deliveries", NULL, 0) == 1 &&
			 job_field(&redis, id, "renders", NULL, 0) == 1,
		 "plan renders %lld, part renders %lld (4 + the lost one), part 1 delivered %lld, "
		 "the job %lld, final images %lld",
		 job_field(&redis, id, "plan_renders", NULL, 0),
		 job_field(&redis, id, "part_renders", NULL, 0),
		 job_field(&redis, id, "deliveries:1", NULL, 0),
		 job_field(&redis, id, "deliveries", NULL, 0), job_field(&redis, id, "renders", NULL, 0));
	redisReply *r = redisCommand(c, "GET lm:job:%s:f32", id);
	double mean = r && r->type == REDIS_REPLY_STRING ? f32_mean(r->str, r->len) : -1;
	if (r)
		freeReplyObject(r);
	LM_CHECK(mean3 > 0 && mean > 0, "no image with three parts in (%.4g) or at the end (%.4g)",
		 mean3, mean);
	LM_NOTE("with 3 of 4 parts in, the job's image has %.3f of the final mean", mean3 / mean);
	LM_CHECK(fabs(mean3 / mean - 1) < 0.1, "the combined image's mean is %.3f of the final's",
		 mean3 / mean);
	LM_CHECK(split_keys_left(c, id) == 0, "split keys left after the job ended");
	r = redisCommand(c, "XLEN lm:stream");
	LM_CHECK(r && r->integer == 0, "the stream holds %lld entries", r ? r->integer : -1);
	freeReplyObject(r);
	redisFree(c);
	node_bin = "lumatrixd";
	for (int i = 0; i < 2; i++)
		farm_proc_kill(&w[i], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}
