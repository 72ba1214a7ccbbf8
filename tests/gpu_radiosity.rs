//! Instant radiosity and glowing particles on lavapipe (validation on), each GPU stage
//! against its CPU reference on the same inputs (the GPU's upstream results are read back
//! and fed to the CPU twin, so every stage is checked on its own).
//!
//! Metrics:
//! - VPLs: matched by (light-ray slot, bounce); the same keys and the same hit voxel on
//!   ≥ 99.9 % of them, positions within 1e-4 grid units and radiance within 1e-5 (relative)
//!   where the voxel is the same. A VPL may differ when a ray grazes a voxel edge: the GPU
//!   compiler may contract the origin/direction arithmetic (fused multiply-add), so the two
//!   rays can fall on either side (as in the ray caster's test); a bounce then changes the
//!   rest of that path.
//! - G-buffer: the same hit voxel on ≥ 99.9 % of the pixels (same reason).
//! - Gathering, filter, composite, particles: per pixel and channel |gpu − cpu| ≤ 1e-3 ·
//!   max(|cpu|, 0.01) on ≥ 99.5 % of the pixels. Exceptions come from float decisions taken
//!   on the other side of a threshold (a culling test, the shadow-map depth comparison, a
//!   sample's VPL index), each of which moves a whole VPL's contribution.

use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::dag::Dag;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::testing::{gpu_test, gpu_test_with, test_options};
use vastworld::passes::megaviews::SceneTree;
use vastworld::passes::radiosity::gather::{GPixel, GatherParams, bilateral_cpu, composite_pixel, gather_cpu};
use vastworld::passes::radiosity::maps::{MapMethod, cpu_maps, upload_maps};
use vastworld::passes::radiosity::particles::{place_particles, shade_cpu};
use vastworld::passes::radiosity::scenes::{WHITE, red_wall_room};
use vastworld::passes::radiosity::vpl::{generate_vpls_cpu, views};
use vastworld::passes::radiosity::{
    BilateralOptions, GiScene, GpuMapMaker, GpuParticles, Light, ParticleOptions, RadiosityOptions, RadiosityPass, Vpl,
    VplOptions, gbuffer_cpu, render_gi_cpu, render_gi_gpu, render_particles_cpu, render_particles_gpu,
};

fn light() -> Light {
    Light {
        to_light: Vec3::new(0.6, 1.0, 0.3),
        color: Vec3::ONE,
        spot: None,
    }
}

/// A spot over the room that lights the pillar and the floor around it at a slant.
fn spot() -> Light {
    Light::spot(
        Vec3::new(27.0, 14.0, 9.0),
        Vec3::new(-12.0, -12.0, 6.0),
        50f32.to_radians(),
        Vec3::splat(200.0),
    )
}

/// The color-bleeding room with a pillar (2^5).
fn room() -> Dag {
    red_wall_room(5, &[([18, 2, 12], [21, 12, 15], WHITE)]).unwrap()
}

fn camera(w: u32, h: u32) -> Camera {
    Camera::look_at(
        Vec3::new(30.0, 20.0, 16.0),
        Vec3::new(6.0, 2.0, 16.0),
        Vec3::Y,
        60.0,
        w,
        h,
    )
    .unwrap()
}

/// Share of VPL keys the other set has, of identical voxels among them, worst position
/// and relative radiance difference on identical voxels.
fn compare_vpls(gpu: &[Vpl], cpu: &[Vpl]) -> (f64, f64, f32, f32) {
    let key = |v: &Vpl| (v.ray, v.bounce);
    let map: std::collections::HashMap<_, _> = cpu.iter().map(|v| (key(v), v)).collect();
    let (mut found, mut same, mut dpos, mut drad) = (0usize, 0usize, 0f32, 0f32);
    for g in gpu {
        let Some(c) = map.get(&key(g)) else { continue };
        found += 1;
        if g.voxel == c.voxel {
            same += 1;
            dpos = dpos.max((Vec3::from(g.pos) - Vec3::from(c.pos)).abs().max_element());
            for k in 0..3 {
                drad = drad.max((g.radiance[k] - c.radiance[k]).abs() / c.radiance[k].abs().max(1e-12));
            }
        }
    }
    let n = gpu.len().max(cpu.len()).max(1) as f64;
    (found as f64 / n, same as f64 / found.max(1) as f64, dpos, drad)
}

