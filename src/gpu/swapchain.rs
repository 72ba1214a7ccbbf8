//! Presenting to a window: a surface, a swapchain recreated on resize, and the frames in
//! flight that record into it (a command buffer, an acquire semaphore and a fence each;
//! a present semaphore per swapchain image, since an image's present may outlive the
//! frame slot that drew it).

use std::ffi::CStr;
use std::sync::Arc;

use ash::{khr, vk};
use raw_window_handle::{RawDisplayHandle, RawWindowHandle};

use super::command::FENCE_TIMEOUT_S;
use super::context::{DeviceShared, GpuContext};
use super::error::{GpuError, GpuResult, VkContext};
use super::frame::{Frame, RawImage, Recorded};

/// The instance extensions a surface on `display` needs.
pub fn surface_extensions(display: RawDisplayHandle) -> GpuResult<Vec<&'static CStr>> {
    let names = ash_window::enumerate_required_extensions(display).map_err(|result| GpuError::Vk {
        call: "ash_window::enumerate_required_extensions",
        result,
    })?;
    // SAFETY: ash-window returns pointers to its static extension-name constants.
    Ok(names.iter().map(|&p| unsafe { CStr::from_ptr(p) }).collect())
}

/// A window's Vulkan surface. The window must outlive it.
pub struct Surface {
    loader: khr::surface::Instance,
    pub raw: vk::SurfaceKHR,
    shared: Arc<DeviceShared>,
}

impl Surface {
    /// A surface on the window; an error when the context's queue cannot present to it.
    ///
    /// # Safety
    /// The handles must be a live window's, and the window must outlive the surface.
    pub unsafe fn new(ctx: &GpuContext, display: RawDisplayHandle, window: RawWindowHandle) -> GpuResult<Self> {
        let inst = &ctx.shared.instance;
        let raw = unsafe { ash_window::create_surface(&inst.entry, &inst.raw, display, window, None) }
            .vk("vkCreate*SurfaceKHR")?;
        let loader = khr::surface::Instance::new(&inst.entry, &inst.raw);
        let s = Self {
            loader,
            raw,
            shared: ctx.shared.clone(),
        };
        let ok = unsafe {
            s.loader
                .get_physical_device_surface_support(ctx.shared.physical, ctx.queue_family, raw)
        }
        .vk("vkGetPhysicalDeviceSurfaceSupportKHR")?;
        if !ok {
            return Err(GpuError::Invalid(format!(
                "queue family {} of {} cannot present to this window",
                ctx.queue_family,
                ctx.info().name
            )));
        }
        Ok(s)
    }
}

impl Drop for Surface {
    fn drop(&mut self) {
        unsafe { self.loader.destroy_surface(self.raw, None) };
        let _ = &self.shared; // the instance lives until the surface is gone
    }
}

/// How presented frames are paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PresentMode {
    /// Vertical sync: every device has it.
    Fifo,
    /// The newest frame replaces a waiting one (no tearing, no wait); FIFO where missing.
    Mailbox,
}

/// A swapchain and its images.
pub struct Swapchain {
    loader: khr::swapchain::Device,
    raw: vk::SwapchainKHR,
    pub images: Vec<RawImage>,
    /// Signaled by the frame that drew image i, waited by its present.
    rendered: Vec<vk::Semaphore>,
    pub present_mode: vk::PresentModeKHR,
    shared: Arc<DeviceShared>,
}

/// The swapchain formats whose bytes are 8-bit RGBA or BGRA, preferred in this order: the
/// passes' images are sRGB-encoded bytes, copied in as they are.
const FORMATS: [vk::Format; 4] = [
    vk::Format::B8G8R8A8_UNORM,
    vk::Format::R8G8B8A8_UNORM,
    vk::Format::B8G8R8A8_SRGB,
    vk::Format::R8G8B8A8_SRGB,
];

