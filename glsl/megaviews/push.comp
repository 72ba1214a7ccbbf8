#version 460
// Push-only pull–push (seed Fig. 3.9): every level-0 texel of every allocated map takes the
// nearest value of its chain of coarser texels (where near leaves were splatted); maps that
// got no such splat are skipped, and so are the levels of a map that got none (the loop over
// the written levels: CPU devices run both sides of a branch, but not a loop's extra trips).
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    VwCounters counters;
    VwPages maps;
    VwWords mip_flags; // per slot: bit m when mip level m > 0 was written; null: push all
    uint res;
    uint texels;   // per map slot
    uint slots;    // map slots; with counters, at most their map_count
    uint per_page;
} P;

void main() {
    // One workgroup per map: a map without splats above level 0 costs one workgroup, not one
    // per texel, and its page is looked up once.
    uint slot = vw_flat_index(64u) / 64u;
    uint lid = gl_LocalInvocationID.x;
    uint level0 = 2u * P.res * P.res;
    // With counters, only the slots the traversal claimed (map_count may pass the capacity
    // when the maps overflow; the frame then reports that error).
    uint slots = uint64_t(P.counters) != 0ul ? min(P.counters.map_count, P.slots) : P.slots;
    if (slot >= slots) return;
    uint levels = findLSB(P.res) + 1u;
    uint written = (1u << levels) - 2u; // levels 1 .. levels − 1
    if (uint64_t(P.mip_flags) != 0ul) written &= P.mip_flags.w[slot];
    if (written == 0u) return;
    VwWords page = vw_map(P.maps, P.per_page, slot);
    uint base = vw_map_word(P.per_page, P.texels, slot, 0u);
    for (uint p = lid; p < level0; p += 64u) {
        uint best = page.w[base + p];
        for (uint bits = written; bits != 0u; bits &= bits - 1u) {
            uint m = findLSB(bits);
            best = min(best, page.w[base + vw_mv_level_offset(P.res, m) + vw_mv_parent_pixel(p, P.res, m)]);
        }
        page.w[base + p] = best;
    }
}
