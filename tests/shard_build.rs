//! Sharded builds: shards + merge write the one-machine build's file byte for byte (random
//! sparse grids and triangle soups, every generated .vox, Sponza at L = 9; N = 1, 2, 7, 64),
//! and the merge refuses part sets that are not one complete, intact build.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use proptest::prelude::*;
use vastworld::dag::build::{BuildOptions, build_parts};
use vastworld::dag::shard::{PartSet, ShardSpec, build_shard, shard_ranges};
use vastworld::voxel::{GridTransform, LeafSource, MeshSource, VoxSource};

const COUNTS: [u32; 4] = [1, 2, 7, 64];

fn opts(sub_levels: u32, spill: Option<&Path>) -> BuildOptions {
    BuildOptions {
        sub_levels,
        batch: 3,
        spill_dir: spill.map(Path::to_path_buf),
        info: r#"{"test":1}"#.into(),
        ..Default::default()
    }
}

/// The file of the one-machine build, and of shards + merge for every count in COUNTS.
fn check_sharded_equals_whole(source: &dyn LeafSource, grid: GridTransform, sub_levels: u32) {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.vwdag");
    match build_parts(source, grid, &opts(sub_levels, None)) {
        Ok(b) => b.save(&whole).unwrap(),
        Err(e) => panic!("one-machine build: {e}"),
    }
    let want = std::fs::read(&whole).unwrap();
    let cubes = source.cubes(sub_levels.clamp(1, source.levels()));
    for count in COUNTS {
        let mut parts = Vec::new();
        // Shards in reverse order: the order they run in does not matter.
        for index in (0..count).rev() {
            let p = dir.path().join(format!("p{count}_{index}.vwpart"));
            // Half the shards spill to disk, half keep their attributes in memory.
            let spill = (index % 2 == 0).then(|| dir.path());
            build_shard(
                source,
                grid,
                &opts(sub_levels, spill),
                ShardSpec { index, count },
                &cubes,
                &p,
            )
            .unwrap();
            parts.push(p);
        }
        let set = PartSet::open(&parts, true).unwrap();
        let merged = dir.path().join(format!("m{count}.vwdag"));
        set.merge(false, &Default::default()).unwrap().save(&merged).unwrap();
        assert!(
            std::fs::read(&merged).unwrap() == want,
            "{count} shards: the merged file differs from the one-machine build"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]

    #[test]
    fn random_sparse_grids(levels in 3u32..7, sub in 1u32..4, points in prop::collection::vec((0u32..64, 0u32..64, 0u32..64, any::<u8>()), 1..400)) {
        let scene = common::random_scenes::voxel_scene(levels, &points);
        let source = VoxSource::new(&scene, None).unwrap();
        check_sharded_equals_whole(&source, GridTransform::identity(levels), sub);
    }

    #[test]
    fn random_triangle_soups(levels in 4u32..7, sub in 1u32..4, tris in prop::collection::vec(prop::array::uniform9(-1.0f32..1.0), 1..12)) {
        let s = common::random_scenes::triangle_soup(&tris);
        if let Ok(source) = MeshSource::new(&s, levels) {
            let grid = source.grid;
            check_sharded_equals_whole(&source, grid, sub);
        }
    }
}

/// Shard ranges tile the sub-cubes in order, whatever the count (more shards than
/// sub-cubes leaves some empty).
#[test]
fn shard_ranges_tile_the_sub_cubes() {
    let cubes: Vec<(u64, Vec<usize>)> = (0..50u64).map(|c| (c * 3, vec![0; (c % 7) as usize])).collect();
    for count in [1, 2, 3, 7, 50, 64, 200] {
        let r = shard_ranges(&cubes, count);
        assert_eq!(r.len(), count as usize);
        assert_eq!(r[0].start, 0);
        assert_eq!(r.last().unwrap().end, cubes.len());
        for w in r.windows(2) {
            assert_eq!(w[0].end, w[1].start, "{count}: {r:?}");
        }
        if count <= 7 {
            assert!(r.iter().all(|r| !r.is_empty()), "{count}: {r:?}");
        }
    }
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vastworld"))
        .args(args)
        .output()
        .expect("run vastworld")
}

fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Builds `input` with `extra` options on one machine and as `count` shards + merge
/// (the CLI: quantization, palette and geometry encodings included); returns the parts.
fn cli_sharded_equals_whole(
    dir: &Path,
    input: &Path,
    extra: &[&str],
    merge_extra: &[&str],
    count: u32,
) -> Vec<PathBuf> {
    let i = input.to_str().unwrap();
    let whole = dir.join("whole.vwdag");
    let mut a = vec!["build", i, "-o", whole.to_str().unwrap()];
    a.extend_from_slice(extra);
    a.extend_from_slice(merge_extra);
    let o = run(&a);
    assert!(o.status.success(), "{}", text(&o));
    let mut parts = Vec::new();
    for index in 0..count {
        let p = dir.join(format!("part_{index}.vwpart"));
        let spec = format!("{index}/{count}");
        let mut a = vec!["build", i, "--shard", &spec, "-o", p.to_str().unwrap()];
        a.extend_from_slice(extra);
        let o = run(&a);
        assert!(o.status.success(), "{}", text(&o));
        parts.push(p);
    }
    let merged = dir.join("merged.vwdag");
    let mut a = vec!["merge", "-o", merged.to_str().unwrap()];
    a.extend(parts.iter().map(|p| p.to_str().unwrap()));
    a.extend_from_slice(merge_extra);
    let o = run(&a);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        std::fs::read(&merged).unwrap() == std::fs::read(&whole).unwrap(),
        "{} {extra:?} {merge_extra:?}, {count} shards: the merged file differs",
        input.display()
    );
    parts
}

