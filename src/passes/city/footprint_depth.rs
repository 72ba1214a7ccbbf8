//! The footprint depth of the occlusion test (seed §4.3.2, Fig. 4.8): the CPU twin of
//! `city_footprint_distance` in `glsl/include/city.glsl`.
//!
//! The pixel's view ray is projected onto the ground plane; its distance from the eye to
//! the nearest point of a building's footprint orders the buildings per pixel. The ray
//! through a fragment of a sheared building passes over that building's footprint
//! before reaching the fragment (the building leans away from the camera), so the nearer
//! footprint wins. The projected ray is a half-line, not a segment to the fragment: for
//! θ∆ = 0 a wall fragment lies exactly on its footprint edge, and the half-line is the
//! "small extension" that keeps the intersection from being lost to rounding.

use glam::{Vec2, Vec3};

use crate::city::Footprint;

/// A footprint as the GPU reads it: one (ax, az, bx, bz) per edge.
pub fn edge_list(f: &Footprint) -> Vec<[f32; 4]> {
    f.edges().map(|(a, b)| [a[0], a[1], b[0], b[1]]).collect()
}

fn cross(a: Vec2, b: Vec2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Distance from `eye` along the ground projection of `dir` to the nearest footprint
/// point: 0 when the eye is above the footprint; a projected ray that misses the footprint
/// (only at the sides of strongly sheared buildings) falls back to the distance to the
/// nearest footprint point, and an empty edge list gives +∞.
pub fn footprint_distance(edges: &[[f32; 4]], eye: Vec3, dir: Vec3) -> f32 {
    let o = Vec2::new(eye.x, eye.z);
    let d = Vec2::new(dir.x, dir.z);
    let len = d.length();
    let has_dir = len > 1e-6;
    let u = if has_dir { d / len } else { Vec2::ZERO };
    // One pass over the edges: the even–odd inside test and the nearest crossing.
    let mut inside = false;
    let mut best = f32::INFINITY;
    for e in edges {
        if (e[1] > o.y) != (e[3] > o.y) {
            let x = e[0] + (o.y - e[1]) / (e[3] - e[1]) * (e[2] - e[0]);
            if o.x < x {
                inside = !inside;
            }
        }
        let (a, ab) = (Vec2::new(e[0], e[1]), Vec2::new(e[2] - e[0], e[3] - e[1]));
        let denom = cross(u, ab);
        if has_dir && denom.abs() >= 1e-12 {
            let ao = a - o;
            let t = cross(ao, ab) / denom;
            let w = cross(ao, u) / denom;
            if t >= 0.0 && (0.0..=1.0).contains(&w) {
                best = best.min(t);
            }
        }
    }
    if inside {
        return 0.0;
    }
    if best.is_infinite() {
        for e in edges {
            let (a, ab) = (Vec2::new(e[0], e[1]), Vec2::new(e[2] - e[0], e[3] - e[1]));
            let l2 = ab.dot(ab);
            let w = if l2 > 0.0 {
                ((o - a).dot(ab) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            best = best.min((a + w * ab - o).length());
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f32, z0: f32, size: f32) -> Vec<[f32; 4]> {
        edge_list(&Footprint {
            rings: vec![vec![[x0, z0], [x0 + size, z0], [x0 + size, z0 + size], [x0, z0 + size]]],
        })
    }

    #[test]
    fn nearest_edge_along_the_projected_ray() {
        let f = square(10.0, -2.0, 4.0);
        let eye = Vec3::new(0.0, 50.0, 0.0);
        // Looking down towards +x: the ray enters at x = 10.
        let d = footprint_distance(&f, eye, Vec3::new(1.0, -3.0, 0.0));
        assert!((d - 10.0).abs() < 1e-5, "{d}");
        // Diagonal: enters the near face at x = 10, z = 10 · 0.1 = 1 (inside [−2, 2]).
        let d = footprint_distance(&f, eye, Vec3::new(1.0, -1.0, 0.1));
        assert!((d - (10.0f32.powi(2) + 1.0).sqrt()).abs() < 1e-4, "{d}");
        // Eye above the footprint: 0.
        assert_eq!(footprint_distance(&f, Vec3::new(12.0, 9.0, 0.0), Vec3::X), 0.0);
        // Straight down outside it: the nearest footprint point (x = 10, 10 m away).
        let d = footprint_distance(&f, eye, Vec3::NEG_Y);
        assert!((d - 10.0).abs() < 1e-5);
        // A ray away from it (−z) misses: the nearest footprint point, (10, 0).
        let d = footprint_distance(&f, eye, Vec3::new(0.0, -1.0, -1.0));
        assert!((d - 10.0).abs() < 1e-5, "{d}");
        assert!(footprint_distance(&[], eye, Vec3::X).is_infinite());
    }

    /// Seed Fig. 4.7: a low building in front of a tower. Their footprints do not overlap,
    /// so every ray that sees both reaches the low building's footprint first.
    #[test]
    fn low_building_in_front_of_a_tower_is_nearer() {
        let low = square(20.0, -5.0, 10.0);
        let tower = square(32.0, -5.0, 10.0);
        let eye = Vec3::new(0.0, 40.0, 0.0);
        for k in 0..20 {
            let z = -0.2 + 0.02 * k as f32;
            let dir = Vec3::new(1.0, -0.6, z);
            let (dl, dt) = (footprint_distance(&low, eye, dir), footprint_distance(&tower, eye, dir));
            assert!(dl < dt, "ray {k}: low {dl} vs tower {dt}");
        }
    }
}
