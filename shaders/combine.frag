#version 430 core
// Method "mrt", last pass (the seed's output combiner): every quilt pixel
// finds its view and its place in the view, and copies it from the side's
// texture array (renderer.mrt.layer_table): with h = N / 2 (rounded down),
// views 0..h-1 are the left array's layers h-1..0 and views N-h..N-1 the
// right array's layers 0..h-1 (each side counted from the centre outward).
// The centre view of odd N is the source frame itself (s = 0) and is read
// from the colour texture. Render targets larger than a tile are
// down-sampled here (bilinear), as in the seed.
// Uniforms: u_color (source RGB), u_left, u_right (RGBA arrays), u_layout
//   (quilt columns, rows), u_tile_size, u_inv_tile_size, u_views (N).
// Output: f_color.
#include "common.glsl"

uniform sampler2D u_color;
uniform sampler2DArray u_left;
uniform sampler2DArray u_right;
uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_inv_tile_size;
uniform int u_views;

out vec4 f_color;

void main() {
    vec2 local;
    int view = quilt_view(gl_FragCoord.xy, u_layout, u_tile_size, u_inv_tile_size, local);
    if (view >= u_views) {
        f_color = vec4(0.0, 0.0, 0.0, 1.0);  // unused quilt tile
        return;
    }
    vec2 uv = (local + 0.5) * u_inv_tile_size;
    int half_views = u_views / 2;
    vec3 rgb;
    if (view < half_views) {
        rgb = textureLod(u_left, vec3(uv, float(half_views - 1 - view)), 0.0).rgb;
    } else if (view >= u_views - half_views) {
        rgb = textureLod(u_right, vec3(uv, float(view - (u_views - half_views))), 0.0).rgb;
    } else {
        rgb = textureLod(u_color, uv, 0.0).rgb;
    }
    f_color = vec4(rgb, 1.0);
}
