//! Glowing particles (seed §3.5.2), CPU reference of glsl/radiosity/particles.comp: many
//! omnidirectional lights (views with φ = π, "spherical view volumes") in the scene's empty
//! space, each shadowed by its own fused map.
//!
//! Placement (CPU only; a few thousand hashes per frame): particle i tries up to 64
//! candidates, each a hashed point in the occupied voxels' bounding box with a circular
//! loop of radius `drift` in a hashed plane, a hashed phase and a period of 0.75..1.25 ×
//! `period`; the first candidate whose loop is in empty voxels at 32 points along it is
//! kept (the others count as dropped after 64 failures). The particle is at its loop's
//! point for `time`, so animation is smooth and periodic. The set is sorted by the Morton
//! code of the loop centers, so the groups of 64 (the same two-level culling as the VPLs)
//! are compact; `ray` keeps the particle's index i.

use glam::Vec3;

use super::gather::{Bounds, GBuffer, GPixel, Hierarchy, build_hierarchy, culled, visible};
use super::vpl::{Light, Vpl, occupied_bounds};
use super::{MAX_VIEWS, RadiosityError, bad, maps, non_negative, positive};
use crate::dag::Dag;
use crate::dag::trace::sample;

#[derive(Clone, Debug, PartialEq)]
pub struct ParticleOptions {
    pub count: u32,
    pub seed: u32,
    /// Animation time in seconds.
    pub time: f32,
    /// Glow reach in grid units (no light beyond).
    pub radius: f32,
    /// Glow color scale (the hashed hue has value 1).
    pub intensity: f32,
    /// Loop radius in grid units.
    pub drift: f32,
    /// Mean loop period in seconds.
    pub period: f32,
    /// Radius of the emissive spot drawn for each particle (grid units; 0 = none).
    pub spot_radius: f32,
    pub spot_intensity: f32,
    /// Shadowed by each particle's fused map (off = unshadowed glow, the seed's left image).
    pub shadows: bool,
    pub clamp_distance: f32,
    pub depth_bias: f32,
    pub slope_bias: f32,
    pub map_res: u32,
    pub maps: maps::MapMethod,
    pub ambient: f32,
    /// Optional sun, for particles in a lit scene.
    pub light: Option<Light>,
    pub background: Vec3,
}

impl Default for ParticleOptions {
    fn default() -> Self {
        Self {
            count: 256,
            seed: 0,
            time: 0.0,
            radius: 8.0,
            intensity: 4.0,
            drift: 1.5,
            period: 4.0,
            spot_radius: 0.35,
            spot_intensity: 2.0,
            shadows: true,
            clamp_distance: 1.0,
            depth_bias: 1.0,
            slope_bias: 0.25,
            map_res: 16,
            maps: maps::MapMethod::MegaViews,
            ambient: 0.02,
            light: None,
            background: Vec3::ZERO,
        }
    }
}

impl ParticleOptions {
    pub fn check(&self) -> Result<(), RadiosityError> {
        if self.count == 0 || self.count > MAX_VIEWS {
            return bad("particle count", self.count, "1..=2^24");
        }
        if !self.time.is_finite() {
            return bad("time", self.time, "finite");
        }
        positive("particle radius", self.radius)?;
        non_negative("particle intensity", self.intensity)?;
        non_negative("drift", self.drift)?;
        positive("period", self.period)?;
        non_negative("spot_radius", self.spot_radius)?;
        non_negative("spot_intensity", self.spot_intensity)?;
        positive("clamp_distance", self.clamp_distance)?;
        non_negative("depth_bias", self.depth_bias)?;
        non_negative("slope_bias", self.slope_bias)?;
        non_negative("ambient", self.ambient)?;
        maps::check_res(self.map_res)?;
        if let Some(l) = &self.light {
            l.checked()?;
        }
        if !self.background.is_finite() {
            return bad("background", self.background, "finite");
        }
        Ok(())
    }
}

/// Placed particles (as views with their glow color in `radiance`).
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleSet {
    pub particles: Vec<Vpl>,
    /// Particles with no empty loop found in 64 tries.
    pub dropped: u32,
}

fn hsv(h: f32, s: f32, v: f32) -> Vec3 {
    let k = |n: f32| {
        let k = (n + h * 6.0) % 6.0;
        v - v * s * k.min(4.0 - k).clamp(0.0, 1.0)
    };
    Vec3::new(k(5.0), k(3.0), k(1.0))
}

fn empty_at(dag: &Dag, p: Vec3) -> bool {
    let side = (1u64 << dag.levels) as f32;
    if !(p.min_element() >= 0.0 && p.max_element() < side) {
        return false;
    }
    dag.query(p.x as u32, p.y as u32, p.z as u32, dag.levels).is_none()
}

