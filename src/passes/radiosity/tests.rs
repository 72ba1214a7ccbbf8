//! CPU tests of the radiosity and particle references on small box scenes (2^5 grids).

use glam::{UVec3, Vec3};

use super::gather::{GatherParams, build_hierarchy, culled, gather_cpu};
use super::maps::{MapMethod, cpu_maps};
use super::particles::place_particles;
use super::scenes::{RED, WHITE, red_wall_room};
use super::vpl::{generate_vpls_cpu, occupied_bounds, views};
use super::*;
use crate::passes::megaviews::SceneTree;

fn light() -> Light {
    Light {
        to_light: Vec3::new(0.6, 1.0, 0.3),
        color: Vec3::ONE,
        spot: None,
    }
}

fn room() -> Dag {
    red_wall_room(5, &[]).unwrap()
}

fn camera(w: u32) -> Camera {
    Camera::look_at(
        Vec3::new(30.0, 20.0, 16.0),
        Vec3::new(6.0, 2.0, 16.0),
        Vec3::Y,
        60.0,
        w,
        w,
    )
    .unwrap()
}

fn opts() -> RadiosityOptions {
    RadiosityOptions {
        light: light(),
        vpl_count: 1024,
        ..Default::default()
    }
}

#[test]
fn scene_normals_and_bounds() {
    let dag = room();
    assert_eq!(occupied_bounds(&dag), Some((UVec3::ZERO, UVec3::new(32, 16, 32))));
    // The floor's top faces up, the wall's inner face +x.
    let floor = dag.query(10, 1, 10, 5).unwrap();
    let wall = dag.query(1, 8, 10, 5).unwrap();
    let (a, n) = vpl::surface(&dag, floor.index);
    assert!((n - Vec3::Y).length() < 1e-3 && (a - WHITE).length() < 0.01);
    let (a, n) = vpl::surface(&dag, wall.index);
    assert!((n - Vec3::X).length() < 1e-3 && (a - RED).length() < 0.01);
}

#[test]
fn vpls_lie_on_lit_surfaces_and_carry_the_light_flux() {
    let dag = room();
    let o = VplOptions {
        light: light(),
        vpl_count: 4096,
        ..Default::default()
    };
    let set = generate_vpls_cpu(&dag, &o).unwrap();
    assert_eq!(set.frame.side, 64);
    assert_eq!((set.overflow, set.total as usize), (0, set.vpls.len()));
    assert!(set.vpls.len() > 2000, "{}", set.vpls.len());
    let l = light().to_light.normalize();
    let mut wall = 0;
    for v in &set.vpls {
        let (p, n) = (Vec3::from(v.pos), Vec3::from(v.normal));
        // Inside the scene grid; a VPL pushed out of it is clamped to its border.
        let max = vpl::grid_max(5);
        assert!(p.min_element() >= 0.0 && p.max_element() <= max);
        if p.min_element() == 0.0 || p.max_element() == max {
            continue;
        }
        // The hit point is on the hit voxel's surface, push_off below the VPL.
        let x = p - n * 0.5;
        let c = UVec3::from(v.voxel).as_vec3() + 0.5;
        assert!((x - c).abs().max_element() <= 0.5 + 1e-3, "{x} vs voxel {c}");
        assert!(dag.query(v.voxel[0], v.voxel[1], v.voxel[2], 5).is_some());
        assert!(n.dot(l) > 0.0 && v.phi == std::f32::consts::FRAC_PI_2 && v.bounce == 0);
        // The voxel is lit: nothing between it and the light.
        assert!(dag.trace(x + n * 0.01, l, 0.0, 0.0).is_none());
        wall += (n.x > 0.9) as usize;
    }
    assert!(wall > 100, "the red wall gets VPLs: {wall}");
    // Energy: each VPL carries color · ρ · A / π, so Σ radiance · π / ρ = E · (lit area
    // seen from the light) ≈ the projected area of the floor + wall that faces the light.
    let flux: f32 = set
        .vpls
        .iter()
        .map(|v| v.radiance[1] * std::f32::consts::PI / if v.normal[0] > 0.9 { RED.y } else { WHITE.y })
        .sum();
    let floor_area = 32.0 * 32.0 * l.y;
    assert!(
        flux > 0.8 * floor_area && flux < 1.6 * floor_area,
        "{flux} vs {floor_area}"
    );
}

