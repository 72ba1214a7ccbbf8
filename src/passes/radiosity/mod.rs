//! The MegaViews applications of seed §3.5: instant radiosity (§3.5.1) and glowing
//! particles (§3.5.2), as GPU compute passes with CPU references. Everything is in grid
//! units (DESIGN §2: voxel (x,y,z) covers [x,x+1]×[y,y+1]×[z,z+1]); colors are linear RGB.
//!
//! # Data flow (one frame)
//!
//! ```text
//! light ──[vpl]──> VPLs (views: pos, normal, φ = π/2; radiance) ──> MegaViews ──> fused maps
//! camera ─[gbuffer]─> per pixel: exit point, normal, albedo, shadowed N·L, hit voxel
//! gbuffer + VPLs + maps ─[gather]─> indirect irradiance ─[bilateral]─> filtered
//! final = albedo · (light · N·L · shadow + ambient + filtered indirect)
//! ```
//!
//! The fused shadow maps come in as one flat `f32[n_views · 2 · R · R]` array in the views'
//! order, each view's dual paraboloid map laid out as
//! [`paraboloid::direction_to_pixel`](crate::passes::megaviews::paraboloid::direction_to_pixel)
//! says; the value is the distance from the view's position to the nearest voxel center in
//! that pixel's direction (`+inf` where empty). [`maps`] makes them with the GPU MegaViews
//! ([`GpuMapMaker`]) or on the CPU with the MegaViews reference (or brute force).
//!
//! # Conventions chosen here (CPU and GPU do the same)
//!
//! - **Light** ([`Light`]). A directional light (a sun): unit `to_light` and `color` = the
//!   irradiance it gives a surface facing it (linear RGB). Direct light at a point = albedo ·
//!   color · max(0, N·L), zeroed by a full-resolution shadow ray, like [`crate::dag::trace`].
//!   Or a spot light at a position, shining along −`to_light` inside a hard-edged cone of
//!   half angle α, `color` = its radiant intensity: direct light = albedo · color ·
//!   max(0, N·L) / max(d², 1), zeroed outside the cone and by a shadow-ray hit nearer than
//!   the light. Spot VPLs are placed in the same way as below, but from an s × s grid of
//!   directions uniform in the cone's solid angle Ω = 2π(1 − cos α) (each ray carries
//!   color · Ω / s²); this puts the VPLs "in close proximity of a smaller part of the scene",
//!   where the seed reports MegaViews' largest speedups.
//! - **VPL generation** ([`vpl`]): a stratified s × s grid of light rays over the square that
//!   bounds the occupied voxels seen from the light, one jittered ray per cell, cells walked
//!   in 8 × 8 tiles (so consecutive VPLs are neighbors). A hit voxel with albedo ρ and normal
//!   n gives a VPL at hit point + [`VplOptions::push_off`] · n (default 0.5 grid units;
//!   clamped into the scene grid [0, 2^L)³, which the MegaViews view tree spans), direction n, φ = π/2, radiance ρ · color · A / π (A = the ray's cross-section ⊥ the
//!   light). The brief's extra max(0, n·l) is *not* applied: the rays are spaced uniformly
//!   across the light's cross-section, so a surface at angle θ already receives cos θ times
//!   fewer rays; the factor is used only as a test (a hit on a normal facing away ends the
//!   path without a VPL). Bounces (up to 4 VPLs per light ray, the seed's 4-bounce set):
//!   one cosine-weighted direction around n ([`crate::dag::trace::sample`] streams), the
//!   next hit's radiance is the previous one × its albedo. VPLs are numbered by (light ray,
//!   bounce), compacted by a prefix sum, so the order is deterministic and the same on the
//!   CPU and the GPU.
//! - **Gathering** ([`gather`]): per pixel, the VPLs are grouped 64 at a time (consecutive in
//!   the VPL array), and 64 groups form a super-group; each level has a bounding sphere of
//!   positions and a normal cone widened by φ. A group is culled when it lies wholly behind
//!   the pixel's tangent plane, wholly beyond `distance_cutoff`, or when the pixel lies
//!   outside every hemisphere of its VPLs (the seed's cone cull, Fig. 3.4, and a half-space
//!   test, below). Of the C
//!   surviving VPLs, S = `vpl_samples` are taken by stratified sampling of the survivors'
//!   concatenation (sample s at ⌊(s + u_s)/S · C⌋, u_s from [`crate::dag::trace::sample`]
//!   keyed by the pixel) and rescaled by C / S; when C ≤ S every survivor is taken once.
//!   Contribution: radiance · cos θ_vpl · cos θ_pixel / max(d², clamp²) · visibility.
//! - **Visibility** from the fused map: the receiver is its hit voxel's *center* q (maps
//!   store distances to voxel centers, so a receiver sees itself at exactly its depth);
//!   visible when |q − p| ≤ depth(pixel of q − p) + `depth_bias` + `slope_bias` · |q − p| ·
//!   (2√2/R) · min(tan θ_pixel, 4) (defaults 1 grid unit and 0.25: one voxel for the
//!   center-vs-center quantization of MegaViews' shared nodes, plus the depth spread of a
//!   quarter of a map pixel's cone, 2√2/R its half diagonal, across a surface tilted by θ;
//!   a larger slope factor lets light leak through walls a few voxels thick).
//! - **Culling tests** per group (and super-group) of the pixel at x with normal n: sphere
//!   behind the tangent plane (n · (c − x) + r ≤ 0), beyond the cutoff (|x − c| − r >
//!   cutoff), the seed's cone test, and for hemispherical views a half-space test that is
//!   tight for flat groups: with axis a, every direction within `spread` = 2 sin(θ/2) of a,
//!   and `plane` ≤ a · p, no VPL faces x when a · x − plane + spread · (|x − c| + r) ≤ 0.
//! - **Cross bilateral filter** ([`gather::bilateral_cpu`]) of the indirect irradiance,
//!   guided by the G-buffer: spatial Gaussian × Gaussian in depth relative to the center's
//!   depth × (n_p · n_q)^power; misses are never used.
//! - **Particles** ([`particles`]): omnidirectional views (φ = π) placed in empty space by a
//!   deterministic hash, each on a circular loop in a random plane (position at `time`).
//!   Per pixel: Σ color · cos θ · (1 − (d/radius)²)² / max(d², clamp²) · visibility over the
//!   particles within `radius`, plus the particles as emissive spots on the camera rays.

