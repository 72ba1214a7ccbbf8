//! The geometry encodings of seed §2.4.4 on random sparse grids and on monument.vox: every
//! option combination decodes to the in-memory DAG, generic queries and rays agree with the
//! DAG's own, sizes shrink with every option added, and the size tables (printed with
//! `--nocapture`).

mod common;

use std::collections::{BTreeMap, HashMap};

use glam::Vec3;
use proptest::prelude::*;
use vastworld::dag::build::{BuildOptions, build};
use vastworld::dag::encode::*;
use vastworld::dag::{Dag, query, trace};
use vastworld::scene::VoxelScene;
use vastworld::voxel::{GridTransform, LeafSource, VoxSource, morton};

fn voxel_scene(levels: u32, points: &[(u32, u32, u32, u8)], colors: bool) -> VoxelScene {
    let side = 1u32 << levels;
    let mut map = BTreeMap::new();
    for &(x, y, z, c) in points {
        let c = if colors { c } else { 7 };
        let color = Vec3::new(c as f32 / 255.0, (255 - c) as f32 / 255.0, (c / 2) as f32 / 255.0);
        map.insert([x % side, y % side, z % side], color);
    }
    // Pin the extent so min_levels = levels.
    let pin = if colors {
        Vec3::ONE
    } else {
        Vec3::new(7.0 / 255.0, 248.0 / 255.0, 3.0 / 255.0)
    };
    map.entry([side - 1, 0, 0]).or_insert(pin);
    VoxelScene {
        size: [side; 3],
        voxels: map.into_iter().collect(),
    }
}

fn build_scene(scene: &VoxelScene) -> Dag {
    let source = VoxSource::new(scene, None).unwrap();
    let levels = source.levels();
    let opts = BuildOptions {
        sub_levels: 8.min(levels),
        ..Default::default()
    };
    build(&source, GridTransform::identity(levels), &opts).expect("build")
}

fn monument() -> Dag {
    let f = common::data("vox/monument.vox");
    let scene = vastworld::scene::load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    let vastworld::scene::SceneData::Voxels(v) = scene.data else {
        panic!("monument.vox is not voxels")
    };
    build_scene(&v)
}

/// Every node's children through every option combination; returns the 32 sizes.
fn check_decoding(dag: &Dag, query_stride: usize) -> Vec<u64> {
    let leaves = dag.leaves();
    let mut sizes = Vec::new();
    for bits in 0..32 {
        let opts = EncodeOptions::from_bits(bits);
        let (e, addr) = encode_mapped(dag, opts).unwrap();
        assert_eq!(e.options, opts);
        // The arrays alone reproduce the encoding (a shader gets nothing else).
        let back = EncodedDag::from_parts(e.header.clone(), e.words.clone()).unwrap();
        let total: u64 = e.level_sizes.iter().map(|s| s.total()).sum();
        assert_eq!(e.size_bytes(), total + 4 * e.header.len() as u64, "{opts:?}");
        for d in 0..dag.levels {
            let a = &addr[d as usize];
            assert_eq!(back.node_addresses(d), *a, "level {d} {opts:?}");
            assert_eq!(back.node_count(d) as usize, a.len());
            for (id, &at) in a.iter().enumerate() {
                if opts.bits() & 0b11110 == 0 {
                    assert_eq!(at % 4, 0, "plain nodes are word-aligned");
                }
                for k in 0..8 {
                    let want = dag.child(d, id as u32, k).map(|(c, o)| {
                        let c = if c == LEAF {
                            LEAF
                        } else {
                            addr[d as usize + 1][c as usize]
                        };
                        (c, o)
                    });
                    assert_eq!(back.child(d, at, k), want, "level {d} node {id} child {k} {opts:?}");
                }
            }
        }
        // Queries at every level along the leaves, and at empty places.
        for (p, _) in leaves.iter().step_by(query_stride) {
            for level in 0..=dag.levels {
                let s = dag.levels - level;
                let q = [p[0] >> s, p[1] >> s, p[2] >> s];
                check_query(dag, &back, &addr, q, level);
                check_query(dag, &back, &addr, [q[0] ^ 1, q[1], q[2]], level);
                check_query(dag, &back, &addr, [q[0], q[1] ^ 1, q[2] ^ 1], level);
            }
        }
        check_query(dag, &back, &addr, [0, 0, 1 << dag.levels], dag.levels);
        sizes.push(e.size_bytes());
    }
    check_monotone(&sizes);
    sizes
}

