//! Physical device listing and selection, feature checks, logical device with one queue.

use std::ffi::CStr;

use ash::vk;

use super::error::{GpuError, GpuResult, VkContext};
use super::instance::API_VERSION;

/// Which device to use: `--device NAME|INDEX`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum DeviceSelector {
    /// Prefer discrete, then integrated, then virtual, then CPU (lavapipe).
    #[default]
    Auto,
    Index(usize),
    /// Case-insensitive substring of the device name.
    Name(String),
}

impl std::str::FromStr for DeviceSelector {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(if s.eq_ignore_ascii_case("auto") || s.is_empty() {
            Self::Auto
        } else if let Ok(i) = s.parse::<usize>() {
            Self::Index(i)
        } else {
            Self::Name(s.to_string())
        })
    }
}

/// What a user needs to know about a device (`vastworld devices`).
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub index: usize,
    pub raw: vk::PhysicalDevice,
    pub name: String,
    pub device_type: vk::PhysicalDeviceType,
    pub driver_name: String,
    pub driver_info: String,
    pub driver_id: vk::DriverId,
    pub api_version: u32,
    pub limits: vk::PhysicalDeviceLimits,
    pub subgroup_size: u32,
    /// Subgroup operations supported in compute shaders (0 when the stage has none).
    pub subgroup_compute_ops: vk::SubgroupFeatureFlags,
    pub max_memory_allocation_size: u64,
    /// Index of a queue family with graphics + compute (+ transfer, implied), if any.
    pub queue_family: Option<u32>,
    pub timestamp_valid_bits: u32,
    /// Required features this device lacks (empty = usable).
    pub missing: Vec<Feature>,
    /// Optional features this device has (enabled on the logical device).
    pub optional: Vec<Feature>,
    /// Size of the largest device-local memory heap.
    pub device_local_bytes: u64,
}

impl DeviceInfo {
    /// Whether the driver is lavapipe (llvmpipe), whose shaders end every loop of an invocation
    /// once the iterations of all its loops total [`crate::gpu::LAVAPIPE_LOOP_LIMIT`].
    pub fn has_loop_limit(&self) -> bool {
        self.driver_id == vk::DriverId::MESA_LLVMPIPE
    }

    pub fn type_name(&self) -> &'static str {
        match self.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
            vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
            vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
            vk::PhysicalDeviceType::CPU => "CPU",
            _ => "other",
        }
    }
    pub fn api_string(&self) -> String {
        let v = self.api_version;
        format!(
            "{}.{}.{}",
            vk::api_version_major(v),
            vk::api_version_minor(v),
            vk::api_version_patch(v)
        )
    }
    fn preference(&self) -> u32 {
        match self.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => 4,
            vk::PhysicalDeviceType::INTEGRATED_GPU => 3,
            vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
            vk::PhysicalDeviceType::CPU => 1,
            _ => 0,
        }
    }
    pub fn usable(&self) -> bool {
        self.missing.is_empty() && self.queue_family.is_some() && self.api_version >= API_VERSION
    }
}

/// A device feature some pass needs. Checked at device creation; a missing one is an error
/// naming it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Feature {
    Synchronization2,
    DynamicRendering,
    BufferDeviceAddress,
    TimelineSemaphore,
    ShaderInt64,
    ShaderBufferInt64Atomics,
    VulkanMemoryModel,
    ScalarBlockLayout,
    HostQueryReset,
    FragmentStoresAndAtomics,
    VertexPipelineStoresAndAtomics,
    GeometryShader,
}

/// What every context enables: the backend's own needs and those of the passes.
pub const REQUIRED_FEATURES: &[Feature] = &[
    Feature::Synchronization2,
    Feature::DynamicRendering,
    Feature::BufferDeviceAddress,
    Feature::TimelineSemaphore,
    Feature::ShaderInt64,
    Feature::ShaderBufferInt64Atomics,
    Feature::ScalarBlockLayout,
    Feature::HostQueryReset,
    Feature::FragmentStoresAndAtomics,
];

/// Enabled when the device has them; a pass that needs one checks
/// [`GpuContext::require`](super::GpuContext::require).
pub const OPTIONAL_FEATURES: &[Feature] = &[
    Feature::GeometryShader, // gl_PrimitiveID in fragment shaders
    Feature::VertexPipelineStoresAndAtomics,
];

