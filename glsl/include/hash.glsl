// Integer hashes shared by shaders; every one has a bit-identical Rust twin in src/hash.rs.
#ifndef VW_HASH_GLSL
#define VW_HASH_GLSL

// lowbias32 (Chris Wellons' hash-prospector): a well-mixed 32-bit permutation.
uint vw_hash32(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

#endif
