/* gltf_anim.cc -- the model's animations into the scene's struct lm_anim
 * (anim.h), after the walk: nodes with their rest TRS, parents and morph
 * weights, every animation's translation, rotation, scale and weights
 * channels (LINEAR, STEP, CUBICSPLINE), the vertex runs under animated
 * nodes in mesh space, the light and camera nodes, and extras.lumatrix's
 * "frames", "fps" and "sun_path".
 *
 * What moves: a run of the flattened scene's vertices (one node's mesh)
 * moves when its node or an ancestor is a channel's target.  A run
 * without morph targets gets its mesh-space positions from the world ones
 * through the inverse of the world matrix the walk used, normals through
 * its transpose; a run with targets takes the rest vertices and deltas
 * the walk recorded (gltf_mesh.cc).  A skinned run (emitted in mesh
 * space) always goes to the animation with its joints and inverse bind
 * matrices, and the still scene is posed at time 0 (skin_pose).  All
 * animations play together from time 0.
 *
 * Refused, each with the animation, its name, the channel and the
 * problem: a path other than translation/rotation/scale/weights, a
 * target node that does not exist, TRS channels on a node given by
 * "matrix" (the spec forbids them; weights there are fine),
 * weights on a node without morph targets, a missing sampler, an unknown
 * interpolation, input times not finite and strictly increasing, an
 * output of the wrong type or count, non-finite values, a bad sparse
 * accessor (sparse ones are read, gltf_mesh.cc), and two channels of one
 * animation on one node and path.  Channels without a sampler or node
 * are refused before parsing (gltf_check.c).
 *
 * Memory: everything is allocated into s->anim as it is built, so a
 * failure (false with err, or std::bad_alloc) leaves it for lm_scene_free.
 */
#include "gltf_local.hh"

extern "C" {
#include "anim.h"
#include "util.h"
}

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <set>
#include <utility>

