//! Scene import: glTF 2.0, OBJ + MTL and MagicaVoxel .vox into one scene model.
//!
//! Triangle scenes are flattened to world space (node transforms applied, +Y up, meters
//! as given). Voxel scenes (.vox) are imported directly as voxels in grid space.

pub mod cityjson;
pub mod gltf;
pub mod obj;
pub mod procedural;
pub mod texture;
pub mod vox;

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3, Vec4};

pub use texture::{Texture, Wrap};

/// Errors of scene import. Each names the file and what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: unsupported scene format (expected .gltf, .glb, .obj or .vox)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: {msg}")]
    Invalid { path: PathBuf, msg: String },
    #[error("{path}: the scene is empty ({msg})")]
    Empty { path: PathBuf, msg: String },
}

impl SceneError {
    pub fn invalid(path: &Path, msg: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.to_path_buf(),
            msg: msg.into(),
        }
    }
}

/// How a scene file may read the files it names: glTF buffer and image URIs, OBJ material
/// libraries and their textures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Also read files outside the scene file's directory tree (absolute paths, `..`,
    /// symbolic links that leave it). Off by default: a downloaded asset cannot make the
    /// importer read any file of the machine.
    pub allow_external_uris: bool,
}

/// The largest image file a scene may name (decoded sizes are capped separately).
pub const MAX_REFERENCED_IMAGE_BYTES: u64 = 1 << 30;

/// Reads at most `limit` bytes of `file`, which a scene file in `dir` names: it must be a
/// regular file (not a device, a FIFO or a directory) and, unless `opts` allows external
/// files, lie inside `dir`'s tree once symbolic links are resolved. Fewer bytes than
/// `limit` is not an error here; callers that need exactly `limit` check the length.
pub fn read_referenced(file: &Path, dir: &Path, limit: u64, opts: LoadOptions) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let shown = file.display();
    let meta = std::fs::metadata(file).map_err(|e| format!("{shown}: {e}"))?;
    if !meta.is_file() {
        return Err(format!("{shown} is not a regular file"));
    }
    if !opts.allow_external_uris {
        let real = std::fs::canonicalize(file).map_err(|e| format!("{shown}: {e}"))?;
        let root = std::fs::canonicalize(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        })
        .map_err(|e| format!("{}: {e}", dir.display()))?;
        if !real.starts_with(&root) {
            return Err(format!(
                "{shown} lies outside the asset's directory {} (--allow-external-uris reads it)",
                root.display()
            ));
        }
    }
    let f = std::fs::File::open(file).map_err(|e| format!("{shown}: {e}"))?;
    let mut out = Vec::with_capacity(meta.len().min(limit).min(1 << 28) as usize);
    f.take(limit)
        .read_to_end(&mut out)
        .map_err(|e| format!("{shown}: {e}"))?;
    Ok(out)
}

/// [`read_referenced`] of a whole file that may have at most `max` bytes: a longer one is
/// refused, not cut short.
pub fn read_referenced_at_most(file: &Path, dir: &Path, max: u64, opts: LoadOptions) -> Result<Vec<u8>, String> {
    let b = read_referenced(file, dir, max + 1, opts)?;
    if b.len() as u64 > max {
        return Err(format!("{} is larger than the {max} bytes it may have", file.display()));
    }
    Ok(b)
}

/// How a material's alpha is used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AlphaMode {
    /// Alpha ignored.
    Opaque,
    /// Texels (base color × texture × vertex color) with alpha below the cutoff are empty.
    /// glTF MASK and BLEND both map here (BLEND with cutoff 0.5): leaf cards voxelize as
    /// leaves.
    Cutoff(f32),
}

/// A material: linear base color factor times an optional texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGBA factor.
    pub base_color: Vec4,
    /// Index into [`TriangleScene::textures`].
    pub texture: Option<usize>,
    pub alpha: AlphaMode,
    /// Mirror reflectance in [0, 1] (glTF metallicFactor; OBJ mean Ks when illum ≥ 3).
    pub reflectance: f32,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            name: "default".into(),
            base_color: Vec4::ONE,
            texture: None,
            alpha: AlphaMode::Opaque,
            reflectance: 0.0,
        }
    }
}

/// A triangle soup in world space. Every per-vertex array has `positions.len()` entries.
#[derive(Clone, Debug, Default)]
pub struct TriangleScene {
    pub positions: Vec<Vec3>,
    /// Unit normals (computed from faces, area-weighted, when the input has none).
    pub normals: Vec<Vec3>,
    /// Texture coordinates (zero when the input has none).
    pub uvs: Vec<Vec2>,
    /// Linear RGBA vertex colors (one when the input has none).
    pub colors: Vec<Vec4>,
    /// Vertex indices per triangle.
    pub triangles: Vec<[u32; 3]>,
    /// Material index per triangle (into `materials`).
    pub triangle_material: Vec<u32>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
}

