//! Accelerated average visibility by epipolar rectification and 1D min–max trees (the
//! approach of Chen et al. 2011 the seed builds on). With a directional light every view
//! ray projects into the shadow map as a half-line from the epipole (the eye's texel
//! position), so the shadow-map texels along `slices` lines through the epipole are laid
//! out as rows; a ray snaps to its nearest row and its lit fraction is the exact
//! integral of the piecewise-constant shadow test along that row, found by descending the
//! row's 1D min–max tree. Unlike 2D min–max blocks, a 1D node only mixes texels the ray
//! actually crosses, so long rays resolve in a few nodes.
//!
//! Tolerance: the only approximation is the angular snap to the nearest row — at
//! distance r from the epipole the row is within r·π/slices texels of the true line —
//! so V̄ equals the exact (2D) lit fraction except near shadow boundaries the ray passes
//! within that distance of; tests and `bench shafts` report the difference to naive
//! ray marching.

use glam::{Vec2, Vec3};

use super::error::ShaftsError;
use super::map::Map;
use super::shadow_map::ShadowMap;
use crate::camera::Camera;

/// Rows beyond a row's last texel hold this depth: lit (outside the map is lit).
pub const FAR: f32 = 3.0e38;

/// The rectified shadow map and its 1D min–max levels.
#[derive(Clone, Debug)]
pub struct EpipolarMips {
    pub slices: u32,
    /// Samples per row (level-0 row length).
    pub samples: u32,
    pub epipole: Vec2,
    /// Per row: r of its first sample's start (distance from the epipole, texels).
    pub r_start: Vec<f32>,
    /// levels[l] = (row length, min, max), rows concatenated.
    pub levels: Vec<(u32, Vec<f32>, Vec<f32>)>,
}

/// Row k's direction.
pub fn slice_dir(k: u32, slices: u32) -> Vec2 {
    let a = k as f32 * (std::f32::consts::TAU / slices as f32);
    Vec2::new(a.cos(), a.sin())
}

/// Every row's direction (the GPU reads this table, so both sides sample the same texels).
pub fn slice_dirs(slices: u32) -> Vec<[f32; 2]> {
    (0..slices).map(|k| slice_dir(k, slices).into()).collect()
}

/// The parameter interval [r0, r1] of the half-line e + r·u (r ≥ 0) inside [0, n)².
pub fn row_range(e: Vec2, u: Vec2, n: f32) -> (f32, f32) {
    let (mut r0, mut r1) = (0.0f32, f32::MAX);
    for (p, d) in [(e.x, u.x), (e.y, u.y)] {
        if d.abs() < 1e-12 {
            if !(0.0..n).contains(&p) {
                return (1.0, 0.0);
            }
        } else {
            let (ta, tb) = ((0.0 - p) / d, (n - p) / d);
            r0 = r0.max(ta.min(tb));
            r1 = r1.min(ta.max(tb));
        }
    }
    (r0, r1)
}

/// The most epipolar slices: one workgroup row each in the rectification, and Vulkan
/// guarantees 65,535 workgroups per dispatch dimension.
pub const MAX_SLICES: u32 = 65_535;

pub fn check_slices(slices: u32) -> Result<(), ShaftsError> {
    if !(8..=MAX_SLICES).contains(&slices) {
        return Err(ShaftsError::Param(format!(
            "epipolar slices {slices}: 8..={MAX_SLICES} (the GPU builds a row per workgroup row, at most 65,535)"
        )));
    }
    Ok(())
}

