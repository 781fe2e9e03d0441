/* gltf_mesh.cc -- glTF primitives (see gltf_local.hh; the accessors they
 * read: gltf_access.cc).
 *
 * Every index is below the vertex count and every position
 * finite.  TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN primitives (indexed
 * with uint8/16/32 or not) are taken, strips and fans expanded to the
 * triangles the spec lists (expand_mode); POINTS and the line modes are
 * skipped (counted in skipped_prims, their modes in skipped_modes, for
 * the scene's note).  Positions go
 * to world space, normals by the inverse transpose; a mirroring transform
 * flips the winding so that the front face stays the front face.  Without
 * NORMAL every triangle gets its own three vertices, with flat normals.
 * Texture coordinates: TEXCOORD_0 and TEXCOORD_1 (float or normalised
 * integers, VEC2), the two sets a material's textures may name; COLOR_0
 * (VEC3 or VEC4, float or normalised unsigned byte/short) multiplies the
 * base colour; TANGENT (float VEC4), morphed by its targets' deltas under
 * the default weights, goes to world space by the world matrix, its sign
 * flipped by a mirroring one.  A primitive without them
 * gets zeros (uv), white (colour) or a zero tangent (generated later from
 * the uvs, scene.c).
 *
 * Morph targets (read in gltf_morph.cc, which also keeps what the
 * animation needs of each vertex): the flattened scene is the mesh under
 * the node's weights (node.weights, else mesh.weights, else zeros).
 */
#include "gltf_local.hh"

#include <algorithm>
#include <cmath>
#include <cstring>

extern "C" {
#include "util.h"
}

