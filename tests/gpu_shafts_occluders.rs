//! The GPU occluder-manipulation passes of the light shafts (2D closing, 1D epipolar
//! dilation/closure, Perlin holes) against their CPU references on lavapipe, validation on.
//!
//! Metrics: the 2D morphology and the max/min compositions are exact everywhere (min/max
//! of the same f32 values). The epipolar and noise shaders repeat the CPU's f32 operations
//! in order under `precise` (no fused multiply-add, no reassociation) and take the
//! gradients and octave weights pⁱ from CPU tables (no GPU sin/cos/pow). Left are sqrt and
//! division, which lavapipe rounds correctly like the CPU, so there the epipolar passes
//! must match bit for bit (and the hole maps do). Vulkan allows other devices 2.5 ulp for
//! division and ~3 ulp for sqrt: a sample position can then land an ulp across a texel
//! edge and pick the neighbor, so where the rounding probe finds them inexact
//! (passes::selftest::gpu_rounding) the epipolar maps need ≥ 99.9 % identical texels. Hole maps: ≥ 99.9 % identical texels and
//! |N_gpu − N_cpu| < 1e-4 on any device (an ulp in the lookup position moves N by ~1e-6
//! and flips only texels whose noise sits on the threshold).

use glam::{Vec2, Vec3};
use vastworld::gpu::testing::gpu_test;
use vastworld::gpu::{GpuContext, Timing};
use vastworld::passes::shafts::Map;
use vastworld::passes::shafts::epipolar::{epipolar_closing, epipolar_dilate, epipolar_erode};
use vastworld::passes::shafts::gpu_epipolar::{EpipolarFilter, EpipolarPass};
use vastworld::passes::shafts::gpu_map::GpuMap;
use vastworld::passes::shafts::gpu_morph::{MorphFilter, MorphPass};
use vastworld::passes::shafts::gpu_noise::{GpuNoiseTables, HolesPass};
use vastworld::passes::shafts::gpu_occluders::compare_closing;
use vastworld::passes::shafts::morph::{closing, dilate, erode};
use vastworld::passes::shafts::noise::{HoleParams, Perlin, animated_fbm, apply_holes, compose_min, fbm, hole_map};

/// splitmix64-driven uniform floats in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Random occluder blobs (depths 0.2–0.7) with holes over the far plane, plus per-texel
/// jitter so min/max ties are rare.
fn random_map(w: u32, h: u32, seed: u64) -> Map {
    let mut rng = Rng(seed);
    let blobs: Vec<(f32, f32, f32, f32)> = (0..12)
        .map(|_| {
            (
                rng.next() * w as f32,
                rng.next() * h as f32,
                2.0 + rng.next() * 0.15 * w.max(h) as f32,
                0.2 + 0.5 * rng.next(),
            )
        })
        .collect();
    let jitter: Vec<f32> = (0..w * h).map(|_| rng.next()).collect();
    Map::from_fn(w, h, |i, j| {
        let mut z = 1.0f32;
        for &(x, y, r, d) in &blobs {
            let rho = ((i as f32 - x).powi(2) + (j as f32 - y).powi(2)).sqrt();
            if rho < r && (rho < 0.4 * r || rho > 0.7 * r) {
                z = z.min(d);
            }
        }
        let jit = jitter[(j * w + i) as usize];
        if jit < 0.03 { 1.0 } else { z - 0.01 * jit }
    })
    .unwrap()
}

/// Seed Fig. 5.3: a torus seen from the light, a ring of depth 0.5 with 6 ≤ ρ ≤ 10 texels
/// around texel (32, 32) over the far plane.
fn ring() -> Map {
    Map::from_fn(64, 64, |i, j| {
        let rho = ((i as f32 - 32.0).powi(2) + (j as f32 - 32.0).powi(2)).sqrt();
        if (6.0..=10.0).contains(&rho) { 0.5 } else { 1.0 }
    })
    .unwrap()
}

fn open_hole_texels(m: &Map) -> usize {
    (0..64u32)
        .flat_map(|j| (0..64u32).map(move |i| (i, j)))
        .filter(|&(i, j)| ((i as f32 - 32.0).powi(2) + (j as f32 - 32.0).powi(2)) < 36.0)
        .filter(|&(i, j)| m.get(i, j) == 1.0)
        .count()
}

