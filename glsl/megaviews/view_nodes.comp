#version 460
// View tree build, one thread per node (indirect dispatch over level_base[levels + 1] nodes).
// PASS 0: count from the next node's offset; center = (lo + hi)·0.5; m = (dlo + dhi)·0.5,
// normal = m·(1 / sqrt(m·m)) (+X, and cos θ = −1 later, when the length is 0), with the
// correctly rounded sqrt and reciprocal of megaviews_views.glsl, or, when dlo and dhi have the
// same bits, that direction itself; pad marks the degenerate cone (1) or the one direction (2).
// PASS 1: radius = sqrt(max squared distance), cos θ = min n·d clamped to [−1, 1] (1 for one
// direction), cos φ;
// pad back to 0. The same operations in the same order as view_tree.rs.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"
#include "portable.glsl"

layout(local_size_x = 256) in;
layout(constant_id = 0) const uint PASS = 0u;

void main() {
    uint k = vw_group() * 256u + gl_LocalInvocationID.x;
    VwU32 base = VwU32(pc.level_base);
    if (k >= base.v[vw_depth() + 1u]) {
        return;
    }
    VwU32 nodes = VwU32(pc.nodes);
    uint w = k * VW_NODE_WORDS;
    if (PASS == 0u) {
        VwU32 scratch = VwU32(pc.scratch);
        vec3 b[4];
        for (uint q = 0u; q < 4u; ++q) {
            for (uint c = 0u; c < 3u; ++c) {
                b[q][c] = vw_unkey(scratch.v[k * 12u + q * 3u + c]);
            }
        }
        precise vec3 center = (b[0] + b[1]) * 0.5;
        precise vec3 m = (b[2] + b[3]) * 0.5;
        precise float ss = m.x * m.x + m.y * m.y + m.z * m.z;
        float len = vw_sqrt_rn(ss);
        bool degenerate = len == 0.0 || !vw_finite(len);
        // One direction for every view (the same bits): the cone is that direction, cos θ = 1.
        bool one_dir = all(equal(floatBitsToUint(b[2]), floatBitsToUint(b[3])));
        precise vec3 normal = vec3(1.0, 0.0, 0.0);
        if (one_dir) {
            normal = b[2];
        } else if (!degenerate) {
            float inv = vw_recip_rn(len);
            normal = m * inv;
        }
        uint level = nodes.v[w + VW_N_MASK_LEVEL] >> 8;
        uint offset = nodes.v[w + VW_N_OFFSET];
        uint next = k + 1u < base.v[level + 1u] ? nodes.v[w + VW_NODE_WORDS + VW_N_OFFSET] : vw_n();
        for (uint c = 0u; c < 3u; ++c) {
            nodes.v[w + VW_N_CENTER + c] = floatBitsToUint(center[c]);
            nodes.v[w + VW_N_NORMAL + c] = floatBitsToUint(normal[c]);
        }
        nodes.v[w + VW_N_COUNT] = next - offset;
        nodes.v[w + VW_N_PAD] = one_dir ? 2u : (degenerate ? 1u : 0u);
    } else {
        float radius = vw_sqrt_rn(uintBitsToFloat(nodes.v[w + VW_N_RADIUS]));
        float c = vw_unkey(nodes.v[w + VW_N_COS_THETA]);
        c = c < -1.0 ? -1.0 : (c > 1.0 ? 1.0 : c);
        if (nodes.v[w + VW_N_PAD] == 1u) {
            c = -1.0;
        } else if (nodes.v[w + VW_N_PAD] == 2u) {
            c = 1.0;
        }
        nodes.v[w + VW_N_RADIUS] = floatBitsToUint(radius);
        nodes.v[w + VW_N_COS_THETA] = floatBitsToUint(c);
        nodes.v[w + VW_N_COS_PHI] = floatBitsToUint(vw_unkey(nodes.v[w + VW_N_COS_PHI]));
        nodes.v[w + VW_N_PAD] = 0u;
    }
}
