//! CPU reference of the work-queue compaction + indirect processing pass.

use crate::hash::hash32;

/// What the result array holds for elements that were not queued.
pub const UNTOUCHED: u32 = 0xFFFF_FFFF;

/// Parameters of the predicate: keep value v when `v % modulus < keep_below`.
#[derive(Clone, Copy, Debug)]
pub struct Predicate {
    pub modulus: u32,
    pub keep_below: u32,
}

impl Predicate {
    pub fn keeps(&self, v: u32) -> bool {
        v % self.modulus < self.keep_below
    }
}

/// The queue (ascending element indices) and the dense result array.
pub fn compact_reference(values: &[u32], p: Predicate) -> (Vec<u32>, Vec<u32>) {
    let mut queue = Vec::new();
    let mut result = vec![UNTOUCHED; values.len()];
    for (i, &v) in values.iter().enumerate() {
        if p.keeps(v) {
            queue.push(i as u32);
            result[i] = hash32(v ^ i as u32);
        }
    }
    (queue, result)
}

/// Deterministic test input: `n` pseudo-random values from `seed`.
pub fn test_values(n: usize, seed: u32) -> Vec<u32> {
    (0..n as u32)
        .map(|i| hash32(i.wrapping_mul(0x9e37_79b9) ^ seed))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_keeps_exactly_the_predicate() {
        let v = test_values(1000, 7);
        let p = Predicate {
            modulus: 7,
            keep_below: 3,
        };
        let (q, r) = compact_reference(&v, p);
        assert!(q.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(q.len(), v.iter().filter(|&&x| x % 7 < 3).count());
        assert!(q.len() > 300 && q.len() < 560);
        for (i, &x) in r.iter().enumerate() {
            assert_eq!(x == UNTOUCHED, !p.keeps(v[i]) || hash32(v[i] ^ i as u32) == UNTOUCHED);
        }
    }
}
