//! GPU 2D morphological closing of a shadow map with a disc (seed §5.4.1, CPU reference
//! [`super::morph`]): dilation (min) then erosion (max), two dispatches with a barrier,
//! ping-pong through a scratch map. Bit-identical to the CPU (min/max of the same texels).

use crate::gpu::{ComputePipeline, Frame, GpuContext, GpuResult, PushBlock, shaders};

use super::gpu_map::GpuMap;
use super::gpu_occluders::{MapOutput, check_maps, dispatch, invalid, shape};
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
crate::push_constants!(Push {
    width,
    height,
    n,
    r2,
    take_max
});

/// One morphological filter of the disc.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MorphFilter {
    /// Minimum depth: occluders grow.
    Dilate,
    /// Maximum depth: occluders shrink.
    Erode,
}

pub struct MorphPass {
    pipeline: ComputePipeline,
}

impl MorphPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let pipeline =
            ComputePipeline::over_storage_buffers(ctx, shaders::SHAFTS_MORPH_COMP, 2, PushBlock::of::<Push>())?;
        Ok(Self { pipeline })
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
    pub fn record_filter<'a>(
        &'a self,
        f: &mut Frame<'a>,
        input: &'a GpuMap,
        output: &'a GpuMap,
        filter: MorphFilter,
        r: f32,
    ) -> GpuResult<()> {
        Self::check(f.ctx(), &[("input", input), ("output", output)], r)?;
        let name = match filter {
            MorphFilter::Dilate => format!("dilate 2D r={r}"),
            MorphFilter::Erode => format!("erode 2D r={r}"),
        };
        let t = f.begin_span(&name)?;
        let push = Self::push(input, r, filter);
        let size = (input.width, input.height);
        dispatch(f, &self.pipeline, &[&input.buffer, &output.buffer], &push, size)?;
        f.end_span(t);
        Ok(())
    }

    /// Records closing = erosion(dilation(`input`)) of radius `r` into `output`, through
    /// `scratch` (three distinct maps), timed as one span "closing 2D r=R".
    pub fn record_closing<'a>(
        &'a self,
        f: &mut Frame<'a>,
        input: &'a GpuMap,
        scratch: &'a GpuMap,
        output: &'a GpuMap,
        r: f32,
    ) -> GpuResult<()> {
        Self::check(
            f.ctx(),
            &[("input", input), ("scratch", scratch), ("output", output)],
            r,
        )?;
        let size = (input.width, input.height);
        let t = f.begin_span(&format!("closing 2D r={r}"))?;
        let push = Self::push(input, r, MorphFilter::Dilate);
        dispatch(f, &self.pipeline, &[&input.buffer, &scratch.buffer], &push, size)?;
        let push = Self::push(input, r, MorphFilter::Erode);
        dispatch(f, &self.pipeline, &[&scratch.buffer, &output.buffer], &push, size)?;
        f.end_span(t);
        Ok(())
    }

    /// Uploads `map`, applies `filter` and reads the result back.
    pub fn run_filter(&self, ctx: &GpuContext, map: &Map, filter: MorphFilter, r: f32) -> GpuResult<MapOutput> {
        check_radius(map, r).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "morph input", map)?;
        let mut output = GpuMap::new(ctx, "morph output", map.width, map.height)?;
        let timings = Frame::run(ctx, |f| self.record_filter(f, &input, &output, filter, r))?.timings;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings,
        })
    }

    /// Uploads `map`, closes it with radius `r` and reads the result back.
    pub fn run_closing(&self, ctx: &GpuContext, map: &Map, r: f32) -> GpuResult<MapOutput> {
        check_radius(map, r).map_err(invalid)?;
        let input = GpuMap::upload(ctx, "closing input", map)?;
        let scratch = GpuMap::new(ctx, "closing dilated", map.width, map.height)?;
        let mut output = GpuMap::new(ctx, "closing output", map.width, map.height)?;
        let timings = Frame::run(ctx, |f| self.record_closing(f, &input, &scratch, &output, r))?.timings;
        Ok(MapOutput {
            map: output.download(ctx)?,
            timings,
        })
    }
}
