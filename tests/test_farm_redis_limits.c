/* test_farm_redis_limits.c -- the farm's Redis as deploy/redis/lumatrix.conf
 * sets it up, against Debian's redis-server (farm_fixture.h), at its
 * limits: a full Redis fails jobs with a reason, its ACL refuses what the
 * farm does not use, a finished job's keys go after the retention time,
 * and a worker of another build leaves nothing behind. */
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

/* Job id's version once it has stored its first image (polled every us
 * microseconds for up to 60 s; 0 if it stored none). */
static int first_image(int port, const char *id, useconds_t us)
{
	char v[32] = "";
	for (double t0 = now_s(); now_s() - t0 < 60 && atoi(v) < 1; usleep(us))
		farm_hget_admin(port, id, "version", v, sizeof(v));
	return atoi(v);
}

/* POSTs json to the api node (id set) and waits for the job's first
 * image (first_image). */
static void post_first_image(int api, int redis, const char *json, char *id, size_t idlen,
			     useconds_t us)
{
	LM_CHECK(farm_post_job(api, json, id, idlen) == 202, "POST");
	LM_CHECK(first_image(redis, id, us) >= 1, "the job stored no image");
}

/* One admin command's reply as a string ("" when none). */
static void admin_cmd(int port, char *out, size_t n, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
static void admin_cmd(int port, char *out, size_t n, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	redisContext *c = farm_redis_admin(port);
	redisReply *r = c && !c->err ? redisvCommand(c, fmt, ap) : NULL;
	va_end(ap);
	snprintf(out, n, "%s", r && r->str ? r->str : "");
	if (r && r->type == REDIS_REPLY_INTEGER)
		snprintf(out, n, "%lld", r->integer);
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
}

static long long used_memory(int port)
{
	char info[8192];
	admin_cmd(port, info, sizeof(info), "INFO memory");
	const char *p = strstr(info, "\nused_memory:");
	return p ? atoll(p + 13) : -1;
}

static int file_has(const char *name, const char *needle)
{
	char path[512], err[256];
	size_t n = 0;
	snprintf(path, sizeof(path), "%s/%s", lm_test_tmpdir(), name);
	char *s = lm_read_file(path, &n, err, sizeof(err));
	int has = s && strstr(s, needle);
	free(s);
	return has;
}

#define FULL_JOB "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64," \
		 "\"vpls\":1000,\"rows\":30,\"columns\":60,\"passes\":400,\"seed\":7," \
		 "\"visibility\":\"raytrace\"}"

/* Redis at maxmemory (noeviction) while a job renders: the worker's next
 * image write is refused, and the job ends failed saying "Redis is out of
 * memory (maxmemory ...)" (stored even at maxmemory), never done without
 * its image; submissions and uploads get 503 with the same words while
 * Redis refuses writes, and 202 again once it has room. */
LM_TEST(farm_redis_full_memory)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char id[64], id2[64], state[32], buf[2048], path[1024], err[256];
	struct resp r;
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start(&api, &redis, "lumatrixd", "api", "api", NULL) == 0, "api node");
	LM_CHECK(farm_node_start(&w, &redis, "lumatrixd", "worker", "w", NULL) == 0, "worker");
	post_first_image(api.port, redis.port, FULL_JOB, id, sizeof(id), 20000);
	if (lm_test_failed)
		return;
	long long used = used_memory(redis.port);
	LM_CHECK(used > 0, "no used_memory");
	/* 64 KB under what is used: with 4 KB, one full farm_ run of five
	 * took the later submission (202), used_memory having dipped below
	 * (since heartbeats: a worker hash rewritten every second, gone when
	 * its rewrite is refused, and more connections' buffers) */
	admin_cmd(redis.port, buf, sizeof(buf), "CONFIG SET maxmemory %lld", used - 65536);
	LM_CHECK(!strcmp(buf, "OK"), "CONFIG SET maxmemory: %s", buf);
	farm_wait_job(api.port, id, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "failed"), "the job at maxmemory: %s", state);
	farm_hget_admin(redis.port, id, "error", buf, sizeof(buf));
	LM_CHECK(strstr(buf, "Redis is out of memory (maxmemory "), "its error: '%s'", buf);
	LM_NOTE("the job's error: %s", buf);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	LM_CHECK(http(api.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 &&
			 strstr(r.body, "Redis is out of memory (maxmemory "),
		 "the api node's document: %s", r.body ? r.body : "");
	resp_free(&r);
	LM_CHECK(file_has("w.log", "farm job failed: redis refused a write") &&
			 file_has("w.log", "OOM command not allowed"),
		 "the worker's log does not say so");
	LM_CHECK(http(w.port, "GET", "/metrics", NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "worker /metrics");
	const char *oom = strstr(r.body, "\nlumatrix_farm_redis_oom_errors_total ");
	LM_CHECK(oom && atol(oom + 38) >= 1, "the worker's OOM counter: %.60s", oom ? oom : "absent");
	resp_free(&r);
	/* submissions and uploads refused while Redis is full */
	LM_CHECK(http(api.port, "POST", "/v1/jobs", "{\"scene\":\"cornell\"}", 19, NULL, 10, &r) == 0,
		 "POST");
	LM_CHECK(r.status == 503 && strstr(r.body, "Redis is out of memory (maxmemory "),
		 "a submission at maxmemory: %d %s", r.status, r.body);
	LM_NOTE("a submission at maxmemory: %d %s", r.status, r.body);
	resp_free(&r);
	size_t len = 0;
	snprintf(path, sizeof(path), "%s/scenes/cornell.glb", lm_test_builddir());
	char *glb = lm_read_file(path, &len, err, sizeof(err));
	LM_CHECK(glb, "%s", err);
	LM_CHECK(http(api.port, "POST", "/v1/scenes?name=box", glb, len, NULL, 10, &r) == 0 &&
			 r.status == 503 && strstr(r.body, "Redis is out of memory"),
		 "an upload at maxmemory: %d %s", r.status, r.body ? r.body : "");
	free(glb);
	resp_free(&r);
	LM_CHECK(file_has("api.log", "redis is out of memory"), "the api node's log does not say so");
	/* room again: accepted and rendered */
	admin_cmd(redis.port, buf, sizeof(buf), "CONFIG SET maxmemory 0");
	LM_CHECK(farm_post_job(api.port, "{" FARM_SMALL ",\"seed\":8}", id2, sizeof(id2)) == 202,
		 "POST once Redis has room");
	farm_wait_job(api.port, id2, 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job once Redis has room: %s", state);
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.exr", id2);
	LM_CHECK(http(api.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "its image: %d", r.status);
	resp_free(&r);
	admin_cmd(redis.port, buf, sizeof(buf), "INFO stats");
	const char *p = strstr(buf, "total_error_replies:");
	LM_NOTE("redis %.*s", p ? (int)strcspn(p, "\r\n") : 0, p ? p : "");
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* cmd split into argv and lens on spaces, a quoted word kept together
 * (the EVALs) and the rest of a "#!lua" word one argument (FUNCTION
 * LOAD); buf holds the words.  Returns argc (16 at most). */
static int split_cmd(const char *cmd, char buf[512], char *argv[16], size_t lens[16])
{
	int argc = 0;
	snprintf(buf, 512, "%s", cmd);
	for (char *p = buf; *p && argc < 16;) {
		while (*p == ' ')
			*p++ = 0;
		if (!*p)
			break;
		char *end = *p == '"' ? strchr(p + 1, '"') : NULL;
		if (end) {
			argv[argc] = p + 1, lens[argc++] = (size_t)(end - p - 1);
			*end = 0;
			p = end + 1;
		} else if (!strncmp(p, "#!lua", 5)) { /* the rest is one argument */
			argv[argc] = p, lens[argc++] = strlen(p);
			break;
		} else {
			argv[argc] = p, lens[argc] = strcspn(p, " ");
			p += lens[argc++];
		}
	}
	return argc;
}

/* How many of the n commands c is refused (each named in a note). */
static int allowed_refused(redisContext *c, const char *const *allowed, size_t n)
{
	int bad = 0;
	for (size_t i = 0; i < n; i++) {
		redisReply *r;
		char buf[512], *argv[16];
		size_t lens[16];
		int argc = split_cmd(allowed[i], buf, argv, lens);
		r = redisCommandArgv(c, argc, (const char **)argv, lens);
		if (!r || r->type == REDIS_REPLY_ERROR) {
			LM_NOTE("allowed '%s' refused: %s", allowed[i], r ? r->str : "no reply");
			bad++;
		}
		if (r)
			freeReplyObject(r);
	}
	return bad;
}

/* How many of the n commands *c is not refused by the ACL (each named in
 * a note); *c connected again to port after a command that left no
 * reply. */
static int refused_let(redisContext **cp, int port, const char *const *refused, size_t n)
{
	redisContext *c = *cp;
	int let = 0;
	for (size_t i = 0; i < n; i++) {
		char buf[512], *argv[16];
		size_t lens[16];
		int argc = split_cmd(refused[i], buf, argv, lens);
		redisReply *r = redisCommandArgv(c, argc, (const char **)argv, lens);
		/* NOPERM; in a script, its words for the ACL's refusal; DEBUG is
		 * refused before the ACL is asked (enable-debug-command no) */
		int no = r && r->type == REDIS_REPLY_ERROR &&
			 (!strncmp(r->str, "NOPERM", 6) ||
			  strstr(r->str, "The user executing the script can't") ||
			  strstr(r->str, "DEBUG command not allowed"));
		if (!no) {
			LM_NOTE("'%s' was not refused: %s", refused[i],
				r ? (r->type == REDIS_REPLY_ERROR ? r->str : "a reply") : "no reply");
			let++;
		}
		if (r)
			freeReplyObject(r);
		if (!r) { /* reconnect: a refused command must not leave it broken */
			redisFree(c);
			c = farm_redis_connect(port);
		}
	}
	*cp = c;
	return let;
}

/* The default user: no way in, without signing in or signed in as it
 * (the farm's password, or none). */
static void default_user(int port, int *anon_refused, int *auth_refused)
{
	redisContext *anon = redisConnect("127.0.0.1", port);
	redisReply *r = anon && !anon->err ? redisCommand(anon, "GET lm:acl") : NULL;
	*anon_refused = r && r->type == REDIS_REPLY_ERROR && strstr(r->str, "NOAUTH");
	if (r)
		freeReplyObject(r);
	r = anon && !anon->err ? redisCommand(anon, "AUTH default %s", REDIS_PASSWORD) : NULL;
	*auth_refused = r && r->type == REDIS_REPLY_ERROR;
	if (r)
		freeReplyObject(r);
	r = anon && !anon->err ? redisCommand(anon, "AUTH default \"\"") : NULL;
	*auth_refused &= r && r->type == REDIS_REPLY_ERROR;
	if (r)
		freeReplyObject(r);
	if (anon)
		redisFree(anon);
}

/* The committed ACL: user lumatrix runs the farm's commands (farm.h) on
 * lm: keys and channels and is refused (NOPERM) everything else asked
 * of it in issue 31 and its relatives, a script included; the default
 * user lets nobody in.  The other farm tests show the farm works with
 * it. */
LM_TEST(farm_redis_acl_exact)
{
	struct proc redis = { 0 };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	static const char *refused[] = {
		"SCAN 0", "RANDOMKEY", "KEYS *", "DBSIZE", "FUNCTION FLUSH",
		"FUNCTION LOAD #!lua name=x\nredis.register_function('f', function() return 1 end)",
		"FUNCTION DELETE x", "FCALL f 0", "SCRIPT FLUSH", "SCRIPT LOAD \"return 1\"",
		"EVALSHA e0e1f9fabfc9d4800c877a703b823ac0578ff8db 0", "SELECT 1", "MOVE lm:acl 1",
		"SWAPDB 0 1", "SETRANGE lm:acl 536870000 x", "SETBIT lm:acl 4294967295 1",
		"APPEND lm:acl x", "BITFIELD lm:acl SET u8 4294967288 1", "COPY lm:acl lm:acl2 DB 1",
		"RENAME lm:acl lm:acl2", "DUMP lm:acl", "RESTORE lm:acl2 0 x", "OBJECT ENCODING lm:acl",
		"SORT lm:acl", "MIGRATE 127.0.0.1 1 lm:acl 0 1", "CONFIG GET *",
		"CONFIG SET maxmemory 0", "FLUSHALL", "FLUSHDB", "SHUTDOWN NOSAVE", "DEBUG SLEEP 0",
		"ACL LIST", "ACL SETUSER lumatrix +@all", "CLIENT LIST", "CLIENT KILL ID 1",
		"MONITOR", "SAVE", "BGREWRITEAOF", "REPLICAOF 127.0.0.1 1", "LPUSH lm:acl x",
		"SET other:acl 1", "GET other:acl", "PUBLISH other 1", "SUBSCRIBE other",
		"EVAL \"return redis.call('KEYS', '*')\" 0", "EVAL \"return redis.call('SET', 'other', 1)\" 0",
		"EVAL \"return redis.call('SETRANGE', 'lm:acl', 536870000, 'x')\" 0", "XGROUP DESTROY lm:stream lm:workers",
		"XGROUP SETID lm:stream lm:workers 0", "XTRIM lm:stream MAXLEN 0", "PING",
	};
	static const char *allowed[] = {
		"SET lm:acl 1", "GET lm:acl", "EXISTS lm:acl", "EXPIRE lm:acl 100", "HSET lm:acl:h a 1",
		"HGET lm:acl:h a", "HMGET lm:acl:h a b", "HGETALL lm:acl:h", "HSETNX lm:acl:h b 2",
		"HINCRBY lm:acl:h c 1", "HDEL lm:acl:h c", "SADD lm:acl:s 1", "SCARD lm:acl:s",
		"ZADD lm:acl:z 1 a", "ZRANGE lm:acl:z 0 -1", "ZRANGEBYSCORE lm:acl:z -inf +inf",
		"ZREM lm:acl:z a", "XGROUP CREATE lm:acl:x g 0 MKSTREAM", "XADD lm:acl:x * id a",
		"XLEN lm:acl:x", "XPENDING lm:acl:x g", "XREADGROUP GROUP g c COUNT 1 STREAMS lm:acl:x >",
		"XAUTOCLAIM lm:acl:x g c 0 0-0 COUNT 1", "XCLAIM lm:acl:x g c 0 0-1 JUSTID",
		"XACK lm:acl:x g 0-1", "XDEL lm:acl:x 0-1", "PUBLISH lm:job x", "INFO memory",
		"ZREMRANGEBYSCORE lm:acl:z -inf 0", "PEXPIRE lm:acl 100000", "XRANGE lm:acl:x - +",
		"EVAL \"return redis.call('HINCRBY', KEYS[1], 'n', 1)\" 1 lm:acl:h", "DEL lm:acl lm:acl:h",
	};
	redisContext *c = farm_redis_connect(redis.port);
	LM_CHECK(c && !c->err, "cannot connect as %s", REDIS_USER);
	int bad = allowed_refused(c, allowed, sizeof(allowed) / sizeof(allowed[0]));
	LM_CHECK(!bad, "%d of the farm's commands were refused", bad);
	int let = refused_let(&c, redis.port, refused, sizeof(refused) / sizeof(refused[0]));
	redisFree(c);
	int anon_refused, auth_refused;
	default_user(redis.port, &anon_refused, &auth_refused);
	farm_proc_kill(&redis, SIGTERM);
	LM_CHECK(!let, "%d commands the farm does not use were allowed", let);
	LM_CHECK(anon_refused, "a client that did not sign in ran a command");
	LM_CHECK(auth_refused, "a client signed in as the default user");
	LM_NOTE("%zu commands refused, %zu of the farm's allowed", sizeof(refused) / sizeof(refused[0]),
		sizeof(allowed) / sizeof(allowed[0]));
}

static long long admin_int(int port, const char *fmt, const char *arg)
{
	char out[64];
	admin_cmd(port, out, sizeof(out), fmt, arg);
	return atoll(out);
}

/* used_memory without what passes (a client's buffer of an image just
 * sent): the least of 10 samples over 2 s. */
static long long settled_memory(int port)
{
	long long m = -1;
	for (int i = 0; i < 10; i++, usleep(200000)) {
		long long u = used_memory(port);
		if (u > 0 && (m < 0 || u < m))
			m = u;
	}
	return m;
}

/* Waits until Redis holds keys keys, lm:jobs none and lm:worker-jobs is
 * gone: 0, or -1 after timeout seconds. */
static int back_to(int port, long long keys, double timeout)
{
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(100000))
		if (admin_int(port, "DBSIZE", "") == keys && admin_int(port, "EXISTS %s", "lm:jobs") == 0 &&
		    admin_int(port, "EXISTS %s", "lm:worker-jobs") == 0)
			return 0;
	return -1;
}

/* Redis back to the empty farm's keys0 keys within 30 s (when: the
 * failure's first words). */
static void check_empty_farm(int port, long long keys0, const char *when)
{
	LM_CHECK(back_to(port, keys0, 30) == 0,
		 "%s: %lld keys (the empty farm's %lld), lm:jobs %lld ids, lm:worker-jobs %lld", when,
		 admin_int(port, "DBSIZE", ""), keys0, admin_int(port, "ZCARD %s", "lm:jobs"),
		 admin_int(port, "EXISTS %s", "lm:worker-jobs"));
}

/* --retention 2 on every node: after a warm-up job and its retention the
 * keys are the empty farm's (the stream and its group), and after six
 * more jobs (each its hash and image, no EXR) and their retention, the
 * key count is that again and Redis's used memory is back within 64 KB
 * of what it was (the jobs added about 450 KB; clients' buffers move it
 * by up to about 50 KB): lm:jobs and lm:worker-jobs emptied, nothing
 * kept. */
LM_TEST(farm_redis_retention)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char ids[6][64], state[32], buf[256];
	const char *ret[] = { "--retention", "2", NULL };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", ret) == 0, "api node");
	LM_CHECK(farm_node_start_args(&w, &redis, "lumatrixd", "worker", "w", ret) == 0, "worker");
	long long keys0 = admin_int(redis.port, "DBSIZE", "");
	LM_CHECK(keys0 >= 1, "DBSIZE %lld: no stream", keys0);
#define RET_JOB "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64," \
		"\"vpls\":1000,\"rows\":30,\"columns\":60,\"visibility\":\"raytrace\",\"seed\":%d}"
	snprintf(buf, sizeof(buf), RET_JOB, 100);
	LM_CHECK(farm_post_job(api.port, buf, ids[0], 64) == 202, "POST warm-up");
	farm_wait_job(api.port, ids[0], 60, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "warm-up job: %s", state);
	check_empty_farm(redis.port, keys0, "after the warm-up's retention");
	if (lm_test_failed)
		return;
	long long mem0 = settled_memory(redis.port);
	for (int i = 0; i < 6; i++) {
		snprintf(buf, sizeof(buf), RET_JOB, 101 + i);
		LM_CHECK(farm_post_job(api.port, buf, ids[i], 64) == 202, "POST %d", i);
	}
	for (int i = 0; i < 6; i++) {
		farm_wait_job(api.port, ids[i], 60, state, sizeof(state));
		LM_CHECK(!strcmp(state, "done"), "job %d: %s", i, state);
	}
	/* retained meanwhile (the retention runs from each job's end) */
	long long peak_keys = admin_int(redis.port, "DBSIZE", ""), peak = used_memory(redis.port);
	char scan[256];
	admin_cmd(redis.port, scan, sizeof(scan), "EVAL %s 0",
		  "return #redis.call('SCAN', 0, 'MATCH', 'lm:*:exr', 'COUNT', 100000)[2]");
	LM_CHECK(!strcmp(scan, "0"), "%s EXR keys stored", scan);
	LM_NOTE("after 6 jobs: %lld keys, used_memory %lld (%+lld), no EXR keys", peak_keys, peak,
		peak - mem0);
	check_empty_farm(redis.port, keys0, "after the retention");
	if (lm_test_failed)
		return;
	long long mem1 = settled_memory(redis.port);
	LM_NOTE("after their retention: %lld keys, used_memory %lld (%+lld from before the jobs)",
		admin_int(redis.port, "DBSIZE", ""), mem1, mem1 - mem0);
	LM_CHECK(mem1 <= mem0 + 65536, "used_memory %lld, %+lld from before the jobs", mem1,
		 mem1 - mem0);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

#define LATE_JOB "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":64,\"height\":64," \
		 "\"vpls\":2000,\"rows\":40,\"columns\":80,\"passes\":12,\"seed\":9," \
		 "\"visibility\":\"raytrace\"}"

/* A worker SIGSTOPped mid-job (issue 31's fault run): the other takes
 * the job over and ends it; the job's keys expire (--retention 2); then
 * the stopped worker goes on, ends its render and stores nothing (its
 * progress, images and end refused: the job ended, its keys gone), so
 * Redis is back to the empty farm's keys.  Before, its image SET made
 * lm:job:ID:f32 again without a TTL, and its progress the hash. */
LM_TEST(farm_redis_late_worker_leaves_nothing)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	char id[64], state[32], who[300], log[64];
	const char *ret[] = { "--retention", "2", NULL };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", ret) == 0, "api node");
	LM_CHECK(farm_node_start_args(&w[0], &redis, "lumatrixd", "worker", "w0", ret) == 0, "w0");
	LM_CHECK(farm_node_start_args(&w[1], &redis, "lumatrixd", "worker", "w1", ret) == 0, "w1");
	long long keys0 = admin_int(redis.port, "DBSIZE", "");
	post_first_image(api.port, redis.port, LATE_JOB, id, sizeof(id), 10000);
	if (lm_test_failed)
		return;
	farm_hget_admin(redis.port, id, "worker", who, sizeof(who));
	const char *colon = strrchr(who, ':');
	int k = colon && atoi(colon + 1) == w[0].pid ? 0 : colon && atoi(colon + 1) == w[1].pid ? 1 : -1;
	LM_CHECK(k >= 0, "the job's worker '%s' is neither node", who);
	kill(w[k].pid, SIGSTOP);
	farm_wait_job(api.port, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "the job taken over: %s", state);
	for (double t0 = now_s(); now_s() - t0 < 30; usleep(50000))
		if (admin_int(redis.port, "EXISTS lm:job:%s", id) == 0)
			break;
	LM_CHECK(admin_int(redis.port, "EXISTS lm:job:%s", id) == 0, "the job's hash never expired");
	kill(w[k].pid, SIGCONT);
	snprintf(log, sizeof(log), "w%d.log", k);
	char line[160];
	snprintf(line, sizeof(line), "msg=\"farm job ended\" job=%s ", id);
	int ended = 0;
	for (double t0 = now_s(); !ended && now_s() - t0 < 120; usleep(100000))
		ended = file_has(log, line);
	LM_CHECK(ended, "the stopped worker never ended its render");
	LM_CHECK(file_has(log, "state=done stored=0"), "the late worker stored the job's end again "
		 "after its keys expired (%s)", log);
	LM_CHECK(back_to(redis.port, keys0, 30) == 0,
		 "after the late worker: %lld keys (the empty farm's %lld); the job's f32 TTL %lld, "
		 "hash TTL %lld", admin_int(redis.port, "DBSIZE", ""), keys0,
		 admin_int(redis.port, "TTL lm:job:%s:f32", id), admin_int(redis.port, "TTL lm:job:%s", id));
	farm_proc_kill(&w[0], SIGTERM);
	farm_proc_kill(&w[1], SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

