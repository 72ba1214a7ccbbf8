#version 460
// View tree build, bitonic sort inside blocks of 512 keys in shared memory: k = 0 sorts each
// block (ascending or descending by the bitonic rule of its global index); k > 512 runs the
// compare distances 256..1 of the merge of size k.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

shared uint64_t s_keys[512];

void step(uint base, uint t, uint k, uint j) {
    uint i = ((t & ~(j - 1u)) << 1) | (t & (j - 1u));
    uint p = i | j;
    uint64_t a = s_keys[i];
    uint64_t b = s_keys[p];
    bool ascending = ((base + i) & k) == 0u;
    if ((a > b) == ascending) {
        s_keys[i] = b;
        s_keys[p] = a;
    }
    barrier();
}

void main() {
    uint base = vw_group() * 512u;
    if (base >= pc.npad) {
        return;
    }
    uint t = gl_LocalInvocationID.x;
    VwU64 keys = VwU64(pc.keys);
    s_keys[t] = keys.v[base + t];
    s_keys[t + 256u] = keys.v[base + t + 256u];
    barrier();
    if (pc.k == 0u) {
        for (uint k = 2u; k <= 512u; k <<= 1) {
            for (uint j = k >> 1; j > 0u; j >>= 1) {
                step(base, t, k, j);
            }
        }
    } else {
        for (uint j = 256u; j > 0u; j >>= 1) {
            step(base, t, pc.k, j);
        }
    }
    keys.v[base + t] = s_keys[t];
    keys.v[base + t + 256u] = s_keys[t + 256u];
}