#[test]
fn spot_vpls_fill_the_cone_uniformly_in_solid_angle_and_carry_its_flux() {
    let dag = room();
    // 10 units above the floor's top (y = 2), a 45° cone: its disc on the floor (radius 10)
    // lies inside the 32 × 32 floor, so every light ray hits the floor.
    let pos = Vec3::new(16.0, 12.0, 16.0);
    let alpha = 45f32.to_radians();
    let intensity = 100.0;
    let light = Light::spot(pos, Vec3::NEG_Y, alpha, Vec3::splat(intensity));
    let o = VplOptions {
        light,
        vpl_count: 4096,
        ..Default::default()
    };
    let set = generate_vpls_cpu(&dag, &o).unwrap();
    assert_eq!((set.frame.side, set.vpls.len()), (64, 4096));
    let mut inner = 0;
    for v in &set.vpls {
        let (p, n) = (Vec3::from(v.pos), Vec3::from(v.normal));
        let x = p - n * 0.5;
        assert!((n - Vec3::Y).length() < 1e-3 && (x.y - 2.0).abs() < 1e-3, "{x} {n}");
        let to = x - pos;
        let theta = to.normalize().dot(Vec3::NEG_Y).clamp(-1.0, 1.0).acos();
        assert!(theta <= alpha + 1e-3, "{theta} outside the cone");
        // Lit: the first hit from the spot towards x is x.
        let h = dag.trace(pos, to.normalize(), 0.0, 0.0).unwrap();
        assert!((h.t - to.length()).abs() < 1e-2);
        inner += (theta <= alpha * 0.5) as usize;
    }
    // Uniform in solid angle: the inner half-angle cone gets its share of the rays.
    let share = (1.0 - (alpha * 0.5).cos()) / (1.0 - alpha.cos());
    let got = inner as f32 / 4096.0;
    assert!((got - share).abs() < 0.01, "{got} vs {share}");
    // Energy: Σ radiance · π / ρ = intensity × the cone's solid angle.
    let albedo = |v: &Vpl| {
        let node = dag.query(v.voxel[0], v.voxel[1], v.voxel[2], 5).unwrap();
        vpl::surface(&dag, node.index).0.y
    };
    let flux: f32 = set
        .vpls
        .iter()
        .map(|v| v.radiance[1] * std::f32::consts::PI / albedo(v))
        .sum();
    let want = intensity * std::f32::consts::TAU * (1.0 - alpha.cos());
    assert!((flux - want).abs() < 1e-3 * want, "{flux} vs {want}");

    // Direct light of the spot in the G-buffer: n·l / d² inside the cone, 0 outside.
    let cam = Camera::look_at(
        Vec3::new(16.0, 30.0, 16.1),
        Vec3::new(16.0, 2.0, 16.0),
        Vec3::Y,
        90.0,
        48,
        48,
    )
    .unwrap();
    let gb = gbuffer_cpu(&dag, &cam, &light);
    let (mut lit, mut dark) = (0, 0);
    for px in gb.pixels.iter().filter(|p| p.hit != 0 && p.normal[1] > 0.9) {
        let x = Vec3::from(px.pos);
        let (h, r) = (pos.y - x.y, Vec3::new(x.x - pos.x, 0.0, x.z - pos.z).length());
        let d = (h * h + r * r).sqrt();
        if r < h * alpha.tan() * 0.99 {
            assert!(
                (px.direct - h / (d * d * d)).abs() < 1e-3 * px.direct,
                "{} at {x}",
                px.direct
            );
            lit += 1;
        } else if r > h * alpha.tan() * 1.01 {
            assert_eq!(px.direct, 0.0, "outside the cone at {x}");
            dark += 1;
        }
    }
    assert!(lit > 100 && dark > 100, "{lit} {dark}");
    // A bad spot is a clear error.
    let err = |l: Light| l.checked().unwrap_err().to_string();
    assert!(err(Light::spot(pos, Vec3::NEG_Y, 0.0, Vec3::ONE)).contains("spot half angle"));
    assert!(err(Light::spot(pos, Vec3::NEG_Y, 4.0, Vec3::ONE)).contains("spot half angle"));
    assert!(err(Light::spot(Vec3::splat(f32::NAN), Vec3::NEG_Y, 1.0, Vec3::ONE)).contains("spot position"));
    assert!(err(Light::spot(pos, Vec3::ZERO, 1.0, Vec3::ONE)).contains("non-zero"));
}

