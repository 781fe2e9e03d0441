// shade.glsl -- the matrix element without visibility; a line-for-line
// mirror of renderer/shade.c (see shade.h for the model).  Gather points
// are 16 floats, VPLs 24 floats, as the C structs lay them out.

layout(std430, binding = 0) readonly buffer Gathers { float gdata[]; };
layout(std430, binding = 1) readonly buffer Vpls { float vdata[]; };

const float PI = 3.14159265358979323846;

struct Gather { vec3 pos, nrm, wo, kd, ks; float e; };
struct Vpl {
	vec3 pos; int type; vec3 nrm; float e; vec3 power; float cos_outer;
	vec3 kd; float cos_inner; vec3 ks; vec3 wi;
};

vec3 g3(uint b) { return vec3(gdata[b], gdata[b + 1u], gdata[b + 2u]); }
vec3 v3(uint b) { return vec3(vdata[b], vdata[b + 1u], vdata[b + 2u]); }

Gather load_gather(uint i)
{
	uint b = i * 16u;
	Gather g;
	g.pos = g3(b); g.nrm = g3(b + 3u); g.wo = g3(b + 6u);
	g.kd = g3(b + 9u); g.ks = g3(b + 12u); g.e = gdata[b + 15u];
	return g;
}

Vpl load_vpl(uint j)
{
	uint b = j * 24u;
	Vpl v;
	v.pos = v3(b); v.type = int(vdata[b + 3u]);
	v.nrm = v3(b + 4u); v.e = vdata[b + 7u];
	v.power = v3(b + 8u); v.cos_outer = vdata[b + 11u];
	v.kd = v3(b + 12u); v.cos_inner = vdata[b + 15u];
	v.ks = v3(b + 16u); v.wi = v3(b + 20u);
	return v;
}

vec3 brdf(vec3 n, vec3 wi, vec3 wo, vec3 kd, vec3 ks, float e)
{
	float lobe = 0.0;
	if (ks.x > 0.0 || ks.y > 0.0 || ks.z > 0.0) {
		vec3 h = wi + wo;
		float l = length(h);
		if (l > 0.0) {
			float nh = dot(n, h / l);
			if (nh > 0.0)
				lobe = (e + 8.0) / (8.0 * PI) * pow(nh, e);
		}
	}
	return kd / PI + ks * lobe;
}

bool shade(Gather g, Vpl v, float dmin, out vec3 val, out vec3 dir, out float dist)
{
	val = vec3(0.0);
	dir = vec3(0.0);
	dist = 0.0;
	if (v.type == 2) {
		dir = v.nrm;
		dist = 1e30;
		float cx = dot(g.nrm, dir);
		if (cx <= 0.0)
			return false;
		val = brdf(g.nrm, dir, g.wo, g.kd, g.ks, g.e) * v.power * cx;
		return true;
	}
	vec3 d = v.pos - g.pos;
	float d2 = dot(d, d);
	float len = sqrt(d2);
	if (len <= 0.0)
		return false;
	dir = d / len;
	dist = len;
	float cx = dot(g.nrm, dir);
	if (cx <= 0.0)
		return false;
	vec3 wl = -dir;
	vec3 inten;
	if (v.type == 1) {
		float att = 1.0;
		if (v.cos_outer >= -1.0) {
			float cd = dot(v.nrm, wl);
			float scale = 1.0 / max(0.001, v.cos_inner - v.cos_outer);
			float t = clamp((cd - v.cos_outer) * scale, 0.0, 1.0);
			att = t * t;
		}
		if (att <= 0.0)
			return false;
		inten = v.power * att;
	} else {
		float cy = dot(v.nrm, wl);
		if (cy <= 0.0)
			return false;
		inten = v.power * brdf(v.nrm, v.wi, wl, v.kd, v.ks, v.e) * cy;
	}
	val = brdf(g.nrm, dir, g.wo, g.kd, g.ks, g.e) * inten * (cx / max(d2, dmin * dmin));
	return true;
}

// Visibility against the oracle's maps.  A cube map centred at `centre`
// stores reversed depth near / m (m: the major-axis distance), so a point
// is lit when its own near / (m - slack) >= the stored value.
uniform samplerCubeShadow cube_map;
uniform sampler2DShadow ortho_map;
uniform float cube_near;
uniform float texel;       // 2 / face size: a texel's angular size
uniform mat4 ortho_matrix; // world -> (u, v, depth) in [0, 1]
uniform float ortho_texel; // world size of one ortho texel
uniform float ortho_bias;  // depth slack, in ortho depth units

float cube_visibility(vec3 centre, vec3 q)
{
	vec3 d = q - centre;
	vec3 a = abs(d);
	float m = max(a.x, max(a.y, a.z));
	float slack = m * texel * 1.5;
	float ref = cube_near / max(m - slack, cube_near * 1e-3);
	return texture(cube_map, vec4(d, ref));
}

float ortho_visibility(vec3 q)
{
	vec4 t = ortho_matrix * vec4(q, 1.0);
	return texture(ortho_map, vec3(t.xy, t.z - ortho_bias));
}
