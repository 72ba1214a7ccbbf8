//! The GPU passes of a city view (the footprint-depth mask and the masked z-buffer, with
//! the shear in the vertex shader); their CPU reference is [`super::view`].

use crate::city::City;
use crate::gpu::{
    Buffer, DescriptorSetLayout, Frame, GpuContext, GpuError, GpuResult, GraphicsDesc, GraphicsPipeline, Image,
    RenderPass, Scope, Timing, shaders, vk,
};
use crate::mesh::Vertex;

use super::{CityGeometry, CityView, NONE_ID, frame, view};

pub const COLOR_FORMAT: vk::Format = vk::Format::R8G8B8A8_SRGB;
pub const ID_FORMAT: vk::Format = vk::Format::R32_UINT;
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

/// A city's geometry on the GPU.
pub struct GpuCity {
    pub geometry: CityGeometry,
    vertices: Buffer,
    vertex_building: Buffer,
    indices: Buffer,
    buildings: Buffer,
    edges: Buffer,
}

impl GpuCity {
    pub fn upload(ctx: &GpuContext, city: &City) -> GpuResult<Self> {
        let geometry = CityGeometry::pack(city).map_err(GpuError::Invalid)?;
        Self::upload_packed(ctx, geometry)
    }

    /// Bytes of device memory the city's buffers hold.
    pub fn bytes(&self) -> u64 {
        [
            &self.vertices,
            &self.vertex_building,
            &self.indices,
            &self.buildings,
            &self.edges,
        ]
        .iter()
        .map(|b| b.size)
        .sum()
    }

    pub fn upload_packed(ctx: &GpuContext, geometry: CityGeometry) -> GpuResult<Self> {
        let bytes = (geometry.vertices.len() * (std::mem::size_of::<Vertex>() + 4)
            + geometry.indices.len() * 4
            + geometry.buildings.len() * 48
            + geometry.edges.len() * 16) as u64;
        let have = ctx.info().device_local_bytes;
        if bytes > have {
            return Err(GpuError::Invalid(format!(
                "the city needs {bytes} bytes of device memory, the device has {have}"
            )));
        }
        let vb = vk::BufferUsageFlags::VERTEX_BUFFER;
        let sb = vk::BufferUsageFlags::STORAGE_BUFFER;
        // A city of context only still binds a (never read) building record and edge.
        let buildings = if geometry.buildings.is_empty() {
            vec![bytemuck::Zeroable::zeroed()]
        } else {
            geometry.buildings.clone()
        };
        let edges = if geometry.edges.is_empty() {
            vec![[0.0f32; 4]]
        } else {
            geometry.edges.clone()
        };
        Ok(Self {
            vertices: ctx.buffer_from("city vertices", vb, &geometry.vertices)?,
            vertex_building: ctx.buffer_from("city vertex buildings", vb, &geometry.vertex_building)?,
            indices: ctx.buffer_from("city indices", vk::BufferUsageFlags::INDEX_BUFFER, &geometry.indices)?,
            buildings: ctx.buffer_from("city buildings", sb, &buildings)?,
            edges: ctx.buffer_from("city footprint edges", sb, &edges)?,
            geometry,
        })
    }
}

/// What the GPU rendered (row-major, j = 0 on top).
pub struct CityImage {
    pub width: u32,
    pub height: u32,
    /// sRGB-encoded RGBA8.
    pub color: Vec<u8>,
    /// Building id per pixel, [`CONTEXT_ID`] or [`NONE_ID`].
    pub ids: Vec<u32>,
    /// Pass 1's mask ([`NONE_ID`] everywhere in the plain view).
    pub mask: Vec<u32>,
    pub timings: Vec<Timing>,
}

pub struct CityPass {
    mask: GraphicsPipeline,
    shade: GraphicsPipeline,
}

fn desc<'a>(fragment: &'a [u32], colors: Vec<vk::Format>) -> GraphicsDesc<'a> {
    GraphicsDesc {
        vertex: shaders::CITY_BUILDING_VERT,
        fragment,
        vertex_strides: vec![std::mem::size_of::<Vertex>() as u32, 4],
        attributes: vec![
            (0, 0, vk::Format::R32G32B32_SFLOAT, 0),
            (1, 0, vk::Format::R32G32B32_SFLOAT, 12),
            (2, 0, vk::Format::R32G32B32_SFLOAT, 24),
            (3, 1, vk::Format::R32_UINT, 0),
        ],
        color_formats: colors,
        depth_format: Some(DEPTH_FORMAT),
        ..Default::default()
    }
}