#[test]
fn gpu_vpls_match_cpu() {
    let dag = room();
    gpu_test("gpu_vpls_match_cpu", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::all())?;
        // Tolerances where sqrt/division round as on the CPU, and looser ones elsewhere.
        let (min_found, max_dpos) = if exact(ctx) { (0.999, 1e-4) } else { (0.99, 1e-3) };
        for (name, light, bounces) in [
            ("sun", light(), 1),
            ("sun", light(), 4),
            ("spot", spot(), 1),
            ("spot", spot(), 4),
        ] {
            let o = VplOptions {
                light,
                vpl_count: 4096,
                bounces,
                ..Default::default()
            };
            let cpu = generate_vpls_cpu(&dag, &o)?;
            let mut gpu = pass.generate_vpls(ctx, &scene, &dag, &o)?;
            let g = gpu.read(ctx)?;
            let (found, same, dpos, drad) = compare_vpls(&g, &cpu.vpls);
            println!(
                "{name}, bounces {bounces}: {} GPU / {} CPU VPLs, {:.3} % keys found, {:.3} % same voxel, Δpos {dpos:e}, Δradiance {drad:e}, {:?}",
                g.len(),
                cpu.vpls.len(),
                found * 100.0,
                same * 100.0,
                gpu.timings
            );
            assert!(cpu.vpls.len() > 500);
            assert!(found >= min_found && same >= min_found, "{found} {same}");
            assert!(dpos <= max_dpos && drad <= max_dpos / 10.0, "{dpos} {drad}");
            assert_eq!((gpu.total, gpu.overflow, gpu.capacity), (g.len() as u32, 0, 4096));
            // Deterministic order: the GPU's is the CPU's.
            let in_order = g
                .iter()
                .zip(&cpu.vpls)
                .filter(|(a, b)| (a.ray, a.bounce) == (b.ray, b.bounce))
                .count();
            assert!(in_order as f64 >= min_found * cpu.vpls.len() as f64);
            // A buffer too small: the first VPLs, and the overflow counted.
            let small = VplOptions {
                capacity: Some(300),
                ..o
            };
            let mut cut = pass.generate_vpls(ctx, &scene, &dag, &small)?;
            assert_eq!((cut.count, cut.total, cut.overflow), (300, gpu.total, gpu.total - 300));
            assert_eq!(cut.read(ctx)?[..], g[..300]);
        }
        Ok(())
    });
}

/// Whether the device rounds sqrt and division as the CPU does (probed; lavapipe does): there
/// the VPLs and the MegaViews maps are the CPU's exactly. Elsewhere (Vulkan's ULP bounds, FMA
/// contraction, approximate sin/cos) a grazing hit or a culling decision can flip, and counts
/// and maps are compared within tolerances.
fn exact(ctx: &vastworld::gpu::GpuContext) -> bool {
    vastworld::passes::selftest::gpu_rounding::bit_exact_device(ctx).expect("rounding probe")
}

/// VPL counts: equal on an exact device, else within 0.5 %.
fn assert_vpl_counts(exact: bool, gpu: u32, cpu: u32) {
    if exact {
        assert_eq!(gpu, cpu, "VPL count");
    } else {
        assert!(200 * gpu.abs_diff(cpu) <= cpu, "{gpu} GPU VPLs vs {cpu} CPU");
    }
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-3 * b.abs().max(0.01)
}

fn agreement(gpu: &[[f32; 4]], cpu: &[[f32; 4]], channels: usize) -> f64 {
    gpu.iter()
        .zip(cpu)
        .filter(|(g, c)| (0..channels).all(|k| close(g[k], c[k])))
        .count() as f64
        / cpu.len().max(1) as f64
}

