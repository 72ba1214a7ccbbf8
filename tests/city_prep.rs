//! City preparation on real data (Delft CityJSON) and on small hand-made inputs.

mod common;

use std::path::Path;
use std::time::Instant;

use vastworld::city::footprint;
use vastworld::city::prep::{PrepOptions, prepare, prepare_cityjson};
use vastworld::city::{City, Footprint, file};

/// Distance from `p` to the nearest footprint edge.
fn edge_distance(f: &Footprint, p: [f32; 2]) -> f32 {
    f.edges()
        .map(|(a, b)| {
            let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dz * dz;
            let t = if len2 > 0.0 {
                (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dz).powi(2)).sqrt()
        })
        .fold(f32::INFINITY, f32::min)
}

fn check_city(city: &City, max_vertices: usize) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for b in &city.buildings {
        assert!(!b.footprint.rings.is_empty(), "{}: empty footprint", b.name);
        assert!(b.footprint.rings.iter().all(|r| r.len() >= 3), "{}", b.name);
        assert!(b.footprint.edge_count() <= max_vertices.max(4), "{}", b.name);
        b.mesh.validate().unwrap();
        let (mlo, mhi) = vastworld::city::mesh_bounds(&b.mesh).unwrap();
        assert_eq!(
            (mlo, mhi),
            (b.bbox_min, b.bbox_max),
            "{}: bbox matches the mesh",
            b.name
        );
        for p in b.footprint.rings.iter().flatten() {
            assert!(
                p[0] >= b.bbox_min[0] - 1e-3
                    && p[0] <= b.bbox_max[0] + 1e-3
                    && p[1] >= b.bbox_min[2] - 1e-3
                    && p[1] <= b.bbox_max[2] + 1e-3,
                "{}: footprint point {p:?} outside the bbox",
                b.name
            );
        }
        for v in &b.mesh.vertices {
            if v.position[1] == b.bbox_min[1] {
                let p = [v.position[0], v.position[2]];
                assert!(
                    b.footprint.contains(p) || edge_distance(&b.footprint, p) <= 0.01,
                    "{}: base vertex {p:?} is {} m outside its footprint",
                    b.name,
                    edge_distance(&b.footprint, p)
                );
            }
        }
        for k in 0..3 {
            lo[k] = lo[k].min(b.bbox_min[k]);
            hi[k] = hi[k].max(b.bbox_max[k]);
        }
    }
    for v in &city.context.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v.position[k]);
            hi[k] = hi[k].max(v.position[k]);
        }
    }
    assert!(
        (lo[0] + hi[0]).abs() < 0.01 && (lo[2] + hi[2]).abs() < 0.01,
        "centered: {lo:?} {hi:?}"
    );
    assert!(lo[1].abs() < 1e-3, "ground at 0: {lo:?}");
}

#[test]
fn delft_prepares_with_footprints_on_the_ground() {
    let path = common::data("city/delft.json");
    let opts = PrepOptions::default();
    let t = Instant::now();
    let (city, report) = prepare(&path, &opts).unwrap();
    let secs = t.elapsed().as_secs_f64();
    println!(
        "delft: {} buildings read, {} after fusion ({} groups, {} fused away), {} skipped, {} context triangles, {:.2} s",
        report.input_buildings,
        report.buildings,
        report.fused_groups,
        report.fusions,
        report.skipped,
        report.context_triangles,
        secs
    );
    println!("{}", report.world_frame);
    for w in &report.warnings {
        println!("warning: {w}");
    }
    assert_eq!(report.input_buildings, 160);
    assert!(city.buildings.len() >= 150, "{} buildings", city.buildings.len());
    assert_eq!(report.buildings, city.buildings.len());
    assert!(report.context_triangles > 1000);
    assert!(
        report
            .world_frame
            .starts_with("world = (x − cx, z − z_min, −(y − cy)) with cx=")
    );
    check_city(&city, opts.max_footprint_vertices);
    // Largest overlap between any two prepared buildings: below the fusion threshold.
    let mut worst = 0.0f64;
    for (i, a) in city.buildings.iter().enumerate() {
        for b in &city.buildings[i + 1..] {
            if a.bbox_min[0] < b.bbox_max[0]
                && b.bbox_min[0] < a.bbox_max[0]
                && a.bbox_min[2] < b.bbox_max[2]
                && b.bbox_min[2] < a.bbox_max[2]
            {
                worst = worst.max(footprint::intersection_area(&a.footprint, &b.footprint));
            }
        }
    }
    let unlimited = PrepOptions {
        max_footprint_vertices: usize::MAX,
        ..PrepOptions::default()
    };
    let (full, _) = prepare(&path, &unlimited).unwrap();
    let simplified = full
        .buildings
        .iter()
        .filter(|b| b.footprint.edge_count() > opts.max_footprint_vertices)
        .count();
    let most = full
        .buildings
        .iter()
        .map(|b| b.footprint.edge_count())
        .max()
        .unwrap_or(0);
    println!(
        "delft: {simplified} footprints over {} vertices before simplification (most: {most})",
        opts.max_footprint_vertices
    );
    println!("delft: largest footprint overlap after fusion {worst:.4} m²");
    assert!(worst <= vastworld::city::fuse::MIN_OVERLAP_AREA);

    // The prepared city survives a .vwcity round trip.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("delft.vwcity");
    file::save(&city, &out).unwrap();
    let back = file::load(&out).unwrap();
    assert_eq!(back.buildings.len(), city.buildings.len());
    assert_eq!(back.buildings[7].footprint, city.buildings[7].footprint);
    assert_eq!(back.context.indices, city.context.indices);
}

