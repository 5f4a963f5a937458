#version 430 core
// Method "raymarch": backward per-pixel view synthesis, every view of the
// quilt in one pass (one fragment per atlas pixel).
//
// A source point at u_src with nearness n lands in view s at
//     u = u_src - s * D * (n - c) / W            (lenticular.md §1)
// so the view pixel at u sees the first surface met along
//     u_src(n) = u + s * D * (n - c) / W,  n from near to far:
// the first n with nearness(u_src(n)) >= n. Coarse steps find the bracket,
// bisection refines it; stopping at the first hit gives occlusion for free.
// The search spans only the frame's own nearness range [lo, hi]: above hi
// nothing can be hit, and at lo the ray is sure to be at or behind the
// surface, so a narrower span costs fewer steps for the same precision.
//
// Uniforms: u_color (RGB), u_nearness (R32F, NEAREST, holes already filled),
//   u_layout (quilt columns, rows), u_tile_size (px), u_inv_tile_size, u_views (N),
//   u_max_disparity (D, source px), u_convergence (c), u_source_width (W px),
//   u_nearness_range (lo, hi: the frame's nearest and farthest nearness),
//   u_steps_per_pixel (coarse steps per source pixel of search span: the
//   view-to-source scale times the coarse steps per view pixel).
// Defines: REFINE_STEPS (bisection steps before a final secant step).
// Output: f_color.
#include "common.glsl"

uniform sampler2D u_color;
uniform sampler2D u_nearness;
uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_inv_tile_size;
uniform int u_views;
uniform float u_max_disparity;
uniform float u_convergence;
uniform float u_source_width;
uniform float u_steps_per_pixel;
uniform vec2 u_nearness_range;

out vec4 f_color;

// Signed gap between the surface and the ray at nearness n: >= 0 means hit.
float gap(vec2 uv, float shift, float n) {
    return textureLod(u_nearness, vec2(uv.x + shift * (n - u_convergence), uv.y), 0.0).r - n;
}

void main() {
    // Float arithmetic, multiplications by reciprocals: on llvmpipe divisions
    // and integer arithmetic here cost as much as a texture fetch.
    vec2 pixel = gl_FragCoord.xy;
    vec2 tile = floor(pixel * u_inv_tile_size);
    int view = int((float(u_layout.y - 1) - tile.y) * float(u_layout.x) + tile.x);
    if (view >= u_views) {
        f_color = vec4(0.0, 0.0, 0.0, 1.0);  // unused quilt tile
        return;
    }
    vec2 uv = pixel * u_inv_tile_size - tile;
    float s = camera_position(view, u_views);
    float shift = s * u_max_disparity / u_source_width;
    if (shift == 0.0) {
        f_color = vec4(textureLod(u_color, uv, 0.0).rgb, 1.0);
        return;
    }
    float lo = u_nearness_range.x;
    float hi = u_nearness_range.y;
    float span_px = abs(s) * u_max_disparity * (hi - lo);
    int steps = int(clamp(ceil(span_px * u_steps_per_pixel), 1.0, 256.0));
    float above = hi;  // ray still in front of the surface here
    float below = lo;  // ray at or behind the surface here (every nearness is >= lo)
    float gap_above = -1.0;
    float gap_below = 0.0;
    float step = (hi - lo) / float(steps);
    for (int i = 0; i <= steps; ++i) {
        float n = hi - float(i) * step;
        float g = gap(uv, shift, n);
        if (g >= 0.0) {
            below = n;
            gap_below = g;
            break;
        }
        above = n;
        gap_above = g;
    }
    for (int i = 0; i < REFINE_STEPS; ++i) {
        float n = 0.5 * (above + below);
        float g = gap(uv, shift, n);
        if (g >= 0.0) {
            below = n;
            gap_below = g;
        } else {
            above = n;
            gap_above = g;
        }
    }
    // Last step: where the gap, linear between the two ends, crosses zero.
    float t = gap_below / max(gap_below - gap_above, 1e-6);
    float hit = clamp(below + t * (above - below), below, above);
    f_color = vec4(textureLod(u_color, vec2(uv.x + shift * (hit - u_convergence), uv.y), 0.0).rgb, 1.0);
}
