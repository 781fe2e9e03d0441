/* cli_submit.c -- `lumatrix submit` and `lumatrix jobs`: the daemon's (or
 * farm's) client on the command line.
 *
 *   lumatrix submit --server http[s]://HOST[:PORT] [--cacert F] SCENE [render options] -o OUT
 *   lumatrix jobs --server http[s]://HOST[:PORT] [--cacert F]
 *   lumatrix workers --server http[s]://HOST[:PORT] [--cacert F]   (the farm's heartbeats)
 *
 * submit sends the job (uploading SCENE first when it is a .glb file),
 * shows its progress on stderr as render does, writes each output (.exr
 * or .png, the job's final image) when it ends, and cancels the job on
 * Ctrl-C (SIGINT/SIGTERM: DELETE, then exit 130).  The render options are
 * render's, checked by the same table (params.h) before anything is sent;
 * the ones that only make sense locally (--gl, --half, --compression,
 * --progress-every, --stats) are refused; --split N is submit's own (the
 * farm's column parts, the job field "split").  Exit: 0 done, 1 failed or
 * cancelled or the server unreachable, 2 bad arguments.
 *
 * HTTP: libcurl, so http:// and https:// (certificate checked; --cacert
 * FILE for a private CA or the local farm's self-signed certificate),
 * the environment's proxies (https_proxy, no_proxy), redirects and one
 * kept-alive connection for the whole command.  Progress is the job
 * document, asked for five times a second.
 */
#include "cli_local.h"
#include "params.h"
#include "render.h"
#include "scene.h"
#include "util.h"

#include <curl/curl.h>
#include <errno.h>
#include <jansson.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define MAX_OUTPUTS 8

struct server {
	char base[512];  /* scheme://host[:port], no trailing slash */
	char token[300]; /* "" or the bearer token, from $LUMATRIX_TOKEN */
	const char *cacert; /* --cacert FILE: the CA (or self-signed certificate) to trust */
};

struct reply {
	int status;
	char *body; /* NUL-terminated; the caller frees */
	size_t len;
};

static volatile sig_atomic_t interrupted;

static void on_signal(int sig)
{
	(void)sig;
	interrupted = 1;
}

/* Parses http[s]://HOST[:PORT] (no scheme: http); the token comes from
 * $LUMATRIX_TOKEN (an environment variable rather than an option, so
 * that it is not in ps), for a daemon started with --token-file. */
static int server_parse(const char *url, struct server *s)
{
	const char *tok = getenv("LUMATRIX_TOKEN");
	snprintf(s->token, sizeof(s->token), "%s", tok ? tok : "");
	s->cacert = NULL;
	const char *rest = url;
	const char *scheme = "http";
	if (!strncasecmp(url, "http://", 7))
		rest = url + 7;
	else if (!strncasecmp(url, "https://", 8))
		rest = url + 8, scheme = "https";
	else if (strstr(url, "://"))
		return -1;
	size_t hl = strcspn(rest, "/");
	if (!hl || hl + 16 >= sizeof(s->base) || strspn(rest + hl, "/") != strlen(rest + hl))
		return -1;
	snprintf(s->base, sizeof(s->base), "%s://%.*s", scheme, (int)hl, rest);
	return 0;
}

/* --cacert FILE, checked: 0, or 2 after saying why. */
static int cacert_arg(struct server *s, const char *file)
{
	if (file && access(file, R_OK)) {
		fprintf(stderr, "lumatrix: --cacert %s: %s\n", file, strerror(errno));
		return 2;
	}
	s->cacert = file;
	return 0;
}

struct sink {
	char *buf;
	size_t len, cap;
};

static size_t on_body(char *p, size_t size, size_t n, void *ud)
{
	struct sink *k = ud;
	size_t add = size * n;
	if (k->len + add + 1 > k->cap) {
		size_t cap = k->cap ? k->cap : 4096;
		while (cap < k->len + add + 1)
			cap *= 2;
		char *b = realloc(k->buf, cap);
		if (!b)
			return 0; /* curl: write error */
		k->buf = b;
		k->cap = cap;
	}
	memcpy(k->buf + k->len, p, add);
	k->len += add;
	k->buf[k->len] = 0;
	return add;
}

/* The process's one handle: its connections are kept alive between
 * requests (the progress polls reuse one). */
