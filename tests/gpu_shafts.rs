//! The light-shaft raster and compute stages on lavapipe (validation on), each against
//! its CPU reference on the same inputs (the GPU's own upstream results are read back and
//! fed to the CPU twin, so every stage is checked on its own).

use glam::{Vec2, Vec3, Vec4};
use vastworld::camera::Camera;
use vastworld::gpu::testing::gpu_test;
use vastworld::passes::shafts::composite::composite;
use vastworld::passes::shafts::epipolar_minmax::{EpipolarMips, visibility_epipolar};
use vastworld::passes::shafts::frame::ShaftFrame;
use vastworld::passes::shafts::map::Map;
use vastworld::passes::shafts::raster::{CpuGBuffer, gbuffer, shadow_depth};
use vastworld::passes::shafts::render::{ShaftOptions, ShaftRenderer, Visibility};
use vastworld::passes::shafts::scatter::{MinMaxMips, visibility_minmax, visibility_naive};
use vastworld::passes::shafts::scene::{ShaftMaterial, ShaftScene, ShaftTexture, ShaftVertex};
use vastworld::passes::shafts::shadow_map::ShadowMap;

fn quad(s: &mut ShaftScene, corners: [Vec3; 4], color: Vec3, material: u32) {
    let n = (corners[1] - corners[0]).cross(corners[2] - corners[0]).normalize();
    let uv = [
        Vec2::new(0.0, 0.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(0.0, 1.0),
    ];
    for k in [0, 1, 2, 0, 2, 3] {
        s.indices.push(s.vertices.len() as u32);
        s.vertices.push(ShaftVertex {
            position: corners[k].into(),
            normal: n.into(),
            uv: uv[k].into(),
            color: color.into(),
            material,
        });
    }
}

fn slab(s: &mut ShaftScene, x0: f32, z0: f32, x1: f32, z1: f32, y: f32, color: Vec3) {
    quad(
        s,
        [
            Vec3::new(x0, y, z0),
            Vec3::new(x1, y, z0),
            Vec3::new(x1, y, z1),
            Vec3::new(x0, y, z1),
        ],
        color,
        0,
    );
}

/// A ground, a roof with a square opening (sun shafts through it) and a leaf card whose
/// checkerboard alpha texture lets light through half its texels.
pub fn roof_scene() -> ShaftScene {
    let mut s = ShaftScene {
        materials: vec![
            ShaftMaterial {
                cutoff: -1.0,
                alpha: 1.0,
                texture: -1,
                pad: 0,
            },
            ShaftMaterial {
                cutoff: 0.5,
                alpha: 1.0,
                texture: 0,
                pad: 0,
            },
        ],
        textures: vec![ShaftTexture {
            offset: 0,
            width: 8,
            height: 8,
            wrap: 0,
        }],
        ..Default::default()
    };
    s.texels = (0..64)
        .map(|k| {
            let (x, y) = (k % 8, k / 8);
            let a = if (x + y) % 2 == 0 { 255u32 } else { 0 };
            0x00_30_c0_40 | (a << 24)
        })
        .collect();
    slab(&mut s, -12.0, -12.0, 12.0, 12.0, 0.0, Vec3::new(0.6, 0.55, 0.5));
    let roof = Vec3::new(0.7, 0.3, 0.25);
    slab(&mut s, -8.0, -8.0, 8.0, -2.0, 6.0, roof);
    slab(&mut s, -8.0, 2.0, 8.0, 8.0, 6.0, roof);
    slab(&mut s, -8.0, -2.0, -2.0, 2.0, 6.0, roof);
    slab(&mut s, 2.0, -2.0, 8.0, 2.0, 6.0, roof);
    quad(
        &mut s,
        [
            Vec3::new(4.0, 3.0, -6.0),
            Vec3::new(7.0, 3.0, -6.0),
            Vec3::new(7.0, 3.0, -3.0),
            Vec3::new(4.0, 3.0, -3.0),
        ],
        Vec3::ONE,
        1,
    );
    s
}

fn frame(scene: &ShaftScene, w: u32, h: u32) -> ShaftFrame {
    let cam = Camera::look_at(
        Vec3::new(-14.0, 5.0, 16.0),
        Vec3::new(0.0, 2.5, 0.0),
        Vec3::Y,
        60.0,
        w,
        h,
    )
    .unwrap();
    let (lo, hi) = scene.bounds();
    let mut f = ShaftFrame::new(cam, Vec3::new(0.25, 1.0, 0.15), lo, hi).unwrap();
    f.medium.sigma_t = 0.08;
    f
}

/// Bounds of the largest per-pixel difference, beyond the fraction `close` allows: lavapipe
/// shows at most 4e-6; a GPU's fused arithmetic may flip a few samples of a naive march
/// (1/n each) or a texel edge of a min–max slab, never a whole shaft.
const WORST_MINMAX_VISIBILITY: f32 = 0.05;
const WORST_HETERO: f32 = 0.05;

fn close(a: &[f32], b: &[f32], tol: f32) -> f64 {
    a.iter().zip(b).filter(|(x, y)| (*x - *y).abs() <= tol).count() as f64 / a.len() as f64
}

/// The largest difference: the pixels `close` lets through may differ, but only so much
/// (a bug confined to a few pixels, shaft edges say, must still fail).
fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn shaft_stages_match_their_cpu_references() {
    let scene = roof_scene();
    let (w, h, size) = (96u32, 64u32, 128u32);
    let f = frame(&scene, w, h);
    gpu_test("shaft_stages_match_their_cpu_references", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let gs = r.upload(ctx, &scene, &[])?;
        let bits = ctx.limits().sub_pixel_precision_bits.clamp(1, 16);
        for vis in [Visibility::Naive(64), Visibility::MinMax, Visibility::Epipolar(512)] {
            let opts = ShaftOptions {
                shadow_size: size,
                visibility: vis,
                intermediates: true,
                ..Default::default()
            };
            let out = r.render(ctx, &gs, &f, &opts)?;
            // Shadow map (alpha cutout included).
            let gpu_shadow = out.shadow.unwrap();
            let cpu_shadow = shadow_depth(&scene, f.light.view_proj, size, bits);
            let a = close(&gpu_shadow.data, &cpu_shadow.data, 1e-5);
            assert!(a >= 0.999, "shadow map agreement {a}");
            let holes = cpu_shadow.data.iter().filter(|&&d| d == 1.0).count();
            assert!(holes > 0 && holes < cpu_shadow.data.len(), "the roof has an opening");
            // G-buffer.
            let vp = f.camera.view_proj(f.near, f.far).unwrap();
            let cg = gbuffer(&scene, vp, w, h, bits);
            let gd = out.depth.unwrap();
            let a = close(&gd.data, &cg.depth.data, 1e-5);
            assert!(a >= 0.999, "G-buffer depth agreement {a}");
            let (ga, gn) = (out.albedo.unwrap(), out.normal.unwrap());
            let same = |x: &[Vec4], y: &[Vec4]| {
                x.iter()
                    .zip(y)
                    .filter(|(p, q)| (**p - **q).abs().max_element() <= 1e-5)
                    .count() as f64
                    / x.len() as f64
            };
            assert!(same(&ga, &cg.albedo) >= 0.999 && same(&gn, &cg.normal) >= 0.999);
            // Visibility from the GPU's own shadow map and depth.
            let sm = ShadowMap {
                light: f.light,
                depth: gpu_shadow.clone(),
            };
            let ray_len = Map::from_fn(w, h, |i, j| f.ray_length(i, j, gd.get(i, j))).unwrap();
            let gv = out.visibility.unwrap();
            let cv = match vis {
                Visibility::Naive(n) => visibility_naive(&sm, &f.camera, &ray_len, n, f.bias).unwrap(),
                Visibility::MinMax => {
                    visibility_minmax(&sm, &MinMaxMips::build(&gpu_shadow), &f.camera, &ray_len, f.bias).unwrap()
                }
                Visibility::Epipolar(slices) => {
                    let e = sm.to_texel(f.camera.eye);
                    let mips = EpipolarMips::build(&gpu_shadow, Vec2::new(e.x, e.y), slices).unwrap();
                    visibility_epipolar(&sm, &mips, &f.camera, &ray_len, f.bias).unwrap()
                }
            };
            // Naive: one of 64 samples may fall on the other side of a texel edge or the
            // depth test under the GPU's fused arithmetic; min–max: float slab clipping.
            let tol = match vis {
                Visibility::Naive(n) => 1.01 / n as f32,
                Visibility::MinMax | Visibility::Epipolar(_) => 1e-3,
            };
            let a = close(&gv.data, &cv.data, tol);
            assert!(a >= 0.99, "{vis:?}: visibility agreement {a}");
            let w = max_diff(&gv.data, &cv.data);
            eprintln!("{vis:?}: visibility agreement {a}, worst |ΔV| {w}");
            let bound = match vis {
                Visibility::Naive(n) => 4.01 / n as f32,
                Visibility::MinMax | Visibility::Epipolar(_) => WORST_MINMAX_VISIBILITY,
            };
            assert!(w <= bound, "{vis:?}: worst |ΔV| {w}, bound {bound}");
            if let Visibility::Epipolar(_) = vis {
                // Against the exact 2D lit fraction: only the snap to the nearest row differs.
                let exact =
                    visibility_minmax(&sm, &MinMaxMips::build(&gpu_shadow), &f.camera, &ray_len, f.bias).unwrap();
                let mean: f32 =
                    cv.data.iter().zip(&exact.data).map(|(a, b)| (a - b).abs()).sum::<f32>() / cv.data.len() as f32;
                let near = close(&cv.data, &exact.data, 0.05);
                eprintln!("epipolar vs exact: mean |ΔV| {mean:.2e}, {near:.4} within 0.05");
                assert!(
                    mean < 0.01 && near >= 0.97,
                    "epipolar vs exact: mean {mean}, within 0.05: {near}"
                );
            }
            let partly = gv.data.iter().filter(|&&v| v > 0.05 && v < 0.95).count();
            assert!(partly > 50, "{vis:?}: the view sees light shafts ({partly} px)");
            // Composite from the GPU's inputs.
            let g = CpuGBuffer {
                depth: gd,
                albedo: ga,
                normal: gn,
            };
            let cc = composite(&f, &gpu_shadow, &g, &gv, Default::default());
            let bad = out
                .color
                .iter()
                .zip(&cc)
                .filter(|(p, q)| (**p - **q).abs().max_element() > 1e-3 * q.max_element().max(1.0))
                .count();
            assert!(bad * 1000 <= cc.len(), "{vis:?}: {bad} composite pixels differ");
            eprintln!(
                "{vis:?}: {:?}",
                out.timings.iter().map(|t| (&t.name, t.ms)).collect::<Vec<_>>()
            );
        }
        Ok(())
    });
}

