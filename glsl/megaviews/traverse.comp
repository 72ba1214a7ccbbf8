#version 460
// One step of the pair-queue traversal (seed §3.3.2, Fig. 3.2; DESIGN Appendix B) over the
// chunk args.comp scheduled, one thread per (scene node, view node) pair: cull (Fig. 3.4),
// else render when the view is equivalent (Fig. 3.6) — an atomicMin into the view node's map,
// or into the render list in the step that claims the map — else subdivide (Fig. 3.8) onto
// the next level. Chunks are sized so that their children fit; a push that would not fit
// anyway stops the traversal with an error instead of dropping pairs silently.
#extension GL_GOOGLE_include_directive : require
#include "megaviews.glsl"
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_EXT_shader_atomic_int64 : require
layout(local_size_x = 64) in;
// Bit 0: scene nodes and boxes are read through the texel views below (GpuSceneTree::texels),
// bit 1: view nodes (GpuViews::node_texels), which CPU devices fetch as vector gathers; else
// through the push constants' addresses (CPU devices run those loads lane by lane).
layout(constant_id = 0) const uint TEXEL = 0u;
// 1: the scene is the DAG itself (gpu_traverse/scene_dag.rs): pairs are 128-bit VwQuads
// entries naming a DAG node by its texel in the bounds (address, mask, box); children come
// from the encoded geometry words' pointers, turned into texels by the bounds' rank table;
// 0: the expanded scene hierarchy, 64-bit pairs.
layout(constant_id = 1) const uint SCENE_DAG = 0u;
layout(set = 0, binding = 0) uniform usamplerBuffer scene_nodes;  // RGBA32UI (DAG: the words, R32UI)
layout(set = 0, binding = 1) uniform usamplerBuffer scene_boxes;  // RG32UI (DAG: the bounds, RGBA32UI)
layout(set = 0, binding = 2) uniform usamplerBuffer view_nodes;   // RGBA32UI, 4 per node
// This dispatch's chunk (VwStep): uniform reads, vectorized on CPU devices.
layout(set = 0, binding = 3) uniform Step {
    uint level;
    uint first;
    uint count;
    uint out_base;
} S;
// The DAG scene's levels: (data base, field widths, entropy table base, first rank entry).
layout(set = 0, binding = 4) uniform DagLevels {
    uvec4 lv[18];
} D;

// The DAG's words through the texel view when TEXEL bit 0 is set (glsl/include/dag_geometry.glsl).
#define VW_WORD(words, i) (((TEXEL & 1u) != 0u) ? texelFetch(scene_nodes, int(i)).x : (words).w[i])
#define VW_TEXEL_WORDS ((TEXEL & 1u) != 0u)
#include "dag_geometry.glsl"


layout(push_constant) uniform Push {
    VwSceneNodes scene;
    VwSceneBoxes boxes;
    VwViewNodes views;
    VwPairs seeds;     // level 0
    VwPairs stack[2];  // odd levels in stack 1, even levels above 0 in stack 0
    VwRenders renders;
    VwCounters counters;
    VwWords map_index; // per view node: map slot (| VW_FRESH in its claiming step), VW_NONE or VW_CLAIMED
    VwPages maps;      // map pages: slots × texels, float bits
    VwWords mip_flags; // per slot: bit m once a texel of mip level m > 0 is written
    uint levels;
    uint res;
    float pixel;
    uint cull;
    uint capacity;     // pairs per stack
    uint map_capacity; // slots
    uint per_page;     // slots per map page
    uint dag_opts;     // the DAG scene's EncodeOptions::bits
} P;

// A DAG entry's cell and level (VwQuads).
uvec3 vw_dag_cell(uvec4 e) {
    return uvec3(e.z & 0x1FFFFu, e.w & 0x1FFFFu, (e.z >> 17) | (((e.w >> 17) & 3u) << 15));
}
uvec2 vw_dag_pack(uvec3 c, uint level) {
    return uvec2(c.x | ((c.z & 0x7FFFu) << 17), c.y | ((c.z >> 15) << 17) | (level << 19));
}

