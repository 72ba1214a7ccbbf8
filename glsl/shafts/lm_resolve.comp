#version 460
// Fixed-point accumulator → f32 (÷ 2^32), clearing the accumulator for the next Tᵀ b.
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
layout(local_size_x = 64) in;

layout(push_constant) uniform Push { uint n; } pc;

layout(std430, set = 0, binding = 0) buffer Acc { int64_t acc[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Out { float y[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.n) return;
    y[i] = float(acc[i]) / 4294967296.0;
    acc[i] = 0l;
}
