// View synthesis by backward search: the colour that the camera at position
// s sees at source coordinate uv. Shared by the methods that synthesize per
// pixel: raymarch.frag (every pixel of every quilt tile) and direct.frag
// (every subpixel of the panel, at its own camera position).
//
// A source point at u_src with nearness n lands in view s at
//     u = u_src - s * D * (n - c) / W            (README, Conventions)
// so the view pixel at u sees the first surface met along
//     u_src(n) = u + s * D * (n - c) / W,  n from near to far:
// the first n with nearness(u_src(n)) >= n. Coarse steps find the bracket,
// bisection refines it, a secant step ends it; keeping the first hit
// gives occlusion for free. The search spans only the layer's own nearness
// range [lo, hi]: above hi nothing can be hit, and at lo the ray is sure to
// be at or behind the surface, so a narrower span costs fewer steps.
//
// Disocclusions. Where the view looks behind a foreground edge, the ray does
// not meet a surface but the side of the depth step: between the two ends of
// its bracket the surface jumps towards the viewer. The jump, in pixels of
// shift, |s| D (n_below - n_above), is how far a mesh triangle across that
// step would stretch; above u_hole_threshold the pixel is a hole and HOLES
// decides what it shows:
//   HOLES_STRETCH     the side of the step (the edge colour smeared across
//                     the hole: what a rubber-sheet mesh shows);
//   HOLES_BACKGROUND  the background continued behind the edge. With a
//                     background layer (BACKGROUND_LAYER) the ray is searched
//                     again through it. Without one (or where the background
//                     layer has a step of its own), the background surface
//                     is taken to go on at the depth it has at the edge, and
//                     to carry the colour of the source pixel one beyond the
//                     last background pixel before the edge (the edge pixel
//                     itself mixes both surfaces). That pixel depends only
//                     on the edge, not on s, so every view fills the same
//                     hole with the same colour and nothing shimmers as the
//                     eye moves through the cone.
//
// Local range (LOCAL_RANGE 1). Before stepping, the search reads the nearest
// and farthest nearness over the stretch of the row its ray can sample
// (u_nearness_blocks holds both per block of NEARNESS_BLOCK pixels), and
// searches only between them: nothing above the nearest can be hit, and at
// the farthest the ray is sure to have hit; where both agree there is
// nothing to search; and a narrower span steps more finely. It pays where
// searches are long (direct, one per subpixel at full resolution: 30 %
// faster on llvmpipe; raymarch into views as large as the source); for the
// short searches of a panel-sized quilt's small views the extra code alone
// cost raymarch 15 %, so the renderer turns it on per draw.
//
// Uniforms: u_color (RGB, LINEAR), u_color_texels (the same texture through
//   a NEAREST sampler: whole texels, one read instead of four), u_nearness
//   (R32F, NEAREST, NaN holes already filled), u_nearness_blocks (RG32F, NEAREST: min and max of each block),
//   u_max_disparity (D, source px), u_convergence (c),
//   u_source_width (W px) and u_inv_source_width (1 / W: llvmpipe pays for
//   every division), u_source_height and u_inv_source_height (H px, 1 / H), u_nearness_range (lo, hi of u_nearness),
//   u_steps_per_source_pixel (coarse steps per source pixel of search span),
//   u_hole_threshold (px of stretch that make a hole);
//   with BACKGROUND_LAYER also u_background_color, u_background_color_texels,
//   u_background_nearness,
//   u_background_blocks, u_background_range;
//   u_prefilter_scale (source px of shift per view step and unit of nearness).
// Defines: REFINE_STEPS, COARSE_STEPS (the most coarse steps of any search
//   in the draw, for a search without branches; 0: a loop as long as each),
//   HOLES (HOLES_STRETCH or HOLES_BACKGROUND), BACKGROUND_LAYER (0 or 1),
//   LOCAL_RANGE (0 or 1), NEARNESS_BLOCK (pixels per block), EXACT_ROWS (1: reads
//   at the row centre, see source_row; 0 on llvmpipe), PREFILTER (0 or
//   1) with PREFILTER_TAPS, COLOR_SRGB (1: the colour holds sRGB codes,
//   averaged by the prefilter in linear light).
#define HOLES_STRETCH 0
#define HOLES_BACKGROUND 1

