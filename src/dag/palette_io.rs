//! A palette-compressed attribute array as one flat u32 section, and its validation for
//! the loader (a hostile section is an error naming what is wrong, never a panic).
//!
//! ```text
//! [0..2] Λ (u64)   [2] c = material bits   [3] 0
//! [4..6] index bits used (u64)   [6..8] pool entries (u64)   [8..10] distinct palettes (u64)
//! [10..12] phase-1 blocks (u64)
//! [12] materials n_m   [13] pool words n_p   [14] directory entries n_d   [15] index words n_b
//! then materials (n_m), pool (n_p), directory (4 × n_d), indices (n_b)
//! ```

use super::palette::{DirEntry, MAX_OMEGA, PaletteArray};

const HEAD: usize = 16;

fn u64_at(w: &[u32], i: usize) -> u64 {
    w[i] as u64 | (w[i + 1] as u64) << 32
}

pub fn to_words(p: &PaletteArray) -> Vec<u32> {
    let mut w = Vec::with_capacity(HEAD + p.materials.len() + p.palettes.len() + 4 * p.directory.len() + p.bits.len());
    let put64 = |w: &mut Vec<u32>, v: u64| {
        w.push(v as u32);
        w.push((v >> 32) as u32);
    };
    put64(&mut w, p.len);
    w.push(p.material_bits);
    w.push(0);
    put64(&mut w, p.index_bits);
    put64(&mut w, p.palette_entries);
    put64(&mut w, p.palette_count);
    put64(&mut w, p.phase1_blocks);
    for n in [p.materials.len(), p.palettes.len(), p.directory.len(), p.bits.len()] {
        w.push(n as u32);
    }
    w.extend_from_slice(&p.materials);
    w.extend_from_slice(&p.palettes);
    p.directory.iter().for_each(|e| w.extend_from_slice(e));
    w.extend_from_slice(&p.bits);
    w
}

/// Checked bit read: None past the end.
fn read_bits(words: &[u32], pos: u64, width: u32) -> Option<u32> {
    if width == 0 {
        return Some(0);
    }
    let w = usize::try_from(pos / 32).ok()?;
    let s = (pos % 32) as u32;
    let mut v = (*words.get(w)? as u64) >> s;
    if s + width > 32 {
        v |= (*words.get(w + 1)? as u64) << (32 - s);
    }
    Some((v & ((1u64 << width) - 1)) as u32)
}

