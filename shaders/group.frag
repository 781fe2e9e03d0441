#version 450 core
// One VPL's column restricted by pixel groups (lightslice): the weight is
// looked up by the pixel's group in this column's row of the weight
// table, so one shadow map serves every group that uses the VPL.
#include "shade.glsl"

layout(std430, binding = 3) readonly buffer Weights { float wdata[]; };
layout(std430, binding = 4) readonly buffer Groups { uint gid[]; };

uniform vec4 vpl_u[6];
uniform sampler2D gbuf0, gbuf1, gbuf2, gbuf3;
uniform uint weight_offset;
uniform float dmin;
uniform int width, height;
out vec4 color;

void main()
{
	ivec2 p = ivec2(gl_FragCoord.x, height - 1 - int(gl_FragCoord.y));
	color = vec4(0.0);
	float w = wdata[weight_offset + gid[p.y * width + p.x]];
	if (w == 0.0)
		return;
	Gather g = unpack_gather(texelFetch(gbuf0, p, 0), texelFetch(gbuf1, p, 0),
				 texelFetch(gbuf2, p, 0), texelFetch(gbuf3, p, 0));
	Vpl v = unpack_vpl(vpl_u[0], vpl_u[1], vpl_u[2], vpl_u[3], vpl_u[4], vpl_u[5]);
	vec3 val, dir;
	float dist;
	if (!shade(g, v, dmin, val, dir, dist))
		return;
	float vis;
	if (v.type == 2) {
		vis = ortho_visibility(g.pos + g.nrm * ortho_texel);
	} else {
		vec3 q = g.pos + g.nrm * (dist * texel);
		vis = cube_visibility(v.pos, q);
	}
	color = vec4(val * (w * vis), 0.0);
}
