#version 330
// A large square in the XZ plane at height u_ground_y, centred under u_center.

uniform mat4 u_view_proj;
uniform mat4 u_light_vp;
uniform float u_ground_y;
uniform float u_half_size;
uniform vec2 u_center;
uniform float u_normal_bias;

in vec2 in_corner;               // (-1..1, -1..1)

out vec3 v_world;
out vec4 v_light;

void main() {
    vec3 world = vec3(u_center.x + in_corner.x * u_half_size, u_ground_y, u_center.y + in_corner.y * u_half_size);
    v_world = world;
    v_light = u_light_vp * vec4(world + vec3(0.0, u_normal_bias, 0.0), 1.0);
    gl_Position = u_view_proj * vec4(world, 1.0);
}
