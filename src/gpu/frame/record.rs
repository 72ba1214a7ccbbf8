//! The frame recorder's command builders: dispatches ([`Dispatch`]) and render passes
//! ([`RenderPass`], [`Draw`]), which declare what a command binds and touches before the
//! recorder derives its barriers and records it.

use super::*;

impl<'a> Frame<'a> {
    /// A compute dispatch of `pipeline`.
    pub fn compute<'f>(&'f mut self, pipeline: &'a ComputePipeline) -> Dispatch<'f, 'a> {
        Dispatch {
            cmd: Cmd::new(self, &pipeline.layout, &pipeline.interface, &pipeline.sets),
            pipeline,
        }
    }
}

fn shader_access(ty: vk::DescriptorType, reads: bool, writes: bool) -> vk::AccessFlags2 {
    let mut a = vk::AccessFlags2::NONE;
    if reads {
        a |= match ty {
            vk::DescriptorType::UNIFORM_BUFFER => vk::AccessFlags2::UNIFORM_READ,
            vk::DescriptorType::UNIFORM_TEXEL_BUFFER
            | vk::DescriptorType::COMBINED_IMAGE_SAMPLER
            | vk::DescriptorType::SAMPLED_IMAGE => vk::AccessFlags2::SHADER_SAMPLED_READ,
            _ => vk::AccessFlags2::SHADER_STORAGE_READ,
        };
    }
    if writes {
        a |= vk::AccessFlags2::SHADER_STORAGE_WRITE;
    }
    a
}

