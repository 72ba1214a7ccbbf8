//! Two systems in one frame: the DAG ray caster's image (shadows, reflections, color
//! bleeding) and light shafts over the same DAG, recorded into one command buffer. The
//! shafts' composite attenuates the ray-cast surface radiance by the medium and adds the
//! scattering ([`super::render::SurfaceImage`]). CPU twins: `dag::trace` for the image,
//! [`super::dag_source`] for the shafts' inputs, [`super::composite::composite`] with a
//! surface image for the result.

use super::frame::ShaftFrame;
use super::gpu_dag_source::{DagShaftPasses, DagShaftScene};
use super::gpu_tf::GpuTf;
use super::render::{ShaftExtras, ShaftOptions, ShaftOutput, ShaftRenderer, ShaftSource, SurfaceImage};
use crate::camera::Camera;
use crate::dag::trace::TraceOptions;
use crate::gpu::{Frame, GpuContext, GpuError, GpuResult};
use crate::passes::dag_raycast::{DagRaycastPass, GpuDag, GpuImage};

/// The pipelines of a ray-cast frame with light shafts.
pub struct RaycastShaftsPass {
    pub raycast: DagRaycastPass,
    pub shafts: ShaftRenderer,
    pub dag: DagShaftPasses,
}

/// What a composed frame produced: the ray-cast image (as [`DagRaycastPass::render`]
/// returns it, hits included) and the shafts' output, whose color is the composed frame.
pub struct RaycastShaftsOutput {
    pub image: GpuImage,
    pub shafts: ShaftOutput,
}

impl RaycastShaftsPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            raycast: DagRaycastPass::new(ctx)?,
            shafts: ShaftRenderer::new(ctx)?,
            dag: DagShaftPasses::new(ctx)?,
        })
    }

    /// One frame of `dag` (uploaded twice: for the ray caster, `gpu_dag`, and for the
    /// shafts' shadow map and G-buffer, `scene`) seen by `frame.camera`, lit from
    /// `frame.light` in both systems, in one submission. `trace`'s light direction must be
    /// the frame's (an image lit from elsewhere would get shafts that do not match it).
    #[allow(clippy::too_many_arguments)]
    pub fn render(
        &self,
        ctx: &GpuContext,
        gpu_dag: &GpuDag,
        scene: &DagShaftScene,
        frame: &ShaftFrame,
        trace: &TraceOptions,
        opts: &ShaftOptions,
        tf: Option<&GpuTf>,
    ) -> GpuResult<RaycastShaftsOutput> {
        let light = frame.light.dir.normalize();
        if (trace.light_dir.normalize() - light).length() > 1e-4 {
            return Err(GpuError::Invalid(format!(
                "the ray caster's light {:?} is not the shafts' sun {light:?}",
                trace.light_dir
            )));
        }
        if opts.stage_wall {
            return Err(GpuError::Invalid(
                "a composed frame is one submission: host-timed stages (stage_wall) are per system".into(),
            ));
        }
        let cam: &Camera = &frame.camera;
        let mut rf = self.raycast.prepare(ctx, gpu_dag, cam, trace)?;
        let done = {
            let extras = ShaftExtras {
                surface: Some(SurfaceImage {
                    buffer: rf.output_buffer(),
                    width: cam.width,
                    height: cam.height,
                }),
                tf,
                hetero: None,
                lightmap: None,
            };
            let source = ShaftSource::Dag {
                passes: &self.dag,
                scene,
            };
            let work = self.shafts.prepare(ctx, source, frame, opts, &extras)?;
            let mut f = Frame::begin(ctx)?;
            rf.record(&self.raycast, gpu_dag, &mut f)?;
            self.shafts.record(&mut f, &work, source, &extras)?;
            (f.submit()?, work)
        };
        let (done, work) = done;
        // Spans are named by system: the ray caster's first, then the shafts' stages.
        let shafts = self.shafts.finish(ctx, work, done.timings.clone(), Vec::new())?;
        let image = rf.read(ctx, done.timings)?;
        Ok(RaycastShaftsOutput { image, shafts })
    }
}
