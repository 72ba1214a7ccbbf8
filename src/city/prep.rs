//! `prepare`: a city file (CityJSON, or glTF/OBJ with one building per node/object) to a
//! [`City`] in the world frame, with footprints, fused buildings and context geometry.

use std::path::Path;

use super::flat::{pastel, push_triangle};
use super::{Building, City, CityError, footprint, fuse};
use crate::mesh::Mesh;
use crate::scene::cityjson::{self, CityJsonOptions, Tri64};
use crate::scene::{SceneData, SceneError};

/// How a city is prepared.
#[derive(Clone, Debug)]
pub struct PrepOptions {
    /// CityJSON LoD to use, exactly as written ("1", "2.2"); None = each object's highest.
    pub lod: Option<String>,
    /// Vertex budget per footprint (all rings); larger ones are simplified.
    pub max_footprint_vertices: usize,
    /// Fuse buildings whose footprints overlap (needed by the canonical-view depth test).
    pub fuse: bool,
    /// What a glTF/OBJ city may read of the files it names.
    pub load: crate::scene::LoadOptions,
}

impl Default for PrepOptions {
    fn default() -> Self {
        Self {
            lod: None,
            max_footprint_vertices: footprint::DEFAULT_MAX_VERTICES,
            fuse: true,
            load: crate::scene::LoadOptions::default(),
        }
    }
}

/// What [`prepare`] did.
#[derive(Clone, Debug, Default)]
pub struct PrepReport {
    /// Buildings read from the file (parts joined), before footprints and fusion.
    pub input_buildings: usize,
    /// Buildings in the result.
    pub buildings: usize,
    /// Groups of buildings fused into one, and buildings removed by fusing.
    pub fused_groups: usize,
    pub fusions: usize,
    /// Objects skipped (unusable geometry, empty footprint).
    pub skipped: usize,
    pub warnings: Vec<String>,
    pub context_triangles: usize,
    /// Source coordinates of the world origin (see `world_frame`).
    pub origin: [f64; 3],
    /// How source coordinates map to the world frame, with the numbers.
    pub world_frame: String,
}

/// Largest extent of a city (m): beyond it f32 world coordinates lose centimeters.
pub const MAX_EXTENT: f64 = 1.0e6;

fn check_extent(lo: [f64; 3], hi: [f64; 3], path: &Path) -> Result<(), CityError> {
    if (0..3).all(|k| hi[k] - lo[k] <= MAX_EXTENT) {
        return Ok(());
    }
    Err(SceneError::invalid(
        path,
        format!("the geometry spans {lo:?} to {hi:?}, more than {MAX_EXTENT} m (wrong transform or units?)"),
    )
    .into())
}

/// Linear RGB of context geometry by CityJSON type.
pub fn context_color(kind: &str) -> [f32; 3] {
    match kind {
        "TINRelief" | "LandUse" => [0.62, 0.66, 0.56],
        "Road" | "Railway" | "TransportSquare" | "Waterway" => [0.18, 0.18, 0.19],
        "WaterBody" => [0.12, 0.28, 0.62],
        "PlantCover" | "SolitaryVegetationObject" => [0.16, 0.42, 0.14],
        "Bridge" | "BridgePart" => [0.45, 0.45, 0.45],
        _ => [0.55, 0.55, 0.55],
    }
}

/// Reads `path` by extension (.json/.city.json: CityJSON; .gltf/.glb/.obj: one building
/// per glTF node or OBJ object) and prepares the city.
pub fn prepare(path: &Path, opts: &PrepOptions) -> Result<(City, PrepReport), CityError> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if name.ends_with(".json") {
        let bytes = std::fs::read(path).map_err(|source| CityError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        prepare_cityjson(&bytes, path, opts)
    } else if [".gltf", ".glb", ".obj"].iter().any(|e| name.ends_with(e)) {
        prepare_mesh_file(path, opts)
    } else {
        Err(CityError::UnknownFormat {
            path: path.to_path_buf(),
        })
    }
}

