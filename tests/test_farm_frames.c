/* test_farm_frames.c -- frames jobs on the farm (server/farm_frames.h):
 * a per-frame method's range as frame-range tasks on any worker, a lost
 * task re-rendered, a tensor job as one task, and the api node's mirror
 * of every frame, checked against `lumatrix render --frames A:B` byte for
 * byte.  A real redis-server on a free loopback port and real lumatrixd
 * nodes, as tests/test_farm.c starts them; HTTP through daemon_client.h.
 */
#include "daemon_client.h"
#include "farm_fixture.h"
#include "frames.h"
#include "../server/job_parse.h"
#include "scene.h"

#include <hiredis/hiredis.h>
#include <sys/prctl.h>

/* The farm of a test: redis, one api node, two workers of bin. */
struct farm {
	struct proc redis, api, w[2];
	struct daemon apid;   /* the api node, for daemon_client's job calls */
};

static int farm_start(struct farm *f, const char *worker_bin)
{
	memset(f, 0, sizeof(*f));
	if (farm_redis_start(&f->redis, 0) ||
	    farm_node_start(&f->api, &f->redis, "lumatrixd", "api", "api", NULL) ||
	    farm_node_start(&f->w[0], &f->redis, worker_bin, "worker", "w0", NULL) ||
	    farm_node_start(&f->w[1], &f->redis, worker_bin, "worker", "w1", NULL))
		return -1;
	f->apid.pid = -1; /* not daemon_client's to stop */
	f->apid.port = f->api.port;
	return 0;
}

static void farm_stop(struct farm *f)
{
	for (int i = 0; i < 2; i++)
		farm_proc_kill(&f->w[i], SIGTERM);
	farm_proc_kill(&f->api, SIGTERM);
	farm_proc_kill(&f->redis, SIGTERM);
}

/* HGET lm:job:ID field as a number (-1 when absent). */
static long long job_field(const struct farm *f, const char *id, const char *field)
{
	redisContext *c = farm_redis_connect(f->redis.port);
	redisReply *r = c && !c->err ? redisCommand(c, "HGET lm:job:%s %s", id, field) : NULL;
	long long v = r && r->type == REDIS_REPLY_STRING ? atoll(r->str) : -1;
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
	return v;
}

/* The distinct values of HGET lm:job:ID PREFIX0..PREFIX(n-1). */
static int distinct_fields(const struct farm *f, const char *id, const char *prefix, int n)
{
	char seen[8][64];
	int k = 0;
	redisContext *c = farm_redis_connect(f->redis.port);
	for (int i = 0; i < n && c && !c->err; i++) {
		redisReply *r = redisCommand(c, "HGET lm:job:%s %s%d", id, prefix, i);
		if (r && r->type == REDIS_REPLY_STRING) {
			int dup = 0;
			for (int q = 0; q < k; q++)
				dup |= !strcmp(seen[q], r->str);
			if (!dup && k < 8)
				snprintf(seen[k++], 64, "%s", r->str);
		}
		if (r)
			freeReplyObject(r);
	}
	if (c)
		redisFree(c);
	return k;
}

/* The CLI's frames first..last of anim with args into scratch files
 * cli-TAG-NN.exr.  0 or -1. */
static int cli_frames(const char *tag, const char *args, int first, int last)
{
	char cmd[2048];
	snprintf(cmd, sizeof(cmd), "%s/lumatrix render anim %s --frames %d:%d --quiet -o %s/cli-%s-%%02d.exr",
		 lm_test_builddir(), args, first, last, lm_test_tmpdir(), tag);
	return system(cmd) == 0 ? 0 : -1;
}

/* Whether the api node serves frame n of job id (path: the frame's
 * image.exr, or the job's image.exr with n < 0 for the main image) as the
 * CLI's file of frame `as`, byte for byte.  0, or -1 with why. */