uniform sampler2D u_color;
uniform sampler2D u_color_texels;
uniform sampler2D u_nearness;
uniform sampler2D u_nearness_blocks;
uniform float u_max_disparity;
uniform float u_convergence;
uniform float u_source_width;
uniform float u_inv_source_width;
uniform float u_source_height;
uniform float u_inv_source_height;
uniform float u_steps_per_source_pixel;
uniform vec2 u_nearness_range;
uniform float u_hole_threshold;
uniform float u_prefilter_scale;
#if BACKGROUND_LAYER
uniform sampler2D u_background_color;
uniform sampler2D u_background_color_texels;
uniform sampler2D u_background_nearness;
uniform sampler2D u_background_blocks;
uniform vec2 u_background_range;
#endif

struct Hit {
    float n;          // nearness of the hit along the ray
    float jump;       // surface jump across the final bracket (nearness)
    float above_x;    // source x (uv units) of the bracket's front end
    float below_x;    // source x (uv units) of the bracket's back end
    float above_n;    // nearness of the surface under the front end
};

// The centre of the source row that v falls in. Every depth (and whole-texel) read
// of a search is made there, so that the NEAREST sampler reads the row that
// blocks_range counted (int(v H)): GPUs round texel coordinates in fixed point,
// and a v a hair below a row boundary could otherwise read the next row.
float source_row(float v) {
#if EXACT_ROWS
    return (floor(v * u_source_height) + 0.5) * u_inv_source_height;
#else
    return v;  // llvmpipe's NEAREST reads floor(v H) exactly: the same row, for nothing
#endif
}

// The (farthest, nearest) nearness of the blocks that source pixels a..b
// (either order) of the row at uv_y lie in, within `range`.
vec2 blocks_range(sampler2D blocks, float a, float b, float uv_y, vec2 range) {
    ivec2 size = textureSize(blocks, 0);
    int row = clamp(int(uv_y * u_source_height), 0, size.y - 1);
    // Samples outside the frame clamp to its edge pixels, which lie in the end blocks.
    // Float arithmetic: integer division is slow on llvmpipe.
    float per_block = 1.0 / float(NEARNESS_BLOCK);
    int first = clamp(int(floor(min(a, b) * per_block)), 0, size.x - 1);
    int last = clamp(int(floor(max(a, b) * per_block)), 0, size.x - 1);
    vec2 found = vec2(1.0, 0.0);
    for (int block = first; block <= last; ++block) {
        vec2 extent = texelFetch(blocks, ivec2(block, row), 0).rg;
        found = vec2(min(found.x, extent.x), max(found.y, extent.y));
    }
    return vec2(max(found.x, range.x), min(found.y, range.y));
}

// The (farthest, nearest) nearness of `depth` where the ray of uv can sample it.
vec2 local_range(sampler2D blocks, vec2 uv, float shift, vec2 range) {
    float a = (uv.x + shift * (range.x - u_convergence)) * u_source_width;
    float b = (uv.x + shift * (range.y - u_convergence)) * u_source_width;
    return blocks_range(blocks, a, b, uv.y, range);
}

// Signed gap between the surface of `depth` and the ray of uv at nearness n
// (>= 0: the ray is at or behind the surface, a hit).
float gap_at(sampler2D depth, vec2 uv, float shift, float n) {
    return textureLod(depth, vec2(uv.x + shift * (n - u_convergence), uv.y), 0.0).r - n;
}

