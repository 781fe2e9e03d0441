/* test_farm_mirror.c -- what an api node's mirror of a farm job shows
 * at its end: the final state and the event that says so stored in one
 * step (every state Redis went through, replayed from its append-only
 * file, and the end of an SSE feed), and a job document equal to the
 * local daemon's where the worker resolves it (ignored_extensions).
 * Real redis-server and lumatrixd processes (farm_fixture.h). */
#include "daemon_client.h"
#include "farm_fixture.h"
#include "test.h"
#include "util.h"

#include <dirent.h>
#include <hiredis/hiredis.h>
#include <jansson.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define M_SMALL "\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":32,\"height\":32," \
		"\"vpls\":1000,\"rows\":30,\"columns\":60,\"visibility\":\"raytrace\""
#define M_ANIM "\"scene\":\"anim\",\"method\":\"mrcs\",\"width\":32,\"height\":24,\"spp\":1," \
	       "\"vpls\":300,\"rows\":20,\"columns\":40,\"visibility\":\"raytrace\""

/* POST /v1/jobs to port (daemon_client's post_job); the status. */
static int mpost(int port, const char *json, char *id, size_t idlen)
{
	struct daemon d = { .pid = -1, .port = port };
	return post_job(&d, json, id, idlen);
}

static const char *jstr(json_t *o, const char *k)
{
	return json_string_value(json_object_get(o, k)) ?: "";
}

/* 1 if the document's event log has an event named kind. */
static int has_event(json_t *doc, const char *kind)
{
	json_t *e;
	size_t i;
	json_array_foreach(json_object_get(doc, "events"), i, e)
		if (!strcmp(jstr(e, "event"), kind))
			return 1;
	return 0;
}

/* The api node's document of job id once it has finished (NULL on
 * timeout): the first one that reads finished. */
static json_t *finished_doc(int port, const char *id, double timeout)
{
	char path[128];
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(20000)) {
		json_t *o = farm_get_json(port, path, NULL);
		const char *s = jstr(o, "state");
		if (!strcmp(s, "done") || !strcmp(s, "failed") || !strcmp(s, "cancelled"))
			return o;
		json_decref(o);
	}
	return NULL;
}

/* ---- the append-only file, replayed ---- */

/* One command of an AOF (RESP arrays of bulk strings) at *p: argc and
 * the arguments (pointers into the file); *p moves past it.  0 at the
 * end (or on bytes that are not a command). */
static int aof_next(const char **p, const char *end, const char **argv, size_t *lens, int max)
{
	const char *q = *p;
	while (q < end && *q == '#') { /* annotations (#TS:...) */
		const char *nl = memchr(q, '\n', (size_t)(end - q));
		q = nl ? nl + 1 : end;
	}
	if (q >= end || *q != '*')
		return 0;
	int n = atoi(q + 1);
	q = memchr(q, '\n', (size_t)(end - q));
	if (!q || n < 1 || n > max)
		return 0;
	q++;
	for (int i = 0; i < n; i++) {
		if (q >= end || *q != '$')
			return 0;
		size_t len = strtoul(q + 1, NULL, 10);
		q = memchr(q, '\n', (size_t)(end - q));
		if (!q || (size_t)(end - q - 1) < len + 2)
			return 0;
		argv[i] = q + 1;
		lens[i] = len;
		q += 1 + len + 2;
	}
	*p = q;
	return n;
}

struct rjob {
	char id[64];
	char state[16];
	char *events;
	int touched, ended;     /* changed in this step; seen final at a step's end */
	int entries, readd;     /* whole-job stream entries seen; one added again this step */
	int readds;             /* how many times */
};

struct replay {
	struct rjob j[16];
	int n, steps, bad;
	char why[600];
};

static int is(const char *a, size_t n, const char *s)
{
	return n == strlen(s) && !strncasecmp(a, s, n);
}

