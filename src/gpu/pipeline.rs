//! Shader modules, pipeline layouts, compute pipelines and graphics pipelines that render
//! with dynamic rendering (no render passes, no framebuffers).

use std::sync::Arc;

use ash::vk;

use super::context::{DeviceShared, GpuContext};
use super::descriptor::DescriptorSetLayout;
use super::error::{GpuError, GpuResult, VkContext};
use super::reflect::{self, PushBlock, Reflection};

/// Push constants are limited to what every device guarantees.
pub const MAX_PUSH_CONSTANTS: u32 = 128;

struct ShaderModule<'a> {
    raw: vk::ShaderModule,
    dev: &'a ash::Device,
}

impl<'a> ShaderModule<'a> {
    fn new(dev: &'a ash::Device, spirv: &[u32]) -> GpuResult<Self> {
        if spirv.first() != Some(&0x0723_0203) {
            return Err(GpuError::Invalid("shader code is not SPIR-V (bad magic)".into()));
        }
        let info = vk::ShaderModuleCreateInfo::default().code(spirv);
        let raw = unsafe { dev.create_shader_module(&info, None) }.vk("vkCreateShaderModule")?;
        Ok(Self { raw, dev })
    }
}

impl Drop for ShaderModule<'_> {
    fn drop(&mut self) {
        unsafe { self.dev.destroy_shader_module(self.raw, None) };
    }
}

/// Specialization constants: (constant_id, 32-bit value).
#[derive(Clone, Debug, Default)]
pub struct Specialization(pub Vec<(u32, u32)>);

impl Specialization {
    fn entries(&self) -> (Vec<vk::SpecializationMapEntry>, Vec<u8>) {
        let entries = self
            .0
            .iter()
            .enumerate()
            .map(|(i, &(id, _))| vk::SpecializationMapEntry {
                constant_id: id,
                offset: (i * 4) as u32,
                size: 4,
            })
            .collect();
        let data = self.0.iter().flat_map(|&(_, v)| v.to_le_bytes()).collect();
        (entries, data)
    }
}

/// A pipeline layout: descriptor set layouts + one push-constant range for all stages.
pub struct PipelineLayout {
    pub raw: vk::PipelineLayout,
    pub push_size: u32,
    /// The Rust declaration of the push constants (checked against the shader's block).
    pub push: PushBlock,
    pub stages: vk::ShaderStageFlags,
    /// The shader(s) the layout was made for, for error messages.
    pub shader: String,
    shared: Arc<DeviceShared>,
}

impl From<u32> for PushBlock {
    /// A push block known only by its size (0: none); its members are not checked.
    fn from(size: u32) -> Self {
        PushBlock {
            size,
            type_name: "push constants declared by size",
            ..Default::default()
        }
    }
}

/// Reflects `stages` and checks their bindings and push block against the declaration;
/// returns the reflection (the recorder reads each binding's access from it).
fn checked_interface(
    stages: &[&[u32]],
    sets: &[&DescriptorSetLayout],
    push: &PushBlock,
) -> GpuResult<(Reflection, String)> {
    let shader = stages
        .iter()
        .map(|s| reflect::shader_name(s))
        .collect::<Vec<_>>()
        .join(" + ");
    let r = reflect::reflect_stages(stages)?;
    let declared: Vec<&[(u32, vk::DescriptorType)]> = sets.iter().map(|s| s.bindings.as_slice()).collect();
    reflect::check_bindings(&shader, &declared, &r.bindings)?;
    reflect::check_push(&shader, push, r.push.as_ref())?;
    Ok((r, shader))
}

/// Copies of `sets` owned by a pipeline, so the recorder can allocate sets of them.
fn own_sets(ctx: &GpuContext, sets: &[&DescriptorSetLayout]) -> GpuResult<Vec<Arc<DescriptorSetLayout>>> {
    sets.iter()
        .map(|s| DescriptorSetLayout::new(ctx, &s.bindings, s.stages).map(Arc::new))
        .collect()
}

