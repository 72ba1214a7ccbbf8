//! MegaViews on lavapipe (validation on) against the CPU reference: the same pair counts per
//! iteration, the same node maps (every mip level, after the push), the same fused maps —
//! bit for bit; ManyLoDs and brute force likewise; the overflow path gives the same maps. On a
//! device that rounds sqrt or division less exactly than the CPU (Vulkan allows it; GPUs do),
//! GPU against CPU is within tolerances instead; GPU against GPU stays bit for bit.

mod common;

use common::views::{Rng, random_views};
use glam::Vec3;
use vastworld::gpu::testing::gpu_test;
use vastworld::passes::megaviews::gpu_traverse::{GpuOptions, GpuScene, GpuSceneTree, GpuViews, MegaViewsGpu, Method};
use vastworld::passes::megaviews::gpu_view_tree::GpuViewTreeBuilder;
use vastworld::passes::megaviews::paraboloid::map_texels;
use vastworld::passes::megaviews::{
    Fusion, IterationCounts, SceneTree, TraversalOptions, View, ViewTree, Voxel, brute_force, fuse, manylods, megaviews,
};

/// A 2^levels room: floor, two walls, random boxes.
fn scene(rng: &mut Rng, levels: u32) -> SceneTree {
    let n = 1u32 << levels;
    let mut v = Vec::new();
    for a in 0..n {
        for b in 0..n {
            v.push(Voxel {
                pos: [a, 0, b],
                color: Vec3::ONE,
                normal: Vec3::Y,
            });
            v.push(Voxel {
                pos: [a, b, n - 1],
                color: Vec3::X,
                normal: -Vec3::Z,
            });
            if b > n / 3 {
                v.push(Voxel {
                    pos: [0, a, b],
                    color: Vec3::Y,
                    normal: Vec3::X,
                });
            }
        }
    }
    for _ in 0..n * 4 {
        let p = rng.v3(1.0, n as f32 - 1.001);
        v.push(Voxel {
            pos: [p.x as u32, p.y as u32, p.z as u32],
            color: Vec3::Z,
            normal: Vec3::Y,
        });
    }
    SceneTree::from_voxels(levels, &v).unwrap()
}

/// VPL-like views: hemispheres half a voxel off the floor and the far wall, facing away from
/// them (the surface under each is on its horizon plane: only the leaf-box test culls it).
fn surface_views(rng: &mut Rng, count: usize, levels: u32) -> Vec<View> {
    let n = (1u32 << levels) as f32;
    (0..count)
        .map(|i| {
            let p = rng.v3(0.5, n - 0.5);
            let (pos, dir) = if i % 2 == 0 {
                (Vec3::new(p.x, 1.5, p.z), Vec3::Y)
            } else {
                (Vec3::new(p.x, p.y.max(1.5), n - 1.5), -Vec3::Z)
            };
            View {
                pos,
                dir,
                phi: std::f32::consts::FRAC_PI_2,
            }
        })
        .collect()
}

