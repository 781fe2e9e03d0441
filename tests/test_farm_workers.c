/* test_farm_workers.c -- the farm as an operator sees it: workers'
 * heartbeats (GET /v1/workers), a SIGKILLed worker marked lost and its
 * job taken over at once (not after --claim-after), the reconciler's
 * re-queue of a job left running with no entry and no worker, job
 * documents (worker, deliveries, owner, submission time, the event log,
 * resolved parameters); test_farm_ops.c has what /healthz says when
 * Redis fails, deploy/farm-local.sh, the console's farm views and the
 * frames archive.  Real redis-server and lumatrixd processes
 * (farm_fixture.h, farm_jobs.h). */
#include "farm_jobs.h"
#include "test.h"

#include <hiredis/hiredis.h>
#include <jansson.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

/* The job's document from the api node once it has finished (NULL on
 * timeout); the caller frees. */
static json_t *wfinished(int port, const char *id, double timeout)
{
	char path[128];
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	for (double t0 = now_s(); now_s() - t0 < timeout; usleep(50000)) {
		json_t *o = farm_get_json(port, path, NULL);
		const char *s = json_string_value(json_object_get(o, "state"));
		if (s && (!strcmp(s, "done") || !strcmp(s, "failed") || !strcmp(s, "cancelled")))
			return o;
		json_decref(o);
	}
	return NULL;
}

/* HGET lm:job:ID field into buf ("" when absent). */
static void rget(int port, const char *id, const char *field, char *buf, size_t n)
{
	buf[0] = 0;
	redisContext *c = farm_redis_connect(port);
	redisReply *r = c && !c->err ? redisCommand(c, "HGET lm:job:%s %s", id, field) : NULL;
	if (r && r->type == REDIS_REPLY_STRING)
		snprintf(buf, n, "%s", r->str);
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
}

/* The worker named name in GET /v1/workers (a new reference), or NULL. */
static json_t *worker_entry(int port, const char *name)
{
	json_t *o = farm_get_json(port, "/v1/workers", NULL), *a = json_object_get(o, "workers");
	json_t *w = NULL, *x;
	size_t i;
	json_array_foreach(a, i, x)
		if (!strcmp(json_string_value(json_object_get(x, "name")) ?: "", name))
			w = json_incref(x);
	json_decref(o);
	return w;
}

/* The index of the first event named kind in the document's log at or
 * after from, or -1. */
static int event_at(json_t *doc, const char *kind, int from)
{
	json_t *ev = json_object_get(doc, "events"), *e;
	size_t i;
	json_array_foreach(ev, i, e)
		if ((int)i >= from && !strcmp(json_string_value(json_object_get(e, "event")) ?: "", kind))
			return (int)i;
	return -1;
}

static const char *jstr(json_t *o, const char *k)
{
	return json_string_value(json_object_get(o, k)) ?: "";
}

/* Both workers (w, on host) listed by GET /v1/workers at port, after
 * their first heartbeats, with their fields, and by lumatrix workers. */
static void check_workers_listed(int port, const struct proc w[2], const char *host)
{
	/* both heartbeat */
	int listed = 0;
	for (double t0 = now_s(); listed < 2 && now_s() - t0 < 20; usleep(100000)) {
		json_t *o = farm_get_json(port, "/v1/workers", NULL);
		listed = (int)json_array_size(json_object_get(o, "workers"));
		json_decref(o);
	}
	LM_CHECK(listed == 2, "GET /v1/workers listed %d workers, expected 2", listed);
	char name0[300];
	snprintf(name0, sizeof(name0), "%s:%d", host, (int)w[0].pid);
	json_t *e0 = worker_entry(port, name0);
	LM_CHECK(e0, "worker %s not listed", name0);
	LM_CHECK(!strcmp(jstr(e0, "state"), "idle") && !strcmp(jstr(e0, "host"), host) &&
			 json_integer_value(json_object_get(e0, "threads")) == 1 &&
			 json_integer_value(json_object_get(e0, "pid")) == w[0].pid &&
			 strstr(jstr(e0, "build"), "lmwire/") &&
			 json_object_get(e0, "jobs_done") && json_object_get(e0, "seen"),
		 "worker entry: %s", json_dumps(e0, JSON_COMPACT));
	json_decref(e0);
	/* lumatrix workers prints them */
	char cmd[1024], out[4096] = "";
	snprintf(cmd, sizeof(cmd), "%s/lumatrix workers --server http://127.0.0.1:%d", lm_test_builddir(),
		 port);
	FILE *pf = popen(cmd, "r");
	size_t got = pf ? fread(out, 1, sizeof(out) - 1, pf) : 0;
	out[got] = 0;
	int prc = pf ? pclose(pf) : -1;
	char name1[300];
	snprintf(name1, sizeof(name1), "%s:%d", host, (int)w[1].pid);
	LM_CHECK(prc == 0 && strstr(out, "NAME") && strstr(out, "STATE") && strstr(out, name0) &&
			 strstr(out, name1) && strstr(out, "idle"),
		 "lumatrix workers (%d): %s", prc, out);
}

