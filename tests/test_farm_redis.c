/* test_farm_redis.c -- the farm's Redis as deploy/redis/lumatrix.conf
 * sets it up, against Debian's redis-server (farm_fixture.h): its
 * append-only file replays every write the farm makes (its ACL, a full
 * Redis, the retention time and a late worker: test_farm_redis_limits.c). */
#include "farm_jobs.h"
#include "test.h"
#include "util.h"

#include <hiredis/hiredis.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* --- every key of the database: name, type, TTL and a digest of its value --- */

struct key {
	char name[128], type[16];
	long long pttl;
	uint64_t digest;
	size_t len;
};

struct snap {
	struct key *k;
	size_t n;
};

static uint64_t fnv(uint64_t h, const void *p, size_t n)
{
	const unsigned char *b = p;
	for (size_t i = 0; i < n; i++)
		h = (h ^ b[i]) * 1099511628211ull;
	return h;
}

struct item {
	char *b;
	size_t n;
};

static int cmp_item(const void *x, const void *y)
{
	const struct item *a = x, *b = y;
	int c = memcmp(a->b, b->b, a->n < b->n ? a->n : b->n);
	return c ? c : (a->n > b->n) - (a->n < b->n);
}

/* A digest of r's strings: in order, or sorted (set members; hash
 * pairs, each its field's length, field and value). */
static uint64_t digest_reply(const redisReply *r, int sorted, int pairs, size_t *len)
{
	uint64_t h = 1469598103934665603ull;
	if (!r || r->type != REDIS_REPLY_ARRAY)
		return h;
	size_t step = pairs ? 2 : 1, m = 0;
	struct item *it = calloc(r->elements / step + 1, sizeof(*it));
	for (size_t i = 0; i + step - 1 < r->elements; i += step) {
		const redisReply *a = r->element[i], *b = pairs ? r->element[i + 1] : NULL;
		size_t la = a->len, lb = b ? b->len : 0;
		struct item *x = &it[m++];
		x->n = sizeof(la) + la + lb;
		x->b = malloc(x->n);
		memcpy(x->b, &la, sizeof(la));
		memcpy(x->b + sizeof(la), a->str, la);
		if (b)
			memcpy(x->b + sizeof(la) + la, b->str, lb);
		*len += la + lb;
	}
	if (sorted)
		qsort(it, m, sizeof(*it), cmp_item);
	for (size_t i = 0; i < m; i++) {
		h = fnv(h, &it[i].n, sizeof(it[i].n));
		h = fnv(h, it[i].b, it[i].n);
		free(it[i].b);
	}
	free(it);
	return h;
}

