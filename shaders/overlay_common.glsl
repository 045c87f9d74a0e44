// Screen-space helpers shared by the overlay programs (text/panels and the frame-time graph).
// Positions are window pixels from the top-left corner.
uniform vec2 u_screen;            // framebuffer size in pixels

vec4 pixel_to_clip(vec2 p) {
    return vec4(p.x / u_screen.x * 2.0 - 1.0, 1.0 - p.y / u_screen.y * 2.0, 0.0, 1.0);
}
