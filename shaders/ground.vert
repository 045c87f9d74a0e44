#version 330
// The ground: quads in the plane y = u_ground_y, corners given as world (x, z).

uniform mat4 u_view_proj;
uniform mat4 u_light_vp;
uniform float u_ground_y;
uniform float u_normal_bias;

in vec2 in_xz;

out vec3 v_world;
out vec4 v_light;

void main() {
    vec3 world = vec3(in_xz.x, u_ground_y, in_xz.y);
    v_world = world;
    v_light = u_light_vp * vec4(world + vec3(0.0, u_normal_bias, 0.0), 1.0);
    gl_Position = u_view_proj * vec4(world, 1.0);
}
