//! Light-shaft compute passes: average visibility along each view ray by naive ray
//! marching and by min–max mipmaps, and the final composite (surface + scattering).

use crate::gpu::command::{Scope, barrier};
use crate::gpu::{
    Binding, Buffer, ComputePipeline, DescriptorSet, DescriptorSetLayout, GpuContext, GpuError, GpuResult, GpuTimer,
    MemoryLocation, Specialization, shaders, vk,
};

use super::gpu_map::GpuMap;
use super::gpu_raster::GBuffer;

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

pub struct ScatterPasses {
    l4: DescriptorSetLayout,
    l5: DescriptorSetLayout,
    l10: DescriptorSetLayout,
    l2: DescriptorSetLayout,
    l1: DescriptorSetLayout,
    naive: ComputePipeline,
    seed: ComputePipeline,
    build: ComputePipeline,
    minmax: ComputePipeline,
    composite: ComputePipeline,
    lightmap: ComputePipeline,
}

/// Descriptor sets that must outlive the submission they were recorded into.
pub type KeepAlive = Vec<DescriptorSet>;

fn groups(n: u32) -> u32 {
    n.div_ceil(8)
}

impl ScatterPasses {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let st = vk::ShaderStageFlags::COMPUTE;
        let l = |n| DescriptorSetLayout::storage_buffers(ctx, n, st);
        let (l1, l2, l4, l5, l10) = (l(1)?, l(2)?, l(4)?, l(5)?, l(10)?);
        let none = Specialization::default();
        let build_push = std::mem::size_of::<BuildPush>() as u32;
        Ok(Self {
            naive: ComputePipeline::new(ctx, shaders::SHAFTS_VISIBILITY_NAIVE_COMP, &[&l4], 0, &none)?,
            seed: ComputePipeline::new(ctx, shaders::SHAFTS_MINMAX_SEED_COMP, &[&l2], 4, &none)?,
            build: ComputePipeline::new(ctx, shaders::SHAFTS_MINMAX_BUILD_COMP, &[&l1], build_push, &none)?,
            minmax: ComputePipeline::new(ctx, shaders::SHAFTS_VISIBILITY_MINMAX_COMP, &[&l5], 0, &none)?,
            composite: ComputePipeline::new(ctx, shaders::SHAFTS_COMPOSITE_COMP, &[&l10], 0, &none)?,
            lightmap: ComputePipeline::new(ctx, shaders::SHAFTS_SCATTER_LIGHTMAP_COMP, &[&l5], 12, &none)?,
            l1,
            l2,
            l4,
            l5,
            l10,
        })
    }

    /// Naive V̄ into `out` (the frame's `size.w` steps); inputs must be visible to compute.
    #[allow(clippy::too_many_arguments)]
    pub fn record_naive(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        frame: &Buffer,
        shadow: &GpuMap,
        depth: &GpuMap,
        out: &GpuMap,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        let set = DescriptorSet::new(
            ctx,
            &self.l4,
            &[
                Binding::Buffer(frame),
                Binding::Buffer(&shadow.buffer),
                Binding::Buffer(&depth.buffer),
                Binding::Buffer(&out.buffer),
            ],
        )?;
        let t = timer.begin(cmd, "visibility: naive ray marching")?;
        self.naive.bind(cmd, &[set.raw]);
        unsafe { ctx.device().cmd_dispatch(cmd, groups(out.width), groups(out.height), 1) };
        timer.end(cmd, t);
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        keep.push(set);
        Ok(())
    }

    /// Builds the min–max mipmaps of `shadow` into `target`.
    pub fn record_minmax_build(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        shadow: &GpuMap,
        target: &MinMaxTarget,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        if target.level_list[0][1] != shadow.width || target.level_list[0][2] != shadow.height {
            return Err(GpuError::Invalid("min-max target does not match the shadow map".into()));
        }
        let dev = ctx.device();
        let seed = DescriptorSet::new(
            ctx,
            &self.l2,
            &[Binding::Buffer(&shadow.buffer), Binding::Buffer(&target.mips)],
        )?;
        let mips = DescriptorSet::new(ctx, &self.l1, &[Binding::Buffer(&target.mips)])?;
        let t = timer.begin(cmd, "min-max mipmaps")?;
        let n = shadow.width * shadow.height;
        self.seed.bind(cmd, &[seed.raw]);
        self.seed.layout.push(cmd, &n);
        unsafe { dev.cmd_dispatch(cmd, n.div_ceil(64), 1, 1) };
        self.build.bind(cmd, &[mips.raw]);
        for w in target.level_list.windows(2) {
            barrier(dev, cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ_WRITE);
            let (s, d) = (w[0], w[1]);
            let push = BuildPush {
                src_offset: s[0],
                src_w: s[1],
                src_h: s[2],
                dst_offset: d[0],
                dst_w: d[1],
                dst_h: d[2],
            };
            self.build.layout.push(cmd, &push);
            unsafe { dev.cmd_dispatch(cmd, groups(d[1]), groups(d[2]), 1) };
        }
        barrier(dev, cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        timer.end(cmd, t);
        keep.push(seed);
        keep.push(mips);
        Ok(())
    }

    /// Accelerated V̄ into `out` by descending `mips` (built from the scattering shadow map).
    #[allow(clippy::too_many_arguments)]
    pub fn record_minmax(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        frame: &Buffer,
        mips: &MinMaxTarget,
        depth: &GpuMap,
        out: &GpuMap,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        let set = DescriptorSet::new(
            ctx,
            &self.l5,
            &[
                Binding::Buffer(frame),
                Binding::Buffer(&mips.mips),
                Binding::Buffer(&mips.levels),
                Binding::Buffer(&depth.buffer),
                Binding::Buffer(&out.buffer),
            ],
        )?;
        let t = timer.begin(cmd, "visibility: min-max mipmaps")?;
        self.minmax.bind(cmd, &[set.raw]);
        unsafe { ctx.device().cmd_dispatch(cmd, groups(out.width), groups(out.height), 1) };
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        timer.end(cmd, t);
        keep.push(set);
        Ok(())
    }

    /// The final linear RGBA image into `out` (vec4 per pixel).
    #[allow(clippy::too_many_arguments)]
    pub fn record_composite(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        frame: &Buffer,
        surface_shadow: &GpuMap,
        g: &GBuffer,
        vis: &GpuMap,
        tint: &Buffer,
        hetero: &GpuMap,
        lm_scatter: &GpuMap,
        out: &Buffer,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        let set = DescriptorSet::new(
            ctx,
            &self.l10,
            &[
                Binding::Buffer(frame),
                Binding::Buffer(&surface_shadow.buffer),
                Binding::Buffer(&g.depth.buffer),
                Binding::Buffer(&g.albedo),
                Binding::Buffer(&g.normal),
                Binding::Buffer(&vis.buffer),
                Binding::Buffer(tint),
                Binding::Buffer(&hetero.buffer),
                Binding::Buffer(out),
                Binding::Buffer(&lm_scatter.buffer),
            ],
        )?;
        let t = timer.begin(cmd, "composite")?;
        self.composite.bind(cmd, &[set.raw]);
        unsafe { ctx.device().cmd_dispatch(cmd, groups(g.width), groups(g.height), 1) };
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        timer.end(cmd, t);
        keep.push(set);
        Ok(())
    }
}