/* The job of key (lm:job:ID exactly), made on first sight; NULL for other keys. */
static struct rjob *rjob_of(struct replay *r, const char *key, size_t n)
{
	if (n <= 7 || n >= 7 + 64 || strncmp(key, "lm:job:", 7) || memchr(key + 7, ':', n - 7))
		return NULL;
	for (int i = 0; i < r->n; i++)
		if (strlen(r->j[i].id) == n - 7 && !memcmp(r->j[i].id, key + 7, n - 7))
			return &r->j[i];
	if (r->n == 16)
		return NULL;
	struct rjob *j = &r->j[r->n++];
	memset(j, 0, sizeof(*j));
	memcpy(j->id, key + 7, n - 7);
	return j;
}

static void field_set(struct rjob *j, const char *f, size_t fl, const char *v, size_t vl)
{
	if (is(f, fl, "state"))
		snprintf(j->state, sizeof(j->state), "%.*s", (int)vl, v);
	else if (is(f, fl, "events")) {
		free(j->events);
		j->events = strndup(v, vl);
	}
	j->touched = 1;
}

/* The end of one atomic step (a command, or MULTI ... EXEC): every job
 * it changed that reads final must list the event of that end. */
static void step_end(struct replay *r)
{
	r->steps++;
	for (int i = 0; i < r->n; i++) {
		struct rjob *j = &r->j[i];
		if (!j->touched)
			continue;
		j->touched = 0;
		/* a job queued again (the reconciler) says so with the entry */
		if (j->readd && (!j->events || !strstr(j->events, "\trequeued\t")) && !r->bad++)
			snprintf(r->why, sizeof(r->why), "after step %d job %s is on the stream again, "
				 "its events '%.300s' without 'requeued'", r->steps, j->id,
				 j->events ? j->events : "");
		j->readd = 0;
		if (strcmp(j->state, "done") && strcmp(j->state, "failed") &&
		    strcmp(j->state, "cancelled"))
			continue;
		j->ended = 1;
		char kind[32];
		snprintf(kind, sizeof(kind), "\t%s\t", j->state);
		if ((!j->events || !strstr(j->events, kind)) && !r->bad++)
			snprintf(r->why, sizeof(r->why), "after step %d job %s reads %s, its events "
				 "'%.300s' without it", r->steps, j->id, j->state,
				 j->events ? j->events : "");
	}
}

/* XADD lm:stream ID id JOB [part K | task K]: a whole job's entry
 * counted, its second and later ones noted as re-queues. */
static void stream_add(struct replay *r, int argc, const char **a, const size_t *l)
{
	const char *id = NULL;
	size_t idl = 0;
	int sub = 0;
	for (int i = 2; i + 1 < argc; i++) {
		if (!id && is(a[i], l[i], "id"))
			id = a[i + 1], idl = l[i + 1];
		sub |= is(a[i], l[i], "part") || is(a[i], l[i], "task");
	}
	char key[80];
	if (!id || sub || idl > 64)
		return;
	snprintf(key, sizeof(key), "lm:job:%.*s", (int)idl, id);
	struct rjob *j = rjob_of(r, key, strlen(key));
	if (j && ++j->entries > 1)
		j->readd = j->touched = 1, j->readds++;
}

static void replay_cmd(struct replay *r, int argc, const char **a, const size_t *l, int *multi)
{
	if (is(a[0], l[0], "MULTI")) {
		*multi = 1;
		return;
	}
	if (is(a[0], l[0], "EXEC")) {
		*multi = 0;
		step_end(r);
		return;
	}
	if (argc >= 4 && is(a[0], l[0], "XADD") && is(a[1], l[1], "lm:stream"))
		stream_add(r, argc, a, l);
	struct rjob *j = argc >= 2 ? rjob_of(r, a[1], l[1]) : NULL;
	if (j && (is(a[0], l[0], "HSET") || is(a[0], l[0], "HMSET")))
		for (int i = 2; i + 1 < argc; i += 2)
			field_set(j, a[i], l[i], a[i + 1], l[i + 1]);
	else if (j && is(a[0], l[0], "HSETNX") && argc == 4 &&
		 !(is(a[2], l[2], "state") && j->state[0]))
		field_set(j, a[2], l[2], a[3], l[3]);
	else if (j && is(a[0], l[0], "HDEL"))
		for (int i = 2; i < argc; i++)
			field_set(j, a[i], l[i], "", 0);
	else if (j && (is(a[0], l[0], "DEL") || is(a[0], l[0], "UNLINK")))
		field_set(j, "state", 5, "", 0), field_set(j, "events", 6, "", 0);
	if (!*multi)
		step_end(r);
}