/// The occluder manipulations inside a frame: the scattering shadow map is the CPU's
/// closing / epipolar closure / hole composition of the GPU's own shadow map, and the
/// surface image does not change (surfaces keep the original shadow map): with σt = 0
/// the frames are identical, with σt > 0 the epipolar dilation darkens the shafts.
#[test]
fn occluder_manipulations_change_only_the_scattering() {
    use vastworld::passes::shafts::epipolar::{epipolar_closing, epipolar_dilate, epipole};
    use vastworld::passes::shafts::morph::closing;
    use vastworld::passes::shafts::noise::{HoleParams, apply_holes, hole_map};
    use vastworld::passes::shafts::render::{Epipolar, Occluders};
    let scene = roof_scene();
    let (w, h, size) = (64u32, 48u32, 128u32);
    let f = frame(&scene, w, h);
    let holes = HoleParams {
        frequency: 1.5,
        octaves: 3,
        persistence: 0.5,
        threshold: 0.45,
        grid: 8.0,
        seed: 3,
    };
    gpu_test("occluder_manipulations_change_only_the_scattering", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let gs = r.upload(ctx, &scene, &[])?;
        let run = |occ: Occluders, f: &ShaftFrame| {
            r.render(
                ctx,
                &gs,
                f,
                &ShaftOptions {
                    shadow_size: size,
                    visibility: Visibility::MinMax,
                    occluders: occ,
                    intermediates: true,
                    // Cut into separate submissions: the result must not depend on it.
                    stage_wall: true,
                },
            )
        };
        let plain = run(Occluders::default(), &f)?;
        let sm = plain.shadow.clone().unwrap();
        let l = epipole(
            &ShadowMap {
                light: f.light,
                depth: sm.clone(),
            },
            f.camera.eye,
        );
        let cases: Vec<(Occluders, Map)> = vec![
            (
                Occluders {
                    fill: Some(3.0),
                    ..Default::default()
                },
                closing(&sm, 3.0).unwrap(),
            ),
            (
                Occluders {
                    fill: Some(2.0),
                    epipolar: Some(Epipolar::Close(9)),
                    ..Default::default()
                },
                epipolar_closing(&closing(&sm, 2.0).unwrap(), l, 9).unwrap(),
            ),
            (
                Occluders {
                    holes: Some(holes),
                    holes_angle: Some(0.7),
                    ..Default::default()
                },
                apply_holes(&sm, &hole_map(size, size, &holes, Some(0.7)).unwrap()).unwrap(),
            ),
        ];
        for (k, (occ, want)) in cases.into_iter().enumerate() {
            let out = run(occ, &f)?;
            let got = out.scatter_shadow.unwrap();
            let same = close(&got.data, &want.data, 0.0);
            assert!(same >= 0.999, "case {k}: scattering shadow map agreement {same}");
            assert_eq!(
                out.shadow.unwrap().data,
                sm.data,
                "case {k}: the original map is untouched"
            );
        }
        // Epipolar dilation: surfaces unchanged (σt = 0), shafts darker (σt > 0).
        let dilate = Occluders {
            epipolar: Some(Epipolar::Dilate(12)),
            ..Default::default()
        };
        let mut clear = f;
        clear.medium.sigma_t = 0.0;
        let (a, b) = (run(Occluders::default(), &clear)?, run(dilate.clone(), &clear)?);
        assert_eq!(
            a.color, b.color,
            "with no medium the dilation must not change the image"
        );
        let d = run(dilate, &f)?;
        let want = epipolar_dilate(&sm, l, 12).unwrap();
        assert!(close(&d.scatter_shadow.unwrap().data, &want.data, 0.0) >= 0.999);
        let (v0, v1): (f32, f32) = (
            plain.visibility.unwrap().data.iter().sum(),
            d.visibility.unwrap().data.iter().sum(),
        );
        assert!(
            v1 < v0 * 0.99,
            "the dilated occluders cast longer volumetric shadows: {v1} vs {v0}"
        );
        Ok(())
    });
}

