//! The CPU reference ray caster. The GPU ray caster is checked against it, so the rules
//! are spelled out:
//!
//! - Rays are cast in grid space (voxel units) from the DESIGN.md §2 camera.
//! - Traversal: depth-first; children are visited in the order `k ^ octant` (k = 0..7,
//!   `octant` has bit a set when the ray direction is negative along axis a). For the
//!   children a ray actually pierces this is front-to-back order, so the first hit found
//!   is the nearest.
//! - A node is entered when the ray's slab interval [t_in, t_out] with its box is
//!   non-empty and t_out ≥ 0; t_hit = max(t_in, 0).
//! - Level of detail: a node at level d (side 2^(L−d)) counts as a hit when
//!   `lod_pixels > 0` and its projected size at t_hit, side / (t_hit · pixel_size), is
//!   below `lod_pixels`, where pixel_size = 2·tan(fovy/2)/H; leaves are always hits.
//! - Shading: attribute color × min(1, ambient + max(0, N·L)); misses get the background.
//! - All arithmetic in f32, as on the GPU.

use glam::Vec3;

use super::Dag;
use super::attr::{unpack_color, unpack_normal};
use super::query::NodeHit;
use crate::camera::Camera;

/// Options of a CPU render.
#[derive(Clone, Debug)]
pub struct TraceOptions {
    /// Stop descending when a node's projected size drops below this many pixels (0 = never).
    pub lod_pixels: f32,
    /// Linear RGB of misses.
    pub background: Vec3,
    /// Unit direction towards the light (grid space = world orientation).
    pub light_dir: Vec3,
    pub ambient: f32,
}

impl Default for TraceOptions {
    fn default() -> Self {
        Self {
            lod_pixels: 1.0,
            background: Vec3::ZERO,
            light_dir: Vec3::new(0.4, 0.8, 0.3).normalize(),
            ambient: 0.25,
        }
    }
}

/// A ray hit: the node, its integer coordinates at its level, and the distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    pub node: NodeHit,
    /// Coordinates of the node at its level (each < 2^level).
    pub coords: [u32; 3],
    /// Distance along the unit ray in grid units.
    pub t: f32,
}

fn slab(o: Vec3, inv: Vec3, lo: Vec3, hi: Vec3) -> (f32, f32) {
    let t0 = (lo - o) * inv;
    let t1 = (hi - o) * inv;
    let tmin = t0.min(t1);
    let tmax = t0.max(t1);
    (tmin.max_element(), tmax.min_element())
}

impl Dag {
    /// Casts one ray (grid space, `dir` unit). `pixel_size` = 2·tan(fovy/2)/H for LOD.
    pub fn trace(&self, origin: Vec3, dir: Vec3, pixel_size: f32, lod_pixels: f32) -> Option<RayHit> {
        // Avoid inf·0 = NaN in the slab test for axis-parallel rays.
        let safe = |d: f32| if d.abs() < 1e-20 { 1e-20f32.copysign(d) } else { d };
        let inv = Vec3::new(1.0 / safe(dir.x), 1.0 / safe(dir.y), 1.0 / safe(dir.z));
        let octant = (dir.x < 0.0) as u32 | ((dir.y < 0.0) as u32) << 1 | ((dir.z < 0.0) as u32) << 2;
        let side = (1u64 << self.levels) as f32;
        let (t0, t1) = slab(origin, inv, Vec3::ZERO, Vec3::splat(side));
        if t0 > t1 || t1 < 0.0 {
            return None;
        }
        self.visit(
            0,
            0,
            [0; 3],
            0,
            t0.max(0.0),
            origin,
            inv,
            octant,
            pixel_size,
            lod_pixels,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn visit(
        &self,
        d: u32,
        node: u32,
        coords: [u32; 3],
        index: u64,
        t_hit: f32,
        o: Vec3,
        inv: Vec3,
        octant: u32,
        pixel_size: f32,
        lod_pixels: f32,
    ) -> Option<RayHit> {
        let size = (1u64 << (self.levels - d)) as f32;
        let hit = RayHit {
            node: NodeHit { level: d, node, index },
            coords,
            t: t_hit,
        };
        if d == self.levels || (lod_pixels > 0.0 && size < lod_pixels * pixel_size * t_hit) {
            return Some(hit);
        }
        let half = size * 0.5;
        for i in 0..8u32 {
            let k = i ^ octant;
            let Some((child, off)) = self.child(d, node, k) else {
                continue;
            };
            let c = [
                coords[0] * 2 + (k & 1),
                coords[1] * 2 + (k >> 1 & 1),
                coords[2] * 2 + (k >> 2 & 1),
            ];
            let lo = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * half;
            let (t0, t1) = slab(o, inv, lo, lo + Vec3::splat(half));
            if t0 > t1 || t1 < 0.0 {
                continue;
            }
            if let Some(h) = self.visit(
                d + 1,
                child,
                c,
                index + off,
                t0.max(0.0),
                o,
                inv,
                octant,
                pixel_size,
                lod_pixels,
            ) {
                return Some(h);
            }
        }
        None
    }
}

/// Per-pixel output of a render (row-major, j = 0 on top).
pub struct TraceImage {
    pub width: u32,
    pub height: u32,
    /// Shaded linear RGBA.
    pub color: Vec<[f32; 4]>,
    pub hits: Vec<Option<RayHit>>,
}

/// Renders `dag` from `camera` (grid space). Rows are traced in parallel; each pixel is
/// independent, so the result does not depend on the thread count.
pub fn render(dag: &Dag, camera: &Camera, opts: &TraceOptions) -> TraceImage {
    use rayon::prelude::*;
    let pixel_size = 2.0 * (camera.fovy * 0.5).tan() / camera.height as f32;
    let (w, h) = (camera.width, camera.height);
    let hits: Vec<Option<RayHit>> = (0..w * h)
        .into_par_iter()
        .map(|p| dag.trace(camera.eye, camera.ray_dir(p % w, p / w), pixel_size, opts.lod_pixels))
        .collect();
    let color = hits
        .iter()
        .map(|h| match h {
            None => opts.background.extend(1.0).into(),
            Some(h) => {
                let (c, n) = dag.attributes_at(h.node.index).unwrap_or((0, 0));
                let (c, n) = (unpack_color(c), unpack_normal(n));
                let light = (opts.ambient + n.dot(opts.light_dir).max(0.0)).min(1.0);
                (c * light).extend(1.0).into()
            }
        })
        .collect();
    TraceImage {
        width: w,
        height: h,
        color,
        hits,
    }
}
