//! The `.vox` scenes the tests read, generated here rather than copied: the MagicaVoxel
//! samples in `$VASTWORLD_DATA/vox` carry no license that allows redistribution (their
//! repository has none), so the repository holds none of them. Each fixture has the shape,
//! size and chunk layout of the sample it stands for (tests/data/README.md lists them) and is
//! the same bytes on every machine: integer geometry and an integer hash for noise.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The generated fixtures, by file name.
pub const NAMES: [&str; 4] = ["menger.vox", "monument.vox", "monument_pack.vox", "teapot.vox"];

/// The directory that holds every fixture, written once per test process (atomically, so
/// test binaries running at once never see half a file): under cargo's scratch directory
/// for integration tests, or `$VASTWORLD_TEST_TMPDIR` for binaries run elsewhere.
pub fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = std::env::var_os("VASTWORLD_TEST_TMPDIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_TARGET_TMPDIR")));
        let dir = base.join("vox-fixtures");
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for name in NAMES {
            let bytes = bytes(name);
            let path = dir.join(name);
            if std::fs::read(&path).is_ok_and(|old| old == bytes) {
                continue;
            }
            let mut tmp = tempfile::NamedTempFile::new_in(&dir).unwrap();
            std::io::Write::write_all(&mut tmp, &bytes).unwrap();
            tmp.persist(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
        dir
    })
}

/// One fixture's path (`name` is one of [`NAMES`]).
pub fn path(name: &str) -> PathBuf {
    assert!(NAMES.contains(&name), "no generated fixture {name}: one of {NAMES:?}");
    dir().join(name)
}

/// A fixture's file contents.
pub fn bytes(name: &str) -> Vec<u8> {
    match name {
        // procedure/menger.vox: the level-4 Menger sponge, 81³, 160,000 voxels, no RGBA
        // chunk (the default palette).
        "menger.vox" => file([81, 81, 81], &menger(), None, false),
        // scan/teapot.vox: a scanned shell, 126 × 80 × 61, one color.
        "teapot.vox" => file([126, 80, 61], &teapot(), Some(&palette()), false),
        // monument/monu1.vox: terrain, walled buildings, a tower, trees; 126 × 126 × 118,
        // 8 colors.
        "monument.vox" => file(
            [126, 126, 118],
            &monument(1, [126, 126, 118], 8),
            Some(&palette()),
            false,
        ),
        // monument/monu16.vox: the same kind of scene with a PACK chunk, 117 × 117 × 126,
        // 12 colors.
        "monument_pack.vox" => file(
            [117, 117, 126],
            &monument(16, [117, 117, 126], 12),
            Some(&palette()),
            true,
        ),
        _ => panic!("no generated fixture {name}"),
    }
}

/// A chunk: id, content length, children length, content, children.
pub fn chunk(id: &[u8; 4], content: &[u8], children: &[u8]) -> Vec<u8> {
    let mut v = id.to_vec();
    v.extend((content.len() as u32).to_le_bytes());
    v.extend((children.len() as u32).to_le_bytes());
    v.extend(content);
    v.extend(children);
    v
}

/// A version-150 file of one model: [PACK,] SIZE, XYZI[, RGBA].
fn file(size: [u32; 3], voxels: &[[u8; 4]], palette: Option<&[[u8; 4]; 256]>, pack: bool) -> Vec<u8> {
    for v in voxels {
        assert!(
            (0..3).all(|a| (v[a] as u32) < size[a]) && v[3] != 0,
            "{v:?} outside {size:?}"
        );
    }
    let mut children = Vec::new();
    if pack {
        children.extend(chunk(b"PACK", &1u32.to_le_bytes(), &[]));
    }
    let s: Vec<u8> = size.iter().flat_map(|v| v.to_le_bytes()).collect();
    children.extend(chunk(b"SIZE", &s, &[]));
    let mut xyzi = (voxels.len() as u32).to_le_bytes().to_vec();
    xyzi.extend(voxels.iter().flatten());
    children.extend(chunk(b"XYZI", &xyzi, &[]));
    if let Some(p) = palette {
        children.extend(chunk(b"RGBA", &p.concat(), &[]));
    }
    let mut v = b"VOX ".to_vec();
    v.extend(150u32.to_le_bytes());
    v.extend(chunk(b"MAIN", &[], &children));
    v
}

/// Named colors at indices 1..=12, a gray ramp after them.
fn palette() -> [[u8; 4]; 256] {
    const NAMED: [[u8; 4]; 12] = [
        [214, 206, 190, 255], // 1 porcelain / stone
        [92, 148, 62, 255],   // 2 grass
        [121, 88, 58, 255],   // 3 dirt
        [168, 160, 148, 255], // 4 wall
        [170, 62, 48, 255],   // 5 roof
        [94, 64, 40, 255],    // 6 wood
        [52, 112, 44, 255],   // 7 leaves
        [60, 96, 170, 255],   // 8 water
        [226, 196, 90, 255],  // 9 sand
        [120, 120, 128, 255], // 10 slate
        [196, 120, 160, 255], // 11 blossom
        [240, 240, 236, 255], // 12 plaster
    ];
    let mut p = [[0u8; 4]; 256];
    for (i, e) in p.iter_mut().enumerate() {
        *e = NAMED.get(i).copied().unwrap_or([i as u8, i as u8, i as u8, 255]);
    }
    p
}

