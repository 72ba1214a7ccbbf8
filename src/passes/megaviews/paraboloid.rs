//! Dual paraboloid maps (seed §3.3.1, [BAS02]) with one global orientation for every view
//! (the seed: "all views are parameterized in the same way, including the orientation"):
//! hemisphere 0 (front) holds directions with x ≥ 0, hemisphere 1 (back) x < 0. A unit
//! direction d maps to (u, v) = (d.y, d.z) / (1 + |d.x|) ∈ [−1, 1]², i.e. ρ = tan(α/2) with
//! α the angle to ±x; pixel (i, j) = ⌊(u + 1)/2 · R⌋, ⌊(v + 1)/2 · R⌋.
//!
//! Depth is 32-bit float with min semantics (the GPU uses atomicMin on the bits, which order
//! like the values for non-negative floats); [`EMPTY`] is +∞.

use glam::Vec3;

use super::MegaViewsError;
use super::exact::dot3;

/// Depth of an empty pixel.
pub const EMPTY: f32 = f32::INFINITY;

/// Pixel index of a direction: hemisphere·R² + j·R + i. The arithmetic is the shader's
/// (`vw_mv_pixel`), op for op: d = v·(1/|v|), s = 1 + |d.x|, i = ⌊(d.y/s + 1)·0.5·R⌋.
pub fn direction_to_pixel(d: Vec3, res: u32) -> u32 {
    let len = dot3(d, d).sqrt();
    let d = if len > 0.0 && len.is_finite() {
        let inv = 1.0 / len;
        Vec3::new(d.x * inv, d.y * inv, d.z * inv)
    } else {
        Vec3::X
    };
    let (h, s) = if d.x >= 0.0 { (0, 1.0 + d.x) } else { (1, 1.0 - d.x) };
    let q = |c: f32| (((c / s + 1.0) * 0.5 * res as f32).floor().max(0.0) as u32).min(res - 1);
    h * res * res + q(d.z) * res + q(d.y)
}

/// Number of mip levels of an R×R hemisphere (R a power of two): R, R/2, …, 1.
pub fn mip_levels(res: u32) -> u32 {
    res.trailing_zeros() + 1
}

/// Offset of mip level `m` in a map's texel array (both hemispheres per level, level 0 first).
pub fn level_offset(res: u32, m: u32) -> usize {
    (0..m).map(|k| 2 * ((res >> k) as usize).pow(2)).sum()
}

/// Texels of one map with all its mip levels (the GPU's per-map slot size).
pub fn map_texels(res: u32) -> usize {
    level_offset(res, mip_levels(res))
}

/// The level-`m` pixel above level-0 pixel `p` (same hemisphere).
pub fn parent_pixel(p: u32, res: u32, m: u32) -> u32 {
    let h = p / (res * res);
    let (j, i) = (p % (res * res) / res, p % res);
    let r = res >> m;
    h * r * r + (j >> m) * r + (i >> m)
}

/// The unit direction through a pixel's center (op for op the shader's `vw_mv_direction`). Corner pixels whose centers lie outside the
/// unit disk get the (valid) direction of their center on the inverse paraboloid.
pub fn pixel_to_direction(pixel: u32, res: u32) -> Vec3 {
    let h = pixel / (res * res);
    let (j, i) = (pixel % (res * res) / res, pixel % res);
    let u = (i as f32 + 0.5) / res as f32 * 2.0 - 1.0;
    let v = (j as f32 + 0.5) / res as f32 * 2.0 - 1.0;
    let r2 = u * u + v * v;
    let x = (1.0 - r2) / (1.0 + r2);
    let d = Vec3::new(if h == 0 { x } else { -x }, 2.0 * u / (1.0 + r2), 2.0 * v / (1.0 + r2));
    let inv = 1.0 / dot3(d, d).sqrt();
    Vec3::new(d.x * inv, d.y * inv, d.z * inv)
}

/// An upper bound of the angle between any direction in a pixel and the pixel's center
/// direction: the inverse paraboloid is conformal with scale 2/(1 + ρ²) ≤ 2 rad per unit of
/// (u, v), and a pixel's half diagonal is √2/R, so the bound is 2√2/R.
pub fn pixel_angle_bound(res: u32) -> f32 {
    2.0 * std::f32::consts::SQRT_2 / res as f32
}

/// Size in pixels of a sphere of angular radius `beta` seen at angle `alpha` (≤ π/2) from the
/// nearest paraboloid axis: dρ/dα = 1/(1 + cos α) grows towards the rim, so the scale at
/// min(π/2, α + β) bounds the whole disk; the map spans 2 units of ρ over R pixels.
pub fn projected_pixels(alpha: f32, beta: f32, res: u32) -> f32 {
    let edge = (alpha + beta).min(std::f32::consts::FRAC_PI_2);
    2.0 * beta / (1.0 + edge.cos()) * res as f32 * 0.5
}

/// One dual paraboloid depth map (both hemispheres) with its coarser mip levels for the
/// splats of near leaves (seed Fig. 3.9), and the scene node that wrote each texel (kept by
/// the CPU reference for the error bounds; `u32::MAX` when empty).
#[derive(Clone, Debug, PartialEq)]
pub struct DualParaboloidMap {
    pub res: u32,
    /// Level 0: 2·R² texels.
    pub depth: Vec<f32>,
    pub source: Vec<u32>,
    /// Levels 1.. concatenated (2·(R/2)², 2·(R/4)², …, 2·1²).
    pub mips: Vec<f32>,
    pub mip_source: Vec<u32>,
}

