//! Canonical-angle city views on lavapipe (validation on) against the CPU reference:
//! the footprint mask and the final building ids of both passes agree on ≥ 99.9 % of
//! pixels. A pixel may differ where two triangles meet exactly at its center and the
//! GPU's vertex arithmetic (fused multiply-add, its own atan/sin/cos in the shear) moves
//! an edge by a rounding step.

mod common;

use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::city::footprint::footprint_of_mesh;
use vastworld::city::{Building, City, flat};
use vastworld::gpu::testing::gpu_test;
use vastworld::mesh::Mesh;
use vastworld::passes::city::view::{reference, transformed_positions};
use vastworld::passes::city::{CONTEXT_ID, CityGeometry, CityPass, CityView, GpuCity, NONE_ID};
use vastworld::passes::raster::rasterize_fragments;

/// A box building with its footprint computed by the prep code.
fn box_building(name: &str, lo: Vec3, hi: Vec3, color: [f32; 3]) -> Building {
    let mut mesh = Mesh::default();
    flat::push_box(&mut mesh, lo.into(), hi.into(), color);
    let footprint = footprint_of_mesh(&mesh, 64);
    Building {
        name: name.into(),
        mesh,
        bbox_min: lo.into(),
        bbox_max: hi.into(),
        footprint,
    }
}

fn ground(half: f32) -> Mesh {
    let mut m = Mesh::default();
    flat::push_ground_quad(&mut m, -half, -half, half, half, 0.0, [0.35, 0.38, 0.33]);
    m
}

/// Seed Fig. 4.7: a low building right in front of a skyscraper, plus a few neighbours.
fn low_and_tower() -> City {
    City {
        buildings: vec![
            box_building(
                "low",
                Vec3::new(-6.0, 0.0, 4.0),
                Vec3::new(6.0, 6.0, 12.0),
                [0.9, 0.6, 0.5],
            ),
            box_building(
                "tower",
                Vec3::new(-5.0, 0.0, -8.0),
                Vec3::new(5.0, 60.0, 2.0),
                [0.6, 0.7, 0.9],
            ),
            box_building(
                "east",
                Vec3::new(10.0, 0.0, -6.0),
                Vec3::new(18.0, 20.0, 8.0),
                [0.7, 0.9, 0.6],
            ),
            box_building(
                "west",
                Vec3::new(-20.0, 0.0, -4.0),
                Vec3::new(-10.0, 12.0, 10.0),
                [0.9, 0.9, 0.6],
            ),
        ],
        context: ground(60.0),
        origin: [0.0; 3],
    }
}

fn agreement(a: &[u32], b: &[u32]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64
}

fn views() -> Vec<(String, CityView)> {
    let mut out = vec![];
    for (k, eye) in [
        Vec3::new(4.0, 45.0, 70.0),
        Vec3::new(-30.0, 90.0, 40.0),
        Vec3::new(8.0, 14.0, 48.0),
    ]
    .into_iter()
    .enumerate()
    {
        let cam = Camera::look_at(eye, Vec3::new(0.0, 8.0, 0.0), Vec3::Y, 55.0, 96, 72).unwrap();
        for canonical in [true, false] {
            out.push((
                format!("camera {k} canonical {canonical}"),
                CityView::new(cam, canonical),
            ));
        }
    }
    out
}

