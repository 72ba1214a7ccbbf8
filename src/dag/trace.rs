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
//!   Options: hard shadows (N·L zeroed when a ray toward the light hits), single-bounce
//!   color bleeding (albedo × mean over stratified cosine samples of the bounce's albedo ×
//!   its shadowed N·L), one mirror bounce weighted by the reflectance. Secondary rays start
//!   1e-3 node sizes before the hit, on the incoming side, and descend to the leaves.
//! - All arithmetic in f32, as on the GPU.

use glam::Vec3;

use super::Dag;
use super::attr::{unpack_color, unpack_normal};
use super::encode::DagGeometry;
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
    /// Hard shadows: a shadow ray toward the light from every lit hit.
    pub shadows: bool,
    /// One mirror bounce for voxels with reflectance.
    pub reflections: bool,
    /// Single-bounce color bleeding: stratified cosine-weighted hemisphere samples per
    /// pixel, each with a tertiary shadow ray when `shadows` is on (0 = off).
    pub gi_samples: u32,
}

impl Default for TraceOptions {
    fn default() -> Self {
        Self {
            lod_pixels: 1.0,
            background: Vec3::ZERO,
            light_dir: Vec3::new(0.4, 0.8, 0.3).normalize(),
            ambient: 0.25,
            shadows: false,
            reflections: false,
            gi_samples: 0,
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
        trace(self, origin, dir, pixel_size, lod_pixels)
    }
}

/// One ray's constants during a traversal.
struct Ray {
    o: Vec3,
    inv: Vec3,
    octant: u32,
    pixel_size: f32,
    lod_pixels: f32,
}

/// [`Dag::trace`] on any geometry (the in-memory DAG or an encoding), by the rules above.
pub fn trace<G: DagGeometry + ?Sized>(
    g: &G,
    origin: Vec3,
    dir: Vec3,
    pixel_size: f32,
    lod_pixels: f32,
) -> Option<RayHit> {
    // Avoid inf·0 = NaN in the slab test for axis-parallel rays.
    let safe = |d: f32| if d.abs() < 1e-20 { 1e-20f32.copysign(d) } else { d };
    let inv = Vec3::new(1.0 / safe(dir.x), 1.0 / safe(dir.y), 1.0 / safe(dir.z));
    let octant = (dir.x < 0.0) as u32 | ((dir.y < 0.0) as u32) << 1 | ((dir.z < 0.0) as u32) << 2;
    let side = (1u64 << g.levels()) as f32;
    let (t0, t1) = slab(origin, inv, Vec3::ZERO, Vec3::splat(side));
    if t0 > t1 || t1 < 0.0 {
        return None;
    }
    let r = Ray {
        o: origin,
        inv,
        octant,
        pixel_size,
        lod_pixels,
    };
    let root = RayHit {
        node: NodeHit {
            level: 0,
            node: g.root(),
            index: 0,
        },
        coords: [0; 3],
        t: t0.max(0.0),
    };
    visit(g, &r, 0, root)
}

/// Depth-first descent below `hit` (a node at level `d`): the first hit in front-to-back order.
fn visit<G: DagGeometry + ?Sized>(g: &G, r: &Ray, d: u32, hit: RayHit) -> Option<RayHit> {
    let size = (1u64 << (g.levels() - d)) as f32;
    if d == g.levels() || (r.lod_pixels > 0.0 && size < r.lod_pixels * r.pixel_size * hit.t) {
        return Some(hit);
    }
    let half = size * 0.5;
    for i in 0..8u32 {
        let k = i ^ r.octant;
        let Some((child, off)) = g.child(d, hit.node.node, k) else {
            continue;
        };
        let c = [
            hit.coords[0] * 2 + (k & 1),
            hit.coords[1] * 2 + (k >> 1 & 1),
            hit.coords[2] * 2 + (k >> 2 & 1),
        ];
        let lo = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * half;
        let (t0, t1) = slab(r.o, r.inv, lo, lo + Vec3::splat(half));
        if t0 > t1 || t1 < 0.0 {
            continue;
        }
        let h = RayHit {
            node: NodeHit {
                level: d + 1,
                node: child,
                index: hit.node.index + off,
            },
            coords: c,
            t: t0.max(0.0),
        };
        if let Some(h) = visit(g, r, d + 1, h) {
            return Some(h);
        }
    }
    None
}

/// Host bytes per pixel of [`render`]'s output (a caller checks them against the memory
/// there is before a large render).
pub const RENDER_BYTES_PER_PIXEL: u64 =
    (std::mem::size_of::<Option<RayHit>>() + std::mem::size_of::<[f32; 4]>()) as u64;

/// Per-pixel output of a render (row-major, j = 0 on top).
pub struct TraceImage {
    pub width: u32,
    pub height: u32,
    /// Shaded linear RGBA.
    pub color: Vec<[f32; 4]>,
    pub hits: Vec<Option<RayHit>>,
}

/// Deterministic sample in [0, 1) for (pixel, sample, dimension); twin of `vw_sample` in
/// glsl/include/dag_trace.glsl, so CPU and GPU draw the same sequence.
pub fn sample(pixel: u32, s: u32, dim: u32) -> f32 {
    let h =
        crate::hash::hash32(pixel.wrapping_mul(0x9e37_79b9) ^ crate::hash::hash32(s.wrapping_mul(2).wrapping_add(dim)));
    (h >> 8) as f32 / 16_777_216.0
}

/// Cosine-weighted direction around `n` for stratum `s` of `count`.
pub fn hemisphere(n: Vec3, pixel: u32, s: u32, count: u32) -> Vec3 {
    let u1 = (s as f32 + sample(pixel, s, 0)) / count as f32;
    cosine_dir(n, u1, sample(pixel, s, 1))
}

/// Cosine-weighted direction around unit `n` from (u1, u2) ∈ [0, 1)²; twin of
/// `vw_cosine_dir` in glsl/include/dag_trace.glsl.
pub fn cosine_dir(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    let a = if n.x.abs() > 0.5 { Vec3::Y } else { Vec3::X };
    let t = a.cross(n).normalize();
    let b = n.cross(t);
    t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()
}

impl Dag {
    /// Albedo (linear), normal and reflectance of attribute `index`.
    fn surface(&self, index: u64) -> (Vec3, Vec3, f32) {
        let (c, n) = self.attributes_at(index).unwrap_or((0, 0));
        let r = self
            .attributes
            .reflectance
            .get(index as usize)
            .map_or(0.0, |&r| r as f32 / 255.0);
        (unpack_color(c), unpack_normal(n), r)
    }