impl DualParaboloidMap {
    /// R must be a power of two in 1..=4096 (the mip chain halves it down to 1).
    pub fn new(res: u32) -> Result<DualParaboloidMap, MegaViewsError> {
        if res == 0 || res > 4096 || !res.is_power_of_two() {
            return Err(MegaViewsError::BadResolution(res));
        }
        let n = 2 * (res * res) as usize;
        let m = map_texels(res) - n;
        Ok(DualParaboloidMap {
            res,
            depth: vec![EMPTY; n],
            source: vec![u32::MAX; n],
            mips: vec![EMPTY; m],
            mip_source: vec![u32::MAX; m],
        })
    }

    /// Min-depth write at level 0 (the GPU's atomicMin). Ties keep the smaller source.
    pub fn write(&mut self, pixel: u32, depth: f32, source: u32) {
        min_write(&mut self.depth, &mut self.source, pixel as usize, depth, source);
    }

    /// Splats a point seen in direction `d` at distance `depth` into level 0.
    pub fn splat(&mut self, d: Vec3, depth: f32, source: u32) {
        self.write(direction_to_pixel(d, self.res), depth, source);
    }

    /// Splats into mip level `m` (0 = the map itself).
    pub fn splat_level(&mut self, d: Vec3, depth: f32, source: u32, m: u32) {
        let p = direction_to_pixel(d, self.res >> m);
        if m == 0 {
            self.write(p, depth, source);
        } else {
            let at = level_offset(self.res, m) - self.depth.len() + p as usize;
            min_write(&mut self.mips, &mut self.mip_source, at, depth, source);
        }
    }

    /// Texel `t` of the whole chain (level 0 first), as the GPU stores it.
    pub fn texel(&self, t: usize) -> f32 {
        if t < self.depth.len() {
            self.depth[t]
        } else {
            self.mips[t - self.depth.len()]
        }
    }

    /// Push-only pull–push (seed Fig. 3.9): level-0 pixel `p` after the coarser splats above
    /// it are pushed down, i.e. the nearest value of the chain p, parent(p), …, 1×1.
    /// Returns (depth, source, level it came from), `None` when all are empty.
    pub fn pushed(&self, p: u32) -> Option<(f32, u32, u32)> {
        let mut best = (self.depth[p as usize], self.source[p as usize], 0);
        for m in 1..mip_levels(self.res) {
            let at = level_offset(self.res, m) - self.depth.len() + parent_pixel(p, self.res, m) as usize;
            let (d, s) = (self.mips[at], self.mip_source[at]);
            if d < best.0 || (d == best.0 && s < best.1) {
                best = (d, s, m);
            }
        }
        (best.0 != EMPTY).then_some(best)
    }

    /// The map after the push: level 0 complete, no coarser levels left.
    pub fn push_down(&self) -> DualParaboloidMap {
        let mut out = DualParaboloidMap::new(self.res).expect("res was checked");
        out.mips.clear();
        out.mip_source.clear();
        for p in 0..self.depth.len() as u32 {
            if let Some((d, s, _)) = self.pushed(p) {
                out.depth[p as usize] = d;
                out.source[p as usize] = s;
            }
        }
        out
    }

    /// Level-0 texels that are filled (before push).
    pub fn filled(&self) -> usize {
        self.depth.iter().filter(|d| **d != EMPTY).count()
    }
}

fn min_write(depth: &mut [f32], source: &mut [u32], p: usize, d: f32, s: u32) {
    if d < depth[p] || (d == depth[p] && s < source[p]) {
        depth[p] = d;
        source[p] = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passes::megaviews::view_tree::tests::Rng;

    #[test]
    fn direction_pixel_round_trip() {
        let res = 16;
        let mut rng = Rng(3);
        for _ in 0..5000 {
            let d = rng.v3(-1.0, 1.0).normalize();
            let p = direction_to_pixel(d, res);
            let c = pixel_to_direction(p, res);
            // Every direction is near its pixel's center.
            assert!(d.dot(c).clamp(-1.0, 1.0).acos() <= pixel_angle_bound(res) + 1e-5);
        }
        assert!(direction_to_pixel(Vec3::X, res) < res * res);
        assert!(direction_to_pixel(-Vec3::X, res) >= res * res);
        // Every center of a pixel inside the disk round-trips.
        for p in 0..2 * res * res {
            let c = pixel_to_direction(p, res);
            let (h, i, j) = (p / (res * res), p % res, p % (res * res) / res);
            let in_disk = {
                let u = (i as f32 + 0.5) / res as f32 * 2.0 - 1.0;
                let v = (j as f32 + 0.5) / res as f32 * 2.0 - 1.0;
                u * u + v * v < 1.0
            };
            if in_disk {
                assert_eq!(direction_to_pixel(c, res), p, "pixel {p} hemisphere {h}");
            }
        }
    }

    #[test]
    fn min_depth_writes() {
        let mut m = DualParaboloidMap::new(4).unwrap();
        m.splat(Vec3::Y, 5.0, 1);
        m.splat(Vec3::Y, 3.0, 2);
        m.splat(Vec3::Y, 4.0, 3);
        let p = direction_to_pixel(Vec3::Y, 4) as usize;
        assert_eq!((m.depth[p], m.source[p], m.filled()), (3.0, 2, 1));
        assert_eq!(DualParaboloidMap::new(0), Err(MegaViewsError::BadResolution(0)));
    }
}
