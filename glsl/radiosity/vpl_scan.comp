#version 460
// Compaction of the VPL slots of vpl.comp in slot order (a deterministic order, the CPU
// reference's): pc.x = 0: one thread per block of 1024 slots writes the exclusive prefix of
// counts inside the block and the block's sum; 1: one thread turns the block sums into an
// exclusive prefix and writes the header (count, total, capacity, overflow); 2: one thread
// per slot copies its VPLs to out[prefix + b] while below the capacity.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    RtDag dag;
    uint64_t slots_addr;
    uint64_t counts_addr;
    uint64_t offsets_addr;
    uint64_t blocks_addr;
    uint64_t out_addr;
    uint64_t header_addr;
    uint64_t guard_addr;   // vpl.comp's loop guard flag (unused here)
    vec4 corner;
    vec4 du;
    vec4 dv;
    vec4 dir;
    vec4 flux;
    uint side;
    uint tiles_x;
    uint n_slots;
    uint bounces;
    uint seed_mix;
    uint capacity;
    uint n_blocks;
    uint pad1;
} P;

layout(push_constant) uniform Push { uvec4 pc; };

// 1024: the single-thread scan of pass 1 then loops ≤ 2^24 / 1024 = 16,384 times, well inside
// lavapipe's 65,535 loop iterations per invocation (256 would reach 65,536).
const uint BLOCK = 1024u;

void main() {
    uint id = gl_GlobalInvocationID.x;
    RtUints counts = RtUints(P.counts_addr);
    RtUints offsets = RtUints(P.offsets_addr);
    RtUints blocks = RtUints(P.blocks_addr);
    if (pc.x == 0u) {
        if (id >= P.n_blocks) return;
        uint sum = 0u;
        uint end = min((id + 1u) * BLOCK, P.n_slots);
        for (uint s = id * BLOCK; s < end; s++) {
            offsets.u[s] = sum;
            sum += counts.u[s];
        }
        blocks.u[id] = sum;
    } else if (pc.x == 1u) {
        if (id != 0u) return;
        uint sum = 0u;
        for (uint b = 0u; b < P.n_blocks; b++) {
            uint v = blocks.u[b];
            blocks.u[b] = sum;
            sum += v;
        }
        RtUints header = RtUints(P.header_addr);
        uint count = min(sum, P.capacity);
        header.u[0] = count;
        header.u[1] = sum;
        header.u[2] = P.capacity;
        header.u[3] = sum - count;
    } else {
        if (id >= P.n_slots) return;
        uint base = blocks.u[id / BLOCK] + offsets.u[id];
        uint n = counts.u[id];
        RtVpls slots = RtVpls(P.slots_addr);
        RtVpls outv = RtVpls(P.out_addr);
        for (uint b = 0u; b < n; b++) {
            uint at = base + b;
            if (at < P.capacity) outv.v[at] = slots.v[id * P.bounces + b];
        }
    }
}
