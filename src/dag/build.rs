//! Streaming DAG build: the grid is processed in Morton-ordered sub-cubes of 2^S voxels per
//! side (S = `sub_levels`). Each sub-cube is voxelized and reduced to a small SVO on a
//! worker thread; its nodes are then merged, in Morton order, into per-level hash tables
//! shared by all sub-cubes (so identical subtrees anywhere are one DAG node), and its
//! attributes are emitted in depth-first pre-order. The levels above the sub-cubes are
//! merged last. Peak memory is the DAG, the attribute arrays (Λ entries each) and one batch
//! of sub-cube SVOs; the full SVO is never built.
//!
//! Node ids are assigned in the order nodes are first met (Morton order of sub-cubes,
//! bottom-up within each), so the output is identical for any thread count.

use glam::Vec3;
use rustc_hash::FxHashMap;

use super::attr::{pack_color, pack_normal};
use super::quantize::AttrStats;
use super::{Attributes, Dag, DagLevel};
use crate::voxel::{LeafAttr, LeafSource, Leaves};

/// Options of a build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    /// log2 of the sub-cube side (clamped to L).
    pub sub_levels: u32,
    /// Sub-cubes voxelized in parallel before they are merged (0 = one per thread). Peak
    /// memory grows with it: each sub-cube's SVO is ~40 bytes per voxel while in flight.
    pub batch: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Free-form JSON recorded in the file's build section.
    pub info: String,
    /// Spill the per-sub-cube attribute chunks to temporary files in this directory
    /// instead of memory (bounded-memory builds; see [`Built::save`]).
    pub spill_dir: Option<std::path::PathBuf>,
    /// Disk and memory limits, checked after every batch of sub-cubes.
    pub limits: Limits,
    /// Gather the quantizer's statistics (normals quantized to these bits) while the
    /// attributes stream by, instead of in passes over the finished arrays; the normals
    /// are then stored quantized (a normal's quantization needs nothing global), so the
    /// write pass maps only the colors ([`Built::normals_quantized`]).
    pub stats: Option<u32>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            sub_levels: 8,
            batch: 0,
            progress: false,
            info: "{}".into(),
            spill_dir: None,
            limits: Limits::default(),
            stats: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("the scene produced no voxels")]
    Empty,
    #[error("{0}")]
    Invalid(String),
    #[error("attribute spill file: {0}")]
    Spill(#[from] std::io::Error),
    #[error(transparent)]
    Format(#[from] super::format::FormatError),
    #[error("{0}")]
    Limit(String),
}

/// How a stream stores one word on disk: `bytes` low bytes, the rest restored as `fill`
/// (colors are sRGB8 with an opaque alpha: 3 bytes; reflectance 1 byte). Memory holds
/// whole words.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Packing {
    pub bytes: usize,
    pub fill: u32,
}

impl Packing {
    pub const WORD: Self = Self { bytes: 4, fill: 0 };
    pub const COLOR: Self = Self {
        bytes: 3,
        fill: 0xff00_0000,
    };
    pub const BYTE: Self = Self { bytes: 1, fill: 0 };
    /// The packing of an attribute array in spill and part files.
    pub fn of(kind: AttrKind) -> Self {
        match kind {
            AttrKind::Color => Self::COLOR,
            AttrKind::Normal => Self::WORD,
            AttrKind::Reflectance => Self::BYTE,
        }
    }
    fn encode(self, words: &[u32], out: &mut Vec<u8>) {
        out.clear();
        for w in words {
            out.extend_from_slice(&w.to_le_bytes()[..self.bytes]);
        }
    }
    fn decode(self, bytes: &[u8], out: &mut Vec<u32>) {
        out.clear();
        out.extend(bytes.chunks_exact(self.bytes).map(|c| {
            let mut w = [0u8; 4];
            w[..self.bytes].copy_from_slice(c);
            u32::from_le_bytes(w) | self.fill
        }));
    }
}

/// A sequential stream of u32 words: in memory, spilled to an unnamed temporary file, a
/// range of a file (a shard's part), or several of these one after the other (a merge).
pub(crate) enum Stream {
    Mem(Vec<u32>, usize),
    File(std::io::BufWriter<std::fs::File>, Packing, u64),
    Reading {
        r: std::io::BufReader<std::fs::File>,
        base: u64,
        packing: Packing,
        check: Option<CrcCheck>,
    },
    /// Members in order; `first_chunk[i]`: the first attribute chunk member i holds.
    Chain {
        parts: Vec<Stream>,
        first_chunk: Vec<usize>,
    },
}

