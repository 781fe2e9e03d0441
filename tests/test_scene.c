/* test_scene.c -- scene loading (scene.c, scene_gltf.cc) and the .glb
 * writer (scenes/gltf_write.c): the Cornell box generator, a real
 * third-party model, node hierarchies, accessor layouts, lights, extras,
 * the scene library; broken files that must each fail with their own
 * message are test_scene_broken.c's. */
#include "test.h"
#include "scene_fixture.h"
#include "scene.h"
#include "util.h"
#include "../scenes/gltf_write.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

LM_TEST(scene_cornell)
{
	size_t len = 0, len2 = 0;
	void *a = cornell_glb(&len), *b = cornell_glb(&len2);
	LM_CHECK(a && b, "writer failed");
	LM_CHECK(len == len2 && memcmp(a, b, len) == 0, "generator output is not deterministic");
	LM_CHECK(len % 4 == 0, "glb length %zu not 4-byte aligned", len);
	LM_CHECK(write_bytes(tmp_path("cornell.glb"), a, len) == 0, "cannot write");
	free(b);
	char err[256] = "";
	struct lm_scene *s = lm_scene_load_file(tmp_path("cornell.glb"), err, sizeof(err));
	free(a);
	LM_CHECK(s, "load failed: %s", err);
	LM_CHECK(strcmp(s->name, "cornell") == 0, "name %s", s->name);
	LM_CHECK(s->ntris == 32, "%zu triangles, want 32", s->ntris);
	LM_CHECK(s->nverts == 64, "%zu vertices, want 64", s->nverts);
	LM_CHECK(s->nemissive == 2, "%zu emissive triangles, want 2", s->nemissive);
	float area = 0;
	for (size_t i = 0; i < s->nemissive; i++) {
		float n[3];
		uint32_t t = s->emissive_tris[i];
		const struct lm_material *m = &s->materials[s->tri_material[t]];
		area += lm_scene_tri_geometry(s, t, n);
		LM_CHECK(near3(n, 0, -1, 0, 1e-5f), "light faces (%g %g %g), not down", n[0], n[1], n[2]);
		LM_CHECK(near3(m->emissive, 17, 12, 4, 1e-3f), "radiance %g %g %g", m->emissive[0],
			 m->emissive[1], m->emissive[2]);
	}
	LM_CHECK(near(area, 0.130f * 0.105f, 1e-6f), "light area %g", area);
	LM_CHECK(near3(s->bounds_min, 0, 0, 0, 1e-6f), "bounds min %g %g %g", s->bounds_min[0],
		 s->bounds_min[1], s->bounds_min[2]);
	LM_CHECK(near3(s->bounds_max, 0.556f, 0.5488f, 0.5592f, 1e-6f), "bounds max %g %g %g",
		 s->bounds_max[0], s->bounds_max[1], s->bounds_max[2]);
	LM_CHECK(s->has_camera, "no camera");
	LM_CHECK(near3(s->camera.eye, 0.278f, 0.273f, -0.8f, 1e-5f), "eye %g %g %g", s->camera.eye[0],
		 s->camera.eye[1], s->camera.eye[2]);
	LM_CHECK(near3(s->camera.forward, 0, 0, 1, 1e-5f), "forward %g %g %g", s->camera.forward[0],
		 s->camera.forward[1], s->camera.forward[2]);
	LM_CHECK(near3(s->camera.up, 0, 1, 0, 1e-5f), "up");
	LM_CHECK(near(s->camera.yfov * 180 / (float)M_PI, 39.3f, 0.05f), "yfov %g deg",
		 s->camera.yfov * 180 / M_PI);
	/* every surface faces into the room (room quads) or out of its block;
	 * shading normals agree with the winding */
	float centre[3] = { 0.278f, 0.2744f, 0.2796f };
	int red = 0, green = 0;
	for (uint32_t t = 0; t < s->ntris; t++) {
		float n[3], sn[3], col[3];
		lm_scene_tri_geometry(s, t, n);
		lm_scene_normal(s, t, 0.3f, 0.3f, sn);
		LM_CHECK(lm_dot(n, sn) > 0.999f, "triangle %u: shading normal disagrees with winding", t);
		const float *p = s->positions + 3 * s->indices[3 * t];
		if (near(p[1], 0, 1e-6f) && near(s->positions[3 * s->indices[3 * t + 1] + 1], 0, 1e-6f) &&
		    near(s->positions[3 * s->indices[3 * t + 2] + 1], 0, 1e-6f))
			LM_CHECK(n[1] > 0.999f, "floor triangle %u faces down", t);
		lm_scene_base_color(s, t, 0.3f, 0.3f, col);
		if (near3(col, 0.63f, 0.065f, 0.05f, 1e-6f)) {
			red++;
			float d[3] = { centre[0] - p[0], centre[1] - p[1], centre[2] - p[2] };
			LM_CHECK(lm_dot(n, d) > 0 && n[0] < -0.99f, "red wall faces away from the room");
		}
		if (near3(col, 0.14f, 0.45f, 0.09f, 1e-6f)) {
			green++;
			LM_CHECK(n[0] > 0.99f, "green wall faces away from the room");
		}
	}
	LM_CHECK(red == 2 && green == 2, "red %d green %d triangles", red, green);
	float diag = lm_scene_diagonal(s);
	LM_CHECK(near(lm_scene_default_dmin(s), 0.01f * diag, 1e-7f), "default dmin %g", lm_scene_default_dmin(s));
	LM_NOTE("cornell: %zu triangles, diagonal %.4f m", s->ntris, diag);
	lm_scene_free(s);
}

