//! Palette compression of an attribute array (seed §2.4.2, Algorithm 1; DESIGN.md Appendix A).
//!
//! The attribute array A (Λ 32-bit values, λ of them distinct) becomes the material array M
//! (the distinct values, ascending) plus one material index per entry; the indices are cut
//! into variable-length blocks, and a block of ω-bit local indices points into a palette
//! (its distinct material indices, ascending). Blocks with the same value set share one
//! palette. Every entry stays randomly accessible: binary search of the block directory →
//! ω-bit local index → palette entry → material.
//!
//! # Layout (flat u32 words, as a shader reads them)
//!
//! ```text
//! materials  [u32; λ]          M, ascending
//! palettes   packed pool       c = ⌈log2 λ⌉ bits per material index (c = 0 when λ ≤ 1)
//! directory  [[u32; 4]; γ]     one uvec4 per block, sorted by start (the blocks cover [0, Λ)):
//!                                x = start bits 0..32
//!                                y = start bits 32..40 | ω << 8 | bit_offset bits 32..52 << 12
//!                                z = bit_offset bits 0..32
//!                                w = palette offset, in pool entries
//! bits       packed stream     the ω-bit local indices, block after block in directory order
//! ```
//!
//! Packing is LSB-first: a field of width w ≤ 32 at bit p is
//! `(word[p/32] >> p%32 | word[p/32 + 1] << (32 − p%32)) & (2^w − 1)`, the second word read
//! only when `p%32 + w > 32` (ω = 3, 5, 6, 7 and c not a power of two straddle words).
//! Entry i of block b is at bit `bit_offset + (i − start)·ω`; ω = 0 blocks store nothing.
//! Palette entry k of a block is at bit `(offset + k)·c` of the pool. A block's length is
//! the next start (or Λ) minus its start. Λ, c and γ are scalars (uniforms), not counted in
//! the sizes. Limits: Λ < 2^40, ω ≤ 15, pool < 2^32 entries.
//!
//! Palettes are not padded to 2^ω entries, and their length is not stored: the algorithm
//! always picks ω = ⌈log2 |P|⌉ (a block with ≤ 2^(ω−1) values would have passed, or been cheaper,
//! at ω − 1), so local indices are < |P| ≤ 2^ω by construction.
//!
//! # The partition (Algorithm 1 as written) and its cost
//!
//! MEMORY(B, ω) = len·ω + 2^ω·c + [`DIRECTORY_ENTRY_BITS`]. Phase 1 (FindLargeBlocks) on a
//! range tries ω = 0, 1, … while ω < 4: B = the largest block in the range with at most 2^ω
//! distinct values (the seed names no tie rule: we take the leftmost, as a left-to-right
//! scan keeping the first maximum does); if MEMORY(B, ω) < len·(ω + 1), i.e. the palette
//! and directory entry cost less than one bit per entry of B, B becomes a block and both
//! sides recurse; a range where no ω passes goes to phase 2
//! (FindRemainingBlocks), which cuts it left to right: of the nine largest blocks starting
//! at the cursor (ω = 0..=8) it takes the one with the least MEMORY per entry (smallest ω
//! on ties).
//!
//! The implementation gives exactly that partition (a unit test checks it against a literal
//! transcription) but not the seed's brute-force cost:
//!
//! - Blocks always begin and end on runs of equal entries (a largest block can always absorb
//!   an equal neighbour), so everything works on the R ≤ Λ runs.
//! - Phase 1 goes stage by stage: the test passes iff len > 2^ω·c + D, and a sub-range's
//!   largest block is no larger than its parent's, so once a range fails at ω, all its
//!   sub-ranges fail at ω too and the recursion's restarts at ω = 0 never accept anything.
//!   Stage 0 is just "every run longer than c + D". For ω ≥ 1, one two-pointer pass (a
//!   sliding window with a count map) over each range of the stage gives e(j), the end of
//!   the largest window starting at run j (monotone in j); the largest window of any
//!   sub-range [lo, hi) is then either the leftmost longest (in entries) of the windows with
//!   e(j) < hi (a segment tree) or the clipped window at the first j with e(j) ≥ hi (a
//!   binary search). A stage costs O(R) for the pass and the tree plus O(log R) per block
//!   and failed range, so phase 1 is O(R log R) at worst. The direct recursion with an
//!   O(n) scan per range costs O(Λ · depth), and the depth can reach the number of blocks
//!   (equal-sized blocks are peeled off one at a time from the left: quadratic).
//! - Phase 2 keeps nine sliding windows (one per ω) whose ends only move forward, so each
//!   run enters and leaves each window once: O(9R) for the whole phase, where rescanning
//!   the nine candidates from every cursor costs the length of the ω = 8 candidate per block.
//!
//! Overall O(Λ + R log R) time (the Λ terms: the run scan and writing the indices) and
//! O(R + λ) extra memory (12 bytes per run, 32 per run of a phase-1 stage's ranges, 4λ per
//! window of counters). The partition does not depend on the order in which phase 1 visits its
//! ranges (the ranges are disjoint and MEMORY ignores sharing); palettes are numbered in
//! order of first use by block start, so the output is deterministic.

