//! Plumbing shared by the light-shaft compute passes: one dispatch over storage buffers,
//! storage buffers checked against the binding limit.

use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, MemoryLocation, PushConstants, vk};

/// Largest storage-buffer binding the passes use (the lavapipe/validation limit).
pub const MAX_BINDING_BYTES: u64 = 128 << 20;

/// Records `pipe` over `buffers` (set 0, bindings 0..n) with `push`, enough workgroups of
/// `group` threads to cover `n` = (x, y) items.
pub fn dispatch<'a, P: PushConstants + 'static>(
    f: &mut Frame<'a>,
    pipe: &'a ComputePipeline,
    buffers: &[&'a Buffer],
    push: &P,
    n: (u32, u32),
    group: (u32, u32),
) -> GpuResult<()> {
    let mut d = f.compute(pipe);
    for (i, b) in buffers.iter().enumerate() {
        d = d.buffer(i as u32, *b);
    }
    d.push(push).dispatch_for((n.0 as u64, n.1 as u64), group)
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