/* Independent counts from the JSON: triangles of a mesh's TRIANGLES
 * primitives (index count, or vertex count, / 3). */
static size_t json_mesh_tris(json_t *j, json_int_t mesh)
{
	json_t *m = json_array_get(json_object_get(j, "meshes"), mesh), *p;
	size_t total = 0, i;
	json_array_foreach(json_object_get(m, "primitives"), i, p) {
		json_t *mode = json_object_get(p, "mode");
		if (mode && json_integer_value(mode) != 4)
			continue;
		json_t *ind = json_object_get(p, "indices");
		json_int_t acc = ind ? json_integer_value(ind)
				     : json_integer_value(json_object_get(json_object_get(p, "attributes"), "POSITION"));
		json_t *a = json_array_get(json_object_get(j, "accessors"), acc);
		total += (size_t)json_integer_value(json_object_get(a, "count")) / 3;
	}
	return total;
}

/* The scene's triangles: every mesh instance reached from a node. */
static size_t json_count_node(json_t *j, int node, int depth)
{
	json_t *n = json_array_get(json_object_get(j, "nodes"), node), *c;
	size_t total = 0, i;
	if (!n || depth > 64)
		return 0;
	json_t *mesh = json_object_get(n, "mesh");
	if (mesh)
		total += json_mesh_tris(j, json_integer_value(mesh));
	json_array_foreach(json_object_get(n, "children"), i, c)
		total += json_count_node(j, (int)json_integer_value(c), depth + 1);
	return total;
}

LM_TEST(scene_engine_glb)
{
	char err[256] = "";
	size_t len = 0;
	char *d = lm_read_file(ENGINE_GLB, &len, err, sizeof(err));
	LM_CHECK(d, "%s (package assimp-testmodels)", err);
	unsigned char *bin;
	size_t binlen;
	json_t *j = glb_split((unsigned char *)d, len, &bin, &binlen);
	free(d);
	LM_CHECK(j, "cannot parse the JSON chunk");
	json_t *scenes = json_object_get(j, "scenes");
	json_t *sc = json_array_get(scenes, json_integer_value(json_object_get(j, "scene")));
	size_t expect = 0, unique = 0, i;
	json_t *r;
	json_array_foreach(json_object_get(sc, "nodes"), i, r)
		expect += json_count_node(j, (int)json_integer_value(r), 0);
	for (i = 0; i < json_array_size(json_object_get(j, "meshes")); i++)
		unique += json_mesh_tris(j, (json_int_t)i);
	json_decref(j);
	free(bin);
	/* The model's published "75k" triangles count each mesh once; the scene instances some
	 * meshes several times, and the loader flattens every instance. */
	LM_CHECK(unique > 70000 && unique < 80000, "mesh triangles %zu, the model has ~75k", unique);
	LM_CHECK(expect > unique, "instanced count %zu", expect);
	double t0 = lm_now();
	struct lm_scene *s = lm_scene_load_file(ENGINE_GLB, err, sizeof(err));
	double t1 = lm_now();
	LM_CHECK(s, "load failed: %s", err);
	LM_CHECK(s->ntris == expect, "loaded %zu triangles, the file has %zu", s->ntris, expect);
	LM_CHECK(s->nmaterials >= 1 && s->has_camera, "materials %zu camera %d", s->nmaterials, s->has_camera);
	for (size_t v = 0; v < s->nverts; v++) {
		float *n = s->normals + 3 * v;
		LM_CHECK(near(lm_dot(n, n), 1, 1e-3f), "vertex %zu normal not unit", v);
	}
	LM_NOTE("2CylinderEngine.glb: %zu scene triangles (%zu in its meshes), %zu vertices, "
		"%zu materials, loaded in %.0f ms", s->ntris, unique, s->nverts, s->nmaterials, 1e3 * (t1 - t0));
	lm_scene_free(s);
}

