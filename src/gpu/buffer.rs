//! RAII buffers and the upload/readback paths (direct map, or staging + copy).

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};

use super::command::{Scope, barrier};
use super::context::{DeviceShared, GpuContext};
use super::error::{GpuError, GpuResult, VkContext};

/// A buffer and its memory; both are freed on drop.
pub struct Buffer {
    pub raw: vk::Buffer,
    pub size: u64,
    pub usage: vk::BufferUsageFlags,
    /// Device address (storage buffers only), for shaders that use buffer references.
    pub address: Option<vk::DeviceAddress>,
    allocation: Option<Allocation>,
    shared: Arc<DeviceShared>,
    name: String,
}

impl Buffer {
    /// The device address, or an error naming the buffer when it has none (not a storage
    /// buffer).
    pub fn device_address(&self) -> GpuResult<vk::DeviceAddress> {
        self.address
            .ok_or_else(|| GpuError::Invalid(format!("buffer `{}` has no device address", self.name())))
    }

    /// Creates a buffer of `size` bytes. Transfer src/dst usage is always added (uploads and
    /// readbacks need it); storage buffers also get a device address.
    pub fn new(
        ctx: &GpuContext,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> GpuResult<Self> {
        if size == 0 {
            return Err(GpuError::Invalid(format!("buffer `{name}` has size 0")));
        }
        let max = ctx.info().max_memory_allocation_size;
        if max != 0 && size > max {
            return Err(GpuError::Invalid(format!(
                "buffer `{name}` of {size} bytes exceeds maxMemoryAllocationSize ({max}) of {}",
                ctx.info().name
            )));
        }
        let mut usage = usage | vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST;
        if usage.contains(vk::BufferUsageFlags::STORAGE_BUFFER) {
            usage |= vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        }
        let dev = ctx.device();
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        let raw = unsafe { dev.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        let requirements = unsafe { dev.get_buffer_memory_requirements(raw) };
        let allocation = ctx.shared.allocator().allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let allocation = match allocation {
            Ok(a) => a,
            Err(source) => {
                unsafe { dev.destroy_buffer(raw, None) };
                return Err(GpuError::Alloc {
                    name: name.into(),
                    size,
                    source,
                });
            }
        };
        let mut buf = Self {
            raw,
            size,
            usage,
            address: None,
            allocation: Some(allocation),
            shared: ctx.shared.clone(),
            name: name.into(),
        };
        let a = buf.allocation.as_ref().expect("just set");
        unsafe { dev.bind_buffer_memory(raw, a.memory(), a.offset()) }.vk("vkBindBufferMemory")?;
        if usage.contains(vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS) {
            let ai = vk::BufferDeviceAddressInfo::default().buffer(raw);
            buf.address = Some(unsafe { dev.get_buffer_device_address(&ai) });
        }
        Ok(buf)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The host mapping, when the memory is host-visible.
    fn mapped(&mut self) -> Option<&mut [u8]> {
        self.allocation.as_mut()?.mapped_slice_mut()
    }

    /// The mapped range to flush/invalidate, aligned as Vulkan requires; None if coherent.
    fn noncoherent_range(&self) -> Option<vk::MappedMemoryRange<'static>> {
        let a = self.allocation.as_ref()?;
        if a.memory_properties().contains(vk::MemoryPropertyFlags::HOST_COHERENT) {
            return None;
        }
        let atom = self.shared.info.limits.non_coherent_atom_size.max(1);
        Some(
            vk::MappedMemoryRange::default()
                .memory(unsafe { a.memory() })
                .offset(a.offset() / atom * atom)
                .size(vk::WHOLE_SIZE),
        )
    }

    /// Makes host writes through the mapping visible to the device.
    fn flush(&self) -> GpuResult<()> {
        match self.noncoherent_range() {
            Some(r) => unsafe { self.shared.raw.flush_mapped_memory_ranges(&[r]) }.vk("vkFlushMappedMemoryRanges"),
            None => Ok(()),
        }
    }

    /// Makes device writes visible to host reads through the mapping.
    fn invalidate(&self) -> GpuResult<()> {
        match self.noncoherent_range() {
            Some(r) => {
                unsafe { self.shared.raw.invalidate_mapped_memory_ranges(&[r]) }.vk("vkInvalidateMappedMemoryRanges")
            }
            None => Ok(()),
        }
    }

    fn check_range(&self, offset: u64, len: usize) -> GpuResult<()> {
        if offset.checked_add(len as u64).is_none_or(|end| end > self.size) {
            return Err(GpuError::Invalid(format!(
                "range {offset}+{len} outside buffer `{}` of {} bytes",
                self.name, self.size
            )));
        }
        Ok(())
    }
}

/// A formatted view of a buffer for uniform texel buffer bindings (`usamplerBuffer`): CPU
/// devices fetch texels as vector gathers, where they run buffer loads lane by lane.
pub struct TexelView {
    pub raw: vk::BufferView,
    /// Texels in the view.
    pub texels: u64,
    /// The buffer viewed and the bytes of it the view covers (from offset 0), for the
    /// frame recorder's hazard tracking.
    pub buffer: vk::Buffer,
    pub bytes: u64,
    shared: Arc<DeviceShared>,
}

impl TexelView {
    /// A view of all of `buf` (created with UNIFORM_TEXEL_BUFFER usage) as texels of `format`,
    /// `texel_bytes` each; refused beyond maxTexelBufferElements.
    pub fn new(ctx: &GpuContext, buf: &Buffer, format: vk::Format, texel_bytes: u64) -> GpuResult<Self> {
        if !buf.usage.contains(vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER) {
            return Err(GpuError::Invalid(format!(
                "buffer `{}` lacks UNIFORM_TEXEL_BUFFER usage for a texel view",
                buf.name
            )));
        }
        let texels = buf.size / texel_bytes;
        let max = ctx.limits().max_texel_buffer_elements as u64;
        if texels == 0 || texels > max {
            return Err(GpuError::Invalid(format!(
                "a texel view of buffer `{}` would hold {texels} texels; {} allows 1..={max} (maxTexelBufferElements)",
                buf.name,
                ctx.info().name
            )));
        }
        let info = vk::BufferViewCreateInfo::default()
            .buffer(buf.raw)
            .format(format)
            .offset(0)
            .range(texels * texel_bytes);
        let raw = unsafe { ctx.device().create_buffer_view(&info, None) }.vk("vkCreateBufferView")?;
        Ok(Self {
            raw,
            texels,
            buffer: buf.raw,
            bytes: texels * texel_bytes,
            shared: ctx.shared.clone(),
        })
    }
}

impl TexelView {
    /// [`TexelView::new`], or None when `buf` holds more texels than the device allows in a
    /// view (callers then read it through its buffer address).
    pub fn if_fits(ctx: &GpuContext, buf: &Buffer, format: vk::Format, texel_bytes: u64) -> GpuResult<Option<Self>> {
        if buf.size / texel_bytes > ctx.limits().max_texel_buffer_elements as u64 {
            return Ok(None);
        }
        Self::new(ctx, buf, format, texel_bytes).map(Some)
    }
}

impl Drop for TexelView {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_buffer_view(self.raw, None) };
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_buffer(self.raw, None) };
        if let Some(a) = self.allocation.take() {
            let _ = self.shared.allocator().free(a);
        }
    }
}

