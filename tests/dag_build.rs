//! DAG build properties on random sparse grids and random triangle soups, the streaming
//! build against the single-cube build, and the .vwdag loader on hostile files.

mod common;

use std::collections::{BTreeMap, HashMap};

use glam::Vec3;
use proptest::prelude::*;
use vastworld::dag::attr::{pack_color, pack_normal};
use vastworld::dag::build::{BuildOptions, build};
use vastworld::dag::format::{from_bytes, to_bytes};
use vastworld::dag::verify::verify;
use vastworld::dag::{Dag, attr};
use vastworld::scene::{Material, VoxelScene};
use vastworld::voxel::{GridTransform, LeafSource, MeshSource, VoxSource, morton};

fn build_with(source: &dyn LeafSource, grid: GridTransform, sub_levels: u32) -> Dag {
    build(
        source,
        grid,
        &BuildOptions {
            sub_levels,
            batch: 3,
            ..Default::default()
        },
    )
    .expect("build")
}

/// The naive reference: the full SVO (as sets of node codes per level) and the number of
/// distinct subtrees per level found by hashing whole subtree structures.
fn naive_dag_counts(levels: u32, leaves: &[u64]) -> Vec<usize> {
    // Canonical id of each node's subtree, level by level from the bottom.
    let mut ids: BTreeMap<u64, u32> = leaves.iter().map(|&c| (c, 0u32)).collect();
    let mut counts = vec![0; levels as usize];
    for d in (0..levels as usize).rev() {
        let mut groups: BTreeMap<u64, Vec<(u8, u32)>> = BTreeMap::new();
        for (&code, &id) in &ids {
            groups.entry(code >> 3).or_default().push(((code & 7) as u8, id));
        }
        let mut canon: HashMap<Vec<(u8, u32)>, u32> = HashMap::new();
        let mut next = BTreeMap::new();
        for (parent, kids) in groups {
            let n = canon.len() as u32;
            let id = *canon.entry(kids).or_insert(n);
            next.insert(parent, id);
        }
        counts[d] = canon.len();
        ids = next;
    }
    counts
}

/// The naive reference pre-order attribute array of the full SVO (same f32 operations).
fn naive_preorder(levels: u32, leaves: &BTreeMap<u64, (Vec3, Vec3)>) -> (Vec<u32>, Vec<u32>) {
    fn rec(
        levels: u32,
        d: u32,
        code: u64,
        leaves: &BTreeMap<u64, (Vec3, Vec3)>,
        out: &mut Vec<(Vec3, Vec3)>,
    ) -> Option<(Vec3, Vec3)> {
        if d == levels {
            let a = *leaves.get(&code)?;
            out.push(a);
            return Some(a);
        }
        // Is there any leaf below?
        let shift = 3 * (levels - d);
        let lo = code << shift;
        leaves.range(lo..lo + (1u64 << shift)).next()?;
        let slot = out.len();
        out.push((Vec3::ZERO, Vec3::ZERO));
        let kids: Vec<(Vec3, Vec3)> = (0..8)
            .filter_map(|k| rec(levels, d + 1, code * 8 + k, leaves, out))
            .collect();
        let n = kids.len() as f32;
        let color = kids.iter().map(|a| a.0).sum::<Vec3>() / n;
        let normal = kids.iter().map(|a| a.1).sum::<Vec3>().normalize_or(kids[0].1);
        out[slot] = (color, normal);
        Some((color, normal))
    }
    let mut out = Vec::new();
    rec(levels, 0, 0, leaves, &mut out);
    (
        out.iter().map(|a| pack_color(a.0)).collect(),
        out.iter().map(|a| pack_normal(a.1)).collect(),
    )
}

fn all_leaves(source: &dyn LeafSource, sub: u32) -> BTreeMap<u64, (Vec3, Vec3)> {
    let mut m = BTreeMap::new();
    for (cube, items) in source.cubes(sub) {
        let l = source.leaves(cube, sub, &items);
        for (c, a) in l.codes.iter().zip(&l.attrs) {
            m.insert((cube << (3 * sub)) + c, (a.color, a.normal));
        }
    }
    m
}

