//! The MegaViews view hierarchy built on the GPU (lavapipe, validation on) against the CPU
//! `ViewTree::new`, bit for bit: every node field, the sorted views, order, leaf_of and the
//! node count; and the exact sqrt / reciprocal the GPU build uses.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::Vec3;
use vastworld::gpu::testing::gpu_test;
use vastworld::gpu::{Buffer, ComputePipeline, GpuContext, MemoryLocation, Specialization, shaders, vk};
use vastworld::passes::megaviews::gpu_view_tree::{
    GpuView, GpuViewNode, GpuViewTree, GpuViewTreeBuilder, ViewUploadError, gpu_views, max_nodes, read_back,
    read_level_base, upload_views,
};
use vastworld::passes::megaviews::{MegaViewsError, View, ViewTree};

/// xorshift64.
struct Rng(u64);
impl Rng {
    fn u(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// In [0, 1).
    fn f(&mut self) -> f32 {
        (self.u() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn v3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.f(), self.f(), self.f()) * (hi - lo) + lo
    }
}

const PHIS: [f32; 3] = [PI, FRAC_PI_2, 0.6];

fn views_in(rng: &mut Rng, n: usize, lo: f32, hi: f32) -> Vec<View> {
    (0..n)
        .map(|i| View {
            pos: rng.v3(lo, hi),
            dir: rng.v3(-1.0, 1.0) + Vec3::X * 0.01,
            phi: PHIS[i % 3],
        })
        .collect()
}

/// The test view sets at `levels`: (name, views).
fn cases(levels: u32, seed: u64) -> Vec<(String, Vec<View>)> {
    let size = (1u32 << levels) as f32;
    let top = size * 0.99999;
    let mut rng = Rng(seed);
    let mut out = vec![];
    out.push((format!("uniform 1000 @{levels}"), views_in(&mut rng, 1000, 0.0, top)));
    out.push((format!("single @{levels}"), views_in(&mut rng, 1, 0.0, top)));
    // Not a power of two, just above one sort block, with duplicated positions and views.
    let mut dup = views_in(&mut rng, 389, 0.0, top);
    for i in 0..124 {
        let mut v = dup[i * 3];
        v.phi = PHIS[(i + 1) % 3];
        v.dir = rng.v3(-1.0, 1.0) + Vec3::Z * 0.02;
        dup.push(v);
    }
    dup.extend_from_within(10..20);
    out.push((format!("duplicates 523 @{levels}"), dup));
    // All views in one leaf cell.
    let cell = (rng.v3(0.0, size - 1.0)).floor();
    out.push((
        format!("one cell 300 @{levels}"),
        views_in(&mut rng, 300, 0.0, 0.9999)
            .into_iter()
            .map(|v| View { pos: cell + v.pos, ..v })
            .collect(),
    ));
    // A cluster with opposite directions (degenerate cones: normal +X, cos θ = −1) and
    // axis-aligned directions with exact zeros.
    let c = Vec3::splat(size * 0.5);
    let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    out.push((
        format!("opposite 97 @{levels}"),
        (0..97)
            .map(|i| View {
                pos: (c + rng.v3(-2.5, 2.5)).clamp(Vec3::ZERO, Vec3::splat(top)),
                dir: axes[i % 6] * (1.0 + i as f32),
                phi: PHIS[i % 3],
            })
            .collect(),
    ));
    // Dense: many views per leaf near a corner, and a large non-power-of-two set.
    out.push((
        format!("corner 2047 @{levels}"),
        views_in(&mut rng, 2047, 0.0, 3.0_f32.min(top)),
    ));
    out.push((format!("uniform 4096 @{levels}"), views_in(&mut rng, 4096, 0.0, top)));
    out.push((format!("uniform 3001 @{levels}"), views_in(&mut rng, 3001, 0.0, top)));
    out
}

/// Per level node counts of a CPU tree as a level_base array.
fn cpu_level_base(t: &ViewTree, levels: u32) -> Vec<u32> {
    let mut base = vec![0u32; levels as usize + 2];
    for n in &t.nodes {
        base[n.level as usize + 1] += 1;
    }
    for l in 1..base.len() {
        base[l] += base[l - 1];
    }
    base
}

fn check_equal(name: &str, cpu: &ViewTree, gpu: &ViewTree, gpu_base: &[u32], levels: u32) -> anyhow::Result<()> {
    let want_base = cpu_level_base(cpu, levels);
    anyhow::ensure!(
        gpu_base == want_base,
        "{name}: level_base {gpu_base:?} != CPU {want_base:?}"
    );
    anyhow::ensure!(gpu.nodes.len() == cpu.nodes.len(), "{name}: node count");
    for (i, (g, c)) in gpu.nodes.iter().zip(&cpu.nodes).enumerate() {
        let (g, c) = (GpuViewNode::from(g), GpuViewNode::from(c));
        anyhow::ensure!(
            bytemuck::bytes_of(&g) == bytemuck::bytes_of(&c),
            "{name}: node {i} differs\n GPU {g:?}\n CPU {c:?}"
        );
    }
    anyhow::ensure!(gpu.order == cpu.order, "{name}: order differs");
    anyhow::ensure!(gpu.rank == cpu.rank, "{name}: rank differs");
    anyhow::ensure!(gpu.leaf_of == cpu.leaf_of, "{name}: leaf_of differs");
    for (i, (g, c)) in gpu.views.iter().zip(&cpu.views).enumerate() {
        let (g, c) = (GpuView::from(g), GpuView::from(c));
        anyhow::ensure!(
            bytemuck::bytes_of(&g) == bytemuck::bytes_of(&c),
            "{name}: sorted view {i} differs"
        );
    }
    anyhow::ensure!(gpu.depth == cpu.depth);
    Ok(())
}

#[test]
fn gpu_view_tree_equals_cpu_bit_for_bit() {
    gpu_test("gpu_view_tree_equals_cpu_bit_for_bit", |ctx| {
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let mut nodes_checked = 0;
        for (levels, seed) in [(4, 1), (5, 2), (6, 3), (7, 4), (8, 5)] {
            // One tree per level count, reused by every case (as every frame reuses it).
            let mut tree = builder.alloc(ctx, 4096, levels)?;
            assert_eq!(tree.max_nodes as u64, max_nodes(4096, levels));
            for (name, views) in cases(levels, seed) {
                let cpu = ViewTree::new(&views, levels)?;
                let _buf = builder.build(ctx, &tree, &views)?;
                let gpu = read_back(ctx, &mut tree, views.len() as u32)?;
                let base = read_level_base(ctx, &mut tree)?;
                check_equal(&name, &cpu, &gpu, &base, levels)?;
                nodes_checked += cpu.nodes.len();
                // The degenerate cone case exercises the +X fallback.
                if name.starts_with("opposite") {
                    anyhow::ensure!(cpu.nodes[0].cos_theta == -1.0 && cpu.nodes[0].normal == Vec3::X);
                }
            }
        }
        println!("{nodes_checked} view nodes identical");
        Ok(())
    });
}

/// Two builds recorded into one command buffer (a frame that rebuilds): the second wins.
#[test]
fn gpu_view_tree_rebuilds_in_one_command_buffer() {
    gpu_test("gpu_view_tree_rebuilds_in_one_command_buffer", |ctx| {
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let levels = 6;
        let mut tree = builder.alloc(ctx, 2000, levels)?;
        let mut rng = Rng(77);
        let a = views_in(&mut rng, 2000, 0.0, 63.9);
        let b = views_in(&mut rng, 555, 10.0, 30.0);
        let (ba, bb) = (upload_views(ctx, &a, levels)?, upload_views(ctx, &b, levels)?);
        let recorded = ctx.one_shot(|cmd| {
            let ra = builder.record(ctx, cmd, &tree, &ba, a.len() as u32)?;
            let rb = builder.record(ctx, cmd, &tree, &bb, b.len() as u32)?;
            Ok((ra, rb))
        })?;
        drop(recorded);
        let gpu = read_back(ctx, &mut tree, b.len() as u32)?;
        let base = read_level_base(ctx, &mut tree)?;
        check_equal("rebuild", &ViewTree::new(&b, levels)?, &gpu, &base, levels)?;
        Ok(())
    });
}

#[test]
fn bad_views_are_caught_before_upload() {
    gpu_test("bad_views_are_caught_before_upload", |ctx| {
        let ok = View::omni(Vec3::ONE);
        let cases: Vec<(Vec<View>, u32, MegaViewsError)> = vec![
            (vec![], 4, MegaViewsError::NoViews),
            (vec![ok], 0, MegaViewsError::BadViewLevels(0)),
            (vec![ok], 12, MegaViewsError::BadViewLevels(12)),
            (
                vec![ok, View::omni(Vec3::new(1.0, f32::INFINITY, 1.0))],
                4,
                MegaViewsError::NonFinite {
                    index: 1,
                    what: "position",
                },
            ),
            (
                vec![View { dir: Vec3::ZERO, ..ok }],
                4,
                MegaViewsError::ZeroDirection { index: 0 },
            ),
            (
                vec![View { phi: 0.0, ..ok }],
                4,
                MegaViewsError::BadFov { index: 0, phi: 0.0 },
            ),
            (
                vec![ok, View::omni(Vec3::new(1.0, 16.0, 1.0))],
                4,
                MegaViewsError::ViewOutside {
                    index: 1,
                    pos: [1.0, 16.0, 1.0],
                    levels: 4,
                },
            ),
        ];
        for (views, levels, want) in cases {
            // The same check as the CPU tree, on both GPU entry points.
            assert_eq!(ViewTree::new(&views, levels).err().as_ref(), Some(&want));
            assert_eq!(gpu_views(&views, levels).err().as_ref(), Some(&want));
            match upload_views(ctx, &views, levels) {
                Err(ViewUploadError::Views(e)) => assert_eq!(e, want),
                Err(e) => anyhow::bail!("{want}: unexpected {e}"),
                Ok(_) => anyhow::bail!("{want}: uploaded"),
            }
        }
        let builder = GpuViewTreeBuilder::new(ctx)?;
        assert!(builder.alloc(ctx, 10, 0).is_err());
        assert!(builder.alloc(ctx, 10, 12).is_err());
        assert!(builder.alloc(ctx, 0, 4).is_err());
        let tree: GpuViewTree = builder.alloc(ctx, 10, 4)?;
        let buf = upload_views(ctx, &[ok; 10], 4)?;
        ctx.one_shot(|cmd| {
            assert!(builder.record(ctx, cmd, &tree, &buf, 0).is_err());
            assert!(builder.record(ctx, cmd, &tree, &buf, 11).is_err());
            Ok(())
        })?;
        Ok(())
    });
}

/// Runs view_math_test.comp on `xs`: (exact sqrt, exact 1/x, device sqrt, device 1/x) bits.
fn device_math(ctx: &GpuContext, xs: &[f32]) -> anyhow::Result<Vec<[u32; 4]>> {
    #[repr(C)]
    #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
    struct Push {
        input: u64,
        output: u64,
        n: u32,
        pad: u32,
    }
    let pipeline = ComputePipeline::new(
        ctx,
        shaders::MEGAVIEWS_VIEW_MATH_TEST_COMP,
        &[],
        std::mem::size_of::<Push>() as u32,
        &Specialization::default(),
    )?;
    let input = ctx.buffer_from("math input", vk::BufferUsageFlags::STORAGE_BUFFER, xs)?;
    let mut output = Buffer::new(
        ctx,
        "math output",
        xs.len() as u64 * 16,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
    )?;
    let push = Push {
        input: input.address.unwrap(),
        output: output.address.unwrap(),
        n: xs.len() as u32,
        pad: 0,
    };
    ctx.one_shot(|cmd| {
        pipeline.bind(cmd, &[]);
        pipeline.layout.push(cmd, &push);
        unsafe { ctx.device().cmd_dispatch(cmd, (xs.len() as u32).div_ceil(64), 1, 1) };
        Ok(())
    })?;
    let words: Vec<u32> = ctx.readback(&mut output, 0, xs.len() * 4)?;
    Ok(words.chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
}

#[test]
fn exact_sqrt_and_reciprocal_match_the_cpu() {
    gpu_test("exact_sqrt_and_reciprocal_match_the_cpu", |ctx| {
        let mut rng = Rng(12345);
        let mut xs: Vec<f32> = vec![
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            f32::from_bits(1),
            f32::from_bits(0x007f_ffff),
            1.0,
            2.0,
            3.0,
            4.0,
            0.5,
            f32::MAX,
            f32::INFINITY,
            2.0f32.powi(125),
            2.0f32.powi(-126) * 1.5,
            2.0f32.powi(126) * 0.999,
        ];
        // Every exponent, random mantissas; and the squared lengths the build takes roots of.
        for _ in 0..20000 {
            xs.push(f32::from_bits((rng.u() as u32) & 0x7fff_ffff));
        }
        for _ in 0..20000 {
            let m = rng.v3(-1.0, 1.0) * rng.f().powi(4);
            xs.push(m.x * m.x + m.y * m.y + m.z * m.z);
        }
        xs.retain(|x| !x.is_nan());
        let out = device_math(ctx, &xs)?;
        let (mut device_sqrt_off, mut device_recip_off) = (0, 0);
        for (x, o) in xs.iter().zip(&out) {
            anyhow::ensure!(
                o[0] == x.sqrt().to_bits(),
                "sqrt({x:e}) = {:e}, CPU {:e}",
                f32::from_bits(o[0]),
                x.sqrt()
            );
            let e = x.to_bits() >> 23;
            if (1..=252).contains(&e) {
                anyhow::ensure!(
                    o[1] == (1.0 / x).to_bits(),
                    "1/{x:e} = {:e}, CPU {:e}",
                    f32::from_bits(o[1]),
                    1.0 / x
                );
            }
            if x.is_normal() {
                device_sqrt_off += (o[2] != x.sqrt().to_bits()) as u32;
                device_recip_off += ((1..=252).contains(&e) && o[3] != (1.0 / x).to_bits()) as u32;
            }
        }
        println!(
            "{} values exact; the device's own sqrt differs on {device_sqrt_off}, its 1/x on {device_recip_off}",
            xs.len()
        );
        Ok(())
    });
}

/// A million views at 11 levels (the sizes of a frame; slow on lavapipe, run with --ignored).
#[test]
#[ignore = "benchmark-size (1,000,003 views, 5M nodes, ~13 s on lavapipe); run with --release -- --ignored"]
fn gpu_view_tree_million_views() {
    gpu_test("gpu_view_tree_million_views", |ctx| {
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let levels = 11;
        let n = 1_000_003;
        let mut rng = Rng(99);
        let mut views = views_in(&mut rng, n - 3000, 0.0, 2047.99);
        views.extend(views_in(&mut rng, 3000, 1000.0, 1001.0)); // a dense cluster
        let t = std::time::Instant::now();
        let cpu = ViewTree::new(&views, levels)?;
        let cpu_s = t.elapsed().as_secs_f32();
        let mut tree = builder.alloc(ctx, n as u32, levels)?;
        let t = std::time::Instant::now();
        let _buf = builder.build(ctx, &tree, &views)?;
        let gpu_s = t.elapsed().as_secs_f32();
        let gpu = read_back(ctx, &mut tree, n as u32)?;
        let base = read_level_base(ctx, &mut tree)?;
        check_equal("million", &cpu, &gpu, &base, levels)?;
        println!(
            "{n} views, {} nodes (max {}): CPU {cpu_s:.2} s, GPU upload + build {gpu_s:.2} s",
            cpu.nodes.len(),
            tree.max_nodes
        );
        Ok(())
    });
}