impl PipelineLayout {
    pub fn new(
        ctx: &GpuContext,
        sets: &[&DescriptorSetLayout],
        push: PushBlock,
        stages: vk::ShaderStageFlags,
        shader: String,
    ) -> GpuResult<Self> {
        let push_size = push.size;
        if push_size > MAX_PUSH_CONSTANTS || push_size % 4 != 0 {
            return Err(GpuError::Invalid(format!(
                "push constants of {push_size} bytes (must be a multiple of 4, ≤ {MAX_PUSH_CONSTANTS})"
            )));
        }
        let set_layouts: Vec<_> = sets.iter().map(|s| s.raw).collect();
        let ranges = [vk::PushConstantRange {
            stage_flags: stages,
            offset: 0,
            size: push_size,
        }];
        let mut info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
        if push_size > 0 {
            info = info.push_constant_ranges(&ranges);
        }
        let raw = unsafe { ctx.device().create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")?;
        Ok(Self {
            raw,
            push_size,
            push,
            stages,
            shader,
            shared: ctx.shared.clone(),
        })
    }

    /// Records push constants; `data` must be exactly the declared size.
    pub fn push<T: bytemuck::Pod>(&self, cmd: vk::CommandBuffer, data: &T) {
        let bytes = bytemuck::bytes_of(data);
        assert_eq!(bytes.len() as u32, self.push_size, "push constant size mismatch");
        unsafe { self.shared.raw.cmd_push_constants(cmd, self.raw, self.stages, 0, bytes) };
    }
}

impl Drop for PipelineLayout {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_pipeline_layout(self.raw, None) };
    }
}

/// A compute pipeline and its layout.
pub struct ComputePipeline {
    pub raw: vk::Pipeline,
    pub layout: PipelineLayout,
    /// The shader's bindings (with their accesses) and push block, from its SPIR-V.
    pub interface: Reflection,
    /// The descriptor set layouts, owned (the recorder allocates sets of them).
    pub sets: Vec<Arc<DescriptorSetLayout>>,
    shared: Arc<DeviceShared>,
}

impl ComputePipeline {
    /// A compute pipeline of `spirv` with descriptor sets `sets` and push constants `push`
    /// (`PushBlock::of::<P>()`), both checked against the SPIR-V first.
    pub fn new(
        ctx: &GpuContext,
        spirv: &[u32],
        sets: &[&DescriptorSetLayout],
        push: impl Into<PushBlock>,
        spec: &Specialization,
    ) -> GpuResult<Self> {
        let push = push.into();
        let (interface, shader) = checked_interface(&[spirv], sets, &push)?;
        let layout = PipelineLayout::new(ctx, sets, push, vk::ShaderStageFlags::COMPUTE, shader)?;
        let dev = ctx.device();
        let module = ShaderModule::new(dev, spirv)?;
        let (entries, data) = spec.entries();
        let spec_info = vk::SpecializationInfo::default().map_entries(&entries).data(&data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module.raw)
            .name(c"main")
            .specialization_info(&spec_info);
        let info = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(layout.raw)];
        let raw = unsafe { dev.create_compute_pipelines(vk::PipelineCache::null(), &info, None) }.map_err(
            |(_, result)| GpuError::Vk {
                call: "vkCreateComputePipelines",
                result,
            },
        )?[0];
        Ok(Self {
            raw,
            layout,
            interface,
            sets: own_sets(ctx, sets)?,
            shared: ctx.shared.clone(),
        })
    }

    /// A pipeline over `n` storage buffers at set 0, bindings 0..n (the most common layout).
    pub fn over_storage_buffers(
        ctx: &GpuContext,
        spirv: &[u32],
        n: u32,
        push: impl Into<PushBlock>,
    ) -> GpuResult<Self> {
        let layout = DescriptorSetLayout::storage_buffers(ctx, n, vk::ShaderStageFlags::COMPUTE)?;
        Self::new(ctx, spirv, &[&layout], push, &Specialization::default())
    }

    /// Binds the pipeline and `sets` (from set 0) for dispatches.
    pub fn bind(&self, cmd: vk::CommandBuffer, sets: &[vk::DescriptorSet]) {
        let dev = &self.shared.raw;
        unsafe {
            dev.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, self.raw);
            if !sets.is_empty() {
                dev.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::COMPUTE, self.layout.raw, 0, sets, &[]);
            }
        }
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_pipeline(self.raw, None) };
    }
}