static int snapshot(int port, struct snap *out, char *why, size_t wl)
{
	memset(out, 0, sizeof(*out));
	redisContext *c = farm_redis_admin(port);
	if (!c || c->err) {
		snprintf(why, wl, "cannot connect as %s", REDIS_ADMIN);
		if (c)
			redisFree(c);
		return -1;
	}
	size_t cap = 0;
	char cursor[32] = "0";
	do {
		redisReply *r = redisCommand(c, "SCAN %s COUNT 1000", cursor);
		if (!r || r->type != REDIS_REPLY_ARRAY || r->elements != 2) {
			snprintf(why, wl, "SCAN: %s", r && r->str ? r->str : "no reply");
			if (r)
				freeReplyObject(r);
			redisFree(c);
			return -1;
		}
		snprintf(cursor, sizeof(cursor), "%s", r->element[0]->str);
		for (size_t i = 0; i < r->element[1]->elements; i++) {
			if (out->n == cap) {
				cap = cap ? 2 * cap : 64;
				out->k = realloc(out->k, cap * sizeof(*out->k));
			}
			struct key *k = &out->k[out->n++];
			memset(k, 0, sizeof(*k));
			snprintf(k->name, sizeof(k->name), "%s", r->element[1]->element[i]->str);
		}
		freeReplyObject(r);
	} while (strcmp(cursor, "0"));
	for (size_t i = 0; i < out->n; i++) {
		struct key *k = &out->k[i];
		redisReply *t = redisCommand(c, "TYPE %s", k->name);
		redisReply *p = redisCommand(c, "PTTL %s", k->name);
		snprintf(k->type, sizeof(k->type), "%s", t && t->str ? t->str : "?");
		k->pttl = p && p->type == REDIS_REPLY_INTEGER ? p->integer : -3;
		redisReply *v = NULL;
		k->digest = 1469598103934665603ull;
		if (!strcmp(k->type, "string")) {
			v = redisCommand(c, "GET %s", k->name);
			if (v && v->type == REDIS_REPLY_STRING)
				k->digest = fnv(k->digest, v->str, v->len), k->len = v->len;
		} else if (!strcmp(k->type, "hash")) {
			v = redisCommand(c, "HGETALL %s", k->name);
			k->digest = digest_reply(v, 1, 1, &k->len);
		} else if (!strcmp(k->type, "set")) {
			v = redisCommand(c, "SMEMBERS %s", k->name);
			k->digest = digest_reply(v, 1, 0, &k->len);
		} else if (!strcmp(k->type, "zset")) {
			v = redisCommand(c, "ZRANGE %s 0 -1 WITHSCORES", k->name);
			k->digest = digest_reply(v, 0, 0, &k->len);
		} else if (!strcmp(k->type, "stream")) {
			/* the entries waiting (none once every job ended) and the group */
			v = redisCommand(c, "XRANGE %s - +", k->name);
			k->len = v && v->type == REDIS_REPLY_ARRAY ? v->elements : 0;
			redisReply *g = redisCommand(c, "XINFO GROUPS %s", k->name);
			k->digest = fnv(k->digest, &k->len, sizeof(k->len));
			size_t groups = g && g->type == REDIS_REPLY_ARRAY ? g->elements : 0;
			k->digest = fnv(k->digest, &groups, sizeof(groups));
			if (g)
				freeReplyObject(g);
		}
		if (v)
			freeReplyObject(v);
		if (t)
			freeReplyObject(t);
		if (p)
			freeReplyObject(p);
	}
	redisFree(c);
	return 0;
}

static const struct key *find_key(const struct snap *s, const char *name)
{
	for (size_t i = 0; i < s->n; i++)
		if (!strcmp(s->k[i].name, name))
			return &s->k[i];
	return NULL;
}

/* Whether after holds every key of before with the same type and value,
 * and the same expiry (none stays none; a TTL still runs, not longer);
 * else -1 with the first difference and how many keys were lost. */
static int same_keys(const struct snap *before, const struct snap *after, char *why, size_t wl)
{
	int lost = 0, bad = 0;
	why[0] = 0;
	for (size_t i = 0; i < before->n; i++) {
		const struct key *a = &before->k[i], *b = find_key(after, a->name);
		char w[400] = "";
		if (!b)
			snprintf(w, sizeof(w), "%s (%s) is gone", a->name, a->type), lost++;
		else if (strcmp(a->type, b->type) || a->digest != b->digest || a->len != b->len)
			snprintf(w, sizeof(w), "%s: %s of %zu bytes became %s of %zu", a->name,
				 a->type, a->len, b->type, b->len);
		else if ((a->pttl < 0) != (b->pttl < 0) || b->pttl > a->pttl)
			snprintf(w, sizeof(w), "%s: TTL %lld ms became %lld", a->name, a->pttl, b->pttl);
		if (w[0] && !bad++)
			snprintf(why, wl, "%s", w);
	}
	if (after->n != before->n && !bad++)
		snprintf(why, wl, "%zu keys became %zu", before->n, after->n);
	if (bad) {
		size_t l = strlen(why);
		snprintf(why + l, wl - l, " (%d differences, %d keys lost of %zu)", bad, lost,
			 before->n);
	}
	return bad ? -1 : 0;
}

static void snap_free(struct snap *s)
{
	free(s->k);
	s->k = NULL;
	s->n = 0;
}

/* Waits until Redis has written every change to its append-only file
 * (with appendfsync everysec a write can wait up to 2 s for a slow
 * fsync; a SIGKILL loses only what is not yet written). */
