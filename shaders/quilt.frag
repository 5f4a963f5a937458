#version 430 core
// The quilt of an atlas stored with its views side by side per pixel
// (INTERLEAVED in raymarch.frag and sweep.comp: pixel (x, y) of view v at
// texel (x N + v, y)), for reading the atlas back: one fragment per quilt
// pixel copies its view's texel. Unused quilt tiles are black.
// Uniforms: u_atlas (the interleaved atlas), u_layout (quilt columns, rows),
//   u_inv_tile_size (1/px), u_views (N).
// Output: f_color.
#include "common.glsl"

uniform sampler2D u_atlas;
uniform ivec2 u_layout;
uniform vec2 u_inv_tile_size;
uniform int u_views;

out vec4 f_color;

void main() {
    vec2 pixel = gl_FragCoord.xy;
    vec2 tile = floor(pixel * u_inv_tile_size);
    int view = int((float(u_layout.y - 1) - tile.y) * float(u_layout.x) + tile.x);
    if (view >= u_views) {
        f_color = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    ivec2 at = ivec2(floor(pixel - tile / u_inv_tile_size));
    f_color = texelFetch(u_atlas, ivec2(at.x * u_views + view, at.y), 0);
}
