//! glTF 2.0 importer (`.gltf` with external or data-URI buffers, `.glb`).
//!
//! We use the gltf crate's JSON model (`gltf::json`) but not its loaders or readers: its
//! validation indexes the POSITION accessor unchecked, `Scheme::parse` unwraps percent
//! decoding, accessor iterators compute `count - 1` and offsets unchecked, and
//! `gltf::import` decodes every image (the jungle scene has 28, 16 of them base colors).
//! So buffers, GLB chunks, URIs, accessors (strided, normalized, sparse) and images are read
//! here with every offset checked; nothing a file says can panic or allocate unboundedly.
//!
//! The default scene (or the first; or, without scenes, every parentless node) is walked
//! with node transforms composed parent × child. Positions are transformed by the world
//! matrix, normals by its inverse transpose (renormalized); a negative determinant flips
//! the triangle winding so faces stay counter-clockwise. Only TRIANGLES primitives are
//! imported. Missing or degenerate normals are computed (area-weighted, +Y when
//! degenerate). Zero-area triangles are kept: the voxelizer copes with them.
//!
//! Materials: base color factor (linear) × base color texture (sRGB, sampler wrap modes;
//! `KHR_materials_pbrSpecularGlossiness` diffuse when present). The scene's UVs are the
//! TEXCOORD set the material's base color texture names (0 by default). Alpha: MASK →
//! `Cutoff(alphaCutoff or 0.5)`, BLEND → `Cutoff(0.5)`, OPAQUE → `Opaque`. A texture that
//! cannot be loaded is a warning and the material keeps its factor only.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Vec2, Vec3, Vec4};
use gltf::json;
use json::accessor::{ComponentType, GenericComponentType, IndexComponentType, Type};
use json::mesh::{Mode, Semantic};
use json::validation::Checked;

use super::{
    AlphaMode, LoadOptions, MAX_REFERENCED_IMAGE_BYTES, Material, Scene, SceneData, SceneError, SceneObjects,
    TriangleScene, Wrap, compute_normals, read_referenced, texture,
};

/// Output caps (instancing can multiply a small file): ~3 GB of vertex data.
const MAX_VERTICES: usize = 1 << 26;
const MAX_TRIANGLES: usize = 1 << 26;
/// An accessor without a bufferView is all zeros (plus sparse values); its count has no
/// bytes behind it, so it gets its own cap.
const MAX_VIEWLESS_COUNT: usize = 1 << 24;
/// Deepest node hierarchy we follow (bounds recursion).
const MAX_NODE_DEPTH: usize = 256;

/// Extensions whose absence makes the geometry unreadable.
const UNSUPPORTED_GEOMETRY: &[&str] = &["KHR_draco_mesh_compression", "EXT_meshopt_compression"];

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    load_objects(path).map(|(s, _)| s)
}

/// [`load`], also returning which node (mesh instance) each triangle came from.
pub fn load_objects(path: &Path) -> Result<(Scene, SceneObjects), SceneError> {
    load_objects_with(path, LoadOptions::default())
}

/// [`load_objects`] with a policy for the files the URIs name.
pub fn load_objects_with(path: &Path, opts: LoadOptions) -> Result<(Scene, SceneObjects), SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_objects_with(&bytes, path, opts)
}

/// Imports glTF (JSON or GLB) held in memory; relative URIs resolve against `path`'s
/// directory, and `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Scene, SceneError> {
    parse_objects(bytes, path).map(|(s, _)| s)
}

/// [`parse`], also returning which node (mesh instance) each triangle came from.
pub fn parse_objects(bytes: &[u8], path: &Path) -> Result<(Scene, SceneObjects), SceneError> {
    parse_objects_with(bytes, path, LoadOptions::default())
}

fn parse_objects_with(bytes: &[u8], path: &Path, opts: LoadOptions) -> Result<(Scene, SceneObjects), SceneError> {
    let invalid = |msg: String| SceneError::invalid(path, msg);
    let (json_bytes, blob) = if bytes.starts_with(b"glTF") {
        split_glb(bytes).map_err(invalid)?
    } else {
        (bytes, None)
    };
    let json_bytes = json_bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(json_bytes);
    let root = json::Root::from_slice(json_bytes).map_err(|e| invalid(format!("invalid glTF JSON: {e}")))?;
    let mut warnings = Vec::new();
    for ext in &root.extensions_required {
        if UNSUPPORTED_GEOMETRY.contains(&ext.as_str()) {
            return Err(invalid(format!("requires extension {ext}, which is not supported")));
        }
        warnings.push(format!("required extension {ext} is not supported; it is ignored"));
    }
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let buffers = load_buffers(&root, blob, &base, opts).map_err(invalid)?;
    let mut imp = Importer {
        root: &root,
        buffers,
        base,
        opts,
        out: TriangleScene::default(),
        warnings,
        materials: HashMap::new(),
        textures: HashMap::new(),
        objects: SceneObjects::default(),
    };
    imp.walk().map_err(invalid)?;
    let Importer {
        out, warnings, objects, ..
    } = imp;
    if out.triangles.is_empty() {
        return Err(SceneError::Empty {
            path: path.to_path_buf(),
            msg: "no triangles in the scene's meshes".into(),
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

// ---------------------------------------------------------------------------------------
// Containers and URIs.

fn le_u32(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes(s.try_into().ok()?))
}

/// GLB: 12-byte header (magic, version 2, length), then chunks (length, type, data); the
/// first is JSON, an optional BIN follows, others are skipped.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    let version = le_u32(bytes, 4).ok_or("GLB header is truncated")?;
    let length = le_u32(bytes, 8).ok_or("GLB header is truncated")? as usize;
    if version != 2 {
        return Err(format!("GLB version {version} is not supported (expected 2)"));
    }
    if length > bytes.len() {
        return Err(format!(
            "GLB header declares {length} bytes, but the file has {}",
            bytes.len()
        ));
    }
    let bytes = &bytes[..length];
    let (mut json, mut bin) = (None, None);
    let mut pos = 12usize;
    while pos < bytes.len() {
        let (Some(len), Some(kind)) = (le_u32(bytes, pos), le_u32(bytes, pos + 4)) else {
            return Err(format!("GLB chunk header at byte {pos} is truncated"));
        };
        let start = pos + 8;
        let data = start
            .checked_add(len as usize)
            .and_then(|end| bytes.get(start..end))
            .ok_or_else(|| format!("GLB chunk at byte {pos} declares {len} bytes past the end of the file"))?;
        match kind {
            0x4E4F_534A if json.is_none() => json = Some(data),
            0x004E_4942 if json.is_some() && bin.is_none() => bin = Some(data),
            _ => {}
        }
        pos = start + data.len();
    }
    Ok((json.ok_or("GLB has no JSON chunk")?, bin))
}

/// Reads at most `limit` bytes of a buffer or image URI: base64 `data:` URIs, or paths
/// relative to `base` (percent-decoded), read as [`read_referenced`] allows. Other schemes
/// are refused.
fn read_uri(uri: &str, base: &Path, limit: u64, opts: LoadOptions) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (header, payload) = rest.split_once(',').ok_or("malformed data URI")?;
        if !header.ends_with(";base64") {
            return Err("only base64 data URIs are supported".into());
        }
        return base64_decode(payload);
    }
    if let Some((scheme, _)) = uri.split_once(':')
        && scheme.len() > 1
        && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+.-".contains(c))
    {
        return Err(format!("URI scheme '{scheme}:' is not supported"));
    }
    let file = base.join(percent_decode(uri)?);
    read_referenced(&file, base, limit, opts)
}

