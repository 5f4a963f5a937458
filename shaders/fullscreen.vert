#version 430 core
// One triangle that covers the viewport, made from gl_VertexID alone (no
// vertex buffer). Fragment shaders work from gl_FragCoord.
// Inputs: none. Outputs: gl_Position.
void main() {
    vec2 corner = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
