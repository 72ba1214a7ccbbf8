//! Light-shaft color passes on lavapipe (validation on) against the CPU references:
//! transfer-function lookup, average heterogeneity, depth-aware upsampling and the
//! light-map operators and CG.

use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::gpu::testing::gpu_test;
use vastworld::passes::shafts::Map;
use vastworld::passes::shafts::gpu_hetero::{GpuHeteroVolumes, HeteroParams, HeteroPass};
use vastworld::passes::shafts::gpu_tf::TfLookupPass;
use vastworld::passes::shafts::gpu_upsample::UpsamplePass;
use vastworld::passes::shafts::hetero::{
    BlendVolumes, Bounds, NoiseVolume, Stroke, Strokes, Target, heterogeneity_image,
};
use vastworld::passes::shafts::tf::{Blend, Constraint, Layer, LayerKind, TransferFunction};
use vastworld::passes::shafts::upsample;

fn rand(seed: &mut u64) -> f32 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*seed >> 40) as f32 / (1u64 << 24) as f32
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn tf_lookup_matches_cpu() {
    gpu_test("tf_lookup_matches_cpu", |ctx| {
        let tf = TransferFunction {
            width: 13,
            height: 7,
            layers: vec![
                Layer {
                    blend: Blend::Alpha,
                    layer: LayerKind::Gradient {
                        from: [0.0, 0.0],
                        to: [1.0, 0.3],
                        color0: [0.1, 0.2, 0.9, 1.0],
                        color1: [2.0, 0.8, 0.1, 1.0],
                    },
                },
                Layer {
                    blend: Blend::Add,
                    layer: LayerKind::Diffusion {
                        constraints: vec![
                            Constraint {
                                pos: [0.2, 0.8],
                                color: [0.5, 0.0, 0.0, 0.7],
                            },
                            Constraint {
                                pos: [0.9, 0.1],
                                color: [0.0, 0.6, 0.3, 0.4],
                            },
                        ],
                    },
                },
            ],
        }
        .bake()?;
        let (w, h) = (37, 23);
        let mut seed = 3;
        // Values beyond [0, 1] exercise the clamps.
        let vis = Map::from_fn(w, h, |i, j| ((i * 7 + j * 3) % 29) as f32 / 23.0 - 0.1).unwrap();
        let depth = Map {
            width: w,
            height: h,
            data: (0..w * h).map(|_| rand(&mut seed) * 1.2 - 0.1).collect(),
        };
        let pass = TfLookupPass::new(ctx)?;
        let (gpu, times) = pass.run(ctx, &vis, &depth, &tf)?;
        let mut worst = 0.0f32;
        for j in 0..h {
            for i in 0..w {
                let c = tf.lookup(vis.get(i, j), depth.get(i, j));
                let g = gpu[(j * w + i) as usize];
                worst = (0..4).map(|k| (c[k] - g[k]).abs()).fold(worst, f32::max);
            }
        }
        // Bilinear in f32 with colors up to 2: a fused multiply-add changes the last bits.
        eprintln!("TF lookup: max |GPU − CPU| = {worst:e}");
        assert!(worst <= 1e-5, "TF lookup differs by {worst}");
        assert_eq!(times.len(), 1);
        let bad = Map::new(w + 1, h, 0.0).unwrap();
        assert!(pass.run(ctx, &bad, &depth, &tf).is_err());
        Ok(())
    });
}

