//! MagicaVoxel `.vox` importer (our own reader; the format is small and hostile files must
//! fail cleanly).
//!
//! Layout: `"VOX "`, version, then a `MAIN` chunk whose children are `SIZE`/`XYZI` model
//! pairs, an optional `RGBA` palette and the scene graph (`nTRN`/`nGRP`/`nSHP`, node 0 is
//! the root). Each chunk is `id, content bytes, children bytes, content, children`.
//!
//! Placement (our deliberate choice, the convention of ogt_vox-based importers such as
//! vengi): a model of size `s` has its pivot at the lattice point `p = floor(s / 2)`, and a
//! transform `(R, t)` maps voxel *centers* about it:
//! `world_min_corner = R·(v + ½ − p) + t − ½`, exact in integers because `R` is a signed
//! permutation. Without rotation this is `v − p + t`; under a flip the voxel lands at
//! `p − 1 − v + t`, so a flipped model covers the same box as the unflipped one. The
//! MagicaVoxel samples of the data set have no scene graph (all version 150, one model
//! each), so this rule is exercised by the synthetic tests only. Files without a scene graph place every
//! model with the identity transform.
//!
//! Frame 0 is used for animated transforms/shapes. Hidden nodes and layers are skipped (a
//! warning says how many). Voxels are then converted to grid space per DESIGN.md §2:
//! world (x, y, z) (Z-up) → grid (x, z, sy − 1 − y) with the scene's min corner at 0.
//! Voxels that land on the same grid cell are merged: the last one in traversal order
//! (scene graph depth first, children in file order; XYZI order inside a model) wins.
//!
//! Colors: XYZI color index `i` (1..=255) is `RGBA` entry `i − 1`, sRGB-decoded to linear;
//! without an `RGBA` chunk the MagicaVoxel default palette is used (generated in
//! [`default_palette`], checked against known entries). Index 0 means "empty" and is
//! skipped with a warning.

use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;

use super::{Scene, SceneData, SceneError, VoxelScene};

/// Deepest chunk nesting we follow (MagicaVoxel writes 1: MAIN and its children).
const MAX_CHUNK_DEPTH: usize = 16;
/// Deepest scene graph we follow (bounds recursion; real files nest a handful of groups).
const MAX_GRAPH_DEPTH: usize = 256;
/// Largest model side we accept (MagicaVoxel's limit is 256; XYZI coordinates are bytes).
const MAX_MODEL_SIDE: i32 = 2048;
/// Cap on placed voxels (instancing can multiply a small file): ~1.6 GB of output.
const MAX_VOXELS: usize = 1 << 26;

type Rot = [[i32; 3]; 3];
const IDENTITY: Rot = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes, path)
}

/// Imports a `.vox` file held in memory; `path` only names it in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Scene, SceneError> {
    let file = read_file(bytes).map_err(|msg| SceneError::invalid(path, msg))?;
    build(&file, path)
}

/// The MagicaVoxel default palette as 256 `RGBA` chunk entries (entry `k` is color index
/// `k + 1`): the 6×6×6 web-safe cube without black (r, then g, then b, each descending
/// from 0xff in steps of 0x33), then ramps of red, green, blue and gray over
/// ee, dd, bb, aa, 88, 77, 55, 44, 22, 11, then black.
pub fn default_palette() -> [[u8; 4]; 256] {
    let mut pal = [[0, 0, 0, 255]; 256];
    let mut k = 0;
    for r in (0..6).rev() {
        for g in (0..6).rev() {
            for b in (0..6).rev() {
                if r + g + b > 0 {
                    pal[k] = [r * 0x33, g * 0x33, b * 0x33, 255];
                    k += 1;
                }
            }
        }
    }
    const RAMP: [u8; 10] = [0xee, 0xdd, 0xbb, 0xaa, 0x88, 0x77, 0x55, 0x44, 0x22, 0x11];
    for channel in 0..4 {
        for &v in &RAMP {
            pal[k] = match channel {
                0 => [v, 0, 0, 255],
                1 => [0, v, 0, 255],
                2 => [0, 0, v, 255],
                _ => [v, v, v, 255],
            };
            k += 1;
        }
    }
    pal
}

// ---------------------------------------------------------------------------------------
// Byte-level reading: every read is bounds-checked and returns an error naming the field.

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Absolute file offset of `data[0]`, for messages.
    base: usize,
}

impl<'a> Reader<'a> {
    fn new(data: &'a [u8], base: usize) -> Self {
        Self { data, pos: 0, base }
    }

    fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    fn offset(&self) -> usize {
        self.base + self.pos
    }

    fn bytes(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if n > self.remaining() {
            return Err(format!(
                "{what} at byte {} needs {n} bytes but only {} remain",
                self.offset(),
                self.remaining()
            ));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.bytes(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn i32(&mut self, what: &str) -> Result<i32, String> {
        Ok(self.u32(what)? as i32)
    }

    /// A count of items of at least `min_item` bytes each, checked against what is left,
    /// so no loop or allocation can run past the data.
    fn count(&mut self, min_item: usize, what: &str) -> Result<usize, String> {
        let at = self.offset();
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_item) > self.remaining() {
            return Err(format!(
                "{what} at byte {at} is {n}, but only {} bytes remain for them",
                self.remaining()
            ));
        }
        Ok(n)
    }

    fn string(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.count(1, what)?;
        self.bytes(n, what)
    }

    /// DICT: count, then (key, value) string pairs.
    fn dict(&mut self, what: &str) -> Result<Dict<'a>, String> {
        let n = self.count(8, &format!("{what}: number of dictionary entries"))?;
        let mut pairs = Vec::with_capacity(n);
        for _ in 0..n {
            let k = self.string(&format!("{what}: dictionary key"))?;
            let v = self.string(&format!("{what}: dictionary value"))?;
            pairs.push((k, v));
        }
        Ok(Dict(pairs))
    }
}

struct Dict<'a>(Vec<(&'a [u8], &'a [u8])>);

impl<'a> Dict<'a> {
    fn get(&self, key: &str) -> Option<&'a str> {
        // Non-UTF-8 values are treated as absent (every key we read holds ASCII numbers).
        self.0
            .iter()
            .rev()
            .find(|(k, _)| *k == key.as_bytes())
            .and_then(|(_, v)| std::str::from_utf8(v).ok())
    }

