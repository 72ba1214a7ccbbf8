#version 460
// Brute force, the ground truth: every scene leaf into every view (no hierarchy), with the
// leaf × leaf rule of the traversal (in-frustum test, mip level by size). One thread per
// (leaf, view) of a batch; view j writes map slot j.
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    VwSceneNodes scene;
    VwViews views;      // caller order
    VwPages maps;       // view j writes map slot j
    uint levels;
    uint res;
    uint first_leaf;    // leaves are the last nodes of the breadth-first array
    uint leaf_count;
    uint view_begin;
    uint view_count;    // this batch
    uint texels;
    uint per_page;
} P;

void main() {
    uint leaf = gl_GlobalInvocationID.x;
    uint j = P.view_begin + gl_GlobalInvocationID.y;
    if (leaf >= P.leaf_count || gl_GlobalInvocationID.y >= P.view_count) return;
    vec3 sc;
    float sr, side;
    uint level, mask;
    vw_scene_node(P.scene.n[P.first_leaf + leaf], P.levels, sc, sr, side, level, mask);
    VwView v = P.views.v[j];
    vec3 pos = v.pos_cos_phi.xyz;
    precise vec3 vs = vw_sub3(sc, pos);
    precise float len = sqrt(vw_dot3(vs, vs));
    bool omni = v.dir_phi.w >= uintBitsToFloat(0x40490FDBu); // π as f32
    precise float lhs = vw_dot3(v.dir_phi.xyz, vs);
    precise float rhs = len * v.pos_cos_phi.w;
    if (!(omni || len == 0.0 || lhs >= rhs)) return;
    precise float half_side = side * 0.5;
    uint m = vw_mv_splat_level(vw_mv_size(sc, half_side, pos, 0.0, P.res), P.res);
    uint texel = vw_mv_level_offset(P.res, m) + vw_mv_pixel(vs, P.res >> m);
    atomicMin(vw_map(P.maps, P.per_page, j).w[vw_map_word(P.per_page, P.texels, j, texel)], floatBitsToUint(len));
}