/// Number of workgroups of `group` threads that cover `n` items.
pub fn groups_for(n: u64, group: u32) -> u32 {
    n.div_ceil(group as u64).min(u32::MAX as u64) as u32
}

/// Fixed-function state of a graphics pipeline.
#[derive(Clone, Debug)]
pub struct GraphicsDesc<'a> {
    pub vertex: &'a [u32],
    pub fragment: &'a [u32],
    /// Vertex buffer bindings: (stride in bytes) per binding, per-vertex rate.
    pub vertex_strides: Vec<u32>,
    /// Vertex attributes: (location, binding, format, offset).
    pub attributes: Vec<(u32, u32, vk::Format, u32)>,
    pub topology: vk::PrimitiveTopology,
    pub cull: vk::CullModeFlags,
    pub front_face: vk::FrontFace,
    pub color_formats: Vec<vk::Format>,
    pub depth_format: Option<vk::Format>,
    pub depth_test: bool,
    pub depth_write: bool,
    pub depth_compare: vk::CompareOp,
    pub spec: Specialization,
}

impl Default for GraphicsDesc<'_> {
    fn default() -> Self {
        Self {
            vertex: &[],
            fragment: &[],
            vertex_strides: vec![],
            attributes: vec![],
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            cull: vk::CullModeFlags::NONE,
            front_face: vk::FrontFace::COUNTER_CLOCKWISE,
            color_formats: vec![],
            depth_format: None,
            depth_test: true,
            depth_write: true,
            depth_compare: vk::CompareOp::LESS,
            spec: Specialization::default(),
        }
    }
}

/// A graphics pipeline for dynamic rendering; viewport and scissor are dynamic state.
pub struct GraphicsPipeline {
    pub raw: vk::Pipeline,
    pub layout: PipelineLayout,
    /// Both stages' bindings (with their accesses) and push block, from the SPIR-V.
    pub interface: Reflection,
    pub sets: Vec<Arc<DescriptorSetLayout>>,
    shared: Arc<DeviceShared>,
}