fn tree(views: &[View], levels: u32) -> ViewTree {
    ViewTree::new(views, levels).unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Whether the device rounds sqrt and division as the CPU does (probed; on lavapipe it must).
/// The CPU reference repeats the shaders operation for operation, so there GPU and CPU agree
/// bit for bit. Elsewhere (Vulkan's ULP bounds, used by GPUs) every depth (a sqrt) may be an
/// ULP off and a decision at a threshold can flip.
fn exact(ctx: &vastworld::gpu::GpuContext) -> bool {
    vastworld::passes::selftest::gpu_rounding::bit_exact_device(ctx).expect("rounding probe")
}

/// GPU values against CPU values, `chunk` values per map: bit for bit on an exact device (the
/// first difference named by map and texel); else ≥ 99 % of the texels agree: both empty, or
/// both filled within 1e-5 relative.
fn assert_agree(exact: bool, gpu: &[f32], cpu: &[f32], chunk: usize, what: &str) {
    assert_eq!(gpu.len(), cpu.len(), "{what}: length");
    if exact {
        if let Some(i) = (0..cpu.len()).find(|&i| gpu[i].to_bits() != cpu[i].to_bits()) {
            panic!(
                "{what}: map {} texel {}: GPU {} ≠ CPU {}",
                i / chunk,
                i % chunk,
                gpu[i],
                cpu[i]
            );
        }
        return;
    }
    let agree = |(g, c): (&f32, &f32)| {
        if g.is_finite() != c.is_finite() {
            return false;
        }
        !c.is_finite() || (g - c).abs() <= 1e-5 * c.abs().max(1.0)
    };
    let ok = gpu.iter().zip(cpu).filter(|&p| agree(p)).count();
    assert!(
        ok as f64 >= 0.99 * cpu.len() as f64,
        "{what}: {ok} of {} texels agree",
        cpu.len()
    );
}

/// Pair counts per iteration: equal on an exact device, else the same totals within 1 %.
fn assert_counts_agree(exact: bool, gpu: &[IterationCounts], cpu: &[IterationCounts], what: &str) {
    if exact {
        assert_eq!(gpu, cpu, "{what}: pair counts per iteration");
        return;
    }
    let total = |c: &[IterationCounts]| c.iter().map(|i| i.pairs).sum::<u64>() as f64;
    let (g, c) = (total(gpu), total(cpu));
    assert!(
        (g - c).abs() <= 0.01 * c && gpu.len().abs_diff(cpu.len()) <= 1,
        "{what}: {g} pairs in {} iterations vs {c} in {}",
        gpu.len(),
        cpu.len()
    );
}

#[test]
fn gpu_traversal_equals_cpu_traversal() {
    gpu_test("gpu_traversal_equals_cpu_traversal", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let exact = exact(ctx);
        for (seed, levels, count) in [(1u64, 5u32, 300usize), (2, 6, 1000), (3, 5, 400)] {
            let mut rng = Rng(seed);
            let s = scene(&mut rng, levels);
            let vs = if seed == 3 {
                surface_views(&mut rng, count, levels)
            } else {
                random_views(&mut rng, count, levels)
            };
            let t = tree(&vs, levels);
            let cpu = megaviews(&s, &t, &TraversalOptions::default())?;
            if seed == 3 {
                // With the leaves' boxes, culling ends many more pairs early than with the cells
                // as boxes: the box test is live in this traversal.
                let mut cells = s.clone();
                for n in &mut cells.nodes {
                    (n.lo, n.hi) = n.cell_bounds();
                }
                let loose = megaviews(&cells, &t, &TraversalOptions::default())?;
                let pairs = |r: &vastworld::passes::megaviews::TraversalResult| -> u64 {
                    r.iterations.iter().map(|c| c.pairs).sum()
                };
                // (528,873 vs 768,451 pairs when written.)
                assert!(
                    5 * pairs(&cpu) < 4 * pairs(&loose),
                    "{} vs {}",
                    pairs(&cpu),
                    pairs(&loose)
                );
            }
            let mut gs: GpuScene = GpuSceneTree::upload(ctx, &s)?.into();
            // The whole frame on the GPU: the view hierarchy is built there too.
            let mut gv = GpuViews::build(ctx, &builder, &vs, levels).map_err(|e| anyhow::anyhow!("{e}"))?;
            assert!(gs.reads_texels() && gv.reads_texels());
            // Both read paths of the traversal: texel views, then buffer references (the
            // path of hierarchies beyond maxTexelBufferElements).
            for texels in [true, false] {
                if !texels {
                    gs.read_by_reference();
                    gv.read_by_reference();
                }
                let mut gpu = pass.traverse_and_fuse(ctx, &gs, &gv, &GpuOptions::default(), Method::MegaViews)?;
                assert_counts_agree(exact, &gpu.iterations, &cpu.iterations, &format!("seed {seed}"));
                // Near leaves splat into coarser levels, so the push (which skips maps without
                // such splats) is exercised.
                assert!(
                    cpu.iterations.iter().map(|c| c.multi_pixel).sum::<u64>() > 0,
                    "seed {seed}"
                );
                // Breadth first: one step per level.
                assert_eq!(gpu.steps as usize, gpu.iterations.len());
                let maps = gpu.read_node_maps(ctx, t.nodes.len() as u32)?;
                // The nodes given a map: the same set, or (inexact) ≤ 1 % in one set only.
                let gpu_only = maps.iter().filter(|(n, _)| !cpu.maps.contains_key(n)).count();
                let cpu_only = cpu.maps.len() - (maps.len() - gpu_only);
                if exact {
                    assert_eq!(
                        (gpu_only, cpu_only),
                        (0, 0),
                        "seed {seed}: nodes with a map on one side only"
                    );
                } else {
                    assert!(
                        100 * (gpu_only + cpu_only) <= cpu.maps.len(),
                        "seed {seed}: {gpu_only} GPU-only and {cpu_only} CPU-only maps of {}",
                        cpu.maps.len()
                    );
                }
                // Every level of the maps both allocated, node after node.
                let (mut got, mut want) = (Vec::new(), Vec::new());
                for (node, texels) in &maps {
                    let Some(m) = cpu.maps.get(node) else { continue };
                    let pushed = m.push_down();
                    let l0 = pushed.depth.len();
                    if exact {
                        assert_eq!(
                            bits(&texels[..l0]),
                            bits(&pushed.depth),
                            "seed {seed} node {node}: level 0"
                        );
                        assert_eq!(bits(&texels[l0..]), bits(&m.mips), "seed {seed} node {node}: mips");
                    }
                    got.extend_from_slice(texels);
                    want.extend_from_slice(&pushed.depth);
                    want.extend_from_slice(&m.mips);
                }
                let per_map = got.len() / maps.len().max(1);
                assert_agree(exact, &got, &want, per_map, &format!("seed {seed}: node maps"));
                let fused = gpu.read_fused(ctx)?;
                let want: Vec<f32> = fuse(&t, &cpu, Fusion::SeedHoleFill)
                    .iter()
                    .flat_map(|f| f.map.depth.iter().copied())
                    .collect();
                assert_agree(exact, &fused, &want, 2 * 16 * 16, &format!("seed {seed}: fused maps"));
                let filled = fused.iter().filter(|d| d.is_finite()).count();
                assert!(filled > fused.len() / 4, "{filled} of {}", fused.len());
                println!(
                    "seed {seed} texels {texels}: {} iterations, {} maps, {} pairs",
                    gpu.iterations.len(),
                    maps.len(),
                    gpu.iterations.iter().map(|c| c.pairs).sum::<u64>()
                );
            }
        }
        Ok(())
    });
}