fn check_query(dag: &Dag, e: &EncodedDag, addr: &[Vec<u32>], [x, y, z]: [u32; 3], level: u32) {
    let want = dag.query(x, y, z, level);
    let got = query::query(e, x, y, z, level);
    let map = |h: vastworld::dag::query::NodeHit| {
        let node = if h.level == dag.levels {
            LEAF
        } else {
            addr[h.level as usize][h.node as usize]
        };
        vastworld::dag::query::NodeHit { node, ..h }
    };
    assert_eq!(got, want.map(map), "({x}, {y}, {z}) at {level}");
}

/// Adding options never grows the encoding (the seed's premise, for every pair S ⊆ T).
fn check_monotone(sizes: &[u64]) {
    for s in 0..32usize {
        for t in 0..32usize {
            if s & t == s {
                assert!(
                    sizes[t] <= sizes[s],
                    "{:?} ({}) > {:?} ({})",
                    EncodeOptions::from_bits(t as u32),
                    sizes[t],
                    EncodeOptions::from_bits(s as u32),
                    sizes[s]
                );
            }
        }
    }
}

/// The naive colored-DAG reference: the full SVO per level from the leaves and `Dag::query`
/// (a path independent of `cdag_stats`' walk), hashed by (children, color).
fn naive_cdag_nodes(dag: &Dag) -> Vec<u64> {
    let levels = dag.levels;
    let color = |code: u64, level: u32| {
        let [x, y, z] = morton::decode(code);
        let h = dag.query(x, y, z, level).expect("present");
        dag.attributes.colors[h.index as usize]
    };
    let codes: Vec<u64> = dag
        .leaves()
        .iter()
        .map(|(p, _)| morton::encode(p[0], p[1], p[2]))
        .collect();
    let mut ids: BTreeMap<u64, u32> = codes.iter().map(|&c| (c, color(c, levels))).collect();
    let mut counts = vec![0u64; levels as usize + 1];
    counts[levels as usize] = ids.values().collect::<std::collections::BTreeSet<_>>().len() as u64;
    for d in (0..levels).rev() {
        let mut groups: BTreeMap<u64, Vec<(u8, u32)>> = BTreeMap::new();
        for (&code, &id) in &ids {
            groups.entry(code >> 3).or_default().push(((code & 7) as u8, id));
        }
        let mut canon: HashMap<(Vec<(u8, u32)>, u32), u32> = HashMap::new();
        let mut next = BTreeMap::new();
        for (parent, kids) in groups {
            let n = canon.len() as u32;
            let id = *canon.entry((kids, color(parent, d))).or_insert(n);
            next.insert(parent, id);
        }
        counts[d as usize] = canon.len() as u64;
        ids = next;
    }
    counts
}

