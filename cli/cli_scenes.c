/* cli_scenes.c -- `lumatrix scenes`: the built-in library, one line per
 * scene with its triangles and what lights it.
 *
 * DESIGN: loads each scene in turn (a second or two for the whole
 * library) and frees it before the next; a scene that fails to load is
 * reported on stderr and makes the exit status 1, the others still print.
 */
#include "cli_local.h"
#include "scene.h"

#include <stdio.h>

/* "416 point lights", "sun + sky", "2 emissive triangles", ... joined by
 * ", " into buf: what lights a scene. */
static void describe_lights(const struct lm_scene *s, char *buf, size_t len)
{
	static const char *const kind[3] = { "point", "spot", "directional" };
	size_t n[3] = { 0, 0, 0 }, used = 0;
	buf[0] = 0;
	for (size_t i = 0; i < s->nlights; i++)
		if ((unsigned)s->lights[i].type < 3)
			n[s->lights[i].type]++;
#define ADD(...) (used += (size_t)snprintf(buf + used, used < len ? len - used : 0, __VA_ARGS__))
	for (int k = 0; k < 3; k++)
		if (n[k])
			ADD("%s%zu %s light%s", used ? ", " : "", n[k], kind[k], n[k] > 1 ? "s" : "");
	if (s->nemissive)
		ADD("%s%zu emissive triangle%s", used ? ", " : "", s->nemissive,
		    s->nemissive > 1 ? "s" : "");
	if (s->sky.has_sun)
		ADD("%ssun", used ? ", " : "");
	if (s->sky.has_sky)
		ADD("%ssky", used ? ", " : "");
	if (!used)
		ADD("no light");
#undef ADD
}

/* The library with each scene's triangles and lights (each is loaded:
 * a second or two for the whole library). */
int lm_cli_scenes(int argc, char **argv)
{
	if (lm_cli_wants_help(argc, argv)) {
		lm_cli_usage_command("scenes", stdout);
		return 0;
	}
	if (argc > 0) {
		fprintf(stderr, "lumatrix: scenes: unexpected argument '%s' (lumatrix scenes --help)\n",
			argv[0]);
		return 2;
	}
	char err[512], lights[256];
	int rc = 0;
	printf("%-14s %10s  %s\n", "scene", "triangles", "lights");
	for (const char *const *n = lm_scene_library(); n && *n; n++) {
		struct lm_scene *s = lm_scene_open(*n, NULL, err, sizeof(err));
		if (!s) {
			fprintf(stderr, "lumatrix: %s\n", err);
			rc = 1;
			continue;
		}
		describe_lights(s, lights, sizeof(lights));
		printf("%-14s %10zu  %s\n", *n, s->ntris, lights);
		lm_scene_free(s);
	}
	return rc;
}