/// What the dispatch and draw builders share: bindings, declared buffers, push constants.
struct Cmd<'f, 'a> {
    frame: &'f mut Frame<'a>,
    layout: &'a PipelineLayout,
    interface: &'a Reflection,
    set_layouts: &'a [std::sync::Arc<DescriptorSetLayout>],
    /// (set, binding, what it points at)
    bindings: Vec<(u32, u32, Binding<'a>)>,
    /// Transient buffers bound (resolved when the set is written).
    transient_bindings: Vec<(u32, u32, Transient, u64, u64)>,
    declared: Vec<(Buf<'a>, u64, u64, Access)>,
    push: Option<Vec<u8>>,
    error: Option<GpuError>,
}

impl<'f, 'a> Cmd<'f, 'a> {
    fn new(
        frame: &'f mut Frame<'a>,
        layout: &'a PipelineLayout,
        interface: &'a Reflection,
        set_layouts: &'a [std::sync::Arc<DescriptorSetLayout>],
    ) -> Self {
        Self {
            frame,
            layout,
            interface,
            set_layouts,
            bindings: Vec::new(),
            transient_bindings: Vec::new(),
            declared: Vec::new(),
            push: None,
            error: None,
        }
    }

    fn fail(&mut self, msg: String) {
        if self.error.is_none() {
            self.error = Some(GpuError::Invalid(msg));
        }
    }

    fn push<P: PushConstants + 'static>(&mut self, p: &P) {
        let block = &self.layout.push;
        if block.type_id.is_some_and(|t| t != std::any::TypeId::of::<P>()) || block.size as usize != size_of::<P>() {
            self.fail(format!(
                "{}: pushed `{}` ({} bytes), the pipeline declares `{}` ({} bytes)",
                self.layout.shader,
                std::any::type_name::<P>(),
                size_of::<P>(),
                block.type_name,
                block.size
            ));
            return;
        }
        self.push = Some(bytemuck::bytes_of(p).to_vec());
    }

    /// Declares every resource use with the tracker, writes and binds the sets, pushes.
    fn prepare(&mut self, stage: vk::PipelineStageFlags2) -> GpuResult<()> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if self.push.is_none() && self.layout.push.size != 0 {
            return Err(GpuError::Invalid(format!(
                "{}: the pipeline declares {} bytes of push constants, none were pushed",
                self.layout.shader, self.layout.push.size
            )));
        }
        // Uses of bound resources, with their accesses from the SPIR-V.
        let mut uses: Vec<(vk::Buffer, u64, u64, Use)> = Vec::new();
        let mut image_uses: Vec<(&'a Image, vk::ImageLayout, Use)> = Vec::new();
        let access_of = |set: u32, binding: u32| {
            self.interface
                .bindings
                .iter()
                .find(|b| b.set == set && b.binding == binding)
                .map(|b| (b.ty, b.reads, b.writes))
        };
        for &(set, binding, ref b) in &self.bindings {
            let Some((ty, reads, writes)) = access_of(set, binding) else {
                return Err(GpuError::Invalid(format!(
                    "{}: set {set} binding {binding} is bound, the shader has no such binding",
                    self.layout.shader
                )));
            };
            let u = Use {
                scope: Scope::new(stage, shader_access(ty, reads, writes)),
                reads,
                writes,
            };
            match *b {
                Binding::Buffer(buf) => uses.push((buf.raw, 0, buf.size, u)),
                Binding::Range(buf, o, s) => uses.push((buf.raw, o, s, u)),
                Binding::Texel(view) => uses.push((view.buffer, 0, view.bytes, u)),
                Binding::Image(img, layout, _) => image_uses.push((img, layout, u)),
            }
        }
        for &(set, binding, t, o, s) in &self.transient_bindings {
            let (ty, reads, writes) = access_of(set, binding).ok_or_else(|| {
                GpuError::Invalid(format!(
                    "{}: set {set} binding {binding} is bound, the shader has no such binding",
                    self.layout.shader
                ))
            })?;
            let raw = self.frame.keep.transients[t.0].raw;
            let u = Use {
                scope: Scope::new(stage, shader_access(ty, reads, writes)),
                reads,
                writes,
            };
            uses.push((raw, o, s, u));
        }
        for &(b, o, s, a) in &self.declared {
            let (reads, writes) = a.flags();
            let mut access = vk::AccessFlags2::NONE;
            if reads {
                access |= vk::AccessFlags2::SHADER_STORAGE_READ;
            }
            if writes {
                access |= vk::AccessFlags2::SHADER_STORAGE_WRITE;
            }
            let raw = self.frame.buffer(b).raw;
            uses.push((
                raw,
                o,
                s,
                Use {
                    scope: Scope::new(stage, access),
                    reads,
                    writes,
                },
            ));
        }
        // One command's uses of a buffer are one use (their union): they must not be ordered
        // against each other.
        let mut merged: Vec<(vk::Buffer, u64, u64, Use)> = Vec::with_capacity(uses.len());
        for (raw, o, s, u) in uses {
            match merged.iter_mut().find(|m| m.0 == raw) {
                Some(m) => {
                    let end = (m.1 + m.2).max(o + s);
                    m.1 = m.1.min(o);
                    m.2 = end - m.1;
                    m.3 = Use {
                        scope: Scope::new(m.3.scope.stage | u.scope.stage, m.3.scope.access | u.scope.access),
                        reads: m.3.reads || u.reads,
                        writes: m.3.writes || u.writes,
                    };
                }
                None => merged.push((raw, o, s, u)),
            }
        }
        for (raw, o, s, u) in merged {
            self.frame.use_buffer(raw, o, s, u);
        }
        for (img, layout, u) in image_uses {
            self.frame.use_image(img, layout, u);
        }
        Ok(())
    }

    /// Writes the descriptor sets (one per set layout) from the arena.
    fn sets(&mut self) -> GpuResult<Vec<vk::DescriptorSet>> {
        let mut out = Vec::with_capacity(self.set_layouts.len());
        for (set, layout) in self.set_layouts.iter().enumerate() {
            let set = set as u32;
            let transients = &self.frame.keep.transients;
            let mut ordered: Vec<Binding<'_>> = Vec::with_capacity(layout.bindings.len());
            for &(binding, _) in &layout.bindings {
                let b = self
                    .bindings
                    .iter()
                    .find(|(s, b, _)| *s == set && *b == binding)
                    .map(|(_, _, b)| *b)
                    .or_else(|| {
                        self.transient_bindings
                            .iter()
                            .find(|(s, b, ..)| *s == set && *b == binding)
                            .map(|&(_, _, t, o, s)| Binding::Range(&transients[t.0], o, s))
                    });
                match b {
                    Some(b) => ordered.push(b),
                    None => {
                        return Err(GpuError::Invalid(format!(
                            "{}: set {set} binding {binding} is not bound",
                            self.layout.shader
                        )));
                    }
                }
            }
            let raw = self.frame.keep.arena.allocate(self.frame.ctx, layout)?;
            write_set(self.frame.ctx, raw, layout, &ordered)?;
            out.push(raw);
        }
        Ok(out)
    }

    fn bind_and_push(&self, sets: &[vk::DescriptorSet], bind_point: vk::PipelineBindPoint) {
        let dev = self.frame.ctx.device();
        unsafe {
            if !sets.is_empty() {
                dev.cmd_bind_descriptor_sets(self.frame.cmd, bind_point, self.layout.raw, 0, sets, &[]);
            }
            if let Some(p) = &self.push {
                dev.cmd_push_constants(self.frame.cmd, self.layout.raw, self.layout.stages, 0, p);
            }
        }
    }
}

macro_rules! binding_methods {
    () => {
        /// Binds all of `buf` at set 0, `binding`.
        pub fn buffer(self, binding: u32, buf: impl Into<Buf<'a>>) -> Self {
            self.buffer_at(0, binding, buf)
        }

        /// Binds all of `buf` at `set`, `binding`.
        pub fn buffer_at(mut self, set: u32, binding: u32, buf: impl Into<Buf<'a>>) -> Self {
            match buf.into() {
                Buf::Borrowed(b) => self.cmd.bindings.push((set, binding, Binding::Buffer(b))),
                Buf::Transient(t) => {
                    let size = self.cmd.frame.keep.transients[t.0].size;
                    self.cmd.transient_bindings.push((set, binding, t, 0, size));
                }
            }
            self
        }

        /// Binds `size` bytes of `buf` from `offset` at set 0, `binding`.
        pub fn range(mut self, binding: u32, buf: &'a Buffer, offset: u64, size: u64) -> Self {
            self.cmd
                .bindings
                .push((0, binding, Binding::Range(buf, offset, size)));
            self
        }

        /// Binds the texel view `view` at set 0, `binding`.
        pub fn texel(mut self, binding: u32, view: &'a TexelView) -> Self {
            self.cmd.bindings.push((0, binding, Binding::Texel(view)));
            self
        }

        /// Binds `image` in `layout` (with `sampler` for combined image samplers).
        pub fn image(
            mut self,
            binding: u32,
            image: &'a Image,
            layout: vk::ImageLayout,
            sampler: Option<vk::Sampler>,
        ) -> Self {
            self.cmd
                .bindings
                .push((0, binding, Binding::Image(image, layout, sampler)));
            self
        }

        /// Declares a buffer the shader reaches by device address.
        pub fn uses(mut self, buf: impl Into<Buf<'a>>, access: Access) -> Self {
            let b = buf.into();
            let size = self.cmd.frame.buffer(b).size;
            self.cmd.declared.push((b, 0, size, access));
            self
        }

        /// A buffer the shader reads by device address.
        pub fn reads(self, buf: impl Into<Buf<'a>>) -> Self {
            self.uses(buf, Access::Read)
        }

        /// A buffer the shader writes (and may read) by device address.
        pub fn writes(self, buf: impl Into<Buf<'a>>) -> Self {
            self.uses(buf, Access::ReadWrite)
        }

        /// Buffers the shader reads by device address.
        pub fn reads_all(mut self, bufs: impl IntoIterator<Item = &'a Buffer>) -> Self {
            for b in bufs {
                self = self.reads(b);
            }
            self
        }

        /// Buffers the shader writes (and may read) by device address.
        pub fn writes_all(mut self, bufs: impl IntoIterator<Item = &'a Buffer>) -> Self {
            for b in bufs {
                self = self.writes(b);
            }
            self
        }

        /// Declares `size` bytes of `buf` from `offset` reached by device address.
        pub fn uses_range(mut self, buf: impl Into<Buf<'a>>, offset: u64, size: u64, access: Access) -> Self {
            self.cmd.declared.push((buf.into(), offset, size, access));
            self
        }

        /// Push constants (the type the pipeline was declared with).
        pub fn push<P: PushConstants + 'static>(mut self, p: &P) -> Self {
            self.cmd.push(p);
            self
        }
    };
}