fn menger() -> Vec<[u8; 4]> {
    let hole = |mut v: u32| {
        let mut digits = [0u32; 4];
        for d in &mut digits {
            *d = v % 3;
            v /= 3;
        }
        digits
    };
    let mut out = Vec::new();
    for z in 0..81u32 {
        for y in 0..81u32 {
            for x in 0..81u32 {
                let (dx, dy, dz) = (hole(x), hole(y), hole(z));
                // Empty where, at any scale, two of the three base-3 digits are the middle one.
                let empty = (0..4).any(|k| (dx[k] == 1) as u32 + (dy[k] == 1) as u32 + (dz[k] == 1) as u32 >= 2);
                if !empty {
                    out.push([x as u8, y as u8, z as u8, 1]);
                }
            }
        }
    }
    out
}

/// The surface voxels (filled, with an empty 6-neighbor) of a solid given by `inside`.
fn shell(size: [i32; 3], color: u8, inside: impl Fn(i32, i32, i32) -> bool) -> Vec<[u8; 4]> {
    let mut out = Vec::new();
    for z in 0..size[2] {
        for y in 0..size[1] {
            for x in 0..size[0] {
                if !inside(x, y, z) {
                    continue;
                }
                let n = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)];
                if n.iter().any(|(a, b, c)| !inside(x + a, y + b, z + c)) {
                    out.push([x as u8, y as u8, z as u8, color]);
                }
            }
        }
    }
    out
}

/// A teapot of solids in integer arithmetic (model units, Z up): body, lid, knob, spout,
/// handle; only its surface is stored, as a scan conversion gives.
fn teapot() -> Vec<[u8; 4]> {
    let inside = |x: i32, y: i32, z: i32| {
        if !(0..126).contains(&x) || !(0..80).contains(&y) || !(0..61).contains(&z) {
            return false;
        }
        let (bx, by) = (x - 63, y - 40);
        // Body: an ellipsoid cut flat at the bottom (z ≥ 0), radii 39, 39, 30 about z = 26.
        let bz = z - 26;
        let body = bx * bx * 900 + by * by * 900 + bz * bz * 1521 <= 1521 * 900;
        // Lid: a flatter cap above the body, and a knob on it.
        let lz = z - 50;
        let lid = (0..=6).contains(&lz) && bx * bx + by * by <= (22 - 2 * lz) * (22 - 2 * lz);
        let kz = z - 57;
        let knob = bx * bx + by * by + kz * kz <= 16;
        // Spout: a tube of radius 5 along a line from (96, 40, 14) to (123, 40, 44).
        let spout = {
            let (px, pz) = (x - 96, z - 14);
            // Projection parameter along (27, 30), in units of 1/1629 (the squared length).
            let t = px * 27 + pz * 30;
            let (qx, qz) = (px * 1629 - t * 27, pz * 1629 - t * 30);
            (0..=1629).contains(&t)
                && qx as i64 * qx as i64 + qz as i64 * qz as i64 + (y - 40) as i64 * (y - 40) as i64 * 1629 * 1629
                    <= 25 * 1629 * 1629
        };
        // Handle: a torus in the xz-plane about (24, 40, 28), ring radius 13, tube 4,
        // kept on the outer side of the body.
        let handle = {
            let (hx, hz) = (x - 24, z - 28);
            let r2 = hx * hx + hz * hz;
            // (√r2 − 13)² + y'² ≤ 16 ⇔ r2 + 169 + y'² − 16 ≤ 26·√r2.
            let lhs = r2 + 169 + (y - 40) * (y - 40) - 16;
            x < 30 && lhs >= 0 && (lhs as i64) * (lhs as i64) <= 676 * r2 as i64
        };
        body || lid || knob || spout || handle
    };
    shell([126, 80, 61], 1, inside)
}

/// Integer hash noise in 0..256.
fn noise(seed: u32, x: i32, y: i32) -> i32 {
    let mut h =
        seed.wrapping_mul(0x9e37_79b9) ^ (x as u32).wrapping_mul(0x85eb_ca6b) ^ (y as u32).wrapping_mul(0xc2b2_ae35);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    (h & 0xff) as i32
}