impl Swapchain {
    /// A swapchain on `surface` of the window's size `want` (the surface's own extent
    /// where it sets one), replacing `old` if given. None while the window has no area
    /// (minimized).
    pub fn new(
        ctx: &GpuContext,
        surface: &Surface,
        want: vk::Extent2D,
        mode: PresentMode,
        old: Option<&Swapchain>,
    ) -> GpuResult<Option<Self>> {
        let (pd, s) = (ctx.shared.physical, surface.raw);
        let caps = unsafe { surface.loader.get_physical_device_surface_capabilities(pd, s) }
            .vk("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")?;
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: want
                    .width
                    .clamp(caps.min_image_extent.width, caps.max_image_extent.width),
                height: want
                    .height
                    .clamp(caps.min_image_extent.height, caps.max_image_extent.height),
            }
        };
        if extent.width == 0 || extent.height == 0 {
            return Ok(None);
        }
        let formats = unsafe { surface.loader.get_physical_device_surface_formats(pd, s) }
            .vk("vkGetPhysicalDeviceSurfaceFormatsKHR")?;
        let format = FORMATS
            .iter()
            .find_map(|f| {
                formats
                    .iter()
                    .find(|sf| sf.format == *f && sf.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR)
            })
            .copied()
            .ok_or_else(|| {
                GpuError::Invalid(format!(
                    "the window offers no 8-bit RGBA/BGRA sRGB-nonlinear format (it offers {:?})",
                    formats.iter().map(|f| f.format).collect::<Vec<_>>()
                ))
            })?;
        let modes = unsafe { surface.loader.get_physical_device_surface_present_modes(pd, s) }
            .vk("vkGetPhysicalDeviceSurfacePresentModesKHR")?;
        let present_mode = match mode {
            PresentMode::Mailbox if modes.contains(&vk::PresentModeKHR::MAILBOX) => vk::PresentModeKHR::MAILBOX,
            _ => vk::PresentModeKHR::FIFO,
        };
        let usage = vk::ImageUsageFlags::COLOR_ATTACHMENT
            | vk::ImageUsageFlags::TRANSFER_DST
            | vk::ImageUsageFlags::TRANSFER_SRC;
        if !caps.supported_usage_flags.contains(usage) {
            return Err(GpuError::Invalid(format!(
                "the window's images support {:?}; presenting needs {usage:?}",
                caps.supported_usage_flags
            )));
        }
        let mut count = caps.min_image_count + 1;
        if caps.max_image_count > 0 {
            count = count.min(caps.max_image_count);
        }
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(s)
            .min_image_count(count)
            .image_format(format.format)
            .image_color_space(format.color_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(vk::CompositeAlphaFlagsKHR::OPAQUE)
            .present_mode(present_mode)
            .clipped(true)
            .old_swapchain(old.map_or(vk::SwapchainKHR::null(), |o| o.raw));
        let inst = &ctx.shared.instance;
        let loader = khr::swapchain::Device::new(&inst.raw, ctx.device());
        let raw = unsafe { loader.create_swapchain(&info, None) }.vk("vkCreateSwapchainKHR")?;
        let mut sc = Self {
            loader,
            raw,
            images: Vec::new(),
            rendered: Vec::new(),
            present_mode,
            shared: ctx.shared.clone(),
        };
        let dev = ctx.device();
        for image in unsafe { sc.loader.get_swapchain_images(raw) }.vk("vkGetSwapchainImagesKHR")? {
            let view_info = vk::ImageViewCreateInfo::default()
                .image(image)
                .view_type(vk::ImageViewType::TYPE_2D)
                .format(format.format)
                .subresource_range(
                    vk::ImageSubresourceRange::default()
                        .aspect_mask(vk::ImageAspectFlags::COLOR)
                        .level_count(1)
                        .layer_count(1),
                );
            let view = unsafe { dev.create_image_view(&view_info, None) }.vk("vkCreateImageView")?;
            sc.images.push(RawImage {
                image,
                view,
                format: format.format,
                extent,
            });
            let sem =
                unsafe { dev.create_semaphore(&vk::SemaphoreCreateInfo::default(), None) }.vk("vkCreateSemaphore")?;
            sc.rendered.push(sem);
        }
        Ok(Some(sc))
    }

    pub fn extent(&self) -> vk::Extent2D {
        self.images[0].extent
    }
    pub fn format(&self) -> vk::Format {
        self.images[0].format
    }
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        // Presents may still read the images: the caller waits for the queue first
        // (FramesInFlight::idle), which covers them on every implementation we target.
        let dev = &self.shared.raw;
        unsafe {
            for i in &self.images {
                dev.destroy_image_view(i.view, None);
            }
            for &s in &self.rendered {
                dev.destroy_semaphore(s, None);
            }
            self.loader.destroy_swapchain(self.raw, None);
        }
    }
}

