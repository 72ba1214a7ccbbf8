#version 460
// Turns the frame's counters into the indirect arguments of the next dispatch, so the GPU
// sizes and schedules its own work (no CPU round trip inside a frame).
//
// Mode 0 schedules the next traversal chunk (seed §3.6: a frame larger than the queue runs
// in parts, never dropping a pair). The pending pairs of each level sit in the stack of the
// level's parity, on top of the levels of the same parity above it; the next chunk is taken
// from the deepest level with pending pairs (depth first), at most as many pairs as the other
// stack has room for their children (8 per pair) from the top of its own pending pairs. Such a
// chunk can never overflow, and when every level fits, each level is one chunk: the
// breadth-first ping-pong of the seed. Mode 1: the splat of the render list. Mode 2: the push
// over the allocated maps; mode 3: the fusion, one workgroup per view; both are empty while
// pairs are pending (the host then records more chunks and runs them again). The fusion is
// recorded once per pipeline it may need (by address; through texel views of 1..=8 map
// pages), and mode 3 gives groups to the one that reads the pages the claimed maps fill.
// Mode 4, after the seeding: no seed pair when the GPU's view count is 0 (the view root then
// does not exist).
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 1) in;

layout(push_constant) uniform Push {
    VwCounters counters;
    VwStep step;
    VwWords count;  // the GPU's view count (null: `views` is the count)
    VwArgs fuse_args; // mode 3: the texel fusion's arguments per page count (null: none)
    uint mode;
    uint capacity;  // pairs per stack, and entries of the render list
    uint views;     // the view count, or its upper bound when `count` is set
    uint per_page;  // map slots per page (a power of two)
    uint texel_pages; // mode 3: page counts the texel fusion is recorded for, 0..=8
    uint pad;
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

const uvec4 NO_GROUPS = uvec4(0u, 1u, 1u, 0u);

bool pending(VwCounters c) {
    for (uint l = 0u; l < VW_MAX_ITERS; l++) {
        if (c.level_count[l] != 0u) return true;
    }
    return false;
}

void schedule(VwCounters c) {
    c.render_count = 0u;
    c.args_traverse = NO_GROUPS;
    P.step.count = 0u;
    if (c.stuck != 0u) return;
    // Levels below the last chunk's child level are empty: that chunk was the deepest.
    uint top = c.level == VW_NONE ? 0u : min(c.level + 1u, VW_MAX_ITERS - 1u);
    uint d = VW_NONE;
    for (uint l = top + 1u; l > 0u; l--) {
        if (c.level_count[l - 1u] != 0u) {
            d = l - 1u;
            break;
        }
    }
    if (d == VW_NONE) return;
    if (d + 1u >= VW_MAX_ITERS) {
        c.stuck = VW_STUCK_DEPTH;
        return;
    }
    uint n = c.level_count[d];
    // The child level starts on the pending pairs of the level above this one (same stack);
    // level 0 lives in the seeds, so levels 1 and 2 start their stacks.
    uint out_base = d >= 2u ? c.level_base[d - 1u] + c.level_count[d - 1u] : 0u;
    uint room = P.capacity - min(out_base, P.capacity);
    uint b = min(n, room / 8u);
    if (b == 0u) {
        c.stuck = VW_STUCK_ROOM;
        return;
    }
    c.level_count[d] = n - b;
    c.level_base[d + 1u] = out_base;
    c.level_count[d + 1u] = 0u;
    c.level = d;
    c.steps += 1u;
    c.stats[4u * d] += uint64_t(b); // the level's pairs
    P.step.level = d;
    P.step.first = c.level_base[d] + n - b;
    P.step.count = b;
    P.step.out_base = out_base;
    c.args_traverse = grid(b);
}

void main() {
    VwCounters c = P.counters;
    if (P.mode == 0u) {
        schedule(c);
    } else if (P.mode == 1u) {
        c.args_render = grid(c.render_count);
    } else if (P.mode == 2u) {
        // One workgroup per map (push.comp).
        bool wait = pending(c) || c.stuck != 0u;
        c.args_maps = wait ? NO_GROUPS : grid(min(c.map_count, 0xFFFFFFFFu / 64u) * 64u);
    } else if (P.mode == 3u) {
        bool wait = pending(c) || c.stuck != 0u;
        uvec4 g = wait ? NO_GROUPS : grid(view_count() * 64u);
        // Pages holding the claimed slots (slots are claimed in order from 0).
        uint used = (c.map_count >> findLSB(P.per_page)) + uint((c.map_count & (P.per_page - 1u)) != 0u);
        used = max(used, 1u);
        bool texels = used <= P.texel_pages;
        c.args_fuse = texels ? NO_GROUPS : g;
        for (uint p = 0u; p < P.texel_pages; p++) P.fuse_args.a[p] = p + 1u == used ? g : NO_GROUPS;
    } else if (view_count() == 0u) {
        c.level_count[0] = 0u;
    }
}