namespace lm_gltf {

/* A primitive's world matrix w, its normal matrix nm, and whether it
 * mirrors (negative determinant). */
struct xform {
	const double *w;
	double nm[9];
	bool flip;
};

/* Inverse transpose of the upper 3x3 (as a column-major 3x3), up to a
 * positive factor; returns the determinant. */
static double normal_matrix(const mat4 &a, double out[9])
{
	const double *m = a.m;
	/* element (row r, col c) = m[c*4 + r] */
#define A(r, c) m[(c) * 4 + (r)]
	double cof[3][3];
	for (int r = 0; r < 3; r++)
		for (int c = 0; c < 3; c++) {
			int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
			cof[r][c] = A(r1, c1) * A(r2, c2) - A(r1, c2) * A(r2, c1);
		}
	double det = A(0, 0) * cof[0][0] + A(0, 1) * cof[0][1] + A(0, 2) * cof[0][2];
#undef A
	/* inverse = cof^T / det, so inverse transpose = cof / det: keep the sign. */
	double sg = det < 0 ? -1.0 : 1.0;
	for (int r = 0; r < 3; r++)
		for (int c = 0; c < 3; c++)
			out[c * 3 + r] = cof[r][c] * sg;
	return det;
}

/* The component types an attribute may have, with KHR_mesh_quantization
 * (its table; the core spec's float, and for TEXCOORD normalised unsigned
 * byte and short, are among them):
 *   POSITION  float; (unsigned) byte or short, normalised or not;
 *   NORMAL    float; byte or short, normalised;
 *   TEXCOORD  float; (unsigned) byte or short, normalised or not.
 * view_get maps normalised integers to [0, 1] or [-1, 1] and reads the
 * others as the integers they are (the node's transform scales them). */
static bool quantized_ok(const view &v, bool signed_normalized_only)
{
	switch (v.ctype) {
	case TINYGLTF_COMPONENT_TYPE_FLOAT:
		return true;
	case TINYGLTF_COMPONENT_TYPE_BYTE:
	case TINYGLTF_COMPONENT_TYPE_SHORT:
		return !signed_normalized_only || v.normalized;
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
		return !signed_normalized_only;
	default:
		return false;
	}
}

/* POSITION (VEC3), NORMAL (VEC3) and the texture coordinates (VEC2) of
 * the material's base colour texture, in the types quantized_ok allows,
 * the last two optional and with one element per vertex; the material
 * must exist.  A skinned node's primitive (skin >= 0) also reads
 * JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1 (prim_skin). */
bool loader::prim_attributes(const tinygltf::Primitive &p, prim &q)
{
	const std::string &where = q.where;
	if (!get_view(p.attributes.find("POSITION")->second, "POSITION", where, &q.vp))
		return false;
	if (q.vp.ncomp != 3 || !quantized_ok(q.vp, false)) {
		err = where + ": POSITION must be VEC3 of float, or of (unsigned) byte or short "
			      "(KHR_mesh_quantization)";
		return false;
	}
	auto nit = p.attributes.find("NORMAL");
	if (nit != p.attributes.end()) {
		if (!get_view(nit->second, "NORMAL", where, &q.vn))
			return false;
		if (q.vn.ncomp != 3 || !quantized_ok(q.vn, true) || q.vn.count < q.vp.count) {
			err = where + ": NORMAL must be VEC3 of float or of normalised byte or short "
				      "(KHR_mesh_quantization), one element per vertex";
			return false;
		}
		q.has_n = true;
	}
	q.mat = p.material;
	if (q.mat >= (int)m.materials.size()) {
		err = fmt("%s: material %d does not exist", where.c_str(), q.mat);
		return false;
	}
	if (!prim_material_attributes(p, q))
		return false;
	auto tit = p.attributes.find("TEXCOORD_0");
	if (tit != p.attributes.end()) {
		if (!get_view(tit->second, "TEXCOORD", where, &q.vt))
			return false;
		if (q.vt.ncomp != 2 || !quantized_ok(q.vt, false) || q.vt.count < q.vp.count) {
			err = where + ": TEXCOORD must be VEC2 of float or of (unsigned) byte or short "
				      "(KHR_mesh_quantization), one element per vertex";
			return false;
		}
		q.has_t = true;
	}
	return prim_skin(p, q);
}

/* A skinned primitive's JOINTS_n (VEC4 unsigned byte or short, each below
 * the skin's joint count) and WEIGHTS_n (VEC4 float or normalised
 * unsigned byte or short), n = 0 and 1 where present; a set without its
 * partner is refused.  A primitive of a skinned node without JOINTS_0 is
 * not skinned (its vertices follow the node). */
bool loader::prim_skin(const tinygltf::Primitive &p, prim &q)
{
	if (cur_skin < 0)
		return true;
	size_t nj = m.skins[cur_skin].joints.size();
	for (int set = 0; set < 2; set++) {
		auto jit = p.attributes.find(fmt("JOINTS_%d", set));
		auto wit = p.attributes.find(fmt("WEIGHTS_%d", set));
		if (jit == p.attributes.end() && wit == p.attributes.end())
			break;
		if (jit == p.attributes.end() || wit == p.attributes.end()) {
			err = fmt("%s: JOINTS_%d and WEIGHTS_%d must come together", q.where.c_str(), set,
				  set);
			return false;
		}
		view &vj = q.vj[set], &vw = q.vw[set];
		if (!get_view(jit->second, "JOINTS", q.where, &vj) ||
		    !get_view(wit->second, "WEIGHTS", q.where, &vw))
			return false;
		bool jok = vj.ncomp == 4 && (vj.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
					     vj.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
		bool wok = vw.ncomp == 4 && (vw.ctype == TINYGLTF_COMPONENT_TYPE_FLOAT ||
					     ((vw.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
					       vw.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) &&
					      vw.normalized));
		if (!jok || !wok || vj.count < q.vp.count || vw.count < q.vp.count) {
			err = fmt("%s: JOINTS_%d must be VEC4 unsigned byte or short and WEIGHTS_%d VEC4 "
				  "float or normalised unsigned byte or short, one element per vertex",
				  q.where.c_str(), set, set);
			return false;
		}
		for (size_t i = 0; i < q.vp.count; i++)
			for (int c = 0; c < 4; c++) {
				float j = view_get(vj, i, c), w = view_get(vw, i, c);
				if (!std::isfinite(w) || w < 0) {
					err = fmt("%s: WEIGHTS_%d of vertex %zu is negative or not finite",
						  q.where.c_str(), set, i);
					return false;
				}
				if (w > 0 && j >= (float)nj) {
					err = fmt("%s: JOINTS_%d of vertex %zu names joint %g, but skin %d has "
						  "%zu joints", q.where.c_str(), set, i, (double)j, cur_skin, nj);
					return false;
				}
			}
		q.nsets = set + 1;
	}
	return true;
}

/* TEXCOORD_1, COLOR_0 and TANGENT, each optional, one element per vertex. */
bool loader::prim_material_attributes(const tinygltf::Primitive &p, prim &q)
{
	const std::string &where = q.where;
	auto it = p.attributes.find("TEXCOORD_1");
	if (it != p.attributes.end()) {
		if (!get_view(it->second, "TEXCOORD_1", where, &q.vt1))
			return false;
		if (q.vt1.ncomp != 2 || q.vt1.count < q.vp.count) {
			err = where + ": TEXCOORD_1 must be VEC2 with one element per vertex";
			return false;
		}
		q.has_t1 = any_uv1 = true;
	}
	it = p.attributes.find("COLOR_0");
	if (it != p.attributes.end()) {
		if (!get_view(it->second, "COLOR_0", where, &q.vc))
			return false;
		bool type_ok = q.vc.ctype == TINYGLTF_COMPONENT_TYPE_FLOAT ||
			       (q.vc.normalized && (q.vc.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
						    q.vc.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT));
		if ((q.vc.ncomp != 3 && q.vc.ncomp != 4) || !type_ok || q.vc.count < q.vp.count) {
			err = where + ": COLOR_0 must be VEC3 or VEC4, float or normalized unsigned "
				      "byte/short, with one element per vertex";
			return false;
		}
		q.has_c = any_color = true;
	}
	it = p.attributes.find("TANGENT");
	if (it != p.attributes.end()) {
		if (!get_view(it->second, "TANGENT", where, &q.vtan))
			return false;
		if (q.vtan.ncomp != 4 || q.vtan.ctype != TINYGLTF_COMPONENT_TYPE_FLOAT ||
		    q.vtan.count < q.vp.count) {
			err = where + ": TANGENT must be float VEC4 with one element per vertex";
			return false;
		}
		q.has_tan = any_tangent = true;
	}
	return true;
}

/* Vertex src's TEXCOORD_1, COLOR_0 and TANGENT to scene vertex dst: the
 * tangent's xyz under the node's default weights (its targets' TANGENT
 * deltas), turned by the world matrix and normalised, its w the file's
 * sign (flipped by a mirroring matrix). */
void loader::put_material_vertex(const prim &q, const xform &x, size_t dst, size_t src)
{
	for (int c = 0; c < 2; c++)
		uv1[dst * 2 + c] = q.has_t1 ? view_get(q.vt1, src, c) : 0.0f;
	for (int c = 0; c < 4; c++)
		col[dst * 4 + c] = !q.has_c ? 1.0f : c < q.vc.ncomp ? view_get(q.vc, src, c) : 1.0f;
	float *t = &tan[dst * 4];
	t[0] = t[1] = t[2] = t[3] = 0.0f;
	if (!q.has_tan)
		return;
	const double *w = x.w;
	double mt[3], o[3], l2 = 0;
	for (int c = 0; c < 3; c++)
		mt[c] = view_get(q.vtan, src, c);
	for (size_t k = 0; k < q.ttan.size(); k++)
		for (int c = 0; c < 3 && !q.ttan[k].empty(); c++)
			mt[c] += (*q.weights)[k] * q.ttan[k][3 * src + c];
	for (int r = 0; r < 3; r++) {
		o[r] = w[r] * mt[0] + w[4 + r] * mt[1] + w[8 + r] * mt[2];
		l2 += o[r] * o[r];
	}
	double l = std::sqrt(l2);
	if (!(l > 0) || !std::isfinite(l))
		return; /* left zero: generated from the uvs */
	for (int r = 0; r < 3; r++)
		t[r] = (float)(o[r] / l);
	float sg = view_get(q.vtan, src, 3) < 0 ? -1.0f : 1.0f;
	t[3] = x.flip ? -sg : sg;
}

bool loader::prim_positions(const prim &q)
{
	for (size_t i = 0; i < q.vp.count; i++)
		for (int c = 0; c < 3; c++)
			if (!std::isfinite(view_get(q.vp, i, c))) {
				err = fmt("%s: vertex %zu has a non-finite position (NaN or Inf)",
					  q.where.c_str(), i);
				return false;
			}
	return true;
}

/* The primitive's vertex numbers as listed: the index accessor (unsigned
 * scalars, each below the vertex count) or 0, 1, 2, ... */
bool loader::prim_listed(const tinygltf::Primitive &p, const prim &q, std::vector<uint32_t> *out)
{
	size_t nv = q.vp.count;
	if (p.indices < 0) {
		out->resize(nv);
		for (size_t i = 0; i < nv; i++)
			(*out)[i] = (uint32_t)i;
		return true;
	}
	view vi;
	if (!get_view(p.indices, "index", q.where, &vi))
		return false;
	if (vi.ncomp != 1 || (vi.ctype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
			      vi.ctype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
			      vi.ctype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)) {
		err = q.where + ": indices must be unsigned byte, short or int scalars";
		return false;
	}
	out->resize(vi.count);
	for (size_t i = 0; i < vi.count; i++) {
		uint32_t k = view_index(vi, i);
		if (k >= nv) {
			err = fmt("%s: index %u out of range (vertex count %zu) at position %zu",
				  q.where.c_str(), k, nv, i);
			return false;
		}
		(*out)[i] = k;
	}
	return true;
}

/* The triangles' vertex numbers from the listed ones, by the mode, with
 * the spec's winding ("Meshes", primitive modes):
 *   TRIANGLES       (v[3i], v[3i+1], v[3i+2]), a trailing partial
 *                   triangle dropped;
 *   TRIANGLE_STRIP  triangle i = (v[i], v[i + 1 + i%2], v[i + 2 - i%2]),
 *                   i = 0 .. n-3 (every other one reversed, so all face
 *                   one way);
 *   TRIANGLE_FAN    triangle i = (v[i + 1], v[i + 2], v[0]), i = 0 .. n-3.
 * A triangle of a strip or fan with two equal vertices (a strip's
 * restart) has no area: it is kept, as any degenerate triangle is. */
static void expand_mode(int mode, const std::vector<uint32_t> &v, std::vector<uint32_t> *out)
{
	size_t n = v.size();
	out->clear();
	if (mode == TINYGLTF_MODE_TRIANGLE_STRIP || mode == TINYGLTF_MODE_TRIANGLE_FAN) {
		if (n < 3)
			return;
		out->reserve(3 * (n - 2));
		for (size_t i = 0; i + 2 < n; i++) {
			bool strip = mode == TINYGLTF_MODE_TRIANGLE_STRIP;
			size_t a = strip ? i : i + 1, b = strip ? i + 1 + i % 2 : i + 2,
			       c = strip ? i + 2 - i % 2 : 0;
			out->push_back(v[a]);
			out->push_back(v[b]);
			out->push_back(v[c]);
		}
		return;
	}
	out->assign(v.begin(), v.begin() + (long)(n / 3 * 3));
}

bool loader::prim_corners(const tinygltf::Primitive &p, prim &q)
{
	std::vector<uint32_t> listed;
	if (!prim_listed(p, q, &listed))
		return false;
	expand_mode(p.mode == -1 ? TINYGLTF_MODE_TRIANGLES : p.mode, listed, &q.corners);
	return true;
}

/* The scene material of a glTF material index; -1 (none) takes the default
 * material, appended after the glTF ones. */
int loader::material_slot(int mat)
{
	if (mat >= 0)
		return mat;
	if (default_material < 0)
		default_material = (int)m.materials.size();
	return default_material;
}

/* Vertex src of the primitive to scene vertex dst, in world space. */
void loader::put_vertex(const prim &q, const xform &x, size_t dst, size_t src)
{
	const double *w = x.w;
	double mp[3], mn[3] = { 0, 0, 0 };
	for (int c = 0; c < 3; c++) {
		mp[c] = view_get(q.vp, src, c);
		mn[c] = q.has_n ? view_get(q.vn, src, c) : 0.0;
	}
	for (size_t k = 0; k < q.tpos.size(); k++) { /* the node's default weights */
		double wk = (*q.weights)[k];
		for (int c = 0; c < 3 && wk != 0; c++) {
			mp[c] += q.tpos[k].empty() ? 0.0 : wk * q.tpos[k][3 * src + c];
			mn[c] += q.tnrm[k].empty() ? 0.0 : wk * q.tnrm[k][3 * src + c];
		}
	}
	double px = mp[0], py = mp[1], pz = mp[2];
	for (int r = 0; r < 3; r++)
		pos[dst * 3 + r] = (float)(w[r] * px + w[4 + r] * py + w[8 + r] * pz + w[12 + r]);
	if (q.record)
		morph_record(q, src);
	put_material_vertex(q, x, dst, src);
	if (q.has_t) {
		uv[dst * 2] = view_get(q.vt, src, 0);
		uv[dst * 2 + 1] = view_get(q.vt, src, 1);
	} else {
		uv[dst * 2] = uv[dst * 2 + 1] = 0;
	}
	if (!q.has_n)
		return;
	const double *nm = x.nm;
	double a = mn[0], b = mn[1], c = mn[2];
	double o[3], l2 = 0;
	for (int r = 0; r < 3; r++) {
		o[r] = nm[r] * a + nm[3 + r] * b + nm[6 + r] * c;
		l2 += o[r] * o[r];
	}
	double l = std::sqrt(l2);
	for (int r = 0; r < 3; r++)
		nrm[dst * 3 + r] = (l > 0 && std::isfinite(l)) ? (float)(o[r] / l) : 0.0f;
}

/* Appends the primitive's vertices, triangles and their material. */
bool loader::emit(const prim &q, const mat4 &world)
{
	int lm_mat = material_slot(q.mat);
	xform x;
	x.w = world.m;
	x.flip = normal_matrix(world, x.nm) < 0;
	size_t base = pos.size() / 3;
	size_t out_nv = q.has_n ? q.vp.count : q.corners.size();
	if (base + out_nv > UINT32_MAX) {
		err = "too many vertices (more than 2^32)";
		return false;
	}
	pos.resize((base + out_nv) * 3);
	nrm.resize((base + out_nv) * 3);
	uv.resize((base + out_nv) * 2);
	uv1.resize((base + out_nv) * 2);
	col.resize((base + out_nv) * 4);
	tan.resize((base + out_nv) * 4);
	size_t ntri = q.corners.size() / 3, ibase = idx.size();
	idx.resize(ibase + q.corners.size());
	trimat.resize(trimat.size() + ntri, (uint32_t)lm_mat);
	const uint32_t *k = q.corners.data();
	uint32_t *out = &idx[ibase];
	if (q.has_n) {
		for (size_t i = 0; i < out_nv; i++)
			put_vertex(q, x, base + i, i);
		for (size_t t = 0; t < ntri; t++) {
			out[3 * t] = (uint32_t)base + k[3 * t];
			out[3 * t + 1] = (uint32_t)base + k[3 * t + (x.flip ? 2 : 1)];
			out[3 * t + 2] = (uint32_t)base + k[3 * t + (x.flip ? 1 : 2)];
		}
	} else {
		for (size_t t = 0; t < ntri; t++) {
			size_t d = base + 3 * t;
			put_vertex(q, x, d, k[3 * t]);
			put_vertex(q, x, d + 1, k[3 * t + (x.flip ? 2 : 1)]);
			put_vertex(q, x, d + 2, k[3 * t + (x.flip ? 1 : 2)]);
			for (int c = 0; c < 3; c++)
				out[3 * t + c] = (uint32_t)(d + c);
		}
	}
	flat_normals(base, out_nv, ibase, ntri, q.has_n);
	if (q.record && !q.has_n)
		morph_flat_normals(base, out_nv, world);
	return true;
}

/* Vertices [base, base + nv) without a normal (no NORMAL, or a zero one)
 * get the area-weighted sum of their faces' normals in world space, or +Z
 * where that sum is zero. */
void loader::flat_normals(size_t base, size_t nv, size_t ibase, size_t ntri, bool has_n)
{
	std::vector<char> bad(nv, 0);
	bool any_bad = false;
	for (size_t i = 0; i < nv; i++) {
		float *n = &nrm[(base + i) * 3];
		if (!has_n || (n[0] == 0 && n[1] == 0 && n[2] == 0)) {
			bad[i] = 1;
			any_bad = true;
			n[0] = n[1] = n[2] = 0;
		}
	}
	if (!any_bad)
		return;
	for (size_t t = 0; t < ntri; t++) {
		const uint32_t *tri = &idx[ibase + 3 * t];
		const float *p0 = &pos[tri[0] * 3], *p1 = &pos[tri[1] * 3], *p2 = &pos[tri[2] * 3];
		float e1[3] = { p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2] };
		float e2[3] = { p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2] };
		float fn[3];
		lm_cross(e1, e2, fn);
		for (int k = 0; k < 3; k++)
			if (bad[tri[k] - base])
				for (int r = 0; r < 3; r++)
					nrm[tri[k] * 3 + r] += fn[r];
	}
	for (size_t i = 0; i < nv; i++) {
		if (!bad[i])
			continue;
		float *n = &nrm[(base + i) * 3];
		float l = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
		if (l > 0 && std::isfinite(l)) {
			n[0] /= l;
			n[1] /= l;
			n[2] /= l;
		} else {
			n[0] = n[1] = 0;
			n[2] = 1;
		}
	}
}

