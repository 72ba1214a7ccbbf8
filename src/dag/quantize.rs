//! Attribute quantization (seed §2.4.3) and its quality metrics (seed Table 2.2).
//!
//! Colors: clustered in CIELAB (D65), Xiang-style: the cluster centers are chosen by
//! farthest-point (k-center) clustering, which minimizes the maximum intercluster
//! distance (Xiang 1997), then refined by a few weighted Lloyd iterations to lower the mean
//! error. 2^bits clusters; 24 bits (or λ ≤ 2^bits) is lossless.
//! Normals: octahedral normal vectors with bits/2 bits per coordinate (32 ≈ lossless).

use glam::{Vec2, Vec3};
use rustc_hash::FxHashMap;

use super::attr::{color_bytes, oct_decode, oct_encode, pack_color, unpack_color, unpack_normal};

/// CIELAB under D65 (L in 0..100).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lab {
    pub l: f32,
    pub a: f32,
    pub b: f32,
}

const WHITE_D65: Vec3 = Vec3::new(0.950_47, 1.0, 1.088_83);

/// Linear sRGB → CIELAB (D65).
pub fn linear_to_lab(c: Vec3) -> Lab {
    let x = 0.412_456_4 * c.x + 0.357_576_1 * c.y + 0.180_437_5 * c.z;
    let y = 0.212_672_9 * c.x + 0.715_152_2 * c.y + 0.072_175 * c.z;
    let z = 0.019_333_9 * c.x + 0.119_192 * c.y + 0.950_304_1 * c.z;
    let f = |t: f32| {
        if t > (6.0f32 / 29.0).powi(3) {
            t.cbrt()
        } else {
            t / (3.0 * (6.0f32 / 29.0).powi(2)) + 4.0 / 29.0
        }
    };
    let (fx, fy, fz) = (f(x / WHITE_D65.x), f(y / WHITE_D65.y), f(z / WHITE_D65.z));
    Lab {
        l: 116.0 * fy - 16.0,
        a: 500.0 * (fx - fy),
        b: 200.0 * (fy - fz),
    }
}

/// CIELAB (D65) → linear sRGB (clamped to [0, 1]).
pub fn lab_to_linear(lab: Lab) -> Vec3 {
    let fy = (lab.l + 16.0) / 116.0;
    let (fx, fz) = (fy + lab.a / 500.0, fy - lab.b / 200.0);
    let inv = |t: f32| {
        if t > 6.0 / 29.0 {
            t * t * t
        } else {
            3.0 * (6.0f32 / 29.0).powi(2) * (t - 4.0 / 29.0)
        }
    };
    let (x, y, z) = (inv(fx) * WHITE_D65.x, inv(fy) * WHITE_D65.y, inv(fz) * WHITE_D65.z);
    let r = 3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z;
    let g = -0.969_266 * x + 1.876_010_8 * y + 0.041_556 * z;
    let b = 0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z;
    Vec3::new(r, g, b).clamp(Vec3::ZERO, Vec3::ONE)
}

/// CIE94 color difference, graphic arts: kL = 1, K1 = 0.045, K2 = 0.015 (kC = kH = 1).
pub fn delta_e94(p: Lab, q: Lab) -> f32 {
    let dl = p.l - q.l;
    let c1 = (p.a * p.a + p.b * p.b).sqrt();
    let c2 = (q.a * q.a + q.b * q.b).sqrt();
    let dc = c1 - c2;
    let (da, db) = (p.a - q.a, p.b - q.b);
    let dh2 = (da * da + db * db - dc * dc).max(0.0);
    let sc = 1.0 + 0.045 * c1;
    let sh = 1.0 + 0.015 * c1;
    ((dl).powi(2) + (dc / sc).powi(2) + dh2 / (sh * sh)).sqrt()
}

fn dist2(p: &Lab, q: &Lab) -> f32 {
    (p.l - q.l).powi(2) + (p.a - q.a).powi(2) + (p.b - q.b).powi(2)
}