/* A hand-built file: one triangle (uint8 indices, normals) under a child
 * node (translation 1,0,0) of a TRS parent (translation 1,2,3, rotation 90
 * degrees about z, scale 2), and under a matrix node that mirrors z and
 * translates by 10 in x. */
LM_TEST(scene_hierarchy)
{
	float bin[32] = { 0 };
	float pos[9] = { 0, 0, 0, 1, 0, 0, 0, 1, 0 }, nrm[9] = { 0, 0, 1, 0, 0, 1, 0, 0, 1 };
	memcpy(bin, pos, sizeof(pos));
	memcpy(bin + 9, nrm, sizeof(nrm));
	unsigned char *ib = (unsigned char *)(bin + 18);
	ib[0] = 0, ib[1] = 1, ib[2] = 2;
	const float s2 = sqrtf(0.5f);
	char json[2048];
	snprintf(json, sizeof(json),
		 "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0,2]}],"
		 "\"nodes\":[{\"translation\":[1,2,3],\"rotation\":[0,0,%.9g,%.9g],\"scale\":[2,2,2],\"children\":[1]},"
		 "{\"translation\":[1,0,0],\"mesh\":0},"
		 "{\"matrix\":[1,0,0,0, 0,1,0,0, 0,0,-1,0, 10,0,0,1],\"mesh\":0}],"
		 "\"meshes\":[{\"name\":\"tri\",\"primitives\":[{\"attributes\":{\"POSITION\":0,\"NORMAL\":1},\"indices\":2}]}],"
		 "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,1,0]},"
		 "{\"bufferView\":0,\"byteOffset\":36,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"},"
		 "{\"bufferView\":1,\"componentType\":5121,\"count\":3,\"type\":\"SCALAR\"}],"
		 "\"bufferViews\":[{\"buffer\":0,\"byteLength\":72},{\"buffer\":0,\"byteOffset\":72,\"byteLength\":3}],"
		 "\"buffers\":[{\"byteLength\":%zu}]}",
		 s2, s2, sizeof(bin));
	void *glb;
	size_t len;
	LM_CHECK(gltfw_pack_glb(json, strlen(json), bin, sizeof(bin), &glb, &len) == 0, "pack");
	char err[256] = "";
	struct lm_scene *s = lm_scene_load_memory(glb, len, "hier", err, sizeof(err));
	free(glb);
	LM_CHECK(s, "load failed: %s", err);
	LM_CHECK(s->ntris == 2 && s->nverts == 6, "%zu tris %zu verts", s->ntris, s->nverts);
	/* first instance: v -> T R S (v + (1,0,0)) */
	const float *p = s->positions;
	LM_CHECK(near3(p + 0, 1, 4, 3, 1e-5f), "v0 at %g %g %g, want 1 4 3", p[0], p[1], p[2]);
	LM_CHECK(near3(p + 3, 1, 6, 3, 1e-5f), "v1 at %g %g %g, want 1 6 3", p[3], p[4], p[5]);
	LM_CHECK(near3(p + 6, -1, 4, 3, 1e-5f), "v2 at %g %g %g, want -1 4 3", p[6], p[7], p[8]);
	LM_CHECK(near3(s->normals, 0, 0, 1, 1e-5f), "normal 0 %g %g %g", s->normals[0], s->normals[1],
		 s->normals[2]);
	/* second instance: mirrored; the winding is flipped with it */
	float n[3], sn[3];
	lm_scene_tri_geometry(s, 1, n);
	lm_scene_normal(s, 1, 0.2f, 0.2f, sn);
	LM_CHECK(near3(sn, 0, 0, -1, 1e-5f), "mirrored normal %g %g %g", sn[0], sn[1], sn[2]);
	LM_CHECK(near3(n, 0, 0, -1, 1e-5f), "mirrored winding normal %g %g %g", n[0], n[1], n[2]);
	int found = 0;
	for (int k = 0; k < 3; k++) {
		const float *q = s->positions + 3 * s->indices[3 + k];
		found += near3(q, 11, 0, 0, 1e-5f);
	}
	LM_CHECK(found == 1, "vertex (1,0,0) under the matrix node is not at (11,0,0)");
	/* the default view (lm_scene_default_camera): from above, front right */
	LM_CHECK(s->has_camera && s->camera_default && s->camera.forward[0] < 0 &&
		 s->camera.forward[1] < 0 && s->camera.forward[2] < 0, "default camera forward %g %g %g",
		 s->camera.forward[0], s->camera.forward[1], s->camera.forward[2]);
	LM_CHECK(s->camera.eye[2] > s->bounds_max[2] && s->camera.eye[1] > s->bounds_max[1],
		 "default camera not above and on the +z side");
	lm_scene_free(s);
}

