/* test_layers.c -- the renderer's files by layer and size (issue 33): no
 * two of renderer/'s object files call each other, and none is over 700
 * lines or holds a function over 80.  Read from the build's own
 * objects with nm: file A calls file B when A needs a symbol B defines.
 * A pair that calls both ways is one room in two files, or a lower file
 * reaching up: any such pair fails. */
#include "test.h"
#include "util.h"

#include <ctype.h>
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct sym {
	char *name;
	int file;
};

struct objs {
	char files[96][64];
	int nfiles;
	struct sym *defs, *uses;
	size_t ndefs, nuses, capd, capu;
};

static int cmp_sym(const void *a, const void *b)
{
	return strcmp(((const struct sym *)a)->name, ((const struct sym *)b)->name);
}

static void push(struct sym **v, size_t *n, size_t *cap, const char *name, int file)
{
	if (*n == *cap) {
		*cap = *cap ? 2 * *cap : 1024;
		*v = realloc(*v, *cap * sizeof(**v));
	}
	(*v)[(*n)++] = (struct sym){ strdup(name), file };
}

/* nm -A over the build's renderer objects: "renderer/x.o: ADDR T name" or
 * "renderer/x.o:                  U name". */
static int read_objs(struct objs *o)
{
	char cmd[1200], line[2048];
	snprintf(cmd, sizeof(cmd), "cd '%s' && nm -A renderer/*.o 2>/dev/null", lm_test_builddir());
	FILE *p = popen(cmd, "r");
	if (!p)
		return -1;
	memset(o, 0, sizeof(*o));
	while (fgets(line, sizeof(line), p)) {
		char *colon = strstr(line, ".o:");
		if (!colon)
			continue;
		*colon = 0;
		const char *base = strrchr(line, '/') ? strrchr(line, '/') + 1 : line;
		int f = o->nfiles - 1;
		if (f < 0 || strcmp(o->files[f], base)) {
			if (o->nfiles == 96)
				break;
			snprintf(o->files[o->nfiles], sizeof(o->files[0]), "%.63s", base);
			f = o->nfiles++;
		}
		/* "ADDR T name" (defined) or "U name" (needed), after the colon */
		char a[64], t[1024], name[1024];
		int k = sscanf(colon + 3, "%63s %1023s %1023s", a, t, name);
		if (k == 2 && !strcmp(a, "U"))
			push(&o->uses, &o->nuses, &o->capu, t, f);
		else if (k == 3 && strchr("TDBRVW", t[0]) && !t[1])
			push(&o->defs, &o->ndefs, &o->capd, name, f);
	}
	pclose(p);
	qsort(o->defs, o->ndefs, sizeof(*o->defs), cmp_sym);
	return o->nfiles > 0 ? 0 : -1;
}

static void free_objs(struct objs *o)
{
	for (size_t i = 0; i < o->ndefs; i++)
		free(o->defs[i].name);
	for (size_t i = 0; i < o->nuses; i++)
		free(o->uses[i].name);
	free(o->defs);
	free(o->uses);
}

LM_TEST(layers_renderer_files_do_not_call_each_other)
{
	struct objs o;
	LM_CHECK(read_objs(&o) == 0, "no objects under %s/renderer (nm?)", lm_test_builddir());
	/* calls[a][b]: a needs a symbol b defines */
	static unsigned char calls[96][96];
	memset(calls, 0, sizeof(calls));
	for (size_t i = 0; i < o.nuses; i++) {
		struct sym key = { o.uses[i].name, 0 }, *d;
		d = bsearch(&key, o.defs, o.ndefs, sizeof(*o.defs), cmp_sym);
		if (d && d->file != o.uses[i].file)
			calls[o.uses[i].file][d->file] = 1;
	}
	char bad[1024] = "";
	int pairs = 0;
	for (int a = 0; a < o.nfiles; a++)
		for (int b = a + 1; b < o.nfiles; b++) {
			if (!calls[a][b] || !calls[b][a])
				continue;
			pairs++;
			size_t l = strlen(bad);
			snprintf(bad + l, sizeof(bad) - l, " %s<->%s", o.files[a], o.files[b]);
		}
	LM_NOTE("%d files, %d mutual pairs", o.nfiles, pairs);
	int job = -1, split = -1;
	for (int f = 0; f < o.nfiles; f++) {
		job = strcmp(o.files[f], "job") ? job : f;
		split = strcmp(o.files[f], "job_split") ? split : f;
	}
	int nfiles = o.nfiles;
	free_objs(&o);
	LM_CHECK(nfiles >= 40 && job >= 0 && split >= 0, "only %d objects, or no job.o/job_split.o",
		 nfiles);
	LM_CHECK(!calls[job][split], "job.o calls job_split.o (the toolkit reaches up to the split)");
	LM_CHECK(calls[split][job], "job_split.o calls nothing of job.o: the check reads nothing");
	LM_CHECK(!bad[0], "renderer files that call each other:%s", bad);
}

/* Over the limits (issue 33: 700 lines a file, 80 a function) and left
 * to their owners: none since main at 9c957b2 (scene.c, gltf_mesh.cc,
 * scene_gltf.cc, draco_decode and lmi_vpl_build_emitters were split). */
static const char *const big_known[] = { NULL };

static int big_is_known(const char *what)
{
	for (size_t k = 0; k < sizeof(big_known) / sizeof(big_known[0]); k++)
		if (big_known[k] && !strcmp(what, big_known[k]))
			return 1;
	return 0;
}