pub mod gather;
pub mod gpu_gather;
pub mod gpu_particles;
pub mod gpu_scene;
pub mod gpu_vpl;
pub mod maps;
pub mod particles;
pub mod scenes;
pub mod vpl;

#[cfg(test)]
mod tests;

use glam::Vec3;

use crate::camera::Camera;
use crate::dag::Dag;
use crate::gpu::GpuError;
use crate::passes::megaviews::MegaViewsError;

pub use gather::{BilateralOptions, GBuffer, GPixel, GiImage, gbuffer_cpu};
pub use gpu_gather::{GpuGBuffer, render_gi_gpu};
pub use gpu_particles::{GpuParticles, render_particles_gpu};
pub use gpu_scene::{GiScene, RadiosityPass};
pub use gpu_vpl::GpuVpls;
pub use maps::{GpuMapMaker, MapMethod};
pub use particles::{ParticleImage, ParticleOptions, ParticleSet};
pub use vpl::{Light, Spot, Vpl, VplOptions, VplSet};

/// Bad input to the radiosity and particle passes: named parameter, value, what is allowed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RadiosityError {
    #[error("{name} = {value}: expected {expected}")]
    Parameter {
        name: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("fused maps hold {got} values; {views} views × 2 × {res}² = {expected} expected")]
    MapSize {
        got: u64,
        expected: u64,
        views: u64,
        res: u32,
    },
    #[error("the scene is empty: no voxels")]
    EmptyScene,
    #[error("scene of {0} levels: the GPU tracer handles at most 17")]
    TooDeep(u32),
    #[error("{what} of {count} exceeds the limit of {max}")]
    TooMany { what: &'static str, count: u64, max: u64 },
    #[error("MegaViews: {0}")]
    MegaViews(#[from] MegaViewsError),
}

impl From<RadiosityError> for GpuError {
    fn from(e: RadiosityError) -> Self {
        GpuError::Invalid(e.to_string())
    }
}

pub(crate) fn bad<T>(
    name: &'static str,
    value: impl std::fmt::Display,
    expected: &'static str,
) -> Result<T, RadiosityError> {
    Err(RadiosityError::Parameter {
        name,
        value: value.to_string(),
        expected,
    })
}

/// Checks `v` is finite and > 0.
pub(crate) fn positive(name: &'static str, v: f32) -> Result<f32, RadiosityError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        bad(name, v, "a finite number > 0")
    }
}

/// Checks `v` is finite and ≥ 0.
pub(crate) fn non_negative(name: &'static str, v: f32) -> Result<f32, RadiosityError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        bad(name, v, "a finite number ≥ 0")
    }
}

/// Largest VPL or particle count (f32 sample arithmetic is exact below 2^24).
pub const MAX_VIEWS: u32 = 1 << 24;