/// One compute dispatch being described. See [`Frame::compute`].
#[must_use = "a dispatch is recorded by dispatch(), dispatch_for() or dispatch_indirect()"]
pub struct Dispatch<'f, 'a> {
    cmd: Cmd<'f, 'a>,
    pipeline: &'a ComputePipeline,
}

impl<'f, 'a> Dispatch<'f, 'a> {
    binding_methods!();

    fn record_prologue(&mut self, indirect: Option<(vk::Buffer, u64)>) -> GpuResult<()> {
        self.cmd.prepare(vk::PipelineStageFlags2::COMPUTE_SHADER)?;
        if let Some((buf, offset)) = indirect {
            let u = Use {
                scope: Scope::INDIRECT_READ,
                reads: true,
                writes: false,
            };
            self.cmd.frame.use_buffer(buf, offset, 12, u);
        }
        let sets = self.cmd.sets()?;
        self.cmd.frame.flush();
        unsafe {
            self.cmd.frame.ctx.device().cmd_bind_pipeline(
                self.cmd.frame.cmd,
                vk::PipelineBindPoint::COMPUTE,
                self.pipeline.raw,
            )
        };
        self.cmd.bind_and_push(&sets, vk::PipelineBindPoint::COMPUTE);
        Ok(())
    }

    /// Records the dispatch of `x`×`y`×`z` workgroups.
    pub fn dispatch(mut self, x: u32, y: u32, z: u32) -> GpuResult<()> {
        self.record_prologue(None)?;
        unsafe { self.cmd.frame.ctx.device().cmd_dispatch(self.cmd.frame.cmd, x, y, z) };
        Ok(())
    }

