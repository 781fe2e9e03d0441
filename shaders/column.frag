#version 450 core
// One VPL's column, weighted, added (blending) into the accumulation image.
#include "shade.glsl"

uniform uint vpl_index;
uniform vec3 weight;
uniform float dmin;
uniform int width;
uniform int height;
out vec4 color;

void main()
{
	ivec2 p = ivec2(gl_FragCoord.xy);
	uint i = uint((height - 1 - p.y) * width + p.x);
	Gather g = load_gather(i);
	Vpl v = load_vpl(vpl_index);
	vec3 val, dir;
	float dist;
	color = vec4(0.0);
	if (!shade(g, v, dmin, val, dir, dist))
		return;
	float vis;
	if (v.type == 2) {
		vis = ortho_visibility(g.pos + g.nrm * ortho_texel);
	} else {
		// Normal offset by about one texel at this distance.
		vec3 q = g.pos + g.nrm * (dist * texel);
		vis = cube_visibility(v.pos, q);
	}
	color = vec4(val * weight * vis, 0.0);
}
