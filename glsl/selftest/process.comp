#version 460
// Consumes the queue (dispatched indirectly): result[i] = hash(value[i] ^ i) for every
// queued element i; elements that were not queued keep the fill value.
#extension GL_GOOGLE_include_directive : require
#include "hash.glsl"
layout(local_size_x_id = 0) in;

layout(std430, set = 0, binding = 0) readonly buffer Values { uint values[]; };
layout(std430, set = 0, binding = 1) readonly buffer Counter { uint count; };
layout(std430, set = 0, binding = 2) readonly buffer Queue { uint queue[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Result { uint result[]; };

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= count) return;
    uint i = queue[k];
    result[i] = vw_hash32(values[i] ^ i);
}