/// Prepares CityJSON held in memory (`path` names it in messages).
pub fn prepare_cityjson(bytes: &[u8], path: &Path, opts: &PrepOptions) -> Result<(City, PrepReport), CityError> {
    let model = cityjson::parse(bytes, path, &CityJsonOptions { lod: opts.lod.clone() })?;
    // Origin: center of the (x, y) bounds of everything used, on its lowest z.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for o in model.buildings.iter().chain(&model.context) {
        for p in o.triangles.iter().flatten() {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    check_extent(lo, hi, path)?;
    let (cx, cy, z_min) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]);
    // Computed in f64 (source coordinates are large), stored in f32.
    let world = |t: &Tri64| t.map(|p| [(p[0] - cx) as f32, (p[2] - z_min) as f32, (-(p[1] - cy)) as f32]);
    let mut report = PrepReport {
        input_buildings: model.buildings.len(),
        skipped: model.skipped,
        warnings: model.warnings,
        origin: [cx, cy, z_min],
        world_frame: format!("world = (x − cx, z − z_min, −(y − cy)) with cx={cx:.3}, cy={cy:.3}, z_min={z_min:.3}"),
        ..Default::default()
    };
    let buildings = model
        .buildings
        .iter()
        .map(|b| (b.id.clone(), b.triangles.iter().map(world).collect::<Vec<_>>()))
        .collect();
    let mut context = Mesh::default();
    for o in &model.context {
        let color = context_color(&o.kind);
        for t in &o.triangles {
            push_triangle(&mut context, world(t), color);
        }
    }
    finish(buildings, context, path, opts, report.origin, &mut report).map(|c| (c, report))
}

/// glTF/OBJ: already +Y up; the origin is the ground center of the bounds.
fn prepare_mesh_file(path: &Path, opts: &PrepOptions) -> Result<(City, PrepReport), CityError> {
    let (scene, objects) = crate::scene::load_objects_with(path, opts.load)?;
    let SceneData::Triangles(tris) = scene.data else {
        return Err(SceneError::invalid(path, "not a triangle scene").into());
    };
    let (lo, hi) = tris.bounds().ok_or_else(|| CityError::NoBuildings {
        path: path.to_path_buf(),
        msg: "no triangles".into(),
    })?;
    check_extent(lo.to_array().map(f64::from), hi.to_array().map(f64::from), path)?;
    let (cx, y_min, cz) = (
        0.5 * (lo.x as f64 + hi.x as f64),
        lo.y as f64,
        0.5 * (lo.z as f64 + hi.z as f64),
    );
    let mut report = PrepReport {
        warnings: scene.warnings,
        origin: [cx, cz, y_min],
        world_frame: format!("world = (x − cx, y − y_min, z − cz) with cx={cx:.3}, cz={cz:.3}, y_min={y_min:.3}"),
        ..Default::default()
    };
    let mut per_object: Vec<Vec<[[f32; 3]; 3]>> = vec![Vec::new(); objects.names.len()];
    for (t, &o) in tris.triangles.iter().zip(&objects.triangle_object) {
        let p = t.map(|i| {
            let p = tris.positions[i as usize];
            [
                (p.x as f64 - cx) as f32,
                (p.y as f64 - y_min) as f32,
                (p.z as f64 - cz) as f32,
            ]
        });
        if let Some(v) = per_object.get_mut(o as usize) {
            v.push(p);
        }
    }
    let buildings: Vec<(String, Vec<[[f32; 3]; 3]>)> = objects
        .names
        .into_iter()
        .zip(per_object)
        .enumerate()
        .filter(|(_, (_, t))| !t.is_empty())
        .map(|(k, (n, t))| (if n.is_empty() { format!("object {k}") } else { n }, t))
        .collect();
    report.input_buildings = buildings.len();
    finish(buildings, Mesh::default(), path, opts, report.origin, &mut report).map(|c| (c, report))
}

