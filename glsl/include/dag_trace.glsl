// The DAG ray descent (twin of Dag::trace in src/dag/trace.rs), shared by the ray casting and
// radiosity passes: depth-first in k ^ octant child order, the level-of-detail stop, nearest
// hit. VW_TRACE_LAYOUT selects the node layout at compile time: 0 an encoded DAG
// (src/dag/encode.rs), 1 the colored DAG (src/dag/cdag.rs), 2 the plain SVO
// (src/dag/svo_layout.rs).
//
// Speed: a child's pointer is read only once the ray is known to enter it; an encoded DAG's
// attribute offsets are read once per hit, along its path, not on every descent. SIMD back
// ends (lavapipe) run every branch of the loop, masked, on every iteration, so what the loop
// body reads is what costs. Every index is 32-bit: uploads refuse Λ > 2^32 − 1, so no offset
// or index exceeds that.
#ifndef VW_DAG_TRACE_GLSL
#define VW_DAG_TRACE_GLSL

#include "dag_geometry.glsl"
#include "hash.glsl"

#ifndef VW_TRACE_LAYOUT
#define VW_TRACE_LAYOUT 0u
#endif

struct VwHit {
    bool found;
    uint level;
    uint node;             // address of the hit node in its level (CDAG/SVO: word; encoded: byte)
    uvec3 coords;
    uint64_t index;        // attribute index (SVO pre-order)
    float t;
};

void vw_slab(vec3 o, vec3 inv, vec3 lo, vec3 hi, out float tin, out float tout) {
    vec3 t0 = (lo - o) * inv;
    vec3 t1 = (hi - o) * inv;
    vec3 mn = min(t0, t1);
    vec3 mx = max(t0, t1);
    tin = max(max(mn.x, mn.y), mn.z);
    tout = min(min(mx.x, mx.y), mx.z);
}

// Twin of trace::sample: a deterministic value in [0, 1) for (key, sample, dimension).
float vw_sample(uint key, uint s, uint dim) {
    uint h = vw_hash32((key * 0x9e3779b9u) ^ vw_hash32(s * 2u + dim));
    return float(h >> 8u) / 16777216.0;
}

// Twin of trace::cosine_dir: cosine-weighted direction around unit n from (u1, u2).
vec3 vw_cosine_dir(vec3 n, float u1, float u2) {
    float r = sqrt(u1);
    float phi = 6.2831853071795864 * u2;
    vec3 a = abs(n.x) > 0.5 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 t = normalize(cross(a, n));
    vec3 b = cross(n, t);
    return t * (r * cos(phi)) + b * (r * sin(phi)) + n * sqrt(max(1.0 - u1, 0.0));
}

float vw_safe(float d) { return abs(d) < 1e-20 ? (d < 0.0 ? -1e-20 : 1e-20) : d; }

// The children of `mask` in the ray's visiting order: bit i of the result is child i ^ octant.
uint vw_octant_order(uint mask, uint octant) {
    uint m = mask;
    if ((octant & 1u) != 0u) m = ((m & 0x55u) << 1u) | ((m >> 1u) & 0x55u);
    if ((octant & 2u) != 0u) m = ((m & 0x33u) << 2u) | ((m >> 2u) & 0x33u);
    if ((octant & 4u) != 0u) m = ((m & 0x0fu) << 4u) | ((m >> 4u) & 0x0fu);
    return m;
}

// Level d's (data base, field widths, entropy pointer table base, 0): from the header,
// unless the including shader maps VW_LEVEL to a copy in its uniform block, which CPU back
// ends read as one vector gather instead of a per-lane loop of loads (it is read on every
// descent and return).
uvec4 vw_level_words(VwWords header, uint L, uint d) {
    if (VW_TRACE_LAYOUT != 0u) return uvec4(header.w[d], 0u, 0u, 0u);
    return uvec4(vw_level_base(header, L, d), vw_level_fmt(header, L, d),
                 header.w[VW_HEADER_WORDS + VW_LEVEL_WORDS * d + 5u], 0u);
}
#ifndef VW_LEVEL
#define VW_LEVEL(d) vw_level_words(header, L, d)
#endif