#[test]
fn gpu_city_passes_match_cpu() {
    let city = low_and_tower();
    let geo = CityGeometry::pack(&city).unwrap();
    gpu_test("gpu_city_passes_match_cpu", |ctx| {
        let pass = CityPass::new(ctx)?;
        let gpu_city = GpuCity::upload(ctx, &city)?;
        let bits = ctx.limits().sub_pixel_precision_bits.clamp(1, 16);
        for (name, view) in views() {
            let gpu = pass.render(ctx, &gpu_city, &view)?;
            let cpu = reference(&geo, &view, bits).map_err(anyhow::Error::msg)?;
            let buildings = cpu.ids.iter().filter(|&&i| i < 4).count();
            assert!(
                buildings > cpu.ids.len() / 10,
                "{name}: buildings must fill the view ({buildings})"
            );
            let (m, i) = (agreement(&gpu.mask, &cpu.mask), agreement(&gpu.ids, &cpu.ids));
            eprintln!("{name}: mask {:.4}%, ids {:.4}%", 100.0 * m, 100.0 * i);
            assert!(m >= 0.999 && i >= 0.999, "{name}: mask {m}, ids {i}");
            if view.canonical {
                assert!(gpu.mask.iter().any(|&b| b < 4), "{name}: the mask is empty");
            } else {
                assert!(gpu.mask.iter().all(|&b| b == NONE_ID));
            }
            assert!(gpu.ids.contains(&CONTEXT_ID), "{name}: the ground shows");
            assert_eq!(gpu.color.len(), gpu.ids.len() * 4);
            // shade.frag against its CPU reference, where both drew the same surface: within
            // 2/255 inside every face; a pixel next to another face of the CPU's (an edge,
            // where the two rasterizers may pick either face) may differ, at most 0.1 % of them.
            let (w, h) = (view.camera.width as usize, view.camera.height as usize);
            let (mut same, mut close, mut worst) = (0usize, 0usize, 0u8);
            for p in 0..cpu.ids.len() {
                if gpu.ids[p] != cpu.ids[p] {
                    continue;
                }
                same += 1;
                let d = (0..4)
                    .map(|c| gpu.color[4 * p + c].abs_diff(cpu.color[4 * p + c]))
                    .max()
                    .unwrap();
                if d <= 2 {
                    close += 1;
                    continue;
                }
                worst = worst.max(d);
                let (i, j) = ((p % w) as i64, (p / w) as i64);
                let edge = (-1..=1i64)
                    .flat_map(|dj| (-1..=1i64).map(move |di| (i + di, j + dj)))
                    .filter(|&(x, y)| (0..w as i64).contains(&x) && (0..h as i64).contains(&y))
                    .any(|(x, y)| cpu.triangles[(y * w as i64 + x) as usize] != cpu.triangles[p]);
                assert!(
                    edge,
                    "{name}: pixel ({i}, {j}) inside a face differs by {d}/255: GPU {:?}, CPU {:?}",
                    &gpu.color[4 * p..4 * p + 4],
                    &cpu.color[4 * p..4 * p + 4]
                );
            }
            eprintln!("{name}: colors within 2/255 on {close} of {same} pixels; on face edges at most {worst}/255 off");
            assert!(
                close as f64 >= 0.999 * same as f64,
                "{name}: {close} of {same} colors within 2/255"
            );
            assert_eq!(gpu.timings.len(), if view.canonical { 2 } else { 1 });
        }
        Ok(())
    });
}

/// Seed Fig. 4.7: with the shear alone the tall tower, leaning back less steeply than the
/// low building, pokes through it under the ordinary z-buffer; the footprint mask gives
/// every pixel the low building covers to the low building (its footprint is nearer).
#[test]
fn footprint_mask_puts_the_low_building_in_front_of_the_tower() {
    let city = low_and_tower();
    let geo = CityGeometry::pack(&city).unwrap();
    let cam = Camera::look_at(
        Vec3::new(2.0, 70.0, 40.0),
        Vec3::new(0.0, 5.0, 0.0),
        Vec3::Y,
        50.0,
        128,
        96,
    )
    .unwrap();
    let view = CityView::new(cam, true);
    let out = reference(&geo, &view, 8).unwrap();
    // Coverage of the sheared low building (id 0) and ordinary z-buffer winners.
    let pos = transformed_positions(&geo, &view);
    let f = vastworld::passes::city::frame::setup(&geo, &view).unwrap();
    let clip: Vec<_> = geo
        .indices
        .chunks_exact(3)
        .map(|t| {
            let p = |k: usize| f.view_proj * pos[t[k] as usize].extend(1.0);
            [p(0), p(1), p(2)]
        })
        .collect();
    let n = out.ids.len();
    let (mut low, mut zbuf, mut zid) = (vec![false; n], vec![1.0f32; n], vec![NONE_ID; n]);
    rasterize_fragments(&clip[..geo.building_indices as usize / 3], 128, 96, 8, |t, o, z| {
        let b = geo.triangle_building(t);
        low[o] |= b == 0;
        if z < zbuf[o] {
            zbuf[o] = z;
            zid[o] = b;
        }
    });
    let covered = low.iter().filter(|&&c| c).count();
    assert!(covered > 200, "the low building is in view ({covered} px)");
    let artifacts = (0..n).filter(|&o| low[o] && zid[o] == 1).count();
    assert!(
        artifacts > 0,
        "the configuration must show the z-buffer artifact of Fig. 4.7a"
    );
    for (o, &covers) in low.iter().enumerate() {
        if covers {
            assert_eq!(out.mask[o], 0, "pixel {o}: the low building's footprint is nearer");
            assert_eq!(out.ids[o], 0, "pixel {o}");
        }
    }
    eprintln!("{covered} px of the low building, {artifacts} of them hidden by the tower without the mask");
}

