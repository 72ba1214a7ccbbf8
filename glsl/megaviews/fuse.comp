#version 460
// Fusion (seed §3.3.2, image queries): one workgroup per view, its threads over the level-0
// pixels. Mode 0 (the seed): the deepest non-empty value on the view's path from its leaf
// node to the root; mode 1: the nearest corrected value on the path; both corrected from the
// node center to the view's own position, |c + t·d − p|. Mode 2: view i's own map (slot
// map_index[i]) as it is (ManyLoDs, brute force: every map is rendered from the view's
// position). In every mode a texel outside the view's frustum is empty.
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
    VwWords count;      // the GPU's view count (null: `views` is the count)
    uint res;
    uint texels;
    uint views;         // the view count, or its upper bound when `count` is set
    uint mode;
    uint map_capacity;
    uint per_page;
} P;

// The view's path, gathered once per view (one workgroup per view): the maps of the nodes
// that have one (the address of their first texel) and their centers, leaf first. The view
// tree has at most 12 levels. (Copying the path into private arrays, which CPU devices read as
// vector gathers, costs more than it saves: shared memory is read lane by lane there.) Where
// the maps fit texel views, fuse_texels.comp does modes 0 and 1 instead.
const uint VW_PATH_MAX = 16u;
shared uint64_t s_map[VW_PATH_MAX];
shared vec3 s_center[VW_PATH_MAX];
shared uint s_len;

void main() {
    uint i = vw_flat_index(64u) / 64u; // the same for the whole workgroup
    uint lid = gl_LocalInvocationID.x;
    uint level0 = 2u * P.res * P.res;
    uint views = uint64_t(P.count) != 0ul ? min(P.count.w[0], P.views) : P.views;
    if (i >= views) return;
    if (P.mode == 2u) {
        uint slot = P.map_index.w[i];
        if (slot >= P.map_capacity) {
            for (uint p = lid; p < level0; p += 64u) P.fused.w[i * level0 + p] = VW_EMPTY_BITS;
            return;
        }
        // The map's page and first word once, not per pixel.
        VwWords map = vw_map(P.maps, P.per_page, slot);
        uint at = vw_map_word(P.per_page, P.texels, slot, 0u);
        VwView view = P.sorted.v[i];
        for (uint p = lid; p < level0; p += 64u) {
            bool seen = vw_mv_texel_in_frustum(view.dir_phi.xyz, view.pos_cos_phi.w, view.dir_phi.w, vw_mv_direction(p, P.res));
            P.fused.w[i * level0 + p] = seen ? map.w[at + p] : VW_EMPTY_BITS;
        }
        return;
    }
    if (lid == 0u) {
        uint n = 0u;
        uint node = P.leaf_of.w[i];
        while (node != VW_NONE && n < VW_PATH_MAX) {
            uint slot = P.map_index.w[node];
            if (slot < P.map_capacity) {
                s_map[n] = uint64_t(vw_map(P.maps, P.per_page, slot)) +
                           4ul * uint64_t(vw_map_word(P.per_page, P.texels, slot, 0u));
                s_center[n] = P.nodes.v[node].center_radius.xyz;
                n++;
            }
            node = P.nodes.v[node].parent;
        }
        s_len = n;
    }
    barrier();
    VwView view = P.sorted.v[i];
    vec3 pos = view.pos_cos_phi.xyz;
    uint out_base = P.order.w[i] * level0;
    uint len = s_len;
    for (uint p = lid; p < level0; p += 64u) {
        vec3 dir = vw_mv_direction(p, P.res);
        uint best = VW_EMPTY_BITS;
        // Texels outside the view's frustum stay empty (fusion::texel_in_frustum).
        if (!vw_mv_texel_in_frustum(view.dir_phi.xyz, view.pos_cos_phi.w, view.dir_phi.w, dir)) {
            P.fused.w[out_base + p] = best;
            continue;
        }
        for (uint k = 0u; k < len; k++) {
            uint w = VwWords(s_map[k]).w[p];
            if (w != VW_EMPTY_BITS) { // by the bits: see portable.glsl
                float t = uintBitsToFloat(w);
                float d = vw_fused_depth(s_center[k], t, dir, pos);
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
