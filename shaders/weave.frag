#version 430 core
// The weave: each subpixel of the panel shows the view its lens sends to the
// eye (van Berkel 1999). Oracle: renderer/weave.py, same formula, same
// modulo reduction (float32 here keeps its precision because both big terms
// are reduced modulo the pitch before they are subtracted).
//     phase = frac((k + 0.5 + k_off - 3 (y + 0.5) tan_slant) / X),  view = phase * N
// k = 3x + p is the physical subpixel column; channel c sits at p = c (RGB)
// or p = 2 - c (BGR). Each subpixel samples its view at its own centre.
//
// Uniforms: u_atlas (quilt), u_layout, u_tile_size, u_atlas_size (px),
//   u_panel_size (px), u_views, u_pitch (X, subpixels), u_tan_slant,
//   u_offset (k_off, subpixels), u_bgr, u_invert.
// Defines: BLEND_LINEAR (1: blend adjacent views, 0: nearest view). A define,
//   not a uniform: llvmpipe runs both sides of a uniform branch, which
//   doubled the cost of the weave.
// Output: f_color, one fragment per panel pixel.
#include "common.glsl"

uniform sampler2D u_atlas;
uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_atlas_size;
uniform vec2 u_panel_size;
uniform int u_views;
uniform float u_pitch;
uniform float u_tan_slant;
uniform float u_offset;
uniform int u_bgr;
uniform int u_invert;

out vec4 f_color;

float view_position(float k, float y) {
    float along = mod(k + 0.5 + u_offset, u_pitch);
    float slant = mod(3.0 * (y + 0.5) * u_tan_slant, u_pitch);
    float view = fract((along - slant) / u_pitch) * float(u_views);
    return u_invert != 0 ? float(u_views) - view : view;
}

float sample_view(int view, float k, float y, int channel) {
    vec2 at = vec2((k + 0.5) / (3.0 * u_panel_size.x), (y + 0.5) / u_panel_size.y) * u_tile_size;
    at = clamp(at, vec2(0.5), u_tile_size - 0.5);  // never bleed into the neighbouring tile
    vec2 texel = tile_origin(view, u_layout, u_tile_size) + at;
    return textureLod(u_atlas, texel / u_atlas_size, 0.0)[channel];
}

void main() {
    vec2 pixel = floor(gl_FragCoord.xy);
    vec3 rgb;
    for (int c = 0; c < 3; ++c) {
        float k = 3.0 * pixel.x + float(u_bgr != 0 ? 2 - c : c);
        float position = view_position(k, pixel.y);
#if BLEND_LINEAR
        // Blend the two views whose centres bracket the position; hold the
        // end views instead of blending across the lens wrap.
        float centred = position - 0.5;
        float first = floor(centred);
        float weight = centred - first;
        if (first < 0.0 || first >= float(u_views - 1)) weight = 0.0;
        int v0 = clamp(int(first), 0, u_views - 1);
        int v1 = min(v0 + 1, u_views - 1);
        rgb[c] = mix(sample_view(v0, k, pixel.y, c), sample_view(v1, k, pixel.y, c), weight);
#else
        int view = clamp(int(floor(position)), 0, u_views - 1);
        rgb[c] = sample_view(view, k, pixel.y, c);
#endif
    }
    f_color = vec4(rgb, 1.0);
}
