#version 460
// One iteration of the pair-queue traversal (seed §3.3.2, Fig. 3.2; DESIGN Appendix B), one
// thread per (scene node, view node) pair: cull (Fig. 3.4), else render when the view is
// equivalent (Fig. 3.6) — into the render list, claiming the view node's map on first use —
// else subdivide (Fig. 3.8) onto the next queue. A push that would not fit the queue sets
// the overflow flag instead of dropping pairs silently.
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    VwSceneNodes scene;
    VwViewNodes views;
    VwPairs queue_in;
    VwPairs queue_out;
    VwRenders renders;
    VwCounters counters;
    VwWords map_index; // per view node: map slot, VW_NONE or VW_CLAIMED
    VwWords maps;      // slots × texels, float bits
    uint levels;
    uint res;
    float pixel;
    uint cull;
    uint iter;
    uint parity;
    uint capacity;     // pairs per queue
    uint map_capacity; // slots
} P;

shared uint s_stats[5];

void main() {
    if (gl_LocalInvocationID.x < 5u) s_stats[gl_LocalInvocationID.x] = 0u;
    barrier();
    VwCounters c = P.counters;
    uint k = vw_flat_index(64u);
    uint count = c.queue_count[P.parity];
    if (k < count) {
        uvec2 pair = P.queue_in.p[k];
        vec3 sc;
        float sr, sside;
        uint slevel, smask;
        uvec4 sn = P.scene.n[pair.x];
        vw_scene_node(sn, P.levels, sc, sr, sside, slevel, smask);
        VwViewNode v = P.views.v[pair.y];
        vec3 vc = v.center_radius.xyz;
        float vr = v.center_radius.w;
        uint vmask = v.mask_level & 0xFFu;
        atomicAdd(s_stats[0], 1u);
        if (P.cull != 0u && vw_mv_cull(sc, sr, vc, vr, v.normal_cos_theta.xyz, v.normal_cos_theta.w, v.cos_phi)) {
            atomicAdd(s_stats[1], 1u);
        } else {
            float size = vw_mv_size(sc, sr, vc, vr, P.res);
            bool leaves = smask == 0u && vmask == 0u;
            if (leaves || (size < P.pixel && v.side <= sside)) {
                atomicAdd(s_stats[2], 1u);
                uint level = 0u;
                if (leaves) {
                    precise float half_side = sside * 0.5;
                    level = vw_mv_splat_level(vw_mv_size(sc, half_side, vc, vr, P.res), P.res);
                }
                if (level > 0u) atomicAdd(s_stats[4], 1u);
                precise vec3 vs = vw_sub3(sc, vc);
                precise float depth = sqrt(vw_dot3(vs, vs));
                uint texel = vw_mv_level_offset(P.res, level) + vw_mv_pixel(vs, P.res >> level);
                // Claim the view node's map on its first rendering; the splat pass reads the
                // slot after a barrier, so other claimants need not wait here.
                if (P.map_index.w[pair.y] == VW_NONE &&
                    atomicCompSwap(P.map_index.w[pair.y], VW_NONE, VW_CLAIMED) == VW_NONE) {
                    uint slot = atomicAdd(c.map_count, 1u);
                    if (slot >= P.map_capacity) {
                        c.map_overflow = 1u;
                    } else {
                        uint texels = vw_mv_level_offset(P.res, findLSB(P.res) + 1u);
                        for (uint t = 0u; t < texels; t++) P.maps.w[slot * texels + t] = VW_EMPTY_BITS;
                        atomicExchange(P.map_index.w[pair.y], slot);
                    }
                }
                uint at = atomicAdd(c.render_count, 1u);
                P.renders.r[at] = uvec4(pair.y, texel, floatBitsToUint(depth), pair.x);
            } else {
                atomicAdd(s_stats[3], 1u);
                bool scene_first = smask != 0u && (vmask == 0u || sside * 0.5 >= v.side);
                uint mask = scene_first ? smask : vmask;
                uint first = scene_first ? sn.z : v.first_child;
                uint n = bitCount(mask);
                uint base = atomicAdd(c.queue_count[1u - P.parity], n);
                if (base + n > P.capacity || base + n < base) {
                    atomicExchange(c.overflow, 1u);
                    atomicMin(c.overflow_iter, P.iter);
                } else {
                    for (uint r = 0u; r < n; r++) {
                        P.queue_out.p[base + r] = scene_first ? uvec2(first + r, pair.y) : uvec2(pair.x, first + r);
                    }
                }
            }
        }
    }
    barrier();
    if (gl_LocalInvocationID.x < 5u && s_stats[gl_LocalInvocationID.x] != 0u) {
        atomicAdd(c.stats[min(P.iter, VW_MAX_ITERS - 1u) * 5u + gl_LocalInvocationID.x], s_stats[gl_LocalInvocationID.x]);
    }
}
