//! GPU average heterogeneity (seed §5.4.3): per pixel, h along the view ray of
//! [`Camera::ray_dir`] with length from a ray-length [`GpuMap`], the noise volume with its
//! whole mip chain and the α / f / I blend volumes in storage buffers, trilinear and
//! fractional-mip sampling as [`super::hetero`]. The noise volume is 256³
//! ([`REAL_NOISE_SIZE`]; its chain is ~73 MiB, one binding); any size whose chain fits
//! one 128 MiB binding works.

use glam::Vec3;

use crate::camera::Camera;
use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuResult, PushBlock, Timing, shaders};

use super::Map;
use super::gpu_map::GpuMap;
use super::gpu_util::{dispatch, invalid, storage_from};
use super::hetero::{BlendVolumes, Bounds, NoiseVolume};

/// The noise volume side of the issue (256³).
pub const REAL_NOISE_SIZE: u32 = 256;
/// Largest `steps` accepted (a runaway loop guard, not a quality limit).
pub const MAX_STEPS: u32 = 1 << 16;

/// Lavapipe ends every loop of a shader invocation after 65,535 iterations in all. A step of
/// hetero.comp loops once, plus at most 2·(levels − 1) times to find its two noise levels, plus
/// 40 times if its five 8-tap trilinear loops are not unrolled (counted, to be safe); refuse
/// step counts whose total could pass the limit.
fn check_loop_limit(ctx: &GpuContext, steps: u32, levels: u32) -> GpuResult<()> {
    let most = max_steps(levels);
    if ctx.info().has_loop_limit() && steps as u64 > most {
        return invalid(format!(
            "hetero steps {steps}: lavapipe ({}) stops a shader after 65,535 loop iterations, so at most \
             {most} steps with {levels} noise levels",
            ctx.info().name
        ));
    }
    Ok(())
}

/// The most heterogeneity steps lavapipe runs with `levels` noise levels (see above).
pub fn max_steps(levels: u32) -> u64 {
    60_000 / (1 + 2 * levels as u64 + 40)
}

/// The noise chain and blend volumes on the GPU.
pub struct GpuHeteroVolumes {
    /// Every noise level back to back (level 0 first).
    noise: Buffer,
    noise_size: u32,
    pub levels: u32,
    alpha: Buffer,
    frequency: Buffer,
    intensity: Buffer,
    blend_size: u32,
}

impl GpuHeteroVolumes {
    pub fn upload(ctx: &GpuContext, noise: &NoiseVolume, blend: &BlendVolumes) -> GpuResult<Self> {
        let Some(base) = noise.levels.first() else {
            return invalid("noise volume has no levels");
        };
        for (l, v) in noise.levels.iter().enumerate() {
            let want = (0..l).fold(base.size, |n, _| n.div_ceil(2));
            if v.size != want || v.data.len() != (v.size as usize).pow(3) {
                return invalid(format!("noise level {l} has side {} (expected {want})", v.size));
            }
        }
        let b = blend.alpha.size;
        for (name, v) in [
            ("alpha", &blend.alpha),
            ("frequency", &blend.frequency),
            ("intensity", &blend.intensity),
        ] {
            if v.size != b || v.data.len() != (b as usize).pow(3) {
                return invalid(format!("blend volume {name} has side {}, alpha {b}", v.size));
            }
        }
        let chain: Vec<f32> = noise.levels.iter().flat_map(|v| v.data.iter().copied()).collect();
        Ok(Self {
            noise: storage_from(ctx, "hetero noise chain", &chain)?,
            noise_size: base.size,
            levels: noise.levels.len() as u32,
            alpha: storage_from(ctx, "hetero alpha", &blend.alpha.data)?,
            frequency: storage_from(ctx, "hetero frequency", &blend.frequency.data)?,
            intensity: storage_from(ctx, "hetero intensity", &blend.intensity.data)?,
            blend_size: b,
        })
    }
}

/// What h is computed for.
#[derive(Clone, Copy, Debug)]
pub struct HeteroParams {
    pub camera: Camera,
    pub bounds: Bounds,
    /// Midpoint samples per ray, 1..=[`MAX_STEPS`] (default [`super::hetero::DEFAULT_STEPS`]).
    pub steps: u32,
}

