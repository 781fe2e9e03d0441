#version 450 core
// One VPL's column, weighted, added (blending) into the accumulation
// image.  The VPL comes in uniforms (the same for every fragment), the
// gather points from the G-buffer textures.
#include "shade.glsl"

uniform vec4 vpl_u[6];
uniform sampler2D gbuf0, gbuf1, gbuf2, gbuf3;
uniform vec3 weight;
uniform float dmin;
uniform int height;
out vec4 color;

void main()
{
	ivec2 p = ivec2(gl_FragCoord.x, height - 1 - int(gl_FragCoord.y));
	Gather g = unpack_gather(texelFetch(gbuf0, p, 0), texelFetch(gbuf1, p, 0),
				 texelFetch(gbuf2, p, 0), texelFetch(gbuf3, p, 0));
	Vpl v = unpack_vpl(vpl_u[0], vpl_u[1], vpl_u[2], vpl_u[3], vpl_u[4], vpl_u[5]);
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
