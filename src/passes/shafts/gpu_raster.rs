//! The light-shaft raster passes: the light's depth-only orthographic shadow map (alpha
//! cutout honoured) and the camera G-buffer (depth, albedo, normal). Both copy their
//! targets into storage buffers for the compute passes that follow.

use glam::Mat4;

use crate::gpu::command::Barriers;
use crate::gpu::pipeline::{begin_rendering, end_rendering};
use crate::gpu::{
    Binding, Buffer, DescriptorSet, DescriptorSetLayout, GpuContext, GpuResult, GpuTimer, GraphicsDesc,
    GraphicsPipeline, Image, MemoryLocation, RenderTargets, Scope, shaders, vk,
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
    set: DescriptorSet,
    _materials: Buffer,
    _textures: Buffer,
    _texels: Buffer,
}

impl GpuShaftScene {
    pub fn upload(ctx: &GpuContext, passes: &RasterPasses, scene: &ShaftScene) -> GpuResult<Self> {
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
        let set = DescriptorSet::new(
            ctx,
            &passes.layout,
            &[
                Binding::Buffer(&materials),
                Binding::Buffer(&textures),
                Binding::Buffer(&texels),
            ],
        )?;
        Ok(Self {
            vertices: ctx.buffer_from("shaft vertices", vk::BufferUsageFlags::VERTEX_BUFFER, &scene.vertices)?,
            indices: ctx.buffer_from("shaft indices", vk::BufferUsageFlags::INDEX_BUFFER, &scene.indices)?,
            index_count: scene.indices.len() as u32,
            set,
            _materials: materials,
            _textures: textures,
            _texels: texels,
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

pub struct RasterPasses {
    layout: DescriptorSetLayout,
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

fn copy_to_buffer(dev: &ash::Device, cmd: vk::CommandBuffer, img: &Image, buf: &Buffer) {
    let region = vk::BufferImageCopy::default()
        .image_subresource(
            vk::ImageSubresourceLayers::default()
                .aspect_mask(img.aspect)
                .layer_count(1),
        )
        .image_extent(vk::Extent3D {
            width: img.extent.width,
            height: img.extent.height,
            depth: 1,
        });
    unsafe {
        dev.cmd_copy_image_to_buffer(cmd, img.raw, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, buf.raw, &[region]);
    }
}

impl RasterPasses {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let layout = DescriptorSetLayout::storage_buffers(ctx, 3, stages)?;
        let push = std::mem::size_of::<Push>() as u32;
        let shadow = GraphicsPipeline::new(ctx, &desc(shaders::SHAFTS_SHADOW_FRAG, vec![]), &[&layout], push)?;
        let gbuffer = GraphicsPipeline::new(
            ctx,
            &desc(shaders::SHAFTS_GBUFFER_FRAG, vec![GBUFFER_FORMAT, GBUFFER_FORMAT]),
            &[&layout],
            push,
        )?;
        Ok(Self {
            layout,
            shadow,
            gbuffer,
        })
    }

    fn draw(
        &self,
        dev: &ash::Device,
        cmd: vk::CommandBuffer,
        pipe: &GraphicsPipeline,
        scene: &GpuShaftScene,
        view_proj: Mat4,
        extent: vk::Extent2D,
    ) {
        pipe.bind(cmd, &[scene.set.raw], extent);
        pipe.layout.push(
            cmd,
            &Push {
                view_proj: view_proj.to_cols_array(),
            },
        );
        unsafe {
            dev.cmd_bind_vertex_buffers(cmd, 0, &[scene.vertices.raw], &[0]);
            dev.cmd_bind_index_buffer(cmd, scene.indices.raw, 0, vk::IndexType::UINT32);
            dev.cmd_draw_indexed(cmd, scene.index_count, 1, 0, 0, 0);
        }
    }

    /// Records the shadow map of `scene` under the light's `view_proj` into `target`; its
    /// depth buffer is ready for compute reads afterwards.
    pub fn record_shadow(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        scene: &GpuShaftScene,
        view_proj: Mat4,
        target: &ShadowTarget,
        timer: &mut GpuTimer,
    ) -> GpuResult<()> {
        let dev = ctx.device();
        let img = &target.image;
        let att = vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL;
        let src = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
        Barriers::new()
            .image(
                img.raw,
                img.aspect,
                (Scope::NONE, vk::ImageLayout::UNDEFINED),
                (Scope::DEPTH_WRITE, att),
            )
            .record(dev, cmd);
        let t = timer.begin(cmd, "shadow map")?;
        begin_rendering(
            dev,
            cmd,
            &RenderTargets {
                color: vec![],
                depth: Some((img.view, 1.0)),
                extent: img.extent,
            },
        );
        self.draw(dev, cmd, &self.shadow, scene, view_proj, img.extent);
        end_rendering(dev, cmd);
        Barriers::new()
            .image(
                img.raw,
                img.aspect,
                (Scope::DEPTH_WRITE, att),
                (Scope::TRANSFER_READ, src),
            )
            .memory(Scope::ALL, Scope::TRANSFER_WRITE)
            .record(dev, cmd);
        copy_to_buffer(dev, cmd, img, &target.depth.buffer);
        Barriers::new()
            .memory(Scope::TRANSFER_WRITE, Scope::COMPUTE_READ)
            .record(dev, cmd);
        timer.end(cmd, t);
        Ok(())
    }

    /// Records the camera G-buffer of `scene` under `view_proj` into `g`.
    pub fn record_gbuffer(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        scene: &GpuShaftScene,
        view_proj: Mat4,
        g: &GBuffer,
        timer: &mut GpuTimer,
    ) -> GpuResult<()> {
        let dev = ctx.device();
        let (ca, da) = (
            vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
        );
        let src = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
        let undefined = (Scope::NONE, vk::ImageLayout::UNDEFINED);
        Barriers::new()
            .image(
                g.albedo_image.raw,
                g.albedo_image.aspect,
                undefined,
                (Scope::COLOR_WRITE, ca),
            )
            .image(
                g.normal_image.raw,
                g.normal_image.aspect,
                undefined,
                (Scope::COLOR_WRITE, ca),
            )
            .image(
                g.depth_image.raw,
                g.depth_image.aspect,
                undefined,
                (Scope::DEPTH_WRITE, da),
            )
            .record(dev, cmd);
        let t = timer.begin(cmd, "G-buffer")?;
        let zero = vk::ClearColorValue { float32: [0.0; 4] };
        begin_rendering(
            dev,
            cmd,
            &RenderTargets {
                color: vec![(g.albedo_image.view, zero), (g.normal_image.view, zero)],
                depth: Some((g.depth_image.view, 1.0)),
                extent: g.depth_image.extent,
            },
        );
        self.draw(dev, cmd, &self.gbuffer, scene, view_proj, g.depth_image.extent);
        end_rendering(dev, cmd);
        Barriers::new()
            .image(
                g.albedo_image.raw,
                g.albedo_image.aspect,
                (Scope::COLOR_WRITE, ca),
                (Scope::TRANSFER_READ, src),
            )
            .image(
                g.normal_image.raw,
                g.normal_image.aspect,
                (Scope::COLOR_WRITE, ca),
                (Scope::TRANSFER_READ, src),
            )
            .image(
                g.depth_image.raw,
                g.depth_image.aspect,
                (Scope::DEPTH_WRITE, da),
                (Scope::TRANSFER_READ, src),
            )
            .memory(Scope::ALL, Scope::TRANSFER_WRITE)
            .record(dev, cmd);
        copy_to_buffer(dev, cmd, &g.albedo_image, &g.albedo);
        copy_to_buffer(dev, cmd, &g.normal_image, &g.normal);
        copy_to_buffer(dev, cmd, &g.depth_image, &g.depth.buffer);
        Barriers::new()
            .memory(Scope::TRANSFER_WRITE, Scope::COMPUTE_READ)
            .record(dev, cmd);
        timer.end(cmd, t);
        Ok(())
    }
}
