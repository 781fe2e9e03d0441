#version 450 core
// Shadow-map pass of a scene with alpha materials: positions, and for the
// alpha test the base colour's uv, the material and COLOR_0's alpha.
layout(location = 0) in vec3 position;
layout(location = 1) in vec4 uvma; // u, v, material, vertex alpha
uniform mat4 mvp;
out vec2 v_uv;
out float v_alpha;
flat out int v_mat;
void main()
{
	v_uv = uvma.xy;
	v_mat = int(uvma.z + 0.5);
	v_alpha = uvma.w;
	gl_Position = mvp * vec4(position, 1.0);
}