use rustc_hash::FxHashMap;
use thiserror::Error;

/// Bits of one directory entry (four u32 words): the `size(directory entry)` of MEMORY().
pub const DIRECTORY_ENTRY_BITS: u64 = 128;
/// Bits of one material (the 32-bit attribute as given).
pub const MATERIAL_BITS: u64 = 32;
/// The widest ω the directory's 4-bit field holds (the seed stops at 8).
pub const MAX_OMEGA: u32 = 15;
/// Λ must be below this (the directory's 40-bit start field).
pub const MAX_ENTRIES: u64 = 1 << 40;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum PaletteError {
    #[error("{entries} attribute entries: the block directory holds fewer than 2^40")]
    TooManyEntries { entries: u64 },
    #[error("the palette pool outgrew its 32-bit offsets")]
    PoolOverflow,
    #[error("bad palette options: {0}")]
    BadOptions(String),
}

/// The two ω ranges of Algorithm 1; the defaults are the seed's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PaletteOptions {
    /// Phase 1 tries ω = 0, 1, … while ω < `phase1_end` (seed: 4). At most `MAX_OMEGA + 1`.
    pub phase1_end: u32,
    /// Phase 2 considers ω ∈ 0..=`phase2_max` (seed: 8). At most [`MAX_OMEGA`]. Wider blocks
    /// are never needed for correctness: a one-entry block fits at ω = 0.
    pub phase2_max: u32,
}

impl Default for PaletteOptions {
    fn default() -> Self {
        Self {
            phase1_end: 4,
            phase2_max: 8,
        }
    }
}

impl PaletteOptions {
    fn check(&self) -> Result<(), PaletteError> {
        if self.phase1_end > MAX_OMEGA + 1 || self.phase2_max > MAX_OMEGA {
            return Err(PaletteError::BadOptions(format!(
                "phase1_end = {} (≤ {}), phase2_max = {} (≤ {MAX_OMEGA})",
                self.phase1_end,
                MAX_OMEGA + 1,
                self.phase2_max
            )));
        }
        Ok(())
    }
}

/// MEMORY(B, ω) of Algorithm 1 in bits, for a block of `len` entries and c = `material_bits`.
pub fn memory_bits(len: u64, omega: u32, material_bits: u32) -> u64 {
    len * omega as u64 + (1u64 << omega) * material_bits as u64 + DIRECTORY_ENTRY_BITS
}

/// ⌈log2 n⌉, 0 for n ≤ 1: the bits of an index into n things.
pub fn index_bits(n: u64) -> u32 {
    if n <= 1 { 0 } else { 64 - (n - 1).leading_zeros() }
}

/// One block directory entry, unpacked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirEntry {
    /// First entry of the block.
    pub start: u64,
    /// Bits per local index.
    pub omega: u32,
    /// Position of the block's first index in the packed stream.
    pub bit_offset: u64,
    /// Offset of the block's palette in the pool, in entries.
    pub palette: u32,
}

impl DirEntry {
    pub fn pack(&self) -> [u32; 4] {
        debug_assert!(self.start < MAX_ENTRIES && self.omega <= MAX_OMEGA && self.bit_offset < 1 << 52);
        [
            self.start as u32,
            (self.start >> 32) as u32 & 0xff | self.omega << 8 | ((self.bit_offset >> 32) as u32) << 12,
            self.bit_offset as u32,
            self.palette,
        ]
    }

    pub fn unpack(w: &[u32; 4]) -> Self {
        Self {
            start: Self::start_of(w),
            omega: w[1] >> 8 & 0xf,
            bit_offset: w[2] as u64 | ((w[1] >> 12) as u64) << 32,
            palette: w[3],
        }
    }

    /// The start field alone (what the binary search reads).
    pub fn start_of(w: &[u32; 4]) -> u64 {
        w[0] as u64 | ((w[1] & 0xff) as u64) << 32
    }
}

/// A palette-compressed attribute array; see the module doc for the layout. The fields are
/// public for upload; the decoders assume an array made by [`compress`] (a tampered one
/// can make them panic, not read out of bounds).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PaletteArray {
    /// Λ.
    pub len: u64,
    /// c = ⌈log2 λ⌉: bits per pool entry.
    pub material_bits: u32,
    /// M: the distinct values, ascending.
    pub materials: Vec<u32>,
    /// The palette pool, packed at `material_bits`.
    pub palettes: Vec<u32>,
    /// Entries in the pool.
    pub palette_entries: u64,
    /// Distinct palettes in the pool.
    pub palette_count: u64,
    /// The block directory, sorted by start.
    pub directory: Vec<[u32; 4]>,
    /// The packed local indices.
    pub bits: Vec<u32>,
    /// Bits used in `bits`.
    pub index_bits: u64,
    /// How many blocks phase 1 found (the rest are phase 2's).
    pub phase1_blocks: u64,
}

