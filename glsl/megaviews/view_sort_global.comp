#version 460
// View tree build, one bitonic compare-and-swap step of distance j ≥ 512 in the merge of size
// k, over global memory (one thread per pair).
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

void main() {
    uint t = vw_group() * 256u + gl_LocalInvocationID.x;
    if (t >= pc.npad / 2u) {
        return;
    }
    uint j = pc.j;
    uint i = ((t & ~(j - 1u)) << 1) | (t & (j - 1u));
    uint p = i | j;
    VwU64 keys = VwU64(pc.keys);
    uint64_t a = keys.v[i];
    uint64_t b = keys.v[p];
    bool ascending = (i & pc.k) == 0u;
    if ((a > b) == ascending) {
        keys.v[i] = b;
        keys.v[p] = a;
    }
}
