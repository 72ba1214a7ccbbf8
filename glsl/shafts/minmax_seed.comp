#version 460
// Level 0 of the min–max mipmaps from the shadow map.
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer ShadowBuf { float shadow[]; };
layout(std430, binding = 1) writeonly buffer MipBuf { vec2 mips[]; };
layout(push_constant) uniform Push { uint n; } pc;
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < pc.n) mips[i] = vec2(shadow[i]);
}
