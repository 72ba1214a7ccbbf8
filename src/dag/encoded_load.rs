//! Checked decoding of an encoded geometry ([`super::encode`]) back into DAG levels, for
//! the loader: every read is bounds-checked, so a corrupted section is an error naming the
//! level and byte, never a panic. [`EncodedDag::child`] trusts its input; this does not.

use super::DagLevel;
use super::encode::{
    EncodeOptions, F_DATA_BASE, F_DATA_BYTES, F_MASK_BYTES, F_NODE_COUNT, F_OFFSET_BYTES, F_POINTER_MODE, F_TABLE_BASE,
    F_TABLE_LEN, HEADER_MAGIC, HEADER_WORDS, LEVEL_WORDS, POINTERS_ENTROPY, POINTERS_NONE, record_fits_options,
};

struct Level<'a> {
    words: &'a [u32],
    base: usize,
    bytes: usize,
    d: usize,
}

impl Level<'_> {
    fn byte(&self, a: usize) -> Result<u32, String> {
        if a >= self.bytes {
            return Err(format!(
                "level {}: read past its {} bytes at byte {a}",
                self.d, self.bytes
            ));
        }
        Ok(self.words[self.base + a / 4] >> (8 * (a % 4)) & 0xff)
    }
    fn le(&self, a: usize, n: u32) -> Result<u64, String> {
        let mut v = 0u64;
        for i in 0..n as usize {
            v |= (self.byte(a + i)? as u64) << (8 * i);
        }
        Ok(v)
    }
}