impl Feature {
    pub fn name(self) -> &'static str {
        match self {
            Self::Synchronization2 => "synchronization2 (Vulkan 1.3)",
            Self::DynamicRendering => "dynamicRendering (Vulkan 1.3)",
            Self::BufferDeviceAddress => "bufferDeviceAddress (Vulkan 1.2)",
            Self::TimelineSemaphore => "timelineSemaphore (Vulkan 1.2)",
            Self::ShaderInt64 => "shaderInt64 (Vulkan 1.0)",
            Self::ShaderBufferInt64Atomics => "shaderBufferInt64Atomics (Vulkan 1.2)",
            Self::VulkanMemoryModel => "vulkanMemoryModel (Vulkan 1.2)",
            Self::ScalarBlockLayout => "scalarBlockLayout (Vulkan 1.2)",
            Self::HostQueryReset => "hostQueryReset (Vulkan 1.2)",
            Self::FragmentStoresAndAtomics => "fragmentStoresAndAtomics (Vulkan 1.0)",
            Self::VertexPipelineStoresAndAtomics => "vertexPipelineStoresAndAtomics (Vulkan 1.0)",
            Self::GeometryShader => "geometryShader (Vulkan 1.0)",
        }
    }
}

/// The feature structs of Vulkan 1.0/1.2/1.3, queried or to be enabled.
#[derive(Default, Clone, Copy)]
pub(crate) struct FeatureSet {
    pub v10: vk::PhysicalDeviceFeatures,
    pub v12: vk::PhysicalDeviceVulkan12Features<'static>,
    pub v13: vk::PhysicalDeviceVulkan13Features<'static>,
}

// SAFETY: the p_next pointers are always null outside of the short query/create calls.
unsafe impl Send for FeatureSet {}
unsafe impl Sync for FeatureSet {}