/// A color quantizer: every input color (packed sRGB8) → its cluster's color.
pub struct ColorQuantizer {
    map: FxHashMap<u32, u32>,
    pub clusters: usize,
    /// The cluster centers (empty when lossless). A color maps to the packed sRGB8 of its
    /// nearest center, so the centers alone reproduce the mapping (for `verify`).
    pub centers: Vec<[f32; 3]>,
    labs: Vec<Lab>,
}

impl ColorQuantizer {
    /// Clusters the distinct values of `colors` into at most 2^bits colors.
    pub fn new(colors: &[u32], bits: u32) -> Result<Self, String> {
        Self::from_histogram(&histogram(colors), bits)
    }

    /// Clusters from a histogram (packed color → number of entries).
    pub fn from_histogram(counts: &FxHashMap<u32, u64>, bits: u32) -> Result<Self, String> {
        if bits == 0 || bits > 24 {
            return Err(format!("--color-bits {bits}: must be 1..=24"));
        }
        let mut distinct: Vec<(u32, u64)> = counts.iter().map(|(&c, &n)| (c, n)).collect();
        distinct.sort_unstable(); // determinism: hash order is not
        let k = 1usize << bits;
        if bits == 24 || distinct.len() <= k {
            let clusters = distinct.len();
            return Ok(Self {
                map: distinct.into_iter().map(|(c, _)| (c, c)).collect(),
                clusters,
                centers: vec![],
                labs: vec![],
            });
        }
        let labs: Vec<Lab> = distinct.iter().map(|&(c, _)| linear_to_lab(unpack_color(c))).collect();
        let centers = cluster(&labs, &distinct.iter().map(|d| d.1).collect::<Vec<_>>(), k);
        let assign = nearest_all(&labs, &centers);
        let palette: Vec<u32> = centers.iter().map(|&c| pack_color(lab_to_linear(c))).collect();
        let map = distinct
            .iter()
            .zip(&assign)
            .map(|(&(c, _), &a)| (c, palette[a]))
            .collect();
        Ok(Self {
            map,
            clusters: k,
            centers: centers.iter().map(|c| [c.l, c.a, c.b]).collect(),
            labs: centers,
        })
    }

    /// The quantizer given by recorded centers (empty = lossless).
    pub fn from_centers(centers: &[[f32; 3]]) -> Self {
        Self {
            map: FxHashMap::default(),
            clusters: centers.len(),
            centers: centers.to_vec(),
            labs: centers.iter().map(|&[l, a, b]| Lab { l, a, b }).collect(),
        }
    }

    pub fn apply(&self, c: u32) -> u32 {
        let c = c | 0xff00_0000;
        if let Some(&m) = self.map.get(&c) {
            return m;
        }
        if self.centers.is_empty() {
            return c;
        }
        pack_color(lab_to_linear(
            self.labs[nearest(&linear_to_lab(unpack_color(c)), &self.labs)],
        ))
    }
}

/// Packed color → number of entries.
pub fn histogram(colors: &[u32]) -> FxHashMap<u32, u64> {
    let mut counts: FxHashMap<u32, u64> = FxHashMap::default();
    for &c in colors {
        *counts.entry(c | 0xff00_0000).or_default() += 1;
    }
    counts
}

/// Color quality from a histogram: exact means and maxima over all entries.
pub fn color_quality(counts: &FxHashMap<u32, u64>, q: &ColorQuantizer) -> Quality {
    let mut out = Quality::default();
    let (mut de, mut sums) = (0.0f64, [0f64; 3]);
    // Sorted: the float sums then do not depend on the map's history (a merged histogram
    // of shards gives the one-machine build's figures).
    let mut sorted: Vec<(u32, u64)> = counts.iter().map(|(&c, &n)| (c, n)).collect();
    sorted.sort_unstable();
    for (c, n) in sorted {
        let m = q.apply(c);
        let (x, y) = (color_bytes(c), color_bytes(m));
        for k in 0..3 {
            let d = x[k].abs_diff(y[k]);
            sums[k] += d as f64 * n as f64;
            out.rgb_max[k] = out.rgb_max[k].max(d);
        }
        if m != c {
            let e = delta_e94(linear_to_lab(unpack_color(c)), linear_to_lab(unpack_color(m))) as f64;
            de += e * n as f64;
            out.delta_e94_max = out.delta_e94_max.max(e);
        }
        out.entries += n;
    }
    let n = out.entries.max(1) as f64;
    out.rgb_mean = sums.map(|s| s / n);
    out.delta_e94_mean = de / n;
    out
}

