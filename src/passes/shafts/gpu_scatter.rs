//! Light-shaft compute passes: average visibility along each view ray by naive ray
//! marching and by min–max mipmaps, and the final composite (surface + scattering).

use crate::gpu::{
    Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, MemoryLocation, PushBlock, shaders, vk,
};

use super::gpu_map::GpuMap;
use super::gpu_raster::GBuffer;
use super::gpu_util::dispatch;

/// Min–max mipmaps of a shadow map on the GPU: all levels in one buffer of (min, max).
pub struct MinMaxTarget {
    pub mips: Buffer,
    pub levels: Buffer,
    /// (offset, width, height) per level, level 0 = the map.
    pub level_list: Vec<[u32; 3]>,
}

impl MinMaxTarget {
    pub fn new(ctx: &GpuContext, size: u32) -> GpuResult<Self> {
        let mut level_list = vec![];
        let (mut w, mut h, mut off) = (size, size, 0u32);
        loop {
            level_list.push([off, w, h]);
            off += w * h;
            if w == 1 && h == 1 {
                break;
            }
            (w, h) = (w.div_ceil(2), h.div_ceil(2));
        }
        let sb = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mips = Buffer::new(ctx, "min-max mips", off as u64 * 8, sb, MemoryLocation::GpuOnly)?;
        let lv: Vec<[u32; 4]> = level_list.iter().map(|l| [l[0], l[1], l[2], 0]).collect();
        let levels = ctx.buffer_from("min-max levels", sb, &lv)?;
        Ok(Self {
            mips,
            levels,
            level_list,
        })
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct BuildPush {
    src_offset: u32,
    src_w: u32,
    src_h: u32,
    dst_offset: u32,
    dst_w: u32,
    dst_h: u32,
}
crate::push_constants!(BuildPush {
    src_offset,
    src_w,
    src_h,
    dst_offset,
    dst_w,
    dst_h
});

pub struct ScatterPasses {
    naive: ComputePipeline,
    seed: ComputePipeline,
    build: ComputePipeline,
    minmax: ComputePipeline,
    composite: ComputePipeline,
    lightmap: ComputePipeline,
}

impl ScatterPasses {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let k = |spirv: &[u32], n: u32, push: PushBlock| ComputePipeline::over_storage_buffers(ctx, spirv, n, push);
        Ok(Self {
            naive: k(shaders::SHAFTS_VISIBILITY_NAIVE_COMP, 4, PushBlock::none())?,
            seed: k(shaders::SHAFTS_MINMAX_SEED_COMP, 2, PushBlock::of::<u32>())?,
            build: k(shaders::SHAFTS_MINMAX_BUILD_COMP, 1, PushBlock::of::<BuildPush>())?,
            minmax: k(shaders::SHAFTS_VISIBILITY_MINMAX_COMP, 5, PushBlock::none())?,
            composite: k(shaders::SHAFTS_COMPOSITE_COMP, 11, PushBlock::none())?,
            lightmap: k(shaders::SHAFTS_SCATTER_LIGHTMAP_COMP, 5, PushBlock::of::<[u32; 3]>())?,
        })
    }

    /// Naive V̄ into `out` (the frame's `size.w` steps).
    pub fn record_naive<'a>(
        &'a self,
        f: &mut Frame<'a>,
        frame: &'a Buffer,
        (shadow, depth): (&'a GpuMap, &'a GpuMap),
        out: &'a GpuMap,
    ) -> GpuResult<()> {
        let t = f.begin_span("visibility: naive ray marching")?;
        f.compute(&self.naive)
            .buffer(0, frame)
            .buffer(1, &shadow.buffer)
            .buffer(2, &depth.buffer)
            .buffer(3, &out.buffer)
            .dispatch_for((out.width as u64, out.height as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// Builds the min–max mipmaps of `shadow` into `target`.
    pub fn record_minmax_build<'a>(
        &'a self,
        f: &mut Frame<'a>,
        shadow: &'a GpuMap,
        target: &'a MinMaxTarget,
    ) -> GpuResult<()> {
        if target.level_list[0][1] != shadow.width || target.level_list[0][2] != shadow.height {
            return Err(GpuError::Invalid("min-max target does not match the shadow map".into()));
        }
        let t = f.begin_span("min-max mipmaps")?;
        let n = shadow.width * shadow.height;
        dispatch(f, &self.seed, &[&shadow.buffer, &target.mips], &n, (n, 1), (64, 1))?;
        for w in target.level_list.windows(2) {
            let (s, d) = (w[0], w[1]);
            let push = BuildPush {
                src_offset: s[0],
                src_w: s[1],
                src_h: s[2],
                dst_offset: d[0],
                dst_w: d[1],
                dst_h: d[2],
            };
            // One binding read at `src` and written at `dst`: ordered by the whole buffer.
            dispatch(f, &self.build, &[&target.mips], &push, (d[1], d[2]), (8, 8))?;
        }
        f.end_span(t);
        Ok(())
    }

    /// Accelerated V̄ into `out` by descending `mips` (built from the scattering shadow map).
    pub fn record_minmax<'a>(
        &'a self,
        f: &mut Frame<'a>,
        frame: &'a Buffer,
        (mips, depth): (&'a MinMaxTarget, &'a GpuMap),
        out: &'a GpuMap,
    ) -> GpuResult<()> {
        let t = f.begin_span("visibility: min-max mipmaps")?;
        f.compute(&self.minmax)
            .buffer(0, frame)
            .buffer(1, &mips.mips)
            .buffer(2, &mips.levels)
            .buffer(3, &depth.buffer)
            .buffer(4, &out.buffer)
            .dispatch_for((out.width as u64, out.height as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// The final linear RGBA image into `out` (vec4 per pixel) from `inputs`.
    pub fn record_composite<'a>(
        &'a self,
        f: &mut Frame<'a>,
        frame: &'a Buffer,
        inputs: CompositeInputs<'a>,
        out: &'a Buffer,
    ) -> GpuResult<()> {
        let g = inputs.g;
        let t = f.begin_span("composite")?;
        f.compute(&self.composite)
            .buffer(0, frame)
            .buffer(1, &inputs.surface_shadow.buffer)
            .buffer(2, &g.depth.buffer)
            .buffer(3, &g.albedo)
            .buffer(4, &g.normal)
            .buffer(5, &inputs.vis.buffer)
            .buffer(6, inputs.tint)
            .buffer(7, &inputs.hetero.buffer)
            .buffer(8, out)
            .buffer(9, &inputs.lm_scatter.buffer)
            .buffer(10, inputs.surface)
            .dispatch_for((g.width as u64, g.height as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// In-scattering with light map `x` (`x.width`×`x.height` over the light's view) into
    /// `out`, `steps` midpoint steps per ray, shadowed by `shadow`.
    pub fn record_lightmap_scatter<'a>(
        &'a self,
        f: &mut Frame<'a>,
        frame: &'a Buffer,
        (shadow, depth, x): (&'a GpuMap, &'a GpuMap, &'a GpuMap),
        steps: u32,
        out: &'a GpuMap,
    ) -> GpuResult<()> {
        if steps == 0 || steps > 1 << 16 {
            return Err(GpuError::Invalid(format!("light-map steps {steps}: 1..=65536")));
        }
        // One loop trip per step; lavapipe ends every loop of an invocation after 65,535.
        if steps > 60_000 && f.ctx().info().has_loop_limit() {
            return Err(GpuError::Invalid(format!(
                "light-map steps {steps}: at most 60000 on lavapipe ({}), which stops a shader after 65,535 loop \
                 iterations",
                f.ctx().info().name
            )));
        }
        let t = f.begin_span("scattering with the light map")?;
        let buffers = [frame, &shadow.buffer, &depth.buffer, &x.buffer, &out.buffer];
        dispatch(
            f,
            &self.lightmap,
            &buffers,
            &[x.width, x.height, steps],
            (out.width, out.height),
            (8, 8),
        )?;
        f.end_span(t);
        Ok(())
    }
}

/// What the composite reads besides the frame parameters.
#[derive(Clone, Copy)]
pub struct CompositeInputs<'a> {
    pub surface_shadow: &'a GpuMap,
    pub g: &'a GBuffer,
    pub vis: &'a GpuMap,
    pub tint: &'a Buffer,
    pub hetero: &'a GpuMap,
    pub lm_scatter: &'a GpuMap,
    /// Ray-cast pixels (8 words each, packed sRGB8 color first) lighting the surfaces
    /// when the frame says so (`shading.w`); else a placeholder.
    pub surface: &'a Buffer,
}

/// The rectified shadow map with its rows' 1D min–max trees on the GPU.
pub struct EpipolarTarget {
    pub slices: u32,
    pub samples: u32,
    mips: Buffer,
    levels: Buffer,
    r_start: Buffer,
    dirs: Buffer,
    /// (offset, row length) per level.
    level_list: Vec<[u32; 2]>,
}

impl EpipolarTarget {
    pub fn new(ctx: &GpuContext, shadow_size: u32, slices: u32) -> GpuResult<Self> {
        super::epipolar_minmax::check_slices(slices).map_err(|e| GpuError::Invalid(e.to_string()))?;
        let samples = (shadow_size as f32 * std::f32::consts::SQRT_2).ceil() as u32 + 2;
        let (mut len, mut off, mut level_list) = (samples, 0u32, vec![]);
        loop {
            level_list.push([off, len]);
            off += len * slices;
            if len == 1 {
                break;
            }
            len = len.div_ceil(2);
        }
        let sb = vk::BufferUsageFlags::STORAGE_BUFFER;
        let lv: Vec<[u32; 4]> = level_list.iter().map(|l| [l[0], l[1], 0, 0]).collect();
        Ok(Self {
            slices,
            samples,
            mips: Buffer::new(
                ctx,
                "epipolar min-max rows",
                off as u64 * 8,
                sb,
                MemoryLocation::GpuOnly,
            )?,
            levels: ctx.buffer_from("epipolar levels", sb, &lv)?,
            r_start: Buffer::new(
                ctx,
                "epipolar row starts",
                slices as u64 * 4,
                sb,
                MemoryLocation::GpuOnly,
            )?,
            dirs: ctx.buffer_from(
                "epipolar row directions",
                sb,
                &super::epipolar_minmax::slice_dirs(slices),
            )?,
            level_list,
        })
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct RectifyPush {
    epipole: [f32; 2],
    n: u32,
    slices: u32,
    samples: u32,
    first_row: u32,
}
crate::push_constants!(RectifyPush {
    epipole,
    n,
    slices,
    samples,
    first_row
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct EpiBuildPush {
    src_offset: u32,
    src_len: u32,
    dst_offset: u32,
    dst_len: u32,
    slices: u32,
    first_row: u32,
}
crate::push_constants!(EpiBuildPush {
    src_offset,
    src_len,
    dst_offset,
    dst_len,
    slices,
    first_row
});

/// The epipolar passes (separate from [`ScatterPasses`] to keep its layouts small).
pub struct EpipolarVisibility {
    rectify: ComputePipeline,
    build: ComputePipeline,
    visibility: ComputePipeline,
}

impl EpipolarVisibility {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let k = |spirv: &[u32], n: u32, push: PushBlock| ComputePipeline::over_storage_buffers(ctx, spirv, n, push);
        Ok(Self {
            rectify: k(shaders::SHAFTS_EPI_RECTIFY_COMP, 4, PushBlock::of::<RectifyPush>())?,
            build: k(shaders::SHAFTS_EPI_BUILD_COMP, 1, PushBlock::of::<EpiBuildPush>())?,
            visibility: k(shaders::SHAFTS_VISIBILITY_EPIPOLAR_COMP, 7, PushBlock::of::<u32>())?,
        })
    }

    /// Rectifies `shadow` around `epipole` (texel coordinates) and builds the row trees,
    /// for rows `rows.0 .. rows.0 + rows.1` (mod slices) — the rows the image's rays snap
    /// to ([`super::epipolar_minmax::rows_in_view`]); the others are left unset.
    pub fn record_build<'a>(
        &'a self,
        f: &mut Frame<'a>,
        shadow: &'a GpuMap,
        epipole: glam::Vec2,
        rows: (u32, u32),
        target: &'a EpipolarTarget,
    ) -> GpuResult<()> {
        let (first_row, nrows) = (rows.0 % target.slices, rows.1.clamp(1, target.slices));
        if shadow.width != shadow.height || !epipole.is_finite() {
            return Err(GpuError::Invalid(
                "epipolar rectification needs a square map and a finite epipole".into(),
            ));
        }
        let t = f.begin_span("epipolar rectification + 1D min-max")?;
        let push = RectifyPush {
            epipole: epipole.into(),
            n: shadow.width,
            slices: target.slices,
            samples: target.samples,
            first_row,
        };
        let buffers = [&shadow.buffer, &target.dirs, &target.mips, &target.r_start];
        dispatch(f, &self.rectify, &buffers, &push, (target.samples, nrows), (64, 1))?;
        for w in target.level_list.windows(2) {
            let push = EpiBuildPush {
                src_offset: w[0][0],
                src_len: w[0][1],
                dst_offset: w[1][0],
                dst_len: w[1][1],
                slices: target.slices,
                first_row,
            };
            dispatch(f, &self.build, &[&target.mips], &push, (w[1][1], nrows), (64, 1))?;
        }
        f.end_span(t);
        Ok(())
    }

    pub fn record_visibility<'a>(
        &'a self,
        f: &mut Frame<'a>,
        frame: &'a Buffer,
        target: &'a EpipolarTarget,
        (shadow, depth): (&'a GpuMap, &'a GpuMap),
        out: &'a GpuMap,
    ) -> GpuResult<()> {
        let t = f.begin_span("visibility: epipolar 1D min-max")?;
        let buffers = [
            frame,
            &target.mips,
            &target.levels,
            &target.r_start,
            &shadow.buffer,
            &depth.buffer,
            &out.buffer,
        ];
        dispatch(
            f,
            &self.visibility,
            &buffers,
            &target.slices,
            (out.width, out.height),
            (8, 8),
        )?;
        f.end_span(t);
        Ok(())
    }
}
