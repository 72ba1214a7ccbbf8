#version 460
// View tree build, per level, scan phase 1: flag[i] = sorted view i starts a node of the level;
// the inclusive scan of the flags inside each block of 1024 views (256 threads × 4), and the
// block totals.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

shared uint s_sum[256];

void main() {
    uint block = vw_group();
    if (block * 1024u >= vw_n()) {
        return;
    }
    uint t = gl_LocalInvocationID.x;
    uint first = block * 1024u + t * 4u;
    uint incl[4];
    uint run = 0u;
    for (uint q = 0u; q < 4u; ++q) {
        uint i = first + q;
        run += (i < vw_n() && vw_starts_node(i, pc.level)) ? 1u : 0u;
        incl[q] = run;
    }
    s_sum[t] = run;
    barrier();
    for (uint off = 1u; off < 256u; off <<= 1) {
        uint v = t >= off ? s_sum[t - off] : 0u;
        barrier();
        s_sum[t] += v;
        barrier();
    }
    uint before = s_sum[t] - run;
    VwU32 scan = VwU32(pc.scan_cur);
    for (uint q = 0u; q < 4u; ++q) {
        if (first + q < vw_n()) {
            scan.v[first + q] = before + incl[q];
        }
    }
    if (t == 255u) {
        VwU32(pc.sums).v[block] = s_sum[255];
    }
}
