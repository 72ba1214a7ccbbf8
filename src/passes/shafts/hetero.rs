//! Heterogeneity (seed §5.4.3): a 3D Perlin noise volume with box-filtered mip levels,
//! blending volumes for heterogeneity α, noise frequency f (mip level) and intensity I,
//! painted with ellipsoidal splats on a camera-facing plane, and the average
//! heterogeneity along each view ray that multiplies the homogeneous result:
//! h = s⁻¹ ∫₀ˢ I(x_t) (α(x_t) N(x_t, f(x_t)) + 1 − α(x_t)) dt
//! (the seed writes the stylized h without s⁻¹; the average keeps h = 1 for an unpainted,
//! homogeneous medium, as its unstylized definition does).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::error::{ShaftsError, check_range, param};
use super::map::Map;
use super::noise::Perlin;
use crate::camera::Camera;

/// Default ray-marching steps for h (`--hetero-steps`).
pub const DEFAULT_STEPS: u32 = 64;
/// Largest volume side (the real noise volume is 256³).
pub const MAX_VOLUME_SIDE: u32 = 512;

/// A cubic scalar volume; voxel (x, y, z) is centered at ((x, y, z) + ½)/size in [0, 1]³.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    pub size: u32,
    pub data: Vec<f32>,
}

impl Volume {
    pub fn new(size: u32, value: f32) -> Result<Self, ShaftsError> {
        if size == 0 || size > MAX_VOLUME_SIDE {
            return param(format!("volume size {size} must lie in 1..={MAX_VOLUME_SIDE}"));
        }
        Ok(Self {
            size,
            data: vec![value; (size as usize).pow(3)],
        })
    }

    fn idx(&self, x: u32, y: u32, z: u32) -> usize {
        ((z * self.size + y) * self.size + x) as usize
    }

    pub fn get(&self, x: u32, y: u32, z: u32) -> f32 {
        self.data[self.idx(x, y, z)]
    }

    /// Trilinear sample at p ∈ [0, 1]³ (clamp to edge).
    pub fn sample(&self, p: Vec3) -> f32 {
        let n = self.size as f32;
        let q = (p * n - Vec3::splat(0.5)).clamp(Vec3::ZERO, Vec3::splat(n - 1.0));
        let b = q.floor();
        let f = q - b;
        let (x0, y0, z0) = (b.x as u32, b.y as u32, b.z as u32);
        let m = self.size - 1;
        let mut acc = 0.0;
        for k in 0..8u32 {
            let (dx, dy, dz) = (k & 1, (k >> 1) & 1, (k >> 2) & 1);
            let w = (if dx == 1 { f.x } else { 1.0 - f.x })
                * (if dy == 1 { f.y } else { 1.0 - f.y })
                * (if dz == 1 { f.z } else { 1.0 - f.z });
            acc += w * self.get((x0 + dx).min(m), (y0 + dy).min(m), (z0 + dz).min(m));
        }
        acc
    }

    /// The next mip level: 2×2×2 box average (odd sides clamp).
    pub fn half(&self) -> Volume {
        let s = self.size.div_ceil(2);
        let mut v = Volume {
            size: s,
            data: vec![0.0; (s as usize).pow(3)],
        };
        let m = self.size - 1;
        for z in 0..s {
            for y in 0..s {
                for x in 0..s {
                    let mut acc = 0.0;
                    for k in 0..8u32 {
                        acc += self.get(
                            (2 * x + (k & 1)).min(m),
                            (2 * y + ((k >> 1) & 1)).min(m),
                            (2 * z + (k >> 2)).min(m),
                        );
                    }
                    let i = v.idx(x, y, z);
                    v.data[i] = acc / 8.0;
                }
            }
        }
        v
    }
}

/// The noise volume with its mip chain (level 0 = full resolution).
#[derive(Clone, Debug)]
pub struct NoiseVolume {
    pub levels: Vec<Volume>,
}

impl NoiseVolume {
    /// `size`³ voxels of (noise3 + 1)/2 ∈ [0, 1] with `cells` noise lattice cells across.
    pub fn perlin(size: u32, cells: f32, seed: u64) -> Result<Self, ShaftsError> {
        check_range("noise cells", cells, 1e-3, 1e4)?;
        let mut v = Volume::new(size, 0.0)?;
        let p = Perlin::new(seed);
        for z in 0..size {
            for y in 0..size {
                for x in 0..size {
                    let q = (Vec3::new(x as f32, y as f32, z as f32) + 0.5) / size as f32 * cells;
                    let i = v.idx(x, y, z);
                    v.data[i] = 0.5 * (p.noise3(q) + 1.0);
                }
            }
        }
        Ok(Self::with_mips(v))
    }