impl CityPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let sb = vk::DescriptorType::STORAGE_BUFFER;
        let mask_layout = DescriptorSetLayout::new(ctx, &[(0, sb), (1, sb), (2, sb)], stages)?;
        let shade_layout = DescriptorSetLayout::new(
            ctx,
            &[(0, sb), (1, sb), (2, sb), (3, vk::DescriptorType::STORAGE_IMAGE)],
            stages,
        )?;
        let mask = GraphicsPipeline::new(ctx, &desc(shaders::CITY_MASK_FRAG, vec![ID_FORMAT]), &[&mask_layout], 0)?;
        let shade = GraphicsPipeline::new(
            ctx,
            &desc(shaders::CITY_SHADE_FRAG, vec![COLOR_FORMAT, ID_FORMAT]),
            &[&shade_layout],
            0,
        )?;
        Ok(Self { mask, shade })
    }

    /// Renders `view` of `city` (both passes when canonical) and reads the targets back.
    pub fn render(&self, ctx: &GpuContext, city: &GpuCity, view: &CityView) -> GpuResult<CityImage> {
        let t = CityTargets::new(ctx, view.camera.width, view.camera.height)?;
        let mut f = Frame::begin(ctx)?;
        self.record(&mut f, city, view, &t)?;
        let timings = f.submit()?.timings;
        t.read(ctx, view.canonical, timings)
    }

    /// Records `view` of `city` into `t` (of the camera's size): pass 1's footprint mask
    /// when canonical, then the shaded pass. The targets end as color attachments (mask:
    /// GENERAL), written.
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        city: &'a GpuCity,
        view: &CityView,
        t: &'a CityTargets,
    ) -> GpuResult<()> {
        let setup = frame::setup(&city.geometry, view).map_err(GpuError::Invalid)?;
        let (w, h) = (view.camera.width, view.camera.height);
        if (w, h) != (t.color.extent.width, t.color.extent.height) {
            return Err(GpuError::Invalid(format!(
                "city targets of {}x{} for a {w}x{h} view",
                t.color.extent.width, t.color.extent.height
            )));
        }
        let extent = vk::Extent2D { width: w, height: h };
        // The view's parameters, written in the frame (the targets may serve many frames).
        f.update(&t.frame, 0, std::slice::from_ref(&setup.gpu));
        let frame_buf = &t.frame;
        let geo = &city.geometry;
        let clear_id = vk::ClearColorValue { uint32: [NONE_ID; 4] };
        let geometry = [&city.vertices, &city.vertex_building];
        if view.canonical {
            let mut pass = RenderPass::new(extent)
                .named("city pass 1: footprint mask")
                .color(&t.mask, clear_id)
                .depth(&t.mask_depth, 1.0);
            if geo.building_indices > 0 {
                pass.draw(&self.mask)
                    .buffer(0, frame_buf)
                    .buffer(1, &city.buildings)
                    .buffer(2, &city.edges)
                    .vertices(&geometry)
                    .indexed(&city.indices, geo.building_indices);
            }
            f.render(pass)?;
        }
        let name = if view.canonical {
            "city pass 2: masked z-buffer"
        } else {
            "city plain view"
        };
        let color_clear = vk::ClearColorValue {
            float32: view::CLEAR_COLOR,
        };
        let mut pass = RenderPass::new(extent)
            .named(name)
            .color(&t.color, color_clear)
            .color(&t.ids, clear_id)
            .depth(&t.depth, 1.0);
        // The plain view binds the mask too (never read there).
        pass.draw(&self.shade)
            .buffer(0, frame_buf)
            .buffer(1, &city.buildings)
            .buffer(2, &city.edges)
            .image(3, &t.mask, vk::ImageLayout::GENERAL, None)
            .vertices(&geometry)
            .indexed(&city.indices, geo.indices.len() as u32);
        f.render(pass)
    }
}

/// The images a city view renders into, and its parameters.
pub struct CityTargets {
    pub frame: crate::gpu::Buffer,
    pub color: Image,
    pub ids: Image,
    pub mask: Image,
    pub mask_depth: Image,
    /// Standard Z between the view's planes (D32_SFLOAT).
    pub depth: Image,
}

impl CityTargets {
    pub fn new(ctx: &GpuContext, w: u32, h: u32) -> GpuResult<Self> {
        let attach = vk::ImageUsageFlags::COLOR_ATTACHMENT;
        let ds = vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT;
        let frame = crate::gpu::Buffer::new(
            ctx,
            "city frame",
            std::mem::size_of::<frame::GpuFrame>() as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            crate::gpu::MemoryLocation::GpuOnly,
        )?;
        Ok(Self {
            frame,
            color: Image::new_2d(ctx, "city color", COLOR_FORMAT, w, h, attach)?,
            ids: Image::new_2d(ctx, "city ids", ID_FORMAT, w, h, attach)?,
            mask: Image::new_2d(ctx, "city mask", ID_FORMAT, w, h, attach | vk::ImageUsageFlags::STORAGE)?,
            mask_depth: Image::new_2d(ctx, "city footprint depth", DEPTH_FORMAT, w, h, ds)?,
            depth: Image::new_2d(ctx, "city depth", DEPTH_FORMAT, w, h, ds)?,
        })
    }

    /// The targets of a completed frame, read back.
    pub fn read(&self, ctx: &GpuContext, canonical: bool, timings: Vec<crate::gpu::Timing>) -> GpuResult<CityImage> {
        let (w, h) = (self.color.extent.width, self.color.extent.height);
        let color_att = vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL;
        let mask_ids = if canonical {
            ctx.read_image(&self.mask, vk::ImageLayout::GENERAL, Scope::FRAGMENT_READ)?
        } else {
            vec![NONE_ID; (w * h) as usize]
        };
        Ok(CityImage {
            width: w,
            height: h,
            color: ctx.read_image(&self.color, color_att, Scope::COLOR_WRITE)?,
            ids: ctx.read_image(&self.ids, color_att, Scope::COLOR_WRITE)?,
            mask: mask_ids,
            timings,
        })
    }
}
