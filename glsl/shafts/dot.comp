#version 460
// s[slot] = a · b by one workgroup: strided per-thread partial sums, then a shared-memory
// tree (fixed order: deterministic). One group suits the CG vectors (light-map texels,
// constraint rays); it reads each element once.
layout(local_size_x = 256) in;

layout(push_constant) uniform Push { uint n; uint slot; } pc;

layout(std430, set = 0, binding = 0) readonly buffer A { float a[]; };
layout(std430, set = 0, binding = 1) readonly buffer Bv { float b[]; };
layout(std430, set = 0, binding = 2) buffer S { float s[]; };

shared float part[256];

void main() {
    uint l = gl_LocalInvocationIndex;
    float acc = 0.0;
    for (uint i = l; i < pc.n; i += 256u) acc += a[i] * b[i];
    part[l] = acc;
    barrier();
    for (uint w = 128u; w > 0u; w >>= 1) {
        if (l < w) part[l] += part[l + w];
        barrier();
    }
    if (l == 0u) s[pc.slot] = part[0];
}