    fn hidden(&self) -> bool {
        self.get("_hidden").is_some_and(|v| v.trim() == "1")
    }

    /// Frame index `_f`, 0 when absent or unreadable.
    fn frame(&self) -> i64 {
        self.get("_f").and_then(|v| v.trim().parse().ok()).unwrap_or(0)
    }
}

// ---------------------------------------------------------------------------------------
// File structure.

struct Model<'a> {
    size: [i32; 3],
    /// XYZI payload: `count` × (x, y, z, color index).
    voxels: &'a [u8],
}

#[derive(Clone, Debug)]
enum Node {
    Transform {
        child: i32,
        layer: i32,
        hidden: bool,
        rot: Rot,
        t: [i64; 3],
    },
    Group {
        children: Vec<i32>,
    },
    Shape {
        model: i32,
    },
}

struct VoxFile<'a> {
    models: Vec<Model<'a>>,
    palette: Option<[[u8; 4]; 256]>,
    nodes: HashMap<i32, Node>,
    hidden_layers: Vec<i32>,
    warnings: Vec<String>,
}

fn chunk_name(id: &[u8]) -> String {
    id.iter()
        .map(|&c| {
            if c.is_ascii_graphic() || c == b' ' {
                c as char
            } else {
                '?'
            }
        })
        .collect()
}

fn read_file(bytes: &[u8]) -> Result<VoxFile<'_>, String> {
    let mut r = Reader::new(bytes, 0);
    let magic = r
        .bytes(4, "the file header")
        .map_err(|_| "not a .vox file (shorter than its header)".to_string())?;
    if magic != b"VOX " {
        return Err(format!(
            "not a .vox file (magic {:?}, expected \"VOX \")",
            chunk_name(magic)
        ));
    }
    let _version = r.u32("the version")?;
    let mut file = VoxFile {
        models: Vec::new(),
        palette: None,
        nodes: HashMap::new(),
        hidden_layers: Vec::new(),
        warnings: Vec::new(),
    };
    let at = r.offset();
    let (id, content, children) = read_chunk_header(&mut r)?;
    if id != b"MAIN" {
        return Err(format!(
            "expected the MAIN chunk at byte {at}, found '{}'",
            chunk_name(id)
        ));
    }
    if !content.data.is_empty() {
        file.warnings.push(format!(
            "MAIN has {} content bytes; they are ignored",
            content.data.len()
        ));
    }
    let mut pending_size = None;
    walk_children(children, 1, &mut file, &mut pending_size)?;
    if pending_size.is_some() {
        file.warnings
            .push("the last SIZE chunk has no XYZI chunk; it is ignored".into());
    }
    if r.remaining() > 0 {
        file.warnings
            .push(format!("{} bytes after the MAIN chunk are ignored", r.remaining()));
    }
    Ok(file)
}

/// Reads one chunk header and splits off its content and children, both checked against
/// the bytes that remain in the parent.
fn read_chunk_header<'a>(r: &mut Reader<'a>) -> Result<(&'a [u8], Reader<'a>, Reader<'a>), String> {
    let at = r.offset();
    let id = r.bytes(4, "a chunk id")?;
    let name = chunk_name(id);
    let n = r.u32(&format!("the content size of chunk '{name}'"))? as usize;
    let m = r.u32(&format!("the children size of chunk '{name}'"))? as usize;
    if n > r.remaining() {
        return Err(format!(
            "chunk '{name}' at byte {at} declares {n} content bytes, but only {} remain",
            r.remaining()
        ));
    }
    let content = Reader::new(r.bytes(n, "chunk content")?, r.offset() - n);
    if m > r.remaining() {
        return Err(format!(
            "chunk '{name}' at byte {at} declares {m} children bytes, but only {} remain",
            r.remaining()
        ));
    }
    let children = Reader::new(r.bytes(m, "chunk children")?, r.offset() - m);
    Ok((id, content, children))
}

fn walk_children<'a>(
    mut r: Reader<'a>,
    depth: usize,
    file: &mut VoxFile<'a>,
    pending_size: &mut Option<[i32; 3]>,
) -> Result<(), String> {
    if depth > MAX_CHUNK_DEPTH {
        return Err(format!(
            "chunks nest deeper than {MAX_CHUNK_DEPTH} levels at byte {}",
            r.offset()
        ));
    }
    while r.remaining() > 0 {
        let at = r.offset();
        let (id, content, children) = read_chunk_header(&mut r)?;
        read_chunk(id, content, at, file, pending_size)?;
        if children.remaining() > 0 {
            walk_children(children, depth + 1, file, pending_size)?;
        }
    }
    Ok(())
}