/* Non-indexed triangles, interleaved (byteStride 16) positions and
 * normalised uint16 texture coordinates, no NORMAL: flat normals. */
LM_TEST(scene_nonindexed_strided)
{
	unsigned char bin[6 * 16];
	float pos[6][3] = { { 0, 0, 0 }, { 1, 0, 0 }, { 0, 0, -1 }, { 0, 0, 0 }, { 0, 1, 0 }, { 0, 0, 1 } };
	for (int v = 0; v < 6; v++) {
		uint16_t uv[2] = { (uint16_t)(v * 10000), 65535 };
		memcpy(bin + 16 * v, pos[v], 12);
		memcpy(bin + 16 * v + 12, uv, 4);
	}
	const char *json =
		"{\"asset\":{\"version\":\"2.0\"},\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
		"\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0,\"TEXCOORD_0\":1},\"mode\":4}]}],"
		"\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":6,\"type\":\"VEC3\"},"
		"{\"bufferView\":0,\"byteOffset\":12,\"componentType\":5123,\"normalized\":true,\"count\":6,\"type\":\"VEC2\"}],"
		"\"bufferViews\":[{\"buffer\":0,\"byteLength\":96,\"byteStride\":16}],"
		"\"buffers\":[{\"byteLength\":96}]}";
	void *glb;
	size_t len;
	LM_CHECK(gltfw_pack_glb(json, strlen(json), bin, sizeof(bin), &glb, &len) == 0, "pack");
	char err[256] = "";
	struct lm_scene *s = lm_scene_load_memory(glb, len, "strided", err, sizeof(err));
	free(glb);
	LM_CHECK(s, "load failed: %s", err);
	LM_CHECK(s->ntris == 2 && s->nverts == 6, "%zu tris %zu verts", s->ntris, s->nverts);
	LM_CHECK(near3(s->positions + 12, 0, 1, 0, 0), "strided position 4");
	LM_CHECK(near(s->uvs[2 * 3], 30000 / 65535.0f, 1e-6f) && near(s->uvs[2 * 3 + 1], 1, 1e-6f),
		 "uv 3 = %g %g", s->uvs[6], s->uvs[7]);
	/* flat normals from the winding: (1,0,0)x(0,0,-1) = +y; (0,1,0)x(0,0,1) = +x */
	LM_CHECK(near3(s->normals + 0, 0, 1, 0, 1e-6f) && near3(s->normals + 6, 0, 1, 0, 1e-6f),
		 "flat normal of triangle 0: %g %g %g", s->normals[0], s->normals[1], s->normals[2]);
	LM_CHECK(near3(s->normals + 9, 1, 0, 0, 1e-6f), "flat normal of triangle 1");
	LM_CHECK(s->nmaterials == 1 && s->materials[0].metallic == 0, "default material");
	lm_scene_free(s);
}

