//! Light-map optimization (seed §5.4.2): the linear operator T of Eq. 5.1 with a light
//! map x scaling the light per light-map texel (the light's orthographic projection, here
//! the shadow map's light view at its own resolution), its adjoint Tᵀ (back-projection
//! with the same weights), and matrix-free conjugate gradient for min ½‖Tx − b‖².
//!
//! Ray k (origin o, unit direction ω, length s) is marched with M steps of Δt = s/M at
//! t_j = (j + ½)Δt; step j adds weight w_kj = σt Δt ρ f V(x_j) e^(−t_j σt) to light-map
//! texel τ(x_j) (points outside the light map carry no light):
//! (Tx)_k = Σ_j w_kj x[τ(x_j)], (Tᵀb)[τ] = Σ_{k, j: τ(x_j) = τ} w_kj b_k.
//! One color channel; RGB is three independent solves.

use glam::Vec3;

use super::error::{ShaftsError, param};
use super::map::{Map, check_size};
use super::scatter::{Medium, hg_phase};
use super::shadow_map::ShadowMap;
use crate::camera::Camera;

/// One constraint ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub length: f32,
}

/// The rays of constraint pixels (i, j) of `cam`, with lengths from `ray_len`.
pub fn rays_from_pixels(cam: &Camera, ray_len: &Map, pixels: &[(u32, u32)]) -> Result<Vec<Ray>, ShaftsError> {
    pixels
        .iter()
        .map(|&(i, j)| {
            if i >= cam.width || j >= cam.height || (ray_len.width, ray_len.height) != (cam.width, cam.height) {
                return param(format!(
                    "constraint pixel ({i}, {j}) is outside the {}x{} view",
                    cam.width, cam.height
                ));
            }
            Ok(Ray {
                origin: cam.eye,
                dir: cam.ray_dir(i, j),
                length: ray_len.get(i, j),
            })
        })
        .collect()
}

/// T for a set of rays, a light map of `width`×`height` texels and `steps` per ray.
pub struct LightTransport<'a> {
    pub sm: &'a ShadowMap,
    pub medium: Medium,
    pub width: u32,
    pub height: u32,
    pub steps: u32,
    pub bias: f32,
    pub rays: Vec<Ray>,
}

/// Outcome of [`LightTransport::solve`].
#[derive(Clone, Debug)]
pub struct Solution {
    pub x: Vec<f32>,
    /// ‖b − Tx‖ before each iteration and after the last.
    pub residuals: Vec<f64>,
    pub iterations: usize,
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
}

impl<'a> LightTransport<'a> {
    pub fn new(
        sm: &'a ShadowMap,
        medium: Medium,
        width: u32,
        height: u32,
        steps: u32,
        bias: f32,
        rays: Vec<Ray>,
    ) -> Result<Self, ShaftsError> {
        check_size(width, height)?;
        medium.validate()?;
        if steps == 0 {
            return param("light-map marching steps must be ≥ 1");
        }
        if let Some(k) = rays
            .iter()
            .position(|r| !(r.origin.is_finite() && r.dir.is_finite() && r.length.is_finite() && r.length >= 0.0))
        {
            return param(format!("constraint ray {k} is not finite or has a negative length"));
        }
        Ok(Self {
            sm,
            medium,
            width,
            height,
            steps,
            bias,
            rays,
        })
    }

    /// Calls `f(texel, weight)` for every marching step of ray `k` inside the light map.
    fn for_weights(&self, k: usize, mut f: impl FnMut(usize, f32)) {
        let r = &self.rays[k];
        let dt = r.length / self.steps as f32;
        let m = &self.medium;
        let phase = hg_phase(m.g, r.dir.dot(self.sm.light.dir));
        for j in 0..self.steps {
            let t = (j as f32 + 0.5) * dt;
            let p = r.origin + r.dir * t;
            let uv = self.sm.light.to_texel(p, self.width, self.height);
            if !(uv.x >= 0.0 && uv.y >= 0.0 && uv.x < self.width as f32 && uv.y < self.height as f32) {
                continue;
            }
            let v = self.sm.visibility(p, self.bias);
            if v == 0.0 {
                continue;
            }
            let texel = uv.y as usize * self.width as usize + uv.x as usize;
            f(texel, m.sigma_t * dt * m.albedo * phase * v * (-t * m.sigma_t).exp());
        }
    }

    pub fn texels(&self) -> usize {
        (self.width * self.height) as usize
    }

    /// T x: the scattering of each constraint ray with light map `x`.
    pub fn apply(&self, x: &[f32]) -> Vec<f32> {
        (0..self.rays.len())
            .map(|k| {
                let mut acc = 0.0;
                self.for_weights(k, |t, w| acc += w * x[t]);
                acc
            })
            .collect()
    }