fn check_against_references(source: &dyn LeafSource, grid: GridTransform, levels: u32) {
    let reference = build_with(source, grid, levels); // one sub-cube: the in-memory build
    let leaves = all_leaves(source, levels);
    // Presence and attributes of every voxel through the DAG.
    let r = verify(&reference, source, levels);
    assert!(r.ok(), "{r:?}");
    let got: Vec<u64> = reference
        .leaves()
        .iter()
        .map(|(p, _)| morton::encode(p[0], p[1], p[2]))
        .collect();
    assert_eq!(got, leaves.keys().copied().collect::<Vec<_>>());
    // DAG node counts = naive subtree hashing.
    let counts: Vec<usize> = reference.nodes.iter().map(|l| l.len()).collect();
    assert_eq!(counts, naive_dag_counts(levels, &got));
    // The DAG expands to the identical SVO: same pre-order attribute array.
    let (colors, normals) = naive_preorder(levels, &leaves);
    assert_eq!(reference.attributes.colors, colors);
    assert_eq!(reference.attributes.normals, normals);
    assert_eq!(reference.svo_node_count() as usize, colors.len());
    // Streaming in smaller sub-cubes gives the byte-identical file.
    let bytes = to_bytes(&reference);
    for sub in 1..levels {
        assert_eq!(to_bytes(&build_with(source, grid, sub)), bytes, "sub_levels {sub}");
    }
    // And the file round-trips.
    assert_eq!(from_bytes(&bytes).unwrap(), reference);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn random_sparse_grids(levels in 2u32..6, points in prop::collection::vec((0u32..64, 0u32..64, 0u32..64, any::<u8>()), 1..300)) {
        let scene = common::random_scenes::voxel_scene(levels, &points);
        let source = VoxSource::new(&scene, None).unwrap();
        check_against_references(&source, GridTransform::identity(levels), levels);
    }

    #[test]
    fn random_triangle_soups(levels in 3u32..6, tris in prop::collection::vec(prop::array::uniform9(-1.0f32..1.0), 1..12)) {
        let s = common::random_scenes::triangle_soup(&tris);
        if let Ok(source) = MeshSource::new(&s, levels) {
            let grid = source.grid;
            check_against_references(&source, grid, levels);
        }
    }
}

#[test]
fn build_is_identical_for_any_thread_count() {
    let pts: Vec<_> = (0..2000u32)
        .map(|i| (i * 7 % 61, i * 13 % 59, i * 29 % 63, (i % 251) as u8))
        .collect();
    let scene = common::random_scenes::voxel_scene(6, &pts);
    let source = VoxSource::new(&scene, None).unwrap();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| to_bytes(&build_with(&source, GridTransform::identity(6), 3)))
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn attributes_of_inner_nodes_are_child_averages() {
    // Two voxels in one 2×2×2 block: the parent is their mean.
    let scene = VoxelScene {
        size: [2, 2, 2],
        voxels: vec![
            ([0, 0, 0], Vec3::new(1.0, 0.0, 0.0)),
            ([1, 1, 1], Vec3::new(0.0, 0.0, 1.0)),
        ],
    };
    let dag = build_with(&VoxSource::new(&scene, None).unwrap(), GridTransform::identity(1), 1);
    assert_eq!(dag.svo_node_count(), 3);
    let root = attr::unpack_color(dag.attributes.colors[0]);
    assert!((root - Vec3::new(0.5, 0.0, 0.5)).abs().max_element() < 0.01, "{root}");
    let leaf = dag.query(1, 1, 1, 1).unwrap();
    assert_eq!(leaf.index, 2);
    assert!(dag.query(1, 0, 0, 1).is_none());
    assert!(dag.query(2, 0, 0, 1).is_none(), "out of range");
}

fn sample_dag() -> Dag {
    let pts: Vec<_> = (0..400u32)
        .map(|i| (i * 7 % 31, i * 13 % 29, i * 3 % 30, (i % 251) as u8))
        .collect();
    let scene = common::random_scenes::voxel_scene(5, &pts);
    build_with(&VoxSource::new(&scene, None).unwrap(), GridTransform::identity(5), 3)
}

#[test]
fn truncated_files_are_errors() {
    let bytes = to_bytes(&sample_dag());
    for cut in (0..bytes.len()).step_by(7).chain([bytes.len() - 1]) {
        assert!(from_bytes(&bytes[..cut]).is_err(), "cut at {cut} accepted");
    }
}

#[test]
fn corrupted_sections_are_errors() {
    let bytes = to_bytes(&sample_dag());
    // Flip one byte in every 8-byte word of the file: the header, table or a section's
    // checksum must catch it.
    for at in (0..bytes.len()).step_by(8) {
        let mut b = bytes.clone();
        b[at] ^= 0x5a;
        assert!(from_bytes(&b).is_err(), "flip at {at} accepted");
    }
    let mut b = bytes.clone();
    b[0] = b'X';
    assert!(from_bytes(&b).unwrap_err().contains("magic"));
    let mut b = bytes.clone();
    b[8] = 99;
    assert!(from_bytes(&b).unwrap_err().contains("version"));
}