static CURL *handle(void)
{
	static CURL *c;
	if (!c) {
		curl_global_init(CURL_GLOBAL_DEFAULT);
		c = curl_easy_init();
	}
	return c;
}

/* One request through libcurl (TLS with certificate checks, --cacert,
 * the environment's proxies, redirects, keep-alive); 0 with *r filled
 * (caller frees r->body), or -1 with a message printed. */
static int request(const struct server *s, const char *method, const char *path,
		   const void *body, size_t blen, const char *ctype, struct reply *r)
{
	memset(r, 0, sizeof(*r));
	CURL *c = handle();
	if (!c) {
		fprintf(stderr, "lumatrix: cannot start libcurl\n");
		return -1;
	}
	curl_easy_reset(c);
	char url[1024], auth[340], type[128], err[CURL_ERROR_SIZE] = "";
	snprintf(url, sizeof(url), "%s%s", s->base, path);
	struct curl_slist *hdr = NULL;
	if (s->token[0]) {
		snprintf(auth, sizeof(auth), "Authorization: Bearer %s", s->token);
		hdr = curl_slist_append(hdr, auth);
	}
	if (body || !strcmp(method, "POST")) {
		snprintf(type, sizeof(type), "Content-Type: %s", ctype ? ctype : "application/json");
		hdr = curl_slist_append(hdr, type);
		hdr = curl_slist_append(hdr, "Expect:"); /* no 100-continue round trip */
	}
	struct sink k = { 0 };
	curl_easy_setopt(c, CURLOPT_URL, url);
	curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);
	curl_easy_setopt(c, CURLOPT_ERRORBUFFER, err);
	curl_easy_setopt(c, CURLOPT_HTTPHEADER, hdr);
	curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_body);
	curl_easy_setopt(c, CURLOPT_WRITEDATA, &k);
	curl_easy_setopt(c, CURLOPT_FOLLOWLOCATION, 1L);
	curl_easy_setopt(c, CURLOPT_MAXREDIRS, 5L);
	curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT, 10L);
	curl_easy_setopt(c, CURLOPT_TIMEOUT, 600L);
	curl_easy_setopt(c, CURLOPT_USERAGENT, "lumatrix");
	if (s->cacert)
		curl_easy_setopt(c, CURLOPT_CAINFO, s->cacert);
	if (!strcmp(method, "POST")) {
		curl_easy_setopt(c, CURLOPT_POST, 1L);
		curl_easy_setopt(c, CURLOPT_POSTFIELDS, body ? body : "");
		curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)blen);
		curl_easy_setopt(c, CURLOPT_POSTREDIR, (long)CURL_REDIR_POST_ALL);
	} else if (strcmp(method, "GET")) {
		curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
	}
	CURLcode rc = curl_easy_perform(c);
	curl_slist_free_all(hdr);
	if (rc != CURLE_OK) {
		fprintf(stderr, "lumatrix: %s %s: %s%s%s\n", method, url, curl_easy_strerror(rc),
			err[0] ? ": " : "", err);
		if (rc == CURLE_PEER_FAILED_VERIFICATION && !s->cacert)
			fprintf(stderr, "lumatrix: (a self-signed server? give its certificate "
					"with --cacert FILE)\n");
		free(k.buf);
		return -1;
	}
	long status = 0;
	curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &status);
	r->status = (int)status;
	r->body = k.buf ? k.buf : calloc(1, 1);
	r->len = k.len;
	return r->body ? 0 : -1;
}

/* The "error" of a JSON error reply, or the body itself. */
static void print_error(const char *what, const struct reply *r)
{
	json_t *o = json_loads(r->body, 0, NULL);
	const char *e = o ? json_string_value(json_object_get(o, "error")) : NULL;
	fprintf(stderr, "lumatrix: %s: %d %s\n", what, r->status, e ? e : r->body);
	json_decref(o);
}

static int is_file_scene(const char *scene)
{
	struct stat st;
	return strchr(scene, '/') || (strlen(scene) > 4 && !strcasecmp(scene + strlen(scene) - 4, ".glb")) ||
	       (stat(scene, &st) == 0 && S_ISREG(st.st_mode));
}