fn differing(a: &Map, b: &Map) -> Vec<(u32, u32, f32, f32)> {
    assert_eq!((a.width, a.height), (b.width, b.height));
    (0..a.height)
        .flat_map(|j| (0..a.width).map(move |i| (i, j)))
        .filter(|&(i, j)| a.get(i, j).to_bits() != b.get(i, j).to_bits())
        .map(|(i, j)| (i, j, a.get(i, j), b.get(i, j)))
        .take(8)
        .collect()
}

fn assert_same(gpu: &Map, cpu: &Map, what: &str) {
    let d = differing(gpu, cpu);
    assert!(d.is_empty(), "{what}: GPU ≠ CPU at (i, j, gpu, cpu) {d:?}");
}

/// Whether the device rounds sqrt and division correctly, as the CPU does (probed; lavapipe
/// does). Probed once per test process: every test runs on the same device.
fn exact_device(ctx: &GpuContext) -> bool {
    static EXACT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *EXACT.get_or_init(|| vastworld::passes::selftest::gpu_rounding::bit_exact_device(ctx).expect("rounding probe"))
}

/// Values computed through sqrt and division: exact on an exact device, else within 1e-5.
fn assert_values(exact: bool, got: &[f32], want: &[f32], what: &str) {
    let ok = got.len() == want.len()
        && got
            .iter()
            .zip(want)
            .all(|(g, w)| if exact { g == w } else { (g - w).abs() <= 1e-5 });
    assert!(ok, "{what}: {got:?}, expected {want:?}");
}

/// Bit-identical on lavapipe, ≥ 99.9 % identical texels elsewhere (see the header).
fn assert_epipolar_same(ctx: &GpuContext, gpu: &Map, cpu: &Map, what: &str) {
    if exact_device(ctx) {
        return assert_same(gpu, cpu, what);
    }
    let same = gpu.data.iter().zip(&cpu.data).filter(|(a, b)| a == b).count();
    assert!(
        same as f64 >= 0.999 * cpu.data.len() as f64,
        "{what}: {same}/{} identical",
        cpu.data.len()
    );
}

fn names(t: &[Timing]) -> Vec<&str> {
    t.iter().map(|t| t.name.as_str()).collect()
}

#[test]
fn closing_2d_matches_cpu_exactly() {
    gpu_test("closing_2d_matches_cpu_exactly", |ctx| {
        let pass = MorphPass::new(ctx)?;
        // Seed Fig. 5.3 on the GPU: the torus hole (ρ < 6) closes at r = 6, not at 5.9.
        let x = ring();
        assert_eq!(open_hole_texels(&x), 109);
        let c6 = pass.run_closing(ctx, &x, 6.0)?;
        assert_eq!(open_hole_texels(&c6.map), 0, "r = 6 fills the hole");
        assert_same(&c6.map, &closing(&x, 6.0)?, "ring r=6");
        let c59 = pass.run_closing(ctx, &x, 5.9)?;
        assert_eq!(c59.map.get(32, 32), 1.0, "r = 5.9 leaves the center open");
        assert!(open_hole_texels(&c59.map) > 0);
        assert_same(&c59.map, &closing(&x, 5.9)?, "ring r=5.9");
        assert_eq!(names(&c6.timings), ["closing 2D r=6"]);

        for (w, h, seed) in [(64, 64, 1), (97, 61, 2), (256, 200, 3)] {
            let m = random_map(w, h, seed);
            for r in [0.0, 1.0, 1.5, 2.9, 7.0, 12.5] {
                let c = pass.run_closing(ctx, &m, r)?;
                assert_same(&c.map, &closing(&m, r)?, &format!("closing {w}x{h} r={r}"));
                assert!(c.map != m || r == 0.0, "the closing changes something");
                let d = pass.run_filter(ctx, &m, MorphFilter::Dilate, r)?;
                assert_same(&d.map, &dilate(&m, r)?, &format!("dilate {w}x{h} r={r}"));
                let e = pass.run_filter(ctx, &m, MorphFilter::Erode, r)?;
                assert_same(&e.map, &erode(&m, r)?, &format!("erode {w}x{h} r={r}"));
            }
        }
        // A radius as large as the map (every row's disc clipped by the edges).
        let m = random_map(40, 24, 9);
        assert_same(&pass.run_closing(ctx, &m, 40.0)?.map, &closing(&m, 40.0)?, "r = side");
        // Lavapipe's loop limit: a radius past 128 is refused on lavapipe, with the reason.
        if ctx.info().has_loop_limit() {
            let big = random_map(200, 200, 4);
            let e = pass
                .run_closing(ctx, &big, 150.0)
                .err()
                .expect("r = 150 on lavapipe")
                .to_string();
            assert!(e.contains("150") && e.contains("65,535 loop iterations"), "{e}");
        }
        Ok(())
    });
}