/// The sizes behind the seed's tables (all in bits, as stored).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PaletteStats {
    /// Λ.
    pub entries: u64,
    pub lambda: u64,
    /// γ.
    pub blocks: u64,
    pub phase1_blocks: u64,
    /// ρ.
    pub palettes_unique: u64,
    pub bits_indices: u64,
    pub bits_palettes: u64,
    pub bits_directory: u64,
    /// At [`MATERIAL_BITS`] per material (the seed's tables count 24-bit colors).
    pub bits_materials: u64,
}

impl PaletteStats {
    pub fn total_bits(&self) -> u64 {
        self.bits_indices + self.bits_palettes + self.bits_directory + self.bits_materials
    }

    /// Total bits per attribute entry (0 for an empty array).
    pub fn bits_per_entry(&self) -> f64 {
        if self.entries == 0 {
            0.0
        } else {
            self.total_bits() as f64 / self.entries as f64
        }
    }
}

/// Compresses `values` with the seed's settings.
pub fn compress(values: &[u32]) -> Result<PaletteArray, PaletteError> {
    compress_with(values, &PaletteOptions::default())
}

/// Compresses `values`; an empty input gives an empty array.
pub fn compress_with(values: &[u32], opts: &PaletteOptions) -> Result<PaletteArray, PaletteError> {
    opts.check()?;
    let entries = values.len() as u64;
    if entries >= MAX_ENTRIES {
        return Err(PaletteError::TooManyEntries { entries });
    }
    let (materials, runs) = runs_and_materials(values);
    let c = index_bits(materials.len() as u64);
    let (blocks, phase1_blocks) = partition(&runs, c, opts, materials.len(), materials.len() <= DENSE_LIMIT);
    encode(materials, &runs, c, &blocks, phase1_blocks)
}

impl PaletteArray {
    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// γ.
    pub fn block_count(&self) -> usize {
        self.directory.len()
    }

    pub fn block(&self, b: usize) -> DirEntry {
        DirEntry::unpack(&self.directory[b])
    }

    /// Entries in block `b`.
    pub fn block_len(&self, b: usize) -> u64 {
        let end = self.directory.get(b + 1).map_or(self.len, DirEntry::start_of);
        end - DirEntry::start_of(&self.directory[b])
    }

    /// Entry `i`; panics when `i ≥ len` (see [`Self::try_get`]).
    pub fn get(&self, i: u64) -> u32 {
        self.try_get(i)
            .unwrap_or_else(|| panic!("palette array index {i} out of range (len {})", self.len))
    }

    /// Entry `i`, the way a shader reads it: binary search of the directory, then the
    /// ω-bit local index, the palette entry and the material.
    pub fn try_get(&self, i: u64) -> Option<u32> {
        if i >= self.len {
            return None;
        }
        // The first start is 0 ≤ i, so the block is at partition point − 1 ≥ 0.
        let b = self.directory.partition_point(|e| DirEntry::start_of(e) <= i) - 1;
        let e = self.block(b);
        Some(self.lookup(&e, i - e.start))
    }

    /// Entry `k` of the block `e`.
    fn lookup(&self, e: &DirEntry, k: u64) -> u32 {
        let local = read_bits(&self.bits, e.bit_offset + k * e.omega as u64, e.omega);
        let c = self.material_bits;
        let m = read_bits(&self.palettes, (e.palette as u64 + local as u64) * c as u64, c);
        self.materials[m as usize]
    }

    /// All entries, block by block (no search).
    pub fn decode_all(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.len as usize);
        for b in 0..self.block_count() {
            let e = self.block(b);
            out.extend((0..self.block_len(b)).map(|k| self.lookup(&e, k)));
        }
        out
    }

    pub fn stats(&self) -> PaletteStats {
        PaletteStats {
            entries: self.len,
            lambda: self.materials.len() as u64,
            blocks: self.directory.len() as u64,
            phase1_blocks: self.phase1_blocks,
            palettes_unique: self.palette_count,
            bits_indices: self.index_bits,
            bits_palettes: self.palette_entries * self.material_bits as u64,
            bits_directory: self.directory.len() as u64 * DIRECTORY_ENTRY_BITS,
            bits_materials: self.materials.len() as u64 * MATERIAL_BITS,
        }
    }

    /// Exact payload bits: indices + palettes + directory + materials.
    pub fn size_bits(&self) -> u64 {
        self.stats().total_bits()
    }

    /// Bytes of the four arrays as stored (each packed array rounded up to whole words).
    pub fn size_bytes(&self) -> u64 {
        4 * (self.materials.len() + self.palettes.len() + 4 * self.directory.len() + self.bits.len()) as u64
    }
}