namespace lm_gltf {

namespace {

/* out = M^-1 (affine, column-major); false when singular. */
bool mat_inverse(const mat4 &a, mat4 *out)
{
	const double *m = a.m;
	double r[9] = { m[5] * m[10] - m[9] * m[6], m[9] * m[2] - m[1] * m[10], m[1] * m[6] - m[5] * m[2],
			m[8] * m[6] - m[4] * m[10], m[0] * m[10] - m[8] * m[2], m[4] * m[2] - m[0] * m[6],
			m[4] * m[9] - m[8] * m[5], m[8] * m[1] - m[0] * m[9], m[0] * m[5] - m[4] * m[1] };
	double det = m[0] * r[0] + m[4] * r[1] + m[8] * r[2];
	if (!(std::fabs(det) > 1e-300) || !std::isfinite(det))
		return false;
	mat4 o = mat_identity();
	for (int col = 0; col < 3; col++)
		for (int row = 0; row < 3; row++)
			o.m[col * 4 + row] = r[col * 3 + row] / det;
	for (int row = 0; row < 3; row++)
		o.m[12 + row] = -(o.m[row] * m[12] + o.m[4 + row] * m[13] + o.m[8 + row] * m[14]);
	*out = o;
	return true;
}

float *c_floats(const std::vector<float> &v)
{
	float *p = (float *)malloc((v.size() + 1) * sizeof(float));
	if (!p)
		throw std::bad_alloc();
	if (!v.empty())
		memcpy(p, v.data(), v.size() * sizeof(float));
	return p;
}

void *c_zeroed(size_t n, size_t size)
{
	void *p = calloc(n + 1, size);
	if (!p)
		throw std::bad_alloc();
	return p;
}

bool interp_of(const std::string &s, lm_anim_interp *out)
{
	if (s.empty() || s == "LINEAR")
		*out = LM_ANIM_LINEAR;
	else if (s == "STEP")
		*out = LM_ANIM_STEP;
	else if (s == "CUBICSPLINE")
		*out = LM_ANIM_CUBIC;
	else
		return false;
	return true;
}

bool path_of(const std::string &s, lm_anim_path *out)
{
	if (s == "translation")
		*out = LM_ANIM_TRANSLATION;
	else if (s == "rotation")
		*out = LM_ANIM_ROTATION;
	else if (s == "scale")
		*out = LM_ANIM_SCALE;
	else if (s == "weights")
		*out = LM_ANIM_WEIGHTS;
	else
		return false; /* an extension's path */
	return true;
}

} /* namespace */

/* The accessor's components as floats (normalised integers mapped,
 * sparse accessors expanded). */
bool loader::anim_floats(int ai, int comps, const char *what, const std::string &where,
			 std::vector<float> *out)
{
	return read_floats(ai, comps, what, where, out);
}

/* The channel's path and node into *c, refusing what cannot play: a path
 * other than the four of the spec, a node that does not exist, TRS on a
 * node given by "matrix" (the spec forbids it), and weights on a node
 * without morph targets.  Joints of skins animate as any node. */
bool loader::anim_target(const std::string &where, const tinygltf::AnimationChannel &ch,
			 lm_anim *a, lm_anim_channel *c)
{
	if (!path_of(ch.target_path, &c->path)) {
		err = fmt("%s: path \"%.40s\" is not supported (translation, rotation, scale and "
			  "weights are)", where.c_str(), ch.target_path.c_str());
		return false;
	}
	int ni = ch.target_node;
	if (ni < 0 || (size_t)ni >= a->nnodes) {
		err = fmt("%s: target node %d does not exist (%zu nodes)", where.c_str(), ni, a->nnodes);
		return false;
	}
	if (c->path != LM_ANIM_WEIGHTS && a->nodes[ni].has_matrix) {
		err = fmt("%s: %s of node %d, which is given by a matrix (an animated node must use "
			  "translation, rotation and scale)", where.c_str(), ch.target_path.c_str(), ni);
		return false;
	}
	if (c->path == LM_ANIM_WEIGHTS && a->nodes[ni].nweights == 0) {
		err = fmt("%s: weights of node %d, which has no mesh with morph targets", where.c_str(),
			  ni);
		return false;
	}
	c->node = ni;
	return true;
}

/* The sampler's key times (finite, strictly increasing) and output values
 * for channel c (its path and interpolation set): VEC3 for translation
 * and scale, VEC4 for rotation, and for weights SCALAR, nweights per key
 * (CUBICSPLINE: in-tangents, values, out-tangents of all targets per key). */
bool loader::anim_keys(const std::string &where, const tinygltf::AnimationSampler &sm,
		       int nweights, lm_anim_channel *c, std::vector<float> *t, std::vector<float> *v)
{
	int nc = c->path == LM_ANIM_ROTATION ? 4 : c->path == LM_ANIM_WEIGHTS ? nweights : 3;
	if (!anim_floats(sm.input, 1, "input", where, t))
		return false;
	for (size_t k = 0; k < t->size(); k++)
		if (!std::isfinite((*t)[k]) || (k && !((*t)[k] > (*t)[k - 1]))) {
			err = fmt("%s: input key times must be finite and strictly increasing (key %zu: %g "
				  "after %g)", where.c_str(), k, (double)(*t)[k], k ? (double)(*t)[k - 1] : 0.0);
			return false;
		}
	if (!anim_floats(sm.output, c->path == LM_ANIM_WEIGHTS ? 1 : nc, "output", where, v))
		return false;
	size_t per = c->s.interp == LM_ANIM_CUBIC ? 3 : 1;
	if (t->empty() || v->size() != t->size() * per * (size_t)nc) {
		err = fmt("%s: %zu key times but %zu output values of %d component(s) (want %zu%s%s)",
			  where.c_str(), t->size(), v->size() / (size_t)nc, nc, t->size() * per,
			  per == 3 ? ": in-tangent, value, out-tangent per key" : "",
			  c->path == LM_ANIM_WEIGHTS ? ", one component per morph target" : "");
		return false;
	}
	for (size_t k = 0; k < v->size(); k++)
		if (!std::isfinite((*v)[k])) {
			err = fmt("%s: output value %zu is not finite", where.c_str(), k);
			return false;
		}
	c->s.ncomp = nc;
	return true;
}

/* Channel ci of animation ai into a->channels[a->nchannels]; *tmax grows
 * to its last key.  Every problem is refused, naming the animation (and
 * its name), the channel and what is wrong. */
bool loader::anim_channel(size_t ai, size_t ci, lm_anim *a, float *tmax)
{
	const tinygltf::Animation &an = m.animations[ai];
	const tinygltf::AnimationChannel &ch = an.channels[ci];
	std::string where = an.name.empty()
				    ? fmt("animation %zu channel %zu", ai, ci)
				    : fmt("animation %zu (\"%.80s\") channel %zu", ai, an.name.c_str(), ci);
	lm_anim_channel c{};
	if (!anim_target(where, ch, a, &c))
		return false;
	if (ch.sampler < 0 || (size_t)ch.sampler >= an.samplers.size()) {
		err = fmt("%s: sampler %d does not exist", where.c_str(), ch.sampler);
		return false;
	}
	const tinygltf::AnimationSampler &sm = an.samplers[ch.sampler];
	if (!interp_of(sm.interpolation, &c.s.interp)) {
		err = fmt("%s: unknown interpolation '%s'", where.c_str(), sm.interpolation.c_str());
		return false;
	}
	std::vector<float> t, v;
	if (!anim_keys(where, sm, a->nodes[c.node].nweights, &c, &t, &v))
		return false;
	c.s.nkeys = t.size();
	*tmax = std::fmax(*tmax, t.back());
	c.s.times = c_floats(t);
	lm_anim_channel &dst = a->channels[a->nchannels++];
	dst = c; /* owned by a from here */
	dst.s.values = c_floats(v);
	return true;
}

/* Animation ai's channels; two of them on one node and path are refused
 * (the spec forbids it).  Between animations a later channel overrides. */
bool loader::anim_channels(size_t ai, lm_anim *a, float *tmax)
{
	std::set<std::pair<int, int>> seen;
	for (size_t ci = 0; ci < m.animations[ai].channels.size(); ci++) {
		if (!anim_channel(ai, ci, a, tmax))
			return false;
		const lm_anim_channel &c = a->channels[a->nchannels - 1];
		if (!seen.insert({ c.node, (int)c.path }).second) {
			const tinygltf::Animation &an = m.animations[ai];
			err = fmt("animation %zu%s%.80s%s channel %zu: node %d's %s is animated by an "
				  "earlier channel of this animation", ai, an.name.empty() ? "" : " (\"",
				  an.name.c_str(), an.name.empty() ? "" : "\")", ci, c.node,
				  an.channels[ci].target_path.c_str());
			return false;
		}
	}
	return true;
}

/* Every node's rest TRS (or matrix), parent and morph weights; light and
 * camera nodes; which nodes are joints of a used skin. */
bool loader::anim_nodes(lm_anim *a)
{
	a->nnodes = m.nodes.size();
	a->nodes = (lm_anim_node *)c_zeroed(a->nnodes, sizeof(lm_anim_node));
	for (size_t i = 0; i < a->nnodes; i++) {
		const tinygltf::Node &n = m.nodes[i];
		lm_anim_node &d = a->nodes[i];
		d.parent = -1;
		d.light = -1;
		d.r[3] = 1;
		d.s[0] = d.s[1] = d.s[2] = 1;
		if (n.matrix.size() == 16) {
			d.has_matrix = 1;
			for (int k = 0; k < 16; k++)
				d.matrix[k] = (float)n.matrix[k];
		}
		for (size_t k = 0; k < 3 && n.translation.size() == 3; k++)
			d.t[k] = (float)n.translation[k];
		for (size_t k = 0; k < 4 && n.rotation.size() == 4; k++)
			d.r[k] = (float)n.rotation[k];
		for (size_t k = 0; k < 3 && n.scale.size() == 3; k++)
			d.s[k] = (float)n.scale[k];
		std::vector<float> w;
		if (!node_weights((int)i, &w))
			return false;
		d.nweights = (int)w.size();
		d.weights = c_floats(w);
	}
	for (size_t i = 0; i < a->nnodes; i++)
		for (int c : m.nodes[i].children)
			if (c >= 0 && (size_t)c < a->nnodes && a->nodes[c].parent < 0 && (size_t)c != i)
				a->nodes[c].parent = (int)i;
	for (const auto &ln : light_nodes)
		a->nodes[ln.second].light = ln.first;
	for (size_t k = 0; k < camera_nodes.size(); k++) /* a node met twice: its first camera */
		if (!a->nodes[camera_nodes[k]].camera)
			a->nodes[camera_nodes[k]].camera = (int)k + 1;
	return true;
}

/* A run with morph targets: its rest mesh-space vertices and every
 * target's deltas, as the walk recorded them (no inverse needed). */
void loader::anim_morph_mesh(const mesh_run &r, lm_anim_mesh *d)
{
	d->node = r.node;
	d->vfirst = r.vfirst;
	d->vcount = r.vcount;
	d->pos = c_floats(r.mpos);
	d->nrm = c_floats(r.mnrm);
	if (r.any_mtan)
		d->tan = c_floats(r.mtan);
	d->ntargets = r.ntargets;
	size_t n = r.vcount * 3;
	d->dpos = (float *)c_zeroed(n * (size_t)r.ntargets, sizeof(float));
	if (r.any_dnrm)
		d->dnrm = (float *)c_zeroed(n * (size_t)r.ntargets, sizeof(float));
	if (r.any_dtan && d->tan)
		d->dtan = (float *)c_zeroed(n * (size_t)r.ntargets, sizeof(float));
	for (int k = 0; k < r.ntargets; k++) {
		memcpy(d->dpos + k * n, r.dpos[k].data(), n * sizeof(float));
		if (d->dnrm)
			memcpy(d->dnrm + k * n, r.dnrm[k].data(), n * sizeof(float));
		if (d->dtan)
			memcpy(d->dtan + k * n, r.dtan[k].data(), n * sizeof(float));
	}
}

/* A skinned run: its rest mesh-space vertices and deltas (as a morphed
 * run's), the skin's joints and inverse bind matrices (identity without
 * an accessor), the vertices' influences. */
bool loader::anim_skin_mesh(const mesh_run &r, lm_anim_mesh *d)
{
	anim_morph_mesh(r, d);
	const tinygltf::Skin &sk = m.skins[r.skin];
	std::string where = fmt("skin %d%s%.80s%s", r.skin, sk.name.empty() ? "" : " (\"",
				sk.name.c_str(), sk.name.empty() ? "" : "\")");
	size_t nj = sk.joints.size();
	d->joints = (int *)c_zeroed(nj, sizeof(int));
	d->ibm = (float *)c_zeroed(nj * 16, sizeof(float));
	d->njoints = (int)nj;
	for (size_t j = 0; j < nj; j++) {
		d->joints[j] = sk.joints[j];
		if (sk.joints[j] < 0 || (size_t)sk.joints[j] >= m.nodes.size()) {
			err = fmt("%s: joint %zu is node %d, which does not exist", where.c_str(), j,
				  sk.joints[j]);
			return false;
		}
	}
	std::vector<float> ibm;
	if (sk.inverseBindMatrices >= 0) {
		if (!read_floats(sk.inverseBindMatrices, 16, "inverseBindMatrices", where, &ibm))
			return false;
		if (ibm.size() < nj * 16) {
			err = fmt("%s: %zu inverse bind matrices for %zu joints", where.c_str(),
				  ibm.size() / 16, nj);
			return false;
		}
		for (size_t k = 0; k < nj * 16; k++)
			if (!std::isfinite(ibm[k])) {
				err = fmt("%s: inverse bind matrix %zu is not finite", where.c_str(), k / 16);
				return false;
			}
		memcpy(d->ibm, ibm.data(), nj * 16 * sizeof(float));
	} else {
		for (size_t j = 0; j < nj; j++)
			for (int k = 0; k < 4; k++)
				d->ibm[16 * j + 5 * k] = 1;
	}
	size_t n = r.vcount * LM_ANIM_INFLUENCES;
	d->vjoint = (uint32_t *)c_zeroed(n, sizeof(uint32_t));
	d->vweight = (float *)c_zeroed(n, sizeof(float));
	memcpy(d->vjoint, r.sj.data(), n * sizeof(uint32_t));
	memcpy(d->vweight, r.sw.data(), n * sizeof(float));
	return true;
}

/* The still scene of a skinned file: the pose at time 0 (positions,
 * normals, lights, camera and sun), as a frames job's frame 0 has it.
 * The skinned runs were emitted in mesh space; this places them. */
bool loader::skin_pose(lm_scene *s)
{
	lm_anim_frame f{};
	char e[256] = "";
	if (lm_anim_pose(s->anim, s, 0.0f, &f, e, sizeof(e)) != 0) {
		err = e;
		return false;
	}
	memcpy(s->positions, f.scene.positions, s->nverts * 3 * sizeof(float));
	memcpy(s->normals, f.scene.normals, s->nverts * 3 * sizeof(float));
	if (s->tangents && f.scene.tangents)
		memcpy(s->tangents, f.scene.tangents, s->nverts * 4 * sizeof(float));
	if (s->nlights)
		memcpy(s->lights, f.scene.lights, s->nlights * sizeof(*s->lights));
	s->camera = f.scene.camera;
	if (s->ncameras)
		memcpy(s->cameras, f.scene.cameras, s->ncameras * sizeof(*s->cameras));
	s->sky = f.scene.sky;
	lm_anim_frame_release(&f);
	return true;
}

/* Runs of vertices under an animated node, in mesh space. */
bool loader::anim_meshes(lm_anim *a, const lm_scene *s)
{
	std::vector<char> moves(a->nnodes, 0);
	for (size_t c = 0; c < a->nchannels; c++)
		moves[a->channels[c].node] = 1;
	for (size_t i = 0; i < a->nnodes; i++) /* an animated ancestor moves a node too */
		for (int p = a->nodes[i].parent, hops = 0; p >= 0 && hops < 129;
		     p = a->nodes[p].parent, hops++)
			if (moves[p])
				moves[i] = 1;
	a->meshes = (lm_anim_mesh *)c_zeroed(runs.size(), sizeof(lm_anim_mesh));
	for (const mesh_run &r : runs) {
		mat4 inv;
		if (r.skin >= 0 && r.vcount) { /* its joints may move, whatever its node does */
			if (!anim_skin_mesh(r, &a->meshes[a->nmeshes++]))
				return false;
			continue;
		}
		if (!moves[r.node] || !r.vcount)
			continue;
		if (r.ntargets) {
			anim_morph_mesh(r, &a->meshes[a->nmeshes++]);
			continue;
		}
		if (!mat_inverse(r.world, &inv))
			continue; /* a node flattened to a plane cannot be unflattened */
		lm_anim_mesh &d = a->meshes[a->nmeshes++];
		d.node = r.node;
		d.vfirst = r.vfirst;
		d.vcount = r.vcount;
		d.pos = (float *)c_zeroed(r.vcount * 3, sizeof(float));
		d.nrm = (float *)c_zeroed(r.vcount * 3, sizeof(float));
		for (size_t v = 0; v < r.vcount; v++) {
			const float *p = s->positions + 3 * (r.vfirst + v), *n = s->normals + 3 * (r.vfirst + v);
			const double *w = r.world.m, *q = inv.m;
			for (int k = 0; k < 3; k++) {
				d.pos[3 * v + k] = (float)(q[k] * p[0] + q[4 + k] * p[1] + q[8 + k] * p[2] + q[12 + k]);
				/* n_world ~ M^-T n_mesh, so n_mesh ~ M^T n_world */
				d.nrm[3 * v + k] = (float)(w[4 * k] * n[0] + w[4 * k + 1] * n[1] + w[4 * k + 2] * n[2]);
			}
			lm_normalize(d.nrm + 3 * v);
		}
		if (s->tangents)
			anim_tangents(r, inv, s, &d);
	}
	return true;
}

/* A node-moved run's world TANGENTs (s->tangents, the loader's) back to
 * mesh space: t_mesh ~ M^-1 t_world, the sign unflipped by a mirroring
 * M; generated ones (w 0) stay 0. */
void loader::anim_tangents(const mesh_run &r, const mat4 &inv, const lm_scene *s, lm_anim_mesh *d)
{
	const double *q = inv.m, *w = r.world.m;
	double det = w[0] * (w[5] * w[10] - w[9] * w[6]) - w[4] * (w[1] * w[10] - w[9] * w[2]) +
		     w[8] * (w[1] * w[6] - w[5] * w[2]);
	d->tan = (float *)c_zeroed(r.vcount * 4, sizeof(float));
	for (size_t v = 0; v < r.vcount; v++) {
		const float *t = s->tangents + 4 * (r.vfirst + v);
		float *o = d->tan + 4 * v;
		if (t[3] == 0.0f)
			continue;
		for (int k = 0; k < 3; k++)
			o[k] = (float)(q[k] * t[0] + q[4 + k] * t[1] + q[8 + k] * t[2]);
		lm_normalize(o);
		o[3] = det < 0 ? -t[3] : t[3];
	}
}

/* extras.lumatrix's frames, fps and sun_path. */
bool loader::anim_extras(const tinygltf::Value &ex, lm_anim *a, float tmax)
{
	const tinygltf::Value *lx = ex.IsObject() && ex.Has("lumatrix") ? &ex.Get("lumatrix") : nullptr;
	a->fps = 24;
	a->frames = 0;
	if (lx && lx->IsObject() && lx->Has("fps")) {
		const tinygltf::Value &f = lx->Get("fps");
		if (!f.IsNumber() || !(f.GetNumberAsDouble() > 0) || !(f.GetNumberAsDouble() <= 1000)) {
			err = "extras.lumatrix.fps must be a number in (0, 1000]";
			return false;
		}
		a->fps = (float)f.GetNumberAsDouble();
	}
	if (lx && lx->IsObject() && lx->Has("frames")) {
		const tinygltf::Value &f = lx->Get("frames");
		if (!f.IsNumber() || f.GetNumberAsInt() < 1 || f.GetNumberAsInt() > 100000 ||
		    f.GetNumberAsDouble() != f.GetNumberAsInt()) {
			err = "extras.lumatrix.frames must be a whole number in 1..100000";
			return false;
		}
		a->frames = f.GetNumberAsInt();
	}
	if (!a->frames) /* the last key, rounded, and frame 0 */
		a->frames = (int)std::fmin(100000.0, std::floor((double)tmax * a->fps + 0.5) + 1);
	if (lx && lx->IsObject() && lx->Has("sun_path")) {
		/* [[x, y, z], ...] per frame, or 3 numbers per frame in a row */
		const tinygltf::Value &sp = lx->Get("sun_path");
		size_t nf = (size_t)a->frames;
		bool nested = sp.IsArray() && sp.ArrayLen() == nf && sp.Get(0).IsArray();
		if (!sp.IsArray() || (sp.ArrayLen() != nf * 3 && !nested)) {
			err = fmt("extras.lumatrix.sun_path must hold a direction (3 numbers) for each of "
				  "the %d frames", a->frames);
			return false;
		}
		a->sun_path = (float *)c_zeroed(nf * 3, sizeof(float));
		for (size_t i = 0; i < nf * 3; i++) {
			const tinygltf::Value &row = nested ? sp.Get((int)(i / 3)) : sp;
			if (nested && (!row.IsArray() || row.ArrayLen() != 3)) {
				err = fmt("extras.lumatrix.sun_path[%zu] is not 3 numbers", i / 3);
				return false;
			}
			const tinygltf::Value &x = row.Get((int)(nested ? i % 3 : i));
			if (!x.IsNumber() || !std::isfinite(x.GetNumberAsDouble())) {
				err = fmt("extras.lumatrix.sun_path: frame %zu holds something not a number",
					  i / 3);
				return false;
			}
			a->sun_path[i] = (float)x.GetNumberAsDouble();
		}
		for (int f = 0; f < a->frames; f++) {
			float *d = a->sun_path + 3 * f;
			if (!(lm_dot(d, d) > 0)) {
				err = fmt("extras.lumatrix.sun_path: frame %d's direction is a zero vector", f);
				return false;
			}
			lm_normalize(d);
		}
	}
	return true;
}

bool loader::animation(const tinygltf::Value &extras, lm_scene *s)
{
	const tinygltf::Value *lx =
		extras.IsObject() && extras.Has("lumatrix") ? &extras.Get("lumatrix") : nullptr;
	bool has_path = lx && lx->IsObject() && (lx->Has("sun_path") || lx->Has("frames"));
	if (m.animations.empty() && !has_path && !any_skin)
		return true;
	lm_anim *a = (lm_anim *)c_zeroed(1, sizeof(lm_anim));
	s->anim = a; /* lm_scene_free frees what is built, whatever happens */
	if (!anim_nodes(a))
		return false;
	size_t nch = 0;
	for (const tinygltf::Animation &an : m.animations)
		nch += an.channels.size();
	a->channels = (lm_anim_channel *)c_zeroed(nch, sizeof(lm_anim_channel));
	float tmax = 0;
	for (size_t ai = 0; ai < m.animations.size(); ai++)
		if (!anim_channels(ai, a, &tmax))
			return false;
	if (!anim_meshes(a, s) || !anim_extras(extras, a, tmax))
		return false;
	char e[256] = "";
	if (lm_anim_check(a, s, e, sizeof(e)) != 0) {
		err = e;
		return false;
	}
	if (any_skin && !skin_pose(s))
		return false;
	if (any_skin && m.animations.empty() && !has_path) { /* posed once: a still scene */
		lm_anim_free(a);
		s->anim = nullptr;
	}
	return true;
}

} /* namespace lm_gltf */