    pub fn with_mips(base: Volume) -> Self {
        let mut levels = vec![base];
        while levels.last().unwrap().size > 1 {
            let next = levels.last().unwrap().half();
            levels.push(next);
        }
        Self { levels }
    }

    /// Trilinear sample at p ∈ [0, 1]³ and fractional mip level `f` (lerp between levels).
    pub fn sample(&self, p: Vec3, f: f32) -> f32 {
        let f = f.clamp(0.0, (self.levels.len() - 1) as f32);
        let l0 = f.floor() as usize;
        let l1 = (l0 + 1).min(self.levels.len() - 1);
        let a = self.levels[l0].sample(p);
        a + (self.levels[l1].sample(p) - a) * (f - l0 as f32)
    }
}

/// The world box the volumes span.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    pub fn to_unit(&self, p: Vec3) -> Vec3 {
        (p - self.min) / (self.max - self.min)
    }
    pub fn to_world(&self, u: Vec3) -> Vec3 {
        self.min + u * (self.max - self.min)
    }
}

/// Which blending volume a stroke paints.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    Alpha,
    Frequency,
    Intensity,
}

/// One ellipsoidal splat.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stroke {
    pub volume: Target,
    /// Screen position (pixels, continuous) of the splat center.
    pub pixel: [f32; 2],
    /// View depth of the camera-facing painting plane.
    pub depth: f32,
    /// Ellipsoid semi-axes along camera right, up, forward (world units).
    pub size: [f32; 3],
    /// Blend weight at the center, [0, 1].
    pub opacity: f32,
    /// Fraction of the radius with full weight, [0, 1]; beyond it a smoothstep to 0.
    pub hardness: f32,
    /// The value painted (ignored by the eraser).
    #[serde(default)]
    pub value: f32,
    /// Eraser: paints the volume's default value back.
    #[serde(default)]
    pub erase: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Strokes {
    pub strokes: Vec<Stroke>,
}

impl Strokes {
    pub fn from_json(text: &str) -> Result<Self, ShaftsError> {
        let s: Self = serde_json::from_str(text).map_err(|e| ShaftsError::Json(format!("strokes: {e}")))?;
        for (k, st) in s.strokes.iter().enumerate() {
            let at = |f: &str| format!("strokes[{k}].{f}");
            check_range(&at("pixel[0]"), st.pixel[0], -1e6, 1e6)?;
            check_range(&at("pixel[1]"), st.pixel[1], -1e6, 1e6)?;
            check_range(&at("depth"), st.depth, 1e-6, 1e9)?;
            for a in 0..3 {
                check_range(&at(&format!("size[{a}]")), st.size[a], 1e-6, 1e9)?;
            }
            check_range(&at("opacity"), st.opacity, 0.0, 1.0)?;
            check_range(&at("hardness"), st.hardness, 0.0, 1.0)?;
            check_range(&at("value"), st.value, -1e6, 1e6)?;
        }
        Ok(s)
    }
}

/// Blending volumes and the values an eraser restores.
#[derive(Clone, Debug, PartialEq)]
pub struct BlendVolumes {
    pub alpha: Volume,
    pub frequency: Volume,
    pub intensity: Volume,
    /// Defaults (α, f, I).
    pub defaults: [f32; 3],
}

impl BlendVolumes {
    pub fn new(size: u32, alpha: f32, frequency: f32, intensity: f32) -> Result<Self, ShaftsError> {
        Ok(Self {
            alpha: Volume::new(size, alpha)?,
            frequency: Volume::new(size, frequency)?,
            intensity: Volume::new(size, intensity)?,
            defaults: [alpha, frequency, intensity],
        })
    }