fn read_chunk<'a>(
    id: &[u8],
    mut c: Reader<'a>,
    at: usize,
    file: &mut VoxFile<'a>,
    pending_size: &mut Option<[i32; 3]>,
) -> Result<(), String> {
    let name = chunk_name(id);
    let ctx = |e: String| format!("chunk '{name}' at byte {at}: {e}");
    match id {
        b"SIZE" => {
            let mut size = [0i32; 3];
            for (axis, s) in size.iter_mut().enumerate() {
                *s = c.i32(&format!("size {}", ["x", "y", "z"][axis])).map_err(ctx)?;
            }
            if size.iter().any(|&s| !(1..=MAX_MODEL_SIDE).contains(&s)) {
                return Err(ctx(format!("model size {size:?} is outside 1..={MAX_MODEL_SIDE}")));
            }
            if pending_size.replace(size).is_some() {
                file.warnings.push(format!(
                    "SIZE chunk at byte {at} follows a SIZE without XYZI; the first is ignored"
                ));
            }
        }
        b"XYZI" => {
            let size = pending_size
                .take()
                .ok_or_else(|| ctx("no SIZE chunk precedes it".into()))?;
            let count_at = c.offset();
            let n = c.u32("voxel count").map_err(ctx)? as usize;
            if n.saturating_mul(4) > c.remaining() {
                return Err(ctx(format!(
                    "declares {n} voxels at byte {count_at}, but its content holds only {}",
                    c.remaining() / 4
                )));
            }
            let voxels = c.bytes(n * 4, "voxels").map_err(ctx)?;
            file.models.push(Model { size, voxels });
        }
        b"RGBA" => {
            let raw = c.bytes(1024, "256 palette entries").map_err(ctx)?;
            let mut pal = [[0u8; 4]; 256];
            for (entry, px) in pal.iter_mut().zip(raw.chunks_exact(4)) {
                entry.copy_from_slice(px);
            }
            file.palette = Some(pal);
        }
        b"nTRN" => {
            let node_id = c.i32("node id").map_err(ctx)?;
            let attrs = c.dict("node attributes").map_err(ctx)?;
            let child = c.i32("child node id").map_err(ctx)?;
            let _reserved = c.i32("reserved id").map_err(ctx)?;
            let layer = c.i32("layer id").map_err(ctx)?;
            let frames = c.count(4, "number of frames").map_err(ctx)?;
            let mut chosen: Option<Dict> = None;
            for _ in 0..frames {
                let f = c.dict("frame").map_err(ctx)?;
                // Frame 0: the one whose `_f` is 0 (absent means 0), else the first.
                if chosen.as_ref().is_none_or(|ch| ch.frame() != 0 && f.frame() == 0) {
                    chosen = Some(f);
                }
            }
            let (rot, t) = match &chosen {
                Some(f) => (
                    f.get("_r")
                        .map(parse_rotation)
                        .transpose()
                        .map_err(ctx)?
                        .unwrap_or(IDENTITY),
                    f.get("_t")
                        .map(parse_translation)
                        .transpose()
                        .map_err(ctx)?
                        .unwrap_or([0; 3]),
                ),
                None => (IDENTITY, [0; 3]),
            };
            let node = Node::Transform {
                child,
                layer,
                hidden: attrs.hidden(),
                rot,
                t,
            };
            insert_node(file, node_id, node).map_err(ctx)?;
        }
        b"nGRP" => {
            let node_id = c.i32("node id").map_err(ctx)?;
            let _attrs = c.dict("node attributes").map_err(ctx)?;
            let n = c.count(4, "number of children").map_err(ctx)?;
            let children = (0..n)
                .map(|_| c.i32("child node id"))
                .collect::<Result<_, _>>()
                .map_err(ctx)?;
            insert_node(file, node_id, Node::Group { children }).map_err(ctx)?;
        }
        b"nSHP" => {
            let node_id = c.i32("node id").map_err(ctx)?;
            let _attrs = c.dict("node attributes").map_err(ctx)?;
            let n = c.count(8, "number of models").map_err(ctx)?;
            let mut chosen: Option<(i32, i64)> = None;
            for _ in 0..n {
                let model = c.i32("model id").map_err(ctx)?;
                let f = c.dict("model attributes").map_err(ctx)?.frame();
                if chosen.is_none_or(|(_, cf)| cf != 0 && f == 0) {
                    chosen = Some((model, f));
                }
            }
            let (model, _) = chosen.ok_or_else(|| ctx("shape node has no model".into()))?;
            insert_node(file, node_id, Node::Shape { model }).map_err(ctx)?;
        }
        b"LAYR" => {
            let layer_id = c.i32("layer id").map_err(ctx)?;
            if c.dict("layer attributes").map_err(ctx)?.hidden() {
                file.hidden_layers.push(layer_id);
            }
        }
        // MAIN (nested), PACK (model count: implied by the XYZI chunks), materials, layers'
        // extras, render settings, cameras, notes, index maps: nothing we use.
        _ => {}
    }
    Ok(())
}

fn insert_node(file: &mut VoxFile, id: i32, node: Node) -> Result<(), String> {
    if file.nodes.insert(id, node).is_some() {
        return Err(format!("node id {id} is defined twice"));
    }
    Ok(())
}

