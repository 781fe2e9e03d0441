/* farm_fixture.c -- the farm tests' redis-server and lumatrixd nodes
 * (farm_fixture.h). */
#include "farm_fixture.h"
#include "daemon_client.h"
#include "test.h"

#include <jansson.h>
#include <arpa/inet.h>
#include <grp.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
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

redisContext *farm_redis_admin(int port)
{
	redisContext *c = redisConnect("127.0.0.1", port);
	if (c && !c->err) {
		redisReply *r = redisCommand(c, "AUTH " REDIS_ADMIN " " REDIS_PASSWORD);
		if (r)
			freeReplyObject(r);
	}
	return c;
}

int farm_redis_start_conf(struct proc *p, int port, const char *src, int keep_fsync,
			  const char *extra)
{
	char log[512], conf[1024], def[1024], cmd[8192];
	p->port = port ? port : lm_test_free_port();
	static int runs;
	snprintf(log, sizeof(log), "%s/redis-%d.log", lm_test_tmpdir(), runs++);
	snprintf(conf, sizeof(conf), "%s/redis.conf", lm_test_tmpdir());
	snprintf(def, sizeof(def), "%s/deploy/redis/lumatrix.conf", lm_test_srcdir());
	snprintf(cmd, sizeof(cmd),
		 "sed -e 's|^port .*|port %d|' -e 's|^dir .*|dir %s|' "
		 "-e 's|CHANGE-ME-redis-password|" REDIS_PASSWORD "|' %s %s > %s && "
		 "echo 'user " REDIS_ADMIN " on >" REDIS_PASSWORD " ~* &* +@all' >> %s",
		 p->port, lm_test_tmpdir(), keep_fsync ? "" : "-e 's|^appendfsync .*|appendfsync always|'",
		 src ? src : def, conf, conf);
	if (system(cmd) != 0)
		return -1;
	if (extra) {
		FILE *f = fopen(conf, "a");
		if (!f)
			return -1;
		fprintf(f, "%s\n", extra);
		fclose(f);
	}
	const char *argv[] = { "redis-server", conf, NULL };
	p->pid = farm_spawn(log, argv);
	for (int i = 0; i < 200; i++, usleep(25000)) {
		redisContext *c = farm_redis_admin(p->port);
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

int farm_redis_start(struct proc *p, int port)
{
	return farm_redis_start_conf(p, port, NULL, 0, NULL);
}

int farm_node_start(struct proc *p, const struct proc *redis, const char *bin, const char *role,
		    const char *name, const char *extra)
{
	const char *args[] = { "--max-deliveries", extra, NULL };
	return farm_node_start_args(p, redis, bin, role, name, extra ? args : NULL);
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
			 const char *role, const char *name, const char *const *args)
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
	const char *argv[24] = { path, "--listen", listen, "--redis", url, "--role", role,
				 "--claim-after", "1", "--render-threads", "1", "--threads", "1",
				 "--redis-password-file", pw };
	int n = 15;
	for (int i = 0; args && args[i] && i < 8; i++)
		argv[n++] = args[i];
	argv[n] = NULL;
	p->pid = farm_spawn(log, argv);
	/* a minute at most: under load 20-24 a worker was not up after 10 s */
	for (double t0 = now_s(); now_s() - t0 < 60; usleep(50000)) {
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

/* 1 once 127.0.0.1:port accepts a connection. */
static int port_open(int port)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port) };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	int ok = fd >= 0 && connect(fd, (struct sockaddr *)&sa, sizeof(sa)) == 0;
	if (fd >= 0)
		close(fd);
	return ok;
}

/* n's scratch folder and its var/ (nginx's logs, pid, temp files: its
 * user's).  0, or -1 with why in err. */
static int nginx_scratch(struct farm_nginx *n, char *var, size_t varlen, char *err,
			 size_t errlen)
{
	const char *top = lm_test_outside_tmpdir();
	if (access("/usr/sbin/nginx", X_OK)) {
		snprintf(err, errlen, "no /usr/sbin/nginx (deploy/install-deps.sh installs nginx-light)");
		return -1;
	}
	if (!top) {
		snprintf(err, errlen, "cannot make a scratch folder under /tmp");
		return -1;
	}
	snprintf(n->dir, sizeof(n->dir), "%s/nginx", top);
	snprintf(var, varlen, "%s/var", n->dir);
	if (mkdir(n->dir, 0755) || mkdir(var, 0700)) {
		snprintf(err, errlen, "cannot make %s", var);
		return -1;
	}
	/* the folder nginx writes (logs, pid, temp files) is its user's */
	struct passwd *pw = geteuid() == 0 ? getpwnam("nobody") : NULL;
	struct group *gr = geteuid() == 0 ? getgrnam("nogroup") : NULL;
	if (geteuid() == 0 && (!pw || !gr || chown(var, pw->pw_uid, gr->gr_gid))) {
		snprintf(err, errlen, "cannot give %s to nobody:nogroup", var);
		return -1;
	}
	return 0;
}