    /// Applies the strokes in order: voxel value v ← v + w (target − v) with
    /// w = opacity · (1 − smoothstep(hardness, 1, ρ)), ρ the voxel center's ellipsoidal
    /// radius around the splat center eye + ray(pixel) · depth / (ray · F); w = 0 for ρ ≥ 1.
    /// Each stroke visits only the voxels of its ellipsoid's bounding box; strokes whose
    /// boxes hold more than [`MAX_PAINT_VOXELS`] voxels in all are an error, checked first.
    pub fn paint(&mut self, bounds: &Bounds, cam: &Camera, strokes: &Strokes) -> Result<(), ShaftsError> {
        let splats: Vec<(Vec3, [std::ops::Range<u32>; 3])> = strokes
            .strokes
            .iter()
            .map(|st| {
                let ray = cam.ray_dir_at(st.pixel[0], st.pixel[1]);
                let center = cam.eye + ray * (st.depth / ray.dot(cam.forward));
                (center, splat_box(bounds, cam, st, center, self.target(st.volume).size))
            })
            .collect();
        let work: u64 = splats
            .iter()
            .map(|(_, b)| b.iter().map(|r| r.len() as u64).product::<u64>())
            .sum();
        if work > MAX_PAINT_VOXELS {
            return param(format!(
                "{} strokes paint {work} voxels in all, more than {MAX_PAINT_VOXELS}",
                strokes.strokes.len()
            ));
        }
        for (st, (center, [xs, ys, zs])) in strokes.strokes.iter().zip(splats) {
            let (vol, k) = match st.volume {
                Target::Alpha => (&mut self.alpha, 0),
                Target::Frequency => (&mut self.frequency, 1),
                Target::Intensity => (&mut self.intensity, 2),
            };
            let target = if st.erase { self.defaults[k] } else { st.value };
            let n = vol.size;
            for z in zs {
                for y in ys.clone() {
                    for x in xs.clone() {
                        let p = bounds.to_world((Vec3::new(x as f32, y as f32, z as f32) + 0.5) / n as f32);
                        let d = p - center;
                        let e = Vec3::new(
                            d.dot(cam.right) / st.size[0],
                            d.dot(cam.up) / st.size[1],
                            d.dot(cam.forward) / st.size[2],
                        );
                        let rho = e.length();
                        if rho >= 1.0 {
                            continue;
                        }
                        let w = st.opacity * (1.0 - smoothstep(st.hardness, 1.0, rho));
                        let i = vol.idx(x, y, z);
                        vol.data[i] += w * (target - vol.data[i]);
                    }
                }
            }
        }
        Ok(())
    }

    fn target(&self, t: Target) -> &Volume {
        match t {
            Target::Alpha => &self.alpha,
            Target::Frequency => &self.frequency,
            Target::Intensity => &self.intensity,
        }
    }
}

/// Most voxel visits all strokes of one paint may make (tens of seconds).
pub const MAX_PAINT_VOXELS: u64 = 1 << 32;

/// The voxel index ranges (of `n` per axis) holding every voxel center of a stroke's
/// ellipsoid {d : |M d| < 1}, M's rows the camera axes over the stroke's sizes: along world
/// axis i it reaches |row i of M⁻¹|. The margin covers the f32 rounding of the voxel
/// centers and of the test (a few ULPs of the coordinates' magnitude, in voxels), plus one
/// voxel; a degenerate camera or bound falls back to the whole axis.
fn splat_box(bounds: &Bounds, cam: &Camera, st: &Stroke, center: Vec3, n: u32) -> [std::ops::Range<u32>; 3] {
    let m = glam::Mat3::from_cols(cam.right / st.size[0], cam.up / st.size[1], cam.forward / st.size[2]).transpose();
    let inv = m.inverse();
    let ext = bounds.max - bounds.min;
    std::array::from_fn(|i| {
        let half = inv.row(i).length();
        let to_index = |w: f32| ((w - bounds.min[i]) / ext[i] * n as f32 - 0.5) as f64;
        let magnitude = [bounds.min[i], bounds.max[i], center[i], half]
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        let margin = 1.0 + (16.0 * f32::EPSILON * magnitude / ext[i] * n as f32).ceil() as f64;
        let (lo, hi) = (
            to_index(center[i] - half).floor() - margin,
            to_index(center[i] + half).ceil() + margin,
        );
        if !(lo.is_finite() && hi.is_finite() && ext[i] > 0.0 && m.determinant().is_normal()) {
            return 0..n;
        }
        lo.clamp(0.0, n as f64) as u32..(hi + 1.0).clamp(0.0, n as f64) as u32
    })
}

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    if b <= a {
        return if x < a { 0.0 } else { 1.0 };
    }
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// h along the ray origin + t·dir, t ∈ [0, s], by `steps` midpoint samples.
pub fn average_heterogeneity(
    noise: &NoiseVolume,
    blend: &BlendVolumes,
    bounds: &Bounds,
    origin: Vec3,
    dir: Vec3,
    s: f32,
    steps: u32,
) -> f32 {
    let sum: f32 = (0..steps)
        .map(|k| {
            let u = bounds.to_unit(origin + dir * (s * (k as f32 + 0.5) / steps as f32));
            let (a, f, i) = (
                blend.alpha.sample(u),
                blend.frequency.sample(u),
                blend.intensity.sample(u),
            );
            i * (a * noise.sample(u, f) + 1.0 - a)
        })
        .sum();
    sum / steps as f32
}

