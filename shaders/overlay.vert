#version 330
// On-screen overlay: textured quads (glyphs from the font atlas; panels sample its white texel).
#include "overlay_common.glsl"

in vec2 in_pos;                   // pixels, top-left origin
in vec2 in_uv;                    // atlas texture coordinates
in vec4 in_color;                 // straight (non-premultiplied) RGBA

out vec2 v_uv;
out vec4 v_color;

void main() {
    v_uv = in_uv;
    v_color = in_color;
    gl_Position = pixel_to_clip(in_pos);
}
