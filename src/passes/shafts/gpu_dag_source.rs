//! Light shafts over a voxel DAG on the GPU: the shadow map ray casts the DAG from the
//! light, orthographically (glsl/shafts/dag_shadow.comp); the G-buffer is the radiosity
//! G-buffer of the camera (glsl/radiosity/gbuffer.comp) converted to the raster G-buffer's
//! depth, albedo and normal (glsl/shafts/dag_gbuffer.comp). CPU twins: [`super::dag_source`].

use glam::Vec3;

use super::dag_source::dag_bounds;
use super::frame::ShaftFrame;
use super::gpu_map::GpuMap;
use super::gpu_raster::GBuffer;
use super::shadow_map::LightView;
use crate::dag::Dag;
use crate::dag::encode::EncodeOptions;
use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, LoopGuard, PushBlock, shaders, vk};
use crate::passes::radiosity::gpu_gather::GBufferWork;
use crate::passes::radiosity::{GiScene, Light, RadiosityPass};

/// A DAG on the GPU for light shafts (the radiosity passes' upload: encoded geometry, plain
/// attributes), with its occupied box in grid units (the scene bounds of the frame).
pub struct DagShaftScene {
    pub gi: GiScene,
    pub lo: Vec3,
    pub hi: Vec3,
}

impl DagShaftScene {
    pub fn upload(ctx: &GpuContext, dag: &Dag) -> GpuResult<Self> {
        let (lo, hi) = dag_bounds(dag);
        Ok(Self {
            gi: GiScene::upload(ctx, dag, EncodeOptions::all())?,
            lo,
            hi,
        })
    }
}

/// `Params` of glsl/shafts/dag_shadow.comp (std430).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ShadowParams {
    header: u64,
    words: u64,
    levels: u32,
    flags: u32,
    size: u32,
    pad: u32,
    right: [f32; 4],
    up: [f32; 4],
    forward: [f32; 4],
    extent: [f32; 4],
    guard: u64,
    pad2: u64,
}
const _: () = assert!(std::mem::offset_of!(ShadowParams, guard) == 96);

/// The light box's axes and extents as the shader reads them.
fn light_axes(light: &LightView) -> ([f32; 4], [f32; 4], [f32; 4], [f32; 4]) {
    let e = light.max - light.min;
    (
        light.right.extend(light.min.x).into(),
        light.up.extend(light.min.y).into(),
        light.forward.extend(light.min.z).into(),
        e.extend(0.0).into(),
    )
}

/// The two DAG stages' pipelines, and the radiosity passes whose G-buffer they convert.
pub struct DagShaftPasses {
    shadow: ComputePipeline,
    convert: ComputePipeline,
    pub radiosity: RadiosityPass,
}

/// One frame's prepared DAG stages (parameters, the radiosity G-buffer, loop guards).
pub struct DagStages {
    shadow_params: Buffer,
    guard: LoopGuard,
    gbuffer: GBufferWork,
    size: u32,
}

impl DagStages {
    /// After the submission: an error if a ray ran past lavapipe's loop limit.
    pub fn check(&mut self, ctx: &GpuContext) -> GpuResult<()> {
        self.guard.check(ctx, "DAG shadow map")?;
        self.gbuffer.check(ctx)
    }
}

impl DagShaftPasses {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let k = |spirv: &[u32], n: u32| ComputePipeline::over_storage_buffers(ctx, spirv, n, PushBlock::none());
        Ok(Self {
            shadow: k(shaders::SHAFTS_DAG_SHADOW_COMP, 2)?,
            convert: k(shaders::SHAFTS_DAG_GBUFFER_COMP, 5)?,
            radiosity: RadiosityPass::new(ctx)?,
        })
    }

    /// The parameters of `frame`'s DAG stages, with a `size`² shadow map.
    pub fn prepare(
        &self,
        ctx: &GpuContext,
        scene: &DagShaftScene,
        frame: &ShaftFrame,
        size: u32,
    ) -> GpuResult<DagStages> {
        let guard = LoopGuard::new(ctx)?;
        let (right, up, forward, extent) = light_axes(&frame.light);
        let p = ShadowParams {
            header: scene.gi.dag.header,
            words: scene.gi.dag.words,
            levels: scene.gi.dag.levels,
            flags: scene.gi.dag.flags,
            size,
            pad: 0,
            right,
            up,
            forward,
            extent,
            guard: guard.address(),
            pad2: 0,
        };
        let shadow_params = ctx.buffer_from(
            "DAG shadow params",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            std::slice::from_ref(&p),
        )?;
        // The G-buffer's own shadow rays are not used: the frame's shadow map shades.
        let light = Light {
            to_light: frame.light.dir,
            ..Default::default()
        };
        let gbuffer = self.radiosity.prepare_gbuffer(ctx, &scene.gi, &frame.camera, &light)?;
        Ok(DagStages {
            shadow_params,
            guard,
            gbuffer,
            size,
        })
    }

    /// Records the shadow map into `out` (span "shadow map (DAG ray casting)").
    pub fn record_shadow<'a>(
        &'a self,
        f: &mut Frame<'a>,
        scene: &'a DagShaftScene,
        st: &'a DagStages,
        out: &'a GpuMap,
    ) -> GpuResult<()> {
        if (out.width, out.height) != (st.size, st.size) {
            return Err(GpuError::Invalid(format!(
                "DAG shadow map {}x{}, prepared for {}²",
                out.width, out.height, st.size
            )));
        }
        let t = f.begin_span("shadow map (DAG ray casting)")?;
        f.compute(&self.shadow)
            .buffer(0, &st.shadow_params)
            .buffer(1, &out.buffer)
            .reads_all(scene.gi.buffers())
            .writes(st.guard.buffer())
            .dispatch_for((st.size as u64, st.size as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// Records the camera G-buffer into `g` (spans "gbuffer": the radiosity G-buffer's ray
    /// casting, and "G-buffer conversion"); `frame_buf` holds the frame's
    /// [`ShaftFrame::gpu`] parameters.
    pub fn record_gbuffer<'a>(
        &'a self,
        f: &mut Frame<'a>,
        scene: &'a DagShaftScene,
        st: &'a DagStages,
        frame_buf: &'a Buffer,
        g: &'a GBuffer,
    ) -> GpuResult<()> {
        let cam = &st.gbuffer.gbuffer().camera;
        if (g.width, g.height) != (cam.width, cam.height) {
            return Err(GpuError::Invalid(format!(
                "G-buffer {}x{} for a {}x{} camera",
                g.width, g.height, cam.width, cam.height
            )));
        }
        self.radiosity.record_gbuffer(f, &scene.gi, &st.gbuffer)?;
        let t = f.begin_span("G-buffer conversion")?;
        f.compute(&self.convert)
            .buffer(0, frame_buf)
            .buffer(1, &st.gbuffer.gbuffer().buffer)
            .buffer(2, &g.depth.buffer)
            .buffer(3, &g.albedo)
            .buffer(4, &g.normal)
            .dispatch_for((g.width as u64, g.height as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }
}
