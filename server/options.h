/* options.h -- lumatrixd's command line (lumatrixd --help lists it).
 *
 * One table of options (options.c): each with its kind (count, bytes,
 * seconds, address, word, ...), its field in struct lmd_options, its range
 * and the words of its error.  Defaults are set first; after the
 * arguments, the Redis password is read from --redis-password-file and a
 * public --listen is refused without --token-file (or --insecure).
 */
#ifndef LMD_OPTIONS_H
#define LMD_OPTIONS_H

#include <stddef.h>
#include <stdio.h>
#include "redis_conn.h"

struct lmd_options {
	char host[64];
	int port;
	int render_threads, cpu_threads, job_threads, encode_threads;
	size_t max_queued, memory_budget, max_upload, result_budget;
	size_t job_memory_budget;   /* 0: memory_budget */
	double max_job_seconds;     /* 0: none */
	int http_threads;
	size_t max_connections, max_per_ip;
	size_t max_watchers, max_watchers_per_ip;
#define LMD_MAX_TRUSTED_PROXIES 16
	char trusted_proxy[LMD_MAX_TRUSTED_PROXIES][48];
	const char *trusted_proxies[LMD_MAX_TRUSTED_PROXIES]; /* into trusted_proxy */
	int ntrusted_proxies;
	double header_timeout;
	double retention;
	int gl_api;
	const char *scene_dir, *web_dir;
	int log_level;
	const char *redis;          /* NULL: embedded */
	struct lmd_redis_url redis_url;
	int role_api, role_worker;
	double claim_after;
	double heartbeat;           /* a farm worker's heartbeat period (0: 1 s) */
	int max_deliveries;
	const char *token_file;     /* NULL: no access control */
	int insecure;               /* serve a public address without tokens */
	char metrics_host[64];      /* "": /metrics only on --listen, with a token */
	int metrics_port;
	const char *redis_password_file;
	int help;                   /* --help: usage printed, nothing else to do */
};

/* Parses argv into o (the strings stay argv's).  Returns 0; or -1 after
 * printing the problem on stderr.  --help prints the usage on stdout and
 * sets o->help. */
int lmd_options_parse(int argc, char **argv, struct lmd_options *o);
/* --help, generated from the table: an option's default is written once. */
void lmd_options_usage(FILE *f);
/* Calls fn for each option of the table, in --help's order: its name
 * ("--max-upload"), its default as text ("64M", or NULL), the default in
 * words where it is decided elsewhere (or NULL), and its help. */
void lmd_options_each(void (*fn)(void *ud, const char *name, const char *def,
				 const char *def_text, const char *help),
		      void *ud);
/* 1 if host (numeric IPv4 or "localhost") is a loopback address. */
int lmd_is_loopback(const char *host);

#endif
