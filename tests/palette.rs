//! Palette compression (seed §2.4.2): round trips through `get` and `decode_all`, the block
//! directory's invariants, palette sharing, size accounting against MEMORY(), edge cases, a
//! 10M-entry array and the colors of a real .vox DAG.

mod common;

use std::collections::BTreeSet;

use common::data;

use proptest::prelude::*;
use vastworld::dag::palette::{
    DIRECTORY_ENTRY_BITS, MATERIAL_BITS, PaletteArray, PaletteOptions, compress, compress_with, index_bits, memory_bits,
};

/// xorshift64: reproducible inputs without a dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// Spatially coherent data: segments of `seg` entries, each drawing runs of 1..=`run`
/// entries from `few` values of an alphabet of `alphabet`.
fn coherent(n: usize, seg: u64, few: u64, alphabet: u64, run: u64, seed: u64) -> Vec<u32> {
    let mut rng = Rng(seed | 1);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let set: Vec<u32> = (0..1 + rng.below(few)).map(|_| rng.below(alphabet) as u32).collect();
        let end = (out.len() + 1 + rng.below(seg) as usize).min(n);
        while out.len() < end {
            let v = set[rng.below(set.len() as u64) as usize];
            let r = (1 + rng.below(run) as usize).min(end - out.len());
            out.extend(std::iter::repeat_n(v, r));
        }
    }
    out
}

/// Everything the layout promises, checked against the input.
fn check(a: &PaletteArray, input: &[u32]) {
    let n = input.len() as u64;
    assert_eq!(a.len(), n);
    let mut m: Vec<u32> = input.to_vec();
    m.sort_unstable();
    m.dedup();
    assert_eq!(a.materials, m, "M = the distinct values, ascending");
    let c = index_bits(m.len() as u64);
    assert_eq!(a.material_bits, c);
    if n == 0 {
        assert_eq!(a.block_count(), 0);
        return;
    }
    // The directory: sorted, starting at 0, no empty blocks, so it covers [0, Λ) exactly.
    assert_eq!(a.block(0).start, 0);
    let (mut bit_offset, mut memory, mut full_palettes, mut covered) = (0, 0, 0, 0);
    let mut offsets = BTreeSet::new();
    for b in 0..a.block_count() {
        let e = a.block(b);
        let len = a.block_len(b);
        assert!(len > 0, "block {b} is empty");
        assert_eq!(e.start, covered, "block {b} leaves a gap or overlaps");
        covered += len;
        assert_eq!(
            e.bit_offset, bit_offset,
            "block {b}: the stream is packed in directory order"
        );
        bit_offset += len * e.omega as u64;
        let distinct: BTreeSet<u32> = input[e.start as usize..(e.start + len) as usize]
            .iter()
            .copied()
            .collect();
        assert!(e.omega <= 8, "the seed's widths are 0..=8");
        assert_eq!(e.omega, index_bits(distinct.len() as u64), "block {b}: ω = ⌈log2 |P|⌉");
        assert!((e.palette as u64) < a.palette_entries);
        offsets.insert(e.palette);
        memory += memory_bits(len, e.omega, c);
        full_palettes += (1u64 << e.omega) * c as u64;
    }
    assert_eq!(covered, n);
    assert_eq!(a.index_bits, bit_offset);
    assert_eq!(a.bits.len() as u64, bit_offset.div_ceil(32));
    assert_eq!(offsets.len() as u64, a.palette_count, "each distinct palette is used");

    // Sizes: the sum of MEMORY() over the blocks counts every palette at 2^ω entries and
    // none as shared; the stored array has the same indices and directory and no more
    // palette bits than that.
    let s = a.stats();
    assert_eq!(s.entries, n);
    assert_eq!(s.lambda, m.len() as u64);
    assert_eq!(s.blocks, a.block_count() as u64);
    assert_eq!(s.bits_directory, s.blocks * DIRECTORY_ENTRY_BITS);
    assert_eq!(s.bits_materials, s.lambda * MATERIAL_BITS);
    assert_eq!(s.bits_palettes, a.palette_entries * c as u64);
    assert_eq!(memory, s.bits_indices + s.bits_directory + full_palettes);
    assert!(s.bits_palettes <= full_palettes);
    assert_eq!(a.size_bits(), s.total_bits());
    assert!(a.size_bytes() * 8 >= a.size_bits() && a.size_bytes() * 8 < a.size_bits() + 3 * 32);
}

