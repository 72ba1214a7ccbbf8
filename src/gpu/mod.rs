//! The Vulkan backend on raw ash. It knows nothing of voxels: passes build on it.
//!
//! - [`instance`]: loader, validation layers, debug messenger ([`ValidationLog`])
//! - [`device`]: listing, selection, feature checks
//! - [`context`]: [`GpuContext`] (created or adopted), allocator, command pool
//! - [`buffer`], [`image`]: RAII resources, upload/readback (direct or staging)
//! - [`descriptor`], [`pipeline`]: set layouts/sets, compute + dynamic-rendering pipelines
//! - [`command`]: one-shot submission, synchronization2 barriers
//! - [`frame`]: the frame recorder every pass records through (declared accesses, derived
//!   barriers, per-frame pools, keep-alive until completion, timestamp spans, stage cuts)
//! - [`swapchain`]: presenting to a window (surface, swapchain, frames in flight)
//! - [`sync`]: the recorder's hazard tracking; [`reflect`]: layouts checked against SPIR-V
//! - [`timing`]: timestamp queries
//! - [`loop_guard`]: the error flag of shaders that could run past lavapipe's loop limit
//! - [`shaders`]: SPIR-V generated from glsl/
//! - [`testing`]: the validation-checked GPU test harness

pub mod buffer;
pub mod command;
pub mod context;
pub mod descriptor;
pub mod device;
pub mod error;
pub mod frame;
pub mod image;
pub mod instance;
pub mod loop_guard;
pub mod pipeline;
pub mod reflect;
pub mod shaders;
pub mod swapchain;
pub mod sync;
pub mod testing;
pub mod timing;

pub use ash::vk;
pub use buffer::{Buffer, TexelView};
pub use command::{Barriers, Scope, barrier};
pub use context::{AdoptedHandles, ContextOptions, GpuContext};
pub use descriptor::{Binding, DescriptorSet, DescriptorSetLayout};
pub use device::{DeviceInfo, DeviceSelector, Feature, REQUIRED_FEATURES};
pub use error::{GpuError, GpuResult};
pub use frame::{Access, Buf, Done, Frame, Recorded, RenderPass, Transient};
pub use gpu_allocator::MemoryLocation;
pub use image::Image;
pub use instance::{InstanceOptions, ValidationLog, ValidationMessage};
pub use loop_guard::{LAVAPIPE_LOOP_LIMIT, LoopGuard};
pub use pipeline::{ComputePipeline, GraphicsDesc, GraphicsPipeline, PipelineLayout, RenderTargets, Specialization};
pub use reflect::{PushBlock, PushConstants};
pub use timing::{GpuTimer, Timing};