#[test]
fn bounced_vpls_lose_energy_by_the_albedo_and_capacity_is_reported() {
    let dag = room();
    let o = VplOptions {
        light: light(),
        vpl_count: 4096,
        bounces: 4,
        ..Default::default()
    };
    let set = generate_vpls_cpu(&dag, &o).unwrap();
    assert_eq!(set.frame.side, 32);
    assert!(set.vpls.len() <= 4096);
    let mut by_bounce = [0usize; 4];
    for w in set.vpls.windows(2) {
        if w[1].ray == w[0].ray {
            assert_eq!(w[1].bounce, w[0].bounce + 1);
            // Radiance × albedo (≤ 0.8) per bounce.
            for c in 0..3 {
                assert!(w[1].radiance[c] <= w[0].radiance[c] * 0.81);
            }
        } else {
            assert!(w[1].ray > w[0].ray && w[1].bounce == 0);
        }
    }
    for v in &set.vpls {
        by_bounce[v.bounce as usize] += 1;
    }
    // Open scene: most bounce rays escape, but every bounce depth occurs.
    assert!(
        by_bounce.windows(2).all(|w| w[0] > w[1]) && by_bounce[3] > 0,
        "{by_bounce:?}"
    );
    // A smaller buffer keeps the first VPLs and counts the rest.
    let cut = generate_vpls_cpu(
        &dag,
        &VplOptions {
            capacity: Some(500),
            ..o
        },
    )
    .unwrap();
    assert_eq!(cut.vpls.len(), 500);
    assert_eq!(cut.overflow as usize, set.vpls.len() - 500);
    assert_eq!(cut.vpls[..], set.vpls[..500]);
    // Deterministic, and the seed changes the jitter.
    assert_eq!(generate_vpls_cpu(&dag, &o).unwrap().vpls, set.vpls);
    assert_ne!(
        generate_vpls_cpu(&dag, &VplOptions { seed: 7, ..o }).unwrap().vpls,
        set.vpls
    );
}

#[test]
fn bad_parameters_are_clear_errors() {
    let dag = room();
    let cam = camera(8);
    let err = |o: RadiosityOptions| render_gi_cpu(&dag, &cam, &o).unwrap_err().to_string();
    assert!(
        err(RadiosityOptions {
            vpl_samples: 0,
            ..opts()
        })
        .contains("vpl_samples = 0")
    );
    let nan = Light {
        to_light: Vec3::new(f32::NAN, 1.0, 0.0),
        color: Vec3::ONE,
        spot: None,
    };
    assert!(err(RadiosityOptions { light: nan, ..opts() }).contains("light direction"));
    let zero = Light {
        to_light: Vec3::ZERO,
        color: Vec3::ONE,
        spot: None,
    };
    assert!(err(RadiosityOptions { light: zero, ..opts() }).contains("non-zero"));
    let nan_color = Light {
        to_light: Vec3::Y,
        color: Vec3::new(1.0, f32::NAN, 0.0),
        spot: None,
    };
    assert!(
        err(RadiosityOptions {
            light: nan_color,
            ..opts()
        })
        .contains("light color")
    );
    for c in [0.0, -1.0, f32::NAN] {
        let e = err(RadiosityOptions {
            distance_cutoff: Some(c),
            ..opts()
        });
        assert!(e.contains("distance_cutoff"), "{e}");
    }
    assert!(err(RadiosityOptions { bounces: 0, ..opts() }).contains("bounces = 0"));
    assert!(err(RadiosityOptions { bounces: 5, ..opts() }).contains("bounces = 5"));
    assert!(err(RadiosityOptions { vpl_count: 0, ..opts() }).contains("vpl_count = 0"));
    assert!(err(RadiosityOptions { map_res: 0, ..opts() }).contains("map resolution"));
    assert!(
        err(RadiosityOptions {
            clamp_distance: 0.0,
            ..opts()
        })
        .contains("clamp_distance")
    );
    let b = BilateralOptions {
        sigma_depth: f32::NAN,
        ..Default::default()
    };
    assert!(
        err(RadiosityOptions {
            bilateral: Some(b),
            ..opts()
        })
        .contains("sigma_depth")
    );
    // Maps of the wrong size.
    let gb = gbuffer_cpu(&dag, &cam, &light());
    let set = generate_vpls_cpu(&dag, &opts().vpl_options()).unwrap();
    let g = GatherParams::from_options(&opts()).unwrap();
    assert!(matches!(
        gather_cpu(&gb, &set.vpls, &[0.0; 10], &g),
        Err(RadiosityError::MapSize { .. })
    ));
    let p = |o: ParticleOptions| render_particles_cpu(&dag, &cam, &o).unwrap_err().to_string();
    assert!(
        p(ParticleOptions {
            count: 0,
            ..Default::default()
        })
        .contains("particle count")
    );
    assert!(
        p(ParticleOptions {
            radius: -1.0,
            ..Default::default()
        })
        .contains("particle radius")
    );
    assert!(
        p(ParticleOptions {
            time: f32::INFINITY,
            ..Default::default()
        })
        .contains("time")
    );
}

