/* options.c -- lumatrixd's command line; see options.h.
 *
 * Every option is a row of one table: its kind says how its value is
 * read and checked, so each error has the same shape,
 * "lumatrixd: --NAME: expected ..., got 'VALUE'".
 */
#include "options.h"
#include "gl.h"
#include "log.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void lmd_options_usage(FILE *f)
{
	fprintf(f,
		"usage: lumatrixd [options]\n"
		"  --listen HOST:PORT     address to serve on (default 127.0.0.1:8080)\n"
		"  --render-threads N     render contexts (GL), each lent to one job at a time (default 1)\n"
		"  --job-threads N        jobs run at once; a job gives its context back while it\n"
		"                         clusters (default: render threads + 1)\n"
		"  --encode-threads N     threads encoding progressive PNG/EXR (default 1)\n"
		"  --threads N            CPU threads per render (default: all cores)\n"
		"  --max-queued N         queued jobs before 429 (default 64)\n"
		"  --memory-budget B      resident scene memory, bytes, k/M/G suffix (default 2G)\n"
		"  --retention SECONDS    how long finished jobs stay listed (default 3600)\n"
		"  --result-budget B      bytes of job images kept (oldest finished dropped first); a job\n"
		"                         needing more while it runs is refused 507 (default: 1/4 of RAM)\n"
		"  --max-upload B         largest .glb upload (default 64M)\n"
		"  --gl auto|egl|osmesa   GL platform (default auto)\n"
		"  --scene-dir DIR        built-in scene folder (default: the build's)\n"
		"  --web-dir DIR          folder holding index.html (default: the source's server/web)\n"
		"  --log-level debug|info|warn|error  (default info)\n"
		"  --http-threads N       HTTP threads, each serving many connections (default 4)\n"
		"  --max-connections N    connections sending headers, and connections served (default 4096 each)\n"
		"  --max-connections-per-ip N  of those, from one client address (default 256 each)\n"
		"  --header-timeout S     seconds a request's line and headers may take (default 10)\n"
		"  --redis URL            join a farm: redis://[user:password@]host:port[/db] or a socket path\n"
		"  --role api|worker|all  with --redis: serve the API, render, or both (default all)\n"
		"  --claim-after S        with --redis: a silent worker's job is taken over after S (default 30)\n"
		"  --max-deliveries N     with --redis: a job delivered more often ends failed (default 3)\n"
		"  --heartbeat S          with --redis: a worker's heartbeat period; one silent for 3 of\n"
		"                         them is lost and its job taken over at once (default 1)\n"
		"  --redis-password-file F  with --redis: the Redis password (first line of F), kept off\n"
		"                         the command line\n"
		"  --token-file F         clients and their tokens, lines NAME submit|read TOKEN; requests\n"
		"                         need Authorization: Bearer TOKEN (all but /healthz and the page)\n"
		"  --metrics-listen HOST:PORT  also serve /healthz and /metrics here, without a token\n"
		"  --insecure             allow a non-loopback --listen without --token-file\n");
}

enum kind {
	K_INT,      /* int field, lo..hi */
	K_COUNT,    /* size_t field, lo..hi */
	K_BYTES,    /* size_t field, k/M/G suffix; lo 1: not 0 */
	K_SECONDS,  /* double field, (lo, hi] (lo_open) or [lo, hi] */
	K_TEXT,     /* const char * field, as given */
	K_ADDR,     /* HOST:PORT into a char[64] host and the int port after it; port lo..hi */
	K_WORD,     /* a word of its own: parse */
};

struct opt {
	const char *name;
	enum kind kind;
	size_t off;
	double lo, hi;
	int lo_open;
	const char *expect;       /* the error's words */
	/* K_WORD: 0, or -1 with the error's words in err */
	int (*parse)(const char *v, struct lmd_options *o, char *err, size_t errlen);
};

static int parse_gl(const char *v, struct lmd_options *o, char *err, size_t errlen)
{
	o->gl_api = lm_gl_api_parse(v);
	if (o->gl_api >= 0)
		return 0;
	snprintf(err, errlen, "expected auto, egl or osmesa, got '%s'", v);
	return -1;
}

static int parse_redis(const char *v, struct lmd_options *o, char *err, size_t errlen)
{
	if (lmd_redis_url_parse(v, &o->redis_url, err, errlen))
		return -1;
	o->redis = v;
	return 0;
}

static int parse_role(const char *v, struct lmd_options *o, char *err, size_t errlen)
{
	o->role_api = !strcmp(v, "api") || !strcmp(v, "all");
	o->role_worker = !strcmp(v, "worker") || !strcmp(v, "all");
	if (o->role_api || o->role_worker)
		return 0;
	snprintf(err, errlen, "expected api, worker or all, got '%s'", v);
	return -1;
}