#[test]
fn gpu_gbuffer_gather_and_filter_match_cpu() {
    let dag = room();
    let cam = camera(48, 40);
    let tree = SceneTree::from_dag(&dag).unwrap();
    gpu_test("gpu_gbuffer_gather_and_filter_match_cpu", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::plain())?;
        // G-buffer.
        let mut ggb = pass.gbuffer(ctx, &scene, &cam, &light())?;
        let gb = ggb.read(ctx)?;
        let cgb = gbuffer_cpu(&dag, &cam, &light());
        let same = |a: &GPixel, b: &GPixel| a.hit == b.hit && (a.hit == 0 || a.voxel == b.voxel);
        let n_same = gb.pixels.iter().zip(&cgb.pixels).filter(|(a, b)| same(a, b)).count();
        let worst = gb
            .pixels
            .iter()
            .zip(&cgb.pixels)
            .filter(|(a, b)| same(a, b) && a.hit != 0)
            .map(|(a, b)| (Vec3::from(a.pos) - Vec3::from(b.pos)).abs().max_element())
            .fold(0.0, f32::max);
        println!("gbuffer: {n_same} / {} same voxel, Δpos {worst:e}", gb.pixels.len());
        assert!(n_same as f64 >= 0.999 * gb.pixels.len() as f64 && worst < 1e-4);
        let shadowed = gb
            .pixels
            .iter()
            .filter(|p| p.hit != 0 && p.direct == 0.0 && p.normal[1] > 0.9)
            .count();
        assert!(shadowed > 0, "the pillar casts a shadow on the floor: {shadowed}");
        // The same with a spot: the cone's edge, 1/d² and only hits nearer than the light.
        let gs = pass.gbuffer(ctx, &scene, &cam, &spot())?.read(ctx)?;
        let cs = gbuffer_cpu(&dag, &cam, &spot());
        let pairs: Vec<_> = gs.pixels.iter().zip(&cs.pixels).filter(|(a, b)| same(a, b)).collect();
        let agree = pairs.iter().filter(|(a, b)| close(a.direct, b.direct)).count();
        let (lit, dark) = (
            cs.pixels.iter().filter(|p| p.hit != 0 && p.direct > 0.0).count(),
            cs.pixels.iter().filter(|p| p.hit != 0 && p.direct == 0.0).count(),
        );
        println!(
            "spot gbuffer: {} same voxel, {agree} same direct light, {lit} lit, {dark} dark",
            pairs.len()
        );
        assert!(pairs.len() as f64 >= 0.999 * gs.pixels.len() as f64);
        assert!(agree as f64 >= 0.995 * pairs.len() as f64);
        assert!(lit > 200 && dark > 200, "{lit} {dark}");
        // The pillar's shadow: floor pixels inside the cone that the spot does not reach.
        let l = spot().checked().unwrap();
        let in_shadow = cs
            .pixels
            .iter()
            .filter(|p| p.hit != 0 && p.normal[1] > 0.9 && p.direct == 0.0)
            .filter(|p| l.towards(Vec3::from(p.pos)).scale > 0.0)
            .count();
        assert!(in_shadow > 10, "the pillar shadows the spot's floor disc: {in_shadow}");

        let base = RadiosityOptions {
            light: light(),
            vpl_count: 2048,
            bounces: 2,
            ..Default::default()
        };
        let mut vpls = pass.generate_vpls(ctx, &scene, &dag, &base.vpl_options())?;
        let v = vpls.read(ctx)?;
        let maps = cpu_maps(&tree, &views(&v), 16, MapMethod::MegaViews)?;
        let maps_buf = upload_maps(ctx, &maps)?;
        let variants = [
            ("default", base.clone()),
            (
                "no culling, no filter",
                RadiosityOptions {
                    culling: false,
                    bilateral: None,
                    ..base.clone()
                },
            ),
            (
                "cutoff 6, 16 samples, ambient",
                RadiosityOptions {
                    distance_cutoff: Some(6.0),
                    vpl_samples: 16,
                    ambient: 0.1,
                    background: Vec3::new(0.2, 0.3, 0.4),
                    bilateral: Some(BilateralOptions {
                        radius: 2,
                        ..Default::default()
                    }),
                    ..base.clone()
                },
            ),
        ];
        for (name, o) in variants {
            let img = pass.gather(ctx, &ggb, &vpls, &maps_buf, &o)?;
            let g = GatherParams::from_options(&o)?;
            let ind = gather_cpu(&gb, &v, &maps, &g)?;
            let a_ind = agreement(&img.indirect, &ind, 4);
            // The filter and composite checked on the GPU's own indirect image.
            let filt = match &o.bilateral {
                Some(b) => bilateral_cpu(&gb, &img.indirect, b),
                None => img.indirect.clone(),
            };
            let a_filt = agreement(&img.filtered, &filt, 3);
            let col: Vec<[f32; 4]> = gb
                .pixels
                .iter()
                .zip(&img.filtered)
                .map(|(p, f)| composite_pixel(p, Vec3::new(f[0], f[1], f[2]), light().color, o.ambient, o.background))
                .collect();
            let a_col = agreement(&img.color, &col, 4);
            println!(
                "{name}: indirect {:.3} %, filtered {:.3} %, color {:.3} % within 1e-3 relative; {:?}",
                a_ind * 100.0,
                a_filt * 100.0,
                a_col * 100.0,
                img.timings
            );
            assert!(a_ind >= 0.995 && a_filt >= 0.995 && a_col >= 0.995, "{name}");
            let lit = ind.iter().filter(|c| c[1] > 0.0).count();
            assert!(lit > ind.len() / 20, "{name}: indirect light on {lit} pixels");
        }
        Ok(())
    });
}

