/* scene_tangents.c -- tangents generated from a scene's uvs where a
 * normal map needs them and the file gave none (scene.h): per triangle
 * dP/du from its uvs, summed over each vertex's triangles, made
 * orthogonal to the vertex normal, sign from dP/dv (not MikkTSpace: equal
 * on flat or uniformly mapped faces).  Its own file so that the
 * animation's posing (anim.c), which regenerates them per frame, calls
 * nothing of scene.c, which frees the animation.
 */
#include "scene.h"
#include "util.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static const float *tri_uvs(const struct lm_scene *s, int set)
{
	return set == 1 && s->uvs1 ? s->uvs1 : s->uvs;
}

/* Tangents for the vertices that have none (w == 0): see the rules above. */
void lm_scene_generate_tangents_for(struct lm_scene *s, int set)
{
	const float *uv = tri_uvs(s, set);
	size_t nv = s->nverts;
	float *acc = calloc(nv * 6, sizeof(float)); /* dP/du, dP/dv sums */
	if (!acc || !uv) {
		free(acc);
		return;
	}
	for (size_t t = 0; t < s->ntris; t++) {
		const uint32_t *ix = s->indices + 3 * t;
		const float *p0 = s->positions + 3 * ix[0], *p1 = s->positions + 3 * ix[1],
			    *p2 = s->positions + 3 * ix[2];
		float du1 = uv[2 * ix[1]] - uv[2 * ix[0]], dv1 = uv[2 * ix[1] + 1] - uv[2 * ix[0] + 1];
		float du2 = uv[2 * ix[2]] - uv[2 * ix[0]], dv2 = uv[2 * ix[2] + 1] - uv[2 * ix[0] + 1];
		float det = du1 * dv2 - du2 * dv1;
		if (!(fabsf(det) > 1e-20f))
			continue;
		float r = 1.0f / det;
		for (int k = 0; k < 3; k++) {
			float e1 = p1[k] - p0[k], e2 = p2[k] - p0[k];
			float tu = (e1 * dv2 - e2 * dv1) * r, tv = (e2 * du1 - e1 * du2) * r;
			for (int c = 0; c < 3; c++) {
				acc[6 * ix[c] + k] += tu;
				acc[6 * ix[c] + 3 + k] += tv;
			}
		}
	}
	for (size_t i = 0; i < nv; i++) {
		float *tg = s->tangents + 4 * i;
		if (tg[3] != 0.0f)
			continue;
		const float *n = s->normals ? s->normals + 3 * i : NULL;
		float t[3] = { acc[6 * i], acc[6 * i + 1], acc[6 * i + 2] };
		float b[3] = { acc[6 * i + 3], acc[6 * i + 4], acc[6 * i + 5] };
		if (n) {
			float d = lm_dot(n, t);
			for (int k = 0; k < 3; k++)
				t[k] -= d * n[k];
		}
		if (!(lm_dot(t, t) > 1e-24f)) {
			/* no uv gradient: any tangent perpendicular to the normal */
			float a[3] = { 1, 0, 0 };
			if (n && fabsf(n[0]) > 0.9f)
				a[0] = 0, a[1] = 1;
			if (n)
				lm_cross(a, n, t);
			else
				memcpy(t, a, sizeof(t));
		}
		lm_normalize(t);
		float w = 1.0f;
		if (n) {
			float nt[3];
			lm_cross(n, t, nt);
			w = lm_dot(nt, b) < 0.0f ? -1.0f : 1.0f;
		}
		memcpy(tg, t, sizeof(t));
		tg[3] = w;
	}
	free(acc);
}

void lm_scene_generate_tangents(struct lm_scene *s)
{
	if (!s->tangents)
		return;
	for (size_t i = 0; i < s->nmaterials; i++)
		if (s->materials[i].normal.index >= 0) {
			lm_scene_generate_tangents_for(s, s->materials[i].normal.texcoord);
			return;
		}
}