/* The sed arguments of the TLS server's lines into tls: with
 * FARM_NGINX_TLS a self-signed certificate made in n->dir, else the ssl
 * lines dropped and a plain listen.  0, or -1 with why in err. */
static int nginx_tls(struct farm_nginx *n, int flags, char *tls, size_t tlslen, char *err,
		     size_t errlen)
{
	char cmd[2048];
	if (!(flags & FARM_NGINX_TLS)) {
		snprintf(tls, tlslen,
			 "-e '/ssl_/d' -e 's|listen 443 ssl http2;|listen 127.0.0.1:%d;|'", n->p.port);
		return 0;
	}
	snprintf(cmd, sizeof(cmd),
		 "openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=127.0.0.1 "
		 "-keyout %s/privkey.pem -out %s/fullchain.pem >%s/openssl.log 2>&1 && "
		 "chmod 644 %s/privkey.pem",
		 n->dir, n->dir, n->dir, n->dir);
	if (system(cmd) != 0) {
		snprintf(err, errlen, "openssl could not make a certificate (%s/openssl.log)", n->dir);
		return -1;
	}
	snprintf(tls, tlslen,
		 "-e 's|/etc/ssl/lumatrix/|%s/|' "
		 "-e 's|listen 443 ssl http2;|listen 127.0.0.1:%d ssl http2;|'",
		 n->dir, n->p.port);
	return 0;
}

/* n->dir/site.conf (deploy/nginx/lumatrix.conf with the ports, logs and
 * tls lines replaced) and the nginx.conf that includes it.  0, or -1 with
 * why in err. */
static int nginx_conf(struct farm_nginx *n, int up0, int up1, const char *var, const char *tls,
		      char *err, size_t errlen)
{
	char cmd[8192];
	snprintf(cmd, sizeof(cmd),
		 "set -e; "
		 "sed -e 's|server 127.0.0.1:8080;|server 127.0.0.1:%d;|' "
		 "-e 's|server 127.0.0.1:8081;|server 127.0.0.1:%d;|' "
		 "-e 's|/var/log/nginx|%s|' -e '/listen \\[::\\]/d' %s "
		 "-e 's|listen 80;|listen 127.0.0.1:%d;|' %s/deploy/nginx/lumatrix.conf > %s/site.conf; "
		 "grep -q 'listen 127.0.0.1:%d' %s/site.conf; "
		 "printf '%%s\\n' 'daemon off;' 'master_process off;' 'pid %s/nginx.pid;' "
		 "'worker_rlimit_nofile 8192;' 'error_log %s info;' "
		 "'events { worker_connections 4096; }' 'http {' "
		 "'client_body_temp_path %s/body;' "
		 "'proxy_temp_path %s/proxy;' 'fastcgi_temp_path %s/fastcgi;' "
		 "'uwsgi_temp_path %s/uwsgi;' 'scgi_temp_path %s/scgi;' 'include %s/site.conf;' '}' "
		 "> %s/nginx.conf",
		 up0, up1, var, tls, n->redirect_port, lm_test_srcdir(), n->dir, n->p.port, n->dir,
		 var, n->error_log, var, var, var, var, var, n->dir, n->dir);
	if (system(cmd) != 0) {
		snprintf(err, errlen, "could not derive the nginx conf: %s", cmd);
		return -1;
	}
	return 0;
}

int farm_nginx_start(struct farm_nginx *n, int up0, int up1, int flags, char *err,
		     size_t errlen)
{
	char var[300], tls[1200] = "", conf[300], out[300];
	memset(n, 0, sizeof(*n));
	if (nginx_scratch(n, var, sizeof(var), err, errlen))
		return -1;
	n->p.port = lm_test_free_port();
	n->redirect_port = lm_test_free_port();
	snprintf(n->error_log, sizeof(n->error_log), "%s/error.log", var);
	snprintf(n->access_log, sizeof(n->access_log), "%s/lumatrix.access.log", var);
	if (nginx_tls(n, flags, tls, sizeof(tls), err, errlen) ||
	    nginx_conf(n, up0, up1, var, tls, err, errlen))
		return -1;
	snprintf(conf, sizeof(conf), "%s/nginx.conf", n->dir);
	snprintf(out, sizeof(out), "%s/nginx.out", lm_test_tmpdir());
	const char *as_root[] = { "setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups",
				  "/usr/sbin/nginx", "-p", var, "-c", conf, "-e", n->error_log,
				  NULL };
	n->p.pid = farm_spawn(out, geteuid() == 0 ? as_root : as_root + 4);
	for (int i = 0; i < 200; i++, usleep(50000)) {
		if (port_open(n->p.port))
			return 0;
		if (waitpid(n->p.pid, NULL, WNOHANG) == n->p.pid) {
			n->p.pid = 0;
			break;
		}
	}
	snprintf(err, errlen, "nginx did not start (see %s, %s)", out, n->error_log);
	return -1;
}

void farm_nginx_stop(struct farm_nginx *n)
{
	farm_proc_kill(&n->p, SIGTERM);
}
