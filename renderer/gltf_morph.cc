/* gltf_morph.cc -- glTF morph targets and what the animation keeps of
 * each vertex (see gltf_local.hh; the primitives they belong to:
 * gltf_mesh.cc, which calls in here and is never called back).
 *
 * Morph targets: every primitive of a mesh has the same number (at most
 * 256); a target's POSITION, NORMAL and TANGENT deltas (VEC3, one per
 * vertex; a tangent's w is not morphed) are read, other attributes
 * ignored.  A node's weights are node.weights, else mesh.weights, else
 * zeros.  For the animation, the node's run keeps each vertex's mesh-space rest position, normal and
 * tangent, each target's deltas and, for a skinned node, the vertex's
 * joints and weights.  A primitive without NORMAL gets flat normals of
 * the shape under the default weights; they do not follow animated
 * weights.
 */
#include "gltf_local.hh"

#include <cmath>
#include <cstring>

extern "C" {
#include "util.h"
}

namespace lm_gltf {

/* Each morph target's POSITION, NORMAL and TANGENT deltas (target_delta);
 * the other attributes a target may carry (TEXCOORD_n, COLOR_n) are
 * ignored.  A primitive without NORMAL drops its NORMAL deltas (flat
 * normals are made), one without TANGENT its TANGENT deltas (tangents
 * are generated from the uvs, as the unmorphed ones are). */
bool loader::prim_targets(const tinygltf::Primitive &p, prim &q)
{
	q.tpos.assign(p.targets.size(), {});
	q.tnrm.assign(p.targets.size(), {});
	q.ttan.assign(p.targets.size(), {});
	for (size_t k = 0; k < p.targets.size(); k++) {
		std::string where = fmt("%s morph target %zu", q.where.c_str(), k);
		for (const auto &att : p.targets[k]) {
			const std::string &a = att.first;
			std::vector<float> *d = a == "POSITION" ? &q.tpos[k] : a == "NORMAL" ? &q.tnrm[k]
						: a == "TANGENT" ? &q.ttan[k] : nullptr;
			if (d && !target_delta(att.second, a.c_str(), where, q.vp.count, d))
				return false;
		}
		if (!q.has_n)
			q.tnrm[k].clear();
		if (!q.has_tan)
			q.ttan[k].clear();
	}
	return true;
}

/* One target's deltas of attribute what (POSITION, NORMAL, TANGENT): VEC3
 * (TANGENT's w, the handedness, is not displaced: the spec's "Morph
 * Targets"), nv of them (one per vertex), finite; sparse accepted.
 * NORMAL and TANGENT deltas are float or, with KHR_mesh_quantization,
 * normalised byte or short; POSITION deltas any type read_floats maps
 * (KHR_mesh_quantization also allows integer ones). */
bool loader::target_delta(int ai, const char *what, const std::string &where, size_t nv,
			  std::vector<float> *d)
{
	if (!read_floats(ai, 3, what, where, d))
		return false;
	const tinygltf::Accessor &acc = m.accessors[ai];
	int ct = acc.componentType;
	bool quantized = acc.normalized && (ct == TINYGLTF_COMPONENT_TYPE_BYTE ||
					    ct == TINYGLTF_COMPONENT_TYPE_SHORT);
	if (strcmp(what, "POSITION") && ct != TINYGLTF_COMPONENT_TYPE_FLOAT && !quantized) {
		err = fmt("%s: %s accessor %d has component type %d%s (a %s delta must be float, or "
			  "normalised byte or short with KHR_mesh_quantization)", where.c_str(), what,
			  ai, ct, acc.normalized ? ", normalised" : "", what);
		return false;
	}
	if (d->size() != nv * 3) {
		err = fmt("%s: %s has %zu elements, the primitive %zu vertices", where.c_str(), what,
			  d->size() / 3, nv);
		return false;
	}
	for (size_t i = 0; i < d->size(); i++)
		if (!std::isfinite((*d)[i])) {
			err = fmt("%s: %s delta of vertex %zu is not finite", where.c_str(), what, i / 3);
			return false;
		}
	return true;
}

/* Vertex src's rest (unweighted) mesh-space position, normal, tangent and
 * target deltas onto the node's run (gltf_anim.cc hands them to anim.c). */
void loader::morph_record(const prim &q, size_t src)
{
	mesh_run &r = runs.back();
	for (int c = 0; c < 3; c++) {
		r.mpos.push_back(view_get(q.vp, src, c));
		r.mnrm.push_back(q.has_n ? view_get(q.vn, src, c) : 0.0f);
	}
	for (int c = 0; c < 4; c++) /* TANGENT as the file has it, w 0 without */
		r.mtan.push_back(!q.has_tan ? 0.0f : c < 3 ? view_get(q.vtan, src, c)
					    : view_get(q.vtan, src, 3) < 0 ? -1.0f : 1.0f);
	r.any_mtan = r.any_mtan || q.has_tan;
	for (size_t k = 0; k < q.tpos.size(); k++) {
		for (int c = 0; c < 3; c++) {
			r.dpos[k].push_back(q.tpos[k].empty() ? 0.0f : q.tpos[k][3 * src + c]);
			r.dnrm[k].push_back(q.tnrm[k].empty() ? 0.0f : q.tnrm[k][3 * src + c]);
			r.dtan[k].push_back(q.ttan[k].empty() ? 0.0f : q.ttan[k][3 * src + c]);
		}
		r.any_dnrm = r.any_dnrm || !q.tnrm[k].empty();
		r.any_dtan = r.any_dtan || !q.ttan[k].empty();
	}
	if (r.skin >= 0)
		skin_record(q, src);
}

/* Vertex src's joints and weights onto the skinned run: the sets' four
 * pairs each (zeros after the last set), the weights scaled to sum to 1
 * (quantised weights sum to 1 only nearly), a zero weight's joint 0. */
void loader::skin_record(const prim &q, size_t src)
{
	mesh_run &r = runs.back();
	uint32_t j[LM_ANIM_INFLUENCES] = { 0 };
	float w[LM_ANIM_INFLUENCES] = { 0 }, sum = 0;
	for (int set = 0; set < q.nsets; set++)
		for (int c = 0; c < 4; c++) {
			float wt = view_get(q.vw[set], src, c);
			if (wt > 0) {
				j[4 * set + c] = (uint32_t)view_get(q.vj[set], src, c);
				w[4 * set + c] = wt;
				sum += wt;
			}
		}
	for (int k = 0; k < LM_ANIM_INFLUENCES; k++) {
		r.sj.push_back(j[k]);
		r.sw.push_back(sum > 0 ? w[k] / sum : 0.0f);
	}
}

/* A primitive without NORMAL: its flat world normals (of the shape under
 * the default weights) back to mesh space (n_mesh ~ M^T n_world) as the
 * run's rest normals; they do not follow the weights. */
void loader::morph_flat_normals(size_t base, size_t nv, const mat4 &world)
{
	mesh_run &r = runs.back();
	const double *w = world.m;
	for (size_t i = 0; i < nv; i++) {
		const float *n = &nrm[(base + i) * 3];
		float *o = &r.mnrm[(base - r.vfirst + i) * 3];
		for (int k = 0; k < 3; k++)
			o[k] = (float)(w[4 * k] * n[0] + w[4 * k + 1] * n[1] + w[4 * k + 2] * n[2]);
		lm_normalize(o);
	}
}

/* The number of morph targets of mesh mi: the same in every primitive
 * (the spec's rule), at most 256. */
bool loader::mesh_targets(int mi, int *n)
{
	const tinygltf::Mesh &mesh = m.meshes[mi];
	*n = 0;
	for (size_t pi = 0; pi < mesh.primitives.size(); pi++) {
		size_t t = mesh.primitives[pi].targets.size();
		if (t > 256) {
			err = fmt("mesh \"%s\" primitive %zu has %zu morph targets (at most 256 are supported)",
				  mesh.name.c_str(), pi, t);
			return false;
		}
		if (pi && t != (size_t)*n) {
			err = fmt("mesh \"%s\": primitive %zu has %zu morph targets, primitive 0 has %d "
				  "(all primitives must have the same number)", mesh.name.c_str(), pi, t, *n);
			return false;
		}
		*n = (int)t;
	}
	return true;
}

bool loader::node_weights(int ni, std::vector<float> *w)
{
	const tinygltf::Node &n = m.nodes[ni];
	w->clear();
	int nt = 0;
	if (n.mesh < 0 || (size_t)n.mesh >= m.meshes.size())
		return true;
	if (!mesh_targets(n.mesh, &nt))
		return false;
	const tinygltf::Mesh &mesh = m.meshes[n.mesh];
	const std::vector<double> &src = n.weights.empty() ? mesh.weights : n.weights;
	if (!src.empty() && src.size() != (size_t)nt) {
		err = n.weights.empty()
			      ? fmt("mesh \"%s\": \"weights\" holds %zu numbers but the mesh has %d morph "
				    "targets", mesh.name.c_str(), src.size(), nt)
			      : fmt("node %d: \"weights\" holds %zu numbers but its mesh \"%s\" has %d "
				    "morph targets", ni, src.size(), mesh.name.c_str(), nt);
		return false;
	}
	w->assign((size_t)nt, 0.0f);
	for (size_t k = 0; k < src.size(); k++) {
		(*w)[k] = (float)src[k];
		if (!std::isfinite((*w)[k])) {
			err = fmt("node %d: morph weight %zu is not finite", ni, k);
			return false;
		}
	}
	return true;
}

} /* namespace lm_gltf */
