#version 430 core
// Method "sweep": forward warping, one row of one view per invocation.
//
// A point at source x with nearness n lands in view s at
//     t = (x + 0.5 - s D (n - c)) * tile_w / W          (lenticular.md §1)
// Along a row, the order of the points settles occlusion by itself
// (McMillan's occlusion-compatible order, for a horizontal shift): when s D > 0
// nearer points move left of farther ones, so a point can only ever cover
// points met before it from the left. Walking the row from the left (from the
// right when s D < 0) and letting every write replace what was there draws
// each view pixel from the nearest surface, with no search and no depth test:
// one depth read per step, one colour read per view pixel written.
//
// Between two neighbouring points the view pixels whose centres they span
// take the colour of the source between them (a rubber sheet). Where the
// sheet folds back (a nearer surface starting), nothing is drawn and the
// nearer points that follow draw over what they cover. Where it tears open
// behind a depth step (a disocclusion: the surface drops by more than
// u_hole_threshold px of shift), HOLES decides, as in synthesis.glsl:
//   HOLES_STRETCH     the sheet stretched across (the edge colour smeared);
//   HOLES_BACKGROUND  the farther side's colour, one source pixel beyond the
//                     step's first far point (an edge pixel mixes both
//                     surfaces), the same in every view.
// Before the first point and after the last, the edge colour continues, as
// the other methods clamp at the frame's border.
//
// With a background layer (BACKGROUND_LAYER 1, HOLES_BACKGROUND; the Declipse
// format's second picture: what the foreground hides), the row of the
// background layer is warped first, its own holes filled as above, and the
// frame's row over it, drawing nothing across its holes: there the
// background layer shows, what raymarch's second search through it finds.
//
// The walk takes one step per u_step source pixels: a view pixel per step at
// the quilt tile's own resolution (a panel-sized quilt: every 5th pixel of a
// 1920-wide source), every pixel when the tiles are as wide as the source.
//
// Where the views go: with INTERLEAVED 0 into their quilt tiles; with
// INTERLEAVED 1 side by side per pixel (common.glsl's side_by_side_texel),
// for a panel alone: the weave reads that faster (README, "Speed").
//
// Uniforms: u_color (RGB, LINEAR), u_nearness (R32F, NEAREST, holes filled),
//   with BACKGROUND_LAYER u_background_color and u_background_nearness alike,
//   u_layout (quilt columns, rows), u_tile (tile px), u_views (N),
//   u_max_disparity (D, source px), u_convergence (c), u_source (W, H px),
//   u_step (source px per step), u_hole_threshold (px of shift).
// Defines: HOLES (HOLES_STRETCH or HOLES_BACKGROUND), BACKGROUND_LAYER (0 or
//   1, only with HOLES_BACKGROUND), IMAGE_FORMAT (the atlas's image format:
//   rgba8, rgba16 or rgba32f), INTERLEAVED (0 or 1).
// Output: the atlas image, every pixel of every view tile written.
#include "common.glsl"

#define HOLES_STRETCH 0
#define HOLES_BACKGROUND 1

layout(local_size_x = 32) in;

uniform sampler2D u_color;
uniform sampler2D u_nearness;
#if BACKGROUND_LAYER
uniform sampler2D u_background_color;
uniform sampler2D u_background_nearness;
#endif
layout(IMAGE_FORMAT, binding = 0) writeonly uniform image2D u_atlas;
uniform ivec2 u_layout;
uniform ivec2 u_tile;
uniform int u_views;
uniform float u_max_disparity;
uniform float u_convergence;
uniform ivec2 u_source;
uniform int u_step;
uniform float u_hole_threshold;

