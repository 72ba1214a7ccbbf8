//! The per-building canonical-angle shear (seed §4.3.1): the CPU twin of
//! `glsl/include/city.glsl` `city_shear`.
//!
//! With `c` the top center of the building's box and `v = C − c`, θ is the elevation of
//! `v` over the top plane and θ∆ = θ − θc. For θ∆ > 0 the building is rotated by θ∆ away
//! from the camera around its base (seed Fig. 4.4c), then every vertex slides along `v`
//! back to its original height (Fig. 4.4d). Both steps together are the linear shear
//! `p' = p + s·(p.y − y0)·d` with `d` the unit horizontal direction from `c` to the camera
//! and `s = (1 − cos θ∆)·cot θ − sin θ∆`, which is < 0 (away from the camera) because
//! tan(θ∆/2) < tan θ whenever 0 < θ∆ ≤ θ. The base plane
//! `y = y0` is fixed, so footprints stay where they are.

use glam::{Vec2, Vec3};

/// The default canonical angle θc (seed §4.3.3): 0.273 rad = 15.6°.
pub const DEFAULT_CANONICAL_ANGLE: f32 = 0.273;

/// Below this horizontal distance (relative to |v|) the camera is straight above the top
/// center: the lean direction is undefined and the building is left unchanged.
const MIN_HORIZONTAL: f32 = 1e-4;

/// The shear of one building for one camera position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shear {
    /// Base height y0 (the box bottom): points there do not move.
    pub base_y: f32,
    /// `s·d`: the horizontal (x, z) displacement per unit of height above the base.
    pub per_height: Vec2,
    /// The corrective elevation offset θ∆ (> 0 whenever a shear applies).
    pub delta: f32,
    /// The elevation θ of `v` over the top plane.
    pub theta: f32,
}

impl Shear {
    /// The shear for a building with box `[bmin, bmax]` seen from `eye`, or `None` when
    /// θ∆ ≤ 0 (the view is already at or below the canonical angle) or the camera is
    /// straight above the top center.
    pub fn for_building(bmin: Vec3, bmax: Vec3, eye: Vec3, theta_c: f32) -> Option<Shear> {
        let c = Vec3::new(0.5 * (bmin.x + bmax.x), bmax.y, 0.5 * (bmin.z + bmax.z));
        let v = eye - c;
        let vh = Vec2::new(v.x, v.z).length();
        if vh.is_nan() || vh <= MIN_HORIZONTAL * v.length() {
            return None;
        }
        let theta = v.y.atan2(vh);
        let delta = theta - theta_c;
        if delta.is_nan() || delta <= 0.0 {
            return None;
        }
        // θ > θ∆ ≥ 0 here, so v.y > 0 and cot θ = vh / v.y is finite.
        let s = (1.0 - delta.cos()) * (vh / v.y) - delta.sin();
        let d = Vec2::new(v.x, v.z) / vh;
        Some(Shear {
            base_y: bmin.y,
            per_height: d * s,
            delta,
            theta,
        })
    }

    /// The sheared position of `p`.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        let h = p.y - self.base_y;
        Vec3::new(p.x + self.per_height.x * h, p.y, p.z + self.per_height.y * h)
    }

    /// The sheared normal: the inverse transpose of `I + k ŷᵀ` (k = (s·d.x, 0, s·d.z)) is
    /// `I − ŷ kᵀ`, so only the y component changes.
    pub fn apply_normal(&self, n: Vec3) -> Vec3 {
        let k = self.per_height;
        Vec3::new(n.x, n.y - (k.x * n.x + k.y * n.z), n.z).normalize_or_zero()
    }

    /// The exact rotation by θ∆ about the base that the shear stands for (seed Fig.
    /// 4.4c): the point `p` goes to `p0 + h·(−sin θ∆·d + cos θ∆·ŷ)`, with `p0` its
    /// projection on the base and `h` its height above it. For tests and docs.
    pub fn rotate(&self, p: Vec3) -> Vec3 {
        let h = p.y - self.base_y;
        // s < 0, so `per_height` already points away from the camera.
        let away = self.per_height.normalize_or_zero();
        let (sin, cos) = self.delta.sin_cos();
        Vec3::new(p.x + h * sin * away.x, self.base_y + h * cos, p.z + h * sin * away.y)
    }
}

/// The shear of a building, or the identity (`None`) when the canonical view is off.
pub fn building_shear(bmin: [f32; 3], bmax: [f32; 3], eye: Vec3, theta_c: f32, enabled: bool) -> Option<Shear> {
    if !enabled {
        return None;
    }
    Shear::for_building(Vec3::from(bmin), Vec3::from(bmax), eye, theta_c)
}

#[cfg(test)]
mod tests {
    use super::*;

    const BMIN: Vec3 = Vec3::new(-5.0, 0.0, -4.0);
    const BMAX: Vec3 = Vec3::new(5.0, 30.0, 4.0);

    fn corners() -> Vec<Vec3> {
        let mut out = Vec::new();
        for &x in &[BMIN.x, BMAX.x] {
            for &y in &[BMIN.y, 12.0, BMAX.y] {
                for &z in &[BMIN.z, BMAX.z] {
                    out.push(Vec3::new(x, y, z));
                }
            }
        }
        out
    }