    /// Records enough workgroups of `group` threads to cover `n` = (x, y) items.
    pub fn dispatch_for(self, n: (u64, u64), group: (u32, u32)) -> GpuResult<()> {
        let (x, y) = (groups_for(n.0, group.0), groups_for(n.1, group.1));
        self.dispatch(x, y, 1)
    }

    /// Records an indirect dispatch whose group counts are at `offset` in `args`.
    pub fn dispatch_indirect(mut self, args: impl Into<Buf<'a>>, offset: u64) -> GpuResult<()> {
        let b = args.into();
        let raw = self.cmd.frame.buffer(b).raw;
        self.record_prologue(Some((raw, offset)))?;
        unsafe {
            self.cmd
                .frame
                .ctx
                .device()
                .cmd_dispatch_indirect(self.cmd.frame.cmd, raw, offset)
        };
        Ok(())
    }
}

/// One attachment of a render pass: cleared at the start, stored at the end.
pub struct Attachment<'a> {
    pub image: &'a Image,
    pub clear: vk::ClearValue,
}

/// A dynamic-rendering pass of draws, recorded by [`Frame::render`].
pub struct RenderPass<'a> {
    pub color: Vec<Attachment<'a>>,
    pub depth: Option<Attachment<'a>>,
    pub extent: vk::Extent2D,
    /// A timestamp span around the rendering itself (after the barriers it needs).
    pub span: Option<String>,
    draws: Vec<DrawCmd<'a>>,
}

