#version 430 core
// Method "raymarch": backward per-pixel view synthesis (synthesis.glsl),
// every view in one pass, one fragment per atlas pixel.
//
// Uniforms: those of synthesis.glsl, plus u_layout (quilt columns, rows),
//   u_tile_size (px), u_inv_tile_size (1/px), u_views (N), u_inv_views (1/N).
// Defines: those of synthesis.glsl, plus INTERLEAVED (1: the views side by
//   side per pixel, common.glsl's side_by_side_texel, for a panel alone;
//   0: quilt tiles).
// Output: f_color.
#include "common.glsl"
#include "synthesis.glsl"

uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_inv_tile_size;
uniform int u_views;
uniform float u_inv_views;

out vec4 f_color;

void main() {
    // Float arithmetic, multiplications by reciprocals: on llvmpipe divisions
    // and integer arithmetic here cost as much as a texture fetch.
    vec2 local;
#if INTERLEAVED
    // Neighbouring fragments are neighbouring views of one place: their
    // searches read the same few source pixels and take as many steps.
    int view = side_by_side_view(gl_FragCoord.xy, u_views, u_inv_views, local);
#else
    int view = quilt_view(gl_FragCoord.xy, u_layout, u_tile_size, u_inv_tile_size, local);
    if (view >= u_views) {
        f_color = vec4(0.0, 0.0, 0.0, 1.0);  // unused quilt tile
        return;
    }
#endif
    // The same expression either way: both storages give the same views, bit for bit.
    vec2 uv = (local + 0.5) * u_inv_tile_size;
    f_color = vec4(synthesize(uv, camera_position(view, u_views)), 1.0);
}
