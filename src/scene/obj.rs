//! Wavefront OBJ + MTL importer (tobj: triangulated, one index shared by position, normal
//! and UV).
//!
//! tobj panics on some hostile input, so we guard it: face indices are checked here first
//! with tobj's own rules (its `vt * 2 + 1` arithmetic overflows on huge or too-negative
//! indices), `l` lines are blanked (tobj would triangulate a 3-point polyline into a
//! face), and MTL colour statements with fewer than three numbers are fixed up or
//! dropped (tobj unwraps a 3-array there).
//!
//! Materials: `Kd` is the linear base color (1 when absent), `map_Kd` the texture
//! (resolved against the MTL file's directory; a missing or broken one is a warning),
//! `d`/`Tr` are ignored (opaque). A missing or broken MTL file is a warning and the
//! meshes get the default material. OBJ's V axis points up; it is flipped to the glTF
//! convention (v' = 1 − v) that [`Texture::sample`] uses. Vertex colors (`v x y z r g b`)
//! are taken as linear. Missing normals are computed (area-weighted); zero-area triangles
//! are kept.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3, Vec4};

use super::{
    AlphaMode, LoadOptions, MAX_REFERENCED_IMAGE_BYTES, Material, Scene, SceneData, SceneError, SceneObjects,
    TriangleScene, Wrap, compute_normals, read_referenced_at_most, texture,
};

const MAX_VERTICES: usize = 1 << 26;
/// Largest material library (real ones are kilobytes); a larger one is refused.
const MAX_MTL_BYTES: u64 = 1 << 26;

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    load_objects(path).map(|(s, _)| s)
}

/// [`load`], also returning which OBJ object each triangle came from.
pub fn load_objects(path: &Path) -> Result<(Scene, SceneObjects), SceneError> {
    load_objects_with(path, LoadOptions::default())
}

