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

/// Depth of an empty pixel.
pub const EMPTY: f32 = f32::INFINITY;

/// Pixel index of a direction: hemisphere·R² + j·R + i.
pub fn direction_to_pixel(d: Vec3, res: u32) -> u32 {
    let d = d.try_normalize().unwrap_or(Vec3::X);
    let (h, s) = if d.x >= 0.0 { (0, 1.0 + d.x) } else { (1, 1.0 - d.x) };
    let q = |c: f32| (((c / s + 1.0) * 0.5 * res as f32).floor().max(0.0) as u32).min(res - 1);
    h * res * res + q(d.z) * res + q(d.y)
}

/// The unit direction through a pixel's center. Corner pixels whose centers lie outside the
/// unit disk get the (valid) direction of their center on the inverse paraboloid.
pub fn pixel_to_direction(pixel: u32, res: u32) -> Vec3 {
    let h = pixel / (res * res);
    let (j, i) = (pixel % (res * res) / res, pixel % res);
    let u = (i as f32 + 0.5) / res as f32 * 2.0 - 1.0;
    let v = (j as f32 + 0.5) / res as f32 * 2.0 - 1.0;
    let r2 = u * u + v * v;
    let x = (1.0 - r2) / (1.0 + r2);
    let d = Vec3::new(if h == 0 { x } else { -x }, 2.0 * u / (1.0 + r2), 2.0 * v / (1.0 + r2));
    d.normalize()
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

/// One dual paraboloid depth map (both hemispheres), with the scene node that wrote each
/// pixel (kept by the CPU reference for the error bounds; `u32::MAX` when empty).
#[derive(Clone, Debug, PartialEq)]
pub struct DualParaboloidMap {
    pub res: u32,
    pub depth: Vec<f32>,
    pub source: Vec<u32>,
}

impl DualParaboloidMap {
    pub fn new(res: u32) -> Result<DualParaboloidMap, MegaViewsError> {
        if res == 0 || res > 4096 {
            return Err(MegaViewsError::BadResolution(res));
        }
        let n = 2 * (res * res) as usize;
        Ok(DualParaboloidMap {
            res,
            depth: vec![EMPTY; n],
            source: vec![u32::MAX; n],
        })
    }

    /// Min-depth write (the GPU's atomicMin). Ties keep the smaller source for determinism.
    pub fn write(&mut self, pixel: u32, depth: f32, source: u32) {
        let p = pixel as usize;
        if depth < self.depth[p] || (depth == self.depth[p] && source < self.source[p]) {
            self.depth[p] = depth;
            self.source[p] = source;
        }
    }

    /// Splats a point seen in direction `d` at distance `depth`.
    pub fn splat(&mut self, d: Vec3, depth: f32, source: u32) {
        self.write(direction_to_pixel(d, self.res), depth, source);
    }

    pub fn filled(&self) -> usize {
        self.depth.iter().filter(|d| **d != EMPTY).count()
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