static int aof_flushed(int port)
{
	for (double t0 = now_s(); now_s() - t0 < 30; usleep(50000)) {
		redisContext *c = farm_redis_admin(port);
		redisReply *r = c && !c->err ? redisCommand(c, "INFO persistence") : NULL;
		int ok = r && r->type == REDIS_REPLY_STRING && strstr(r->str, "aof_buffer_length:0") &&
			 strstr(r->str, "aof_pending_bio_fsync:0") &&
			 strstr(r->str, "aof_rewrite_in_progress:0");
		if (r)
			freeReplyObject(r);
		if (c)
			redisFree(c);
		if (ok) {
			usleep(1100000); /* everysec: the next fsync too */
			return 0;
		}
	}
	return -1;
}

/* The redis-server logs of this test, for the AOF loader's complaints. */
static int redis_logs_mention(const char *needle)
{
	char cmd[1024];
	snprintf(cmd, sizeof(cmd), "grep -q -- '%s' %s/redis-*.log", needle, lm_test_tmpdir());
	return system(cmd) == 0;
}

/* Stops (SIGSTOP) or resumes (SIGCONT) the api node and the two workers:
 * from the flush before a snapshot to the snapshot after the restart
 * nothing may write, or a heartbeat in between (lm:workers, lm:worker:*)
 * reads as a difference of the replay. */
static void nodes_signal(const struct proc *api, const struct proc *w, int sig)
{
	kill(api->pid, sig);
	kill(w[0].pid, sig);
	kill(w[1].pid, sig);
}

#define SMALL "\"method\":\"mrcs\",\"width\":32,\"height\":32,\"vpls\":1000,\"rows\":30," \
	      "\"columns\":60,\"visibility\":\"raytrace\""
#define SLOW "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":96,\"height\":96," \
	     "\"vpls\":4000,\"rows\":50,\"columns\":100,\"passes\":40,\"seed\":5," \
	     "\"visibility\":\"raytrace\"}"

/* The farm's writes for the AOF test, on the api node at port api
 * against Redis at port redis: an upload and a job on it, a small job, a
 * split job, a frames job in tasks, and a slow one cancelled while it
 * runs (ids[*slow]); all ended as they should (n of them in ids), and a
 * job of another build ended failed without a render. */