#[test]
fn hostile_contents_with_valid_checksums_are_errors() {
    let dag = sample_dag();
    let bytes = to_bytes(&dag);
    assert!(
        from_bytes(&common::patch_section(&bytes, 1, |_| {})).is_ok(),
        "patching itself is sound"
    );
    // Levels out of range.
    let e = from_bytes(&common::patch_section(&bytes, 1, |s| s[0] = 18)).unwrap_err();
    assert!(e.contains("levels"), "{e}");
    // Absurd node count at level 1 (declared, not present).
    let e = from_bytes(&common::patch_section(&bytes, 3, |s| {
        let at = 8 + 8 + 8 + 8; // level 0: n, c, masks (1 → 8), first (4 → 8)
        let c0 = u64::from_le_bytes(s[8..16].try_into().unwrap()) as usize;
        let l1 = at + (4 * c0).next_multiple_of(8) + 8 * c0;
        s[l1..l1 + 8].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    }))
    .unwrap_err();
    assert!(e.contains("NODES"), "{e}");
    // A child pointer out of range.
    let e = from_bytes(&common::patch_section(&bytes, 3, |s| {
        s[32..36].copy_from_slice(&1_000_000u32.to_le_bytes());
    }))
    .unwrap_err();
    assert!(e.contains("points to node"), "{e}");
    // An offset that does not match the subtree sizes.
    let e = from_bytes(&common::patch_section(&bytes, 3, |s| {
        let c0 = u64::from_le_bytes(s[8..16].try_into().unwrap()) as usize;
        let off = 32 + (4 * c0).next_multiple_of(8);
        s[off] ^= 1;
    }))
    .unwrap_err();
    assert!(e.contains("offset"), "{e}");
    // An empty childmask.
    let e = from_bytes(&common::patch_section(&bytes, 3, |s| s[16] = 0)).unwrap_err();
    assert!(e.contains("childmask") || e.contains("children"), "{e}");
    // Attribute array of the wrong length.
    let e = from_bytes(&common::patch_section(&bytes, 4, |s| s.truncate(s.len() - 4))).unwrap_err();
    assert!(e.contains("COLORS"), "{e}");
    // Per-level SVO counts that the DAG does not have (the leaf count, which META repeats,
    // left alone).
    let e = from_bytes(&common::patch_section(&bytes, 2, |s| s[8] ^= 1)).unwrap_err();
    assert!(e.contains("SVO_COUNTS") && e.contains("the DAG has"), "{e}");
    // A missing section.
    let e = from_bytes(&common::patch_section(&bytes, 5, |s| s.clear())).unwrap_err();
    assert!(e.contains("NORMALS"), "{e}");
}

#[test]
fn saved_files_load_and_failed_saves_keep_old_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.vwdag");
    let dag = sample_dag();
    vastworld::dag::format::save(&dag, &p).unwrap();
    assert_eq!(vastworld::dag::format::load(&p).unwrap(), dag);
    std::fs::write(dir.path().join("empty.vwdag"), b"").unwrap();
    assert!(vastworld::dag::format::load(&dir.path().join("empty.vwdag")).is_err());
    // Saving into a missing directory fails without touching anything.
    assert!(vastworld::dag::format::save(&dag, &dir.path().join("no/such/dir/x.vwdag")).is_err());
}

/// A brief in-CI mutation fuzz of the loader (the cargo-fuzz target in fuzz/ runs longer):
/// random byte flips, insertions, deletions and splices of a valid file never panic.
#[test]
fn mutation_fuzz_of_the_loader() {
    let bytes = to_bytes(&sample_dag());
    let mut rng = 0x1234_5678_9abc_def0u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut loaded = 0;
    for _ in 0..3000 {
        let mut b = bytes.clone();
        for _ in 0..1 + next() % 4 {
            let at = (next() % b.len() as u64) as usize;
            match next() % 4 {
                0 => b[at] = next() as u8,
                1 => b.insert(at, next() as u8),
                2 => {
                    b.remove(at);
                }
                _ => {
                    let len = (next() % 64) as usize;
                    let from = (next() % b.len() as u64) as usize;
                    let chunk: Vec<u8> = b[from..(from + len).min(b.len())].to_vec();
                    b.splice(at..at, chunk);
                }
            }
            if b.is_empty() {
                break;
            }
        }
        if b != bytes && from_bytes(&b).is_ok() {
            loaded += 1;
        }
    }
    // Checksums make accepting a mutated file practically impossible.
    assert!(loaded < 5, "{loaded} mutated files were accepted");
}