impl EpipolarMips {
    /// Rectifies the square shadow map `depth` around `epipole` (texel coordinates).
    pub fn build(depth: &Map, epipole: Vec2, slices: u32) -> Result<Self, ShaftsError> {
        check_slices(slices)?;
        if depth.width != depth.height || !epipole.is_finite() {
            return Err(ShaftsError::Param(
                "epipolar rectification needs a square map and a finite epipole".into(),
            ));
        }
        let n = depth.width;
        let samples = (n as f32 * std::f32::consts::SQRT_2).ceil() as u32 + 2;
        let mut r_start = Vec::with_capacity(slices as usize);
        let mut row = vec![FAR; (slices * samples) as usize];
        for k in 0..slices {
            let u = slice_dir(k, slices);
            let (r0, r1) = row_range(epipole, u, n as f32);
            r_start.push(r0);
            if r1 <= r0 {
                continue;
            }
            let count = ((r1 - r0).ceil() as u32).min(samples);
            for m in 0..count {
                let p = epipole + u * (r0 + m as f32 + 0.5);
                let (x, y) = (
                    p.x.floor().clamp(0.0, n as f32 - 1.0),
                    p.y.floor().clamp(0.0, n as f32 - 1.0),
                );
                row[(k * samples + m) as usize] = depth.get(x as u32, y as u32);
            }
        }
        let mut levels = vec![(samples, row.clone(), row)];
        while levels.last().expect("level 0").0 > 1 {
            let (len, mn, mx) = levels.last().expect("nonempty");
            let nl = len.div_ceil(2);
            let (mut nmn, mut nmx) = (
                vec![f32::MAX; (slices * nl) as usize],
                vec![f32::MIN; (slices * nl) as usize],
            );
            for k in 0..slices {
                for m in 0..*len {
                    let (s, d) = ((k * len + m) as usize, (k * nl + m / 2) as usize);
                    nmn[d] = nmn[d].min(mn[s]);
                    nmx[d] = nmx[d].max(mx[s]);
                }
            }
            levels.push((nl, nmn, nmx));
        }
        Ok(Self {
            slices,
            samples,
            epipole,
            r_start,
            levels,
        })
    }

    /// Lit fraction of a ray from the epipole whose projection has 2D direction `d2`
    /// (texels), 2D length `len` and light depth z(r) = za + r·dz (r in texels).
    pub fn lit_fraction(&self, d2: Vec2, len: f32, za: f32, dz: f32, bias: f32) -> f32 {
        let theta = d2.y.atan2(d2.x);
        let kf = (theta / std::f32::consts::TAU * self.slices as f32).round();
        let k = (kf as i64).rem_euclid(self.slices as i64) as u32;
        let r0 = self.r_start[k as usize];
        // Before the row's first texel the ray is outside the map: lit.
        let mut lit = r0.clamp(0.0, len);
        let top = self.levels.len() - 1;
        let mut stack = vec![(top, 0u32)];
        while let Some((l, i)) = stack.pop() {
            let (rowlen, mn, mx) = &self.levels[l];
            let size = (1u32 << l) as f32;
            let (a, b) = ((r0 + i as f32 * size).max(0.0), (r0 + (i as f32 + 1.0) * size).min(len));
            if b <= a {
                continue;
            }
            let (z0, z1) = (za + a * dz, za + b * dz);
            let o = (k * rowlen + i) as usize;
            if z0.max(z1) <= mn[o] + bias {
                lit += b - a;
            } else if z0.min(z1) > mx[o] + bias {
            } else if l == 0 {
                let zs = mn[o] + bias;
                let rc = (zs - za) / dz; // dz ≠ 0 here, else the node was resolved above
                lit += if dz > 0.0 { rc - a } else { b - rc }.clamp(0.0, b - a);
            } else {
                let child = self.levels[l - 1].0;
                for c in 0..2 {
                    let ci = 2 * i + c;
                    if ci < child {
                        stack.push((l - 1, ci));
                    }
                }
            }
        }
        lit / len
    }
}

