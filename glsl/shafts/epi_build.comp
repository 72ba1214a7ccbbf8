#version 460
// One level of the rows' 1D min–max trees: node i = min/max of nodes 2i, 2i + 1.
layout(local_size_x = 64) in;
layout(std430, binding = 0) buffer MipBuf { vec2 mips[]; };
layout(push_constant) uniform Push { uint src_offset, src_len, dst_offset, dst_len, slices, first_row; } pc;
void main() {
    uint i = gl_GlobalInvocationID.x, k = (pc.first_row + gl_GlobalInvocationID.y) % pc.slices;
    if (i >= pc.dst_len) return;
    vec2 r = vec2(3.4e38, -3.4e38);
    for (uint c = 0u; c < 2u; ++c) {
        uint s = 2u * i + c;
        if (s < pc.src_len) {
            vec2 m = mips[pc.src_offset + k * pc.src_len + s];
            r = vec2(min(r.x, m.x), max(r.y, m.y));
        }
    }
    mips[pc.dst_offset + k * pc.dst_len + i] = r;
}
