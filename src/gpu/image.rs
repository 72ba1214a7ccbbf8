//! RAII 2D images with one view, and image readback.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};

use super::buffer::Buffer;
use super::command::{Barriers, Scope};
use super::context::{DeviceShared, GpuContext};
use super::error::{GpuError, GpuResult, VkContext};

/// A 2D image (one mip, one layer) with a view; freed on drop.
pub struct Image {
    pub raw: vk::Image,
    pub view: vk::ImageView,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub aspect: vk::ImageAspectFlags,
    /// The layout the last completed frame left it in (the recorder's starting point).
    layout: Arc<std::sync::atomic::AtomicI32>,
    allocation: Option<Allocation>,
    shared: Arc<DeviceShared>,
}

/// Bytes per texel of the formats the passes use (for readback sizing).
pub fn texel_size(format: vk::Format) -> Option<u32> {
    Some(match format {
        vk::Format::R8G8B8A8_UNORM
        | vk::Format::R8G8B8A8_SRGB
        | vk::Format::B8G8R8A8_UNORM
        | vk::Format::B8G8R8A8_SRGB => 4,
        vk::Format::R32_UINT | vk::Format::R32_SFLOAT | vk::Format::D32_SFLOAT => 4,
        vk::Format::R32G32_UINT | vk::Format::R32G32_SFLOAT | vk::Format::R16G16B16A16_SFLOAT => 8,
        vk::Format::R32G32B32A32_SFLOAT | vk::Format::R32G32B32A32_UINT => 16,
        vk::Format::R16_UNORM | vk::Format::D16_UNORM => 2,
        vk::Format::R8_UNORM => 1,
        _ => return None,
    })
}

pub fn is_depth(format: vk::Format) -> bool {
    matches!(
        format,
        vk::Format::D32_SFLOAT | vk::Format::D16_UNORM | vk::Format::D24_UNORM_S8_UINT | vk::Format::D32_SFLOAT_S8_UINT
    )
}

impl Image {
    pub fn new_2d(
        ctx: &GpuContext,
        name: &str,
        format: vk::Format,
        width: u32,
        height: u32,
        usage: vk::ImageUsageFlags,
    ) -> GpuResult<Self> {
        let max = ctx.limits().max_image_dimension2_d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(GpuError::Invalid(format!(
                "image `{name}` of {width}x{height} (each side must be 1..={max})"
            )));
        }
        let aspect = if is_depth(format) {
            vk::ImageAspectFlags::DEPTH
        } else {
            vk::ImageAspectFlags::COLOR
        };
        let dev = ctx.device();
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(vk::Extent3D {
                width,
                height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(usage | vk::ImageUsageFlags::TRANSFER_SRC | vk::ImageUsageFlags::TRANSFER_DST)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        let raw = unsafe { dev.create_image(&info, None) }.vk("vkCreateImage")?;
        let requirements = unsafe { dev.get_image_memory_requirements(raw) };
        let allocation = match ctx.shared.allocator().allocate(&AllocationCreateDesc {
            name,
            requirements,
            location: MemoryLocation::GpuOnly,
            linear: false,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        }) {
            Ok(a) => a,
            Err(source) => {
                unsafe { dev.destroy_image(raw, None) };
                return Err(GpuError::Alloc {
                    name: name.into(),
                    size: requirements.size,
                    source,
                });
            }
        };
        let mut img = Self {
            raw,
            view: vk::ImageView::null(),
            format,
            extent: vk::Extent2D { width, height },
            aspect,
            layout: Arc::new(std::sync::atomic::AtomicI32::new(vk::ImageLayout::UNDEFINED.as_raw())),
            allocation: Some(allocation),
            shared: ctx.shared.clone(),
        };
        let a = img.allocation.as_ref().expect("just set");
        unsafe { dev.bind_image_memory(raw, a.memory(), a.offset()) }.vk("vkBindImageMemory")?;
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(format)
            .subresource_range(
                vk::ImageSubresourceRange::default()
                    .aspect_mask(aspect)
                    .level_count(1)
                    .layer_count(1),
            );
        img.view = unsafe { dev.create_image_view(&view_info, None) }.vk("vkCreateImageView")?;
        Ok(img)
    }

    pub fn texel_count(&self) -> usize {
        self.extent.width as usize * self.extent.height as usize
    }

    /// The layout the last completed frame left the image in (UNDEFINED before any).
    pub fn layout_before_frame(&self) -> vk::ImageLayout {
        vk::ImageLayout::from_raw(self.layout.load(std::sync::atomic::Ordering::Relaxed))
    }

    pub(crate) fn layout_cell(&self) -> Arc<std::sync::atomic::AtomicI32> {
        self.layout.clone()
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        unsafe {
            if self.view != vk::ImageView::null() {
                self.shared.raw.destroy_image_view(self.view, None);
            }
            self.shared.raw.destroy_image(self.raw, None);
        }
        if let Some(a) = self.allocation.take() {
            let _ = self.shared.allocator().free(a);
        }
    }
}

impl GpuContext {
    /// Copies `img` (currently in `layout`, last written in `written`) into host memory,
    /// rows tightly packed; the image is left in `layout`.
    pub fn read_image<T: bytemuck::Pod>(
        &self,
        img: &Image,
        layout: vk::ImageLayout,
        written: Scope,
    ) -> GpuResult<Vec<T>> {
        let texel = texel_size(img.format)
            .ok_or_else(|| GpuError::Invalid(format!("readback of format {:?} is not supported", img.format)))?;
        let bytes = img.texel_count() as u64 * texel as u64;
        if bytes % std::mem::size_of::<T>() as u64 != 0 {
            return Err(GpuError::Invalid(
                "readback element type does not divide the texel size".into(),
            ));
        }
        let mut buf = Buffer::new(
            self,
            "image readback",
            bytes,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let (raw, aspect, extent) = (img.raw, img.aspect, img.extent);
        self.one_shot(|cmd| {
            let dev = self.device();
            Barriers::new()
                .image(
                    raw,
                    aspect,
                    (written, layout),
                    (Scope::TRANSFER_READ, vk::ImageLayout::TRANSFER_SRC_OPTIMAL),
                )
                .record(dev, cmd);
            let region = [vk::BufferImageCopy::default()
                .image_subresource(vk::ImageSubresourceLayers::default().aspect_mask(aspect).layer_count(1))
                .image_extent(vk::Extent3D {
                    width: extent.width,
                    height: extent.height,
                    depth: 1,
                })];
            unsafe { dev.cmd_copy_image_to_buffer(cmd, raw, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, buf.raw, &region) };
            Barriers::new()
                .image(
                    raw,
                    aspect,
                    (Scope::TRANSFER_READ, vk::ImageLayout::TRANSFER_SRC_OPTIMAL),
                    (Scope::ALL, layout),
                )
                .record(dev, cmd);
            Ok(())
        })?;
        // The staging buffer is host-visible; readback() takes the mapped path or copies.
        self.readback(&mut buf, 0, bytes as usize / std::mem::size_of::<T>())
    }
}
