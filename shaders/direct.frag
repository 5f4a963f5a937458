#version 430 core
// Method "direct": no atlas. Each subpixel of the panel finds the fractional
// view position its lens shows (lens.glsl) and synthesizes its own colour
// straight from the V+D textures by the backward search of synthesis.glsl,
// at the camera position of that view and at the subpixel's own centre.
//   nearest (BLEND_LINEAR 0): the camera of the view lens.glsl's nearest_view
//     gives (floor(p), inverted ceil(p) - 1), as the atlas path shows it;
//   linear (BLEND_LINEAR 1): the continuous camera s(p) = 2 (p - 1/2) / (N - 1) - 1,
//     held at the end views like the atlas path's blend, so each subpixel
//     sees its own position in the cone instead of a mix of two views.
// The three subpixels of a pixel share one local depth range (synthesis.glsl).
//
// Uniforms: those of lens.glsl and synthesis.glsl, plus u_panel_size (px).
// Defines: BLEND_LINEAR, MIRROR (lens.glsl), and those of synthesis.glsl.
// Output: f_color, one fragment per panel pixel.
#include "common.glsl"
#include "lens.glsl"
#include "synthesis.glsl"

uniform vec2 u_panel_size;

out vec4 f_color;

float camera_at(float position) {
#if BLEND_LINEAR
    if (u_views == 1) {
        return 0.0;
    }
    return clamp(2.0 * (position - 0.5) / float(u_views - 1) - 1.0, -1.0, 1.0);
#else
    return camera_position(nearest_view(position), u_views);
#endif
}

void main() {
    vec2 pixel = floor(gl_FragCoord.xy);
    vec3 k = subpixel_columns(pixel.x);
    vec3 position = view_positions(k, pixel.y);
    vec2 r = view_coordinate(k.r, pixel.y, u_panel_size);
    vec2 g = view_coordinate(k.g, pixel.y, u_panel_size);
    vec2 b = view_coordinate(k.b, pixel.y, u_panel_size);
    vec3 s = vec3(camera_at(position.r), camera_at(position.g), camera_at(position.b));
    // One local range for the three searches of the pixel: the union of the
    // stretches their rays can sample (they lie within a few pixels of each
    // other), read once instead of three times.
    vec3 u = vec3(r.x, g.x, b.x);
    vec3 shift = s * (u_max_disparity * u_inv_source_width);
    vec3 near_end = (u + shift * (u_nearness_range.y - u_convergence)) * u_source_width;
    vec3 far_end = (u + shift * (u_nearness_range.x - u_convergence)) * u_source_width;
    vec3 low = min(near_end, far_end);
    vec3 high = max(near_end, far_end);
    vec2 span = blocks_range(u_nearness_blocks, min(low.x, min(low.y, low.z)),
                             max(high.x, max(high.y, high.z)), r.y, u_nearness_range);
    f_color = vec4(synthesize_in(r, s.r, span).r,
                   synthesize_in(g, s.g, span).g,
                   synthesize_in(b, s.b, span).b,
                   1.0);
}
