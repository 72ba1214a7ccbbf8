//! Shared by the integration tests: where the real test data lives.

use std::path::{Path, PathBuf};

/// `rel` under ../shared/data (or `$VASTWORLD_DATA`); a clear failure when it is missing.
#[allow(dead_code)]
pub fn data(rel: &str) -> PathBuf {
    let base = std::env::var("VASTWORLD_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let p = base.join(rel);
    assert!(
        p.exists(),
        "test data {} is missing: set VASTWORLD_DATA or provide ../shared/data",
        p.display()
    );
    p
}

/// A host engine's Vulkan objects, as the adoption tests make them: an instance with the
/// validation layer and debug utils, and a device with vastworld's required features on
/// the test device (`VASTWORLD_DEVICE`).
#[allow(dead_code)]
pub struct Host {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    pub info: vastworld::gpu::DeviceInfo,
    pub device: ash::Device,
    pub queue: ash::vk::Queue,
    pub family: u32,
}

/// Makes a [`Host`] for GPU test `name`. Without a loader, instance or device it fails the
/// test, or with `VASTWORLD_ALLOW_NO_GPU=1` says loudly that it skips and returns None.
#[allow(dead_code)]
pub fn host(name: &str) -> Option<Host> {
    match make_host() {
        Ok(h) => Some(h),
        Err(e) => {
            assert!(vastworld::gpu::testing::allow_no_gpu(), "GPU test `{name}`: {e}");
            eprintln!("!!!!! SKIPPED GPU TEST `{name}`: {e} (VASTWORLD_ALLOW_NO_GPU=1) !!!!!");
            None
        }
    }
}

#[allow(dead_code)]
fn make_host() -> Result<Host, String> {
    use ash::vk;
    use vastworld::gpu::device::{self, REQUIRED_FEATURES};
    let entry = unsafe { ash::Entry::load() }.map_err(|e| format!("no Vulkan loader: {e}"))?;
    let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_3);
    let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
    let exts = [ash::ext::debug_utils::NAME.as_ptr()];
    let ci = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_layer_names(&layers)
        .enabled_extension_names(&exts);
    let instance = unsafe { entry.create_instance(&ci, None) }.map_err(|e| format!("no Vulkan instance: {e}"))?;
    let picked = device::enumerate(&instance, REQUIRED_FEATURES)
        .and_then(|list| device::select(&list, &vastworld::gpu::testing::test_options().device));
    let info = match picked {
        Ok(i) => i,
        Err(e) => {
            unsafe { instance.destroy_instance(None) };
            return Err(format!("no device: {e}"));
        }
    };
    let (device, queue, family) =
        device::create_device(&instance, &info, REQUIRED_FEATURES).map_err(|e| format!("host device: {e}"))?;
    Ok(Host {
        entry,
        instance,
        info,
        device,
        queue,
        family,
    })
}