    /// Tᵀ b: back-projection of ray values into the light map with the same weights.
    pub fn apply_t(&self, b: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; self.texels()];
        for (k, &bk) in b.iter().enumerate() {
            self.for_weights(k, |t, w| out[t] += w * bk);
        }
        out
    }

    /// Conjugate gradient on the normal equations TᵀT x = Tᵀ b (CGLS form, which keeps
    /// ‖b − Tx‖ non-increasing), from `x0`, until ‖Tᵀ r‖ ≤ tol · ‖Tᵀ b‖ or `max_iter`.
    pub fn solve(&self, b: &[f32], x0: &[f32], max_iter: usize, tol: f64) -> Result<Solution, ShaftsError> {
        if b.len() != self.rays.len() || x0.len() != self.texels() {
            return param(format!(
                "CG sizes: b {} (rays {}), x0 {} (texels {})",
                b.len(),
                self.rays.len(),
                x0.len(),
                self.texels()
            ));
        }
        let mut x = x0.to_vec();
        let tx = self.apply(&x);
        let mut r: Vec<f32> = b.iter().zip(&tx).map(|(b, t)| b - t).collect();
        let mut s = self.apply_t(&r);
        let mut p = s.clone();
        let mut gamma = dot(&s, &s);
        let stop = tol * tol * dot(&self.apply_t(b), &self.apply_t(b)).max(f64::MIN_POSITIVE);
        let mut residuals = vec![dot(&r, &r).sqrt()];
        let mut iterations = 0;
        while iterations < max_iter && gamma > stop {
            let q = self.apply(&p);
            let qq = dot(&q, &q);
            if qq == 0.0 {
                break;
            }
            let alpha = gamma / qq;
            x.iter_mut().zip(&p).for_each(|(x, p)| *x += (alpha * *p as f64) as f32);
            r.iter_mut().zip(&q).for_each(|(r, q)| *r -= (alpha * *q as f64) as f32);
            s = self.apply_t(&r);
            let g2 = dot(&s, &s);
            let beta = g2 / gamma;
            gamma = g2;
            p.iter_mut()
                .zip(&s)
                .for_each(|(p, s)| *p = *s + (beta * *p as f64) as f32);
            residuals.push(dot(&r, &r).sqrt());
            iterations += 1;
        }
        Ok(Solution {
            x,
            residuals,
            iterations,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passes::shafts::shadow_map::LightView;

    fn rand(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Light from the top over [−2, 2]³, a small roof shadowing part of the volume;
    /// every pixel of a 24×16 view is a constraint; a 4×4 light map.
    fn problem(sm: &ShadowMap) -> LightTransport<'_> {
        let cam = Camera::look_at(
            Vec3::new(0.5, 3.0, 5.0),
            Vec3::new(0.0, -0.5, 0.0),
            Vec3::Y,
            60.0,
            24,
            16,
        )
        .unwrap();
        let len = Map::new(24, 16, 8.0).unwrap();
        let px: Vec<(u32, u32)> = (0..16).flat_map(|j| (0..24).map(move |i| (i, j))).collect();
        let rays = rays_from_pixels(&cam, &len, &px).unwrap();
        LightTransport::new(
            sm,
            Medium {
                sigma_t: 0.3,
                albedo: 0.9,
                g: 0.2,
            },
            4,
            4,
            96,
            1e-4,
            rays,
        )
        .unwrap()
    }

    fn shadow() -> ShadowMap {
        let light = LightView::fit(Vec3::Y, Vec3::splat(-2.0), Vec3::splat(2.0)).unwrap();
        let depth = Map::from_fn(32, 32, |i, j| {
            if (8..14).contains(&i) && (10..20).contains(&j) {
                0.2
            } else {
                1.0
            }
        })
        .unwrap();
        ShadowMap { light, depth }
    }

    #[test]
    fn back_projection_is_the_adjoint() {
        let sm = shadow();
        let t = problem(&sm);
        let mut seed = 11;
        let x: Vec<f32> = (0..t.texels()).map(|_| rand(&mut seed) - 0.5).collect();
        let y: Vec<f32> = (0..t.rays.len()).map(|_| rand(&mut seed) - 0.5).collect();
        let (a, b) = (dot(&t.apply(&x), &y), dot(&x, &t.apply_t(&y)));
        assert!((a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1e-3), "{a} vs {b}");
        // Light maps scale linearly, and most rays see some light.
        let ones = vec![1.0; t.texels()];
        let (t1, t2) = (t.apply(&ones), t.apply(&vec![2.0; t.texels()]));
        assert!(t1.iter().zip(&t2).all(|(a, b)| (2.0 * a - b).abs() <= 1e-6 * b.abs()));
        assert!(t1.iter().filter(|&&v| v > 0.0).count() > t1.len() / 2);
    }

    #[test]
    fn cg_recovers_a_known_light_map_with_monotone_residuals() {
        let sm = shadow();
        let t = problem(&sm);
        let mut seed = 5;
        let truth: Vec<f32> = (0..t.texels()).map(|_| 0.5 + rand(&mut seed)).collect();
        let b = t.apply(&truth);
        let sol = t.solve(&b, &vec![1.0; t.texels()], 200, 1e-7).unwrap();
        for w in sol.residuals.windows(2) {
            assert!(w[1] <= w[0] * (1.0 + 1e-6), "residual rose: {:?}", sol.residuals);
        }
        assert!(
            *sol.residuals.last().unwrap() < 1e-4 * sol.residuals[0],
            "{:?}",
            sol.residuals
        );
        let err = sol.x.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(err < 1e-2, "light map error {err} after {} iterations", sol.iterations);
        assert!(sol.iterations <= 40);
        assert!(t.solve(&b[1..], &truth, 5, 1e-6).is_err());
    }
}
