//! Image comparison: PSNR and SSIM (Wang et al. 2004: 8-bit luma, 11×11 Gaussian window
//! σ = 1.5, K1 = 0.01, K2 = 0.03), as used for the seed's render-quality measures.

/// Errors of image comparison.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("{path}: {source}")]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("image sizes differ: {0}x{1} vs {2}x{3}")]
    Size(u32, u32, u32, u32),
}

/// PSNR over RGB in dB (infinite for identical images) and mean SSIM of the luma.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    pub psnr_db: f64,
    pub ssim: f64,
}

fn luma(p: &[u8]) -> f64 {
    0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
}

/// Compares two RGB8 images of equal size.
pub fn compare_rgb8(w: u32, h: u32, a: &[u8], b: &[u8]) -> Comparison {
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        / a.len().max(1) as f64;
    let psnr_db = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    let (w, h) = (w as usize, h as usize);
    let la: Vec<f64> = a.chunks_exact(3).map(luma).collect();
    let lb: Vec<f64> = b.chunks_exact(3).map(luma).collect();
    let g: Vec<f64> = (-5..=5)
        .map(|i: i32| (-(i * i) as f64 / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let gs: f64 = g.iter().sum();
    let g: Vec<f64> = g.iter().map(|v| v / gs).collect();
    let (c1, c2) = ((0.01 * 255.0f64).powi(2), (0.03 * 255.0f64).powi(2));
    let (mut sum, mut count) = (0.0, 0usize);
    // Windows fully inside the image; images smaller than the window count as one window.
    let r = 5usize;
    if w <= 2 * r || h <= 2 * r {
        let n = la.len().max(1) as f64;
        let (ma, mb) = (la.iter().sum::<f64>() / n, lb.iter().sum::<f64>() / n);
        let va = la.iter().map(|v| (v - ma).powi(2)).sum::<f64>() / n;
        let vb = lb.iter().map(|v| (v - mb).powi(2)).sum::<f64>() / n;
        let cov = la.iter().zip(&lb).map(|(x, y)| (x - ma) * (y - mb)).sum::<f64>() / n;
        let ssim = ((2.0 * ma * mb + c1) * (2.0 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
        return Comparison { psnr_db, ssim };
    }
    for y in r..h - r {
        for x in r..w - r {
            let (mut ma, mut mb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (j, gy) in g.iter().enumerate() {
                for (i, gx) in g.iter().enumerate() {
                    let o = (y + j - r) * w + (x + i - r);
                    let wgt = gy * gx;
                    let (p, q) = (la[o], lb[o]);
                    ma += wgt * p;
                    mb += wgt * q;
                    saa += wgt * p * p;
                    sbb += wgt * q * q;
                    sab += wgt * p * q;
                }
            }
            let (va, vb, cov) = (saa - ma * ma, sbb - mb * mb, sab - ma * mb);
            sum += ((2.0 * ma * mb + c1) * (2.0 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            count += 1;
        }
    }
    Comparison {
        psnr_db,
        ssim: sum / count as f64,
    }
}

/// Loads and compares two image files.
pub fn compare_files(a: &std::path::Path, b: &std::path::Path) -> Result<Comparison, CompareError> {
    let load = |p: &std::path::Path| {
        image::open(p)
            .map(|i| i.to_rgb8())
            .map_err(|source| CompareError::Read {
                path: p.to_path_buf(),
                source,
            })
    };
    let (ia, ib) = (load(a)?, load(b)?);
    if ia.dimensions() != ib.dimensions() {
        return Err(CompareError::Size(ia.width(), ia.height(), ib.width(), ib.height()));
    }
    Ok(compare_rgb8(ia.width(), ia.height(), ia.as_raw(), ib.as_raw()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> Vec<u8> {
        let mut out = Vec::new();
        for y in 0..h {
            for x in 0..w {
                out.extend_from_slice(&[f(x, y); 3]);
            }
        }
        out
    }

    #[test]
    fn identical_images_are_perfect_and_noise_lowers_both() {
        let a = img(40, 30, |x, y| ((x * 7 + y * 3) % 256) as u8);
        let c = compare_rgb8(40, 30, &a, &a);
        assert!(c.psnr_db.is_infinite() && (c.ssim - 1.0).abs() < 1e-12);
        let b: Vec<u8> = a
            .iter()
            .enumerate()
            .map(|(i, &v)| v.saturating_add((crate::hash::hash32(i as u32) % 20) as u8))
            .collect();
        let n = compare_rgb8(40, 30, &a, &b);
        assert!(n.psnr_db > 20.0 && n.psnr_db < 40.0, "{n:?}");
        assert!(n.ssim < 0.99 && n.ssim > 0.3, "{n:?}");
        // A constant offset keeps structure: SSIM stays high, PSNR drops.
        let s: Vec<u8> = a.iter().map(|&v| v.saturating_add(10)).collect();
        let k = compare_rgb8(40, 30, &a, &s);
        assert!(k.ssim > n.ssim && (k.psnr_db - 28.1).abs() < 1.5, "{k:?}");
    }
}
