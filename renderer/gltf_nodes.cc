/* gltf_nodes.cc -- the glTF scene graph (see gltf_local.hh): which nodes
 * are roots, each node's transform composed with its parent's, and what a
 * node carries besides a mesh: a KHR_lights_punctual light (position =
 * the node's world translation, direction = its world -Z axis, colour *
 * intensity) and cameras (perspective and orthographic; the first of the
 * depth-first walk is the scene's).
 *
 * Guarantees: a node index out of range, a hierarchy deeper than 128
 * levels (a cycle) or more than 10 million node instances is an error,
 * never a crash or a hang.
 */
#include "gltf_local.hh"

#include <cmath>
#include <cstdio>

extern "C" {
#include "util.h"
}

namespace lm_gltf {

mat4 mat_identity()
{
	mat4 r{};
	r.m[0] = r.m[5] = r.m[10] = r.m[15] = 1;
	return r;
}

mat4 mat_mul(const mat4 &a, const mat4 &b)
{
	mat4 r{};
	for (int c = 0; c < 4; c++)
		for (int row = 0; row < 4; row++) {
			double s = 0;
			for (int k = 0; k < 4; k++)
				s += a.m[k * 4 + row] * b.m[c * 4 + k];
			r.m[c * 4 + row] = s;
		}
	return r;
}

/* T * R * S from translation t, unit quaternion q (x, y, z, w), scale s. */
static mat4 mat_trs(const double t[3], const double q[4], const double s[3])
{
	mat4 r = mat_identity();
	double x = q[0], y = q[1], z = q[2], w = q[3];
	double rot[9] = { /* column-major */
		1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
		2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
		2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y),
	};
	for (int c = 0; c < 3; c++)
		for (int row = 0; row < 3; row++)
			r.m[c * 4 + row] = rot[c * 3 + row] * s[c];
	r.m[12] = t[0];
	r.m[13] = t[1];
	r.m[14] = t[2];
	return r;
}

mat4 node_local(const tinygltf::Node &n)
{
	if (n.matrix.size() == 16) {
		mat4 r;
		for (int i = 0; i < 16; i++)
			r.m[i] = n.matrix[i];
		return r;
	}
	double t[3] = { 0, 0, 0 }, q[4] = { 0, 0, 0, 1 }, s[3] = { 1, 1, 1 };
	if (n.translation.size() == 3)
		for (int i = 0; i < 3; i++)
			t[i] = n.translation[i];
	if (n.rotation.size() == 4)
		for (int i = 0; i < 4; i++)
			q[i] = n.rotation[i];
	if (n.scale.size() == 3)
		for (int i = 0; i < 3; i++)
			s[i] = n.scale[i];
	double ql = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
	if (ql > 0)
		for (int i = 0; i < 4; i++)
			q[i] /= ql;
	return mat_trs(t, q, s);
}

std::vector<int> scene_roots(const Model &model, const tinygltf::Scene **scene)
{
	int si = model.defaultScene >= 0 ? model.defaultScene : 0;
	*scene = nullptr;
	if ((size_t)si < model.scenes.size()) {
		*scene = &model.scenes[si];
		return (*scene)->nodes;
	}
	std::vector<int> roots;
	std::vector<char> child(model.nodes.size(), 0);
	for (const tinygltf::Node &n : model.nodes)
		for (int c : n.children)
			if (c >= 0 && (size_t)c < child.size())
				child[c] = 1;
	for (size_t i = 0; i < model.nodes.size(); i++)
		if (!child[i])
			roots.push_back((int)i);
	return roots;
}

/* Triangles one instance of mesh mi adds (from its accessors' counts,
 * before anything is read): a list's count / 3, a strip's or fan's
 * count - 2; points and lines none. */
