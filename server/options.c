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

#include <arpa/inet.h>
#include <assert.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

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
	const char *arg;          /* the value in --help: "N", "HOST:PORT" */
	const char *def;          /* the default, as the option's own text, set before
				   * the arguments; NULL: def_text, or none */
	const char *def_text;     /* a default decided elsewhere, in words, or NULL */
	const char *help;         /* --help's words; '\n' starts a continuation line */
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

/* --trusted-proxy ADDR[,ADDR...], given as often as needed */
static int parse_trusted_proxy(const char *v, struct lmd_options *o, char *err, size_t errlen)
{
	char buf[512];
	snprintf(buf, sizeof(buf), "%s", v);
	for (char *save = NULL, *a = strtok_r(buf, ",", &save); a; a = strtok_r(NULL, ",", &save)) {
		unsigned char bin[16];
		if (inet_pton(AF_INET, a, bin) != 1 && inet_pton(AF_INET6, a, bin) != 1) {
			snprintf(err, errlen, "expected numeric IP addresses, got '%s'", a);
			return -1;
		}
		if (o->ntrusted_proxies >= LMD_MAX_TRUSTED_PROXIES) {
			snprintf(err, errlen, "at most %d addresses", LMD_MAX_TRUSTED_PROXIES);
			return -1;
		}
		snprintf(o->trusted_proxy[o->ntrusted_proxies], sizeof(o->trusted_proxy[0]), "%s", a);
		o->trusted_proxies[o->ntrusted_proxies] = o->trusted_proxy[o->ntrusted_proxies];
		o->ntrusted_proxies++;
	}
	return 0;
}

#define F(field) offsetof(struct lmd_options, field)
#define EXPECT_BYTES "expected bytes (k, M, G suffix)"
/* In --help's order.  Every default is here once: the modules that take
 * these values (http.c, http_gate.c, farm_worker.c, queue_local.c) get
 * them from lumatrixd's main and have no number of their own. */
static const struct opt opts[] = {
	{ "--listen", K_ADDR, F(host), 0, 65535, 0, "expected HOST:PORT", NULL, "HOST:PORT",
	  "127.0.0.1:8080", NULL, "address to serve on" },
	{ "--render-threads", K_INT, F(render_threads), 1, 64, 0, "expected 1..64", NULL, "N", "1",
	  NULL, "render contexts (GL), each lent to one job at a time" },
	{ "--job-threads", K_INT, F(job_threads), 1, 64, 0, "expected 1..64", NULL, "N", NULL,
	  "render threads + 1", "jobs run at once; a job gives its context back while it\nclusters" },
	{ "--encode-threads", K_INT, F(encode_threads), 1, 64, 0, "expected 1..64", NULL, "N", "1",
	  NULL, "threads encoding progressive PNG/EXR" },
	{ "--threads", K_INT, F(cpu_threads), 0, 64, 0, "expected 1..64", NULL, "N", NULL,
	  "all cores", "CPU threads per render" },
	{ "--max-queued", K_COUNT, F(max_queued), 1, 1000000, 0, "expected 1..1000000", NULL, "N",
	  "64", NULL, "queued jobs before 429" },
	{ "--memory-budget", K_BYTES, F(memory_budget), 0, 0, 0, EXPECT_BYTES, NULL, "B", "2G",
	  NULL, "resident scene memory, bytes, k/M/G suffix" },
	{ "--retention", K_SECONDS, F(retention), 0, INFINITY, 0, "expected seconds", NULL,
	  "SECONDS", "3600", NULL,
	  "how long finished jobs stay listed, on a farm their Redis\nkeys too" },
	{ "--result-budget", K_BYTES, F(result_budget), 1, 0, 0, EXPECT_BYTES, NULL, "B", NULL,
	  "1/4 of RAM", "bytes of job images kept (oldest finished dropped first); a job\nneeding "
	  "more while it runs is refused 507" },
	{ "--job-memory-budget", K_BYTES, F(job_memory_budget), 1, 0, 0, EXPECT_BYTES, NULL, "B",
	  NULL, "--memory-budget",
	  "a job whose estimated memory (G-buffer, oracle, reduced matrix,\nclustering, result) is "
	  "over this is refused 507" },
	{ "--max-upload", K_BYTES, F(max_upload), 0, 0, 0, EXPECT_BYTES, NULL, "B", "64M", NULL,
	  "largest .glb upload" },
	{ "--max-job-seconds", K_SECONDS, F(max_job_seconds), 0, 1e7, 1,
	  "expected seconds in (0, 1e7]", NULL, "S", NULL, "none",
	  "a job's passes stop by S (its time_limit at most S); one still\nrunning S after its start "
	  "is cancelled" },
	{ "--gl", K_WORD, 0, 0, 0, 0, NULL, parse_gl, "auto|egl|osmesa", "auto", NULL,
	  "GL platform" },
	{ "--scene-dir", K_TEXT, F(scene_dir), 0, 0, 0, NULL, NULL, "DIR", NULL, "the build's",
	  "built-in scene folder" },
	{ "--web-dir", K_TEXT, F(web_dir), 0, 0, 0, NULL, NULL, "DIR", NULL, "the source's server/web",
	  "folder holding index.html" },
	{ "--log-level", K_WORD, 0, 0, 0, 0, NULL, parse_log_level, "debug|info|warn|error", "info",
	  NULL, "what the log keeps" },
	{ "--http-threads", K_INT, F(http_threads), 1, 256, 0, "expected 1..256", NULL, "N", "4",
	  NULL, "HTTP threads, each serving many connections" },
	{ "--max-connections", K_COUNT, F(max_connections), 1, 1000000, 0, "expected 1..1000000",
	  NULL, "N", "4096", NULL, "connections sending headers, and connections served (each)" },
	{ "--max-connections-per-ip", K_COUNT, F(max_per_ip), 1, 1000000, 0, "expected 1..1000000",
	  NULL, "N", "256", NULL, "of those, from one client address (each)" },
	{ "--max-watchers", K_COUNT, F(max_watchers), 1, 1000000, 0, "expected 1..1000000", NULL,
	  "N", "1024", NULL,
	  "event feeds, streams and ?after= long-polls served, counted\napart from other requests" },
	{ "--max-watchers-per-ip", K_COUNT, F(max_watchers_per_ip), 1, 1000000, 0,
	  "expected 1..1000000", NULL, "N", "64", NULL, "of those, for one client" },
	{ "--trusted-proxy", K_WORD, 0, 0, 0, 0, NULL, parse_trusted_proxy, "ADDR", NULL, NULL,
	  "a proxy whose X-Forwarded-For (or X-Real-IP) names the client\nfor the per-client "
	  "limits; repeat or comma-separate" },
	{ "--header-timeout", K_SECONDS, F(header_timeout), 0, 3600, 1,
	  "expected seconds in (0, 3600]", NULL, "S", "10", NULL,
	  "seconds a request's line and headers may take" },
	{ "--redis", K_WORD, 0, 0, 0, 0, NULL, parse_redis, "URL", NULL, NULL,
	  "join a farm: redis://[user:password@]host:port[/db] or a socket path" },
	{ "--role", K_WORD, 0, 0, 0, 0, NULL, parse_role, "api|worker|all", "all", NULL,
	  "with --redis: serve the API, render, or both" },
	{ "--claim-after", K_SECONDS, F(claim_after), 0, 86400, 1,
	  "expected seconds in (0, 86400]", NULL, "S", "30", NULL,
	  "with --redis: a silent worker's job is taken over after S" },
	{ "--max-deliveries", K_INT, F(max_deliveries), 1, 1000, 0, "expected 1..1000", NULL, "N",
	  "3", NULL, "with --redis: a job delivered more often ends failed" },
	{ "--heartbeat", K_SECONDS, F(heartbeat), 0, 3600, 1, "expected seconds in (0, 3600]",
	  NULL, "S", "1", NULL,
	  "with --redis: a worker's heartbeat period; one silent for 3 of\nthem is lost and its job "
	  "taken over at once" },
	{ "--redis-password-file", K_TEXT, F(redis_password_file), 0, 0, 0, NULL, NULL, "F", NULL,
	  NULL, "with --redis: the Redis password (first line of F), kept off\nthe command line" },
	{ "--token-file", K_TEXT, F(token_file), 0, 0, 0, NULL, NULL, "F", NULL, NULL,
	  "clients and their tokens, lines NAME submit|read TOKEN; requests\nneed Authorization: "
	  "Bearer TOKEN (all but /healthz and the page)" },
	{ "--metrics-listen", K_ADDR, F(metrics_host), 1, 65535, 0, "expected HOST:PORT", NULL,
	  "HOST:PORT", NULL, NULL, "also serve /healthz and /metrics here, without a token" },
};
#undef EXPECT_BYTES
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
int lmd_is_loopback(const char *host)
{
	return !strncmp(host, "127.", 4) || !strcmp(host, "localhost");
}