#[test]
fn spilled_streaming_save_is_byte_identical_to_the_in_memory_file() {
    use vastworld::dag::build::build_parts;
    let pts: Vec<_> = (0..3000u32)
        .map(|i| (i * 7 % 61, i * 13 % 59, i * 29 % 63, (i % 251) as u8))
        .collect();
    let scene = common::random_scenes::voxel_scene(6, &pts);
    let source = VoxSource::new(&scene, None).unwrap();
    let mem = to_bytes(&build_with(&source, GridTransform::identity(6), 3));
    let dir = tempfile::tempdir().unwrap();
    let opts = BuildOptions {
        sub_levels: 3,
        batch: 3,
        spill_dir: Some(dir.path().to_path_buf()),
        ..Default::default()
    };
    let path = dir.path().join("s.vwdag");
    build_parts(&source, GridTransform::identity(6), &opts)
        .unwrap()
        .save(&path)
        .unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), mem);
}

/// The streaming build (sub-cubes of 2^6) writes the byte-identical file of the
/// single-cube (in-memory) build for a mesh at L = 10, and verifies voxel by voxel.
#[test]
fn streaming_equals_in_memory_for_a_mesh_at_level_10() {
    let scene = vastworld::mesh::Mesh::demo().to_scene();
    let source = MeshSource::new(&scene, 10).unwrap();
    let grid = source.grid;
    let streamed = build_with(&source, grid, 6);
    let whole = build_with(&source, grid, 10);
    assert!(streamed.voxel_count() > 100_000, "{}", streamed.voxel_count());
    assert_eq!(to_bytes(&streamed), to_bytes(&whole));
    let r = verify(&streamed, &source, 7);
    assert!(r.ok(), "{r:?}");
}

/// Every generated .vox scene: the DAG holds exactly the file's distinct XYZI voxels (the
/// importer checks those against the file), each with its palette color.
#[test]
fn vox_fixture_builds_hold_every_voxel_with_its_palette_color() {
    let dir = common::vox_fixtures::dir();
    vox_builds_hold_every_voxel(common::vox_fixtures::NAMES.iter().map(|n| dir.join(n)).collect());
}

/// The same on the 8 real .vox scenes of the benchmarks' data set (`$VASTWORLD_DATA/vox`).
#[test]
#[ignore = "reads the benchmarks' data set: VASTWORLD_DATA=… cargo test --test dag_build -- --ignored"]
fn vox_data_set_builds_hold_every_voxel_with_its_palette_color() {
    let dir = common::bench_data("vox");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "vox"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 8, "expected the 8 .vox files of the data set");
    vox_builds_hold_every_voxel(files);
}

fn vox_builds_hold_every_voxel(files: Vec<std::path::PathBuf>) {
    for f in files {
        let scene = vastworld::scene::load(&f).unwrap();
        let vastworld::scene::SceneData::Voxels(v) = scene.data else {
            panic!("{} is not voxels", f.display())
        };
        let source = VoxSource::new(&v, None).unwrap();
        let levels = source.levels();
        let dag = build_with(&source, GridTransform::identity(levels), 8.min(levels));
        assert_eq!(dag.voxel_count(), v.voxels.len() as u64, "{}", f.display());
        for &(p, color) in v.voxels.iter().step_by(97) {
            let hit = dag.query(p[0], p[1], p[2], levels).expect("voxel present");
            let (c, _) = dag.attributes_at(hit.index).unwrap();
            assert_eq!(c, pack_color(color), "{} voxel {p:?}", f.display());
        }
        let r = verify(&dag, &source, 6);
        assert!(r.ok(), "{}: {r:?}", f.display());
    }
}

