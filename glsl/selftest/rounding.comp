#version 460
// The rounding probe (src/passes/selftest/rounding.rs): sqrt, division and reciprocal of
// given inputs, written as they come out, for the host to compare with correctly rounded f32.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 4) buffer Floats { float v[]; };

layout(push_constant) uniform Push {
    uint64_t a;   // n inputs
    uint64_t b;   // n inputs
    uint64_t dst; // 3n: sqrt(a), a / b, 1 / b
    uint n;
    uint pad;
} pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.n) return;
    precise float x = Floats(pc.a).v[i];
    precise float y = Floats(pc.b).v[i];
    precise float s = sqrt(x);
    precise float q = x / y;
    precise float r = 1.0 / y;
    Floats o = Floats(pc.dst);
    o.v[3u * i] = s;
    o.v[3u * i + 1u] = q;
    o.v[3u * i + 2u] = r;
}