#[test]
fn gpu_particles_match_cpu() {
    let dag = room();
    let cam = camera(40, 40);
    let tree = SceneTree::from_dag(&dag).unwrap();
    gpu_test("gpu_particles_match_cpu", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::all())?;
        let o = ParticleOptions {
            count: 96,
            time: 1.3,
            light: Some(Light {
                color: Vec3::splat(0.2),
                ..light()
            }),
            spot_radius: 0.6,
            ..Default::default()
        };
        let set = place_particles(&dag, &o)?;
        let maps = cpu_maps(&tree, &views(&set.particles), 16, MapMethod::MegaViews)?;
        let maps_buf = upload_maps(ctx, &maps)?;
        let parts = GpuParticles::upload(ctx, &set.particles)?;
        let mut ggb = pass.gbuffer(ctx, &scene, &cam, o.light.as_ref().unwrap())?;
        let gb = ggb.read(ctx)?;
        for shadows in [true, false] {
            let o = ParticleOptions { shadows, ..o.clone() };
            let img = pass.render_particles(ctx, &ggb, &parts, &maps_buf, &o)?;
            let cpu = shade_cpu(&gb, &set.particles, &maps, &o)?;
            let (a_glow, a_spots, a_col) = (
                agreement(&img.glow, &cpu.glow, 3),
                agreement(&img.spots, &cpu.spots, 3),
                agreement(&img.color, &cpu.color, 4),
            );
            println!(
                "shadows {shadows}: glow {:.3} %, spots {:.3} %, color {:.3} %; {:?}",
                a_glow * 100.0,
                a_spots * 100.0,
                a_col * 100.0,
                img.timings
            );
            assert!(a_glow >= 0.995 && a_spots >= 0.995 && a_col >= 0.995);
            assert!(cpu.spots.iter().filter(|s| s[0] > 0.0).count() > 5, "spots are visible");
            assert!(cpu.glow.iter().filter(|s| s[0] > 0.0).count() > 200, "glow is visible");
        }
        // The whole particle frame with the GPU MegaViews maps against the CPU reference.
        let maker = GpuMapMaker::new(ctx, &tree)?;
        let gpu = render_particles_gpu(ctx, &pass, &scene, Some(&maker), &dag, &cam, &o)?;
        let cpu = render_particles_cpu(&dag, &cam, &o)?;
        let a = agreement(&gpu.color, &cpu.color, 3);
        println!("particle frame: color {:.3} %; {:?}", a * 100.0, gpu.timings);
        assert!(a >= 0.995);
        Ok(())
    });
}

/// On lavapipe, `r` must be the loop-limit error of `pass`; elsewhere, a success.
fn expect_loop_limit<T>(
    ctx: &vastworld::gpu::GpuContext,
    r: vastworld::gpu::GpuResult<T>,
    pass: &str,
) -> anyhow::Result<()> {
    if !ctx.info().has_loop_limit() {
        r?;
        return Ok(());
    }
    match r {
        Err(vastworld::gpu::GpuError::LoopLimit { pass: p, .. }) => assert_eq!(p, pass),
        other => panic!("expected the loop limit of {pass}, got {:?}", other.map(|_| ())),
    }
    Ok(())
}