/// The rows (first, count; mod `slices`) that the rays of `cam` can snap to: the
/// projections of the view frustum's rays into the light's texel plane form the cone
/// spanned by the four corner rays, so its angular interval (plus a row of margin each
/// side) is all that needs rectifying — or every row when the cone holds the light
/// direction (the projected cone then surrounds the epipole).
pub fn rows_in_view(sm: &ShadowMap, cam: &Camera, slices: u32) -> (u32, u32) {
    let a = sm.to_texel(cam.eye);
    let corner = |x: f32, y: f32| {
        let b = sm.to_texel(cam.eye + cam.ray_dir_at(x, y));
        Vec2::new(b.x - a.x, b.y - a.y)
    };
    let (w, h) = (cam.width as f32, cam.height as f32);
    let cs = [corner(0.0, 0.0), corner(w, 0.0), corner(w, h), corner(0.0, h)];
    if cs.iter().any(|c| c.length() < 1e-6) {
        return (0, slices);
    }
    let a0 = cs[0].y.atan2(cs[0].x);
    let (mut lo, mut hi) = (0.0f32, 0.0f32);
    for c in &cs[1..] {
        let mut d = c.y.atan2(c.x) - a0;
        while d > std::f32::consts::PI {
            d -= std::f32::consts::TAU;
        }
        while d <= -std::f32::consts::PI {
            d += std::f32::consts::TAU;
        }
        lo = lo.min(d);
        hi = hi.max(d);
    }
    if hi - lo >= std::f32::consts::PI - 1e-3 {
        return (0, slices);
    }
    let per = slices as f32 / std::f32::consts::TAU;
    let k0 = ((a0 + lo) * per).floor() as i64 - 1;
    let k1 = ((a0 + hi) * per).ceil() as i64 + 1;
    let count = ((k1 - k0 + 1) as u32).min(slices);
    (k0.rem_euclid(slices as i64) as u32, count)
}

/// V̄ per pixel by the epipolar 1D min–max trees (`mips` built around this camera's
/// epipole in `sm`).
pub fn visibility_epipolar(
    sm: &ShadowMap,
    mips: &EpipolarMips,
    cam: &Camera,
    ray_len: &Map,
    bias: f32,
) -> Result<Map, ShaftsError> {
    let mut out = ray_len.clone();
    let a = sm.to_texel(cam.eye);
    for j in 0..cam.height {
        for i in 0..cam.width {
            let b = sm.to_texel(cam.eye + cam.ray_dir(i, j) * ray_len.get(i, j));
            out.set(i, j, ray_visibility(sm, mips, a, b, bias));
        }
    }
    Ok(out)
}

