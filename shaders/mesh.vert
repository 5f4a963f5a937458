#version 430 core
// Method "mesh" (the seed's brute force): a displacement grid, one view per
// draw. Node (column, row) of a u_grid.x by u_grid.y grid sits at the centre
// of its grid cell, takes its nearness from the depth map and is moved by
// the view's orthographic shear (renderer.views.shear_matrix):
//     x_ndc' = x_ndc - k (n - c),   z_ndc = 1 - 2n   (nearer = smaller z)
// The outer nodes are pulled to the frame edge and pushed out by
// u_edge_extend so the sheared grid still covers the whole view (the seed's
// "projection with one side pulled in" fixed the same gap).
// Uniforms: u_nearness (R32F, NEAREST), u_grid, u_shear (mat4), u_edge_extend (NDC).
// Inputs: gl_VertexID = row * u_grid.x + column (from the index buffer).
// Outputs: v_uv (colour texture coordinate).
uniform sampler2D u_nearness;
uniform ivec2 u_grid;
uniform mat4 u_shear;
uniform float u_edge_extend;

out vec2 v_uv;

void main() {
    ivec2 node = ivec2(gl_VertexID % u_grid.x, gl_VertexID / u_grid.x);
    vec2 centre = (vec2(node) + 0.5) / vec2(u_grid);
    float n = textureLod(u_nearness, centre, 0.0).r;
    vec2 uv = centre;
    float push = 0.0;
    if (node.x == 0) { uv.x = 0.0; push = -u_edge_extend; }
    if (node.x == u_grid.x - 1) { uv.x = 1.0; push = u_edge_extend; }
    if (node.y == 0) uv.y = 0.0;
    if (node.y == u_grid.y - 1) uv.y = 1.0;
    v_uv = uv;
    gl_Position = u_shear * vec4(uv * 2.0 - 1.0, n, 1.0) + vec4(push, 0.0, 0.0, 0.0);
}
