//! The `.vwcity` file: a prepared city, little endian.
//!
//! ```text
//! header  magic b"VWCITY\0\0", version u32 (= 1), payload length u64, CRC32 of payload u32
//! payload origin 3×f64
//!         building count u32, then per building:
//!           name (u32 byte length, UTF-8), bbox_min 3×f32, bbox_max 3×f32,
//!           ring count u32, per ring: point count u32, points 2×f32 (x, z),
//!           mesh
//!         context mesh
//! mesh    vertex count u32, vertices 9×f32 (position, normal, color),
//!         index count u32, indices u32 (whole triangles, each < vertex count)
//! ```
//! Every count is checked against the bytes that remain before anything is allocated.

use std::io::Write;
use std::path::Path;

use super::{Building, City, CityError, Footprint};
use crate::mesh::{Mesh, Vertex};

pub const MAGIC: &[u8; 8] = b"VWCITY\0\0";
pub const VERSION: u32 = 1;
const HEADER_LEN: usize = 8 + 4 + 8 + 4;
/// Longest building name accepted (bytes).
const MAX_NAME: usize = 1 << 20;

/// Encodes a city.
pub fn to_bytes(city: &City) -> Vec<u8> {
    let mut p = Vec::new();
    for c in city.origin {
        p.extend_from_slice(&c.to_le_bytes());
    }
    put_u32(&mut p, city.buildings.len());
    for b in &city.buildings {
        put_u32(&mut p, b.name.len());
        p.extend_from_slice(b.name.as_bytes());
        for c in b.bbox_min.iter().chain(&b.bbox_max) {
            p.extend_from_slice(&c.to_le_bytes());
        }
        put_u32(&mut p, b.footprint.rings.len());
        for r in &b.footprint.rings {
            put_u32(&mut p, r.len());
            for c in r.iter().flatten() {
                p.extend_from_slice(&c.to_le_bytes());
            }
        }
        put_mesh(&mut p, &b.mesh);
    }
    put_mesh(&mut p, &city.context);
    let mut out = Vec::with_capacity(HEADER_LEN + p.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(p.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&p).to_le_bytes());
    out.extend_from_slice(&p);
    out
}

fn put_u32(p: &mut Vec<u8>, n: usize) {
    p.extend_from_slice(&(n as u32).to_le_bytes());
}

fn put_mesh(p: &mut Vec<u8>, m: &Mesh) {
    put_u32(p, m.vertices.len());
    for v in &m.vertices {
        for c in v.position.iter().chain(&v.normal).chain(&v.color) {
            p.extend_from_slice(&c.to_le_bytes());
        }
    }
    put_u32(p, m.indices.len());
    for i in &m.indices {
        p.extend_from_slice(&i.to_le_bytes());
    }
}