/// Smooth value noise on a lattice of `cell` model units, in 0..256.
fn smooth(seed: u32, x: i32, y: i32, cell: i32) -> i32 {
    let (cx, cy, fx, fy) = (x / cell, y / cell, x % cell, y % cell);
    let at = |i, j| noise(seed, cx + i, cy + j);
    let top = at(0, 0) * (cell - fx) + at(1, 0) * fx;
    let bottom = at(0, 1) * (cell - fx) + at(1, 1) * fx;
    (top * (cell - fy) + bottom * fy) / (cell * cell)
}

/// A monument scene: noisy terrain with a pond, walled buildings with pitched roofs and
/// window holes, a tower to the top of the model, and trees; `colors` of the palette's
/// named colors are used (8 or 12).
fn monument(seed: u32, size: [i32; 3], colors: u8) -> Vec<[u8; 4]> {
    let [sx, sy, sz] = size;
    let mut grid = vec![0u8; (sx * sy * sz) as usize];
    let idx = |x: i32, y: i32, z: i32| ((z * sy + y) * sx + x) as usize;
    let put = |g: &mut Vec<u8>, x: i32, y: i32, z: i32, c: u8| {
        if (0..sx).contains(&x) && (0..sy).contains(&y) && (0..sz).contains(&z) {
            g[idx(x, y, z)] = c;
        }
    };
    // Terrain: 4..14 voxels, dirt under a grass top; a pond of water where it is low.
    let height = |x: i32, y: i32| 4 + (smooth(seed, x, y, 24) * 2 + smooth(seed + 7, x, y, 9)) / 77;
    for y in 0..sy {
        for x in 0..sx {
            let h = height(x, y);
            for z in 0..h {
                let c = if z == h - 1 { 2 } else { 3 };
                put(&mut grid, x, y, z, c);
            }
            if h < 7 {
                for z in h..7 {
                    put(&mut grid, x, y, z, 8);
                }
                if colors > 8 {
                    put(&mut grid, x, y, h - 1, 9);
                }
            }
        }
    }
    // Buildings: hollow walls with a floor, window holes, a pitched roof.
    let mut rng = seed.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let mut next = |n: i32| {
        rng ^= rng << 13;
        rng ^= rng >> 17;
        rng ^= rng << 5;
        (rng % n as u32) as i32
    };
    let base = 14;
    for b in 0..5 {
        let (w, d, h) = (14 + next(10), 12 + next(10), 12 + next(14));
        let (x0, y0) = (4 + (b % 3) * (sx / 3) + next(6), 6 + (b / 3) * (sy / 2) + next(10));
        let wall = if colors > 8 && b % 2 == 1 { 12 } else { 4 };
        for z in base - 6..base + h {
            for y in y0..y0 + d {
                for x in x0..x0 + w {
                    let edge = x == x0 || x == x0 + w - 1 || y == y0 || y == y0 + d - 1;
                    let window = (z - base) % 6 >= 2 && (z - base) % 6 <= 3 && (x - x0 + y - y0) % 5 == 2 && z > base;
                    if z < base || (edge && !window) {
                        put(&mut grid, x, y, z, if z < base { 1 } else { wall });
                    }
                }
            }
        }
        for k in 0..=d / 2 {
            let roof = if colors > 8 && b == 4 { 10 } else { 5 };
            for x in x0 - 1..x0 + w + 1 {
                put(&mut grid, x, y0 + k, base + h + k, roof);
                put(&mut grid, x, y0 + d - 1 - k, base + h + k, roof);
            }
        }
    }
    // A tower of stone to the top of the model, a wooden floor every 16 voxels.
    let (tx, ty) = (sx / 2, sy / 2);
    for z in 0..sz {
        for y in ty - 6..=ty + 6 {
            for x in tx - 6..=tx + 6 {
                let (dx, dy) = (x - tx, y - ty);
                let r2 = dx * dx + dy * dy;
                if (25..=36).contains(&r2) || (z % 16 == 0 && r2 < 25) {
                    put(&mut grid, x, y, z, if r2 < 25 { 6 } else { 1 });
                }
            }
        }
    }
    // Trees: a wooden trunk, a ball of leaves (blossoms in a 12-color scene).
    for t in 0..14 {
        let (x, y) = (3 + next(sx - 6), 3 + next(sy - 6));
        let (g, r) = (height(x, y), 3 + next(3));
        let top = g + 6 + next(6);
        for z in g..top {
            put(&mut grid, x, y, z, 6);
        }
        let leaf = if colors > 8 && t % 4 == 0 { 11 } else { 7 };
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx * dx + dy * dy + dz * dz <= r * r {
                        put(&mut grid, x + dx, y + dy, top + dz, leaf);
                    }
                }
            }
        }
    }
    let mut out = Vec::new();
    for z in 0..sz {
        for y in 0..sy {
            for x in 0..sx {
                let c = grid[idx(x, y, z)];
                if c != 0 {
                    out.push([x as u8, y as u8, z as u8, c]);
                }
            }
        }
    }
    out
}