impl HeteroParams {
    pub fn validate(&self) -> GpuResult<()> {
        if self.steps == 0 || self.steps > MAX_STEPS {
            return invalid(format!("hetero steps {} must lie in 1..={MAX_STEPS}", self.steps));
        }
        let c = &self.camera;
        let finite = |v: Vec3| v.is_finite();
        if !(finite(c.eye) && finite(c.forward) && finite(c.right) && finite(c.up) && c.fovy.is_finite()) {
            return invalid("hetero camera is not finite");
        }
        if !(c.fovy > 0.0 && c.fovy < std::f32::consts::PI) {
            return invalid(format!("hetero camera fovy {} rad must lie in (0, π)", c.fovy));
        }
        let b = &self.bounds;
        if !(finite(b.min) && finite(b.max)) || b.max.cmple(b.min).any() {
            return invalid(format!(
                "hetero bounds {}..{} must be finite and non-empty",
                b.min, b.max
            ));
        }
        Ok(())
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    eye_tan: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    bmin: [f32; 4],
    bmax: [f32; 4],
    dims: [u32; 4],
    dims2: [u32; 4],
}
crate::push_constants!(Push {
    eye_tan,
    forward,
    right,
    up,
    bmin,
    bmax,
    dims,
    dims2
});

pub struct HeteroPass {
    kernel: ComputePipeline,
}

impl HeteroPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            kernel: ComputePipeline::over_storage_buffers(
                ctx,
                shaders::SHAFTS_HETERO_COMP,
                6,
                PushBlock::of::<Push>(),
            )?,
        })
    }

    /// Records h per pixel of `params.camera` into `out` (a compute write afterwards).
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        volumes: &'a GpuHeteroVolumes,
        (ray_len, out): (&'a GpuMap, &'a GpuMap),
        params: &HeteroParams,
    ) -> GpuResult<()> {
        params.validate()?;
        check_loop_limit(f.ctx(), params.steps, volumes.levels)?;
        let c = &params.camera;
        if (ray_len.width, ray_len.height) != (c.width, c.height) || (out.width, out.height) != (c.width, c.height) {
            return invalid(format!(
                "hetero: ray lengths {}x{} and output {}x{} must match the camera {}x{}",
                ray_len.width, ray_len.height, out.width, out.height, c.width, c.height
            ));
        }
        let v4 = |v: Vec3, w: f32| [v.x, v.y, v.z, w];
        let push = Push {
            eye_tan: v4(c.eye, (c.fovy * 0.5).tan()),
            forward: v4(c.forward, 0.0),
            right: v4(c.right, 0.0),
            up: v4(c.up, 0.0),
            bmin: v4(params.bounds.min, 0.0),
            bmax: v4(params.bounds.max, 0.0),
            dims: [c.width, c.height, params.steps, volumes.noise_size],
            dims2: [volumes.levels, volumes.blend_size, 0, 0],
        };
        let buffers = [
            &ray_len.buffer,
            &volumes.noise,
            &volumes.alpha,
            &volumes.frequency,
            &volumes.intensity,
            &out.buffer,
        ];
        let t = f.begin_span("shafts heterogeneity")?;
        dispatch(f, &self.kernel, &buffers, &push, (c.width, c.height), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// Uploads, computes and downloads the heterogeneity image.
    pub fn run(
        &self,
        ctx: &GpuContext,
        volumes: &GpuHeteroVolumes,
        ray_len: &Map,
        params: &HeteroParams,
    ) -> GpuResult<(Map, Vec<Timing>)> {
        params.validate()?;
        let rl = GpuMap::upload(ctx, "hetero ray lengths", ray_len)?;
        let mut out = GpuMap::new(ctx, "hetero h", params.camera.width, params.camera.height)?;
        let done = Frame::run(ctx, |f| self.record(f, volumes, (&rl, &out), params))?;
        Ok((out.download(ctx)?, done.timings))
    }
}