/* Uploads a .glb; writes the server's scene id.  0 or 1. */
static int upload(const struct server *s, const char *file, char *id, size_t idlen)
{
	FILE *f = fopen(file, "rb");
	if (!f) {
		fprintf(stderr, "lumatrix: %s: %s\n", file, strerror(errno));
		return 1;
	}
	fseek(f, 0, SEEK_END);
	long n = ftell(f);
	fseek(f, 0, SEEK_SET);
	char *data = n > 0 ? malloc((size_t)n) : NULL;
	int ok = data && fread(data, 1, (size_t)n, f) == (size_t)n;
	fclose(f);
	if (!ok) {
		fprintf(stderr, "lumatrix: %s: cannot read it\n", file);
		free(data);
		return 1;
	}
	const char *base = strrchr(file, '/');
	char path[300];
	snprintf(path, sizeof(path), "/v1/scenes?name=%.100s", base ? base + 1 : file);
	for (char *p = path + 16; *p; p++) /* a plain name in the query */
		if (!(*p == '.' || *p == '-' || *p == '_' || (*p >= '0' && *p <= '9') ||
		      ((*p | 32) >= 'a' && (*p | 32) <= 'z')))
			*p = '_';
	struct reply r;
	int rc = 1;
	if (request(s, "POST", path, data, (size_t)n, "model/gltf-binary", &r) == 0) {
		json_t *o = json_loads(r.body, 0, NULL);
		const char *sid = o ? json_string_value(json_object_get(o, "id")) : NULL;
		if (r.status == 201 && sid) {
			snprintf(id, idlen, "%s", sid);
			rc = 0;
		} else {
			print_error("upload", &r);
		}
		json_decref(o);
		free(r.body);
	}
	free(data);
	return rc;
}

static int write_file(const char *path, const void *data, size_t len)
{
	FILE *f = fopen(path, "wb");
	if (!f || fwrite(data, 1, len, f) != len || fclose(f)) {
		fprintf(stderr, "lumatrix: -o %s: %s\n", path, strerror(errno));
		if (f)
			fclose(f);
		return -1;
	}
	return 0;
}

/* One submit command: its arguments, and the job's JSON being built. */
struct submit_cmd {
	const char *server, *scene, *cacert; /* --server, the scene, --cacert */
	json_t *job;                         /* the job's fields (the caller's) */
	const char *outputs[MAX_OUTPUTS];
	int noutputs, quiet;
};

/* The options that take a word or no value: --quiet, the default light,
 * and the local render's options, which submit refuses.  Returns 1 if a
 * is one of them (0 in *status, or 2 after printing why; *i moves past a
 * value), else 0. */
static int submit_option_word(struct submit_cmd *c, const char *a, const char *v, int *i,
			      int *status)
{
	*status = 0;
	if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
		c->quiet = 1;
	} else if (!strcmp(a, "--no-default-light")) {
		json_object_set_new(c->job, "default_light", json_string("off"));
	} else if (!strcmp(a, "--default-light")) {
		if (!v || lm_default_light_parse(v) < 0) {
			fprintf(stderr, "lumatrix: --default-light: expected auto, on or off, got '%s'\n",
				v ? v : "");
			*status = 2;
			return 1;
		}
		json_object_set_new(c->job, "default_light", json_string(v));
		(*i)++;
	} else if (!strcmp(a, "--gl") || !strcmp(a, "--half") || !strcmp(a, "--compression") ||
		   !strcmp(a, "--progress-every") || !strcmp(a, "--stats")) {
		fprintf(stderr, "lumatrix: submit: %s is for a local render only\n", a);
		*status = 2;
	} else {
		return 0;
	}
	return 1;
}

/* An option with its value v (q: a parameter of the table, or NULL), or
 * the scene.  Returns 0, or 2 after printing why. */
