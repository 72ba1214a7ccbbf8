#version 460
// The loop guard's own test: each invocation counts `n` loop trips into out[i], then calls
// vw_loop_guard. On lavapipe a count past 65,535 is cut short and must raise the flag.
#extension GL_GOOGLE_include_directive : require
#include "loop_guard.glsl"
layout(local_size_x = 8) in;

layout(buffer_reference, std430, buffer_reference_align = 4) buffer Out { uint v[]; };

layout(push_constant) uniform Push {
    uint64_t flag;
    uint64_t out_addr;
    uint n;
    uint pad;
} pc;

void main() {
    uint trips = 0u;
    for (uint i = 0u; i < pc.n; ++i) {
        trips += 1u;
    }
    Out(pc.out_addr).v[gl_GlobalInvocationID.x] = trips;
    vw_loop_guard(pc.flag);
}
