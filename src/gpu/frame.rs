//! The frame recorder: every pass records its GPU work through it.
//!
//! A [`Frame`] records into a command buffer it owns ([`Frame::begin`]) or one a host engine
//! gives it ([`Frame::record_into`]). Each dispatch or draw is a small builder: the pipeline,
//! the resources it binds (their accesses come from the SPIR-V: `readonly` bindings are
//! reads, others reads and writes), the buffers it reaches by device address (declared:
//! the shader cannot tell), push constants, then the command. The recorder derives the
//! synchronization2 barriers from each resource's last access ([`super::sync`]), merges the
//! barriers one command needs into one call, allocates descriptor sets and transient
//! buffers from per-frame pools, and keeps them (and anything handed to [`Frame::keep`])
//! alive until the work has completed: a fence on our queue, or the completion a host
//! reports ([`Recorded`]). Borrowed resources are tied to the frame by its lifetime `'a`.

use std::marker::PhantomData;
use std::time::Instant;

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::buffer::{Buffer, TexelView};
use super::command::{FENCE_TIMEOUT_S, Scope, begin_one, submit_and_wait};
use super::context::GpuContext;
use super::descriptor::{Binding, DescriptorSetLayout, write_set};
use super::error::{GpuError, GpuResult, VkContext};
use super::image::Image;
use super::pipeline::{ComputePipeline, GraphicsPipeline, PipelineLayout, groups_for};
use super::reflect::{PushConstants, Reflection};
use super::sync::{BufferBarrier, ImageBarrier, Tracker, Use};
use super::timing::{GpuTimer, Timing};

mod present;
mod record;
pub use present::RawImage;
pub use record::{Attachment, Dispatch, Draw, RenderPass};

/// Timestamp spans one frame can hold.
const MAX_SPANS: u32 = 512;
/// Descriptor sets per pool of the per-frame arena, and descriptors of each type.
const POOL_SETS: u32 = 64;
const POOL_DESCRIPTORS: u32 = 512;
const POOL_TYPES: [vk::DescriptorType; 6] = [
    vk::DescriptorType::STORAGE_BUFFER,
    vk::DescriptorType::UNIFORM_BUFFER,
    vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
    vk::DescriptorType::STORAGE_IMAGE,
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
    vk::DescriptorType::SAMPLED_IMAGE,
];

/// A buffer the frame created and owns ([`Frame::transient`]); usable wherever a borrowed
/// buffer is, until the frame completes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transient(usize);

/// A buffer argument: borrowed for the frame's lifetime, or one of its transients.
#[derive(Clone, Copy)]
pub enum Buf<'a> {
    Borrowed(&'a Buffer),
    Transient(Transient),
}

impl<'a> From<&'a Buffer> for Buf<'a> {
    fn from(b: &'a Buffer) -> Self {
        Buf::Borrowed(b)
    }
}
impl From<Transient> for Buf<'_> {
    fn from(t: Transient) -> Self {
        Buf::Transient(t)
    }
}

/// How a command declares its use of a buffer reached by device address.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Read,
    Write,
    ReadWrite,
}

impl Access {
    fn flags(self) -> (bool, bool) {
        match self {
            Access::Read => (true, false),
            Access::Write => (false, true),
            Access::ReadWrite => (true, true),
        }
    }
}

/// Per-frame descriptor pools: sets are carved out of 64-set pools, freed with the frame.
#[derive(Default)]
struct Arena {
    pools: Vec<vk::DescriptorPool>,
    sets_left: u32,
    left: [u32; POOL_TYPES.len()],
}