// Warp one row of a layer (`color`, `nearness`) into view `view`. `over`: a
// layer drawn over another, which leaves its holes undrawn.
void warp_row(sampler2D color, sampler2D nearness, int view, int row, bool over) {
    float shift = camera_position(view, u_views) * u_max_disparity;  // source px per unit (n - c)
    float scale = float(u_tile.x) / float(u_source.x);
    float v = (float(row) + 0.5) / float(u_tile.y);
    ivec2 origin = ivec2(tile_origin(view, u_layout, vec2(u_tile)));
    int dir = shift >= 0.0 ? 1 : -1;
    int points = (u_source.x + u_step - 1) / u_step;
    float inv_width = 1.0 / float(u_source.x);

    // The previous point: its view position, source position (uv) and nearness.
    int first_x = dir > 0 ? 0 : u_source.x - 1;
    float previous_u = (float(first_x) + 0.5) * inv_width;
    int source_row = min(int(v * float(u_source.y)), u_source.y - 1);  // NEAREST, as sampled
    float previous_n = texelFetch(nearness, ivec2(first_x, source_row), 0).r;
    float previous_t = dir > 0 ? -1.0 : float(u_tile.x) + 1.0;  // the edge colour before it
    // After a hole, the far side's first pixel is an edge pixel that mixes both
    // surfaces (anti-aliasing in the source): the sheet beyond it samples no
    // nearer than the pixel past it, or the edge draws a halo in the view.
    float nearest_u = dir > 0 ? -1.0 : 2.0;
    bool folded = false;  // the step to the previous point folded back

    for (int i = 0; i <= points; ++i) {
        // Point i: the source pixel i steps along; one past the last continues the edge.
        int sx = clamp(first_x + dir * i * u_step, 0, u_source.x - 1);
        float u = (float(sx) + 0.5) * inv_width;
        float n = texelFetch(nearness, ivec2(sx, source_row), 0).r;
        float t = (float(sx) + 0.5 - shift * (n - u_convergence)) * scale;
        if (i == points) {
            t = dir > 0 ? float(u_tile.x) + 1.0 : -1.0;
            n = previous_n;
        }
        float ahead = (t - previous_t) * float(dir);  // > 0: the sheet goes on; <= 0: it folds
#if HOLES == HOLES_BACKGROUND
        bool hole = (previous_n - n) * abs(shift) > u_hole_threshold;
        float behind = (float(clamp(sx + dir, 0, u_source.x - 1)) + 0.5) * inv_width;
#else
        bool hole = false;
#endif
        if (ahead > 0.0 && !(over && hole)) {
            // The view pixels whose centres lie in (previous_t, t] along dir, nearest
            // first; from [previous_t after a fold, where previous_t is the first
            // point of a nearer surface and its own pixel is that surface's.
            int from_x, to_x;
            if (dir > 0) {
                from_x = folded ? int(ceil(previous_t - 0.5)) : int(floor(previous_t - 0.5)) + 1;
                from_x = max(from_x, 0);
                to_x = min(int(floor(t - 0.5)), u_tile.x - 1);
            } else {
                from_x = folded ? int(floor(previous_t - 0.5)) : int(ceil(previous_t - 0.5)) - 1;
                from_x = min(from_x, u_tile.x - 1);
                to_x = max(int(ceil(t - 0.5)), 0);
            }
            float per_px = 1.0 / (t - previous_t);
            for (int x = from_x; (to_x - x) * dir >= 0; x += dir) {
                float along = (float(x) + 0.5 - previous_t) * per_px;
                float at = mix(previous_u, u, clamp(along, 0.0, 1.0));
                at = dir > 0 ? max(at, nearest_u) : min(at, nearest_u);
#if HOLES == HOLES_BACKGROUND
                at = hole ? behind : at;
#endif
                vec3 seen = textureLod(color, vec2(at, v), 0.0).rgb;
#if INTERLEAVED
                imageStore(u_atlas, side_by_side_texel(ivec2(x, row), view, u_views), vec4(seen, 1.0));
#else
                imageStore(u_atlas, origin + ivec2(x, row), vec4(seen, 1.0));
#endif
            }
        }
#if HOLES == HOLES_BACKGROUND
        nearest_u = hole ? behind : (dir > 0 ? -1.0 : 2.0);
#endif
        folded = ahead <= 0.0;
        previous_t = t;
        previous_u = u;
        previous_n = n;
    }
}

void main() {
    // Neighbouring invocations are neighbouring views of one row: they read the
    // same source pixels, step by step, and (INTERLEAVED) store side by side.
    int id = int(gl_GlobalInvocationID.x);
    int row = id / u_views;
    int view = id - row * u_views;
    if (row >= u_tile.y) {
        return;
    }
#if BACKGROUND_LAYER
    // One invocation writes both layers' pixels of its row, in this order.
    warp_row(u_background_color, u_background_nearness, view, row, false);
    warp_row(u_color, u_nearness, view, row, true);
#else
    warp_row(u_color, u_nearness, view, row, false);
#endif
}