/* A unit quad in the xz plane facing up, for scenes that need geometry. */
static int add_floor(struct gltfw *w, int material)
{
	static const float pos[12] = { -1, 0, -1, -1, 0, 1, 1, 0, 1, 1, 0, -1 };
	static const uint32_t idx[6] = { 0, 1, 2, 0, 2, 3 };
	struct gltfw_mesh m = { .name = "floor", .positions = pos, .nverts = 4, .indices = idx,
				.nindices = 6, .material = material };
	return gltfw_add_mesh_node(w, &m);
}

LM_TEST(scene_lights_and_sky)
{
	struct gltfw *w = gltfw_create();
	LM_CHECK(w, "create");
	LM_CHECK(add_floor(w, GLTFW_NONE) >= 0, "floor");
	struct gltfw_light pl = { .name = "bulb", .type = GLTFW_POINT, .color = { 1, 0.5f, 0.25f },
				  .intensity = 8, .position = { 1, 2, 3 } };
	struct gltfw_light sl = { .name = "spot", .type = GLTFW_SPOT, .color = { 1, 1, 1 }, .intensity = 20,
				  .position = { 0, 5, 0 }, .direction = { 0.3f, -1, 0.2f },
				  .inner_cone = 0.2f, .outer_cone = 0.5f };
	struct gltfw_light dl = { .name = "sunlamp", .type = GLTFW_DIRECTIONAL, .color = { 1, 1, 1 },
				  .intensity = 3, .direction = { 1, -1, 0 } };
	LM_CHECK(gltfw_add_light(w, &pl) >= 0 && gltfw_add_light(w, &sl) >= 0 && gltfw_add_light(w, &dl) >= 0,
		 "add lights");
	struct gltfw_extras x = { .has_sun = 1, .sun_direction = { 0, 2, 1 }, .sun_irradiance = { 100, 90, 80 },
				  .has_sky = 1, .sky_radiance = { 0.1f, 0.2f, 0.4f }, .exposure = -1.5f,
				  .dmin = 0.05f };
	LM_CHECK(gltfw_set_extras(w, &x) == 0, "extras");
	char err[256] = "";
	LM_CHECK(gltfw_write_file(w, tmp_path("lights.glb"), err, sizeof(err)) == 0, "write: %s", err);
	gltfw_destroy(w);
	struct lm_scene *s = lm_scene_load_file(tmp_path("lights.glb"), err, sizeof(err));
	LM_CHECK(s, "load failed: %s", err);
	LM_CHECK(s->nlights == 3, "%zu lights", s->nlights);
	const struct lm_light *l = s->lights;
	LM_CHECK(l[0].type == LM_LIGHT_POINT && near3(l[0].position, 1, 2, 3, 1e-6f) &&
		 near3(l[0].color, 8, 4, 2, 1e-5f), "point light wrong");
	float d[3] = { 0.3f, -1, 0.2f };
	lm_normalize(d);
	LM_CHECK(l[1].type == LM_LIGHT_SPOT && near3(l[1].position, 0, 5, 0, 1e-6f) &&
		 near3(l[1].direction, d[0], d[1], d[2], 1e-5f), "spot light at %g %g %g dir %g %g %g",
		 l[1].position[0], l[1].position[1], l[1].position[2], l[1].direction[0], l[1].direction[1],
		 l[1].direction[2]);
	LM_CHECK(near(l[1].inner_cone, 0.2f, 1e-6f) && near(l[1].outer_cone, 0.5f, 1e-6f), "cones");
	LM_CHECK(l[2].type == LM_LIGHT_DIRECTIONAL &&
		 near3(l[2].direction, sqrtf(0.5f), -sqrtf(0.5f), 0, 1e-5f) && near3(l[2].color, 3, 3, 3, 1e-6f),
		 "directional %g %g %g", l[2].direction[0], l[2].direction[1], l[2].direction[2]);
	LM_CHECK(s->sky.has_sun && near3(s->sky.sun_direction, 0, 2 / sqrtf(5), 1 / sqrtf(5), 1e-5f) &&
		 near3(s->sky.sun_irradiance, 100, 90, 80, 1e-4f), "sun");
	LM_CHECK(s->sky.has_sky && near3(s->sky.sky_radiance, 0.1f, 0.2f, 0.4f, 1e-7f), "sky");
	LM_CHECK(s->exposure == -1.5f, "exposure %g", s->exposure);
	LM_CHECK(near(lm_scene_default_dmin(s), 0.05f, 1e-7f), "dmin %g", lm_scene_default_dmin(s));
	LM_CHECK(s->nemissive == 0, "no emitters expected");
	lm_scene_free(s);

	/* a light on a child of a rotated, translated parent */
	const char *json =
		"{\"asset\":{\"version\":\"2.0\"},\"scenes\":[{\"nodes\":[0,2]}],"
		"\"extensionsUsed\":[\"KHR_lights_punctual\"],"
		"\"extensions\":{\"KHR_lights_punctual\":{\"lights\":[{\"type\":\"spot\",\"intensity\":2,\"spot\":{}}]}},"
		"\"nodes\":[{\"translation\":[0,0,5],\"rotation\":[0.7071067811865476,0,0,0.7071067811865476],\"children\":[1]},"
		"{\"translation\":[0,1,0],\"extensions\":{\"KHR_lights_punctual\":{\"light\":0}}},{\"mesh\":0}],"
		"\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
		"\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
		"\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],\"buffers\":[{\"byteLength\":36}]}";
	float tri[9] = { 0, 0, 0, 1, 0, 0, 0, 1, 0 };
	void *glb;
	size_t len;
	LM_CHECK(gltfw_pack_glb(json, strlen(json), tri, sizeof(tri), &glb, &len) == 0, "pack");
	s = lm_scene_load_memory(glb, len, "childlight", err, sizeof(err));
	free(glb);
	LM_CHECK(s, "load failed: %s", err);
	/* rotation +90 about x: local y -> z, local -z -> +y */
	LM_CHECK(s->nlights == 1 && near3(s->lights[0].position, 0, 0, 6, 1e-5f) &&
		 near3(s->lights[0].direction, 0, 1, 0, 1e-5f), "child light at %g %g %g dir %g %g %g",
		 s->lights[0].position[0], s->lights[0].position[1], s->lights[0].position[2],
		 s->lights[0].direction[0], s->lights[0].direction[1], s->lights[0].direction[2]);
	LM_CHECK(near(s->lights[0].outer_cone, (float)M_PI / 4, 1e-6f), "default outer cone");
	LM_CHECK(!s->sky.has_sun && !s->sky.has_sky && s->dmin == 0, "no extras expected");
	lm_scene_free(s);
}

