//! Command submission (one-shot, fenced) and synchronization2 barrier helpers.

use ash::vk;

use super::context::GpuContext;
use super::error::{GpuError, GpuResult, VkContext};

/// Longest a one-shot submission may take before we call it a hang.
pub const FENCE_TIMEOUT_S: u64 = 600;

/// One side of a dependency: pipeline stages and the memory accesses in them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scope {
    pub stage: vk::PipelineStageFlags2,
    pub access: vk::AccessFlags2,
}

impl Scope {
    pub const fn new(stage: vk::PipelineStageFlags2, access: vk::AccessFlags2) -> Self {
        Self { stage, access }
    }
    pub const NONE: Self = Self::new(vk::PipelineStageFlags2::NONE, vk::AccessFlags2::NONE);
    pub const COMPUTE_READ: Self = Self::new(
        vk::PipelineStageFlags2::COMPUTE_SHADER,
        vk::AccessFlags2::from_raw(
            vk::AccessFlags2::SHADER_STORAGE_READ.as_raw() | vk::AccessFlags2::UNIFORM_READ.as_raw(),
        ),
    );
    pub const COMPUTE_WRITE: Self = Self::new(
        vk::PipelineStageFlags2::COMPUTE_SHADER,
        vk::AccessFlags2::SHADER_STORAGE_WRITE,
    );
    pub const COMPUTE_READ_WRITE: Self = Self::new(
        vk::PipelineStageFlags2::COMPUTE_SHADER,
        vk::AccessFlags2::from_raw(
            vk::AccessFlags2::SHADER_STORAGE_READ.as_raw() | vk::AccessFlags2::SHADER_STORAGE_WRITE.as_raw(),
        ),
    );
    pub const INDIRECT_READ: Self = Self::new(
        vk::PipelineStageFlags2::DRAW_INDIRECT,
        vk::AccessFlags2::INDIRECT_COMMAND_READ,
    );
    pub const TRANSFER_READ: Self = Self::new(vk::PipelineStageFlags2::COPY, vk::AccessFlags2::TRANSFER_READ);
    pub const TRANSFER_WRITE: Self = Self::new(vk::PipelineStageFlags2::COPY, vk::AccessFlags2::TRANSFER_WRITE);
    /// vkCmdFillBuffer / vkCmdClear*Image. The spec versions disagree on COPY vs CLEAR for
    /// fills (the 1.3.239 layer tracks them as COPY), so this covers every transfer stage.
    pub const CLEAR_WRITE: Self = Self::new(vk::PipelineStageFlags2::ALL_TRANSFER, vk::AccessFlags2::TRANSFER_WRITE);
    pub const HOST_READ: Self = Self::new(vk::PipelineStageFlags2::HOST, vk::AccessFlags2::HOST_READ);
    pub const HOST_WRITE: Self = Self::new(vk::PipelineStageFlags2::HOST, vk::AccessFlags2::HOST_WRITE);
    pub const VERTEX_INPUT: Self = Self::new(
        vk::PipelineStageFlags2::VERTEX_INPUT,
        vk::AccessFlags2::from_raw(
            vk::AccessFlags2::VERTEX_ATTRIBUTE_READ.as_raw() | vk::AccessFlags2::INDEX_READ.as_raw(),
        ),
    );
    pub const COLOR_WRITE: Self = Self::new(
        vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
        vk::AccessFlags2::from_raw(
            vk::AccessFlags2::COLOR_ATTACHMENT_WRITE.as_raw() | vk::AccessFlags2::COLOR_ATTACHMENT_READ.as_raw(),
        ),
    );
    pub const DEPTH_WRITE: Self = Self::new(
        vk::PipelineStageFlags2::from_raw(
            vk::PipelineStageFlags2::EARLY_FRAGMENT_TESTS.as_raw()
                | vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS.as_raw(),
        ),
        vk::AccessFlags2::from_raw(
            vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE.as_raw()
                | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ.as_raw(),
        ),
    );
    pub const FRAGMENT_READ: Self = Self::new(
        vk::PipelineStageFlags2::FRAGMENT_SHADER,
        vk::AccessFlags2::from_raw(
            vk::AccessFlags2::SHADER_SAMPLED_READ.as_raw() | vk::AccessFlags2::SHADER_STORAGE_READ.as_raw(),
        ),
    );
    pub const ALL: Self = Self::new(
        vk::PipelineStageFlags2::ALL_COMMANDS,
        vk::AccessFlags2::from_raw(vk::AccessFlags2::MEMORY_READ.as_raw() | vk::AccessFlags2::MEMORY_WRITE.as_raw()),
    );
}

/// Collects synchronization2 barriers and records them as one vkCmdPipelineBarrier2.
#[derive(Default)]
pub struct Barriers {
    memory: Vec<vk::MemoryBarrier2<'static>>,
    images: Vec<vk::ImageMemoryBarrier2<'static>>,
}

impl Barriers {
    pub fn new() -> Self {
        Self::default()
    }

    /// A global memory dependency: everything in `src` before, everything in `dst` after.
    pub fn memory(mut self, src: Scope, dst: Scope) -> Self {
        self.memory.push(
            vk::MemoryBarrier2::default()
                .src_stage_mask(src.stage)
                .src_access_mask(src.access)
                .dst_stage_mask(dst.stage)
                .dst_access_mask(dst.access),
        );
        self
    }

