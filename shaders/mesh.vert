#version 330
#include "common.glsl"

uniform mat4 u_view_proj;
uniform mat4 u_light_vp;
uniform float u_normal_bias;     // metres along the normal for the shadow lookup (against acne)

in vec3 in_position;             // body frame
in vec3 in_normal;               // body frame
in vec2 in_uv;
in float in_interior;            // 1 for faces created by fracture
in float in_body;                // body slot in u_bodies

out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
flat out float v_interior;   // per face: no interpolation (llvmpipe sets up and interpolates what is not flat)
flat out vec3 v_color;         // linear, per body
out vec4 v_light;

invariant gl_Position;           // same depth as the pre-pass (shadow.vert), which runs first

void main() {
    int b = int(in_body + 0.5);
    vec4 p = body_texel(b, 0);
    if (p.w < 0.5) { gl_Position = HIDDEN; return; }
    vec4 q = body_texel(b, 1);
    vec4 c = body_texel(b, 2);
    vec3 world = p.xyz + quat_rotate(q, in_position);
    vec3 n = normalize(quat_rotate(q, in_normal));
    v_world = world;
    v_normal = n;
    v_uv = in_uv;
    v_interior = in_interior;
    v_color = c.rgb * c.rgb;       // sRGB-ish -> linear (gamma 2)
    v_light = u_light_vp * vec4(world + n * u_normal_bias, 1.0);
    gl_Position = u_view_proj * vec4(world, 1.0);
}
