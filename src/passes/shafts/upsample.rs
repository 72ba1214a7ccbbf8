//! Depth-aware upsampling (issue #6 item 6): a term computed at 1/4 or 1/16 of the pixels
//! (half or quarter resolution per axis), brought back to full resolution guided by the
//! full-resolution depth, so it does not bleed across depth edges (a joint bilateral
//! upsampling).
//!
//! Rule: full-res pixel (i, j) of a W×H image sits at low-res continuous coordinates
//! x = (i + ½)·w/W − ½, y = (j + ½)·h/H − ½ (clamped to [0, w − 1]×[0, h − 1]); its four
//! low-res neighbors k get the bilinear weight b_k times the depth similarity
//! d_k = exp(−|z − z_k| / σ), z the full-res depth, z_k the low-res one. The result is
//! Σ b_k d_k v_k / Σ b_k d_k, or plain bilinear Σ b_k v_k where Σ b_k d_k < [`MIN_WEIGHT`]
//! (the pixel's depth matches none of its neighbors within ~9σ: a feature thinner than
//! the low-res grid, which no neighbor describes better than another).
//! With equal depths everywhere d_k = 1 and the result is exactly bilinear.

use super::error::{ShaftsError, param};
use super::map::Map;

/// Below this total weight the pixel falls back to bilinear.
pub const MIN_WEIGHT: f32 = 1e-4;

/// The four low-res taps of full-res pixel (i, j): indices and bilinear weights
/// (shared by the CPU reference and mirrored by the shader).
pub fn taps(i: u32, j: u32, full: (u32, u32), low: (u32, u32)) -> [(u32, u32, f32); 4] {
    let (lw, lh) = (low.0 as f32, low.1 as f32);
    let x = ((i as f32 + 0.5) * lw / full.0 as f32 - 0.5).clamp(0.0, lw - 1.0);
    let y = ((j as f32 + 0.5) * lh / full.1 as f32 - 0.5).clamp(0.0, lh - 1.0);
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(low.0 - 1), (y0 + 1).min(low.1 - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    [
        (x0, y0, (1.0 - fx) * (1.0 - fy)),
        (x1, y0, fx * (1.0 - fy)),
        (x0, y1, (1.0 - fx) * fy),
        (x1, y1, fx * fy),
    ]
}

pub fn check(low: &Map, low_depth: &Map, depth: &Map, sigma: f32) -> Result<(), ShaftsError> {
    if !(sigma.is_finite() && sigma > 0.0) {
        return param(format!("upsampling depth sigma {sigma} must be finite and > 0"));
    }
    if (low.width, low.height) != (low_depth.width, low_depth.height) {
        return param("low-res values and low-res depth differ in size");
    }
    if low.width > depth.width || low.height > depth.height {
        return param(format!(
            "low-res {}x{} is larger than the full-res {}x{}",
            low.width, low.height, depth.width, depth.height
        ));
    }
    Ok(())
}

/// The depth-aware upsampling of `low` (with its depths `low_depth`) to `depth`'s size.
pub fn upsample(low: &Map, low_depth: &Map, depth: &Map, sigma: f32) -> Result<Map, ShaftsError> {
    check(low, low_depth, depth, sigma)?;
    let (full, lo) = ((depth.width, depth.height), (low.width, low.height));
    Map::from_fn(depth.width, depth.height, |i, j| {
        let z = depth.get(i, j);
        let (mut num, mut den, mut bil) = (0.0f32, 0.0f32, 0.0f32);
        for (x, y, b) in taps(i, j, full, lo) {
            let v = low.get(x, y);
            let w = b * (-(z - low_depth.get(x, y)).abs() / sigma).exp();
            num += w * v;
            den += w;
            bil += b * v;
        }
        if den < MIN_WEIGHT { bil } else { num / den }
    })
}

/// Plain bilinear upsampling (the smooth-field reference).
pub fn bilinear(low: &Map, width: u32, height: u32) -> Result<Map, ShaftsError> {
    let zeros = Map::new(low.width, low.height, 0.0)?;
    upsample(low, &zeros, &Map::new(width, height, 0.0)?, 1.0)
}

/// The full-res depth at each low-res pixel center (the texel containing it): the depth
/// a low-res pass sees along its rays.
pub fn depth_at_low_res(depth: &Map, width: u32, height: u32) -> Result<Map, ShaftsError> {
    Map::from_fn(width, height, |i, j| {
        let x = ((i as f32 + 0.5) * depth.width as f32 / width as f32) as u32;
        let y = ((j as f32 + 0.5) * depth.height as f32 / height as f32) as u32;
        depth.get(x.min(depth.width - 1), y.min(depth.height - 1))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_depth_is_bilinear_and_edges_do_not_bleed() {
        let low = Map::from_fn(8, 6, |i, j| (i * i) as f32 + 0.5 * j as f32).unwrap();
        let flat = Map::new(8, 6, 3.0).unwrap();
        let up = upsample(&low, &flat, &Map::new(16, 12, 3.0).unwrap(), 0.1).unwrap();
        assert_eq!(up, bilinear(&low, 16, 12).unwrap());
        // Pixel 3 of 16 sits at low x = 1.25: bilinear between low 1 and 2.
        assert!((up.get(3, 0) - (0.75 * 1.0 + 0.25 * 4.0)).abs() < 1e-6);
        // Two depths: left near (value 0.2), right far (0.9), edge at full x = 6.
        let depth = Map::from_fn(16, 4, |i, _| if i < 6 { 1.0 } else { 10.0 }).unwrap();
        let ld = depth_at_low_res(&depth, 8, 2).unwrap();
        let lv = Map::from_fn(8, 2, |i, _| if ld.get(i, 0) < 5.0 { 0.2 } else { 0.9 }).unwrap();
        let up = upsample(&lv, &ld, &depth, 0.1).unwrap();
        for i in 0..16 {
            let want = if i < 6 { 0.2 } else { 0.9 };
            assert!((up.get(i, 1) - want).abs() < 1e-6, "pixel {i}: {}", up.get(i, 1));
        }
        assert!(bilinear(&lv, 16, 4).unwrap().get(5, 1) > 0.3, "bilinear bleeds");
        // A depth matching no neighbor falls back to bilinear.
        let odd = Map::from_fn(16, 4, |i, _| if i == 9 { 100.0 } else { depth.get(i, 0) }).unwrap();
        let up = upsample(&lv, &ld, &odd, 0.1).unwrap();
        assert_eq!(up.get(9, 1), bilinear(&lv, 16, 4).unwrap().get(9, 1));
        assert!(upsample(&lv, &ld, &depth, 0.0).is_err() && upsample(&lv, &ld, &depth, f32::NAN).is_err());
        assert!(upsample(&depth, &depth, &lv, 1.0).is_err());
    }
}