fn check_cdag(dag: &Dag) {
    let s = cdag_stats(dag, &CdagOptions::default()).unwrap();
    assert_eq!(s.nodes, naive_cdag_nodes(dag));
    // Colors only split nodes: never fewer than the geometry DAG's.
    for (d, l) in dag.nodes.iter().enumerate() {
        assert!(s.nodes[d] >= l.len() as u64);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn random_sparse_grids(levels in 1u32..7, points in prop::collection::vec((0u32..64, 0u32..64, 0u32..64, any::<u8>()), 1..400)) {
        let dag = build_scene(&voxel_scene(levels, &points, true));
        check_decoding(&dag, 1);
        check_cdag(&dag);
    }

    #[test]
    fn uniform_color_cdag_is_the_dag(levels in 1u32..6, points in prop::collection::vec((0u32..32, 0u32..32, 0u32..32, any::<u8>()), 1..200)) {
        let dag = build_scene(&voxel_scene(levels, &points, false));
        let s = cdag_stats(&dag, &CdagOptions::default()).unwrap();
        let mut want: Vec<u64> = dag.nodes.iter().map(|l| l.len() as u64).collect();
        want.push(1);
        prop_assert_eq!(s.nodes, want);
    }
}

/// Dense clusters and repeated patterns: long entropy tables (2- and 3-byte indices).
#[test]
fn structured_grid() {
    let mut pts = Vec::new();
    for i in 0..20000u32 {
        let (x, y, z) = (i * 7 % 127, i * 13 % 119, i * 29 % 125);
        pts.push((x, y, z, (i % 7) as u8));
        if i % 3 == 0 {
            pts.push((x / 8 * 8, y / 8 * 8, z / 8 * 8 + 1, 3));
        }
    }
    let dag = build_scene(&voxel_scene(7, &pts, true));
    check_decoding(&dag, 5);
    check_cdag(&dag);
}

#[test]
fn generic_rays_match_the_reference_caster() {
    let pts: Vec<_> = (0..3000u32)
        .map(|i| (i * 7 % 61, i * 13 % 59, i * 29 % 63, (i % 251) as u8))
        .collect();
    let dag = build_scene(&voxel_scene(6, &pts, true));
    let side = 64.0f32;
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    let rays: Vec<(Vec3, Vec3)> = (0..2000)
        .map(|_| {
            let o = Vec3::new(next(), next(), next()) * side * 3.0 - Vec3::splat(side);
            let target = Vec3::new(next(), next(), next()) * side;
            (o, (target - o).normalize())
        })
        .collect();
    for bits in [0, 1, 8, 16, 31] {
        let (e, addr) = encode_mapped(&dag, EncodeOptions::from_bits(bits)).unwrap();
        let mut hits = 0;
        for &(o, d) in &rays {
            for lod in [0.0, 1.0] {
                let want = dag.trace(o, d, 0.01, lod);
                let got = trace::trace(&e, o, d, 0.01, lod);
                let want = want.map(|mut h| {
                    if h.node.level < dag.levels {
                        h.node.node = addr[h.node.level as usize][h.node.node as usize];
                    }
                    h
                });
                assert_eq!(got, want);
                hits += got.is_some() as u32;
            }
        }
        assert!(hits > 100, "{hits} hits");
    }
}

fn mb(b: u64) -> f64 {
    b as f64 / (1u64 << 20) as f64
}

#[test]
fn monument_encodings_and_tables() {
    let dag = monument();
    let sizes = check_decoding(&dag, 53);
    let rows = table_2_3(&dag).unwrap();
    let plain = rows[0].1;
    println!(
        "monument: L = {}, {} DAG nodes, Λ = {}, {} voxels",
        dag.levels,
        dag.dag_node_count(),
        dag.svo_node_count(),
        dag.voxel_count()
    );
    println!(
        "Table 2.3 (monument)\n{:<22}{:>12}{:>10}{:>8}",
        "", "bytes", "MiB", "rate"
    );
    for (name, b) in &rows {
        println!(
            "{name:<22}{b:>12}{:>10.3}{:>7.1}%",
            mb(*b),
            100.0 * *b as f64 / plain as f64
        );
    }
    let names: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "Uncompressed",
            "Implicit offset",
            "Offset compression",
            "Pointer compression",
            "8-bit childmask",
            "Pointer entropy",
            "Combined"
        ]
    );
    for (i, b) in [0, 1, 2, 4, 8, 16, 31].into_iter().enumerate() {
        assert_eq!(rows[i].1, sizes[b]);
    }
    // Every single compression helps on a real scene, the combination most.
    for r in &rows[1..] {
        assert!(r.1 < plain, "{} does not compress", r.0);
    }
    assert!(rows.iter().all(|r| rows[6].1 <= r.1));

    let all = encode(&dag, EncodeOptions::all()).unwrap();
    println!("Combined, per level: nodes, mask, offset, pointer, table, padding bytes; header words");
    for (d, s) in all.level_sizes.iter().enumerate() {
        let r = &all.header[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS];
        println!(
            "  {d:>2}: {:>7} {:>7} {:>7} {:>8} {:>6} {}   offset {} B, pointers {}",
            s.nodes,
            s.mask_bytes,
            s.offset_bytes,
            s.pointer_bytes,
            s.table_bytes,
            s.padding_bytes,
            r[F_OFFSET_BYTES],
            match r[F_POINTER_MODE] {
                POINTERS_NONE => "leaves".to_string(),
                POINTERS_ENTROPY => format!("entropy ({} entries)", r[F_TABLE_LEN]),
                w => format!("{w} B"),
            }
        );
    }

    let t = table_2_1_sizes(&dag, 24).unwrap();
    println!(
        "Table 2.1 (monument, 24-bit colors): DAG nodes {}, DAG {} B, with offsets {} B, Λ {}, λ {}, A {} B, Ae+M {} B, PC {:?}",
        t.dag_nodes,
        t.dag_bytes,
        t.with_offsets_bytes,
        t.svo_nodes,
        t.distinct_colors,
        t.attribute_bytes,
        t.material_bytes,
        t.palette_bytes
    );
    assert_eq!(t.with_offsets_bytes, plain);
    let p = encode(&dag, EncodeOptions::plain()).unwrap();
    let geometry: u64 = p.level_sizes.iter().map(|s| s.mask_bytes + s.pointer_bytes).sum();
    assert_eq!(t.dag_bytes, geometry, "the original DAG = plain without offsets");
    assert!(t.material_bytes < t.attribute_bytes);

    for bits in [24, 12] {
        let c = comparison_sizes(
            &dag,
            &CdagOptions {
                attr_bits: bits,
                ..Default::default()
            },
        )
        .unwrap();
        println!(
            "Table 2.4 geometry ({bits}-bit colors): SVO {} nodes {} B; PSVO {} B; CDAG {} nodes {} B; ours {} nodes {} B",
            c.svo_nodes,
            c.svo_bytes,
            c.psvo_bytes,
            c.cdag.node_count(),
            c.cdag.bytes,
            c.dag_nodes,
            c.geometry_bytes
        );
        assert!(c.psvo_bytes < c.svo_bytes);
        assert!(c.cdag.node_count() <= c.svo_nodes);
    }
    let limited = cdag_stats(
        &dag,
        &CdagOptions {
            max_svo_nodes: 1000,
            ..Default::default()
        },
    );
    assert!(matches!(limited, Err(EncodeError::TooLarge { .. })));
}