static int parse_log_level(const char *v, struct lmd_options *o, char *err, size_t errlen)
{
	static const char *const lv[] = { "debug", "info", "warn", "error" };
	for (int k = 0; k < 4; k++)
		if (!strcmp(v, lv[k])) {
			o->log_level = k;
			return 0;
		}
	snprintf(err, errlen, "expected debug, info, warn or error");
	return -1;
}

#define F(field) offsetof(struct lmd_options, field)
static const struct opt opts[] = {
	{ "--listen", K_ADDR, F(host), 0, 65535, 0, "expected HOST:PORT", NULL },
	{ "--metrics-listen", K_ADDR, F(metrics_host), 1, 65535, 0, "expected HOST:PORT", NULL },
	{ "--render-threads", K_INT, F(render_threads), 1, 64, 0, "expected 1..64", NULL },
	{ "--threads", K_INT, F(cpu_threads), 0, 64, 0, "expected 1..64", NULL },
	{ "--job-threads", K_INT, F(job_threads), 1, 64, 0, "expected 1..64", NULL },
	{ "--encode-threads", K_INT, F(encode_threads), 1, 64, 0, "expected 1..64", NULL },
	{ "--max-queued", K_COUNT, F(max_queued), 1, 1000000, 0, "expected 1..1000000", NULL },
	{ "--result-budget", K_BYTES, F(result_budget), 1, 0, 0,
	  "expected bytes (k, M, G suffix)", NULL },
	{ "--memory-budget", K_BYTES, F(memory_budget), 0, 0, 0,
	  "expected bytes (k, M, G suffix)", NULL },
	{ "--max-upload", K_BYTES, F(max_upload), 0, 0, 0, "expected bytes (k, M, G suffix)", NULL },
	{ "--http-threads", K_INT, F(http_threads), 1, 256, 0, "expected 1..256", NULL },
	{ "--max-connections", K_COUNT, F(max_connections), 1, 1000000, 0, "expected 1..1000000",
	  NULL },
	{ "--max-connections-per-ip", K_COUNT, F(max_per_ip), 1, 1000000, 0,
	  "expected 1..1000000", NULL },
	{ "--header-timeout", K_SECONDS, F(header_timeout), 0, 3600, 1,
	  "expected seconds in (0, 3600]", NULL },
	{ "--retention", K_SECONDS, F(retention), 0, INFINITY, 0, "expected seconds", NULL },
	{ "--claim-after", K_SECONDS, F(claim_after), 0, 86400, 1,
	  "expected seconds in (0, 86400]", NULL },
	{ "--max-deliveries", K_INT, F(max_deliveries), 1, 1000, 0, "expected 1..1000", NULL },
	{ "--heartbeat", K_SECONDS, F(heartbeat), 0, 3600, 1, "expected seconds in (0, 3600]",
	  NULL },
	{ "--gl", K_WORD, 0, 0, 0, 0, NULL, parse_gl },
	{ "--redis", K_WORD, 0, 0, 0, 0, NULL, parse_redis },
	{ "--role", K_WORD, 0, 0, 0, 0, NULL, parse_role },
	{ "--log-level", K_WORD, 0, 0, 0, 0, NULL, parse_log_level },
	{ "--token-file", K_TEXT, F(token_file), 0, 0, 0, NULL, NULL },
	{ "--redis-password-file", K_TEXT, F(redis_password_file), 0, 0, 0, NULL, NULL },
	{ "--scene-dir", K_TEXT, F(scene_dir), 0, 0, 0, NULL, NULL },
	{ "--web-dir", K_TEXT, F(web_dir), 0, 0, 0, NULL, NULL },
};
#undef F

static int parse_size(const char *s, size_t *out)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (errno || end == s || v < 0)
		return -1;
	if (*end == 'k' || *end == 'K')
		v *= 1024, end++;
	else if (*end == 'M' || *end == 'm')
		v *= 1024 * 1024, end++;
	else if (*end == 'G' || *end == 'g')
		v *= 1024.0 * 1024 * 1024, end++;
	if (*end)
		return -1;
	*out = (size_t)v;
	return 0;
}

static int parse_long(const char *s, double lo, double hi, long *out)
{
	char *end;
	errno = 0;
	long v = strtol(s, &end, 10);
	if (errno || end == s || *end || v < lo || v > hi)
		return -1;
	*out = v;
	return 0;
}

static int parse_seconds(const char *s, const struct opt *q, double *out)
{
	char *end;
	double v = strtod(s, &end);
	if (end == s || *end || !(q->lo_open ? v > q->lo : v >= q->lo) || v > q->hi)
		return -1;
	*out = v;
	return 0;
}

/* HOST:PORT into host (64 bytes) and the int that follows it in struct
 * lmd_options (port after host, metrics_port after metrics_host). */