/// Parses a section and checks it completely; returns the array and its decoded entries
/// (the decode is the check: every directory entry, palette index and material index is
/// bounds-checked on the way).
pub fn from_words(w: &[u32], what: &str, lambda: u64) -> Result<(PaletteArray, Vec<u32>), String> {
    if w.len() < HEAD {
        return Err(format!("{what}: palette section of {} words is truncated", w.len()));
    }
    let len = u64_at(w, 0);
    // Before anything is allocated or decoded for `len` entries.
    if len != lambda {
        return Err(format!("{what}: {len} entries for Λ = {lambda}"));
    }
    let c = w[2];
    let (index_bits, palette_entries, palette_count, phase1) =
        (u64_at(w, 4), u64_at(w, 6), u64_at(w, 8), u64_at(w, 10));
    let (nm, np, nd, nb) = (w[12] as usize, w[13] as usize, w[14] as usize, w[15] as usize);
    let total = HEAD as u64 + nm as u64 + np as u64 + 4 * nd as u64 + nb as u64;
    if total != w.len() as u64 {
        return Err(format!(
            "{what}: palette section sizes add up to {total} words, it has {}",
            w.len()
        ));
    }
    if c > 32 || (nm > 1 && (1u64 << c) < nm as u64) || (len > 0 && nm == 0) {
        return Err(format!("{what}: {nm} materials cannot be indexed with {c} bits"));
    }
    if palette_entries.checked_mul(c as u64).is_none_or(|b| b > np as u64 * 32) {
        return Err(format!(
            "{what}: palette pool of {palette_entries} entries exceeds its {np} words"
        ));
    }
    if index_bits > nb as u64 * 32 {
        return Err(format!("{what}: {index_bits} index bits exceed {nb} words"));
    }
    if len > 0 && nd == 0 {
        return Err(format!("{what}: {len} entries but no block directory"));
    }
    let mut at = HEAD;
    let materials = w[at..at + nm].to_vec();
    at += nm;
    let palettes = w[at..at + np].to_vec();
    at += np;
    let directory: Vec<[u32; 4]> = w[at..at + 4 * nd]
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    at += 4 * nd;
    let bits = w[at..at + nb].to_vec();
    if materials.windows(2).any(|p| p[0] >= p[1]) {
        return Err(format!("{what}: materials are not strictly ascending"));
    }
    // A DAG's Λ is not bounded by its file size (ω = 0 blocks cost no bits), so the
    // decoded array is bounded by the in-memory limit instead.
    let limit = super::max_in_memory_entries();
    if len > limit {
        return Err(format!(
            "{what}: Λ = {len} attribute entries exceed the in-memory limit of {limit} (VASTWORLD_MAX_ENTRIES)"
        ));
    }
    // Directory: sorted by start, starting at 0, each block inside Λ and its streams.
    let mut out = Vec::with_capacity(len as usize);
    for (b, e) in directory.iter().enumerate() {
        let d = DirEntry::unpack(e);
        let end = directory.get(b + 1).map_or(len, DirEntry::start_of);
        if (b == 0 && d.start != 0) || d.start >= end || end > len {
            return Err(format!(
                "{what}: block directory entry {b} (start {}) is out of order or outside Λ = {len}",
                d.start
            ));
        }
        if d.omega > MAX_OMEGA {
            return Err(format!("{what}: block {b} has ω = {} > {MAX_OMEGA}", d.omega));
        }
        let n = end - d.start;
        let span = n.checked_mul(d.omega as u64).and_then(|s| s.checked_add(d.bit_offset));
        if span.is_none_or(|s| s > index_bits) {
            return Err(format!("{what}: block {b}'s indices lie outside the index stream"));
        }
        for k in 0..n {
            let local = read_bits(&bits, d.bit_offset + k * d.omega as u64, d.omega)
                .ok_or_else(|| format!("{what}: block {b} index stream truncated"))?;
            let entry = d.palette as u64 + local as u64;
            if entry >= palette_entries {
                return Err(format!(
                    "{what}: block {b} palette index {entry} out of range ({palette_entries} pool entries)"
                ));
            }
            let m = read_bits(&palettes, entry * c as u64, c)
                .ok_or_else(|| format!("{what}: palette pool truncated"))? as usize;
            out.push(
                *materials
                    .get(m)
                    .ok_or_else(|| format!("{what}: palette entry {entry} names material {m} of {nm}"))?,
            );
        }
    }
    if out.len() as u64 != len {
        return Err(format!("{what}: the blocks cover {} of Λ = {len} entries", out.len()));
    }
    let arr = PaletteArray {
        len,
        material_bits: c,
        materials,
        palettes,
        palette_entries,
        palette_count,
        directory,
        bits,
        index_bits,
        phase1_blocks: phase1,
    };
    Ok((arr, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dag::palette::compress;

    fn sample() -> Vec<u32> {
        (0..5000u32)
            .map(|i| (i / 40 % 9) * 1000 + (i % 3) * (i / 700 % 2))
            .collect()
    }

    #[test]
    fn round_trip() {
        let v = sample();
        let p = compress(&v).unwrap();
        let (q, dec) = from_words(&to_words(&p), "COLORS", 5000).unwrap();
        assert_eq!(q, p);
        assert_eq!(dec, v);
        let (e, dec) = from_words(&to_words(&compress(&[]).unwrap()), "COLORS", 0).unwrap();
        assert!(e.is_empty() && dec.is_empty());
    }

    #[test]
    fn hostile_sections_are_named_errors() {
        let p = compress(&sample()).unwrap();
        assert!(p.directory.len() > 2);
        let w = to_words(&p);
        let dir_at = HEAD + p.materials.len() + p.palettes.len();
        // Directory out of order: swap the starts of blocks 1 and 2.
        let mut bad = p.clone();
        bad.directory.swap(1, 2);
        let e = from_words(&to_words(&bad), "COLORS", 5000).unwrap_err();
        assert!(e.contains("out of order"), "{e}");
        // Palette index out of range.
        let mut bad = p.clone();
        bad.palette_entries = 1;
        let e = from_words(&to_words(&bad), "COLORS", 5000).unwrap_err();
        assert!(
            e.contains("palette") && e.contains("out of range") || e.contains("exceeds"),
            "{e}"
        );
        // Material index out of range: shrink the material list.
        let mut bad = p.clone();
        bad.materials.truncate(2);
        let e = from_words(&to_words(&bad), "COLORS", 5000).unwrap_err();
        assert!(e.contains("material"), "{e}");
        // Every single-word corruption is an error or a consistent array, never a panic.
        for i in 0..w.len() {
            for flip in [1u32, 0x8000_0000, 0xffff] {
                let mut b = w.clone();
                b[i] ^= flip;
                let _ = from_words(&b, "COLORS", 5000);
            }
        }
        assert!(from_words(&w[..dir_at], "COLORS", 5000).is_err());
        // A length other than Λ is refused before 2^31 entries are allocated or walked.
        let mut b = w.clone();
        b[0] = 1 << 31;
        let e = from_words(&b, "COLORS", 5000).unwrap_err();
        assert!(e.contains("2147483648 entries for Λ = 5000"), "{e}");
        assert!(from_words(&w, "COLORS", 4999).is_err());
    }
}