static int submit_option_value(struct submit_cmd *c, const char *a, const char *v,
			       const struct lm_param *q)
{
	char err[512];
	double d;
	if (!strcmp(a, "--server")) {
		c->server = v;
	} else if (!strcmp(a, "--cacert")) {
		c->cacert = v;
	} else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
		const char *dot = strrchr(v, '.');
		if (c->noutputs == MAX_OUTPUTS || !dot ||
		    (strcasecmp(dot, ".exr") && strcasecmp(dot, ".png"))) {
			fprintf(stderr, "lumatrix: -o %s: at most %d outputs, each .exr or .png\n",
				v, MAX_OUTPUTS);
			return 2;
		}
		c->outputs[c->noutputs++] = v;
	} else if (!strcmp(a, "--method")) {
		if (lm_method_parse(v) < 0) {
			fprintf(stderr, "lumatrix: --method: unknown method '%s'\n", v);
			return 2;
		}
		json_object_set_new(c->job, "method", json_string(v));
	} else if (!strcmp(a, "--camera")) {
		json_object_set_new(c->job, "camera", json_string(v));
	} else if (!strcmp(a, "--split")) { /* a job field of the table, not a render's */
		if (lm_param_parse(lm_param_find("split"), v, a, &d, err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return 2;
		}
		json_object_set_new(c->job, "split", json_integer((json_int_t)d));
	} else if (!strcmp(a, "--visibility")) {
		if (lm_visibility_parse(v) < 0) {
			fprintf(stderr, "lumatrix: --visibility: expected auto, shadowmap or raytrace, got '%s'\n", v);
			return 2;
		}
		json_object_set_new(c->job, "visibility", json_string(v));
	} else if (q) {
		if (lm_param_parse(q, v, a, &d, err, sizeof(err))) {
			fprintf(stderr, "lumatrix: %s\n", err);
			return 2;
		}
		json_object_set_new(c->job, q->name, q->type == LM_PARAM_INT
							  ? json_integer((json_int_t)d)
							  : json_real(d));
	}
	return 0;
}

/* Parses submit's arguments into c (the job's JSON into c->job, the
 * caller's).  0, or 2 after printing why. */
static int submit_args(int argc, char **argv, struct submit_cmd *c)
{
	for (int i = 0; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		const struct lm_param *q = NULL;
		int st;
		if (submit_option_word(c, a, v, &i, &st)) {
			if (st)
				return st;
			continue;
		}
		int takes = !strcmp(a, "--server") || !strcmp(a, "-o") || !strcmp(a, "--output") ||
			    !strcmp(a, "--cacert") ||
			    !strcmp(a, "--method") || !strcmp(a, "--visibility") ||
			    !strcmp(a, "--camera") || !strcmp(a, "--split") || (q = lm_param_find_option(a)) != NULL;
		if (takes && !v) {
			fprintf(stderr, "lumatrix: %s needs a value\n", a);
			return 2;
		}
		if (takes) {
			i++;
			if ((st = submit_option_value(c, a, v, q)) != 0)
				return st;
		} else if (a[0] == '-' && a[1]) {
			fprintf(stderr, "lumatrix: unknown option '%s' (lumatrix --help)\n", a);
			return 2;
		} else if (!c->scene) {
			c->scene = a;
		} else {
			fprintf(stderr, "lumatrix: unexpected argument '%s' (one scene per job)\n", a);
			return 2;
		}
	}
	if (!c->server || !c->scene || !c->noutputs) {
		fprintf(stderr, "lumatrix: submit needs --server URL, a scene and -o OUT "
				"(lumatrix submit --help)\n");
		return 2;
	}
	struct stat sb;
	if (is_file_scene(c->scene) && (stat(c->scene, &sb) != 0 || access(c->scene, R_OK) != 0)) {
		fprintf(stderr, "lumatrix: %s: %s\n", c->scene, strerror(errno)); /* a missing input */
		return 2;
	}
	return 0;
}

/* Uploads the scene when it is a file, then POSTs the job; the job's id
 * into id.  Returns 0, or 1 after printing why. */
static int submit_post(const struct server *s, struct submit_cmd *c, char *id, size_t idlen)
{
	char scene_id[128];
	struct reply r = { 0 };
	if (is_file_scene(c->scene)) {
		if (upload(s, c->scene, scene_id, sizeof(scene_id)))
			return 1;
	} else {
		snprintf(scene_id, sizeof(scene_id), "%s", c->scene);
	}
	json_object_set_new(c->job, "scene", json_string(scene_id));
	char *body = json_dumps(c->job, JSON_COMPACT);
	int sent = body ? request(s, "POST", "/v1/jobs", body, strlen(body), NULL, &r) : -1;
	free(body);
	if (sent)
		return 1;
	json_t *doc = json_loads(r.body, 0, NULL);
	int rc = 1;
	if (r.status != 202 || !json_string_value(json_object_get(doc, "id"))) {
		print_error("submit", &r);
	} else {
		snprintf(id, idlen, "%s", json_string_value(json_object_get(doc, "id")));
		rc = 0;
	}
	json_decref(doc);
	free(r.body);
	return rc;
}