/// v2 files: every geometry encoding × palette on/off round-trips to the identical DAG;
/// version-1 files (plain sections) still load; corrupted compressed sections with valid
/// checksums are named errors.
#[test]
fn encoded_files_round_trip_and_reject_corruption() {
    use vastworld::dag::encode::EncodeOptions;
    use vastworld::dag::format::{FileEncoding, from_bytes_encoded, to_bytes_with};
    let dag = sample_dag();
    for bits in [0u32, 1, 2, 4, 8, 16, 31] {
        for palette in [false, true] {
            let enc = FileEncoding {
                geometry: Some(EncodeOptions::from_bits(bits)),
                palette,
            };
            let bytes = to_bytes_with(&dag, enc).unwrap();
            let (back, got) = from_bytes_encoded(&bytes).unwrap();
            assert_eq!(back, dag, "encoding {enc:?}");
            assert_eq!(got, enc);
        }
    }
    // A v1 file is the plain layout with version 1.
    let mut v1 = to_bytes(&dag);
    v1[8..12].copy_from_slice(&1u32.to_le_bytes());
    assert_eq!(from_bytes(&v1).unwrap(), dag);
    let mut v3 = to_bytes(&dag);
    v3[8..12].copy_from_slice(&3u32.to_le_bytes());
    assert!(from_bytes(&v3).unwrap_err().contains("version 3"));

    let enc = FileEncoding {
        geometry: Some(EncodeOptions::all()),
        palette: true,
    };
    let bytes = to_bytes_with(&dag, enc).unwrap();
    // Every word of the GEOMETRY, COLORS_PALETTE and NORMALS_PALETTE sections flipped in
    // turn with the checksums fixed: never a panic. Structure flips in GEOMETRY are mostly
    // caught by the decoder and the offset checks; a flipped material or index word in a
    // palette section can be a different valid array, which only the checksum catches
    // (the palette unit tests cover the structural cases by name).
    for kind in [7u32, 8, 9] {
        let mut errors = 0;
        let mut n = 0;
        for word in 0.. {
            let mut in_range = true;
            let patched = common::patch_section(&bytes, kind, |s| {
                if word * 4 + 4 > s.len() {
                    in_range = false;
                } else {
                    s[word * 4] ^= 0x35;
                }
            });
            if !in_range {
                break;
            }
            n += 1;
            if from_bytes(&patched).is_err() {
                errors += 1;
            }
        }
        assert!(n > 0);
        if kind == 7 {
            assert!(errors > n / 2, "GEOMETRY: only {errors} of {n} corruptions caught");
        }
    }
    // Specific hostile cases name what is wrong.
    let e = from_bytes(&common::patch_section(&bytes, 7, |s| s.truncate(6))).unwrap_err();
    assert!(e.contains("GEOMETRY"), "{e}");
    // Byte-packed levels under a flag word that claims another encoding: the ray caster
    // takes its strides from the flags, so the loader refuses records that disagree.
    for flags in [0u32, 1, 16, EncodeOptions::all().bits() & !8] {
        let e = from_bytes(&common::patch_section(&bytes, 7, |s| {
            s[16..20].copy_from_slice(&flags.to_le_bytes())
        }))
        .unwrap_err();
        assert!(e.contains("encoding options"), "flags {flags}: {e}");
    }
    let e = from_bytes(&common::patch_section(&bytes, 8, |s| s.truncate(s.len() - 4))).unwrap_err();
    assert!(e.contains("COLORS_PALETTE"), "{e}");
}

/// The optional 8-bit reflectance attribute: averaged like colors, stored only when some
/// voxel reflects, and round-tripped through plain and palette-compressed files.
#[test]
fn reflectance_attribute_round_trips() {
    use vastworld::dag::format::{FileEncoding, from_bytes_encoded, to_bytes_with};
    let mut scene = vastworld::mesh::Mesh::demo().to_scene();
    let shiny = Material {
        reflectance: 0.6,
        ..Default::default()
    };
    scene.materials.push(shiny);
    // The second half of the triangles reflect.
    let n = scene.triangle_material.len();
    for m in &mut scene.triangle_material[n / 2..] {
        *m = 1;
    }
    let src = MeshSource::new(&scene, 6).unwrap();
    let dag = build_with(&src, src.grid, 4);
    let r = &dag.attributes.reflectance;
    assert_eq!(r.len() as u64, dag.svo_node_count());
    assert!(r.contains(&153) && r.contains(&0), "pure voxels of both kinds");
    assert!(
        r.iter().any(|&v| v > 0 && v < 153),
        "mixed voxels and inner nodes average"
    );
    for palette in [false, true] {
        let enc = FileEncoding {
            geometry: None,
            palette,
        };
        let (back, _) = from_bytes_encoded(&to_bytes_with(&dag, enc).unwrap()).unwrap();
        assert_eq!(back, dag);
    }
    // A scene without reflective materials stores no reflectance.
    let plain = vastworld::mesh::Mesh::demo().to_scene();
    let src = MeshSource::new(&plain, 5).unwrap();
    assert!(build_with(&src, src.grid, 5).attributes.reflectance.is_empty());
}