impl Arena {
    fn allocate(&mut self, ctx: &GpuContext, layout: &DescriptorSetLayout) -> GpuResult<vk::DescriptorSet> {
        let mut need = [0u32; POOL_TYPES.len()];
        for &(_, ty) in &layout.bindings {
            let i = POOL_TYPES.iter().position(|&t| t == ty).ok_or_else(|| {
                GpuError::Invalid(format!("descriptor type {ty:?} is not pooled by the frame recorder"))
            })?;
            need[i] += 1;
        }
        let fits = self.sets_left > 0 && need.iter().zip(&self.left).all(|(n, l)| n <= l);
        let dev = ctx.device();
        if !fits {
            let per_type: Vec<u32> = need.iter().map(|&n| POOL_DESCRIPTORS.max(n)).collect();
            let sizes: Vec<_> = POOL_TYPES
                .iter()
                .zip(&per_type)
                .map(|(&ty, &n)| vk::DescriptorPoolSize {
                    ty,
                    descriptor_count: n,
                })
                .collect();
            let info = vk::DescriptorPoolCreateInfo::default()
                .max_sets(POOL_SETS)
                .pool_sizes(&sizes);
            let pool = unsafe { dev.create_descriptor_pool(&info, None) }.vk("vkCreateDescriptorPool")?;
            self.pools.push(pool);
            self.sets_left = POOL_SETS;
            self.left.copy_from_slice(&per_type);
        }
        let layouts = [layout.raw];
        let pool = *self.pools.last().expect("a pool was just made");
        let alloc = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        let set = unsafe { dev.allocate_descriptor_sets(&alloc) }.vk("vkAllocateDescriptorSets")?[0];
        self.sets_left -= 1;
        for (l, n) in self.left.iter_mut().zip(need) {
            *l -= n;
        }
        Ok(set)
    }

    fn destroy(&mut self, dev: &ash::Device) {
        for p in self.pools.drain(..) {
            unsafe { dev.destroy_descriptor_pool(p, None) };
        }
    }
}

enum Owner {
    /// Our command buffer; `split` cuts it into host-timed submissions at [`Frame::cut`].
    Ours {
        split: bool,
        retired: Vec<vk::CommandBuffer>,
        since: Instant,
    },
    /// A host engine's command buffer.
    Host,
}

/// A started timestamp span.
#[derive(Clone, Copy, Debug)]
#[must_use = "end the span with Frame::end_span"]
pub struct Span(u32);

/// What completed work leaves: named GPU spans, and the host wall time of each stage cut
/// ([`Frame::cut`]; empty unless the frame was split).
#[derive(Clone, Debug, Default)]
pub struct Done {
    pub timings: Vec<Timing>,
    pub wall: Vec<(String, f64)>,
}

/// Anything a frame holds until its work completes.
trait KeepAlive {}
impl<T> KeepAlive for T {}

/// What must outlive the recorded work.
struct Keep<'a> {
    arena: Arena,
    transients: Vec<Buffer>,
    kept: Vec<Box<dyn KeepAlive + 'a>>,
    timer: Option<GpuTimer>,
    wall: Vec<(String, f64)>,
}

/// A frame being recorded. See the module documentation.
pub struct Frame<'a> {
    ctx: &'a GpuContext,
    cmd: vk::CommandBuffer,
    owner: Owner,
    tracker: Tracker,
    keep: Keep<'a>,
    /// Images whose layout the frame changed, with the place their layout is kept.
    layouts: Vec<(vk::Image, std::sync::Arc<std::sync::atomic::AtomicI32>)>,
    pending_buffers: Vec<BufferBarrier>,
    pending_images: Vec<ImageBarrier>,
    pending_memory: Option<(Scope, Scope)>,
    _borrows: PhantomData<&'a ()>,
}

impl<'a> Frame<'a> {
    /// A frame in a new command buffer of ours, submitted by [`Frame::submit`].
    pub fn begin(ctx: &'a GpuContext) -> GpuResult<Self> {
        Self::begin_split(ctx, false)
    }

