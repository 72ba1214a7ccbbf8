#version 460
// Work-queue stream compaction: every element whose value passes the predicate pushes its
// index onto a queue. Slots are reserved per workgroup with one global atomicAdd on the
// counter (the pattern the pair queue of MegaViews uses), after a shared-memory count.
layout(local_size_x_id = 0) in;

layout(push_constant) uniform Push {
    uint n;          // number of elements
    uint modulus;    // keep value v when v % modulus < keep_below
    uint keep_below;
    uint pad;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Values { uint values[]; };
layout(std430, set = 0, binding = 1) buffer Counter { uint count; };
layout(std430, set = 0, binding = 2) writeonly buffer Queue { uint queue[]; };

shared uint s_count;
shared uint s_base;

void main() {
    uint i = gl_GlobalInvocationID.x;
    bool keep = i < pc.n && (values[i] % pc.modulus) < pc.keep_below;
    if (gl_LocalInvocationIndex == 0) s_count = 0;
    barrier();
    uint local = keep ? atomicAdd(s_count, 1u) : 0u;
    barrier();
    if (gl_LocalInvocationIndex == 0) s_base = atomicAdd(count, s_count);
    barrier();
    if (keep) queue[s_base + local] = i;
}
