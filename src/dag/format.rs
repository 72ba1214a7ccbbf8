//! The `.vwdag` file: little-endian, versioned, sectioned, checksummed.
//!
//! ```text
//! header (32 B)   magic "VWDAG\r\n\x1a" | version u32 | section count u32 | file length u64
//!                 | CRC-32 of the section table u32 | 0 u32
//! section table   per section (32 B): kind u32 | 0 u32 | offset u64 | length u64 | CRC-32 u32 | 0 u32
//! META      (1)   levels u32 | 0 u32 | grid origin 3×f64 | grid scale f64 | Λ u64 | voxels u64
//! SVO_COUNTS(2)   (levels + 1) × u64: SVO nodes per level, leaves last
//! NODES     (3)   per level d = 0..levels: nodes n u64 | children c u64 | masks n×u8 (padded to 8)
//!                 | first n×u32 (padded to 8) | children c×u32 (padded to 8) | offsets c×u64;
//!                 the lowest level has c = 0 (its leaves are implicit in the masks)
//! COLORS    (4)   Λ × u32 packed sRGB8 colors, depth-first pre-order
//! NORMALS   (5)   Λ × u32 packed octahedral normals
//! BUILD     (6)   UTF-8 JSON: how the file was built
//! GEOMETRY  (7)   v2, instead of NODES: header words h u32 | data words w u32 | header | data
//!                 (an [`super::encode`] encoding; decoded and checked on load)
//! COLORS_PALETTE (8), NORMALS_PALETTE (9)
//!                 v2, instead of COLORS / NORMALS: [`super::palette_io`] sections
//! ```
//!
//! Version 2 files write NODES or GEOMETRY and plain or palette attribute sections as the
//! build chose; version 1 files (plain sections only) still load.
//!
//! The loader trusts nothing: lengths and checksums first, then every count against its
//! section before allocating, masks non-empty, children packed canonically and in range,
//! and the stored offsets recomputed from subtree sizes (so the offsets sum inside Λ).
//! Children only point to the next level, so a valid file cannot hold a cycle.

use std::io::Write;

use std::path::{Path, PathBuf};

use glam::DVec3;

use super::{Attributes, Dag, DagLevel};
use crate::voxel::{GridTransform, MAX_LEVELS};

pub const MAGIC: &[u8; 8] = b"VWDAG\r\n\x1a";
/// v2 adds the GEOMETRY and *_PALETTE sections; v1 files still load.
pub const VERSION: u32 = 2;
const HEADER: usize = 32;
const ENTRY: usize = 32;
const MAX_SECTIONS: u32 = 64;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Section {
    Meta = 1,
    SvoCounts = 2,
    Nodes = 3,
    Colors = 4,
    Normals = 5,
    Build = 6,
    /// v2: the geometry in one of the [`super::encode`] encodings (replaces NODES).
    Geometry = 7,
    /// v2: palette-compressed colors ([`super::palette_io`]; replaces COLORS).
    ColorsPalette = 8,
    /// v2: palette-compressed normals (replaces NORMALS).
    NormalsPalette = 9,
    /// v2, optional: Λ × u8 mirror reflectance.
    Reflectance = 10,
    /// v2, optional: palette-compressed reflectance (with palette-compressed files).
    ReflectancePalette = 11,
}

/// Which encodings a file uses (v2). v1 files are `FileEncoding::default()`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FileEncoding {
    /// None: the NODES section (our in-memory layout); Some: a GEOMETRY section.
    pub geometry: Option<super::encode::EncodeOptions>,
    /// Palette-compressed attribute sections.
    pub palette: bool,
}

const ALL: [Section; 11] = [
    Section::Meta,
    Section::SvoCounts,
    Section::Nodes,
    Section::Colors,
    Section::Normals,
    Section::Build,
    Section::Geometry,
    Section::ColorsPalette,
    Section::NormalsPalette,
    Section::Reflectance,
    Section::ReflectancePalette,
];

