// Blinn-Phong, one directional light with a PCF shadow map, hemisphere ambient, fog, gamma.
uniform vec3 u_light_dir;        // unit vector towards the light (world)
uniform vec3 u_light_color;      // linear
uniform vec3 u_ambient_sky;      // linear
uniform vec3 u_ambient_ground;   // linear
uniform vec3 u_eye;
uniform vec3 u_sky_linear;       // the clear colour, linear (fog blends into it)
uniform float u_fog_density;
uniform sampler2DShadow u_shadow;
uniform vec2 u_shadow_texel;     // 1 / shadow map size
uniform float u_shadow_on;       // 0: no shadow map this frame

#ifndef PCF_TAPS
#define PCF_TAPS 5
#endif

// Gamma 2.0 instead of 2.2: square / square root are far cheaper than pow on a
// CPU rasteriser (llvmpipe) and look the same to the eye.
vec3 to_linear(vec3 c) { return c * c; }

float shadow_factor(vec4 light_clip) {
    if (u_shadow_on < 0.5) return 1.0;
    vec3 p = light_clip.xyz / light_clip.w * 0.5 + 0.5;
    if (p.x <= 0.0 || p.x >= 1.0 || p.y <= 0.0 || p.y >= 1.0) return 1.0;
    p.z = clamp(p.z, 0.0, 1.0);
    // Each lookup is a hardware 2x2 bilinear comparison (linear filter + compare mode).
#if PCF_TAPS == 0
    return 1.0;    // variant for surfaces outside the shadow map's footprint
#elif PCF_TAPS == 1
    return texture(u_shadow, p);
#elif PCF_TAPS == 4
    // 4 taps on a rotated grid: a ~3-texel soft edge for 4 fetches.
    vec2 t = u_shadow_texel;
    float s = texture(u_shadow, vec3(p.xy + vec2(-1.0, -0.4) * t, p.z));
    s += texture(u_shadow, vec3(p.xy + vec2( 0.4, -1.0) * t, p.z));
    s += texture(u_shadow, vec3(p.xy + vec2( 1.0,  0.4) * t, p.z));
    s += texture(u_shadow, vec3(p.xy + vec2(-0.4,  1.0) * t, p.z));
    return s * 0.25;
#else
    // centre (weighted 2) plus 4 rotated taps: a softer ~4-texel penumbra.
    vec2 t = u_shadow_texel;
    float s = 2.0 * texture(u_shadow, p);
    s += texture(u_shadow, vec3(p.xy + vec2(-1.5, -0.5) * t, p.z));
    s += texture(u_shadow, vec3(p.xy + vec2( 0.5, -1.5) * t, p.z));
    s += texture(u_shadow, vec3(p.xy + vec2( 1.5,  0.5) * t, p.z));
    s += texture(u_shadow, vec3(p.xy + vec2(-0.5,  1.5) * t, p.z));
    return s / 6.0;
#endif
}

vec3 blinn_phong(vec3 albedo, vec3 n, vec3 world, float spec_strength, float shininess, float shadow) {
    vec3 l = u_light_dir;
    vec3 v = normalize(u_eye - world);
    vec3 h = normalize(l + v);
    float ndl = max(dot(n, l), 0.0);
    float spec = ndl > 0.0 ? pow(max(dot(n, h), 0.0), shininess) * spec_strength * (shininess + 8.0) / 25.0 : 0.0;
    vec3 ambient = mix(u_ambient_ground, u_ambient_sky, clamp(n.y * 0.5 + 0.5, 0.0, 1.0));
    return albedo * (ambient + u_light_color * ndl * shadow) + u_light_color * spec * shadow;
}


float fog_amount(vec3 world) {
    // x / (1 + x): the shape of 1 - exp(-x) near the camera for one division
    float x = length(u_eye - world) * u_fog_density;
    return x / (1.0 + x);
}

// extended Reinhard tone curve (white point 2.5) on an exposure of 1.5: highlights
// roll off instead of clipping. Renderer.tone_map is the same curve in numpy.
vec3 tone_map(vec3 linear_rgb) {
    vec3 e = linear_rgb * 1.5;
    return e * (1.0 + e * 0.16) / (1.0 + e);
}

// tone curve, then fog (so the far ground meets the sky colour), then gamma 2
vec3 finish(vec3 linear_rgb, vec3 world) {
    vec3 c = mix(tone_map(linear_rgb), u_sky_linear, fog_amount(world));
    return sqrt(max(c, vec3(0.0)));
}
