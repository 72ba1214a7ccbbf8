//! Commands on images the frame does not own: a window's swapchain images and the image a
//! frame is staged in before it is scaled to the window. Each image is declared with
//! [`Frame::import_image`] first; its layouts and hazards are then tracked like any other.

use ash::vk;

use super::{Buf, Frame, transfer_read, transfer_write};
use crate::gpu::command::Scope;
use crate::gpu::error::{GpuError, GpuResult};
use crate::gpu::sync::Use;

/// An image of a host or a swapchain: handle, view (for drawing), format and extent.
#[derive(Clone, Copy, Debug)]
pub struct RawImage {
    pub image: vk::Image,
    pub view: vk::ImageView,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
}

impl RawImage {
    /// The aspect its copies and barriers name: depth for a depth format, else color.
    pub fn aspect(&self) -> vk::ImageAspectFlags {
        if crate::gpu::image::is_depth(self.format) {
            vk::ImageAspectFlags::DEPTH
        } else {
            vk::ImageAspectFlags::COLOR
        }
    }

    fn bytes(&self) -> GpuResult<u64> {
        let texel = crate::gpu::image::texel_size(self.format)
            .ok_or_else(|| GpuError::Invalid(format!("copying an image of format {:?}", self.format)))?;
        Ok(self.extent.width as u64 * self.extent.height as u64 * texel as u64)
    }

    fn region(&self) -> vk::BufferImageCopy {
        vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(self.aspect())
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: self.extent.width,
                height: self.extent.height,
                depth: 1,
            })
    }
}

/// Blits write in the BLIT stage, which the COPY scopes do not cover.
const BLIT_READ: Scope = Scope::new(vk::PipelineStageFlags2::BLIT, vk::AccessFlags2::TRANSFER_READ);
const BLIT_WRITE: Scope = Scope::new(vk::PipelineStageFlags2::BLIT, vk::AccessFlags2::TRANSFER_WRITE);

impl<'a> Frame<'a> {
    fn use_raw(&mut self, image: &RawImage, layout: vk::ImageLayout, u: Use) {
        let b = self.tracker.image(image.image, image.aspect(), (0, 1), layout, u);
        self.pending_images.extend(b);
    }

    /// Copies `src` (texels tightly packed, from offset 0) into `dst` from its corner, over
    /// `dst.extent` (a color or depth image).
    pub fn copy_buffer_to_image(&mut self, src: impl Into<Buf<'a>>, dst: &RawImage) -> GpuResult<()> {
        let (raw, size) = self.raw(src.into());
        let need = dst.bytes()?;
        if need > size {
            return Err(GpuError::Invalid(format!(
                "filling a {}x{} image needs {need} bytes, the buffer has {size}",
                dst.extent.width, dst.extent.height
            )));
        }
        self.use_buffer(raw, 0, need, transfer_read());
        self.use_raw(dst, vk::ImageLayout::TRANSFER_DST_OPTIMAL, transfer_write());
        self.flush();
        unsafe {
            self.ctx.device().cmd_copy_buffer_to_image(
                self.cmd,
                raw,
                dst.image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[dst.region()],
            )
        };
        Ok(())
    }

    /// Copies the corner of `src` the size of `dst.extent` into `dst` (texels of the same
    /// size, raw bytes: no format conversion).
    pub fn copy_image(&mut self, src: &'a crate::gpu::Image, dst: &RawImage) -> GpuResult<()> {
        let (s, d) = (
            crate::gpu::image::texel_size(src.format),
            crate::gpu::image::texel_size(dst.format),
        );
        if s.is_none() || s != d || src.aspect != dst.aspect() {
            return Err(GpuError::Invalid(format!(
                "copying {:?} into {:?}: the formats' texels differ",
                src.format, dst.format
            )));
        }
        if dst.extent.width > src.extent.width || dst.extent.height > src.extent.height {
            return Err(GpuError::Invalid("copying an image into a larger region".into()));
        }
        self.use_image(src, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, transfer_read());
        self.use_raw(dst, vk::ImageLayout::TRANSFER_DST_OPTIMAL, transfer_write());
        self.flush();
        let layers = vk::ImageSubresourceLayers::default()
            .aspect_mask(dst.aspect())
            .layer_count(1);
        let region = vk::ImageCopy::default()
            .src_subresource(layers)
            .dst_subresource(layers)
            .extent(vk::Extent3D {
                width: dst.extent.width,
                height: dst.extent.height,
                depth: 1,
            });
        unsafe {
            self.ctx.device().cmd_copy_image(
                self.cmd,
                src.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                dst.image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
            )
        };
        Ok(())
    }