/// Building meshes and footprints, fusion, the report's counts.
fn finish(
    buildings: Vec<(String, Vec<[[f32; 3]; 3]>)>,
    context: Mesh,
    path: &Path,
    opts: &PrepOptions,
    origin: [f64; 3],
    report: &mut PrepReport,
) -> Result<City, CityError> {
    let mut out = Vec::with_capacity(buildings.len());
    for (name, tris) in buildings {
        let color = pastel(&name);
        let mut mesh = Mesh::default();
        for t in tris {
            push_triangle(&mut mesh, t, color);
        }
        let fp = footprint::footprint_of_mesh(&mesh, opts.max_footprint_vertices);
        if fp.rings.is_empty() || footprint::area(&fp) <= 0.0 {
            report.warnings.push(format!(
                "building {name}: empty footprint (no area seen from above); skipped"
            ));
            report.skipped += 1;
            continue;
        }
        let mut b = Building {
            name,
            mesh,
            footprint: fp,
            ..Default::default()
        };
        b.update_bbox();
        out.push(b);
    }
    if out.is_empty() {
        return Err(CityError::NoBuildings {
            path: path.to_path_buf(),
            msg: format!("{} read, {} skipped", report.input_buildings, report.skipped),
        });
    }
    if opts.fuse {
        let (fused, stats) = fuse::fuse(out, opts.max_footprint_vertices);
        out = fused;
        report.fused_groups = stats.groups;
        report.fusions = stats.fusions;
    }
    report.buildings = out.len();
    report.context_triangles = context.triangle_count();
    Ok(City {
        buildings: out,
        context,
        origin,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(objects: &str, vertices: &str) -> String {
        format!(
            r#"{{"type":"CityJSON","version":"2.0","transform":{{"scale":[0.001,0.001,0.001],"translate":[100,200,5]}},
            "vertices":[{vertices}],"CityObjects":{{{objects}}}}}"#
        )
    }

    fn prep(s: &str) -> Result<(City, PrepReport), String> {
        prepare_cityjson(s.as_bytes(), Path::new("t.json"), &PrepOptions::default()).map_err(|e| e.to_string())
    }

    const SQUARE: &str =
        "[0,0,0],[10000,0,0],[10000,10000,0],[0,10000,0],[0,0,3000],[10000,0,3000],[10000,10000,3000],[0,10000,3000]";

    #[test]
    fn world_frame_and_flat_shading() {
        let objects = r#""a":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[
            [[0,3,2,1]],[[4,5,6,7]],[[0,1,5,4]]]}]}"#;
        let (city, report) = prep(&doc(objects, SQUARE)).unwrap();
        assert_eq!(report.origin, [105.0, 205.0, 5.0]);
        assert!(report.world_frame.contains("cx=105.000"), "{}", report.world_frame);
        let b = &city.buildings[0];
        assert_eq!(b.bbox_min, [-5.0, 0.0, -5.0]);
        assert_eq!(b.bbox_max, [5.0, 3.0, 5.0]);
        assert_eq!(b.mesh.vertices.len(), 3 * b.mesh.triangle_count(), "unshared vertices");
        // The roof faces up in world space; the wall y = 0 (south) faces −north = +z.
        assert!(b.mesh.vertices.iter().any(|v| v.normal == [0.0, 1.0, 0.0]));
        assert!(b.mesh.vertices.iter().any(|v| v.normal[2] > 0.99));
        assert!((footprint::area(&b.footprint) - 100.0).abs() < 1e-3);
    }

    #[test]
    fn degenerate_footprint_is_skipped_with_its_name() {
        // "wall" has only a vertical face.
        let objects = r#""a":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,3,2,1]]]}]},
            "wall":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,1,5,4]]]}]}"#;
        let (city, report) = prep(&doc(objects, SQUARE)).unwrap();
        assert_eq!(city.buildings.len(), 1);
        assert_eq!(report.skipped, 1);
        assert!(
            report
                .warnings
                .iter()
                .any(|w| w.contains("building wall") && w.contains("empty footprint"))
        );
        let only_wall =
            r#""wall":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,1,5,4]]]}]}"#;
        assert!(
            prep(&doc(only_wall, SQUARE))
                .unwrap_err()
                .contains("no usable building")
        );
    }

    #[test]
    fn huge_extent_and_mutated_documents_fail_cleanly() {
        let objects = r#""a":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,3,2,1]],[[4,5,6,7]]]}]},
            "r":{"type":"Road","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,1,5,4]]]}]}"#;
        let huge = doc(
            objects,
            &SQUARE.replace("[10000,10000,3000]", "[100000000000,10000,3000]"),
        );
        assert!(prep(&huge).unwrap_err().contains("more than"));
        let base = doc(objects, SQUARE);
        let mut state = 99u64;
        for _ in 0..400 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let mut b = base.clone().into_bytes();
            for _ in 0..3 {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let at = (state >> 33) as usize % b.len();
                b[at] = b"0123456789-,]e"[(state >> 20) as usize % 14];
            }
            let _ = prepare_cityjson(&b, Path::new("m.json"), &PrepOptions::default());
        }
    }

    #[test]
    fn context_gets_type_colors() {
        let objects = r#""a":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,3,2,1]]]}]},
            "w":{"type":"WaterBody","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[4,5,6,7]]]}]}"#;
        let (city, report) = prep(&doc(objects, SQUARE)).unwrap();
        assert_eq!(report.context_triangles, 2);
        assert!(
            city.context
                .vertices
                .iter()
                .all(|v| v.color == context_color("WaterBody"))
        );
    }
}
