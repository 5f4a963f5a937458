#version 430 core
// Method "mesh": colour of the displaced grid at its interpolated source coordinate.
// Uniforms: u_color. Inputs: v_uv. Output: f_color.
uniform sampler2D u_color;

in vec2 v_uv;
out vec4 f_color;

void main() {
    f_color = vec4(textureLod(u_color, v_uv, 0.0).rgb, 1.0);
}
