#version 450 core
// Every VPL's contribution to one gather point (in uniforms), with
// visibility from the cube map rendered at that gather point.
#include "shade.glsl"

layout(local_size_x = 64) in;
layout(std430, binding = 1) readonly buffer Vpls { vec4 vdata[]; };
layout(std430, binding = 2) writeonly buffer Rows { float rows[]; };

uniform vec4 gather_u[4];
uniform uint out_offset;
uniform uint nvpl;
uniform float dmin;

void main()
{
	uint j = gl_GlobalInvocationID.x;
	if (j >= nvpl)
		return;
	Gather g = unpack_gather(gather_u[0], gather_u[1], gather_u[2], gather_u[3]);
	uint b = 6u * j;
	Vpl v = unpack_vpl(vdata[b], vdata[b + 1u], vdata[b + 2u], vdata[b + 3u], vdata[b + 4u],
			   vdata[b + 5u]);
	vec3 val, dir;
	float dist;
	vec3 res = vec3(0.0);
	if (shade(g, v, dmin, val, dir, dist)) {
		float vis;
		if (v.type == 2) {
			// Lit when nothing at all was drawn in that direction.
			vis = texture(cube_map, vec4(dir, 0.0));
		} else {
			vec3 q = v.pos;
			if (v.type == 0)
				q += v.nrm * (dist * texel);
			vis = cube_visibility(g.pos, q);
		}
		res = val * vis;
	}
	uint o = out_offset + 3u * j;
	rows[o] = res.x;
	rows[o + 1u] = res.y;
	rows[o + 2u] = res.z;
}