/// Writes `city` to `path` atomically (a temporary file in the same directory, renamed).
pub fn save(city: &City, path: &Path) -> Result<(), CityError> {
    let io = |source| CityError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = crate::image_io::temp_beside(path).map_err(io)?;
    tmp.write_all(&to_bytes(city)).map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

pub fn load(path: &Path) -> Result<City, CityError> {
    let bytes = std::fs::read(path).map_err(|source| CityError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    from_bytes(&bytes, path)
}

/// Decodes and validates a `.vwcity` file held in memory (`path` names it in errors).
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<City, CityError> {
    decode(bytes).map_err(|msg| CityError::File {
        path: path.to_path_buf(),
        msg,
    })
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let left = self.b.len() - self.at;
        if n > left {
            return Err(format!(
                "truncated: {what} needs {n} bytes, {left} remain at offset {}",
                self.at
            ));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap_or_default()))
    }
    fn f32(&mut self, what: &str) -> Result<f32, String> {
        let v = f32::from_le_bytes(self.take(4, what)?.try_into().unwrap_or_default());
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{what} is not finite"))
        }
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        let v = f64::from_le_bytes(self.take(8, what)?.try_into().unwrap_or_default());
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{what} is not finite"))
        }
    }
    /// A count of elements of `size` bytes each that must fit in the remaining bytes.
    fn count(&mut self, size: usize, what: &str) -> Result<usize, String> {
        let n = self.u32(what)? as usize;
        let left = self.b.len() - self.at;
        if n.saturating_mul(size) > left {
            return Err(format!(
                "{what} = {n} needs {} bytes but only {left} remain",
                n.saturating_mul(size)
            ));
        }
        Ok(n)
    }
    fn vec3(&mut self, what: &str) -> Result<[f32; 3], String> {
        Ok([self.f32(what)?, self.f32(what)?, self.f32(what)?])
    }
    fn mesh(&mut self, what: &str) -> Result<Mesh, String> {
        let nv = self.count(36, &format!("{what}: vertex count"))?;
        let mut vertices = Vec::with_capacity(nv);
        for k in 0..nv {
            let w = format!("{what}: vertex {k}");
            vertices.push(Vertex {
                position: self.vec3(&w)?,
                normal: self.vec3(&w)?,
                color: self.vec3(&w)?,
            });
        }
        let ni = self.count(4, &format!("{what}: index count"))?;
        if ni % 3 != 0 {
            return Err(format!("{what}: {ni} indices do not form whole triangles"));
        }
        let mut indices = Vec::with_capacity(ni);
        for k in 0..ni {
            let i = self.u32(what)?;
            if i as usize >= nv {
                return Err(format!("{what}: index {k} = {i} is out of range ({nv} vertices)"));
            }
            indices.push(i);
        }
        Ok(Mesh { vertices, indices })
    }
}