static int same_frame(const struct farm *f, const char *id, int n, const char *tag, int as,
		      char *why, size_t wl)
{
	char path[160], file[512], err[256];
	if (n >= 0)
		snprintf(path, sizeof(path), "/v1/jobs/%s/frames/%d/image.exr", id, n);
	else
		snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id);
	snprintf(file, sizeof(file), "%s/cli-%s-%02d.exr", lm_test_tmpdir(), tag, as);
	size_t len = 0;
	char *cli = lm_read_file(file, &len, err, sizeof(err));
	struct resp r = { 0 };
	int rc = -1;
	if (!cli)
		snprintf(why, wl, "%s", err);
	else if (http(f->api.port, "GET", path, NULL, 0, NULL, 10, &r) || r.status != 200)
		snprintf(why, wl, "GET %s: %d %.200s", path, r.status, r.body ? r.body : "");
	else if (r.len != len || memcmp(r.body, cli, len))
		snprintf(why, wl, "GET %s: %zu bytes, not the CLI's frame %d (%zu bytes)", path, r.len,
			 as, len);
	else
		rc = 0;
	resp_free(&r);
	free(cli);
	return rc;
}

/* The api node's document: frames_done and the number of frames listed
 * done. */
static void doc_frames(const struct farm *f, const char *id, int *frames_done, int *listed_done)
{
	struct daemon d = f->apid;
	json_t *o = get_job(&d, id);
	*frames_done = *listed_done = -1;
	if (!o)
		return;
	*frames_done = (int)json_integer_value(json_object_get(o, "frames_done"));
	json_t *a = json_object_get(o, "frames"), *e;
	size_t i;
	*listed_done = 0;
	json_array_foreach(a, i, e)
		*listed_done += !strcmp(json_string_value(json_object_get(e, "state")) ?: "", "done");
	json_decref(o);
}

static long long xlen(const struct farm *f)
{
	redisContext *c = farm_redis_connect(f->redis.port);
	redisReply *r = c && !c->err ? redisCommand(c, "XLEN lm:stream") : NULL;
	long long n = r && r->type == REDIS_REPLY_INTEGER ? r->integer : -1;
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
	return n;
}

/* anim at a tiny size: a frame renders in a fraction of a second */
#define ANIM_JSON "\"scene\":\"anim\",\"method\":\"mrcs\",\"width\":32,\"height\":24,\"spp\":1," \
		  "\"vpls\":300,\"rows\":20,\"columns\":40,\"visibility\":\"raytrace\""
#define ANIM_CLI "--method mrcs --width 32 --height 24 --spp 1 --vpls 300 --rows 20 --columns 40 " \
		 "--visibility raytrace"

/* What the farm's frame tasks rely on (frames.h): under a per-frame
 * method, frame n's image is the same whatever range it was rendered in. */
struct kept {
	struct lm_image *img[8];
	int first;
};

static int keep(void *ud, const struct lm_frame_out *o)
{
	struct kept *k = ud;
	int i = o->frame - k->first;
	if (i < 0 || i >= 8 || k->img[i])
		return 1;
	k->img[i] = lm_image_create(o->image->width, o->image->height);
	if (!k->img[i])
		return 1;
	memcpy(k->img[i]->rgb, o->image->rgb,
	       (size_t)o->image->width * o->image->height * 3 * sizeof(float));
	return 0;
}

LM_TEST(farm_frames_range_independent)
{
	char err[256] = "";
	struct lm_scene *sc = lm_scene_open("anim", NULL, err, sizeof(err));
	LM_CHECK(sc && sc->anim, "anim: %s", err);
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .width = 32, .height = 24,
				      .spp = 1, .vpls = 300, .rows = 20, .columns = 40, .seed = 1,
				      .visibility = LM_VIS_RAYTRACE, .frame_start = 2,
				      .frame_end = 6, .frame_end_set = 1 };
	struct kept whole = { .first = 2 }, part[3] = { { .first = 2 }, { .first = 4 }, { .first = 6 } };
	LM_CHECK(lm_render_frames(sc, &p, keep, NULL, &whole, NULL, err, sizeof(err)) == 0,
		 "frames 2..6: %s", err);
	/* the same range as tasks of 2, 2 and 1 frames */
	for (int t = 0; t < 3; t++) {
		p.frame_start = part[t].first;
		p.frame_end = t < 2 ? part[t].first + 1 : part[t].first;
		LM_CHECK(lm_render_frames(sc, &p, keep, NULL, &part[t], NULL, err, sizeof(err)) == 0,
			 "frames %d..%d: %s", p.frame_start, p.frame_end, err);
	}
	int same = 0;
	for (int n = 2; n <= 6; n++) {
		const struct lm_image *a = whole.img[n - 2], *b = part[(n - 2) / 2].img[(n - 2) % 2];
		LM_CHECK(a && b, "frame %d missing", n);
		same += !memcmp(a->rgb, b->rgb, (size_t)a->width * a->height * 3 * sizeof(float));
	}
	LM_CHECK(same == 5, "%d of frames 2..6 equal when rendered in parts (2..3, 4..5, 6)", same);
	for (int i = 0; i < 8; i++) {
		lm_image_free(whole.img[i]);
		for (int t = 0; t < 3; t++)
			lm_image_free(part[t].img[i]);
	}
	lm_scene_free(sc);
}