impl Stream {
    pub(crate) fn new(spill: Option<&std::path::Path>, packing: Packing) -> std::io::Result<Self> {
        Ok(match spill {
            None => Self::Mem(Vec::new(), 0),
            Some(dir) => {
                let f = tempfile::tempfile_in(dir).map_err(|e| {
                    std::io::Error::new(
                        e.kind(),
                        format!("cannot create a temporary file in {}: {e}", dir.display()),
                    )
                })?;
                Self::File(std::io::BufWriter::with_capacity(1 << 20, f), packing, 0)
            }
        })
    }
    /// Words stored at `base` of `file`, read from the start; `check` verifies their
    /// CRC as the last byte is read.
    pub(crate) fn in_file(
        file: std::fs::File,
        base: u64,
        packing: Packing,
        check: Option<CrcCheck>,
    ) -> std::io::Result<Self> {
        use std::io::Seek;
        let mut r = std::io::BufReader::with_capacity(1 << 20, file);
        r.seek(std::io::SeekFrom::Start(base))?;
        Ok(Self::Reading {
            r,
            base,
            packing,
            check,
        })
    }
    fn push(&mut self, words: &[u32]) -> std::io::Result<()> {
        use std::io::Write;
        match self {
            Self::Mem(v, _) => v.extend_from_slice(words),
            Self::File(w, p, n) => {
                let mut b = Vec::with_capacity(words.len() * p.bytes);
                p.encode(words, &mut b);
                w.write_all(&b)?;
                *n += b.len() as u64;
            }
            _ => return Err(std::io::Error::other("stream is being read")),
        }
        Ok(())
    }
    /// Bytes this stream holds on disk (0 in memory).
    pub(crate) fn disk_bytes(&self) -> u64 {
        match self {
            Self::File(_, _, n) => *n,
            _ => 0,
        }
    }
    /// Copies every word, in order, to `sink` in `packing` (writing a part file; a spilled
    /// stream is already packed so).
    pub(crate) fn copy_to(&mut self, packing: Packing, sink: &mut dyn std::io::Write) -> std::io::Result<()> {
        use std::io::Read;
        self.rewind()?;
        match self {
            Self::Mem(v, _) => {
                let mut b = Vec::new();
                for w in v.chunks(1 << 16) {
                    packing.encode(w, &mut b);
                    sink.write_all(&b)?;
                }
            }
            Self::Reading { r, .. } => {
                std::io::copy(&mut r.by_ref(), sink)?;
            }
            _ => return Err(std::io::Error::other("only a spilled or in-memory stream is copied")),
        }
        Ok(())
    }
    /// Rewinds for reading from the start.
    fn rewind(&mut self) -> std::io::Result<()> {
        use std::io::Seek;
        match std::mem::replace(self, Self::Mem(Vec::new(), 0)) {
            Self::Mem(v, _) => *self = Self::Mem(v, 0),
            Self::File(w, packing, _) => {
                let mut f = w.into_inner().map_err(|e| e.into_error())?;
                f.seek(std::io::SeekFrom::Start(0))?;
                *self = Self::Reading {
                    r: std::io::BufReader::with_capacity(1 << 20, f),
                    base: 0,
                    packing,
                    check: None,
                };
            }
            Self::Reading {
                mut r,
                base,
                packing,
                mut check,
            } => {
                r.seek(std::io::SeekFrom::Start(base))?;
                if let Some(c) = &mut check {
                    c.restart();
                }
                *self = Self::Reading {
                    r,
                    base,
                    packing,
                    check,
                };
            }
            Self::Chain { mut parts, first_chunk } => {
                for p in &mut parts {
                    p.rewind()?;
                }
                *self = Self::Chain { parts, first_chunk };
            }
        }
        Ok(())
    }
    /// Reads the next `n` words (attribute chunk `chunk`), passing them to `sink` in
    /// pieces. A chain reads them from the member that holds the chunk (a chunk never
    /// straddles two parts).
    fn read(&mut self, chunk: usize, n: u64, sink: &mut dyn FnMut(&[u32])) -> std::io::Result<()> {
        use std::io::Read;
        match self {
            Self::Mem(v, at) => {
                let end = *at + n as usize;
                sink(&v[*at..end]);
                *at = end;
            }
            Self::Reading { r, packing, check, .. } => {
                let mut left = n;
                let mut buf = vec![0u8; packing.bytes << 16];
                let mut words = Vec::with_capacity(1 << 16);
                while left > 0 {
                    let k = left.min(1 << 16) as usize;
                    r.read_exact(&mut buf[..k * packing.bytes])?;
                    if let Some(c) = check {
                        c.update(&buf[..k * packing.bytes])?;
                    }
                    packing.decode(&buf[..k * packing.bytes], &mut words);
                    sink(&words);
                    left -= k as u64;
                }
            }
            Self::Chain { parts, first_chunk } => {
                let i = first_chunk.partition_point(|&f| f <= chunk);
                match i.checked_sub(1).and_then(|i| parts.get_mut(i)) {
                    Some(p) => p.read(chunk, n, sink)?,
                    None => return Err(std::io::Error::other(format!("no part holds attribute chunk {chunk}"))),
                }
            }
            Self::File(..) => return Err(std::io::Error::other("stream not rewound")),
        }
        Ok(())
    }
}