fn decode(bytes: &[u8]) -> Result<City, String> {
    let mut r = Reader { b: bytes, at: 0 };
    if r.take(8, "magic")? != MAGIC {
        return Err("not a .vwcity file (bad magic)".into());
    }
    let version = r.u32("version")?;
    if version > VERSION {
        return Err(format!(
            "file version {version} is newer than the supported version {VERSION}; update vastworld"
        ));
    }
    if version != VERSION {
        return Err(format!("unsupported file version {version} (expected {VERSION})"));
    }
    let len = u64::from_le_bytes(r.take(8, "payload length")?.try_into().unwrap_or_default());
    let crc = r.u32("checksum")?;
    let left = (bytes.len() - r.at) as u64;
    if len != left {
        return Err(format!("payload length {len} does not match the {left} bytes present"));
    }
    let actual = crc32fast::hash(&bytes[r.at..]);
    if actual != crc {
        return Err(format!(
            "checksum mismatch (stored {crc:08x}, computed {actual:08x}): the file is corrupt"
        ));
    }
    let origin = [r.f64("origin")?, r.f64("origin")?, r.f64("origin")?];
    // A building takes at least 4 + 24 + 4 + 8 bytes.
    let nb = r.count(40, "building count")?;
    let mut buildings = Vec::with_capacity(nb);
    for k in 0..nb {
        let name_len = r.count(1, &format!("building {k}: name length"))?;
        if name_len > MAX_NAME {
            return Err(format!("building {k}: name of {name_len} bytes is too long"));
        }
        let name = std::str::from_utf8(r.take(name_len, "name")?)
            .map_err(|_| format!("building {k}: name is not UTF-8"))?
            .to_string();
        let what = format!("building {k} ({name})");
        let bbox_min = r.vec3(&format!("{what}: bbox"))?;
        let bbox_max = r.vec3(&format!("{what}: bbox"))?;
        if (0..3).any(|i| bbox_min[i] > bbox_max[i]) {
            return Err(format!("{what}: bbox min {bbox_min:?} exceeds max {bbox_max:?}"));
        }
        let nr = r.count(4, &format!("{what}: ring count"))?;
        let mut rings = Vec::with_capacity(nr);
        for ri in 0..nr {
            let np = r.count(8, &format!("{what}: ring {ri} point count"))?;
            if np < 3 {
                return Err(format!("{what}: footprint ring {ri} has {np} points (need ≥ 3)"));
            }
            let mut ring = Vec::with_capacity(np);
            for _ in 0..np {
                ring.push([r.f32(&what)?, r.f32(&what)?]);
            }
            rings.push(ring);
        }
        let mesh = r.mesh(&what)?;
        buildings.push(Building {
            name,
            mesh,
            bbox_min,
            bbox_max,
            footprint: Footprint { rings },
        });
    }
    let context = r.mesh("context mesh")?;
    if r.at != bytes.len() {
        return Err(format!(
            "{} unexpected bytes after the context mesh",
            bytes.len() - r.at
        ));
    }
    Ok(City {
        buildings,
        context,
        origin,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::city::flat::push_box;

    fn small_city() -> City {
        let mut mesh = Mesh::default();
        push_box(&mut mesh, [0.0; 3], [1.0, 2.0, 1.0], [0.5; 3]);
        let mut context = Mesh::default();
        crate::city::flat::push_ground_quad(&mut context, -2.0, -2.0, 2.0, 2.0, 0.0, [0.3; 3]);
        City {
            buildings: vec![Building {
                name: "b1".into(),
                mesh,
                bbox_min: [0.0; 3],
                bbox_max: [1.0, 2.0, 1.0],
                footprint: Footprint {
                    rings: vec![vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]],
                },
            }],
            context,
            origin: [84000.5, 447000.25, -0.5],
        }
    }

    fn same(a: &City, b: &City) -> bool {
        a.origin == b.origin
            && a.context.vertices == b.context.vertices
            && a.context.indices == b.context.indices
            && a.buildings.len() == b.buildings.len()
            && a.buildings.iter().zip(&b.buildings).all(|(x, y)| {
                x.name == y.name
                    && x.bbox_min == y.bbox_min
                    && x.bbox_max == y.bbox_max
                    && x.footprint == y.footprint
                    && x.mesh.vertices == y.mesh.vertices
                    && x.mesh.indices == y.mesh.indices
            })
    }

    #[test]
    fn round_trip_through_a_file() {
        let city = small_city();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.vwcity");
        save(&city, &path).unwrap();
        assert!(same(&load(&path).unwrap(), &city));
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary left behind"
        );
    }

    #[test]
    fn every_truncation_and_flipped_byte_is_an_error() {
        let bytes = to_bytes(&small_city());
        let p = Path::new("c.vwcity");
        for n in 0..bytes.len() {
            assert!(from_bytes(&bytes[..n], p).is_err(), "truncated to {n}");
        }
        for k in 0..bytes.len() {
            let mut b = bytes.clone();
            b[k] ^= 0x10;
            assert!(from_bytes(&b, p).is_err(), "byte {k} flipped");
        }
    }

    /// Re-encodes a payload with a valid header, for semantic checks behind the CRC.
    fn with_header(payload: &[u8], version: u32) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&version.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
        out.extend_from_slice(payload);
        out
    }

    #[test]
    fn clear_errors_for_hostile_content() {
        let p = Path::new("c.vwcity");
        let err = |b: &[u8]| from_bytes(b, p).unwrap_err().to_string();
        let bytes = to_bytes(&small_city());
        let payload = &bytes[HEADER_LEN..];
        assert!(err(&with_header(payload, 2)).contains("version 2 is newer than the supported version 1"));
        // A huge building count does not allocate.
        let mut huge = payload.to_vec();
        huge[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(err(&with_header(&huge, 1)).contains("building count"));
        // A NaN origin.
        let mut nan = payload.to_vec();
        nan[0..8].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(err(&with_header(&nan, 1)).contains("origin is not finite"));
        // An index out of range: the first building's first index.
        let mut city = small_city();
        city.buildings[0].mesh.indices[0] = 999;
        assert!(err(&to_bytes(&city)).contains("out of range"));
        let mut city = small_city();
        city.buildings[0].footprint.rings[0].truncate(2);
        assert!(err(&to_bytes(&city)).contains("need ≥ 3"));
        assert!(err(b"VWCITY\0\0").contains("truncated"));
    }
}
