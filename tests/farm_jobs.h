/* farm_jobs.h -- what the farm tests (test_farm.c, test_farm_nginx.c,
 * test_farm_split.c, test_farm_workers.c, test_farm_ops.c) share besides farm_fixture.h: the job bodies they
 * post and the client calls of farm_jobs.c.
 */
#ifndef LM_FARM_JOBS_H
#define LM_FARM_JOBS_H

#include "daemon_client.h"
#include "farm_fixture.h"

#include <stddef.h>

#define FARM_SMALL "\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":32,\"height\":32," \
		   "\"vpls\":1000,\"rows\":30,\"columns\":60,\"visibility\":\"raytrace\""
#define FARM_SMALL_CLI "--method mrcs --width 32 --height 32 --vpls 1000 --rows 30 --columns 60 " \
		       "--visibility raytrace"
/* FARM_SMALL's fields with the daemon's default visibility */
#define FARM_SMALL_AUTO "\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":32,\"height\":32," \
			"\"vpls\":1000,\"rows\":30,\"columns\":60"
#define FARM_SLOW "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":96,\"height\":96," \
		  "\"vpls\":4000,\"rows\":50,\"columns\":100,\"passes\":8,\"seed\":5," \
		  "\"visibility\":\"raytrace\"}"
#define FARM_SLOW_CLI "--method mrcs --width 96 --height 96 --vpls 4000 --rows 50 --columns 100 " \
		      "--passes 8 --seed 5 --visibility raytrace"


/* One request with a NUL-terminated body (or none) through
 * daemon_client.h's client. */
int farm_http(int port, const char *method, const char *path, const char *body, double timeout,
	      struct resp *r);
/* The daemon binary farm_node runs, under the build folder ("lumatrixd";
 * a test that sets "tests/lumatrixd-hooks" sets it back). */
extern const char *farm_node_bin;
/* lumatrixd --role ROLE against redis (farm_fixture.h), farm_node_bin's. */
int farm_node(struct proc *p, const struct proc *redis, const char *role, const char *name,
	      const char *extra);
/* POST /v1/jobs json: the reply's status (id set on 202), or -1. */
int farm_post_job(int port, const char *json, char *id, size_t idlen);
/* The same with extra header lines (or NULL), id NULL or set on 202, and
 * the reply's body into body when not NULL. */
int farm_post_job_reply(int port, const char *json, const char *extra, char *id, size_t idlen,
			char *body, size_t blen);
/* The job's state as one api node reports it, waiting up to timeout
 * seconds for it to finish ("timeout" if it does not). */
void farm_wait_job(int port, const char *id, double timeout, char *state, size_t n);
/* HGET lm:job:ID field as a number (-1 when absent), the text into str. */
long long farm_job_field(const struct proc *redis, const char *id, const char *field, char *str,
			 size_t slen);
/* HGET lm:job:ID field into out ("" when absent), as the admin user. */
void farm_hget_admin(int port, const char *id, const char *field, char *out, size_t n);
/* Whether the api node's image.png of job id shows the pixels of png. */
int farm_same_png(int port, const char *id, const char *png, char *why, size_t wl);
/* Whether job id's final EXR on the api node is the CLI's (cli_args)
 * byte for byte, and its PNG the CLI's pixels.  0, or -1 with why. */
int farm_same_as_cli(int port, const char *id, const char *cli_args, char *why, size_t wl);
/* A static 512-byte buffer for a failed check's why. */
char *farm_why(void);

#endif