fn hetero_scene() -> (Bounds, Camera, NoiseVolume, BlendVolumes) {
    let bounds = Bounds {
        min: Vec3::new(-1.0, -1.0, -1.5),
        max: Vec3::new(1.0, 1.2, 1.0),
    };
    let cam = Camera::look_at(Vec3::new(0.3, 0.4, 4.0), Vec3::ZERO, Vec3::Y, 45.0, 24, 20).unwrap();
    let noise = NoiseVolume::perlin(32, 4.0, 9).unwrap();
    let mut bv = BlendVolumes::new(16, 0.3, 0.5, 1.0).unwrap();
    let st = |volume, pixel: [f32; 2], value| Stroke {
        volume,
        pixel,
        depth: 4.0,
        size: [0.8, 0.6, 1.0],
        opacity: 0.9,
        hardness: 0.3,
        value,
        erase: false,
    };
    bv.paint(
        &bounds,
        &cam,
        &Strokes {
            strokes: vec![
                st(Target::Alpha, [8.0, 9.0], 1.0),
                st(Target::Frequency, [14.0, 6.0], 3.3),
                st(Target::Intensity, [16.0, 13.0], 2.5),
            ],
        },
    )
    .unwrap();
    (bounds, cam, noise, bv)
}

#[test]
fn heterogeneity_matches_cpu() {
    gpu_test("heterogeneity_matches_cpu", |ctx| {
        let (bounds, cam, noise, bv) = hetero_scene();
        let mut seed = 17;
        let len = Map {
            width: 24,
            height: 20,
            data: (0..24 * 20).map(|_| 2.5 + 4.0 * rand(&mut seed)).collect(),
        };
        let vols = GpuHeteroVolumes::upload(ctx, &noise, &bv)?;
        let pass = HeteroPass::new(ctx)?;
        for steps in [1, 7, 64] {
            let params = HeteroParams {
                camera: cam,
                bounds,
                steps,
            };
            let (gpu, _) = pass.run(ctx, &vols, &len, &params)?;
            let cpu = heterogeneity_image(&noise, &bv, &bounds, &cam, &len, steps)?;
            let d = max_diff(&gpu.data, &cpu.data);
            // f32 positions (FMA, division order) move sample points by ~1e-7 of the box;
            // trilinear/mip lerps are continuous, so h moves by a few ulps of its ~1–3.
            eprintln!("hetero steps {steps}: max |GPU − CPU| = {d:e}");
            assert!(d <= 1e-4, "steps {steps}: GPU vs CPU h differ by {d}");
            assert!(
                cpu.data.iter().any(|&v| (v - cpu.data[0]).abs() > 0.05),
                "h is not flat"
            );
        }
        let bad = |steps, min: Vec3| HeteroParams {
            camera: cam,
            bounds: Bounds { min, max: bounds.max },
            steps,
        };
        assert!(pass.run(ctx, &vols, &len, &bad(0, bounds.min)).is_err());
        // Lavapipe's loop limit: 50,000 steps are refused on lavapipe, with the reason.
        let many = pass.run(ctx, &vols, &len, &bad(50_000, bounds.min));
        if ctx.info().has_loop_limit() {
            let e = many.expect_err("50,000 steps on lavapipe").to_string();
            assert!(e.contains("50000") && e.contains("65,535 loop iterations"), "{e}");
        }
        assert!(pass.run(ctx, &vols, &len, &bad(8, Vec3::splat(f32::NAN))).is_err());
        assert!(pass.run(ctx, &vols, &len, &bad(8, bounds.max)).is_err());
        let mut nan_cam = cam;
        nan_cam.eye.x = f32::NAN;
        let p = HeteroParams {
            camera: nan_cam,
            bounds,
            steps: 8,
        };
        assert!(pass.run(ctx, &vols, &len, &p).is_err());
        assert!(
            pass.run(ctx, &vols, &Map::new(3, 3, 1.0).unwrap(), &bad(8, bounds.min))
                .is_err()
        );
        Ok(())
    });
}

