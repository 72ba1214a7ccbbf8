// Attribute arrays: plain (one u32 per SVO node) or palette-compressed (src/dag/palette.rs:
// binary search of the block directory → ω-bit local index → palette entry → material).
#ifndef VW_DAG_ATTRIBUTES_GLSL
#define VW_DAG_ATTRIBUTES_GLSL

#include "dag_geometry.glsl"

struct VwAttr {
    uint64_t addr;   // one buffer: plain words, or materials | pool | directory | bits
    uint mode;       // bits 0..7: 0 plain, 1 palette, 2 absent (reads 0); 8..15: bucket shift b
    uint c;          // material index bits
    uint mat_off;    // word offsets of the parts (dir_off even)
    uint pal_off;
    uint dir_off;
    uint bits_off;
    uint dir_count;
    uint lut_off;    // bucket table (even): pair j = the blocks holding indices j · 2^b and
                     // (j + 1) · 2^b (upload_attr)
    uint64_t len;
};

// Everything below is 32-bit arithmetic (64-bit multiplies and shifts are slow on CPU
// devices): uploads refuse Λ > 2^32 − 1, so indices and block starts fit, and a bit position
// is kept as (word, bit).

// Reads of attribute `slot` (the including shader's numbering): buffer references unless the
// shader maps them to texel buffers (VW_AWORD: the u32 at word i; VW_APAIR: words 2i, 2i + 1),
// which CPU devices fetch as vector gathers, overlapping the cache misses of scattered hits.
#ifndef VW_AWORD
#define VW_AWORD(a, slot, i) VwWords((a).addr).w[i]
#endif
#ifndef VW_APAIR
#define VW_APAIR(a, slot, i) unpackUint2x32(VwPairs((a).addr).p[i])
#endif

// `width` (≤ 32) bits at (word, bit) of attribute `a`; width 0 reads 0.
uint vw_bits(VwAttr a, uint slot, uint word, uint bit, uint width) {
    if (width == 0u) return 0u;
    uint v = VW_AWORD(a, slot, word) >> bit;
    if (bit + width > 32u) v |= VW_AWORD(a, slot, word + 1u) << (32u - bit);
    return width == 32u ? v : v & ((1u << width) - 1u);
}

// The position of element k of width ω after (word0, bit0): k·ω may exceed 2^32, its word
// part may not (positions lie inside the buffer).
void vw_bit_pos(uint word0, uint bit0, uint k, uint omega, out uint word, out uint bit) {
    uint low = (k & 31u) * omega + bit0;
    word = word0 + (k >> 5u) * omega + (low >> 5u);
    bit = low & 31u;
}

// `kind`: a.mode's low byte, or the same value as a constant (a shader specialized on its
// attribute layouts then holds only the code of each one's kind). `slot`: see VW_AWORD.
uint vw_attr_get_kind(VwAttr a, uint kind, uint slot, uint64_t index) {
    if (kind == 2u) return 0u;
    uint i = uint(index);
    if (kind == 0u) return VW_AWORD(a, slot, i);
    // Last block whose start ≤ i: between the blocks holding the bucket's first index and the
    // next bucket's (a bucket is no longer than the mean block, so mostly one or two). A start
    // is 40 bits; its high byte is 0 below 2^32. The bucket table's pairs and the directory's
    // entries are read as aligned 8-byte pairs (fewer loads).
    uvec2 bucket = VW_APAIR(a, slot, (a.lut_off >> 1u) + (i >> (a.mode >> 8u)));
    uint lo = bucket.x, hi = bucket.y + 1u;
    while (hi - lo > 1u) {
        uint mid = (lo + hi) >> 1u;
        if (VW_AWORD(a, slot, a.dir_off + 4u * mid) <= i) lo = mid; else hi = mid;
    }
    uint at = (a.dir_off >> 1u) + 2u * lo;
    uvec2 e0 = VW_APAIR(a, slot, at);
    uvec2 e1 = VW_APAIR(a, slot, at + 1u);
    uint start = e0.x;
    uint y = e0.y;
    uint omega = (y >> 8u) & 0xfu;
    uint b = e1.x; // bit offset: b | (y >> 12) << 32
    uint palette = e1.y;
    uint word, bit;
    vw_bit_pos(a.bits_off + ((b >> 5u) | ((y >> 12u) << 27u)), b & 31u, i - start, omega, word, bit);
    uint local = vw_bits(a, slot, word, bit, omega);
    vw_bit_pos(a.pal_off, 0u, palette + local, a.c, word, bit);
    uint m = vw_bits(a, slot, word, bit, a.c);
    return VW_AWORD(a, slot, a.mat_off + m);
}

uint vw_attr_get(VwAttr a, uint64_t index) { return vw_attr_get_kind(a, a.mode & 0xffu, 0u, index); }

#endif