#[test]
fn bad_views_and_cities_are_rejected() {
    let city = low_and_tower();
    let geo = CityGeometry::pack(&city).unwrap();
    let cam = Camera::look_at(Vec3::new(0.0, 30.0, 60.0), Vec3::ZERO, Vec3::Y, 50.0, 32, 32).unwrap();
    for (angle, what) in [(f32::NAN, "NaN"), (-0.1, "negative"), (1.6, "≥ π/2")] {
        let mut v = CityView::new(cam, true);
        v.canonical_angle = angle;
        let e = reference(&geo, &v, 8).unwrap_err();
        assert!(e.contains("canonical angle"), "{what}: {e}");
    }
    let mut v = CityView::new(cam, true);
    v.light_dir = Vec3::ZERO;
    assert!(reference(&geo, &v, 8).unwrap_err().contains("light direction"));
    let mut bad = low_and_tower();
    bad.buildings[1].footprint.rings.clear();
    assert!(
        CityGeometry::pack(&bad)
            .unwrap_err()
            .contains("`tower` has an empty footprint")
    );
    let mut bad = low_and_tower();
    bad.buildings[2].mesh.indices.push(9999);
    let e = CityGeometry::pack(&bad).unwrap_err();
    assert!(e.contains("`east`"), "{e}");
    let mut bad = low_and_tower();
    bad.buildings[0].bbox_max[1] = f32::NAN;
    assert!(CityGeometry::pack(&bad).unwrap_err().contains("non-finite"));
    // A footprint of 20,000 edges would loop past lavapipe's limit in the depth test.
    let mut bad = low_and_tower();
    bad.buildings[1].footprint.rings = vec![
        (0..20_000)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 20_000.0;
                [a.cos(), a.sin()]
            })
            .collect(),
    ];
    let e = CityGeometry::pack(&bad).unwrap_err();
    assert!(
        e.contains("`tower` has 20000 footprint edges") && e.contains("16384"),
        "{e}"
    );
}

/// Renders `view` on the GPU and the CPU; checks they agree and returns the GPU ids.
fn both(ctx: &vastworld::gpu::GpuContext, city: &City, views: &[CityView]) -> anyhow::Result<Vec<Vec<u32>>> {
    let geo = CityGeometry::pack(city).map_err(anyhow::Error::msg)?;
    let pass = CityPass::new(ctx)?;
    let gpu_city = GpuCity::upload(ctx, city)?;
    let bits = ctx.limits().sub_pixel_precision_bits.clamp(1, 16);
    let mut out = vec![];
    for (k, view) in views.iter().enumerate() {
        let gpu = pass.render(ctx, &gpu_city, view)?;
        let cpu = reference(&geo, view, bits).map_err(anyhow::Error::msg)?;
        let (m, i) = (agreement(&gpu.mask, &cpu.mask), agreement(&gpu.ids, &cpu.ids));
        assert!(m >= 0.999 && i >= 0.999, "view {k}: mask {m}, ids {i}");
        out.push(gpu.ids);
    }
    Ok(out)
}

/// A camera straight above `(x, z)` looking down, odd width so that the middle column's
/// pixel centers see the line x = const through the nadir (up = +z on screen).
fn above(x: f32, z: f32, height: f32, size: u32, canonical: bool) -> CityView {
    let cam = Camera::look_at(Vec3::new(x, height, z), Vec3::new(x, 0.0, z), Vec3::Z, 70.0, size, size).unwrap();
    CityView::new(cam, canonical)
}

