/* farm_fixture.h -- the farm tests' processes: a real redis-server on a
 * free loopback port in the test's scratch folder (deploy/redis's
 * config, the farm's user and a test password) and lumatrixd nodes in
 * their roles against it.  Shared by test_farm.c and test_farm_frames.c.
 *
 * Every process is started with PR_SET_PDEATHSIG, so a failed test
 * leaves nothing behind; farm_proc_kill stops and reaps one.
 */
#ifndef LM_FARM_FIXTURE_H
#define LM_FARM_FIXTURE_H

#include <hiredis/hiredis.h>
#include <jansson.h>
#include <sys/types.h>

/* The farm's Redis user and its password (deploy/redis/lumatrix.conf). */
#define REDIS_USER "lumatrix"
#define REDIS_PASSWORD "farm-test-password-0123456789"
/* The tests' own user, added to their copy of the config: every command
 * on every key, so a test can list keys (SCAN), read TTLs and memory,
 * which the farm's user may not.  Nothing of the farm signs in as it. */
#define REDIS_ADMIN "lmtest"

struct proc {
	pid_t pid;
	int port;
};

/* argv run as a child with stdout and stderr to log. */
pid_t farm_spawn(const char *log, const char *const *argv);
/* Sends sig (when running) and reaps it; pid 0 after. */
void farm_proc_kill(struct proc *p, int sig);
/* A connection to redis at port, signed in as the farm's user; NULL (or
 * a context with err set) when it cannot be.  The caller redisFrees. */
redisContext *farm_redis_connect(int port);
/* The same, signed in as REDIS_ADMIN. */
redisContext *farm_redis_admin(int port);
/* redis-server on port (0: a free one) with deploy/redis/lumatrix.conf,
 * its port, dir and password replaced, REDIS_ADMIN added and fsync on
 * every write (a killed server loses nothing); waits for PING.  0, or -1. */
int farm_redis_start(struct proc *p, int port);
/* The same with the config file conf (NULL: the committed one), its
 * appendfsync kept when keep_fsync, and the lines extra (or NULL)
 * appended. */
int farm_redis_start_conf(struct proc *p, int port, const char *conf, int keep_fsync,
			  const char *extra);
/* build/BIN --role ROLE against redis, one render thread of one CPU
 * thread, --claim-after 1, --max-deliveries max_deliveries where not
 * NULL; its log NAME.log in the scratch folder; waits for /healthz.
 * 0, or -1 (it did not start or exited). */
int farm_node_start(struct proc *p, const struct proc *redis, const char *bin, const char *role,
		    const char *name, const char *max_deliveries);
/* The same with more arguments: args, NULL-terminated (at most 8). */
int farm_node_start_args(struct proc *p, const struct proc *redis, const char *bin,
			 const char *role, const char *name, const char *const *args);

/* Debian's nginx with deploy/nginx/lumatrix.conf as committed in front of
 * two upstream ports (they may be one, or have nothing listening): only
 * the upstream's ports, the listen lines (127.0.0.1, free ports) and the
 * log folder are replaced, and without FARM_NGINX_TLS the TLS lines
 * (listen ssl, ssl_*) are dropped; with it the certificate lines point at
 * a self-signed one made here.  Its configuration, logs and temp folders
 * live in lm_test_outside_tmpdir()/nginx, which nginx can read wherever
 * the checkout is (it runs as nobody when the tests run as root: a
 * checkout under a 0700 home folder is out of its reach).  Its error log
 * is at level info. */
#define FARM_NGINX_TLS 1
struct farm_nginx {
	struct proc p;                /* p.port: the TLS server's (or plain) port */
	int redirect_port;            /* the port-80 server's */
	char dir[256];                /* the scratch folder */
	char error_log[320], access_log[320];
};
/* Writes the configuration, starts nginx and waits until it accepts
 * connections.  0, or -1 with why in err. */
int farm_nginx_start(struct farm_nginx *n, int up0, int up1, int flags, char *err,
		     size_t errlen);
void farm_nginx_stop(struct farm_nginx *n);
/* GET path from 127.0.0.1:port (daemon_client.h) and its body parsed as
 * JSON (a new reference), or NULL; *status (may be NULL) its status. */
json_t *farm_get_json(int port, const char *path, int *status);

#endif
