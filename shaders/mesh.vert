#version 430 core
// Method "mesh" (the seed's brute force): a displacement grid, one view per
// draw. Node (column, row) of a u_grid.x by u_grid.y grid sits at the centre
// of its grid cell, takes its nearness from the depth map and is moved by
// the view's orthographic shear (renderer.views.shear_matrix):
//     x_ndc' = x_ndc - k (n - c),   z_ndc = 1 - 2n   (nearer = smaller z)
// The outer nodes are pulled to the frame edge and pushed out by
// u_edge_extend so the sheared grid still covers the whole view (the seed's
// "projection with one side pulled in" fixed the same gap).
//
// Stretch: the shear moves a node by -s D (n - c) source pixels, so a cell
// whose right corner is dn nearer than its left one gets s D dn pixels
// narrower: -s D dn wider (u_stretch_scale = s D). The wider of its top and
// bottom edge is its stretch; steps in y only slant a cell. Both triangles
// of the cell whose bottom-left corner is node (column, row) end on that
// node (renderer.views.grid_indices), and GL takes flat values from a
// triangle's last vertex, so each node passes its cell's stretch as a flat
// value and mesh.frag can drop the cells that tear across a depth step.
//
// Uniforms: u_nearness (R32F, NEAREST), u_grid, u_shear (mat4), u_edge_extend (NDC),
//   u_stretch_scale (source px per unit of nearness).
// Inputs: gl_VertexID = row * u_grid.x + column (from the index buffer).
// Outputs: v_uv (colour texture coordinate), v_nearness, v_stretch (flat, px).
uniform sampler2D u_nearness;
uniform ivec2 u_grid;
uniform mat4 u_shear;
uniform float u_edge_extend;
uniform float u_stretch_scale;

out vec2 v_uv;
out float v_nearness;
flat out float v_stretch;

float nearness_at(ivec2 node) {
    node = clamp(node, ivec2(0), u_grid - 1);
    return textureLod(u_nearness, (vec2(node) + 0.5) / vec2(u_grid), 0.0).r;
}

void main() {
    ivec2 node = ivec2(gl_VertexID % u_grid.x, gl_VertexID / u_grid.x);
    vec2 centre = (vec2(node) + 0.5) / vec2(u_grid);
    float n = textureLod(u_nearness, centre, 0.0).r;
    float right = nearness_at(node + ivec2(1, 0));
    float up = nearness_at(node + ivec2(0, -1));
    float diagonal = nearness_at(node + ivec2(1, -1));
    v_stretch = max((n - right) * u_stretch_scale, (up - diagonal) * u_stretch_scale);
    vec2 uv = centre;
    float push = 0.0;
    if (node.x == 0) { uv.x = 0.0; push = -u_edge_extend; }
    if (node.x == u_grid.x - 1) { uv.x = 1.0; push = u_edge_extend; }
    if (node.y == 0) uv.y = 0.0;
    if (node.y == u_grid.y - 1) uv.y = 1.0;
    v_uv = uv;
    v_nearness = n;
    gl_Position = u_shear * vec4(uv * 2.0 - 1.0, n, 1.0) + vec4(push, 0.0, 0.0, 0.0);
}