impl ScatterPasses {
    /// In-scattering with light map `x` (`x.width`×`x.height` over the light's view) into
    /// `out`, `steps` midpoint steps per ray, shadowed by `shadow`.
    #[allow(clippy::too_many_arguments)]
    pub fn record_lightmap_scatter(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        frame: &Buffer,
        shadow: &GpuMap,
        depth: &GpuMap,
        x: &GpuMap,
        steps: u32,
        out: &GpuMap,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        if steps == 0 || steps > 1 << 16 {
            return Err(GpuError::Invalid(format!("light-map steps {steps}: 1..=65536")));
        }
        // One loop trip per step; lavapipe ends every loop of an invocation after 65,535.
        if steps > 60_000 && ctx.info().has_loop_limit() {
            return Err(GpuError::Invalid(format!(
                "light-map steps {steps}: at most 60000 on lavapipe ({}), which stops a shader after 65,535 loop \
                 iterations",
                ctx.info().name
            )));
        }
        let set = DescriptorSet::new(
            ctx,
            &self.l5,
            &[
                Binding::Buffer(frame),
                Binding::Buffer(&shadow.buffer),
                Binding::Buffer(&depth.buffer),
                Binding::Buffer(&x.buffer),
                Binding::Buffer(&out.buffer),
            ],
        )?;
        let t = timer.begin(cmd, "scattering with the light map")?;
        self.lightmap.bind(cmd, &[set.raw]);
        self.lightmap.layout.push(cmd, &[x.width, x.height, steps]);
        unsafe { ctx.device().cmd_dispatch(cmd, groups(out.width), groups(out.height), 1) };
        timer.end(cmd, t);
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        keep.push(set);
        Ok(())
    }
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

/// The epipolar passes (separate from [`ScatterPasses`] to keep its layouts small).
pub struct EpipolarVisibility {
    l1: DescriptorSetLayout,
    l4: DescriptorSetLayout,
    l7: DescriptorSetLayout,
    rectify: ComputePipeline,
    build: ComputePipeline,
    visibility: ComputePipeline,
}

impl EpipolarVisibility {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let st = vk::ShaderStageFlags::COMPUTE;
        let l = |n| DescriptorSetLayout::storage_buffers(ctx, n, st);
        let (l1, l4, l7) = (l(1)?, l(4)?, l(7)?);
        let none = Specialization::default();
        let size = |n: usize| n as u32;
        Ok(Self {
            rectify: ComputePipeline::new(
                ctx,
                shaders::SHAFTS_EPI_RECTIFY_COMP,
                &[&l4],
                size(std::mem::size_of::<RectifyPush>()),
                &none,
            )?,
            build: ComputePipeline::new(
                ctx,
                shaders::SHAFTS_EPI_BUILD_COMP,
                &[&l1],
                size(std::mem::size_of::<EpiBuildPush>()),
                &none,
            )?,
            visibility: ComputePipeline::new(ctx, shaders::SHAFTS_VISIBILITY_EPIPOLAR_COMP, &[&l7], 4, &none)?,
            l1,
            l4,
            l7,
        })
    }

