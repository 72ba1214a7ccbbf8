// MegaViews on the GPU: node layouts, the pair-queue buffers and the pair decisions. The
// decisions are the CPU's (src/passes/megaviews/exact.rs, paraboloid.rs) op for op, with
// every float `precise` (no FMA contraction) and no transcendental, so GPU and CPU agree bit
// for bit on lavapipe. Everything is reached by buffer device address.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

const uint VW_NONE = 0xFFFFFFFFu;
const uint VW_CLAIMED = 0xFFFFFFFEu;
// Map index bit of a slot claimed in the current traversal step (map slots stay below it).
const uint VW_FRESH = 0x80000000u;
const uint VW_EMPTY_BITS = 0x7F800000u; // +inf: an empty texel
const uint VW_MAX_ITERS = 64u;

// Scene node (16 B): x = cell x | cell y << 16, y = cell z | level << 16 | child mask << 24,
// z = first child, w = average color (RGBA8).
layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer VwSceneNodes { uvec4 n[]; };
// Per scene node, the box of its leaves (vw_scene_box).
layout(buffer_reference, std430, buffer_reference_align = 8) readonly buffer VwSceneBoxes { uvec2 b[]; };

// VwView, VwViewNode and their buffer references: the layouts the view-tree build writes.
#include "megaviews_views.glsl"
#include "portable.glsl"