// The first surface of `depth` along the ray of uv, for a shift of `shift`
// uv units per unit of nearness, searched between the nearness span.x and
// span.y (the layer's range, or with LOCAL_RANGE a local one).
Hit search_in(sampler2D depth, vec2 uv, float shift, vec2 span) {
    float lo = span.x;
    float hi = max(span.y, span.x);
    float steps_per_nearness = abs(shift) * u_source_width * u_steps_per_source_pixel;
#if LOCAL_RANGE
    if (hi - lo < 1e-6) {  // flat under the whole ray: it meets the surface there
        Hit level;
        level.n = lo;
        level.jump = 0.0;
        level.above_x = uv.x + shift * (lo - u_convergence);
        level.below_x = level.above_x;
        level.above_n = lo;
        return level;
    }
#endif
    int steps = int(clamp(ceil((hi - lo) * steps_per_nearness), 1.0, 256.0));
#if COARSE_STEPS
    // The renderer's bound on steps, from the same formula at |s| = 1; min()
    // only guards against float rounding.
    steps = min(steps, COARSE_STEPS);
#endif
    float above = hi;  // ray still in front of the surface here
    float below = lo;  // ray at or behind the surface here (every nearness is >= lo)
    float gap_above = -1.0;
    float gap_below = 0.0;
    bool first = true;
    float stride = (hi - lo) / float(steps);
#if COARSE_STEPS
    // Short searches: COARSE_STEPS + 1 samples for every fragment, each
    // taken into account while the fragment's own search runs; no branch.
    // On llvmpipe a loop that lanes leave at different iterations cost more
    // than the samples the lanes that are done take for nothing.
    bool found = false;
    for (int i = 0; i <= COARSE_STEPS; ++i) {
        float n = hi - float(i) * stride;
        float g = gap_at(depth, uv, shift, n);
        bool searching = !found && i <= steps;
        bool hit_here = searching && g >= 0.0;
        bool miss_here = searching && g < 0.0;
        below = hit_here ? n : below;
        gap_below = hit_here ? g : gap_below;
        above = miss_here ? n : above;
        gap_above = miss_here ? g : gap_above;
        first = first && !miss_here;
        found = found || hit_here;
    }
#else
    for (int i = 0; i <= steps; ++i) {
        float n = hi - float(i) * stride;
        float g = gap_at(depth, uv, shift, n);
        if (g >= 0.0) {
            below = n;
            gap_below = g;
            break;
        }
        above = n;
        gap_above = g;
        first = false;
    }
#endif
    // Bisection, by selection rather than branches (a third faster on llvmpipe).
    for (int i = 0; i < REFINE_STEPS; ++i) {
        float n = 0.5 * (above + below);
        float g = gap_at(depth, uv, shift, n);
        bool hit_here = g >= 0.0;
        below = hit_here ? n : below;
        gap_below = hit_here ? g : gap_below;
        above = hit_here ? above : n;
        gap_above = hit_here ? gap_above : g;
    }
    // Last step: where the gap, linear between the two ends, crosses zero.
    float t = gap_below / max(gap_below - gap_above, 1e-6);
    Hit hit;
    hit.n = clamp(below + t * (above - below), below, above);
    // A hit on the very first sample has no front end: nothing jumped.
    hit.jump = first ? 0.0 : (gap_below + below) - (gap_above + above);
    hit.above_x = uv.x + shift * (above - u_convergence);
    hit.below_x = uv.x + shift * (below - u_convergence);
    hit.above_n = gap_above + above;
    return hit;
}

// Anti-aliasing between views (Zwicker et al., EGSR 2006). Content at
// nearness n moves u_prefilter_scale |n - c| source pixels from one view to
// the next; where that exceeds a pixel, a panel cannot show its detail
// without it jumping (aliasing) between neighbouring views, so the colour is
// low-passed along x over that width: PREFILTER_TAPS bilinear taps spread
// over it, a box filter in effect.
vec3 prefiltered(sampler2D color, float x, float y, float n) {
#if PREFILTER
    float width = u_prefilter_scale * abs(n - u_convergence);
    if (width > 1.0) {
        vec3 sum = vec3(0.0);
        for (int i = 0; i < PREFILTER_TAPS; ++i) {
            float t = (float(i) + 0.5) / float(PREFILTER_TAPS) - 0.5;
            vec3 tap = textureLod(color, vec2(x + t * width * u_inv_source_width, y), 0.0).rgb;
#if COLOR_SRGB
            tap = srgb_to_linear(tap);  // a filter averages light, not sRGB codes
#endif
            sum += tap;
        }
#if COLOR_SRGB
        return linear_to_srgb(sum / float(PREFILTER_TAPS));
#else
        return sum / float(PREFILTER_TAPS);
#endif
    }
#endif
    return textureLod(color, vec2(x, y), 0.0).rgb;
}

