/* scene_library.c -- the built-in scene library of scene.h: the *.glb
 * files of a folder (lm_scene_list), the list of LM_SCENE_DIR built once
 * under pthread_once (lm_scene_library), and lm_scene_open, which loads a
 * path or looks a name up.  Its own file so that scene.c, which the glTF
 * loader calls to finish a scene, calls nothing of the loader.
 */
#include "scene.h"
#include "util.h"

#include <dirent.h>
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#ifndef LM_SCENE_DIR
#define LM_SCENE_DIR "scenes"
#endif

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(const char *const *)a, *(const char *const *)b);
}

char **lm_scene_list(const char *dir)
{
	size_t n = 0, cap = 8;
	char **names = malloc(cap * sizeof(char *));
	if (!names)
		return NULL;
	DIR *d = opendir(dir);
	struct dirent *e;
	while (d && (e = readdir(d))) {
		size_t len = strlen(e->d_name);
		if (len <= 4 || strcmp(e->d_name + len - 4, ".glb") != 0 || e->d_name[0] == '.')
			continue;
		if (n + 2 > cap) {
			char **nn = realloc(names, 2 * cap * sizeof(char *));
			if (!nn)
				break;
			names = nn;
			cap *= 2;
		}
		names[n] = strndup(e->d_name, len - 4);
		if (names[n])
			n++;
	}
	if (d)
		closedir(d);
	qsort(names, n, sizeof(char *), cmp_str);
	names[n] = NULL;
	return names;
}

void lm_scene_list_free(char **names)
{
	for (size_t i = 0; names && names[i]; i++)
		free(names[i]);
	free(names);
}

static pthread_once_t library_once = PTHREAD_ONCE_INIT;
static char **library_names;
static const char *const library_empty[1] = { NULL };

static void library_init(void)
{
	library_names = lm_scene_list(LM_SCENE_DIR);
}

const char *const *lm_scene_library(void)
{
	pthread_once(&library_once, library_init);
	return library_names ? (const char *const *)library_names : library_empty;
}

static int ends_with(const char *s, const char *suffix)
{
	size_t n = strlen(s), m = strlen(suffix);
	return n >= m && strcmp(s + n - m, suffix) == 0;
}

struct lm_scene *lm_scene_open(const char *name, const char *libdir, char *err, size_t errlen)
{
	if (!name || !*name) {
		lm_seterr(err, errlen, "no scene name given");
		return NULL;
	}
	if (strchr(name, '/') || ends_with(name, ".gltf") || ends_with(name, ".glb"))
		return lm_scene_load_file(name, err, errlen);
	if (!libdir)
		libdir = LM_SCENE_DIR;
	char path[4096];
	struct stat st;
	snprintf(path, sizeof(path), "%s/%s.glb", libdir, name);
	if (stat(path, &st) == 0 && S_ISREG(st.st_mode)) {
		struct lm_scene *s = lm_scene_load_file(path, err, errlen);
		if (s)
			snprintf(s->name, sizeof(s->name), "%s", name);
		return s;
	}
	char **names = lm_scene_list(libdir);
	char list[1024] = "";
	size_t used = 0;
	for (size_t i = 0; names && names[i] && used < sizeof(list); i++)
		used += (size_t)snprintf(list + used, sizeof(list) - used, "%s%s", i ? ", " : "", names[i]);
	lm_seterr(err, errlen, "unknown scene \"%s\" (built-in: %s)", name, list[0] ? list : "none found");
	lm_scene_list_free(names);
	return NULL;
}