/// [`load_objects`] with a policy for the material libraries and textures it names (read
/// inside the OBJ's directory tree unless `opts` allows external files).
pub fn load_objects_with(path: &Path, opts: LoadOptions) -> Result<(Scene, SceneObjects), SceneError> {
    let invalid = |msg: String| SceneError::invalid(path, msg);
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // Latin-1 comments and names are common; tobj stops at invalid UTF-8.
    let text = precheck(&String::from_utf8_lossy(&bytes)).map_err(invalid)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();

    let warnings = RefCell::new(Vec::new());
    // (number of materials, directory) per MTL library that loaded, in tobj's merge order.
    let libs = RefCell::new(Vec::<(usize, PathBuf)>::new());
    let loader = |p: &Path| -> tobj::MTLLoadResult {
        let file = dir.join(p);
        let fail = |e: String| {
            warnings.borrow_mut().push(format!(
                "material library {}: {e}; default materials are used",
                file.display()
            ))
        };
        let bytes = read_referenced_at_most(&file, &dir, MAX_MTL_BYTES, opts).map_err(|e| {
            fail(e);
            tobj::LoadError::OpenFileFailed
        })?;
        let (text, fixes) = sanitize_mtl(&String::from_utf8_lossy(&bytes));
        warnings
            .borrow_mut()
            .extend(fixes.into_iter().map(|f| format!("{}: {f}", file.display())));
        let result = tobj::load_mtl_buf(&mut text.as_bytes());
        match &result {
            Ok((mats, _)) => libs
                .borrow_mut()
                .push((mats.len(), file.parent().map(Path::to_path_buf).unwrap_or_default())),
            Err(e) => fail(e.to_string()),
        }
        result
    };
    // The update covers fields that only exist under tobj features (merging, reordering).
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let (models, materials) = tobj::load_obj_buf(&mut text.as_bytes(), &options, loader)
        .map_err(|e| invalid(format!("OBJ parse error: {e}")))?;
    let mut warnings = warnings.into_inner();
    let materials = materials.unwrap_or_default();

    let mut out = TriangleScene::default();
    let mut tex_cache: HashMap<PathBuf, Option<usize>> = HashMap::new();
    let libs = libs.into_inner();
    for (i, m) in materials.iter().enumerate() {
        // The library this material came from, for its texture paths.
        let mut first = 0;
        let mtl_dir = libs
            .iter()
            .find(|(n, _)| {
                first += n;
                i < first
            })
            .map_or(dir.as_path(), |(_, d)| d.as_path());
        let texture = m.diffuse_texture.as_deref().and_then(|t| {
            let at = Referenced {
                dir: mtl_dir,
                root: &dir,
                opts,
            };
            texture(t, at, &m.name, &mut out, &mut tex_cache, &mut warnings)
        });
        let kd = Vec3::from_array(
            m.diffuse
                .unwrap_or([1.0; 3])
                .map(|c| if c.is_finite() { c } else { 1.0 }),
        );
        out.materials.push(Material {
            name: m.name.clone(),
            base_color: kd.extend(1.0),
            texture,
            alpha: AlphaMode::Opaque,
            // illum 3..=7 are the reflective illumination models of the MTL format.
            reflectance: match (m.illumination_model, m.specular) {
                (Some(3..=7), Some(ks)) if ks.iter().all(|c| c.is_finite()) => {
                    (ks.iter().sum::<f32>() / 3.0).clamp(0.0, 1.0)
                }
                _ => 0.0,
            },
        });
    }
    let mut default_material = None;
    let mut objects = SceneObjects::default();

    for model in &models {
        let mesh = &model.mesh;
        let n = mesh.positions.len() / 3;
        if n == 0 || mesh.indices.len() < 3 {
            continue;
        }
        if out.positions.len() + n > MAX_VERTICES {
            return Err(invalid(format!("the scene has more than {MAX_VERTICES} vertices")));
        }
        let base = out.positions.len() as u32;
        let tris: Vec<[u32; 3]> = mesh.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
        if let Some(t) = tris.iter().find(|t| t.iter().any(|&i| i as usize >= n)) {
            return Err(invalid(format!(
                "object '{}': face {t:?} indexes past its {n} vertices",
                model.name
            )));
        }
        let positions: Vec<Vec3> = mesh
            .positions
            .chunks_exact(3)
            .map(|p| Vec3::new(p[0], p[1], p[2]))
            .collect();

        let given: Option<Vec<Option<Vec3>>> = if mesh.normals.len() == mesh.positions.len() {
            Some(
                mesh.normals
                    .chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2]).try_normalize())
                    .collect(),
            )
        } else {
            if !mesh.normals.is_empty() {
                warnings.push(format!(
                    "object '{}': only some vertices have normals; all are computed",
                    model.name
                ));
            }
            None
        };
        let normals: Vec<Vec3> = match given {
            Some(g) if g.iter().all(Option::is_some) => g.into_iter().flatten().collect(),
            g => {
                let computed = compute_normals(&positions, &tris);
                match g {
                    Some(g) => g.into_iter().zip(computed).map(|(g, c)| g.unwrap_or(c)).collect(),
                    None => computed,
                }
            }
        };
        if mesh.texcoords.len() == n * 2 {
            out.uvs
                .extend(mesh.texcoords.chunks_exact(2).map(|t| Vec2::new(t[0], 1.0 - t[1])));
        } else {
            if !mesh.texcoords.is_empty() {
                warnings.push(format!(
                    "object '{}': only some vertices have texture coordinates; UVs are zero",
                    model.name
                ));
            }
            out.uvs.extend(std::iter::repeat_n(Vec2::ZERO, n));
        }
        if mesh.vertex_color.len() == mesh.positions.len() {
            out.colors.extend(mesh.vertex_color.chunks_exact(3).map(|c| {
                let c = Vec4::new(c[0], c[1], c[2], 1.0);
                if c.is_finite() { c } else { Vec4::ONE }
            }));
        } else {
            out.colors.extend(std::iter::repeat_n(Vec4::ONE, n));
        }
        let material = match mesh.material_id.filter(|&m| m < materials.len()) {
            Some(m) => m as u32,
            None => *default_material.get_or_insert_with(|| {
                out.materials.push(Material::default());
                out.materials.len() as u32 - 1
            }),
        };
        out.positions.extend(positions);
        out.normals.extend(normals);
        out.triangle_material.extend(std::iter::repeat_n(material, tris.len()));
        objects
            .triangle_object
            .extend(std::iter::repeat_n(objects.names.len() as u32, tris.len()));
        objects.names.push(model.name.clone());
        out.triangles.extend(tris.into_iter().map(|t| t.map(|i| i + base)));
    }
    if out.triangles.is_empty() {
        return Err(SceneError::Empty {
            path: path.to_path_buf(),
            msg: "no faces".into(),
        });
    }
    out.validate(path)?;
    Ok((
        Scene {
            data: SceneData::Triangles(out),
            warnings,
        },
        objects,
    ))
}