#[test]
fn gpu_baselines_equal_cpu_baselines() {
    gpu_test("gpu_baselines_equal_cpu_baselines", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let mut rng = Rng(3);
        let levels = 5;
        let s = scene(&mut rng, levels);
        let vs = random_views(&mut rng, 200, levels);
        let gs: GpuScene = GpuSceneTree::upload(ctx, &s)?.into();
        let flat = GpuViews::flat(ctx, &vs)?;
        let opts = GpuOptions::default();
        let exact = exact(ctx);
        // Each view's own map as the fusion writes it: pushed, empty outside its frustum.
        let pushed = |maps: &[vastworld::passes::megaviews::DualParaboloidMap]| -> Vec<f32> {
            maps.iter()
                .zip(&vs)
                .flat_map(|(m, v)| vastworld::passes::megaviews::view_map(m, v).unwrap())
                .collect()
        };

        let (cpu_ml, cpu_counts) = manylods(&s, &vs, &TraversalOptions::default())?;
        let mut ml = pass.traverse_and_fuse(ctx, &gs, &flat, &opts, Method::ManyLods)?;
        assert_counts_agree(exact, &ml.iterations, &cpu_counts, "ManyLoDs");
        assert_agree(
            exact,
            &ml.read_fused(ctx)?,
            &pushed(&cpu_ml),
            2 * 16 * 16,
            "ManyLoDs maps",
        );

        let cpu_bf = brute_force(&s, &vs, 16)?;
        let mut bf = pass.brute_force(ctx, &gs, &flat, &opts)?;
        assert_agree(
            exact,
            &bf.read_fused(ctx)?,
            &pushed(&cpu_bf),
            2 * 16 * 16,
            "brute force maps",
        );
        Ok(())
    });
}