/// Everything one instant-radiosity frame needs besides the scene and the camera.
#[derive(Clone, Debug, PartialEq)]
pub struct RadiosityOptions {
    pub light: Light,
    /// 1 = every VPL on a light-ray hit; 2..=4 = each light ray also bounces and leaves one
    /// VPL per bounce (the seed's 4-bounce VPLs).
    pub bounces: u32,
    /// VPL budget: s × s light rays with s = ⌊√(vpl_count / bounces)⌋, so at most
    /// `vpl_count` VPLs.
    pub vpl_count: u32,
    /// Capacity of the VPL buffer (default `vpl_count`); VPLs beyond it are dropped and
    /// counted as overflow.
    pub vpl_capacity: Option<u32>,
    /// VPL offset from the hit point along the normal, grid units.
    pub push_off: f32,
    /// VPLs gathered per pixel (of the survivors of culling).
    pub vpl_samples: u32,
    /// Optional distance beyond which VPLs are ignored (grid units).
    pub distance_cutoff: Option<f32>,
    /// Hierarchical culling of VPL groups (off = sample every VPL; for comparisons).
    pub culling: bool,
    /// d² is clamped below at clamp_distance² (grid units) against VPL singularities.
    pub clamp_distance: f32,
    pub depth_bias: f32,
    pub slope_bias: f32,
    /// Cross bilateral filter of the indirect light (None = off).
    pub bilateral: Option<BilateralOptions>,
    /// Resolution R of each dual paraboloid map (R × R per hemisphere).
    pub map_res: u32,
    /// How the CPU paths make the maps.
    pub maps: MapMethod,
    /// Constant irradiance added to every hit (0 = none).
    pub ambient: f32,
    /// Color of camera rays that miss.
    pub background: Vec3,
    /// Varies the light-ray jitter, the bounce directions and the gather samples.
    pub seed: u32,
}

impl Default for RadiosityOptions {
    fn default() -> Self {
        Self {
            light: Light::default(),
            bounces: 1,
            vpl_count: 4096,
            vpl_capacity: None,
            push_off: 0.5,
            vpl_samples: 64,
            distance_cutoff: None,
            culling: true,
            clamp_distance: 1.0,
            depth_bias: 1.0,
            slope_bias: 0.25,
            bilateral: Some(BilateralOptions::default()),
            map_res: 16,
            maps: MapMethod::MegaViews,
            ambient: 0.0,
            background: Vec3::ZERO,
            seed: 0,
        }
    }
}

impl RadiosityOptions {
    /// The VPL-generation part.
    pub fn vpl_options(&self) -> VplOptions {
        VplOptions {
            light: self.light,
            vpl_count: self.vpl_count,
            bounces: self.bounces,
            push_off: self.push_off,
            capacity: self.vpl_capacity,
            seed: self.seed,
        }
    }

    /// Every check of the gathering parameters (the VPL ones are in [`VplOptions::check`]).
    pub fn check(&self) -> Result<(), RadiosityError> {
        self.vpl_options().check()?;
        if self.vpl_samples == 0 {
            return bad("vpl_samples", 0, "≥ 1 sample per pixel");
        }
        if self.vpl_samples > 65536 {
            return bad("vpl_samples", self.vpl_samples, "≤ 65536");
        }
        if let Some(c) = self.distance_cutoff {
            positive("distance_cutoff", c)?;
        }
        positive("clamp_distance", self.clamp_distance)?;
        non_negative("depth_bias", self.depth_bias)?;
        non_negative("slope_bias", self.slope_bias)?;
        non_negative("ambient", self.ambient)?;
        if !self.background.is_finite() {
            return bad("background", self.background, "finite");
        }
        maps::check_res(self.map_res)?;
        if let Some(b) = &self.bilateral {
            b.check()?;
        }
        Ok(())
    }
}

/// The CPU end-to-end reference of one instant-radiosity frame: VPLs on the CPU, the CPU
/// MegaViews maps (or brute force, `opts.maps`), gathering, the bilateral filter and the
/// composite. The DAG is the MegaViews scene hierarchy (up to 17 levels).
pub fn render_gi_cpu(dag: &Dag, camera: &Camera, opts: &RadiosityOptions) -> Result<GiImage, RadiosityError> {
    opts.check()?;
    let set = vpl::generate_vpls_cpu(dag, &opts.vpl_options())?;
    let views = vpl::views(&set.vpls);
    let maps = if views.is_empty() {
        Vec::new()
    } else {
        let scene = crate::passes::megaviews::DagScene::new(dag)?;
        maps::cpu_maps(&scene, &views, opts.map_res, opts.maps)?
    };
    let gb = gbuffer_cpu(dag, camera, &opts.light);
    gather::render_cpu(&gb, &set.vpls, &maps, opts)
}

/// The CPU end-to-end reference of one glowing-particle frame.
pub fn render_particles_cpu(
    dag: &Dag,
    camera: &Camera,
    opts: &ParticleOptions,
) -> Result<ParticleImage, RadiosityError> {
    opts.check()?;
    let set = particles::place_particles(dag, opts)?;
    let views = vpl::views(&set.particles);
    let maps = if !opts.shadows || views.is_empty() {
        Vec::new()
    } else {
        let scene = crate::passes::megaviews::DagScene::new(dag)?;
        maps::cpu_maps(&scene, &views, opts.map_res, opts.maps)?
    };
    let light = opts.light.unwrap_or(Light {
        color: Vec3::ZERO,
        ..Default::default()
    });
    let gb = gbuffer_cpu(dag, camera, &light);
    particles::shade_cpu(&gb, &set.particles, &maps, opts)
}