impl FeatureSet {
    fn query(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Self {
        let mut v12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut v13 = vk::PhysicalDeviceVulkan13Features::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default()
            .push_next(&mut v12)
            .push_next(&mut v13);
        unsafe { instance.get_physical_device_features2(pd, &mut f2) };
        let v10 = f2.features;
        v12.p_next = std::ptr::null_mut();
        v13.p_next = std::ptr::null_mut();
        Self { v10, v12, v13 }
    }

    fn flag(&mut self, f: Feature) -> &mut vk::Bool32 {
        match f {
            Feature::Synchronization2 => &mut self.v13.synchronization2,
            Feature::DynamicRendering => &mut self.v13.dynamic_rendering,
            Feature::BufferDeviceAddress => &mut self.v12.buffer_device_address,
            Feature::TimelineSemaphore => &mut self.v12.timeline_semaphore,
            Feature::ShaderInt64 => &mut self.v10.shader_int64,
            Feature::ShaderBufferInt64Atomics => &mut self.v12.shader_buffer_int64_atomics,
            Feature::VulkanMemoryModel => &mut self.v12.vulkan_memory_model,
            Feature::ScalarBlockLayout => &mut self.v12.scalar_block_layout,
            Feature::HostQueryReset => &mut self.v12.host_query_reset,
            Feature::FragmentStoresAndAtomics => &mut self.v10.fragment_stores_and_atomics,
            Feature::VertexPipelineStoresAndAtomics => &mut self.v10.vertex_pipeline_stores_and_atomics,
            Feature::GeometryShader => &mut self.v10.geometry_shader,
        }
    }

    pub(crate) fn has(&self, f: Feature) -> bool {
        *self.clone().flag(f) == vk::TRUE
    }

    pub(crate) fn enabling(features: &[Feature]) -> Self {
        let mut s = Self::default();
        for &f in features {
            *s.flag(f) = vk::TRUE;
        }
        s
    }
}

fn cstr_field(chars: &[std::ffi::c_char]) -> String {
    // The fixed-size Vulkan string fields are NUL-terminated within their length.
    let bytes: Vec<u8> = chars.iter().take_while(|&&c| c != 0).map(|&c| c as u8).collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Lists every physical device with what matters to vastworld.
pub fn enumerate(instance: &ash::Instance, features: &[Feature]) -> GpuResult<Vec<DeviceInfo>> {
    let pds = unsafe { instance.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    Ok(pds
        .into_iter()
        .enumerate()
        .map(|(index, pd)| describe(instance, pd, index, features))
        .collect())
}

pub(crate) fn describe(
    instance: &ash::Instance,
    pd: vk::PhysicalDevice,
    index: usize,
    features: &[Feature],
) -> DeviceInfo {
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
    let mut maint3 = vk::PhysicalDeviceMaintenance3Properties::default();
    let mut p2 = vk::PhysicalDeviceProperties2::default()
        .push_next(&mut driver)
        .push_next(&mut subgroup)
        .push_next(&mut maint3);
    unsafe { instance.get_physical_device_properties2(pd, &mut p2) };
    let props = p2.properties;
    let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
    let want = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
    let queue_family = families
        .iter()
        .position(|f| f.queue_flags.contains(want) && f.queue_count > 0)
        .map(|i| i as u32);
    let timestamp_valid_bits = queue_family.map_or(0, |q| families[q as usize].timestamp_valid_bits);
    let have = FeatureSet::query(instance, pd);
    let missing = if props.api_version >= API_VERSION {
        features.iter().copied().filter(|&f| !have.has(f)).collect()
    } else {
        Vec::new()
    };
    let optional = OPTIONAL_FEATURES.iter().copied().filter(|&f| have.has(f)).collect();
    let mem = unsafe { instance.get_physical_device_memory_properties(pd) };
    let device_local_bytes = mem.memory_heaps[..mem.memory_heap_count.min(16) as usize]
        .iter()
        .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
        .map(|h| h.size)
        .max()
        .unwrap_or(0);
    DeviceInfo {
        optional,
        device_local_bytes,
        index,
        raw: pd,
        name: cstr_field(&props.device_name),
        device_type: props.device_type,
        driver_name: cstr_field(&driver.driver_name),
        driver_info: cstr_field(&driver.driver_info),
        driver_id: driver.driver_id,
        api_version: props.api_version,
        limits: props.limits,
        subgroup_size: subgroup.subgroup_size,
        subgroup_compute_ops: if subgroup.supported_stages.contains(vk::ShaderStageFlags::COMPUTE) {
            subgroup.supported_operations
        } else {
            vk::SubgroupFeatureFlags::empty()
        },
        max_memory_allocation_size: maint3.max_memory_allocation_size,
        queue_family,
        timestamp_valid_bits,
        missing,
    }
}

/// Picks the device `sel` names, or the most capable usable one for `Auto`.
/// An explicitly named device that cannot be used is an error naming why.
pub fn select(devices: &[DeviceInfo], sel: &DeviceSelector) -> GpuResult<DeviceInfo> {
    if devices.is_empty() {
        return Err(GpuError::NoDevice);
    }
    let available = || {
        devices
            .iter()
            .map(|d| format!("{}: {}", d.index, d.name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let chosen = match sel {
        DeviceSelector::Auto => devices
            .iter()
            .filter(|d| d.usable())
            .max_by_key(|d| (d.preference(), std::cmp::Reverse(d.index)))
            .or_else(|| devices.first()),
        DeviceSelector::Index(i) => devices.get(*i),
        DeviceSelector::Name(n) => {
            let n = n.to_lowercase();
            devices.iter().find(|d| d.name.to_lowercase().contains(&n))
        }
    };
    let d = chosen.ok_or_else(|| GpuError::DeviceNotFound {
        wanted: match sel {
            DeviceSelector::Auto => "any".into(),
            DeviceSelector::Index(i) => i.to_string(),
            DeviceSelector::Name(n) => n.clone(),
        },
        available: available(),
    })?;
    check_usable(d)?;
    Ok(d.clone())
}

pub(crate) fn check_usable(d: &DeviceInfo) -> GpuResult<()> {
    if d.api_version < API_VERSION {
        return Err(GpuError::MissingFeature {
            device: d.name.clone(),
            feature: format!("Vulkan 1.3 (device offers {})", d.api_string()),
        });
    }
    if let Some(f) = d.missing.first() {
        return Err(GpuError::MissingFeature {
            device: d.name.clone(),
            feature: f.name().into(),
        });
    }
    if d.queue_family.is_none() {
        return Err(GpuError::MissingFeature {
            device: d.name.clone(),
            feature: "a queue family with graphics and compute".into(),
        });
    }
    Ok(())
}

/// Creates the logical device with `features` (plus the optional features the device
/// has) and one graphics+compute queue. A host engine that wants vastworld to adopt its
/// device enables at least the same features.
pub fn create_device(
    instance: &ash::Instance,
    info: &DeviceInfo,
    features: &[Feature],
) -> GpuResult<(ash::Device, vk::Queue, u32)> {
    create_device_with(instance, info, features, false)
}

/// [`create_device`], with VK_KHR_swapchain enabled when `swapchain` (an error naming the
/// device when it has none).
pub fn create_device_with(
    instance: &ash::Instance,
    info: &DeviceInfo,
    features: &[Feature],
    swapchain: bool,
) -> GpuResult<(ash::Device, vk::Queue, u32)> {
    check_usable(info)?;
    let mut exts: Vec<*const std::ffi::c_char> = Vec::new();
    if swapchain {
        let name = ash::khr::swapchain::NAME;
        if !extension_names(instance, info.raw)?
            .iter()
            .any(|e| e.as_bytes() == name.to_bytes())
        {
            return Err(GpuError::Invalid(format!(
                "device {} has no {} (it cannot present to a window)",
                info.name,
                name.to_string_lossy()
            )));
        }
        exts.push(name.as_ptr());
    }
    let family = info.queue_family.expect("checked by check_usable");
    let prio = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(family)
        .queue_priorities(&prio)];
    let all: Vec<Feature> = features.iter().chain(&info.optional).copied().collect();
    let mut set = FeatureSet::enabling(&all);
    let mut f2 = vk::PhysicalDeviceFeatures2::default()
        .features(set.v10)
        .push_next(&mut set.v12)
        .push_next(&mut set.v13);
    let create = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queues)
        .enabled_extension_names(&exts)
        .push_next(&mut f2);
    let device = unsafe { instance.create_device(info.raw, &create, None) }.vk("vkCreateDevice")?;
    let queue = unsafe { device.get_device_queue(family, 0) };
    Ok((device, queue, family))
}

/// Names of the device extensions a physical device offers (for diagnostics).
pub fn extension_names(instance: &ash::Instance, pd: vk::PhysicalDevice) -> GpuResult<Vec<String>> {
    let exts =
        unsafe { instance.enumerate_device_extension_properties(pd) }.vk("vkEnumerateDeviceExtensionProperties")?;
    Ok(exts
        .iter()
        .filter_map(|e| e.extension_name_as_c_str().ok().map(CStr::to_string_lossy))
        .map(|s| s.into_owned())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake(index: usize, name: &str, ty: vk::PhysicalDeviceType, missing: Vec<Feature>) -> DeviceInfo {
        DeviceInfo {
            index,
            raw: vk::PhysicalDevice::null(),
            name: name.into(),
            device_type: ty,
            driver_name: String::new(),
            driver_info: String::new(),
            driver_id: vk::DriverId::default(),
            api_version: API_VERSION,
            limits: vk::PhysicalDeviceLimits::default(),
            subgroup_size: 32,
            subgroup_compute_ops: vk::SubgroupFeatureFlags::BASIC
                | vk::SubgroupFeatureFlags::ARITHMETIC
                | vk::SubgroupFeatureFlags::BALLOT,
            max_memory_allocation_size: 1 << 30,
            queue_family: Some(0),
            timestamp_valid_bits: 64,
            missing,
            optional: vec![],
            device_local_bytes: 1 << 30,
        }
    }

    #[test]
    fn auto_prefers_discrete_then_integrated_then_cpu() {
        let cpu = fake(0, "llvmpipe", vk::PhysicalDeviceType::CPU, vec![]);
        let igpu = fake(1, "Intel", vk::PhysicalDeviceType::INTEGRATED_GPU, vec![]);
        let dgpu = fake(2, "NVIDIA", vk::PhysicalDeviceType::DISCRETE_GPU, vec![]);
        let all = vec![cpu.clone(), igpu.clone(), dgpu.clone()];
        assert_eq!(select(&all, &DeviceSelector::Auto).unwrap().name, "NVIDIA");
        assert_eq!(select(&all[..2], &DeviceSelector::Auto).unwrap().name, "Intel");
        assert_eq!(select(&all[..1], &DeviceSelector::Auto).unwrap().name, "llvmpipe");
        // An unusable discrete GPU is skipped by Auto.
        let bad = fake(
            2,
            "Old",
            vk::PhysicalDeviceType::DISCRETE_GPU,
            vec![Feature::Synchronization2],
        );
        assert_eq!(select(&[cpu, bad], &DeviceSelector::Auto).unwrap().name, "llvmpipe");
        assert!(matches!(select(&[], &DeviceSelector::Auto), Err(GpuError::NoDevice)));
    }

    #[test]
    fn a_missing_feature_is_named() {
        let d = fake(
            0,
            "Old GPU",
            vk::PhysicalDeviceType::DISCRETE_GPU,
            vec![Feature::DynamicRendering],
        );
        let e = select(&[d], &"old".parse().unwrap()).unwrap_err().to_string();
        assert!(e.contains("Old GPU") && e.contains("dynamicRendering"), "{e}");
        let mut d = fake(0, "Vk12", vk::PhysicalDeviceType::DISCRETE_GPU, vec![]);
        d.api_version = vk::API_VERSION_1_2;
        let e = select(&[d], &DeviceSelector::Index(0)).unwrap_err().to_string();
        assert!(e.contains("Vulkan 1.3") && e.contains("1.2.0"), "{e}");
    }

    #[test]
    fn selector_parses() {
        assert_eq!("auto".parse::<DeviceSelector>().unwrap(), DeviceSelector::Auto);
        assert_eq!("2".parse::<DeviceSelector>().unwrap(), DeviceSelector::Index(2));
        assert_eq!(
            "nvidia".parse::<DeviceSelector>().unwrap(),
            DeviceSelector::Name("nvidia".into())
        );
    }

    #[test]
    fn feature_flags_round_trip() {
        for &f in REQUIRED_FEATURES.iter().chain(OPTIONAL_FEATURES) {
            let s = FeatureSet::enabling(&[f]);
            assert!(s.has(f), "{}", f.name());
            assert!(!FeatureSet::default().has(f));
        }
    }
}