/// Places `opts.count` particles at time `opts.time`.
pub fn place_particles(dag: &Dag, opts: &ParticleOptions) -> Result<ParticleSet, RadiosityError> {
    use rayon::prelude::*;
    opts.check()?;
    let (lo, hi) = occupied_bounds(dag).ok_or(RadiosityError::EmptyScene)?;
    let (lo, ext) = (lo.as_vec3(), (hi - lo).as_vec3());
    let seed_mix = crate::hash::hash32(opts.seed ^ 0x27d4_eb2f);
    let tau = std::f32::consts::TAU;
    let placed: Vec<Option<(u64, Vpl)>> = (0..opts.count)
        .into_par_iter()
        .map(|i| {
            for attempt in 0..64u32 {
                let key = crate::hash::hash32(i.wrapping_mul(64).wrapping_add(attempt)) ^ seed_mix;
                let r = |k: u32| sample(key, k / 2, k % 2);
                let base = lo + ext * Vec3::new(r(0), r(1), r(2));
                let z = 2.0 * r(3) - 1.0;
                let a = tau * r(4);
                let axis = Vec3::new(
                    (1.0 - z * z).max(0.0).sqrt() * a.cos(),
                    z,
                    (1.0 - z * z).max(0.0).sqrt() * a.sin(),
                );
                let helper = if axis.x.abs() > 0.5 { Vec3::Y } else { Vec3::X };
                let e1 = helper.cross(axis).normalize();
                let e2 = axis.cross(e1);
                let at = |angle: f32| base + (e1 * angle.cos() + e2 * angle.sin()) * opts.drift;
                if !(0..32).all(|k| empty_at(dag, at(tau * k as f32 / 32.0))) {
                    continue;
                }
                let period = opts.period * (0.75 + 0.5 * r(6));
                let phase = tau * r(5) + tau * (opts.time / period).fract();
                // Between the checked loop points a position may graze the grid's border.
                let p = at(phase).clamp(Vec3::ZERO, Vec3::splat(super::vpl::grid_max(dag.levels)));
                let color = hsv(r(7), 0.6, 1.0) * opts.intensity;
                let cell = base.floor().max(Vec3::ZERO).as_uvec3();
                let code = crate::voxel::morton::encode(cell.x, cell.y, cell.z);
                return Some((
                    code,
                    Vpl {
                        pos: p.to_array(),
                        phi: std::f32::consts::PI,
                        normal: [1.0, 0.0, 0.0],
                        ray: i,
                        radiance: color.to_array(),
                        bounce: 0,
                        voxel: p.floor().max(Vec3::ZERO).as_uvec3().to_array(),
                        pad: 0,
                    },
                ));
            }
            None
        })
        .collect();
    let dropped = placed.iter().filter(|p| p.is_none()).count() as u32;
    let mut keyed: Vec<(u64, Vpl)> = placed.into_iter().flatten().collect();
    keyed.sort_by_key(|(code, v)| (*code, v.ray));
    Ok(ParticleSet {
        particles: keyed.into_iter().map(|(_, v)| v).collect(),
        dropped,
    })
}

/// Checked particle shading parameters as the shader gets them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleParams {
    pub radius: f32,
    pub clamp2: f32,
    pub depth_bias: f32,
    pub slope_bias: f32,
    pub shadows: bool,
    pub res: u32,
    pub spot_radius: f32,
    pub spot_intensity: f32,
}

impl ParticleParams {
    pub fn from_options(o: &ParticleOptions) -> Result<Self, RadiosityError> {
        o.check()?;
        Ok(Self {
            radius: o.radius,
            clamp2: o.clamp_distance * o.clamp_distance,
            depth_bias: o.depth_bias,
            slope_bias: o.slope_bias,
            shadows: o.shadows,
            res: o.map_res,
            spot_radius: o.spot_radius,
            spot_intensity: o.spot_intensity,
        })
    }
}

/// Glow irradiance at one pixel: every particle within the radius, shadowed by its map.
pub fn glow_pixel(px: &GPixel, parts: &[Vpl], h: &Hierarchy, maps: &[f32], pp: &ParticleParams) -> Vec3 {
    if !px.is_hit() {
        return Vec3::ZERO;
    }
    let (x, n) = (Vec3::from(px.pos), Vec3::from(px.normal));
    let mut e = Vec3::ZERO;
    let r2 = pp.radius * pp.radius;
    for s in h.supers.iter().filter(|s| !culled(s, x, n, pp.radius)) {
        for g in h.groups[s.first as usize..(s.first + s.count) as usize].iter() {
            if culled(g, x, n, pp.radius) {
                continue;
            }
            for k in g.first..g.first + g.count {
                let v = &parts[k as usize];
                let p = Vec3::from(v.pos);
                let w = x - p;
                let d2 = w.dot(w);
                if d2 >= r2 || d2 <= 0.0 {
                    continue;
                }
                let cx = -n.dot(w / d2.sqrt());
                if cx <= 0.0 {
                    continue;
                }
                if pp.shadows && !visible(maps, k, pp.res, p, px.voxel_center(), cx, pp.depth_bias, pp.slope_bias) {
                    continue;
                }
                let f = 1.0 - d2 / r2;
                e += Vec3::from(v.radiance) * (cx * f * f / d2.max(pp.clamp2));
            }
        }
    }
    e
}