// A (scene node, view node) pair in one 64-bit word (scene node in the low half): CPU devices
// run each component of a vector load or store as its own lane-by-lane loop.
layout(buffer_reference, std430, buffer_reference_align = 8) buffer VwPairs { uint64_t p[]; };
// Render list entry: (view node, texel in its map), (depth bits, scene node), each pair in
// one 64-bit word (as VwPairs).
layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwRenders { u64vec2 r[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer VwWords { uint w[]; };
// Both as glsl/include/dag_geometry.glsl reads them (the DAG scene's words).
#define VW_WORDS_DECLARED
// A DAG scene entry and its view node in 128 bits (traverse.comp with SCENE_DAG): x = the DAG
// node's byte address in its level (VW_DAG_LEAF for a leaf voxel), y = the view node, z = cell
// x | cell z bits 0..14 << 17, w = cell y | cell z bits 15..16 << 17 | level << 19.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwQuads { u64vec2 q[]; };

// The view nodes' maps in pages (src/passes/megaviews/map_pages.rs): slot s lives in page
// s / per_page at word (s mod per_page) · texels; the table holds each page's address.
layout(buffer_reference, std430, buffer_reference_align = 8) readonly buffer VwPages { uint64_t a[]; };
// per_page is a power of two (map_pages.rs): shifts, as integer division is slow on CPU devices.
VwWords vw_map(VwPages pages, uint per_page, uint slot) { return VwWords(pages.a[slot >> findLSB(per_page)]); }
uint vw_map_word(uint per_page, uint texels, uint slot, uint t) { return (slot & (per_page - 1u)) * texels + t; }

// The frame's counters (one buffer; the indirect arguments live in it too). The pending pairs
// of traversal level l are level_count[l] pairs from level_base[l] of their buffer: level 0
// in the seeds, odd levels in stack 1, even levels above 0 in stack 0 (args.comp, seed §3.6).
layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwCounters {
    uint level;          // the level of the last chunk scheduled; VW_NONE before the first
    uint steps;          // chunks traversed
    uint stuck;          // 0, else why the traversal stopped with pairs left (VW_STUCK_*)
    uint pad0;
    uint render_count;
    uint map_count;
    uint map_overflow;
    uint pad1;
    uvec4 args_traverse; // offset 32
    uvec4 args_render;   // offset 48
    uvec4 args_maps;     // offset 64
    uvec4 args_fuse;     // offset 80
    uint level_count[VW_MAX_ITERS]; // offset 96
    uint level_base[VW_MAX_ITERS];  // offset 352
    // Offset 608: VW_MAX_ITERS × (pairs, multi-pixel, culled, subdivided), 64-bit: a level of
    // ManyLoDs with a million views holds more than 2^32 pairs.
    uint64_t stats[];
};
// Why a traversal stopped with pairs left: no room in the stacks for one pair's children;
// a level past VW_MAX_ITERS; a chunk's children past the stack (never, as chunks are sized
// for their worst case: a bug).
const uint VW_STUCK_ROOM = 1u;
const uint VW_STUCK_DEPTH = 2u;
const uint VW_STUCK_SPILL = 3u;

// The chunk of pairs one traversal dispatch reads (args.comp writes it, traverse.comp reads
// it as a uniform block): its level, first pair and count, and where its children go.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwStep {
    uint level;
    uint first;
    uint count;
    uint out_base;
};

// Indirect dispatch arguments (x, y, z groups; w: the threads they are for).
layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwArgs { uvec4 a[]; };

const float VW_HALF_SQRT3 = 0.8660254;

// Grid-space sphere of a cell of side 2^(levels − level) (the CPU's SceneNode center, radius).
void vw_cell_sphere(uvec3 cell, uint levels, uint level, out vec3 center, out float radius, out float side) {
    precise float s = float(1u << (levels - level));
    precise vec3 c = vec3((float(cell.x) + 0.5) * s, (float(cell.y) + 0.5) * s, (float(cell.z) + 0.5) * s);
    center = c;
    side = s;
    precise float r = s * VW_HALF_SQRT3;
    radius = r;
}

// Grid-space sphere of a scene node.
void vw_scene_node(uvec4 n, uint levels, out vec3 center, out float radius, out float side, out uint level,
                   out uint mask) {
    level = (n.y >> 16) & 0xFFu;
    mask = n.y >> 24;
    vw_cell_sphere(uvec3(n.x & 0xFFFFu, n.x >> 16, n.y & 0xFFFFu), levels, level, center, radius, side);
}

float vw_dot3(vec3 a, vec3 b) {
    precise float d = a.x * b.x + a.y * b.y + a.z * b.z;
    return d;
}

vec3 vw_sub3(vec3 a, vec3 b) {
    precise vec3 d = vec3(a.x - b.x, a.y - b.y, a.z - b.z);
    return d;
}

float vw_sin_of(float c) {
    precise float s = sqrt(max(1.0 - c * c, 0.0));
    return s;
}

// exact::cone: (sin ψ, cos ψ) of ψ = θ + φ; false when ψ ≥ π (every direction).
bool vw_mv_cone(float cos_theta, float cos_phi, out float s_psi, out float c_psi) {
    s_psi = 0.0;
    c_psi = -1.0;
    if (cos_phi <= -cos_theta) return false;
    precise float st = vw_sin_of(cos_theta);
    precise float sp = vw_sin_of(cos_phi);
    precise float s = st * cos_phi + cos_theta * sp;
    precise float c = cos_theta * cos_phi - st * sp;
    s_psi = s;
    c_psi = c;
    return true;
}

// exact::outside_cone
bool vw_mv_outside_cone(vec3 vs, vec3 n, float s_psi, float c_psi, float margin) {
    precise float len2 = vw_dot3(vs, vs);
    precise float len = sqrt(len2);
    if (len == 0.0) return false;
    precise float nd = vw_dot3(n, vs);
    precise float fs = sqrt(max(len2 - nd * nd, 0.0)) * c_psi - nd * s_psi;
    precise float m = margin + 1e-4 * max(len, 1.0);
    return nd < len * c_psi && fs > m;
}

// exact::cull
bool vw_mv_cull(vec3 sc, float sr, vec3 vc, float vr, vec3 n, float cos_theta, float cos_phi) {
    float s_psi, c_psi;
    if (!vw_mv_cone(cos_theta, cos_phi, s_psi, c_psi)) return false;
    precise float margin = sr + vr;
    return vw_mv_outside_cone(vw_sub3(sc, vc), n, s_psi, c_psi, margin);
}

// exact::cull_box: every corner of the leaves' box [lo, hi] outside the cone by more than vr
// (only for ψ ≥ π/2, where the outside is convex).
bool vw_mv_cull_box(vec3 lo, vec3 hi, vec3 vc, float vr, vec3 n, float cos_theta, float cos_phi) {
    float s_psi, c_psi;
    if (!vw_mv_cone(cos_theta, cos_phi, s_psi, c_psi) || c_psi > 0.0) return false;
    uint k0 = (n.x >= 0.0 ? 1u : 0u) | (n.y >= 0.0 ? 2u : 0u) | (n.z >= 0.0 ? 4u : 0u);
    for (uint j = 0u; j < 8u; j++) {
        uint k = j ^ k0;
        vec3 corner = vec3((k & 1u) == 0u ? lo.x : hi.x, (k & 2u) == 0u ? lo.y : hi.y, (k & 4u) == 0u ? lo.z : hi.z);
        if (!vw_mv_outside_cone(vw_sub3(corner, vc), n, s_psi, c_psi, vr)) return false;
    }
    return true;
}

// fusion::texel_in_frustum: whether a view (unit dir, cos φ, φ) sees unit direction d; the
// fusion leaves every texel outside it empty.
bool vw_mv_texel_in_frustum(vec3 dir, float cos_phi, float phi, vec3 d) {
    if (phi >= uintBitsToFloat(0x40490FDBu)) return true; // π as f32
    precise float len = sqrt(vw_dot3(d, d));
    precise float lc = len * cos_phi;
    return len == 0.0 || vw_dot3(dir, d) >= lc;
}

// exact::leaf_center_culled: a leaf × point-view pair is drawn only when the leaf's center may
// be in a view's frustum (brute force's rule; a single view takes traverse::in_frustum's test).
bool vw_mv_leaf_center_culled(vec3 sc, vec3 vc, float vr, vec3 n, float cos_theta, float cos_phi) {
    precise vec3 vs = vw_sub3(sc, vc);
    if (vr == 0.0 && cos_theta == 1.0) {
        if (cos_phi <= -1.0) return false;
        precise float len = sqrt(vw_dot3(vs, vs));
        precise float lc = len * cos_phi;
        return !(len == 0.0 || vw_dot3(n, vs) >= lc);
    }
    float s_psi, c_psi;
    if (!vw_mv_cone(cos_theta, cos_phi, s_psi, c_psi)) return false;
    return vw_mv_outside_cone(vs, n, s_psi, c_psi, vr);
}

// The leaves' box of a scene node at `cell` (pack_boxes, scene_dag::pack_box): per axis
// 10-bit offsets of lo from the cell's low corner (x) and of hi from its high corner (y).
void vw_cell_box(uvec3 cell, uvec2 b, float side, out vec3 lo, out vec3 hi) {
    uvec3 s = uvec3(uint(side));
    uvec3 l = cell * s + uvec3(b.x & 0x3FFu, (b.x >> 10) & 0x3FFu, b.x >> 20);
    uvec3 h = (cell + 1u) * s - uvec3(b.y & 0x3FFu, (b.y >> 10) & 0x3FFu, b.y >> 20);
    lo = vec3(l);
    hi = vec3(h);
}

void vw_scene_box(uvec4 n, uvec2 b, float side, out vec3 lo, out vec3 hi) {
    vw_cell_box(uvec3(n.x & 0xFFFFu, n.x >> 16, n.y & 0xFFFFu), b, side, lo, hi);
}


// exact::projected_size
float vw_mv_size(vec3 sc, float sr, vec3 vc, float vr, uint res) {
    precise vec3 vs = vw_sub3(sc, vc);
    precise float len2 = vw_dot3(vs, vs);
    precise float len = sqrt(len2);
    precise float d = max(len - vr, 0.0);
    if (d <= sr) return uintBitsToFloat(VW_EMPTY_BITS);
    precise float q = sqrt(d * d - sr * sr);
    if (q <= 0.0) return uintBitsToFloat(VW_EMPTY_BITS);
    precise float tan_b = sr / q;
    precise float ca = abs(vs.x) / len;
    precise float sa = sqrt(vs.y * vs.y + vs.z * vs.z) / len;
    precise float sw = min(vr / len, 1.0);
    precise float cw = vw_sin_of(sw);
    precise float c1 = ca * cw - sa * sw;
    precise float s1 = sa * cw + ca * sw;
    precise float ce = 0.0;
    if (c1 > 0.0) {
        precise float cb = q / d;
        precise float sb = sr / d;
        ce = max(c1 * cb - s1 * sb, 0.0);
    }
    precise float size = tan_b * float(res) / (1.0 + ce);
    return size;
}

// exact::splat_level
uint vw_mv_splat_level(float size, uint res) {
    uint top = findLSB(res);
    uint m = 0u;
    while (m < top && size > float(1u << m)) m++;
    return m;
}

// paraboloid::direction_to_pixel
uint vw_mv_pixel(vec3 v, uint res) {
    precise float len = sqrt(vw_dot3(v, v));
    precise vec3 d = vec3(1.0, 0.0, 0.0);
    if (len > 0.0 && vw_finite(len)) {
        precise float inv = 1.0 / len;
        d = vec3(v.x * inv, v.y * inv, v.z * inv);
    }
    uint h = d.x >= 0.0 ? 0u : 1u;
    precise float s = d.x >= 0.0 ? 1.0 + d.x : 1.0 - d.x;
    precise float fi = floor((d.y / s + 1.0) * 0.5 * float(res));
    precise float fj = floor((d.z / s + 1.0) * 0.5 * float(res));
    uint i = min(uint(max(fi, 0.0)), res - 1u);
    uint j = min(uint(max(fj, 0.0)), res - 1u);
    return h * res * res + j * res + i;
}

// paraboloid::pixel_to_direction
// (res is a power of two: shifts and masks for paraboloid.rs's divisions.)
vec3 vw_mv_direction(uint pixel, uint res) {
    uint lr = findLSB(res);
    uint h = pixel >> (2u * lr);
    uint j = (pixel >> lr) & (res - 1u);
    uint i = pixel & (res - 1u);
    precise float u = (float(i) + 0.5) / float(res) * 2.0 - 1.0;
    precise float v = (float(j) + 0.5) / float(res) * 2.0 - 1.0;
    precise float r2 = u * u + v * v;
    precise float x = (1.0 - r2) / (1.0 + r2);
    precise vec3 d = vec3(h == 0u ? x : -x, 2.0 * u / (1.0 + r2), 2.0 * v / (1.0 + r2));
    precise float inv = 1.0 / sqrt(vw_dot3(d, d));
    precise vec3 o = vec3(d.x * inv, d.y * inv, d.z * inv);
    return o;
}

// paraboloid::level_offset
uint vw_mv_level_offset(uint res, uint m) {
    uint o = 0u;
    for (uint k = 0u; k < m; k++) o += 2u * (res >> k) * (res >> k);
    return o;
}

// The mip level of word `texel` of a map (the level whose words hold it).
uint vw_mv_texel_level(uint res, uint texel) {
    uint m = 0u;
    uint end = 2u * res * res;
    while (texel >= end && (res >> m) > 1u) {
        m++;
        end += 2u * (res >> m) * (res >> m);
    }
    return m;
}

// paraboloid::parent_pixel
uint vw_mv_parent_pixel(uint p, uint res, uint m) {
    uint lr = findLSB(res); // res is a power of two
    uint h = p >> (2u * lr);
    uint j = (p >> lr) & (res - 1u);
    uint i = p & (res - 1u);
    uint lq = lr - m; // r = res >> m
    return (h << (2u * lq)) + ((j >> m) << lq) + (i >> m);
}

// fusion::corrected: depth t along dir from a view node's center c, seen from the view at pos,
// |c + t·dir − pos| (fuse.comp, fuse_texels.comp).
float vw_fused_depth(vec3 c, float t, vec3 dir, vec3 pos) {
    precise vec3 y = vec3(c.x + t * dir.x - pos.x, c.y + t * dir.y - pos.y, c.z + t * dir.z - pos.z);
    precise float d = sqrt(vw_dot3(y, y));
    return d;
}

// A flat thread index over a 2D grid of 1D workgroups (x ≤ 65535 groups per row).
uint vw_flat_index(uint group_size) {
    return (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * group_size + gl_LocalInvocationID.x;
}