    /// Records `record` into a frame of ours, submits it and waits.
    pub fn run(ctx: &'a GpuContext, record: impl FnOnce(&mut Frame<'a>) -> GpuResult<()>) -> GpuResult<Done> {
        let mut f = Self::begin(ctx)?;
        record(&mut f)?;
        f.submit()
    }

    /// [`Frame::begin`]; with `split`, every [`Frame::cut`] submits what was recorded,
    /// waits and notes the host time: the honest stage time on a CPU device (lavapipe),
    /// whose timestamps behind a render pass resolve with the deferred raster work.
    pub fn begin_split(ctx: &'a GpuContext, split: bool) -> GpuResult<Self> {
        let cmd = begin_one(ctx)?;
        Ok(Self::new(
            ctx,
            cmd,
            Owner::Ours {
                split,
                retired: Vec::new(),
                since: Instant::now(),
            },
        ))
    }

    /// A frame recorded into a host engine's command buffer `cmd` (recording, of the
    /// context's queue family). Finish it with [`Frame::finish`]; the host submits it and
    /// reports its completion to the [`Recorded`] it gets.
    pub fn record_into(ctx: &'a GpuContext, cmd: vk::CommandBuffer) -> Self {
        Self::new(ctx, cmd, Owner::Host)
    }

    fn new(ctx: &'a GpuContext, cmd: vk::CommandBuffer, owner: Owner) -> Self {
        Self {
            ctx,
            cmd,
            owner,
            tracker: Tracker::default(),
            keep: Keep {
                arena: Arena::default(),
                transients: Vec::new(),
                kept: Vec::new(),
                timer: None,
                wall: Vec::new(),
            },
            layouts: Vec::new(),
            pending_buffers: Vec::new(),
            pending_images: Vec::new(),
            pending_memory: None,
            _borrows: PhantomData,
        }
    }

    pub fn ctx(&self) -> &'a GpuContext {
        self.ctx
    }

    /// Keeps `value` alive until the frame's work has completed (parameters, views, …).
    pub fn keep<T: 'a>(&mut self, value: T) {
        self.keep.kept.push(Box::new(value));
    }

    /// A device-local buffer owned by the frame, freed when its work has completed.
    pub fn transient(&mut self, name: &str, bytes: u64, usage: vk::BufferUsageFlags) -> GpuResult<Transient> {
        let b = Buffer::new(self.ctx, name, bytes.max(4), usage, MemoryLocation::GpuOnly)?;
        self.keep.transients.push(b);
        Ok(Transient(self.keep.transients.len() - 1))
    }

    /// A buffer owned by the frame holding `data` (uploaded now, before the frame runs).
    pub fn transient_from<T: bytemuck::Pod>(
        &mut self,
        name: &str,
        usage: vk::BufferUsageFlags,
        data: &[T],
    ) -> GpuResult<Transient> {
        let b = self.ctx.buffer_from(name, usage, data)?;
        self.keep.transients.push(b);
        Ok(Transient(self.keep.transients.len() - 1))
    }

    /// The buffer behind a [`Buf`] (its device address, size, …).
    pub fn buffer(&self, b: Buf<'a>) -> &Buffer {
        match b {
            Buf::Borrowed(b) => b,
            Buf::Transient(t) => &self.keep.transients[t.0],
        }
    }

    fn raw(&self, b: Buf<'a>) -> (vk::Buffer, u64) {
        let b = self.buffer(b);
        (b.raw, b.size)
    }

    // ---- hazard tracking -------------------------------------------------------------

    fn use_buffer(&mut self, buffer: vk::Buffer, offset: u64, size: u64, u: Use) {
        if let Some(b) = self.tracker.buffer(buffer, offset, size, u) {
            self.pending_buffers.push(b);
        }
    }

    fn use_image(&mut self, image: &'a Image, layout: vk::ImageLayout, u: Use) {
        if self.tracker.layout(image.raw, 0).is_none() {
            self.tracker
                .image_state(image.raw, image.aspect, 1, image.layout_before_frame());
            self.layouts.push((image.raw, image.layout_cell()));
        }
        let b = self.tracker.image(image.raw, image.aspect, (0, 1), layout, u);
        self.pending_images.extend(b);
    }

    /// Declares that the host image `image` (mips `mips` levels) is in `layout`, last
    /// accessed in `scope`, before this frame: the first barrier waits for that access.
    pub fn import_image(
        &mut self,
        image: vk::Image,
        aspect: vk::ImageAspectFlags,
        mips: u32,
        layout: vk::ImageLayout,
        scope: Scope,
    ) {
        self.tracker.image_state(image, aspect, mips, layout);
        if !scope.stage.is_empty() {
            // Stand for the host's access as a write in its scope, so the next use waits.
            let host = Use {
                scope,
                reads: true,
                writes: true,
            };
            let _ = self.tracker.image(image, aspect, (0, mips), layout, host);
        }
    }

    /// Records every pending barrier as one vkCmdPipelineBarrier2, merging the buffer
    /// barriers of one buffer that share scopes into one range.
    fn flush(&mut self) {
        if self.pending_buffers.is_empty() && self.pending_images.is_empty() && self.pending_memory.is_none() {
            return;
        }
        let mut merged: Vec<BufferBarrier> = Vec::new();
        for b in self.pending_buffers.drain(..) {
            match merged
                .iter_mut()
                .find(|m| m.buffer == b.buffer && m.src == b.src && m.dst == b.dst)
            {
                Some(m) => {
                    let end = (m.offset + m.size).max(b.offset + b.size);
                    m.offset = m.offset.min(b.offset);
                    m.size = end - m.offset;
                }
                None => merged.push(b),
            }
        }
        let buffers: Vec<_> = merged
            .iter()
            .map(|b| {
                vk::BufferMemoryBarrier2::default()
                    .src_stage_mask(b.src.stage)
                    .src_access_mask(super::sync::write_access(b.src.access))
                    .dst_stage_mask(b.dst.stage)
                    .dst_access_mask(b.dst.access)
                    .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .buffer(b.buffer)
                    .offset(b.offset)
                    .size(b.size)
            })
            .collect();
        let images: Vec<_> = self
            .pending_images
            .drain(..)
            .map(|b| {
                vk::ImageMemoryBarrier2::default()
                    .src_stage_mask(b.src.stage)
                    .src_access_mask(super::sync::write_access(b.src.access))
                    .dst_stage_mask(b.dst.stage)
                    .dst_access_mask(b.dst.access)
                    .old_layout(b.old)
                    .new_layout(b.new)
                    .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .image(b.image)
                    .subresource_range(
                        vk::ImageSubresourceRange::default()
                            .aspect_mask(b.aspect)
                            .base_mip_level(b.mips.0)
                            .level_count(b.mips.1 - b.mips.0)
                            .layer_count(vk::REMAINING_ARRAY_LAYERS),
                    )
            })
            .collect();
        let memory: Vec<_> = self
            .pending_memory
            .take()
            .map(|(src, dst)| {
                vk::MemoryBarrier2::default()
                    .src_stage_mask(src.stage)
                    .src_access_mask(src.access)
                    .dst_stage_mask(dst.stage)
                    .dst_access_mask(dst.access)
            })
            .into_iter()
            .collect();
        let dep = vk::DependencyInfo::default()
            .memory_barriers(&memory)
            .buffer_memory_barriers(&buffers)
            .image_memory_barriers(&images);
        unsafe { self.ctx.device().cmd_pipeline_barrier2(self.cmd, &dep) };
    }

    // ---- commands ----------------------------------------------------------------------

    /// Fills `buf` with the 32-bit `value`.
    pub fn fill(&mut self, buf: impl Into<Buf<'a>>, value: u32) {
        let (raw, size) = self.raw(buf.into());
        self.fill_range(raw, 0, size, value);
    }

    /// Fills `size` bytes of `buf` from `offset` (both multiples of 4) with `value`.
    pub fn fill_bytes(&mut self, buf: impl Into<Buf<'a>>, offset: u64, size: u64, value: u32) {
        let (raw, _) = self.raw(buf.into());
        self.fill_range(raw, offset, size, value);
    }

    fn fill_range(&mut self, raw: vk::Buffer, offset: u64, size: u64, value: u32) {
        self.use_buffer(raw, offset, size, transfer_write());
        self.flush();
        unsafe { self.ctx.device().cmd_fill_buffer(self.cmd, raw, offset, size, value) };
    }

    /// Writes `data` (≤ 65536 bytes, a multiple of 4) into `buf` at `offset`.
    pub fn update<T: bytemuck::Pod>(&mut self, buf: impl Into<Buf<'a>>, offset: u64, data: &[T]) {
        let (raw, _) = self.raw(buf.into());
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.use_buffer(raw, offset, bytes.len() as u64, transfer_write());
        self.flush();
        unsafe { self.ctx.device().cmd_update_buffer(self.cmd, raw, offset, bytes) };
    }

    /// Copies `size` bytes from `src` at `src_offset` to `dst` at `dst_offset`.
    pub fn copy_buffer(
        &mut self,
        src: impl Into<Buf<'a>>,
        src_offset: u64,
        dst: impl Into<Buf<'a>>,
        dst_offset: u64,
        size: u64,
    ) {
        let (s, _) = self.raw(src.into());
        let (d, _) = self.raw(dst.into());
        self.use_buffer(s, src_offset, size, transfer_read());
        self.use_buffer(d, dst_offset, size, transfer_write());
        self.flush();
        let region = vk::BufferCopy {
            src_offset,
            dst_offset,
            size,
        };
        unsafe { self.ctx.device().cmd_copy_buffer(self.cmd, s, d, &[region]) };
    }

    /// Copies all of `image` into `buf` from offset 0, tightly packed.
    pub fn copy_image_to_buffer(&mut self, image: &'a Image, buf: impl Into<Buf<'a>>) -> GpuResult<()> {
        let (raw, size) = self.raw(buf.into());
        let need = image.texel_count() as u64
            * super::image::texel_size(image.format)
                .ok_or_else(|| GpuError::Invalid(format!("copying an image of format {:?}", image.format)))?
                as u64;
        if need > size {
            return Err(GpuError::Invalid(format!(
                "copying a {}x{} image needs {need} bytes, the buffer has {size}",
                image.extent.width, image.extent.height
            )));
        }
        self.use_image(image, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, transfer_read());
        self.use_buffer(raw, 0, need, transfer_write());
        self.flush();
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(image.aspect)
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: image.extent.width,
                height: image.extent.height,
                depth: 1,
            });
        unsafe {
            self.ctx.device().cmd_copy_image_to_buffer(
                self.cmd,
                image.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                raw,
                &[region],
            )
        };
        Ok(())
    }

    /// Makes the frame's writes to `buf` visible to `scope` (e.g. a host engine's shader
    /// that reads our output after this frame).
    pub fn hand_over(&mut self, buf: impl Into<Buf<'a>>, scope: Scope) {
        let (raw, size) = self.raw(buf.into());
        let u = Use {
            scope,
            reads: true,
            writes: false,
        };
        self.use_buffer(raw, 0, size, u);
        self.flush();
    }

    /// Moves `image` to `layout` for `scope` (a host's next use) at this point of the frame.
    pub fn hand_over_image(
        &mut self,
        image: vk::Image,
        aspect: vk::ImageAspectFlags,
        mips: u32,
        layout: vk::ImageLayout,
        scope: Scope,
    ) {
        let u = Use {
            scope,
            reads: true,
            writes: true,
        };
        let b = self.tracker.image(image, aspect, (0, mips), layout, u);
        self.pending_images.extend(b);
        self.flush();
    }

    /// Starts the timestamp span `name` after all work recorded so far.
    pub fn begin_span(&mut self, name: &str) -> GpuResult<Span> {
        if self.keep.timer.is_none() {
            self.keep.timer = Some(GpuTimer::new(self.ctx, MAX_SPANS)?);
        }
        let t = self.keep.timer.as_mut().expect("just made");
        t.begin(self.cmd, name).map(Span)
    }

    /// Ends `span` once all work recorded so far has finished.
    pub fn end_span(&mut self, span: Span) {
        if let Some(t) = &self.keep.timer {
            t.end(self.cmd, span.0);
        }
    }

    /// Ends stage `name`: in a split frame, submits what was recorded, waits, notes the host
    /// time since the previous cut and goes on in a new command buffer; otherwise nothing.
    pub fn cut(&mut self, name: &str) -> GpuResult<()> {
        let Owner::Ours {
            split: true,
            retired,
            since,
        } = &mut self.owner
        else {
            return Ok(());
        };
        submit_and_wait(self.ctx, self.cmd)?;
        self.keep
            .wall
            .push((name.to_string(), since.elapsed().as_secs_f64() * 1e3));
        retired.push(self.cmd);
        self.cmd = begin_one(self.ctx)?;
        *since = Instant::now();
        Ok(())
    }

    /// Submits the frame on our queue, waits for it, and frees what it kept.
    pub fn submit(mut self) -> GpuResult<Done> {
        if matches!(self.owner, Owner::Host) {
            return Err(GpuError::Invalid(
                "a frame in a host's command buffer is finished with Frame::finish, not submitted".into(),
            ));
        }
        self.flush();
        let r = submit_and_wait(self.ctx, self.cmd);
        self.store_layouts();
        let Owner::Ours { retired, .. } = &mut self.owner else {
            unreachable!("checked above")
        };
        retired.push(self.cmd);
        let cmds = std::mem::take(retired);
        unsafe { self.ctx.device().free_command_buffers(self.ctx.pool, &cmds) };
        self.cmd = vk::CommandBuffer::null();
        r?;
        let keep = std::mem::replace(&mut self.keep, empty_keep());
        release(self.ctx, keep)
    }

    /// Ends recording into the host's command buffer. The result must be told when that
    /// command buffer has finished executing.
    pub fn finish(mut self) -> GpuResult<Recorded<'a>> {
        if !matches!(self.owner, Owner::Host) {
            return Err(GpuError::Invalid(
                "a frame of ours is submitted with Frame::submit".into(),
            ));
        }
        self.flush();
        self.store_layouts();
        let keep = std::mem::replace(&mut self.keep, empty_keep());
        Ok(Recorded {
            ctx: self.ctx,
            keep: Some(keep),
        })
    }

    fn store_layouts(&mut self) {
        for (image, cell) in self.layouts.drain(..) {
            if let Some(l) = self.tracker.layout(image, 0) {
                cell.store(l.as_raw(), std::sync::atomic::Ordering::Relaxed);
            }
        }
    }
}