/// A gathering that would loop past lavapipe's 65,535 iterations per pixel (65,536 samples
/// of ~140K unculled VPLs) is an error naming the pass on lavapipe.
#[test]
fn gpu_gather_past_the_loop_limit_is_an_error() {
    let dag = room();
    let cam = camera(8, 8);
    gpu_test("gpu_gather_past_the_loop_limit_is_an_error", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::plain())?;
        let ggb = pass.gbuffer(ctx, &scene, &cam, &light())?;
        let o = RadiosityOptions {
            light: light(),
            vpl_count: 140_000,
            bounces: 1,
            vpl_samples: 65_536,
            culling: false,
            map_res: 1,
            bilateral: None,
            ..Default::default()
        };
        let mut vpls = pass.generate_vpls(ctx, &scene, &dag, &o.vpl_options())?;
        let n = vpls.read(ctx)?.len() as u64;
        assert!(n > 70_000, "{n} VPLs");
        // The maps' contents do not matter here, only how long the gathering loops.
        let maps = upload_maps(ctx, &vec![0.0f32; (n * 2) as usize])?;
        let r = pass.gather(ctx, &ggb, &vpls, &maps, &o);
        expect_loop_limit(ctx, r, "gather")
    });
}

/// Glow that would loop past lavapipe's 65,535 iterations per pixel (70,000 particles, none
/// culled) is an error naming the pass on lavapipe, not a silently dimmer image.
#[test]
fn gpu_particles_past_the_loop_limit_are_an_error() {
    let dag = room();
    let cam = camera(8, 8);
    gpu_test("gpu_particles_past_the_loop_limit_are_an_error", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::all())?;
        let o = ParticleOptions {
            count: 70_000,
            radius: 1e4,
            shadows: false,
            ..Default::default()
        };
        let set = place_particles(&dag, &o)?;
        let parts = GpuParticles::upload(ctx, &set.particles)?;
        let ggb = pass.gbuffer(ctx, &scene, &cam, &light())?;
        let none = upload_maps(ctx, &[])?;
        let r = pass.render_particles(ctx, &ggb, &parts, &none, &o);
        expect_loop_limit(ctx, r, "particles")
    });
}

/// One particle next to a wall (x = 14..16): on the GPU too, the floor behind the wall gets
/// none of its glow, unless shadows are off.
#[test]
fn gpu_shadowed_particle_lights_only_the_visible_side() {
    let dag = red_wall_room(5, &[([14, 2, 0], [16, 14, 32], WHITE)]).unwrap();
    let tree = SceneTree::from_dag(&dag).unwrap();
    let part = Vpl {
        pos: [8.0, 6.0, 16.0],
        phi: std::f32::consts::PI,
        normal: [1.0, 0.0, 0.0],
        radiance: [4.0, 3.0, 2.0],
        voxel: [8, 6, 16],
        ..Default::default()
    };
    let cam = Camera::look_at(
        Vec3::new(16.0, 28.0, 16.0),
        Vec3::new(15.0, 2.0, 16.1),
        Vec3::Y,
        80.0,
        40,
        40,
    )
    .unwrap();
    gpu_test("gpu_shadowed_particle_lights_only_the_visible_side", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::all())?;
        let maps = cpu_maps(&tree, &views(&[part]), 16, MapMethod::MegaViews)?;
        let maps_buf = upload_maps(ctx, &maps)?;
        let parts = GpuParticles::upload(ctx, &[part])?;
        let mut ggb = pass.gbuffer(ctx, &scene, &cam, &light())?;
        let gb = ggb.read(ctx)?;
        let o = ParticleOptions {
            radius: 14.0,
            ..Default::default()
        };
        let lit = pass.render_particles(ctx, &ggb, &parts, &maps_buf, &o)?;
        let open = pass.render_particles(ctx, &ggb, &parts, &maps_buf, &ParticleOptions { shadows: false, ..o })?;
        let (mut near, mut far, mut far_open) = (0.0, 0.0, 0.0);
        for (i, p) in gb.pixels.iter().enumerate() {
            if p.hit != 0 && p.normal[1] > 0.99 && (12.0..20.0).contains(&p.pos[2]) {
                if (9.0..13.0).contains(&p.pos[0]) {
                    near += lit.glow[i][0];
                } else if (17.0..20.0).contains(&p.pos[0]) {
                    far += lit.glow[i][0];
                    far_open += open.glow[i][0];
                }
            }
        }
        println!("glow on the floor: {near} on the particle's side, {far} behind the wall ({far_open} unshadowed)");
        assert!(near > 0.0 && far_open > 0.0 && far < 0.02 * far_open);
        Ok(())
    });
}