/// Decodes `header` + `words` into levels (masks, first, children, offsets; sizes are left
/// for the loader's common checks) and returns the encoding options.
pub fn decode_levels(header: &[u32], words: &[u32]) -> Result<(EncodeOptions, Vec<DagLevel>), String> {
    if header.len() < HEADER_WORDS || header[0] != HEADER_MAGIC {
        return Err("GEOMETRY: bad header magic".into());
    }
    let levels = header[1] as usize;
    if levels == 0 || levels > crate::voxel::MAX_LEVELS as usize || header.len() != HEADER_WORDS + LEVEL_WORDS * levels
    {
        return Err(format!(
            "GEOMETRY: header of {} words for {levels} levels",
            header.len()
        ));
    }
    if header[2] >= 32 || header[3] as usize != words.len() {
        return Err("GEOMETRY: bad option flags or word count".into());
    }
    let opts = EncodeOptions::from_bits(header[2]);
    let rec = |d: usize| &header[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS];
    // Pass 1: node addresses of every level (needed to resolve pointers).
    let mut addresses: Vec<Vec<u32>> = Vec::with_capacity(levels);
    let mut out: Vec<DagLevel> = Vec::with_capacity(levels);
    for d in 0..levels {
        let r = rec(d);
        let (base, bytes) = (r[F_DATA_BASE] as usize, r[F_DATA_BYTES] as usize);
        let (mask_bytes, off_bytes, mode) = (r[F_MASK_BYTES], r[F_OFFSET_BYTES], r[F_POINTER_MODE]);
        let (tbase, tlen, count) = (
            r[F_TABLE_BASE] as usize,
            r[F_TABLE_LEN] as usize,
            r[F_NODE_COUNT] as usize,
        );
        let lowest = d + 1 == levels;
        let fits = |b: usize, n: usize| b.checked_add(n).is_some_and(|e| e <= words.len());
        if !(mask_bytes == 1 || mask_bytes == 4)
            || off_bytes > 8
            || mode > POINTERS_ENTROPY
            || (mode == POINTERS_NONE) != lowest
            || !fits(base, bytes.div_ceil(4))
            || !fits(tbase, tlen)
            || (mode != POINTERS_ENTROPY && tlen != 0)
            || count > bytes
        {
            return Err(format!("GEOMETRY: level {d} has an invalid record {r:?}"));
        }
        if !record_fits_options(opts, lowest, mask_bytes, off_bytes, mode) {
            return Err(format!(
                "GEOMETRY: level {d}'s widths (mask {mask_bytes} B, offsets {off_bytes} B, pointer mode {mode}) \
                 are not those of its encoding options {opts:?}"
            ));
        }
        let lv = Level { words, base, bytes, d };
        let mut level = DagLevel::default();
        let mut addrs = Vec::with_capacity(count);
        let mut ptrs: Vec<u32> = Vec::new();
        let mut a = 0usize;
        while a < bytes {
            if addrs.len() == count {
                return Err(format!("GEOMETRY: level {d} holds more than its {count} nodes"));
            }
            addrs.push(a as u32);
            let mask = lv.le(a, mask_bytes)?;
            if mask == 0 || mask > 0xff {
                return Err(format!(
                    "GEOMETRY: level {d} node at byte {a} has an invalid childmask {mask:#x}"
                ));
            }
            let n = mask.count_ones();
            level.masks.push(mask as u8);
            level.first.push(if lowest {
                0
            } else {
                level.children.len() as u32 + ptrs.len() as u32
            });
            a += mask_bytes as usize;
            if lowest {
                continue;
            }
            let skip = opts.implicit_first_offset as u32;
            if skip == 1 {
                level.offsets.push(1);
            }
            for _ in skip..n {
                level.offsets.push(lv.le(a, off_bytes)?);
                a += off_bytes as usize;
            }
            for _ in 0..n {
                let target = if mode == POINTERS_ENTROPY {
                    let t = lv.byte(a)? & 3;
                    let v = (lv.le(a, t + 1)? >> 2) as u32;
                    a += t as usize + 1;
                    if t == 3 {
                        v
                    } else {
                        if v as usize >= tlen {
                            return Err(format!(
                                "GEOMETRY: level {d} entropy pointer index {v} beyond its table of {tlen}"
                            ));
                        }
                        words[tbase + v as usize]
                    }
                } else {
                    let v = lv.le(a, mode)? as u32;
                    a += mode as usize;
                    v
                };
                ptrs.push(target);
            }
        }
        if addrs.len() != count {
            return Err(format!(
                "GEOMETRY: level {d} holds {} nodes, its record says {count}",
                addrs.len()
            ));
        }
        // Without byte offsets the ray caster reads 4-byte offsets whatever the record says
        // (glsl/include/dag_geometry.glsl, vw_offset_bytes); the encoder writes 8 only where
        // an offset passes 2^32, i.e. Λ ≥ 2^32, which the ray caster refuses. Anything else
        // would be walked with other strides on the GPU than here.
        if !opts.byte_offsets && off_bytes == 8 && level.offsets.iter().all(|&o| o <= u32::MAX as u64) {
            return Err(format!(
                "GEOMETRY: level {d} stores 8-byte offsets that all fit 4 bytes, but its encoding \
                 has no byte offsets (readers take 4 bytes then)"
            ));
        }
        // Pointers stay byte addresses until the next level's addresses are known.
        level.children = ptrs;
        addresses.push(addrs);
        out.push(level);
    }
    // Pass 2: byte addresses → node indices of the next level.
    for d in 0..levels.saturating_sub(1) {
        let next = &addresses[d + 1];
        for c in out[d].children.iter_mut() {
            *c = next.binary_search(c).map_err(|_| {
                format!(
                    "GEOMETRY: level {d} points to byte {c} of level {}, which starts no node",
                    d + 1
                )
            })? as u32;
        }
    }
    Ok((opts, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dag::encode::encode;
    use crate::scene::VoxelScene;
    use crate::voxel::{GridTransform, VoxSource};

    fn dag() -> crate::dag::Dag {
        let voxels = (0..500u32)
            .map(|i| {
                (
                    [i * 7 % 31, i * 13 % 29, i * 3 % 30],
                    glam::Vec3::splat((i % 7) as f32 / 7.0),
                )
            })
            .collect::<std::collections::BTreeMap<_, _>>()
            .into_iter()
            .collect();
        let scene = VoxelScene {
            size: [31, 29, 30],
            voxels,
        };
        let src = VoxSource::new(&scene, None).unwrap();
        crate::dag::build::build(&src, GridTransform::identity(5), &Default::default()).unwrap()
    }

    #[test]
    fn every_encoding_decodes_to_the_same_levels() {
        let d = dag();
        for bits in 0..32 {
            let e = encode(&d, EncodeOptions::from_bits(bits)).unwrap();
            let (opts, levels) = decode_levels(&e.header, &e.words).unwrap();
            assert_eq!(opts.bits(), bits);
            for (got, want) in levels.iter().zip(&d.nodes) {
                assert_eq!(got.masks, want.masks, "options {bits}");
                assert_eq!(got.first, want.first, "options {bits}");
                assert_eq!(got.children, want.children, "options {bits}");
                assert_eq!(got.offsets, want.offsets, "options {bits}");
            }
        }
    }

    #[test]
    fn an_entropy_index_beyond_the_table_is_a_named_error() {
        let d = dag();
        let e = encode(&d, EncodeOptions::from_bits(16)).unwrap();
        // Shrink the table of every entropy-coded level that has one.
        let mut h = e.header.clone();
        let mut shrunk = false;
        for lv in 0..h[1] as usize {
            let r = HEADER_WORDS + LEVEL_WORDS * lv;
            if h[r + F_POINTER_MODE] == POINTERS_ENTROPY && h[r + F_TABLE_LEN] > 0 {
                h[r + F_TABLE_LEN] = 0;
                shrunk = true;
            }
        }
        assert!(shrunk, "the sample must use an entropy table");
        let err = decode_levels(&h, &e.words).unwrap_err();
        assert!(
            err.contains("entropy pointer index") && err.contains("beyond its table"),
            "{err}"
        );
    }

    #[test]
    fn corrupted_words_are_errors_not_panics() {
        let d = dag();
        for bits in [0, 31, 16, 9] {
            let e = encode(&d, EncodeOptions::from_bits(bits)).unwrap();
            for i in 0..e.words.len() {
                for flip in [1u32, 0x80, 0xff00_0000, 0x3] {
                    let mut w = e.words.clone();
                    w[i] ^= flip;
                    let _ = decode_levels(&e.header, &w); // must not panic
                }
            }
            for i in 0..e.header.len() {
                let mut h = e.header.clone();
                h[i] = h[i].wrapping_add(1 << (i % 31));
                let _ = decode_levels(&h, &e.words);
            }
            assert!(decode_levels(&e.header[..3], &e.words).is_err());
        }
    }
}