fn empty_keep<'a>() -> Keep<'a> {
    Keep {
        arena: Arena::default(),
        transients: Vec::new(),
        kept: Vec::new(),
        timer: None,
        wall: Vec::new(),
    }
}

/// Frees what completed work kept and reads its spans.
fn release(ctx: &GpuContext, mut keep: Keep<'_>) -> GpuResult<Done> {
    let timings = match keep.timer.as_mut() {
        Some(t) => t.results()?,
        None => Vec::new(),
    };
    keep.arena.destroy(ctx.device());
    Ok(Done {
        timings,
        wall: std::mem::take(&mut keep.wall),
    })
}

impl Drop for Frame<'_> {
    fn drop(&mut self) {
        // Dropped without submit/finish (an error while recording): nothing ran.
        if let Owner::Ours { retired, .. } = &mut self.owner {
            if self.cmd != vk::CommandBuffer::null() {
                retired.push(self.cmd);
            }
            if !retired.is_empty() {
                // Cut stages may have been submitted: they finished (cut waits).
                let cmds = std::mem::take(retired);
                unsafe {
                    let _ = self.ctx.device().end_command_buffer(self.cmd);
                    self.ctx.device().free_command_buffers(self.ctx.pool, &cmds);
                }
            }
        }
        self.keep.arena.destroy(self.ctx.device());
    }
}