    /// A layout transition (and memory dependency) of every mip/layer of `image`.
    pub fn image(
        mut self,
        image: vk::Image,
        aspect: vk::ImageAspectFlags,
        (src, old): (Scope, vk::ImageLayout),
        (dst, new): (Scope, vk::ImageLayout),
    ) -> Self {
        self.images.push(
            vk::ImageMemoryBarrier2::default()
                .src_stage_mask(src.stage)
                .src_access_mask(src.access)
                .dst_stage_mask(dst.stage)
                .dst_access_mask(dst.access)
                .old_layout(old)
                .new_layout(new)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .image(image)
                .subresource_range(
                    vk::ImageSubresourceRange::default()
                        .aspect_mask(aspect)
                        .level_count(vk::REMAINING_MIP_LEVELS)
                        .layer_count(vk::REMAINING_ARRAY_LAYERS),
                ),
        );
        self
    }

    pub fn record(self, device: &ash::Device, cmd: vk::CommandBuffer) {
        if self.memory.is_empty() && self.images.is_empty() {
            return;
        }
        let dep = vk::DependencyInfo::default()
            .memory_barriers(&self.memory)
            .image_memory_barriers(&self.images);
        unsafe { device.cmd_pipeline_barrier2(cmd, &dep) };
    }
}

/// Shorthand for the most common barrier: one global memory dependency.
pub fn barrier(device: &ash::Device, cmd: vk::CommandBuffer, src: Scope, dst: Scope) {
    Barriers::new().memory(src, dst).record(device, cmd);
}

impl GpuContext {
    /// Records commands with `record`, submits them, and waits for completion.
    /// A final barrier makes every device write visible to the host.
    pub fn one_shot<R>(&self, record: impl FnOnce(vk::CommandBuffer) -> GpuResult<R>) -> GpuResult<R> {
        let dev = self.device();
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        let cmd = unsafe { dev.allocate_command_buffers(&alloc) }.vk("vkAllocateCommandBuffers")?[0];
        let fence = match unsafe { dev.create_fence(&vk::FenceCreateInfo::default(), None) } {
            Ok(f) => f,
            Err(result) => {
                unsafe { dev.free_command_buffers(self.pool, &[cmd]) };
                return Err(GpuError::Vk {
                    call: "vkCreateFence",
                    result,
                });
            }
        };
        let result = (|| {
            let begin = vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
            unsafe { dev.begin_command_buffer(cmd, &begin) }.vk("vkBeginCommandBuffer")?;
            let r = record(cmd)?;
            barrier(dev, cmd, Scope::ALL, Scope::HOST_READ);
            unsafe { dev.end_command_buffer(cmd) }.vk("vkEndCommandBuffer")?;
            let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
            let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
            unsafe { dev.queue_submit2(self.queue, &submit, fence) }.vk("vkQueueSubmit2")?;
            self.submissions.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            match unsafe { dev.wait_for_fences(&[fence], true, FENCE_TIMEOUT_S * 1_000_000_000) } {
                Ok(()) => Ok(r),
                Err(vk::Result::TIMEOUT) => Err(GpuError::Timeout(FENCE_TIMEOUT_S)),
                Err(result) => Err(GpuError::Vk {
                    call: "vkWaitForFences",
                    result,
                }),
            }
        })();
        unsafe {
            if result.is_err() {
                // Whatever was submitted must finish before its command buffer is freed.
                self.shared.wait_idle();
            }
            dev.destroy_fence(fence, None);
            dev.free_command_buffers(self.pool, &[cmd]);
        }
        result
    }
}

/// A new primary command buffer of the context's pool, begun for one submission.
pub(super) fn begin_one(ctx: &GpuContext) -> GpuResult<vk::CommandBuffer> {
    let dev = ctx.device();
    let alloc = vk::CommandBufferAllocateInfo::default()
        .command_pool(ctx.pool)
        .level(vk::CommandBufferLevel::PRIMARY)
        .command_buffer_count(1);
    let cmd = unsafe { dev.allocate_command_buffers(&alloc) }.vk("vkAllocateCommandBuffers")?[0];
    let begin = vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
    if let Err(e) = unsafe { dev.begin_command_buffer(cmd, &begin) }.vk("vkBeginCommandBuffer") {
        unsafe { dev.free_command_buffers(ctx.pool, &[cmd]) };
        return Err(e);
    }
    Ok(cmd)
}

/// Ends `cmd` (after an all → host barrier), submits it and waits for it.
pub(super) fn submit_and_wait(ctx: &GpuContext, cmd: vk::CommandBuffer) -> GpuResult<()> {
    let dev = ctx.device();
    barrier(dev, cmd, Scope::ALL, Scope::HOST_READ);
    unsafe { dev.end_command_buffer(cmd) }.vk("vkEndCommandBuffer")?;
    let fence = unsafe { dev.create_fence(&vk::FenceCreateInfo::default(), None) }.vk("vkCreateFence")?;
    let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
    let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
    let r = unsafe { dev.queue_submit2(ctx.queue, &submit, fence) }
        .vk("vkQueueSubmit2")
        .inspect(|_| {
            ctx.submissions.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .and_then(
            |_| match unsafe { dev.wait_for_fences(&[fence], true, FENCE_TIMEOUT_S * 1_000_000_000) } {
                Ok(()) => Ok(()),
                Err(vk::Result::TIMEOUT) => Err(GpuError::Timeout(FENCE_TIMEOUT_S)),
                Err(result) => Err(GpuError::Vk {
                    call: "vkWaitForFences",
                    result,
                }),
            },
        );
    if r.is_err() {
        ctx.shared.wait_idle();
    }
    unsafe { dev.destroy_fence(fence, None) };
    r
}