/* Frames 0..5 in tasks of 2 on two workers: three tasks, each frame's
 * EXR on the api node the CLI's, the job's own image its last frame. */
LM_TEST(farm_frames_tasks_equal_cli)
{
	struct farm f;
	char id[32], bad[32], state[32], *why = calloc(1, 512);
	LM_CHECK(farm_start(&f, "lumatrixd") == 0, "the farm did not start");
	LM_CHECK(post_job(&f.apid, "{" ANIM_JSON ",\"frame_start\":0,\"frame_end\":5,"
			  "\"frames_per_task\":2}", id, sizeof(id)) == 202, "POST frames job");
	LM_CHECK(post_job(&f.apid, "{" ANIM_JSON ",\"frame_start\":38,\"frame_end\":45}", bad,
			  sizeof(bad)) == 202, "POST frames job out of range");
	LM_CHECK(cli_frames("t", ANIM_CLI, 0, 5) == 0, "the CLI failed");
	wait_job(&f.apid, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "frames job: %s", state);
	for (int n = 0; n <= 5; n++)
		LM_CHECK(same_frame(&f, id, n, "t", n, why, 512) == 0, "%s", why);
	LM_CHECK(same_frame(&f, id, -1, "t", 5, why, 512) == 0, "the job's image: %s", why);
	int done = 0, listed = 0;
	doc_frames(&f, id, &done, &listed);
	LM_CHECK(done == 6 && listed == 6, "the api node's document: frames_done %d, %d listed done",
		 done, listed);
	LM_CHECK(job_field(&f, id, "tasks") == 3 && job_field(&f, id, "task_renders") == 3 &&
			 job_field(&f, id, "frames_done") == 6 && job_field(&f, id, "renders") == 1,
		 "tasks %lld, task renders %lld, frames stored final %lld, job ends %lld",
		 job_field(&f, id, "tasks"), job_field(&f, id, "task_renders"),
		 job_field(&f, id, "frames_done"), job_field(&f, id, "renders"));
	int workers = distinct_fields(&f, id, "task_worker:", 3);
	LM_NOTE("3 tasks rendered by %d workers", workers);
	LM_CHECK(workers == 2, "the tasks ran on %d workers", workers);
	LM_CHECK(xlen(&f) == 0, "the stream holds %lld entries", xlen(&f));
	wait_job(&f.apid, bad, 30, state, sizeof(state));
	struct daemon d = f.apid;
	json_t *o = get_job(&d, bad);
	const char *e = o ? json_string_value(json_object_get(o, "error")) : NULL;
	LM_CHECK(!strcmp(state, "failed") && e && strstr(e, "frames 38..45 out of range"),
		 "frames 38..45 of anim: %s, %s", state, e ? e : "no error");
	json_decref(o);
	farm_stop(&f);
	free(why);
}

/* The test build's hook kills the worker rendering frame task 1 (frames
 * 3..5) of a seed-51966 job once its first frame is stored final: the
 * task is taken over, its frames re-rendered, frame 3 stored final once,
 * and every frame still the CLI's. */
