//! The light-shaft raster passes: the light's depth-only orthographic shadow map (alpha
//! cutout honoured) and the camera G-buffer (depth, albedo, normal). Both copy their
//! targets into storage buffers for the compute passes that follow.

use glam::Mat4;

use crate::gpu::{
    Buffer, DescriptorSetLayout, Frame, GpuContext, GpuResult, GraphicsDesc, GraphicsPipeline, Image, MemoryLocation,
    PushBlock, RenderPass, shaders, vk,
};

use super::gpu_map::GpuMap;
use super::scene::{ShaftScene, ShaftVertex};

pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
pub const GBUFFER_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// A scene's buffers on the GPU.
pub struct GpuShaftScene {
    vertices: Buffer,
    indices: Buffer,
    index_count: u32,
    materials: Buffer,
    textures: Buffer,
    texels: Buffer,
}

impl GpuShaftScene {
    pub fn upload(ctx: &GpuContext, scene: &ShaftScene) -> GpuResult<Self> {
        let sb = vk::BufferUsageFlags::STORAGE_BUFFER;
        let materials = ctx.buffer_from("shaft materials", sb, &scene.materials)?;
        // Empty arrays still bind one (never read) element.
        let textures = if scene.textures.is_empty() {
            ctx.buffer_from("shaft textures", sb, &[super::scene::ShaftTexture::default()])?
        } else {
            ctx.buffer_from("shaft textures", sb, &scene.textures)?
        };
        let texels = if scene.texels.is_empty() {
            ctx.buffer_from("shaft texels", sb, &[0u32])?
        } else {
            ctx.buffer_from("shaft texels", sb, &scene.texels)?
        };
        Ok(Self {
            vertices: ctx.buffer_from("shaft vertices", vk::BufferUsageFlags::VERTEX_BUFFER, &scene.vertices)?,
            indices: ctx.buffer_from("shaft indices", vk::BufferUsageFlags::INDEX_BUFFER, &scene.indices)?,
            index_count: scene.indices.len() as u32,
            materials,
            textures,
            texels,
        })
    }
}

/// Render targets of the shadow map and their buffer copy.
pub struct ShadowTarget {
    image: Image,
    /// Light depth in [0, 1] (1 where nothing was drawn).
    pub depth: GpuMap,
}

impl ShadowTarget {
    pub fn new(ctx: &GpuContext, size: u32) -> GpuResult<Self> {
        let ds = vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT;
        Ok(Self {
            image: Image::new_2d(ctx, "shadow map", DEPTH_FORMAT, size, size, ds)?,
            depth: GpuMap::new(ctx, "shadow map depth", size, size)?,
        })
    }
}

/// The camera G-buffer and its buffer copies (row-major, j = 0 on top).
pub struct GBuffer {
    depth_image: Image,
    albedo_image: Image,
    normal_image: Image,
    /// Vulkan depth z/w ∈ [0, 1] (1 = background).
    pub depth: GpuMap,
    /// vec4 per pixel: albedo rgb, 1 (0 on background).
    pub albedo: Buffer,
    /// vec4 per pixel: unit world normal, 1 (0 on background).
    pub normal: Buffer,
    pub width: u32,
    pub height: u32,
}

