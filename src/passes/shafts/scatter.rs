//! Physically based single scattering in a homogeneous medium (seed Eq. 5.1–5.2) with
//! visibility factored out, and the average visibility V̄ along each view ray by
//! (a) naive ray marching (the reference) and (b) min–max mipmaps over the shadow map.
//!
//! Eq. 5.2 with a directional light (constant Lᵢ, phase f = p(g, cos θ)):
//! L = σt ρ f Lᵢ ∫₀ˢ e^(−tσt) dt · V̄ = ρ f Lᵢ (1 − e^(−σt s)) · V̄, V̄ = s⁻¹ ∫₀ˢ V(x_t) dt.

use glam::Vec3;

use super::error::{ShaftsError, check_range};
use super::map::Map;
use super::shadow_map::ShadowMap;
use crate::camera::Camera;

/// A homogeneous participating medium.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Medium {
    /// Extinction coefficient σt (1/world unit), ≥ 0.
    pub sigma_t: f32,
    /// Scattering albedo ρ ∈ [0, 1].
    pub albedo: f32,
    /// Henyey–Greenstein asymmetry g ∈ (−1, 1).
    pub g: f32,
}

impl Medium {
    pub fn validate(&self) -> Result<(), ShaftsError> {
        check_range("sigma_t", self.sigma_t, 0.0, 1e6)?;
        check_range("albedo", self.albedo, 0.0, 1.0)?;
        check_range("g", self.g, -0.999, 0.999)
    }

    /// In-scattered radiance with full visibility over a ray of length `s`, for light of
    /// radiance `le` and cos θ = view direction · direction toward the light.
    pub fn unshadowed(&self, cos_theta: f32, s: f32, le: f32) -> f32 {
        // −expm1 keeps precision for σt·s ≪ 1.
        self.albedo * hg_phase(self.g, cos_theta) * le * -(-self.sigma_t * s).exp_m1()
    }

    /// Eq. 5.2: the unshadowed integral times the average visibility.
    pub fn inscatter(&self, cos_theta: f32, s: f32, le: f32, avg_visibility: f32) -> f32 {
        self.unshadowed(cos_theta, s, le) * avg_visibility
    }
}

/// Henyey–Greenstein phase function, normalized over the sphere:
/// p = (1 − g²) / (4π (1 + g² − 2g cos θ)^{3/2}); g > 0 scatters forward (cos θ = 1 when
/// looking straight into the light).
pub fn hg_phase(g: f32, cos_theta: f32) -> f32 {
    let d = 1.0 + g * g - 2.0 * g * cos_theta;
    (1.0 - g * g) / (4.0 * std::f32::consts::PI * d * d.sqrt())
}

/// Ray length s per pixel from a Vulkan depth buffer of `cam` (z/w ∈ [0, 1] as
/// [`Camera::proj`]): view depth d = n·f / (f − z(f − n)), s = d / (ray · F).
/// Background (z = 1) gives the far distance.
pub fn ray_lengths_from_depth(cam: &Camera, depth: &Map, near: f32, far: f32) -> Map {
    let mut out = depth.clone();
    for j in 0..depth.height {
        for i in 0..depth.width {
            let z = depth.get(i, j).clamp(0.0, 1.0);
            let d = near * far / (far - z * (far - near));
            out.set(i, j, d / cam.ray_dir(i, j).dot(cam.forward));
        }
    }
    out
}

fn check_pixels(cam: &Camera, ray_len: &Map) -> Result<(), ShaftsError> {
    if (cam.width, cam.height) != (ray_len.width, ray_len.height) {
        return Err(ShaftsError::Param(format!(
            "ray-length map {}x{} does not match the camera {}x{}",
            ray_len.width, ray_len.height, cam.width, cam.height
        )));
    }
    if let Some(k) = ray_len.data.iter().position(|s| !s.is_finite() || *s < 0.0) {
        return Err(ShaftsError::Param(format!(
            "ray length of pixel {k} is negative or not finite"
        )));
    }
    Ok(())
}