/* A TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN primitive with positions is
 * read, checked and appended; any other (POINTS, LINES, LINE_LOOP,
 * LINE_STRIP, no POSITION, no whole triangle) is skipped and counted. */
bool loader::primitive(const tinygltf::Mesh &mesh, size_t pi, const mat4 &world,
		       const std::vector<float> &weights)
{
	const tinygltf::Primitive &p = mesh.primitives[pi];
	bool tri_mode = p.mode == -1 || p.mode == TINYGLTF_MODE_TRIANGLES ||
			p.mode == TINYGLTF_MODE_TRIANGLE_STRIP || p.mode == TINYGLTF_MODE_TRIANGLE_FAN;
	if (!tri_mode || !p.attributes.count("POSITION")) {
		skipped_prims++;
		if (!tri_mode)
			skipped_modes.insert(p.mode);
		return true;
	}
	prim q;
	q.where = fmt("mesh \"%s\" primitive %zu", mesh.name.c_str(), pi);
	q.weights = &weights;
	q.record = !weights.empty() || cur_skin >= 0;
	if (!prim_attributes(p, q) || !prim_positions(q) || !prim_targets(p, q) ||
	    !prim_corners(p, q))
		return false;
	if (q.corners.empty()) {
		skipped_prims++;
		return true;
	}
	triangle_prims++;
	return emit(q, world);
}

} /* namespace lm_gltf */