/// The color stages inside a frame: the TF tint is the CPU lookup at the GPU's (V̄,
/// linearized depth), and the heterogeneity term is the CPU's ray average at low
/// resolution, brought back by the CPU's depth-aware upsampling.
#[test]
fn transfer_function_and_heterogeneity_in_the_frame() {
    use vastworld::passes::shafts::gpu_hetero::GpuHeteroVolumes;
    use vastworld::passes::shafts::gpu_tf::GpuTf;
    use vastworld::passes::shafts::hetero::{BlendVolumes, Bounds, NoiseVolume, Strokes, heterogeneity_image};
    use vastworld::passes::shafts::render::{HeteroStage, ShaftExtras};
    use vastworld::passes::shafts::tf::{TransferFunction, linearize_depth};
    use vastworld::passes::shafts::upsample::{depth_at_low_res, upsample};
    let scene = roof_scene();
    let (w, h, size) = (64u32, 48u32, 128u32);
    let f = frame(&scene, w, h);
    let tf = TransferFunction::from_json(
        r#"{"width":16,"height":8,"layers":[{"blend":"alpha","layer":{"type":"gradient","from":[0,0],"to":[1,1],
            "color0":[1,0.4,0.1,1],"color1":[0.2,0.5,1,1]}}]}"#,
    )
    .unwrap()
    .bake()
    .unwrap();
    let (lo, hi) = scene.bounds();
    let bounds = Bounds {
        min: lo - Vec3::splat(1.0),
        max: hi + Vec3::splat(1.0),
    };
    let noise = NoiseVolume::perlin(16, 3.0, 5).unwrap();
    let mut blend = BlendVolumes::new(16, 0.8, 0.0, 1.0).unwrap();
    let strokes = Strokes::from_json(
        r#"{"strokes":[{"volume":"intensity","pixel":[30,20],"depth":12,"size":[6,6,8],"opacity":1,"hardness":0.3,"value":3}]}"#,
    )
    .unwrap();
    blend.paint(&bounds, &f.camera, &strokes).unwrap();
    gpu_test("transfer_function_and_heterogeneity_in_the_frame", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let gs = r.upload(ctx, &scene, &[])?;
        let gtf = GpuTf::upload(ctx, &tf)?;
        let vols = GpuHeteroVolumes::upload(ctx, &noise, &blend)?;
        for down in [1u32, 2, 4] {
            let extras = ShaftExtras {
                lightmap: None,
                surface: None,
                tf: Some(&gtf),
                hetero: Some(HeteroStage {
                    volumes: &vols,
                    bounds,
                    steps: 32,
                    downsample: down,
                    sigma: 0.02,
                }),
            };
            let opts = ShaftOptions {
                shadow_size: size,
                visibility: Visibility::MinMax,
                intermediates: true,
                ..Default::default()
            };
            let out = r.render_with(ctx, &gs, &f, &opts, &extras)?;
            let (depth, vis) = (out.depth.unwrap(), out.visibility.unwrap());
            let lin = Map::from_fn(w, h, |i, j| linearize_depth(depth.get(i, j), f.near, f.far)).unwrap();
            // TF tint.
            let tint = out.tint.unwrap();
            let mut worst = 0.0f32;
            for (k, t) in tint.iter().enumerate() {
                let want = tf.lookup(vis.data[k], lin.data[k]);
                worst = worst.max((*t - Vec4::from(want)).abs().max_element());
            }
            assert!(worst <= 1e-4, "TF tint differs by {worst}");
            // Heterogeneity at 1/down resolution, upsampled.
            let (lw, lh) = (w.div_ceil(down), h.div_ceil(down));
            let low_cam = Camera::look_at(
                f.camera.eye,
                f.camera.eye + f.camera.forward,
                f.camera.up,
                f.camera.fovy.to_degrees(),
                lw,
                lh,
            )
            .unwrap();
            let low_depth = depth_at_low_res(&depth, lw, lh).unwrap();
            let mut lf = f;
            lf.camera = low_cam;
            let low_len = Map::from_fn(lw, lh, |i, j| lf.ray_length(i, j, low_depth.get(i, j))).unwrap();
            let low_h = heterogeneity_image(&noise, &blend, &bounds, &low_cam, &low_len, 32).unwrap();
            let want = if down == 1 {
                low_h
            } else {
                let low_lin = Map::from_fn(lw, lh, |i, j| linearize_depth(low_depth.get(i, j), f.near, f.far)).unwrap();
                upsample(&low_h, &low_lin, &lin, 0.02).unwrap()
            };
            let got = out.hetero.unwrap();
            let a = close(&got.data, &want.data, 2e-3);
            assert!(a >= 0.99, "downsample {down}: heterogeneity agreement {a}");
            let w = max_diff(&got.data, &want.data);
            eprintln!("downsample {down}: heterogeneity agreement {a}, worst {w}");
            assert!(
                w <= WORST_HETERO,
                "downsample {down}: worst heterogeneity difference {w}"
            );
            let spread =
                got.data.iter().cloned().fold(f32::MIN, f32::max) - got.data.iter().cloned().fold(f32::MAX, f32::min);
            assert!(
                spread > 0.05,
                "downsample {down}: the painted intensity shows ({spread})"
            );
        }
        Ok(())
    });
}