/// A queue too small for the frame: the traversal runs levels in chunks, over several
/// submissions, and the maps and the pair counts are the same as breadth first.
#[test]
fn small_queue_runs_levels_in_chunks_with_the_same_maps() {
    gpu_test("small_queue_runs_levels_in_chunks_with_the_same_maps", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let mut rng = Rng(4);
        let levels = 5;
        let s = scene(&mut rng, levels);
        let vs = random_views(&mut rng, 400, levels);
        let t = tree(&vs, levels);
        let gs: GpuScene = GpuSceneTree::upload(ctx, &s)?.into();
        let gv = GpuViews::upload(ctx, &t)?;
        let big = GpuOptions::default();
        let submissions = || ctx.submissions.load(std::sync::atomic::Ordering::Relaxed);
        let s0 = submissions();
        let mut one = pass.traverse_and_fuse(ctx, &gs, &gv, &big, Method::MegaViews)?;
        let one_submissions = submissions() - s0;
        let peak = one.iterations.iter().map(|c| c.pairs).max().unwrap();
        let small = GpuOptions {
            max_queue_bytes: peak / 5 * 32,
            ..big
        };
        let s1 = submissions();
        let mut many = pass.traverse_and_fuse(ctx, &gs, &gv, &small, Method::MegaViews)?;
        let many_submissions = submissions() - s1;
        // More chunks than the frame records at first: `finish` ran the rest in further
        // submissions.
        assert!(
            many_submissions > one_submissions,
            "{many_submissions} submissions vs {one_submissions}"
        );
        // Breadth first: one step per level reached.
        assert_eq!(one.steps as usize, one.iterations.len());
        assert!(many.steps as usize > one.iterations.len() + 2, "{} steps", many.steps);
        assert_eq!(many.iterations, one.iterations);
        assert_eq!(bits(&many.read_fused(ctx)?), bits(&one.read_fused(ctx)?));
        let a = one.read_node_maps(ctx, t.nodes.len() as u32)?;
        let b = many.read_node_maps(ctx, t.nodes.len() as u32)?;
        assert_eq!(a.len(), b.len());
        let sort = |mut v: Vec<(u32, Vec<f32>)>| {
            v.sort_by_key(|x| x.0);
            v.into_iter().map(|(n, m)| (n, bits(&m))).collect::<Vec<_>>()
        };
        assert_eq!(sort(a), sort(b));
        println!(
            "peak level {peak} pairs; {} steps in {many_submissions} submissions with a queue of {} pairs",
            many.steps,
            peak / 5
        );
        // ManyLoDs with more views than the queue holds: level 0 in chunks.
        let flat = GpuViews::flat(ctx, &vs)?;
        let mut ml1 = pass.traverse_and_fuse(ctx, &gs, &flat, &big, Method::ManyLods)?;
        let mut ml2 = pass.traverse_and_fuse(ctx, &gs, &flat, &small, Method::ManyLods)?;
        assert!(ml2.steps > ml1.steps);
        assert_eq!(bits(&ml1.read_fused(ctx)?), bits(&ml2.read_fused(ctx)?));
        assert_eq!(map_texels(16), 682);
        // The smallest queue (64 pairs per stack): no room for the children of a level's
        // pending pairs a few levels down, a clear error rather than dropped pairs.
        let tiny = GpuOptions {
            max_queue_bytes: 64 * 32,
            ..big
        };
        let e = pass
            .traverse_and_fuse(ctx, &gs, &gv, &tiny, Method::MegaViews)
            .err()
            .expect("a 64-pair queue")
            .to_string();
        assert!(e.contains("raise --max-queue-mb"), "{e}");
        Ok(())
    });
}