fn round_trip(input: &[u32]) -> PaletteArray {
    let a = compress(input).expect("compress");
    check(&a, input);
    assert!(a.decode_all() == input, "decode_all differs");
    for (i, &v) in input.iter().enumerate() {
        assert_eq!(a.get(i as u64), v, "entry {i}");
    }
    assert_eq!(a.try_get(input.len() as u64), None);
    a
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_coherent_arrays_round_trip(
        n in 0usize..20_000,
        seg in 1u64..3000,
        few in 1u64..20,
        alphabet in 1u64..3000,
        run in 1u64..200,
        seed in any::<u64>(),
    ) {
        round_trip(&coherent(n, seg, few, alphabet, run, seed));
    }

    #[test]
    fn random_arrays_round_trip(values in prop::collection::vec(any::<u32>(), 0..3000), modulus in 1u32..1000) {
        round_trip(&values);
        round_trip(&values.iter().map(|v| v % modulus).collect::<Vec<_>>());
    }
}

#[test]
fn all_equal_is_one_zero_bit_block() {
    for n in [1, 2, 128, 129, 130, 100_000] {
        let a = round_trip(&vec![0xff00_00ff; n]);
        assert_eq!(a.block_count(), 1);
        assert_eq!(a.block(0).omega, 0);
        assert_eq!(
            a.stats().total_bits(),
            DIRECTORY_ENTRY_BITS + MATERIAL_BITS,
            "λ = 1: c = 0, no index bits"
        );
    }
}

#[test]
fn alternating_values() {
    let v: Vec<u32> = (0..5000).map(|i| [10, 20][i % 2]).collect();
    let a = round_trip(&v);
    assert_eq!((a.block_count(), a.block(0).omega), (1, 1));
    // Four values cycling: one 2-bit block.
    let v: Vec<u32> = (0..5000).map(|i| (i % 4) as u32).collect();
    let a = round_trip(&v);
    assert_eq!((a.block_count(), a.block(0).omega), (1, 2));
}

#[test]
fn runs_of_few_values() {
    for seed in 1..20 {
        let v = coherent(50_000, 2000, 5, 300, 40, seed);
        let a = round_trip(&v);
        let s = a.stats();
        assert!(s.phase1_blocks > 0, "seed {seed}: phase 1 found nothing");
        assert!(
            s.bits_per_entry() < 32.0,
            "seed {seed}: {} bits/entry",
            s.bits_per_entry()
        );
    }
}

#[test]
fn identical_palettes_are_shared() {
    // {5} … {7} … {5}: three blocks, two palettes.
    let v: Vec<u32> = [5, 7, 5].iter().flat_map(|&x| vec![x; 1000]).collect();
    let a = round_trip(&v);
    assert_eq!(a.block_count(), 3);
    assert_eq!(a.palette_count, 2);
    assert_eq!(a.block(0).palette, a.block(2).palette);
    assert_ne!(a.block(0).palette, a.block(1).palette);

    // {1, 2} in one order, {3}, then {2, 1} in the other: the value set decides.
    let mut v: Vec<u32> = (0..1000).map(|i| [1, 2][i % 2]).collect();
    v.extend([3; 1000]);
    v.extend((0..1000).map(|i| [2, 2, 1][i % 3]));
    let a = round_trip(&v);
    assert_eq!(a.block_count(), 3);
    assert_eq!((a.block(0).omega, a.block(2).omega), (1, 1));
    assert_eq!(a.block(0).palette, a.block(2).palette);
    assert_eq!(a.palette_count, 2);
    assert_eq!(a.palette_entries, 3);
}

#[test]
fn edge_cases() {
    let a = round_trip(&[]);
    assert!(a.is_empty() && a.decode_all().is_empty());
    assert_eq!(a.size_bits(), 0);
    let a = round_trip(&[42]);
    assert_eq!((a.block_count(), a.block(0).omega), (1, 0));
    // λ = 2 in two short runs: one 1-bit block beats two directory entries.
    let a = round_trip(&[1, 1, 2, 2]);
    assert_eq!((a.block_count(), a.block(0).omega), (1, 1));
}

#[test]
#[should_panic(expected = "out of range")]
fn get_past_the_end_panics() {
    compress(&[1, 2, 3]).unwrap().get(3);
}

#[test]
fn many_distinct_values_use_eight_bit_blocks() {
    // λ ≈ 100k: 391 segments of 10 000 entries, each cycling through its own 256 values.
    let mut v = Vec::new();
    for s in 0..391u32 {
        v.extend((0..10_000).map(|i| s * 256 + (i * 97) % 256));
    }
    let a = round_trip(&v);
    let s = a.stats();
    assert_eq!(s.lambda, 391 * 256);
    assert_eq!(s.blocks, 391);
    assert!((0..a.block_count()).all(|b| a.block(b).omega == 8));
    // Then noise over all 100k values: short blocks of every width, still exact.
    let mut rng = Rng(7);
    let noisy: Vec<u32> = (0..200_000).map(|_| rng.below(100_000) as u32).collect();
    let a = round_trip(&noisy);
    println!(
        "100k-value noise: {} blocks, {:.2} bits/entry (c = {})",
        a.block_count(),
        a.stats().bits_per_entry(),
        a.material_bits
    );
}

