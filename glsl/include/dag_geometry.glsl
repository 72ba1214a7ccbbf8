// Reading an encoded DAG geometry (src/dag/encode.rs) through buffer device addresses:
// one header array and one words array; every encoding is described by the header, so one
// shader walks all of them. Byte a of a level at word base: (words[base + a/4] >> 8(a%4)).
#ifndef VW_DAG_GEOMETRY_GLSL
#define VW_DAG_GEOMETRY_GLSL

#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer VwWords { uint w[]; };

const uint VW_HEADER_WORDS = 4u;
const uint VW_LEVEL_WORDS = 8u;
const uint VW_LEAF = 0xffffffffu;

struct VwLevel {
    uint base;        // data base (word index)
    uint mask_bytes;
    uint offset_bytes;
    uint mode;        // 0 leaves, 1..4 fixed pointer bytes, 5 entropy
    uint table_base;
};

VwLevel vw_level(VwWords header, uint d) {
    uint r = VW_HEADER_WORDS + VW_LEVEL_WORDS * d;
    VwLevel l;
    l.base = header.w[r + 0u];
    l.mask_bytes = header.w[r + 2u];
    l.offset_bytes = header.w[r + 3u];
    l.mode = header.w[r + 4u];
    l.table_base = header.w[r + 5u];
    return l;
}

uint vw_byte(VwWords words, uint base, uint a) {
    return (words.w[base + (a >> 2u)] >> (8u * (a & 3u))) & 0xffu;
}

// Little-endian integer of n ≤ 8 bytes at byte a: at most three word loads (a field only
// touches the words its bytes lie in, so no read goes past the array).
uint64_t vw_le(VwWords words, uint base, uint a, uint n) {
    if (n == 0u) return 0ul;
    uint w = base + (a >> 2u);
    uint s = 8u * (a & 3u);
    uint need = 8u * n;
    uint64_t v = uint64_t(words.w[w]) >> s;
    uint got = 32u - s;
    if (got < need) {
        v |= uint64_t(words.w[w + 1u]) << got;
        got += 32u;
    }
    if (got < need) v |= uint64_t(words.w[w + 2u]) << got;
    return need >= 64u ? v : (v & ((1ul << need) - 1ul));
}

// Child k (present in `mask`, the node's childmask) of the node at byte address `node` of a
// level: the child's address (VW_LEAF for leaf voxels) and its offset.
void vw_child_of(VwWords words, VwLevel l, bool implicit_first, uint node, uint mask, uint k, out uint child,
                 out uint64_t offset) {
    uint r = bitCount(mask & ((1u << k) - 1u));
    if (l.mode == 0u) {
        child = VW_LEAF;
        offset = uint64_t(r + 1u);
        return;
    }
    uint n = bitCount(mask);
    uint i = implicit_first ? 1u : 0u;
    offset = r < i ? 1ul : vw_le(words, l.base, node + l.mask_bytes + (r - i) * l.offset_bytes, l.offset_bytes);
    uint p = node + l.mask_bytes + (n - i) * l.offset_bytes;
    if (l.mode == 5u) {
        for (uint j = 0u; j < r; j++) p += (vw_byte(words, l.base, p) & 3u) + 1u;
        uint t = vw_byte(words, l.base, p) & 3u;
        uint v = uint(vw_le(words, l.base, p, t + 1u) >> 2u);
        child = t == 3u ? v : words.w[l.table_base + v];
    } else {
        child = uint(vw_le(words, l.base, p + r * l.mode, l.mode));
    }
}

// Child k of the node at byte address `node`: false when absent.
bool vw_child(VwWords words, VwLevel l, bool implicit_first, uint node, uint k, out uint child, out uint64_t offset) {
    uint mask = vw_byte(words, l.base, node);
    if (((mask >> k) & 1u) == 0u) return false;
    vw_child_of(words, l, implicit_first, node, mask, k, child, offset);
    return true;
}

#endif
