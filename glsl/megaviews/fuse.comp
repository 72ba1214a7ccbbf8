#version 460
// Fusion (seed §3.3.2, image queries): one thread per (view, level-0 pixel). Mode 0 (the
// seed): the deepest non-empty value on the view's path from its leaf node to the root;
// mode 1: the nearest corrected value on the path; both corrected from the node center to
// the view's own position, |c + t·d − p|. Mode 2: view i's own map (slot map_index[i]) as it
// is (ManyLoDs, brute force: every map is rendered from the view's position).
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    VwViewNodes nodes;
    VwViews sorted;     // views in tree order (mode 0/1)
    VwWords order;      // sorted → caller index
    VwWords leaf_of;    // sorted → leaf node
    VwWords map_index;
    VwPages maps;
    VwWords fused;      // caller order, level 0 only
    uint res;
    uint texels;
    uint views;
    uint mode;
    uint map_capacity;
    uint per_page;
} P;

void main() {
    uint k = vw_flat_index(64u);
    uint level0 = 2u * P.res * P.res;
    if (k >= P.views * level0) return;
    uint i = k / level0;
    uint p = k % level0;
    if (P.mode == 2u) {
        uint slot = P.map_index.w[i];
        P.fused.w[i * level0 + p] = slot < P.map_capacity
                                        ? vw_map(P.maps, P.per_page, slot).w[vw_map_word(P.per_page, P.texels, slot, p)]
                                        : VW_EMPTY_BITS;
        return;
    }
    vec3 pos = P.sorted.v[i].pos_cos_phi.xyz;
    vec3 dir = vw_mv_direction(p, P.res);
    uint node = P.leaf_of.w[i];
    uint best = VW_EMPTY_BITS;
    while (node != VW_NONE) {
        uint slot = P.map_index.w[node];
        if (slot < P.map_capacity) {
            float t = uintBitsToFloat(vw_map(P.maps, P.per_page, slot).w[vw_map_word(P.per_page, P.texels, slot, p)]);
            if (!isinf(t)) {
                vec3 c = P.nodes.v[node].center_radius.xyz;
                precise vec3 y = vec3(c.x + t * dir.x - pos.x, c.y + t * dir.y - pos.y, c.z + t * dir.z - pos.z);
                precise float d = sqrt(vw_dot3(y, y));
                if (P.mode == 0u) {
                    best = floatBitsToUint(d);
                    break;
                }
                best = min(best, floatBitsToUint(d));
            }
        }
        node = P.nodes.v[node].parent;
    }
    P.fused.w[P.order.w[i] * level0 + p] = best;
}