/// One ray from texel-space point `a` (the epipole) to `b`.
pub fn ray_visibility(sm: &ShadowMap, mips: &EpipolarMips, a: Vec3, b: Vec3, bias: f32) -> f32 {
    let d2 = Vec2::new(b.x - a.x, b.y - a.y);
    let len = d2.length();
    if len < 1e-4 {
        // Parallel to the light: the whole ray sits over one texel; midpoint test.
        return super::shadow_map::lit_at(&sm.depth, (a + b) * 0.5, bias);
    }
    mips.lit_fraction(d2, len, a.z, (b.z - a.z) / len, bias)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pixel's ray snaps to a row inside `rows_in_view`.
    #[test]
    fn rows_in_view_hold_every_pixels_row() {
        use crate::passes::shafts::shadow_map::LightView;
        let depth = Map::new(64, 64, 1.0).unwrap();
        for (eye, target, light) in [
            (
                Vec3::new(-9.0, 3.0, 1.0),
                Vec3::new(5.0, 4.0, 0.0),
                Vec3::new(0.3, 1.0, 0.1),
            ),
            (
                Vec3::new(0.0, 2.0, 0.0),
                Vec3::new(0.1, 9.0, 0.2),
                Vec3::new(0.3, 1.0, 0.1),
            ),
            (
                Vec3::new(4.0, 8.0, -3.0),
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(-0.5, 0.4, 0.7),
            ),
        ] {
            let cam = Camera::look_at(eye, target, Vec3::Y, 60.0, 40, 30).unwrap();
            let light = LightView::fit(light, Vec3::splat(-10.0), Vec3::splat(10.0)).unwrap();
            let sm = ShadowMap {
                light,
                depth: depth.clone(),
            };
            let slices = 512;
            let (k0, n) = rows_in_view(&sm, &cam, slices);
            let a = sm.to_texel(cam.eye);
            for j in 0..30 {
                for i in 0..40 {
                    let b = sm.to_texel(cam.eye + cam.ray_dir(i, j));
                    let d = Vec2::new(b.x - a.x, b.y - a.y);
                    let k = ((d.y.atan2(d.x) / std::f32::consts::TAU * slices as f32).round() as i64)
                        .rem_euclid(slices as i64) as u32;
                    assert!(
                        (k + slices - k0) % slices < n,
                        "pixel ({i}, {j}) row {k} outside {k0}+{n}"
                    );
                }
            }
        }
    }

    #[test]
    fn slice_counts_fit_a_dispatch() {
        assert!(check_slices(8).is_ok() && check_slices(MAX_SLICES).is_ok());
        for bad in [0, 7, MAX_SLICES + 1] {
            let e = check_slices(bad).expect_err("out of range").to_string();
            assert!(e.contains(&format!("slices {bad}")) && e.contains("65535"), "{e}");
        }
    }

    #[test]
    fn rows_cover_the_map_and_hold_its_texels() {
        let n = 16;
        let depth = Map::from_fn(n, n, |i, j| (i * 100 + j) as f32).unwrap();
        for e in [Vec2::new(8.3, 7.7), Vec2::new(-5.0, 3.0), Vec2::new(30.0, 40.0)] {
            let m = EpipolarMips::build(&depth, e, 64).unwrap();
            for k in 0..64 {
                let u = slice_dir(k, 64);
                let (r0, r1) = row_range(e, u, n as f32);
                for s in 0..m.samples {
                    let v = m.levels[0].1[(k * m.samples + s) as usize];
                    let r = r0 + s as f32 + 0.5;
                    if r1 > r0 && r < r1 - 0.5 {
                        let p = e + u * r;
                        assert_eq!(
                            v,
                            depth.get(p.x.floor() as u32, p.y.floor() as u32),
                            "row {k} sample {s}"
                        );
                    }
                }
            }
            // The top level holds each row's min and max.
            let top = m.levels.last().unwrap();
            assert_eq!(top.0, 1);
        }
    }

    /// A lit map with one shadowing wall across x = 10..12: a ray from the epipole along
    /// +x below the wall's depth is lit before it and shadowed over the wall texels only.
    #[test]
    fn lit_fraction_is_exact_along_a_row() {
        let n = 32;
        let depth = Map::from_fn(n, n, |i, _| if (10..12).contains(&i) { 0.2 } else { 1.0 }).unwrap();
        let e = Vec2::new(2.5, 16.5);
        let m = EpipolarMips::build(&depth, e, 256).unwrap();
        // Row 0 points along +x; the ray runs 20 texels at depth 0.5 (> 0.2: behind the wall).
        let v = m.lit_fraction(Vec2::X, 20.0, 0.5, 0.0, 0.0);
        // Texels 10, 11 cover r ∈ [7.5, 9.5): 2 of 20 texels shadowed.
        assert!((v - 0.9).abs() < 1e-5, "{v}");
        // A ray above the wall (depth 0.1 < 0.2) is fully lit.
        assert!((m.lit_fraction(Vec2::X, 20.0, 0.1, 0.0, 0.0) - 1.0).abs() < 1e-6);
        // Descending slowly: z = 0.1 + 0.01·r reaches the wall's 0.2 only at r = 10,
        // past the wall (r < 9.5): fully lit.
        let v = m.lit_fraction(Vec2::X, 20.0, 0.1, 0.01, 0.0);
        assert!((v - 1.0).abs() < 1e-5, "{v}");
        let v = m.lit_fraction(Vec2::X, 20.0, 0.1, 0.015, 0.0);
        // z = 0.2 at r = 6.67, before the wall: shadowed over the whole wall [7.5, 9.5).
        assert!((v - 0.9).abs() < 1e-5, "{v}");
    }
}