/// Voxels in grid space: DESIGN.md §2 (.vox Z-up converted to +Y up, min corner at 0).
#[derive(Clone, Debug, Default)]
pub struct VoxelScene {
    /// Extent of the occupied box in voxels (x, y, z), each ≥ 1.
    pub size: [u32; 3],
    /// Distinct positions (no duplicates), each < size, with a linear RGB color.
    pub voxels: Vec<([u32; 3], Vec3)>,
}

/// What an importer produced.
#[derive(Clone, Debug)]
pub enum SceneData {
    Triangles(TriangleScene),
    Voxels(VoxelScene),
}

/// An imported scene and the warnings met on the way (e.g. a missing MTL file).
#[derive(Clone, Debug)]
pub struct Scene {
    pub data: SceneData,
    pub warnings: Vec<String>,
}

/// Imports `path` by its extension; `@name` is an embedded procedural scene
/// ([`procedural::NAMES`]).
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    load_with(path, LoadOptions::default())
}

/// [`load`] with a policy for the files the scene names.
pub fn load_with(path: &Path, opts: LoadOptions) -> Result<Scene, SceneError> {
    if let Some(name) = path.to_str().and_then(|s| s.strip_prefix('@')) {
        return procedural::load(name).ok_or_else(|| {
            SceneError::invalid(
                path,
                format!("no embedded scene `{name}` (known: {})", procedural::NAMES.join(", ")),
            )
        });
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    match ext.as_str() {
        "gltf" | "glb" => gltf::load_objects_with(path, opts).map(|(s, _)| s),
        "obj" => obj::load_objects_with(path, opts).map(|(s, _)| s),
        "vox" => vox::load(path),
        _ => Err(SceneError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Which object each triangle of a triangle scene came from (a glTF node with a mesh,
/// an OBJ object), for importers that keep objects apart (city buildings).
#[derive(Clone, Debug, Default)]
pub struct SceneObjects {
    /// Object names (glTF node name or `node N`; OBJ object name).
    pub names: Vec<String>,
    /// Index into `names` per triangle (parallel to [`TriangleScene::triangles`]).
    pub triangle_object: Vec<u32>,
}

/// Like [`load`] for .gltf/.glb/.obj, also telling which object each triangle belongs to.
pub fn load_objects(path: &Path) -> Result<(Scene, SceneObjects), SceneError> {
    load_objects_with(path, LoadOptions::default())
}

/// [`load_objects`] with a policy for the files the scene names.
pub fn load_objects_with(path: &Path, opts: LoadOptions) -> Result<(Scene, SceneObjects), SceneError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    match ext.as_str() {
        "gltf" | "glb" => gltf::load_objects_with(path, opts),
        "obj" => obj::load_objects_with(path, opts),
        _ => Err(SceneError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Area-weighted vertex normals: each triangle adds its unnormalized face normal (length =
/// twice its area) to its three vertices. Vertices touched only by degenerate (or
/// non-finite) triangles, or by none, get +Y. Triangles with out-of-range indices are ignored.
pub fn compute_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut sum = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let (Some(&a), Some(&b), Some(&c)) = (
            positions.get(t[0] as usize),
            positions.get(t[1] as usize),
            positions.get(t[2] as usize),
        ) else {
            continue;
        };
        let n = (b - a).cross(c - a);
        if !n.is_finite() {
            continue;
        }
        for &i in t {
            sum[i as usize] += n;
        }
    }
    sum.into_iter().map(|n| n.try_normalize().unwrap_or(Vec3::Y)).collect()
}

impl TriangleScene {
    /// Axis-aligned bounds of all triangle vertices; None when there are no triangles.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self.triangles.iter().flatten().map(|&i| self.positions[i as usize]);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p))))
    }

    /// Checks the invariants every consumer relies on: array lengths, index ranges,
    /// material/texture ranges, finite positions. Importers call it before returning.
    pub fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let n = self.positions.len();
        if self.normals.len() != n || self.uvs.len() != n || self.colors.len() != n {
            return Err(SceneError::invalid(path, "per-vertex arrays differ in length"));
        }
        if self.triangle_material.len() != self.triangles.len() {
            return Err(SceneError::invalid(path, "one material index per triangle is required"));
        }
        if let Some((t, tri)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
        {
            return Err(SceneError::invalid(
                path,
                format!("triangle {t} has vertex index out of range: {tri:?} ({n} vertices)"),
            ));
        }
        if let Some(t) = self
            .triangle_material
            .iter()
            .position(|&m| m as usize >= self.materials.len())
        {
            return Err(SceneError::invalid(
                path,
                format!("triangle {t} has a material index out of range"),
            ));
        }
        if let Some(m) = self
            .materials
            .iter()
            .position(|m| m.texture.is_some_and(|t| t >= self.textures.len()))
        {
            return Err(SceneError::invalid(
                path,
                format!("material {m} has a texture index out of range"),
            ));
        }
        if let Some(v) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(SceneError::invalid(
                path,
                format!("vertex {v} has a non-finite position"),
            ));
        }
        Ok(())
    }
}
