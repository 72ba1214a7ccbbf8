//! Typed errors of the Vulkan backend.

use ash::vk;

/// Everything the backend can fail with. Each variant names what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("cannot load the Vulkan loader (libvulkan.so.1; Debian package libvulkan1): {0}")]
    Loader(String),
    #[error("{call} failed: {result}")]
    Vk { call: &'static str, result: vk::Result },
    #[error("no Vulkan device found (install mesa-vulkan-drivers for lavapipe, or a GPU driver)")]
    NoDevice,
    #[error("no Vulkan device matches `{wanted}`; available: {available}")]
    DeviceNotFound { wanted: String, available: String },
    #[error("device `{device}` lacks required feature {feature}")]
    MissingFeature { device: String, feature: String },
    #[error(
        "the Khronos validation layer (VK_LAYER_KHRONOS_validation) is not installed; Debian package vulkan-validationlayers"
    )]
    ValidationLayerMissing,
    #[error("memory allocation of `{name}` ({size} bytes) failed: {source}")]
    Alloc {
        name: String,
        size: u64,
        #[source]
        source: gpu_allocator::AllocationError,
    },
    #[error("invalid argument: {0}")]
    Invalid(String),
    #[error(
        "{pass}: a shader invocation reached {device}'s limit of 65,535 loop iterations (lavapipe ends the loops there, so the results would be cut short); lower the sample or step counts or the resolution, or run on a GPU"
    )]
    LoopLimit { pass: String, device: String },
    #[error("fence wait timed out after {0} s (GPU hang or runaway shader)")]
    Timeout(u64),
}

pub type GpuResult<T> = Result<T, GpuError>;

/// Attaches the name of the Vulkan call to a raw `vk::Result`.
pub(crate) trait VkContext<T> {
    fn vk(self, call: &'static str) -> GpuResult<T>;
}

impl<T> VkContext<T> for Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> GpuResult<T> {
        self.map_err(|result| GpuError::Vk { call, result })
    }
}