/// Floor pixels (normal +y) of a G-buffer with their x coordinate.
fn floor_pixels(gb: &GBuffer) -> Vec<(usize, f32)> {
    gb.pixels
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_hit() && p.normal[1] > 0.99)
        .map(|(i, p)| (i, p.pos[0]))
        .collect()
}

fn mean_ratio(img: &[[f32; 4]], px: &[(usize, f32)], keep: impl Fn(f32) -> bool) -> (f32, usize) {
    let (mut r, mut g, mut n) = (0.0, 0.0, 0);
    for &(i, x) in px {
        if keep(x) {
            r += img[i][0];
            g += img[i][1];
            n += 1;
        }
    }
    (r / g.max(1e-12), n)
}

#[test]
fn red_wall_bleeds_onto_the_white_floor() {
    let dag = room();
    let cam = camera(40);
    for maps in [MapMethod::MegaViews, MapMethod::BruteForce] {
        let o = RadiosityOptions { maps, ..opts() };
        let img = render_gi_cpu(&dag, &cam, &o).unwrap();
        let gb = gbuffer_cpu(&dag, &cam, &o.light);
        let floor = floor_pixels(&gb);
        let (near, n_near) = mean_ratio(&img.filtered, &floor, |x| x < 6.0);
        let (far, n_far) = mean_ratio(&img.filtered, &floor, |x| x > 20.0);
        assert!(n_near > 20 && n_far > 20, "{n_near} {n_far}");
        assert!(
            near > 1.3 * far && far >= 0.99,
            "{maps:?}: red/green near the wall {near}, far {far}"
        );
        // The indirect light is a fraction of the direct light, and positive on the floor.
        let lit: Vec<_> = floor.iter().filter(|(i, _)| gb.pixels[*i].direct > 0.0).collect();
        let ind: f32 = lit.iter().map(|(i, _)| img.filtered[*i][1]).sum::<f32>() / lit.len() as f32;
        let dir: f32 = lit.iter().map(|(i, _)| gb.pixels[*i].direct).sum::<f32>() / lit.len() as f32;
        assert!(
            ind > 0.02 * dir && ind < dir,
            "{maps:?}: indirect {ind} vs direct {dir}"
        );
        assert!(img.color.iter().all(|c| c.iter().all(|v| v.is_finite())));
    }
}

