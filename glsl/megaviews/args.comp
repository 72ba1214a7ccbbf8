#version 460
// Turns the frame's counters into the indirect arguments of the next dispatch, so the GPU
// sizes its own work (no CPU round trip inside a frame). Mode 0: the traversal of queue
// `parity` (resets the other queue and the render list; after an overflow it stops the pass:
// no more work, the overflowed iteration's input queue stays intact for the host to split).
// Mode 1: the splat of the render list. Mode 2: the push over the allocated maps; mode 3: the
// fusion, one workgroup per view. Both are empty after an overflow (the host finishes the
// frame in more passes and runs them then). Mode 4, after the seeding: no seed pair when the
// GPU's view count is 0 (the view root then does not exist).
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 1) in;

layout(push_constant) uniform Push {
    VwCounters counters;
    VwWords count;  // the GPU's view count (null: `views` is the count)
    uint mode;
    uint parity;
    uint pad;
    uint views;     // the view count, or its upper bound when `count` is set
} P;

uint view_count() {
    return uint64_t(P.count) != 0ul ? min(P.count.w[0], P.views) : P.views;
}

// The fewest rows of at most 65535 groups, as even as possible: a CPU device (lavapipe)
// pays for every workgroup, also for those past the end that only return.
uvec4 grid(uint n) {
    uint groups = (n + 63u) / 64u;
    uint y = max((groups + 65534u) / 65535u, 1u);
    uint x = (groups + y - 1u) / y;
    return uvec4(x, y, 1u, n);
}

void main() {
    VwCounters c = P.counters;
    if (P.mode == 0u) {
        if (c.overflow != 0u) {
            c.args_traverse = uvec4(0u, 1u, 1u, 0u);
            c.render_count = 0u;
            return;
        }
        c.queue_count[1u - P.parity] = 0u;
        c.render_count = 0u;
        c.args_traverse = grid(c.queue_count[P.parity]);
    } else if (P.mode == 1u) {
        c.args_render = grid(c.render_count);
    } else if (P.mode == 2u) {
        // One workgroup per map (push.comp).
        c.args_maps = c.overflow != 0u ? uvec4(0u, 1u, 1u, 0u) : grid(min(c.map_count, 0xFFFFFFFFu / 64u) * 64u);
    } else if (P.mode == 3u) {
        c.args_fuse = c.overflow != 0u ? uvec4(0u, 1u, 1u, 0u) : grid(view_count() * 64u);
    } else if (view_count() == 0u) {
        c.queue_count[0] = 0u;
    }
}