/// The CRC of a stream's bytes, checked when the last of `bytes` has been read (a part's
/// attribute section is verified while it is merged, not in a pass of its own).
pub(crate) struct CrcCheck {
    pub(crate) what: String,
    pub(crate) bytes: u64,
    pub(crate) want: u32,
    read: u64,
    crc: crc32fast::Hasher,
}

impl CrcCheck {
    pub(crate) fn new(what: String, bytes: u64, want: u32) -> Self {
        Self {
            what,
            bytes,
            want,
            read: 0,
            crc: crc32fast::Hasher::new(),
        }
    }
    fn restart(&mut self) {
        self.read = 0;
        self.crc = crc32fast::Hasher::new();
    }
    fn update(&mut self, b: &[u8]) -> std::io::Result<()> {
        self.crc.update(b);
        self.read += b.len() as u64;
        if self.read == self.bytes {
            let got = std::mem::take(&mut self.crc).finalize();
            if got != self.want {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("{} fails its CRC", self.what),
                ));
            }
        }
        Ok(())
    }
}

/// The result of a build before its attributes are laid out: the DAG levels, the nodes
/// above the sub-cubes, and the sub-cube attribute chunks in Morton order.
pub struct Built {
    pub levels: u32,
    pub grid: crate::voxel::GridTransform,
    pub nodes: Vec<DagLevel>,
    pub svo_counts: Vec<u64>,
    pub info: String,
    upper: Vec<Vec<UpperNode>>,
    pub(crate) colors: Stream,
    pub(crate) normals: Stream,
    pub(crate) reflectance: Stream,
    /// Some voxel has a reflectance > 0 (the attribute is stored only then).
    pub has_reflectance: bool,
    chunk_lens: Vec<u64>,
    /// The quantizer's statistics, when gathered during the build ([`BuildOptions::stats`]).
    pub stats: Option<AttrStats>,
    /// The normal arrays are already quantized to these bits (the pre-order walk quantizes
    /// the nodes above the sub-cubes likewise).
    pub normals_quantized: Option<u32>,
}

/// One of the attribute arrays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttrKind {
    Color,
    Normal,
    Reflectance,
}

/// 8-bit reflectance (kept in a u32 word while streaming).
pub fn pack_reflectance(r: f32) -> u32 {
    (r.clamp(0.0, 1.0) * 255.0).round() as u32
}

fn pack(kind: AttrKind, a: &Attr) -> u32 {
    match kind {
        AttrKind::Color => pack_color(a.color),
        AttrKind::Normal => pack_normal(a.normal),
        AttrKind::Reflectance => pack_reflectance(a.reflectance),
    }
}

