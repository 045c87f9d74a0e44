#version 330
#include "lighting.glsl"
#include "noise.glsl"

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
in float v_interior;
in vec3 v_color;
in vec4 v_light;

out vec4 f_color;

// Interior (fracture) faces: rough, darker, warmer stone with noise from the planar UV.
const vec3 STONE = vec3(0.25, 0.16, 0.096);   // linear

void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    float shadow = shadow_factor(v_light);
    vec3 rgb;
    if (v_interior > 0.5) {
        // two octaves of value noise; the fine one also gives the darker specks
        // (llvmpipe runs both sides of a branch, so every body fragment pays for this)
        float fine = value_noise(v_uv * 23.0 + 7.3);
        float g = 0.65 * value_noise(v_uv * 8.0) + 0.35 * fine;
        float speck = smoothstep(0.78, 0.92, fine);
        vec3 albedo = mix(v_color * 0.3, STONE, 0.6) * (0.70 + 0.55 * g) * (1.0 - 0.25 * speck);
        rgb = blinn_phong(albedo, n, v_world, 0.04, 6.0, shadow);
    } else {
        rgb = blinn_phong(v_color, n, v_world, 0.30, 48.0, shadow);
    }
    f_color = vec4(finish(rgb, v_world), 1.0);
}