impl GraphicsPipeline {
    pub fn new(
        ctx: &GpuContext,
        desc: &GraphicsDesc<'_>,
        sets: &[&DescriptorSetLayout],
        push: impl Into<PushBlock>,
    ) -> GpuResult<Self> {
        let push = push.into();
        let (interface, shader) = checked_interface(&[desc.vertex, desc.fragment], sets, &push)?;
        let stages_flags = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let layout = PipelineLayout::new(ctx, sets, push, stages_flags, shader)?;
        let dev = ctx.device();
        let vs = ShaderModule::new(dev, desc.vertex)?;
        let fs = ShaderModule::new(dev, desc.fragment)?;
        let (entries, data) = desc.spec.entries();
        let spec_info = vk::SpecializationInfo::default().map_entries(&entries).data(&data);
        let stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vs.raw)
                .name(c"main")
                .specialization_info(&spec_info),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(fs.raw)
                .name(c"main")
                .specialization_info(&spec_info),
        ];
        let bindings: Vec<_> = desc
            .vertex_strides
            .iter()
            .enumerate()
            .map(|(i, &stride)| vk::VertexInputBindingDescription {
                binding: i as u32,
                stride,
                input_rate: vk::VertexInputRate::VERTEX,
            })
            .collect();
        let attrs: Vec<_> = desc
            .attributes
            .iter()
            .map(
                |&(location, binding, format, offset)| vk::VertexInputAttributeDescription {
                    location,
                    binding,
                    format,
                    offset,
                },
            )
            .collect();
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&bindings)
            .vertex_attribute_descriptions(&attrs);
        let input_assembly = vk::PipelineInputAssemblyStateCreateInfo::default().topology(desc.topology);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(desc.cull)
            .front_face(desc.front_face)
            .line_width(1.0);
        let multisample =
            vk::PipelineMultisampleStateCreateInfo::default().rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(desc.depth_test && desc.depth_format.is_some())
            .depth_write_enable(desc.depth_write && desc.depth_format.is_some())
            .depth_compare_op(desc.depth_compare);
        let blend_attachments: Vec<_> = desc
            .color_formats
            .iter()
            .map(|_| {
                vk::PipelineColorBlendAttachmentState::default()
                    .blend_enable(false)
                    .color_write_mask(vk::ColorComponentFlags::RGBA)
            })
            .collect();
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(&desc.color_formats)
            .depth_attachment_format(desc.depth_format.unwrap_or(vk::Format::UNDEFINED));
        let info = [vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&input_assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(layout.raw)
            .push_next(&mut rendering)];
        let raw = unsafe { dev.create_graphics_pipelines(vk::PipelineCache::null(), &info, None) }.map_err(
            |(_, result)| GpuError::Vk {
                call: "vkCreateGraphicsPipelines",
                result,
            },
        )?[0];
        Ok(Self {
            raw,
            layout,
            interface,
            sets: own_sets(ctx, sets)?,
            shared: ctx.shared.clone(),
        })
    }

    /// Binds the pipeline, `sets`, and a full-target viewport/scissor of `extent`.
    pub fn bind(&self, cmd: vk::CommandBuffer, sets: &[vk::DescriptorSet], extent: vk::Extent2D) {
        let dev = &self.shared.raw;
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: extent.width as f32,
            height: extent.height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        let scissor = vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent,
        };
        unsafe {
            dev.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, self.raw);
            dev.cmd_set_viewport(cmd, 0, &[viewport]);
            dev.cmd_set_scissor(cmd, 0, &[scissor]);
            if !sets.is_empty() {
                dev.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::GRAPHICS, self.layout.raw, 0, sets, &[]);
            }
        }
    }
}

impl Drop for GraphicsPipeline {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_pipeline(self.raw, None) };
    }
}

/// Color and depth targets for one dynamic-rendering pass.
pub struct RenderTargets {
    /// (view, clear value) per color attachment, in COLOR_ATTACHMENT_OPTIMAL.
    pub color: Vec<(vk::ImageView, vk::ClearColorValue)>,
    /// (view, clear depth) in DEPTH_ATTACHMENT_OPTIMAL.
    pub depth: Option<(vk::ImageView, f32)>,
    pub extent: vk::Extent2D,
}

/// Begins dynamic rendering into `t` (attachments cleared, stored); call `end_rendering`.
pub fn begin_rendering(dev: &ash::Device, cmd: vk::CommandBuffer, t: &RenderTargets) {
    let colors: Vec<_> = t
        .color
        .iter()
        .map(|&(view, clear)| {
            vk::RenderingAttachmentInfo::default()
                .image_view(view)
                .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                .load_op(vk::AttachmentLoadOp::CLEAR)
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(vk::ClearValue { color: clear })
        })
        .collect();
    let depth = t.depth.map(|(view, d)| {
        vk::RenderingAttachmentInfo::default()
            .image_view(view)
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue { depth: d, stencil: 0 },
            })
    });
    let mut info = vk::RenderingInfo::default()
        .render_area(vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent: t.extent,
        })
        .layer_count(1)
        .color_attachments(&colors);
    if let Some(d) = depth.as_ref() {
        info = info.depth_attachment(d);
    }
    unsafe { dev.cmd_begin_rendering(cmd, &info) };
}

pub fn end_rendering(dev: &ash::Device, cmd: vk::CommandBuffer) {
    unsafe { dev.cmd_end_rendering(cmd) };
}