/// An image URI, refused when its file is larger than [`MAX_REFERENCED_IMAGE_BYTES`].
fn read_image_uri(uri: &str, base: &Path, opts: LoadOptions) -> Result<Vec<u8>, String> {
    let b = read_uri(uri, base, MAX_REFERENCED_IMAGE_BYTES + 1, opts)?;
    if b.len() as u64 > MAX_REFERENCED_IMAGE_BYTES {
        return Err(format!(
            "image '{uri}' is larger than {MAX_REFERENCED_IMAGE_BYTES} bytes"
        ));
    }
    Ok(b)
}

fn percent_decode(s: &str) -> Result<String, String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = b.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
            let v = hex
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| format!("bad percent escape in URI '{s}'"))?;
            out.push(v);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).map_err(|_| format!("URI '{s}' does not decode to UTF-8"))
}

/// Standard or URL-safe base64; padding ends the data, whitespace is skipped.
fn base64_decode(s: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => break,
            c if c.is_ascii_whitespace() => continue,
            _ => return Err(format!("invalid base64 character {:?}", c as char)),
        };
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Ok(out)
}

fn to_usize(v: u64) -> usize {
    // Saturates: a size beyond the address space fails the range checks that follow.
    usize::try_from(v).unwrap_or(usize::MAX)
}