static int check_public_listen(const struct lmd_options *o)
{
	if (lmd_is_loopback(o->host) || o->token_file || o->insecure)
		return 0;
	fprintf(stderr, "lumatrixd: --listen %s is not a loopback address and there is no "
		"--token-file: anyone who reaches it could submit jobs and read images; give "
		"--token-file FILE, or --insecure to serve it open anyway\n", o->host);
	return -1;
}

/* One option's lines of --help: "  --NAME ARG", its words padded to a
 * column, continuation lines under them, and the default. */
static void usage_option(FILE *f, const struct opt *q)
{
	char head[64];
	const char *h = q->help;
	snprintf(head, sizeof(head), "%s %s", q->name, q->arg);
	fprintf(f, "  %-*s ", strlen(head) < 22 ? 22 : (int)strlen(head) + 1, head);
	for (const char *nl; (nl = strchr(h, '\n')) != NULL; h = nl + 1)
		fprintf(f, "%.*s\n%25s", (int)(nl - h), h, "");
	fputs(h, f);
	if (q->def)
		fprintf(f, " (default %s)", q->def);
	else if (q->def_text)
		fprintf(f, " (default: %s)", q->def_text);
	fputc('\n', f);
}

void lmd_options_usage(FILE *f)
{
	fprintf(f, "usage: lumatrixd [options]\n");
	for (size_t k = 0; k < sizeof(opts) / sizeof(opts[0]); k++)
		usage_option(f, &opts[k]);
	fprintf(f, "  %-22s allow a non-loopback --listen without --token-file\n", "--insecure");
}

void lmd_options_each(void (*fn)(void *ud, const char *name, const char *def,
				 const char *def_text, const char *help),
		      void *ud)
{
	for (size_t k = 0; k < sizeof(opts) / sizeof(opts[0]); k++)
		fn(ud, opts[k].name, opts[k].def, opts[k].def_text, opts[k].help);
}

/* The table's defaults into o, through the options' own parsers. */
static void set_defaults(struct lmd_options *o)
{
	memset(o, 0, sizeof(*o));
	for (size_t k = 0; k < sizeof(opts) / sizeof(opts[0]); k++) {
		char err[256];
		if (opts[k].def && set_option(&opts[k], opts[k].def, o, err, sizeof(err)))
			assert(!"a default of the options table fails its own parser");
	}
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
	set_defaults(o);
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