/// Work recorded into a host's command buffer, waiting for the host to report completion.
/// Dropped without a report, it waits for our queue to go idle before freeing (a host that
/// submits on another queue must report).
pub struct Recorded<'a> {
    ctx: &'a GpuContext,
    keep: Option<Keep<'a>>,
}

impl<'a> Recorded<'a> {
    /// Waits on the host until timeline `semaphore` reaches `value` (the host signals it
    /// when the command buffer has executed), then frees and reads the spans.
    pub fn wait_timeline(mut self, semaphore: vk::Semaphore, value: u64) -> GpuResult<Done> {
        let sems = [semaphore];
        let values = [value];
        let info = vk::SemaphoreWaitInfo::default().semaphores(&sems).values(&values);
        match unsafe {
            self.ctx
                .device()
                .wait_semaphores(&info, FENCE_TIMEOUT_S * 1_000_000_000)
        } {
            Ok(()) => {}
            Err(vk::Result::TIMEOUT) => return Err(GpuError::Timeout(FENCE_TIMEOUT_S)),
            Err(result) => {
                return Err(GpuError::Vk {
                    call: "vkWaitSemaphores",
                    result,
                });
            }
        }
        release(self.ctx, self.keep.take().expect("kept until completion"))
    }

    /// The host reports that the command buffer has finished executing.
    ///
    /// # Safety
    /// It must have: what the work used is freed now.
    pub unsafe fn completed(mut self) -> GpuResult<Done> {
        release(self.ctx, self.keep.take().expect("kept until completion"))
    }

    /// Whether the frame's timestamps have been written (never waits; true without spans).
    pub fn available(&self) -> GpuResult<bool> {
        match self.keep.as_ref().and_then(|k| k.timer.as_ref()) {
            Some(t) => t.available(),
            None => Ok(true),
        }
    }

    /// Forgets the borrows of the recorded work, so it can be stored beside what it borrowed.
    ///
    /// # Safety
    /// Everything the frame borrowed must outlive the returned value's completion (or drop).
    pub unsafe fn detach(self) -> Recorded<'static> {
        unsafe { std::mem::transmute::<Recorded<'a>, Recorded<'static>>(self) }
    }
}

impl Drop for Recorded<'_> {
    fn drop(&mut self) {
        if let Some(keep) = self.keep.take() {
            self.ctx.shared.wait_idle();
            let _ = release(self.ctx, keep);
        }
    }
}

fn transfer_write() -> Use {
    Use {
        scope: Scope::CLEAR_WRITE,
        reads: false,
        writes: true,
    }
}

fn transfer_read() -> Use {
    Use {
        scope: Scope::TRANSFER_READ,
        reads: true,
        writes: false,
    }
}
