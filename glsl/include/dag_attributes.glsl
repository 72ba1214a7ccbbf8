// Attribute arrays: plain (one u32 per SVO node) or palette-compressed (src/dag/palette.rs:
// binary search of the block directory → ω-bit local index → palette entry → material).
#ifndef VW_DAG_ATTRIBUTES_GLSL
#define VW_DAG_ATTRIBUTES_GLSL

#include "dag_geometry.glsl"

struct VwAttr {
    uint64_t addr;   // one buffer: plain words, or materials | pool | directory | bits
    uint mode;       // bits 0..7: 0 plain, 1 palette, 2 absent (reads 0); 8..15: bucket shift b
    uint c;          // material index bits
    uint mat_off;    // word offsets of the parts
    uint pal_off;
    uint dir_off;
    uint bits_off;
    uint dir_count;
    uint lut_off;    // bucket table: entry j = the block holding index j · 2^b (upload_attr)
    uint64_t len;
};

uint vw_bits(VwWords w, uint off, uint64_t pos, uint width) {
    if (width == 0u) return 0u;
    uint word = off + uint(pos >> 5u);
    uint s = uint(pos & 31ul);
    uint64_t v = uint64_t(w.w[word]) >> s;
    if (s + width > 32u) v |= uint64_t(w.w[word + 1u]) << (32u - s);
    return uint(v & ((1ul << width) - 1ul));
}

uint64_t vw_dir_start(VwWords w, uint dir_off, uint b) {
    uint at = dir_off + 4u * b;
    return uint64_t(w.w[at]) | (uint64_t(w.w[at + 1u] & 0xffu) << 32u);
}

uint vw_attr_get(VwAttr a, uint64_t i) {
    uint kind = a.mode & 0xffu;
    if (kind == 2u) return 0u;
    VwWords w = VwWords(a.addr);
    if (kind == 0u) return w.w[uint(i)];
    // Last block whose start ≤ i: between the blocks holding the bucket's first index and the
    // next bucket's (a bucket is no longer than the mean block, so mostly one or two).
    uint j = a.lut_off + uint(i >> (a.mode >> 8u));
    uint lo = w.w[j], hi = w.w[j + 1u] + 1u;
    while (hi - lo > 1u) {
        uint mid = (lo + hi) >> 1u;
        if (vw_dir_start(w, a.dir_off, mid) <= i) lo = mid; else hi = mid;
    }
    uint at = a.dir_off + 4u * lo;
    uint y = w.w[at + 1u];
    uint omega = (y >> 8u) & 0xfu;
    uint64_t bit_offset = uint64_t(w.w[at + 2u]) | (uint64_t(y >> 12u) << 32u);
    uint palette = w.w[at + 3u];
    uint local = vw_bits(w, a.bits_off, bit_offset + (i - vw_dir_start(w, a.dir_off, lo)) * uint64_t(omega), omega);
    uint m = vw_bits(w, a.pal_off, uint64_t(palette + local) * uint64_t(a.c), a.c);
    return w.w[a.mat_off + m];
}

#endif