/// Maps spread over many small pages (the paging that lets a million views exceed one
/// allocation) are the same maps, for MegaViews, ManyLoDs and brute force.
#[test]
fn map_pages_give_the_same_maps() {
    gpu_test("map_pages_give_the_same_maps", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let mut rng = Rng(6);
        let levels = 5;
        let s = scene(&mut rng, levels);
        let vs = random_views(&mut rng, 300, levels);
        let t = tree(&vs, levels);
        let gs: GpuScene = GpuSceneTree::upload(ctx, &s)?.into();
        let gv = GpuViews::upload(ctx, &t)?;
        let flat = GpuViews::flat(ctx, &vs)?;
        let one = GpuOptions::default();
        // Room for 7 maps per page: 4 per page (a power of two).
        let paged = GpuOptions {
            max_map_page_bytes: 7 * 4 * map_texels(16) as u64,
            ..one
        };
        let sort = |mut v: Vec<(u32, Vec<f32>)>| {
            v.sort_by_key(|x| x.0);
            v.into_iter().map(|(n, m)| (n, bits(&m))).collect::<Vec<_>>()
        };
        for method in [Method::MegaViews, Method::ManyLods] {
            let g = if method == Method::MegaViews { &gv } else { &flat };
            let mut a = pass.traverse_and_fuse(ctx, &gs, g, &one, method)?;
            let mut b = pass.traverse_and_fuse(ctx, &gs, g, &paged, method)?;
            assert!(
                b.maps.per_page == 4 && b.maps_used > 3 * 4,
                "{method:?}: {} maps",
                b.maps_used
            );
            if method == Method::MegaViews {
                // The fusion reads as texels the pages the claimed maps fill, up to 8
                // (fuse_texels.comp's bindings), and by address beyond: one page here, more
                // than 8 there.
                assert_eq!((a.maps.views.len(), a.fusion_texel_pages), (1, 1));
                assert!(b.maps_used > 8 * 4, "{} maps", b.maps_used);
                assert_eq!(b.fusion_texel_pages, 0);
                // Claimed maps on 2 to 8 pages: as texels, each map from its page; once with
                // at most 8 pages allocated, once with more (slots are allocated for every
                // view node, most of which claim no map).
                for small in [false, true] {
                    let per_page = match small {
                        false => a.maps_used.div_ceil(2).next_power_of_two(),
                        true => a.maps_used.div_ceil(6).next_power_of_two(),
                    }
                    .min(a.maps.slots.div_ceil(2));
                    let few = GpuOptions {
                        max_map_page_bytes: per_page as u64 * 4 * map_texels(16) as u64,
                        ..one
                    };
                    let mut c = pass.traverse_and_fuse(ctx, &gs, g, &few, method)?;
                    let (pages, used) = (c.maps.views.len(), c.maps_used.div_ceil(c.maps.per_page));
                    let what = format!("{pages} pages of {} maps, {} used", c.maps.per_page, c.maps_used);
                    assert!((2..=8).contains(&used), "{what}");
                    assert_eq!(c.fusion_texel_pages, used, "{what}");
                    if small {
                        assert!(pages > 8, "{what}");
                    }
                    assert_eq!(bits(&a.read_fused(ctx)?), bits(&c.read_fused(ctx)?), "{what}");
                }
            }
            assert_eq!(a.iterations, b.iterations, "{method:?}");
            assert_eq!(bits(&a.read_fused(ctx)?), bits(&b.read_fused(ctx)?), "{method:?}");
            let nodes = if method == Method::MegaViews {
                t.nodes.len()
            } else {
                vs.len()
            } as u32;
            assert_eq!(
                sort(a.read_node_maps(ctx, nodes)?),
                sort(b.read_node_maps(ctx, nodes)?),
                "{method:?}"
            );
        }
        let mut a = pass.brute_force(ctx, &gs, &flat, &one)?;
        let mut b = pass.brute_force(ctx, &gs, &flat, &paged)?;
        assert_eq!(bits(&a.read_fused(ctx)?), bits(&b.read_fused(ctx)?));
        Ok(())
    });
}

#[test]
fn gpu_bad_options_are_errors() {
    gpu_test("gpu_bad_options_are_errors", |ctx| {
        let pass = MegaViewsGpu::new(ctx)?;
        let mut rng = Rng(5);
        let s = scene(&mut rng, 4);
        let vs = random_views(&mut rng, 10, 4);
        let gs: GpuScene = GpuSceneTree::upload(ctx, &s)?.into();
        let gv = GpuViews::upload(ctx, &tree(&vs, 4))?;
        for (opts, what) in [
            (
                GpuOptions {
                    res: 12,
                    ..Default::default()
                },
                "power of two",
            ),
            (
                GpuOptions {
                    pixel: f32::NAN,
                    ..Default::default()
                },
                "pixel threshold",
            ),
            (
                GpuOptions {
                    max_queue_bytes: 100,
                    ..Default::default()
                },
                "at least 64",
            ),
            (
                GpuOptions {
                    max_map_bytes: 4000,
                    ..Default::default()
                },
                "--max-map-mb",
            ),
        ] {
            let e = pass
                .traverse_and_fuse(ctx, &gs, &gv, &opts, Method::MegaViews)
                .err()
                .expect(what)
                .to_string();
            assert!(e.contains(what), "{e}");
        }
        // Lavapipe's loop limit: a 256² map is refused on lavapipe, before any work.
        let big = GpuOptions {
            res: 256,
            ..Default::default()
        };
        let r = pass.traverse_and_fuse(ctx, &gs, &gv, &big, Method::MegaViews);
        if ctx.info().has_loop_limit() {
            let e = r.err().expect("res 256 on lavapipe").to_string();
            assert!(e.contains("256") && e.contains("65,535 loop iterations"), "{e}");
        } else {
            r?;
        }
        Ok(())
    });
}