fn single(z: f32) -> Map {
    let mut m = Map::new(16, 16, 1.0).unwrap();
    m.set(6, 8, z);
    m
}

#[test]
fn epipolar_passes_match_cpu() {
    gpu_test("epipolar_passes_match_cpu", |ctx| {
        let pass = EpipolarPass::new(ctx)?;
        // A single-texel wedge: epipole at the center of texel (2, 8), camera depth 0, the
        // occluder (6, 8) at depth 0.5: texel (i, 8) behind it gets (i − 2)/8.
        let l = Vec3::new(2.5, 8.5, 0.0);
        let d = pass.run_filter(ctx, &single(0.5), EpipolarFilter::Dilate, l, 16)?;
        let row: Vec<f32> = (0..16).map(|i| d.map.get(i, 8)).collect();
        let exact = exact_device(ctx);
        assert_eq!(&row[..7], &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5]);
        assert_values(
            exact,
            &row[7..],
            &[0.625, 0.75, 0.875, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
            "wedge row",
        );
        for j in 0..16 {
            for i in 0..16 {
                if d.map.get(i, j) != single(0.5).get(i, j) {
                    let (dx, dy) = (i as f32 + 0.5 - l.x, j as f32 + 0.5 - l.y);
                    assert!(
                        i > 6 && dy.abs() / dx <= 0.5 / 3.5 + 0.1,
                        "({i}, {j}) outside the wedge"
                    );
                }
            }
        }
        assert_epipolar_same(ctx, &d.map, &epipolar_dilate(&single(0.5), l, 16)?, "wedge k=16");
        assert_eq!(names(&d.timings), ["epipolar dilate k=16"]);
        let d3 = pass.run_filter(ctx, &single(0.5), EpipolarFilter::Dilate, l, 3)?;
        assert_values(exact, &[d3.map.get(8, 8), d3.map.get(9, 8)], &[0.75, 1.0], "k=3");
        // Camera beyond the occluder (z_l = 1): 1 − (i − 2)/8.
        let d = pass.run_filter(ctx, &single(0.5), EpipolarFilter::Dilate, Vec3::new(2.5, 8.5, 1.0), 5)?;
        let row: Vec<f32> = (6..11).map(|i| d.map.get(i, 8)).collect();
        assert_values(exact, &row, &[0.5, 0.375, 0.25, 0.125, 0.0], "camera beyond");

        // The closure fills a gap of 2 with kernel 3, not with kernel 2.
        let mut m = Map::new(16, 16, 1.0)?;
        m.set(6, 8, 0.5);
        m.set(9, 8, 0.5);
        let l = Vec3::new(2.5, 8.5, 0.5);
        let c = pass.run_closing(ctx, &m, l, 3)?;
        assert_eq!((c.map.get(7, 8), c.map.get(8, 8)), (0.5, 0.5));
        assert_eq!(names(&c.timings), ["epipolar closure k=3"]);
        assert_eq!(pass.run_closing(ctx, &m, l, 2)?.map.get(8, 8), 1.0);

        // Random maps, epipoles inside, outside, on a texel center and off-axis, with the
        // camera nearer or farther than the occluders.
        let mut total = 0usize;
        for (w, h, seed) in [(64, 64, 11), (120, 77, 12), (256, 256, 13)] {
            let m = random_map(w, h, seed);
            let (fw, fh) = (w as f32, h as f32);
            let eps = [
                Vec3::new(0.37 * fw, 0.61 * fh, 0.1),
                Vec3::new(-0.8 * fw, 0.3 * fh, 0.0),
                Vec3::new(1.7 * fw, -0.9 * fh, 0.9),
                Vec3::new(10.5, 20.5, 0.45),
                Vec3::new(0.5 * fw + 0.123, 1.2 * fh, 1.3),
            ];
            for l in eps {
                for k in [1, 2, 7, 31] {
                    let cases = [
                        (EpipolarFilter::Dilate, epipolar_dilate(&m, l, k)?),
                        (EpipolarFilter::Erode, epipolar_erode(&m, l, k)?),
                    ];
                    for (f, cpu) in cases {
                        let gpu = pass.run_filter(ctx, &m, f, l, k)?;
                        assert_epipolar_same(ctx, &gpu.map, &cpu, &format!("{f:?} {w}x{h} l={l} k={k}"));
                    }
                    let gpu = pass.run_closing(ctx, &m, l, k)?;
                    assert_epipolar_same(
                        ctx,
                        &gpu.map,
                        &epipolar_closing(&m, l, k)?,
                        &format!("closure {w}x{h} l={l} k={k}"),
                    );
                    total += 3;
                }
            }
        }
        eprintln!(
            "{total} epipolar maps checked against the CPU (exact: {})",
            exact_device(ctx)
        );
        Ok(())
    });
}