/// Naive reference: V̄ = (1/N) Σ_k V(eye + s (k + ½)/N · ω), N = `steps`.
pub fn visibility_naive(
    sm: &ShadowMap,
    cam: &Camera,
    ray_len: &Map,
    steps: u32,
    bias: f32,
) -> Result<Map, ShaftsError> {
    check_pixels(cam, ray_len)?;
    if steps == 0 {
        return Err(ShaftsError::Param("naive steps must be ≥ 1".into()));
    }
    let mut out = ray_len.clone();
    for j in 0..cam.height {
        for i in 0..cam.width {
            let (dir, s) = (cam.ray_dir(i, j), ray_len.get(i, j));
            let lit: f32 = (0..steps)
                .map(|k| sm.visibility(cam.eye + dir * (s * (k as f32 + 0.5) / steps as f32), bias))
                .sum();
            out.set(i, j, lit / steps as f32);
        }
    }
    Ok(out)
}

/// Min–max mipmaps of a depth map: level l texel (bx, by) holds the min and max over
/// texels [bx·2ˡ, (bx+1)·2ˡ) × [by·2ˡ, (by+1)·2ˡ) (clipped to the map), up to 1×1.
#[derive(Clone, Debug)]
pub struct MinMaxMips {
    /// levels[l] = (width, height, min, max).
    pub levels: Vec<(u32, u32, Vec<f32>, Vec<f32>)>,
}

impl MinMaxMips {
    pub fn build(depth: &Map) -> Self {
        let mut levels = vec![(depth.width, depth.height, depth.data.clone(), depth.data.clone())];
        while let Some((w, h, mn, mx)) = levels.last().filter(|l| l.0 > 1 || l.1 > 1) {
            let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
            let (mut nmn, mut nmx) = (vec![f32::MAX; (nw * nh) as usize], vec![f32::MIN; (nw * nh) as usize]);
            for y in 0..*h {
                for x in 0..*w {
                    let (s, d) = ((y * w + x) as usize, ((y / 2) * nw + x / 2) as usize);
                    nmn[d] = nmn[d].min(mn[s]);
                    nmx[d] = nmx[d].max(mx[s]);
                }
            }
            levels.push((nw, nh, nmn, nmx));
        }
        Self { levels }
    }
}

/// The parameter range τ ∈ [t0, t1] where a + τ·d lies in [lo, hi) (half-open so a ray on
/// a texel boundary belongs to one texel only).
fn slab(a: f32, d: f32, lo: f32, hi: f32, t0: f32, t1: f32) -> (f32, f32) {
    if d == 0.0 {
        return if a >= lo && a < hi { (t0, t1) } else { (1.0, 0.0) };
    }
    let (ta, tb) = ((lo - a) / d, (hi - a) / d);
    (t0.max(ta.min(tb)), t1.min(ta.max(tb)))
}

/// Lit fraction of the texel-space segment a + τ(b − a), τ ∈ [0, 1], computed exactly
/// (the continuous integral of the piecewise-constant shadow test) by descending the
/// min–max mipmaps: a block whose minimum depth is ≥ the segment's largest depth there
/// (minus bias) is fully lit, one whose maximum is < the smallest depth fully shadowed;
/// mixed blocks descend to their 4 children and single texels are split exactly where
/// the (linear) segment depth crosses the texel depth.
pub fn segment_lit_fraction(mips: &MinMaxMips, a: Vec3, b: Vec3, bias: f32) -> f32 {
    let d = b - a;
    let top = mips.levels.len() - 1;
    let (w0, h0) = (mips.levels[0].0 as f32, mips.levels[0].1 as f32);
    // Outside the map counts as lit.
    let (r0, r1) = slab(a.x, d.x, 0.0, w0, 0.0, 1.0);
    let (r0, r1) = slab(a.y, d.y, 0.0, h0, r0, r1);
    let inside = (r1 - r0).max(0.0);
    let mut lit = 1.0 - inside;
    if inside <= 0.0 {
        return 1.0;
    }
    // Explicit stack like the GPU traversal: (level, block x, block y).
    let mut stack = vec![(top, 0u32, 0u32)];
    while let Some((l, bx, by)) = stack.pop() {
        let (w, _, mn, mx) = &mips.levels[l];
        let size = (1u32 << l) as f32;
        let (x0, y0) = (bx as f32 * size, by as f32 * size);
        let (t0, t1) = slab(a.x, d.x, x0, (x0 + size).min(w0), r0, r1);
        let (t0, t1) = slab(a.y, d.y, y0, (y0 + size).min(h0), t0, t1);
        if t1 <= t0 {
            continue;
        }
        let (za, zb) = (a.z + t0 * d.z, a.z + t1 * d.z);
        let k = (by * w + bx) as usize;
        if za.max(zb) <= mn[k] + bias {
            lit += t1 - t0;
        } else if za.min(zb) > mx[k] + bias {
        } else if l == 0 {
            // Lit where a.z + τ d.z ≤ zs + bias: a half-line in τ.
            let zs = mn[k] + bias;
            let tc = (zs - a.z) / d.z; // d.z ≠ 0 here, else the block was resolved above
            lit += if d.z > 0.0 { tc - t0 } else { t1 - tc }.clamp(0.0, t1 - t0);
        } else {
            for cy in 0..2 {
                for cx in 0..2 {
                    let (nx, ny) = (bx * 2 + cx, by * 2 + cy);
                    if nx < mips.levels[l - 1].0 && ny < mips.levels[l - 1].1 {
                        stack.push((l - 1, nx, ny));
                    }
                }
            }
        }
    }
    lit
}