fn nearest(p: &Lab, centers: &[Lab]) -> usize {
    let mut best = (f32::MAX, 0);
    for (i, c) in centers.iter().enumerate() {
        let d = dist2(p, c);
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

fn nearest_all(points: &[Lab], centers: &[Lab]) -> Vec<usize> {
    use rayon::prelude::*;
    points.par_iter().map(|p| nearest(p, centers)).collect()
}

/// Farthest-point k-center clustering from the most frequent color, then 3 weighted Lloyd
/// iterations. O(λ·k) per pass, parallel over λ.
fn cluster(points: &[Lab], weights: &[u64], k: usize) -> Vec<Lab> {
    use rayon::prelude::*;
    let first = (0..points.len())
        .max_by_key(|&i| (weights[i], std::cmp::Reverse(i)))
        .unwrap_or(0);
    let mut centers = vec![points[first]];
    let mut d: Vec<f32> = points.par_iter().map(|p| dist2(p, &points[first])).collect();
    while centers.len() < k {
        // Ties break to the lowest index: deterministic.
        let (far, fd) = d.par_iter().enumerate().map(|(i, &v)| (i, v)).reduce(
            || (0, -1.0),
            |a, b| if b.1 > a.1 || (b.1 == a.1 && b.0 < a.0) { b } else { a },
        );
        if fd <= 0.0 {
            break;
        }
        let c = points[far];
        centers.push(c);
        d.par_iter_mut()
            .zip(points)
            .for_each(|(dv, p)| *dv = dv.min(dist2(p, &c)));
    }
    for _ in 0..3 {
        let assign = nearest_all(points, &centers);
        let mut sum = vec![(0.0f64, 0.0f64, 0.0f64, 0.0f64); centers.len()];
        for ((p, &a), &w) in points.iter().zip(&assign).zip(weights) {
            let s = &mut sum[a];
            let w = w as f64;
            s.0 += p.l as f64 * w;
            s.1 += p.a as f64 * w;
            s.2 += p.b as f64 * w;
            s.3 += w;
        }
        for (c, s) in centers.iter_mut().zip(sum) {
            if s.3 > 0.0 {
                *c = Lab {
                    l: (s.0 / s.3) as f32,
                    a: (s.1 / s.3) as f32,
                    b: (s.2 / s.3) as f32,
                };
            }
        }
    }
    centers
}

/// Quantizes a packed octahedral normal to `bits` (even, 2..=32): bits/2 per coordinate.
pub fn quantize_normal(packed: u32, bits: u32) -> u32 {
    if bits >= 32 {
        return packed;
    }
    let per = bits / 2;
    let n = unpack_normal(packed);
    let e = oct_encode(n);
    let levels = ((1u32 << per) - 1) as f32;
    let q = |v: f32| ((v * 0.5 + 0.5) * levels).round() / levels * 2.0 - 1.0;
    super::attr::pack_normal(oct_decode(Vec2::new(q(e.x), q(e.y))))
}

pub fn check_normal_bits(bits: u32) -> Result<(), String> {
    if !(2..=32).contains(&bits) || bits % 2 != 0 {
        return Err(format!("--normal-bits {bits}: must be even, 2..=32"));
    }
    Ok(())
}

/// Quality of quantized attributes against the originals (seed Table 2.2's measures).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quality {
    /// Mean / max absolute error per sRGB8 channel (0..255).
    pub rgb_mean: [f64; 3],
    pub rgb_max: [u8; 3],
    pub delta_e94_mean: f64,
    pub delta_e94_max: f64,
    pub normal_deg_mean: f64,
    pub normal_deg_max: f64,
    pub entries: u64,
}

/// Compares two attribute arrays entry by entry.
pub fn quality(colors: &[u32], quant_colors: &[u32], normals: &[u32], quant_normals: &[u32]) -> Quality {
    let mut q = Quality {
        entries: colors.len() as u64,
        ..Default::default()
    };
    let mut lab_cache: FxHashMap<u32, Lab> = FxHashMap::default();
    let mut lab = |c: u32| *lab_cache.entry(c).or_insert_with(|| linear_to_lab(unpack_color(c)));
    let mut de_sum = 0.0f64;
    let mut sums = [0u64; 3];
    for (&a, &b) in colors.iter().zip(quant_colors) {
        let (x, y) = (color_bytes(a), color_bytes(b));
        for k in 0..3 {
            let d = x[k].abs_diff(y[k]);
            sums[k] += d as u64;
            q.rgb_max[k] = q.rgb_max[k].max(d);
        }
        if a != b {
            let de = delta_e94(lab(a), lab(b)) as f64;
            de_sum += de;
            q.delta_e94_max = q.delta_e94_max.max(de);
        }
    }
    let n = colors.len().max(1) as f64;
    q.rgb_mean = sums.map(|s| s as f64 / n);
    q.delta_e94_mean = de_sum / n;
    let mut ang_sum = 0.0f64;
    for (&a, &b) in normals.iter().zip(quant_normals) {
        if a != b {
            let d = unpack_normal(a)
                .dot(unpack_normal(b))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees() as f64;
            ang_sum += d;
            q.normal_deg_max = q.normal_deg_max.max(d);
        }
    }
    q.normal_deg_mean = ang_sum / normals.len().max(1) as f64;
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lab_round_trip_and_reference_values() {
        let white = linear_to_lab(Vec3::ONE);
        assert!((white.l - 100.0).abs() < 0.01 && white.a.abs() < 0.01 && white.b.abs() < 0.01);
        let red = linear_to_lab(Vec3::X);
        // sRGB red: L 53.24, a 80.09, b 67.20.
        assert!((red.l - 53.24).abs() < 0.05 && (red.a - 80.09).abs() < 0.1 && (red.b - 67.20).abs() < 0.1);
        for c in [Vec3::new(0.2, 0.5, 0.9), Vec3::splat(0.01), Vec3::new(1.0, 0.0, 1.0)] {
            assert!((lab_to_linear(linear_to_lab(c)) - c).abs().max_element() < 1e-4);
        }
    }

    #[test]
    fn delta_e94_known_pair() {
        // A pair from Sharma's CIE94 checks: (50, 2.6772, −79.7751) vs (50, 0, −82.7485): 1.3950.
        let p = Lab {
            l: 50.0,
            a: 2.6772,
            b: -79.7751,
        };
        let q = Lab {
            l: 50.0,
            a: 0.0,
            b: -82.7485,
        };
        assert!((delta_e94(p, q) - 1.395).abs() < 0.002, "{}", delta_e94(p, q));
        assert_eq!(delta_e94(p, p), 0.0);
    }

    #[test]
    fn color_quantization_bounds_the_palette_and_is_lossless_at_24_bits() {
        let colors: Vec<u32> = (0..5000u32).map(|i| crate::hash::hash32(i) | 0xff00_0000).collect();
        let q = ColorQuantizer::new(&colors, 6).unwrap();
        let out: std::collections::HashSet<u32> = colors.iter().map(|&c| q.apply(c)).collect();
        assert!(out.len() <= 64, "{}", out.len());
        let qual = quality(
            &colors,
            &colors.iter().map(|&c| q.apply(c)).collect::<Vec<_>>(),
            &[],
            &[],
        );
        assert!(qual.delta_e94_mean > 0.0 && qual.delta_e94_mean < 15.0, "{qual:?}");
        let lossless = ColorQuantizer::new(&colors, 24).unwrap();
        assert!(colors.iter().all(|&c| lossless.apply(c) == c));
        assert!(ColorQuantizer::new(&colors, 0).is_err() && ColorQuantizer::new(&colors, 25).is_err());
        // Deterministic, and reproduced by the centers alone.
        let again = ColorQuantizer::new(&colors, 6).unwrap();
        assert!(colors.iter().all(|&c| q.apply(c) == again.apply(c)));
        let from = ColorQuantizer::from_centers(&q.centers);
        assert!(colors.iter().take(300).all(|&c| q.apply(c) == from.apply(c)));
    }

    #[test]
    fn normal_quantization_error_shrinks_with_bits() {
        let normals: Vec<u32> = (0..3000u32)
            .map(|i| {
                let h = crate::hash::hash32(i);
                let v = Vec3::new(
                    (h & 0x3ff) as f32 - 512.0,
                    (h >> 10 & 0x3ff) as f32 - 512.0,
                    (h >> 20) as f32 - 2048.0,
                );
                super::super::attr::pack_normal(v.normalize())
            })
            .collect();
        let err = |bits| {
            let q: Vec<u32> = normals.iter().map(|&n| quantize_normal(n, bits)).collect();
            quality(&[], &[], &normals, &q).normal_deg_max
        };
        let (e8, e12, e16) = (err(8), err(12), err(16));
        assert!(e8 > e12 && e12 > e16, "{e8} {e12} {e16}");
        assert!(e12 < 4.0, "{e12}");
        assert_eq!(err(32), 0.0);
        assert!(check_normal_bits(7).is_err() && check_normal_bits(0).is_err() && check_normal_bits(12).is_ok());
    }
}

/// What the quantizer and its error report need from the attribute arrays, gathered while
/// they stream by: the color histogram and the normal quantization error. Exact under any
/// split of the stream (integer counts, a fixed-point sum), so shards gather their own and
/// the merge adds them up to the one-machine build's figures.
#[derive(Clone, Debug, Default)]
pub struct AttrStats {
    pub normal_bits: u32,
    /// Packed color (alpha set) → SVO nodes with it.
    pub colors: FxHashMap<u32, u64>,
    /// Σ over normals of the angle to their quantized normal, in 2^-32 degrees.
    pub normal_err_fx: u128,
    pub normal_err_max: f64,
    /// Quantized normal and angle per distinct normal (bounded; beyond it they are
    /// computed again).
    cache: FxHashMap<u32, (u32, f64)>,
}

/// Distinct normals whose angle error is kept.
const NORMAL_CACHE: usize = 1 << 22;

impl AttrStats {
    pub fn new(normal_bits: u32) -> Self {
        Self {
            normal_bits,
            ..Default::default()
        }
    }

    /// Adds entries: colors and normals (either may be empty when streamed apart).
    pub fn add(&mut self, colors: &[u32], normals: &[u32]) {
        for &c in colors {
            *self.colors.entry(c | 0xff00_0000).or_default() += 1;
        }
        if self.normal_bits >= 32 {
            return;
        }
        for &n in normals {
            let d = match self.cache.get(&n) {
                Some(&(_, d)) => d,
                None => {
                    let q = quantize_normal(n, self.normal_bits);
                    let d = if q != n {
                        unpack_normal(n)
                            .dot(unpack_normal(q))
                            .clamp(-1.0, 1.0)
                            .acos()
                            .to_degrees() as f64
                    } else {
                        0.0
                    };
                    if self.cache.len() < NORMAL_CACHE {
                        self.cache.insert(n, (q, d));
                    }
                    d
                }
            };
            self.normal_err_fx += (d * 4294967296.0).round() as u128;
            self.normal_err_max = self.normal_err_max.max(d);
        }
    }

    /// `quantize_normal(n, normal_bits)`, from the cache where the normal was seen.
    pub fn quantized_normal(&self, n: u32) -> u32 {
        match self.cache.get(&n) {
            Some(&(q, _)) => q,
            None => quantize_normal(n, self.normal_bits),
        }
    }

    /// Adds another part's statistics.
    pub fn merge(&mut self, other: &AttrStats) {
        for (&c, &n) in &other.colors {
            *self.colors.entry(c).or_default() += n;
        }
        self.normal_err_fx += other.normal_err_fx;
        self.normal_err_max = self.normal_err_max.max(other.normal_err_max);
    }

    /// Mean normal error in degrees over `entries` attribute entries.
    pub fn normal_deg_mean(&self, entries: u64) -> f64 {
        self.normal_err_fx as f64 / 4294967296.0 / entries.max(1) as f64
    }

    /// Serialized for a part: normal bits, error sum and max, then (color, count) sorted.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(32 + 12 * self.colors.len());
        v.extend_from_slice(&self.normal_bits.to_le_bytes());
        v.extend_from_slice(&self.normal_err_fx.to_le_bytes());
        v.extend_from_slice(&self.normal_err_max.to_bits().to_le_bytes());
        let mut sorted: Vec<(u32, u64)> = self.colors.iter().map(|(&c, &n)| (c, n)).collect();
        sorted.sort_unstable();
        for (c, n) in sorted {
            v.extend_from_slice(&c.to_le_bytes());
            v.extend_from_slice(&n.to_le_bytes());
        }
        v
    }

    pub fn from_bytes(b: &[u8]) -> Result<Self, String> {
        if b.len() < 28 || (b.len() - 28) % 12 != 0 {
            return Err(format!("attribute statistics of {} bytes", b.len()));
        }
        let mut s = Self::new(u32::from_le_bytes(b[..4].try_into().unwrap_or_default()));
        s.normal_err_fx = u128::from_le_bytes(b[4..20].try_into().unwrap_or_default());
        s.normal_err_max = f64::from_bits(u64::from_le_bytes(b[20..28].try_into().unwrap_or_default()));
        for e in b[28..].chunks_exact(12) {
            let c = u32::from_le_bytes(e[..4].try_into().unwrap_or_default());
            let n = u64::from_le_bytes(e[4..].try_into().unwrap_or_default());
            s.colors.insert(c, n);
        }
        Ok(s)
    }
}

