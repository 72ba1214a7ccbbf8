#version 460
// View tree build, the bound reductions: one thread per (level, chunk of CHUNK consecutive
// sorted views). A level's nodes cover the sorted views in consecutive runs, in node order, so
// the thread walks its chunk once, reducing each run in registers. A node that lies wholly in
// the chunk is written directly; a node that crosses a chunk edge (at most the first and the
// last run) is merged with global atomics. So a node costs no atomics at all unless it spans
// chunks, and no thread loops more than CHUNK times: lavapipe ends every loop of an invocation
// once they total 65,535 iterations (LP_MAX_TGSI_LOOP_ITERATIONS), so a thread per node could
// not read the root's million views.
// PASS 0: the bounding boxes of positions and directions (scratch) and min cos φ (node).
// PASS 1: with the centers and normals of view_nodes PASS 0: max squared distance to the
// center and min n·d (node slots). All float results are min/max of the same expressions as
// the CPU (view_tree.rs), evaluated exactly (precise: no contraction), through order-preserving
// keys, so the order of the reduction does not matter.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;
layout(constant_id = 0) const uint PASS = 0u;

// Keep in step with BOUNDS_CHUNK (gpu_view_tree.rs).
const uint CHUNK = 128u;
// PASS 0: min keys of position 0..2 and direction 6..8, max keys 3..5 and 9..11, min cos φ 12.
// PASS 1: max squared distance bits 0, min key of n·d 1.
const uint SLOTS = 13u;

uint g_acc[SLOTS];
vec3 g_center;
vec3 g_normal;

bool is_max(uint c) {
    return PASS == 0u ? (c % 6u) >= 3u && c < 12u : c == 0u;
}

void reset() {
    for (uint c = 0u; c < SLOTS; ++c) {
        g_acc[c] = is_max(c) ? 0u : 0xffffffffu;
    }
}

// Node k's first sorted view and its end (the next node's first view, or n), at `level`.
uint node_end(VwU32 nodes, VwU32 base, uint k, uint level) {
    return k + 1u < base.v[level + 1u] ? nodes.v[(k + 1u) * VW_NODE_WORDS + VW_N_OFFSET] : vw_n();
}

void load_cone(VwU32 nodes, uint k) {
    uint w = k * VW_NODE_WORDS;
    g_center = vec3(uintBitsToFloat(nodes.v[w + VW_N_CENTER]), uintBitsToFloat(nodes.v[w + VW_N_CENTER + 1u]),
                    uintBitsToFloat(nodes.v[w + VW_N_CENTER + 2u]));
    g_normal = vec3(uintBitsToFloat(nodes.v[w + VW_N_NORMAL]), uintBitsToFloat(nodes.v[w + VW_N_NORMAL + 1u]),
                    uintBitsToFloat(nodes.v[w + VW_N_NORMAL + 2u]));
}

// Writes node k's reduction: directly when this thread saw all of its views, else atomically.
void flush(VwU32 nodes, uint k, bool whole) {
    uint w = k * VW_NODE_WORDS;
    if (PASS == 0u) {
        VwU32 scratch = VwU32(pc.scratch);
        if (whole) {
            for (uint c = 0u; c < 12u; ++c) {
                scratch.v[k * 12u + c] = g_acc[c];
            }
            nodes.v[w + VW_N_COS_PHI] = g_acc[12];
        } else {
            for (uint c = 0u; c < 12u; ++c) {
                if (is_max(c)) {
                    atomicMax(scratch.v[k * 12u + c], g_acc[c]);
                } else {
                    atomicMin(scratch.v[k * 12u + c], g_acc[c]);
                }
            }
            atomicMin(nodes.v[w + VW_N_COS_PHI], g_acc[12]);
        }
    } else if (whole) {
        nodes.v[w + VW_N_RADIUS] = g_acc[0];
        nodes.v[w + VW_N_COS_THETA] = g_acc[1];
    } else {
        atomicMax(nodes.v[w + VW_N_RADIUS], g_acc[0]);
        atomicMin(nodes.v[w + VW_N_COS_THETA], g_acc[1]);
    }
}

void main() {
    uint n = vw_n();
    uint chunks = (n + CHUNK - 1u) / CHUNK;
    uint g = vw_group() * 256u + gl_LocalInvocationID.x;
    uint level = g / max(chunks, 1u);
    if (n == 0u || level > vw_depth()) {
        return;
    }
    uint first = (g - level * chunks) * CHUNK;
    uint last = min(first + CHUNK, n);
    VwU32 nodes = VwU32(pc.nodes);
    VwU32 base = VwU32(pc.level_base);
    VwViews sorted = VwViews(pc.sorted);
    uint k = VwU32(pc.leaf_of).v[first];
    for (uint l = vw_depth(); l > level; --l) {
        k = nodes.v[k * VW_NODE_WORDS + VW_N_PARENT];
    }
    uint begin = nodes.v[k * VW_NODE_WORDS + VW_N_OFFSET];
    uint end = node_end(nodes, base, k, level);
    reset();
    if (PASS == 1u) {
        load_cone(nodes, k);
    }
    for (uint i = first; i < last; ++i) {
        if (i == end) {
            flush(nodes, k, begin >= first);
            k += 1u;
            begin = end;
            end = node_end(nodes, base, k, level);
            reset();
            if (PASS == 1u) {
                load_cone(nodes, k);
            }
        }
        VwView view = sorted.v[i];
        vec3 pos = view.pos_cos_phi.xyz;
        vec3 dir = view.dir_phi.xyz;
        if (PASS == 0u) {
            for (uint c = 0u; c < 3u; ++c) {
                uint p = vw_key(pos[c]);
                uint d = vw_key(dir[c]);
                g_acc[c] = min(g_acc[c], p);
                g_acc[3u + c] = max(g_acc[3u + c], p);
                g_acc[6u + c] = min(g_acc[6u + c], d);
                g_acc[9u + c] = max(g_acc[9u + c], d);
            }
            g_acc[12] = min(g_acc[12], vw_key(view.pos_cos_phi.w));
        } else {
            precise float dx = pos.x - g_center.x;
            precise float dy = pos.y - g_center.y;
            precise float dz = pos.z - g_center.z;
            precise float d2 = dx * dx + dy * dy + dz * dz;
            precise float c = g_normal.x * dir.x + g_normal.y * dir.y + g_normal.z * dir.z;
            // d2 >= +0: its bits are ordered (sqrt is monotone, so max sqrt = sqrt max).
            g_acc[0] = max(g_acc[0], floatBitsToUint(d2));
            g_acc[1] = min(g_acc[1], vw_key(c));
        }
    }
    flush(nodes, k, begin >= first && end <= last);
}