LM_TEST(scene_texture)
{
	char err[256] = "";
	struct lm_scene *s = lm_scene_load_file(ASSIMP_GLTF2 "/BoxTextured-glTF-Binary/BoxTextured.glb", err, sizeof(err));
	LM_CHECK(s, "load failed: %s", err);
	LM_CHECK(s->ntris == 12, "%zu triangles", s->ntris);
	LM_CHECK(s->ntextures == 1 && s->textures[0].width > 0 && s->textures[0].height > 0,
		 "texture not decoded (%zu)", s->ntextures);
	LM_CHECK(s->materials[s->tri_material[0]].base_texture == 0, "material has no texture");
	/* the texture is not uniform: sample the colour over a face */
	float lo = 1e9f, hi = -1e9f;
	for (int i = 0; i <= 10; i++) {
		float c[3];
		lm_scene_base_color(s, 0, 0.1f * i * 0.5f, 0.1f * (10 - i) * 0.5f, c);
		lo = fminf(lo, c[0] + c[1] + c[2]);
		hi = fmaxf(hi, c[0] + c[1] + c[2]);
	}
	LM_CHECK(hi > lo, "texture lookup gives a constant %g", lo);
	LM_NOTE("BoxTextured: %dx%d texture", s->textures[0].width, s->textures[0].height);
	lm_scene_free(s);
}