/* Shows job id's progress until it ends (the progress line of render;
 * monotonic and at most 100 %; a pipe gets one line for each change of
 * stage or of the tenth of a percent, a terminal one line rewritten), or
 * cancels it on SIGINT/SIGTERM.  Returns 0 with *doc its final document
 * (the caller's), 1 when the server stopped answering, or 130 after the
 * DELETE of an interrupted job. */
static int submit_watch(const struct server *s, const char *id, int quiet, json_t **doc)
{
	char path[256], last[160] = "";
	struct reply r = { 0 };
	struct sigaction sa = { .sa_handler = on_signal };
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	double t0 = lm_now(), shown = 0;
	int tty = isatty(2);
	for (;;) {
		if (interrupted) {
			if (request(s, "DELETE", path, NULL, 0, NULL, &r) == 0)
				fprintf(stderr, "\nlumatrix: job %s cancelled\n", id);
			free(r.body);
			return 130;
		}
		json_decref(*doc);
		*doc = NULL;
		if (request(s, "GET", path, NULL, 0, NULL, &r) || r.status != 200) {
			free(r.body);
			return 1;
		}
		*doc = json_loads(r.body, 0, NULL);
		free(r.body);
		r.body = NULL;
		const char *state = json_string_value(json_object_get(*doc, "state"));
		const char *stage = json_string_value(json_object_get(*doc, "stage"));
		double progress = json_number_value(json_object_get(*doc, "progress"));
		progress = progress > 1 ? 1 : progress;
		if (!(progress >= shown))
			progress = shown;
		shown = progress;
		json_t *ej = json_object_get(*doc, "estimated_error");
		char line[160], key[160];
		lm_cli_progress_line(stage, progress, lm_now() - t0, json_is_number(ej) ? json_number_value(ej) : -1,
				     line, sizeof(line));
		snprintf(key, sizeof(key), "%s %.1f", stage ? stage : "?", 100 * progress);
		if (!quiet && (tty || strcmp(key, last)))
			fprintf(stderr, tty ? "\r%s  " : "%s\n", line);
		snprintf(last, sizeof(last), "%s", key);
		if (state && strcmp(state, "queued") && strcmp(state, "running"))
			break;
		struct timespec ts = { 0, 200000000 };
		nanosleep(&ts, NULL);
	}
	if (!quiet && tty)
		fputc('\n', stderr);
	return 0;
}

/* Each output: the finished job's image.exr or image.png.  0, or 1 when
 * one could not be fetched or written (the others are still tried). */
static int submit_outputs(const struct server *s, const struct submit_cmd *c, const char *id)
{
	int rc = 0;
	for (int k = 0; k < c->noutputs; k++) {
		const char *dot = strrchr(c->outputs[k], '.');
		char ipath[300];
		struct reply r = { 0 };
		snprintf(ipath, sizeof(ipath), "/v1/jobs/%s/image.%s", id,
			 strcasecmp(dot, ".exr") ? "png" : "exr");
		if (request(s, "GET", ipath, NULL, 0, NULL, &r) || r.status != 200 ||
		    write_file(c->outputs[k], r.body, r.len)) {
			if (r.body && r.status != 200)
				print_error(ipath, &r);
			rc = 1;
		}
		free(r.body);
	}
	return rc;
}

int lm_cli_submit(int argc, char **argv)
{
	struct submit_cmd c = { .job = json_object() };
	struct server s;
	json_t *doc = NULL;
	char id[64] = "";
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("submit", stdout);
		json_decref(c.job);
		return 0;
	}
	int rc = submit_args(argc, argv, &c);
	if (rc)
		goto out;
	if (server_parse(c.server, &s)) {
		fprintf(stderr, "lumatrix: --server: expected http[s]://HOST[:PORT], got '%s'\n",
			c.server);
		rc = 2;
		goto out;
	}
	if ((rc = cacert_arg(&s, c.cacert)) != 0)
		goto out;
	if ((rc = submit_post(&s, &c, id, sizeof(id))) != 0)
		goto out;
	if (!c.quiet)
		fprintf(stderr, "job %s\n", id);
	if ((rc = submit_watch(&s, id, c.quiet, &doc)) != 0)
		goto out;
	const char *state = json_string_value(json_object_get(doc, "state"));
	if (strcmp(state, "done")) {
		const char *e = json_string_value(json_object_get(doc, "error"));
		fprintf(stderr, "lumatrix: job %s %s%s%s\n", id, state, e ? ": " : "", e ? e : "");
		rc = 1;
		goto out;
	}
	rc = submit_outputs(&s, &c, id);