struct DrawCmd<'a> {
    pipeline: &'a GraphicsPipeline,
    bindings: Vec<(u32, u32, Binding<'a>)>,
    declared: Vec<(&'a Buffer, Access)>,
    vertex_buffers: Vec<&'a Buffer>,
    index: Option<&'a Buffer>,
    push: Option<(Vec<u8>, std::any::TypeId, &'static str)>,
    index_count: u32,
}

impl<'a> RenderPass<'a> {
    pub fn new(extent: vk::Extent2D) -> Self {
        Self {
            color: Vec::new(),
            depth: None,
            extent,
            span: None,
            draws: Vec::new(),
        }
    }

    /// Times the rendering as span `name` (its barriers excluded).
    pub fn named(mut self, name: &str) -> Self {
        self.span = Some(name.to_string());
        self
    }

    /// Adds a color attachment cleared to `clear`.
    pub fn color(mut self, image: &'a Image, clear: vk::ClearColorValue) -> Self {
        self.color.push(Attachment {
            image,
            clear: vk::ClearValue { color: clear },
        });
        self
    }

    /// Sets the depth attachment, cleared to `depth`.
    pub fn depth(mut self, image: &'a Image, depth: f32) -> Self {
        self.depth = Some(Attachment {
            image,
            clear: vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue { depth, stencil: 0 },
            },
        });
        self
    }

    /// An indexed draw of `pipeline`; describe it with the returned builder.
    pub fn draw(&mut self, pipeline: &'a GraphicsPipeline) -> Draw<'_, 'a> {
        self.draws.push(DrawCmd {
            pipeline,
            bindings: Vec::new(),
            declared: Vec::new(),
            vertex_buffers: Vec::new(),
            index: None,
            push: None,
            index_count: 0,
        });
        Draw {
            draw: self.draws.last_mut().expect("just pushed"),
        }
    }
}

/// One draw of a [`RenderPass`].
pub struct Draw<'p, 'a> {
    draw: &'p mut DrawCmd<'a>,
}

impl<'a> Draw<'_, 'a> {
    /// Binds all of `buf` at set 0, `binding`.
    pub fn buffer(self, binding: u32, buf: &'a Buffer) -> Self {
        self.draw.bindings.push((0, binding, Binding::Buffer(buf)));
        self
    }
    /// Binds `image` in `layout` (with `sampler` for combined image samplers).
    pub fn image(self, binding: u32, image: &'a Image, layout: vk::ImageLayout, sampler: Option<vk::Sampler>) -> Self {
        self.draw
            .bindings
            .push((0, binding, Binding::Image(image, layout, sampler)));
        self
    }
    /// A buffer the shaders read by device address.
    pub fn reads(self, buf: &'a Buffer) -> Self {
        self.draw.declared.push((buf, Access::Read));
        self
    }
    /// Vertex buffers, bound from binding 0 at offset 0.
    pub fn vertices(self, buffers: &[&'a Buffer]) -> Self {
        self.draw.vertex_buffers.extend_from_slice(buffers);
        self
    }
    /// Push constants (the type the pipeline was declared with).
    pub fn push<P: PushConstants + 'static>(self, p: &P) -> Self {
        self.draw.push = Some((
            bytemuck::bytes_of(p).to_vec(),
            std::any::TypeId::of::<P>(),
            std::any::type_name::<P>(),
        ));
        self
    }
    /// `count` indices of the 32-bit index buffer `index`.
    pub fn indexed(self, index: &'a Buffer, count: u32) {
        self.draw.index = Some(index);
        self.draw.index_count = count;
    }
}

