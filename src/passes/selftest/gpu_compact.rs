//! GPU work-queue compaction: (1) elements passing a predicate push their index onto a
//! queue through an atomic counter, (2) one thread turns the counter into indirect
//! dispatch arguments, (3) an indirect dispatch processes the queue.

use crate::gpu::{
    Buffer, ComputePipeline, DescriptorSetLayout, Frame, GpuContext, GpuResult, MemoryLocation, PushBlock,
    Specialization, Timing, shaders, vk,
};

use super::compact::{Predicate, UNTOUCHED};

/// Threads per workgroup (a specialization constant; a multiple of any subgroup size).
pub const GROUP: u32 = 256;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    n: u32,
    modulus: u32,
    keep_below: u32,
    pad: u32,
}
crate::push_constants!(Push {
    n,
    modulus,
    keep_below,
    pad
});

/// What the GPU produced.
pub struct CompactOutput {
    /// Queued element indices in GPU order (order between workgroups is not defined).
    pub queue: Vec<u32>,
    pub result: Vec<u32>,
    pub timings: Vec<Timing>,
}

/// The three pipelines of the pass.
pub struct CompactPass {
    compact: ComputePipeline,
    args: ComputePipeline,
    process: ComputePipeline,
}

impl CompactPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let stage = vk::ShaderStageFlags::COMPUTE;
        let compact_layout = DescriptorSetLayout::storage_buffers(ctx, 3, stage)?;
        let args_layout = DescriptorSetLayout::storage_buffers(ctx, 2, stage)?;
        let process_layout = DescriptorSetLayout::storage_buffers(ctx, 4, stage)?;
        let spec = Specialization(vec![(0, GROUP)]);
        let compact = ComputePipeline::new(
            ctx,
            shaders::SELFTEST_COMPACT_COMP,
            &[&compact_layout],
            PushBlock::of::<Push>(),
            &spec,
        )?;
        let args = ComputePipeline::new(ctx, shaders::SELFTEST_INDIRECT_ARGS_COMP, &[&args_layout], 0, &spec)?;
        let process = ComputePipeline::new(ctx, shaders::SELFTEST_PROCESS_COMP, &[&process_layout], 0, &spec)?;
        Ok(Self { compact, args, process })
    }

    /// Runs the pass on `values` in one submission and reads the queue and results back.
    pub fn run(&self, ctx: &GpuContext, values: &[u32], p: Predicate) -> GpuResult<CompactOutput> {
        if p.modulus == 0 {
            return Err(crate::gpu::GpuError::Invalid("predicate modulus must be > 0".into()));
        }
        let n = values.len();
        let bytes = (n.max(1) * 4) as u64;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let input = ctx.buffer_from("compact values", storage, values)?;
        let mut counter = Buffer::new(ctx, "compact counter", 4, storage, MemoryLocation::GpuOnly)?;
        let mut queue = Buffer::new(ctx, "compact queue", bytes, storage, MemoryLocation::GpuOnly)?;
        let mut result = Buffer::new(ctx, "compact result", bytes, storage, MemoryLocation::GpuOnly)?;
        let args = Buffer::new(
            ctx,
            "compact indirect args",
            12,
            storage | vk::BufferUsageFlags::INDIRECT_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let push = Push {
            n: n as u32,
            modulus: p.modulus,
            keep_below: p.keep_below,
            pad: 0,
        };
        let mut f = Frame::begin(ctx)?;
        f.fill(&counter, 0);
        f.fill(&result, UNTOUCHED);
        let t = f.begin_span("compact (atomic queue push)")?;
        f.compute(&self.compact)
            .buffer(0, &input)
            .buffer(1, &counter)
            .buffer(2, &queue)
            .push(&push)
            .dispatch_for((n as u64, 1), (GROUP, 1))?;
        f.end_span(t);
        let t = f.begin_span("indirect args")?;
        f.compute(&self.args)
            .buffer(0, &counter)
            .buffer(1, &args)
            .dispatch(1, 1, 1)?;
        f.end_span(t);
        let t = f.begin_span("process queue (indirect)")?;
        f.compute(&self.process)
            .buffer(0, &input)
            .buffer(1, &counter)
            .buffer(2, &queue)
            .buffer(3, &result)
            .dispatch_indirect(&args, 0)?;
        f.end_span(t);
        let done = f.submit()?;
        let count = ctx.readback::<u32>(&mut counter, 0, 1)?[0] as usize;
        if count > n {
            return Err(crate::gpu::GpuError::Invalid(format!(
                "GPU queue counter {count} exceeds the {n} elements"
            )));
        }
        Ok(CompactOutput {
            queue: ctx.readback(&mut queue, 0, count)?,
            result: ctx.readback(&mut result, 0, n)?,
            timings: done.timings,
        })
    }
}
