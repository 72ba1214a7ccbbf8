//! GPU depth-aware upsampling of a half- or quarter-resolution term (issue #6 item 6),
//! matching [`super::upsample::upsample`] (joint bilateral weights, bilinear fallback).

use crate::gpu::{ComputePipeline, Frame, GpuContext, GpuResult, PushBlock, Timing, shaders};

use super::Map;
use super::gpu_map::GpuMap;
use super::gpu_util::{dispatch, invalid};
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
crate::push_constants!(Push {
    width,
    height,
    low_w,
    low_h,
    sigma,
    min_weight
});

pub struct UpsamplePass {
    kernel: ComputePipeline,
}

impl UpsamplePass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            kernel: ComputePipeline::over_storage_buffers(
                ctx,
                shaders::SHAFTS_UPSAMPLE_COMP,
                4,
                PushBlock::of::<Push>(),
            )?,
        })
    }

    /// Records `out` (depth's size) = the upsampling of `low` (with depths `low_depth`)
    /// guided by the full-res `depth`, depth similarity scale `sigma` (> 0, depth units).
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (low, low_depth): (&'a GpuMap, &'a GpuMap),
        depth: &'a GpuMap,
        out: &'a GpuMap,
        sigma: f32,
    ) -> GpuResult<()> {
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
        let push = Push {
            width: depth.width,
            height: depth.height,
            low_w: low.width,
            low_h: low.height,
            sigma,
            min_weight: MIN_WEIGHT,
        };
        let t = f.begin_span("shafts depth-aware upsampling")?;
        let buffers = [&low.buffer, &low_depth.buffer, &depth.buffer, &out.buffer];
        dispatch(f, &self.kernel, &buffers, &push, (depth.width, depth.height), (8, 8))?;
        f.end_span(t);
        Ok(())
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
        let done = Frame::run(ctx, |f| self.record(f, (&gl, &gld), &gd, &out, sigma))?;
        Ok((out.download(ctx)?, done.timings))
    }
}