#[test]
fn grid_city_passes_the_same_checks() {
    let g = vastworld::city::generate::grid_city(4, 3, 1);
    check_city(&g.city, footprint::DEFAULT_MAX_VERTICES);
}

/// A CityJSON document with `objects` over the given (integer, mm) vertices.
fn doc(vertices: &[[i64; 3]], objects: &str) -> String {
    let v: Vec<String> = vertices
        .iter()
        .map(|p| format!("[{},{},{}]", p[0], p[1], p[2]))
        .collect();
    format!(
        r#"{{"type":"CityJSON","version":"2.0","transform":{{"scale":[0.001,0.001,0.001],"translate":[0,0,0]}},
        "vertices":[{}],"CityObjects":{{{objects}}}}}"#,
        v.join(",")
    )
}

/// A building with one horizontal polygon (rings of vertex indices) at the vertices' z.
fn flat_building(id: &str, rings: &[Vec<usize>]) -> String {
    let rings: Vec<String> = rings.iter().map(|r| format!("{r:?}")).collect();
    format!(
        r#""{id}":{{"type":"Building","geometry":[{{"type":"MultiSurface","lod":"1","boundaries":[[{}]]}}]}}"#,
        rings.join(",")
    )
}

fn prep_str(s: &str) -> Result<(City, vastworld::city::prep::PrepReport), String> {
    prepare_cityjson(s.as_bytes(), Path::new("test.city.json"), &PrepOptions::default()).map_err(|e| e.to_string())
}

#[test]
fn l_shape_and_courtyard_footprints() {
    let m = 1000;
    let v = [
        // L: 10×4 plus 4×6.
        [0, 0, 0],
        [10 * m, 0, 0],
        [10 * m, 4 * m, 0],
        [4 * m, 4 * m, 0],
        [4 * m, 10 * m, 0],
        [0, 10 * m, 0],
        // Courtyard building 20×20 with a 10×10 hole, at x = 30.
        [30 * m, 0, 0],
        [50 * m, 0, 0],
        [50 * m, 20 * m, 0],
        [30 * m, 20 * m, 0],
        [35 * m, 5 * m, 0],
        [35 * m, 15 * m, 0],
        [45 * m, 15 * m, 0],
        [45 * m, 5 * m, 0],
    ];
    let objects = format!(
        "{},{}",
        flat_building("L", &[(0..6).collect()]),
        flat_building("court", &[(6..10).collect(), (10..14).collect()])
    );
    let (city, _) = prep_str(&doc(&v, &objects)).unwrap();
    let l = city.buildings.iter().find(|b| b.name == "L").unwrap();
    assert!(
        (footprint::area(&l.footprint) - 64.0).abs() < 1e-3,
        "L area, not the hull's 82"
    );
    assert_eq!(l.footprint.rings.len(), 1);
    assert_eq!(l.footprint.rings[0].len(), 6);
    let c = city.buildings.iter().find(|b| b.name == "court").unwrap();
    assert_eq!(c.footprint.rings.len(), 2, "outer ring and courtyard");
    assert!((footprint::area(&c.footprint) - 300.0).abs() < 1e-3);
    // The courtyard's center (x = 40, north 10) in world space.
    let center = [40.0 - 25.0, -(10.0 - 10.0)];
    assert!(!c.footprint.contains(center));
}

#[test]
fn overlapping_buildings_fuse_touching_ones_do_not() {
    let m = 1000;
    let sq = |x0: i64, y0: i64, x1: i64, y1: i64| {
        [
            [x0 * m, y0 * m, 0],
            [x1 * m, y0 * m, 0],
            [x1 * m, y1 * m, 0],
            [x0 * m, y1 * m, 0],
        ]
    };
    let mut v = Vec::new();
    v.extend(sq(0, 0, 4, 4)); // a
    v.extend(sq(3, 1, 7, 3)); // b overlaps a
    v.extend(sq(10, 0, 14, 4)); // c
    v.extend(sq(14, 0, 18, 4)); // d touches c
    let objects: Vec<String> = ["a", "b", "c", "d"]
        .iter()
        .enumerate()
        .map(|(k, id)| flat_building(id, &[(4 * k..4 * k + 4).collect()]))
        .collect();
    let (city, report) = prep_str(&doc(&v, &objects.join(","))).unwrap();
    assert_eq!(report.fusions, 1);
    let mut names: Vec<&str> = city.buildings.iter().map(|b| b.name.as_str()).collect();
    names.sort();
    assert_eq!(names, ["a+b", "c", "d"]);
}