impl GpuContext {
    /// A device-local buffer (storage by default) filled with `data`.
    pub fn buffer_from<T: bytemuck::Pod>(
        &self,
        name: &str,
        usage: vk::BufferUsageFlags,
        data: &[T],
    ) -> GpuResult<Buffer> {
        let mut b = Buffer::new(
            self,
            name,
            std::mem::size_of_val(data).max(4) as u64,
            usage,
            MemoryLocation::GpuOnly,
        )?;
        self.upload(&mut b, 0, data)?;
        Ok(b)
    }

    /// Writes `data` at byte `offset` of `buf`. Direct through the mapping when the memory
    /// is host-visible and coherent (unless `force_staging`), else through a staging buffer
    /// and a copy. Waits for completion; the write is visible to all later commands.
    pub fn upload<T: bytemuck::Pod>(&self, buf: &mut Buffer, offset: u64, data: &[T]) -> GpuResult<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        buf.check_range(offset, bytes.len())?;
        if bytes.is_empty() {
            return Ok(());
        }
        if !self.force_staging
            && let Some(m) = buf.mapped()
        {
            m[offset as usize..offset as usize + bytes.len()].copy_from_slice(bytes);
            return buf.flush();
        }
        self.staging_transfers
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut staging = Buffer::new(
            self,
            "staging upload",
            bytes.len() as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::CpuToGpu,
        )?;
        let m = staging
            .mapped()
            .ok_or_else(|| GpuError::Invalid("staging upload memory is not host-visible".into()))?;
        m[..bytes.len()].copy_from_slice(bytes);
        staging.flush()?;
        let dst = buf.raw;
        self.one_shot(|cmd| {
            let dev = self.device();
            let region = [vk::BufferCopy::default()
                .src_offset(0)
                .dst_offset(offset)
                .size(bytes.len() as u64)];
            barrier(dev, cmd, Scope::ALL, Scope::TRANSFER_WRITE);
            unsafe { dev.cmd_copy_buffer(cmd, staging.raw, dst, &region) };
            barrier(dev, cmd, Scope::TRANSFER_WRITE, Scope::ALL);
            Ok(())
        })
    }

    /// Reads `count` elements of `T` from byte `offset` of `buf`, after all submitted work.
    pub fn readback<T: bytemuck::Pod>(&self, buf: &mut Buffer, offset: u64, count: usize) -> GpuResult<Vec<T>> {
        let len = count
            .checked_mul(std::mem::size_of::<T>())
            .ok_or_else(|| GpuError::Invalid("readback size overflows".into()))?;
        buf.check_range(offset, len)?;
        let mut out = vec![T::zeroed(); count];
        if len == 0 {
            return Ok(out);
        }
        if !self.force_staging && buf.mapped().is_some() {
            buf.invalidate()?;
            let m = buf.mapped().expect("checked above");
            bytemuck::cast_slice_mut(&mut out).copy_from_slice(&m[offset as usize..offset as usize + len]);
            return Ok(out);
        }
        self.staging_transfers
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut staging = Buffer::new(
            self,
            "staging readback",
            len as u64,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let src = buf.raw;
        self.one_shot(|cmd| {
            let dev = self.device();
            barrier(dev, cmd, Scope::ALL, Scope::TRANSFER_READ);
            let region = [vk::BufferCopy::default()
                .src_offset(offset)
                .dst_offset(0)
                .size(len as u64)];
            unsafe { dev.cmd_copy_buffer(cmd, src, staging.raw, &region) };
            Ok(())
        })?;
        staging.invalidate()?;
        let m = staging
            .mapped()
            .ok_or_else(|| GpuError::Invalid("staging readback memory is not host-visible".into()))?;
        bytemuck::cast_slice_mut(&mut out).copy_from_slice(&m[..len]);
        Ok(out)
    }

    /// Records a fill of `buf` with the 32-bit `value`; the caller orders it with barriers.
    pub fn cmd_fill(&self, cmd: vk::CommandBuffer, buf: &Buffer, value: u32) {
        unsafe { self.device().cmd_fill_buffer(cmd, buf.raw, 0, vk::WHOLE_SIZE, value) };
    }
}