#[test]
fn upsampling_matches_cpu_and_respects_depth_edges() {
    gpu_test("upsampling_matches_cpu_and_respects_depth_edges", |ctx| {
        let pass = UpsamplePass::new(ctx)?;
        let (w, h) = (40, 28);
        // A scene of two depths (a near box over a far wall) with a smooth term on each.
        let depth = Map::from_fn(w, h, |i, j| {
            if (9..27).contains(&i) && (5..19).contains(&j) {
                2.0 + 0.01 * i as f32
            } else {
                9.0
            }
        })
        .unwrap();
        for f in [2, 4] {
            let (lw, lh) = (w / f, h / f);
            let ld = upsample::depth_at_low_res(&depth, lw, lh)?;
            let term = |i: u32, j: u32, z: f32| if z < 5.0 { 0.2 + 0.001 * (i + j) as f32 } else { 0.9 };
            let low = Map::from_fn(lw, lh, |i, j| term(i * f, j * f, ld.get(i, j))).unwrap();
            let sigma = 0.2;
            let (gpu, _) = pass.run(ctx, &low, &ld, &depth, sigma)?;
            let cpu = upsample::upsample(&low, &ld, &depth, sigma)?;
            let d = max_diff(&gpu.data, &cpu.data);
            // exp on the GPU is within a few ulps; the weights are normalized.
            eprintln!("upsample factor {f}: max |GPU − CPU| = {d:e}");
            assert!(d <= 1e-5, "factor {f}: GPU vs CPU differ by {d}");
            // No bleeding: every full-res pixel stays on its own side's values.
            for j in 0..h {
                for i in 0..w {
                    let (v, z) = (gpu.get(i, j), depth.get(i, j));
                    let ok = if z < 5.0 { v < 0.3 } else { (v - 0.9).abs() < 1e-4 };
                    assert!(ok, "factor {f}: pixel ({i}, {j}) depth {z} got {v}");
                }
            }
            // Bilinear alone bleeds at the same edges.
            let bil = upsample::bilinear(&low, w, h)?;
            assert!((0..w * h).any(|k| depth.data[k as usize] > 5.0 && (bil.data[k as usize] - 0.9).abs() > 0.05));
            // A smooth field over flat depth: exactly the bilinear upsampling.
            let smooth = Map::from_fn(lw, lh, |i, j| (i as f32 * 0.3).sin() + 0.1 * j as f32).unwrap();
            let flat = Map::new(lw, lh, 4.0).unwrap();
            let (g, _) = pass.run(ctx, &smooth, &flat, &Map::new(w, h, 4.0).unwrap(), sigma)?;
            let b = upsample::bilinear(&smooth, w, h)?;
            assert!(max_diff(&g.data, &b.data) <= 1e-6, "smooth field is not bilinear");
        }
        assert!(
            pass.run(ctx, &depth, &depth, &Map::new(4, 4, 1.0).unwrap(), 0.1)
                .is_err()
        );
        let small = Map::new(4, 4, 1.0).unwrap();
        assert!(pass.run(ctx, &small, &small, &depth, 0.0).is_err());
        assert!(pass.run(ctx, &small, &small, &depth, f32::NAN).is_err());
        Ok(())
    });
}

#[test]
fn low_res_heterogeneity_upsampled_to_full_res() {
    gpu_test("low_res_heterogeneity_upsampled_to_full_res", |ctx| {
        // Issue #6 item 6 end to end: h at half resolution through a camera of half the
        // pixels (same view), upsampled with the full-res ray lengths as depth.
        let (bounds, cam, noise, bv) = hetero_scene();
        let len = Map::from_fn(24, 20, |i, _| if i < 11 { 3.0 } else { 6.0 }).unwrap();
        let low_cam = Camera {
            width: 12,
            height: 10,
            ..cam
        };
        let low_len = upsample::depth_at_low_res(&len, 12, 10)?;
        let vols = GpuHeteroVolumes::upload(ctx, &noise, &bv)?;
        let hp = HeteroPass::new(ctx)?;
        let p = |camera| HeteroParams {
            camera,
            bounds,
            steps: 64,
        };
        let (low, _) = hp.run(ctx, &vols, &low_len, &p(low_cam))?;
        let (full, _) = hp.run(ctx, &vols, &len, &p(cam))?;
        let (up, _) = UpsamplePass::new(ctx)?.run(ctx, &low, &low_len, &len, 0.1)?;
        let cpu = upsample::upsample(&low, &low_len, &len, 0.1)?;
        assert!(max_diff(&up.data, &cpu.data) <= 1e-5);
        let mean_err = up.data.iter().zip(&full.data).map(|(a, b)| (a - b).abs()).sum::<f32>() / full.data.len() as f32;
        assert!(mean_err < 0.1, "upsampled h is far from full-res h: {mean_err}");
        Ok(())
    });
}