/// Scattering with a light map: the GPU in-scattering S of every pixel equals the CPU
/// light-transport operator T applied to the same light map (the operator the CG solve
/// inverts), and the composite uses Lᵢ·S.
#[test]
fn lightmap_scattering_matches_the_transport_operator() {
    use vastworld::passes::shafts::gpu_map::GpuMap;
    use vastworld::passes::shafts::lightmap::{LightTransport, rays_from_pixels};
    use vastworld::passes::shafts::render::ShaftExtras;
    let scene = roof_scene();
    let (w, h, size, n, steps) = (48u32, 32u32, 128u32, 8u32, 24u32);
    let f = frame(&scene, w, h);
    let x = Map::from_fn(n, n, |i, j| 0.25 + ((i * 7 + j * 3) % 5) as f32 * 0.4).unwrap();
    gpu_test("lightmap_scattering_matches_the_transport_operator", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let gs = r.upload(ctx, &scene, &[])?;
        let gx = GpuMap::upload(ctx, "light map", &x)?;
        let extras = ShaftExtras {
            lightmap: Some((&gx, steps)),
            ..Default::default()
        };
        let opts = ShaftOptions {
            shadow_size: size,
            intermediates: true,
            ..Default::default()
        };
        let out = r.render_with(ctx, &gs, &f, &opts, &extras)?;
        let depth = out.depth.unwrap();
        let ray_len = Map::from_fn(w, h, |i, j| f.ray_length(i, j, depth.get(i, j))).unwrap();
        let pixels: Vec<(u32, u32)> = (0..h).flat_map(|j| (0..w).map(move |i| (i, j))).collect();
        let sm = ShadowMap {
            light: f.light,
            depth: out.scatter_shadow.unwrap(),
        };
        let lt = LightTransport::new(
            &sm,
            f.medium,
            n,
            n,
            steps,
            f.bias,
            rays_from_pixels(&f.camera, &ray_len, &pixels).unwrap(),
        )
        .unwrap();
        let want = lt.apply(&x.data);
        let got = out.lm_scatter.unwrap();
        let scale = want.iter().cloned().fold(0.0f32, f32::max);
        assert!(scale > 0.0, "the light map lights the medium");
        let bad = got
            .data
            .iter()
            .zip(&want)
            .filter(|(g, c)| (**g - **c).abs() > 1e-3 * scale)
            .count();
        assert!(
            bad * 100 <= want.len(),
            "{bad} of {} pixels differ from T x",
            want.len()
        );
        Ok(())
    });
}