static double mesh_triangles(const Model &m, int mi)
{
	double t = 0;
	if (mi < 0 || (size_t)mi >= m.meshes.size())
		return 0;
	for (const tinygltf::Primitive &p : m.meshes[mi].primitives) {
		int ai = p.indices;
		if (ai < 0) {
			auto it = p.attributes.find("POSITION");
			ai = it == p.attributes.end() ? -1 : it->second;
		}
		if (ai < 0 || (size_t)ai >= m.accessors.size())
			continue;
		double n = (double)m.accessors[ai].count;
		if (p.mode == -1 || p.mode == TINYGLTF_MODE_TRIANGLES)
			t += floor(n / 3);
		else if ((p.mode == TINYGLTF_MODE_TRIANGLE_STRIP || p.mode == TINYGLTF_MODE_TRIANGLE_FAN) &&
			 n >= 3)
			t += n - 2;
	}
	return t;
}

/* What node ni's subtree instances, counted over the graph without
 * expanding it (each node once, memoised): nodes (itself included) and
 * triangles, in doubles (a graph of 40 nodes can instance 2^40).  false
 * for a cycle or a child that does not exist (err set). */
bool loader::subtree_cost(int ni, int depth, std::vector<signed char> &state,
			  std::vector<double> &nodes, std::vector<double> &tris)
{
	if (!node_check(ni, depth))
		return false;
	if (state[ni] == 2)
		return true;
	if (state[ni] == 1) {
		err = fmt("node %d is its own descendant (a cycle in the node hierarchy)", ni);
		return false;
	}
	state[ni] = 1;
	const tinygltf::Node &n = m.nodes[ni];
	double nn = 1, nt = mesh_triangles(m, n.mesh), nm = n.mesh >= 0;
	char content = n.mesh >= 0 || n.camera >= 0 || !n.extensions.empty();
	for (int c : n.children) {
		if (!subtree_cost(c, depth + 1, state, nodes, tris))
			return false;
		nn += nodes[c];
		nt += tris[c];
		nm += mesh_instances[c];
		content |= has_content[c];
	}
	has_content[ni] = content;
	mesh_instances[ni] = nm;
	nodes[ni] = nn;
	tris[ni] = nt;
	state[ni] = 2;
	return true;
}

/* The graph's whole cost before anything is instanced: a node graph that
 * reuses nodes (a DAG) multiplies what it instances with each level, so
 * it is counted first and refused past the node limit or past the
 * triangles that max_bytes holds (LM_SCENE_TRIANGLE_BYTES each while
 * loading). */
bool loader::check_cost(const std::vector<int> &roots)
{
	std::vector<signed char> state(m.nodes.size(), 0);
	std::vector<double> nodes(m.nodes.size(), 0), tris(m.nodes.size(), 0);
	has_content.assign(m.nodes.size(), 0);
	mesh_instances.assign(m.nodes.size(), 0);
	double nn = 0, nt = 0, nm = 0;
	for (int r : roots) {
		if (!subtree_cost(r, 0, state, nodes, tris))
			return false;
		nn += nodes[r];
		nt += tris[r];
		nm += mesh_instances[r];
	}
	visits = 0; /* node_check counted the memoised walk */
	if (nn > LM_SCENE_MAX_INSTANCES) {
		err = fmt("the node hierarchy instances %.4g nodes (nodes listed as children more "
			  "than once are instanced again each time), over the limit of %d million",
			  nn, LM_SCENE_MAX_INSTANCES / 1000000);
		return false;
	}
	double budget = max_bytes ? (double)max_bytes : LM_SCENE_DEFAULT_MAX_BYTES;
	double bytes = nt * LM_SCENE_TRIANGLE_BYTES + nm * 2.0 * sizeof(mesh_run);
	if (bytes > budget) {
		err = fmt("the node hierarchy instances %.4g triangles in %.4g meshes (%.4g nodes), "
			  "about %.4g GB loaded, over the memory budget of %.4g GB%s", nt, nm, nn,
			  bytes / 1e9, budget / 1e9, max_bytes ? " (--memory-budget)" : "");
		return false;
	}
	return true;
}

