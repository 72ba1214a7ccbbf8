//! Plumbing shared by the light-shaft compute passes: one-layout pipelines, storage
//! buffers, dispatch, and the descriptor sets a `record` call hands back (they must
//! outlive the submission that uses them).

use crate::gpu::pipeline::groups_for;
use crate::gpu::{
    Binding, Buffer, ComputePipeline, DescriptorSet, DescriptorSetLayout, GpuContext, GpuError, GpuResult,
    MemoryLocation, Specialization, vk,
};

/// Largest storage-buffer binding the passes use (the lavapipe/validation limit).
pub const MAX_BINDING_BYTES: u64 = 128 << 20;

/// Descriptor sets of recorded work: keep alive until the submission has completed.
#[must_use = "the descriptor sets must outlive the submission"]
#[derive(Default)]
pub struct Recorded(pub Vec<DescriptorSet>);

impl Recorded {
    pub fn extend(&mut self, other: Recorded) {
        self.0.extend(other.0);
    }
}

/// A compute pipeline over `n` storage buffers (set 0) with push constants of type `P`.
pub struct Kernel {
    pub layout: DescriptorSetLayout,
    pub pipeline: ComputePipeline,
}

impl Kernel {
    pub fn new(ctx: &GpuContext, spirv: &[u32], buffers: u32, push_size: usize) -> GpuResult<Self> {
        let layout = DescriptorSetLayout::storage_buffers(ctx, buffers, vk::ShaderStageFlags::COMPUTE)?;
        let pipeline = ComputePipeline::new(ctx, spirv, &[&layout], push_size as u32, &Specialization::default())?;
        Ok(Self { layout, pipeline })
    }

    /// A descriptor set binding `buffers` in order.
    pub fn set(&self, ctx: &GpuContext, buffers: &[&Buffer]) -> GpuResult<DescriptorSet> {
        let b: Vec<Binding> = buffers.iter().map(|b| Binding::Buffer(b)).collect();
        DescriptorSet::new(ctx, &self.layout, &b)
    }

    /// Binds `set`, pushes `push` and dispatches enough groups of `group` threads to
    /// cover `n` = (x, y) items.
    pub fn dispatch<P: bytemuck::Pod>(
        &self,
        ctx: &GpuContext,
        cmd: vk::CommandBuffer,
        set: &DescriptorSet,
        push: &P,
        n: (u32, u32),
        group: (u32, u32),
    ) {
        self.pipeline.bind(cmd, &[set.raw]);
        self.pipeline.layout.push(cmd, push);
        let (gx, gy) = (groups_for(n.0 as u64, group.0), groups_for(n.1 as u64, group.1));
        unsafe { ctx.device().cmd_dispatch(cmd, gx, gy, 1) };
    }
}

/// A device-local storage buffer of `bytes` (at least 4), checked against the binding limit.
pub fn storage(ctx: &GpuContext, name: &str, bytes: u64) -> GpuResult<Buffer> {
    check_binding(name, bytes)?;
    Buffer::new(
        ctx,
        name,
        bytes.max(4),
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuOnly,
    )
}

/// A storage buffer holding `data`.
pub fn storage_from<T: bytemuck::Pod>(ctx: &GpuContext, name: &str, data: &[T]) -> GpuResult<Buffer> {
    check_binding(name, std::mem::size_of_val(data) as u64)?;
    ctx.buffer_from(name, vk::BufferUsageFlags::STORAGE_BUFFER, data)
}

pub fn check_binding(name: &str, bytes: u64) -> GpuResult<()> {
    if bytes > MAX_BINDING_BYTES {
        return Err(GpuError::Invalid(format!(
            "`{name}` needs {bytes} bytes, more than one storage binding's {MAX_BINDING_BYTES}"
        )));
    }
    Ok(())
}

pub fn invalid<T>(msg: impl Into<String>) -> GpuResult<T> {
    Err(GpuError::Invalid(msg.into()))
}
