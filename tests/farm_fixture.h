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
/* redis-server on port (0: a free one) with deploy/redis/lumatrix.conf,
 * its port, dir and password replaced and fsync on every write (a killed
 * server loses nothing); waits for PING as the farm's user.  0, or -1. */
int farm_redis_start(struct proc *p, int port);
/* build/BIN --role ROLE against redis, one render thread of one CPU
 * thread, --claim-after 1, --max-deliveries max_deliveries where not
 * NULL; its log NAME.log in the scratch folder; waits for /healthz.
 * 0, or -1 (it did not start or exited). */
int farm_node_start(struct proc *p, const struct proc *redis, const char *bin, const char *role,
		    const char *name, const char *max_deliveries);
/* The same with more arguments (NULL-terminated, at most 16) after the
 * fixture's own; a later option overrides an earlier one (--claim-after). */
int farm_node_start_args(struct proc *p, const struct proc *redis, const char *bin,
			 const char *role, const char *name, const char *const *more);
/* GET path from 127.0.0.1:port (daemon_client.h) and its body parsed as
 * JSON (a new reference), or NULL; *status (may be NULL) its status. */
json_t *farm_get_json(int port, const char *path, int *status);

#endif
