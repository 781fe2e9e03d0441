/* test_layers.c -- the renderer's files by layer (issue 33): no two of
 * renderer/'s object files call each other.  Read from the build's own
 * objects with nm: file A calls file B when A needs a symbol B defines.
 * A pair that calls both ways is one room in two files, or a lower file
 * reaching up; the pairs listed in `known` are other files' (their owners
 * split them), and a new pair fails. */
#include "test.h"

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

/* Pairs of other owners' files, split by them (issue 33). */
static const char *const known[][2] = {
	{ "cluster", "cluster_sample" },   /* i37-speed */
	{ "scene", "scene_gltf" },         /* i34-finish: the glTF loader */
	{ "gltf_anim", "scene_gltf" },     /* lm_gltf::fmt and the steps */
	{ "gltf_draco", "scene_gltf" },
	{ "gltf_meshopt", "scene_gltf" },
	{ "gltf_nodes", "scene_gltf" },
};

static int is_known(const char *a, const char *b)
{
	for (size_t k = 0; k < sizeof(known) / sizeof(known[0]); k++)
		if ((!strcmp(a, known[k][0]) && !strcmp(b, known[k][1])) ||
		    (!strcmp(a, known[k][1]) && !strcmp(b, known[k][0])))
			return 1;
	return 0;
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
	int pairs = 0, known_left = 0;
	for (int a = 0; a < o.nfiles; a++)
		for (int b = a + 1; b < o.nfiles; b++) {
			if (!calls[a][b] || !calls[b][a])
				continue;
			pairs++;
			if (is_known(o.files[a], o.files[b])) {
				known_left++;
				continue;
			}
			size_t l = strlen(bad);
			snprintf(bad + l, sizeof(bad) - l, " %s<->%s", o.files[a], o.files[b]);
		}
	LM_NOTE("%d files, %d mutual pairs (%d of them known, others' files)", o.nfiles, pairs,
		known_left);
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