    /// Copies all of color image `src` into `dst` from offset 0, tightly packed.
    pub fn copy_raw_image_to_buffer(&mut self, src: &RawImage, dst: impl Into<Buf<'a>>) -> GpuResult<()> {
        let (raw, size) = self.raw(dst.into());
        let need = src.bytes()?;
        if need > size {
            return Err(GpuError::Invalid(format!(
                "reading a {}x{} image needs {need} bytes, the buffer has {size}",
                src.extent.width, src.extent.height
            )));
        }
        self.use_raw(src, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, transfer_read());
        self.use_buffer(raw, 0, need, transfer_write());
        self.flush();
        unsafe {
            self.ctx.device().cmd_copy_image_to_buffer(
                self.cmd,
                src.image,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                raw,
                &[src.region()],
            )
        };
        Ok(())
    }

    /// Scales all of `src` onto all of `dst` (same extent: an exact copy, converting only
    /// between formats of the same class).
    pub fn blit(&mut self, src: &RawImage, dst: &RawImage, filter: vk::Filter) {
        let read = Use {
            scope: BLIT_READ,
            reads: true,
            writes: false,
        };
        let write = Use {
            scope: BLIT_WRITE,
            reads: false,
            writes: true,
        };
        self.use_raw(src, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, read);
        self.use_raw(dst, vk::ImageLayout::TRANSFER_DST_OPTIMAL, write);
        self.flush();
        let corner = |e: vk::Extent2D| vk::Offset3D {
            x: e.width as i32,
            y: e.height as i32,
            z: 1,
        };
        let layers = vk::ImageSubresourceLayers::default()
            .aspect_mask(vk::ImageAspectFlags::COLOR)
            .layer_count(1);
        let region = vk::ImageBlit2::default()
            .src_subresource(layers)
            .src_offsets([vk::Offset3D::default(), corner(src.extent)])
            .dst_subresource(layers)
            .dst_offsets([vk::Offset3D::default(), corner(dst.extent)]);
        let regions = [region];
        let info = vk::BlitImageInfo2::default()
            .src_image(src.image)
            .src_image_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL)
            .dst_image(dst.image)
            .dst_image_layout(vk::ImageLayout::TRANSFER_DST_OPTIMAL)
            .regions(&regions)
            .filter(filter);
        unsafe { self.ctx.device().cmd_blit_image2(self.cmd, &info) };
    }

    /// Draws over `target` (its contents kept) with a renderer outside vastworld, such as
    /// an immediate-mode UI's: the recorder moves the image to COLOR_ATTACHMENT_OPTIMAL
    /// after the frame's earlier work, begins dynamic rendering on its view, hands `draw`
    /// the command buffer, and ends rendering. `draw` records only draws inside it.
    pub fn draw_over(
        &mut self,
        target: &RawImage,
        draw: impl FnOnce(vk::CommandBuffer) -> GpuResult<()>,
    ) -> GpuResult<()> {
        let u = Use {
            scope: Scope::COLOR_WRITE,
            reads: true,
            writes: true,
        };
        self.use_raw(target, vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL, u);
        self.flush();
        let attachments = [vk::RenderingAttachmentInfo::default()
            .image_view(target.view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::LOAD)
            .store_op(vk::AttachmentStoreOp::STORE)];
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: target.extent,
            })
            .layer_count(1)
            .color_attachments(&attachments);
        let dev = self.ctx.device();
        unsafe { dev.cmd_begin_rendering(self.cmd, &info) };
        let r = draw(self.cmd);
        unsafe { dev.cmd_end_rendering(self.cmd) };
        r
    }
}
