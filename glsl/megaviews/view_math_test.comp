#version 460
// Test kernel (tests/gpu_megaviews_views.rs): the integer sqrt and reciprocal of
// megaviews_views.glsl, and the device's own, on a list of floats.
#extension GL_GOOGLE_include_directive : require
#include "megaviews_views.glsl"

layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 4) buffer Words { uint v[]; };

layout(push_constant) uniform Push {
    uint64_t input_addr;   // float[n]
    uint64_t output_addr;  // uint[4n]: vw_sqrt_rn, vw_recip_rn, sqrt, 1/x (bits)
    uint n;
    uint pad;
} pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.n) {
        return;
    }
    precise float x = uintBitsToFloat(Words(pc.input_addr).v[i]);
    Words out_words = Words(pc.output_addr);
    precise float device_sqrt = sqrt(x);
    precise float device_recip = 1.0 / x;
    out_words.v[4u * i] = floatBitsToUint(vw_sqrt_rn(x));
    out_words.v[4u * i + 1u] = floatBitsToUint(vw_recip_rn(x));
    out_words.v[4u * i + 2u] = floatBitsToUint(device_sqrt);
    out_words.v[4u * i + 3u] = floatBitsToUint(device_recip);
}
