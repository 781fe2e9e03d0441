/* cli_submit.c -- `lumatrix submit` and `lumatrix jobs`: the daemon's (or
 * farm's) client on the command line.
 *
 *   lumatrix submit --server http://HOST:PORT SCENE [render options] -o OUT [-o ...]
 *   lumatrix jobs --server http://HOST:PORT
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
 * HTTP: one request per connection (Connection: close) over a plain TCP
 * socket; the daemon speaks HTTP/1.1 with Content-Length or chunked
 * bodies, both read by cli_http.c (which the tests' client shares).  Progress is the job document, asked for five
 * times a second.
 */
#include "cli_http.h"
#include "cli_local.h"
#include "params.h"
#include "render.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <jansson.h>
#include <netdb.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define MAX_OUTPUTS 8

struct server {
	char host[256], port[16];
	char token[300]; /* "" or the bearer token, from $LUMATRIX_TOKEN */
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

/* Parses http://HOST[:PORT]; the token comes from $LUMATRIX_TOKEN (an
 * environment variable rather than an option, so that it is not in ps),
 * for a daemon started with --token-file. */
static int server_parse(const char *url, struct server *s)
{
	const char *tok = getenv("LUMATRIX_TOKEN");
	snprintf(s->token, sizeof(s->token), "%s", tok ? tok : "");
	if (!strncmp(url, "http://", 7))
		url += 7;
	const char *colon = strrchr(url, ':'), *slash = strchr(url, '/');
	size_t hl = colon ? (size_t)(colon - url) : slash ? (size_t)(slash - url) : strlen(url);
	if (!hl || hl >= sizeof(s->host))
		return -1;
	memcpy(s->host, url, hl);
	s->host[hl] = 0;
	if (colon) {
		size_t pl = strcspn(colon + 1, "/");
		if (!pl || pl >= sizeof(s->port))
			return -1;
		memcpy(s->port, colon + 1, pl);
		s->port[pl] = 0;
	} else {
		snprintf(s->port, sizeof(s->port), "80");
	}
	return 0;
}

/* One request; 0 with *r filled (caller frees r->body), or -1 with a
 * message printed. */
static int request(const struct server *s, const char *method, const char *path,
		   const void *body, size_t blen, const char *ctype, struct reply *r)
{
	struct addrinfo hints = { .ai_socktype = SOCK_STREAM }, *ai = NULL;
	memset(r, 0, sizeof(*r));
	int rc = getaddrinfo(s->host, s->port, &hints, &ai), fd = -1;
	if (rc) {
		fprintf(stderr, "lumatrix: %s: %s\n", s->host, gai_strerror(rc));
		return -1;
	}
	for (struct addrinfo *a = ai; a && fd < 0; a = a->ai_next) {
		fd = socket(a->ai_family, a->ai_socktype, a->ai_protocol);
		if (fd >= 0 && connect(fd, a->ai_addr, a->ai_addrlen)) {
			close(fd);
			fd = -1;
		}
	}
	freeaddrinfo(ai);
	if (fd < 0) {
		fprintf(stderr, "lumatrix: cannot reach %s:%s: %s\n", s->host, s->port, strerror(errno));
		return -1;
	}
	char head[1536], auth[340] = "";
	if (s->token[0])
		snprintf(auth, sizeof(auth), "Authorization: Bearer %s\r\n", s->token);
	int hn = snprintf(head, sizeof(head),
			  "%s %s HTTP/1.1\r\nHost: %s:%s\r\nConnection: close\r\n%s"
			  "Content-Type: %s\r\nContent-Length: %zu\r\n\r\n",
			  method, path, s->host, s->port, auth, ctype ? ctype : "application/json",
			  blen);
	struct lm_cli_http_reply hr;
	if (send(fd, head, (size_t)hn, MSG_NOSIGNAL) != hn ||
	    (blen && send(fd, body, blen, MSG_NOSIGNAL) != (ssize_t)blen))
		goto io;
	if (lm_cli_http_read(fd, &hr)) {
		if (errno != EPROTO)
			goto io;
		fprintf(stderr, "lumatrix: %s %s: not an HTTP reply\n", method, path);
		close(fd);
		return -1;
	}
	close(fd);
	free(hr.head);
	r->status = hr.status;
	r->body = hr.body;
	r->len = hr.len;
	return 0;
io:
	fprintf(stderr, "lumatrix: %s %s: %s\n", method, path, strerror(errno));
	close(fd);
	return -1;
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

/* Parses submit's arguments into the job's JSON (*job, caller's) and the
 * outputs.  0, or 2 after printing why. */
static int submit_args(int argc, char **argv, const char **server, const char **scene,
		       json_t *job, const char **outputs, int *noutputs, int *quiet)
{
	for (int i = 0; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		const struct lm_param *q = NULL;
		char err[512];
		double d;
		if (!strcmp(a, "--quiet") || !strcmp(a, "-q")) {
			*quiet = 1;
			continue;
		}
		if (!strcmp(a, "--no-default-light")) {
			json_object_set_new(job, "default_light", json_string("off"));
			continue;
		}
		if (!strcmp(a, "--default-light")) {
			if (!v || lm_default_light_parse(v) < 0) {
				fprintf(stderr, "lumatrix: --default-light: expected auto, on or off, got '%s'\n",
					v ? v : "");
				return 2;
			}
			json_object_set_new(job, "default_light", json_string(v));
			i++;
			continue;
		}
		if (!strcmp(a, "--gl") || !strcmp(a, "--half") || !strcmp(a, "--compression") ||
		    !strcmp(a, "--progress-every") || !strcmp(a, "--stats")) {
			fprintf(stderr, "lumatrix: submit: %s is for a local render only\n", a);
			return 2;
		}
		int takes = !strcmp(a, "--server") || !strcmp(a, "-o") || !strcmp(a, "--output") ||
			    !strcmp(a, "--method") || !strcmp(a, "--visibility") ||
			    !strcmp(a, "--camera") || !strcmp(a, "--split") || (q = lm_param_find_option(a)) != NULL;
		if (takes && !v) {
			fprintf(stderr, "lumatrix: %s needs a value\n", a);
			return 2;
		}
		if (takes)
			i++;
		if (!strcmp(a, "--server")) {
			*server = v;
		} else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
			const char *dot = strrchr(v, '.');
			if (*noutputs == MAX_OUTPUTS || !dot ||
			    (strcasecmp(dot, ".exr") && strcasecmp(dot, ".png"))) {
				fprintf(stderr, "lumatrix: -o %s: at most %d outputs, each .exr or .png\n",
					v, MAX_OUTPUTS);
				return 2;
			}
			outputs[(*noutputs)++] = v;
		} else if (!strcmp(a, "--method")) {
			if (lm_method_parse(v) < 0) {
				fprintf(stderr, "lumatrix: --method: unknown method '%s'\n", v);
				return 2;
			}
			json_object_set_new(job, "method", json_string(v));
		} else if (!strcmp(a, "--camera")) {
			json_object_set_new(job, "camera", json_string(v));
		} else if (!strcmp(a, "--split")) { /* a job field of the table, not a render's */
			if (lm_param_parse(lm_param_find("split"), v, a, &d, err, sizeof(err))) {
				fprintf(stderr, "lumatrix: %s\n", err);
				return 2;
			}
			json_object_set_new(job, "split", json_integer((json_int_t)d));
		} else if (!strcmp(a, "--visibility")) {
			if (lm_visibility_parse(v) < 0) {
				fprintf(stderr, "lumatrix: --visibility: expected auto, shadowmap or raytrace, got '%s'\n", v);
				return 2;
			}
			json_object_set_new(job, "visibility", json_string(v));
		} else if (q) {
			if (lm_param_parse(q, v, a, &d, err, sizeof(err))) {
				fprintf(stderr, "lumatrix: %s\n", err);
				return 2;
			}
			json_object_set_new(job, q->name, q->type == LM_PARAM_INT
								  ? json_integer((json_int_t)d)
								  : json_real(d));
		} else if (a[0] == '-' && a[1]) {
			fprintf(stderr, "lumatrix: unknown option '%s' (lumatrix --help)\n", a);
			return 2;
		} else if (!*scene) {
			*scene = a;
		} else {
			fprintf(stderr, "lumatrix: unexpected argument '%s' (one scene per job)\n", a);
			return 2;
		}
	}
	if (!*server || !*scene || !*noutputs) {
		fprintf(stderr, "lumatrix: submit needs --server URL, a scene and -o OUT "
				"(lumatrix submit --help)\n");
		return 2;
	}
	struct stat sb;
	if (is_file_scene(*scene) && (stat(*scene, &sb) != 0 || access(*scene, R_OK) != 0)) {
		fprintf(stderr, "lumatrix: %s: %s\n", *scene, strerror(errno)); /* a missing input */
		return 2;
	}
	return 0;
}

int lm_cli_submit(int argc, char **argv)
{
	const char *server_url = NULL, *scene = NULL, *outputs[MAX_OUTPUTS];
	int noutputs = 0, quiet = 0, rc = 1;
	struct server s;
	json_t *job = json_object(), *doc = NULL;
	char id[64] = "", scene_id[128], path[256];
	struct reply r = { 0 };
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("submit", stdout);
		json_decref(job);
		return 0;
	}
	int st = submit_args(argc, argv, &server_url, &scene, job, outputs, &noutputs, &quiet);
	if (st)
		goto out_status;
	if (server_parse(server_url, &s)) {
		fprintf(stderr, "lumatrix: --server: expected http://HOST:PORT, got '%s'\n", server_url);
		st = 2;
		goto out_status;
	}
	if (is_file_scene(scene)) {
		if (upload(&s, scene, scene_id, sizeof(scene_id)))
			goto out;
	} else {
		snprintf(scene_id, sizeof(scene_id), "%s", scene);
	}
	json_object_set_new(job, "scene", json_string(scene_id));
	char *body = json_dumps(job, JSON_COMPACT);
	int sent = body ? request(&s, "POST", "/v1/jobs", body, strlen(body), NULL, &r) : -1;
	free(body);
	if (sent)
		goto out;
	doc = json_loads(r.body, 0, NULL);
	if (r.status != 202 || !json_string_value(json_object_get(doc, "id"))) {
		print_error("submit", &r);
		goto out;
	}
	snprintf(id, sizeof(id), "%s", json_string_value(json_object_get(doc, "id")));
	if (!quiet)
		fprintf(stderr, "job %s\n", id);
	struct sigaction sa = { .sa_handler = on_signal };
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	const char *state = "queued";
	double t0 = lm_now(), shown = 0;
	char last[160] = "";
	int tty = isatty(2);
	for (;;) {
		if (interrupted) {
			free(r.body);
			r.body = NULL;
			if (request(&s, "DELETE", path, NULL, 0, NULL, &r) == 0)
				fprintf(stderr, "\nlumatrix: job %s cancelled\n", id);
			rc = 130;
			goto out;
		}
		free(r.body);
		r.body = NULL;
		json_decref(doc);
		doc = NULL;
		if (request(&s, "GET", path, NULL, 0, NULL, &r) || r.status != 200)
			goto out;
		doc = json_loads(r.body, 0, NULL);
		state = json_string_value(json_object_get(doc, "state"));
		const char *stage = json_string_value(json_object_get(doc, "stage"));
		double progress = json_number_value(json_object_get(doc, "progress"));
		/* monotonic and at most 100 %; a pipe gets one line for each
		 * change of stage or of the tenth of a percent, a terminal one
		 * line rewritten */
		progress = progress > 1 ? 1 : progress;
		if (!(progress >= shown))
			progress = shown;
		shown = progress;
		json_t *ej = json_object_get(doc, "estimated_error");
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
	if (strcmp(state, "done")) {
		const char *e = json_string_value(json_object_get(doc, "error"));
		fprintf(stderr, "lumatrix: job %s %s%s%s\n", id, state, e ? ": " : "", e ? e : "");
		goto out;
	}
	rc = 0;
	for (int k = 0; k < noutputs; k++) {
		const char *dot = strrchr(outputs[k], '.');
		char ipath[300];
		snprintf(ipath, sizeof(ipath), "/v1/jobs/%s/image.%s", id,
			 strcasecmp(dot, ".exr") ? "png" : "exr");
		free(r.body);
		r.body = NULL;
		if (request(&s, "GET", ipath, NULL, 0, NULL, &r) || r.status != 200 ||
		    write_file(outputs[k], r.body, r.len)) {
			if (r.body && r.status != 200)
				print_error(ipath, &r);
			rc = 1;
		}
	}
out:
	st = rc;
out_status:
	free(r.body);
	json_decref(doc);
	json_decref(job);
	return st;
}

int lm_cli_jobs(int argc, char **argv)
{
	const char *server_url = NULL;
	struct server s;
	struct reply r;
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("jobs", stdout);
		return 0;
	}
	for (int i = 0; i < argc; i++)
		if (!strcmp(argv[i], "--server") && i + 1 < argc)
			server_url = argv[++i];
		else {
			fprintf(stderr, "lumatrix: jobs: unexpected argument '%s'\n", argv[i]);
			return 2;
		}
	if (!server_url || server_parse(server_url, &s)) {
		fprintf(stderr, "lumatrix: jobs needs --server http://HOST:PORT\n");
		return 2;
	}
	if (request(&s, "GET", "/v1/jobs", NULL, 0, NULL, &r))
		return 1;
	json_t *o = json_loads(r.body, 0, NULL), *jobs = json_object_get(o, "jobs");
	int rc = 1;
	if (r.status != 200 || !json_is_array(jobs)) {
		print_error("jobs", &r);
		goto out;
	}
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
	rc = 0;
out:
	json_decref(o);
	free(r.body);
	return rc;
}
