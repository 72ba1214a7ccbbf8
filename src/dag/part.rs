//! The `.vwpart` file: one shard of a sharded build (see [`super::shard`]). It holds what
//! the shard's sub-cube pass left: the local DAG tables at and below the sub-cube roots
//! (masks and child ids; sizes and offsets are recomputed by the merge), the roots with
//! their exact f32 attributes (the levels above are averaged from them), the attribute
//! chunk lengths and the three attribute arrays in the spill's packing.
//!
//! Layout: the magic, then the sections back to back, then the header (JSON), its byte
//! length (u64) and the magic again. The header lists every section's offset, length and
//! CRC-32, so a truncated or altered part is found before anything is merged.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub const MAGIC: &[u8; 8] = b"VWPART01";

/// What a part says about itself.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PartHeader {
    pub shard: u32,
    pub shards: u32,
    /// The shard's sub-cubes: indices [first_cube, end_cube) of the `cubes` the input has.
    pub first_cube: u64,
    pub end_cube: u64,
    pub cubes: u64,
    /// The build section the one-machine build would start from (input, its SHA-256,
    /// levels, sub-levels, attribute bits, version): every part of a set has the same.
    pub info: String,
    pub levels: u32,
    pub sub_levels: u32,
    /// The world→grid transform, as f64 bits (exact).
    pub grid_origin_bits: [u64; 3],
    pub grid_scale_bits: u64,
    pub svo_counts: Vec<u64>,
    pub voxels: u64,
    pub has_reflectance: bool,
    /// Attribute chunks (sub-cubes with voxels) in the shard.
    pub chunks: u64,
    /// Bytes the shard's attribute spill reached (its scratch disk besides the part).
    pub spill_bytes: u64,
    pub sections: Vec<SectionEntry>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SectionEntry {
    pub name: String,
    pub offset: u64,
    pub bytes: u64,
    pub crc32: u32,
}

/// Writes sections one after the other, recording offset, length and CRC of each.
pub struct PartWriter {
    tmp: tempfile::NamedTempFile,
    w: std::io::BufWriter<std::fs::File>,
    at: u64,
    sections: Vec<SectionEntry>,
    path: PathBuf,
}

/// A `Write` that counts and checksums what passes through.
struct Crc<'a> {
    w: &'a mut dyn Write,
    crc: crc32fast::Hasher,
    n: u64,
}

impl Write for Crc<'_> {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let k = self.w.write(b)?;
        self.crc.update(&b[..k]);
        self.n += k as u64;
        Ok(k)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

impl PartWriter {
    /// Starts a part next to `path` (a temporary file, renamed by [`PartWriter::finish`]).
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let tmp = crate::image_io::temp_beside(path)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, tmp.reopen()?);
        w.write_all(MAGIC)?;
        Ok(Self {
            tmp,
            w,
            at: MAGIC.len() as u64,
            sections: Vec::new(),
            path: path.to_path_buf(),
        })
    }

    /// Writes one section through `body`.
    pub fn section(
        &mut self,
        name: &str,
        body: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let mut c = Crc {
            w: &mut self.w,
            crc: crc32fast::Hasher::new(),
            n: 0,
        };
        body(&mut c)?;
        let (n, crc) = (c.n, c.crc.finalize());
        self.sections.push(SectionEntry {
            name: name.into(),
            offset: self.at,
            bytes: n,
            crc32: crc,
        });
        self.at += n;
        Ok(())
    }

    /// Writes the header and trailer, syncs, and renames the part into place.
    pub fn finish(mut self, mut header: PartHeader) -> std::io::Result<()> {
        header.sections = std::mem::take(&mut self.sections);
        let h = serde_json::to_vec(&header).map_err(std::io::Error::other)?;
        self.w.write_all(&h)?;
        self.w.write_all(&(h.len() as u64).to_le_bytes())?;
        self.w.write_all(MAGIC)?;
        let f = self.w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        self.tmp.persist(&self.path).map_err(|e| e.error)?;
        Ok(())
    }
}

/// An opened, checked part.
pub struct Part {
    pub path: PathBuf,
    pub header: PartHeader,
}

fn bad(path: &Path, what: impl std::fmt::Display) -> String {
    format!("{}: {what}", path.display())
}

