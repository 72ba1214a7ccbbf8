//! Contexts: created by the library, or adopted from a host engine.

use std::ffi::{CString, c_char};
use std::sync::Arc;

use ash::vk;

use super::{Fail, VwStatus, call, desc, give, invalid, non_null};
use crate::gpu::{AdoptedHandles, ContextOptions, DeviceSelector, Feature, GpuContext, InstanceOptions};
use crate::passes::dag_raycast::DagRaycastPass;

/// What scenes and frames share: the context and the ray caster's pipelines.
pub(crate) struct Shared {
    pub ctx: GpuContext,
    pub raycast: DagRaycastPass,
    /// Resolves frames into host images (vw_frame_record_images).
    pub resolve: crate::passes::dag_raycast::gpu_resolve::ResolvePass,
    /// Frames recorded and not reported complete, and how many may be (set at creation).
    in_flight: std::sync::atomic::AtomicU32,
    max_in_flight: u32,
    name: CString,
    /// Held by every call that submits: the context's one command pool and queue are used
    /// by one thread at a time, whichever threads the host calls from.
    lock: std::sync::Mutex<()>,
}

impl Shared {
    pub fn serial(&self) -> std::sync::MutexGuard<'_, ()> {
        self.lock.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// One more frame in flight, or an error when the context's count is reached.
    pub fn begin_frame(self: &Arc<Self>) -> Result<InFlight, Fail> {
        use std::sync::atomic::Ordering;
        self.in_flight
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < self.max_in_flight).then_some(n + 1)
            })
            .map_err(|n| {
                invalid(format!(
                    "{n} frame(s) in flight, as many as the context was created for (frames_in_flight); \
                     report one complete first"
                ))
            })?;
        Ok(InFlight(self.clone()))
    }
}

/// A frame in flight: counted until dropped (when the host reports it complete).
pub(crate) struct InFlight(Arc<Shared>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, std::sync::atomic::Ordering::AcqRel);
    }
}

/// `frames_in_flight` of a description: 0 is the default, 2.
fn frames_in_flight(n: u32) -> Result<u32, Fail> {
    match n {
        0 => Ok(2),
        1..=64 => Ok(n),
        _ => Err(invalid(format!("frames_in_flight {n}: 1..=64 (0: 2)"))),
    }
}

/// An opaque context handle.
pub struct VwContext(pub(crate) Arc<Shared>);

/// `vw_context_create`'s description.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwContextDesc {
    pub struct_size: u32,
    /// "auto" (or NULL): discrete, integrated, virtual, then CPU; a device index, or part
    /// of the device name (case-insensitive).
    pub device: *const c_char,
    /// The Khronos validation layer with synchronization validation.
    pub validation: u32,
    /// Every upload and readback through a staging buffer.
    pub force_staging: u32,
    /// How many frames may be recorded and not yet reported complete at once (0: 2).
    pub frames_in_flight: u32,
}

/// `vw_context_adopt`'s description: a host engine's handles. The device must have been
/// created with Vulkan 1.3 and the features vastworld needs (see the header).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwAdoptDesc {
    pub struct_size: u32,
    /// The host's loader entry; NULL: the system's libvulkan.so.1.
    pub get_instance_proc_addr: Option<vk::PFN_vkGetInstanceProcAddr>,
    pub instance: vk::Instance,
    pub physical_device: vk::PhysicalDevice,
    pub device: vk::Device,
    pub queue_family: u32,
    pub queue: vk::Queue,
    /// Count validation messages (the host enabled VK_EXT_debug_utils and the layer).
    pub attach_messenger: u32,
    /// `VW_FEATURE_*` bits of the optional features the host enabled.
    pub optional_features: u32,
    pub force_staging: u32,
    /// How many frames may be recorded and not yet reported complete at once (0: 2).
    pub frames_in_flight: u32,
}

/// Optional feature bits of [`VwAdoptDesc::optional_features`].
pub const VW_FEATURE_GEOMETRY_SHADER: u32 = 1;
pub const VW_FEATURE_VERTEX_STORES_AND_ATOMICS: u32 = 2;

fn finish(ctx: GpuContext, max_in_flight: u32) -> Result<VwContext, Fail> {
    let raycast = DagRaycastPass::new(&ctx)?;
    let resolve = crate::passes::dag_raycast::gpu_resolve::ResolvePass::new(&ctx)?;
    let name = CString::new(ctx.info().name.replace('\0', " ")).unwrap_or_default();
    Ok(VwContext(Arc::new(Shared {
        ctx,
        raycast,
        resolve,
        in_flight: Default::default(),
        max_in_flight,
        name,
        lock: Default::default(),
    })))
}

