#version 450 core
// Depth with the alpha test: the fragment is discarded where the material
// cuts the surface away, as lm_scene_cut does on the CPU (scene.c): MASK
// below its cutoff, BLEND below 0.5, alpha = factor * base texture (lod 0,
// nearest or bilinear as the sampler's magFilter says, wrapped, after
// KHR_texture_transform) * COLOR_0.
// Per material, 16 floats (oracle_shadowmap.c, alpha_upload): cut (0:
// opaque), cutoff, factor alpha, texel offset (uint bits), width, height,
// wrap s, wrap t, mag nearest, xf[6], has texture.
layout(std430, binding = 6) readonly buffer AlphaMats { float amat[]; };
layout(std430, binding = 7) readonly buffer AlphaTexels { uint atex[]; };
in vec2 v_uv;
in float v_alpha;
flat in int v_mat;

int wrap_index(int i, int n, int mode)
{
	if (mode == 1)
		return clamp(i, 0, n - 1);
	if (mode == 2) {
		int p = 2 * n;
		int k = i % p;
		if (k < 0)
			k += p;
		return k < n ? k : p - 1 - k;
	}
	int k = i % n;
	return k < 0 ? k + n : k;
}

float texel_alpha(uint off, int w, int h, int x, int y, int ws, int wt)
{
	x = wrap_index(x, w, ws);
	y = wrap_index(y, h, wt);
	return float(atex[off + uint(y * w + x)]) * (1.0 / 255.0);
}

void main()
{
	int b = 16 * v_mat;
	if (amat[b] == 0.0)
		return;
	float a = amat[b + 2] * v_alpha;
	if (amat[b + 15] != 0.0) {
		uint off = floatBitsToUint(amat[b + 3]);
		int w = int(amat[b + 4]), h = int(amat[b + 5]);
		int ws = int(amat[b + 6]), wt = int(amat[b + 7]);
		float u = amat[b + 9] * v_uv.x + amat[b + 10] * v_uv.y + amat[b + 11];
		float v = amat[b + 12] * v_uv.x + amat[b + 13] * v_uv.y + amat[b + 14];
		if (ws != 1)
			u -= 2.0 * floor(0.5 * u);
		if (wt != 1)
			v -= 2.0 * floor(0.5 * v);
		float fx = u * float(w), fy = v * float(h), t;
		if (amat[b + 8] != 0.0) {
			t = texel_alpha(off, w, h, int(floor(fx)), int(floor(fy)), ws, wt);
		} else {
			fx -= 0.5;
			fy -= 0.5;
			float x0 = floor(fx), y0 = floor(fy), ax = fx - x0, ay = fy - y0;
			int ix = int(x0), iy = int(y0);
			float t00 = texel_alpha(off, w, h, ix, iy, ws, wt);
			float t10 = texel_alpha(off, w, h, ix + 1, iy, ws, wt);
			float t01 = texel_alpha(off, w, h, ix, iy + 1, ws, wt);
			float t11 = texel_alpha(off, w, h, ix + 1, iy + 1, ws, wt);
			t = (1.0 - ay) * ((1.0 - ax) * t00 + ax * t10) + ay * ((1.0 - ax) * t01 + ax * t11);
		}
		a *= t;
	}
	if (a < amat[b + 1])
		discard;
}
