#version 330
// Depth only: the shadow map (casters, light's matrix) and the main pass's depth pre-pass
// (every body, camera's matrix) share this program and the vertex array.
#include "common.glsl"

uniform mat4 u_light_vp;        // the light's view-projection; the camera's for the depth pre-pass
uniform float u_all_bodies;      // 1: draw every visible body (depth pre-pass), 0: shadow casters only
uniform float u_subset;          // casters: 0 every one, 1 the resting ones only, 2 the moving ones only

invariant gl_Position;           // the pre-pass depth must equal the main pass's (mesh.vert) exactly

in vec3 in_position;
in float in_body;

void main() {
    int b = int(in_body + 0.5);
    vec4 p = body_texel(b, 0);
    vec4 c = body_texel(b, 2);
    if (p.w < 0.5 || (c.w < 0.5 && u_all_bodies < 0.5)) { gl_Position = HIDDEN; return; }
    float moving = body_texel(b, 3).x;
    if ((u_subset > 0.5 && u_subset < 1.5 && moving > 0.5) || (u_subset > 1.5 && moving < 0.5)) {
        gl_Position = HIDDEN; return;
    }
    vec4 q = body_texel(b, 1);
    vec3 world = p.xyz + quat_rotate(q, in_position);
    gl_Position = u_light_vp * vec4(world, 1.0);
}
