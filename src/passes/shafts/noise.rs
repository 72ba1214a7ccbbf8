//! Perlin gradient noise (2D for hole creation, 3D for the heterogeneity volume), the fBm
//! N(q) of seed Eq. 5.5, the hole map of Eq. 5.4 and its animated two-step lookup.

use glam::{Vec2, Vec3};

use super::error::{ShaftsError, check_range, param};
use super::map::Map;

/// Classic (improved, quintic-fade) Perlin gradient noise with a permutation shuffled
/// deterministically from a seed. Values are 0 at every integer lattice point.
#[derive(Clone, Debug)]
pub struct Perlin {
    perm: [u8; 512],
}

fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

impl Perlin {
    /// Fisher–Yates shuffle of 0..=255 driven by splitmix64(seed).
    pub fn new(seed: u64) -> Self {
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        let mut p: [u8; 256] = std::array::from_fn(|i| i as u8);
        for i in (1..256).rev() {
            p.swap(i, (next() % (i as u64 + 1)) as usize);
        }
        Self {
            perm: std::array::from_fn(|i| p[i & 255]),
        }
    }

    /// The doubled permutation table (entry i = p[i & 255]), e.g. for a GPU upload.
    pub fn perm(&self) -> &[u8; 512] {
        &self.perm
    }

    fn hash(&self, x: i32, y: i32, z: i32) -> usize {
        let p = |v: usize| self.perm[v & 511] as usize;
        p(p(p(x as usize & 255) + (y as usize & 255)) + (z as usize & 255))
    }

    /// 2D noise in [−1, 1] (|P| ≤ √2/2 with the 8 unit gradients used here).
    pub fn noise2(&self, q: Vec2) -> f32 {
        let (x0, y0) = (q.x.floor(), q.y.floor());
        let (fx, fy) = (q.x - x0, q.y - y0);
        let (ix, iy) = (x0 as i32, y0 as i32);
        let grad = |dx: i32, dy: i32| {
            let a = (self.hash(ix + dx, iy + dy, 0) & 7) as f32 * std::f32::consts::FRAC_PI_4;
            a.cos() * (fx - dx as f32) + a.sin() * (fy - dy as f32)
        };
        let (u, v) = (fade(fx), fade(fy));
        lerp(lerp(grad(0, 0), grad(1, 0), u), lerp(grad(0, 1), grad(1, 1), u), v)
    }

    /// 3D noise in [−1, 1] (Perlin 2002: the 12 cube-edge gradients).
    pub fn noise3(&self, q: Vec3) -> f32 {
        let f = q.floor();
        let r = q - f;
        let (ix, iy, iz) = (f.x as i32, f.y as i32, f.z as i32);
        let grad = |dx: i32, dy: i32, dz: i32| {
            let (x, y, z) = (r.x - dx as f32, r.y - dy as f32, r.z - dz as f32);
            match self.hash(ix + dx, iy + dy, iz + dz) % 12 {
                0 => x + y,
                1 => -x + y,
                2 => x - y,
                3 => -x - y,
                4 => x + z,
                5 => -x + z,
                6 => x - z,
                7 => -x - z,
                8 => y + z,
                9 => -y + z,
                10 => y - z,
                _ => -y - z,
            }
        };
        let (u, v, w) = (fade(r.x), fade(r.y), fade(r.z));
        let plane = |dz| {
            lerp(
                lerp(grad(0, 0, dz), grad(1, 0, dz), u),
                lerp(grad(0, 1, dz), grad(1, 1, dz), u),
                v,
            )
        };
        lerp(plane(0), plane(1), w)
    }
}

/// Parameters of the fBm N(q) (Eq. 5.5) and the hole threshold (Eq. 5.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoleParams {
    /// User frequency f (> 0).
    pub frequency: f32,
    /// Octaves o (1..=16).
    pub octaves: u32,
    /// Persistence p ∈ [0, 1].
    pub persistence: f32,
    /// Hole threshold h: a texel is a hole where N < h.
    pub threshold: f32,
    /// Gradient grid size g: lattice cells across the map at f = 1.
    pub grid: f32,
    pub seed: u64,
}

impl HoleParams {
    pub fn validate(&self) -> Result<(), ShaftsError> {
        check_range("holes frequency", self.frequency, 1e-6, 1e4)?;
        check_range("holes persistence", self.persistence, 0.0, 1.0)?;
        check_range("holes threshold", self.threshold, -10.0, 10.0)?;
        check_range("holes grid", self.grid, 1e-6, 1e5)?;
        if !(1..=16).contains(&self.octaves) {
            return param(format!("holes octaves {} must lie in 1..=16", self.octaves));
        }
        Ok(())
    }
}

