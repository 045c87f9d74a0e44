// Per-body data lives in an RGBA32F texture, BODY_TEXELS texels per body,
// BODIES_PER_ROW bodies per row:
//   texel 0: position.xyz, visible (1/0)
//   texel 1: orientation quaternion (x, y, z, w)
//   texel 2: colour rgb (sRGB), casts shadow (1/0)
//   texel 3: moving (1/0: its pose changed in the last few frames; the shadow map's moving part), rest reserved
uniform sampler2D u_bodies;

const int BODY_TEXELS = 4;
const int BODY_ROW_SHIFT = 8;          // 256 bodies per row -> texture width 1024
const int BODY_ROW_MASK = 255;

vec4 body_texel(int body, int k) {
    return texelFetch(u_bodies, ivec2((body & BODY_ROW_MASK) * BODY_TEXELS + k, body >> BODY_ROW_SHIFT), 0);
}

vec3 quat_rotate(vec4 q, vec3 v) {
    vec3 t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

// A vertex position outside every clip plane: the whole triangle is clipped away.
const vec4 HIDDEN = vec4(2.0, 2.0, 2.0, 1.0);
