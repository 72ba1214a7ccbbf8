// The MegaViews view hierarchy on the GPU (src/passes/megaviews/gpu_view_tree.rs): the std430
// layouts of views and view nodes, the order-preserving float keys of the build's atomics and
// correctly rounded sqrt / reciprocal in integer arithmetic (bit-identical to the CPU's IEEE
// operations on every device, whatever its float sqrt/division precision).
//
// With VW_VIEW_BUILD defined: the push constants and buffer references of the build kernels.
#ifndef VW_MEGAVIEWS_VIEWS_GLSL
#define VW_MEGAVIEWS_VIEWS_GLSL

#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

// An input view (32 B), caller order: xyz position (grid units), w = cos φ; xyz normalized
// direction, w = φ.
struct VwView {
    vec4 pos_cos_phi;
    vec4 dir_phi;
};

// A view node (64 B); node 0 is the root, nodes breadth first, children contiguous.
struct VwViewNode {
    vec4 center_radius;
    vec4 normal_cos_theta;
    float cos_phi;
    float side;
    uint offset;
    uint count;
    uint first_child;
    uint mask_level;   // child_mask | level << 8
    uint parent;       // VW_NO_PARENT for the root
    uint pad;
};

const uint VW_NO_PARENT = 0xffffffffu;

// VwViewNode as 16 words: the word index of each field.
const uint VW_NODE_WORDS = 16u;
const uint VW_N_CENTER = 0u;
const uint VW_N_RADIUS = 3u;
const uint VW_N_NORMAL = 4u;
const uint VW_N_COS_THETA = 7u;
const uint VW_N_COS_PHI = 8u;
const uint VW_N_SIDE = 9u;
const uint VW_N_OFFSET = 10u;
const uint VW_N_COUNT = 11u;
const uint VW_N_FIRST_CHILD = 12u;
const uint VW_N_MASK_LEVEL = 13u;
const uint VW_N_PARENT = 14u;
const uint VW_N_PAD = 15u;

layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwViews { VwView v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer VwViewNodes { VwViewNode v[]; };

// Order-preserving map of floats to uints (IEEE total order: -0 < +0), and its inverse.
uint vw_key(float f) {
    uint u = floatBitsToUint(f);
    return u ^ ((u >> 31) != 0u ? 0xffffffffu : 0x80000000u);
}

float vw_unkey(uint k) {
    return uintBitsToFloat(k ^ ((k >> 31) != 0u ? 0x80000000u : 0xffffffffu));
}

// sqrt(x) correctly rounded (round to nearest even), in integer arithmetic. ±0, +inf and NaN
// are returned as they are, negative x gives NaN; subnormal x is handled.
float vw_sqrt_rn(float x) {
    uint b = floatBitsToUint(x);
    if ((b & 0x7fffffffu) == 0u || b >= 0x7f800000u) {
        return b > 0x80000000u ? uintBitsToFloat(0x7fc00000u) : x;
    }
    int e = int(b >> 23);
    uint m = b & 0x7fffffu;
    if (e == 0) {
        int s = 23 - findMSB(m);
        m <<= uint(s);
        e = 1 - s;
    } else {
        m |= 0x800000u;
    }
    // x = m·2^E with m in [2^23, 2^24); N = m·2^(E - E') with E' even, sqrt(N) in [2^24, 2^25).
    int E = e - 150;
    uint64_t N;
    if ((E & 1) == 0) {
        N = uint64_t(m) << 26;
        E -= 26;
    } else {
        N = uint64_t(m) << 25;
        E -= 25;
    }
    // Bit-by-bit integer square root: q = floor(sqrt(N)), r = N - q².
    uint64_t q = 0ul;
    uint64_t r = N;
    for (uint64_t bit = 1ul << 50; bit != 0ul; bit >>= 2) {
        if (r >= q + bit) {
            r -= q + bit;
            q = (q >> 1) + bit;
        } else {
            q >>= 1;
        }
    }
    uint qq = uint(q);
    uint R = qq >> 1;
    if ((qq & 1u) != 0u && (r != 0ul || (R & 1u) != 0u)) {
        R += 1u;
    }
    // sqrt(x) = R·2^(E/2 + 1), R in [2^23, 2^24] (2^24 carries into the exponent).
    return uintBitsToFloat((uint(E / 2 + 151) << 23) + (R - 0x800000u));
}

// 1/x correctly rounded for x in [2^-126, 2^126) (the result is then normal), in integer
// arithmetic; other x fall back to the device's division.
float vw_recip_rn(float x) {
    uint b = floatBitsToUint(x);
    int e = int(b >> 23);
    if (e < 1 || e > 252) {
        return 1.0 / x;
    }
    uint m = (b & 0x7fffffu) | 0x800000u;
    int E = e - 150; // x = m·2^E
    if (m == 0x800000u) {
        return uintBitsToFloat(uint(104 - E) << 23); // 2^(-23 - E), exact
    }
    // q = floor(2^48 / m) in (2^24, 2^25): 24 result bits, a round bit and a sticky remainder.
    uint64_t num = 1ul << 48;
    uint qq = uint(num / uint64_t(m));
    bool sticky = num - uint64_t(qq) * uint64_t(m) != 0ul;
    uint R = qq >> 1;
    if ((qq & 1u) != 0u && (sticky || (R & 1u) != 0u)) {
        R += 1u;
    }
    // 1/x = R·2^(-47 - E), R in [2^23, 2^24].
    return uintBitsToFloat((uint(103 - E) << 23) + (R - 0x800000u));
}

// Morton code of the leaf cell c (each coordinate < 2^levels; bit 0 = x, 1 = y, 2 = z).
uint64_t vw_morton(uvec3 c, uint levels) {
    uint64_t code = 0ul;
    for (uint b = 0u; b < levels; ++b) {
        code |= uint64_t((c.x >> b) & 1u) << (3u * b);
        code |= uint64_t((c.y >> b) & 1u) << (3u * b + 1u);
        code |= uint64_t((c.z >> b) & 1u) << (3u * b + 2u);
    }
    return code;
}

#ifdef VW_VIEW_BUILD

layout(buffer_reference, std430, buffer_reference_align = 8) buffer VwU64 { uint64_t v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer VwU32 { uint v[]; };

// The push constants of every build kernel (gpu_view_tree.rs `Push`), 120 bytes.
layout(push_constant) uniform VwBuildPush {
    uint64_t views;      // VwView[n], caller order
    uint64_t keys;       // u64[npad]: Morton code << 31 | caller index, sentinels ~0 past n
    uint64_t sorted;     // VwView[n], sorted order
    uint64_t order;      // u32[n]
    uint64_t leaf_of;    // u32[n]
    uint64_t nodes;      // VwViewNode[max_nodes]
    uint64_t level_base; // u32[levels + 2]
    uint64_t scratch;    // u32[max_nodes * 12]: bounding-box keys per node
    uint64_t scan_cur;   // u32[n]: inclusive scan of the node flags of this level
    uint64_t scan_prev;  // u32[n]: the same for the level above
    uint64_t sums;       // u32[blocks]: block totals, then their exclusive scan
    uint64_t args;       // u32[3]: indirect dispatch over the nodes
    uint64_t count;      // u32: the view count, written by the GPU (0: n is the count)
    uint n;              // the view count, or its upper bound when `count` is set
    uint npad;
    uint levels;         // the tree's depth | (grid levels − depth) << 8 (vw_depth, vw_shift)
    uint level;
    uint j;              // bitonic sort: compare distance
    uint k;              // bitonic sort: block size (0 = sort each 512-key block)
} pc;

// The tree's depth (at most 11) and the shift from grid units to its leaf cells (grids of
// more than 11 levels have leaf cells of 2^shift units).
uint vw_depth() { return pc.levels & 0xFFu; }
uint vw_shift() { return pc.levels >> 8u; }

// The view count of this frame.
uint vw_n() {
    return pc.count != 0ul ? min(VwU32(pc.count).v[0], pc.n) : pc.n;
}

// Linear workgroup index of a 2D dispatch (x ≤ 65535 groups).
uint vw_group() {
    return gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x;
}

// Morton code of the leaf cell of sorted view i.
uint64_t vw_code(uint i) {
    return VwU64(pc.keys).v[i] >> 31;
}

// Whether sorted view i starts a node of `level` (its code prefix differs from view i - 1's).
bool vw_starts_node(uint i, uint level) {
    if (i == 0u) {
        return true;
    }
    uint shift = 3u * (vw_depth() - level);
    return (vw_code(i) >> shift) != (vw_code(i - 1u) >> shift);
}

#endif
#endif