/// Hand-placed VPLs: a 4 × 4 patch facing +x at x = 4; an occluder slab at x = 10..12.
fn occluder_setup(with_occluder: bool) -> (Dag, Vec<Vpl>) {
    let extra = if with_occluder {
        vec![([10, 2, 8], [12, 14, 24], WHITE)]
    } else {
        vec![]
    };
    let dag = red_wall_room(5, &extra).unwrap();
    let mut vpls = Vec::new();
    for j in 0..4 {
        for k in 0..4 {
            vpls.push(Vpl {
                pos: [4.0, 5.0 + j as f32, 14.0 + k as f32],
                phi: std::f32::consts::FRAC_PI_2,
                normal: [1.0, 0.0, 0.0],
                radiance: [10.0; 3],
                ..Default::default()
            });
        }
    }
    (dag, vpls)
}

#[test]
fn an_occluder_between_vpls_and_the_floor_darkens_it() {
    let cam = Camera::look_at(
        Vec3::new(30.0, 24.0, 16.0),
        Vec3::new(14.0, 2.0, 16.0),
        Vec3::Y,
        60.0,
        40,
        40,
    )
    .unwrap();
    let o = RadiosityOptions {
        light: light(),
        bilateral: None,
        ..opts()
    };
    let g = GatherParams::from_options(&o).unwrap();
    let mut behind = Vec::new();
    for with in [false, true] {
        let (dag, vpls) = occluder_setup(with);
        let scene = SceneTree::from_dag(&dag).unwrap();
        for method in [MapMethod::MegaViews, MapMethod::BruteForce] {
            let maps = cpu_maps(&scene, &views(&vpls), 16, method).unwrap();
            let gb = gbuffer_cpu(&dag, &cam, &light());
            let ind = gather_cpu(&gb, &vpls, &maps, &g).unwrap();
            // Floor beyond the occluder, in its shadow from the VPLs (x 16..28, z 12..20).
            let sel: Vec<f32> = gb
                .pixels
                .iter()
                .zip(&ind)
                .filter(|(p, _)| {
                    p.is_hit()
                        && p.normal[1] > 0.99
                        && (16.0..28.0).contains(&p.pos[0])
                        && (12.0..20.0).contains(&p.pos[2])
                })
                .map(|(_, e)| e[1])
                .collect();
            assert!(sel.len() > 20, "{}", sel.len());
            behind.push(sel.iter().sum::<f32>() / sel.len() as f32);
        }
    }
    // [open MegaViews, open brute, occluded MegaViews, occluded brute]
    assert!(behind[0] > 0.01 && behind[1] > 0.01, "{behind:?}");
    assert!(behind[2] < 0.1 * behind[0] && behind[3] < 0.1 * behind[1], "{behind:?}");
}

