#version 430 core
// The weave: each subpixel of the panel shows the view its lens sends to the
// eye (van Berkel 1999). Oracle: renderer/weave.py, same formula, same
// modulo reduction (float32 here keeps its precision because both big terms
// are reduced modulo the pitch before they are subtracted).
//     phase = frac((k + 0.5 + k_off - 3 (y + 0.5) tan_slant) / X),  view = phase * N
// k = 3x + p is the physical subpixel column; channel c sits at p = c (RGB)
// or p = 2 - c (BGR). Each subpixel samples its view at its own centre.
//
// Uniforms: u_atlas (quilt), u_layout, u_tile_size (px), u_inv_atlas_size
//   (1/px), u_tile_scale (tile px per subpixel column and per panel row),
//   u_views, u_pitch_hi + u_pitch_lo (the pitch X in subpixels, split for
//   exact reduction), u_inv_pitch, u_tan_hi + u_tan_lo (tan(slant), split alike),
//   u_offset (k_off, subpixels), u_bgr, u_invert. Reciprocals come from
//   Python: on llvmpipe every division here showed in the frame time.
// Defines: BLEND_LINEAR (1: blend adjacent views, 0: nearest view). A define,
//   not a uniform: llvmpipe runs both sides of a uniform branch, which
//   doubled the cost of the weave. SRGB_BLEND (1: the atlas holds sRGB codes,
//   blended in linear light; 0: values blended as they are, e.g. linear EXR).
// Output: f_color, one fragment per panel pixel.
#include "common.glsl"

uniform sampler2D u_atlas;
uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_inv_atlas_size;
uniform vec2 u_tile_scale;
uniform int u_views;
uniform float u_pitch_hi;
uniform float u_pitch_lo;
uniform float u_inv_pitch;
uniform float u_tan_hi;
uniform float u_tan_lo;
uniform float u_offset;
uniform int u_bgr;
uniform int u_invert;

out vec4 f_color;

// x - X floor(x / X): the reduction modulo the pitch that keeps float32 precise.
// X is split as X_hi + X_lo with X_hi holding few enough bits that n X_hi is
// exact for any lens count n on a panel (Cody and Waite): a plain float32 X
// times n ~ 700 lenses drifts by 1e-3 of a view across a 4K panel.
vec3 reduce(vec3 x) {
    vec3 n = floor(x * u_inv_pitch);
    precise vec3 r = (x - n * u_pitch_hi) - n * u_pitch_lo;
    return r;
}
float reduce(float x) {
    float n = floor(x * u_inv_pitch);
    precise float r = (x - n * u_pitch_hi) - n * u_pitch_lo;
    return r;
}

// Fractional view position of the three subpixels (columns k) of one pixel in row y.
// Each large term is reduced before anything small is added to it: k + 0.5
// at k ~ 11520 (a 4K row) would already round to 1e-3 of a subpixel, and the
// slant term is split the same way as the pitch (u_tan_hi holds few bits).
vec3 view_positions(vec3 k, float y) {
    vec3 along = reduce(reduce(k) + (0.5 + u_offset));
    float rows = 3.0 * (y + 0.5);
    float slant = reduce(reduce(rows * u_tan_hi) + rows * u_tan_lo);
    vec3 view = fract((along - slant) * u_inv_pitch) * float(u_views);
    return u_invert != 0 ? float(u_views) - view : view;
}

// View `view` sampled at the centre of subpixel column k in row y.
vec4 sample_view(int view, float k, float y) {
    vec2 at = vec2(k + 0.5, y + 0.5) * u_tile_scale;
    at = clamp(at, vec2(0.5), u_tile_size - 0.5);  // never bleed into the neighbouring tile
    vec2 texel = tile_origin(view, u_layout, u_tile_size) + at;
    return textureLod(u_atlas, texel * u_inv_atlas_size, 0.0);
}

#if BLEND_LINEAR
// Blend the two views whose centres bracket the position; hold the end views
// instead of blending across the lens wrap.
vec4 shown(float position, float k, float y) {
    float centred = position - 0.5;
    float first = floor(centred);
    float weight = (first < 0.0 || first >= float(u_views - 1)) ? 0.0 : centred - first;
    int v0 = clamp(int(first), 0, u_views - 1);
    int v1 = min(v0 + 1, u_views - 1);
    vec4 a = sample_view(v0, k, y);
    vec4 b = sample_view(v1, k, y);
#if SRGB_BLEND
    // Light adds linearly: blend intensities, not sRGB code values.
    return vec4(linear_to_srgb(mix(srgb_to_linear(a.rgb), srgb_to_linear(b.rgb), weight)), 1.0);
#else
    return mix(a, b, weight);
#endif
}
#else
vec4 shown(float position, float k, float y) {
    return sample_view(clamp(int(floor(position)), 0, u_views - 1), k, y);
}
#endif

void main() {
    vec2 pixel = floor(gl_FragCoord.xy);
    // Physical subpixel column of the R, G and B channel of this pixel.
    vec3 k = 3.0 * pixel.x + (u_bgr != 0 ? vec3(2.0, 1.0, 0.0) : vec3(0.0, 1.0, 2.0));
    vec3 position = view_positions(k, pixel.y);
    f_color = vec4(shown(position.r, k.r, pixel.y).r,
                   shown(position.g, k.g, pixel.y).g,
                   shown(position.b, k.b, pixel.y).b,
                   1.0);
}
