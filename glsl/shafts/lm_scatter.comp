#version 460
// Tᵀ b by scatter, one thread per (ray, step): float atomics are unavailable, so each
// contribution w_kj b_k is added to its texel as 64-bit fixed point (scale 2^32). Integer
// addition is associative: the result does not depend on thread order. A contribution of
// magnitude ≥ limit (2^31 / entries, so no sum of all entries can overflow) sets the
// overflow flag instead of being added.
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_atomic_int64 : require
layout(local_size_x = 64) in;

layout(push_constant) uniform Push { uint steps; uint nrays; float limit; uint pad; } pc;

layout(std430, set = 0, binding = 0) readonly buffer Idx { int idx[]; };
layout(std430, set = 0, binding = 1) readonly buffer W { float wt[]; };
layout(std430, set = 0, binding = 2) readonly buffer B { float b[]; };
layout(std430, set = 0, binding = 3) buffer Acc { int64_t acc[]; };
layout(std430, set = 0, binding = 4) buffer Flag { uint overflow; };

void main() {
    uint e = gl_GlobalInvocationID.x;
    if (e >= pc.steps * pc.nrays) return;
    int t = idx[e];
    if (t < 0) return;
    float v = wt[e] * b[e / pc.steps];
    if (!(abs(v) < pc.limit)) {
        atomicOr(overflow, 1u);
        return;
    }
    atomicAdd(acc[t], int64_t(round(v * 4294967296.0)));
}