#[test]
fn culling_is_conservative_and_sampling_is_unbiased() {
    let dag = room();
    let cam = camera(32);
    let o = RadiosityOptions {
        vpl_count: 16384,
        ..opts()
    };
    let set = generate_vpls_cpu(&dag, &o.vpl_options()).unwrap();
    // No shadows (empty maps everywhere): culling alone decides what is skipped.
    let n = set.vpls.len() as u32;
    let maps = vec![f32::INFINITY; maps::map_len(n as u64, 16) as usize];
    let gb = gbuffer_cpu(&dag, &cam, &o.light);
    let exact = |culling: bool| {
        let g = GatherParams {
            samples: n,
            culling,
            ..GatherParams::from_options(&o).unwrap()
        };
        gather_cpu(&gb, &set.vpls, &maps, &g).unwrap()
    };
    let (on, off) = (exact(true), exact(false));
    let (mut kept, mut kept_floor) = ((0.0, 0), (0.0, 0));
    for ((a, b), px) in on.iter().zip(&off).zip(&gb.pixels) {
        // Every culled VPL contributed exactly nothing: same sum up to rounding.
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() <= 1e-4 * b[c].abs().max(1e-3), "{a:?} vs {b:?}");
        }
        if px.is_hit() {
            kept.0 += a[3] / b[3];
            kept.1 += 1;
            if px.normal[1] > 0.99 {
                kept_floor.0 += a[3] / b[3];
                kept_floor.1 += 1;
            }
        }
    }
    let (kept, kept_floor) = (kept.0 / kept.1 as f32, kept_floor.0 / kept_floor.1 as f32);
    println!(
        "{n} VPLs: culling keeps {:.1} % per pixel, {:.1} % on the floor",
        kept * 100.0,
        kept_floor * 100.0
    );
    // Floor VPLs (most of them) cannot light the floor; the walls see everything.
    assert!(
        kept < 0.85 && kept_floor < 0.65,
        "culling keeps {kept}, {kept_floor} on the floor"
    );
    // Stratified sampling of 64 of the survivors: the image mean matches the exact one.
    let g = GatherParams::from_options(&o).unwrap();
    let sampled = gather_cpu(&gb, &set.vpls, &maps, &g).unwrap();
    let mean = |img: &[[f32; 4]]| img.iter().map(|c| c[1]).sum::<f32>() / img.len() as f32;
    let (m_exact, m_sampled) = (mean(&on), mean(&sampled));
    assert!((m_sampled - m_exact).abs() < 0.05 * m_exact, "{m_sampled} vs {m_exact}");
    // The same without culling: unbiased too, but noisier (the seed's Fig. 3.17).
    let g_off = GatherParams { culling: false, ..g };
    let unculled = gather_cpu(&gb, &set.vpls, &maps, &g_off).unwrap();
    // Mean relative error (squared errors are dominated by a few wall pixels next to floor
    // VPLs, whatever the sampling).
    let err = |img: &[[f32; 4]]| {
        img.iter()
            .zip(&on)
            .map(|(a, b)| (a[1] - b[1]).abs() / b[1].max(1e-3))
            .sum::<f32>()
            / img.len() as f32
    };
    println!(
        "mean relative error with culling {}, without {}",
        err(&sampled),
        err(&unculled)
    );
    assert!(err(&sampled) < err(&unculled));
    // A distance cutoff removes far VPLs: never more light than without.
    let cut = GatherParams {
        samples: n,
        cutoff: 8.0,
        ..GatherParams::from_options(&o).unwrap()
    };
    let near = gather_cpu(&gb, &set.vpls, &maps, &cut).unwrap();
    assert!(
        near.iter()
            .zip(&on)
            .all(|(a, b)| a[1] <= b[1] * (1.0 + 1e-4) + 1e-7 && a[3] <= b[3])
    );
    assert!(mean(&near) < 0.9 * m_exact);
    // A group behind the tangent plane is culled.
    let h = build_hierarchy(&set.vpls);
    assert!(culled(
        &h.groups[0],
        Vec3::new(16.0, 40.0, 16.0),
        Vec3::Y,
        f32::INFINITY
    ));
}

#[test]
fn bilateral_filter_smooths_noise_but_keeps_edges() {
    let dag = room();
    let cam = camera(32);
    let gb = gbuffer_cpu(&dag, &cam, &light());
    // Noise on a constant: the filter lowers its variance on the floor.
    let noisy: Vec<[f32; 4]> = (0..gb.pixels.len())
        .map(|i| {
            let v = 1.0 + (crate::hash::hash32(i as u32) % 1000) as f32 / 1000.0 - 0.5;
            [v, v, v, 0.0]
        })
        .collect();
    let out = gather::bilateral_cpu(&gb, &noisy, &BilateralOptions::default());
    let floor = floor_pixels(&gb);
    let var = |img: &[[f32; 4]]| {
        let m = floor.iter().map(|(i, _)| img[*i][0]).sum::<f32>() / floor.len() as f32;
        floor.iter().map(|(i, _)| (img[*i][0] - m).powi(2)).sum::<f32>() / floor.len() as f32
    };
    assert!(var(&out) < 0.2 * var(&noisy), "{} vs {}", var(&out), var(&noisy));
    // An image that is 1 on the wall and 0 on the floor stays so (normals differ by 90°).
    let step: Vec<[f32; 4]> = gb
        .pixels
        .iter()
        .map(|p| if p.normal[0] > 0.9 { [1.0; 4] } else { [0.0; 4] })
        .collect();
    let out = gather::bilateral_cpu(&gb, &step, &BilateralOptions::default());
    for (p, o) in gb.pixels.iter().zip(&out) {
        if p.is_hit() && p.normal[1] > 0.99 {
            assert!(o[0] < 1e-3, "{o:?}");
        }
        if p.is_hit() && p.normal[0] > 0.99 {
            assert!(o[0] > 0.99, "{o:?}");
        }
    }
}