#[test]
fn options_change_the_partition_not_the_content() {
    let v = coherent(30_000, 1500, 8, 500, 30, 3);
    for (phase1_end, phase2_max) in [(0, 0), (0, 8), (4, 0), (1, 3), (8, 12)] {
        let a = compress_with(&v, &PaletteOptions { phase1_end, phase2_max }).unwrap();
        assert!(a.decode_all() == v, "({phase1_end}, {phase2_max})");
        if phase1_end == 0 {
            assert_eq!(a.phase1_blocks, 0);
        }
    }
}

#[test]
fn ten_million_coherent_entries() {
    let v = coherent(10_000_000, 4000, 4, 4096, 12, 11);
    let t = std::time::Instant::now();
    let a = compress(&v).unwrap();
    let dt = t.elapsed();
    let s = a.stats();
    println!(
        "10M entries: compressed in {:.2} s, λ = {}, {} blocks ({} from phase 1), {} palettes, {:.3} bits/entry",
        dt.as_secs_f64(),
        s.lambda,
        s.blocks,
        s.phase1_blocks,
        s.palettes_unique,
        s.bits_per_entry()
    );
    assert!(a.decode_all() == v);
    let mut rng = Rng(5);
    for _ in 0..100_000 {
        let i = rng.below(v.len() as u64);
        assert_eq!(a.get(i), v[i as usize]);
    }
}

#[test]
fn monument_colors_round_trip() {
    let scene = vastworld::scene::load(&data("vox/monument.vox")).expect("load monument.vox");
    let vastworld::scene::SceneData::Voxels(voxels) = &scene.data else {
        panic!("monument.vox is not a voxel scene");
    };
    let source = vastworld::voxel::VoxSource::new(voxels, None).unwrap();
    let levels = vastworld::voxel::LeafSource::levels(&source);
    let dag = vastworld::dag::build::build(
        &source,
        vastworld::voxel::GridTransform::identity(levels),
        &Default::default(),
    )
    .expect("build");
    let colors = &dag.attributes.colors;
    let a = compress(colors).unwrap();
    check(&a, colors);
    assert!(a.decode_all() == *colors);
    let mut rng = Rng(9);
    for _ in 0..100_000 {
        let i = rng.below(colors.len() as u64);
        assert_eq!(a.get(i), colors[i as usize]);
    }
    let s = a.stats();
    let plain = index_bits(s.lambda) as f64;
    println!(
        "monument colors (L = {levels}): Λ = {}, λ = {}, {} blocks ({} phase 1), {} palettes; \
         {:.3} bits/entry (indices {:.3}, palettes {:.3}, directory {:.3}, materials {:.3}); \
         A24 = 24, Ae+M = {:.3}; rate vs 24-bit A {:.1} %",
        s.entries,
        s.lambda,
        s.blocks,
        s.phase1_blocks,
        s.palettes_unique,
        s.bits_per_entry(),
        s.bits_indices as f64 / s.entries as f64,
        s.bits_palettes as f64 / s.entries as f64,
        s.bits_directory as f64 / s.entries as f64,
        s.bits_materials as f64 / s.entries as f64,
        plain + (s.lambda * 24) as f64 / s.entries as f64,
        100.0 * s.bits_per_entry() / 24.0
    );
}

/// The seed's Fig. 2.3 example, scaled so that the 128-bit directory entries amortize:
/// 7 materials in 4 blocks — B0 one value (ω = 0), B1 two values (ω = 1), B2 four values
/// (ω = 2), B3 the same two values as B1 — giving 3 palettes, one shared by B1 and B3.
#[test]
fn seed_figure_2_3_example() {
    let m = [0x10u32, 0x20, 0x30, 0x40, 0x50, 0x60, 0x70];
    let block =
        |vals: &[u32], n: usize, run: usize| -> Vec<u32> { (0..n).map(|i| vals[(i / run) % vals.len()]).collect() };
    let mut input = block(&m[0..1], 2000, 1);
    input.extend(block(&m[1..3], 2000, 20));
    input.extend(block(&m[3..7], 2000, 20));
    input.extend(block(&m[1..3], 2000, 20));
    let a = round_trip(&input);
    assert_eq!(a.materials, m.to_vec());
    assert_eq!(
        a.block_count(),
        4,
        "{:?}",
        (0..a.block_count()).map(|b| a.block(b)).collect::<Vec<_>>()
    );
    let blocks: Vec<_> = (0..4).map(|b| a.block(b)).collect();
    assert_eq!(blocks.iter().map(|b| b.omega).collect::<Vec<_>>(), vec![0, 1, 2, 1]);
    assert_eq!(
        blocks.iter().map(|b| b.start).collect::<Vec<_>>(),
        vec![0, 2000, 4000, 6000]
    );
    assert_eq!(a.palette_count, 3);
    assert_eq!(blocks[1].palette, blocks[3].palette, "B1 and B3 share their palette");
    assert_ne!(blocks[0].palette, blocks[1].palette);
}