LM_TEST(farm_frames_worker_killed_mid_task)
{
	struct farm f;
	char id[32], state[32], *why = calloc(1, 512);
	LM_CHECK(farm_start(&f, "tests/lumatrixd-hooks") == 0, "the farm did not start");
	LM_CHECK(post_job(&f.apid, "{" ANIM_JSON ",\"seed\":51966,\"frame_start\":0,"
			  "\"frame_end\":5,\"frames_per_task\":3}", id, sizeof(id)) == 202,
		 "POST frames job");
	LM_CHECK(cli_frames("k", ANIM_CLI " --seed 51966", 0, 5) == 0, "the CLI failed");
	wait_job(&f.apid, id, 60, state, sizeof(state));
	int dead = 0;
	for (int i = 0; i < 2; i++)
		if (f.w[i].pid > 0 && waitpid(f.w[i].pid, NULL, WNOHANG) == f.w[i].pid)
			f.w[i].pid = 0, dead++;
	LM_CHECK(!strcmp(state, "done"), "frames job with a lost task: %s", state);
	LM_CHECK(dead == 1, "%d workers died (the hook kills one)", dead);
	for (int n = 0; n <= 5; n++)
		LM_CHECK(same_frame(&f, id, n, "k", n, why, 512) == 0, "%s", why);
	LM_CHECK(job_field(&f, id, "tdeliveries:1") == 2 && job_field(&f, id, "tdeliveries:0") == 1 &&
			 job_field(&f, id, "task_renders") == 3 &&
			 job_field(&f, id, "frames_done") == 6 && job_field(&f, id, "fv:3") >= 1 &&
			 job_field(&f, id, "renders") == 1,
		 "task 1 delivered %lld times, task 0 %lld, task renders %lld (2 + the lost one), "
		 "frames stored final %lld (6: none twice), job ends %lld",
		 job_field(&f, id, "tdeliveries:1"), job_field(&f, id, "tdeliveries:0"),
		 job_field(&f, id, "task_renders"), job_field(&f, id, "frames_done"),
		 job_field(&f, id, "renders"));
	int done = 0, listed = 0;
	doc_frames(&f, id, &done, &listed);
	LM_CHECK(done == 6 && listed == 6, "the api node's document: frames_done %d, %d listed done",
		 done, listed);
	LM_CHECK(xlen(&f) == 0, "the stream holds %lld entries", xlen(&f));
	farm_stop(&f);
	free(why);
}

/* A tensor job is one task (its clustering needs every frame's rows):
 * one worker renders it and publishes every frame, the CLI's. */
LM_TEST(farm_frames_tensor_one_task)
{
	struct farm f;
	char id[32], state[32], *why = calloc(1, 512);
	LM_CHECK(farm_start(&f, "lumatrixd") == 0, "the farm did not start");
	LM_CHECK(post_job(&f.apid, "{\"scene\":\"anim\",\"method\":\"tensor\",\"width\":32,"
			  "\"height\":24,\"spp\":1,\"vpls\":300,\"rows\":16,\"columns\":60,"
			  "\"visibility\":\"raytrace\",\"frame_start\":1,\"frame_end\":4,"
			  "\"frames_per_task\":1}", id, sizeof(id)) == 202, "POST tensor job");
	LM_CHECK(cli_frames("x", "--method tensor --width 32 --height 24 --spp 1 --vpls 300 "
			    "--rows 16 --columns 60 --visibility raytrace", 1, 4) == 0,
		 "the CLI failed");
	wait_job(&f.apid, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "tensor job: %s", state);
	for (int n = 1; n <= 4; n++)
		LM_CHECK(same_frame(&f, id, n, "x", n, why, 512) == 0, "%s", why);
	int done = 0, listed = 0;
	doc_frames(&f, id, &done, &listed);
	LM_CHECK(done == 4 && listed == 4, "the api node's document: frames_done %d, %d listed done",
		 done, listed);
	LM_CHECK(job_field(&f, id, "tasks") == -1 && job_field(&f, id, "deliveries") == 1 &&
			 job_field(&f, id, "frames_done") == 4 && job_field(&f, id, "renders") == 1,
		 "tasks %lld (none: one task), deliveries %lld, frames stored final %lld, job ends %lld",
		 job_field(&f, id, "tasks"), job_field(&f, id, "deliveries"),
		 job_field(&f, id, "frames_done"), job_field(&f, id, "renders"));
	LM_CHECK(xlen(&f) == 0, "the stream holds %lld entries", xlen(&f));
	farm_stop(&f);
	free(why);
}

/* "frames_per_task": an integer 1..100000, refused otherwise with the
 * field named; kept in the spec. */