/// The `width`-bit field at bit `pos` (LSB-first), width ≤ 32.
fn read_bits(words: &[u32], pos: u64, width: u32) -> u32 {
    if width == 0 {
        return 0;
    }
    let (w, s) = ((pos / 32) as usize, (pos % 32) as u32);
    let mut v = (words[w] as u64) >> s;
    if s + width > 32 {
        v |= (words[w + 1] as u64) << (32 - s);
    }
    (v & ((1u64 << width) - 1)) as u32
}

/// Writes fields LSB-first into a stream sized up front.
struct BitWriter {
    words: Vec<u32>,
    len: u64,
}

impl BitWriter {
    fn new(total_bits: u64) -> Self {
        Self {
            words: vec![0; total_bits.div_ceil(32) as usize],
            len: 0,
        }
    }

    /// `v` < 2^width, width ≤ 32.
    fn push(&mut self, v: u32, width: u32) {
        if width == 0 {
            return;
        }
        let (w, s) = ((self.len / 32) as usize, (self.len % 32) as u32);
        self.words[w] |= v << s;
        if s + width > 32 {
            self.words[w + 1] |= v >> (32 - s);
        }
        self.len += width as u64;
    }
}

/// Maximal runs of equal entries, with their material indices.
struct Runs {
    /// `start[r]` = first entry of run r; `start[R]` = Λ.
    start: Vec<u64>,
    /// Material index of each run.
    mat: Vec<u32>,
}

impl Runs {
    fn len(&self) -> usize {
        self.mat.len()
    }

    /// Entries in runs [lo, hi).
    fn span(&self, lo: usize, hi: usize) -> u64 {
        self.start[hi] - self.start[lo]
    }
}

/// M (ascending) and the runs of `values` as material indices.
fn runs_and_materials(values: &[u32]) -> (Vec<u32>, Runs) {
    let mut start = Vec::new();
    let mut mat = Vec::new();
    for (i, &v) in values.iter().enumerate() {
        if mat.last() != Some(&v) {
            start.push(i as u64);
            mat.push(v);
        }
    }
    start.push(values.len() as u64);
    // Hashing the R run values twice beats sorting them (and binary searches that miss
    // the cache once λ is large); only the λ distinct values are sorted.
    let mut index: FxHashMap<u32, u32> = FxHashMap::default();
    for &v in &mat {
        index.entry(v).or_insert(0);
    }
    let mut materials: Vec<u32> = index.keys().copied().collect();
    materials.sort_unstable();
    for (k, &v) in materials.iter().enumerate() {
        index.insert(v, k as u32);
    }
    for v in &mut mat {
        *v = index[v];
    }
    (materials, Runs { start, mat })
}

/// A block as a range of runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Block {
    lo: usize,
    hi: usize,
    omega: u32,
}

/// Algorithm 1's blocks, sorted, and how many of them phase 1 made.
fn partition(runs: &Runs, c: u32, opts: &PaletteOptions, lambda: usize, dense: bool) -> (Vec<Block>, u64) {
    let counts = Counting { lambda, dense };
    let mut blocks = Vec::new();
    let left = phase1(runs, c, opts, counts, &mut blocks);
    let phase1_blocks = blocks.len() as u64;
    phase2(runs, c, opts, counts, &left, &mut blocks);
    blocks.sort_unstable();
    (blocks, phase1_blocks)
}

/// Line 7 of Algorithm 1, as written.
fn phase1_accepts(len: u64, omega: u32, c: u32) -> bool {
    memory_bits(len, omega, c) < len * (omega as u64 + 1)
}

/// FindLargeBlocks over all runs, stage by stage in ω (see the module doc for why that is
/// the same as the recursion); returns the ranges left for phase 2.
fn phase1(
    runs: &Runs,
    c: u32,
    opts: &PaletteOptions,
    counts: Counting,
    blocks: &mut Vec<Block>,
) -> Vec<(usize, usize)> {
    let r = runs.len();
    if opts.phase1_end == 0 || r == 0 {
        return if r == 0 { Vec::new() } else { vec![(0, r)] };
    }
    // ω = 0: the windows are the runs, which are never clipped (every range boundary is a
    // run boundary), so the greedy takes exactly the runs that pass.
    let mut gaps = Vec::new();
    let mut gap_lo = 0;
    for j in 0..r {
        if phase1_accepts(runs.span(j, j + 1), 0, c) {
            blocks.push(Block {
                lo: j,
                hi: j + 1,
                omega: 0,
            });
            if gap_lo < j {
                gaps.push((gap_lo, j));
            }
            gap_lo = j + 1;
        }
    }
    if gap_lo < r {
        gaps.push((gap_lo, r));
    }
    for omega in 1..opts.phase1_end {
        gaps = phase1_stage(runs, c, omega, counts, &gaps, blocks);
    }
    gaps
}

