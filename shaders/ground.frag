#version 330
#include "lighting.glsl"

// The ground is flat and has one colour, so its lighting is done on the CPU: the
// tone-mapped linear colour fully lit and fully shadowed; per pixel only the
// shadow lookup, the checker/grid pattern and the fog remain (llvmpipe is
// fill-rate bound and the ground covers most of the screen).
uniform vec3 u_ground_lit;
uniform vec3 u_ground_shade;
uniform float u_tile;            // checker tile size in metres

in vec3 v_world;
in vec4 v_light;

out vec4 f_color;

void main() {
    vec2 xz = v_world.xz / u_tile;
    vec2 w = fwidth(xz);
    // Checker, faded out where a tile gets smaller than a few pixels (no moire).
    vec2 cell = floor(xz);
    float checker = mod(cell.x + cell.y, 2.0);
    float fade = 1.0 - smoothstep(0.15, 0.6, max(w.x, w.y));
    // Thin anti-aliased grid lines on tile borders.
    vec2 g = abs(fract(xz - 0.5) - 0.5) / max(w, vec2(1e-4));
    float line = 1.0 - min(min(g.x, g.y), 1.0);
    float pattern = (1.0 + (checker - 0.5) * 0.10 * fade) * (1.0 - 0.22 * line * fade);
    float shadow = shadow_factor(v_light);
    vec3 c = mix(u_ground_shade, u_ground_lit, shadow) * pattern;
    c = mix(c, u_sky_linear, fog_amount(v_world));
    f_color = vec4(sqrt(c), 1.0);
}