impl Built {
    /// Streams the pre-order array of one attribute: upper nodes interleaved with the
    /// sub-cube chunks, which the walk meets in the order they were written.
    pub fn preorder(&mut self, kind: AttrKind, sink: &mut dyn FnMut(&[u32])) -> std::io::Result<()> {
        #[allow(clippy::too_many_arguments)]
        fn walk(
            upper: &[Vec<UpperNode>],
            lens: &[u64],
            stream: &mut Stream,
            kind: AttrKind,
            nq: Option<u32>,
            u: usize,
            i: usize,
            sink: &mut dyn FnMut(&[u32]),
        ) -> std::io::Result<()> {
            let n = upper[u][i];
            if u + 1 == upper.len() {
                return stream.read(n.chunk, lens[n.chunk], sink);
            }
            let word = match (kind, nq) {
                (AttrKind::Normal, Some(bits)) => super::quantize::quantize_normal(pack(kind, &n.attr), bits),
                _ => pack(kind, &n.attr),
            };
            sink(&[word]);
            for j in n.first as usize..n.first as usize + n.mask.count_ones() as usize {
                walk(upper, lens, stream, kind, nq, u + 1, j, sink)?;
            }
            Ok(())
        }
        let stream = match kind {
            AttrKind::Color => &mut self.colors,
            AttrKind::Normal => &mut self.normals,
            AttrKind::Reflectance => &mut self.reflectance,
        };
        stream.rewind()?;
        let nq = self.normals_quantized;
        walk(&self.upper, &self.chunk_lens, stream, kind, nq, 0, 0, sink)
    }

    /// Bytes of the attribute spill on disk (0 for an in-memory build).
    pub fn spill_bytes(&self) -> u64 {
        spill_bytes(&self.colors, &self.normals, &self.reflectance)
    }

    fn lambda(&self) -> u64 {
        self.nodes[0].sizes[0]
    }

    /// The in-memory DAG.
    pub fn into_dag(mut self) -> Result<Dag, BuildError> {
        let total = self.lambda() as usize;
        let mut attributes = Attributes {
            colors: Vec::with_capacity(total),
            normals: Vec::with_capacity(total),
            reflectance: Vec::new(),
        };
        self.preorder(AttrKind::Color, &mut |w| attributes.colors.extend_from_slice(w))?;
        self.preorder(AttrKind::Normal, &mut |w| attributes.normals.extend_from_slice(w))?;
        if self.has_reflectance {
            attributes.reflectance.reserve(total);
            self.preorder(AttrKind::Reflectance, &mut |w| {
                attributes.reflectance.extend(w.iter().map(|&v| v as u8))
            })?;
        }
        if attributes.colors.len() != total || attributes.normals.len() != total {
            return Err(BuildError::Invalid(format!(
                "internal: {} attributes for {total} SVO nodes",
                attributes.colors.len()
            )));
        }
        Ok(Dag {
            levels: self.levels,
            grid: self.grid,
            nodes: self.nodes,
            attributes,
            svo_counts: self.svo_counts,
            build_info: self.info,
        })
    }

    /// Writes the .vwdag file directly, streaming the attributes: the attribute arrays are
    /// never held in memory (with `spill_dir` they go disk → disk).
    pub fn save(self, path: &std::path::Path) -> Result<(), BuildError> {
        self.save_mapped(path, &|c| c, &|n| n, Default::default())
    }

    /// [`Built::save`] with every color and normal passed through a map (quantization).
    pub fn save_mapped(
        mut self,
        path: &std::path::Path,
        color: &(dyn Fn(u32) -> u32 + Sync),
        normal: &(dyn Fn(u32) -> u32 + Sync),
        encoding: super::format::FileEncoding,
    ) -> Result<(), BuildError> {
        use super::format::{FileParts, Section, save_with};
        let (nodes, counts, info) = (
            std::mem::take(&mut self.nodes),
            std::mem::take(&mut self.svo_counts),
            std::mem::take(&mut self.info),
        );
        let parts = FileParts {
            levels: self.levels,
            grid: self.grid,
            nodes: &nodes,
            svo_counts: &counts,
            build_info: &info,
            encoding,
            reflectance: self.has_reflectance,
        };
        let mut mapped = Vec::new();
        let same = |v: u32| v;
        save_with(path, &parts, &mut |sec, sink| {
            let (kind, f): (AttrKind, &(dyn Fn(u32) -> u32 + Sync)) = match sec {
                Section::Normals => (AttrKind::Normal, normal),
                Section::Reflectance => (AttrKind::Reflectance, &same),
                _ => (AttrKind::Color, color),
            };
            self.preorder(kind, &mut |w| {
                // The map (quantization) is the costly part of writing: on every core.
                use rayon::prelude::*;
                w.par_iter()
                    .with_min_len(4096)
                    .map(|&v| f(v))
                    .collect_into_vec(&mut mapped);
                sink(&mapped);
            })
        })?;
        Ok(())
    }
}

