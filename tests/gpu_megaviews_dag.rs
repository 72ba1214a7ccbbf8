//! MegaViews over the DAG itself (no expanded scene hierarchy) on lavapipe, validation on:
//! the same pair counts per iteration, node maps (every mip level) and fused maps as the
//! expanded hierarchy's GPU traversal, bit for bit (GPU against GPU: both make the same
//! decisions in the same arithmetic), and as the CPU reference of the DAG traversal; with
//! random views and VPL-like hemispheres, on scenes with much sharing (a Menger sponge, an
//! instanced motif) and little (a room with random voxels), in two geometry encodings, both
//! read paths, chunked levels, the baselines, and a 2^13 grid (a view tree of coarser leaves).

mod common;

use common::views::{Rng, random_views};

use glam::Vec3;
use vastworld::dag::Dag;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::GpuContext;
use vastworld::gpu::testing::gpu_test;
use vastworld::passes::megaviews::gpu_traverse::{
    GpuFrame, GpuOptions, GpuScene, GpuSceneDag, GpuSceneTree, GpuViews, MegaViewsGpu, Method,
};
use vastworld::passes::megaviews::gpu_view_tree::GpuViewTreeBuilder;
use vastworld::passes::megaviews::{DagScene, SceneTree, TraversalOptions, View, ViewTree, megaviews};
use vastworld::voxel::{GridTransform, VoxSource};

fn dag_of(levels: u32, cells: impl IntoIterator<Item = [u32; 3]>) -> Dag {
    let side = 1u32 << levels;
    let mut map = std::collections::BTreeMap::new();
    for c in cells {
        map.insert(c, Vec3::new(c[0] as f32 / side as f32, 0.5, 0.25));
    }
    let scene = vastworld::scene::VoxelScene {
        size: [side; 3],
        voxels: map.into_iter().collect(),
    };
    let src = VoxSource::new(&scene, None).unwrap();
    vastworld::dag::build::build(&src, GridTransform::identity(levels), &Default::default()).unwrap()
}

/// A room (floor, two walls) with random voxels: little sharing.
fn room(rng: &mut Rng, levels: u32) -> Dag {
    let n = 1u32 << levels;
    let mut c = Vec::new();
    for a in 0..n {
        for b in 0..n {
            c.push([a, 0, b]);
            c.push([a, b, n - 1]);
            if b > n / 3 {
                c.push([0, a, b]);
            }
        }
    }
    for _ in 0..n * 4 {
        let p = rng.v3(1.0, n as f32 - 1.001);
        c.push([p.x as u32, p.y as u32, p.z as u32]);
    }
    dag_of(levels, c)
}

/// A motif repeated every 4 cells: one DAG node per level above it.
fn instanced(levels: u32) -> Dag {
    let n = 1u32 << levels;
    let motif = [[0, 0, 0], [1, 2, 3], [3, 3, 0], [2, 1, 1]];
    let mut c = Vec::new();
    for x in (0..n).step_by(4) {
        for z in (0..n).step_by(4) {
            c.extend(motif.iter().map(|m| [x + m[0], m[1], z + m[2]]));
        }
    }
    dag_of(levels, c)
}

