#version 460
// Texel-wise composition of two maps: max (apply_holes: hole texels go to the far plane)
// or min (compose_min: the nearer occluder wins), exactly as noise.rs.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint take_max;
    uint pad;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer A { float a[]; };
layout(std430, set = 0, binding = 1) readonly buffer B { float b[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Out { float result[]; };

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x >= pc.width || t.y >= pc.height) return;
    uint i = t.y * pc.width + t.x;
    result[i] = pc.take_max != 0u ? max(a[i], b[i]) : min(a[i], b[i]);
}
