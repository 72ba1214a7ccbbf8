//! Integer hashes with bit-identical GLSL twins in glsl/include/hash.glsl.

/// lowbias32 (Wellons): a well-mixed 32-bit permutation. Same as `vw_hash32` in GLSL.
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

#[cfg(test)]
mod tests {
    #[test]
    fn hash_is_a_mixing_permutation_sample() {
        // Distinct inputs give distinct outputs (it is a bijection) and bits are mixed.
        let outs: std::collections::HashSet<u32> = (0..10_000u32).map(super::hash32).collect();
        assert_eq!(outs.len(), 10_000);
        assert_eq!(super::hash32(0), 0);
        assert_ne!(super::hash32(1) & 0xffff_0000, 0);
    }
}