/* Job id ended done on the survivor alive_name after worker was lost:
 * delivered twice, its log in order (queued, taken, lost naming worker,
 * taken_over, taken, done). */
static void check_taken_over_doc(int port, const char *id, const char *worker,
				 const char *alive_name)
{
	json_t *doc = wfinished(port, id, 120);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "job: %s",
		 doc ? json_dumps(doc, JSON_COMPACT) : "timeout");
	LM_CHECK(!strcmp(jstr(doc, "worker"), alive_name), "document's worker: %s",
		 jstr(doc, "worker"));
	LM_CHECK(json_integer_value(json_object_get(doc, "deliveries")) == 2,
		 "deliveries %lld, expected 2",
		 (long long)json_integer_value(json_object_get(doc, "deliveries")));
	int q = event_at(doc, "queued", 0), t1 = event_at(doc, "taken", q),
	    l = event_at(doc, "lost", t1), o = event_at(doc, "taken_over", l),
	    t2 = event_at(doc, "taken", o), d = event_at(doc, "done", t2);
	LM_CHECK(q >= 0 && t1 > q && l > t1 && o > l && t2 > o && d > t2,
		 "event log out of order (queued %d taken %d lost %d taken_over %d taken %d done %d): "
		 "%s", q, t1, l, o, t2, d, json_dumps(json_object_get(doc, "events"), JSON_COMPACT));
	json_t *le = json_array_get(json_object_get(doc, "events"), (size_t)l);
	LM_CHECK(strstr(jstr(le, "detail"), worker), "the lost event names no worker: %s",
		 jstr(le, "detail"));
	json_decref(doc);
}

/* The survivor alive (alive_name) counts its job at its next heartbeat
 * and, stopped with SIGTERM, says so. */
static void check_survivor(int port, struct proc *alive, const char *alive_name)
{
	/* the survivor counts its job (at its next heartbeat) */
	json_t *sv = NULL;
	for (double t0 = now_s(); now_s() - t0 < 20; usleep(100000)) {
		json_decref(sv);
		sv = worker_entry(port, alive_name);
		if (sv && json_integer_value(json_object_get(sv, "jobs_done")) == 1 &&
		    !strcmp(jstr(sv, "state"), "idle"))
			break;
	}
	LM_CHECK(sv && json_integer_value(json_object_get(sv, "jobs_done")) == 1 &&
			 !strcmp(jstr(sv, "state"), "idle") && !jstr(sv, "job")[0] &&
			 json_integer_value(json_object_get(sv, "takeovers")) == 1,
		 "survivor: %s", sv ? json_dumps(sv, JSON_COMPACT) : "none");
	json_decref(sv);
	/* a worker stopped with SIGTERM says so */
	farm_proc_kill(alive, SIGTERM);
	json_t *st = worker_entry(port, alive_name);
	LM_CHECK(st && !strcmp(jstr(st, "state"), "stopped"), "stopped worker: %s",
		 st ? json_dumps(st, JSON_COMPACT) : "none");
	json_decref(st);
}

/* Two workers with heartbeats every 0.5 s and --claim-after 120: both
 * listed by GET /v1/workers (host, threads, state, build); the one that
 * renders the slow job says so; SIGKILLed, it is listed lost and its job
 * is taken over by the other as soon as its heartbeat expires (1.5 s),
 * far sooner than --claim-after; the job ends done once, delivered
 * twice, and its log tells it. */