bool loader::walk(const std::vector<int> &roots)
{
	if (!check_cost(roots))
		return false;
	mat4 id = mat_identity();
	for (int r : roots)
		if (!node(r, id, 0))
			return false;
	return true;
}

bool loader::node_check(int ni, int depth)
{
	if (ni < 0 || (size_t)ni >= m.nodes.size()) {
		err = fmt("node %d does not exist", ni);
		return false;
	}
	if (depth > 128) {
		err = fmt("node hierarchy deeper than 128 levels at node %d (a cycle?)", ni);
		return false;
	}
	if (++visits > LM_SCENE_MAX_INSTANCES) {
		err = "more than 10 million node instances in the hierarchy";
		return false;
	}
	return true;
}

bool loader::node(int ni, const mat4 &parent, int depth)
{
	if (!node_check(ni, depth))
		return false;
	if ((size_t)ni < has_content.size() && !has_content[ni])
		return true; /* nothing below (a DAG of empty nodes is not expanded) */
	const tinygltf::Node &n = m.nodes[ni];
	mat4 world = mat_mul(parent, node_local(n));
	if (!node_mesh(ni, n, world) || !node_light(ni, n, world))
		return false;
	node_camera(ni, n, world);
	for (int child : n.children)
		if (!node(child, world, depth + 1))
			return false;
	return true;
}

bool loader::node_mesh(int ni, const tinygltf::Node &n, const mat4 &world)
{
	if (n.mesh < 0)
		return true;
	if ((size_t)n.mesh >= m.meshes.size()) {
		err = fmt("node %d names mesh %d, which does not exist", ni, n.mesh);
		return false;
	}
	const tinygltf::Mesh &mesh = m.meshes[n.mesh];
	std::vector<float> w;
	if (!node_weights(ni, &w))
		return false;
	cur_skin = -1;
	if (n.skin >= 0) {
		if ((size_t)n.skin >= m.skins.size()) {
			err = fmt("node %d names skin %d, which does not exist", ni, n.skin);
			return false;
		}
		if (!m.skins[n.skin].joints.empty())
			cur_skin = n.skin;
	}
	/* a skinned mesh is emitted in mesh space: its joints place it
	 * (gltf_anim.cc poses it), not the node */
	const mat4 place = cur_skin >= 0 ? mat_identity() : world;
	mesh_run r{};
	r.node = ni;
	r.vfirst = pos.size() / 3;
	r.world = place;
	r.ntargets = (int)w.size();
	r.dpos.resize(w.size());
	r.dnrm.resize(w.size());
	r.dtan.resize(w.size());
	r.skin = cur_skin;
	any_skin = any_skin || cur_skin >= 0;
	runs.push_back(std::move(r));
	for (size_t pi = 0; pi < mesh.primitives.size(); pi++)
		if (!primitive(mesh, pi, place, w)) {
			cur_skin = -1;
			return false;
		}
	runs.back().vcount = pos.size() / 3 - runs.back().vfirst;
	if (!runs.back().vcount) /* nothing to move: a DAG instancing an empty mesh */
		runs.pop_back();  /* millions of times keeps no record of each */
	cur_skin = -1;
	return true;
}

/* The light of a KHR_lights_punctual entry placed by a node's world
 * transform w; false for an unknown type or a non-finite result (the
 * light is then left out). */