/// A frame with GPU maps is one submission: the VPL count, the view hierarchy's size, the
/// traversal's queues and the gathering's VPL loop all come from GPU counters, and the host
/// reads only results afterwards. A pair queue too small for the frame gives the same image
/// through more traversal passes (and a second gathering).
#[test]
fn gpu_frame_is_one_submission_and_overflow_gives_the_same_image() {
    let dag = room();
    let cam = camera(40, 32);
    let tree = SceneTree::from_dag(&dag).unwrap();
    gpu_test("gpu_frame_is_one_submission_and_overflow_gives_the_same_image", |ctx| {
        use std::sync::atomic::Ordering::Relaxed;
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::all())?;
        let mut maker = GpuMapMaker::new(ctx, &tree)?;
        let o = RadiosityOptions {
            light: light(),
            vpl_count: 1024,
            bounces: 4,
            ..Default::default()
        };
        let (sub0, staged0) = (ctx.submissions.load(Relaxed), ctx.staging_transfers.load(Relaxed));
        let one = render_gi_gpu(ctx, &pass, &scene, Some(&maker), &dag, &cam, &o)?;
        let (sub1, staged1) = (ctx.submissions.load(Relaxed), ctx.staging_transfers.load(Relaxed));
        println!(
            "{} VPLs: {} submissions, {} of them staging readbacks; {:?}",
            one.vpl_count,
            sub1 - sub0,
            staged1 - staged0,
            one.timings
        );
        assert!(one.vpl_count > 100, "{}", one.vpl_count);
        assert_eq!(
            (sub1 - sub0) - (staged1 - staged0),
            1,
            "submissions other than readbacks"
        );
        // The CPU frame of the same options agrees (as in the staging test below).
        let cpu = render_gi_cpu(&dag, &cam, &o)?;
        assert_vpl_counts(exact(ctx), one.vpl_count, cpu.vpl_count);
        let a = agreement(&one.color, &cpu.color, 3);
        assert!(a >= 0.99, "{a}");
        // A 4096-pair queue: levels in chunks, the same image bit for bit.
        maker.max_queue_bytes = 4096 * 32;
        let many = render_gi_gpu(ctx, &pass, &scene, Some(&maker), &dag, &cam, &o)?;
        println!(
            "traversal steps: {} with the default queue, {} with a 4096-pair one",
            one.map_steps, many.map_steps
        );
        assert!(
            many.map_steps > one.map_steps + 3,
            "{} vs {}",
            many.map_steps,
            one.map_steps
        );
        assert_eq!(many.vpl_count, one.vpl_count);
        let same = |a: &[[f32; 4]], b: &[[f32; 4]]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.map(f32::to_bits) == y.map(f32::to_bits))
        };
        assert!(same(&many.indirect, &one.indirect) && same(&many.color, &one.color));
        Ok(())
    });
}