static void aof_writes(int api, int redis, char ids[8][64], int *np, int *slowp)
{
	char state[32], body[1024], path[1024], err[256];
	int n = 0;
	struct resp r;
	/* an upload and a job on it */
	size_t len = 0;
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	char *glb = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(glb, "%s", err);
	LM_CHECK(http(api, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
			 r.status == 201,
		 "upload: %d", r.status);
	free(glb);
	char sid[64];
	const char *p = strstr(r.body, "\"id\":\"");
	LM_CHECK(p, "no id: %s", r.body);
	snprintf(sid, sizeof(sid), "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	resp_free(&r);
	snprintf(body, sizeof(body), "{\"scene\":\"%s\"," SMALL ",\"seed\":4}", sid);
	LM_CHECK(farm_post_job(api, body, ids[n], 64) == 202, "POST on the upload");
	n++;
	LM_CHECK(farm_post_job(api, "{\"scene\":\"cornell\"," SMALL ",\"seed\":1}", ids[n], 64) == 202,
		 "POST small");
	n++;
	LM_CHECK(farm_post_job(api, "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":48,"
				"\"height\":48,\"vpls\":1000,\"rows\":30,\"columns\":120,"
				"\"visibility\":\"raytrace\",\"split\":2,\"seed\":2}",
		      ids[n], 64) == 202,
		 "POST split");
	n++;
	LM_CHECK(farm_post_job(api, "{\"scene\":\"anim\",\"method\":\"mrcs\",\"width\":32,\"height\":24,"
				"\"spp\":1,\"vpls\":300,\"rows\":20,\"columns\":40,"
				"\"visibility\":\"raytrace\",\"frame_start\":0,\"frame_end\":3,"
				"\"frames_per_task\":2}",
		      ids[n], 64) == 202,
		 "POST frames");
	n++;
	int slow = *slowp = n;
	LM_CHECK(farm_post_job(api, SLOW, ids[n], 64) == 202, "POST slow");
	n++;
	/* the slow one cancelled while it runs */
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(20000)) {
		farm_hget_admin(redis, ids[slow], "state", state, sizeof(state));
		if (!strcmp(state, "running"))
			break;
	}
	LM_CHECK(!strcmp(state, "running"), "the slow job never ran: %s", state);
	snprintf(path, sizeof(path), "/v1/jobs/%s", ids[slow]);
	LM_CHECK(http(api, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status < 300,
		 "DELETE: %d", r.status);
	resp_free(&r);
	/* a job of another build: ends failed without a render */
	redisContext *c = farm_redis_connect(redis);
	redisReply *h = redisCommand(c, "HSET lm:job:j-other spec x wire lmwire/1/old state queued "
				     "stage queued");
	LM_CHECK(h && h->type == REDIS_REPLY_INTEGER, "HSET j-other: %s", h && h->str ? h->str : "");
	freeReplyObject(h);
	freeReplyObject(redisCommand(c, "XADD lm:stream * id j-other"));
	redisFree(c);
	const char *want[] = { "done", "done", "done", "done", "cancelled" };
	for (int i = 0; i < n; i++) {
		farm_wait_job(api, ids[i], 120, state, sizeof(state));
		LM_CHECK(!strcmp(state, want[i]), "job %d (%s): %s", i, ids[i], state);
	}
	for (double t0 = now_s(); now_s() - t0 < 30; usleep(20000)) {
		farm_hget_admin(redis, "j-other", "state", state, sizeof(state));
		if (!strcmp(state, "failed"))
			break;
	}
	LM_CHECK(!strcmp(state, "failed"), "the other build's job: %s", state);
	*np = n;
}

/* The control: the AOF in the test's folder under the old config's "user
 * default off", against b (what the committed config replayed): a note
 * says how many keys it keeps. */
static void old_config_control(const struct snap *b)
{
	char why[1024];
	struct snap a;
	char old[512], dir2[512], cmd[2048], extra[600];
	snprintf(old, sizeof(old), "%s/old.conf", lm_test_tmpdir());
	snprintf(dir2, sizeof(dir2), "%s/old-aof", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "sed -e 's|^user default .*|user default off|' "
		 "%s/deploy/redis/lumatrix.conf > %s && mkdir -p %s && cp -r %s/appendonlydir %s/",
		 lm_test_srcdir(), old, dir2, lm_test_tmpdir(), dir2);
	LM_CHECK(system(cmd) == 0, "%s", cmd);
	snprintf(extra, sizeof(extra), "dir %s", dir2);
	struct proc r2 = { 0 };
	if (farm_redis_start_conf(&r2, 0, old, 1, extra) == 0 &&
	    snapshot(r2.port, &a, why, sizeof(why)) == 0) {
		same_keys(b, &a, why, sizeof(why));
		LM_NOTE("the same AOF under the old 'user default off': %zu of %zu keys, %s", a.n, b->n,
			why[0] ? why : "nothing lost");
		snap_free(&a);
	}
	farm_proc_kill(&r2, SIGTERM);
}

/* The committed config (port, dir and password replaced, everysec kept)
 * restarted with SIGTERM and then SIGKILL after jobs went through every
 * script and stream command the farm uses: an upload (its blob script), a
 * split job (plan, parts, estimates, versions), a frames job in tasks
 * (frames, tasks, the job's end), plain jobs (the final store), a running
 * job cancelled (the cancel script), a job of another build (the
 * unrendered end); every key comes back with its value and TTL, and the
 * AOF loader complains of nothing.  With the old config's "user default
 * off" Redis 7.0.15 drops every MULTI/EXEC here (redis/redis#14541): the
 * note at the end says how many keys that loses. */
LM_TEST(farm_redis_aof_replays_every_write)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char ids[8][64], state[32], why[1024], path[1024];
	int n = 0;
	struct resp r;
	const char *ret[] = { "--retention", "600", NULL };
	LM_CHECK(farm_redis_start_conf(&redis, 0, NULL, 1, NULL) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", ret) == 0,
		 "api node did not start");
	LM_CHECK(farm_node_start_args(&w[0], &redis, "lumatrixd", "worker", "w0", ret) == 0,
		 "worker 0 did not start");
	LM_CHECK(farm_node_start_args(&w[1], &redis, "lumatrixd", "worker", "w1", ret) == 0,
		 "worker 1 did not start");
	int slow = -1;
	aof_writes(api.port, redis.port, ids, &n, &slow);
	if (lm_test_failed)
		return;
	nodes_signal(&api, w, SIGSTOP);
	LM_CHECK(aof_flushed(redis.port) == 0, "the AOF was never flushed");
	struct snap a, b;
	LM_CHECK(snapshot(redis.port, &a, why, sizeof(why)) == 0, "%s", why);
	/* what must be there: each job's hash and image with a TTL */
	for (int i = 0; i < n; i++) {
		char k[600];
		snprintf(k, sizeof(k), "lm:job:%s", ids[i]);
		const struct key *hk = find_key(&a, k);
		LM_CHECK(hk && hk->pttl > 0, "%s: %s", k, hk ? "no TTL" : "missing");
		snprintf(k, sizeof(k), "lm:job:%s:f32", ids[i]);
		const struct key *fk = find_key(&a, k);
		LM_CHECK(i == slow || (fk && fk->pttl > 0), "%s: %s", k, fk ? "no TTL" : "missing");
	}
	LM_NOTE("%zu keys before the restarts", a.n);
	int port = redis.port;
	/* SIGTERM: Redis ends cleanly; its AOF replayed at the start */
	farm_proc_kill(&redis, SIGTERM);
	LM_CHECK(farm_redis_start_conf(&redis, port, NULL, 1, NULL) == 0, "no restart after SIGTERM");
	LM_CHECK(snapshot(redis.port, &b, why, sizeof(why)) == 0, "%s", why);
	nodes_signal(&api, w, SIGCONT);
	LM_CHECK(same_keys(&a, &b, why, sizeof(why)) == 0, "after SIGTERM: %s", why);
	snap_free(&a);
	snap_free(&b);
	/* one more job after the restart, then SIGKILL */
	LM_CHECK(farm_post_job(api.port, "{\"scene\":\"cornell\"," SMALL ",\"seed\":3}", ids[n], 64) == 202,
		 "POST after the restart");
	farm_wait_job(api.port, ids[n], 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job after the restart: %s", state);
	n++;
	nodes_signal(&api, w, SIGSTOP);
	LM_CHECK(aof_flushed(redis.port) == 0, "the AOF was never flushed");
	LM_CHECK(snapshot(redis.port, &a, why, sizeof(why)) == 0, "%s", why);
	farm_proc_kill(&redis, SIGKILL);
	LM_CHECK(farm_redis_start_conf(&redis, port, NULL, 1, NULL) == 0, "no restart after SIGKILL");
	LM_CHECK(snapshot(redis.port, &b, why, sizeof(why)) == 0, "%s", why);
	nodes_signal(&api, w, SIGCONT);
	LM_CHECK(same_keys(&a, &b, why, sizeof(why)) == 0, "after SIGKILL: %s", why);
	LM_CHECK(!redis_logs_mention("CRITICAL") && !redis_logs_mention("NOPERM"),
		 "the AOF loader complained (redis-*.log in %s)", lm_test_tmpdir());
	/* the api node (reconnected) still serves every job, and its image */
	for (int i = 0; i < n; i++) {
		char rs[16];
		farm_hget_admin(redis.port, ids[i], "renders", rs, sizeof(rs));
		LM_CHECK(i == slow || !strcmp(rs, "1"), "job %s: renders %s", ids[i], rs);
		snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", ids[i]);
		LM_CHECK(i == slow || (http(api.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 &&
				       r.status == 200),
			 "GET %s: %d", path, r.status);
		if (i != slow)
			resp_free(&r);
	}
	/* the control: the same AOF under the old "user default off" */
	farm_proc_kill(&redis, SIGTERM);
	old_config_control(&b);
	snap_free(&b);
	farm_proc_kill(&w[0], SIGTERM);
	farm_proc_kill(&w[1], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
}