LM_TEST(farm_frames_per_task_field)
{
	const char *bad[] = { "0", "-1", "100001", "2.5", "\"4\"", "true" };
	char body[256], field[64], err[256];
	struct lmd_jobspec js;
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		snprintf(body, sizeof(body), "{\"scene\":\"anim\",\"frames_per_task\":%s}", bad[i]);
		LM_CHECK(lmd_jobspec_parse(body, strlen(body), &js, field, sizeof(field), err,
					  sizeof(err)) == -EINVAL,
			 "frames_per_task %s accepted", bad[i]);
		LM_CHECK(!strcmp(field, "frames_per_task") &&
				 strstr(err, "frames_per_task: ") && strstr(err, "1..100000"),
			 "frames_per_task %s: field '%s', error '%s'", bad[i], field, err);
	}
	snprintf(body, sizeof(body), "{\"scene\":\"anim\",\"frame_end\":9,\"frames_per_task\":3}");
	LM_CHECK(lmd_jobspec_parse(body, strlen(body), &js, field, sizeof(field), err,
				  sizeof(err)) == 0 && js.frames_per_task == 3 && js.frames,
		 "frames_per_task 3: %s", err);
}

/* DELETE of a frames job while its tasks run: the job ends cancelled on
 * the api node, the frames it finished stay served, the tasks still on
 * the stream are dropped, and its progress while it ran was over all its
 * frames. */
LM_TEST(farm_frames_cancel_mid_range)
{
	struct farm f;
	char id[32], state[32], path[160];
	LM_CHECK(farm_start(&f, "lumatrixd") == 0, "the farm did not start");
	LM_CHECK(post_job(&f.apid, "{\"scene\":\"anim\",\"method\":\"mrcs\",\"width\":64,"
			  "\"height\":48,\"spp\":1,\"vpls\":2000,\"rows\":50,\"columns\":100,"
			  "\"visibility\":\"raytrace\",\"frame_start\":0,\"frame_end\":19,"
			  "\"frames_per_task\":2}", id, sizeof(id)) == 202, "POST frames job");
	int done = 0, listed = 0;
	double progress = -1;
	for (double t0 = now_s(); now_s() - t0 < 60 && done < 2; usleep(20000)) {
		struct daemon d = f.apid;
		json_t *o = get_job(&d, id);
		done = o ? (int)json_integer_value(json_object_get(o, "frames_done")) : 0;
		if (done >= 2)
			progress = json_number_value(json_object_get(o, "progress"));
		json_decref(o);
	}
	LM_CHECK(done >= 2, "no two frames done within 60 s");
	LM_NOTE("%d of 20 frames done: progress %.3f", done, progress);
	LM_CHECK(progress >= 0.9 * done / 20 && progress < 0.9, "progress %.3f with %d of 20 frames "
		 "done", progress, done);
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(f.api.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0, "DELETE");
	resp_free(&r);
	wait_job(&f.apid, id, 30, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "cancelled frames job: %s", state);
	long long left = -1;
	for (double t0 = now_s(); now_s() - t0 < 20 && left != 0; usleep(50000))
		left = xlen(&f);
	LM_CHECK(left == 0, "the stream still holds %lld entries", left);
	long long stored = job_field(&f, id, "frames_done");
	LM_CHECK(stored >= 2 && stored < 20, "%lld frames stored final", stored);
	doc_frames(&f, id, &done, &listed);
	struct daemon d = f.apid;
	json_t *o = get_job(&d, id), *e;
	size_t i;
	int first_done = -1;
	json_array_foreach(json_object_get(o, "frames"), i, e)
		if (first_done < 0 &&
		    !strcmp(json_string_value(json_object_get(e, "state")) ?: "", "done"))
			first_done = (int)json_integer_value(json_object_get(e, "frame"));
	json_decref(o);
	snprintf(path, sizeof(path), "/v1/jobs/%s/frames/%d/image.exr", id, first_done);
	LM_CHECK(http(f.api.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "frame %d, finished, of the cancelled job: %d", first_done, r.status);
	resp_free(&r);
	LM_CHECK(listed >= 2 && listed < 20, "%d frames listed done", listed);
	farm_stop(&f);
}