/// The whole frame on the GPU (VPLs, MegaViews maps, G-buffer, gathering, filter) against
/// the CPU end-to-end reference, through the staging upload path; the GPU MegaViews maps of
/// the same views are the CPU reference's, bit for bit where the device rounds as the CPU does.
#[test]
fn gpu_frame_matches_cpu_frame_with_staging() {
    let dag = room();
    let cam = camera(40, 32);
    let tree = SceneTree::from_dag(&dag).unwrap();
    let mut opts = test_options();
    opts.force_staging = true;
    gpu_test_with("gpu_frame_matches_cpu_frame_with_staging", &opts, |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::all())?;
        let maker = GpuMapMaker::new(ctx, &tree)?;
        let o = RadiosityOptions {
            light: light(),
            vpl_count: 1024,
            ..Default::default()
        };
        let set = generate_vpls_cpu(&dag, &o.vpl_options())?;
        let mut frame = maker.maps(ctx, &views(&set.vpls), 16)?;
        let gpu_maps = frame.read_fused(ctx)?;
        let cpu_maps = cpu_maps(&tree, &views(&set.vpls), 16, MapMethod::MegaViews)?;
        // Bit for bit where the device rounds as the CPU does; else both empty or both
        // filled within 1e-5 relative (every depth is a sqrt) on ≥ 99 % of the texels.
        let exact = exact(ctx);
        let agree = |(a, b): (&f32, &f32)| {
            a.to_bits() == b.to_bits()
                || !exact && a.is_finite() && b.is_finite() && (a - b).abs() <= 1e-5 * b.abs().max(1.0)
        };
        let same = gpu_maps.iter().zip(&cpu_maps).filter(|&p| agree(p)).count();
        assert_eq!(gpu_maps.len(), cpu_maps.len(), "GPU MegaViews maps");
        assert!(
            same == cpu_maps.len() || !exact && same as f64 >= 0.99 * cpu_maps.len() as f64,
            "GPU MegaViews maps: {same} of {} texels agree",
            cpu_maps.len()
        );
        let cpu = render_gi_cpu(&dag, &cam, &o)?;
        for maps in [Some(&maker), None] {
            let gpu = render_gi_gpu(ctx, &pass, &scene, maps, &dag, &cam, &o)?;
            let a = agreement(&gpu.color, &cpu.color, 3);
            println!(
                "frame (GPU maps: {}): color {:.3} % within 1e-3 relative; {:?}",
                maps.is_some(),
                a * 100.0,
                gpu.timings
            );
            assert!(a >= 0.99, "{a}");
            assert_vpl_counts(exact, gpu.vpl_count, cpu.vpl_count);
        }
        let gpu = render_gi_gpu(ctx, &pass, &scene, Some(&maker), &dag, &cam, &o)?;
        assert!(ctx.staging_transfers.load(std::sync::atomic::Ordering::Relaxed) > 0);
        // The red wall (x < 2) bleeds onto the white floor: the indirect light on the floor
        // is redder near it than far from it.
        let gb = gbuffer_cpu(&dag, &cam, &light());
        let ratio = |keep: &dyn Fn(f32) -> bool| {
            let (mut r, mut g) = (0.0, 0.0);
            for (p, f) in gb.pixels.iter().zip(&gpu.filtered) {
                if p.hit != 0 && p.normal[1] > 0.99 && keep(p.pos[0]) {
                    r += f[0];
                    g += f[1];
                }
            }
            r / g
        };
        let (near, far) = (ratio(&|x| x < 6.0), ratio(&|x| x > 20.0));
        println!("red/green of the floor's indirect light: {near} near the wall, {far} far");
        assert!(near > 1.3 * far, "{near} vs {far}");
        // A light that gives no VPLs (black) is not an error: no indirect light.
        let dark = RadiosityOptions {
            light: Light {
                color: Vec3::ZERO,
                ..light()
            },
            ..o
        };
        let img = render_gi_gpu(ctx, &pass, &scene, Some(&maker), &dag, &cam, &dark)?;
        assert_eq!(img.vpl_count, 0);
        assert!(img.color.iter().all(|c| c[0] == 0.0 && c[1] == 0.0 && c[2] == 0.0));
        Ok(())
    });
}

#[test]
fn gpu_bad_parameters_are_errors() {
    let dag = room();
    let cam = camera(8, 8);
    gpu_test("gpu_bad_parameters_are_errors", |ctx| {
        let pass = RadiosityPass::new(ctx)?;
        let scene = GiScene::upload(ctx, &dag, EncodeOptions::plain())?;
        let o = RadiosityOptions {
            light: light(),
            vpl_count: 256,
            ..Default::default()
        };
        let vpls = pass.generate_vpls(ctx, &scene, &dag, &o.vpl_options())?;
        let gb = pass.gbuffer(ctx, &scene, &cam, &light())?;
        let maps = upload_maps(ctx, &[0.0; 8])?;
        fn err<T>(r: vastworld::gpu::GpuResult<T>) -> String {
            match r {
                Ok(_) => panic!("expected an error"),
                Err(e) => e.to_string(),
            }
        }
        assert!(err(pass.gather(ctx, &gb, &vpls, &maps, &o)).contains("fused maps hold 8 values"));
        let z = RadiosityOptions {
            vpl_samples: 0,
            ..o.clone()
        };
        assert!(err(pass.gather(ctx, &gb, &vpls, &maps, &z)).contains("vpl_samples = 0"));
        let nan = VplOptions {
            light: Light {
                to_light: Vec3::splat(f32::NAN),
                color: Vec3::ONE,
                spot: None,
            },
            ..o.vpl_options()
        };
        assert!(err(pass.generate_vpls(ctx, &scene, &dag, &nan)).contains("light direction"));
        let c = RadiosityOptions {
            distance_cutoff: Some(-2.0),
            ..o.clone()
        };
        assert!(err(pass.gather(ctx, &gb, &vpls, &maps, &c)).contains("distance_cutoff"));
        let bad_light = Light {
            to_light: Vec3::ZERO,
            color: Vec3::ONE,
            spot: None,
        };
        assert!(err(pass.gbuffer(ctx, &scene, &cam, &bad_light)).contains("light direction"));
        Ok(())
    });
}