/* Replays the append-only file at path into r: 0, or -1 when unread. */
static int replay_file(const char *path, struct replay *r)
{
	char err[256];
	size_t len;
	char *buf = lm_read_file(path, &len, err, sizeof(err));
	if (!buf)
		return -1;
	const char *p = buf, *argv[64];
	size_t lens[64];
	int argc, multi = 0;
	while ((argc = aof_next(&p, buf + len, argv, lens, 64)) > 0)
		replay_cmd(r, argc, argv, lens, &multi);
	free(buf);
	return 0;
}

/* Replays the append-only files in dir into r: Redis 7's
 * .incr.aof files in appendonlydir (the test turns rewrites off, so the
 * base holds nothing), or an older Redis's appendonly.aof. */
static int replay_dir(const char *dir, struct replay *r)
{
	char sub[600], path[900];
	snprintf(sub, sizeof(sub), "%s/appendonlydir", dir);
	DIR *d = opendir(sub);
	if (!d) {
		snprintf(path, sizeof(path), "%s/appendonly.aof", dir);
		return replay_file(path, r);
	}
	struct dirent *e;
	int files = 0;
	while ((e = readdir(d))) {
		size_t n = strlen(e->d_name);
		if (n < 9 || strcmp(e->d_name + n - 9, ".incr.aof"))
			continue;
		snprintf(path, sizeof(path), "%s/%s", sub, e->d_name);
		files += replay_file(path, r) == 0;
	}
	closedir(d);
	return files ? 0 : -1;
}

/* The SSE feed of job id from port, read to its end: its last event's
 * document (NULL when the feed did not end with one). */
static json_t *feed_end(int port, const char *id)
{
	char path[256];
	struct resp r;
	snprintf(path, sizeof(path), "/v1/jobs/%s/events", id);
	if (http(port, "GET", path, NULL, 0, NULL, 120, &r))
		return NULL;
	const char *p = strstr(r.body, "event: end\ndata: ");
	json_t *o = p ? json_loads(p + 17, JSON_DISABLE_EOF_CHECK, NULL) : NULL;
	resp_free(&r);
	return o;
}

/* A plain job, a split one and a frames job in tasks end done on a farm
 * of two workers, and a job of another build ends failed unrendered: at
 * the end of every atomic step Redis took (its append-only file
 * replayed, fsync always), a job that reads done or failed lists that
 * event (the worker's final state and final event are one script, as are
 * a frame task's end and its task_end, and an unrendered end); the feed
 * of each rendered job from the api node ends with a document that lists
 * "done", and so does the first document that reads done. */
