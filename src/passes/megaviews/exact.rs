//! The pair decisions (seed Fig. 3.4, 3.6) in arithmetic the GPU repeats bit for bit: only
//! +, −, ×, ÷ and sqrt (IEEE correctly rounded on the CPU and on lavapipe), written in the
//! same order as `glsl/include/megaviews.glsl`, whose float variables are `precise` (no FMA
//! contraction). Angles enter through their cosines and sines and are added with the
//! angle-sum formulas, so no transcendental function is evaluated in a decision.

use glam::Vec3;

/// √3/2 as f32 (the scene nodes' bounding-sphere factor; the shader uses the same bits).
pub const HALF_SQRT3: f32 = 0.866_025_4;

pub fn dot3(a: Vec3, b: Vec3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

/// a − b componentwise.
pub fn sub3(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(a.x - b.x, a.y - b.y, a.z - b.z)
}

/// sin of an angle in [0, π] from its cosine.
fn sin_of(c: f32) -> f32 {
    (1.0 - c * c).max(0.0).sqrt()
}

/// The view node's cone of half angle ψ = θ + φ as (sin ψ, cos ψ); `None` when ψ ≥ π (the
/// cone covers every direction: θ + φ ≥ π ⇔ cos φ ≤ −cos θ).
fn cone(cos_theta: f32, cos_phi: f32) -> Option<(f32, f32)> {
    if cos_phi <= -cos_theta {
        return None;
    }
    let (st, sp) = (sin_of(cos_theta), sin_of(cos_phi));
    Some((st * cos_phi + cos_theta * sp, cos_theta * cos_phi - st * sp))
}

/// Whether the point at offset `vs` from the view node's center lies outside its cone
/// (axis `n`, (sin ψ, cos ψ)) with a clearance above `margin`: α > ψ and
/// |vs|·sin(α − ψ) > margin + a small relative margin against rounding. With nd = n·vs:
/// α > ψ ⇔ nd < |vs| cos ψ, and |vs| sin(α − ψ) = √(|vs|² − nd²)·cos ψ − nd·sin ψ. When
/// α − ψ > π/2 that value is below the true distance |vs|, still conservative.
fn outside_cone(vs: Vec3, n: Vec3, s_psi: f32, c_psi: f32, margin: f32) -> bool {
    let len2 = dot3(vs, vs);
    let len = len2.sqrt();
    if len == 0.0 {
        return false;
    }
    let nd = dot3(n, vs);
    let fs = (len2 - nd * nd).max(0.0).sqrt() * c_psi - nd * s_psi;
    nd < len * c_psi && fs > margin + 1e-4 * len.max(1.0)
}

/// Seed Fig. 3.4 for a scene sphere (`sc`, `sr`) and a view node (`vc`, `vr`, cone axis `n`,
/// cos θ, cos φ): cull when the sphere lies outside the cone of half angle ψ = min(π, θ + φ)
/// widened by the view radius: α > ψ and |vs|·sin(α − ψ) > r_s + r_v.
pub fn cull(sc: Vec3, sr: f32, vc: Vec3, vr: f32, n: Vec3, cos_theta: f32, cos_phi: f32) -> bool {
    match cone(cos_theta, cos_phi) {
        None => false,
        Some((s_psi, c_psi)) => outside_cone(sub3(sc, vc), n, s_psi, c_psi, sr + vr),
    }
}

/// Seed Fig. 3.4 with the tighter bound the seed allows ("directly use the tighter bound"):
/// the box [lo, hi] of the node's leaves. For ψ ≥ π/2 the directions outside the cone form
/// a convex cone, and so do the points farther than r_v inside it; a box lies in a convex
/// set when its 8 corners do. So the box is culled when every corner is outside the cone by
/// more than r_v — from any view position in the view sphere it is then outside every view's
/// frustum. For ψ < π/2 the outside is not convex and the box test does not apply (false).
/// This is what removes the surface a VPL lies on (its hemisphere's horizon plane), which
/// the bounding sphere never can.
pub fn cull_box(lo: Vec3, hi: Vec3, vc: Vec3, vr: f32, n: Vec3, cos_theta: f32, cos_phi: f32) -> bool {
    let Some((s_psi, c_psi)) = cone(cos_theta, cos_phi) else {
        return false;
    };
    if c_psi > 0.0 {
        return false;
    }
    // The corner farthest along n first: when the box is not culled, it usually fails first.
    let k0 = (n.x >= 0.0) as u32 | ((n.y >= 0.0) as u32) << 1 | ((n.z >= 0.0) as u32) << 2;
    (0..8u32).map(|k| k ^ k0).all(|k| {
        let corner = Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        outside_cone(sub3(corner, vc), n, s_psi, c_psi, vr)
    })
}

/// Seed Fig. 3.6 on the dual paraboloid: an upper bound, in pixels of an R×R hemisphere, of
/// the size of the scene sphere seen from anywhere in the view sphere. The distance is
/// shortened by the view radius (d = |vs| − r_v); the sphere's angular radius β has
/// tan β = r_s/√(d² − r_s²) ≥ β; the paraboloid scale dρ/dα = 1/(1 + cos α) is largest at the
/// disk's far edge, at angle α + w + β from the nearest axis (cos α = |vs.x|/|vs|, w the
/// angular radius of the view sphere), capped at π/2. Size = tan β·R/(1 + cos edge), which
/// bounds 2β/(1 + cos edge)·R/2. Infinite when the view sphere can reach the scene sphere.
pub fn projected_size(sc: Vec3, sr: f32, vc: Vec3, vr: f32, res: u32) -> f32 {
    let vs = sub3(sc, vc);
    let len2 = dot3(vs, vs);
    let len = len2.sqrt();
    let d = (len - vr).max(0.0);
    if d <= sr {
        return f32::INFINITY;
    }
    let q = (d * d - sr * sr).sqrt();
    if q <= 0.0 {
        return f32::INFINITY;
    }
    let tan_b = sr / q;
    let ca = vs.x.abs() / len;
    let sa = (vs.y * vs.y + vs.z * vs.z).sqrt() / len;
    let sw = (vr / len).min(1.0);
    let cw = sin_of(sw);
    let c1 = ca * cw - sa * sw;
    let s1 = sa * cw + ca * sw;
    let ce = if c1 <= 0.0 {
        0.0
    } else {
        let (cb, sb) = (q / d, sr / d);
        (c1 * cb - s1 * sb).max(0.0)
    };
    tan_b * res as f32 / (1.0 + ce)
}

/// The mip level a splat of `size` pixels goes to (seed Fig. 3.9, mipmap splatting): the
/// finest level whose pixels (2^m level-0 pixels wide) hold it, at most the 1×1 level.
pub fn splat_level(size: f32, res: u32) -> u32 {
    let top = res.trailing_zeros();
    let mut m = 0;
    while m < top && size > (1u32 << m) as f32 {
        m += 1;
    }
    m
}

/// The mip level of a leaf × leaf splat: the size of the voxel's inscribed sphere (radius
/// side/2; the bounding sphere would cover far more than the cube near the view), seen from
/// the view node.
pub fn leaf_splat_level(sc: Vec3, side: f32, vc: Vec3, vr: f32, res: u32) -> u32 {
    splat_level(projected_size(sc, side * 0.5, vc, vr, res), res)
}

/// Whether the point at offset `vs` from a view (unit direction `dir`, cos φ) is inside its
/// frustum, the cone of half angle φ: dir·vs ≥ |vs| cos φ.
pub fn in_frustum(dir: Vec3, cos_phi: f32, phi_is_pi: bool, vs: Vec3) -> bool {
    let len = dot3(vs, vs).sqrt();
    phi_is_pi || len == 0.0 || dot3(dir, vs) >= len * cos_phi
}

/// The leaf rule of brute force for a leaf × point-view pair (a view node whose views sit at
/// one position, or a leaf cell): cull the leaf when its *center* is outside every view's
/// frustum, as brute force never draws it. A node of one position and one direction (radius
/// 0, cos θ = 1 with that direction as its normal: a single view, in MegaViews' tree as in
/// ManyLoDs' one-view trees) takes brute force's own test ([`in_frustum`]), so it draws
/// exactly the leaves brute force draws; otherwise the center must be outside the node's
/// cone by more than its radius and the small rounding margin of [`outside_cone`]. Boxes and spheres are kept when any part may be visible, which
/// is right for inner nodes; but a leaf whose box straddles a VPL's horizon plane while its
/// center lies behind it was splatted, near and so coarse, over much of the hemisphere.
pub fn leaf_center_culled(sc: Vec3, vc: Vec3, vr: f32, n: Vec3, cos_theta: f32, cos_phi: f32) -> bool {
    if vr == 0.0 && cos_theta == 1.0 {
        return !in_frustum(n, cos_phi, cos_phi <= -1.0, sub3(sc, vc));
    }
    match cone(cos_theta, cos_phi) {
        None => false,
        Some((s_psi, c_psi)) => outside_cone(sub3(sc, vc), n, s_psi, c_psi, vr),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passes::megaviews::paraboloid::projected_pixels;

    #[test]
    fn half_sqrt3_is_the_rounded_constant() {
        assert_eq!(HALF_SQRT3, 3f32.sqrt() * 0.5);
        assert_eq!(HALF_SQRT3.to_bits(), 0x3F5D_B3D7);
    }

    /// The algebraic size bounds the angle-based one it replaces and stays close to it.
    #[test]
    fn projected_size_bounds_the_angular_formula() {
        let mut worst: f32 = 1.0;
        for i in 0..2000 {
            let f = |k: u32| ((i * 7919 + k * 104_729) % 1000) as f32 / 1000.0;
            let sc = Vec3::new(f(1) * 60.0 - 30.0, f(2) * 60.0 - 30.0, f(3) * 60.0 - 30.0);
            let (sr, vr) = (f(4) * 2.0, f(5) * 2.0);
            let vs = sc;
            let len = vs.length();
            let d = (len - vr).max(0.0);
            if d <= sr * 1.01 {
                continue;
            }
            let beta = (sr / d).asin();
            let alpha = (vs.x.abs() / len).acos();
            let wob = (vr / len).min(1.0).asin();
            let angular = projected_pixels((alpha + wob).min(std::f32::consts::FRAC_PI_2), beta, 16);
            let ours = projected_size(sc, sr, Vec3::ZERO, vr, 16);
            assert!(ours >= angular * (1.0 - 1e-4), "{ours} < {angular}");
            worst = worst.max(ours / angular.max(1e-9));
        }
        assert!(worst < 1.6, "{worst}");
    }

    #[test]
    fn splat_levels() {
        assert_eq!(splat_level(0.5, 16), 0);
        assert_eq!(splat_level(1.0, 16), 0);
        assert_eq!(splat_level(1.5, 16), 1);
        assert_eq!(splat_level(3.9, 16), 2);
        assert_eq!(splat_level(f32::INFINITY, 16), 4);
    }

    #[test]
    fn cull_matches_the_angle_form() {
        // A view looking along +x with θ = 0, φ = 0.3: a sphere straight behind is culled,
        // one in front is not, one just outside the cone edge is culled only when far enough.
        let (n, ct, cp) = (Vec3::X, 1.0, 0.3f32.cos());
        assert!(cull(Vec3::new(-10.0, 0.0, 0.0), 1.0, Vec3::ZERO, 0.0, n, ct, cp));
        assert!(!cull(Vec3::new(10.0, 0.0, 0.0), 1.0, Vec3::ZERO, 0.0, n, ct, cp));
        let edge = Vec3::new(10.0 * 0.5f32.cos(), 10.0 * 0.5f32.sin(), 0.0);
        let dist = 10.0 * (0.5f32 - 0.3).sin();
        assert!(cull(edge, dist * 0.9, Vec3::ZERO, 0.0, n, ct, cp));
        assert!(!cull(edge, dist * 1.1, Vec3::ZERO, 0.0, n, ct, cp));
        // θ + φ ≥ π never culls.
        assert!(!cull(Vec3::new(-10.0, 0.0, 0.0), 0.1, Vec3::ZERO, 0.0, n, -1.0, 1.0));
        assert!(!cull(Vec3::new(-10.0, 0.0, 0.0), 0.1, Vec3::ZERO, 0.0, n, 0.0, 0.0));
        // θ = 2.53, φ = π: θ + φ wraps past π, which must still count as covering all.
        assert!(!cull(
            Vec3::new(-10.0, 0.0, 0.0),
            0.1,
            Vec3::ZERO,
            0.0,
            n,
            2.53f32.cos(),
            -1.0
        ));
    }
}
