#version 460
// View tree build, the per-view passes over each view's ancestors (leaf to root; every leaf is
// at depth `levels`). Each workgroup holds 256 consecutive sorted views, whose nodes of one
// level are consecutive: they reduce into shared slots (node - node of the first view) with
// shared atomics, then one global atomic per node and workgroup.
// PASS 0: the bounding boxes of positions and directions (scratch) and min cos φ (node).
// PASS 1: with the centers and normals of view_nodes PASS 0: max squared distance to the
// center and min n·d (node slots). All float results are min/max of the same expressions as
// the CPU (view_tree.rs), evaluated exactly (precise: no contraction).
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;
layout(constant_id = 0) const uint PASS = 0u;

const uint SLOTS = 13u;
shared uint s_slot[256 * SLOTS];
shared uint s_base;
shared uint s_last;

void main() {
    uint first = vw_group() * 256u;
    if (first >= vw_n()) {
        return;
    }
    uint t = gl_LocalInvocationID.x;
    uint i = first + t;
    bool valid = i < vw_n();
    uint last_t = min(255u, vw_n() - 1u - first);
    VwU32 nodes = VwU32(pc.nodes);
    VwU32 scratch = VwU32(pc.scratch);
    VwView view;
    view.pos_cos_phi = vec4(0.0);
    view.dir_phi = vec4(0.0);
    uint node = 0u;
    if (valid) {
        view = VwViews(pc.sorted).v[i];
        node = VwU32(pc.leaf_of).v[i];
    }
    vec3 pos = view.pos_cos_phi.xyz;
    vec3 dir = view.dir_phi.xyz;
    for (int level = int(pc.levels); level >= 0; --level) {
        if (t == 0u) {
            s_base = node;
        }
        if (t == last_t) {
            s_last = node;
        }
        for (uint c = 0u; c < SLOTS; ++c) {
            bool is_max = PASS == 0u ? (c % 6u) >= 3u && c < 12u : c == 0u;
            s_slot[t * SLOTS + c] = is_max ? 0u : 0xffffffffu;
        }
        barrier();
        if (valid) {
            uint s = (node - s_base) * SLOTS;
            if (PASS == 0u) {
                for (uint c = 0u; c < 3u; ++c) {
                    atomicMin(s_slot[s + c], vw_key(pos[c]));
                    atomicMax(s_slot[s + 3u + c], vw_key(pos[c]));
                    atomicMin(s_slot[s + 6u + c], vw_key(dir[c]));
                    atomicMax(s_slot[s + 9u + c], vw_key(dir[c]));
                }
                atomicMin(s_slot[s + 12u], vw_key(view.pos_cos_phi.w));
            } else {
                uint w = node * VW_NODE_WORDS;
                vec3 center = vec3(uintBitsToFloat(nodes.v[w + VW_N_CENTER]),
                                   uintBitsToFloat(nodes.v[w + VW_N_CENTER + 1u]),
                                   uintBitsToFloat(nodes.v[w + VW_N_CENTER + 2u]));
                vec3 n = vec3(uintBitsToFloat(nodes.v[w + VW_N_NORMAL]),
                              uintBitsToFloat(nodes.v[w + VW_N_NORMAL + 1u]),
                              uintBitsToFloat(nodes.v[w + VW_N_NORMAL + 2u]));
                precise float dx = pos.x - center.x;
                precise float dy = pos.y - center.y;
                precise float dz = pos.z - center.z;
                precise float d2 = dx * dx + dy * dy + dz * dz;
                precise float c = n.x * dir.x + n.y * dir.y + n.z * dir.z;
                // d2 >= +0: its bits are ordered (sqrt is monotone, so max sqrt = sqrt max).
                atomicMax(s_slot[s], floatBitsToUint(d2));
                atomicMin(s_slot[s + 1u], vw_key(c));
            }
        }
        barrier();
        uint used = s_last - s_base + 1u;
        if (t < used) {
            uint k = s_base + t;
            uint s = t * SLOTS;
            if (PASS == 0u) {
                for (uint c = 0u; c < 12u; ++c) {
                    if ((c % 6u) < 3u) {
                        atomicMin(scratch.v[k * 12u + c], s_slot[s + c]);
                    } else {
                        atomicMax(scratch.v[k * 12u + c], s_slot[s + c]);
                    }
                }
                atomicMin(nodes.v[k * VW_NODE_WORDS + VW_N_COS_PHI], s_slot[s + 12u]);
            } else {
                atomicMax(nodes.v[k * VW_NODE_WORDS + VW_N_RADIUS], s_slot[s]);
                atomicMin(nodes.v[k * VW_NODE_WORDS + VW_N_COS_THETA], s_slot[s + 1u]);
            }
        }
        barrier();
        if (valid && level > 0) {
            node = nodes.v[node * VW_NODE_WORDS + VW_N_PARENT];
        }
    }
}