/// SVO nodes per level (root first, leaf voxels last) of DAG levels whose children are in
/// range: each DAG node counts once per path from the root to it.
fn svo_counts_of(nodes: &[DagLevel]) -> Vec<u64> {
    let mut paths = vec![1u64];
    let mut counts = vec![1u64];
    for (d, l) in nodes.iter().enumerate() {
        let mut next = vec![0u64; nodes.get(d + 1).map_or(0, |n| n.masks.len())];
        let mut total = 0u64;
        for (i, &m) in l.masks.iter().enumerate() {
            let (p, n) = (paths[i], m.count_ones() as usize);
            total = total.saturating_add(p.saturating_mul(n as u64));
            if !next.is_empty() {
                let f = l.first[i] as usize;
                for &c in &l.children[f..f + n] {
                    next[c as usize] = next[c as usize].saturating_add(p);
                }
            }
        }
        counts.push(total);
        paths = next;
    }
    counts
}

/// The sections a file with `enc` holds, in file order.
fn sections_for(enc: FileEncoding, reflectance: bool) -> Vec<Section> {
    let pick = |on: bool, a: Section, b: Section| if on { a } else { b };
    let mut v = vec![
        Section::Meta,
        Section::SvoCounts,
        pick(enc.geometry.is_some(), Section::Geometry, Section::Nodes),
        pick(enc.palette, Section::ColorsPalette, Section::Colors),
        pick(enc.palette, Section::NormalsPalette, Section::Normals),
    ];
    if reflectance {
        v.push(pick(enc.palette, Section::ReflectancePalette, Section::Reflectance));
    }
    v.push(Section::Build);
    v
}

impl Section {
    fn name(self) -> &'static str {
        match self {
            Self::Meta => "META",
            Self::SvoCounts => "SVO_COUNTS",
            Self::Nodes => "NODES",
            Self::Colors => "COLORS",
            Self::Normals => "NORMALS",
            Self::Build => "BUILD",
            Self::Geometry => "GEOMETRY",
            Self::ColorsPalette => "COLORS_PALETTE",
            Self::NormalsPalette => "NORMALS_PALETTE",
            Self::Reflectance => "REFLECTANCE",
            Self::ReflectancePalette => "REFLECTANCE_PALETTE",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {msg}")]
    Corrupt { path: PathBuf, msg: String },
}

/// Section bytes plus the bytes written so far (for 8-byte alignment of arrays).
#[derive(Default)]
struct Out(Vec<u8>);

impl Out {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn pad8(&mut self) {
        while self.0.len() % 8 != 0 {
            self.0.push(0);
        }
    }
}

/// Streams one attribute section's words into the given sink.
pub type AttrStream<'a> = dyn FnMut(Section, &mut dyn FnMut(&[u32])) -> std::io::Result<()> + 'a;

/// Everything of a file but the attribute arrays, which are streamed.
pub struct FileParts<'a> {
    pub levels: u32,
    pub grid: GridTransform,
    pub nodes: &'a [DagLevel],
    pub svo_counts: &'a [u64],
    pub build_info: &'a str,
    pub encoding: FileEncoding,
    /// Write the reflectance attribute.
    pub reflectance: bool,
}