/// `_r`: one byte. Bits 0–1: column of the non-zero entry of row 0; bits 2–3: that of
/// row 1 (row 2 takes the remaining column); bits 4, 5, 6: the rows' signs (1 = negative).
fn parse_rotation(s: &str) -> Result<Rot, String> {
    let b: u8 = s.trim().parse().map_err(|_| format!("rotation '{s}' is not a byte"))?;
    let (c0, c1) = ((b & 3) as usize, ((b >> 2) & 3) as usize);
    if c0 == 3 || c1 == 3 || c0 == c1 {
        return Err(format!("rotation {b} does not encode a permutation matrix"));
    }
    let c2 = 3 - c0 - c1;
    let sign = |bit: u8| if b & (1 << bit) != 0 { -1 } else { 1 };
    let mut m = [[0; 3]; 3];
    m[0][c0] = sign(4);
    m[1][c1] = sign(5);
    m[2][c2] = sign(6);
    Ok(m)
}

fn parse_translation(s: &str) -> Result<[i64; 3], String> {
    let v: Vec<i64> = s
        .split_whitespace()
        .map(|w| w.parse::<i32>().map(i64::from))
        .collect::<Result<_, _>>()
        .map_err(|_| format!("translation '{s}' is not three integers"))?;
    <[i64; 3]>::try_from(v).map_err(|_| format!("translation '{s}' is not three integers"))
}

// ---------------------------------------------------------------------------------------
// Scene graph → placed voxels → grid.

#[derive(Clone, Copy)]
struct Xf {
    rot: Rot,
    t: [i64; 3],
}

impl Xf {
    const ID: Xf = Xf {
        rot: IDENTITY,
        t: [0; 3],
    };

    fn apply_rot(rot: &Rot, v: [i64; 3]) -> [i64; 3] {
        let row = |r: &[i32; 3]| r[0] as i64 * v[0] + r[1] as i64 * v[1] + r[2] as i64 * v[2];
        [row(&rot[0]), row(&rot[1]), row(&rot[2])]
    }

    /// `self ∘ local`: local first, then self. Translations stay far inside i64: the depth
    /// limit bounds them by MAX_GRAPH_DEPTH · 2^31.
    fn then(&self, local: &Xf) -> Xf {
        let mut rot = [[0; 3]; 3];
        for (i, row) in rot.iter_mut().enumerate() {
            for (j, e) in row.iter_mut().enumerate() {
                *e = (0..3).map(|k| self.rot[i][k] * local.rot[k][j]).sum();
            }
        }
        let lt = Self::apply_rot(&self.rot, local.t);
        Xf {
            rot,
            t: [lt[0] + self.t[0], lt[1] + self.t[1], lt[2] + self.t[2]],
        }
    }
}

struct Walk<'f, 'a> {
    file: &'f VoxFile<'a>,
    on_path: Vec<i32>,
    visited: std::collections::HashSet<i32>,
    instances: Vec<(usize, Xf)>,
    hidden_skipped: usize,
}

impl Walk<'_, '_> {
    fn visit(&mut self, id: i32, parent: Option<i32>, xf: Xf, depth: usize) -> Result<(), String> {
        if depth > MAX_GRAPH_DEPTH {
            return Err(format!("the scene graph is deeper than {MAX_GRAPH_DEPTH} nodes"));
        }
        if self.on_path.contains(&id) {
            return Err(format!("scene graph cycle: node {id} is its own ancestor"));
        }
        if !self.visited.insert(id) {
            return Err(format!("scene graph node {id} has more than one parent"));
        }
        let node = self.file.nodes.get(&id).ok_or_else(|| match parent {
            Some(p) => format!("scene graph node {p} refers to node {id}, which does not exist"),
            None => format!("the scene graph has no root node {id}"),
        })?;
        self.on_path.push(id);
        match node {
            Node::Transform {
                child,
                layer,
                hidden,
                rot,
                t,
            } => {
                if *hidden || self.file.hidden_layers.contains(layer) {
                    self.hidden_skipped += 1;
                } else {
                    let world = xf.then(&Xf { rot: *rot, t: *t });
                    self.visit(*child, Some(id), world, depth + 1)?;
                }
            }
            Node::Group { children } => {
                for &c in children {
                    self.visit(c, Some(id), xf, depth + 1)?;
                }
            }
            Node::Shape { model } => {
                let m = usize::try_from(*model)
                    .ok()
                    .filter(|&m| m < self.file.models.len())
                    .ok_or_else(|| {
                        format!(
                            "shape node {id} refers to model {model}, but the file has {} models",
                            self.file.models.len()
                        )
                    })?;
                self.instances.push((m, xf));
            }
        }
        self.on_path.pop();
        Ok(())
    }
}

