/* test_farm_split.c -- split jobs on a farm ("split": N column parts):
 * the image is the unsplit CLI render byte for byte, a lost part is
 * rendered again, and the split keys are gone after.  Real redis-server
 * and lumatrixd processes (farm_fixture.h, farm_jobs.h). */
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

/* Redis, an api node and two workers of farm_node_bin: NULL, or which
 * of them did not start. */
static const char *split_farm_start(struct proc *redis, struct proc *api, struct proc w[2])
{
	if (farm_redis_start(redis, 0) != 0)
		return "redis-server";
	if (farm_node(api, redis, "api", "api", NULL) != 0)
		return "api node";
	if (farm_node(&w[0], redis, "worker", "w0", NULL) != 0)
		return "worker 0";
	if (farm_node(&w[1], redis, "worker", "w1", NULL) != 0)
		return "worker 1";
	return NULL;
}

static void split_farm_stop(struct proc *redis, struct proc *api, struct proc w[2])
{
	for (int i = 0; i < 2; i++)
		farm_proc_kill(&w[i], SIGTERM);
	farm_proc_kill(api, SIGTERM);
	farm_proc_kill(redis, SIGTERM);
}

/* A job with "split": 4 on two workers: rows and clustering once (one
 * plan render), four part renders taken by any worker, and the image the
 * CLI renders unsplit, byte for byte; the split keys are gone after. */
LM_TEST(farm_split_job_equals_unsplit)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char id[32], state[32], body[512], cli[256], who[4][300];
	const char *why = split_farm_start(&redis, &api, w);
	LM_CHECK(!why, "%s did not start", why);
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
	LM_CHECK(farm_same_as_cli(api.port, id, cli, farm_why(), 512) == 0, "%s", farm_why());
	LM_CHECK(farm_job_field(&redis, id, "plan_renders", NULL, 0) == 1 &&
			 farm_job_field(&redis, id, "part_renders", NULL, 0) == 4 &&
			 farm_job_field(&redis, id, "renders", NULL, 0) == 1 &&
			 farm_job_field(&redis, id, "deliveries", NULL, 0) == 1,
		 "plan renders %lld, part renders %lld, final images %lld, deliveries %lld",
		 farm_job_field(&redis, id, "plan_renders", NULL, 0),
		 farm_job_field(&redis, id, "part_renders", NULL, 0),
		 farm_job_field(&redis, id, "renders", NULL, 0), farm_job_field(&redis, id, "deliveries", NULL, 0));
	int distinct = 0;
	for (int k = 0; k < 4; k++) {
		char f[32];
		snprintf(f, sizeof(f), "part_worker:%d", k);
		who[k][0] = 0;
		farm_job_field(&redis, id, f, who[k], sizeof(who[k]));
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
	split_farm_stop(&redis, &api, w);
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
	farm_node_bin = "tests/lumatrixd-hooks";
	const char *why = split_farm_start(&redis, &api, w);
	LM_CHECK(!why, "%s did not start", why);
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
	LM_CHECK(farm_same_as_cli(api.port, id, cli, farm_why(), 512) == 0, "%s", farm_why());
	LM_CHECK(farm_job_field(&redis, id, "plan_renders", NULL, 0) == 1 &&
			 farm_job_field(&redis, id, "part_renders", NULL, 0) == 5 &&
			 farm_job_field(&redis, id, "deliveries:1", NULL, 0) == 2 &&
			 farm_job_field(&redis, id, "deliveries", NULL, 0) == 1 &&
			 farm_job_field(&redis, id, "renders", NULL, 0) == 1,
		 "plan renders %lld, part renders %lld (4 + the lost one), part 1 delivered %lld, "
		 "the job %lld, final images %lld",
		 farm_job_field(&redis, id, "plan_renders", NULL, 0),
		 farm_job_field(&redis, id, "part_renders", NULL, 0),
		 farm_job_field(&redis, id, "deliveries:1", NULL, 0),
		 farm_job_field(&redis, id, "deliveries", NULL, 0), farm_job_field(&redis, id, "renders", NULL, 0));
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
	farm_node_bin = "lumatrixd";
	split_farm_stop(&redis, &api, w);
}

/* The part whose partial arrived last but one stores its last estimate
 * only after the part that completed the set stored the final image, and
 * before that part stores the job's end (the test build's hook, seed
 * 47806: the take thread of a part behind its render thread, as under
 * load).  That estimate must not replace the final image: the job's image
 * is still the unsplit CLI render, byte for byte. */
LM_TEST(farm_split_late_estimate_keeps_final)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char id[32], state[32], body[512], cli[256];
	farm_node_bin = "tests/lumatrixd-hooks";
	const char *why = split_farm_start(&redis, &api, w);
	LM_CHECK(!why, "%s did not start", why);
	snprintf(body, sizeof(body), FARM_SPLIT, 47806);
	LM_CHECK(farm_post_job(api.port, body, id, sizeof(id)) == 202, "POST split job");
	farm_wait_job(api.port, id, 90, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "split job with a late estimate: %s", state);
	LM_CHECK(farm_job_field(&redis, id, "hook_late_estimate", NULL, 0) == 1,
		 "the late estimate was not forced after the final image (hook_late_estimate %lld)",
		 farm_job_field(&redis, id, "hook_late_estimate", NULL, 0));
	snprintf(cli, sizeof(cli), FARM_SPLIT_CLI, 47806);
	int same = farm_same_as_cli(api.port, id, cli, farm_why(), 512) == 0;
	char exr[512], err[256];
	snprintf(exr, sizeof(exr), "%s/cli-%s.exr", lm_test_tmpdir(), id);
	struct lm_image *ref = lm_image_read_exr(exr, err, sizeof(err));
	redisContext *c = farm_redis_connect(redis.port);
	redisReply *r = redisCommand(c, "GET lm:job:%s:f32", id);
	size_t n = ref ? (size_t)ref->width * ref->height * 3 : 0, differ = 0;
	double worst = 0;
	if (ref && r && r->type == REDIS_REPLY_STRING && r->len == 8 + n * sizeof(float)) {
		const float *px = (const float *)(const void *)(r->str + 8);
		for (size_t i = 0; i < n; i++) {
			double d = fabs((double)px[i] - ref->rgb[i]) / fmax(fabs(ref->rgb[i]), 1e-30);
			differ += px[i] != ref->rgb[i];
			worst = fmax(worst, px[i] != ref->rgb[i] ? d : 0);
		}
	}
	LM_NOTE("the stored image against the CLI's: %zu of %zu floats differ, at most %.3g relative",
		differ, n, worst);
	if (r)
		freeReplyObject(r);
	redisFree(c);
	lm_image_free(ref);
	LM_CHECK(same, "%s", farm_why());
	farm_node_bin = "lumatrixd";
	split_farm_stop(&redis, &api, w);
}