out:
	json_decref(doc);
	json_decref(c.job);
	return rc;
}

/* The listing commands' one request: --server and --cacert from the
 * arguments, then GET path, whose reply must hold the array key.
 * Returns 0 with *o the reply's JSON (the caller's) and *list its array,
 * or the exit status after printing why: 2 bad arguments, 1 the request
 * or the reply failed. */
static int list_get(int argc, char **argv, const char *cmd, const char *path, const char *key,
		    json_t **o, json_t **list)
{
	const char *server_url = NULL, *cacert = NULL;
	struct server s;
	struct reply r;
	for (int i = 0; i < argc; i++)
		if (!strcmp(argv[i], "--server") && i + 1 < argc)
			server_url = argv[++i];
		else if (!strcmp(argv[i], "--cacert") && i + 1 < argc)
			cacert = argv[++i];
		else {
			fprintf(stderr, "lumatrix: %s: unexpected argument '%s'\n", cmd, argv[i]);
			return 2;
		}
	if (!server_url || server_parse(server_url, &s)) {
		fprintf(stderr, "lumatrix: %s needs --server http[s]://HOST[:PORT]\n", cmd);
		return 2;
	}
	if (cacert_arg(&s, cacert))
		return 2;
	if (request(&s, "GET", path, NULL, 0, NULL, &r))
		return 1;
	*o = json_loads(r.body, 0, NULL);
	*list = json_object_get(*o, key);
	int rc = 0;
	if (r.status != 200 || !json_is_array(*list)) {
		print_error(cmd, &r);
		json_decref(*o);
		*o = NULL;
		rc = 1;
	}
	free(r.body);
	return rc;
}

int lm_cli_jobs(int argc, char **argv)
{
	json_t *o = NULL, *jobs;
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("jobs", stdout);
		return 0;
	}
	int rc = list_get(argc, argv, "jobs", "/v1/jobs", "jobs", &o, &jobs);
	if (rc)
		return rc;
	printf("%-24s %-10s %-10s %7s  %-16s %s\n", "ID", "STATE", "STAGE", "PROGRESS", "SCENE",
	       "METHOD");
	size_t i;
	json_t *j;
	json_array_foreach(jobs, i, j) {
		json_t *p = json_object_get(j, "params");
		printf("%-24s %-10s %-10s %6.1f%%  %-16s %s\n",
		       json_string_value(json_object_get(j, "id")) ?: "?",
		       json_string_value(json_object_get(j, "state")) ?: "?",
		       json_string_value(json_object_get(j, "stage")) ?: "?",
		       100 * json_number_value(json_object_get(j, "progress")),
		       json_string_value(json_object_get(j, "scene")) ?: "?",
		       json_string_value(json_object_get(p, "method")) ?: "?");
	}
	json_decref(o);
	return 0;
}

int lm_cli_workers(int argc, char **argv)
{
	json_t *o = NULL, *ws;
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("workers", stdout);
		return 0;
	}
	int rc = list_get(argc, argv, "workers", "/v1/workers", "workers", &o, &ws);
	if (rc)
		return rc;
	printf("%-28s %-10s %7s %5s %6s  %-28s %s\n", "NAME", "STATE", "THREADS", "DONE",
	       "SEEN", "JOB", "HOST");
	size_t i;
	json_t *w;
	json_array_foreach(ws, i, w) {
		const char *job = json_string_value(json_object_get(w, "job"));
		printf("%-28s %-10s %7lld %5lld %5.1fs  %-28s %s\n",
		       json_string_value(json_object_get(w, "name")) ?: "?",
		       json_string_value(json_object_get(w, "state")) ?: "?",
		       (long long)json_integer_value(json_object_get(w, "threads")),
		       (long long)json_integer_value(json_object_get(w, "jobs_done")),
		       json_number_value(json_object_get(w, "seconds_since_heartbeat")),
		       job && *job ? job : "-",
		       json_string_value(json_object_get(w, "host")) ?: "?");
	}
	json_decref(o);
	return 0;
}
