//! The MegaViews view hierarchy built on the GPU (lavapipe, validation on) against the CPU
//! `ViewTree::new`, bit for bit: every node field, the sorted views, order, leaf_of and the
//! node count; and the exact sqrt / reciprocal the GPU build uses.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::Vec3;
use vastworld::gpu::testing::gpu_test;
use vastworld::gpu::{Buffer, ComputePipeline, GpuContext, MemoryLocation, Specialization, shaders, vk};
use vastworld::passes::megaviews::gpu_view_tree::{
    CHECK_REPORT_BYTES, GpuMadeViews, GpuView, GpuViewNode, GpuViewTree, GpuViewTreeBuilder, ViewCount,
    ViewUploadError, check_report, gpu_views, max_nodes, read_back, read_level_base, upload_views,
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
        vastworld::gpu::Frame::run(ctx, |f| {
            builder.record(f, &tree, &ba, ViewCount::Host(a.len() as u32), &[])?;
            builder.record(f, &tree, &bb, ViewCount::Host(b.len() as u32), &[])
        })?;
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
            (vec![ok], 18, MegaViewsError::BadViewLevels(18)),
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
        assert!(builder.alloc(ctx, 10, 18).is_err());
        // Grids past 11 levels: a tree 11 deep.
        assert_eq!(builder.alloc(ctx, 10, 13)?.levels, 11);
        assert!(builder.alloc(ctx, 0, 4).is_err());
        let tree: GpuViewTree = builder.alloc(ctx, 10, 4)?;
        let buf = upload_views(ctx, &[ok; 10], 4)?;
        vastworld::gpu::Frame::run(ctx, |f| {
            assert!(builder.record(f, &tree, &buf, ViewCount::Host(0), &[]).is_err());
            assert!(builder.record(f, &tree, &buf, ViewCount::Host(11), &[]).is_err());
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

/// `views` as the records of GPU-made views (16 words each, like VPLs: position, φ,
/// direction, then padding that must not be read).
fn records(views: &[View]) -> Vec<[f32; 16]> {
    views
        .iter()
        .map(|v| {
            let mut r = [f32::from_bits(0xdead_beef); 16];
            r[..3].copy_from_slice(&v.pos.to_array());
            r[3] = v.phi;
            r[4..7].copy_from_slice(&v.dir.to_array());
            r
        })
        .collect()
}

/// Checks `views` on the GPU as views the GPU made (the count in a GPU buffer, `capacity`
/// slots) and builds their tree from the GPU count, in one submission. Returns the checked
/// views, the tree (when the check passed) and the check's error.
fn check_on_gpu(
    ctx: &GpuContext,
    builder: &GpuViewTreeBuilder,
    views: &[View],
    capacity: u32,
    phi: f32,
    levels: u32,
) -> anyhow::Result<(Vec<GpuView>, Option<ViewTree>, Option<MegaViewsError>)> {
    let s = vk::BufferUsageFlags::STORAGE_BUFFER;
    let mut recs = records(views);
    recs.resize(capacity as usize, [f32::NAN; 16]); // slots past the count are never read
    let mut rec_buf = ctx.buffer_from("made view records", s, &recs)?;
    let count = ctx.buffer_from("made view count", s, &[views.len() as u32])?;
    let input = GpuMadeViews {
        records: rec_buf.address.unwrap(),
        stride: 16,
        count: count.address.unwrap(),
        capacity,
        phi,
    };
    let mut tree = builder.alloc(ctx, capacity, levels)?;
    let mut checked = Buffer::new(ctx, "checked", capacity as u64 * 32, s, MemoryLocation::GpuOnly)?;
    let mut report = Buffer::new(ctx, "report", CHECK_REPORT_BYTES, s, MemoryLocation::GpuOnly)?;
    let before = ctx.submissions.load(std::sync::atomic::Ordering::Relaxed);
    vastworld::gpu::Frame::run(ctx, |f| {
        builder.record_check(f, (&input, &[&rec_buf, &count]), levels, &checked, &report)?;
        builder.record(f, &tree, &checked, ViewCount::Gpu(input.count), &[&count])
    })?;
    assert_eq!(ctx.submissions.load(std::sync::atomic::Ordering::Relaxed), before + 1);
    let err = match check_report(ctx, &mut report, &mut rec_buf, 0, &input, levels) {
        Ok(()) => None,
        Err(ViewUploadError::Views(e)) => Some(e),
        Err(e) => anyhow::bail!("{e}"),
    };
    let out: Vec<GpuView> = ctx.readback(&mut checked, 0, views.len())?;
    let t = if err.is_none() && !views.is_empty() {
        Some(read_back(ctx, &mut tree, views.len() as u32)?)
    } else {
        None
    };
    if views.is_empty() {
        anyhow::ensure!(
            *read_level_base(ctx, &mut tree)?.last().unwrap() == 0,
            "no views: no nodes"
        );
    }
    Ok((out, t, err))
}

/// Views the GPU makes in a frame (VPLs) are checked on the GPU into the same bits as
/// `ViewTree::check`, their tree is built from the count the GPU wrote, and bad ones give the
/// CPU's errors.
#[test]
fn gpu_made_views_are_checked_and_built_like_the_cpu() {
    gpu_test("gpu_made_views_are_checked_and_built_like_the_cpu", |ctx| {
        let builder = GpuViewTreeBuilder::new(ctx)?;
        let levels = 6;
        let size = 64.0f32;
        let mut rng = Rng(5150);
        // Hemispheres with unnormalized directions, exact zeros, −0, values around the snap
        // thresholds and positions on the grid's faces.
        let mut views: Vec<View> = views_in(&mut rng, 1500, 0.0, size * 0.99999)
            .into_iter()
            .map(|v| View { phi: FRAC_PI_2, ..v })
            .collect();
        let tiny: [f32; 8] = [0.0, -0.0, 1e-7, -3e-7, 2e-19, 1e-30, -1e-38, 5e-20];
        for (i, &t) in tiny.iter().enumerate() {
            views.push(View {
                pos: Vec3::new(t.abs(), size * 0.5, 63.99999),
                dir: Vec3::new(t, 1.0 + i as f32, -t),
                phi: FRAC_PI_2,
            });
            views.push(View {
                pos: Vec3::new(-0.0, 1e-7, 3.0),
                dir: Vec3::new(t, t * 0.5, 1e-18),
                phi: FRAC_PI_2,
            });
        }
        for capacity in [views.len() as u32, 4096] {
            let (out, tree, err) = check_on_gpu(ctx, &builder, &views, capacity, FRAC_PI_2, levels)?;
            anyhow::ensure!(err.is_none(), "capacity {capacity}: {err:?}");
            let want = gpu_views(&views, levels)?;
            for (i, (g, c)) in out.iter().zip(&want).enumerate() {
                anyhow::ensure!(
                    bytemuck::bytes_of(g) == bytemuck::bytes_of(c),
                    "view {i} ({:?}): GPU {g:?} != CPU {c:?}",
                    views[i]
                );
            }
            let gpu = tree.expect("built");
            let cpu = ViewTree::new(&views, levels)?;
            check_equal("gpu-made", &cpu, &gpu, &cpu_level_base(&gpu, levels), levels)?;
        }
        // A count of 0: no nodes, no error.
        let (_, _, err) = check_on_gpu(ctx, &builder, &[], 64, FRAC_PI_2, levels)?;
        anyhow::ensure!(err.is_none());
        // Bad views: the CPU check's error, the lowest index first.
        let ok = views[0];
        let bad: Vec<(usize, View)> = vec![
            (
                7,
                View {
                    pos: Vec3::new(1.0, f32::NAN, 1.0),
                    ..ok
                },
            ),
            (
                9,
                View {
                    dir: Vec3::new(0.0, f32::INFINITY, 0.0),
                    ..ok
                },
            ),
            (3, View { dir: Vec3::ZERO, ..ok }),
            (
                4,
                View {
                    dir: Vec3::new(1e-30, 0.0, -1e-25),
                    ..ok
                },
            ),
            (
                5,
                View {
                    dir: Vec3::splat(1e20),
                    ..ok
                },
            ),
            (6, View { phi: -1.0, ..ok }),
            (
                8,
                View {
                    pos: Vec3::new(1.0, 64.0, 1.0),
                    ..ok
                },
            ),
            (
                2,
                View {
                    pos: Vec3::new(-1e-7, 1.0, 1.0),
                    ..ok
                },
            ),
            (
                1,
                View {
                    pos: Vec3::new(1.0, 1.0, -1e-40),
                    ..ok
                },
            ),
        ];
        for (k, v) in &bad {
            let mut vs = views[..12].to_vec();
            vs[*k] = *v;
            // A second, later bad view of another kind: the first one is reported.
            vs[11] = View { dir: Vec3::ZERO, ..ok };
            let want = ViewTree::check(&vs, levels).err();
            let (_, _, got) = check_on_gpu(ctx, &builder, &vs, 16, FRAC_PI_2, levels)?;
            anyhow::ensure!(got == want && got.is_some(), "{v:?}: GPU {got:?}, CPU {want:?}");
        }
        // Only outside views: the lowest index.
        let mut vs = views[..12].to_vec();
        vs[10].pos.x = 70.0;
        vs[4].pos.z = 64.0;
        let (_, _, got) = check_on_gpu(ctx, &builder, &vs, 12, FRAC_PI_2, levels)?;
        anyhow::ensure!(got == ViewTree::check(&vs, levels).err() && got.is_some(), "{got:?}");
        // A valid φ other than the one the GPU-made views share.
        let mut vs = views[..12].to_vec();
        vs[6].phi = 0.6;
        let (_, _, got) = check_on_gpu(ctx, &builder, &vs, 12, FRAC_PI_2, levels)?;
        anyhow::ensure!(
            got == Some(MegaViewsError::MixedFov {
                index: 6,
                phi: 0.6,
                expected: FRAC_PI_2
            }),
            "{got:?}"
        );
        println!("{} GPU-made views checked and built bit-identically", views.len());
        Ok(())
    });
}
