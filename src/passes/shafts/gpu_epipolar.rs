//! GPU 1D epipolar dilation (seed Eq. 5.3), its adjoint erosion and the epipolar closure
//! (CPU reference [`super::epipolar`]). The shader repeats the CPU's f32 operations in the
//! same order without fused multiply-adds, so where sqrt and division round correctly (as
//! on lavapipe) it samples the same texels and matches bit for bit; other devices may move
//! a sample across a texel edge (tests/gpu_shafts_occluders.rs states the tolerance).

use glam::Vec3;

use crate::gpu::command::{Scope, barrier};
use crate::gpu::{
    Binding, ComputePipeline, DescriptorSet, DescriptorSetLayout, GpuContext, GpuResult, GpuTimer, Specialization,
    shaders, vk,
};

use super::epipolar::check;
use super::gpu_map::GpuMap;
use super::gpu_occluders::{MapOutput, Recorded, barrier_before, bind, check_maps, dispatch, invalid, shape};
use super::map::Map;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    width: u32,
    height: u32,
    kernel: u32,
    sign: f32,
    lx: f32,
    ly: f32,
    lz: f32,
    pad: u32,
}

/// One epipolar filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpipolarFilter {
    /// Eq. 5.3: samples toward the epipole, minimum.
    Dilate,
    /// The adjoint: samples away from the epipole, maximum.
    Erode,
}

pub struct EpipolarPass {
    layout: DescriptorSetLayout,
    pipeline: ComputePipeline,
}

impl EpipolarPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let layout = DescriptorSetLayout::storage_buffers(ctx, 2, vk::ShaderStageFlags::COMPUTE)?;
        let pipeline = ComputePipeline::new(
            ctx,
            shaders::SHAFTS_EPIPOLAR_COMP,
            &[&layout],
            std::mem::size_of::<Push>() as u32,
            &Specialization::default(),
        )?;
        Ok(Self { layout, pipeline })
    }

    fn push(map: &GpuMap, l: Vec3, kernel: u32, f: EpipolarFilter) -> Push {
        Push {
            width: map.width,
            height: map.height,
            kernel,
            sign: if f == EpipolarFilter::Dilate { 1.0 } else { -1.0 },
            lx: l.x,
            ly: l.y,
            lz: l.z,
            pad: 0,
        }
    }

    fn check(ctx: &GpuContext, maps: &[(&str, &GpuMap)], l: Vec3, kernel: u32) -> GpuResult<()> {
        check(&shape(maps[0].1), l, kernel).map_err(invalid)?;
        check_maps(ctx, maps)
    }

    /// Records `filter` with epipole `l` (texel space, see [`super::epipolar::epipole`]) and
    /// `kernel` samples from `input` into `output`, timed as "epipolar dilate k=K" /
    /// "epipolar erode k=K".
    #[allow(clippy::too_many_arguments)]
    pub fn record_filter(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        input: &GpuMap,
        output: &GpuMap,
        filter: EpipolarFilter,
        l: Vec3,
        kernel: u32,
        timer: &mut GpuTimer,
    ) -> GpuResult<Recorded> {
        Self::check(ctx, &[("input", input), ("output", output)], l, kernel)?;
        let set = DescriptorSet::new(
            ctx,
            &self.layout,
            &[Binding::Buffer(&input.buffer), Binding::Buffer(&output.buffer)],
        )?;
        barrier_before(ctx, cmd);
        let name = match filter {
            EpipolarFilter::Dilate => format!("epipolar dilate k={kernel}"),
            EpipolarFilter::Erode => format!("epipolar erode k={kernel}"),
        };
        let t = timer.begin(cmd, &name)?;
        let push = Self::push(input, l, kernel, filter);
        dispatch(ctx, cmd, &self.pipeline, &set, &push, input.width, input.height);
        timer.end(cmd, t);
        Ok(Recorded::new(vec![set]))
    }

    /// Records the epipolar closure (erosion of the dilation) into `output` through
    /// `scratch`, timed as one span "epipolar closure k=K".
    #[allow(clippy::too_many_arguments)]
    pub fn record_closing(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        input: &GpuMap,
        scratch: &GpuMap,
        output: &GpuMap,
        l: Vec3,
        kernel: u32,
        timer: &mut GpuTimer,
    ) -> GpuResult<Recorded> {
        Self::check(
            ctx,
            &[("input", input), ("scratch", scratch), ("output", output)],
            l,
            kernel,
        )?;
        let dilate = DescriptorSet::new(ctx, &self.layout, &[bind(input), bind(scratch)])?;
        let erode = DescriptorSet::new(ctx, &self.layout, &[bind(scratch), bind(output)])?;
        let (w, h) = (input.width, input.height);
        barrier_before(ctx, cmd);
        let t = timer.begin(cmd, &format!("epipolar closure k={kernel}"))?;
        let push = Self::push(input, l, kernel, EpipolarFilter::Dilate);
        dispatch(ctx, cmd, &self.pipeline, &dilate, &push, w, h);
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        let push = Self::push(input, l, kernel, EpipolarFilter::Erode);
        dispatch(ctx, cmd, &self.pipeline, &erode, &push, w, h);
        timer.end(cmd, t);
        Ok(Recorded::new(vec![dilate, erode]))
    }

    /// Uploads `map`, applies `filter` and reads the result back.
    pub fn run_filter(
        &self,
        ctx: &GpuContext,
        map: &Map,
        filter: EpipolarFilter,
        l: Vec3,
        kernel: u32,
    ) -> GpuResult<MapOutput> {
        check(map, l, kernel).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "epipolar input", map)?;
        let mut output = GpuMap::new(ctx, "epipolar output", map.width, map.height)?;
        let mut timer = GpuTimer::new(ctx, 1)?;
        let _executed =
            ctx.one_shot(|cmd| self.record_filter(ctx, cmd, &input, &output, filter, l, kernel, &mut timer))?;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings: timer.results()?,
        })
    }

    /// Uploads `map`, applies the epipolar closure and reads the result back.
    pub fn run_closing(&self, ctx: &GpuContext, map: &Map, l: Vec3, kernel: u32) -> GpuResult<MapOutput> {
        check(map, l, kernel).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "epipolar closure input", map)?;
        let scratch = GpuMap::new(ctx, "epipolar closure dilated", map.width, map.height)?;
        let mut output = GpuMap::new(ctx, "epipolar closure output", map.width, map.height)?;
        let mut timer = GpuTimer::new(ctx, 1)?;
        let _executed =
            ctx.one_shot(|cmd| self.record_closing(ctx, cmd, &input, &scratch, &output, l, kernel, &mut timer))?;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings: timer.results()?,
        })
    }
}