static int parse_addr(const char *v, const struct opt *q, char *host, int *port)
{
	const char *colon = strrchr(v, ':');
	long n;
	if (!colon || colon == v || (size_t)(colon - v) >= 64 ||
	    parse_long(colon + 1, q->lo, q->hi, &n))
		return -1;
	memcpy(host, v, (size_t)(colon - v));
	host[colon - v] = 0;
	*port = (int)n;
	return 0;
}

/* The value v of option q into o.  0, or -1 with the error's words in err. */
static int set_option(const struct opt *q, const char *v, struct lmd_options *o, char *err,
		      size_t errlen)
{
	char *field = (char *)o + q->off;
	long n;
	size_t z;
	int bad = 0;
	switch (q->kind) {
	case K_INT:
		bad = parse_long(v, q->lo, q->hi, &n);
		if (!bad)
			*(int *)field = (int)n;
		break;
	case K_COUNT:
		bad = parse_long(v, q->lo, q->hi, &n);
		if (!bad)
			*(size_t *)field = (size_t)n;
		break;
	case K_BYTES:
		bad = parse_size(v, &z) || (q->lo > 0 && !z);
		if (!bad)
			*(size_t *)field = z;
		break;
	case K_SECONDS:
		bad = parse_seconds(v, q, (double *)field);
		break;
	case K_TEXT:
		*(const char **)field = v;
		break;
	case K_ADDR:
		bad = parse_addr(v, q, field,
				 q->off == offsetof(struct lmd_options, host) ? &o->port
									: &o->metrics_port);
		break;
	case K_WORD:
		return q->parse(v, o, err, errlen);
	}
	if (bad)
		snprintf(err, errlen, "%s, got '%s'", q->expect, v);
	return bad ? -1 : 0;
}

/* The first line of --redis-password-file into the Redis URL's password. */
static int read_redis_password(struct lmd_options *o)
{
	char err[512];
	size_t len;
	char *pw = lm_read_file(o->redis_password_file, &len, err, sizeof(err));
	if (!pw) {
		fprintf(stderr, "lumatrixd: --redis-password-file: %s\n", err);
		return -1;
	}
	pw[strcspn(pw, "\r\n")] = 0;
	int bad = !pw[0] || strlen(pw) >= sizeof(o->redis_url.password);
	if (bad)
		fprintf(stderr, "lumatrixd: --redis-password-file: %s: expected a password of "
			"1..%zu characters on its first line\n", o->redis_password_file,
			sizeof(o->redis_url.password) - 1);
	else
		snprintf(o->redis_url.password, sizeof(o->redis_url.password), "%s", pw);
	memset(pw, 0, len);
	free(pw);
	return bad ? -1 : 0;
}

/* Anyone who can reach a public address could submit jobs and read every
 * image: that takes tokens, or saying --insecure. */
static int check_public_listen(const struct lmd_options *o)
{
	int loopback = !strncmp(o->host, "127.", 4) || !strcmp(o->host, "localhost");
	if (loopback || o->token_file || o->insecure)
		return 0;
	fprintf(stderr, "lumatrixd: --listen %s is not a loopback address and there is no "
		"--token-file: anyone who reaches it could submit jobs and read images; give "
		"--token-file FILE, or --insecure to serve it open anyway\n", o->host);
	return -1;
}

static const struct opt *find_option(const char *name)
{
	for (size_t k = 0; k < sizeof(opts) / sizeof(opts[0]); k++)
		if (!strcmp(name, opts[k].name))
			return &opts[k];
	return NULL;
}

int lmd_options_parse(int argc, char **argv, struct lmd_options *o)
{
	*o = (struct lmd_options){ .host = "127.0.0.1", .port = 8080, .render_threads = 1,
				   .max_queued = 64, .memory_budget = (size_t)2 << 30,
				   .max_upload = 64u << 20, .retention = 3600,
				   .gl_api = LM_GL_AUTO, .log_level = LMD_LOG_INFO,
				   .role_api = 1, .role_worker = 1, .claim_after = 30,
				   .max_deliveries = 3 };
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		char err[512];
		if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
			lmd_options_usage(stdout);
			o->help = 1;
			return 0;
		}
		if (!strcmp(a, "--insecure")) {
			o->insecure = 1;
			continue;
		}
		if (!v) {
			fprintf(stderr, "lumatrixd: %s needs a value (lumatrixd --help)\n", a);
			return -1;
		}
		i++;
		const struct opt *q = find_option(a);
		if (!q) {
			fprintf(stderr, "lumatrixd: unknown option '%s' (lumatrixd --help)\n", a);
			return -1;
		}
		if (set_option(q, v, o, err, sizeof(err))) {
			fprintf(stderr, "lumatrixd: %s: %s\n", a, err);
			return -1;
		}
	}
	if (o->redis_password_file && read_redis_password(o))
		return -1;
	return check_public_listen(o);
}
