//! The view nodes' maps in pages: each page is one allocation of at most the device's
//! maxMemoryAllocationSize (2 GiB on lavapipe), so the maps of a frame are bounded by the map
//! memory the caller allows (`--max-map-mb`), not by the largest single allocation — a
//! million views need more than one. The shaders find slot s in page s / per_page, at word
//! (s mod per_page) · texels (glsl/include/megaviews.glsl `vw_map`); per_page is a power of
//! two. With texel views, pages are also kept within maxTexelBufferElements, and each page
//! gets an R32UI view (the fusion's reads, glsl/megaviews/fuse_texels.comp).

use crate::gpu::{Buffer, GpuContext, GpuError, GpuResult, MemoryLocation, TexelView, vk};

pub struct MapPages {
    /// One R32UI view per page when asked for (declared before `pages`, which they view,
    /// so that they are destroyed first).
    pub views: Vec<TexelView>,
    pages: Vec<Buffer>,
    /// The device address of every page (u64 each), what the shaders read.
    table: Buffer,
    /// Map slots per page (a power of two).
    pub per_page: u32,
    /// Slots in all pages.
    pub slots: u32,
    /// u32 words per slot (every mip level).
    pub texels: u32,
}

impl MapPages {
    /// Pages for `slots` maps of `texels` words, each page at most `max_page_bytes`; with
    /// `texel_views`, also within maxTexelBufferElements words and viewed as R32UI texels.
    pub fn new(
        ctx: &GpuContext,
        name: &str,
        slots: u32,
        texels: u32,
        max_page_bytes: u64,
        texel_views: bool,
    ) -> GpuResult<Self> {
        let slot_bytes = 4 * texels.max(1) as u64;
        let max_page_bytes = match texel_views {
            true => max_page_bytes.min(4 * ctx.limits().max_texel_buffer_elements as u64),
            false => max_page_bytes,
        };
        let mut usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST;
        if texel_views {
            usage |= vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
        }
        // A power of two, so that the shaders find the page with a shift (integer division
        // is slow on CPU devices); the last page holds only the slots left.
        let fit = (max_page_bytes / slot_bytes).min(u32::MAX as u64) as u32;
        let per_page = if fit == 0 { 0 } else { 1u32 << fit.ilog2() };
        if per_page == 0 {
            return Err(GpuError::Invalid(format!(
                "one map of {slot_bytes} bytes exceeds the {max_page_bytes}-byte allocation limit"
            )));
        }
        let slots = slots.max(1);
        let count = slots.div_ceil(per_page);
        let mut pages = Vec::with_capacity(count as usize);
        for p in 0..count {
            let n = per_page.min(slots - p * per_page) as u64;
            pages.push(Buffer::new(
                ctx,
                &format!("{name} page {p}"),
                n * slot_bytes,
                usage,
                MemoryLocation::GpuOnly,
            )?);
        }
        let views = match texel_views {
            true => pages
                .iter()
                .map(|p| TexelView::new(ctx, p, vk::Format::R32_UINT, 4))
                .collect::<GpuResult<Vec<_>>>()?,
            false => Vec::new(),
        };
        let addresses = pages
            .iter()
            .map(|b| {
                b.address
                    .ok_or_else(|| GpuError::Invalid(format!("{} has no device address", b.name())))
            })
            .collect::<GpuResult<Vec<u64>>>()?;
        let table = ctx.buffer_from(
            &format!("{name} page table"),
            vk::BufferUsageFlags::STORAGE_BUFFER,
            &addresses,
        )?;
        Ok(Self {
            views,
            pages,
            table,
            per_page,
            slots,
            texels,
        })
    }

    /// The page table's device address (the shaders' `VwPages`).
    pub fn table_address(&self) -> u64 {
        self.table.address.expect("the page table is a storage buffer")
    }

    /// Bytes of all pages.
    pub fn bytes(&self) -> u64 {
        self.pages.iter().map(|p| p.size).sum()
    }

    /// Every page and the page table (what the shaders reach through the table).
    pub fn buffers(&self) -> impl Iterator<Item = &Buffer> {
        self.pages.iter().chain(std::iter::once(&self.table))
    }

    /// Records filling every word of every page with `value`.
    pub fn record_fill<'a>(&'a self, f: &mut crate::gpu::Frame<'a>, value: u32) {
        for p in &self.pages {
            f.fill(p, value);
        }
    }

    /// The first `slots` maps, slot after slot (after all submitted work).
    pub fn read(&mut self, ctx: &GpuContext, slots: u32) -> GpuResult<Vec<f32>> {
        let slots = slots.min(self.slots);
        let mut out = Vec::with_capacity(slots as usize * self.texels as usize);
        let mut left = slots;
        for p in self.pages.iter_mut() {
            if left == 0 {
                break;
            }
            let n = left.min(self.per_page);
            out.extend(ctx.readback::<f32>(p, 0, n as usize * self.texels as usize)?);
            left -= n;
        }
        Ok(out)
    }
}