fn hole_params() -> HoleParams {
    HoleParams {
        frequency: 0.3,
        octaves: 5,
        persistence: 0.5,
        threshold: 0.35,
        grid: 32.0,
        seed: 7,
    }
}

/// The CPU fBm of every texel as noise.rs's hole_map evaluates it.
fn cpu_noise(w: u32, h: u32, p: &HoleParams, angle: Option<f32>) -> Map {
    let perlin = Perlin::new(p.seed);
    Map::from_fn(w, h, |i, j| {
        let q = Vec2::new((i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32) * p.grid * p.frequency;
        match angle {
            Some(a) => animated_fbm(&perlin, p, q, a),
            None => fbm(&perlin, q, p.octaves, p.persistence),
        }
    })
    .unwrap()
}

fn check_hole_map(ctx: &GpuContext, pass: &HolesPass, w: u32, h: u32, p: &HoleParams, angle: Option<f32>) -> Map {
    let gpu = pass.run_hole_map(ctx, w, h, p, angle).unwrap();
    let cpu = hole_map(w, h, p, angle).unwrap();
    let noise = cpu_noise(w, h, p, angle);
    let n = cpu.data.len();
    let same = gpu.holes.data.iter().zip(&cpu.data).filter(|(a, b)| a == b).count();
    let exact = gpu.noise.data.iter().zip(&noise.data).filter(|(a, b)| a == b).count();
    let worst = gpu
        .noise
        .data
        .iter()
        .zip(&noise.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    eprintln!(
        "hole map {w}x{h} angle {angle:?}: {same}/{n} texels identical, noise bit-exact on {exact}, max |ΔN| {worst:e}"
    );
    assert!(same as f64 >= 0.999 * n as f64, "{same}/{n} identical hole texels");
    assert!(worst < 1e-4, "max |ΔN| = {worst}");
    let frac = cpu.data.iter().sum::<f32>() / n as f32;
    assert!(frac > 0.05 && frac < 0.95, "holes cover {frac}");
    assert_eq!(gpu.timings.len(), 1);
    gpu.holes
}

#[test]
fn perlin_holes_match_cpu() {
    gpu_test("perlin_holes_match_cpu", |ctx| {
        let pass = HolesPass::new(ctx)?;
        let p = hole_params();
        check_hole_map(ctx, &pass, 48, 40, &p, None);
        check_hole_map(ctx, &pass, 256, 256, &p, None);
        let p2 = HoleParams {
            frequency: 1.7,
            octaves: 8,
            persistence: 0.7,
            threshold: 0.39,
            grid: 20.0,
            seed: 12345,
        };
        check_hole_map(ctx, &pass, 200, 131, &p2, None);
        let h0 = check_hole_map(ctx, &pass, 128, 128, &p, Some(0.0));
        let h1 = check_hole_map(ctx, &pass, 128, 128, &p, Some(1.0));
        check_hole_map(ctx, &pass, 97, 64, &p2, Some(-2.5));
        assert_ne!(h0, h1, "the holes move with the angle");

        // Holes on chosen objects: their own shadow map holed by max, composed by min
        // with the rest of the scene; exact against the CPU compositions of the GPU holes.
        let objects = random_map(128, 96, 21);
        let rest = Map::from_fn(128, 96, |i, j| if (i / 16 + j / 16) % 3 == 0 { 0.6 } else { 1.0 })?;
        let out = pass.run_holes_on_objects(ctx, &rest, &objects, &p, Some(0.7))?;
        let cpu_holes = hole_map(128, 96, &p, Some(0.7))?;
        let same = out
            .holes
            .data
            .iter()
            .zip(&cpu_holes.data)
            .filter(|(a, b)| a == b)
            .count();
        assert!(same as f64 >= 0.999 * cpu_holes.data.len() as f64);
        let holed = apply_holes(&objects, &out.holes)?;
        assert_same(&out.holed_objects, &holed, "apply_holes");
        assert_same(&out.shadow_map, &compose_min(&rest, &holed)?, "compose_min");
        assert!(out.holed_objects != objects, "some object texels became holes");
        assert_eq!(
            names(&out.timings),
            ["hole map animated", "apply holes (max)", "compose (min)"]
        );
        Ok(())
    });
}

#[test]
fn bad_parameters_fail_before_gpu_work() {
    gpu_test("bad_parameters_fail_before_gpu_work", |ctx| {
        let morph = MorphPass::new(ctx)?;
        let epi = EpipolarPass::new(ctx)?;
        let holes = HolesPass::new(ctx)?;
        let m = ring();
        let err = |e: anyhow::Result<()>| e.unwrap_err().to_string();
        let e = err(morph.run_closing(ctx, &m, 65.0).map(|_| ()).map_err(Into::into));
        assert!(e.contains("larger than"), "{e}");
        assert!(morph.run_closing(ctx, &m, f32::NAN).is_err());
        assert!(morph.run_filter(ctx, &m, MorphFilter::Erode, -1.0).is_err());
        let e = err(epi.run_closing(ctx, &m, Vec3::ZERO, 0).map(|_| ()).map_err(Into::into));
        assert!(e.contains("kernel 0"), "{e}");
        assert!(epi.run_closing(ctx, &m, Vec3::ZERO, 65).is_err());
        let e = err(epi
            .run_closing(ctx, &m, Vec3::splat(f32::NAN), 3)
            .map(|_| ())
            .map_err(Into::into));
        assert!(e.contains("not finite"), "{e}");
        let p = hole_params();
        let bad = HoleParams {
            frequency: f32::NAN,
            ..p
        };
        let e = err(holes
            .run_hole_map(ctx, 8, 8, &bad, None)
            .map(|_| ())
            .map_err(Into::into));
        assert!(e.contains("frequency"), "{e}");
        assert!(
            holes
                .run_hole_map(ctx, 8, 8, &HoleParams { octaves: 0, ..p }, None)
                .is_err()
        );
        assert!(holes.run_hole_map(ctx, 8, 8, &p, Some(f32::INFINITY)).is_err());
        assert!(holes.run_hole_map(ctx, 0, 8, &p, None).is_err());
        let (a, b) = (Map::new(8, 8, 0.0)?, Map::new(8, 9, 0.0)?);
        assert!(holes.run_holes_on_objects(ctx, &a, &b, &p, None).is_err());

        // record_* reject bad inputs before recording anything.
        let a = GpuMap::upload(ctx, "a", &m)?;
        let small = GpuMap::new(ctx, "small", 8, 8)?;
        let tables = GpuNoiseTables::upload(ctx, &p)?;
        let other = HoleParams { seed: 8, ..p };
        let done = vastworld::gpu::Frame::run(ctx, |f| {
            assert!(morph.record_closing(f, &a, &a, &small, 2.0).is_err());
            assert!(
                epi.record_filter(f, (&a, &small), EpipolarFilter::Dilate, Vec3::ZERO, 3)
                    .is_err()
            );
            assert!(holes.record_hole_map(f, (&tables, &other), None, &a, None).is_err());
            Ok(())
        })?;
        assert!(done.timings.is_empty(), "no span was recorded");
        Ok(())
    });
}

#[test]
fn closing_comparison_times_both_closures() {
    gpu_test("closing_comparison_times_both_closures", |ctx| {
        let c = compare_closing(ctx, 128, 21)?;
        assert_eq!(names(&c.timings), ["closing 2D r=10", "epipolar closure k=21"]);
        assert!(c.closing_2d_ms > 0.0 && c.epipolar_ms > 0.0);
        eprintln!("128²: {c:?}");
        assert!(compare_closing(ctx, 128, 0).is_err());
        Ok(())
    });
}
