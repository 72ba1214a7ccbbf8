#version 460
// View tree build, per level, scan phase 2 (one workgroup): the exclusive scan of the block
// totals in place, in chunks of 1024 with a carry; the level's node count gives
// level_base[level + 1]; after the last level, the indirect dispatch over all nodes.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

shared uint s_sum[256];

void main() {
    uint t = gl_LocalInvocationID.x;
    uint blocks = (vw_n() + 1023u) / 1024u;
    VwU32 sums = VwU32(pc.sums);
    uint carry = 0u;
    for (uint chunk = 0u; chunk < blocks; chunk += 1024u) {
        uint first = chunk + t * 4u;
        uint vals[4];
        uint run = 0u;
        for (uint q = 0u; q < 4u; ++q) {
            vals[q] = first + q < blocks ? sums.v[first + q] : 0u;
            run += vals[q];
        }
        s_sum[t] = run;
        barrier();
        for (uint off = 1u; off < 256u; off <<= 1) {
            uint v = t >= off ? s_sum[t - off] : 0u;
            barrier();
            s_sum[t] += v;
            barrier();
        }
        uint excl = carry + s_sum[t] - run;
        for (uint q = 0u; q < 4u; ++q) {
            if (first + q < blocks) {
                sums.v[first + q] = excl;
            }
            excl += vals[q];
        }
        carry += s_sum[255];
        barrier();
    }
    if (t == 0u) {
        VwU32 base = VwU32(pc.level_base);
        uint start = 0u;
        if (pc.level == 0u) {
            base.v[0] = 0u;
        } else {
            start = base.v[pc.level];
        }
        uint end = start + carry;
        base.v[pc.level + 1u] = end;
        if (pc.level == vw_depth()) {
            uint groups = (end + 255u) / 256u;
            // The fewest rows of ≤ 65535 groups, as even as possible (no views: no groups).
            uint gy = max((groups + 65534u) / 65535u, 1u);
            VwU32 args = VwU32(pc.args);
            args.v[0] = (groups + gy - 1u) / gy;
            args.v[1] = gy;
            args.v[2] = 1u;
        }
    }
}
