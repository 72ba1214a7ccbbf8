//! Recording a ray-cast frame into a host's images: the resolve shader
//! (glsl/dag/resolve.comp, CPU twin [`super::resolve::reference`]) turns the ray caster's
//! output into packed color and the host's depth, and copies put them into the host's color
//! image and, when given, depth image. Each host image is declared with the layout and last
//! access it has before the frame, and is handed back in the layout and for the access the
//! host asks for after it.

use ash::vk;

use super::gpu_raycast::{DagRaycastPass, GpuDag, RaycastFrame};
use super::resolve::ResolvePush;
use crate::gpu::frame::RawImage;
use crate::gpu::{ComputePipeline, Frame, GpuError, GpuResult, PushBlock, Scope, shaders};

/// A host's image, and its state before and after the frame.
#[derive(Clone, Copy, Debug)]
pub struct HostImage {
    /// The image (view unused), its format and extent; the frame writes its top-left
    /// `width × height` corner of the camera.
    pub image: RawImage,
    pub usage: vk::ImageUsageFlags,
    pub layout: vk::ImageLayout,
    /// The host's last access before the frame (the frame's first barrier waits for it).
    pub before: Scope,
    pub final_layout: vk::ImageLayout,
    /// The host's first access after the frame (the frame's last barrier makes the writes
    /// visible to it).
    pub after: Scope,
}

/// The color formats the resolve writes (the ray caster's colors are sRGB-encoded bytes,
/// stored as they are) and whether each is in BGRA byte order.
pub fn color_format_order(format: vk::Format) -> Option<bool> {
    match format {
        vk::Format::R8G8B8A8_UNORM | vk::Format::R8G8B8A8_SRGB => Some(false),
        vk::Format::B8G8R8A8_UNORM | vk::Format::B8G8R8A8_SRGB => Some(true),
        _ => None,
    }
}

/// The layouts a host image may be in before or after the frame.
pub fn known_layout(l: vk::ImageLayout, depth: bool) -> bool {
    use vk::ImageLayout as L;
    let common = [
        L::GENERAL,
        L::TRANSFER_SRC_OPTIMAL,
        L::TRANSFER_DST_OPTIMAL,
        L::SHADER_READ_ONLY_OPTIMAL,
        L::READ_ONLY_OPTIMAL,
        L::ATTACHMENT_OPTIMAL,
    ];
    let specific: &[L] = if depth {
        &[
            L::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
            L::DEPTH_ATTACHMENT_OPTIMAL,
            L::DEPTH_READ_ONLY_OPTIMAL,
            L::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
        ]
    } else {
        &[L::COLOR_ATTACHMENT_OPTIMAL, L::PRESENT_SRC_KHR]
    };
    common.contains(&l) || specific.contains(&l)
}

impl HostImage {
    /// Checks the image against what the frame writes: `what` names it in errors.
    pub fn check(&self, what: &str, width: u32, height: u32, depth: bool) -> Result<(), String> {
        let f = self.image.format;
        if depth {
            if f != vk::Format::D32_SFLOAT {
                return Err(format!(
                    "{what}: format {f:?}; the depth written is VK_FORMAT_D32_SFLOAT"
                ));
            }
        } else if color_format_order(f).is_none() {
            return Err(format!(
                "{what}: format {f:?}; color is written to R8G8B8A8 or B8G8R8A8, UNORM or SRGB"
            ));
        }
        if !self.usage.contains(vk::ImageUsageFlags::TRANSFER_DST) {
            return Err(format!(
                "{what}: usage {:?} lacks VK_IMAGE_USAGE_TRANSFER_DST_BIT (the frame copies into it)",
                self.usage
            ));
        }
        let e = self.image.extent;
        if e.width < width || e.height < height {
            return Err(format!(
                "{what}: extent {}x{} is smaller than the camera's {width}x{height}",
                e.width, e.height
            ));
        }
        if self.image.image == vk::Image::null() {
            return Err(format!("{what}: the image is VK_NULL_HANDLE"));
        }
        for (l, when) in [(self.layout, "layout"), (self.final_layout, "final layout")] {
            // UNDEFINED before: the host does not need the old contents.
            let discard = when == "layout" && l == vk::ImageLayout::UNDEFINED;
            if !(discard || known_layout(l, depth)) {
                return Err(format!(
                    "{what}: {when} {l:?} is not one the frame can take or leave it in"
                ));
            }
        }
        Ok(())
    }
}

pub struct ResolvePass {
    pipeline: ComputePipeline,
}

impl ResolvePass {
    pub fn new(ctx: &crate::gpu::GpuContext) -> GpuResult<Self> {
        Ok(Self {
            pipeline: ComputePipeline::over_storage_buffers(
                ctx,
                shaders::DAG_RESOLVE_COMP,
                3,
                PushBlock::of::<ResolvePush>(),
            )?,
        })
    }

    /// Records `rf` (prepared by `pass` for `dag`), its resolve with `push` (made for the
    /// same camera; `push.bgra` is set from the color image's format) and the copies into
    /// `color` and `depth`, checked first: nothing is recorded when a host image is wrong.
    #[allow(clippy::too_many_arguments)]
    pub fn record_to_images<'a>(
        &'a self,
        f: &mut Frame<'a>,
        pass: &'a DagRaycastPass,
        dag: &'a GpuDag,
        rf: &'a RaycastFrame,
        push: &ResolvePush,
        color: &HostImage,
        depth: Option<&HostImage>,
    ) -> GpuResult<()> {
        let (w, h) = (push.width, push.height);
        color.check("the color image", w, h, false).map_err(GpuError::Invalid)?;
        if let Some(d) = depth {
            d.check("the depth image", w, h, true).map_err(GpuError::Invalid)?;
            if d.image.image == color.image.image {
                return Err(GpuError::Invalid(
                    "the color and depth images are the same image".into(),
                ));
            }
        }
        let mut push = *push;
        push.bgra = color_format_order(color.image.format).expect("checked") as u32;
        let pixels = w as u64 * h as u64;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC;
        let color_buf = f.transient("resolved color", pixels * 4, usage)?;
        let depth_buf = f.transient("resolved depth", pixels * 4, usage)?;
        rf.record(pass, dag, f)?;
        let t = f.begin_span("resolve to host images")?;
        f.compute(&self.pipeline)
            .buffer(0, rf.output_buffer())
            .buffer(1, color_buf)
            .buffer(2, depth_buf)
            .push(&push)
            .dispatch_for((w as u64, h as u64), (8, 8))?;
        let region = vk::Extent2D { width: w, height: h };
        for (img, buf) in std::iter::once((color, color_buf)).chain(depth.map(|d| (d, depth_buf))) {
            let target = RawImage {
                extent: region,
                ..img.image
            };
            f.import_image(target.image, target.aspect(), 1, img.layout, img.before);
            f.copy_buffer_to_image(buf, &target)?;
            f.hand_over_image(target.image, target.aspect(), 1, img.final_layout, img.after);
        }
        f.end_span(t);
        Ok(())
    }
}