/// Per-level hash-consing table of DAG nodes.
#[derive(Default)]
pub(crate) struct Table {
    pub(crate) level: DagLevel,
    map: FxHashMap<(u8, [u32; 8]), u32>,
}

impl Table {
    /// Returns the id of the node with `mask` and `children` (ids at the next level, whose
    /// subtree sizes are `child_sizes`), inserting it if new.
    pub(crate) fn intern(
        &mut self,
        mask: u8,
        children: &[u32],
        child_sizes: impl Fn(u32) -> u64,
        leaf_level: bool,
    ) -> u32 {
        let mut key = [0u32; 8];
        key[..children.len()].copy_from_slice(children);
        if let Some(&id) = self.map.get(&(mask, key)) {
            return id;
        }
        let l = &mut self.level;
        let id = l.masks.len() as u32;
        l.masks.push(mask);
        l.first.push(l.children.len() as u32);
        let size = if leaf_level {
            1 + mask.count_ones() as u64
        } else {
            let mut off = 1u64;
            for &c in children {
                l.children.push(c);
                l.offsets.push(off);
                off += child_sizes(c);
            }
            off
        };
        l.sizes.push(size);
        self.map.insert((mask, key), id);
        id
    }
}

/// Attributes during the build: linear color and (unnormalized) normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Attr {
    pub(crate) color: Vec3,
    pub(crate) normal: Vec3,
    pub(crate) reflectance: f32,
}

impl From<LeafAttr> for Attr {
    fn from(a: LeafAttr) -> Self {
        Self {
            color: a.color,
            normal: a.normal,
            reflectance: a.reflectance,
        }
    }
}

/// Level-of-detail attribute: the mean of the children's colors (linear RGB) and the
/// renormalized mean of their normals.
fn average(children: &[Attr]) -> Attr {
    let n = children.len() as f32;
    let color = children.iter().map(|a| a.color).sum::<Vec3>() / n;
    let normal = children.iter().map(|a| a.normal).sum::<Vec3>();
    Attr {
        color,
        reflectance: children.iter().map(|a| a.reflectance).sum::<f32>() / n,
        normal: normal.normalize_or(children[0].normal),
    }
}

/// One level of a sub-cube SVO: node codes (ascending), masks, first child, attributes.
#[derive(Default)]
struct LocalLevel {
    codes: Vec<u64>,
    masks: Vec<u8>,
    first: Vec<u32>,
    attrs: Vec<Attr>,
}

/// The SVO of one sub-cube: `levels[0]` is its root, `levels[S]` the leaves.
struct LocalSvo {
    levels: Vec<LocalLevel>,
}

fn local_svo(leaves: Leaves, sub_levels: u32) -> Option<LocalSvo> {
    if leaves.codes.is_empty() {
        return None;
    }
    let s = sub_levels as usize;
    let mut levels: Vec<LocalLevel> = (0..=s).map(|_| LocalLevel::default()).collect();
    levels[s].codes = leaves.codes;
    levels[s].attrs = leaves.attrs.into_iter().map(Attr::from).collect();
    for d in (0..s).rev() {
        let (upper, lower) = levels.split_at_mut(d + 1);
        let (up, low) = (&mut upper[d], &lower[0]);
        let mut i = 0;
        while i < low.codes.len() {
            let parent = low.codes[i] >> 3;
            let start = i;
            let mut mask = 0u8;
            while i < low.codes.len() && low.codes[i] >> 3 == parent {
                mask |= 1 << (low.codes[i] & 7);
                i += 1;
            }
            up.codes.push(parent);
            up.masks.push(mask);
            up.first.push(start as u32);
            up.attrs.push(average(&low.attrs[start..i]));
        }
    }
    Some(LocalSvo { levels })
}