    /// A point just outside the hit node, on the side the ray came from.
    fn exit_point(o: Vec3, dir: Vec3, h: &RayHit, levels: u32) -> Vec3 {
        let size = (1u64 << (levels - h.node.level)) as f32;
        o + dir * (h.t - 1e-3 * size)
    }

    /// Direct light at a hit: N·L, zeroed by a shadow ray (full resolution) when asked.
    fn direct(&self, p: Vec3, n: Vec3, opts: &TraceOptions) -> f32 {
        let d = n.dot(opts.light_dir).max(0.0);
        if d > 0.0 && opts.shadows && self.trace(p, opts.light_dir, 0.0, 0.0).is_some() {
            return 0.0;
        }
        d
    }

    /// Shades the primary ray of `pixel`: diffuse + shadows + color bleeding + reflection.
    /// Secondary rays descend to the leaves (no level of detail).
    pub fn shade(
        &self,
        o: Vec3,
        dir: Vec3,
        pixel: u32,
        pixel_size: f32,
        opts: &TraceOptions,
    ) -> (Option<RayHit>, Vec3) {
        let Some(h) = self.trace(o, dir, pixel_size, opts.lod_pixels) else {
            return (None, opts.background);
        };
        let (albedo, n, refl) = self.surface(h.node.index);
        let p = Self::exit_point(o, dir, &h, self.levels);
        let light = (opts.ambient + self.direct(p, n, opts)).min(1.0);
        let mut color = albedo * light;
        if opts.gi_samples > 0 {
            let mut gi = Vec3::ZERO;
            for s in 0..opts.gi_samples {
                let d = hemisphere(n, pixel, s, opts.gi_samples);
                if let Some(h2) = self.trace(p, d, 0.0, 0.0) {
                    let (a2, n2, _) = self.surface(h2.node.index);
                    let p2 = Self::exit_point(p, d, &h2, self.levels);
                    gi += a2 * self.direct(p2, n2, opts);
                }
            }
            color += albedo * (gi / opts.gi_samples as f32);
        }
        if opts.reflections && refl > 0.0 {
            let rd = dir - 2.0 * dir.dot(n) * n;
            let rc = match self.trace(p, rd, 0.0, 0.0) {
                None => opts.background,
                Some(h3) => {
                    let (a3, n3, _) = self.surface(h3.node.index);
                    let p3 = Self::exit_point(p, rd, &h3, self.levels);
                    a3 * (opts.ambient + self.direct(p3, n3, opts)).min(1.0)
                }
            };
            color = color * (1.0 - refl) + rc * refl;
        }
        (Some(h), color)
    }
}

/// Renders `dag` from `camera` (grid space). Rows are traced in parallel; each pixel is
/// independent, so the result does not depend on the thread count.
pub fn render(dag: &Dag, camera: &Camera, opts: &TraceOptions) -> TraceImage {
    use rayon::prelude::*;
    let pixel_size = 2.0 * (camera.fovy * 0.5).tan() / camera.height as f32;
    let (w, h) = (camera.width, camera.height);
    let (hits, color): (Vec<Option<RayHit>>, Vec<[f32; 4]>) = (0..w * h)
        .into_par_iter()
        .map(|p| {
            let (hit, c) = dag.shade(camera.eye, camera.ray_dir(p % w, p / w), p, pixel_size, opts);
            (hit, c.extend(1.0).to_array())
        })
        .unzip();
    TraceImage {
        width: w,
        height: h,
        color,
        hits,
    }
}