LM_TEST(farm_worker_heartbeat_lost_taken_over)
{
	struct proc redis = { 0 }, api = { 0 }, w[2] = { { 0 } };
	const char *more[] = { "--claim-after", "120", "--heartbeat", "0.5", NULL };
	char id[64], worker[300] = "";
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", more) == 0, "api");
	LM_CHECK(farm_node_start_args(&w[0], &redis, "lumatrixd", "worker", "w0", more) == 0, "w0");
	LM_CHECK(farm_node_start_args(&w[1], &redis, "lumatrixd", "worker", "w1", more) == 0, "w1");
	char host[256] = "";
	gethostname(host, sizeof(host) - 1);
	check_workers_listed(api.port, w, host);
	if (lm_test_failed)
		return;
	LM_CHECK(farm_post_job_reply(api.port, FARM_SLOW, NULL, id, sizeof(id), NULL, 0) == 202, "POST slow job");
	pid_t victim = 0;
	for (double t0 = now_s(); !victim && now_s() - t0 < 60; usleep(20000)) {
		char v[32], st[32];
		rget(redis.port, id, "version", v, sizeof(v));
		rget(redis.port, id, "state", st, sizeof(st));
		rget(redis.port, id, "worker", worker, sizeof(worker));
		const char *colon = strrchr(worker, ':');
		if (atoi(v) >= 1 && !strcmp(st, "running") && colon)
			victim = (pid_t)atol(colon + 1);
	}
	LM_CHECK(victim == w[0].pid || victim == w[1].pid, "no worker seen rendering the job");
	json_t *ev = NULL; /* at its next heartbeat */
	for (double t0 = now_s(); now_s() - t0 < 10; usleep(50000)) {
		json_decref(ev);
		ev = worker_entry(api.port, worker);
		if (ev && !strcmp(jstr(ev, "state"), "rendering"))
			break;
	}
	LM_CHECK(ev && !strcmp(jstr(ev, "state"), "rendering") && !strcmp(jstr(ev, "job"), id),
		 "the rendering worker's entry: %s", ev ? json_dumps(ev, JSON_COMPACT) : "none");
	json_decref(ev);
	struct proc *dead = victim == w[0].pid ? &w[0] : &w[1];
	struct proc *alive = dead == &w[0] ? &w[1] : &w[0];
	double t_kill = now_s();
	farm_proc_kill(dead, SIGKILL);
	/* the other worker has it well before --claim-after (120 s) */
	char now_worker[300] = "";
	double t_taken = 0;
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(20000)) {
		rget(redis.port, id, "worker", now_worker, sizeof(now_worker));
		if (now_worker[0] && strcmp(now_worker, worker)) {
			t_taken = now_s() - t_kill;
			break;
		}
	}
	LM_CHECK(t_taken > 0, "the job was not taken over within 60 s of the SIGKILL");
	LM_NOTE("SIGKILL to take-over: %.2f s (heartbeat 0.5 s, TTL 1.5 s, --claim-after 120)",
		t_taken);
	char alive_name[300];
	snprintf(alive_name, sizeof(alive_name), "%s:%d", host, (int)alive->pid);
	LM_CHECK(!strcmp(now_worker, alive_name), "taken by %s, expected %s", now_worker,
		 alive_name);
	json_t *lost = worker_entry(api.port, worker);
	LM_CHECK(lost && !strcmp(jstr(lost, "state"), "lost"), "the dead worker's entry: %s",
		 lost ? json_dumps(lost, JSON_COMPACT) : "none (dropped)");
	json_decref(lost);
	check_taken_over_doc(api.port, id, worker, alive_name);
	if (lm_test_failed)
		return;
	char renders[16];
	rget(redis.port, id, "renders", renders, sizeof(renders));
	LM_CHECK(!strcmp(renders, "1"), "stored %s final images", renders);
	check_survivor(api.port, alive, alive_name);
	if (lm_test_failed)
		return;
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* The only worker SIGKILLed mid-job: no one can take the job over, and
 * its document says so within a few seconds (worker_lost, event lost);
 * a worker started later takes it over at once (not after
 * --claim-after 120) and it ends done, delivered twice. */