/// Hemispheres above the floor, facing up (VPL-like).
fn floor_views(rng: &mut Rng, count: usize, levels: u32) -> Vec<View> {
    let n = (1u32 << levels) as f32;
    (0..count)
        .map(|_| {
            let p = rng.v3(0.5, n - 0.5);
            View {
                pos: Vec3::new(p.x, 1.5, p.z),
                dir: Vec3::Y,
                phi: std::f32::consts::FRAC_PI_2,
            }
        })
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Each view node's map bits, by view node.
type NodeMaps = Vec<(u32, Vec<u32>)>;

/// Node maps (sorted by view node) and fused maps of a frame.
fn maps(ctx: &GpuContext, f: &mut GpuFrame, nodes: u32) -> anyhow::Result<(NodeMaps, Vec<u32>)> {
    let mut m: Vec<(u32, Vec<u32>)> = f
        .read_node_maps(ctx, nodes)?
        .into_iter()
        .map(|(n, t)| (n, bits(&t)))
        .collect();
    m.sort_by_key(|x| x.0);
    Ok((m, bits(&f.read_fused(ctx)?)))
}

fn exact(ctx: &GpuContext) -> bool {
    vastworld::passes::selftest::gpu_rounding::bit_exact_device(ctx).expect("rounding probe")
}

#[test]
fn the_dag_traversal_on_the_gpu_equals_the_expanded_one_and_the_cpu() {
    gpu_test(
        "the_dag_traversal_on_the_gpu_equals_the_expanded_one_and_the_cpu",
        |ctx| {
            let pass = MegaViewsGpu::new(ctx)?;
            let builder = GpuViewTreeBuilder::new(ctx)?;
            let exact = exact(ctx);
            let mut rng = Rng(17);
            let menger = common::vox_dag("menger.vox");
            let scenes: Vec<(&str, Dag)> = vec![
                ("room", room(&mut rng, 5)),
                ("menger", menger),
                ("instanced", instanced(5)),
            ];
            for (name, dag) in &scenes {
                let levels = dag.levels;
                let tree = SceneTree::from_dag(dag)?;
                let dag_scene = DagScene::new(dag)?;
                println!(
                    "{name}: L = {levels}, {} DAG nodes for {} SVO nodes",
                    dag.dag_node_count(),
                    tree.nodes.len()
                );
                let expanded: GpuScene = GpuSceneTree::upload(ctx, &tree)?.into();
                for (kind, vs) in [
                    ("random", random_views(&mut rng, 300, levels)),
                    ("floor", floor_views(&mut rng, 200, levels)),
                ] {
                    let what = format!("{name} {kind}");
                    let t = ViewTree::new(&vs, levels)?;
                    let gv = GpuViews::build(ctx, &builder, &vs, levels).map_err(|e| anyhow::anyhow!("{e}"))?;
                    let opts = GpuOptions::default();
                    let mut want = pass.traverse_and_fuse(ctx, &expanded, &gv, &opts, Method::MegaViews)?;
                    let (want_nodes, want_fused) = maps(ctx, &mut want, t.nodes.len() as u32)?;
                    assert!(want_fused.iter().any(|&b| b != f32::INFINITY.to_bits()), "{what}");
                    let cpu = megaviews(&dag_scene, &t, &TraversalOptions::default())?;
                    for options in [EncodeOptions::all(), EncodeOptions::plain()] {
                        let mut gs: GpuScene = GpuSceneDag::upload(ctx, dag, options, false)?.into();
                        assert!(gs.reads_texels());
                        assert!(
                            gs.bytes() < expanded.bytes(),
                            "{what}: DAG scene {} bytes, expanded {}",
                            gs.bytes(),
                            expanded.bytes()
                        );
                        for texels in [true, false] {
                            if !texels {
                                gs.read_by_reference();
                            }
                            let mut got = pass.traverse_and_fuse(ctx, &gs, &gv, &opts, Method::MegaViews)?;
                            assert_eq!(got.iterations, want.iterations, "{what} {options:?} texels {texels}");
                            let (nodes, fused) = maps(ctx, &mut got, t.nodes.len() as u32)?;
                            assert_eq!(nodes, want_nodes, "{what}: node maps");
                            assert_eq!(fused, want_fused, "{what}: fused maps");
                            if exact {
                                assert_eq!(got.iterations, cpu.iterations, "{what}: GPU against the CPU reference");
                            }
                        }
                    }
                }
            }
            Ok(())
        },
    );
}

#[test]
fn the_dag_baselines_and_chunked_levels_equal_the_expanded_ones() {
    gpu_test("the_dag_baselines_and_chunked_levels_equal_the_expanded_ones", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let mut rng = Rng(23);
        let dag = room(&mut rng, 5);
        let vs = random_views(&mut rng, 150, 5);
        let expanded: GpuScene = GpuSceneTree::upload(ctx, &SceneTree::from_dag(&dag)?)?.into();
        let gs: GpuScene = GpuSceneDag::upload(ctx, &dag, EncodeOptions::all(), true)?.into();
        let flat = GpuViews::flat(ctx, &vs)?;
        let opts = GpuOptions::default();
        let mut a = pass.traverse_and_fuse(ctx, &expanded, &flat, &opts, Method::ManyLods)?;
        let mut b = pass.traverse_and_fuse(ctx, &gs, &flat, &opts, Method::ManyLods)?;
        assert_eq!(a.iterations, b.iterations, "ManyLoDs");
        assert_eq!(bits(&a.read_fused(ctx)?), bits(&b.read_fused(ctx)?), "ManyLoDs maps");
        let mut a = pass.brute_force(ctx, &expanded, &flat, &opts)?;
        let mut b = pass.brute_force(ctx, &gs, &flat, &opts)?;
        assert_eq!(bits(&a.read_fused(ctx)?), bits(&b.read_fused(ctx)?), "brute force maps");
        // A DAG scene uploaded without its leaves refuses brute force.
        let no_leaves: GpuScene = GpuSceneDag::upload(ctx, &dag, EncodeOptions::all(), false)?.into();
        let e = pass.brute_force(ctx, &no_leaves, &flat, &opts).err().expect("refused");
        assert!(e.to_string().contains("leaves"), "{e}");
        // A queue too small for a level: chunks, the same maps (2^17 B of queue, 48 B a pair).
        let gv = GpuViews::build(ctx, &builder, &vs, 5).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut big = pass.traverse_and_fuse(ctx, &gs, &gv, &opts, Method::MegaViews)?;
        let small = GpuOptions {
            max_queue_bytes: 1 << 17,
            ..opts
        };
        let mut chunked = pass.traverse_and_fuse(ctx, &gs, &gv, &small, Method::MegaViews)?;
        assert!(chunked.steps > big.steps, "{} steps vs {}", chunked.steps, big.steps);
        assert_eq!(chunked.iterations, big.iterations);
        assert_eq!(bits(&chunked.read_fused(ctx)?), bits(&big.read_fused(ctx)?));
        Ok(())
    });
}

