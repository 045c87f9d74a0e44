#version 330
// Frame-time graph: untextured, vertex-coloured triangles in window pixels.
#include "overlay_common.glsl"

in vec2 in_pos;
in vec4 in_color;

out vec4 v_color;

void main() {
    v_color = in_color;
    gl_Position = pixel_to_clip(in_pos);
}
