/* farm_jobs.c -- a client's calls on a farm for the farm tests
 * (test_farm.c, test_farm_nginx.c, test_farm_split.c, test_farm_workers.c,
 * test_farm_ops.c): start a node, post a job and wait for it, read a
 * job's Redis fields, and compare a job's images with the CLI's render of
 * the same parameters.
 */
#include "farm_jobs.h"
#include "test.h"
#include "texture.h"
#include "util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* One request with a NUL-terminated body (or none) through
 * daemon_client.h's client. */
int farm_http(int port, const char *method, const char *path, const char *body,
		     double timeout, struct resp *r)
{
	return http(port, method, path, body, body ? strlen(body) : 0, NULL, timeout, r);
}

/* The daemon binary node_start runs, under the build folder. */
const char *farm_node_bin = "lumatrixd";

/* lumatrixd --role ROLE against redis (farm_fixture.h), farm_node_bin's. */
int farm_node(struct proc *p, const struct proc *redis, const char *role, const char *name,
		      const char *extra)
{
	return farm_node_start(p, redis, farm_node_bin, role, name, extra);
}

int farm_post_job(int port, const char *json, char *id, size_t idlen)
{
	return farm_post_job_reply(port, json, NULL, id, idlen, NULL, 0);
}

/* The same with extra header lines (or NULL), id NULL or set on 202, and
 * the reply's body into body when not NULL. */
int farm_post_job_reply(int port, const char *json, const char *extra, char *id, size_t idlen,
			char *body, size_t blen)
{
	struct resp r;
	if (http(port, "POST", "/v1/jobs", json, strlen(json), extra, 10, &r))
		return -1;
	const char *p = strstr(r.body, "\"id\":\"");
	if (r.status == 202 && p && id)
		snprintf(id, idlen, "%.*s", (int)strcspn(p + 6, "\""), p + 6);
	if (body)
		snprintf(body, blen, "%s", r.body);
	int st = r.status;
	resp_free(&r);
	return st;
}

/* The job's state as one api node reports it, waiting up to timeout
 * seconds for it to finish. */
void farm_wait_job(int port, const char *id, double timeout, char *state, size_t n)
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
long long farm_job_field(const struct proc *redis, const char *id, const char *field,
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

/* HGET lm:job:ID field into out ("" when absent), as the admin user. */
void farm_hget_admin(int port, const char *id, const char *field, char *out, size_t n)
{
	redisContext *c = farm_redis_admin(port);
	redisReply *r = c && !c->err ? redisCommand(c, "HGET lm:job:%s %s", id, field) : NULL;
	snprintf(out, n, "%s", r && r->type == REDIS_REPLY_STRING ? r->str : "");
	if (r)
		freeReplyObject(r);
	if (c)
		redisFree(c);
}

/* Fetches the job's EXR from an api node and compares it byte for byte
 * with the CLI's for cli_args.  0 equal, else -1 with why. */
/* Whether the api node's image.png of job id shows the pixels of png
 * (the CLI's file of the same render): decoded and compared, because the
 * daemon and the CLI compress at different levels.  A job that named no
 * exposure is the case that matters: the api node never loads the scene
 * whose exposure the worker resolved. */
int farm_same_png(int port, const char *id, const char *png, char *why, size_t wl)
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
int farm_same_as_cli(int port, const char *id, const char *cli_args, char *why, size_t wl)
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
		rc = farm_same_png(port, id, png, why, wl);
	if (r.body)
		resp_free(&r);
	free(cli);
	return rc;
}

char *farm_why(void)
{
	static char why[512];
	return why;
}
