#version 460
// Writes the step's render list (the renderings of maps claimed in the step) into the view
// nodes' maps: 32-bit depth by atomicMin on the float bits (they order like the values for
// non-negative floats). Clears the claimed slots' VW_FRESH bit, so later steps render directly.
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    VwRenders renders;
    VwCounters counters;
    VwWords map_index;
    VwPages maps;
    VwWords mip_flags; // per slot: bit m once a texel of mip level m > 0 is written
    uint texels;       // per map slot
    uint map_capacity;
    uint per_page;
    uint res;          // map resolution per hemisphere
} P;

void main() {
    uint k = vw_flat_index(64u);
    if (k >= P.counters.render_count) return;
    u64vec2 packed = P.renders.r[k];
    uvec4 r = uvec4(unpackUint2x32(packed.x), unpackUint2x32(packed.y));
    uint w = P.map_index.w[r.x];
    if (w >= VW_CLAIMED) return; // map overflow: reported by the counters
    uint slot = w & ~VW_FRESH;
    if (w != slot) atomicAnd(P.map_index.w[r.x], ~VW_FRESH);
    VwWords page = vw_map(P.maps, P.per_page, slot);
    atomicMin(page.w[vw_map_word(P.per_page, P.texels, slot, r.y)], r.z);
    if (r.y >= 2u * P.res * P.res) atomicOr(P.mip_flags.w[slot], 1u << vw_mv_texel_level(P.res, r.y));
}