/// Appends the pre-order attributes of the subtree at (`d`, `i`) of `svo`.
fn emit_preorder(svo: &LocalSvo, d: usize, i: usize, out: &mut Attributes) {
    let l = &svo.levels[d];
    let a = l.attrs[i];
    out.colors.push(pack_color(a.color));
    out.normals.push(pack_normal(a.normal));
    out.reflectance.push(pack_reflectance(a.reflectance) as u8);
    if d + 1 == svo.levels.len() {
        return;
    }
    let first = l.first[i] as usize;
    for j in first..first + l.masks[i].count_ones() as usize {
        emit_preorder(svo, d + 1, j, out);
    }
}

/// A node above the sub-cubes (or a sub-cube root), for the final pre-order pass.
#[derive(Clone, Copy)]
pub(crate) struct UpperNode {
    pub(crate) code: u64,
    pub(crate) mask: u8,
    pub(crate) first: u32,
    pub(crate) id: u32,
    pub(crate) attr: Attr,
    /// For sub-cube roots: index of its attribute chunk.
    pub(crate) chunk: usize,
}

/// Builds the DAG of everything `source` yields.
pub fn build(
    source: &dyn LeafSource,
    grid: crate::voxel::GridTransform,
    opts: &BuildOptions,
) -> Result<Dag, BuildError> {
    build_parts(source, grid, opts)?.into_dag()
}

/// Builds the DAG levels and attribute chunks; lay them out with [`Built::into_dag`] or
/// stream them to a file with [`Built::save`].
pub fn build_parts(
    source: &dyn LeafSource,
    grid: crate::voxel::GridTransform,
    opts: &BuildOptions,
) -> Result<Built, BuildError> {
    let s = opts.sub_levels.clamp(1, source.levels());
    build_parts_of(source, &source.cubes(s), grid, opts)
}

/// [`build_parts`] over `cubes`, the sub-cubes `source.cubes` lists (computed once by a
/// caller that also estimates from them).
pub fn build_parts_of(
    source: &dyn LeafSource,
    cubes: &[(u64, Vec<usize>)],
    grid: crate::voxel::GridTransform,
    opts: &BuildOptions,
) -> Result<Built, BuildError> {
    let swept = sweep(source, cubes, opts)?;
    if swept.roots.is_empty() {
        return Err(BuildError::Empty);
    }
    Ok(swept.finish(grid, opts.info.clone()))
}

/// What the sub-cube pass leaves: the tables of the levels at and below the sub-cube
/// roots, the roots in Morton order, and their attribute chunks. A one-machine build sweeps
/// every sub-cube; a shard sweeps a contiguous range of them (see [`super::shard`]).
pub(crate) struct Swept {
    pub(crate) levels: u32,
    /// Global level of the sub-cube roots.
    pub(crate) g0: usize,
    pub(crate) tables: Vec<Table>,
    pub(crate) svo_counts: Vec<u64>,
    pub(crate) voxels: u64,
    pub(crate) roots: Vec<UpperNode>,
    pub(crate) colors: Stream,
    pub(crate) normals: Stream,
    pub(crate) reflectance: Stream,
    pub(crate) has_reflectance: bool,
    pub(crate) chunk_lens: Vec<u64>,
    pub(crate) stats: Option<AttrStats>,
}