LM_TEST(farm_worker_lost_marked_then_taken_over)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 }, w2 = { 0 };
	const char *more[] = { "--claim-after", "120", "--heartbeat", "0.5", NULL };
	char id[64], worker[300] = "", path[128];
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", more) == 0, "api");
	LM_CHECK(farm_node_start_args(&w, &redis, "lumatrixd", "worker", "w", more) == 0, "w");
	LM_CHECK(farm_post_job_reply(api.port, FARM_SLOW, NULL, id, sizeof(id), NULL, 0) == 202, "POST");
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(20000)) {
		char v[32];
		rget(redis.port, id, "version", v, sizeof(v));
		rget(redis.port, id, "worker", worker, sizeof(worker));
		if (atoi(v) >= 1 && worker[0])
			break;
	}
	LM_CHECK(worker[0], "the job never ran");
	double t_kill = now_s();
	farm_proc_kill(&w, SIGKILL);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	json_t *doc = NULL;
	double t_marked = -1;
	for (double t0 = now_s(); now_s() - t0 < 30; usleep(50000)) {
		json_decref(doc);
		doc = farm_get_json(api.port, path, NULL);
		if (!strcmp(jstr(doc, "worker_lost"), worker) && event_at(doc, "lost", 0) >= 0) {
			t_marked = now_s() - t_kill;
			break;
		}
	}
	LM_CHECK(t_marked >= 0, "the document never said the worker was lost: %s",
		 doc ? json_dumps(doc, JSON_COMPACT) : "none");
	LM_NOTE("SIGKILL of the only worker to the document saying so: %.2f s (heartbeat 0.5 s)",
		t_marked);
	LM_CHECK(!strcmp(jstr(doc, "state"), "running"), "state %s", jstr(doc, "state"));
	json_decref(doc);
	double t_start = now_s();
	LM_CHECK(farm_node_start_args(&w2, &redis, "lumatrixd", "worker", "w2", more) == 0, "w2");
	doc = wfinished(api.port, id, 100);
	double t_done = now_s() - t_start;
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "job: %s",
		 doc ? json_dumps(doc, JSON_COMPACT) : "timeout");
	LM_NOTE("a new worker took it over and finished it %.2f s after it started", t_done);
	LM_CHECK(json_integer_value(json_object_get(doc, "deliveries")) == 2, "deliveries %lld",
		 (long long)json_integer_value(json_object_get(doc, "deliveries")));
	LM_CHECK(!json_object_get(doc, "worker_lost"), "still says lost");
	int l = event_at(doc, "lost", 0), o = event_at(doc, "taken_over", l);
	LM_CHECK(l >= 0 && o > l && event_at(doc, "done", o) > o, "events: %s",
		 json_dumps(json_object_get(doc, "events"), JSON_COMPACT));
	int lost_events = 0;
	json_t *e;
	size_t i;
	json_array_foreach(json_object_get(doc, "events"), i, e)
		lost_events += !strcmp(jstr(e, "event"), "lost");
	LM_CHECK(lost_events == 1, "%d lost events (the reconciler and the taker each once?)",
		 lost_events);
	json_decref(doc);
	farm_proc_kill(&w2, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* A job left `running` with no stream entry and no live worker (as after
 * a Redis restart that lost a worker's final write): the reconciler
 * queues it again and a worker renders it; a split one fails, saying
 * why. */
LM_TEST(farm_reconciler_requeues_orphan)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char id[64], id2[64], st[32];
	const char *more[] = { "--claim-after", "1", NULL };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", more) == 0, "api");
	LM_CHECK(farm_post_job_reply(api.port, "{" FARM_SMALL_AUTO ",\"seed\":3}", NULL, id, sizeof(id), NULL, 0) == 202,
		 "POST");
	LM_CHECK(farm_post_job_reply(api.port, "{" FARM_SMALL_AUTO ",\"seed\":4}", NULL, id2, sizeof(id2), NULL, 0) == 202,
		 "POST");
	/* no worker yet: make both orphans as a lost final write leaves them */
	redisContext *c = farm_redis_connect(redis.port);
	redisReply *r = redisCommand(c, "XRANGE lm:stream - +");
	for (size_t i = 0; r && r->type == REDIS_REPLY_ARRAY && i < r->elements; i++) {
		redisReply *d = redisCommand(c, "XDEL lm:stream %s", r->element[i]->element[0]->str);
		freeReplyObject(d);
	}
	freeReplyObject(r);
	r = redisCommand(c, "HSET lm:job:%s state running stage columns worker ghost:1", id);
	freeReplyObject(r);
	r = redisCommand(c, "HSET lm:job:%s state running stage columns worker ghost:1 planned 1",
			 id2);
	freeReplyObject(r);
	redisFree(c);
	for (double t0 = now_s(); now_s() - t0 < 30; usleep(100000)) {
		rget(redis.port, id, "state", st, sizeof(st));
		if (!strcmp(st, "queued"))
			break;
	}
	LM_CHECK(!strcmp(st, "queued"), "the orphan was not re-queued: %s", st);
	LM_CHECK(farm_node_start_args(&w, &redis, "lumatrixd", "worker", "w", more) == 0, "worker");
	json_t *doc = wfinished(api.port, id, 60);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "re-queued job: %s",
		 doc ? json_dumps(doc, JSON_COMPACT) : "timeout");
	LM_CHECK(event_at(doc, "requeued", 0) >= 0 &&
			 event_at(doc, "done", event_at(doc, "requeued", 0)) >= 0,
		 "events: %s", json_dumps(json_object_get(doc, "events"), JSON_COMPACT));
	json_decref(doc);
	doc = wfinished(api.port, id2, 30);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "failed") &&
			 strstr(jstr(doc, "error"), "no stream entry and no live worker"),
		 "split orphan: %s", doc ? json_dumps(doc, JSON_COMPACT) : "timeout");
	json_decref(doc);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);
}

