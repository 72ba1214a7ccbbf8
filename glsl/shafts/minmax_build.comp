#version 460
// One level of the min–max mipmaps: texel (x, y) of level l = min and max over its ≤ 4
// children in level l − 1 (CPU twin: scatter::MinMaxMips::build). Level 0 holds the
// shadow map as (depth, depth).
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) buffer MipBuf { vec2 mips[]; };
layout(push_constant) uniform Push {
    uint src_offset, src_w, src_h, dst_offset, dst_w, dst_h;
} pc;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.dst_w || p.y >= pc.dst_h) return;
    vec2 r = vec2(3.0e38, -3.0e38);
    for (uint cy = 0u; cy < 2u; ++cy) {
        for (uint cx = 0u; cx < 2u; ++cx) {
            uvec2 c = p * 2u + uvec2(cx, cy);
            if (c.x < pc.src_w && c.y < pc.src_h) {
                vec2 m = mips[pc.src_offset + c.y * pc.src_w + c.x];
                r = vec2(min(r.x, m.x), max(r.y, m.y));
            }
        }
    }
    mips[pc.dst_offset + p.y * pc.dst_w + p.x] = r;
}