/// Seed Fig. 4.13: seen from straight above a street, every building leans away from the
/// camera, so none covers the street's center line — on GPU and CPU alike. (A shear of
/// the wrong sign leans the buildings over the street and fails this.)
#[test]
fn no_building_covers_the_street_below_the_camera_on_a_grid_city() {
    let grid = vastworld::city::generate::grid_city(3, 3, 11);
    let top = grid.city.buildings.iter().map(|b| b.bbox_max[1]).fold(0.0, f32::max);
    let size = 65u32;
    let mid = (size / 2) as usize;
    gpu_test("no_building_covers_the_street_below_the_camera_on_a_grid_city", |ctx| {
        let mut views = vec![];
        for &x in &grid.street_x[1..grid.street_x.len() - 1] {
            for &z in &[grid.street_z[1] + 17.0, 0.0] {
                views.push(above(x, z, 1.5 * top, size, true));
            }
        }
        let ids = both(ctx, &grid.city, &views)?;
        for (k, ids) in ids.iter().enumerate() {
            let on_line = (0..size as usize).map(|j| ids[j * size as usize + mid]);
            let covered = on_line.clone().filter(|&b| b < CONTEXT_ID).count();
            assert_eq!(covered, 0, "view {k}: {covered} center-line pixels show a building");
            let buildings = ids.iter().filter(|&&b| b < CONTEXT_ID).count();
            assert!(
                buildings > ids.len() / 10,
                "view {k}: buildings must be in view ({buildings})"
            );
        }
        Ok(())
    });
}

/// The same on Delft: cameras straight above points of its roads (Road surfaces, known
/// by their context color) 0.5–2.5 m from the nearest footprint — near enough that a building
/// leaning the wrong way would cover them; the nadir pixel never shows a building in the
/// canonical view.
#[test]
fn no_building_covers_a_delft_road_below_the_camera() {
    let path = common::data("city/delft.json");
    let (city, _) = vastworld::city::prep::prepare(&path, &Default::default()).unwrap();
    let road = vastworld::city::prep::context_color("Road");
    let top = city.buildings.iter().map(|b| b.bbox_max[1]).fold(0.0, f32::max);
    // Distance to the nearest footprint (0 inside one).
    let footprint_distance = |p: glam::Vec2| {
        let mut best = f32::INFINITY;
        for b in &city.buildings {
            if b.footprint.contains(p.into()) {
                return 0.0;
            }
            for (a, c) in b.footprint.edges() {
                let (a, c) = (glam::Vec2::from(a), glam::Vec2::from(c));
                let ab = c - a;
                let w = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
                best = best.min((a + w * ab - p).length());
            }
        }
        best
    };
    let mut points = vec![];
    for t in city.context.indices.chunks_exact(3) {
        let v = |k: usize| &city.context.vertices[t[k] as usize];
        if v(0).color != road {
            continue;
        }
        let c = (Vec3::from(v(0).position) + Vec3::from(v(1).position) + Vec3::from(v(2).position)) / 3.0;
        let p = glam::Vec2::new(c.x, c.z);
        if (0.5..2.5).contains(&footprint_distance(p)) {
            points.push(p);
        }
    }
    assert!(
        points.len() > 50,
        "Delft has road points beside buildings ({})",
        points.len()
    );
    let step = points.len() / 12;
    let picks: Vec<_> = points.iter().step_by(step).take(12).copied().collect();
    gpu_test("no_building_covers_a_delft_road_below_the_camera", |ctx| {
        let size = 33u32;
        let views: Vec<_> = picks.iter().map(|p| above(p.x, p.y, 1.5 * top, size, true)).collect();
        let ids = both(ctx, &city, &views)?;
        let nadir = (size / 2 * size + size / 2) as usize;
        for (k, ids) in ids.iter().enumerate() {
            assert!(
                ids[nadir] >= CONTEXT_ID,
                "view {k} above {}: building {} at the nadir",
                picks[k],
                ids[nadir]
            );
        }
        Ok(())
    });
}
