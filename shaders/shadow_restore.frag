#version 330
// Copies the resting casters' depth map texel for texel (its compare mode off).
uniform sampler2D u_resting;

void main() {
    gl_FragDepth = texelFetch(u_resting, ivec2(gl_FragCoord.xy), 0).r;
}
