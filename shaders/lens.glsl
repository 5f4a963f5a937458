// The lens: which fractional view position each subpixel of the panel shows
// (van Berkel 1999). Oracle: renderer/weave.py, same formula, same modulo
// reduction (float32 here keeps its precision because both big terms are
// reduced modulo the pitch before they are subtracted).
//     phase = frac((k + 0.5 + k_off - 3 (y + 0.5) tan_slant) / X),  view = phase * N
// k = 3x + p is the physical subpixel column; channel c sits at p = c (RGB)
// or p = 2 - c (BGR). Shared by weave.frag and direct.frag.
//
// Uniforms: u_views, u_pitch_hi + u_pitch_lo (the pitch X in subpixels, split
//   for exact reduction), u_inv_pitch, u_tan_hi + u_tan_lo (tan(slant), split
//   alike), u_offset (k_off, subpixels), u_bgr, u_invert, u_mirror (1 per
//   axis where the panel shows the picture mirrored, read when MIRROR is 1).
uniform int u_views;
uniform float u_pitch_hi;
uniform float u_pitch_lo;
uniform float u_inv_pitch;
uniform float u_tan_hi;
uniform float u_tan_lo;
uniform float u_offset;
uniform int u_bgr;
uniform int u_invert;
uniform vec2 u_mirror;

// x - X floor(x / X): the reduction modulo the pitch that keeps float32 precise.
// X is split as X_hi + X_lo with X_hi holding few enough bits that n X_hi is
// exact for any lens count n on the panel (Cody and Waite; the bits per panel
// from renderer.weave.split_bits): a plain float32 X times n ~ 700 lenses
// drifts by 1e-3 of a view across a 4K panel.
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

// The view a subpixel at `position` shows in nearest mode (renderer.weave.
// nearest_views): an inverting lens mirrors the order view for view, so its
// positions take the lower view on a boundary between two (ceil - 1), or
// view 0 would never show where positions are whole numbers.
int nearest_view(float position) {
    int view = u_invert != 0 ? int(ceil(position)) - 1 : int(floor(position));
    return clamp(view, 0, u_views - 1);
}

// Physical subpixel column of the R, G and B channel of pixel column x.
vec3 subpixel_columns(float x) {
    return 3.0 * x + (u_bgr != 0 ? vec3(2.0, 1.0, 0.0) : vec3(0.0, 1.0, 2.0));
}

// Where in its view a subpixel looks, normalised: its own centre, mirrored
// on panels that show the picture mirrored (the lens phase stays as it is).
vec2 view_coordinate(float k, float y, vec2 panel_size) {
    vec2 at = vec2((k + 0.5) / (3.0 * panel_size.x), (y + 0.5) / panel_size.y);
#if MIRROR
    at = mix(at, 1.0 - at, u_mirror);
#endif
    return at;
}
