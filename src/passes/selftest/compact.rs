//! GPU work-queue compaction: (1) elements passing a predicate push their index onto a
//! queue through an atomic counter, (2) one thread turns the counter into indirect
//! dispatch arguments, (3) an indirect dispatch processes the queue.

use crate::gpu::command::{Scope, barrier};
use crate::gpu::pipeline::groups_for;
use crate::gpu::{
    Buffer, ComputePipeline, DescriptorSet, DescriptorSetLayout, GpuContext, GpuResult, GpuTimer, MemoryLocation,
    Specialization, Timing, shaders, vk,
};

use super::compact_cpu::{Predicate, UNTOUCHED};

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
const _: () = assert!(std::mem::size_of::<Push>() == 16);

/// What the GPU produced.
pub struct CompactOutput {
    /// Queued element indices in GPU order (order between workgroups is not defined).
    pub queue: Vec<u32>,
    pub result: Vec<u32>,
    pub timings: Vec<Timing>,
}

/// The three pipelines of the pass.
pub struct CompactPass {
    compact_layout: DescriptorSetLayout,
    args_layout: DescriptorSetLayout,
    process_layout: DescriptorSetLayout,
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
            std::mem::size_of::<Push>() as u32,
            &spec,
        )?;
        let args = ComputePipeline::new(ctx, shaders::SELFTEST_INDIRECT_ARGS_COMP, &[&args_layout], 0, &spec)?;
        let process = ComputePipeline::new(ctx, shaders::SELFTEST_PROCESS_COMP, &[&process_layout], 0, &spec)?;
        Ok(Self {
            compact_layout,
            args_layout,
            process_layout,
            compact,
            args,
            process,
        })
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
        use crate::gpu::Binding::Buffer as B;
        let set_c = DescriptorSet::new(ctx, &self.compact_layout, &[B(&input), B(&counter), B(&queue)])?;
        let set_a = DescriptorSet::new(ctx, &self.args_layout, &[B(&counter), B(&args)])?;
        let set_p = DescriptorSet::new(
            ctx,
            &self.process_layout,
            &[B(&input), B(&counter), B(&queue), B(&result)],
        )?;
        let mut timer = GpuTimer::new(ctx, 3)?;
        let push = Push {
            n: n as u32,
            modulus: p.modulus,
            keep_below: p.keep_below,
            pad: 0,
        };
        ctx.one_shot(|cmd| {
            let dev = ctx.device();
            ctx.cmd_fill(cmd, &counter, 0);
            ctx.cmd_fill(cmd, &result, UNTOUCHED);
            barrier(dev, cmd, Scope::CLEAR_WRITE, Scope::COMPUTE_READ_WRITE);

            let t = timer.begin(cmd, "compact (atomic queue push)")?;
            self.compact.bind(cmd, &[set_c.raw]);
            self.compact.layout.push(cmd, &push);
            unsafe { dev.cmd_dispatch(cmd, groups_for(n as u64, GROUP), 1, 1) };
            timer.end(cmd, t);
            barrier(dev, cmd, Scope::COMPUTE_WRITE, Scope::COMPUTE_READ);

            let t = timer.begin(cmd, "indirect args")?;
            self.args.bind(cmd, &[set_a.raw]);
            unsafe { dev.cmd_dispatch(cmd, 1, 1, 1) };
            timer.end(cmd, t);
            barrier(
                dev,
                cmd,
                Scope::COMPUTE_WRITE,
                Scope::new(
                    vk::PipelineStageFlags2::DRAW_INDIRECT | vk::PipelineStageFlags2::COMPUTE_SHADER,
                    vk::AccessFlags2::INDIRECT_COMMAND_READ | vk::AccessFlags2::SHADER_STORAGE_READ,
                ),
            );

            let t = timer.begin(cmd, "process queue (indirect)")?;
            self.process.bind(cmd, &[set_p.raw]);
            unsafe { dev.cmd_dispatch_indirect(cmd, args.raw, 0) };
            timer.end(cmd, t);
            Ok(())
        })?;
        let count = ctx.readback::<u32>(&mut counter, 0, 1)?[0] as usize;
        if count > n {
            return Err(crate::gpu::GpuError::Invalid(format!(
                "GPU queue counter {count} exceeds the {n} elements"
            )));
        }
        Ok(CompactOutput {
            queue: ctx.readback(&mut queue, 0, count)?,
            result: ctx.readback(&mut result, 0, n)?,
            timings: timer.results()?,
        })
    }
}
