//! The GPU context: instance + device + one queue + allocator + command pool.
//! Created by us, or adopted from a host engine's handles (for the C ABI).

use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::device::{self, DeviceInfo, DeviceSelector, Feature, REQUIRED_FEATURES};
use super::error::{GpuError, GpuResult, VkContext};
use super::instance::{Instance, InstanceOptions, ValidationLog};

/// How a context is created.
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    pub instance: InstanceOptions,
    pub device: DeviceSelector,
    /// Always use the staging path for uploads/readbacks, even where device memory is
    /// host-visible (it is on lavapipe); real GPUs need that path, so it is tested here.
    pub force_staging: bool,
    /// Enable VK_KHR_swapchain, to present to a window (the instance then needs the
    /// window's surface extensions in `instance.extensions`).
    pub swapchain: bool,
}

/// The part of a context every resource keeps alive: resources free themselves on drop
/// through it, and the device is destroyed only when the last of them is gone.
pub struct DeviceShared {
    pub instance: Arc<Instance>,
    pub raw: ash::Device,
    pub physical: vk::PhysicalDevice,
    pub info: DeviceInfo,
    /// Shared with renderers outside vastworld that allocate from it (the viewer's overlay);
    /// they must be gone before the device is (checked at drop).
    allocator: ManuallyDrop<Arc<Mutex<Allocator>>>,
    /// False when adopted: the host destroys its device.
    owned: bool,
    /// The queue the library submits to; an adopted device waits only for it, never for the
    /// whole device (the host's other queues are not ours to synchronize).
    queue: vk::Queue,
}

impl DeviceShared {
    pub(crate) fn allocator(&self) -> MutexGuard<'_, Allocator> {
        self.allocator.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The allocator, for a renderer outside vastworld that allocates device memory through
    /// it. Drop every clone before the last resource of the context.
    pub fn shared_allocator(&self) -> Arc<Mutex<Allocator>> {
        Arc::clone(&self.allocator)
    }

    /// Waits until the library's work is done: the whole device when it is ours, only our
    /// queue when it is a host's.
    pub(crate) fn wait_idle(&self) {
        unsafe {
            let _ = if self.owned {
                self.raw.device_wait_idle()
            } else {
                self.raw.queue_wait_idle(self.queue)
            };
        }
    }
}

impl Drop for DeviceShared {
    fn drop(&mut self) {
        self.wait_idle();
        unsafe {
            // The allocator frees its memory blocks, so it must go before the device. A
            // clone still held elsewhere would outlive the device: leak it rather than free
            // blocks of a destroyed device later.
            let a = ManuallyDrop::take(&mut self.allocator);
            if let Err(a) = Arc::try_unwrap(a) {
                eprintln!("vastworld: the device's allocator is still shared at teardown; leaking it");
                std::mem::forget(a);
            }
            if self.owned {
                self.raw.destroy_device(None);
            }
        }
    }
}

/// What a host engine hands over when vastworld runs inside it.
pub struct AdoptedHandles {
    pub entry: ash::Entry,
    pub instance: vk::Instance,
    pub physical_device: vk::PhysicalDevice,
    pub device: vk::Device,
    pub queue_family: u32,
    pub queue: vk::Queue,
    /// Attach our debug messenger (the host enabled VK_EXT_debug_utils + validation).
    pub attach_messenger: bool,
    /// Which of [`OPTIONAL_FEATURES`](super::device::OPTIONAL_FEATURES) the host enabled.
    pub optional_features: Vec<Feature>,
}

/// A Vulkan context. Cheap to share by reference; resources hold an `Arc<DeviceShared>`.
pub struct GpuContext {
    pub shared: Arc<DeviceShared>,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pub(crate) pool: vk::CommandPool,
    pub force_staging: bool,
    /// Uploads/readbacks that went through a staging buffer (diagnostics and tests).
    pub staging_transfers: std::sync::atomic::AtomicU64,
    /// Queue submissions made so far (tests count a frame's).
    pub submissions: std::sync::atomic::AtomicU64,
}

impl GpuContext {
    /// Creates instance and device as `opts` says.
    pub fn new(opts: &ContextOptions) -> GpuResult<Self> {
        let instance = Instance::new(&opts.instance)?;
        let devices = device::enumerate(&instance.raw, REQUIRED_FEATURES)?;
        let info = device::select(&devices, &opts.device)?;
        let (raw, queue, family) = device::create_device_with(&instance.raw, &info, REQUIRED_FEATURES, opts.swapchain)?;
        Self::finish(instance, raw, info, queue, family, true, opts.force_staging)
    }

