#version 450 core
// Shared visibility (visclust, clustvis): the members of one cluster,
// unshadowed, times the visibility of the cluster's representative (the
// VPL whose shadow map is bound), added into the accumulation image.
// Visibility is queried once per pixel, then every member is shaded.
#include "shade.glsl"

layout(std430, binding = 1) readonly buffer Vpls { vec4 vdata[]; };
// Per member: (index as uint bits, weight r, g, b).
layout(std430, binding = 3) readonly buffer Members { vec4 mdata[]; };

uniform vec4 rep_u[6];
uniform sampler2D gbuf0, gbuf1, gbuf2, gbuf3;
uniform uint member_count;
uniform float dmin;
uniform int height;
out vec4 color;

void main()
{
	ivec2 p = ivec2(gl_FragCoord.x, height - 1 - int(gl_FragCoord.y));
	Gather g = unpack_gather(texelFetch(gbuf0, p, 0), texelFetch(gbuf1, p, 0),
				 texelFetch(gbuf2, p, 0), texelFetch(gbuf3, p, 0));
	Vpl r = unpack_vpl(rep_u[0], rep_u[1], rep_u[2], rep_u[3], rep_u[4], rep_u[5]);
	color = vec4(0.0);
	if (dot(g.nrm, g.nrm) == 0.0)
		return;
	float vis;
	if (r.type == 2) {
		if (dot(g.nrm, r.nrm) <= 0.0)
			return;
		vis = ortho_visibility(g.pos + g.nrm * ortho_texel);
	} else {
		float dist = length(r.pos - g.pos);
		vec3 q = g.pos + g.nrm * (dist * texel);
		vis = cube_visibility(r.pos, q);
	}
	if (vis <= 0.0)
		return;
	vec3 sum = vec3(0.0);
	for (uint k = 0u; k < member_count; k++) {
		vec4 m = mdata[k];
		uint b = 6u * floatBitsToUint(m.x);
		Vpl v = unpack_vpl(vdata[b], vdata[b + 1u], vdata[b + 2u], vdata[b + 3u],
				   vdata[b + 4u], vdata[b + 5u]);
		vec3 val, dir;
		float d;
		if (shade(g, v, dmin, val, dir, d))
			sum += val * m.yzw;
	}
	color = vec4(sum * vis, 0.0);
}