/// Checks every face index (1-based; negative = relative to the elements read so far;
/// tobj ignores `vt`/`vn` indices when the file has none of them) and blanks `l` lines.
fn precheck(text: &str) -> Result<String, String> {
    const KINDS: [&str; 3] = ["vertices", "texture coordinates", "normals"];
    let kind = |w: Option<&str>| match w {
        Some("v") => Some(0),
        Some("vt") => Some(1),
        Some("vn") => Some(2),
        _ => None,
    };
    let mut total = [0usize; 3];
    for line in text.lines() {
        if let Some(k) = kind(line.split_whitespace().next()) {
            total[k] += 1;
        }
    }
    let mut seen = [0usize; 3];
    let mut out = String::with_capacity(text.len() + 1);
    for (ln, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let first = words.next();
        if let Some(k) = kind(first) {
            seen[k] += 1;
        } else if first == Some("l") {
            out.push('\n');
            continue;
        } else if first == Some("f") {
            for w in words {
                for (k, part) in w.split('/').enumerate().take(3) {
                    // Unparsable parts are tobj's to report.
                    let Ok(x) = part.parse::<i64>() else { continue };
                    if k > 0 && total[k] == 0 {
                        continue;
                    }
                    let resolved = if x < 0 {
                        seen[k] as i128 + x as i128
                    } else {
                        x as i128 - 1
                    };
                    if resolved < 0 || resolved >= total[k] as i128 {
                        return Err(format!(
                            "line {}: face index {x} is out of range (the file has {} {})",
                            ln + 1,
                            total[k],
                            KINDS[k]
                        ));
                    }
                }
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    Ok(out)
}

/// Rewrites `Ka`/`Kd`/`Ks`/`Ke` with one or two numbers to three (the MTL rule: g and b
/// default to r) and drops colour or scalar statements that do not parse, so one bad line
/// does not lose the whole library. Returns the text and what was changed.
fn sanitize_mtl(text: &str) -> (String, Vec<String>) {
    let mut out = String::with_capacity(text.len() + 1);
    let mut fixes = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let key = words.next();
        let args: Vec<&str> = words.collect();
        let nums: Option<Vec<f32>> = args.iter().map(|a| a.parse().ok()).collect();
        match key {
            Some(k @ ("Ka" | "Kd" | "Ks" | "Ke")) => match nums {
                Some(v) if !v.is_empty() => {
                    let c = [v[0], *v.get(1).unwrap_or(&v[0]), *v.get(2).unwrap_or(&v[0])];
                    out.push_str(&format!("{k} {} {} {}\n", c[0], c[1], c[2]));
                    continue;
                }
                _ => {
                    fixes.push(format!("line {}: '{}' is not a color; ignored", ln + 1, line.trim()));
                    out.push('\n');
                    continue;
                }
            },
            Some("Ns" | "Ni" | "d") if nums.as_ref().is_none_or(|v| v.is_empty()) => {
                fixes.push(format!("line {}: '{}' has no number; ignored", ln + 1, line.trim()));
                out.push('\n');
                continue;
            }
            _ => {}
        }
        out.push_str(line);
        out.push('\n');
    }
    (out, fixes)
}

/// Where a texture name resolves (`dir`, the library's directory) and what it may read
/// (inside `root`, the OBJ's directory, unless `opts` allows external files).
#[derive(Clone, Copy)]
struct Referenced<'a> {
    dir: &'a Path,
    root: &'a Path,
    opts: LoadOptions,
}

/// Loads `map_Kd` (cached per file). The statement may carry options before the file name
/// (`-s 1 1 1 tex.png`) and Windows separators.
fn texture(
    spec: &str,
    at: Referenced<'_>,
    material: &str,
    out: &mut TriangleScene,
    cache: &mut HashMap<PathBuf, Option<usize>>,
    warnings: &mut Vec<String>,
) -> Option<usize> {
    let dir = at.dir;
    let spec = spec.replace('\\', "/");
    let mut candidates = vec![dir.join(spec.trim())];
    if let Some(last) = spec.split_whitespace().last() {
        candidates.push(dir.join(last));
    }
    let Some(file) = candidates.iter().find(|c| c.is_file()) else {
        warnings.push(format!(
            "material '{material}': texture '{spec}' not found in {}; ignored",
            dir.display()
        ));
        return None;
    };
    if let Some(&t) = cache.get(file) {
        return t;
    }
    let used = texture::texel_count(&out.textures);
    let decoded = read_referenced_at_most(file, at.root, MAX_REFERENCED_IMAGE_BYTES, at.opts)
        .and_then(|b| texture::decode_image(&b, used, Wrap::Repeat, Wrap::Repeat));
    let t = match decoded {
        Ok(t) => {
            out.textures.push(t);
            Some(out.textures.len() - 1)
        }
        Err(e) => {
            warnings.push(format!(
                "material '{material}': texture {}: {e}; ignored",
                file.display()
            ));
            None
        }
    };
    cache.insert(file.clone(), t);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn tris(s: &Scene) -> &TriangleScene {
        match &s.data {
            SceneData::Triangles(t) => t,
            _ => unreachable!(),
        }
    }

    fn err(dir: &Path, text: &str) -> String {
        match load(&write(dir, "bad.obj", text)) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("expected an error for {text:?}"),
        }
    }

    #[test]
    fn quad_with_material_texture_and_uv_flip() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("tex")).unwrap();
        let img = image::RgbaImage::from_raw(1, 1, vec![255, 255, 255, 255]).unwrap();
        img.save(dir.path().join("tex").join("white.png")).unwrap();
        write(
            dir.path(),
            "m.mtl",
            "newmtl red\nKd 1 0 0\nmap_Kd -s 1 1 1 tex\\white.png\nd 0.5\nnewmtl gray\nKd 0.5\nKs\nmap_Kd nothere.png\n",
        );
        let obj = write(
            dir.path(),
            "q.obj",
            "# quad\nmtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
             usemtl red\nf 1/1 2/2 3/3 4/4\nl 1 2 3\nusemtl gray\nf -4/-4 -2/-2 -1/-1\n",
        );
        let s = load(&obj).unwrap();
        let t = tris(&s);
        assert_eq!(t.triangles.len(), 3);
        // v' = 1 − v: OBJ (0, 0) is the bottom-left, i.e. glTF (0, 1).
        assert_eq!(t.uvs[0], Vec2::new(0.0, 1.0));
        assert_eq!(t.uvs[2], Vec2::new(1.0, 0.0));
        for n in &t.normals {
            assert!((*n - Vec3::Z).length() < 1e-6, "{n}");
        }
        assert_eq!(t.materials[0].base_color, Vec4::new(1.0, 0.0, 0.0, 1.0));
        assert_eq!(t.materials[1].base_color, Vec4::new(0.5, 0.5, 0.5, 1.0));
        assert!(t.materials[0].texture.is_some() && t.materials[1].texture.is_none());
        assert_eq!(t.textures.len(), 1);
        assert_eq!(t.triangle_material, vec![0, 0, 1]);
        assert!(s.warnings.iter().any(|w| w.contains("nothere.png")), "{:?}", s.warnings);
        assert!(
            s.warnings.iter().any(|w| w.contains("'Ks' is not a color")),
            "{:?}",
            s.warnings
        );
    }

    #[test]
    fn missing_mtl_is_a_warning() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(
            dir.path(),
            "a.obj",
            "mtllib gone.mtl\nusemtl x\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nf 1//1 2//1 3//1\n",
        );
        let s = load(&obj).unwrap();
        let t = tris(&s);
        assert_eq!(t.materials, vec![Material::default()]);
        assert_eq!(t.normals, vec![Vec3::Z; 3]);
        assert!(s.warnings.iter().any(|w| w.contains("gone.mtl")), "{:?}", s.warnings);

        // A broken MTL (tobj rejects it) is a warning too.
        write(dir.path(), "broken.mtl", "newmtl\n");
        let obj = write(
            dir.path(),
            "b.obj",
            "mtllib broken.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        );
        let s = load(&obj).unwrap();
        assert!(s.warnings.iter().any(|w| w.contains("broken.mtl")), "{:?}", s.warnings);
    }

    #[test]
    fn hostile_obj_fails_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let e = err(d, "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
        assert!(e.contains("vertex 1 has a non-finite position"), "{e}");
        let e = err(d, "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n");
        assert!(e.contains("vertex 1"), "{e}");
        for face in [
            "f 1 2 4",
            "f 1 2 0",
            "f 1 2 -4",
            "f 1 2 9223372036854775807",
            "f 1/1 2/-9 3",
            "f 1//7 2 3",
        ] {
            let text = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n{face}\n");
            let e = err(d, &text);
            assert!(e.contains("line 6") && e.contains("out of range"), "{face}: {e}");
        }
        // Indices beyond i64 or malformed parts are tobj's parse errors, not panics.
        assert!(err(d, "v 0 0 0\nf 1 1 99999999999999999999999\n").contains("parse"));
        assert!(err(d, "v 0 0 0\nf 1/1/1/1 1 1\n").contains("parse"));
        assert!(err(d, "v 0 0\n").contains("parse"));
        // Empty files and files with no faces.
        for text in [
            "",
            "# nothing\n",
            "v 0 0 0\nv 1 0 0\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2 3\n",
        ] {
            assert!(
                matches!(load(&write(d, "e.obj", text)), Err(SceneError::Empty { .. })),
                "{text:?}"
            );
        }
        // Hostile MTL statements that would panic tobj.
        write(d, "h.mtl", "newmtl a\nKd\nKa 1\nKe x y z\nNs\nd\nmap_Kd\n");
        let s = load(&write(
            d,
            "h.obj",
            "mtllib h.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        ))
        .unwrap();
        assert!(!s.warnings.is_empty());
        assert!(load(&d.join("does-not-exist.obj")).is_err());
        let bytes: Vec<u8> = (0..=255u8).cycle().take(4096).collect();
        std::fs::write(d.join("bin.obj"), bytes).unwrap();
        assert!(load(&d.join("bin.obj")).is_err());
    }
}