/// A synthetic forest (every level many nodes, valid sizes and offsets) large enough for
/// every entropy type: > 2^14 table entries, and pointers left absolute.
#[test]
fn synthetic_forest_uses_every_entropy_type() {
    use vastworld::dag::{Attributes, DagLevel};
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move |n: u64| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng % n
    };
    let counts = [50_000usize, 20_000, 255];
    let mut nodes: Vec<DagLevel> = Vec::new();
    // Lowest level: every mask once; subtree size 1 + leaves.
    nodes.push(DagLevel {
        masks: (1..=255u8).collect(),
        first: vec![0; 255],
        children: vec![],
        offsets: vec![],
        sizes: (1..=255u8).map(|m| 1 + m.count_ones() as u64).collect(),
    });
    for d in (0..2).rev() {
        let below = &nodes[0];
        let mut l = DagLevel::default();
        for _ in 0..counts[d] {
            let mask = 1 + next(255) as u8;
            l.masks.push(mask);
            l.first.push(l.children.len() as u32);
            let mut off = 1;
            for _ in 0..mask.count_ones() {
                // Level 1: a skewed (squared) draw, as in real scenes; level 0: uniform, so
                // most of its ~10 uses per child pay off even a 3-byte index.
                let r = next(counts[d + 1] as u64);
                let c = if d == 1 { r * r / counts[d + 1] as u64 } else { r } as u32;
                l.children.push(c);
                l.offsets.push(off);
                off += below.sizes[c as usize];
            }
            l.sizes.push(off);
        }
        nodes.insert(0, l);
    }
    let dag = Dag {
        levels: 3,
        grid: GridTransform::identity(3),
        nodes,
        attributes: Attributes::default(),
        svo_counts: vec![],
        build_info: "{}".into(),
    };
    check_decoding(&dag, 1);
    let e = encode(&dag, EncodeOptions::from_bits(16)).unwrap();
    let used: std::collections::BTreeSet<u32> = dag.nodes[0].children.iter().copied().collect();
    let r = &e.header[HEADER_WORDS..][..LEVEL_WORDS];
    assert_eq!(r[F_POINTER_MODE], POINTERS_ENTROPY);
    assert!(
        r[F_TABLE_LEN] > 1 << 14,
        "{} entries: no 22-bit indices",
        r[F_TABLE_LEN]
    );
    assert!((r[F_TABLE_LEN] as usize) < used.len(), "no absolute pointers");
}