/// One ω of phase 1 on each range in `gaps`; returns the sub-ranges where it failed.
fn phase1_stage(
    runs: &Runs,
    c: u32,
    omega: u32,
    counts: Counting,
    gaps: &[(usize, usize)],
    blocks: &mut Vec<Block>,
) -> Vec<(usize, usize)> {
    let mut failed = Vec::new();
    let mut window = Window::new(1 << omega, counts);
    let (mut ends, mut lens, mut tree) = (Vec::new(), Vec::new(), Vec::new());
    for &(glo, ghi) in gaps {
        // Gap-local: ends[j] = end of the largest window starting at run glo + j, clipped
        // to the gap (monotone in j); lens[j] = its entries.
        let n = ghi - glo;
        ends.clear();
        lens.clear();
        window.lo = glo;
        window.hi = glo;
        let mut longest = 0;
        for j in glo..ghi {
            window.grow(&runs.mat, ghi);
            ends.push(window.hi - glo);
            lens.push(runs.span(j, window.hi));
            longest = longest.max(runs.span(j, window.hi));
            window.advance(&runs.mat, j + 1);
        }
        // The test is monotone in the length: if the longest window fails, so does
        // every sub-range (the common case in incoherent data), and no tree is needed.
        if !phase1_accepts(longest, omega, c) {
            failed.push((glo, ghi));
            continue;
        }
        argmax_build(&lens, &mut tree);
        let span = |a: usize, b: usize| runs.span(glo + a, glo + b);
        // The explicit stack stands in for the recursion (ranges are independent).
        let mut stack = vec![(0, n)];
        while let Some((lo, hi)) = stack.pop() {
            if lo == hi {
                continue;
            }
            // Windows from j < p end before hi; from p on they are clipped at hi, and
            // the one at p is the longest of those.
            let p = lo + ends[lo..hi].partition_point(|&e| e < hi);
            let (mut k, mut l) = (p, hi);
            if p > lo {
                let a = argmax_query(&lens, &tree, lo, p);
                if lens[a] >= span(p, hi) {
                    (k, l) = (a, ends[a]);
                }
            }
            let len = span(k, l);
            if phase1_accepts(len, omega, c) {
                blocks.push(Block {
                    lo: glo + k,
                    hi: glo + l,
                    omega,
                });
                stack.push((l, hi));
                stack.push((lo, k));
            } else {
                failed.push((glo + lo, glo + hi));
            }
        }
    }
    failed
}

/// The index of the larger length, the smaller index on ties (commutative, so the
/// iterative segment tree below needs no care for node order).
fn better(lens: &[u64], a: usize, b: usize) -> usize {
    if lens[b] > lens[a] || (lens[b] == lens[a] && b < a) {
        b
    } else {
        a
    }
}

/// Iterative segment tree of leftmost argmaxes: leaves at n.., node i = better(2i, 2i+1).
fn argmax_build(lens: &[u64], tree: &mut Vec<usize>) {
    let n = lens.len();
    tree.clear();
    tree.resize(2 * n, 0);
    for i in 0..n {
        tree[n + i] = i;
    }
    for i in (1..n).rev() {
        tree[i] = better(lens, tree[2 * i], tree[2 * i + 1]);
    }
}

/// Leftmost argmax of `lens[lo..hi]`, lo < hi.
fn argmax_query(lens: &[u64], tree: &[usize], lo: usize, hi: usize) -> usize {
    let n = lens.len();
    let (mut l, mut r) = (lo + n, hi + n);
    let mut best = lo;
    while l < r {
        if l & 1 == 1 {
            best = better(lens, best, tree[l]);
            l += 1;
        }
        if r & 1 == 1 {
            r -= 1;
            best = better(lens, best, tree[r]);
        }
        l >>= 1;
        r >>= 1;
    }
    best
}

/// FindRemainingBlocks on each range: nine windows [i, end_ω) that all start at the cursor i
/// and hold at most 2^ω distinct materials; both ends only move forward.
fn phase2(
    runs: &Runs,
    c: u32,
    opts: &PaletteOptions,
    counts: Counting,
    ranges: &[(usize, usize)],
    blocks: &mut Vec<Block>,
) {
    let mut windows: Vec<Window> = (0..=opts.phase2_max).map(|w| Window::new(1 << w, counts)).collect();
    for &(lo, hi) in ranges {
        for w in &mut windows {
            // Empty since the last range drained them.
            w.lo = lo;
            w.hi = lo;
        }
        let mut i = lo;
        while i < hi {
            // (ω, end, MEMORY, entries) of the least MEMORY per entry, the first on ties.
            let mut best: Option<(u32, usize, u64, u64)> = None;
            for (omega, w) in (0..).zip(windows.iter_mut()) {
                w.advance(&runs.mat, i);
                w.grow(&runs.mat, hi);
                let len = runs.span(i, w.hi);
                let mem = memory_bits(len, omega, c);
                // mem / len < best_mem / best_len without division.
                if best.is_none_or(|(_, _, bm, bl)| (mem as u128) * (bl as u128) < (bm as u128) * (len as u128)) {
                    best = Some((omega, w.hi, mem, len));
                }
            }
            let (omega, end, _, _) = best.expect("phase 2 has at least ω = 0");
            blocks.push(Block { lo: i, hi: end, omega });
            i = end;
        }
        for w in &mut windows {
            w.advance(&runs.mat, hi);
        }
    }
}