impl GBuffer {
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> GpuResult<Self> {
        let color = vk::ImageUsageFlags::COLOR_ATTACHMENT;
        let ds = vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT;
        let vec4s = |name: &str| {
            Buffer::new(
                ctx,
                name,
                width as u64 * height as u64 * 16,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
            )
        };
        Ok(Self {
            depth_image: Image::new_2d(ctx, "gbuffer depth", DEPTH_FORMAT, width, height, ds)?,
            albedo_image: Image::new_2d(ctx, "gbuffer albedo", GBUFFER_FORMAT, width, height, color)?,
            normal_image: Image::new_2d(ctx, "gbuffer normal", GBUFFER_FORMAT, width, height, color)?,
            depth: GpuMap::new(ctx, "gbuffer depth map", width, height)?,
            albedo: vec4s("gbuffer albedo buffer")?,
            normal: vec4s("gbuffer normal buffer")?,
            width,
            height,
        })
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    view_proj: [f32; 16],
}
crate::push_constants!(Push { view_proj });

pub struct RasterPasses {
    shadow: GraphicsPipeline,
    gbuffer: GraphicsPipeline,
}

fn desc<'a>(fragment: &'a [u32], colors: Vec<vk::Format>) -> GraphicsDesc<'a> {
    GraphicsDesc {
        vertex: shaders::SHAFTS_SCENE_VERT,
        fragment,
        vertex_strides: vec![std::mem::size_of::<ShaftVertex>() as u32],
        attributes: vec![
            (0, 0, vk::Format::R32G32B32_SFLOAT, 0),
            (1, 0, vk::Format::R32G32B32_SFLOAT, 12),
            (2, 0, vk::Format::R32G32_SFLOAT, 24),
            (3, 0, vk::Format::R32G32B32_SFLOAT, 32),
            (4, 0, vk::Format::R32_UINT, 44),
        ],
        color_formats: colors,
        depth_format: Some(DEPTH_FORMAT),
        ..Default::default()
    }
}

impl RasterPasses {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let layout = DescriptorSetLayout::storage_buffers(ctx, 3, stages)?;
        let push = || PushBlock::of::<Push>();
        let shadow = GraphicsPipeline::new(ctx, &desc(shaders::SHAFTS_SHADOW_FRAG, vec![]), &[&layout], push())?;
        let gbuffer = GraphicsPipeline::new(
            ctx,
            &desc(shaders::SHAFTS_GBUFFER_FRAG, vec![GBUFFER_FORMAT, GBUFFER_FORMAT]),
            &[&layout],
            push(),
        )?;
        Ok(Self { shadow, gbuffer })
    }

    fn draw<'a>(pass: &mut RenderPass<'a>, pipe: &'a GraphicsPipeline, scene: &'a GpuShaftScene, view_proj: Mat4) {
        pass.draw(pipe)
            .buffer(0, &scene.materials)
            .buffer(1, &scene.textures)
            .buffer(2, &scene.texels)
            .vertices(&[&scene.vertices])
            .push(&Push {
                view_proj: view_proj.to_cols_array(),
            })
            .indexed(&scene.indices, scene.index_count);
    }

    /// Records the shadow map of `scene` under the light's `view_proj` into `target` and
    /// copies its depth into `target.depth`.
    pub fn record_shadow<'a>(
        &'a self,
        f: &mut Frame<'a>,
        scene: &'a GpuShaftScene,
        view_proj: Mat4,
        target: &'a ShadowTarget,
    ) -> GpuResult<()> {
        let img = &target.image;
        let t = f.begin_span("shadow map")?;
        let mut pass = RenderPass::new(img.extent).depth(img, 1.0);
        Self::draw(&mut pass, &self.shadow, scene, view_proj);
        f.render(pass)?;
        f.copy_image_to_buffer(img, &target.depth.buffer)?;
        f.end_span(t);
        Ok(())
    }

    /// Records the camera G-buffer of `scene` under `view_proj` into `g`.
    pub fn record_gbuffer<'a>(
        &'a self,
        f: &mut Frame<'a>,
        scene: &'a GpuShaftScene,
        view_proj: Mat4,
        g: &'a GBuffer,
    ) -> GpuResult<()> {
        let t = f.begin_span("G-buffer")?;
        let zero = vk::ClearColorValue { float32: [0.0; 4] };
        let mut pass = RenderPass::new(g.depth_image.extent)
            .color(&g.albedo_image, zero)
            .color(&g.normal_image, zero)
            .depth(&g.depth_image, 1.0);
        Self::draw(&mut pass, &self.gbuffer, scene, view_proj);
        f.render(pass)?;
        f.copy_image_to_buffer(&g.albedo_image, &g.albedo)?;
        f.copy_image_to_buffer(&g.normal_image, &g.normal)?;
        f.copy_image_to_buffer(&g.depth_image, &g.depth.buffer)?;
        f.end_span(t);
        Ok(())
    }
}