// The expanded scene's box of node i (RG32UI texels or by address).
uvec2 vw_bounds(uint i) {
    return (TEXEL & 1u) != 0u ? texelFetch(scene_boxes, int(i)).xy : P.boxes.b[i];
}

// The DAG scene's bounds texel i (RGBA32UI texels or by address): a node's (byte address,
// child mask, packed leaf box), or two rank entries.
uvec4 vw_dag_bounds(uint i) {
    return (TEXEL & 1u) != 0u ? texelFetch(scene_boxes, int(i)) : VwSceneNodes(uint64_t(P.boxes)).n[i];
}

// The texel of the DAG node at byte address `node` of a level whose rank entries start at
// `rank`.
uint vw_dag_node(uint rank, uint node) {
    uint e = rank + (node >> 5u);
    uvec4 t = vw_dag_bounds(e >> 1u);
    uvec2 r = (e & 1u) != 0u ? t.zw : t.xy;
    return r.y + bitCount(r.x & ((1u << (node & 31u)) - 1u));
}

// The fields of view node i the traversal reads.
VwViewNode view_node(uint i) {
    if ((TEXEL & 2u) == 0u) return P.views.v[i];
    VwViewNode v;
    uvec4 t0 = texelFetch(view_nodes, int(4u * i));
    uvec4 t1 = texelFetch(view_nodes, int(4u * i + 1u));
    uvec4 t2 = texelFetch(view_nodes, int(4u * i + 2u));
    uvec4 t3 = texelFetch(view_nodes, int(4u * i + 3u));
    v.center_radius = uintBitsToFloat(t0);
    v.normal_cos_theta = uintBitsToFloat(t1);
    v.cos_phi = uintBitsToFloat(t2.x);
    v.side = uintBitsToFloat(t2.y);
    v.offset = t2.z;
    v.count = t2.w;
    v.first_child = t3.x;
    v.mask_level = t3.y;
    v.parent = t3.z;
    v.pad = t3.w;
    return v;
}

