//! GPU raster pass: an indexed mesh into color (sRGB) + triangle id + depth targets with
//! dynamic rendering; the seed of shadow maps and G-buffers.

use crate::camera::Camera;
use crate::gpu::{
    Feature, Frame, GpuContext, GpuError, GpuResult, GraphicsDesc, GraphicsPipeline, Image, PushBlock, RenderPass,
    Scope, Timing, shaders, vk,
};
use crate::mesh::Mesh;

pub const COLOR_FORMAT: vk::Format = vk::Format::R8G8B8A8_SRGB;
pub const ID_FORMAT: vk::Format = vk::Format::R32_UINT;
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    view_proj: [f32; 16],
    light_dir: [f32; 4],
}
crate::push_constants!(Push { view_proj, light_dir });

/// What the GPU rendered (row-major, j = 0 on top).
pub struct RasterOutput {
    pub width: u32,
    pub height: u32,
    /// sRGB-encoded RGBA8.
    pub color: Vec<u8>,
    /// Triangle index (gl_PrimitiveID) or `u32::MAX` where nothing was drawn.
    pub ids: Vec<u32>,
    pub depth: Vec<f32>,
    pub timings: Vec<Timing>,
}

pub struct RasterPass {
    pipeline: GraphicsPipeline,
}

impl RasterPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        // gl_PrimitiveID in a fragment shader needs the Geometry capability.
        ctx.require(Feature::GeometryShader)?;
        let desc = GraphicsDesc {
            vertex: shaders::SELFTEST_MESH_VERT,
            fragment: shaders::SELFTEST_MESH_FRAG,
            vertex_strides: vec![std::mem::size_of::<crate::mesh::Vertex>() as u32],
            attributes: vec![
                (0, 0, vk::Format::R32G32B32_SFLOAT, 0),
                (1, 0, vk::Format::R32G32B32_SFLOAT, 12),
                (2, 0, vk::Format::R32G32B32_SFLOAT, 24),
            ],
            color_formats: vec![COLOR_FORMAT, ID_FORMAT],
            depth_format: Some(DEPTH_FORMAT),
            ..Default::default()
        };
        Ok(Self {
            pipeline: GraphicsPipeline::new(ctx, &desc, &[], PushBlock::of::<Push>())?,
        })
    }

    /// Renders `mesh` seen by `camera` (clip planes `near`, `far`) and reads all targets back.
    pub fn render(
        &self,
        ctx: &GpuContext,
        mesh: &Mesh,
        camera: &Camera,
        near: f32,
        far: f32,
        light_dir: glam::Vec3,
    ) -> GpuResult<RasterOutput> {
        mesh.validate().map_err(GpuError::Invalid)?;
        if mesh.indices.is_empty() {
            return Err(GpuError::Invalid("mesh has no triangles".into()));
        }
        let view_proj = camera
            .view_proj(near, far)
            .map_err(|e| GpuError::Invalid(e.to_string()))?;
        let (w, h) = (camera.width, camera.height);
        let vbuf = ctx.buffer_from("mesh vertices", vk::BufferUsageFlags::VERTEX_BUFFER, &mesh.vertices)?;
        let ibuf = ctx.buffer_from("mesh indices", vk::BufferUsageFlags::INDEX_BUFFER, &mesh.indices)?;
        let attach = vk::ImageUsageFlags::COLOR_ATTACHMENT;
        let color = Image::new_2d(ctx, "raster color", COLOR_FORMAT, w, h, attach)?;
        let ids = Image::new_2d(ctx, "raster ids", ID_FORMAT, w, h, attach)?;
        let depth = Image::new_2d(
            ctx,
            "raster depth",
            DEPTH_FORMAT,
            w,
            h,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        )?;
        let push = Push {
            view_proj: view_proj.to_cols_array(),
            light_dir: light_dir.normalize_or_zero().extend(0.0).into(),
        };
        let color_att = vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL;
        let depth_att = vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL;
        let mut f = Frame::begin(ctx)?;
        let mut pass = RenderPass::new(vk::Extent2D { width: w, height: h })
            .named("raster mesh")
            .color(
                &color,
                vk::ClearColorValue {
                    float32: [0.02, 0.02, 0.03, 1.0],
                },
            )
            .color(&ids, vk::ClearColorValue { uint32: [u32::MAX; 4] })
            .depth(&depth, 1.0);
        pass.draw(&self.pipeline)
            .vertices(&[&vbuf])
            .push(&push)
            .indexed(&ibuf, mesh.indices.len() as u32);
        f.render(pass)?;
        let done = f.submit()?;
        Ok(RasterOutput {
            width: w,
            height: h,
            color: ctx.read_image(&color, color_att, Scope::COLOR_WRITE)?,
            ids: ctx.read_image(&ids, color_att, Scope::COLOR_WRITE)?,
            depth: ctx.read_image(&depth, depth_att, Scope::DEPTH_WRITE)?,
            timings: done.timings,
        })
    }
}
