//! GPU 2D morphological closing of a shadow map with a disc (seed §5.4.1, CPU reference
//! [`super::morph`]): dilation (min) then erosion (max), two dispatches with a barrier,
//! ping-pong through a scratch map. Bit-identical to the CPU (min/max of the same texels).

use crate::gpu::command::{Scope, barrier};
use crate::gpu::{
    Binding, ComputePipeline, DescriptorSet, DescriptorSetLayout, GpuContext, GpuResult, GpuTimer, Specialization,
    shaders, vk,
};

use super::gpu_map::GpuMap;
use super::gpu_occluders::{MapOutput, Recorded, barrier_before, bind, check_maps, dispatch, invalid, shape};
use super::map::Map;
use super::morph::check_radius;

/// The largest filter radius on lavapipe (its loop limit: π·128² + 5·257 ≈ 52,750
/// loop iterations per pixel).
pub const LAVAPIPE_MAX_RADIUS: f32 = 128.0;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    width: u32,
    height: u32,
    n: i32,
    r2: f32,
    take_max: u32,
}

/// One morphological filter of the disc.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MorphFilter {
    /// Minimum depth: occluders grow.
    Dilate,
    /// Maximum depth: occluders shrink.
    Erode,
}

pub struct MorphPass {
    layout: DescriptorSetLayout,
    pipeline: ComputePipeline,
}

impl MorphPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let layout = DescriptorSetLayout::storage_buffers(ctx, 2, vk::ShaderStageFlags::COMPUTE)?;
        let pipeline = ComputePipeline::new(
            ctx,
            shaders::SHAFTS_MORPH_COMP,
            &[&layout],
            std::mem::size_of::<Push>() as u32,
            &Specialization::default(),
        )?;
        Ok(Self { layout, pipeline })
    }

    fn push(map: &GpuMap, r: f32, f: MorphFilter) -> Push {
        Push {
            width: map.width,
            height: map.height,
            n: r.floor() as i32,
            r2: r * r,
            take_max: (f == MorphFilter::Erode) as u32,
        }
    }

    fn check(ctx: &GpuContext, maps: &[(&str, &GpuMap)], r: f32) -> GpuResult<()> {
        check_radius(&shape(maps[0].1), r).map_err(invalid)?;
        // A pixel of morph.comp loops about πr² + 5(2r + 1) times; lavapipe ends every loop of
        // an invocation after 65,535 iterations in all.
        if r > LAVAPIPE_MAX_RADIUS && ctx.info().has_loop_limit() {
            return Err(crate::gpu::GpuError::Invalid(format!(
                "closing radius {r} is more than {LAVAPIPE_MAX_RADIUS}, the most lavapipe ({}) can filter: its shaders \
                 stop after 65,535 loop iterations",
                ctx.info().name
            )));
        }
        check_maps(ctx, maps)
    }

    /// Records `filter` of radius `r` from `input` into `output` (different maps), timed as
    /// "dilate 2D r=R" / "erode 2D r=R".
    #[allow(clippy::too_many_arguments)]
    pub fn record_filter(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        input: &GpuMap,
        output: &GpuMap,
        filter: MorphFilter,
        r: f32,
        timer: &mut GpuTimer,
    ) -> GpuResult<Recorded> {
        Self::check(ctx, &[("input", input), ("output", output)], r)?;
        let set = DescriptorSet::new(
            ctx,
            &self.layout,
            &[Binding::Buffer(&input.buffer), Binding::Buffer(&output.buffer)],
        )?;
        barrier_before(ctx, cmd);
        let name = match filter {
            MorphFilter::Dilate => format!("dilate 2D r={r}"),
            MorphFilter::Erode => format!("erode 2D r={r}"),
        };
        let t = timer.begin(cmd, &name)?;
        dispatch(
            ctx,
            cmd,
            &self.pipeline,
            &set,
            &Self::push(input, r, filter),
            input.width,
            input.height,
        );
        timer.end(cmd, t);
        Ok(Recorded::new(vec![set]))
    }

    /// Records closing = erosion(dilation(`input`)) of radius `r` into `output`, through
    /// `scratch` (three distinct maps), timed as one span "closing 2D r=R".
    #[allow(clippy::too_many_arguments)]
    pub fn record_closing(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        input: &GpuMap,
        scratch: &GpuMap,
        output: &GpuMap,
        r: f32,
        timer: &mut GpuTimer,
    ) -> GpuResult<Recorded> {
        Self::check(ctx, &[("input", input), ("scratch", scratch), ("output", output)], r)?;
        let dilate = DescriptorSet::new(ctx, &self.layout, &[bind(input), bind(scratch)])?;
        let erode = DescriptorSet::new(ctx, &self.layout, &[bind(scratch), bind(output)])?;
        let (w, h) = (input.width, input.height);
        barrier_before(ctx, cmd);
        let t = timer.begin(cmd, &format!("closing 2D r={r}"))?;
        dispatch(
            ctx,
            cmd,
            &self.pipeline,
            &dilate,
            &Self::push(input, r, MorphFilter::Dilate),
            w,
            h,
        );
        barrier(ctx.device(), cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);
        dispatch(
            ctx,
            cmd,
            &self.pipeline,
            &erode,
            &Self::push(input, r, MorphFilter::Erode),
            w,
            h,
        );
        timer.end(cmd, t);
        Ok(Recorded::new(vec![dilate, erode]))
    }

    /// Uploads `map`, applies `filter` and reads the result back.
    pub fn run_filter(&self, ctx: &GpuContext, map: &Map, filter: MorphFilter, r: f32) -> GpuResult<MapOutput> {
        check_radius(map, r).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "morph input", map)?;
        let mut output = GpuMap::new(ctx, "morph output", map.width, map.height)?;
        let mut timer = GpuTimer::new(ctx, 1)?;
        let _executed = ctx.one_shot(|cmd| self.record_filter(ctx, cmd, &input, &output, filter, r, &mut timer))?;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings: timer.results()?,
        })
    }

    /// Uploads `map`, closes it with radius `r` and reads the result back.
    pub fn run_closing(&self, ctx: &GpuContext, map: &Map, r: f32) -> GpuResult<MapOutput> {
        check_radius(map, r).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "closing input", map)?;
        let scratch = GpuMap::new(ctx, "closing dilated", map.width, map.height)?;
        let mut output = GpuMap::new(ctx, "closing output", map.width, map.height)?;
        let mut timer = GpuTimer::new(ctx, 1)?;
        let _executed = ctx.one_shot(|cmd| self.record_closing(ctx, cmd, &input, &scratch, &output, r, &mut timer))?;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings: timer.results()?,
        })
    }
}