LM_TEST(scene_open_library)
{
	size_t len;
	void *glb = cornell_glb(&len);
	LM_CHECK(glb, "writer");
	LM_CHECK(write_bytes(tmp_path("cornell.glb"), glb, len) == 0 &&
		 write_bytes(tmp_path("another.glb"), glb, len) == 0, "write");
	free(glb);
	char err[256] = "";
	struct lm_scene *s = lm_scene_open("cornell", lm_test_tmpdir(), err, sizeof(err));
	LM_CHECK(s, "open by name: %s", err);
	LM_CHECK(strcmp(s->name, "cornell") == 0 && s->ntris == 32, "name %s", s->name);
	lm_scene_free(s);
	s = lm_scene_open(tmp_path("another.glb"), NULL, err, sizeof(err));
	LM_CHECK(s, "open by path: %s", err);
	lm_scene_free(s);
	s = lm_scene_open("nosuch", lm_test_tmpdir(), err, sizeof(err));
	LM_CHECK(!s, "unknown name opened");
	LM_CHECK(strcmp(err, "unknown scene \"nosuch\" (built-in: another, cornell)") == 0, "message: %s", err);
	char **list = lm_scene_list(lm_test_tmpdir());
	LM_CHECK(list, "listing the folder");
	size_t nlist = 0;
	while (list[nlist])
		nlist++;
	int listed = nlist == 2 && !strcmp(list[0], "another") && !strcmp(list[1], "cornell");
	lm_scene_list_free(list);
	LM_CHECK(listed, "lm_scene_list: %zu names, expected another, cornell", nlist);
	list = lm_scene_list(tmp_path("no-such-folder"));
	LM_CHECK(list && !list[0], "a missing folder lists no scene");
	lm_scene_list_free(list);
	const char *const *lib = lm_scene_library();
	LM_CHECK(lib && lib == lm_scene_library(), "library list not stable");
	for (size_t i = 0; lib[i]; i++) {
		LM_CHECK(!strchr(lib[i], '/') && !strstr(lib[i], ".glb"), "bad name %s", lib[i]);
		if (lib[i + 1])
			LM_CHECK(strcmp(lib[i], lib[i + 1]) < 0, "not sorted");
	}
}

LM_TEST(scene_finish_by_hand)
{
	char err[256] = "";
	struct lm_scene *s = calloc(1, sizeof(*s));
	struct lm_material mat = { { 1, 1, 1, 1 }, -1, 0, 1, { 0, 0, 0 } };
	LM_CHECK(lm_scene_finish(s, err, sizeof(err)) != 0 && strstr(err, "no triangles"), "empty: %s", err);
	float pos[9] = { 0, 0, 0, 2, 0, 0, 0, 2, 0 };
	uint32_t idx[3] = { 0, 1, 2 }, tm[1] = { 0 };
	s->positions = malloc(sizeof(pos));
	memcpy(s->positions, pos, sizeof(pos));
	s->indices = malloc(sizeof(idx));
	memcpy(s->indices, idx, sizeof(idx));
	s->tri_material = malloc(sizeof(tm));
	memcpy(s->tri_material, tm, sizeof(tm));
	s->materials = malloc(sizeof(mat));
	*s->materials = mat;
	s->nmaterials = 1;
	s->nverts = 3;
	s->ntris = 1;
	s->positions[4] = NAN;
	LM_CHECK(lm_scene_finish(s, err, sizeof(err)) != 0 && strstr(err, "non-finite"), "NaN: %s", err);
	s->positions[4] = 0;
	LM_CHECK(lm_scene_finish(s, err, sizeof(err)) == 0, "finish: %s", err);
	float n[3];
	LM_CHECK(near(lm_scene_tri_geometry(s, 0, n), 2, 1e-6f) && near3(n, 0, 0, 1, 1e-6f), "area/normal");
	/* default camera (lm_scene_default_camera): 45 degrees, looking at the
	 * bounds' centre (1, 1, 0) from outside the bounding sphere (radius
	 * sqrt(2)), above and in front */
	float r = 0.5f * lm_scene_diagonal(s), to_c[3], ctr[3] = { 1, 1, 0 };
	for (int k = 0; k < 3; k++)
		to_c[k] = ctr[k] - s->camera.eye[k];
	float dist = sqrtf(lm_dot(to_c, to_c));
	LM_CHECK(near(r, sqrtf(2), 1e-5f) && near(s->camera.yfov, (float)M_PI / 4, 1e-6f), "r %g", r);
	LM_CHECK(dist > r && lm_dot(to_c, s->camera.forward) > 0.9999f * dist &&
		 s->camera.eye[1] > 1 && s->camera.eye[2] > 0, "eye %g %g %g", s->camera.eye[0],
		 s->camera.eye[1], s->camera.eye[2]);
	LM_CHECK(s->nemissive == 0, "emissive");
	s->materials[0].emissive[1] = 1;
	LM_CHECK(lm_scene_finish(s, err, sizeof(err)) == 0 && s->nemissive == 1 && s->emissive_tris[0] == 0,
		 "emissive list");
	lm_scene_free(s);
}
