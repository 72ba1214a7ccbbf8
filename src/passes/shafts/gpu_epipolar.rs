//! GPU 1D epipolar dilation (seed Eq. 5.3), its adjoint erosion and the epipolar closure
//! (CPU reference [`super::epipolar`]). The shader repeats the CPU's f32 operations in the
//! same order without fused multiply-adds, so where sqrt and division round correctly (as
//! on lavapipe) it samples the same texels and matches bit for bit; other devices may move
//! a sample across a texel edge (tests/gpu_shafts_occluders.rs states the tolerance).

use glam::Vec3;

use crate::gpu::{ComputePipeline, Frame, GpuContext, GpuResult, PushBlock, shaders};

use super::epipolar::check;
use super::gpu_map::GpuMap;
use super::gpu_occluders::{MapOutput, check_maps, dispatch, invalid, shape};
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
crate::push_constants!(Push {
    width,
    height,
    kernel,
    sign,
    lx,
    ly,
    lz,
    pad
});

/// One epipolar filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpipolarFilter {
    /// Eq. 5.3: samples toward the epipole, minimum.
    Dilate,
    /// The adjoint: samples away from the epipole, maximum.
    Erode,
}

pub struct EpipolarPass {
    pipeline: ComputePipeline,
}

impl EpipolarPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let pipeline =
            ComputePipeline::over_storage_buffers(ctx, shaders::SHAFTS_EPIPOLAR_COMP, 2, PushBlock::of::<Push>())?;
        Ok(Self { pipeline })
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
    pub fn record_filter<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (input, output): (&'a GpuMap, &'a GpuMap),
        filter: EpipolarFilter,
        l: Vec3,
        kernel: u32,
    ) -> GpuResult<()> {
        Self::check(f.ctx(), &[("input", input), ("output", output)], l, kernel)?;
        let name = match filter {
            EpipolarFilter::Dilate => format!("epipolar dilate k={kernel}"),
            EpipolarFilter::Erode => format!("epipolar erode k={kernel}"),
        };
        let t = f.begin_span(&name)?;
        let push = Self::push(input, l, kernel, filter);
        let size = (input.width, input.height);
        dispatch(f, &self.pipeline, &[&input.buffer, &output.buffer], &push, size)?;
        f.end_span(t);
        Ok(())
    }

    /// Records the epipolar closure (erosion of the dilation) into `output` through
    /// `scratch`, timed as one span "epipolar closure k=K".
    pub fn record_closing<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (input, scratch, output): (&'a GpuMap, &'a GpuMap, &'a GpuMap),
        l: Vec3,
        kernel: u32,
    ) -> GpuResult<()> {
        let maps = [("input", input), ("scratch", scratch), ("output", output)];
        Self::check(f.ctx(), &maps, l, kernel)?;
        let size = (input.width, input.height);
        let t = f.begin_span(&format!("epipolar closure k={kernel}"))?;
        let push = Self::push(input, l, kernel, EpipolarFilter::Dilate);
        dispatch(f, &self.pipeline, &[&input.buffer, &scratch.buffer], &push, size)?;
        let push = Self::push(input, l, kernel, EpipolarFilter::Erode);
        dispatch(f, &self.pipeline, &[&scratch.buffer, &output.buffer], &push, size)?;
        f.end_span(t);
        Ok(())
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
        let timings = Frame::run(ctx, |f| self.record_filter(f, (&input, &output), filter, l, kernel))?.timings;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings,
        })
    }

    /// Uploads `map`, applies the epipolar closure and reads the result back.
    pub fn run_closing(&self, ctx: &GpuContext, map: &Map, l: Vec3, kernel: u32) -> GpuResult<MapOutput> {
        check(map, l, kernel).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "epipolar closure input", map)?;
        let scratch = GpuMap::new(ctx, "epipolar closure dilated", map.width, map.height)?;
        let mut output = GpuMap::new(ctx, "epipolar closure output", map.width, map.height)?;
        let timings = Frame::run(ctx, |f| self.record_closing(f, (&input, &scratch, &output), l, kernel))?.timings;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings,
        })
    }
}