/// Table 2.3 for every generated .vox scene and for the monument scaled one level deeper:
/// sizes never grow when an option is added. `--nocapture` prints the numbers.
#[test]
fn vox_tables() {
    let dir = common::vox_fixtures::dir();
    let mut runs: Vec<(std::path::PathBuf, Option<u32>)> = common::vox_fixtures::NAMES
        .iter()
        .map(|n| (dir.join(n), None))
        .collect();
    runs.push((dir.join("monument.vox"), Some(8)));
    vox_table_rows(runs);
}

/// The same on every real .vox scene of the benchmarks' data set (`$VASTWORLD_DATA/vox`).
#[test]
#[ignore = "reads the benchmarks' data set: VASTWORLD_DATA=… cargo test --test encode -- --ignored"]
fn vox_tables_of_the_data_set() {
    let dir = common::bench_data("vox");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).collect();
    files.retain(|p| p.extension().is_some_and(|x| x == "vox"));
    files.sort();
    vox_table_rows(files.into_iter().map(|f| (f, None)).collect());
}

/// The same at benchmark size: the monument with every voxel scaled to 4³ and 8³ leaves
/// (L = 9, 10; deeper trees as in the seed's 64K³ scenes). Ignored because it takes
/// minutes in the test profile; run `cargo test --release --test encode -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark-size; run with --release -- --ignored"]
fn vox_tables_deep() {
    let dir = common::vox_fixtures::dir();
    vox_table_rows([9, 10].map(|l| (dir.join("monument.vox"), Some(l))).to_vec());
}

fn vox_table_rows(runs: Vec<(std::path::PathBuf, Option<u32>)>) {
    println!("scene L nodes Λ | plain implicit offsets pointers mask8 entropy combined (bytes) | combined/plain");
    for (f, levels) in runs {
        let vastworld::scene::SceneData::Voxels(v) = vastworld::scene::load(&f).unwrap().data else {
            panic!("{} is not voxels", f.display())
        };
        let source = VoxSource::new(&v, levels).unwrap();
        let levels = source.levels();
        let opts = BuildOptions {
            sub_levels: 8.min(levels),
            ..Default::default()
        };
        let dag = build(&source, GridTransform::identity(levels), &opts).expect("build");
        let rows = table_2_3(&dag).unwrap();
        let sizes: Vec<String> = rows.iter().map(|r| r.1.to_string()).collect();
        println!(
            "{} {levels} {} {} | {} | {:.1}%",
            f.file_stem().unwrap().to_string_lossy(),
            dag.dag_node_count(),
            dag.svo_node_count(),
            sizes.join(" "),
            100.0 * rows[6].1 as f64 / rows[0].1 as f64
        );
        let sizes: Vec<u64> = (0..32)
            .map(|b| encode(&dag, EncodeOptions::from_bits(b)).unwrap().size_bytes())
            .collect();
        check_monotone(&sizes);
    }
}