// `opts`: the encoding's option bits (a constant where the caller specializes on them).
// `want_index`: whether the hit's attribute index is summed (shadow rays need none).
VwHit vw_trace(uint64_t header_addr, uint64_t words_addr, uint L, uint opts, vec3 o, vec3 dir, float pixel_size,
               float lod_pixels, bool want_index) {
    VwHit h;
    h.found = false;
    h.level = 0u;
    h.node = 0u;
    h.coords = uvec3(0u);
    h.index = 0ul;
    h.t = 0.0;
    vec3 inv = vec3(1.0) / vec3(vw_safe(dir.x), vw_safe(dir.y), vw_safe(dir.z));
    uint octant = uint(dir.x < 0.0) | (uint(dir.y < 0.0) << 1u) | (uint(dir.z < 0.0) << 2u);
    VwWords header = VwWords(header_addr);
    VwWords words = VwWords(words_addr);
    // The level format is read and kept only by encodings whose field widths vary per level.
    bool per_level_fmt = VW_TRACE_LAYOUT == 0u && (opts & (VW_OPT_BYTE_OFFSETS | VW_OPT_BYTE_POINTERS | VW_OPT_ENTROPY)) != 0u;

    // The node being expanded lives in registers (node, childmask, children still to visit,
    // coordinates, level format); the stack holds only its ancestors, written on descent and
    // read on return: dynamically indexed private arrays are slow on SIMD back ends. Only
    // the children that exist are visited. The attribute offsets are summed once, along the
    // hit's path (the stack), not on every descent: most descents end in a miss.
    uint s_node[17];
    uint s_state[17];      // mask | children still to visit << 8 | level format << 16 | child taken << 28

    float side = float(1u << L);
    float t0, t1;
    vw_slab(o, inv, vec3(0.0), vec3(side), t0, t1);
    if (t0 > t1 || t1 < 0.0) return h;
    float th0 = max(t0, 0.0);
    if (lod_pixels > 0.0 && side < lod_pixels * pixel_size * th0) {
        h.found = true;
        h.t = th0;
        return h;
    }
    uint du = 0u;
    uint node = 0u;
    uint hit_node = 0u, hit_state = 0u, hit_base = 0u;
    uvec3 cur = uvec3(0u);
    uvec4 lv = VW_LEVEL(0u);
    uint base = lv.x;
    uint fmt = per_level_fmt ? lv.y : 0u;
    uint mask = VW_TRACE_LAYOUT != 0u ? VW_WORD(words, base) : vw_mask(words, base, opts, 0u);
    uint todo = vw_octant_order(mask, octant);
    while (true) {
        if (todo == 0u) {
            if (du == 0u) break;
            du--;
            node = s_node[du];
            uint st = s_state[du];
            mask = st & 0xffu;
            todo = (st >> 8u) & 0xffu;
            if (per_level_fmt) fmt = (st >> 16u) & 0xfffu;
            cur >>= 1u;
            base = VW_LEVEL(du).x;
            continue;
        }
        uint k = uint(findLSB(todo)) ^ octant;
        todo &= todo - 1u;
        uvec3 c = cur * 2u + uvec3(k & 1u, (k >> 1u) & 1u, (k >> 2u) & 1u);
        float half_size = float(1u << (L - du - 1u));
        vec3 lo = vec3(c) * half_size;
        vw_slab(o, inv, lo, lo + vec3(half_size), t0, t1);
        if (t0 > t1 || t1 < 0.0) continue;
        float th = max(t0, 0.0);
        bool leaf_parent = du + 1u == L;
        uint rank = bitCount(mask & ((1u << k) - 1u));
        uint child = VW_LEAF;
        if (VW_TRACE_LAYOUT == 1u) {
            child = VW_WORD(words, base + node + 3u + rank);
        } else if (VW_TRACE_LAYOUT == 2u) {
            child = VW_WORD(words, base + node + 1u) + rank * (leaf_parent ? 4u : 6u);
        } else if (!leaf_parent) {
            uint table = (opts & VW_OPT_ENTROPY) != 0u ? VW_LEVEL(du).z : 0u;
            child = vw_child_pointer(words, table, base, fmt, opts, node, mask, rank);
        }
        if (leaf_parent || (lod_pixels > 0.0 && half_size < lod_pixels * pixel_size * th)) {
            h.found = true;
            h.level = du + 1u;
            h.node = child;
            h.coords = c;
            h.t = th;
            if (VW_TRACE_LAYOUT == 2u) {
                uint a = VW_LEVEL(du + 1u).x + child + (leaf_parent ? 2u : 4u);
                h.index = uint64_t(VW_WORD(words, a)) | (uint64_t(VW_WORD(words, a + 1u)) << 32u);
            }
            // The hit's own step closes the path the offsets are summed along (in registers:
            // this block runs, masked, on every iteration of SIMD back ends).
            hit_node = node;
            hit_state = mask | (fmt << 16u) | (k << 28u);
            hit_base = base;
            break;
        }
        s_node[du] = node;
        s_state[du] = mask | (todo << 8u) | (fmt << 16u) | (k << 28u);
        du++;
        node = child;
        cur = c;
        lv = VW_LEVEL(du);
        base = lv.x;
        if (per_level_fmt) fmt = lv.y;
        mask = VW_TRACE_LAYOUT != 0u ? VW_WORD(words, base + node) : vw_mask(words, base, opts, node);
        todo = vw_octant_order(mask, octant);
    }
    if (VW_TRACE_LAYOUT == 0u && want_index && h.level > 0u) {
        uint r = bitCount(hit_state & ((1u << (hit_state >> 28u)) - 1u) & 0xffu);
        uint index = vw_child_offset(words, hit_base, (hit_state >> 16u) & 0xfffu, opts, h.level == L, hit_node, r);
        for (uint d = 0u; d + 1u < h.level; d++) {
            uint st = s_state[d];
            r = bitCount(st & ((1u << (st >> 28u)) - 1u) & 0xffu);
            index += vw_child_offset(words, VW_LEVEL(d).x, (st >> 16u) & 0xfffu, opts, false, s_node[d], r);
        }
        h.index = uint64_t(index);
    }
    return h;
}

#endif
