//! GPU transfer-function lookup (seed §5.4.2): the per-pixel color of the scattering from
//! the average-visibility and linear-depth maps through a baked [`TfTexture`], matching
//! [`TfTexture::lookup`] (bilinear, clamped to texel centers). The TF travels as an RGBA
//! f32 storage buffer, not a sampled image, so the filter is the reference's arithmetic
//! rather than the device's fixed-point sampler weights.

use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuResult, PushBlock, Timing, shaders};

use super::gpu_map::GpuMap;
use super::gpu_util::{dispatch, invalid, storage, storage_from};
use super::tf::{Rgba, TfTexture};

/// An RGBA f32 image on the GPU: `width·height` vec4 texels, row-major, j = 0 on top.
pub struct GpuRgbaMap {
    pub buffer: Buffer,
    pub width: u32,
    pub height: u32,
}

impl GpuRgbaMap {
    pub fn new(ctx: &GpuContext, name: &str, width: u32, height: u32) -> GpuResult<Self> {
        if width == 0 || height == 0 || width > super::map::MAX_SIDE || height > super::map::MAX_SIDE {
            return invalid(format!(
                "RGBA map `{name}` of {width}x{height}: sides must be 1..=16384"
            ));
        }
        let buffer = storage(ctx, name, width as u64 * height as u64 * 16)?;
        Ok(Self { buffer, width, height })
    }

    pub fn upload(ctx: &GpuContext, name: &str, width: u32, height: u32, data: &[Rgba]) -> GpuResult<Self> {
        if data.len() != width as usize * height as usize {
            return invalid(format!("RGBA map `{name}`: {} texels for {width}x{height}", data.len()));
        }
        let mut m = Self::new(ctx, name, width, height)?;
        ctx.upload(&mut m.buffer, 0, data)?;
        Ok(m)
    }

    /// Reads the texels back after all submitted work.
    pub fn download(&mut self, ctx: &GpuContext) -> GpuResult<Vec<Rgba>> {
        let n = self.width as usize * self.height as usize;
        ctx.readback::<Rgba>(&mut self.buffer, 0, n)
    }
}

/// A baked TF on the GPU.
pub struct GpuTf {
    pub buffer: Buffer,
    pub width: u32,
    pub height: u32,
}

impl GpuTf {
    pub fn upload(ctx: &GpuContext, tf: &TfTexture) -> GpuResult<Self> {
        if tf.width == 0 || tf.height == 0 || tf.data.len() != (tf.width * tf.height) as usize {
            return invalid(format!(
                "TF texture {}x{} with {} texels",
                tf.width,
                tf.height,
                tf.data.len()
            ));
        }
        Ok(Self {
            buffer: storage_from(ctx, "tf texture", &tf.data)?,
            width: tf.width,
            height: tf.height,
        })
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    width: u32,
    height: u32,
    tf_w: u32,
    tf_h: u32,
}
crate::push_constants!(Push {
    width,
    height,
    tf_w,
    tf_h
});

pub struct TfLookupPass {
    kernel: ComputePipeline,
}

impl TfLookupPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            kernel: ComputePipeline::over_storage_buffers(
                ctx,
                shaders::SHAFTS_TF_LOOKUP_COMP,
                4,
                PushBlock::of::<Push>(),
            )?,
        })
    }

    /// Records out = TF(vis, depth) per pixel.
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (vis, depth): (&'a GpuMap, &'a GpuMap),
        tf: &'a GpuTf,
        out: &'a GpuRgbaMap,
    ) -> GpuResult<()> {
        let (w, h) = (vis.width, vis.height);
        if (depth.width, depth.height) != (w, h) || (out.width, out.height) != (w, h) {
            return invalid(format!(
                "TF lookup: visibility {w}x{h}, depth {}x{}, output {}x{} must match",
                depth.width, depth.height, out.width, out.height
            ));
        }
        let t = f.begin_span("shafts tf lookup")?;
        let push = Push {
            width: w,
            height: h,
            tf_w: tf.width,
            tf_h: tf.height,
        };
        let buffers = [&vis.buffer, &depth.buffer, &tf.buffer, &out.buffer];
        dispatch(f, &self.kernel, &buffers, &push, (w, h), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// Uploads, looks up, downloads: the RGBA per pixel and the GPU time.
    pub fn run(
        &self,
        ctx: &GpuContext,
        vis: &super::Map,
        depth: &super::Map,
        tf: &TfTexture,
    ) -> GpuResult<(Vec<Rgba>, Vec<Timing>)> {
        let gv = GpuMap::upload(ctx, "tf visibility", vis)?;
        let gd = GpuMap::upload(ctx, "tf depth", depth)?;
        let gt = GpuTf::upload(ctx, tf)?;
        let mut out = GpuRgbaMap::new(ctx, "tf color", vis.width, vis.height)?;
        let done = Frame::run(ctx, |f| self.record(f, (&gv, &gd), &gt, &out))?;
        Ok((out.download(ctx)?, done.timings))
    }
}