#[test]
fn bad_input_is_a_clear_error_or_a_named_skip() {
    let v = [[0, 0, 0], [1000, 0, 0], [1000, 1000, 0], [0, 1000, 0], [0, 0, 1000]];
    let good = flat_building("good", &[vec![0, 1, 2, 3]]);
    // Whole-file problems.
    assert!(
        prep_str("{\"type\": \"CityJSON\", ")
            .unwrap_err()
            .contains("invalid JSON")
    );
    let no_transform = doc(&v, &good).replace(r#""transform":{"scale":[0.001,0.001,0.001],"translate":[0,0,0]},"#, "");
    assert!(
        prep_str(&no_transform)
            .unwrap_err()
            .contains("missing member `transform`")
    );
    // Object problems: skipped with a warning naming the object.
    let objects = [
        good.clone(),
        flat_building("outofrange", &[vec![0, 1, 77]]),
        flat_building("wall", &[vec![0, 1, 4]]),
        r#""empty":{"type":"Building","geometry":[]}"#.to_string(),
    ]
    .join(",");
    let (city, report) = prep_str(&doc(&v, &objects)).unwrap();
    assert_eq!(city.buildings.len(), 1);
    assert_eq!(report.skipped, 3);
    let w = report.warnings.join("\n");
    assert!(w.contains("outofrange") && w.contains("out of range"), "{w}");
    assert!(w.contains("building wall: empty footprint"), "{w}");
    assert!(w.contains("building empty: no geometry"), "{w}");
    // Nothing usable at all.
    assert!(
        prep_str(&doc(&v, &flat_building("wall", &[vec![0, 1, 4]])))
            .unwrap_err()
            .contains("no usable building")
    );
    assert!(
        prepare(Path::new("x.txt"), &PrepOptions::default())
            .unwrap_err()
            .to_string()
            .contains("unsupported city format")
    );
}

#[test]
fn obj_objects_are_buildings() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.obj");
    // Two unit boxes' tops and bottoms (+Y up) as objects, 10 m apart, ground at y = 2.
    let mut s = String::new();
    for (k, x) in [0.0f32, 10.0].iter().enumerate() {
        s += &format!("o house{k}\n");
        for y in [2.0, 5.0] {
            for (dx, dz) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                s += &format!("v {} {y} {}\n", x + dx, dz);
            }
        }
        let b = k * 8;
        s += &format!(
            "f {} {} {} {}\nf {} {} {} {}\n",
            b + 1,
            b + 4,
            b + 3,
            b + 2,
            b + 5,
            b + 6,
            b + 7,
            b + 8
        );
    }
    std::fs::write(&path, s).unwrap();
    let (city, report) = prepare(&path, &PrepOptions::default()).unwrap();
    assert_eq!(city.buildings.len(), 2);
    assert_eq!(city.buildings[0].name, "house0");
    assert_eq!(report.origin, [5.5, 0.5, 2.0]);
    assert_eq!(city.buildings[0].bbox_min, [-5.5, 0.0, -0.5]);
    check_city(&city, 64);
}

fn base64(data: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            out.push(if k <= c.len() {
                A[(n >> (18 - 6 * k) & 63) as usize] as char
            } else {
                '='
            });
        }
    }
    out
}

#[test]
fn gltf_nodes_are_buildings() {
    // One 2×2 roof quad at y = 3 and its floor at y = 0, instanced by two translated nodes.
    let pos: [f32; 24] = [
        0., 3., 0., 2., 3., 0., 2., 3., 2., 0., 3., 2., 0., 0., 0., 2., 0., 0., 2., 0., 2., 0., 0., 2.,
    ];
    let idx: [u16; 12] = [0, 3, 2, 0, 2, 1, 4, 5, 6, 4, 6, 7];
    let mut buf: Vec<u8> = pos.iter().flat_map(|f| f.to_le_bytes()).collect();
    buf.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0,1]}}],
        "nodes":[{{"name":"west","mesh":0,"translation":[-10,0,0]}},{{"mesh":0,"translation":[10,0,4]}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
        "buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{}"}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":96}},{{"buffer":0,"byteOffset":96,"byteLength":24}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":8,"type":"VEC3","min":[0,0,0],"max":[2,3,2]}},
                     {{"bufferView":1,"componentType":5123,"count":12,"type":"SCALAR"}}]}}"#,
        buf.len(),
        base64(&buf)
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.gltf");
    std::fs::write(&path, json).unwrap();
    let (city, report) = prepare(&path, &PrepOptions::default()).unwrap();
    let names: Vec<&str> = city.buildings.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["west", "node 1"]);
    assert_eq!(report.origin, [1.0, 3.0, 0.0]);
    assert_eq!(city.buildings[0].bbox_min, [-11.0, 0.0, -3.0]);
    assert!((footprint::area(&city.buildings[1].footprint) - 4.0).abs() < 1e-4);
    check_city(&city, 64);
}
