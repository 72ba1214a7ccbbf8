//! CityJSON 1.0/1.1/2.0 reader: city objects as triangles in source coordinates.
//!
//! Vertices are decoded with `transform` (required from 1.1 on, where vertices are
//! integers). Every surface is a polygon whose first ring is the outer boundary and the
//! rest holes; it is triangulated with earcut after projecting onto its best-fit plane
//! (Newell's normal). Buildings are objects of type `Building`; `BuildingPart`s and other
//! `Building*` sub-objects join the building they descend from via `parents` (or the
//! building's `children`). Everything else with surfaces is context geometry.
//!
//! Problems of the whole file (JSON, version, transform, vertices) are errors; a problem
//! confined to one object (bad boundary shape, index out of range, short ring) skips that
//! object with a warning naming its id.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use serde_json::Value;

use super::SceneError;

/// Versions whose layout this reader knows.
const VERSIONS: &[&str] = &["1.0", "1.1", "2.0"];
/// Longest `parents` chain followed (guards against cycles).
const MAX_PARENT_DEPTH: usize = 32;
/// Largest coordinate magnitude accepted (m), after the transform.
const MAX_COORDINATE: f64 = 1e9;
/// Warnings kept in full; later ones are counted in a summary line.
const MAX_WARNINGS: usize = 200;

/// Which geometries are read.
#[derive(Clone, Debug, Default)]
pub struct CityJsonOptions {
    /// Exact LoD to use ("1", "2.2"); None = the highest LoD each object has.
    pub lod: Option<String>,
}

/// A triangle in source coordinates (x east, y north, z up), meters.
pub type Tri64 = [[f64; 3]; 3];

/// One building (with its parts) or one context object.
#[derive(Clone, Debug, Default)]
pub struct CityJsonObject {
    /// Object id (for a building, the id of the `Building`).
    pub id: String,
    /// CityJSON type (`Building`, `Road`, …).
    pub kind: String,
    pub triangles: Vec<Tri64>,
}

/// What the reader produced.
#[derive(Clone, Debug, Default)]
pub struct CityJsonModel {
    pub version: String,
    pub buildings: Vec<CityJsonObject>,
    pub context: Vec<CityJsonObject>,
    /// Objects (or building parts) skipped because their geometry was unusable.
    pub skipped: usize,
    /// Surfaces dropped because they were degenerate (zero area, collinear).
    pub degenerate_surfaces: usize,
    pub warnings: Vec<String>,
}

pub fn load(path: &Path, opts: &CityJsonOptions) -> Result<CityJsonModel, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes, path, opts)
}