LM_TEST(farm_mirror_end_has_its_event)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	const char *jobs[3] = { "{" M_SMALL ",\"seed\":4}", "{" M_SMALL ",\"seed\":5,\"split\":2}",
				"{" M_ANIM ",\"frame_start\":0,\"frame_end\":3,\"frames_per_task\":2}" };
	char id[3][64];
	LM_CHECK(farm_redis_start_conf(&redis, 0, NULL, 0, "auto-aof-rewrite-percentage 0\n") == 0,
		 "redis-server did not start");
	LM_CHECK(farm_node_start(&api, &redis, "lumatrixd", "api", "api", NULL) == 0, "api node");
	LM_CHECK(farm_node_start(&w[0], &redis, "lumatrixd", "worker", "w0", NULL) == 0, "w0");
	LM_CHECK(farm_node_start(&w[1], &redis, "lumatrixd", "worker", "w1", NULL) == 0, "w1");
	for (int k = 0; k < 3; k++)
		LM_CHECK(mpost(api.port, jobs[k], id[k], sizeof(id[k])) == 202, "POST %s", jobs[k]);
	/* the feeds and documents first (while the jobs run), judged after the
	 * replay, which fails on a wrong order whatever the timing */
	char seen[600] = "";
	for (int k = 0; k < 3; k++) {
		json_t *end = feed_end(api.port, id[k]);
		json_t *doc = finished_doc(api.port, id[k], 60);
		size_t at = strlen(seen);
		if (!end || strcmp(jstr(end, "state"), "done") || !has_event(end, "done"))
			snprintf(seen + at, sizeof(seen) - at, "the feed's end of job %d: %s, 'done' "
				 "%slisted; ", k, end ? jstr(end, "state") : "no end event",
				 has_event(end, "done") ? "" : "not ");
		at = strlen(seen);
		if (!doc || !has_event(doc, "done"))
			snprintf(seen + at, sizeof(seen) - at, "the first document of job %d that "
				 "reads %s lacks 'done'; ", k, doc ? jstr(doc, "state") : "(none)");
		json_decref(end);
		json_decref(doc);
	}
	/* a job of another build: ended failed unrendered (its own script) */
	redisContext *c = farm_redis_connect(redis.port);
	redisReply *h = c && !c->err ? redisCommand(c, "HSET lm:job:j-other spec x wire "
						    "lmwire/1/old state queued stage queued") : NULL;
	LM_CHECK(h && h->type == REDIS_REPLY_INTEGER, "HSET j-other");
	freeReplyObject(h);
	freeReplyObject(redisCommand(c, "XADD lm:stream * id j-other"));
	char other[32] = "";
	for (double t0 = now_s(); now_s() - t0 < 60 && strcmp(other, "failed"); usleep(20000)) {
		h = redisCommand(c, "HGET lm:job:j-other state");
		snprintf(other, sizeof(other), "%s", h && h->type == REDIS_REPLY_STRING ? h->str : "");
		if (h)
			freeReplyObject(h);
	}
	redisFree(c);
	LM_CHECK(!strcmp(other, "failed"), "the other build's job: '%s'", other);
	struct replay *r = calloc(1, sizeof(*r));
	LM_CHECK(r && replay_dir(lm_test_tmpdir(), r) == 0, "no append-only file in %s",
		 lm_test_tmpdir());
	int ended = 0;
	for (int i = 0; i < r->n; i++) {
		for (int k = 0; k < 3; k++)
			ended += !strcmp(r->j[i].id, id[k]) && r->j[i].ended;
		ended += !strcmp(r->j[i].id, "j-other") && r->j[i].ended;
	}
	LM_NOTE("%d atomic steps replayed, %d jobs, %d of the 4 seen ending", r->steps, r->n, ended);
	LM_CHECK(ended == 4, "the replay saw %d of the 4 jobs end", ended);
	LM_CHECK(!r->bad, "%d steps left a job ended without its event: %s", r->bad, r->why);
	for (int i = 0; i < r->n; i++)
		free(r->j[i].events);
	free(r);
	LM_CHECK(!seen[0], "%s(jobs: %s | %s | %s)", seen, jobs[0], jobs[1], jobs[2]);
	for (int k = 0; k < 2; k++)
		farm_proc_kill(&w[k], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* build/scenes/cornell.glb with KHR_materials_clearcoat added to its
 * extensionsUsed (used, not supported: the loader ignores it and says
 * so); the caller frees, *len its size. */
static char *clearcoat_glb(size_t *len)
{
	size_t n;
	char *glb = built_scene("cornell", &n), *out = NULL;
	uint32_t jlen;
	if (!glb || n < 20 || memcmp(glb, "glTF", 4) || memcmp(glb + 16, "JSON", 4))
		goto out;
	memcpy(&jlen, glb + 12, 4);
	if (20 + (size_t)jlen > n)
		goto out;
	json_t *j = json_loadb(glb + 20, jlen, 0, NULL);
	json_t *used = json_object_get(j, "extensionsUsed");
	if (!used) {
		used = json_array();
		json_object_set_new(j, "extensionsUsed", used);
	}
	json_array_append_new(used, json_string("KHR_materials_clearcoat"));
	char *s = json_dumps(j, JSON_COMPACT);
	json_decref(j);
	size_t sl = s ? strlen(s) : 0, padded = (sl + 3) & ~(size_t)3, rest = n - 20 - jlen;
	out = s ? malloc(20 + padded + rest) : NULL;
	if (out) {
		uint32_t total = (uint32_t)(20 + padded + rest), pl = (uint32_t)padded;
		memcpy(out, glb, 12);
		memcpy(out + 8, &total, 4);
		memcpy(out + 12, &pl, 4);
		memcpy(out + 16, "JSON", 4);
		memcpy(out + 20, s, sl);
		memset(out + 20 + sl, ' ', padded - sl);
		memcpy(out + 20 + padded, glb + 20 + jlen, rest);
		*len = total;
	}
	free(s);
out:
	free(glb);
	return out;
}

/* The scene's id from an upload on port, or -1. */
static int upload(int port, const char *glb, size_t len, char *sid, size_t sidlen)
{
	struct resp r;
	if (http(port, "POST", "/v1/scenes?name=clearcoat", glb, len, NULL, 30, &r))
		return -1;
	const char *p = strstr(r.body, "\"id\":\"");
	int ok = r.status == 201 && p;
	if (ok)
		snprintf(sid, sidlen, "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	return ok ? 0 : -1;
}

/* The document's ignored_extensions as text ("" when absent). */
static void ignored_of(json_t *doc, char *buf, size_t n)
{
	json_t *a = json_object_get(doc, "ignored_extensions");
	char *s = a ? json_dumps(a, JSON_COMPACT) : NULL;
	snprintf(buf, n, "%s", s ? s : "");
	free(s);
}

/* A job on a scene that uses KHR_materials_clearcoat (unsupported, so
 * ignored): the farm's api node lists it in the job document's
 * ignored_extensions as the local daemon does, the same array. */
LM_TEST(farm_mirror_ignored_extensions)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	size_t len = 0;
	char *glb = clearcoat_glb(&len), sid[64], sid2[64], json[512], id[64], farm[256], local[256];
	LM_CHECK(glb, "cannot make the clearcoat scene from build/scenes/cornell.glb");
	struct daemon d;
	LM_CHECK(daemon_start(&d, NULL) == 0, "the local daemon did not start (see %s)", d.log);
	LM_CHECK(upload(d.port, glb, len, sid, sizeof(sid)) == 0, "upload to the local daemon");
	snprintf(json, sizeof(json), "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":16,"
		 "\"height\":16,\"vpls\":200,\"rows\":10,\"columns\":20,\"visibility\":\"raytrace\"}",
		 sid);
	LM_CHECK(mpost(d.port, json, id, sizeof(id)) == 202, "POST to the local daemon");
	json_t *doc = finished_doc(d.port, id, 60);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "the local job: %s",
		 doc ? jstr(doc, "error") : "timeout");
	ignored_of(doc, local, sizeof(local));
	json_decref(doc);
	daemon_stop(&d, 10);
	LM_CHECK(strstr(local, "KHR_materials_clearcoat"), "the local daemon's document: '%s'",
		 local);

	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start(&api, &redis, "lumatrixd", "api", "api", NULL) == 0, "api node");
	LM_CHECK(farm_node_start(&w, &redis, "lumatrixd", "worker", "w", NULL) == 0, "worker");
	LM_CHECK(upload(api.port, glb, len, sid2, sizeof(sid2)) == 0, "upload to the api node");
	free(glb);
	snprintf(json, sizeof(json), "{\"scene\":\"%s\",\"method\":\"mrcs\",\"width\":16,"
		 "\"height\":16,\"vpls\":200,\"rows\":10,\"columns\":20,\"visibility\":\"raytrace\"}",
		 sid2);
	LM_CHECK(mpost(api.port, json, id, sizeof(id)) == 202, "POST to the api node");
	doc = finished_doc(api.port, id, 60);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "the farm job: %s",
		 doc ? jstr(doc, "error") : "timeout");
	ignored_of(doc, farm, sizeof(farm));
	json_decref(doc);
	LM_NOTE("ignored_extensions: local %s, farm %s", local, farm);
	LM_CHECK(!strcmp(farm, local), "the farm's document lists '%s', the local daemon's '%s'", farm,
		 local);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* A job left running with no stream entry and no live worker (as after a
 * Redis restart that lost a worker's final write), and a split one: the
 * reconciler queues the first again with its event "requeued" in the
 * same step as its new entry (a worker's "taken" can never come first),
 * and fails the second with its event "failed" in the same step; a
 * worker then renders the first to done (the AOF replayed as above). */
LM_TEST(farm_mirror_reconciler_steps)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char id[64], id2[64];
	const char *more[] = { "--claim-after", "1", NULL };
	LM_CHECK(farm_redis_start_conf(&redis, 0, NULL, 0, "auto-aof-rewrite-percentage 0\n") == 0,
		 "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", more) == 0, "api");
	LM_CHECK(mpost(api.port, "{" M_SMALL ",\"seed\":3}", id, sizeof(id)) == 202, "POST");
	LM_CHECK(mpost(api.port, "{" M_SMALL ",\"seed\":4}", id2, sizeof(id2)) == 202, "POST");
	/* no worker yet: both made orphans as a lost final write leaves them */
	redisContext *c = farm_redis_connect(redis.port);
	LM_CHECK(c && !c->err, "no connection to redis");
	redisReply *x = redisCommand(c, "XRANGE lm:stream - +");
	for (size_t i = 0; x && x->type == REDIS_REPLY_ARRAY && i < x->elements; i++)
		freeReplyObject(redisCommand(c, "XDEL lm:stream %s", x->element[i]->element[0]->str));
	freeReplyObject(x);
	freeReplyObject(redisCommand(c, "HSET lm:job:%s state running stage columns worker ghost:1",
				     id));
	freeReplyObject(redisCommand(c, "HSET lm:job:%s state running stage columns worker ghost:1 "
				     "planned 1", id2));
	redisFree(c);
	json_t *doc = NULL;
	char path[128];
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(100000)) {
		json_decref(doc);
		doc = farm_get_json(api.port, path, NULL);
		if (has_event(doc, "requeued"))
			break;
	}
	LM_CHECK(has_event(doc, "requeued"), "the orphan was not re-queued: %s", jstr(doc, "state"));
	json_decref(doc);
	LM_CHECK(farm_node_start_args(&w, &redis, "lumatrixd", "worker", "w", more) == 0, "worker");
	doc = finished_doc(api.port, id, 60);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "the re-queued job: %s",
		 doc ? jstr(doc, "state") : "timeout");
	json_decref(doc);
	doc = finished_doc(api.port, id2, 60);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "failed"), "the split orphan: %s",
		 doc ? jstr(doc, "state") : "timeout");
	json_decref(doc);
	struct replay *r = calloc(1, sizeof(*r));
	LM_CHECK(r && replay_dir(lm_test_tmpdir(), r) == 0, "no append-only file in %s",
		 lm_test_tmpdir());
	int readds = 0, ended = 0;
	for (int i = 0; i < r->n; i++) {
		readds += !strcmp(r->j[i].id, id) ? r->j[i].readds : 0;
		ended += (!strcmp(r->j[i].id, id) || !strcmp(r->j[i].id, id2)) && r->j[i].ended;
	}
	LM_NOTE("%d atomic steps replayed; the orphan queued again %d time(s), %d of 2 ended",
		r->steps, readds, ended);
	LM_CHECK(readds >= 1 && ended == 2, "the replay saw %d re-queues and %d of 2 ends", readds,
		 ended);
	LM_CHECK(!r->bad, "%d steps went wrong: %s", r->bad, r->why);
	for (int i = 0; i < r->n; i++)
		free(r->j[i].events);
	free(r);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}