/// Voxelizes `cubes` (ascending Morton codes of sub-cubes, as `source.cubes` lists them)
/// and merges them, in order, into fresh tables.
pub(crate) fn sweep(
    source: &dyn LeafSource,
    cubes: &[(u64, Vec<usize>)],
    opts: &BuildOptions,
) -> Result<Swept, BuildError> {
    use rayon::prelude::*;

    let levels = source.levels();
    let s = opts.sub_levels.clamp(1, levels);
    let g0 = (levels - s) as usize; // global level of sub-cube roots
    let mut tables: Vec<Table> = (0..levels).map(|_| Table::default()).collect();
    let mut svo_counts = vec![0u64; levels as usize + 1];
    let mut progress = Progress::new(opts.progress, cubes.len() as u64);
    let mut voxels = 0u64;

    let mut roots: Vec<UpperNode> = Vec::new();
    let spill = opts.spill_dir.as_deref();
    let mut colors = Stream::new(spill, Packing::of(AttrKind::Color))?;
    let mut normals = Stream::new(spill, Packing::of(AttrKind::Normal))?;
    let mut reflectance = Stream::new(spill, Packing::of(AttrKind::Reflectance))?;
    let mut has_reflectance = false;
    let mut chunk_lens: Vec<u64> = Vec::new();
    let mut stats = opts.stats.map(AttrStats::new);
    let batch_size = if opts.batch == 0 {
        rayon::current_num_threads()
    } else {
        opts.batch
    };
    for batch in cubes.chunks(batch_size.max(1)) {
        let svos: Vec<Option<LocalSvo>> = batch
            .par_iter()
            .map(|(cube, items)| local_svo(source.leaves(*cube, s, items), s))
            .collect();
        for ((cube, _), svo) in batch.iter().zip(svos) {
            let Some(svo) = svo else { continue };
            // Merge bottom-up into the shared tables.
            let mut ids: Vec<u32> = Vec::new();
            for d in (0..s as usize).rev() {
                let l = &svo.levels[d];
                let g = g0 + d;
                let leaf_level = g + 1 == levels as usize;
                let (lower_tables, this) = tables.split_at_mut(g + 1);
                let table = &mut lower_tables[g];
                let next_sizes = this.first().map(|t| &t.level.sizes);
                let mut new_ids = Vec::with_capacity(l.masks.len());
                for i in 0..l.masks.len() {
                    let n = l.masks[i].count_ones() as usize;
                    let first = l.first[i] as usize;
                    let children: &[u32] = if leaf_level { &[] } else { &ids[first..first + n] };
                    let sizes = |c: u32| next_sizes.map_or(1, |s| s[c as usize]);
                    new_ids.push(table.intern(l.masks[i], children, sizes, leaf_level));
                }
                ids = new_ids;
            }
            for (d, l) in svo.levels.iter().enumerate() {
                svo_counts[g0 + d] += l.codes.len() as u64;
            }
            voxels += svo.levels[s as usize].codes.len() as u64;
            let mut chunk = Attributes::default();
            emit_preorder(&svo, 0, 0, &mut chunk);
            if let Some(st) = &mut stats {
                st.add(&chunk.colors, &chunk.normals);
                for n in &mut chunk.normals {
                    *n = st.quantized_normal(*n);
                }
            }
            roots.push(UpperNode {
                code: *cube,
                mask: 0,
                first: 0,
                id: ids[0],
                attr: svo.levels[0].attrs[0],
                chunk: chunk_lens.len(),
            });
            chunk_lens.push(chunk.colors.len() as u64);
            colors.push(&chunk.colors)?;
            normals.push(&chunk.normals)?;
            has_reflectance |= chunk.reflectance.iter().any(|&r| r > 0);
            let words: Vec<u32> = chunk.reflectance.iter().map(|&r| r as u32).collect();
            reflectance.push(&words)?;
        }
        progress.step(batch.len() as u64, voxels);
        opts.limits.check(spill_bytes(&colors, &normals, &reflectance))?;
    }
    progress.finish();
    Ok(Swept {
        levels,
        g0,
        tables,
        svo_counts,
        voxels,
        roots,
        colors,
        normals,
        reflectance,
        has_reflectance,
        chunk_lens,
        stats,
    })
}

/// Bytes the three attribute streams hold on disk.
pub(crate) fn spill_bytes(colors: &Stream, normals: &Stream, reflectance: &Stream) -> u64 {
    colors.disk_bytes() + normals.disk_bytes() + reflectance.disk_bytes()
}