/// A sphere over the ground (seed: a sphere's volumetric shadow grows under epipolar
/// dilation while its surface image is unchanged).
fn sphere_scene() -> ShaftScene {
    let mut s = ShaftScene {
        materials: vec![ShaftMaterial {
            cutoff: -1.0,
            alpha: 1.0,
            texture: -1,
            pad: 0,
        }],
        ..Default::default()
    };
    slab(&mut s, -12.0, -12.0, 12.0, 12.0, 0.0, Vec3::new(0.6, 0.6, 0.6));
    let (c, r, n) = (Vec3::new(0.0, 5.0, 0.0), 2.0f32, 16);
    let p = |i: u32, j: u32| {
        let (th, ph) = (
            std::f32::consts::PI * i as f32 / n as f32,
            std::f32::consts::TAU * j as f32 / n as f32,
        );
        c + r * Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
    };
    for i in 0..n {
        for j in 0..n {
            quad(
                &mut s,
                [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)],
                Vec3::new(0.8, 0.3, 0.3),
                0,
            );
        }
    }
    s
}

#[test]
fn epipolar_dilation_grows_a_spheres_volumetric_shadow_only() {
    use vastworld::passes::shafts::render::{Epipolar, Occluders};
    let scene = sphere_scene();
    let f = frame(&scene, 64, 48);
    gpu_test("epipolar_dilation_grows_a_spheres_volumetric_shadow_only", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let gs = r.upload(ctx, &scene, &[])?;
        let run = |k: Option<u32>, f: &ShaftFrame| {
            r.render(
                ctx,
                &gs,
                f,
                &ShaftOptions {
                    shadow_size: 128,
                    visibility: Visibility::Naive(256),
                    occluders: Occluders {
                        epipolar: k.map(Epipolar::Dilate),
                        ..Default::default()
                    },
                    intermediates: true,
                    stage_wall: false,
                },
            )
        };
        let mut clear = f;
        clear.medium.sigma_t = 0.0;
        assert_eq!(
            run(None, &clear)?.color,
            run(Some(10), &clear)?.color,
            "surfaces keep the original map"
        );
        let shadowed = |o: &vastworld::passes::shafts::render::ShaftOutput| {
            o.visibility.as_ref().unwrap().data.iter().map(|v| 1.0 - v).sum::<f32>()
        };
        let (s0, s1, s2) = (
            shadowed(&run(None, &f)?),
            shadowed(&run(Some(6), &f)?),
            shadowed(&run(Some(14), &f)?),
        );
        assert!(s0 > 0.0, "the sphere casts a volumetric shadow");
        assert!(
            s1 > s0 * 1.02 && s2 > s1 * 1.02,
            "the shadow grows with the kernel: {s0} {s1} {s2}"
        );
        Ok(())
    });
}

/// Lavapipe's loop limit: there, min–max visibility over a shadow map past 4096² and naive
/// marching past 60,000 steps are refused before any work, with the reason (other devices
/// have no such limit, and the test checks nothing there).
#[test]
fn loop_limit_parameters_are_errors() {
    let scene = roof_scene();
    let f = frame(&scene, 8, 8);
    gpu_test("loop_limit_parameters_are_errors", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let gs = r.upload(ctx, &scene, &[])?;
        let naive = ShaftOptions {
            visibility: Visibility::Naive(60_001),
            ..Default::default()
        };
        if !ctx.info().has_loop_limit() {
            return Ok(());
        }
        let err = |o: &ShaftOptions| match r.render(ctx, &gs, &f, o) {
            Ok(_) => panic!("{:?} on lavapipe: expected an error", o.visibility),
            Err(e) => e.to_string(),
        };
        let e = err(&naive);
        assert!(e.contains("at most 60000 on lavapipe"), "{e}");
        let minmax = ShaftOptions {
            shadow_size: 8192,
            visibility: Visibility::MinMax,
            ..Default::default()
        };
        let e = err(&minmax);
        assert!(e.contains("4096") && e.contains("65,535 loop iterations"), "{e}");
        Ok(())
    });
}