/// A floor and a wall across it at x = 14..16 (z 0..32, height 14).
fn particle_room() -> Dag {
    red_wall_room(5, &[([14, 2, 0], [16, 14, 32], WHITE)]).unwrap()
}

#[test]
fn particles_are_placed_in_empty_space_and_move_smoothly() {
    let dag = particle_room();
    let o = ParticleOptions {
        count: 200,
        ..Default::default()
    };
    let a = place_particles(&dag, &o).unwrap();
    assert_eq!(a.particles.len() + a.dropped as usize, 200);
    assert!(a.particles.len() > 190);
    let mut ids: Vec<u32> = a.particles.iter().map(|p| p.ray).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), a.particles.len());
    for p in &a.particles {
        let v = Vec3::from(p.pos);
        assert!(
            dag.query(v.x as u32, v.y as u32, v.z as u32, 5).is_none(),
            "{v} is in a voxel"
        );
        assert_eq!(p.phi, std::f32::consts::PI);
    }
    assert_eq!(place_particles(&dag, &o).unwrap(), a);
    let b = place_particles(
        &dag,
        &ParticleOptions {
            time: 0.05,
            ..o.clone()
        },
    )
    .unwrap();
    let mut moved = 0.0f32;
    for (p, q) in a.particles.iter().zip(&b.particles) {
        assert_eq!(p.ray, q.ray);
        let d = (Vec3::from(p.pos) - Vec3::from(q.pos)).length();
        // Speed ≤ drift · 2π / (0.75 · period).
        assert!(d <= 0.05 * 1.5 * std::f32::consts::TAU / 3.0 + 1e-4, "{d}");
        moved = moved.max(d);
    }
    assert!(moved > 0.01);
}

/// One particle at x = 8 next to the wall x = 14..16: the wall's face towards it glows, its
/// far face and the floor behind it stay dark — unless shadows are off.
#[test]
fn shadowed_particles_light_only_the_visible_side_of_an_occluder() {
    let dag = particle_room();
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
    let gb = gbuffer_cpu(&dag, &cam, &light());
    let scene = SceneTree::from_dag(&dag).unwrap();
    for method in [MapMethod::MegaViews, MapMethod::BruteForce] {
        let maps = cpu_maps(&scene, &views(&[part]), 16, method).unwrap();
        let o = ParticleOptions {
            radius: 14.0,
            maps: method,
            ..Default::default()
        };
        let lit = particles::shade_cpu(&gb, &[part], &maps, &o).unwrap();
        let open = particles::shade_cpu(
            &gb,
            &[part],
            &[],
            &ParticleOptions {
                shadows: false,
                ..o.clone()
            },
        )
        .unwrap();
        let (mut near, mut far, mut far_open) = (0.0, 0.0, 0.0);
        for (i, p) in gb.pixels.iter().enumerate() {
            // Floor within the radius on each side of the wall.
            if p.is_hit() && p.normal[1] > 0.99 && (12.0..20.0).contains(&p.pos[2]) {
                if (9.0..13.0).contains(&p.pos[0]) {
                    near += lit.glow[i][0];
                } else if (17.0..20.0).contains(&p.pos[0]) {
                    far += lit.glow[i][0];
                    far_open += open.glow[i][0];
                }
            }
        }
        assert!(near > 0.0 && far_open > 0.0, "{method:?}: {near} {far_open}");
        assert!(
            far < 0.02 * far_open,
            "{method:?}: shadowed {far}, unshadowed {far_open}"
        );
    }
}

#[test]
fn particle_frames_render_end_to_end() {
    let dag = particle_room();
    let cam = camera(24);
    let o = ParticleOptions {
        count: 64,
        ..Default::default()
    };
    let img = render_particles_cpu(&dag, &cam, &o).unwrap();
    assert_eq!(img.particles, 64);
    assert!(img.glow.iter().filter(|g| g[0] > 0.0).count() > 100);
    assert!(img.color.iter().all(|c| c.iter().all(|v| v.is_finite() && *v >= 0.0)));
}