impl FileParts<'_> {
    fn lambda(&self) -> u64 {
        self.nodes.first().and_then(|l| l.sizes.first()).copied().unwrap_or(0)
    }

    fn meta(&self) -> Vec<u8> {
        let mut meta = Out::default();
        meta.u32(self.levels);
        meta.u32(0);
        for v in self.grid.origin.to_array() {
            meta.f64(v);
        }
        meta.f64(self.grid.scale);
        meta.u64(self.lambda());
        meta.u64(self.svo_counts.last().copied().unwrap_or(0));
        meta.0
    }

    fn counts(&self) -> Vec<u8> {
        let mut counts = Out::default();
        self.svo_counts.iter().for_each(|&c| counts.u64(c));
        counts.0
    }

    /// GEOMETRY: header length u32 | words length u32 | header | words.
    fn geometry_bytes(&self, opts: super::encode::EncodeOptions) -> std::io::Result<Vec<u8>> {
        let dag = Dag {
            levels: self.levels,
            grid: self.grid,
            nodes: self.nodes.to_vec(),
            attributes: Attributes::default(),
            svo_counts: self.svo_counts.to_vec(),
            build_info: String::new(),
        };
        let e = super::encode::encode(&dag, opts).map_err(|e| std::io::Error::other(e.to_string()))?;
        let mut out = Out::default();
        out.u32(e.header.len() as u32);
        out.u32(e.words.len() as u32);
        e.header.iter().chain(&e.words).for_each(|&w| out.u32(w));
        Ok(out.0)
    }

    fn node_bytes(&self) -> Vec<u8> {
        let mut nodes = Out::default();
        for l in self.nodes {
            nodes.u64(l.masks.len() as u64);
            nodes.u64(l.children.len() as u64);
            nodes.0.extend_from_slice(&l.masks);
            nodes.pad8();
            l.first.iter().for_each(|&v| nodes.u32(v));
            nodes.pad8();
            l.children.iter().for_each(|&v| nodes.u32(v));
            nodes.pad8();
            l.offsets.iter().for_each(|&v| nodes.u64(v));
        }
        nodes.0
    }
}

/// Bytes of the NODES section per level (for `stats`).
pub fn node_section_bytes(l: &DagLevel) -> u64 {
    16 + l.masks.len().next_multiple_of(8) as u64
        + (4 * l.first.len()).next_multiple_of(8) as u64
        + (4 * l.children.len()).next_multiple_of(8) as u64
        + 8 * l.offsets.len() as u64
}

/// A writer that tracks the CRC and length of the section being written.
struct SectionWriter<'w, W: Write> {
    w: &'w mut W,
    crc: crc32fast::Hasher,
    len: u64,
    err: Option<std::io::Error>,
}

impl<W: Write> SectionWriter<'_, W> {
    fn put(&mut self, b: &[u8]) {
        if self.err.is_none() {
            self.crc.update(b);
            self.len += b.len() as u64;
            if let Err(e) = self.w.write_all(b) {
                self.err = Some(e);
            }
        }
    }
}

