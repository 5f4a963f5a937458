#version 430 core
// The local nearness ranges of synthesis.glsl: for each run of NEARNESS_BLOCK
// pixels of a row of the nearness map, its smallest and largest nearness
// (renderer.pipeline.nearness_blocks is the numpy reference). One fragment
// per block; the last block of a row takes the row's last pixels.
// Uniforms: u_nearness (R32F). Defines: NEARNESS_BLOCK. Output: f_range (min, max).
uniform sampler2D u_nearness;

out vec2 f_range;

void main() {
    ivec2 block = ivec2(gl_FragCoord.xy);
    int width = textureSize(u_nearness, 0).x;
    vec2 range = vec2(1e30, -1e30);
    for (int i = 0; i < NEARNESS_BLOCK; ++i) {
        int x = min(block.x * NEARNESS_BLOCK + i, width - 1);
        float n = texelFetch(u_nearness, ivec2(x, block.y), 0).r;
        range = vec2(min(range.x, n), max(range.y, n));
    }
    f_range = range;
}
