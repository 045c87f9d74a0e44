#version 330
#include "lighting.glsl"
#include "noise.glsl"

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
flat in float v_interior;
flat in vec3 v_color;
in vec4 v_light;

out vec4 f_color;

// Interior (fracture) faces: rough, darker, warmer stone with noise from the planar UV.
const vec3 STONE = vec3(0.25, 0.16, 0.096);   // linear

void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    float shadow = shadow_factor(v_light);
    // Interior faces: two octaves of value noise, the fine one also giving the darker specks. The two
    // materials are blended by a 0/1 weight, not branched: llvmpipe runs both sides of a branch for every
    // pixel, so a branch paid for the noise *and* two lighting evaluations; now one evaluation
    float inside = step(0.5, v_interior);
    float fine = value_noise(v_uv * 23.0 + 7.3);
    float g = 0.65 * value_noise(v_uv * 8.0) + 0.35 * fine;
    float speck = smoothstep(0.78, 0.92, fine);
    vec3 stone = mix(v_color * 0.3, STONE, 0.6) * (0.70 + 0.55 * g) * (1.0 - 0.25 * speck);
    vec3 rgb = blinn_phong(mix(v_color, stone, inside), n, v_world, mix(0.30, 0.04, inside), mix(48.0, 6.0, inside),
                           shadow);
    f_color = vec4(finish(rgb, v_world), 1.0);
}