// Queue and render-list slots are reserved once per subgroup (subgroup scans), not once per
// thread: the order of pairs in a queue is free, only the set matters.
void main() {
    VwCounters c = P.counters;
    uint k = vw_flat_index(64u);
    bool live = k < S.count;
    // Decision of this thread's pair: 0 none, 1 culled, 2 rendered, 3 subdivided.
    uint what = 0u;
    uvec2 pair = uvec2(0u);
    uvec4 entry = uvec4(0u); // the DAG scene's pair (SCENE_DAG)
    uvec4 dn = uvec4(0u);    // its node's bounds texel (address, mask, box)
    uvec4 render = uvec4(0u);
    bool multi = false;
    bool deferred = false; // a rendering for the render list (its map is claimed in this step)
    uint child_n = 0u;
    uint first = 0u;
    uint smask_out = 0u; // the scene node's child mask (the DAG scene's children)
    bool scene_first = false;
    if (live) {
        VwPairs queue_in = S.level == 0u ? P.seeds : P.stack[S.level & 1u];
        vec3 sc;
        float sr, sside;
        uint slevel, smask;
        uvec4 sn = uvec4(0u);
        if (SCENE_DAG != 0u) {
            u64vec2 q = VwQuads(uint64_t(queue_in)).q[S.first + k];
            entry = uvec4(unpackUint2x32(q.x), unpackUint2x32(q.y));
            pair = entry.xy;
            slevel = (entry.w >> 19) & 31u;
            vw_cell_sphere(vw_dag_cell(entry), P.levels, slevel, sc, sr, sside);
            // A leaf voxel has no node: no children, its cell as box.
            if (slevel < P.levels) dn = vw_dag_bounds(entry.x);
            smask = dn.y;
        } else {
            pair = unpackUint2x32(queue_in.p[S.first + k]);
            sn = (TEXEL & 1u) != 0u ? texelFetch(scene_nodes, int(pair.x)) : P.scene.n[pair.x];
            vw_scene_node(sn, P.levels, sc, sr, sside, slevel, smask);
        }
        VwViewNode v = view_node(pair.y);
        vec3 vc = v.center_radius.xyz;
        float vr = v.center_radius.w;
        uint vmask = v.mask_level & 0xFFu;
        // traverse::is_point: a view node of radius 0 renders like a leaf.
        bool vpoint = vmask == 0u || vr == 0.0;
        bool culled = false;
        if (P.cull != 0u) {
            vec3 n = v.normal_cos_theta.xyz;
            float ct = v.normal_cos_theta.w;
            culled = vw_mv_cull(sc, sr, vc, vr, n, ct, v.cos_phi);
            if (!culled) {
                vec3 lo, hi;
                if (SCENE_DAG != 0u) {
                    vw_cell_box(vw_dag_cell(entry), dn.zw, sside, lo, hi);
                } else {
                    uvec2 b = vw_bounds(pair.x);
                    vw_scene_box(sn, b, sside, lo, hi);
                }
                culled = vw_mv_cull_box(lo, hi, vc, vr, n, ct, v.cos_phi);
            }
            if (!culled && smask == 0u && vpoint) culled = vw_mv_leaf_center_culled(sc, vc, vr, n, ct, v.cos_phi);
        }
        if (culled) {
            what = 1u;
        } else {
            float size = vw_mv_size(sc, sr, vc, vr, P.res);
            bool leaves = smask == 0u && vpoint;
            if (leaves || (size < P.pixel && (vpoint || v.side <= sside))) {
                what = 2u;
                uint level = 0u;
                if (leaves) {
                    precise float half_side = sside * 0.5;
                    level = vw_mv_splat_level(vw_mv_size(sc, half_side, vc, vr, P.res), P.res);
                }
                multi = level > 0u;
                precise vec3 vs = vw_sub3(sc, vc);
                precise float depth = sqrt(vw_dot3(vs, vs));
                uint texel = vw_mv_level_offset(P.res, level) + vw_mv_pixel(vs, P.res >> level);
                render = uvec4(pair.y, texel, floatBitsToUint(depth), pair.x);
                // A map published in an earlier step (behind the step's barriers) takes the
                // depth here. A map claimed in this step is not known to be cleared yet: its
                // renderings go to the render list, which the splat pass writes after a
                // barrier (it also clears the slot's VW_FRESH bit). The set of atomicMin
                // writes is the same either way, so the maps are too.
                uint w = P.map_index.w[pair.y];
                uint texels = vw_mv_level_offset(P.res, findLSB(P.res) + 1u);
                if (w < P.map_capacity) {
                    VwWords page = vw_map(P.maps, P.per_page, w);
                    atomicMin(page.w[vw_map_word(P.per_page, texels, w, texel)], render.z);
                    if (level > 0u) atomicOr(P.mip_flags.w[w], 1u << level);
                } else {
                    deferred = true;
                    if (w == VW_NONE && atomicCompSwap(P.map_index.w[pair.y], VW_NONE, VW_CLAIMED) == VW_NONE) {
                        uint slot = atomicAdd(c.map_count, 1u);
                        if (slot >= P.map_capacity) {
                            c.map_overflow = 1u;
                        } else {
                            VwWords page = vw_map(P.maps, P.per_page, slot);
                            uint at = vw_map_word(P.per_page, texels, slot, 0u);
                            for (uint t = 0u; t < texels; t++) page.w[at + t] = VW_EMPTY_BITS;
                            atomicExchange(P.map_index.w[pair.y], slot | VW_FRESH);
                        }
                    }
                }
            } else {
                what = 3u;
                scene_first = smask != 0u && (vpoint || sside * 0.5 >= v.side);
                uint mask = scene_first ? smask : vmask;
                smask_out = smask;
                first = scene_first ? sn.z : v.first_child;
                child_n = bitCount(mask);
            }
        }
    }
    // Subgroup-aggregated reservations and counts (uniform control flow from here on). CPU
    // devices run each subgroup operation as a loop over the lanes, so one scan and two
    // reductions of packed fields serve them all: children (at most 8 a lane, so below 2^16
    // for a subgroup of at most 128) and renderings for the list in the low and high halves;
    // culled and subdivided pairs in 8-bit fields, multi-pixel ones above. The pairs per
    // level are the chunks' sizes (args.comp); the rendered ones are the pairs neither culled
    // nor subdivided.
    uint both = child_n | (deferred ? 1u << 16 : 0u);
    uint both_off = subgroupExclusiveAdd(both);
    uint both_total = subgroupAdd(both);
    uint counts = subgroupAdd((what == 1u ? 1u : 0u) | (what == 3u ? 1u << 8 : 0u) | (multi ? 1u << 16 : 0u));
    uint q_off = both_off & 0xFFFFu, r_off = both_off >> 16;
    uint q_total = both_total & 0xFFFFu, r_total = both_total >> 16;
    uint r_base = 0u, q_base = 0u;
    // Lane 0 is active: no invocation has returned, control flow has rejoined, and the 64
    // invocations of a workgroup fill its subgroups from lane 0.
    if (gl_SubgroupInvocationID == 0u) {
        if (r_total != 0u) r_base = atomicAdd(c.render_count, r_total);
        if (q_total != 0u) q_base = atomicAdd(c.level_count[S.level + 1u], q_total);
        // The statistics are 64-bit (a level can pass 2^32 pairs); culled and subdivided share
        // a cache line with the level's pairs and multi-pixel count.
        uint at = 4u * S.level;
        if ((counts & 0xFFu) != 0u) atomicAdd(c.stats[at + 2u], uint64_t(counts & 0xFFu));
        if ((counts & 0xFF00u) != 0u) atomicAdd(c.stats[at + 3u], uint64_t((counts >> 8) & 0xFFu));
        if ((counts >> 16) != 0u) atomicAdd(c.stats[at + 1u], uint64_t(counts >> 16));
    }
    r_base = subgroupBroadcastFirst(r_base);
    q_base = subgroupBroadcastFirst(q_base);
    if (deferred) P.renders.r[r_base + r_off] = u64vec2(packUint2x32(render.xy), packUint2x32(render.zw));
    if (what == 3u) {
        uint base = S.out_base + q_base + q_off;
        if (base + child_n > P.capacity || base + child_n < base) {
            atomicExchange(c.stuck, VW_STUCK_SPILL);
        } else {
            VwPairs queue_out = P.stack[(S.level + 1u) & 1u];
            if (SCENE_DAG != 0u) {
                VwQuads out_q = VwQuads(uint64_t(queue_out));
                if (scene_first) {
                    // The children of the DAG node: their texels (from the pointers' byte
                    // addresses; none below the leaf parents: leaf voxels) and cells, in
                    // child order.
                    uint slevel = (entry.w >> 19) & 31u;
                    uvec4 lv = D.lv[slevel];
                    bool leaf_parent = slevel + 1u == P.levels;
                    uint rank = leaf_parent ? 0u : D.lv[slevel + 1u].w;
                    uvec3 cell = vw_dag_cell(entry) * 2u;
                    uint todo = smask_out;
                    for (uint r = 0u; r < child_n; r++) {
                        uint kk = uint(findLSB(todo));
                        todo &= todo - 1u;
                        uint child = leaf_parent ? VW_LEAF
                            : vw_dag_node(rank, vw_child_pointer(VwWords(uint64_t(P.scene)), lv.z, lv.x, lv.y, P.dag_opts, dn.x, smask_out, r));
                        uvec2 zw = vw_dag_pack(cell + uvec3(kk & 1u, (kk >> 1u) & 1u, (kk >> 2u) & 1u), slevel + 1u);
                        out_q.q[base + r] = u64vec2(packUint2x32(uvec2(child, pair.y)), packUint2x32(zw));
                    }
                } else {
                    for (uint r = 0u; r < child_n; r++) {
                        out_q.q[base + r] = u64vec2(packUint2x32(uvec2(entry.x, first + r)), packUint2x32(entry.zw));
                    }
                }
            } else {
                for (uint r = 0u; r < child_n; r++) {
                    queue_out.p[base + r] = packUint2x32(scene_first ? uvec2(first + r, pair.y) : uvec2(pair.x, first + r));
                }
            }
        }
    }
}