#[test]
fn every_vox_fixture_sharded_equals_whole() {
    let dir = tempfile::tempdir().unwrap();
    for (k, name) in common::vox_fixtures::NAMES.iter().enumerate() {
        let count = COUNTS[k % COUNTS.len()];
        let merge: &[&str] = if k % 2 == 0 {
            &["--palette"]
        } else {
            &["--geometry", "plain"]
        };
        cli_sharded_equals_whole(
            dir.path(),
            &common::data(&format!("vox/{name}")),
            &["--sub-levels", "3"],
            merge,
            count,
        );
    }
}

#[test]
fn sponza_at_level_9_sharded_equals_whole() {
    let dir = tempfile::tempdir().unwrap();
    let sponza = common::data("mesh/Sponza_LowPoly.gltf");
    for (count, merge) in [(7u32, &["--palette"][..]), (2, &[][..])] {
        cli_sharded_equals_whole(
            dir.path(),
            &sponza,
            &["--levels", "9", "--sub-levels", "5", "--color-bits", "10"],
            merge,
            count,
        );
    }
}

#[test]
fn merge_refuses_incomplete_foreign_duplicate_and_damaged_parts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let vox = common::data("vox/teapot.vox");
    let parts = cli_sharded_equals_whole(d, &vox, &["--sub-levels", "3"], &[], 3);
    let out = d.join("out.vwdag");
    std::fs::write(&out, b"keep me").unwrap();
    let p: Vec<&str> = parts.iter().map(|p| p.to_str().unwrap()).collect();
    let merge = |list: &[&str], want: &str| {
        let mut a = vec!["merge", "-o", out.to_str().unwrap()];
        a.extend_from_slice(list);
        let o = run(&a);
        let t = text(&o);
        assert!(
            !o.status.success() && t.contains(want),
            "{list:?}: wanted `{want}` in: {t}"
        );
        assert_eq!(std::fs::read(&out).unwrap(), b"keep me", "{list:?} touched the output");
    };
    merge(&[p[0], p[2]], "incomplete: 1 of 3 shards missing (1/3)");
    merge(&[p[0], p[1], p[1], p[2]], "shard 1/3 is given twice");
    // A part of the same input built with other options.
    let other = d.join("other.vwpart");
    let o = run(&[
        "build",
        vox.to_str().unwrap(),
        "--sub-levels",
        "3",
        "--color-bits",
        "10",
        "--shard",
        "1/3",
        "-o",
        other.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    merge(&[p[0], other.to_str().unwrap(), p[2]], "not from the same build");
    merge(&[p[0], other.to_str().unwrap(), p[2]], "color_bits 10 vs 12");
    // Another shard count.
    let four = d.join("four.vwpart");
    let o = run(&[
        "build",
        vox.to_str().unwrap(),
        "--sub-levels",
        "3",
        "--shard",
        "1/4",
        "-o",
        four.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    merge(&[p[0], four.to_str().unwrap(), p[2]], "shard count 4 vs 3");
    // Truncated (a killed shard would leave no part at all: parts are renamed into place).
    let bytes = std::fs::read(&parts[1]).unwrap();
    let cut = d.join("cut.vwpart");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    merge(&[p[0], cut.to_str().unwrap(), p[2]], "truncated");
    // One flipped byte in the attribute arrays.
    let mut flipped = bytes.clone();
    let part = vastworld::dag::part::Part::open(&parts[1], true).unwrap();
    let colors = part.section("colors").unwrap().clone();
    flipped[colors.offset as usize + colors.bytes as usize / 2] ^= 0x10;
    let bad = d.join("bad.vwpart");
    std::fs::write(&bad, &flipped).unwrap();
    merge(&[p[0], bad.to_str().unwrap(), p[2]], "section colors fails its CRC");
    let junk = d.join("junk.vwpart");
    std::fs::write(&junk, b"hello").unwrap();
    merge(&[p[0], junk.to_str().unwrap(), p[2]], "not a vastworld part file");
    // Shard options that belong to the merge, and bad shard specs.
    for (extra, want) in [
        (vec!["--shard", "3/3"], "shards are numbered 0..3"),
        (vec!["--shard", "1"], "expected i/N"),
        (vec!["--shard", "0/3", "--palette"], "give them to `vastworld merge`"),
    ] {
        let mut a = vec!["build", vox.to_str().unwrap(), "-o", out.to_str().unwrap()];
        a.extend_from_slice(&extra);
        let o = run(&a);
        assert!(
            !o.status.success() && text(&o).contains(want),
            "{extra:?}: {}",
            text(&o)
        );
        assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    }
}

#[test]
fn limits_too_small_are_refused_before_the_build_with_the_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.vwdag");
    let vox = common::data("vox/teapot.vox");
    let v = vox.to_str().unwrap();
    let o = run(&["build", v, "-o", out.to_str().unwrap(), "--max-disk-gb", "0.00001"]);
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("needs about") && t.contains("--max-disk-gb 0.00001"),
        "{t}"
    );
    assert!(!t.contains("voxelize"), "refused after starting: {t}");
    let o = run(&["build", v, "-o", out.to_str().unwrap(), "--max-memory-gb", "0.001"]);
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("GB of memory") && t.contains("--max-memory-gb 0.001"),
        "{t}"
    );
    let o = run(&["build", v, "-o", out.to_str().unwrap(), "--max-disk-gb=-1"]);
    assert!(
        !o.status.success() && text(&o).contains("positive number of GB"),
        "{}",
        text(&o)
    );
    assert!(!out.exists());
    // Generous limits build, and the summary records the estimate next to what happened.
    let summary = dir.path().join("s.json");
    let o = run(&[
        "build",
        v,
        "-o",
        out.to_str().unwrap(),
        "--max-disk-gb",
        "1",
        "--max-memory-gb",
        "8",
        "--summary",
        summary.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    let (est, voxels) = (j["estimate"]["voxels"].as_u64().unwrap(), j["voxels"].as_u64().unwrap());
    assert!(est >= voxels, "the .vox estimate is exact or above: {est} < {voxels}");
    assert!(
        j["peak_rss"].as_u64().unwrap() > 0 && j["seconds"].as_f64().unwrap() > 0.0,
        "{j}"
    );
}