/// Past 11 levels: a 2^13 grid (the expanded hierarchy refuses it), its view tree 11 deep
/// with leaf cells of 4 units; GPU against the CPU reference of the DAG traversal.
#[test]
fn a_thirteen_level_dag_scene_matches_the_cpu_reference() {
    gpu_test("a_thirteen_level_dag_scene_matches_the_cpu_reference", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let mut rng = Rng(31);
        // A floor of 64×64 voxels in one corner of 8192³, and scattered voxels.
        let mut cells: Vec<[u32; 3]> = (0..64).flat_map(|x| (0..64).map(move |z| [x * 3, 2, z * 3])).collect();
        for _ in 0..300 {
            let p = rng.v3(0.0, 200.0);
            cells.push([p.x as u32, p.y as u32 + 3, p.z as u32]);
        }
        let dag = dag_of(13, cells);
        assert!(SceneTree::from_dag(&dag).is_err());
        let vs: Vec<View> = random_views(&mut rng, 200, 8)
            .into_iter()
            .map(|v| View {
                pos: v.pos.min(Vec3::splat(250.0)),
                ..v
            })
            .collect();
        let t = ViewTree::new(&vs, 13)?;
        assert_eq!(t.depth, 11);
        let scene = DagScene::new(&dag)?;
        let cpu = megaviews(&scene, &t, &TraversalOptions::default())?;
        let gs: GpuScene = GpuSceneDag::upload(ctx, &dag, EncodeOptions::all(), false)?.into();
        let gv = GpuViews::build(ctx, &builder, &vs, 13).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut gpu = pass.traverse_and_fuse(ctx, &gs, &gv, &GpuOptions::default(), Method::MegaViews)?;
        let rendered: u64 = cpu.iterations.iter().map(|c| c.rendered).sum();
        assert!(rendered > 1000, "{rendered}");
        if exact(ctx) {
            assert_eq!(gpu.iterations, cpu.iterations);
            let want: Vec<u32> =
                vastworld::passes::megaviews::fuse(&t, &cpu, vastworld::passes::megaviews::Fusion::SeedHoleFill)
                    .iter()
                    .flat_map(|f| bits(&f.map.depth))
                    .collect();
            assert_eq!(bits(&gpu.read_fused(ctx)?), want);
        }
        Ok(())
    });
}