fn load_buffers(
    root: &json::Root,
    blob: Option<&[u8]>,
    base: &Path,
    opts: LoadOptions,
) -> Result<Vec<Vec<u8>>, String> {
    let mut out = Vec::with_capacity(root.buffers.len());
    for (i, b) in root.buffers.iter().enumerate() {
        let len = to_usize(b.byte_length.0);
        let mut data = match &b.uri {
            // The GLB BIN chunk is the first buffer's storage when it has no URI.
            None if i == 0 => blob
                .ok_or("buffer 0 has no uri and there is no GLB BIN chunk")?
                .to_vec(),
            None => return Err(format!("buffer {i} has no uri")),
            Some(uri) => read_uri(uri, base, len as u64, opts).map_err(|e| format!("buffer {i}: {e}"))?,
        };
        if data.len() < len {
            return Err(format!(
                "buffer {i} holds {} bytes, fewer than its byteLength {len}",
                data.len()
            ));
        }
        data.truncate(len);
        out.push(data);
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Accessors.

#[derive(Clone, Copy, Debug)]
struct Format {
    ctype: ComponentType,
    comps: usize,
    normalized: bool,
}

fn comp_size(t: ComponentType) -> usize {
    match t {
        ComponentType::I8 | ComponentType::U8 => 1,
        ComponentType::I16 | ComponentType::U16 => 2,
        ComponentType::U32 | ComponentType::F32 => 4,
    }
}

fn read_comp(data: &[u8], at: usize, t: ComponentType) -> Option<f64> {
    let b = data.get(at..at.checked_add(comp_size(t))?)?;
    Some(match t {
        ComponentType::I8 => b[0] as i8 as f64,
        ComponentType::U8 => b[0] as f64,
        ComponentType::I16 => i16::from_le_bytes(b.try_into().ok()?) as f64,
        ComponentType::U16 => u16::from_le_bytes(b.try_into().ok()?) as f64,
        ComponentType::U32 => u32::from_le_bytes(b.try_into().ok()?) as f64,
        ComponentType::F32 => f32::from_le_bytes(b.try_into().ok()?) as f64,
    })
}

impl Format {
    fn elem_size(&self) -> usize {
        comp_size(self.ctype) * self.comps
    }

    /// glTF normalized-integer decoding (spec §3.11).
    fn decode(&self, raw: f64) -> f32 {
        if !self.normalized {
            return raw as f32;
        }
        (match self.ctype {
            ComponentType::I8 => (raw / 127.0).max(-1.0),
            ComponentType::U8 => raw / 255.0,
            ComponentType::I16 => (raw / 32767.0).max(-1.0),
            ComponentType::U16 => raw / 65535.0,
            ComponentType::U32 => raw / u32::MAX as f64,
            ComponentType::F32 => raw,
        }) as f32
    }
}

struct Importer<'a> {
    root: &'a json::Root,
    buffers: Vec<Vec<u8>>,
    base: PathBuf,
    opts: LoadOptions,
    out: TriangleScene,
    warnings: Vec<String>,
    /// glTF material (None = the default material) → (scene material, TEXCOORD set).
    materials: HashMap<Option<usize>, (u32, u32)>,
    /// (texture, wrap s, wrap t) → scene texture, None when it failed to load.
    textures: HashMap<(usize, u8, u8), Option<usize>>,
    /// One object per visited node with a mesh.
    objects: SceneObjects,
}

impl Importer<'_> {
    fn view(&self, vi: usize) -> Result<(&[u8], Option<usize>), String> {
        let view = self
            .root
            .buffer_views
            .get(vi)
            .ok_or_else(|| format!("bufferView {vi} does not exist"))?;
        let bi = view.buffer.value();
        let buf = self
            .buffers
            .get(bi)
            .ok_or_else(|| format!("bufferView {vi} refers to buffer {bi}, which does not exist"))?;
        let off = to_usize(view.byte_offset.map_or(0, |o| o.0));
        let len = to_usize(view.byte_length.0);
        let data = off.checked_add(len).and_then(|end| buf.get(off..end)).ok_or_else(|| {
            format!(
                "bufferView {vi} (offset {off}, length {len}) lies outside buffer {bi} ({} bytes)",
                buf.len()
            )
        })?;
        Ok((data, view.byte_stride.map(|s| s.0)))
    }

    fn format(&self, ai: usize) -> Result<(Format, usize), String> {
        let n = self.root.accessors.len();
        let acc = self
            .root
            .accessors
            .get(ai)
            .ok_or_else(|| format!("accessor {ai} does not exist ({n} accessors)"))?;
        let ctype = match acc.component_type {
            Checked::Valid(GenericComponentType(t)) => t,
            Checked::Invalid => return Err(format!("accessor {ai} has an invalid componentType")),
        };
        let comps = match acc.type_ {
            Checked::Valid(Type::Scalar) => 1,
            Checked::Valid(Type::Vec2) => 2,
            Checked::Valid(Type::Vec3) => 3,
            Checked::Valid(Type::Vec4) => 4,
            Checked::Valid(t) => return Err(format!("accessor {ai}: matrix type {t:?} is not supported here")),
            Checked::Invalid => return Err(format!("accessor {ai} has an invalid type")),
        };
        Ok((
            Format {
                ctype,
                comps,
                normalized: acc.normalized,
            },
            to_usize(acc.count.0),
        ))
    }

    /// Reads accessor `ai` into `count × comps` values, `conv` decoding each raw component.
    fn read<T: Copy + Default>(&self, ai: usize, conv: impl Fn(f64) -> T) -> Result<(Format, Vec<T>), String> {
        let (fmt, count) = self.format(ai)?;
        let acc = &self.root.accessors[ai]; // `format` checked the index
        let esize = fmt.elem_size();
        let mut out;
        match acc.buffer_view {
            Some(v) => {
                let (data, stride) = self.view(v.value()).map_err(|e| format!("accessor {ai}: {e}"))?;
                let stride = stride.unwrap_or(esize);
                if stride < esize {
                    return Err(format!(
                        "accessor {ai}: byteStride {stride} is smaller than its element ({esize} bytes)"
                    ));
                }
                let off = to_usize(acc.byte_offset.map_or(0, |o| o.0));
                if count > 0 {
                    let need = (count - 1)
                        .checked_mul(stride)
                        .and_then(|x| x.checked_add(off))
                        .and_then(|x| x.checked_add(esize));
                    if need.is_none_or(|need| need > data.len()) {
                        return Err(format!(
                            "accessor {ai}: {count} elements (offset {off}, stride {stride}) do not fit its bufferView ({} bytes)",
                            data.len()
                        ));
                    }
                }
                // count ≤ data.len() / stride + 1 now, so this allocation is bounded by the file.
                out = Vec::with_capacity(count * fmt.comps);
                let csize = comp_size(fmt.ctype);
                for i in 0..count {
                    let e = off + i * stride;
                    for c in 0..fmt.comps {
                        let raw = read_comp(data, e + c * csize, fmt.ctype).ok_or("accessor read out of range")?;
                        out.push(conv(raw));
                    }
                }
            }
            None => {
                if count > MAX_VIEWLESS_COUNT {
                    return Err(format!(
                        "accessor {ai} has no bufferView and a count of {count} (limit {MAX_VIEWLESS_COUNT})"
                    ));
                }
                out = vec![T::default(); count * fmt.comps];
            }
        }
        if let Some(sp) = &acc.sparse {
            let n = to_usize(sp.count.0);
            if n > count {
                return Err(format!(
                    "accessor {ai}: sparse count {n} exceeds the accessor count {count}"
                ));
            }
            let itype = match sp.indices.component_type {
                Checked::Valid(IndexComponentType(t)) => t,
                Checked::Invalid => return Err(format!("accessor {ai}: invalid sparse index componentType")),
            };
            let (idata, _) = self
                .view(sp.indices.buffer_view.value())
                .map_err(|e| format!("accessor {ai} sparse indices: {e}"))?;
            let (vdata, _) = self
                .view(sp.values.buffer_view.value())
                .map_err(|e| format!("accessor {ai} sparse values: {e}"))?;
            let (ioff, voff) = (to_usize(sp.indices.byte_offset.0), to_usize(sp.values.byte_offset.0));
            let isize = comp_size(itype);
            let csize = comp_size(fmt.ctype);
            for k in 0..n {
                let at = k
                    .checked_mul(isize)
                    .and_then(|x| x.checked_add(ioff))
                    .unwrap_or(usize::MAX);
                let target = read_comp(idata, at, itype)
                    .ok_or_else(|| format!("accessor {ai}: sparse indices run past their bufferView"))?
                    as usize;
                if target >= count {
                    return Err(format!(
                        "accessor {ai}: sparse index {target} is out of range ({count} elements)"
                    ));
                }
                for c in 0..fmt.comps {
                    let at = k
                        .checked_mul(esize)
                        .and_then(|x| x.checked_add(voff))
                        .and_then(|x| x.checked_add(c * csize))
                        .unwrap_or(usize::MAX);
                    let raw = read_comp(vdata, at, fmt.ctype)
                        .ok_or_else(|| format!("accessor {ai}: sparse values run past their bufferView"))?;
                    out[target * fmt.comps + c] = conv(raw);
                }
            }
        }
        Ok((fmt, out))
    }

    /// Float attribute with one of the `allowed` component counts; returns (comps, values).
    fn read_floats(&self, ai: usize, allowed: &[usize], what: &str) -> Result<(usize, Vec<f32>), String> {
        let (fmt, _) = self.format(ai).map_err(|e| format!("{what}: {e}"))?;
        if !allowed.contains(&fmt.comps) {
            return Err(format!(
                "{what}: accessor {ai} has {} components, expected {allowed:?}",
                fmt.comps
            ));
        }
        let (_, v) = self
            .read(ai, |raw| fmt.decode(raw))
            .map_err(|e| format!("{what}: {e}"))?;
        Ok((fmt.comps, v))
    }

    fn read_indices(&self, ai: usize, what: &str) -> Result<Vec<u32>, String> {
        let (fmt, _) = self.format(ai).map_err(|e| format!("{what}: {e}"))?;
        if fmt.comps != 1 || !matches!(fmt.ctype, ComponentType::U8 | ComponentType::U16 | ComponentType::U32) {
            return Err(format!("{what}: index accessor {ai} must be unsigned integer scalars"));
        }
        Ok(self.read(ai, |raw| raw as u32).map_err(|e| format!("{what}: {e}"))?.1)
    }

    // -----------------------------------------------------------------------------------
    // Scene walk.

    fn walk(&mut self) -> Result<(), String> {
        let root = self.root;
        let scene = root
            .scene
            .map(|s| s.value())
            .or(if root.scenes.is_empty() { None } else { Some(0) });
        let roots: Vec<usize> = match scene {
            Some(s) => {
                let scene = root.scenes.get(s).ok_or_else(|| format!("scene {s} does not exist"))?;
                scene.nodes.iter().map(|n| n.value()).collect()
            }
            None => {
                let mut is_child = vec![false; root.nodes.len()];
                for c in root.nodes.iter().flat_map(|n| n.children.iter().flatten()) {
                    if let Some(f) = is_child.get_mut(c.value()) {
                        *f = true;
                    }
                }
                if !root.nodes.is_empty() {
                    self.warnings
                        .push("the file has no scene; every parentless node is imported".into());
                }
                (0..root.nodes.len()).filter(|&n| !is_child[n]).collect()
            }
        };
        let mut on_path = vec![false; root.nodes.len()];
        let mut visited = vec![false; root.nodes.len()];
        for n in roots {
            self.visit(n, Mat4::IDENTITY, 0, &mut on_path, &mut visited)?;
        }
        Ok(())
    }

    fn visit(
        &mut self,
        n: usize,
        parent: Mat4,
        depth: usize,
        on_path: &mut [bool],
        visited: &mut [bool],
    ) -> Result<(), String> {
        let root = self.root;
        let node = root
            .nodes
            .get(n)
            .ok_or_else(|| format!("node {n} does not exist ({} nodes)", root.nodes.len()))?;
        if on_path[n] {
            return Err(format!("node hierarchy cycle: node {n} is its own ancestor"));
        }
        if depth >= MAX_NODE_DEPTH {
            return Err(format!("the node hierarchy is deeper than {MAX_NODE_DEPTH}"));
        }
        if visited[n] {
            // The spec requires disjoint trees; a second parent would duplicate geometry.
            self.warnings.push(format!(
                "node {n} is reached twice (the hierarchy must be a forest); skipped"
            ));
            return Ok(());
        }
        visited[n] = true;
        on_path[n] = true;
        let world = parent * node_matrix(node).map_err(|e| format!("node {n}: {e}"))?;
        if let Some(m) = node.mesh {
            let name = node.name.clone().unwrap_or_else(|| format!("node {n}"));
            self.objects.names.push(name);
            self.mesh(m.value(), &world).map_err(|e| format!("node {n}: {e}"))?;
        }
        for c in node.children.iter().flatten() {
            self.visit(c.value(), world, depth + 1, on_path, visited)?;
        }
        on_path[n] = false;
        Ok(())
    }

    fn mesh(&mut self, mi: usize, world: &Mat4) -> Result<(), String> {
        let root = self.root;
        let mesh = root.meshes.get(mi).ok_or_else(|| format!("mesh {mi} does not exist"))?;
        let flip = world.determinant() < 0.0;
        let normal_matrix = Mat3::from_mat4(*world).inverse().transpose();
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            let what = format!("mesh {mi} primitive {pi}");
            match prim.mode {
                Checked::Valid(Mode::Triangles) => {}
                Checked::Valid(m) => {
                    self.warnings
                        .push(format!("{what}: mode {m:?} is not TRIANGLES; skipped"));
                    continue;
                }
                Checked::Invalid => {
                    self.warnings.push(format!("{what}: invalid mode; skipped"));
                    continue;
                }
            }
            let Some(pos) = prim.attributes.get(&Checked::Valid(Semantic::Positions)) else {
                self.warnings.push(format!("{what}: no POSITION; skipped"));
                continue;
            };
            let (_, pos) = self.read_floats(pos.value(), &[3], &format!("{what} POSITION"))?;
            let n = pos.len() / 3;
            if n == 0 {
                continue;
            }
            if self.out.positions.len() + n > MAX_VERTICES {
                return Err(format!("the scene has more than {MAX_VERTICES} vertices"));
            }

            let (material, uv_set) = self.material(prim.material.map(|m| m.value()))?;
            // An attribute with the wrong count is ignored (with a warning), not fatal.
            let mut attribute =
                |sem: Semantic, allowed: &[usize], name: &str| -> Result<Option<(usize, Vec<f32>)>, String> {
                    let Some(ai) = prim.attributes.get(&Checked::Valid(sem)) else {
                        return Ok(None);
                    };
                    let (comps, v) = self.read_floats(ai.value(), allowed, &format!("{what} {name}"))?;
                    if v.len() != n * comps {
                        self.warnings.push(format!(
                            "{what}: {name} has {} elements, POSITION {n}; ignored",
                            v.len() / comps
                        ));
                        return Ok(None);
                    }
                    Ok(Some((comps, v)))
                };
            let normals = attribute(Semantic::Normals, &[3], "NORMAL")?;
            let uvs = attribute(Semantic::TexCoords(uv_set), &[2], &format!("TEXCOORD_{uv_set}"))?;
            let colors = attribute(Semantic::Colors(0), &[3, 4], "COLOR_0")?;
            if uvs.is_none() && self.out.materials[material as usize].texture.is_some() {
                self.warnings.push(format!(
                    "{what}: textured material but no TEXCOORD_{uv_set}; UVs are zero"
                ));
            }

            let indices = match prim.indices {
                Some(ai) => self.read_indices(ai.value(), &what)?,
                None => (0..n as u32).collect(),
            };
            if let Some(i) = indices.iter().position(|&i| i as usize >= n) {
                return Err(format!(
                    "{what}: index {i} is {}, out of range ({n} vertices)",
                    indices[i]
                ));
            }
            if indices.len() % 3 != 0 {
                self.warnings.push(format!(
                    "{what}: {} indices is not a multiple of 3; the rest is dropped",
                    indices.len()
                ));
            }
            let tris: Vec<[u32; 3]> = indices
                .chunks_exact(3)
                .map(|t| if flip { [t[0], t[2], t[1]] } else { [t[0], t[1], t[2]] })
                .collect();
            if self.out.triangles.len() + tris.len() > MAX_TRIANGLES {
                return Err(format!("the scene has more than {MAX_TRIANGLES} triangles"));
            }

            let world_pos: Vec<Vec3> = pos
                .chunks_exact(3)
                .map(|p| world.transform_point3(Vec3::new(p[0], p[1], p[2])))
                .collect();
            let mut world_nrm: Vec<Option<Vec3>> = match &normals {
                Some((_, v)) => v
                    .chunks_exact(3)
                    .map(|p| (normal_matrix * Vec3::new(p[0], p[1], p[2])).try_normalize())
                    .collect(),
                None => vec![None; n],
            };
            if world_nrm.iter().any(Option::is_none) {
                let computed = compute_normals(&world_pos, &tris);
                for (w, c) in world_nrm.iter_mut().zip(computed) {
                    w.get_or_insert(c);
                }
            }

            let base = self.out.positions.len() as u32;
            self.out.positions.extend(world_pos);
            self.out
                .normals
                .extend(world_nrm.into_iter().map(|n| n.unwrap_or(Vec3::Y)));
            match uvs {
                Some((_, v)) => self.out.uvs.extend(v.chunks_exact(2).map(|p| Vec2::new(p[0], p[1]))),
                None => self.out.uvs.extend(std::iter::repeat_n(Vec2::ZERO, n)),
            }
            match colors {
                Some((comps, v)) => self.out.colors.extend(v.chunks_exact(comps).map(|c| {
                    let a = if comps == 4 { c[3] } else { 1.0 };
                    let c = Vec4::new(c[0], c[1], c[2], a);
                    if c.is_finite() { c } else { Vec4::ONE }
                })),
                None => self.out.colors.extend(std::iter::repeat_n(Vec4::ONE, n)),
            }
            self.out
                .triangle_material
                .extend(std::iter::repeat_n(material, tris.len()));
            let object = self.objects.names.len().saturating_sub(1) as u32;
            self.objects
                .triangle_object
                .extend(std::iter::repeat_n(object, tris.len()));
            self.out.triangles.extend(tris.into_iter().map(|t| t.map(|i| i + base)));
        }
        Ok(())
    }

    // -----------------------------------------------------------------------------------
    // Materials and textures.

    fn material(&mut self, idx: Option<usize>) -> Result<(u32, u32), String> {
        if let Some(&m) = self.materials.get(&idx) {
            return Ok(m);
        }
        let (mat, set) = match idx {
            None => (Material::default(), 0),
            Some(i) => {
                let m = self
                    .root
                    .materials
                    .get(i)
                    .ok_or_else(|| format!("material {i} does not exist"))?;
                self.convert_material(i, m)
            }
        };
        let entry = (self.out.materials.len() as u32, set);
        self.out.materials.push(mat);
        self.materials.insert(idx, entry);
        Ok(entry)
    }

    fn convert_material(&mut self, i: usize, m: &json::Material) -> (Material, u32) {
        let sg = m.extensions.as_ref().and_then(|e| e.pbr_specular_glossiness.as_ref());
        let (factor, info) = match sg {
            Some(sg) => (sg.diffuse_factor.0, sg.diffuse_texture.as_ref()),
            None => (
                m.pbr_metallic_roughness.base_color_factor.0,
                m.pbr_metallic_roughness.base_color_texture.as_ref(),
            ),
        };
        let base_color = Vec4::from_array(factor.map(|c| if c.is_finite() { c } else { 1.0 }));
        let texture = info.and_then(|t| self.texture(t.index.value(), i));
        let alpha = match m.alpha_mode {
            Checked::Valid(json::material::AlphaMode::Opaque) => AlphaMode::Opaque,
            Checked::Valid(json::material::AlphaMode::Mask) => {
                AlphaMode::Cutoff(m.alpha_cutoff.map(|c| c.0).filter(|c| c.is_finite()).unwrap_or(0.5))
            }
            Checked::Valid(json::material::AlphaMode::Blend) => AlphaMode::Cutoff(0.5),
            Checked::Invalid => {
                self.warnings
                    .push(format!("material {i}: invalid alphaMode; treated as OPAQUE"));
                AlphaMode::Opaque
            }
        };
        let name = m.name.clone().unwrap_or_else(|| format!("material {i}"));
        (
            Material {
                name,
                base_color,
                texture,
                alpha,
                // Metals are the mirrors of a metallic-roughness material.
                reflectance: if sg.is_some() {
                    0.0
                } else {
                    let f = m.pbr_metallic_roughness.metallic_factor.0;
                    if f.is_finite() { f.clamp(0.0, 1.0) } else { 0.0 }
                },
            },
            info.map_or(0, |t| t.tex_coord),
        )
    }

    fn texture(&mut self, ti: usize, material: usize) -> Option<usize> {
        let root = self.root;
        let Some(tex) = root.textures.get(ti) else {
            self.warnings
                .push(format!("material {material}: texture {ti} does not exist; ignored"));
            return None;
        };
        let wrap = |w: &Checked<json::texture::WrappingMode>| match w {
            Checked::Valid(json::texture::WrappingMode::ClampToEdge) => Wrap::ClampToEdge,
            Checked::Valid(json::texture::WrappingMode::MirroredRepeat) => Wrap::MirroredRepeat,
            _ => Wrap::Repeat,
        };
        let (ws, wt) = tex
            .sampler
            .and_then(|s| root.samplers.get(s.value()))
            .map_or((Wrap::Repeat, Wrap::Repeat), |s| (wrap(&s.wrap_s), wrap(&s.wrap_t)));
        let code = |w: Wrap| w as u8;
        let key = (ti, code(ws), code(wt));
        if let Some(&t) = self.textures.get(&key) {
            return t;
        }
        let img = tex.source.value();
        let used = texture::texel_count(&self.out.textures);
        let result = self
            .image_bytes(img)
            .and_then(|bytes| texture::decode_image(&bytes, used, ws, wt));
        let t = match result {
            Ok(t) => {
                self.out.textures.push(t);
                Some(self.out.textures.len() - 1)
            }
            Err(e) => {
                self.warnings.push(format!(
                    "material {material}: image {img}: {e}; the material has no texture"
                ));
                None
            }
        };
        self.textures.insert(key, t);
        t
    }

    fn image_bytes(&self, img: usize) -> Result<Cow<'_, [u8]>, String> {
        let image = self.root.images.get(img).ok_or("does not exist")?;
        let bytes: Cow<[u8]> = match (&image.buffer_view, &image.uri) {
            (Some(v), _) => Cow::Borrowed(self.view(v.value())?.0),
            (None, Some(uri)) => Cow::Owned(read_image_uri(uri, &self.base, self.opts)?),
            (None, None) => return Err("has neither uri nor bufferView".into()),
        };
        Ok(bytes)
    }
}

