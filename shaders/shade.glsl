// shade.glsl -- the matrix element without visibility; a line-for-line
// mirror of renderer/shade.c (see shade.h for the model).

const float PI = 3.14159265358979323846;

struct Gather { vec3 pos, nrm, wo, kd, ks; float e; };
struct Vpl {
	vec3 pos; int type; vec3 nrm; float e; vec3 power; float cos_outer;
	vec3 kd; float cos_inner; vec3 ks; vec3 wi;
};

// A gather point packed in four vec4s: (pos, e) (nrm, ks.r) (wo, ks.g)
// (kd, ks.b) -- the G-buffer textures and the row shader's uniform.
Gather unpack_gather(vec4 a, vec4 b, vec4 c, vec4 d)
{
	Gather g;
	g.pos = a.xyz; g.e = a.w; g.nrm = b.xyz; g.wo = c.xyz; g.kd = d.xyz;
	g.ks = vec3(b.w, c.w, d.w);
	return g;
}

// A VPL as the C struct lays it out: six vec4s.
Vpl unpack_vpl(vec4 a, vec4 b, vec4 c, vec4 d, vec4 e, vec4 f)
{
	Vpl v;
	v.pos = a.xyz; v.type = int(a.w); v.nrm = b.xyz; v.e = b.w;
	v.power = c.xyz; v.cos_outer = c.w; v.kd = d.xyz; v.cos_inner = d.w;
	v.ks = e.xyz; v.wi = f.xyz;
	return v;
}

const float DIELECTRIC_F0 = 0.04;
const float BRDF_MIN_COS = 1e-4;

// The glTF metallic-roughness BRDF (shade.h); e is GGX alpha.
vec3 brdf(vec3 n, vec3 wi, vec3 wo, vec3 kd, vec3 ks, float e)
{
	if (!(ks.x > 0.0 || ks.y > 0.0 || ks.z > 0.0))
		return kd * (1.0 / PI);
	vec3 h = wi + wo;
	float hl = length(h);
	float nh = 0.0, vh = 1.0;
	if (hl > 0.0) {
		nh = dot(n, h) / hl;
		vh = dot(wo, h) / hl;
	}
	vh = clamp(vh, 0.0, 1.0);
	float nl = max(dot(n, wi), BRDF_MIN_COS), nv = max(dot(n, wo), BRDF_MIN_COS);
	float a2 = e * e;
	float spec = 0.0;
	if (nh > 0.0) {
		float t = nh * nh * (a2 - 1.0) + 1.0;
		float d = a2 / (PI * t * t);
		float v = 0.5 / (nl * sqrt(nv * nv * (1.0 - a2) + a2) +
				 nv * sqrt(nl * nl * (1.0 - a2) + a2));
		spec = d * v;
	}
	float m = 1.0 - vh, m2 = m * m, fw = m2 * m2 * m;
	float fd = 1.0 - (DIELECTRIC_F0 + (1.0 - DIELECTRIC_F0) * fw);
	vec3 f = ks + (vec3(1.0) - ks) * fw;
	return kd * fd * (1.0 / PI) + f * spec;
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
