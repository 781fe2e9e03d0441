/* farm_fixture.c -- the farm tests' redis-server and lumatrixd nodes
 * (farm_fixture.h). */
#include "farm_fixture.h"
#include "daemon_client.h"
#include "test.h"

#include <jansson.h>

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

pid_t farm_spawn(const char *log, const char *const *argv)
{
	pid_t pid = fork();
	if (pid == 0) {
		prctl(PR_SET_PDEATHSIG, SIGKILL); /* a failed test leaves nothing behind */
		/* a runner started in the background ignores SIGINT, and an
		 * ignored signal stays ignored across exec: bash could not trap
		 * the Ctrl-C farm_local_script_https_submit sends */
		signal(SIGINT, SIG_DFL);
		signal(SIGTERM, SIG_DFL);
		FILE *f = freopen(log, "w", stderr);
		f = freopen(log, "a", stdout);
		(void)f;
		execvp(argv[0], (char *const *)argv);
		_exit(127);
	}
	return pid;
}

void farm_proc_kill(struct proc *p, int sig)
{
	if (p->pid > 0) {
		kill(p->pid, sig);
		waitpid(p->pid, NULL, 0);
	}
	p->pid = 0;
}

redisContext *farm_redis_connect(int port)
{
	redisContext *c = redisConnect("127.0.0.1", port);
	if (c && !c->err) {
		redisReply *r = redisCommand(c, "AUTH " REDIS_USER " " REDIS_PASSWORD);
		if (r)
			freeReplyObject(r);
	}
	return c;
}

int farm_redis_start(struct proc *p, int port)
{
	char log[512], conf[1024], cmd[4096];
	p->port = port ? port : lm_test_free_port();
	static int runs;
	snprintf(log, sizeof(log), "%s/redis-%d.log", lm_test_tmpdir(), runs++);
	snprintf(conf, sizeof(conf), "%s/redis.conf", lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd),
		 "sed -e 's|^port .*|port %d|' -e 's|^dir .*|dir %s|' "
		 "-e 's|CHANGE-ME-redis-password|" REDIS_PASSWORD "|' "
		 "-e 's|^appendfsync .*|appendfsync always|' %s/deploy/redis/lumatrix.conf > %s",
		 p->port, lm_test_tmpdir(), lm_test_srcdir(), conf);
	if (system(cmd) != 0)
		return -1;
	const char *argv[] = { "redis-server", conf, NULL };
	p->pid = farm_spawn(log, argv);
	for (int i = 0; i < 200; i++, usleep(25000)) {
		redisContext *c = farm_redis_connect(p->port);
		redisReply *r = c && !c->err ? redisCommand(c, "PING") : NULL;
		int ok = r && r->type == REDIS_REPLY_STATUS;
		if (r)
			freeReplyObject(r);
		if (c)
			redisFree(c);
		if (ok)
			return 0;
	}
	return -1;
}

int farm_node_start(struct proc *p, const struct proc *redis, const char *bin, const char *role,
		    const char *name, const char *extra)
{
	const char *more[] = { "--max-deliveries", extra, NULL };
	return farm_node_start_args(p, redis, bin, role, name, extra ? more : NULL);
}

json_t *farm_get_json(int port, const char *path, int *status)
{
	struct resp r;
	if (status)
		*status = 0;
	if (http(port, "GET", path, NULL, 0, NULL, 10, &r))
		return NULL;
	if (status)
		*status = r.status;
	json_t *o = json_loadb(r.body, r.len, 0, NULL);
	resp_free(&r);
	return o;
}

int farm_node_start_args(struct proc *p, const struct proc *redis, const char *bin,
			 const char *role, const char *name, const char *const *more)
{
	char path[1024], listen[64], url[64], log[512], pw[512];
	p->port = lm_test_free_port();
	snprintf(pw, sizeof(pw), "%s/redis-password", lm_test_tmpdir());
	FILE *pf = fopen(pw, "w");
	if (!pf)
		return -1;
	fputs(REDIS_PASSWORD "\n", pf);
	fclose(pf);
	snprintf(path, sizeof(path), "%s/%s", lm_test_builddir(), bin);
	snprintf(listen, sizeof(listen), "127.0.0.1:%d", p->port);
	/* the user in the URL, the password from a file (not in ps) */
	snprintf(url, sizeof(url), "redis://" REDIS_USER ":@127.0.0.1:%d", redis->port);
	snprintf(log, sizeof(log), "%s/%s.log", lm_test_tmpdir(), name);
	const char *argv[32] = { path, "--listen", listen, "--redis", url, "--role", role,
				 "--claim-after", "1", "--render-threads", "1", "--threads", "1",
				 "--redis-password-file", pw };
	int n = 15;
	for (int i = 0; more && more[i] && n < 31; i++)
		argv[n++] = more[i];
	argv[n] = NULL;
	p->pid = farm_spawn(log, argv);
	for (int i = 0; i < 200; i++, usleep(50000)) {
		struct resp r;
		if (http(p->port, "GET", "/healthz", NULL, 0, NULL, 2, &r) == 0) {
			int ok = r.status == 200;
			resp_free(&r);
			if (ok)
				return 0;
		}
		if (waitpid(p->pid, NULL, WNOHANG) == p->pid)
			return -1;
	}
	return -1;
}