fn node_matrix(node: &json::scene::Node) -> Result<Mat4, String> {
    if let Some(m) = node.matrix {
        return Ok(Mat4::from_cols_array(&m));
    }
    let t = Vec3::from_array(node.translation.unwrap_or([0.0; 3]));
    let s = Vec3::from_array(node.scale.unwrap_or([1.0; 3]));
    let q = node.rotation.map_or(Vec4::W, |r| Vec4::from_array(r.0));
    let q = q.try_normalize().ok_or("rotation quaternion has zero length")?;
    Ok(Mat4::from_scale_rotation_translation(s, glam::Quat::from_vec4(q), t))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn b64(data: &[u8]) -> String {
        const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut s = String::new();
        for c in data.chunks(3) {
            let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
            for k in 0..4 {
                if k <= c.len() {
                    s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
                } else {
                    s.push('=');
                }
            }
        }
        s
    }

    fn f32s(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|f| f.to_le_bytes()).collect()
    }

    fn tris(s: &Scene) -> &TriangleScene {
        match &s.data {
            SceneData::Triangles(t) => t,
            _ => unreachable!(),
        }
    }

    fn import(json: &str) -> Result<Scene, SceneError> {
        parse(json.as_bytes(), Path::new("/nonexistent/test.gltf"))
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-5
    }

    /// One buffer (data URI) holding `data`; `body` adds the other top-level members.
    fn doc(data: &[u8], body: &str) -> String {
        format!(
            r#"{{"asset": {{"version": "2.0"}},
                "buffers": [{{"byteLength": {}, "uri": "data:application/octet-stream;base64,{}"}}],
                {body}}}"#,
            data.len(),
            b64(data)
        )
    }

    const TRI: [f32; 9] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

    #[test]
    fn base64_and_percent_decoding() {
        assert_eq!(base64_decode("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64_decode("aGVsbG8").unwrap(), b"hello");
        assert_eq!(base64_decode(&b64(&[0, 255, 7, 1])).unwrap(), vec![0, 255, 7, 1]);
        assert!(base64_decode("a$").is_err());
        assert_eq!(percent_decode("a%20b.bin").unwrap(), "a b.bin");
        assert!(percent_decode("%FF").is_err());
        assert!(percent_decode("%4").is_err());
        assert!(percent_decode("%zz").is_err());
    }

    #[test]
    fn hierarchy_transforms_and_computed_normals() {
        // Parent translates by (10, 0, 0); child scales by 2 and rotates 90° about +Y.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let json = doc(
            &f32s(&TRI),
            &format!(
                r#""bufferViews": [{{"buffer": 0, "byteLength": 36}}],
                   "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}}],
                   "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
                   "nodes": [{{"translation": [10, 0, 0], "children": [1]}},
                             {{"scale": [2, 2, 2], "rotation": [0, {h}, 0, {h}], "mesh": 0}}],
                   "scenes": [{{"nodes": [0]}}], "scene": 0"#
            ),
        );
        let s = import(&json).unwrap();
        let t = tris(&s);
        // R_y(90°): (x, y, z) → (z, y, −x).
        assert!(close(t.positions[0], Vec3::new(10.0, 0.0, 0.0)));
        assert!(close(t.positions[1], Vec3::new(10.0, 0.0, -2.0)));
        assert!(close(t.positions[2], Vec3::new(10.0, 2.0, 0.0)));
        // The +Z face normal rotates to +X.
        for n in &t.normals {
            assert!(close(*n, Vec3::X), "{n}");
        }
        assert_eq!(t.triangles, vec![[0, 1, 2]]);
        assert_eq!(t.materials, vec![Material::default()]);
        assert_eq!(t.triangle_material, vec![0]);
        assert_eq!(t.uvs, vec![Vec2::ZERO; 3]);
        assert_eq!(t.colors, vec![Vec4::ONE; 3]);
    }

    fn png_2x1() -> Vec<u8> {
        let img = image::RgbaImage::from_raw(2, 1, vec![255, 0, 0, 255, 0, 0, 255, 128]).unwrap();
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png).unwrap();
        out.into_inner()
    }

    #[test]
    fn normals_colors_uvs_material_texture() {
        // A triangle in the plane x + y = 1 with its normal, under scale (2, 1, 1).
        let mut data = f32s(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0]); // 0..36
        let r = std::f32::consts::FRAC_1_SQRT_2;
        data.extend(f32s(&[r, r, 0.0, r, r, 0.0, r, r, 0.0])); // 36..72
        data.extend(f32s(&[0.0, 0.0, 1.0, 0.0, 0.5, 1.0])); // 72..96 uv
        data.extend([255, 0, 0, 0, 0, 255, 0, 0, 0, 0, 255, 0]); // 96..108 u8 RGB colors, stride 4
        data.extend([0, 0, 1, 0, 2, 0, 0, 0]); // 108..116 u16 indices + pad
        let json = doc(
            &data,
            &format!(
                r#""bufferViews": [{{"buffer": 0, "byteLength": 36}}, {{"buffer": 0, "byteOffset": 36, "byteLength": 36}},
                                   {{"buffer": 0, "byteOffset": 72, "byteLength": 24}},
                                   {{"buffer": 0, "byteOffset": 96, "byteLength": 12, "byteStride": 4}},
                                   {{"buffer": 0, "byteOffset": 108, "byteLength": 6}}],
                   "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}},
                                 {{"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"}},
                                 {{"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC2"}},
                                 {{"bufferView": 3, "componentType": 5121, "normalized": true, "count": 3, "type": "VEC3"}},
                                 {{"bufferView": 4, "componentType": 5123, "count": 3, "type": "SCALAR"}}],
                   "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "COLOR_0": 3}},
                                                 "indices": 4, "material": 0}}]}}],
                   "materials": [{{"name": "m", "alphaMode": "MASK", "alphaCutoff": 0.3,
                                   "pbrMetallicRoughness": {{"baseColorFactor": [0.5, 0.25, 1, 1], "baseColorTexture": {{"index": 0}}}}}}],
                   "textures": [{{"source": 0, "sampler": 0}}],
                   "samplers": [{{"wrapS": 33071, "wrapT": 33648}}],
                   "images": [{{"uri": "data:image/png;base64,{}"}}],
                   "nodes": [{{"scale": [2, 1, 1], "mesh": 0}}], "scenes": [{{"nodes": [0]}}]"#,
                b64(&png_2x1())
            ),
        );
        let s = import(&json).unwrap();
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let t = tris(&s);
        let want = Vec3::new(0.5, 1.0, 0.0).normalize(); // inverse transpose of diag(2, 1, 1)
        for n in &t.normals {
            assert!(close(*n, want), "{n}");
        }
        assert_eq!(
            t.colors,
            vec![
                Vec4::new(1.0, 0.0, 0.0, 1.0),
                Vec4::new(0.0, 1.0, 0.0, 1.0),
                Vec4::new(0.0, 0.0, 1.0, 1.0)
            ]
        );
        assert_eq!(t.uvs[2], Vec2::new(0.5, 1.0));
        let m = &t.materials[0];
        assert_eq!(
            (m.name.as_str(), m.base_color, m.alpha),
            ("m", Vec4::new(0.5, 0.25, 1.0, 1.0), AlphaMode::Cutoff(0.3))
        );
        let tex = &t.textures[m.texture.unwrap()];
        assert_eq!(
            (tex.width, tex.height, tex.wrap_s, tex.wrap_t),
            (2, 1, Wrap::ClampToEdge, Wrap::MirroredRepeat)
        );
        assert_eq!(tex.texels[0], Vec4::new(1.0, 0.0, 0.0, 1.0));
        assert!((tex.texels[1].w - 128.0 / 255.0).abs() < 1e-6);
    }

    #[test]
    fn negative_determinant_flips_winding() {
        let json = doc(
            &f32s(&TRI),
            r#""bufferViews": [{"buffer": 0, "byteLength": 36}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
               "nodes": [{"scale": [-1, 1, 1], "mesh": 0}], "scenes": [{"nodes": [0]}]"#,
        );
        let s = import(&json).unwrap();
        let t = tris(&s);
        assert_eq!(t.triangles, vec![[0, 2, 1]]);
        // Mirrored in x, the face still looks toward +Z.
        assert!(close(t.normals[0], Vec3::Z));
    }

    #[test]
    fn alpha_modes_sparse_and_skipped_primitives() {
        // Base positions all zero (no bufferView); sparse sets vertices 1 and 2.
        let mut data = vec![1u8, 2, 0, 0];
        data.extend(f32s(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]));
        let json = doc(
            &data,
            r#""bufferViews": [{"buffer": 0, "byteLength": 2}, {"buffer": 0, "byteOffset": 4, "byteLength": 24}],
               "accessors": [{"componentType": 5126, "count": 3, "type": "VEC3",
                              "sparse": {"count": 2, "indices": {"bufferView": 0, "componentType": 5121},
                                         "values": {"bufferView": 1}}}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0},
                                          {"attributes": {"POSITION": 0}, "material": 1},
                                          {"attributes": {"POSITION": 0}, "material": 2},
                                          {"attributes": {"POSITION": 0}, "mode": 0},
                                          {"attributes": {}}]}],
               "materials": [{"alphaMode": "BLEND"}, {"alphaMode": "MASK"}, {}],
               "nodes": [{"mesh": 0}]"#,
        );
        let s = import(&json).unwrap();
        let t = tris(&s);
        assert_eq!(t.positions[..3], [Vec3::ZERO, Vec3::X, Vec3::Y]);
        let alphas: Vec<_> = t.materials.iter().map(|m| m.alpha).collect();
        assert_eq!(
            alphas,
            vec![AlphaMode::Cutoff(0.5), AlphaMode::Cutoff(0.5), AlphaMode::Opaque]
        );
        assert_eq!(t.triangle_material, vec![0, 1, 2]);
        assert!(s.warnings.iter().any(|w| w.contains("Points")), "{:?}", s.warnings);
        assert!(s.warnings.iter().any(|w| w.contains("no POSITION")));
        assert!(s.warnings.iter().any(|w| w.contains("no scene")));
    }

    #[test]
    fn glb_container() {
        let mut json = String::from(
            r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 36}],
               "bufferViews": [{"buffer": 0, "byteLength": 36}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
               "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}]}"#,
        );
        while json.len() % 4 != 0 {
            json.push(' ');
        }
        let bin = f32s(&TRI);
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(((12 + 8 + json.len() + 8 + bin.len()) as u32).to_le_bytes());
        glb.extend((json.len() as u32).to_le_bytes());
        glb.extend(0x4E4F_534Au32.to_le_bytes());
        glb.extend(json.as_bytes());
        glb.extend((bin.len() as u32).to_le_bytes());
        glb.extend(0x004E_4942u32.to_le_bytes());
        glb.extend(&bin);
        let s = parse(&glb, Path::new("t.glb")).unwrap();
        assert_eq!(tris(&s).positions[1], Vec3::X);
        for cut in 0..glb.len() {
            let mut t = glb[..cut].to_vec();
            if cut >= 12 {
                t[8..12].copy_from_slice(&(cut as u32).to_le_bytes());
            }
            assert!(parse(&t, Path::new("t.glb")).is_err(), "cut {cut}");
        }
    }

    fn err(json: &str) -> String {
        match import(json) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("expected an error"),
        }
    }

    #[test]
    fn malformed_files_fail_cleanly() {
        assert!(err("{not json").contains("invalid glTF JSON"));
        assert!(err(r#"{"asset": {"version": "2.0"}, "nodes": [{"mesh": 3}]}"#).contains("mesh 3"));
        let prim = |attrs: &str, extra: &str| {
            doc(
                &f32s(&TRI),
                &format!(
                    r#""bufferViews": [{{"buffer": 0, "byteLength": 36}}],
                       "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}}{extra}],
                       "meshes": [{{"primitives": [{{"attributes": {attrs}}}]}}],
                       "nodes": [{{"mesh": 0}}]"#
                ),
            )
        };
        // The gltf crate's validator would index this accessor unchecked.
        assert!(err(&prim(r#"{"POSITION": 99}"#, "")).contains("accessor 99 does not exist"));
        let e = err(&prim(
            r#"{"POSITION": 0}, "indices": 1"#,
            r#", {"bufferView": 0, "byteOffset": 12, "componentType": 5125, "count": 3, "type": "SCALAR"}"#,
        ));
        assert!(e.contains("out of range"), "{e}"); // the bits of 1.0f32 as an index
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"}"#,
        ));
        assert!(e.contains("do not fit"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"bufferView": 0, "byteOffset": 18446744073709551615, "componentType": 5126, "count": 3, "type": "VEC3"}"#,
        ));
        assert!(e.contains("do not fit"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"componentType": 5126, "count": 3, "type": "VEC3", "sparse": {"count": 1,
                  "indices": {"bufferView": 0, "componentType": 5121},
                  "values": {"bufferView": 0, "byteOffset": 18446744073709551615}}}"#,
        ));
        assert!(e.contains("sparse values"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"componentType": 5126, "count": 4000000000, "type": "VEC3"}"#,
        ));
        assert!(e.contains("no bufferView"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"bufferView": 7, "componentType": 5126, "count": 3, "type": "VEC3"}"#,
        ));
        assert!(e.contains("bufferView 7"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC2"}"#,
        ));
        assert!(e.contains("components"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 1}"#,
            r#", {"bufferView": 0, "componentType": 5126, "count": 3, "type": "MAT3"}"#,
        ));
        assert!(e.contains("matrix"), "{e}");
        let e = err(&prim(
            r#"{"POSITION": 0}, "indices": 1"#,
            r#", {"bufferView": 0, "componentType": 5126, "count": 3, "type": "SCALAR"}"#,
        ));
        assert!(e.contains("unsigned integer"), "{e}");
        let e = err(&prim(r#"{"POSITION": 0}, "material": 4"#, ""));
        assert!(e.contains("material 4"), "{e}");

        // Non-finite positions name the vertex.
        let json = doc(
            &f32s(&[0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0, 1.0, 0.0]),
            r#""bufferViews": [{"buffer": 0, "byteLength": 36}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "nodes": [{"mesh": 0}]"#,
        );
        assert!(
            err(&json).contains("vertex 1 has a non-finite position"),
            "{}",
            err(&json)
        );

        // bufferView past its buffer; buffer shorter than declared; bad URIs.
        let e = err(&doc(
            &f32s(&TRI),
            r#""bufferViews": [{"buffer": 0, "byteOffset": 30, "byteLength": 36}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "nodes": [{"mesh": 0}]"#,
        ));
        assert!(e.contains("lies outside buffer"), "{e}");
        let e = err(
            r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 10, "uri": "data:application/octet-stream;base64,AAAA"}]}"#,
        );
        assert!(e.contains("fewer than its byteLength"), "{e}");
        let e = err(r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 1, "uri": "data:x;base64,@@"}]}"#);
        assert!(e.contains("base64"), "{e}");
        let e = err(r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 1, "uri": "missing%FF.bin"}]}"#);
        assert!(e.contains("UTF-8"), "{e}");
        let e = err(r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 1, "uri": "missing.bin"}]}"#);
        assert!(e.contains("missing.bin"), "{e}");
        let e =
            err(r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 1, "uri": "https://example.com/a.bin"}]}"#);
        assert!(e.contains("scheme"), "{e}");
        let e = err(r#"{"asset": {"version": "2.0"}, "extensionsRequired": ["KHR_draco_mesh_compression"]}"#);
        assert!(e.contains("draco"), "{e}");

        // Node cycles, zero quaternions, empty scenes.
        let e = err(
            r#"{"asset": {"version": "2.0"}, "nodes": [{"children": [1]}, {"children": [0]}], "scenes": [{"nodes": [0]}]}"#,
        );
        assert!(e.contains("cycle"), "{e}");
        let e =
            err(r#"{"asset": {"version": "2.0"}, "nodes": [{"rotation": [0, 0, 0, 0]}], "scenes": [{"nodes": [0]}]}"#);
        assert!(e.contains("quaternion"), "{e}");
        assert!(matches!(
            import(r#"{"asset": {"version": "2.0"}}"#),
            Err(SceneError::Empty { .. })
        ));
        let e = err(r#"{"asset": {"version": "2.0"}, "scene": 2}"#);
        assert!(e.contains("scene 2"), "{e}");
    }

    #[test]
    fn mutated_files_never_panic() {
        // Digits and bytes of a valid file changed at random: errors or scenes, no panics.
        let mut data = f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        data.extend([0, 0, 1, 0, 2, 0, 0, 0]);
        data.extend([1u8, 2, 0, 0]);
        let json = doc(
            &data,
            r#""bufferViews": [{"buffer": 0, "byteLength": 36, "byteStride": 12}, {"buffer": 0, "byteOffset": 36, "byteLength": 6},
                               {"buffer": 0, "byteOffset": 44, "byteLength": 2}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                             {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
                             {"bufferView": 0, "byteOffset": 4, "componentType": 5121, "normalized": true, "count": 3, "type": "VEC4",
                              "sparse": {"count": 2, "indices": {"bufferView": 2, "componentType": 5121}, "values": {"bufferView": 0}}}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 2}, "indices": 1, "material": 0}]}],
               "materials": [{"alphaMode": "MASK"}],
               "nodes": [{"children": [1], "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}, {"mesh": 0, "scale": [1, 2, 3]}],
               "scenes": [{"nodes": [0]}]"#,
        );
        import(&json).unwrap();
        let digits: Vec<usize> = json
            .bytes()
            .enumerate()
            .filter(|(_, c)| c.is_ascii_digit())
            .map(|(i, _)| i)
            .collect();
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..3000 {
            let mut b = json.clone().into_bytes();
            for _ in 0..1 + next() % 3 {
                let at = digits[(next() % digits.len() as u64) as usize];
                b[at] = b"0123456789-"[(next() % 11) as usize];
            }
            let _ = parse(&b, Path::new("/nonexistent/m.gltf"));
        }
    }

    #[test]
    fn broken_texture_is_a_warning() {
        let json = doc(
            &f32s(&TRI),
            r#""bufferViews": [{"buffer": 0, "byteLength": 36}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
               "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
               "textures": [{"source": 0}], "images": [{"uri": "data:image/png;base64,AAAA"}],
               "nodes": [{"mesh": 0}]"#,
        );
        let s = import(&json).unwrap();
        assert_eq!(tris(&s).materials[0].texture, None);
        assert!(s.warnings.iter().any(|w| w.contains("image 0")), "{:?}", s.warnings);
    }
}