    /// Rectifies `shadow` around `epipole` (texel coordinates) and builds the row trees,
    /// for rows `rows.0 .. rows.0 + rows.1` (mod slices) — the rows the image's rays snap
    /// to ([`super::epipolar_minmax::rows_in_view`]); the others are left unset.
    #[allow(clippy::too_many_arguments)]
    pub fn record_build(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        shadow: &GpuMap,
        epipole: glam::Vec2,
        rows: (u32, u32),
        target: &EpipolarTarget,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        let (first_row, nrows) = (rows.0 % target.slices, rows.1.clamp(1, target.slices));
        if shadow.width != shadow.height || !epipole.is_finite() {
            return Err(GpuError::Invalid(
                "epipolar rectification needs a square map and a finite epipole".into(),
            ));
        }
        let dev = ctx.device();
        let rect = DescriptorSet::new(
            ctx,
            &self.l4,
            &[
                Binding::Buffer(&shadow.buffer),
                Binding::Buffer(&target.dirs),
                Binding::Buffer(&target.mips),
                Binding::Buffer(&target.r_start),
            ],
        )?;
        let mips = DescriptorSet::new(ctx, &self.l1, &[Binding::Buffer(&target.mips)])?;
        let t = timer.begin(cmd, "epipolar rectification + 1D min-max")?;
        self.rectify.bind(cmd, &[rect.raw]);
        self.rectify.layout.push(
            cmd,
            &RectifyPush {
                epipole: epipole.into(),
                n: shadow.width,
                slices: target.slices,
                samples: target.samples,
                first_row,
            },
        );
        unsafe { dev.cmd_dispatch(cmd, target.samples.div_ceil(64), nrows, 1) };
        self.build.bind(cmd, &[mips.raw]);
        for w in target.level_list.windows(2) {
            barrier(dev, cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ_WRITE);
            self.build.layout.push(
                cmd,
                &EpiBuildPush {
                    src_offset: w[0][0],
                    src_len: w[0][1],
                    dst_offset: w[1][0],
                    dst_len: w[1][1],
                    slices: target.slices,
                    first_row,
                },
            );
            unsafe { dev.cmd_dispatch(cmd, w[1][1].div_ceil(64), nrows, 1) };
        }
        barrier(dev, cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        timer.end(cmd, t);
        keep.push(rect);
        keep.push(mips);
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    pub fn record_visibility(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        frame: &Buffer,
        target: &EpipolarTarget,
        shadow: &GpuMap,
        depth: &GpuMap,
        out: &GpuMap,
        timer: &mut GpuTimer,
        keep: &mut KeepAlive,
    ) -> GpuResult<()> {
        let set = DescriptorSet::new(
            ctx,
            &self.l7,
            &[
                Binding::Buffer(frame),
                Binding::Buffer(&target.mips),
                Binding::Buffer(&target.levels),
                Binding::Buffer(&target.r_start),
                Binding::Buffer(&shadow.buffer),
                Binding::Buffer(&depth.buffer),
                Binding::Buffer(&out.buffer),
            ],
        )?;
        let t = timer.begin(cmd, "visibility: epipolar 1D min-max")?;
        self.visibility.bind(cmd, &[set.raw]);
        self.visibility.layout.push(cmd, &target.slices);
        unsafe { ctx.device().cmd_dispatch(cmd, groups(out.width), groups(out.height), 1) };
        timer.end(cmd, t);
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        keep.push(set);
        Ok(())
    }
}