/// Above this λ the windows count in hash maps instead of dense arrays of λ counters
/// (phase 2 holds nine windows: 144 MiB of counters at the limit, for a Λ ≥ λ = 4M).
const DENSE_LIMIT: usize = 1 << 22;

/// How windows count: λ and whether densely.
#[derive(Clone, Copy)]
struct Counting {
    lambda: usize,
    dense: bool,
}

enum Counts {
    Dense(Vec<u32>),
    Sparse(FxHashMap<u32, u32>),
}

/// A window [lo, hi) of runs with at most `limit` distinct materials and their counts.
struct Window {
    lo: usize,
    hi: usize,
    distinct: u32,
    limit: u32,
    counts: Counts,
}

impl Window {
    fn new(limit: u32, how: Counting) -> Self {
        let counts = if how.dense {
            Counts::Dense(vec![0; how.lambda])
        } else {
            Counts::Sparse(FxHashMap::default())
        };
        Self {
            lo: 0,
            hi: 0,
            distinct: 0,
            limit,
            counts,
        }
    }

    /// Extends hi towards `end` while at most `limit` distinct materials are inside.
    fn grow(&mut self, mat: &[u32], end: usize) {
        while self.hi < end {
            let m = mat[self.hi];
            let present = match &self.counts {
                Counts::Dense(v) => v[m as usize] > 0,
                Counts::Sparse(h) => h.contains_key(&m),
            };
            if !present {
                if self.distinct == self.limit {
                    break;
                }
                self.distinct += 1;
            }
            match &mut self.counts {
                Counts::Dense(v) => v[m as usize] += 1,
                Counts::Sparse(h) => *h.entry(m).or_insert(0) += 1,
            }
            self.hi += 1;
        }
    }

    /// Moves lo to `i`, dropping runs (and emptying the window if i ≥ hi).
    fn advance(&mut self, mat: &[u32], i: usize) {
        while self.lo < i && self.lo < self.hi {
            let m = mat[self.lo];
            let gone = match &mut self.counts {
                Counts::Dense(v) => {
                    v[m as usize] -= 1;
                    v[m as usize] == 0
                }
                Counts::Sparse(h) => {
                    let n = h.get_mut(&m).expect("a window's runs are counted");
                    *n -= 1;
                    let gone = *n == 0;
                    if gone {
                        h.remove(&m);
                    }
                    gone
                }
            };
            if gone {
                self.distinct -= 1;
            }
            self.lo += 1;
        }
        if self.lo < i {
            self.lo = i;
            self.hi = i;
        }
    }
}

