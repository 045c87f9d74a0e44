#version 330
#include "common.glsl"

uniform mat4 u_light_vp;

in vec3 in_position;
in float in_body;

void main() {
    int b = int(in_body + 0.5);
    vec4 p = body_texel(b, 0);
    vec4 c = body_texel(b, 2);
    if (p.w < 0.5 || c.w < 0.5) { gl_Position = HIDDEN; return; }
    vec4 q = body_texel(b, 1);
    gl_Position = u_light_vp * vec4(p.xyz + quat_rotate(q, in_position), 1.0);
}