/// Whether the ray (eye, unit dir) up to `t_max` passes within `reach` of sphere `b`.
fn ray_culled(b: &Bounds, eye: Vec3, dir: Vec3, t_max: f32, reach: f32) -> bool {
    let oc = Vec3::from(b.center) - eye;
    let tc = oc.dot(dir);
    let r = b.radius + reach;
    let dist2 = (oc - dir * tc).length_squared();
    dist2 > r * r || tc + r < 0.0 || tc - r > t_max
}

/// Emissive spots of the particles in front of the hit along one camera ray.
pub fn spots_pixel(eye: Vec3, dir: Vec3, t_max: f32, parts: &[Vpl], h: &Hierarchy, pp: &ParticleParams) -> Vec3 {
    let mut e = Vec3::ZERO;
    if pp.spot_radius <= 0.0 || pp.spot_intensity <= 0.0 {
        return e;
    }
    let sr2 = pp.spot_radius * pp.spot_radius;
    for s in h
        .supers
        .iter()
        .filter(|s| !ray_culled(s, eye, dir, t_max, pp.spot_radius))
    {
        for g in h.groups[s.first as usize..(s.first + s.count) as usize].iter() {
            if ray_culled(g, eye, dir, t_max, pp.spot_radius) {
                continue;
            }
            for v in &parts[g.first as usize..(g.first + g.count) as usize] {
                let oc = Vec3::from(v.pos) - eye;
                let tc = oc.dot(dir);
                if tc <= 0.0 || tc >= t_max {
                    continue;
                }
                let dist2 = (oc - dir * tc).length_squared();
                if dist2 < sr2 {
                    e += Vec3::from(v.radiance) * (pp.spot_intensity * (1.0 - dist2 / sr2));
                }
            }
        }
    }
    e
}

/// A rendered particle frame (linear RGB, row-major).
#[derive(Clone, Debug, Default)]
pub struct ParticleImage {
    pub width: u32,
    pub height: u32,
    /// Glow irradiance at each hit.
    pub glow: Vec<[f32; 4]>,
    /// Emissive spots along each camera ray.
    pub spots: Vec<[f32; 4]>,
    /// albedo · (light · direct + ambient + glow) + spots; misses: background + spots.
    pub color: Vec<[f32; 4]>,
    pub particles: u32,
    pub timings: Vec<crate::gpu::Timing>,
}

/// Shades the particles on the CPU (maps may be empty when `opts.shadows` is off).
pub fn shade_cpu(
    gb: &GBuffer,
    parts: &[Vpl],
    maps: &[f32],
    opts: &ParticleOptions,
) -> Result<ParticleImage, RadiosityError> {
    use rayon::prelude::*;
    let pp = ParticleParams::from_options(opts)?;
    if pp.shadows {
        maps::check_maps(maps.len() as u64, parts.len() as u64, pp.res)?;
    }
    let h = build_hierarchy(parts);
    let light = opts
        .light
        .map(|l| l.checked())
        .transpose()?
        .map_or(Vec3::ZERO, |l| l.color);
    let cam = gb.camera;
    let w = cam.width;
    let out: Vec<([f32; 4], [f32; 4], [f32; 4])> = gb
        .pixels
        .par_iter()
        .enumerate()
        .map(|(p, px)| {
            let p = p as u32;
            let g = glow_pixel(px, parts, &h, maps, &pp);
            let t_max = if px.is_hit() { px.t } else { f32::INFINITY };
            let s = spots_pixel(cam.eye, cam.ray_dir(p % w, p / w), t_max, parts, &h, &pp);
            let base = if px.is_hit() {
                Vec3::from(px.albedo) * (light * px.direct + Vec3::splat(opts.ambient) + g)
            } else {
                opts.background
            };
            (
                g.extend(0.0).to_array(),
                s.extend(0.0).to_array(),
                (base + s).extend(1.0).to_array(),
            )
        })
        .collect();
    Ok(ParticleImage {
        width: gb.width(),
        height: gb.height(),
        glow: out.iter().map(|o| o.0).collect(),
        spots: out.iter().map(|o| o.1).collect(),
        color: out.iter().map(|o| o.2).collect(),
        particles: parts.len() as u32,
        timings: vec![],
    })
}