/// Accelerated V̄ per pixel with min–max mipmaps. It computes the exact continuous
/// average of the shadow test, which the naive N-step march converges to: per pixel
/// |V̄_naive − V̄_minmax| ≤ K / (2N) for a ray with K lit/shadow transitions (midpoint
/// sampling misjudges at most half a step per transition).
pub fn visibility_minmax(
    sm: &ShadowMap,
    mips: &MinMaxMips,
    cam: &Camera,
    ray_len: &Map,
    bias: f32,
) -> Result<Map, ShaftsError> {
    check_pixels(cam, ray_len)?;
    let mut out = ray_len.clone();
    for j in 0..cam.height {
        for i in 0..cam.width {
            let end = cam.eye + cam.ray_dir(i, j) * ray_len.get(i, j);
            let v = segment_lit_fraction(mips, sm.to_texel(cam.eye), sm.to_texel(end), bias);
            out.set(i, j, v);
        }
    }
    Ok(out)
}

/// The homogeneous scattering image: Eq. 5.2 per pixel from V̄ and the ray lengths.
pub fn scatter_image(medium: &Medium, light_dir: Vec3, le: f32, cam: &Camera, ray_len: &Map, vis: &Map) -> Map {
    let l = light_dir.normalize();
    Map::from_fn(cam.width, cam.height, |i, j| {
        medium.inscatter(cam.ray_dir(i, j).dot(l), ray_len.get(i, j), le, vis.get(i, j))
    })
    .expect("camera sizes are valid map sizes")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passes::shafts::shadow_map::LightView;

    #[test]
    fn henyey_greenstein_integrates_to_one() {
        for g in [-0.7f32, 0.0, 0.3, 0.9] {
            // ∫ p dω = 2π ∫₋₁¹ p(μ) dμ, midpoint rule (f64 accumulation).
            let n = 200_000;
            let sum: f64 = (0..n)
                .map(|k| hg_phase(g, -1.0 + 2.0 * (k as f32 + 0.5) / n as f32) as f64)
                .sum();
            let integral = 2.0 * std::f64::consts::PI * sum * 2.0 / n as f64;
            assert!((integral - 1.0).abs() < 2e-3, "g = {g}: {integral}");
        }
        assert!((hg_phase(0.0, 0.3) - 1.0 / (4.0 * std::f32::consts::PI)).abs() < 1e-7);
        assert!(hg_phase(0.5, 1.0) > hg_phase(0.5, -1.0));
    }

    #[test]
    fn closed_form_matches_numerical_integration_of_eq_5_1() {
        let m = Medium {
            sigma_t: 0.7,
            albedo: 0.8,
            g: 0.4,
        };
        let (s, le, cos) = (3.0f32, 2.0, 0.25);
        let n = 100_000;
        let f = hg_phase(m.g, cos) as f64;
        // Eq. 5.1 with V = 1, then with V = 1 on the first 40 % of the ray: Eq. 5.2 factors
        // V̄ = 0.4 out, which is exact only when V is constant, so check V = 1 only.
        let dt = s as f64 / n as f64;
        let num: f64 = (0..n)
            .map(|k| (-(k as f64 + 0.5) * dt * m.sigma_t as f64).exp())
            .sum::<f64>()
            * dt
            * (m.sigma_t * m.albedo * le) as f64
            * f;
        let closed = m.unshadowed(cos, s, le) as f64;
        assert!((num - closed).abs() < 1e-5 * closed, "{num} vs {closed}");
        assert!((m.inscatter(cos, s, le, 0.25) as f64 - 0.25 * closed).abs() < 1e-6);
        let clear = Medium { sigma_t: 0.0, ..m };
        assert_eq!(clear.unshadowed(cos, s, le), 0.0);
        assert!(Medium { g: 1.0, ..m }.validate().is_err());
        assert!(Medium { albedo: f32::NAN, ..m }.validate().is_err());
    }

    /// A 64² shadow map over the box [−2, 2]³, light from the top: a square roof at depth
    /// 0.3 over texels 16..48 with a 8×8 hole, ground (depth 0.9) elsewhere.
    fn hand_made() -> (ShadowMap, Camera) {
        let light = LightView::fit(Vec3::new(0.2, 1.0, 0.1), Vec3::splat(-2.0), Vec3::splat(2.0)).unwrap();
        let depth = Map::from_fn(64, 64, |i, j| {
            let roof = (16..48).contains(&i) && (16..48).contains(&j);
            let hole = (28..36).contains(&i) && (30..38).contains(&j);
            if roof && !hole { 0.3 } else { 0.9 }
        })
        .unwrap();
        let cam = Camera::look_at(
            Vec3::new(3.0, -0.5, 3.5),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::Y,
            60.0,
            32,
            24,
        )
        .unwrap();
        (ShadowMap { light, depth }, cam)
    }

    #[test]
    fn minmax_mipmaps_agree_with_naive_marching() {
        let (sm, cam) = hand_made();
        let ray_len = Map::from_fn(32, 24, |i, j| 4.0 + 0.1 * ((i * 7 + j * 3) % 11) as f32).unwrap();
        let mips = MinMaxMips::build(&sm.depth);
        assert_eq!(mips.levels.len(), 7);
        assert_eq!(mips.levels[6].2[0], 0.3);
        assert_eq!(mips.levels[6].3[0], 0.9);
        let n = 1024;
        let naive = visibility_naive(&sm, &cam, &ray_len, n, 1e-4).unwrap();
        let fast = visibility_minmax(&sm, &mips, &cam, &ray_len, 1e-4).unwrap();
        let mut max_err = 0.0f32;
        let mut mean = 0.0;
        for (a, b) in naive.data.iter().zip(&fast.data) {
            max_err = max_err.max((a - b).abs());
            mean += (a - b).abs() / naive.data.len() as f32;
        }
        // A ray crosses at most 4 roof/hole edges: |Δ| ≤ 4 / (2N).
        assert!(max_err <= 2.0 / n as f32 + 1e-5, "max {max_err}");
        assert!(mean < 2e-4, "mean {mean}");
        // The scene is not trivial: some rays are partly shadowed.
        assert!(fast.data.iter().any(|&v| v > 0.05 && v < 0.95));
    }

    #[test]
    fn segment_fraction_hand_checks() {
        let depth = Map::from_fn(8, 8, |i, _| if i < 4 { 0.5 } else { 1.0 }).unwrap();
        let mips = MinMaxMips::build(&depth);
        // Horizontal segment at depth 0.75 from u = 0 to 8: shadowed over u < 4 → ½ lit.
        let f = segment_lit_fraction(&mips, Vec3::new(0.0, 3.5, 0.75), Vec3::new(8.0, 3.5, 0.75), 0.0);
        assert!((f - 0.5).abs() < 1e-6, "{f}");
        // Depth z = u/4 from u = 0 to 8: lit while z ≤ 0.5 (u ≤ 2) over the 0.5 texels,
        // then z ∈ [1, 2] > 1 over the 1.0 texels is shadowed: ¼ of the segment.
        let f = segment_lit_fraction(&mips, Vec3::new(0.0, 1.5, 0.0), Vec3::new(8.0, 1.5, 2.0), 0.0);
        assert!((f - 0.25).abs() < 1e-6, "{f}");
        // z = u/16 (0 → 0.5): all lit.
        let f = segment_lit_fraction(&mips, Vec3::new(0.0, 1.5, 0.0), Vec3::new(8.0, 1.5, 0.5), 0.0);
        assert!((f - 1.0).abs() < 1e-6, "{f}");
        // Leaving the map: the outside half is lit.
        let f = segment_lit_fraction(&mips, Vec3::new(0.0, 1.5, 0.9), Vec3::new(0.0, -6.5, 0.9), 0.0);
        assert!((f - (1.0 - 1.5 / 8.0)).abs() < 1e-6, "{f}");
        // Parallel to the light on a texel boundary: counted once.
        let f = segment_lit_fraction(&mips, Vec3::new(4.0, 4.0, 0.0), Vec3::new(4.0, 4.0, 0.9), 0.0);
        assert!((f - 1.0).abs() < 1e-6, "{f}");
    }
}