/// h per pixel; multiply the homogeneous scattering image by it.
pub fn heterogeneity_image(
    noise: &NoiseVolume,
    blend: &BlendVolumes,
    bounds: &Bounds,
    cam: &Camera,
    ray_len: &Map,
    steps: u32,
) -> Result<Map, ShaftsError> {
    if steps == 0 {
        return param("hetero steps must be ≥ 1");
    }
    if (ray_len.width, ray_len.height) != (cam.width, cam.height) {
        return param("ray-length map does not match the camera");
    }
    Map::from_fn(cam.width, cam.height, |i, j| {
        average_heterogeneity(
            noise,
            blend,
            bounds,
            cam.eye,
            cam.ray_dir(i, j),
            ray_len.get(i, j),
            steps,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (Bounds, Camera) {
        let b = Bounds {
            min: Vec3::splat(-1.0),
            max: Vec3::splat(1.0),
        };
        let cam = Camera::look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 40.0, 33, 33).unwrap();
        (b, cam)
    }

    fn stroke(hardness: f32) -> Strokes {
        Strokes {
            strokes: vec![Stroke {
                volume: Target::Alpha,
                pixel: [16.5, 16.5],
                depth: 5.0,
                size: [0.5, 0.5, 0.5],
                opacity: 0.8,
                hardness,
                value: 1.0,
                erase: false,
            }],
        }
    }

    #[test]
    fn splat_paints_inside_its_ellipsoid_only() {
        let (b, cam) = setup();
        let mut bv = BlendVolumes::new(16, 0.0, 0.0, 1.0).unwrap();
        bv.paint(&b, &cam, &stroke(1.0)).unwrap();
        // Hard brush: exactly `opacity` inside the sphere of radius 0.5 around the origin.
        for z in 0..16 {
            for y in 0..16 {
                for x in 0..16 {
                    let p = b.to_world((Vec3::new(x as f32, y as f32, z as f32) + 0.5) / 16.0);
                    let v = bv.alpha.get(x, y, z);
                    assert_eq!(v, if p.length() < 0.5 { 0.8 } else { 0.0 }, "{p}");
                }
            }
        }
        assert_eq!(bv.intensity, Volume::new(16, 1.0).unwrap(), "other volumes untouched");
        // Soft brush: full weight near the center, partial near the rim.
        let mut soft = BlendVolumes::new(16, 0.0, 0.0, 1.0).unwrap();
        soft.paint(&b, &cam, &stroke(0.3)).unwrap();
        assert_eq!(soft.alpha.get(8, 8, 8), 0.8);
        let rim = soft.alpha.get(11, 8, 8); // center (0.4375, 0.0625, 0.0625): ρ ≈ 0.89
        assert!(rim > 0.0 && rim < 0.2, "{rim}");
        // The eraser brings the default back.
        let mut er = stroke(1.0);
        er.strokes[0].erase = true;
        er.strokes[0].opacity = 1.0;
        bv.paint(&b, &cam, &er).unwrap();
        assert!(bv.alpha.data.iter().all(|&v| v == 0.0));
    }

    /// Each stroke's bounding box holds every voxel of its ellipsoid: painting visits only
    /// the boxes and gives the volumes of visiting every voxel, bit for bit, for strokes of
    /// every shape, size and place (also reaching past the bounds). Past the limit, an error.
    #[test]
    fn bounded_splats_paint_what_visiting_every_voxel_paints() {
        let (b, cam) = setup();
        let mut h = 0x9e37_79b9u32;
        let mut r = move || {
            h = crate::hash::hash32(h);
            h as f32 / u32::MAX as f32
        };
        let strokes = Strokes {
            strokes: (0..40)
                .map(|k| Stroke {
                    volume: [Target::Alpha, Target::Frequency, Target::Intensity][k % 3],
                    pixel: [40.0 * r() - 4.0, 40.0 * r() - 4.0],
                    depth: 3.0 + 4.0 * r(),
                    size: [0.05 + 2.0 * r(), 0.05 + r(), 0.05 + 3.0 * r()],
                    opacity: r(),
                    hardness: r(),
                    value: 4.0 * r() - 1.0,
                    erase: k % 7 == 0,
                })
                .collect(),
        };
        // The reference: the same update at every voxel.
        let everywhere = |b: &Bounds, cam: &Camera| {
            let mut slow = BlendVolumes::new(24, 0.2, 0.5, 1.0).unwrap();
            for st in &strokes.strokes {
                let ray = cam.ray_dir_at(st.pixel[0], st.pixel[1]);
                let center = cam.eye + ray * (st.depth / ray.dot(cam.forward));
                let k = st.volume as usize;
                let target = if st.erase { slow.defaults[k] } else { st.value };
                let vol = match st.volume {
                    Target::Alpha => &mut slow.alpha,
                    Target::Frequency => &mut slow.frequency,
                    Target::Intensity => &mut slow.intensity,
                };
                for z in 0..24 {
                    for y in 0..24 {
                        for x in 0..24 {
                            let p = b.to_world((Vec3::new(x as f32, y as f32, z as f32) + 0.5) / 24.0);
                            let d = p - center;
                            let rho = Vec3::new(
                                d.dot(cam.right) / st.size[0],
                                d.dot(cam.up) / st.size[1],
                                d.dot(cam.forward) / st.size[2],
                            )
                            .length();
                            if rho < 1.0 {
                                let w = st.opacity * (1.0 - smoothstep(st.hardness, 1.0, rho));
                                let i = vol.idx(x, y, z);
                                vol.data[i] += w * (target - vol.data[i]);
                            }
                        }
                    }
                }
            }
            slow
        };
        let mut fast = BlendVolumes::new(24, 0.2, 0.5, 1.0).unwrap();
        fast.paint(&b, &cam, &strokes).unwrap();
        assert_eq!(fast, everywhere(&b, &cam));
        // Far from the origin (coordinates 2^19 times the bounds' size), where f32 rounding
        // of the voxel centers is a sizable part of a voxel: still the same volumes.
        let o = Vec3::splat(1048576.0);
        let far = Bounds {
            min: b.min + o,
            max: b.max + o,
        };
        let far_cam = Camera::look_at(cam.eye + o, o, Vec3::Y, 40.0, 33, 33).unwrap();
        let mut far_fast = BlendVolumes::new(24, 0.2, 0.5, 1.0).unwrap();
        far_fast.paint(&far, &far_cam, &strokes).unwrap();
        let far_slow = everywhere(&far, &far_cam);
        assert_eq!(far_fast, far_slow);
        assert_ne!(
            far_slow,
            BlendVolumes::new(24, 0.2, 0.5, 1.0).unwrap(),
            "the far strokes paint"
        );
        // A small stroke's box is a fraction of the volume: its diameter 1 of the 2-wide
        // bounds spans 12 voxels of 24, plus rounding and two voxels of margin on each side.
        let st = stroke(1.0).strokes[0];
        let center = cam.eye + cam.ray_dir_at(16.5, 16.5) * 5.0;
        for r in splat_box(&b, &cam, &st, center, 24) {
            assert!(r.len() <= 18 && r.contains(&12), "{r:?}");
        }
        assert_ne!(fast, BlendVolumes::new(24, 0.2, 0.5, 1.0).unwrap(), "the strokes paint");
        // 257 strokes over all of a 256³ volume: past 2^32 visits, refused before any
        // voxel is painted.
        let mut big = BlendVolumes::new(256, 0.0, 0.0, 1.0).unwrap();
        let mut wide = stroke(1.0).strokes[0];
        wide.size = [1e6; 3];
        let e = big
            .paint(
                &b,
                &cam,
                &Strokes {
                    strokes: vec![wide; 257],
                },
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("257 strokes paint 4311744512 voxels"), "{e}");
        assert!(big.alpha.data.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn constant_volumes_average_to_the_constant() {
        let (b, cam) = setup();
        let noise = NoiseVolume::with_mips(Volume::new(8, 0.3).unwrap());
        let full = BlendVolumes::new(8, 1.0, 0.0, 1.0).unwrap();
        let h = average_heterogeneity(&noise, &full, &b, cam.eye, cam.ray_dir(3, 20), 6.0, 64);
        assert!((h - 0.3).abs() < 1e-6);
        // α = 0.5, I = 2: 2 · (0.5 · 0.3 + 0.5) = 1.3; α = 0: I.
        let mix = BlendVolumes::new(8, 0.5, 0.0, 2.0).unwrap();
        assert!((average_heterogeneity(&noise, &mix, &b, cam.eye, cam.forward, 6.0, 7) - 1.3).abs() < 1e-6);
        let homo = BlendVolumes::new(8, 0.0, 0.0, 0.7).unwrap();
        let img = heterogeneity_image(&noise, &homo, &b, &cam, &Map::new(33, 33, 6.0).unwrap(), DEFAULT_STEPS).unwrap();
        assert!(img.data.iter().all(|&v| (v - 0.7).abs() < 1e-6));
    }

    #[test]
    fn noise_mips_and_step_counts() {
        let noise = NoiseVolume::perlin(32, 2.0, 5).unwrap();
        assert_eq!(noise.levels.len(), 6);
        assert!(noise.levels[0].data.iter().all(|&v| (0.0..=1.0).contains(&v)));
        let (l0, l1) = (&noise.levels[0], &noise.levels[1]);
        let mean: f32 = (0..8u32)
            .map(|k| l0.get(2 + (k & 1), 4 + ((k >> 1) & 1), 6 + (k >> 2)))
            .sum::<f32>()
            / 8.0;
        assert!((l1.get(1, 2, 3) - mean).abs() < 1e-6);
        // f = 0.5 is halfway between levels 0 and 1.
        let p = Vec3::new(0.3, 0.6, 0.2);
        assert!((noise.sample(p, 0.5) - 0.5 * (l0.sample(p) + l1.sample(p))).abs() < 1e-6);
        let (b, cam) = setup();
        let bv = BlendVolumes::new(8, 1.0, 0.0, 1.0).unwrap();
        let mut worst = 0.0f32;
        for &(i, j) in &[(0, 0), (16, 16), (30, 5), (7, 25)] {
            let d = cam.ray_dir(i, j);
            let a = average_heterogeneity(&noise, &bv, &b, cam.eye, d, 7.0, 64);
            let r = average_heterogeneity(&noise, &bv, &b, cam.eye, d, 7.0, 2048);
            worst = worst.max((a - r).abs());
        }
        assert!(worst < 5e-3, "64 vs 2048 steps: {worst}");
    }

    #[test]
    fn stroke_json_is_validated() {
        let ok = r#"{"strokes":[{"volume":"intensity","pixel":[3,4],"depth":2,"size":[1,1,2],"opacity":0.5,"hardness":0.2,"value":3}]}"#;
        assert_eq!(Strokes::from_json(ok).unwrap().strokes[0].volume, Target::Intensity);
        assert!(matches!(
            Strokes::from_json("{\"strokes\":[").unwrap_err(),
            ShaftsError::Json(_)
        ));
        assert!(
            Strokes::from_json(&ok.replace("intensity", "color"))
                .unwrap_err()
                .to_string()
                .contains("unknown variant")
        );
        assert!(
            Strokes::from_json(&ok.replace("\"opacity\":0.5", "\"opacity\":1.5"))
                .unwrap_err()
                .to_string()
                .contains("strokes[0].opacity")
        );
        assert!(
            Strokes::from_json(&ok.replace("[1,1,2]", "[1,0,2]"))
                .unwrap_err()
                .to_string()
                .contains("strokes[0].size[1]")
        );
        assert!(Strokes::from_json(&ok.replace("\"depth\":2", "\"depth\":NaN")).is_err());
        assert!(Volume::new(0, 0.0).is_err() && NoiseVolume::perlin(4, f32::NAN, 0).is_err());
    }
}
