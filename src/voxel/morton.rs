//! 3D Morton codes with the DESIGN.md §2 child order: bit 0 = x, bit 1 = y, bit 2 = z, so
//! the child index at each octree level is the matching 3-bit group of the code.

/// Spreads the low 21 bits of `v` to every third bit.
fn spread(v: u32) -> u64 {
    let mut x = (v as u64) & 0x1f_ffff;
    x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

fn compact(v: u64) -> u32 {
    let mut x = v & 0x1249_2492_4924_9249;
    x = (x | (x >> 2)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x >> 4)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x >> 8)) & 0x1f_0000_ff00_00ff;
    x = (x | (x >> 16)) & 0x1f_0000_0000_ffff;
    x = (x | (x >> 32)) & 0x1f_ffff;
    x as u32
}

/// Morton code of (x, y, z), each < 2^21.
pub fn encode(x: u32, y: u32, z: u32) -> u64 {
    spread(x) | (spread(y) << 1) | (spread(z) << 2)
}

pub fn decode(m: u64) -> [u32; 3] {
    [compact(m), compact(m >> 1), compact(m >> 2)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_child_order() {
        for &(x, y, z) in &[
            (0, 0, 0),
            (1, 0, 0),
            (0, 1, 0),
            (0, 0, 1),
            (5, 9, 17),
            ((1 << 21) - 1, 3, (1 << 17) + 5),
        ] {
            assert_eq!(decode(encode(x, y, z)), [x, y, z]);
        }
        assert_eq!(encode(1, 0, 1), 5); // child 5 = +x, +z
        assert_eq!(encode(0, 1, 0), 2);
        // Sorting by code = depth-first order of the octree leaves.
        assert!(encode(1, 1, 1) < encode(2, 0, 0));
    }
}