/* GET path (with the extra header lines) until the job has ended done or
 * failed, up to 60 s: its last document (a new reference; NULL if none
 * came). */
static json_t *polled_doc(int port, const char *path, const char *extra)
{
	json_t *doc = NULL;
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(50000)) {
		struct resp r;
		if (http(port, "GET", path, NULL, 0, extra, 10, &r))
			continue;
		json_decref(doc);
		doc = json_loadb(r.body, r.len, 0, NULL);
		resp_free(&r);
		if (!strcmp(jstr(doc, "state"), "done") || !strcmp(jstr(doc, "state"), "failed"))
			break;
	}
	return doc;
}

/* The finished farm job's document: resolved parameters, the worker (pid
 * on this host) and its one delivery, alice as its owner, when it was
 * submitted, its event log. */
static void check_farm_doc(json_t *doc, pid_t pid)
{
	json_t *p = json_object_get(doc, "params");
	LM_CHECK(strcmp(jstr(p, "visibility"), "auto") && jstr(p, "visibility")[0] &&
			 jstr(doc, "visibility_why")[0],
		 "visibility not resolved on the farm: %s / %s", jstr(p, "visibility"),
		 jstr(doc, "visibility_why"));
	LM_CHECK(json_is_number(json_object_get(p, "dmin")) &&
			 json_number_value(json_object_get(p, "dmin")) > 0,
		 "dmin not resolved: %s", json_dumps(p, JSON_COMPACT));
	LM_CHECK(json_integer_value(json_object_get(p, "rows")) == 30 &&
			 json_integer_value(json_object_get(p, "columns")) == 60,
		 "rows/columns: %s", json_dumps(p, JSON_COMPACT));
	char host[256] = "", wname[300];
	gethostname(host, sizeof(host) - 1);
	snprintf(wname, sizeof(wname), "%s:%d", host, (int)pid);
	LM_CHECK(!strcmp(jstr(doc, "worker"), wname), "worker %s, expected %s", jstr(doc, "worker"),
		 wname);
	LM_CHECK(json_integer_value(json_object_get(doc, "deliveries")) == 1, "deliveries");
	LM_CHECK(!strcmp(jstr(doc, "owner"), "alice"), "owner: %s", jstr(doc, "owner"));
	const char *sub = jstr(doc, "submitted");
	LM_CHECK(strlen(sub) == 20 && sub[4] == '-' && sub[10] == 'T' && sub[19] == 'Z',
		 "submitted: '%s'", sub);
	int q = event_at(doc, "queued", 0), t = event_at(doc, "taken", q), d = event_at(doc, "done", t);
	LM_CHECK(q == 0 && t > q && d > t, "events: %s",
		 json_dumps(json_object_get(doc, "events"), JSON_COMPACT));
	LM_CHECK(strstr(jstr(json_array_get(json_object_get(doc, "events"), 0), "detail"), "alice"),
		 "the queued event names no owner");
}

/* The same fields without the farm (worker "local"), and a split on a
 * method that renders whole refused there too. */