/// Reads CityJSON held in memory; `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path, opts: &CityJsonOptions) -> Result<CityJsonModel, SceneError> {
    let invalid = |msg: String| SceneError::invalid(path, msg);
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let root: Value = serde_json::from_slice(bytes).map_err(|e| invalid(format!("invalid JSON: {e}")))?;
    let root = root
        .as_object()
        .ok_or_else(|| invalid("the top level is not a JSON object".into()))?;
    match root.get("type").and_then(Value::as_str) {
        Some("CityJSON") => {}
        Some(t) => return Err(invalid(format!("`type` is \"{t}\", expected \"CityJSON\""))),
        None => return Err(invalid("missing member `type` (\"CityJSON\")".into())),
    }
    let version = match root.get("version") {
        Some(Value::String(v)) => v.clone(),
        Some(v) => return Err(invalid(format!("`version` is not a string: {v}"))),
        None => return Err(invalid("missing member `version`".into())),
    };
    if !VERSIONS.contains(&version.as_str()) {
        return Err(invalid(format!(
            "unsupported CityJSON version \"{version}\" (supported: {})",
            VERSIONS.join(", ")
        )));
    }
    let (scale, translate) = match root.get("transform") {
        Some(t) => read_transform(t).map_err(|e| invalid(format!("`transform`: {e}")))?,
        None if version == "1.0" => ([1.0; 3], [0.0; 3]),
        None => {
            return Err(invalid(format!(
                "missing member `transform` (required by CityJSON {version})"
            )));
        }
    };
    let vertices = read_vertices(root.get("vertices"), scale, translate).map_err(invalid)?;
    let objects = root
        .get("CityObjects")
        .ok_or_else(|| invalid("missing member `CityObjects`".into()))?
        .as_object()
        .ok_or_else(|| invalid("`CityObjects` is not an object".into()))?;

    let mut model = CityJsonModel {
        version,
        ..Default::default()
    };
    let mut warnings = Warnings::default();
    let owner = building_owners(objects);
    // Buildings keyed by their root id, in id order (serde_json maps are sorted).
    let mut buildings: BTreeMap<String, CityJsonObject> = BTreeMap::new();
    for (id, obj) in objects {
        let Some(obj) = obj.as_object() else {
            warnings.push(format!("object {id}: not a JSON object; skipped"));
            model.skipped += 1;
            continue;
        };
        let kind = obj.get("type").and_then(Value::as_str).unwrap_or("");
        if kind.is_empty() {
            warnings.push(format!("object {id}: missing `type`; skipped"));
            model.skipped += 1;
            continue;
        }
        let is_building = kind.starts_with("Building");
        let geometry = match obj.get("geometry") {
            None => None,
            Some(Value::Array(g)) if g.is_empty() => None,
            Some(Value::Array(g)) => Some(g.as_slice()),
            Some(_) => {
                warnings.push(format!("object {id}: `geometry` is not an array; skipped"));
                model.skipped += 1;
                continue;
            }
        };
        let Some(geometry) = geometry else {
            // Buildings are often split into parts that carry the geometry.
            let has_parts = obj
                .get("children")
                .and_then(Value::as_array)
                .is_some_and(|c| !c.is_empty());
            if kind == "Building" && !has_parts {
                warnings.push(format!("building {id}: no geometry; skipped"));
                model.skipped += 1;
            }
            continue;
        };
        let mut tris = Vec::new();
        match object_triangles(geometry, &vertices, opts, &mut tris, &mut model.degenerate_surfaces) {
            Ok(true) => {}
            Ok(false) => {
                let lod = opts.lod.as_deref().map_or(String::new(), |l| format!(" at LoD {l}"));
                if is_building || opts.lod.is_none() {
                    warnings.push(format!("object {id} ({kind}): no surface geometry{lod}; skipped"));
                    model.skipped += 1;
                }
                continue;
            }
            Err(e) => {
                warnings.push(format!("object {id} ({kind}): {e}; skipped"));
                model.skipped += 1;
                continue;
            }
        }
        if tris.is_empty() {
            warnings.push(format!("object {id} ({kind}): all surfaces are degenerate; skipped"));
            model.skipped += 1;
            continue;
        }
        if is_building {
            let root_id = owner.get(id.as_str()).copied().unwrap_or(id.as_str());
            let b = buildings.entry(root_id.to_string()).or_insert_with(|| CityJsonObject {
                id: root_id.to_string(),
                kind: "Building".into(),
                triangles: Vec::new(),
            });
            b.triangles.extend(tris);
        } else {
            model.context.push(CityJsonObject {
                id: id.clone(),
                kind: kind.to_string(),
                triangles: tris,
            });
        }
    }
    model.buildings = buildings.into_values().collect();
    model.warnings = warnings.finish();
    if model.buildings.is_empty() && model.context.is_empty() {
        return Err(SceneError::Empty {
            path: path.to_path_buf(),
            msg: "no city object has usable surface geometry".into(),
        });
    }
    Ok(model)
}

/// Warnings with a cap, so hostile files cannot make the list huge.
#[derive(Default)]
struct Warnings {
    list: Vec<String>,
    dropped: usize,
}

impl Warnings {
    fn push(&mut self, w: String) {
        if self.list.len() < MAX_WARNINGS {
            self.list.push(w);
        } else {
            self.dropped += 1;
        }
    }
    fn finish(mut self) -> Vec<String> {
        if self.dropped > 0 {
            self.list.push(format!("… and {} more warnings", self.dropped));
        }
        self.list
    }
}