static bool light_from(const tinygltf::Light &gl, const double *w, lm_light *out)
{
	lm_light l{};
	float col[3] = { 1, 1, 1 };
	if (gl.color.size() == 3)
		for (int i = 0; i < 3; i++)
			col[i] = (float)gl.color[i];
	for (int i = 0; i < 3; i++) {
		l.color[i] = col[i] * (float)gl.intensity;
		l.position[i] = (float)w[12 + i];
		l.direction[i] = (float)-w[8 + i];
	}
	lm_normalize(l.direction);
	if (gl.type == "point") {
		l.type = LM_LIGHT_POINT;
	} else if (gl.type == "spot") {
		l.type = LM_LIGHT_SPOT;
		l.inner_cone = (float)gl.spot.innerConeAngle;
		l.outer_cone = (float)gl.spot.outerConeAngle;
	} else if (gl.type == "directional") {
		l.type = LM_LIGHT_DIRECTIONAL;
	} else {
		return false;
	}
	for (int i = 0; i < 3; i++)
		if (!std::isfinite(l.color[i]) || !std::isfinite(l.position[i]) ||
		    !std::isfinite(l.direction[i]))
			return false;
	*out = l;
	return true;
}

bool loader::node_light(int ni, const tinygltf::Node &n, const mat4 &world)
{
	if (n.extensions.empty()) /* the common case, without a string built per instance */
		return true;
	auto lit = n.extensions.find("KHR_lights_punctual");
	if (lit == n.extensions.end() || !lit->second.IsObject() || !lit->second.Has("light"))
		return true;
	const tinygltf::Value &li = lit->second.Get("light");
	int k = li.IsNumber() ? li.GetNumberAsInt() : -1;
	if (k < 0 || (size_t)k >= m.lights.size()) {
		err = fmt("node %d names light %d, which does not exist", ni, k);
		return false;
	}
	lm_light l;
	if (light_from(m.lights[k], world.m, &l)) {
		light_nodes.emplace_back((int)lights.size(), ni);
		lights.push_back(l);
	}
	return true;
}

/* A camera node: eye at the node's world translation, looking down its
 * world -Z with its world Y made orthogonal as up; perspective (yfov, a
 * bad one 45 degrees) or orthographic (ymag, xmag; a non-positive or
 * non-finite ymag leaves the camera out).  The first one met is the
 * scene's camera; past LM_MAX_CAMERAS instances (a DAG that instances a
 * camera node millions of times) the rest are left out. */
void loader::node_camera(int ni, const tinygltf::Node &n, const mat4 &world)
{
	if (n.camera < 0 || (size_t)n.camera >= m.cameras.size() || cameras.size() >= LM_MAX_CAMERAS)
		return;
	const tinygltf::Camera &gc = m.cameras[n.camera];
	if (gc.type != "perspective" && gc.type != "orthographic")
		return;
	const double *w = world.m;
	lm_camera c{};
	for (int i = 0; i < 3; i++) {
		c.eye[i] = (float)w[12 + i];
		c.forward[i] = (float)-w[8 + i];
		c.up[i] = (float)w[4 + i];
	}
	lm_normalize(c.forward);
	float d = lm_dot(c.up, c.forward);
	for (int i = 0; i < 3; i++)
		c.up[i] -= d * c.forward[i];
	lm_normalize(c.up);
	if (gc.type == "orthographic") {
		c.ortho = 1;
		c.xmag = (float)std::fabs(gc.orthographic.xmag);
		c.ymag = (float)std::fabs(gc.orthographic.ymag);
		c.yfov = 0.785398f;
		if (!(c.ymag > 0) || !std::isfinite(c.ymag))
			return;
	} else {
		c.yfov = (float)gc.perspective.yfov;
		if (!(c.yfov > 0 && c.yfov < 3.1f))
			c.yfov = 0.785398f;
	}
	snprintf(c.name, sizeof(c.name), "%s", !gc.name.empty() ? gc.name.c_str() : n.name.c_str());
	bool ok = std::isfinite(lm_dot(c.forward, c.forward)) && std::isfinite(lm_dot(c.up, c.up)) &&
		  std::isfinite(lm_dot(c.eye, c.eye)) && lm_dot(c.up, c.up) > 0.5f;
	if (!ok)
		return;
	if (!has_camera) {
		camera = c;
		has_camera = true;
		camera_node = ni;
	}
	cameras.push_back(c);
	camera_nodes.push_back(ni);
}

} /* namespace lm_gltf */