struct Slot {
    cmd: vk::CommandBuffer,
    acquired: vk::Semaphore,
    fence: vk::Fence,
    /// The work the slot last submitted, released once its fence has signaled.
    pending: Option<Recorded<'static>>,
}

/// What [`FramesInFlight::begin`] returns: the slot, the swapchain image to draw, and the
/// command buffer (recording) to record the frame into.
pub struct Acquired {
    pub slot: usize,
    pub image: u32,
    pub cmd: vk::CommandBuffer,
    /// The GPU spans of the frame this slot ran before (completed now).
    pub previous: Vec<super::Timing>,
}

/// N frames in flight: the CPU prepares frame k + N − 1 while the GPU runs frame k; a slot
/// is reused only once its fence says its frame has completed, so no wait is on a full queue.
pub struct FramesInFlight {
    slots: Vec<Slot>,
    next: usize,
    shared: Arc<DeviceShared>,
    pool: vk::CommandPool,
}

/// What presenting a frame found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Presented {
    Ok,
    /// The swapchain no longer matches the window: recreate it.
    Stale,
}

impl FramesInFlight {
    pub fn new(ctx: &GpuContext, n: usize) -> GpuResult<Self> {
        let dev = ctx.device();
        let mut slots = Vec::new();
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(ctx.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(n as u32);
        let cmds = unsafe { dev.allocate_command_buffers(&alloc) }.vk("vkAllocateCommandBuffers")?;
        for cmd in cmds {
            let acquired =
                unsafe { dev.create_semaphore(&vk::SemaphoreCreateInfo::default(), None) }.vk("vkCreateSemaphore")?;
            let fence = unsafe {
                dev.create_fence(
                    &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                    None,
                )
            }
            .vk("vkCreateFence")?;
            slots.push(Slot {
                cmd,
                acquired,
                fence,
                pending: None,
            });
        }
        Ok(Self {
            slots,
            next: 0,
            shared: ctx.shared.clone(),
            pool: ctx.pool,
        })
    }

    /// Waits for the next slot's previous frame (releasing what it kept), acquires a
    /// swapchain image and begins the slot's command buffer. None: the swapchain is stale.
    pub fn begin(&mut self, swapchain: &Swapchain) -> GpuResult<Option<Acquired>> {
        let dev = &self.shared.raw;
        let i = self.next;
        let slot = &mut self.slots[i];
        wait_fence(dev, slot.fence)?;
        let previous = match slot.pending.take() {
            // SAFETY: the fence of the submission that executed it has signaled.
            Some(r) => unsafe { r.completed() }?.timings,
            None => Vec::new(),
        };
        let image = match unsafe {
            swapchain.loader.acquire_next_image(
                swapchain.raw,
                FENCE_TIMEOUT_S * 1_000_000_000,
                slot.acquired,
                vk::Fence::null(),
            )
        } {
            Ok((index, false)) => index,
            // Suboptimal: the semaphore is signaled; draw this one, recreate after.
            Ok((index, true)) => index,
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => return Ok(None),
            Err(vk::Result::TIMEOUT | vk::Result::NOT_READY) => return Err(GpuError::Timeout(FENCE_TIMEOUT_S)),
            Err(result) => {
                return Err(GpuError::Vk {
                    call: "vkAcquireNextImageKHR",
                    result,
                });
            }
        };
        unsafe {
            dev.reset_fences(&[slot.fence]).vk("vkResetFences")?;
            dev.reset_command_buffer(slot.cmd, vk::CommandBufferResetFlags::empty())
                .vk("vkResetCommandBuffer")?;
            dev.begin_command_buffer(
                slot.cmd,
                &vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
            .vk("vkBeginCommandBuffer")?;
        }
        Ok(Some(Acquired {
            slot: i,
            image,
            cmd: slot.cmd,
            previous,
        }))
    }

    /// Declares the acquired image to `f`: undefined contents, ready once the acquire
    /// semaphore is (the submit waits for it at the color-output and transfer stages).
    pub fn import(f: &mut Frame<'_>, image: &RawImage) {
        f.import_image(
            image.image,
            vk::ImageAspectFlags::COLOR,
            1,
            vk::ImageLayout::UNDEFINED,
            super::Scope::new(WAIT_STAGES, vk::AccessFlags2::NONE),
        );
    }

    /// Moves the image to PRESENT_SRC, finishes `f`, submits it and presents.
    ///
    /// # Safety
    /// Everything `f` borrowed must live until this slot is begun again or
    /// [`FramesInFlight::idle`] returns.
    pub unsafe fn submit(
        &mut self,
        ctx: &GpuContext,
        swapchain: &Swapchain,
        acquired: Acquired,
        mut f: Frame<'_>,
    ) -> GpuResult<Presented> {
        let img = swapchain.images[acquired.image as usize];
        f.hand_over_image(
            img.image,
            vk::ImageAspectFlags::COLOR,
            1,
            vk::ImageLayout::PRESENT_SRC_KHR,
            super::Scope::new(vk::PipelineStageFlags2::ALL_COMMANDS, vk::AccessFlags2::NONE),
        );
        let recorded = f.finish()?;
        self.next = (acquired.slot + 1) % self.slots.len();
        let slot = &mut self.slots[acquired.slot];
        let dev = ctx.device();
        unsafe { dev.end_command_buffer(slot.cmd) }.vk("vkEndCommandBuffer")?;
        let waits = [vk::SemaphoreSubmitInfo::default()
            .semaphore(slot.acquired)
            .stage_mask(WAIT_STAGES)];
        let rendered = swapchain.rendered[acquired.image as usize];
        let signals = [vk::SemaphoreSubmitInfo::default()
            .semaphore(rendered)
            .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
        let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(slot.cmd)];
        let submit = vk::SubmitInfo2::default()
            .wait_semaphore_infos(&waits)
            .command_buffer_infos(&cmds)
            .signal_semaphore_infos(&signals);
        unsafe { dev.queue_submit2(ctx.queue, &[submit], slot.fence) }.vk("vkQueueSubmit2")?;
        ctx.submissions.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        // SAFETY: the caller keeps the frame's borrows alive until the slot's fence.
        slot.pending = Some(unsafe { recorded.detach() });
        let sems = [rendered];
        let chains = [swapchain.raw];
        let indices = [acquired.image];
        let present = vk::PresentInfoKHR::default()
            .wait_semaphores(&sems)
            .swapchains(&chains)
            .image_indices(&indices);
        match unsafe { swapchain.loader.queue_present(ctx.queue, &present) } {
            Ok(false) => Ok(Presented::Ok),
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(Presented::Stale),
            Err(result) => Err(GpuError::Vk {
                call: "vkQueuePresentKHR",
                result,
            }),
        }
    }

    /// Waits for every submitted frame and releases what they kept (before a swapchain is
    /// recreated or anything a frame borrowed is dropped).
    pub fn idle(&mut self) -> GpuResult<()> {
        let dev = &self.shared.raw;
        for slot in &mut self.slots {
            wait_fence(dev, slot.fence)?;
            if let Some(r) = slot.pending.take() {
                // SAFETY: its fence has signaled.
                unsafe { r.completed() }?;
            }
        }
        // The presents' semaphore waits: the queue going idle covers them.
        self.shared.wait_idle();
        Ok(())
    }
}

/// The stages a frame's first use of an acquired image waits in.
const WAIT_STAGES: vk::PipelineStageFlags2 = vk::PipelineStageFlags2::from_raw(
    vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT.as_raw() | vk::PipelineStageFlags2::ALL_TRANSFER.as_raw(),
);

fn wait_fence(dev: &ash::Device, fence: vk::Fence) -> GpuResult<()> {
    match unsafe { dev.wait_for_fences(&[fence], true, FENCE_TIMEOUT_S * 1_000_000_000) } {
        Ok(()) => Ok(()),
        Err(vk::Result::TIMEOUT) => Err(GpuError::Timeout(FENCE_TIMEOUT_S)),
        Err(result) => Err(GpuError::Vk {
            call: "vkWaitForFences",
            result,
        }),
    }
}

impl Drop for FramesInFlight {
    fn drop(&mut self) {
        let _ = self.idle();
        let dev = &self.shared.raw;
        unsafe {
            let cmds: Vec<_> = self.slots.iter().map(|s| s.cmd).collect();
            dev.free_command_buffers(self.pool, &cmds);
            for s in &self.slots {
                dev.destroy_semaphore(s.acquired, None);
                dev.destroy_fence(s.fence, None);
            }
        }
    }
}