/// Creates a context on a device of this machine.
///
/// # Safety
/// `desc` points to a filled `VwContextDesc`; `out` to a writable handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_context_create(d: *const VwContextDesc, out: *mut *mut VwContext) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let d = unsafe { desc(d, "VwContextDesc")? };
        let max_in_flight = frames_in_flight(d.frames_in_flight)?;
        let device = if d.device.is_null() {
            "auto"
        } else {
            unsafe { super::string(d.device, "VwContextDesc.device")? }
        };
        let ctx = GpuContext::new(&ContextOptions {
            instance: InstanceOptions {
                validation: d.validation != 0,
                sync_validation: d.validation != 0,
                ..Default::default()
            },
            device: device.parse::<DeviceSelector>().unwrap_or_default(),
            force_staging: d.force_staging != 0,
            ..Default::default()
        })?;
        unsafe { give(out, finish(ctx, max_in_flight)?) }
    })
}

/// Wraps a host engine's instance, device and queue; the host keeps them and destroys
/// them after the context (and everything made from it) is gone.
///
/// # Safety
/// The handles are valid and belong together, the device was created as the header says,
/// and the host synchronizes its own use of the queue with the library's calls.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_context_adopt(d: *const VwAdoptDesc, out: *mut *mut VwContext) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let d = unsafe { desc(d, "VwAdoptDesc")? };
        let max_in_flight = frames_in_flight(d.frames_in_flight)?;
        if d.instance == vk::Instance::null()
            || d.physical_device == vk::PhysicalDevice::null()
            || d.device == vk::Device::null()
            || d.queue == vk::Queue::null()
        {
            return Err(invalid(
                "VwAdoptDesc: instance, physical_device, device and queue must all be set",
            ));
        }
        if d.optional_features & !(VW_FEATURE_GEOMETRY_SHADER | VW_FEATURE_VERTEX_STORES_AND_ATOMICS) != 0 {
            return Err(invalid(format!(
                "VwAdoptDesc.optional_features {:#x}: unknown bits",
                d.optional_features
            )));
        }
        let entry = match d.get_instance_proc_addr {
            Some(f) => unsafe {
                ash::Entry::from_static_fn(ash::StaticFn {
                    get_instance_proc_addr: f,
                })
            },
            None => unsafe { ash::Entry::load() }
                .map_err(|e| Fail(VwStatus::Gpu, format!("cannot load libvulkan.so.1: {e}")))?,
        };
        let mut optional = Vec::new();
        if d.optional_features & VW_FEATURE_GEOMETRY_SHADER != 0 {
            optional.push(Feature::GeometryShader);
        }
        if d.optional_features & VW_FEATURE_VERTEX_STORES_AND_ATOMICS != 0 {
            optional.push(Feature::VertexPipelineStoresAndAtomics);
        }
        let ctx = unsafe {
            GpuContext::adopt(
                AdoptedHandles {
                    entry,
                    instance: d.instance,
                    physical_device: d.physical_device,
                    device: d.device,
                    queue_family: d.queue_family,
                    queue: d.queue,
                    attach_messenger: d.attach_messenger != 0,
                    optional_features: optional,
                },
                d.force_staging != 0,
            )
        }?;
        unsafe { give(out, finish(ctx, max_in_flight)?) }
    })
}

/// The device's name ("" for NULL). Valid while the context lives.
///
/// # Safety
/// `ctx` is NULL or a live context.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_context_device_name(ctx: *const VwContext) -> *const c_char {
    match unsafe { ctx.as_ref() } {
        Some(c) => c.0.name.as_ptr(),
        None => c"".as_ptr(),
    }
}

/// Validation-layer warnings and errors seen so far (0 without validation; with an adopted
/// instance's messenger, the host's own messages count too).
///
/// # Safety
/// `ctx` is NULL or a live context.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_context_validation_messages(ctx: *const VwContext) -> u32 {
    unsafe { ctx.as_ref() }.map_or(0, |c| c.0.ctx.validation_log().count() as u32)
}

/// Destroys a context handle (NULL: nothing). Scenes and frames made from it stay usable
/// until they are destroyed too.
///
/// # Safety
/// `ctx` is NULL or a live context, not used again.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_context_destroy(ctx: *mut VwContext) {
    unsafe { super::destroy(ctx) }
}

/// The shared state behind a context handle.
pub(crate) unsafe fn shared(ctx: *const VwContext) -> Result<Arc<Shared>, Fail> {
    Ok(unsafe { non_null(ctx, "the context")? }.0.clone())
}
