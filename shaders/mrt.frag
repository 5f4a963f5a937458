#version 430 core
// Method "mrt" (the seed's algorithm, thesis §2.2.3-2.2.4.3): one pass of
// MRT_VIEWS views through multiple render targets. The grid (mesh.vert) is
// sheared for the pass's base view; output i is the view i steps further
// out, made by "pulling" the texture: texcoord + vec2(mod * i, 0) with
//     mod = u_pull * (n - c)        (renderer.mrt.pull_per_view, signed by side)
// Only output 0 is exact; the others keep the base view's geometry and
// occlusion, which is where the seed's artifacts come from.
//
// Choice where the thesis is vague: it reads the fragment's height "through
// gl_FragCoord". Read as the depth map at gl_FragCoord.xy, the fragment's
// place in the view, that is up to s*D pixels from the source point the
// fragment shows (0.4-4.6 dB worse on the ground-truth scenes); read as
// gl_FragCoord.z, the fragment's own depth (z = 1 - 2n in mesh.vert), it is
// the height interpolated across the triangle, within 0.3 dB of what we read
// (either would do): the nearness at the fragment's source coordinate v_uv,
// the height the vertex shader displaced it by.
// Its empirical damping constant is not needed (the model gives the exact pull).
//
// Uniforms: u_color (RGB, linear), u_nearness (R32F, NEAREST), u_pull (texture u
//   per view step per unit of n - c), u_convergence (c).
// Defines: MRT_VIEWS (outputs of this program: the seed compiles one shader per
//   count because a fixed output count is faster than a GL-limit-sized array).
// Inputs: v_uv. Outputs: f_view[MRT_VIEWS], locations 0..MRT_VIEWS-1.
uniform sampler2D u_color;
uniform sampler2D u_nearness;
uniform float u_pull;
uniform float u_convergence;

in vec2 v_uv;
layout(location = 0) out vec4 f_view[MRT_VIEWS];

void main() {
    float n = textureLod(u_nearness, v_uv, 0.0).r;
    float mod_u = u_pull * (n - u_convergence);
    for (int i = 0; i < MRT_VIEWS; ++i) {
        f_view[i] = vec4(textureLod(u_color, v_uv + vec2(mod_u * float(i), 0.0), 0.0).rgb, 1.0);
    }
}
