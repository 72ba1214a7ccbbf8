#version 460
// View tree build, per level, scan phase 3: the inclusive scan of the flags completed with the
// block prefixes; every view that starts a node writes the node (offset, level, side, parent;
// count, bounds and the rest follow in view_nodes/view_bounds) and initializes its bound
// slots, registers itself in its parent's child mask and, when it also starts the parent, is
// its first child. At the leaf level every view records its leaf.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

void main() {
    uint i = vw_group() * 256u + gl_LocalInvocationID.x;
    if (i >= vw_n()) {
        return;
    }
    VwU32 scan = VwU32(pc.scan_cur);
    VwU32 base = VwU32(pc.level_base);
    VwU32 nodes = VwU32(pc.nodes);
    uint level = pc.level;
    uint incl = scan.v[i] + VwU32(pc.sums).v[i / 1024u];
    scan.v[i] = incl;
    uint node = base.v[level] + incl - 1u;
    if (level == vw_depth()) {
        VwU32(pc.leaf_of).v[i] = node;
    }
    if (!vw_starts_node(i, level)) {
        return;
    }
    uint parent = VW_NO_PARENT;
    if (level > 0u) {
        parent = base.v[level - 1u] + VwU32(pc.scan_prev).v[i] - 1u;
        uint digit = uint(vw_code(i) >> (3u * (vw_depth() - level))) & 7u;
        atomicOr(nodes.v[parent * VW_NODE_WORDS + VW_N_MASK_LEVEL], 1u << digit);
        if (vw_starts_node(i, level - 1u)) {
            nodes.v[parent * VW_NODE_WORDS + VW_N_FIRST_CHILD] = node;
        }
    }
    uint w = node * VW_NODE_WORDS;
    for (uint f = 0u; f < VW_NODE_WORDS; ++f) {
        nodes.v[w + f] = 0u;
    }
    // Bound slots: max of squared distances (bits, from +0), min keys of cos θ and cos φ.
    nodes.v[w + VW_N_COS_THETA] = 0xffffffffu;
    nodes.v[w + VW_N_COS_PHI] = 0xffffffffu;
    nodes.v[w + VW_N_SIDE] = floatBitsToUint(float(1u << (vw_depth() + vw_shift() - level)));
    nodes.v[w + VW_N_OFFSET] = i;
    nodes.v[w + VW_N_MASK_LEVEL] = level << 8;
    nodes.v[w + VW_N_PARENT] = parent;
    // Bounding boxes: min keys of position and direction in 0..2 and 6..8, max keys in 3..5 and
    // 9..11.
    VwU32 scratch = VwU32(pc.scratch);
    for (uint c = 0u; c < 12u; ++c) {
        scratch.v[node * 12u + c] = (c % 6u) < 3u ? 0xffffffffu : 0u;
    }
}