/// Writes a complete file: header and table (patched at the end), META, SVO_COUNTS,
/// NODES, COLORS and NORMALS streamed from `attrs(section, sink)`, BUILD.
pub fn write_file<W: Write + std::io::Seek>(
    parts: &FileParts<'_>,
    attrs: &mut AttrStream<'_>,
    w: &mut W,
) -> std::io::Result<()> {
    let order = sections_for(parts.encoding, parts.reflectance);
    let table_len = ENTRY * order.len();
    w.write_all(&vec![0u8; HEADER + table_len])?;
    let mut entries = Vec::new();
    let mut offset = (HEADER + table_len) as u64;
    for &sec in &order {
        let mut sw = SectionWriter {
            w: &mut *w,
            crc: crc32fast::Hasher::new(),
            len: 0,
            err: None,
        };
        match sec {
            Section::Meta => sw.put(&parts.meta()),
            Section::SvoCounts => sw.put(&parts.counts()),
            Section::Nodes => sw.put(&parts.node_bytes()),
            Section::Geometry => sw.put(&parts.geometry_bytes(parts.encoding.geometry.unwrap_or_default())?),
            Section::Reflectance => {
                let mut bytes = Vec::new();
                attrs(sec, &mut |words: &[u32]| {
                    bytes.clear();
                    bytes.extend(words.iter().map(|&v| v as u8));
                    sw.put(&bytes);
                })?;
            }
            Section::ColorsPalette | Section::NormalsPalette | Section::ReflectancePalette => {
                // Algorithm 1 is global: gather the array, compress, write the words.
                let mut all = Vec::new();
                let plain = match sec {
                    Section::ColorsPalette => Section::Colors,
                    Section::NormalsPalette => Section::Normals,
                    _ => Section::Reflectance,
                };
                attrs(plain, &mut |words: &[u32]| all.extend_from_slice(words))?;
                let p = super::palette::compress(&all).map_err(|e| std::io::Error::other(e.to_string()))?;
                drop(all);
                let words = super::palette_io::to_words(&p);
                sw.put(bytemuck::cast_slice(&words));
            }
            Section::Colors | Section::Normals => {
                let mut buf = Vec::new();
                attrs(sec, &mut |words: &[u32]| {
                    buf.clear();
                    buf.extend(words.iter().flat_map(|v| v.to_le_bytes()));
                    sw.put(&buf);
                })?;
            }
            Section::Build => sw.put(parts.build_info.as_bytes()),
        }
        if let Some(e) = sw.err {
            return Err(e);
        }
        let (len, crc) = (sw.len, sw.crc.finalize());
        let pad = len.next_multiple_of(8) - len;
        w.write_all(&[0u8; 8][..pad as usize])?;
        entries.push((sec, offset, len, crc));
        offset += len + pad;
    }
    let mut table = Out::default();
    for (sec, off, len, crc) in entries {
        table.u32(sec as u32);
        table.u32(0);
        table.u64(off);
        table.u64(len);
        table.u32(crc);
        table.u32(0);
    }
    let mut head = Out::default();
    head.0.extend_from_slice(MAGIC);
    head.u32(VERSION);
    head.u32(order.len() as u32);
    head.u64(offset);
    head.u32(crc32fast::hash(&table.0));
    head.u32(0);
    head.0.extend_from_slice(&table.0);
    w.seek(std::io::SeekFrom::Start(0))?;
    w.write_all(&head.0)?;
    w.seek(std::io::SeekFrom::Start(offset))?;
    Ok(())
}

fn parts_of(dag: &Dag, encoding: FileEncoding) -> FileParts<'_> {
    FileParts {
        encoding,
        reflectance: !dag.attributes.reflectance.is_empty(),
        levels: dag.levels,
        grid: dag.grid,
        nodes: &dag.nodes,
        svo_counts: &dag.svo_counts,
        build_info: &dag.build_info,
    }
}

#[allow(clippy::type_complexity)]
fn dag_attrs(dag: &Dag) -> impl FnMut(Section, &mut dyn FnMut(&[u32])) -> std::io::Result<()> + '_ {
    move |sec, sink| {
        if sec == Section::Reflectance {
            for c in dag.attributes.reflectance.chunks(1 << 16) {
                sink(&c.iter().map(|&r| r as u32).collect::<Vec<_>>());
            }
            return Ok(());
        }
        let words = if sec == Section::Colors {
            &dag.attributes.colors
        } else {
            &dag.attributes.normals
        };
        for c in words.chunks(1 << 16) {
            sink(c);
        }
        Ok(())
    }
}

/// Serializes `dag` into the bytes of a .vwdag file (plain sections).
pub fn to_bytes(dag: &Dag) -> Vec<u8> {
    to_bytes_with(dag, FileEncoding::default()).expect("plain sections cannot fail to encode")
}

/// Serializes `dag` with the given encodings (an encoding can fail, e.g. a level too big for
/// 30-bit entropy pointers).
pub fn to_bytes_with(dag: &Dag, encoding: FileEncoding) -> std::io::Result<Vec<u8>> {
    let mut cur = std::io::Cursor::new(Vec::new());
    write_file(&parts_of(dag, encoding), &mut dag_attrs(dag), &mut cur)?;
    Ok(cur.into_inner())
}

