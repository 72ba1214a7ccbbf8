#version 460
// View tree build, step 1: the sort key of every view, Morton code of its leaf cell
// floor(pos) >> shift << 31 | caller index (unique, so the sort is total); sentinels ~0 pad the array to npad.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

void main() {
    uint i = vw_group() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.npad) {
        return;
    }
    uint64_t key = ~0ul;
    if (i < vw_n()) {
        uvec3 cell = uvec3(floor(VwViews(pc.views).v[i].pos_cos_phi.xyz)) >> vw_shift();
        key = (vw_morton(cell, vw_depth()) << 31) | uint64_t(i);
    }
    VwU64(pc.keys).v[i] = key;
}