fn build(file: &VoxFile, path: &Path) -> Result<Scene, SceneError> {
    let invalid = |msg: String| SceneError::invalid(path, msg);
    let mut warnings = file.warnings.clone();

    let instances = if file.nodes.is_empty() {
        (0..file.models.len()).map(|m| (m, Xf::ID)).collect()
    } else {
        let mut walk = Walk {
            file,
            on_path: Vec::new(),
            visited: Default::default(),
            instances: Vec::new(),
            hidden_skipped: 0,
        };
        walk.visit(0, None, Xf::ID, 0).map_err(invalid)?;
        if walk.hidden_skipped > 0 {
            warnings.push(format!("{} hidden scene graph node(s) skipped", walk.hidden_skipped));
        }
        let unused = file.nodes.len() - walk.visited.len();
        if unused > 0 {
            warnings.push(format!(
                "{unused} scene graph node(s) are not reachable from the root; they are ignored"
            ));
        }
        walk.instances
    };

    let palette = file.palette.unwrap_or_else(default_palette);
    let linear: Vec<Vec3> = palette
        .iter()
        .map(|p| {
            let c = |v: u8| crate::image_io::srgb_to_linear(v as f32 / 255.0);
            Vec3::new(c(p[0]), c(p[1]), c(p[2]))
        })
        .collect();

    // World positions, deduplicated: index of each position in `placed`.
    let mut slot: HashMap<[i64; 3], usize> = HashMap::new();
    let mut placed: Vec<([i64; 3], u8)> = Vec::new();
    let (mut overlaps, mut outside, mut empty_index, mut total) = (0usize, 0usize, 0usize, 0usize);
    for &(m, xf) in &instances {
        let model = &file.models[m];
        total = total.saturating_add(model.voxels.len() / 4);
        if total > MAX_VOXELS {
            return Err(invalid(format!("the scene places more than {MAX_VOXELS} voxels")));
        }
        let pivot = model.size.map(|s| (s / 2) as i64);
        for v in model.voxels.chunks_exact(4) {
            let (p, color) = ([v[0] as i64, v[1] as i64, v[2] as i64], v[3]);
            if (0..3).any(|a| p[a] >= model.size[a] as i64) {
                outside += 1;
                continue;
            }
            if color == 0 {
                empty_index += 1;
                continue;
            }
            // Twice the voxel center relative to the pivot (odd), rotated, back to a corner.
            let d = [0, 1, 2].map(|a| 2 * (p[a] - pivot[a]) + 1);
            let r = Xf::apply_rot(&xf.rot, d);
            let w = [0, 1, 2].map(|a| (r[a] - 1) / 2 + xf.t[a]);
            match slot.get(&w) {
                Some(&i) => {
                    placed[i].1 = color;
                    overlaps += 1;
                }
                None => {
                    slot.insert(w, placed.len());
                    placed.push((w, color));
                }
            }
        }
    }
    if outside > 0 {
        warnings.push(format!(
            "{outside} voxel(s) lie outside their model's SIZE; they are skipped"
        ));
    }
    if empty_index > 0 {
        warnings.push(format!(
            "{empty_index} voxel(s) use color index 0 (empty); they are skipped"
        ));
    }
    if overlaps > 0 {
        warnings.push(format!(
            "{overlaps} voxel(s) overlap an earlier one at the same position; the last one wins"
        ));
    }
    if placed.is_empty() {
        return Err(SceneError::Empty {
            path: path.to_path_buf(),
            msg: format!(
                "{} model(s), {} instance(s), no filled voxel",
                file.models.len(),
                instances.len()
            ),
        });
    }

    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    for (w, _) in &placed {
        for a in 0..3 {
            lo[a] = lo[a].min(w[a]);
            hi[a] = hi[a].max(w[a]);
        }
    }
    let extent = [0, 1, 2].map(|a| hi[a] - lo[a] + 1);
    if extent.iter().any(|&e| e > u32::MAX as i64) {
        return Err(invalid(format!(
            "the scene extent {extent:?} does not fit 32-bit grid coordinates"
        )));
    }
    // Z-up (x, y, z) → Y-up grid (x, z, sy − 1 − y), min corner at 0.
    let size = [extent[0] as u32, extent[2] as u32, extent[1] as u32];
    let voxels = placed
        .into_iter()
        .map(|(w, color)| {
            let g = [(w[0] - lo[0]) as u32, (w[2] - lo[2]) as u32, (hi[1] - w[1]) as u32];
            (g, linear[color as usize - 1])
        })
        .collect();
    Ok(Scene {
        data: SceneData::Voxels(VoxelScene { size, voxels }),
        warnings,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Test-side .vox writer.
    pub fn chunk(id: &[u8; 4], content: &[u8], children: &[u8]) -> Vec<u8> {
        let mut v = id.to_vec();
        v.extend((content.len() as u32).to_le_bytes());
        v.extend((children.len() as u32).to_le_bytes());
        v.extend(content);
        v.extend(children);
        v
    }

    pub fn size(s: [i32; 3]) -> Vec<u8> {
        chunk(
            b"SIZE",
            &s.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<_>>(),
            &[],
        )
    }

    pub fn xyzi(v: &[[u8; 4]]) -> Vec<u8> {
        let mut c = (v.len() as u32).to_le_bytes().to_vec();
        c.extend(v.iter().flatten());
        chunk(b"XYZI", &c, &[])
    }

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend(s.as_bytes());
        v
    }

    fn dict(pairs: &[(&str, &str)]) -> Vec<u8> {
        let mut v = (pairs.len() as u32).to_le_bytes().to_vec();
        for (k, val) in pairs {
            v.extend(string(k));
            v.extend(string(val));
        }
        v
    }

    pub fn ntrn(id: i32, child: i32, frame: &[(&str, &str)]) -> Vec<u8> {
        ntrn_attrs(id, &[], child, frame)
    }

    fn ntrn_attrs(id: i32, attrs: &[(&str, &str)], child: i32, frame: &[(&str, &str)]) -> Vec<u8> {
        let mut c = id.to_le_bytes().to_vec();
        c.extend(dict(attrs));
        c.extend(child.to_le_bytes());
        c.extend((-1i32).to_le_bytes());
        c.extend(0i32.to_le_bytes());
        c.extend(1u32.to_le_bytes());
        c.extend(dict(frame));
        chunk(b"nTRN", &c, &[])
    }

    pub fn ngrp(id: i32, children: &[i32]) -> Vec<u8> {
        let mut c = id.to_le_bytes().to_vec();
        c.extend(dict(&[]));
        c.extend((children.len() as u32).to_le_bytes());
        c.extend(children.iter().flat_map(|v| v.to_le_bytes()));
        chunk(b"nGRP", &c, &[])
    }

    pub fn nshp(id: i32, model: i32) -> Vec<u8> {
        let mut c = id.to_le_bytes().to_vec();
        c.extend(dict(&[]));
        c.extend(1u32.to_le_bytes());
        c.extend(model.to_le_bytes());
        c.extend(dict(&[]));
        chunk(b"nSHP", &c, &[])
    }

    pub fn file(children: &[Vec<u8>]) -> Vec<u8> {
        let mut v = b"VOX ".to_vec();
        v.extend(150u32.to_le_bytes());
        v.extend(chunk(b"MAIN", &[], &children.concat()));
        v
    }

    fn voxels(bytes: &[u8]) -> (VoxelScene, Vec<String>) {
        let s = parse(bytes, Path::new("test.vox")).unwrap();
        match s.data {
            SceneData::Voxels(v) => (v, s.warnings),
            _ => unreachable!(),
        }
    }

    fn err(bytes: &[u8]) -> String {
        match parse(bytes, Path::new("test.vox")) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("expected an error"),
        }
    }

    fn positions(v: &VoxelScene) -> Vec<[u32; 3]> {
        let mut p: Vec<_> = v.voxels.iter().map(|(p, _)| *p).collect();
        p.sort();
        p
    }

    #[test]
    fn default_palette_known_entries() {
        let p = default_palette();
        // Color index i is entry i − 1 (values from MagicaVoxel's published table).
        assert_eq!(p[0], [0xff, 0xff, 0xff, 0xff]);
        assert_eq!(p[1], [0xff, 0xff, 0xcc, 0xff]);
        assert_eq!(p[6], [0xff, 0xcc, 0xff, 0xff]);
        assert_eq!(p[214], [0x00, 0x00, 0x33, 0xff]);
        assert_eq!(p[215], [0xee, 0x00, 0x00, 0xff]);
        assert_eq!(p[225], [0x00, 0xee, 0x00, 0xff]);
        assert_eq!(p[235], [0x00, 0x00, 0xee, 0xff]);
        assert_eq!(p[245], [0xee, 0xee, 0xee, 0xff]);
        assert_eq!(p[254], [0x11, 0x11, 0x11, 0xff]);
    }

    #[test]
    fn single_model_z_up_to_y_up_and_palette() {
        let mut pal = vec![0u8; 1024];
        pal[0..4].copy_from_slice(&[255, 0, 0, 255]); // color index 1
        pal[4..8].copy_from_slice(&[0, 188, 0, 255]); // color index 2
        let f = file(&[
            size([4, 3, 2]),
            xyzi(&[[0, 0, 0, 1], [1, 2, 1, 2], [1, 2, 1, 1]]),
            chunk(b"RGBA", &pal, &[]),
        ]);
        let (v, warnings) = voxels(&f);
        // Occupied extent: x 0..=1, y 0..=2, z 0..=1 → grid (x, z, y) = [2, 2, 3].
        assert_eq!(v.size, [2, 2, 3]);
        // (0,0,0) → (0, 0, 2 − 0); (1,2,1) → (1, 1, 0); the duplicate (1,2,1) wins with red.
        assert_eq!(positions(&v), vec![[0, 0, 2], [1, 1, 0]]);
        for (p, c) in &v.voxels {
            assert_eq!(*c, Vec3::new(1.0, 0.0, 0.0), "at {p:?}");
        }
        assert!(
            warnings.iter().any(|w| w.contains("1 voxel(s) overlap")),
            "{warnings:?}"
        );

        let f = file(&[size([4, 3, 2]), xyzi(&[[0, 0, 0, 2]]), chunk(b"RGBA", &pal, &[])]);
        let (v, _) = voxels(&f);
        assert!((v.voxels[0].1.y - 0.5).abs() < 0.01, "sRGB 188 ≈ linear 0.5");
        let f = file(&[size([1, 1, 1]), xyzi(&[[0, 0, 0, 2]])]);
        let (v, _) = voxels(&f);
        let want = crate::image_io::srgb_to_linear(0xcc as f32 / 255.0);
        assert_eq!(v.voxels[0].1, Vec3::new(1.0, 1.0, want), "default palette entry 1");
    }

    #[test]
    fn rotation_byte_decoding() {
        assert_eq!(parse_rotation("4").unwrap(), IDENTITY); // 0b0000100: rows (0, 1, 2)
        // 90° about z: row 0 = (0, −1, 0), row 1 = (1, 0, 0), row 2 = (0, 0, 1).
        // 17 = column 1 for row 0 (negative), column 0 for row 1.
        assert_eq!(parse_rotation("17").unwrap(), [[0, -1, 0], [1, 0, 0], [0, 0, 1]]);
        assert!(parse_rotation("0").is_err()); // rows 0 and 1 on the same column
        assert!(parse_rotation("3").is_err());
        assert!(parse_rotation("x").is_err());
        assert!(parse_rotation("300").is_err());
    }

    #[test]
    fn scene_graph_translation_rotation_and_pivot() {
        // Two 1×1×1-voxel models of size (4, 3, 1) placed by the graph:
        // root T0 → G1 → [T2 (t = 10 0 0) → S3 (model 0), T4 (flip x, t = 0 0 0) → S5 (model 1)].
        let flip_x = "20"; // 4 | 16: row 0 = (−1, 0, 0), row 1 = (0, 1, 0)
        let f = file(&[
            size([4, 3, 1]),
            xyzi(&[[0, 0, 0, 1]]),
            size([4, 3, 1]),
            xyzi(&[[0, 0, 0, 2]]),
            ntrn(0, 1, &[]),
            ngrp(1, &[2, 4]),
            ntrn(2, 3, &[("_t", "10 0 0")]),
            nshp(3, 0),
            ntrn(4, 5, &[("_r", flip_x)]),
            nshp(5, 1),
        ]);
        let (v, _) = voxels(&f);
        // Pivot (2, 1, 0). Model 0: v − p + t = (−2 + 10, −1, 0) = (8, −1, 0).
        // Model 1 flipped: p − 1 − v = 2 − 1 − 0 = 1 in x; y: 0 − 1 = −1 → (1, −1, 0).
        // Min corner (1, −1, 0) → grid x: 7 and 0; y (from z): 0; z (from y): 0.
        assert_eq!(v.size, [8, 1, 1]);
        let red = v
            .voxels
            .iter()
            .find(|(p, _)| *p == [7, 0, 0])
            .expect("model 0 at x = 7");
        let blue = v
            .voxels
            .iter()
            .find(|(p, _)| *p == [0, 0, 0])
            .expect("model 1 at x = 0");
        assert_ne!(red.1, blue.1);
    }

    #[test]
    fn flipped_model_covers_the_same_box() {
        // A full 4×3×1 model flipped in x occupies exactly the box of the unflipped one.
        let all: Vec<[u8; 4]> = (0..4).flat_map(|x| (0..3).map(move |y| [x, y, 0, 1])).collect();
        let flip_x = "20";
        let f = file(&[
            size([4, 3, 1]),
            xyzi(&all),
            ntrn(0, 1, &[]),
            ngrp(1, &[2, 4]),
            ntrn(2, 3, &[]),
            nshp(3, 0),
            ntrn(4, 5, &[("_r", flip_x)]),
            nshp(5, 0),
        ]);
        let (v, warnings) = voxels(&f);
        assert_eq!(v.size, [4, 1, 3]);
        assert_eq!(v.voxels.len(), 12);
        assert!(
            warnings.iter().any(|w| w.contains("12 voxel(s) overlap")),
            "{warnings:?}"
        );
    }

    #[test]
    fn nested_transforms_compose_root_down() {
        // T0 (t = 0 0 100) → G1 → T2 (rot 90° about z, t = 5 0 0) → G3 → T4 (t = 1 0 0) → S5.
        let rz = "17"; // (x, y) → (−y, x)
        let f = file(&[
            size([1, 1, 1]),
            xyzi(&[[0, 0, 0, 1]]),
            size([1, 1, 1]),
            xyzi(&[[0, 0, 0, 1]]),
            ntrn(0, 1, &[("_t", "0 0 100")]),
            ngrp(1, &[2, 6]),
            ntrn(2, 3, &[("_r", rz), ("_t", "5 0 0")]),
            ngrp(3, &[4]),
            ntrn(4, 5, &[("_t", "1 0 0")]),
            nshp(5, 0),
            ntrn(6, 7, &[]),
            nshp(7, 1),
        ]);
        let (v, _) = voxels(&f);
        // Model 0: translation (1, 0, 0) rotated → (0, 1, 0), + (5, 0, 0) + (0, 0, 100) = (5, 1, 100);
        // its voxel (center ½ about pivot 0) rotates to the corner (−1, 0, 0) → (4, 1, 100).
        // Model 1: (0, 0, 100). Extent (5, 2, 1) → grid size [5, 1, 2].
        assert_eq!(v.size, [5, 1, 2]);
        assert_eq!(positions(&v), vec![[0, 0, 1], [4, 0, 0]]);
    }

    #[test]
    fn hidden_nodes_are_skipped() {
        let f = file(&[
            size([1, 1, 1]),
            xyzi(&[[0, 0, 0, 1]]),
            ntrn(0, 1, &[]),
            ngrp(1, &[2, 4]),
            ntrn(2, 3, &[]),
            nshp(3, 0),
            ntrn_attrs(4, &[("_hidden", "1")], 5, &[("_t", "9 9 9")]),
            nshp(5, 0),
        ]);
        let (v, warnings) = voxels(&f);
        assert_eq!(v.voxels.len(), 1);
        assert!(warnings.iter().any(|w| w.contains("hidden")));
    }

    #[test]
    fn hostile_files_fail_cleanly() {
        let good = file(&[
            size([2, 2, 2]),
            xyzi(&[[0, 0, 0, 1], [1, 1, 1, 2]]),
            ntrn(0, 1, &[]),
            nshp(1, 0),
        ]);
        voxels(&good);
        for cut in 0..good.len() {
            assert!(parse(&good[..cut], Path::new("t.vox")).is_err(), "cut at {cut} parsed");
        }
        // The same cuts with MAIN's children size patched to match: inner chunks are cut.
        for cut in 20..good.len() {
            let mut t = good[..cut].to_vec();
            t[16..20].copy_from_slice(&((cut - 20) as u32).to_le_bytes());
            let _ = parse(&t, Path::new("t.vox"));
        }
        assert!(err(b"VOXX\x96\0\0\0").contains("magic"));
        assert!(err(b"VO").contains("not a .vox"));

        // XYZI count far beyond its chunk.
        let mut c = 1_000_000_000u32.to_le_bytes().to_vec();
        c.extend([0, 0, 0, 1]);
        let e = err(&file(&[size([2, 2, 2]), chunk(b"XYZI", &c, &[])]));
        assert!(e.contains("XYZI") && e.contains("1000000000"), "{e}");

        // A chunk size past the end of the file.
        let mut f = file(&[size([2, 2, 2]), xyzi(&[[0, 0, 0, 1]])]);
        let xyzi_at = f.len() - 8 - 12;
        f[xyzi_at + 4..xyzi_at + 8].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = err(&f);
        assert!(e.contains("XYZI") && e.contains("content bytes"), "{e}");

        // Huge dictionary / children / frame counts.
        let mut c = 0i32.to_le_bytes().to_vec();
        c.extend(u32::MAX.to_le_bytes());
        assert!(err(&file(&[chunk(b"nTRN", &c, &[])])).contains("dictionary"));
        let mut c = 1i32.to_le_bytes().to_vec();
        c.extend(0u32.to_le_bytes());
        c.extend(u32::MAX.to_le_bytes());
        assert!(err(&file(&[chunk(b"nGRP", &c, &[])])).contains("number of children"));

        // Scene graph cycles and other broken graphs.
        let model = [size([1, 1, 1]), xyzi(&[[0, 0, 0, 1]])];
        let cyc = file(&[&model[..], &[ntrn(0, 1, &[]), ngrp(1, &[2]), ntrn(2, 1, &[])]].concat());
        assert!(err(&cyc).contains("cycle"), "{}", err(&cyc));
        let selfref = file(&[&model[..], &[ntrn(0, 0, &[])]].concat());
        assert!(err(&selfref).contains("cycle"));
        let two_parents = file(
            &[
                &model[..],
                &[ntrn(0, 1, &[]), ngrp(1, &[2, 2]), ntrn(2, 3, &[]), nshp(3, 0)],
            ]
            .concat(),
        );
        assert!(err(&two_parents).contains("more than one parent"));
        let dangling = file(&[&model[..], &[ntrn(0, 7, &[])]].concat());
        assert!(err(&dangling).contains("does not exist"));
        let bad_model = file(&[&model[..], &[ntrn(0, 1, &[]), nshp(1, 5)]].concat());
        assert!(err(&bad_model).contains("model 5"));
        let no_root = file(&[&model[..], &[nshp(1, 0)]].concat());
        assert!(err(&no_root).contains("root"));
        let dup = file(&[&model[..], &[ntrn(0, 1, &[]), nshp(1, 0), nshp(1, 0)]].concat());
        assert!(err(&dup).contains("twice"));
        let bad_rot = file(&[&model[..], &[ntrn(0, 1, &[("_r", "0")]), nshp(1, 0)]].concat());
        assert!(err(&bad_rot).contains("rotation"));
        let bad_t = file(&[&model[..], &[ntrn(0, 1, &[("_t", "1 2")]), nshp(1, 0)]].concat());
        assert!(err(&bad_t).contains("translation"));
        // A deep chain: T0 → G1 → T2 → G3 → ... beyond the depth limit.
        let mut deep = model.to_vec();
        for i in 0..600 {
            deep.push(if i % 2 == 0 {
                ntrn(i, i + 1, &[])
            } else {
                ngrp(i, &[i + 1])
            });
        }
        assert!(err(&file(&deep)).contains("deeper"));

        // Nested chunks beyond the depth limit.
        let mut nested = size([1, 1, 1]);
        for _ in 0..40 {
            nested = chunk(b"NEST", &[], &nested);
        }
        assert!(err(&file(&[nested])).contains("deeper"));

        assert!(err(&file(&[xyzi(&[[0, 0, 0, 1]])])).contains("no SIZE"));
        assert!(err(&file(&[size([0, 1, 1])])).contains("outside"));
        assert!(err(&file(&[chunk(b"RGBA", &[0; 100], &[])])).contains("palette"));
        assert!(err(&file(&[chunk(b"SIZE", &[1, 0, 0, 0], &[])])).contains("SIZE"));
        let e = err(b"VOX \x96\0\0\0PACK\0\0\0\0\0\0\0\0");
        assert!(e.contains("MAIN"), "{e}");
    }

    #[test]
    fn mutated_files_never_panic() {
        let good = file(&[
            size([3, 2, 2]),
            xyzi(&[[0, 0, 0, 1], [2, 1, 1, 2]]),
            chunk(b"RGBA", &[7; 1024], &[]),
            ntrn(0, 1, &[]),
            ngrp(1, &[2]),
            ntrn(2, 3, &[("_r", "20"), ("_t", "1 -2 3")]),
            nshp(3, 0),
        ]);
        voxels(&good);
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..20_000 {
            let mut f = good.clone();
            for _ in 0..1 + next() % 4 {
                let at = (next() % f.len() as u64) as usize;
                f[at] = match next() % 4 {
                    0 => 0,
                    1 => 0xff,
                    _ => next() as u8,
                };
            }
            let _ = parse(&f, Path::new("m.vox"));
        }
    }

    #[test]
    fn empty_scenes() {
        for f in [
            file(&[]),
            file(&[size([2, 2, 2]), xyzi(&[])]),
            file(&[size([2, 2, 2]), xyzi(&[[5, 0, 0, 1], [0, 0, 0, 0]])]),
        ] {
            assert!(matches!(parse(&f, Path::new("e.vox")), Err(SceneError::Empty { .. })));
        }
    }

    #[test]
    fn unknown_chunks_are_skipped() {
        let f = file(&[
            chunk(b"ZZZZ", &[1, 2, 3], &[]),
            size([1, 1, 1]),
            chunk(b"MATL", &[9; 40], &[]),
            xyzi(&[[0, 0, 0, 1]]),
        ]);
        assert_eq!(voxels(&f).0.voxels.len(), 1);
    }
}