// Colour of the layer (`color`, the same through `texels`, `depth`, searched
// between the nearness `span`) along the ray of uv; `hole` tells that the ray
// met the side of a depth step there, and the colour returned is then the
// background continued (see above), or with HOLES_STRETCH, the step's side.
vec3 layer_color(sampler2D color, sampler2D texels, sampler2D depth, vec2 span, vec2 uv, float s,
                 float shift, out bool hole) {
    float row = source_row(uv.y);  // depth and whole texels: read at the row's centre
    Hit hit = search_in(depth, vec2(uv.x, row), shift, span);
    float hit_x = uv.x + shift * (hit.n - u_convergence);
    hole = false;
#if HOLES == HOLES_BACKGROUND
    // Seen from the foreground, the background lies towards sign(shift).
    float away = sign(shift);
    float stretch = abs(s) * u_max_disparity;
    // The last background pixel before the step: on a wall, the one under
    // the bracket's front end; else the hit pixel itself if the next pixel
    // towards the foreground is a step up. Such an edge pixel's colour is
    // part foreground (anti-aliasing in the source), a halo in the view.
    bool wall = hit.jump * stretch > u_hole_threshold;
    float next = textureLod(depth, vec2(hit_x - away * u_inv_source_width, row), 0.0).r;
    hole = wall || (next - hit.n) * stretch > u_hole_threshold;
    float edge = floor((wall ? hit.above_x : hit_x) * u_source_width);
    // Both colours read, one kept: llvmpipe runs both sides of a branch that
    // its lanes disagree on, and a return inside one cost it ~1 ms more.
    // One source pixel, of the row the search read its depth in (NEAREST
    // too): through the NEAREST sampler, one texel instead of four. Where a
    // view row falls between source rows, a bilinear read mixed in the next.
    vec3 behind = textureLod(texels, vec2((edge + away + 0.5) * u_inv_source_width, row), 0.0).rgb;
    vec3 front = prefiltered(color, hit_x, uv.y, hit.n);
    return hole ? behind : front;
#else
    // On the side of a depth step (a wall), the rubber sheet a mesh stretches
    // between the pixel under the bracket's front end (far side) and the one
    // under its back end (near side): the view pixel takes the sheet's colour
    // where the view sees it, linear between the two pixels' colours by where
    // it lies between their places in the view. (The hit itself lands on
    // either pixel as the bracket happens to fall: a sawtooth across the hole.)
    // One bilinear read between their centres gives that for neighbours.
    bool wall = hit.jump * abs(s) * u_max_disparity > u_hole_threshold;
    float far_x = floor(hit.above_x * u_source_width) + 0.5;  // pixel centres, source px
    float near_x = floor(hit.below_x * u_source_width) + 0.5;
    float px_per_nearness = shift * u_source_width;
    float far_in_view = far_x - px_per_nearness * (hit.above_n - u_convergence);
    float near_in_view = near_x - px_per_nearness * (hit.above_n + hit.jump - u_convergence);
    float across = near_in_view - far_in_view;
    float t = clamp((uv.x * u_source_width - far_in_view) / (abs(across) > 1e-6 ? across : 1e-6),
                    0.0, 1.0);
    float sheet_x = (far_x + t * (near_x - far_x)) * u_inv_source_width;
    return prefiltered(color, wall ? sheet_x : hit_x, uv.y, hit.n);
#endif
}

// The colour the camera at s sees at uv, its search of the frame's layer held
// between the nearness span.x and span.y (see synthesize).
vec3 synthesize_in(vec2 uv, float s, vec2 span) {
    float shift = s * u_max_disparity * u_inv_source_width;
    // No case of its own for the source view (s = 0): its ray stays at uv and
    // meets the pixel's own surface, with nothing stretched, so the search
    // returns the source colour anyway. On llvmpipe an early return for it
    // made every fragment pay for both paths: 10 % of raymarch's synthesis.
    bool hole;
    vec3 seen = layer_color(u_color, u_color_texels, u_nearness, span, uv, s, shift, hole);
#if BACKGROUND_LAYER
    // Behind the foreground: what the background layer shows along the same
    // ray (continued in its turn where it has a step of its own).
    if (hole) {
        bool behind_hole;
#if LOCAL_RANGE
        vec2 behind = local_range(u_background_blocks, uv, shift, u_background_range);
#else
        vec2 behind = u_background_range;
#endif
        seen = layer_color(u_background_color, u_background_color_texels, u_background_nearness,
                           behind, uv, s, shift, behind_hole);
    }
#endif
    return seen;
}

vec3 synthesize(vec2 uv, float s) {
#if LOCAL_RANGE
    float shift = s * u_max_disparity * u_inv_source_width;
    return synthesize_in(uv, s, local_range(u_nearness_blocks, uv, shift, u_nearness_range));
#else
    return synthesize_in(uv, s, u_nearness_range);
#endif
}
