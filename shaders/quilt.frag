#version 430 core
// The quilt of an atlas stored with its views side by side per pixel
// (common.glsl's side_by_side_texel: raymarch.frag and sweep.comp store
// them so for a panel alone), for reading the atlas back: one fragment per
// quilt pixel copies its view's texel. Unused quilt tiles are black.
// Uniforms: u_atlas (the side-by-side views), u_layout (quilt columns, rows),
//   u_tile_size (px), u_inv_tile_size (1/px), u_views (N).
// Output: f_color.
#include "common.glsl"

uniform sampler2D u_atlas;
uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_inv_tile_size;
uniform int u_views;

out vec4 f_color;

void main() {
    vec2 local;
    int view = quilt_view(gl_FragCoord.xy, u_layout, u_tile_size, u_inv_tile_size, local);
    if (view >= u_views) {
        f_color = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    f_color = texelFetch(u_atlas, side_by_side_texel(ivec2(local), view, u_views), 0);
}