impl Part {
    /// Reads the header; checks the magic, that every section lies inside the file, and
    /// the CRC of every section (with `check_crc`) or of the small ones (the attribute
    /// arrays are then checked as the merge reads them).
    pub fn open(path: &Path, check_crc: bool) -> Result<Self, String> {
        let mut f = std::fs::File::open(path).map_err(|e| bad(path, format!("cannot open: {e}")))?;
        let len = f.metadata().map_err(|e| bad(path, e))?.len();
        let mut head = [0u8; 8];
        if len < 24 || f.read_exact(&mut head).is_err() || &head != MAGIC {
            return Err(bad(path, "not a vastworld part file (.vwpart)"));
        }
        let mut tail = [0u8; 16];
        f.seek(SeekFrom::Start(len - 16)).map_err(|e| bad(path, e))?;
        f.read_exact(&mut tail).map_err(|e| bad(path, e))?;
        if &tail[8..] != MAGIC {
            return Err(bad(
                path,
                "truncated: the part's trailer is missing (was its shard killed?)",
            ));
        }
        let hlen = u64::from_le_bytes(tail[..8].try_into().unwrap_or_default());
        if hlen > len - 24 || hlen > 1 << 30 {
            return Err(bad(path, format!("corrupt: header length {hlen} in a {len}-byte file")));
        }
        let mut h = vec![0u8; hlen as usize];
        f.seek(SeekFrom::Start(len - 16 - hlen)).map_err(|e| bad(path, e))?;
        f.read_exact(&mut h).map_err(|e| bad(path, e))?;
        let header: PartHeader = serde_json::from_slice(&h).map_err(|e| bad(path, format!("corrupt header: {e}")))?;
        let body_end = len - 16 - hlen;
        for s in &header.sections {
            if s.offset.checked_add(s.bytes).is_none_or(|e| e > body_end) || s.offset < 8 {
                return Err(bad(path, format!("corrupt: section {} lies outside the file", s.name)));
            }
        }
        if header.shard >= header.shards || header.first_cube > header.end_cube || header.end_cube > header.cubes {
            return Err(bad(
                path,
                format!(
                    "corrupt header: shard {}/{}, sub-cubes {}..{} of {}",
                    header.shard, header.shards, header.first_cube, header.end_cube, header.cubes
                ),
            ));
        }
        let part = Self {
            path: path.to_path_buf(),
            header,
        };
        {
            let attrs = ["colors", "normals", "reflectance"];
            for s in part
                .header
                .sections
                .iter()
                .filter(|s| check_crc || !attrs.contains(&s.name.as_str()))
            {
                let mut crc = crc32fast::Hasher::new();
                let mut r = part.reader(&s.name)?;
                let mut buf = vec![0u8; 1 << 20];
                loop {
                    let k = r.read(&mut buf).map_err(|e| bad(path, e))?;
                    if k == 0 {
                        break;
                    }
                    crc.update(&buf[..k]);
                }
                if crc.finalize() != s.crc32 {
                    return Err(bad(path, format!("corrupt: section {} fails its CRC", s.name)));
                }
            }
        }
        Ok(part)
    }

    pub fn section(&self, name: &str) -> Result<&SectionEntry, String> {
        self.header
            .sections
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| bad(&self.path, format!("corrupt: no section {name}")))
    }

    /// A reader of one section's bytes.
    pub fn reader(&self, name: &str) -> Result<std::io::Take<std::io::BufReader<std::fs::File>>, String> {
        let s = self.section(name)?;
        let mut f = std::fs::File::open(&self.path).map_err(|e| bad(&self.path, e))?;
        f.seek(SeekFrom::Start(s.offset)).map_err(|e| bad(&self.path, e))?;
        Ok(std::io::BufReader::with_capacity(1 << 20, f).take(s.bytes))
    }

    /// A whole section in memory (the small ones: tables, roots, chunk lengths).
    pub fn read_section(&self, name: &str) -> Result<Vec<u8>, String> {
        let s = self.section(name)?;
        if s.bytes > 1 << 40 {
            return Err(bad(&self.path, format!("corrupt: section {name} of {} bytes", s.bytes)));
        }
        let mut v = Vec::with_capacity(s.bytes as usize);
        self.reader(name)?.read_to_end(&mut v).map_err(|e| bad(&self.path, e))?;
        Ok(v)
    }
}