mod lightmap {
    use super::*;
    use vastworld::passes::shafts::gpu_lightmap::LightMapPass;
    use vastworld::passes::shafts::lightmap::{LightTransport, rays_from_pixels};
    use vastworld::passes::shafts::scatter::Medium;
    use vastworld::passes::shafts::shadow_map::{LightView, ShadowMap};

    /// The lightmap.rs unit-test problem: light from the top over [−2, 2]³, a small roof,
    /// every pixel of a 24×16 view a constraint, a 4×4 light map, 96 steps.
    fn shadow(light_dir: Vec3) -> ShadowMap {
        let light = LightView::fit(light_dir, Vec3::splat(-2.0), Vec3::splat(2.0)).unwrap();
        let depth = Map::from_fn(32, 32, |i, j| {
            if (8..14).contains(&i) && (10..20).contains(&j) {
                0.2
            } else {
                1.0
            }
        })
        .unwrap();
        ShadowMap { light, depth }
    }

    fn problem(sm: &ShadowMap, lm: u32, jitter: f32) -> LightTransport<'_> {
        let cam = Camera::look_at(
            Vec3::new(0.5, 3.0, 5.0),
            Vec3::new(0.0, -0.5, 0.0),
            Vec3::Y,
            60.0,
            24,
            16,
        )
        .unwrap();
        let len = Map::from_fn(24, 16, |i, j| 8.0 + jitter * ((i + 2 * j) % 7) as f32).unwrap();
        let px: Vec<(u32, u32)> = (0..16).flat_map(|j| (0..24).map(move |i| (i, j))).collect();
        let rays = rays_from_pixels(&cam, &len, &px).unwrap();
        let medium = Medium {
            sigma_t: 0.3,
            albedo: 0.9,
            g: 0.2,
        };
        LightTransport::new(sm, medium, lm, lm, 96, 1e-4, rays).unwrap()
    }

    fn dot(a: &[f32], b: &[f32]) -> f64 {
        a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
    }

    #[test]
    fn operators_match_cpu_and_are_adjoint() {
        gpu_test("lightmap_operators_match_cpu_and_are_adjoint", |ctx| {
            let sm = shadow(Vec3::new(0.2, 1.0, 0.1));
            let lt = problem(&sm, 6, 0.1);
            let pass = LightMapPass::new(ctx)?;
            let mut gt = pass.build(ctx, &lt)?;
            let mut seed = 23;
            let x: Vec<f32> = (0..lt.texels()).map(|_| rand(&mut seed) - 0.3).collect();
            let y: Vec<f32> = (0..lt.rays.len()).map(|_| rand(&mut seed) - 0.5).collect();
            let (tx, _) = pass.apply(ctx, &gt, &x)?;
            let (tty, _) = pass.apply_t(ctx, &mut gt, &y)?;
            let (cx, cty) = (lt.apply(&x), lt.apply_t(&y));
            let scale = |v: &[f32]| v.iter().fold(0.0f32, |m, a| m.max(a.abs()));
            // f32 weights (exp, the phase's sqrt, FMA) differ by ulps; Tᵀ's fixed point
            // sums exactly, so only the CPU's own f32 rounding remains.
            let (e1, e2) = (max_diff(&tx, &cx) / scale(&cx), max_diff(&tty, &cty) / scale(&cty));
            eprintln!("light map: T x rel {e1:e}, Tᵀ y rel {e2:e}");
            assert!(e1 <= 1e-5 && e2 <= 1e-5, "T x rel {e1}, Tᵀ y rel {e2}");
            assert!(cx.iter().filter(|v| **v != 0.0).count() > cx.len() / 2);
            let (a, b) = (dot(&tx, &y), dot(&x, &tty));
            assert!(
                (a - b).abs() <= 1e-5 * a.abs().max(b.abs()),
                "<Tx, y> {a} vs <x, Tᵀy> {b}"
            );
            assert!(pass.apply(ctx, &gt, &x[1..]).is_err());
            let mut nan = y.clone();
            nan[3] = f32::NAN;
            assert!(pass.apply_t(ctx, &mut gt, &nan).is_err());
            // The fixed-point range check: a huge b overflows and is an error.
            let huge = vec![1e30f32; y.len()];
            assert!(pass.apply_t(ctx, &mut gt, &huge).is_err());
            assert!(pass.apply_t(ctx, &mut gt, &y).is_ok(), "the flag clears");
            // Lavapipe's loop limit: each of dot.comp's 256 threads loops over 1/256 of a CG
            // vector, so a 4096² light map (65,536 trips) is refused there, with the reason.
            if ctx.info().has_loop_limit() {
                let big = problem(&sm, 4096, 0.1);
                let e = pass
                    .build(ctx, &big)
                    .map(|_| ())
                    .expect_err("a 4096² light map on lavapipe");
                let e = e.to_string();
                assert!(e.contains("4096×4096") && e.contains("65,535 loop iterations"), "{e}");
            }
            Ok(())
        });
    }

    #[test]
    fn cg_recovers_a_known_light_map() {
        gpu_test("lightmap_cg_recovers_a_known_light_map", |ctx| {
            let sm = shadow(Vec3::Y);
            let lt = problem(&sm, 4, 0.0);
            let pass = LightMapPass::new(ctx)?;
            let mut gt = pass.build(ctx, &lt)?;
            let mut seed = 5;
            let truth: Vec<f32> = (0..lt.texels()).map(|_| 0.5 + rand(&mut seed)).collect();
            let b = lt.apply(&truth);
            let x0 = vec![1.0; lt.texels()];
            let sol = pass.solve(ctx, &mut gt, &b, &x0, 60, 1e-5)?;
            let cpu = lt.solve(&b, &x0, 60, 1e-5)?;
            eprintln!(
                "GPU CG: {} iterations, residuals {:?} (CPU: {} iterations, {:?})",
                sol.iterations, sol.residuals, cpu.iterations, cpu.residuals
            );
            // f32 dots: allow rounding-level rises once the residual is tiny.
            let floor = 1e-6 * sol.residuals[0];
            for w in sol.residuals.windows(2) {
                assert!(
                    w[1] <= w[0] * (1.0 + 1e-4) + floor,
                    "residual rose: {:?}",
                    sol.residuals
                );
            }
            let last = *sol.residuals.last().unwrap();
            assert!(last < 1e-3 * sol.residuals[0], "{:?}", sol.residuals);
            let err = sol.x.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(err < 2e-2, "light map error {err} after {} iterations", sol.iterations);
            assert!(sol.iterations >= 1 && sol.iterations <= 60);
            eprintln!(
                "GPU CG: {} iterations, residual {:.3e} → {:.3e} (CPU: {} iterations, {:.3e})",
                sol.iterations,
                sol.residuals[0],
                last,
                cpu.iterations,
                cpu.residuals.last().unwrap()
            );
            // Zero iterations leave x0.
            let none = pass.solve(ctx, &mut gt, &b, &x0, 0, 1e-5)?;
            assert_eq!((none.iterations, none.x.clone()), (0, x0.clone()));
            assert!(pass.solve(ctx, &mut gt, &b[1..], &x0, 5, 1e-5).is_err());
            assert!(pass.solve(ctx, &mut gt, &b, &x0, 5, f64::NAN).is_err());
            Ok(())
        });
    }
}