fn read_vec3(v: &Value, what: &str) -> Result<[f64; 3], String> {
    let a = v
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| format!("`{what}` is not an array of 3 numbers"))?;
    let mut out = [0.0; 3];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x
            .as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{what}` has a non-numeric or non-finite entry: {x}"))?;
    }
    Ok(out)
}

fn read_transform(t: &Value) -> Result<([f64; 3], [f64; 3]), String> {
    let t = t.as_object().ok_or("not an object")?;
    let scale = read_vec3(t.get("scale").ok_or("missing member `scale`")?, "scale")?;
    let translate = read_vec3(t.get("translate").ok_or("missing member `translate`")?, "translate")?;
    if scale.contains(&0.0) {
        return Err(format!("`scale` has a zero entry: {scale:?}"));
    }
    Ok((scale, translate))
}

fn read_vertices(v: Option<&Value>, scale: [f64; 3], translate: [f64; 3]) -> Result<Vec<[f64; 3]>, String> {
    let v = v
        .ok_or("missing member `vertices`")?
        .as_array()
        .ok_or("`vertices` is not an array")?;
    let mut out = Vec::with_capacity(v.len());
    for (i, p) in v.iter().enumerate() {
        let p = read_vec3(p, &format!("vertices[{i}]"))?;
        let w = [0, 1, 2].map(|k| p[k] * scale[k] + translate[k]);
        if !w.iter().all(|c| c.is_finite()) {
            return Err(format!("vertices[{i}] is not finite after the transform"));
        }
        // Beyond this, products in the triangulation lose all precision or overflow.
        if w.iter().any(|c| c.abs() > MAX_COORDINATE) {
            return Err(format!(
                "vertices[{i}] = {w:?} is implausibly far from the origin (> {MAX_COORDINATE} m)"
            ));
        }
        out.push(w);
    }
    Ok(out)
}

/// Maps each `Building*` sub-object to the id of the `Building` it belongs to.
fn building_owners(objects: &serde_json::Map<String, Value>) -> HashMap<&str, &str> {
    let kind = |id: &str| objects.get(id).and_then(|o| o.get("type")).and_then(Value::as_str);
    let mut parent: HashMap<&str, &str> = HashMap::new();
    for (id, o) in objects {
        if let Some(p) = o
            .get("parents")
            .and_then(Value::as_array)
            .and_then(|p| p.first())
            .and_then(Value::as_str)
        {
            parent.insert(id.as_str(), p);
        }
        for c in o.get("children").and_then(Value::as_array).into_iter().flatten() {
            if let Some(c) = c.as_str() {
                parent.entry(c).or_insert(id.as_str());
            }
        }
    }
    let mut owner = HashMap::new();
    for (id, o) in objects {
        if !o
            .get("type")
            .and_then(Value::as_str)
            .is_some_and(|t| t.starts_with("Building"))
        {
            continue;
        }
        let mut cur = id.as_str();
        for _ in 0..MAX_PARENT_DEPTH {
            if kind(cur) == Some("Building") {
                break;
            }
            match parent.get(cur) {
                Some(&p) if objects.contains_key(p) => cur = p,
                _ => break,
            }
        }
        if kind(cur) == Some("Building") {
            owner.insert(id.as_str(), cur);
        }
    }
    owner
}

/// The LoD of a geometry as a string (1.0 files use numbers).
fn lod_of(g: &Value) -> Option<String> {
    match g.get("lod")? {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        _ => None,
    }
}

fn lod_rank(l: &str) -> f64 {
    l.parse::<f64>().unwrap_or(-1.0)
}

/// Appends the triangles of the chosen LoD of one object. Ok(false) when it has no
/// surface geometry at that LoD.
fn object_triangles(
    geometry: &[Value],
    vertices: &[[f64; 3]],
    opts: &CityJsonOptions,
    out: &mut Vec<Tri64>,
    degenerate: &mut usize,
) -> Result<bool, String> {
    const SURFACE_TYPES: &[&str] = &[
        "MultiSurface",
        "CompositeSurface",
        "Solid",
        "MultiSolid",
        "CompositeSolid",
    ];
    let usable: Vec<(usize, &Value, String)> = geometry
        .iter()
        .enumerate()
        .filter(|(_, g)| {
            g.get("type")
                .and_then(Value::as_str)
                .is_some_and(|t| SURFACE_TYPES.contains(&t))
        })
        .map(|(i, g)| (i, g, lod_of(g).unwrap_or_default()))
        .collect();
    let chosen = match &opts.lod {
        Some(l) => l.clone(),
        None => match usable.iter().max_by(|a, b| lod_rank(&a.2).total_cmp(&lod_rank(&b.2))) {
            Some((_, _, l)) => l.clone(),
            None => return Ok(false),
        },
    };
    let mut any = false;
    for (gi, g, lod) in usable.iter().filter(|u| u.2 == chosen) {
        let _ = lod;
        any = true;
        let kind = g.get("type").and_then(Value::as_str).unwrap_or("");
        let b = g
            .get("boundaries")
            .ok_or_else(|| format!("geometry {gi}: missing `boundaries`"))?;
        // Nesting depth above the surface level: surfaces, shells→surfaces, solids→….
        let depth = match kind {
            "MultiSurface" | "CompositeSurface" => 0,
            "Solid" => 1,
            _ => 2,
        };
        let mut surfaces = Vec::new();
        collect_surfaces(b, depth, &mut surfaces).map_err(|e| format!("geometry {gi} ({kind}): boundaries {e}"))?;
        for (si, s) in surfaces.iter().enumerate() {
            let rings = read_surface(s, vertices).map_err(|e| format!("geometry {gi} ({kind}): surface {si}: {e}"))?;
            let before = out.len();
            triangulate(&rings, out);
            if out.len() == before {
                *degenerate += 1;
            }
        }
    }
    Ok(any)
}

fn collect_surfaces<'a>(v: &'a Value, depth: usize, out: &mut Vec<&'a Value>) -> Result<(), String> {
    let a = v
        .as_array()
        .ok_or("are not nested arrays as the geometry type requires")?;
    if depth == 0 {
        out.extend(a);
    } else {
        for x in a {
            collect_surfaces(x, depth - 1, out)?;
        }
    }
    Ok(())
}

/// A surface's rings as points (repeated closing points removed).
fn read_surface(s: &Value, vertices: &[[f64; 3]]) -> Result<Vec<Vec<[f64; 3]>>, String> {
    let rings = s.as_array().ok_or("not an array of rings")?;
    if rings.is_empty() {
        return Err("has no rings".into());
    }
    let mut out = Vec::with_capacity(rings.len());
    for (ri, r) in rings.iter().enumerate() {
        let r = r
            .as_array()
            .ok_or_else(|| format!("ring {ri} is not an array of vertex indices"))?;
        let mut pts: Vec<[f64; 3]> = Vec::with_capacity(r.len());
        for i in r {
            let i = i
                .as_u64()
                .ok_or_else(|| format!("ring {ri}: vertex index {i} is not a non-negative integer"))?;
            let p = usize::try_from(i).ok().and_then(|i| vertices.get(i)).ok_or_else(|| {
                format!(
                    "ring {ri}: vertex index {i} is out of range ({} vertices)",
                    vertices.len()
                )
            })?;
            if pts.last() != Some(p) {
                pts.push(*p);
            }
        }
        if pts.len() > 1 && pts.first() == pts.last() {
            pts.pop();
        }
        if pts.len() < 3 {
            return Err(format!("ring {ri} has {} distinct vertices (need ≥ 3)", pts.len()));
        }
        out.push(pts);
    }
    Ok(out)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Newell's normal of a ring (length = twice its area): robust for non-planar rings.
fn newell(ring: &[[f64; 3]]) -> [f64; 3] {
    let mut n = [0.0; 3];
    for (k, a) in ring.iter().enumerate() {
        let b = ring[(k + 1) % ring.len()];
        n[0] += (a[1] - b[1]) * (a[2] + b[2]);
        n[1] += (a[2] - b[2]) * (a[0] + b[0]);
        n[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    n
}

/// Triangulates a polygon with holes (first ring outer), oriented along the outer ring's
/// Newell normal; degenerate polygons and zero-area triangles add nothing.
pub fn triangulate(rings: &[Vec<[f64; 3]>], out: &mut Vec<Tri64>) {
    let Some(outer) = rings.first() else { return };
    let n = newell(outer);
    let len = dot(n, n).sqrt();
    // Zero or sub-mm² area: collinear or repeated points.
    if !len.is_finite() || len <= 1e-9 {
        return;
    }
    let n = n.map(|c| c / len);
    let keep = |t: Tri64| dot(cross(sub(t[1], t[0]), sub(t[2], t[0])), n) > 1e-12;
    if rings.len() == 1 && outer.len() == 3 {
        let t = [outer[0], outer[1], outer[2]];
        if keep(t) {
            out.push(t);
        }
        return;
    }
    // Orthonormal basis (u, v) of the plane, with u × v = n so the winding is preserved.
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = cross(helper, n);
    let ul = dot(u, u).sqrt();
    let u = u.map(|c| c / ul);
    let v = cross(n, u);
    let o = outer[0];
    let mut flat = Vec::new();
    let mut holes = Vec::new();
    let mut pts = Vec::new();
    for (k, r) in rings.iter().enumerate() {
        if k > 0 {
            holes.push(pts.len());
        }
        for &p in r {
            let d = sub(p, o);
            flat.push(dot(d, u));
            flat.push(dot(d, v));
            pts.push(p);
        }
    }
    let Ok(idx) = earcutr::earcut(&flat, &holes, 2) else {
        return;
    };
    for t in idx.chunks_exact(3) {
        let (Some(&a), Some(&b), Some(&c)) = (pts.get(t[0]), pts.get(t[1]), pts.get(t[2])) else {
            continue;
        };
        // earcut's output winding is not specified: orient along the surface normal.
        let area = dot(cross(sub(b, a), sub(c, a)), n);
        if area > 1e-12 {
            out.push([a, b, c]);
        } else if area < -1e-12 {
            out.push([a, c, b]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<CityJsonModel, String> {
        parse(s.as_bytes(), Path::new("t.city.json"), &CityJsonOptions::default()).map_err(|e| e.to_string())
    }

    /// A 10×10×5 box as a Solid, plus a road.
    pub(crate) fn box_doc(extra_objects: &str) -> String {
        format!(
            r#"{{"type":"CityJSON","version":"2.0",
            "transform":{{"scale":[0.01,0.01,0.01],"translate":[1000,2000,0]}},
            "vertices":[[0,0,0],[1000,0,0],[1000,1000,0],[0,1000,0],[0,0,500],[1000,0,500],[1000,1000,500],[0,1000,500],
                        [-500,-500,0],[1500,-500,0],[1500,1500,0]],
            "CityObjects":{{
              "b1":{{"type":"Building","geometry":[{{"type":"Solid","lod":"1","boundaries":[[
                 [[0,3,2,1]],[[4,5,6,7]],[[0,1,5,4]],[[1,2,6,5]],[[2,3,7,6]],[[3,0,4,7]]]]}}]}},
              "r1":{{"type":"Road","geometry":[{{"type":"MultiSurface","lod":"1","boundaries":[[[8,9,10]]]}}]}}
              {extra_objects}
            }}}}"#
        )
    }

    #[test]
    fn box_building_and_road() {
        let m = parse_str(&box_doc("")).unwrap();
        assert_eq!(m.buildings.len(), 1);
        assert_eq!(m.buildings[0].triangles.len(), 12);
        assert_eq!(m.context.len(), 1);
        assert_eq!(m.context[0].kind, "Road");
        let t = m.buildings[0].triangles[0];
        assert!(t.iter().all(|p| p[0] >= 1000.0 && p[0] <= 1010.0 && p[1] >= 2000.0));
        // Outward orientation is kept: the bottom face (0,3,2,1) points down.
        let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
        assert!(n[2] < 0.0);
    }

    #[test]
    fn polygon_with_hole_keeps_the_hole() {
        let sq = |s: f64| vec![[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]];
        let mut hole = sq(1.0);
        hole.reverse();
        let mut out = Vec::new();
        triangulate(&[sq(2.0), hole], &mut out);
        let area: f64 = out
            .iter()
            .map(|t| 0.5 * cross(sub(t[1], t[0]), sub(t[2], t[0]))[2])
            .sum();
        assert!((area - 12.0).abs() < 1e-9, "area {area}");
        let mut out = Vec::new();
        triangulate(&[vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]], &mut out);
        assert!(out.is_empty(), "collinear face dropped");
    }

    #[test]
    fn building_parts_join_their_parent() {
        let extra = r#","b2":{"type":"Building","children":["p1"]},
            "p1":{"type":"BuildingPart","parents":["b2"],"geometry":[{"type":"MultiSurface","lod":"2","boundaries":[[[0,1,2]]]}]}"#;
        let m = parse_str(&box_doc(extra)).unwrap();
        assert_eq!(m.buildings.len(), 2);
        assert_eq!(m.buildings[1].id, "b2");
        assert_eq!(m.buildings[1].triangles.len(), 1);
    }

    #[test]
    fn lod_selection() {
        let extra = r#","b3":{"type":"Building","geometry":[
            {"type":"MultiSurface","lod":"1","boundaries":[[[0,1,2]]]},
            {"type":"MultiSurface","lod":"2.2","boundaries":[[[0,1,2]],[[0,2,3]]]}]}"#;
        let m = parse_str(&box_doc(extra)).unwrap();
        let b3 = m.buildings.iter().find(|b| b.id == "b3").unwrap();
        assert_eq!(b3.triangles.len(), 2, "highest LoD by default");
        let opts = CityJsonOptions { lod: Some("1".into()) };
        let m = parse(box_doc(extra).as_bytes(), Path::new("t"), &opts).unwrap();
        let b3 = m.buildings.iter().find(|b| b.id == "b3").unwrap();
        assert_eq!(b3.triangles.len(), 1);
    }

    #[test]
    fn multi_solid_and_composite_surface() {
        let extra = r#","ms":{"type":"Building","geometry":[{"type":"MultiSolid","lod":"1","boundaries":[
                [[[[0,3,2,1]],[[4,5,6,7]]]], [[[[0,1,5,4]]]]]}]},
            "cs":{"type":"PlantCover","geometry":[{"type":"CompositeSurface","lod":"1","boundaries":[[[8,9,10]],[[0,1,2]]]}]}"#;
        let m = parse_str(&box_doc(extra)).unwrap();
        let ms = m.buildings.iter().find(|b| b.id == "ms").unwrap();
        assert_eq!(ms.triangles.len(), 6);
        let cs = m.context.iter().find(|o| o.id == "cs").unwrap();
        assert_eq!((cs.kind.as_str(), cs.triangles.len()), ("PlantCover", 2));
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let doc = box_doc("");
        let no_transform = doc.replace(
            r#""transform":{"scale":[0.01,0.01,0.01],"translate":[1000,2000,0]},"#,
            "",
        );
        assert!(
            parse_str(&no_transform)
                .unwrap_err()
                .contains("missing member `transform`")
        );
        assert!(parse_str("{\"type\":").unwrap_err().contains("invalid JSON"));
        assert!(
            parse_str(&doc.replace("\"2.0\"", "\"9.9\""))
                .unwrap_err()
                .contains("version \"9.9\"")
        );
        assert!(
            parse_str(&doc.replace("[1000,1000,500]", "[1000,\"x\",500]"))
                .unwrap_err()
                .contains("vertices[6]")
        );
        assert!(parse_str("[]").unwrap_err().contains("not a JSON object"));
        assert!(
            parse_str(&doc.replace("[1000,1000,500]", "[1e300,1000,500]"))
                .unwrap_err()
                .contains("implausibly far")
        );
    }

    #[test]
    fn bad_objects_are_skipped_with_a_warning() {
        let extra = r#","bad":{"type":"Building","geometry":[{"type":"Solid","lod":"1","boundaries":[[[[0,1,99]]]]}]},
            "short":{"type":"Building","geometry":[{"type":"MultiSurface","lod":"1","boundaries":[[[0,1]]]}]},
            "empty":{"type":"Building","geometry":[]},
            "shape":{"type":"Building","geometry":[{"type":"Solid","lod":"1","boundaries":[1,2]}]}"#;
        let m = parse_str(&box_doc(extra)).unwrap();
        assert_eq!(m.buildings.len(), 1);
        assert_eq!(m.skipped, 4);
        let w = m.warnings.join("\n");
        assert!(w.contains("object bad") && w.contains("out of range"), "{w}");
        assert!(w.contains("object short") && w.contains("need ≥ 3"), "{w}");
        assert!(w.contains("building empty: no geometry"), "{w}");
        assert!(w.contains("object shape"), "{w}");
    }

    #[test]
    fn truncated_and_mutated_json_never_panics() {
        let doc = box_doc("");
        let bytes = doc.as_bytes();
        for n in (0..bytes.len()).step_by(7) {
            let _ = parse(&bytes[..n], Path::new("t"), &CityJsonOptions::default());
        }
        let mut state = 0x1234_5678_u64;
        for _ in 0..2000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let mut b = bytes.to_vec();
            let at = (state >> 33) as usize % b.len();
            b[at] = b"0123456789-[]{},\":e.9"[(state >> 20) as usize % 21];
            let _ = parse(&b, Path::new("t"), &CityJsonOptions::default());
        }
    }
}
