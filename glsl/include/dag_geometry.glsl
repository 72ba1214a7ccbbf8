// Reading an encoded DAG geometry (src/dag/encode.rs) through buffer device addresses:
// one header array and one words array; every encoding is described by the header, so one
// shader walks all of them. Byte a of a level at word base: (words[base + a/4] >> 8(a%4)).
#ifndef VW_DAG_GEOMETRY_GLSL
#define VW_DAG_GEOMETRY_GLSL

#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

// (A shader that declares its own, writable, VwWords and VwPairs defines VW_WORDS_DECLARED.)
#ifndef VW_WORDS_DECLARED
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer VwWords { uint w[]; };
// The same words as aligned pairs (the buffer starts 8-byte aligned).
layout(buffer_reference, std430, buffer_reference_align = 8) readonly buffer VwPairs { uint64_t p[]; };
#endif

// Reads of the words: buffer references unless the including shader maps them to texel
// buffers (VW_WORD: a u32 at word index i; VW_PAIR: the two words at 2i, 2i + 1), which CPU
// devices fetch as vector gathers instead of a per-lane loop of loads.
#ifndef VW_WORD
#define VW_WORD(words, i) (words).w[i]
#endif
#ifndef VW_PAIR
#define VW_PAIR(words, i) unpackUint2x32(VwPairs(uint64_t(words)).p[i])
#endif
// Whether VW_WORD reads texels (a constant expression).
#ifndef VW_TEXEL_WORDS
#define VW_TEXEL_WORDS false
#endif

const uint VW_HEADER_WORDS = 4u;
const uint VW_LEVEL_WORDS = 8u;
const uint VW_LEAF = 0xffffffffu;

// The packed level table that uploads append to the header (upload_dag_header): level d's
// data base (word index), and its field widths in one word: mask bytes | offset bytes << 4 |
// pointer mode << 8 (0 leaves, 1..4 fixed pointer bytes, 5 entropy).
uint vw_level_base(VwWords header, uint levels, uint d) {
    return header.w[VW_HEADER_WORDS + VW_LEVEL_WORDS * levels + 2u * d];
}
uint vw_level_fmt(VwWords header, uint levels, uint d) {
    return header.w[VW_HEADER_WORDS + VW_LEVEL_WORDS * levels + 2u * d + 1u];
}

uint vw_byte(VwWords words, uint base, uint a) {
    return (VW_WORD(words, base + (a >> 2u)) >> (8u * (a & 3u))) & 0xffu;
}

// Little-endian integer of 1 ≤ n ≤ 4 bytes at byte a; it lies in words w and w + 1. Texel
// reads fetch both words (two vector gathers). Buffer references, which CPU devices run as a
// loop over the lanes per load, read one 8-byte pair, which holds both when w is even or when
// the field ends in w, and a second pair only for the rest. The words buffer has zero words
// after its end for either (upload_dag_words). 32-bit shifts only (64-bit ones are slow on
// CPU devices).
uint vw_le32(VwWords words, uint base, uint a, uint n) {
    uint w = base + (a >> 2u);
    uint s = 8u * (a & 3u);
    uint lo, hi;
    if (VW_TEXEL_WORDS) {
        lo = VW_WORD(words, w);
        hi = VW_WORD(words, w + 1u);
    } else {
        uvec2 q = VW_PAIR(words, w >> 1u);
        bool odd = (w & 1u) != 0u;
        lo = odd ? q.y : q.x;
        hi = q.y;
        if (odd && s + 8u * n > 32u) hi = VW_PAIR(words, (w >> 1u) + 1u).x;
    }
    uint v = s == 0u ? lo : (lo >> s) | (hi << (32u - s));
    return v & (n >= 4u ? 0xffffffffu : (1u << (8u * n)) - 1u);
}

// The header's option bits (EncodeOptions::bits). A shader that passes them as a
// specialization constant gets each encoding's reads folded to what it needs.
const uint VW_OPT_IMPLICIT_FIRST = 1u;
const uint VW_OPT_BYTE_OFFSETS = 2u;
const uint VW_OPT_BYTE_POINTERS = 4u;
const uint VW_OPT_MASK8 = 8u;
const uint VW_OPT_ENTROPY = 16u;
// Without these, every node is a whole number of 32-bit words and every field one word.
const uint VW_OPT_UNALIGNED = VW_OPT_BYTE_OFFSETS | VW_OPT_BYTE_POINTERS | VW_OPT_MASK8 | VW_OPT_ENTROPY;

// The childmask of the node at byte address `node` of a level at word base.
uint vw_mask(VwWords words, uint base, uint opts, uint node) {
    if ((opts & VW_OPT_UNALIGNED) == 0u) return VW_WORD(words, base + (node >> 2u)) & 0xffu;
    return vw_byte(words, base, node);
}

uint vw_mask_bytes(uint opts) { return (opts & VW_OPT_MASK8) != 0u ? 1u : 4u; }

// Stored offset width of a level: per level with byte offsets, else 4.
uint vw_offset_bytes(uint opts, uint fmt) { return (opts & VW_OPT_BYTE_OFFSETS) != 0u ? (fmt >> 4u) & 0xfu : 4u; }

// The address of the child of rank `rank` (among the set bits of `mask`) of the node at byte
// address `node` of a non-leaf level (base, fmt, entropy pointer table at word `table`).
uint vw_child_pointer(VwWords words, uint table, uint base, uint fmt, uint opts, uint node, uint mask, uint rank) {
    uint i = opts & VW_OPT_IMPLICIT_FIRST;
    uint p = node + vw_mask_bytes(opts) + (bitCount(mask) - i) * vw_offset_bytes(opts, fmt);
    if ((opts & VW_OPT_UNALIGNED) == 0u) return VW_WORD(words, base + (p >> 2u) + rank);
    uint mode = (opts & (VW_OPT_BYTE_POINTERS | VW_OPT_ENTROPY)) == 0u ? 4u : fmt >> 8u;
    if ((opts & VW_OPT_ENTROPY) != 0u && mode == 5u) {
        for (uint j = 0u; j < rank; j++) p += (vw_byte(words, base, p) & 3u) + 1u;
        uint t = vw_byte(words, base, p) & 3u;
        uint v = vw_le32(words, base, p, t + 1u) >> 2u;
        return t == 3u ? v : VW_WORD(words, table + v);
    }
    return vw_le32(words, base, p + rank * mode, mode);
}

// The attribute offset of the child of rank `rank` of the node at byte address `node` of
// level (base, fmt); the children of a leaf parent are its leaf voxels. An offset is read as
// its low 4 bytes: 8-byte offset fields only occur when Λ ≥ 2^32, which uploads refuse.
uint vw_child_offset(VwWords words, uint base, uint fmt, uint opts, bool leaf_parent, uint node, uint rank) {
    if (leaf_parent) return rank + 1u;
    uint i = opts & VW_OPT_IMPLICIT_FIRST;
    if (rank < i) return 1u;
    if ((opts & VW_OPT_UNALIGNED) == 0u) return VW_WORD(words, base + (node >> 2u) + 1u + rank - i);
    uint ob = vw_offset_bytes(opts, fmt);
    return vw_le32(words, base, node + vw_mask_bytes(opts) + (rank - i) * ob, min(ob, 4u));
}

#endif
