//! GPU depth-aware upsampling of a half- or quarter-resolution term (issue #6 item 6),
//! matching [`super::upsample::upsample`] (joint bilateral weights, bilinear fallback).

use crate::gpu::command::{Scope, barrier};
use crate::gpu::{GpuContext, GpuResult, GpuTimer, Timing, shaders, vk};

use super::Map;
use super::gpu_map::GpuMap;
use super::gpu_util::{Kernel, Recorded, invalid};
use super::upsample::MIN_WEIGHT;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    width: u32,
    height: u32,
    low_w: u32,
    low_h: u32,
    sigma: f32,
    min_weight: f32,
}

pub struct UpsamplePass {
    kernel: Kernel,
}

impl UpsamplePass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            kernel: Kernel::new(ctx, shaders::SHAFTS_UPSAMPLE_COMP, 4, std::mem::size_of::<Push>())?,
        })
    }

    /// Records `out` (depth's size) = the upsampling of `low` (with depths `low_depth`)
    /// guided by the full-res `depth`, depth similarity scale `sigma` (> 0, depth units).
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        low: &GpuMap,
        low_depth: &GpuMap,
        depth: &GpuMap,
        out: &GpuMap,
        sigma: f32,
        timer: &mut GpuTimer,
    ) -> GpuResult<Recorded> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return invalid(format!("upsampling depth sigma {sigma} must be finite and > 0"));
        }
        if (low.width, low.height) != (low_depth.width, low_depth.height)
            || (out.width, out.height) != (depth.width, depth.height)
            || low.width > depth.width
            || low.height > depth.height
        {
            return invalid(format!(
                "upsampling: low {}x{}, low depth {}x{}, depth {}x{}, out {}x{} (low ≤ full, pairs equal)",
                low.width,
                low.height,
                low_depth.width,
                low_depth.height,
                depth.width,
                depth.height,
                out.width,
                out.height
            ));
        }
        let set = self
            .kernel
            .set(ctx, &[&low.buffer, &low_depth.buffer, &depth.buffer, &out.buffer])?;
        let push = Push {
            width: depth.width,
            height: depth.height,
            low_w: low.width,
            low_h: low.height,
            sigma,
            min_weight: MIN_WEIGHT,
        };
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ_WRITE);
        let t = timer.begin(cmd, "shafts depth-aware upsampling")?;
        self.kernel
            .dispatch(ctx, cmd, &set, &push, (depth.width, depth.height), (8, 8));
        timer.end(cmd, t);
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        Ok(Recorded(vec![set]))
    }

    pub fn run(
        &self,
        ctx: &GpuContext,
        low: &Map,
        low_depth: &Map,
        depth: &Map,
        sigma: f32,
    ) -> GpuResult<(Map, Vec<Timing>)> {
        super::upsample::check(low, low_depth, depth, sigma)
            .map_err(|e| crate::gpu::GpuError::Invalid(e.to_string()))?;
        let gl = GpuMap::upload(ctx, "upsample low", low)?;
        let gld = GpuMap::upload(ctx, "upsample low depth", low_depth)?;
        let gd = GpuMap::upload(ctx, "upsample depth", depth)?;
        let mut out = GpuMap::new(ctx, "upsample out", depth.width, depth.height)?;
        let mut timer = GpuTimer::new(ctx, 1)?;
        let rec = ctx.one_shot(|cmd| self.record(ctx, cmd, &gl, &gld, &gd, &out, sigma, &mut timer))?;
        drop(rec);
        Ok((out.download(ctx)?, timer.results()?))
    }
}
