//! Descriptor set layouts and sets (no descriptor indexing: lavapipe lacks it).
//! Each `DescriptorSet` owns a small pool sized exactly for it, so it frees itself.

use std::sync::Arc;

use ash::vk;

use super::buffer::{Buffer, TexelView};
use super::context::{DeviceShared, GpuContext};
use super::error::{GpuError, GpuResult, VkContext};
use super::image::Image;

/// A set layout; `bindings[i]` = (binding number, type) visible to `stages`.
pub struct DescriptorSetLayout {
    pub raw: vk::DescriptorSetLayout,
    pub bindings: Vec<(u32, vk::DescriptorType)>,
    pub stages: vk::ShaderStageFlags,
    shared: Arc<DeviceShared>,
}

impl DescriptorSetLayout {
    pub fn new(
        ctx: &GpuContext,
        bindings: &[(u32, vk::DescriptorType)],
        stages: vk::ShaderStageFlags,
    ) -> GpuResult<Self> {
        let raw_bindings: Vec<_> = bindings
            .iter()
            .map(|&(b, t)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(t)
                    .descriptor_count(1)
                    .stage_flags(stages)
            })
            .collect();
        let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&raw_bindings);
        let raw =
            unsafe { ctx.device().create_descriptor_set_layout(&info, None) }.vk("vkCreateDescriptorSetLayout")?;
        Ok(Self {
            raw,
            bindings: bindings.to_vec(),
            stages,
            shared: ctx.shared.clone(),
        })
    }

    /// Storage buffers at bindings 0..n, the most common compute layout.
    pub fn storage_buffers(ctx: &GpuContext, n: u32, stages: vk::ShaderStageFlags) -> GpuResult<Self> {
        let b: Vec<_> = (0..n).map(|i| (i, vk::DescriptorType::STORAGE_BUFFER)).collect();
        Self::new(ctx, &b, stages)
    }
}

impl Drop for DescriptorSetLayout {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_descriptor_set_layout(self.raw, None) };
    }
}