/// Writes a file at `path` through a temporary file in the same directory that is renamed
/// into place only when complete.
pub fn save_with(path: &Path, parts: &FileParts<'_>, attrs: &mut AttrStream<'_>) -> Result<(), FormatError> {
    let io = |source| FormatError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = crate::image_io::temp_beside(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(tmp);
    write_file(parts, attrs, &mut w).map_err(io)?;
    let tmp = w.into_inner().map_err(|e| io(e.into_error()))?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// Writes `dag` to `path` (atomically: temporary file, then rename).
pub fn save(dag: &Dag, path: &Path) -> Result<(), FormatError> {
    save_encoded(dag, path, FileEncoding::default())
}

pub fn save_encoded(dag: &Dag, path: &Path, encoding: FileEncoding) -> Result<(), FormatError> {
    save_with(path, &parts_of(dag, encoding), &mut dag_attrs(dag))
}

/// Bounds-checked little-endian reader over one section.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: u64) -> Result<&'a [u8], String> {
        let n = usize::try_from(n).map_err(|_| format!("{}: size {n} is absurd", self.what))?;
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len()).ok_or_else(|| {
            format!(
                "{}: needs {n} more bytes at offset {}, section has {}",
                self.what,
                self.at,
                self.b.len()
            )
        })?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn pad8(&mut self) -> Result<(), String> {
        let pad = (8 - self.at % 8) % 8;
        self.take(pad as u64).map(|_| ())
    }
    /// `count` elements of `size` bytes, checked against what is left before allocating.
    fn array(&mut self, count: u64, size: u64) -> Result<&'a [u8], String> {
        let bytes = count
            .checked_mul(size)
            .ok_or_else(|| format!("{}: count {count} overflows", self.what))?;
        self.take(bytes)
    }
    fn done(&self) -> Result<(), String> {
        if self.at != self.b.len() {
            return Err(format!("{}: {} trailing bytes", self.what, self.b.len() - self.at));
        }
        Ok(())
    }
}

fn u32s(b: &[u8]) -> Vec<u32> {
    b.chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().expect("4")))
        .collect()
}
fn u64s(b: &[u8]) -> Vec<u64> {
    b.chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8")))
        .collect()
}

/// The NODES section: per level counts, masks, first, children, offsets (canonical packing).
fn parse_nodes(b: &[u8], levels: u32) -> Result<Vec<DagLevel>, String> {
    let mut r = Reader {
        b,
        at: 0,
        what: "NODES",
    };
    let mut nodes: Vec<DagLevel> = Vec::with_capacity(levels as usize);
    for d in 0..levels {
        let n = r.u64()?;
        let cc = r.u64()?;
        if d == 0 && n != 1 {
            return Err(format!("NODES: level 0 has {n} nodes (the root level must have 1)"));
        }
        let masks = r.array(n, 1)?.to_vec();
        r.pad8()?;
        let first = u32s(r.array(n, 4)?);
        r.pad8()?;
        let children = u32s(r.array(cc, 4)?);
        r.pad8()?;
        let offsets = u64s(r.array(cc, 8)?);
        let lowest = d + 1 == levels;
        let mut expect = 0u64;
        for (i, (&mk, &f)) in masks.iter().zip(&first).enumerate() {
            if mk == 0 {
                return Err(format!("NODES: level {d} node {i} has an empty childmask"));
            }
            if !lowest {
                if f as u64 != expect {
                    return Err(format!(
                        "NODES: level {d} node {i} children start at {f}, expected {expect}"
                    ));
                }
                expect += mk.count_ones() as u64;
            }
        }
        if expect != cc {
            return Err(format!("NODES: level {d} has {cc} children, its masks need {expect}"));
        }
        nodes.push(DagLevel {
            masks,
            first,
            children,
            offsets,
            sizes: Vec::new(),
        });
    }
    r.done()?;
    Ok(nodes)
}

/// Parses and validates the bytes of a .vwdag file.
pub fn from_bytes(b: &[u8]) -> Result<Dag, String> {
    from_bytes_encoded(b).map(|(d, _)| d)
}

/// [`from_bytes`], also telling which encodings the file used.
pub fn from_bytes_encoded(b: &[u8]) -> Result<(Dag, FileEncoding), String> {
    from_bytes_compressed(b).map(|(d, e, _)| (d, e))
}

