#version 330
// The shadow map's restore pass: one triangle over the whole target (no vertex buffer), drawn
// under a scissor rectangle: where moving casters were, the resting casters' depth comes back.
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