/// What one binding of a set points at.
#[derive(Clone, Copy)]
pub enum Binding<'a> {
    /// The whole buffer (must be ≤ maxStorageBufferRange / maxUniformBufferRange).
    Buffer(&'a Buffer),
    /// `range` bytes from `offset` (for arrays bigger than one binding's range).
    Range(&'a Buffer, u64, u64),
    /// An image view in `layout`, with `sampler` for combined image samplers.
    Image(&'a Image, vk::ImageLayout, Option<vk::Sampler>),
    /// A texel buffer view (UNIFORM_TEXEL_BUFFER bindings).
    Texel(&'a TexelView),
}

/// A descriptor set with its own pool; freed on drop.
pub struct DescriptorSet {
    pub raw: vk::DescriptorSet,
    pool: vk::DescriptorPool,
    shared: Arc<DeviceShared>,
}

impl DescriptorSet {
    /// Allocates a set of `layout` and writes `bindings` in layout order.
    pub fn new(ctx: &GpuContext, layout: &DescriptorSetLayout, bindings: &[Binding<'_>]) -> GpuResult<Self> {
        if bindings.len() != layout.bindings.len() {
            return Err(GpuError::Invalid(format!(
                "descriptor set has {} bindings, its layout {}",
                bindings.len(),
                layout.bindings.len()
            )));
        }
        let dev = ctx.device();
        let mut sizes: Vec<vk::DescriptorPoolSize> = Vec::new();
        for &(_, ty) in &layout.bindings {
            match sizes.iter_mut().find(|s| s.ty == ty) {
                Some(s) => s.descriptor_count += 1,
                None => sizes.push(vk::DescriptorPoolSize {
                    ty,
                    descriptor_count: 1,
                }),
            }
        }
        let pool_info = vk::DescriptorPoolCreateInfo::default().max_sets(1).pool_sizes(&sizes);
        let pool = unsafe { dev.create_descriptor_pool(&pool_info, None) }.vk("vkCreateDescriptorPool")?;
        let mut set = Self {
            raw: vk::DescriptorSet::null(),
            pool,
            shared: ctx.shared.clone(),
        };
        let layouts = [layout.raw];
        let alloc = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        let raw = unsafe { dev.allocate_descriptor_sets(&alloc) }.vk("vkAllocateDescriptorSets")?[0];
        set.raw = raw;

        write_set(ctx, raw, layout, bindings)?;
        Ok(set)
    }
}

/// Writes `bindings` (in layout order) into the set `raw` of `layout`.
pub(crate) fn write_set(
    ctx: &GpuContext,
    raw: vk::DescriptorSet,
    layout: &DescriptorSetLayout,
    bindings: &[Binding<'_>],
) -> GpuResult<()> {
    if bindings.len() != layout.bindings.len() {
        return Err(GpuError::Invalid(format!(
            "descriptor set has {} bindings, its layout {}",
            bindings.len(),
            layout.bindings.len()
        )));
    }
    let dev = ctx.device();
    let limits = ctx.limits();
    let mut buffer_infos = Vec::with_capacity(bindings.len());
    let mut image_infos = Vec::with_capacity(bindings.len());
    let mut texel_views = vec![None; bindings.len()];
    for (i, (b, &(_, ty))) in bindings.iter().zip(&layout.bindings).enumerate() {
        match *b {
            Binding::Buffer(buf) => buffer_infos.push(Some(vk::DescriptorBufferInfo {
                buffer: buf.raw,
                offset: 0,
                range: check_range(limits, ty, buf, 0, buf.size)?,
            })),
            Binding::Range(buf, offset, range) => buffer_infos.push(Some(vk::DescriptorBufferInfo {
                buffer: buf.raw,
                offset,
                range: check_range(limits, ty, buf, offset, range)?,
            })),
            Binding::Texel(view) => {
                if ty != vk::DescriptorType::UNIFORM_TEXEL_BUFFER {
                    return Err(GpuError::Invalid(format!("a texel view bound to a {ty:?} binding")));
                }
                buffer_infos.push(None);
                texel_views[i] = Some(view.raw);
            }
            Binding::Image(img, layout, sampler) => {
                buffer_infos.push(None);
                image_infos.push(vk::DescriptorImageInfo {
                    sampler: sampler.unwrap_or_default(),
                    image_view: img.view,
                    image_layout: layout,
                });
            }
        }
    }
    let mut writes = Vec::with_capacity(bindings.len());
    let mut next_image = 0;
    for (i, &(binding, ty)) in layout.bindings.iter().enumerate() {
        let w = vk::WriteDescriptorSet::default()
            .dst_set(raw)
            .dst_binding(binding)
            .descriptor_type(ty);
        writes.push(match (&buffer_infos[i], &texel_views[i]) {
            (Some(bi), _) => w.buffer_info(std::slice::from_ref(bi)),
            (None, Some(view)) => w.texel_buffer_view(std::slice::from_ref(view)),
            (None, None) => {
                next_image += 1;
                w.image_info(std::slice::from_ref(&image_infos[next_image - 1]))
            }
        });
    }
    unsafe { dev.update_descriptor_sets(&writes, &[]) };
    Ok(())
}

fn check_range(
    limits: &vk::PhysicalDeviceLimits,
    ty: vk::DescriptorType,
    buf: &Buffer,
    offset: u64,
    range: u64,
) -> GpuResult<u64> {
    let (max, align, what) = match ty {
        vk::DescriptorType::STORAGE_BUFFER => (
            limits.max_storage_buffer_range as u64,
            limits.min_storage_buffer_offset_alignment,
            "maxStorageBufferRange",
        ),
        vk::DescriptorType::UNIFORM_BUFFER => (
            limits.max_uniform_buffer_range as u64,
            limits.min_uniform_buffer_offset_alignment,
            "maxUniformBufferRange",
        ),
        _ => {
            return Err(GpuError::Invalid(format!(
                "buffer `{}` bound to a {ty:?} binding",
                buf.name()
            )));
        }
    };
    if range > max {
        return Err(GpuError::Invalid(format!(
            "binding {range} bytes of buffer `{}` exceeds {what} ({max}); split the binding or use buffer device addresses",
            buf.name()
        )));
    }
    if offset % align.max(1) != 0 || offset.checked_add(range).is_none_or(|e| e > buf.size) {
        return Err(GpuError::Invalid(format!(
            "range {offset}+{range} of buffer `{}` ({} bytes) is out of bounds or misaligned (alignment {align})",
            buf.name(),
            buf.size
        )));
    }
    Ok(range)
}

impl Drop for DescriptorSet {
    fn drop(&mut self) {
        // Destroying the pool frees the set.
        unsafe { self.shared.raw.destroy_descriptor_pool(self.pool, None) };
    }
}