/// The compressed sections as they were loaded (validated), so a GPU upload can use them
/// as they are instead of encoding and palette-compressing the decoded DAG again.
#[derive(Clone, Debug, Default)]
pub struct Compressed {
    pub geometry: Option<super::encode::EncodedDag>,
    pub colors: Option<super::palette::PaletteArray>,
    pub normals: Option<super::palette::PaletteArray>,
    pub reflectance: Option<super::palette::PaletteArray>,
}

/// [`from_bytes_encoded`], also keeping the compressed sections.
pub fn from_bytes_compressed(b: &[u8]) -> Result<(Dag, FileEncoding, Compressed), String> {
    from_bytes_releasing(b, &|_| {})
}

/// [`from_bytes_compressed`] that calls `release` with each large section once it has read
/// it (its checksum, then its decoding): [`load`] drops the mapped pages there, so a file's
/// pages and the arrays decoded from them are not all resident at once.
fn from_bytes_releasing(b: &[u8], release: &dyn Fn(&[u8])) -> Result<(Dag, FileEncoding, Compressed), String> {
    let mut compressed = Compressed::default();
    let mut h = Reader {
        b,
        at: 0,
        what: "header",
    };
    if h.take(8).ok() != Some(MAGIC.as_slice()) {
        return Err("not a .vwdag file (bad magic)".into());
    }
    let version = h.u32()?;
    if version == 0 || version > VERSION {
        return Err(format!(
            "unsupported .vwdag version {version} (this build reads versions 1..={VERSION})"
        ));
    }
    let count = h.u32()?;
    if count == 0 || count > MAX_SECTIONS {
        return Err(format!("section count {count} is out of range (1..={MAX_SECTIONS})"));
    }
    let file_len = h.u64()?;
    if file_len != b.len() as u64 {
        return Err(format!(
            "file is {} bytes but its header says {file_len} (truncated or padded)",
            b.len()
        ));
    }
    let table_crc = h.u32()?;
    h.u32()?;
    let mut t = Reader {
        b: h.take(count as u64 * ENTRY as u64)?,
        at: 0,
        what: "section table",
    };
    if crc32fast::hash(t.b) != table_crc {
        return Err("section table checksum mismatch".into());
    }
    let mut found: [Option<&[u8]>; 12] = [None; 12];
    for _ in 0..count {
        let kind = t.u32()?;
        t.u32()?;
        let (offset, length, crc) = (t.u64()?, t.u64()?, t.u32()?);
        t.u32()?;
        let end = offset
            .checked_add(length)
            .filter(|&e| e <= b.len() as u64 && offset >= (HEADER + ENTRY * count as usize) as u64)
            .ok_or_else(|| format!("section {kind} at {offset}+{length} lies outside the file"))?;
        let bytes = &b[offset as usize..end as usize];
        let Some(sec) = ALL
            .iter()
            .find(|s| **s as u32 == kind && (version >= 2 || **s as u32 <= 6))
        else {
            continue; // unknown sections are skipped (forward compatibility)
        };
        if crc32fast::hash(bytes) != crc {
            return Err(format!("section {} checksum mismatch (corrupted)", sec.name()));
        }
        release(bytes);
        if found[kind as usize].replace(bytes).is_some() {
            return Err(format!("section {} appears twice", sec.name()));
        }
    }
    let get = |s: Section| found[s as usize].ok_or_else(|| format!("section {} is missing", s.name()));

    let mut m = Reader {
        b: get(Section::Meta)?,
        at: 0,
        what: "META",
    };
    let levels = m.u32()?;
    m.u32()?;
    if levels == 0 || levels > MAX_LEVELS {
        return Err(format!("META: levels = {levels} (must be 1..={MAX_LEVELS})"));
    }
    let origin = DVec3::new(m.f64()?, m.f64()?, m.f64()?);
    let scale = m.f64()?;
    if !(origin.is_finite() && scale.is_finite() && scale > 0.0) {
        return Err("META: the world→grid transform is not finite and positive".into());
    }
    let lambda = m.u64()?;
    let voxels = m.u64()?;
    m.done()?;

    let mut c = Reader {
        b: get(Section::SvoCounts)?,
        at: 0,
        what: "SVO_COUNTS",
    };
    let svo_counts = u64s(c.array(levels as u64 + 1, 8)?);
    c.done()?;
    if svo_counts.last() != Some(&voxels) {
        return Err("SVO_COUNTS: leaf count differs from META".into());
    }

    let has = |s: Section| found[s as usize].is_some();
    if has(Section::Nodes) == has(Section::Geometry) {
        return Err("exactly one of the sections NODES and GEOMETRY must be present".into());
    }
    let mut encoding = FileEncoding::default();
    let mut nodes: Vec<DagLevel> = if has(Section::Geometry) {
        let g = get(Section::Geometry)?;
        if g.len() < 8 || g.len() % 4 != 0 {
            return Err("GEOMETRY: section is truncated".into());
        }
        let w = u32s(g);
        let (hl, wl) = (w[0] as u64, w[1] as u64);
        if 2 + hl + wl != w.len() as u64 {
            return Err(format!(
                "GEOMETRY: {hl} header + {wl} data words do not fill {} words",
                w.len() - 2
            ));
        }
        let (opts, levels_decoded) = super::encoded_load::decode_levels(&w[2..2 + hl as usize], &w[2 + hl as usize..])?;
        if levels_decoded.len() != levels as usize {
            return Err(format!("GEOMETRY: {} levels, META says {levels}", levels_decoded.len()));
        }
        if levels_decoded[0].masks.len() != 1 {
            return Err("GEOMETRY: the root level must have exactly 1 node".into());
        }
        encoding.geometry = Some(opts);
        compressed.geometry = Some(
            super::encode::EncodedDag::from_parts(w[2..2 + hl as usize].to_vec(), w[2 + hl as usize..].to_vec())
                .map_err(|e| format!("GEOMETRY: {e}"))?,
        );
        levels_decoded
    } else {
        parse_nodes(get(Section::Nodes)?, levels)?
    };
    // Children in range, then subtree sizes bottom-up, checking every stored offset.
    for d in (0..levels as usize).rev() {
        let lowest = d + 1 == levels as usize;
        let sizes: Vec<u64> = if lowest {
            nodes[d].masks.iter().map(|m| 1 + m.count_ones() as u64).collect()
        } else {
            let next = &nodes[d + 1].sizes;
            let l = &nodes[d];
            let mut sizes = Vec::with_capacity(l.masks.len());
            for i in 0..l.masks.len() {
                let f = l.first[i] as usize;
                let mut acc = 1u64;
                for j in f..f + l.masks[i].count_ones() as usize {
                    let child = l.children[j] as usize;
                    let s = *next.get(child).ok_or_else(|| {
                        format!(
                            "NODES: level {d} node {i} points to node {child} of {} at level {}",
                            next.len(),
                            d + 1
                        )
                    })?;
                    if l.offsets[j] != acc {
                        return Err(format!(
                            "NODES: level {d} node {i} child {} has offset {}, the subtree sizes give {acc}",
                            j - f,
                            l.offsets[j]
                        ));
                    }
                    acc = acc.checked_add(s).ok_or("NODES: subtree sizes overflow")?;
                }
                sizes.push(acc);
            }
            sizes
        };
        nodes[d].sizes = sizes;
    }
    if nodes[0].sizes[0] != lambda {
        return Err(format!(
            "META: Λ = {lambda}, the DAG has {} SVO nodes",
            nodes[0].sizes[0]
        ));
    }
    let counted = svo_counts_of(&nodes);
    if counted != svo_counts {
        return Err(format!("SVO_COUNTS: {svo_counts:?} per level, the DAG has {counted:?}"));
    }
    let attr = |s: Section| -> Result<Vec<u32>, String> {
        let b = get(s)?;
        if b.len() as u64 != lambda.checked_mul(4).ok_or("Λ overflows")? {
            return Err(format!("{}: {} bytes for Λ = {lambda} entries", s.name(), b.len()));
        }
        let values = u32s(b);
        release(b);
        Ok(values)
    };
    let pal = |s: Section, what: &str| -> Result<(super::palette::PaletteArray, Vec<u32>), String> {
        let b = get(s)?;
        if b.len() % 4 != 0 {
            return Err(format!("{what}: section length is not whole words"));
        }
        let (arr, values) = super::palette_io::from_words(&u32s(b), what, lambda)?;
        release(b);
        if values.len() as u64 != lambda {
            return Err(format!("{what}: {} entries for Λ = {lambda}", values.len()));
        }
        Ok((arr, values))
    };
    encoding.palette = has(Section::ColorsPalette);
    if has(Section::ColorsPalette) != has(Section::NormalsPalette)
        || has(Section::Colors) == has(Section::ColorsPalette)
        || has(Section::Normals) == has(Section::NormalsPalette)
    {
        return Err("the attribute sections must be COLORS + NORMALS or COLORS_PALETTE + NORMALS_PALETTE".into());
    }
    if has(Section::Reflectance) && has(Section::ReflectancePalette) {
        return Err("REFLECTANCE and REFLECTANCE_PALETTE are exclusive".into());
    }
    let reflectance: Vec<u8> = if has(Section::Reflectance) {
        let b = get(Section::Reflectance)?;
        if b.len() as u64 != lambda {
            return Err(format!("REFLECTANCE: {} bytes for Λ = {lambda} entries", b.len()));
        }
        b.to_vec()
    } else if has(Section::ReflectancePalette) {
        let (arr, v) = pal(Section::ReflectancePalette, "REFLECTANCE_PALETTE")?;
        compressed.reflectance = Some(arr);
        if v.iter().any(|&r| r > 255) {
            return Err("REFLECTANCE_PALETTE: a value exceeds 8 bits".into());
        }
        v.into_iter().map(|r| r as u8).collect()
    } else {
        Vec::new()
    };
    let attributes = if encoding.palette {
        let (ca, colors) = pal(Section::ColorsPalette, "COLORS_PALETTE")?;
        let (na, normals) = pal(Section::NormalsPalette, "NORMALS_PALETTE")?;
        (compressed.colors, compressed.normals) = (Some(ca), Some(na));
        Attributes {
            colors,
            normals,
            reflectance,
        }
    } else {
        Attributes {
            colors: attr(Section::Colors)?,
            normals: attr(Section::Normals)?,
            reflectance,
        }
    };
    let build_info = String::from_utf8(get(Section::Build)?.to_vec()).map_err(|_| "BUILD: not UTF-8")?;
    Ok((
        Dag {
            levels,
            grid: GridTransform { levels, origin, scale },
            nodes,
            attributes,
            svo_counts,
            build_info,
        },
        encoding,
        compressed,
    ))
}

/// Loads and validates a .vwdag file (memory-mapped).
pub fn load(path: &Path) -> Result<Dag, FormatError> {
    let file = std::fs::File::open(path).map_err(|source| FormatError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // SAFETY: the map is read-only and dropped before returning; a concurrent writer could
    // change bytes under us, which the checksums then report as corruption.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|source| FormatError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // Each large section's pages are dropped from the map once read (they are read again
    // from the page cache if needed): mapped pages count as resident, and at L = 13 the file
    // is 6.7 GB beside the 6.7 GB of arrays decoded from it.
    let release = |part: &[u8]| {
        let offset = part.as_ptr() as usize - map.as_ptr() as usize;
        if part.len() >= 1 << 20 {
            // SAFETY: a read-only shared file map: MADV_DONTNEED only drops the pages, which
            // fault in from the file again on the next read.
            let _ = unsafe { map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, offset, part.len()) };
        }
    };
    from_bytes_releasing(&map, &release)
        .map(|(d, _, _)| d)
        .map_err(|msg| FormatError::Corrupt {
            path: path.to_path_buf(),
            msg,
        })
}