/// Eq. 5.5: N(q) = Σ_{i<o} pⁱ P(2ⁱ q) / max(1, o − i − 1), with P = (noise2 + 1)/2 ∈ [0, 1]
/// ("Perlin noise values between 0 and 1", §5.4.3). The printed equation shows P(q) in
/// every octave; octave i is read at frequency 2ⁱ, without which the octaves would only
/// rescale the same noise.
pub fn fbm(perlin: &Perlin, q: Vec2, octaves: u32, persistence: f32) -> f32 {
    (0..octaves)
        .map(|i| {
            let p01 = 0.5 * (perlin.noise2(q * (1u32 << i) as f32) + 1.0);
            persistence.powi(i as i32) * p01 / (octaves as f32 - i as f32 - 1.0).max(1.0)
        })
        .sum()
}

/// Noise lookup position q = t·g·f of texel (i, j) (t its center in [0, 1]²).
fn lattice_pos(p: &HoleParams, i: u32, j: u32, w: u32, h: u32) -> Vec2 {
    Vec2::new((i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32) * p.grid * p.frequency
}

/// The animated two-step lookup: q is first rotated by `angle` (= time · angular speed)
/// about the center of the lookup domain, the noise there offsets the original q, and N
/// is read at the offset point. A full turn gives back the same map.
pub fn animated_fbm(perlin: &Perlin, p: &HoleParams, q: Vec2, angle: f32) -> f32 {
    let c = Vec2::splat(0.5 * p.grid * p.frequency);
    let qr = c + Vec2::from_angle(angle).rotate(q - c);
    let offset = fbm(perlin, qr, p.octaves, p.persistence);
    fbm(perlin, q + Vec2::splat(offset), p.octaves, p.persistence)
}

/// Eq. 5.4 hole map H(t) of a `w`×`h` map: 1 (hole) where N(t g f) < h, else 0. With
/// `angle` = Some(a) the animated lookup is used.
pub fn hole_map(w: u32, h: u32, p: &HoleParams, angle: Option<f32>) -> Result<Map, ShaftsError> {
    p.validate()?;
    if let Some(a) = angle.filter(|a| !a.is_finite()) {
        return param(format!("holes animation angle {a} is not finite"));
    }
    let perlin = Perlin::new(p.seed);
    Map::from_fn(w, h, |i, j| {
        let q = lattice_pos(p, i, j, w, h);
        let n = match angle {
            Some(a) => animated_fbm(&perlin, p, q, a),
            None => fbm(&perlin, q, p.octaves, p.persistence),
        };
        if n >= p.threshold { 0.0 } else { 1.0 }
    })
}

fn same_size(a: &Map, b: &Map) -> Result<(), ShaftsError> {
    if (a.width, a.height) != (b.width, b.height) {
        return param(format!(
            "map sizes {}x{} and {}x{} differ",
            a.width, a.height, b.width, b.height
        ));
    }
    Ok(())
}

/// Holes in the chosen objects' own shadow map: max composition with the hole map pushes
/// hole texels to the far plane (depth 1).
pub fn apply_holes(object_depth: &Map, holes: &Map) -> Result<Map, ShaftsError> {
    same_size(object_depth, holes)?;
    let mut out = object_depth.clone();
    out.data.iter_mut().zip(&holes.data).for_each(|(z, hm)| *z = z.max(*hm));
    Ok(out)
}

/// The scattering shadow map from the rest of the scene and the holed objects: the
/// nearer occluder wins.
pub fn compose_min(a: &Map, b: &Map) -> Result<Map, ShaftsError> {
    same_size(a, b)?;
    let mut out = a.clone();
    out.data.iter_mut().zip(&b.data).for_each(|(x, y)| *x = x.min(*y));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> HoleParams {
        HoleParams {
            frequency: 0.3,
            octaves: 5,
            persistence: 0.5,
            threshold: 0.35,
            grid: 32.0,
            seed: 7,
        }
    }

    #[test]
    fn noise_is_zero_on_the_lattice_and_bounded() {
        let n = Perlin::new(1);
        for (x, y, z) in [(0, 0, 0), (3, -2, 5), (17, 200, -9), (255, 256, 1)] {
            assert!(n.noise2(Vec2::new(x as f32, y as f32)).abs() < 1e-6);
            assert!(n.noise3(Vec3::new(x as f32, y as f32, z as f32)).abs() < 1e-6);
        }
        let (mut m2, mut m3) = (0.0f32, 0.0f32);
        for k in 0..20_000 {
            let q = Vec3::new(k as f32 * 0.173, (k % 97) as f32 * 0.311, (k % 13) as f32 * 0.77);
            m2 = m2.max(n.noise2(q.truncate()).abs());
            m3 = m3.max(n.noise3(q).abs());
        }
        assert!(m2 <= std::f32::consts::FRAC_1_SQRT_2 + 1e-5 && m2 > 0.3, "{m2}");
        assert!(m3 <= 1.0 && m3 > 0.3, "{m3}");
        // Deterministic from the seed.
        let q = Vec2::new(1.3, 2.7);
        assert_eq!(Perlin::new(1).noise2(q), n.noise2(q));
        assert_ne!(Perlin::new(2).noise2(q), n.noise2(q));
    }

    #[test]
    fn fbm_follows_eq_5_5() {
        let n = Perlin::new(3);
        let p01 = |q: Vec2| 0.5 * (n.noise2(q) + 1.0);
        for q in [Vec2::new(0.3, 0.9), Vec2::new(5.5, -2.25)] {
            assert_eq!(fbm(&n, q, 1, 0.5), p01(q), "one octave is the base noise in [0, 1]");
            // o = 3: weights 1/2, p/1, p²/1.
            let want = p01(q) / 2.0 + 0.5 * p01(2.0 * q) + 0.25 * p01(4.0 * q);
            assert!((fbm(&n, q, 3, 0.5) - want).abs() < 1e-6);
        }
        assert_eq!(fbm(&n, Vec2::new(4.0, 9.0), 1, 0.5), 0.5);
    }

    #[test]
    fn holes_exactly_where_noise_is_below_the_threshold() {
        let p = params();
        let h = hole_map(48, 40, &p, None).unwrap();
        let perlin = Perlin::new(p.seed);
        for j in 0..40 {
            for i in 0..48 {
                let n = fbm(&perlin, lattice_pos(&p, i, j, 48, 40), 5, 0.5);
                assert_eq!(h.get(i, j), if n < p.threshold { 1.0 } else { 0.0 });
            }
        }
        let frac = h.data.iter().sum::<f32>() / h.data.len() as f32;
        assert!(frac > 0.05 && frac < 0.95, "{frac}");
        assert!(
            hole_map(8, 8, &HoleParams { threshold: 0.0, ..p }, None)
                .unwrap()
                .data
                .iter()
                .all(|&v| v == 0.0)
        );
        assert!(
            hole_map(8, 8, &HoleParams { threshold: 2.0, ..p }, None)
                .unwrap()
                .data
                .iter()
                .all(|&v| v == 1.0)
        );
        // Applying: holes go to the far plane, the rest keeps its depth; min composition.
        let obj = Map::new(48, 40, 0.4).unwrap();
        let holed = apply_holes(&obj, &h).unwrap();
        assert!(
            holed
                .data
                .iter()
                .zip(&h.data)
                .all(|(z, m)| *z == if *m == 1.0 { 1.0 } else { 0.4 })
        );
        let scene = Map::new(48, 40, 0.7).unwrap();
        let c = compose_min(&scene, &holed).unwrap();
        assert!(
            c.data
                .iter()
                .zip(&h.data)
                .all(|(z, m)| *z == if *m == 1.0 { 0.7 } else { 0.4 })
        );
    }

    #[test]
    fn animation_is_deterministic_continuous_and_periodic() {
        let p = params();
        let n = Perlin::new(p.seed);
        let q = Vec2::new(3.1, 4.7);
        let a = animated_fbm(&n, &p, q, 0.4);
        assert_eq!(a, animated_fbm(&n, &p, q, 0.4));
        assert!((animated_fbm(&n, &p, q, 0.4 + 1e-4) - a).abs() < 1e-2);
        assert!((animated_fbm(&n, &p, q, 0.4 + std::f32::consts::TAU) - a).abs() < 1e-4);
        let h0 = hole_map(32, 32, &p, Some(0.0)).unwrap();
        let h1 = hole_map(32, 32, &p, Some(1.0)).unwrap();
        assert_ne!(h0, h1, "the holes move");
    }

    #[test]
    fn bad_parameters_are_errors() {
        let p = params();
        assert!(
            hole_map(
                8,
                8,
                &HoleParams {
                    frequency: f32::NAN,
                    ..p
                },
                None
            )
            .unwrap_err()
            .to_string()
            .contains("frequency")
        );
        assert!(hole_map(8, 8, &HoleParams { octaves: 0, ..p }, None).is_err());
        assert!(hole_map(8, 8, &HoleParams { persistence: 1.5, ..p }, None).is_err());
        assert!(hole_map(8, 8, &p, Some(f32::INFINITY)).is_err());
        assert!(apply_holes(&Map::new(8, 8, 0.0).unwrap(), &Map::new(8, 9, 0.0).unwrap()).is_err());
    }
}