#[cfg(test)]
mod stats_tests {
    use super::*;

    /// Statistics gathered in pieces and merged equal those of the whole stream, bit for bit.
    #[test]
    fn split_statistics_merge_to_the_whole() {
        let colors: Vec<u32> = (0..5000u32).map(|i| i.wrapping_mul(2654435761) >> 12).collect();
        let normals: Vec<u32> = (0..5000u32).map(|i| i.wrapping_mul(0x9e37_79b9)).collect();
        let mut whole = AttrStats::new(12);
        whole.add(&colors, &normals);
        for cut in [0, 1, 777, 4999] {
            let (mut a, mut b) = (AttrStats::new(12), AttrStats::new(12));
            a.add(&colors[cut..], &normals[cut..]);
            b.add(&colors[..cut], &[]);
            b.add(&[], &normals[..cut]);
            a.merge(&b);
            assert_eq!(a.colors, whole.colors);
            assert_eq!(a.normal_err_fx, whole.normal_err_fx);
            assert_eq!(a.normal_err_max.to_bits(), whole.normal_err_max.to_bits());
            let back = AttrStats::from_bytes(&a.to_bytes()).unwrap();
            assert_eq!(
                (back.colors, back.normal_err_fx),
                (whole.colors.clone(), whole.normal_err_fx)
            );
        }
        assert!(whole.normal_deg_mean(5000) > 0.0);
        assert!(AttrStats::from_bytes(&[0; 27]).is_err());
    }
}
