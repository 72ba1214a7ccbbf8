//! One light-shaft frame on the GPU, in one submission: shadow map → G-buffer →
//! average visibility (naive or min–max) → composite. The occluder manipulations and the
//! color stages slot in between (their passes live beside this one).

use glam::Vec4;

use super::frame::ShaftFrame;
use super::gpu_map::GpuMap;
use super::gpu_raster::{GBuffer, GpuShaftScene, RasterPasses, ShadowTarget};
use super::gpu_scatter::{KeepAlive, MinMaxTarget, ScatterPasses};
use super::map::Map;
use super::scene::ShaftScene;
use crate::gpu::{Buffer, GpuContext, GpuError, GpuResult, GpuTimer, MemoryLocation, Timing, vk};

/// How V̄ is computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Visibility {
    /// Ray marching with N steps (the reference).
    Naive(u32),
    /// Min–max mipmaps: the exact lit fraction of each segment.
    MinMax,
}

#[derive(Clone, Debug)]
pub struct ShaftOptions {
    pub shadow_size: u32,
    pub visibility: Visibility,
    /// Read every intermediate back (tests); otherwise only the final color.
    pub intermediates: bool,
}

impl Default for ShaftOptions {
    fn default() -> Self {
        Self {
            shadow_size: 1024,
            visibility: Visibility::MinMax,
            intermediates: false,
        }
    }
}

/// What one frame produced (row-major, j = 0 on top).
pub struct ShaftOutput {
    /// Linear RGBA.
    pub color: Vec<Vec4>,
    /// Intermediates when asked for: the shadow map, G-buffer depth / albedo / normal, V̄.
    pub shadow: Option<Map>,
    pub depth: Option<Map>,
    pub albedo: Option<Vec<Vec4>>,
    pub normal: Option<Vec<Vec4>>,
    pub visibility: Option<Map>,
    pub timings: Vec<Timing>,
}

pub struct ShaftRenderer {
    pub raster: RasterPasses,
    pub scatter: ScatterPasses,
}

/// A storage buffer of `n` vec4 filled with `value`.
pub fn vec4_buffer(ctx: &GpuContext, name: &str, n: usize, value: Vec4) -> GpuResult<Buffer> {
    ctx.buffer_from(name, vk::BufferUsageFlags::STORAGE_BUFFER, &vec![value.to_array(); n])
}

impl ShaftRenderer {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            raster: RasterPasses::new(ctx)?,
            scatter: ScatterPasses::new(ctx)?,
        })
    }

    pub fn upload(&self, ctx: &GpuContext, scene: &ShaftScene) -> GpuResult<GpuShaftScene> {
        GpuShaftScene::upload(ctx, &self.raster, scene)
    }

    pub fn render(
        &self,
        ctx: &GpuContext,
        scene: &GpuShaftScene,
        frame: &ShaftFrame,
        opts: &ShaftOptions,
    ) -> GpuResult<ShaftOutput> {
        frame.validate().map_err(|e| GpuError::Invalid(e.to_string()))?;
        let steps = match opts.visibility {
            Visibility::Naive(0) => return Err(GpuError::Invalid("naive ray marching needs ≥ 1 step".into())),
            Visibility::Naive(n) if n > 1 << 16 => {
                return Err(GpuError::Invalid(format!("{n} naive steps: at most 65536")));
            }
            Visibility::Naive(n) => n,
            Visibility::MinMax => 0,
        };
        let cam = &frame.camera;
        let (w, h) = (cam.width, cam.height);
        let n = w as usize * h as usize;
        let size = opts.shadow_size;
        let frame_buf = ctx.buffer_from(
            "shaft frame",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            std::slice::from_ref(&frame.gpu(size, steps)),
        )?;
        let shadow = ShadowTarget::new(ctx, size)?;
        let g = GBuffer::new(ctx, w, h)?;
        let mut vis = GpuMap::new(ctx, "average visibility", w, h)?;
        let mips = match opts.visibility {
            Visibility::MinMax => Some(MinMaxTarget::new(ctx, size)?),
            Visibility::Naive(_) => None,
        };
        let tint = vec4_buffer(ctx, "scatter tint", n, Vec4::ONE)?;
        let hetero = GpuMap::upload(ctx, "heterogeneity", &Map::new(w, h, 1.0).map_err(gpu_err)?)?;
        let mut out = Buffer::new(
            ctx,
            "shaft color",
            n as u64 * 16,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let mut timer = GpuTimer::new(ctx, 8)?;
        let mut keep = KeepAlive::new();
        let light_vp = frame.light.view_proj;
        let view_proj = cam
            .view_proj(frame.near, frame.far)
            .map_err(|e| GpuError::Invalid(e.to_string()))?;
        ctx.one_shot(|cmd| {
            self.raster
                .record_shadow(ctx, cmd, scene, light_vp, &shadow, &mut timer)?;
            self.raster.record_gbuffer(ctx, cmd, scene, view_proj, &g, &mut timer)?;
            let s = &self.scatter;
            match &mips {
                Some(m) => {
                    s.record_minmax_build(ctx, cmd, &shadow.depth, m, &mut timer, &mut keep)?;
                    s.record_minmax(ctx, cmd, &frame_buf, m, &g.depth, &vis, &mut timer, &mut keep)?;
                }
                None => s.record_naive(
                    ctx,
                    cmd,
                    &frame_buf,
                    &shadow.depth,
                    &g.depth,
                    &vis,
                    &mut timer,
                    &mut keep,
                )?,
            }
            s.record_composite(
                ctx,
                cmd,
                &frame_buf,
                &shadow.depth,
                &g,
                &vis,
                &tint,
                &hetero,
                &out,
                &mut timer,
                &mut keep,
            )
        })?;
        let timings = timer.results()?;
        let color: Vec<[f32; 4]> = ctx.readback(&mut out, 0, n)?;
        let color = color.into_iter().map(Vec4::from).collect();
        let mut result = ShaftOutput {
            color,
            shadow: None,
            depth: None,
            albedo: None,
            normal: None,
            visibility: None,
            timings,
        };
        if opts.intermediates {
            let mut shadow = shadow;
            let mut g = g;
            result.shadow = Some(shadow.depth.download(ctx)?);
            result.depth = Some(g.depth.download(ctx)?);
            let v4 = |b: &mut Buffer| -> GpuResult<Vec<Vec4>> {
                Ok(ctx.readback::<[f32; 4]>(b, 0, n)?.into_iter().map(Vec4::from).collect())
            };
            result.albedo = Some(v4(&mut g.albedo)?);
            result.normal = Some(v4(&mut g.normal)?);
            result.visibility = Some(vis.download(ctx)?);
        }
        Ok(result)
    }
}

fn gpu_err(e: super::ShaftsError) -> GpuError {
    GpuError::Invalid(e.to_string())
}
