#version 430 core
// The weave: each subpixel of the panel shows the view its lens sends to the
// eye (van Berkel 1999; the lens formula is in lens.glsl). Each subpixel
// samples its view at its own centre.
//
// Uniforms: those of lens.glsl, plus u_atlas (the views: a quilt, or side by
//   side per pixel with INTERLEAVED), u_layout, u_tile_size
//   (px), u_tile_scale (tile px per subpixel column and per panel row),
//   u_inv_columns (1 / quilt columns). Reciprocals come
//   from Python: on llvmpipe every division here showed in the frame time.
// Defines: BLEND_LINEAR (1: blend adjacent views, 0: nearest view). A define,
//   not a uniform: llvmpipe runs both sides of a uniform branch, which
//   doubled the cost of the weave. SRGB_BLEND (1: the atlas holds sRGB codes,
//   blended in linear light; 0: values blended as they are, e.g. linear EXR).
//   MIRROR (1: the panel shows the picture mirrored, see lens.glsl).
//   INTERLEAVED (1: the atlas holds the views side by side per pixel, as
//   raymarch.frag and sweep.comp write it for a panel; 0: a quilt).
// Output: f_color, one fragment per panel pixel.
#include "common.glsl"
#include "lens.glsl"

uniform sampler2D u_atlas;
uniform ivec2 u_layout;
uniform vec2 u_tile_size;
uniform vec2 u_tile_scale;
uniform float u_inv_columns;

out vec4 f_color;

// Texel `at` of view `view` in the atlas.
ivec2 view_texel(int view, ivec2 at) {
#if INTERLEAVED
    return side_by_side_texel(at, view, u_views);
#else
    return ivec2(tile_origin(view, u_layout, u_tile_size, u_inv_columns)) + at;
#endif
}

// View `view` sampled at the centre of subpixel column k in row y, bilinear
// by hand within the view (clamped at its edges, as GL LINEAR with
// CLAMP_TO_EDGE samples a texture of its own): the same arithmetic for both
// storages, so that the panel does not depend on which one the views are
// in, and the texture's own filter cannot mix neighbouring views.
vec4 sample_view(int view, float k, float y) {
    vec2 at = vec2(k + 0.5, y + 0.5) * u_tile_scale;
#if MIRROR
    at = mix(at, u_tile_size - at, u_mirror);
#endif
    vec2 p = clamp(at, vec2(0.5), u_tile_size - 0.5) - 0.5;
    vec2 base = floor(p);
    vec2 f = p - base;
    ivec2 lo = ivec2(base);
    ivec2 hi = min(lo + 1, ivec2(u_tile_size) - 1);
    vec4 a = texelFetch(u_atlas, view_texel(view, lo), 0);
    vec4 b = texelFetch(u_atlas, view_texel(view, ivec2(hi.x, lo.y)), 0);
    vec4 c = texelFetch(u_atlas, view_texel(view, ivec2(lo.x, hi.y)), 0);
    vec4 d = texelFetch(u_atlas, view_texel(view, hi), 0);
    return mix(mix(a, b, f.x), mix(c, d, f.x), f.y);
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
    return sample_view(nearest_view(position), k, y);
}
#endif

void main() {
    vec2 pixel = floor(gl_FragCoord.xy);
    vec3 k = subpixel_columns(pixel.x);
    vec3 position = view_positions(k, pixel.y);
    f_color = vec4(shown(position.r, k.r, pixel.y).r,
                   shown(position.g, k.g, pixel.y).g,
                   shown(position.b, k.b, pixel.y).b,
                   1.0);
}