/// Palettes (shared by content), directory and packed indices for the sorted blocks.
fn encode(
    materials: Vec<u32>,
    runs: &Runs,
    c: u32,
    blocks: &[Block],
    phase1_blocks: u64,
) -> Result<PaletteArray, PaletteError> {
    let total_index_bits: u64 = blocks.iter().map(|b| runs.span(b.lo, b.hi) * b.omega as u64).sum();
    let mut bits = BitWriter::new(total_index_bits);
    let mut pool: Vec<u32> = Vec::new();
    let mut ids: FxHashMap<Vec<u32>, u32> = FxHashMap::default();
    let mut directory = Vec::with_capacity(blocks.len());
    let mut palette = Vec::new();
    for b in blocks {
        palette.clear();
        palette.extend_from_slice(&runs.mat[b.lo..b.hi]);
        palette.sort_unstable();
        palette.dedup();
        debug_assert_eq!(index_bits(palette.len() as u64), b.omega, "ω is always ⌈log2 |P|⌉");
        let offset = match ids.get(palette.as_slice()) {
            Some(&o) => o,
            None => {
                let o = u32::try_from(pool.len()).map_err(|_| PaletteError::PoolOverflow)?;
                pool.extend_from_slice(&palette);
                ids.insert(palette.clone(), o);
                o
            }
        };
        directory.push(
            DirEntry {
                start: runs.start[b.lo],
                omega: b.omega,
                bit_offset: bits.len,
                palette: offset,
            }
            .pack(),
        );
        if b.omega > 0 {
            for r in b.lo..b.hi {
                let local = palette
                    .binary_search(&runs.mat[r])
                    .expect("the palette holds its block") as u32;
                for _ in 0..runs.span(r, r + 1) {
                    bits.push(local, b.omega);
                }
            }
        }
    }
    if pool.len() as u64 > u32::MAX as u64 {
        return Err(PaletteError::PoolOverflow);
    }
    let mut packed = BitWriter::new(pool.len() as u64 * c as u64);
    for &m in &pool {
        packed.push(m, c);
    }
    Ok(PaletteArray {
        len: *runs.start.last().unwrap_or(&0),
        material_bits: c,
        materials,
        palettes: packed.words,
        palette_entries: pool.len() as u64,
        palette_count: ids.len() as u64,
        directory,
        bits: bits.words,
        index_bits: total_index_bits,
        phase1_blocks,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::{HashMap, HashSet};

    use proptest::prelude::*;

    use super::*;

    /// Algorithm 1 transcribed literally on the entries (recursion on an explicit stack,
    /// an O(n) two-pointer scan per "largest block" query): the reference for the
    /// run-based, staged implementation. Returns (start, len, ω), sorted.
    fn literal(m: &[u32], c: u32, opts: &PaletteOptions) -> Vec<(u64, u64, u32)> {
        let mut out = Vec::new();
        // FindLargeBlocks(m[i..j]) calls.
        let mut stack = vec![(0usize, m.len())];
        while let Some((i, j)) = stack.pop() {
            if j <= i {
                continue;
            }
            let mut found = false;
            for omega in 0..opts.phase1_end {
                let (k, l) = largest_window(&m[i..j], 1 << omega);
                let len = (l - k) as u64;
                if memory_bits(len, omega, c) < len * (omega as u64 + 1) {
                    out.push(((i + k) as u64, len, omega));
                    stack.push((i, i + k));
                    stack.push((i + l, j));
                    found = true;
                    break;
                }
            }
            if !found {
                // FindRemainingBlocks(m[i..j]).
                let mut s = i;
                while s < j {
                    let mut best: Option<(u32, usize, u64)> = None;
                    for omega in 0..=opts.phase2_max {
                        let k = largest_from(&m[s..j], 1 << omega);
                        let mem = memory_bits(k as u64, omega, c);
                        let better = match best {
                            None => true,
                            Some((_, bk, bm)) => (mem as u128) * (bk as u128) < (bm as u128) * (k as u128),
                        };
                        if better {
                            best = Some((omega, k, mem));
                        }
                    }
                    let (omega, k, _) = best.unwrap();
                    out.push((s as u64, k as u64, omega));
                    s += k;
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// The largest window [k, l) of `m` with ≤ `limit` distinct values, leftmost on ties.
    fn largest_window(m: &[u32], limit: usize) -> (usize, usize) {
        let mut counts: HashMap<u32, usize> = HashMap::new();
        let (mut lo, mut best) = (0, (0, 0));
        for hi in 0..m.len() {
            *counts.entry(m[hi]).or_default() += 1;
            while counts.len() > limit {
                let n = counts.get_mut(&m[lo]).unwrap();
                *n -= 1;
                if *n == 0 {
                    counts.remove(&m[lo]);
                }
                lo += 1;
            }
            if hi + 1 - lo > best.1 - best.0 {
                best = (lo, hi + 1);
            }
        }
        best
    }

    /// Length of the largest prefix of `m` with ≤ `limit` distinct values.
    fn largest_from(m: &[u32], limit: usize) -> usize {
        let mut seen = HashSet::new();
        for (k, &v) in m.iter().enumerate() {
            if seen.insert(v) && seen.len() > limit {
                return k;
            }
        }
        m.len()
    }

    fn fast(values: &[u32], opts: &PaletteOptions) -> Vec<(u64, u64, u32)> {
        let (materials, runs) = runs_and_materials(values);
        let c = index_bits(materials.len() as u64);
        let (blocks, _) = partition(&runs, c, opts, materials.len(), true);
        // The hash-map counters (large λ) must give the same blocks.
        assert_eq!(partition(&runs, c, opts, materials.len(), false).0, blocks);
        blocks
            .iter()
            .map(|b| (runs.start[b.lo], runs.span(b.lo, b.hi), b.omega))
            .collect()
    }

    /// Segments of a few values in runs, long enough for phase 1 (D = 128 bits).
    fn coherent(segments: &[(u16, u8, u8, u8)], seed: u64) -> Vec<u32> {
        let mut rng = seed | 1;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        let mut out = Vec::new();
        for &(len, distinct, alphabet, run) in segments {
            let set: Vec<u32> = (0..distinct.max(1))
                .map(|_| (next() % alphabet.max(1) as u64) as u32)
                .collect();
            let end = out.len() + len as usize;
            while out.len() < end {
                let v = set[(next() % set.len() as u64) as usize];
                let r = 1 + next() % run.max(1) as u64;
                out.extend(std::iter::repeat_n(v, r as usize));
            }
            out.truncate(end);
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, .. ProptestConfig::default() })]

        #[test]
        fn same_partition_as_the_literal_algorithm(
            segments in prop::collection::vec((1u16..600, 1u8..12, 1u8..40, 1u8..60), 0..12),
            seed in any::<u64>(),
            phase1_end in 0u32..6,
            phase2_max in 0u32..9,
        ) {
            let values = coherent(&segments, seed);
            let (materials, _) = runs_and_materials(&values);
            let m: Vec<u32> = values.iter().map(|v| materials.binary_search(v).unwrap() as u32).collect();
            let c = index_bits(materials.len() as u64);
            for opts in [PaletteOptions::default(), PaletteOptions { phase1_end, phase2_max }] {
                prop_assert_eq!(fast(&values, &opts), literal(&m, c, &opts));
            }
        }

        #[test]
        fn same_partition_on_incoherent_data(
            values in prop::collection::vec(0u32..700, 0..3000),
            period in 1usize..300,
        ) {
            // Plain random values, then a cycle through `period` values: phase 2 up to ω = 8.
            let cycled: Vec<u32> = (0..values.len()).map(|i| (i % period) as u32).collect();
            for v in [values, cycled] {
                let (materials, _) = runs_and_materials(&v);
                let m: Vec<u32> = v.iter().map(|x| materials.binary_search(x).unwrap() as u32).collect();
                let c = index_bits(materials.len() as u64);
                let opts = PaletteOptions::default();
                prop_assert_eq!(fast(&v, &opts), literal(&m, c, &opts));
            }
        }

        #[test]
        fn bits_round_trip(fields in prop::collection::vec((any::<u32>(), 0u32..=32), 0..200)) {
            let total = fields.iter().map(|&(_, w)| w as u64).sum();
            let mut w = BitWriter::new(total);
            let mask = |v: u32, width: u32| if width == 32 { v } else { v & ((1 << width) - 1) };
            for &(v, width) in &fields {
                w.push(mask(v, width), width);
            }
            let mut pos = 0;
            for &(v, width) in &fields {
                prop_assert_eq!(read_bits(&w.words, pos, width), mask(v, width));
                pos += width as u64;
            }
        }
    }

    #[test]
    fn equal_length_blocks_match_too() {
        // The case that makes the direct recursion quadratic: many equally large windows.
        let values: Vec<u32> = (0..40).flat_map(|k| [k % 3, k % 3 + 10].repeat(100)).collect();
        let (materials, _) = runs_and_materials(&values);
        let m: Vec<u32> = values
            .iter()
            .map(|v| materials.binary_search(v).unwrap() as u32)
            .collect();
        let opts = PaletteOptions::default();
        let c = index_bits(materials.len() as u64);
        let f = fast(&values, &opts);
        assert_eq!(f, literal(&m, c, &opts));
        assert!(f.len() >= 40 && f.iter().all(|b| b.2 == 1), "{f:?}");
    }

    #[test]
    fn directory_entry_packs_every_field() {
        let e = DirEntry {
            start: MAX_ENTRIES - 1,
            omega: MAX_OMEGA,
            bit_offset: (1 << 52) - 1,
            palette: u32::MAX,
        };
        assert_eq!(DirEntry::unpack(&e.pack()), e);
        let e = DirEntry {
            start: 0x12_3456_789a,
            omega: 5,
            bit_offset: 0x9_8765_4321_0fed,
            palette: 7,
        };
        assert_eq!(DirEntry::unpack(&e.pack()), e);
        assert_eq!(DirEntry::start_of(&e.pack()), e.start);
    }

    #[test]
    fn memory_and_criterion() {
        assert_eq!(memory_bits(1000, 2, 5), 2000 + 4 * 5 + 128);
        // ω = 0 with c = 1: palette + directory = 129 bits, so runs of 130 pass.
        assert!(!phase1_accepts(129, 0, 1));
        assert!(phase1_accepts(130, 0, 1));
        assert_eq!([0, 1, 2, 3, 4, 5, 256, 257].map(index_bits), [0, 0, 1, 2, 2, 3, 8, 9]);
    }

    #[test]
    fn bad_options_are_errors() {
        let opts = PaletteOptions {
            phase1_end: 4,
            phase2_max: 16,
        };
        assert!(matches!(
            compress_with(&[1, 2], &opts),
            Err(PaletteError::BadOptions(_))
        ));
    }

    #[test]
    fn all_equal_is_one_block() {
        for n in [1, 100, 129, 10_000] {
            let a = compress(&vec![7; n]).unwrap();
            assert_eq!((a.block_count(), a.block(0).omega, a.bits.len()), (1, 0, 0), "n = {n}");
            assert_eq!(a.decode_all(), vec![7; n]);
        }
    }

    #[test]
    fn alternating_is_one_one_bit_block() {
        let v: Vec<u32> = (0..10_000).map(|i| [3, 9][i % 2]).collect();
        let a = compress(&v).unwrap();
        assert_eq!(a.block_count(), 1);
        assert_eq!(a.block(0).omega, 1);
        assert_eq!(a.phase1_blocks, 1);
        assert_eq!(a.decode_all(), v);
        let s = a.stats();
        assert_eq!(s.total_bits(), 10_000 + 2 + 128 + 64);
    }

    #[test]
    fn empty_input_is_an_empty_array() {
        let a = compress(&[]).unwrap();
        assert!(a.is_empty());
        assert_eq!(a.block_count(), 0);
        assert_eq!(a.try_get(0), None);
        assert!(a.decode_all().is_empty());
        assert_eq!((a.size_bits(), a.size_bytes()), (0, 0));
    }
}
