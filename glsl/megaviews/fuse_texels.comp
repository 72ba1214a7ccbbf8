#version 460
// Fusion modes 0 and 1 of fuse.comp, reading the map index, the view nodes and the maps
// through texel views. CPU devices fetch texels as vector gathers but run buffer loads lane by
// lane, and the fusion is mostly map reads: per pixel the path's maps, leaf first, until a
// value. Used when the claimed maps fill at most 8 pages (each within maxTexelBufferElements);
// PAGES is the count they fill, so each map read costs PAGES gathers (args.comp, mode 3).
//
// One workgroup per view, of one subgroup (8 lanes on lavapipe, 32 or 64 on GPUs): each
// subgroup walks the view's path once, so fewer threads per view mean fewer walks.
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x_id = 1) in;

layout(constant_id = 0) const uint PAGES = 1u; // map pages, 1..8
layout(set = 0, binding = 0) uniform usamplerBuffer map_index;  // R32UI
layout(set = 0, binding = 1) uniform usamplerBuffer view_nodes; // RGBA32UI, 4 per node
// One R32UI view per map page (a dummy past PAGES).
layout(set = 0, binding = 2) uniform usamplerBuffer map0;
layout(set = 0, binding = 3) uniform usamplerBuffer map1;
layout(set = 0, binding = 4) uniform usamplerBuffer map2;
layout(set = 0, binding = 5) uniform usamplerBuffer map3;
layout(set = 0, binding = 6) uniform usamplerBuffer map4;
layout(set = 0, binding = 7) uniform usamplerBuffer map5;
layout(set = 0, binding = 8) uniform usamplerBuffer map6;
layout(set = 0, binding = 9) uniform usamplerBuffer map7;

layout(push_constant) uniform Push {
    VwViewNodes nodes;
    VwViews sorted;     // views in tree order
    VwWords order;      // sorted → caller index
    VwWords leaf_of;    // sorted → leaf node
    VwWords map_index_unused;
    VwPages maps_unused;
    VwWords fused;      // caller order, level 0 only
    VwWords count;      // the GPU's view count (null: `views` is the count)
    uint res;
    uint texels;
    uint views;         // the view count, or its upper bound when `count` is set
    uint mode;          // 0 or 1 (fuse.comp)
    uint map_capacity;
    uint per_page;
} P;

const uint VW_PATH_MAX = 16u;

// Word t of map slot s. Every page but the last is full, so page 0's fetch is in bounds for
// any slot; the path (hence the page) is the same for the whole workgroup.
uint map_word(uint slot, uint t) {
    uint page = slot >> findLSB(P.per_page);
    int at = int(vw_map_word(P.per_page, P.texels, slot, t));
    uint v = texelFetch(map0, at).x;
    if (PAGES > 1u && page == 1u) v = texelFetch(map1, at).x;
    if (PAGES > 2u && page == 2u) v = texelFetch(map2, at).x;
    if (PAGES > 3u && page == 3u) v = texelFetch(map3, at).x;
    if (PAGES > 4u && page == 4u) v = texelFetch(map4, at).x;
    if (PAGES > 5u && page == 5u) v = texelFetch(map5, at).x;
    if (PAGES > 6u && page == 6u) v = texelFetch(map6, at).x;
    if (PAGES > 7u && page == 7u) v = texelFetch(map7, at).x;
    return v;
}

void main() {
    uint i = gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x;
    uint lid = gl_LocalInvocationID.x;
    uint level0 = 2u * P.res * P.res;
    uint views = uint64_t(P.count) != 0ul ? min(P.count.w[0], P.views) : P.views;
    if (i >= views) return;
    // The view's path, leaf first, as in fuse.comp: the slots and centers of the nodes that
    // have a map. Every thread walks it itself (no shared memory, no barrier).
    uint slot_of[VW_PATH_MAX];
    vec3 center_of[VW_PATH_MAX];
    uint len = 0u;
    uint node = P.leaf_of.w[i];
    while (node != VW_NONE && len < VW_PATH_MAX) {
        uint slot = texelFetch(map_index, int(node)).x;
        if (slot < P.map_capacity) {
            slot_of[len] = slot;
            center_of[len] = uintBitsToFloat(texelFetch(view_nodes, int(4u * node)).xyz);
            len++;
        }
        node = texelFetch(view_nodes, int(4u * node + 3u)).z;
    }
    VwView view = P.sorted.v[i];
    vec3 pos = view.pos_cos_phi.xyz;
    uint out_base = P.order.w[i] * level0;
    for (uint p = lid; p < level0; p += gl_WorkGroupSize.x) {
        vec3 dir = vw_mv_direction(p, P.res);
        uint best = VW_EMPTY_BITS;
        // Texels outside the view's frustum stay empty (fusion::texel_in_frustum).
        bool seen = vw_mv_texel_in_frustum(view.dir_phi.xyz, view.pos_cos_phi.w, view.dir_phi.w, dir);
        for (uint k = 0u; seen && k < len; k++) {
            uint w = map_word(slot_of[k], p);
            if (w != VW_EMPTY_BITS) {
                float t = uintBitsToFloat(w);
                float d = vw_fused_depth(center_of[k], t, dir, pos);
                if (P.mode == 0u) {
                    best = floatBitsToUint(d);
                    break;
                }
                best = min(best, floatBitsToUint(d));
            }
        }
        P.fused.w[out_base + p] = best;
    }
}