impl<'a> Frame<'a> {
    /// Records a render pass: transitions the attachments, syncs every draw's resources,
    /// then begins dynamic rendering, records the draws and ends it.
    pub fn render(&mut self, pass: RenderPass<'a>) -> GpuResult<()> {
        let stage = vk::PipelineStageFlags2::VERTEX_SHADER | vk::PipelineStageFlags2::FRAGMENT_SHADER;
        let color_use = Use {
            scope: Scope::COLOR_WRITE,
            reads: true,
            writes: true,
        };
        let depth_use = Use {
            scope: Scope::DEPTH_WRITE,
            reads: true,
            writes: true,
        };
        for a in &pass.color {
            if a.image.extent != pass.extent {
                return Err(GpuError::Invalid(format!(
                    "color attachment of {}x{} in a {}x{} render pass",
                    a.image.extent.width, a.image.extent.height, pass.extent.width, pass.extent.height
                )));
            }
            self.use_image(a.image, vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL, color_use);
        }
        if let Some(d) = &pass.depth {
            self.use_image(d.image, vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL, depth_use);
        }
        // Sets and uses of every draw first: no barrier may be recorded inside rendering.
        let mut prepared = Vec::with_capacity(pass.draws.len());
        for d in &pass.draws {
            if d.index.is_none() {
                return Err(GpuError::Invalid(format!(
                    "{}: a draw without an index buffer",
                    d.pipeline.layout.shader
                )));
            }
            let mut cmd = Cmd::new(self, &d.pipeline.layout, &d.pipeline.interface, &d.pipeline.sets);
            for (s, b, binding) in &d.bindings {
                cmd.bindings.push((*s, *b, *binding));
            }
            for &(b, a) in &d.declared {
                cmd.declared.push((Buf::Borrowed(b), 0, b.size, a));
            }
            if let Some((bytes, ty, name)) = &d.push {
                let block = &cmd.layout.push;
                if block.type_id.is_some_and(|t| t != *ty) || bytes.len() != block.size as usize {
                    return Err(GpuError::Invalid(format!(
                        "{}: pushed `{name}` ({} bytes), the pipeline declares `{}` ({} bytes)",
                        cmd.layout.shader,
                        bytes.len(),
                        block.type_name,
                        block.size
                    )));
                }
            }
            cmd.push = d.push.as_ref().map(|p| p.0.clone());
            cmd.prepare(stage)?;
            let sets = cmd.sets()?;
            let vertex = Use {
                scope: Scope::VERTEX_INPUT,
                reads: true,
                writes: false,
            };
            for v in d.vertex_buffers.iter().chain(d.index.iter()) {
                self.use_buffer(v.raw, 0, v.size, vertex);
            }
            prepared.push(sets);
        }
        self.flush();
        let span = match &pass.span {
            Some(name) => Some(self.begin_span(name)?),
            None => None,
        };
        let colors: Vec<_> = pass
            .color
            .iter()
            .map(|a| {
                vk::RenderingAttachmentInfo::default()
                    .image_view(a.image.view)
                    .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                    .load_op(vk::AttachmentLoadOp::CLEAR)
                    .store_op(vk::AttachmentStoreOp::STORE)
                    .clear_value(a.clear)
            })
            .collect();
        let depth = pass.depth.as_ref().map(|a| {
            vk::RenderingAttachmentInfo::default()
                .image_view(a.image.view)
                .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
                .load_op(vk::AttachmentLoadOp::CLEAR)
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(a.clear)
        });
        let area = vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent: pass.extent,
        };
        let mut info = vk::RenderingInfo::default()
            .render_area(area)
            .layer_count(1)
            .color_attachments(&colors);
        if let Some(d) = depth.as_ref() {
            info = info.depth_attachment(d);
        }
        let dev = self.ctx.device();
        let cmd = self.cmd;
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: pass.extent.width as f32,
            height: pass.extent.height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        unsafe {
            dev.cmd_begin_rendering(cmd, &info);
            for (d, sets) in pass.draws.iter().zip(&prepared) {
                let p = d.pipeline;
                dev.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, p.raw);
                dev.cmd_set_viewport(cmd, 0, &[viewport]);
                dev.cmd_set_scissor(cmd, 0, &[area]);
                if !sets.is_empty() {
                    dev.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::GRAPHICS, p.layout.raw, 0, sets, &[]);
                }
                if let Some((bytes, ..)) = &d.push {
                    dev.cmd_push_constants(cmd, p.layout.raw, p.layout.stages, 0, bytes);
                }
                if !d.vertex_buffers.is_empty() {
                    let raws: Vec<_> = d.vertex_buffers.iter().map(|b| b.raw).collect();
                    let offsets = vec![0u64; raws.len()];
                    dev.cmd_bind_vertex_buffers(cmd, 0, &raws, &offsets);
                }
                let index = d.index.expect("checked above");
                dev.cmd_bind_index_buffer(cmd, index.raw, 0, vk::IndexType::UINT32);
                dev.cmd_draw_indexed(cmd, d.index_count, 1, 0, 0, 0);
            }
            dev.cmd_end_rendering(cmd);
        }
        if let Some(t) = span {
            self.end_span(t);
        }
        Ok(())
    }
}