    #[test]
    fn base_vertices_stay_fixed_and_heights_are_kept() {
        let eye = Vec3::new(40.0, 120.0, 70.0);
        let s = Shear::for_building(BMIN, BMAX, eye, DEFAULT_CANONICAL_ANGLE).expect("steep view shears");
        for p in corners() {
            let q = s.apply(p);
            assert_eq!(q.y, p.y, "heights are kept");
            if p.y == BMIN.y {
                assert_eq!(q, p, "footprint vertex {p} moved");
            }
        }
        // The lean is away from the camera: the top moves opposite to the camera direction.
        let top = Vec3::new(0.0, BMAX.y, 0.0);
        let moved = s.apply(top) - top;
        assert!(moved.dot(Vec3::new(eye.x, 0.0, eye.z)) < 0.0);
    }

    #[test]
    fn no_shear_at_or_below_the_canonical_angle() {
        // Camera at the height of the top: θ = 0 < θc.
        assert!(Shear::for_building(BMIN, BMAX, Vec3::new(100.0, 30.0, 0.0), 0.273).is_none());
        // Exactly at θc: θ∆ = 0 leaves the building as it is.
        let d = 100.0f32;
        let eye = Vec3::new(d, 30.0 + d * 0.3f32.tan(), 0.0);
        assert!(Shear::for_building(BMIN, BMAX, eye, 0.3 + 1e-4).is_none());
        assert!(Shear::for_building(BMIN, BMAX, eye, 0.3 - 1e-3).is_some());
        // Below the roof, looking up.
        assert!(Shear::for_building(BMIN, BMAX, Vec3::new(50.0, 2.0, 9.0), 0.273).is_none());
        // Off: identity whatever the camera.
        assert!(building_shear(BMIN.into(), BMAX.into(), Vec3::new(0.0, 500.0, 1.0), 0.273, false).is_none());
    }

    /// The shear differs from the rotation only by a slide along v, so seen along v (a
    /// distant camera) both look the same, and the rotated top plane makes exactly θc
    /// with v. From the real camera the two differ by the parallax of that slide: for a
    /// point q₁ (rotation) and q₂ = q₁ + t·v (shear), sin δ = |t|·|v × (q₁ − c)| /
    /// (|C − q₁|·|C − q₂|), which shrinks with the square of the camera distance.
    #[test]
    fn shear_is_the_rotation_slid_along_v_and_reaches_the_canonical_angle() {
        let theta_c = DEFAULT_CANONICAL_ANGLE;
        let c = Vec3::new(0.0, BMAX.y, 0.0);
        for (k, dir) in [
            Vec3::new(1.0, 1.2, 0.5),
            Vec3::new(-0.3, 2.0, 1.0),
            Vec3::new(0.2, 0.6, -1.0),
        ]
        .into_iter()
        .enumerate()
        {
            let mut last_dev = f32::INFINITY;
            for dist in [60.0f32, 240.0, 960.0] {
                let eye = c + dir.normalize() * dist;
                let v = eye - c;
                let s = Shear::for_building(BMIN, BMAX, eye, theta_c).expect("above θc");
                // The rotated up vector makes π/2 − θc with v: the elevation is θc.
                let up_rot = s.rotate(Vec3::new(0.0, BMIN.y + 1.0, 0.0)) - Vec3::new(0.0, BMIN.y, 0.0);
                let elev = std::f32::consts::FRAC_PI_2 - up_rot.angle_between(v);
                assert!(
                    (elev - theta_c).abs() < 1e-4,
                    "case {k}: rotated elevation {elev} vs θc"
                );
                let mut max_dev = 0.0f32;
                for p in corners() {
                    let (q1, q2) = (s.rotate(p), s.apply(p));
                    let slide = q2 - q1;
                    assert!(slide.cross(v).length() <= 1e-4 * slide.length().max(1e-3) * v.length());
                    // atan2(|a × b|, a·b) in f64: acos loses small angles to rounding.
                    let (r1, r2) = ((eye - q1).as_dvec3(), (eye - q2).as_dvec3());
                    let dev = r1.cross(r2).length().atan2(r1.dot(r2)) as f32;
                    let bound = (slide.length() * (q1 - c).length() / ((eye - q1).length() * (eye - q2).length()))
                        .min(1.0)
                        .asin();
                    assert!(dev <= bound + 1e-5, "case {k}: deviation {dev} over the bound {bound}");
                    max_dev = max_dev.max(dev);
                }
                // The deviation from the rotation falls with distance (∝ 1/dist²).
                assert!(max_dev < last_dev, "case {k}: {max_dev} at {dist} not below {last_dev}");
                last_dev = max_dev;
            }
            assert!(last_dev < 2e-3, "case {k}: {last_dev} rad at 960 m");
        }
    }

    #[test]
    fn normals_stay_perpendicular_to_sheared_surfaces() {
        let eye = Vec3::new(-30.0, 90.0, 45.0);
        let s = Shear::for_building(BMIN, BMAX, eye, DEFAULT_CANONICAL_ANGLE).unwrap();
        // A wall facing +x: its sheared tangents must stay perpendicular to the new normal.
        let n = s.apply_normal(Vec3::X);
        let (a, b, c) = (
            Vec3::new(5.0, 0.0, -4.0),
            Vec3::new(5.0, 30.0, -4.0),
            Vec3::new(5.0, 0.0, 4.0),
        );
        let (a, b, c) = (s.apply(a), s.apply(b), s.apply(c));
        assert!(n.dot(b - a).abs() < 1e-4 && n.dot(c - a).abs() < 1e-4);
        assert!((n.length() - 1.0).abs() < 1e-5);
    }
}