/* The name of the function whose body opens at line i: the word before
 * the '(' of the nearest line above that has one. */
static void func_name(char **lines, int i, char *out, size_t len)
{
	out[0] = 0;
	for (int k = i - 1; k >= 0 && k >= i - 6; k--) {
		char *par = strchr(lines[k], '(');
		if (!par)
			continue;
		char *e = par;
		while (e > lines[k] && (e[-1] == ' ' || e[-1] == '\t'))
			e--;
		char *b = e;
		while (b > lines[k] && (isalnum((unsigned char)b[-1]) || b[-1] == '_' || b[-1] == ':'))
			b--;
		snprintf(out, len, "%.*s", (int)(e - b), b);
		return;
	}
}

LM_TEST(layers_renderer_sizes)
{
	char dir[1024], bad[2048] = "";
	snprintf(dir, sizeof(dir), "%s/renderer", lm_test_srcdir());
	DIR *d = opendir(dir);
	LM_CHECK(d, "cannot list %s", dir);
	struct dirent *e;
	int files = 0, funcs = 0, known = 0;
	while ((e = readdir(d)) != NULL) {
		size_t nl = strlen(e->d_name);
		if (!((nl > 2 && !strcmp(e->d_name + nl - 2, ".c")) ||
		      (nl > 3 && !strcmp(e->d_name + nl - 3, ".cc"))))
			continue;
		char path[1400], what[400];
		size_t len;
		snprintf(path, sizeof(path), "%s/%s", dir, e->d_name);
		char *src = lm_read_file(path, &len, NULL, 0);
		if (!src)
			continue;
		files++;
		int n = 0, cap = 4096;
		char **lines = malloc(cap * sizeof(*lines));
		for (char *c = src, *nxt; lines && c && *c; c = nxt) {
			nxt = strchr(c, '\n');
			if (nxt)
				*nxt++ = 0;
			if (n == cap)
				lines = realloc(lines, (cap *= 2) * sizeof(*lines));
			if (lines)
				lines[n++] = c;
		}
		if (n > 700) {
			int k = big_is_known(e->d_name);
			known += k;
			size_t l = strlen(bad);
			if (!k)
				snprintf(bad + l, sizeof(bad) - l, " %s (%d lines)", e->d_name, n);
		}
		for (int i = 0, open = -1; lines && i < n; i++) {
			if (lines[i][0] == '{' && open < 0) {
				open = i;
			} else if (lines[i][0] == '}' && open >= 0) {
				funcs++;
				if (i - open + 1 > 80) {
					char name[128];
					func_name(lines, open, name, sizeof(name));
					snprintf(what, sizeof(what), "%s:%s", e->d_name, name);
					int k = big_is_known(what);
					known += k;
					size_t l = strlen(bad);
					if (!k)
						snprintf(bad + l, sizeof(bad) - l, " %s (%d lines)", what,
							 i - open + 1);
				}
				open = -1;
			}
		}
		free(lines);
		free(src);
	}
	closedir(d);
	LM_NOTE("%d files, %d functions; %d over the limits, known", files, funcs, known);
	LM_CHECK(files >= 40 && funcs >= 500, "read %d files, %d functions", files, funcs);
	LM_CHECK(!bad[0], "renderer/ over 700 lines a file or 80 a function:%s", bad);
}

/* util.c by subject: each helper file defines only its own subject's
 * names (util.c errors, the clock and files; rng.c the generator and its
 * draws; parallel.c the thread fan-out; scratch.c the kept buffers;
 * vecmath.c vectors and numbers). */
LM_TEST(layers_helpers_by_subject)
{
	static const struct {
		const char *file, *prefixes[4];
	} subjects[] = {
		{ "util", { "lm_seterr", "lm_now", "lm_read_file" } },
		{ "rng", { "lm_rng_", "lm_cdf_find" } },
		{ "parallel", { "lm_parallel_for", "lm_default_threads" } },
		{ "scratch", { "lm_scratch_" } },
		{ "vecmath", { "lm_cross", "lm_morton3", "lm_sort_median" } },
	};
	struct objs o;
	LM_CHECK(read_objs(&o) == 0, "no objects under %s/renderer (nm?)", lm_test_builddir());
	char bad[512] = "";
	int seen[5] = { 0 };
	for (size_t i = 0; i < o.ndefs; i++) {
		const char *f = o.files[o.defs[i].file];
		for (size_t s = 0; s < sizeof(subjects) / sizeof(subjects[0]); s++) {
			if (strcmp(f, subjects[s].file))
				continue;
			int ok = 0;
			for (int k = 0; k < 4 && subjects[s].prefixes[k] && !ok; k++)
				ok = !strncmp(o.defs[i].name, subjects[s].prefixes[k],
					      strlen(subjects[s].prefixes[k]));
			seen[s]++;
			size_t l = strlen(bad);
			if (!ok)
				snprintf(bad + l, sizeof(bad) - l, " %s.o:%s", f, o.defs[i].name);
		}
	}
	free_objs(&o);
	for (size_t s = 0; s < sizeof(subjects) / sizeof(subjects[0]); s++)
		LM_CHECK(seen[s] > 0, "%s.o defines nothing (not built?)", subjects[s].file);
	LM_CHECK(!bad[0], "helpers off their file's subject:%s", bad);
}