static void check_local_doc(void)
{
	struct daemon dm;
	LM_CHECK(daemon_start(&dm, NULL) == 0, "daemon");
	char lid[64];
	LM_CHECK(post_job(&dm, "{" FARM_SMALL_AUTO ",\"seed\":9}", lid, sizeof(lid)) == 202, "POST local");
	char state[32];
	wait_job(&dm, lid, 60, state, sizeof(state));
	json_t *ld = get_job(&dm, lid);
	LM_CHECK(ld && !strcmp(jstr(ld, "state"), "done") && !strcmp(jstr(ld, "worker"), "local") &&
			 json_integer_value(json_object_get(ld, "deliveries")) == 1 &&
			 json_is_null(json_object_get(ld, "owner")) && strlen(jstr(ld, "submitted")) == 20,
		 "local job: %s", ld ? json_dumps(ld, JSON_COMPACT) : "none");
	int q = event_at(ld, "queued", 0), t = event_at(ld, "started", q), d = event_at(ld, "done", t);
	LM_CHECK(q == 0 && t > 0 && d > t, "local events: %s",
		 json_dumps(json_object_get(ld, "events"), JSON_COMPACT));
	json_decref(ld);
	json_t *lw = farm_get_json(dm.port, "/v1/workers", NULL);
	json_t *l0 = json_array_get(json_object_get(lw, "workers"), 0);
	LM_CHECK(l0 && !strcmp(jstr(l0, "name"), "local") &&
			 json_integer_value(json_object_get(l0, "jobs_done")) == 1,
		 "local /v1/workers: %s", lw ? json_dumps(lw, JSON_COMPACT) : "none");
	json_decref(lw);
	int st = post_job(&dm, "{\"scene\":\"cornell\",\"method\":\"lightcuts\",\"split\":2}", NULL, 0);
	LM_CHECK(st == 400, "split on lightcuts without the farm: %d", st);
	daemon_stop(&dm, 10);
}

/* What a finished farm job's document says: the resolved parameters
 * (visibility auto decided, dmin the scene's), the worker and its
 * deliveries, the token that submitted it, when, and its event log; a
 * split on a method that renders whole is refused naming the method.
 * The same fields without the farm (worker "local"). */
LM_TEST(farm_job_document_fields)
{
	struct proc redis = { 0 }, api = { 0 }, w = { 0 };
	char tokens[512], id[64], body[2048];
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\n") == 0, "token file");
	const char *more[] = { "--token-file", tokens, NULL };
	LM_CHECK(farm_redis_start(&redis, 0) == 0, "redis-server did not start");
	LM_CHECK(farm_node_start_args(&api, &redis, "lumatrixd", "api", "api", more) == 0, "api");
	LM_CHECK(farm_node_start(&w, &redis, "lumatrixd", "worker", "w", NULL) == 0, "worker");
	const char *auth = "Authorization: Bearer " TOK_ALICE "\r\n";
	LM_CHECK(farm_post_job_reply(api.port, "{" FARM_SMALL_AUTO ",\"seed\":9}", auth, id,
				     sizeof(id), NULL, 0) == 202,
		 "POST");
	/* the refusal: lightslice never splits */
	int st = farm_post_job_reply(api.port,
				     "{\"scene\":\"cornell\",\"method\":\"lightslice\",\"split\":4}",
				     auth, NULL, 0, body, sizeof(body));
	LM_CHECK(st == 400 && strstr(body, "lightslice") && strstr(body, "\"field\":\"split\""),
		 "split on lightslice: %d %s", st, body);
	char path[128], extra[256];
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	snprintf(extra, sizeof(extra), "%s", auth);
	json_t *doc = polled_doc(api.port, path, extra);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done"), "job: %s",
		 doc ? json_dumps(doc, JSON_COMPACT) : "none");
	check_farm_doc(doc, w.pid);
	if (lm_test_failed)
		return;
	json_decref(doc);
	/* requeued on the farm: a new job, as it ran, rendered again */
	char rq[160], rid[64] = "";
	snprintf(rq, sizeof(rq), "/v1/jobs/%s/requeue", id);
	struct resp rr;
	LM_CHECK(http(api.port, "POST", rq, NULL, 0, auth, 10, &rr) == 0, "POST requeue");
	const char *rp = strstr(rr.body, "\"id\":\"");
	if (rr.status == 202 && rp)
		snprintf(rid, sizeof(rid), "%.*s", (int)strcspn(rp + 6, "\""), rp + 6);
	int rst = rr.status;
	resp_free(&rr);
	LM_CHECK(rst == 202 && rid[0], "requeue on the farm: %d", rst);
	snprintf(path, sizeof(path), "/v1/jobs/%s", rid);
	doc = polled_doc(api.port, path, extra);
	LM_CHECK(doc && !strcmp(jstr(doc, "state"), "done") && !strcmp(jstr(doc, "owner"), "alice") &&
			 strstr(jstr(doc, "params_note"), id),
		 "requeued job: %s", doc ? json_dumps(doc, JSON_COMPACT) : "none");
	json_decref(doc);
	farm_proc_kill(&w, SIGTERM);
	farm_proc_kill(&api, SIGTERM);
	farm_proc_kill(&redis, SIGTERM);

	/* without the farm: the same fields, worker "local" */
	check_local_doc();
}
