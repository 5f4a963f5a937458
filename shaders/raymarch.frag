#version 430 core
// Method "raymarch": backward per-pixel view synthesis (synthesis.glsl),
// every view of the quilt in one pass (one fragment per atlas pixel).
//
// Uniforms: those of synthesis.glsl, plus u_layout (quilt columns, rows),
//   u_inv_tile_size (1/px), u_views (N).
// Defines: those of synthesis.glsl, plus INTERLEAVED (1: the views side by
//   side per pixel, view v's pixel (x, y) at (x N + v, y), as sweep.comp
//   stores them; 0: quilt tiles).
// Output: f_color.
#include "common.glsl"
#include "synthesis.glsl"

uniform ivec2 u_layout;
uniform vec2 u_inv_tile_size;
uniform int u_views;
uniform float u_inv_views;

out vec4 f_color;

void main() {
    // Float arithmetic, multiplications by reciprocals: on llvmpipe divisions
    // and integer arithmetic here cost as much as a texture fetch.
    vec2 pixel = gl_FragCoord.xy;
#if INTERLEAVED
    // Neighbouring fragments are neighbouring views of one place: their
    // searches read the same few source pixels and take as many steps.
    float x = floor(pixel.x * u_inv_views);
    int view = int(floor(pixel.x) - x * float(u_views));
    vec2 uv = vec2(x + 0.5, pixel.y) * u_inv_tile_size;
#else
    vec2 tile = floor(pixel * u_inv_tile_size);
    int view = int((float(u_layout.y - 1) - tile.y) * float(u_layout.x) + tile.x);
    if (view >= u_views) {
        f_color = vec4(0.0, 0.0, 0.0, 1.0);  // unused quilt tile
        return;
    }
    vec2 uv = pixel * u_inv_tile_size - tile;
#endif
    f_color = vec4(synthesize(uv, camera_position(view, u_views)), 1.0);
}