    /// Wraps a host engine's instance, device and queue. Nothing adopted is destroyed by us.
    ///
    /// # Safety
    /// The handles must be valid, belong together, and outlive the context and everything
    /// created from it. The device must have been created with API version ≥ 1.3 and every
    /// feature in [`REQUIRED_FEATURES`] enabled (Vulkan gives no way to check this from
    /// the handles; the features the physical device *supports* are checked).
    pub unsafe fn adopt(h: AdoptedHandles, force_staging: bool) -> GpuResult<Self> {
        let inst = unsafe { ash::Instance::load(h.entry.static_fn(), h.instance) };
        let instance = unsafe { Instance::adopt(h.entry, inst, h.attach_messenger)? };
        let index = unsafe { instance.raw.enumerate_physical_devices() }
            .vk("vkEnumeratePhysicalDevices")?
            .iter()
            .position(|&p| p == h.physical_device)
            .ok_or_else(|| GpuError::Invalid("adopted physical device is not one of the instance's".into()))?;
        let mut info = device::describe(&instance.raw, h.physical_device, index, REQUIRED_FEATURES);
        device::check_usable(&info)?;
        // The host's queue family, not the first one that would do: checked, and its
        // timestamp bits used.
        let families = unsafe {
            instance
                .raw
                .get_physical_device_queue_family_properties(h.physical_device)
        };
        let want = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
        match families.get(h.queue_family as usize) {
            Some(f) if f.queue_flags.contains(want) => {
                info.queue_family = Some(h.queue_family);
                info.timestamp_valid_bits = f.timestamp_valid_bits;
            }
            _ => {
                return Err(GpuError::Invalid(format!(
                    "adopted queue family {} of {}: not one with graphics and compute",
                    h.queue_family,
                    families.len()
                )));
            }
        }
        info.optional.retain(|f| h.optional_features.contains(f));
        let raw = unsafe { ash::Device::load(instance.raw.fp_v1_0(), h.device) };
        Self::finish(instance, raw, info, h.queue, h.queue_family, false, force_staging)
    }

    fn finish(
        instance: Arc<Instance>,
        raw: ash::Device,
        info: DeviceInfo,
        queue: vk::Queue,
        queue_family: u32,
        owned: bool,
        force_staging: bool,
    ) -> GpuResult<Self> {
        let destroy_owned = |raw: &ash::Device| {
            if owned {
                unsafe { raw.destroy_device(None) };
            }
        };
        let allocator = match Allocator::new(&AllocatorCreateDesc {
            instance: instance.raw.clone(),
            device: raw.clone(),
            physical_device: info.raw,
            debug_settings: Default::default(),
            buffer_device_address: true,
            allocation_sizes: Default::default(),
        }) {
            Ok(a) => a,
            Err(source) => {
                destroy_owned(&raw);
                return Err(GpuError::Alloc {
                    name: "allocator".into(),
                    size: 0,
                    source,
                });
            }
        };
        let shared = Arc::new(DeviceShared {
            instance,
            physical: info.raw,
            info,
            raw,
            allocator: ManuallyDrop::new(Arc::new(Mutex::new(allocator))),
            owned,
            queue,
        });
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER | vk::CommandPoolCreateFlags::TRANSIENT);
        let pool = unsafe { shared.raw.create_command_pool(&pool_info, None) }.vk("vkCreateCommandPool")?;
        Ok(Self {
            shared,
            queue,
            queue_family,
            pool,
            force_staging,
            staging_transfers: Default::default(),
            submissions: Default::default(),
        })
    }

    /// The context's command pool (externally synchronized: one thread records at a time),
    /// for a renderer outside vastworld that records its own uploads.
    pub fn command_pool(&self) -> vk::CommandPool {
        self.pool
    }
    pub fn device(&self) -> &ash::Device {
        &self.shared.raw
    }
    pub fn info(&self) -> &DeviceInfo {
        &self.shared.info
    }
    pub fn limits(&self) -> &vk::PhysicalDeviceLimits {
        &self.shared.info.limits
    }
    /// Validation messages collected so far (empty log when validation is off).
    pub fn validation_log(&self) -> Arc<ValidationLog> {
        self.shared.instance.log.clone()
    }
    /// True when `f` is enabled on this device.
    pub fn has_feature(&self, f: Feature) -> bool {
        REQUIRED_FEATURES.contains(&f) || self.info().optional.contains(&f)
    }

    /// An error naming `f` when the device does not have it (for passes with extra needs).
    pub fn require(&self, f: Feature) -> GpuResult<()> {
        if self.has_feature(f) {
            Ok(())
        } else {
            Err(GpuError::MissingFeature {
                device: self.info().name.clone(),
                feature: f.name().into(),
            })
        }
    }
}

impl Drop for GpuContext {
    fn drop(&mut self) {
        self.shared.wait_idle();
        unsafe { self.shared.raw.destroy_command_pool(self.pool, None) };
    }
}