impl Swept {
    /// Builds the levels above the sub-cubes from the roots (grouped by parent code, merged
    /// into the tables) and hands everything over for the pre-order layout.
    pub(crate) fn finish(mut self, grid: crate::voxel::GridTransform, info: String) -> Built {
        let g0 = self.g0;
        let mut upper: Vec<Vec<UpperNode>> = vec![Vec::new(); g0 + 1];
        upper[g0] = std::mem::take(&mut self.roots);
        for u in (0..g0).rev() {
            let low = &upper[u + 1];
            let mut up: Vec<UpperNode> = Vec::new();
            let mut i = 0;
            while i < low.len() {
                let parent = low[i].code >> 3;
                let start = i;
                let mut mask = 0u8;
                while i < low.len() && low[i].code >> 3 == parent {
                    mask |= 1 << (low[i].code & 7);
                    i += 1;
                }
                let children: Vec<u32> = low[start..i].iter().map(|n| n.id).collect();
                let attrs: Vec<Attr> = low[start..i].iter().map(|n| n.attr).collect();
                let (lower_tables, this) = self.tables.split_at_mut(u + 1);
                let next_sizes = &this[0].level.sizes;
                let id = lower_tables[u].intern(mask, &children, |c| next_sizes[c as usize], false);
                up.push(UpperNode {
                    code: parent,
                    mask,
                    first: start as u32,
                    id,
                    attr: average(&attrs),
                    chunk: usize::MAX,
                });
            }
            self.svo_counts[u] += up.len() as u64;
            if let Some(st) = &mut self.stats {
                for n in &up {
                    st.add(&[pack_color(n.attr.color)], &[pack_normal(n.attr.normal)]);
                }
            }
            upper[u] = up;
        }
        Built {
            levels: self.levels,
            grid,
            nodes: self.tables.into_iter().map(|t| t.level).collect(),
            svo_counts: self.svo_counts,
            info,
            upper,
            colors: self.colors,
            normals: self.normals,
            reflectance: self.reflectance,
            has_reflectance: self.has_reflectance,
            chunk_lens: self.chunk_lens,
            normals_quantized: self.stats.as_ref().map(|s| s.normal_bits),
            stats: self.stats,
        }
    }
}

/// Resource limits of a build, checked while it runs (the estimate before it starts is
/// the command's: [`super::shard::estimate`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Limits {
    /// Bytes of scratch disk (the attribute spill) the build may use.
    pub max_disk: Option<u64>,
    /// Bytes of resident memory the process may reach.
    pub max_memory: Option<u64>,
}

impl Limits {
    pub(crate) fn check(&self, spill_bytes: u64) -> Result<(), BuildError> {
        let gb = |b: u64| b as f64 / 1e9;
        if let Some(max) = self.max_disk
            && spill_bytes > max
        {
            return Err(BuildError::Limit(format!(
                "the attribute spill reached {:.2} GB, over --max-disk-gb {:.2}",
                gb(spill_bytes),
                gb(max)
            )));
        }
        if let (Some(max), Some(rss)) = (self.max_memory, current_rss())
            && rss > max
        {
            return Err(BuildError::Limit(format!(
                "resident memory reached {:.2} GB, over --max-memory-gb {:.2}",
                gb(rss),
                gb(max)
            )));
        }
        Ok(())
    }
}

/// The process's resident set size now (Linux; None elsewhere).
pub fn current_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// Progress of the sub-cube pass: a bar on a terminal, a plain line every 10 % otherwise
/// (a Slurm job's log).
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    plain: bool,
    total: u64,
    done: u64,
    next_line: u64,
    started: std::time::Instant,
}

impl Progress {
    fn new(on: bool, total: u64) -> Self {
        use std::io::IsTerminal;
        let plain = on && !std::io::stderr().is_terminal();
        Self {
            bar: if on && !plain { progress_bar(true, total) } else { None },
            plain,
            total,
            done: 0,
            next_line: 0,
            started: std::time::Instant::now(),
        }
    }
    fn step(&mut self, n: u64, voxels: u64) {
        self.done += n;
        let secs = self.started.elapsed().as_secs_f64().max(1e-9);
        let msg = format!(
            "{:.2} M voxels, {:.2} M voxels/s",
            voxels as f64 / 1e6,
            voxels as f64 / secs / 1e6
        );
        if let Some(b) = &self.bar {
            b.inc(n);
            b.set_message(msg);
        } else if self.plain && self.done >= self.next_line {
            eprintln!(
                "voxelize + merge: {}/{} sub-cubes ({:.0} %), {msg}, {secs:.1} s",
                self.done,
                self.total,
                100.0 * self.done as f64 / self.total.max(1) as f64
            );
            self.next_line = self.done + self.total.div_ceil(10).max(1);
        }
    }
    fn finish(self) {
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
    }
}

fn progress_bar(on: bool, cubes: u64) -> Option<indicatif::ProgressBar> {
    if !on {
        return None;
    }
    let b = indicatif::ProgressBar::new(cubes);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "voxelize + merge [{bar:30}] {pos}/{len} sub-cubes  {msg}  elapsed {elapsed}  ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    Some(b)
}
