//! Subcommands of the CLI beyond the backend ones in main.rs.
pub mod bench_cmds;
pub mod city_cmds;
pub mod gi_cmds;
pub mod shafts_cmds;
pub mod views_cmds;
pub mod voxel_cmds;

use std::path::{Path, PathBuf};

/// `OUT.png` → `OUT_0007.png`: frame `i` of a rendered sequence.
pub fn numbered(p: &Path, i: usize) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = p
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    p.with_file_name(format!("{stem}_{i:04}.{ext}"))
}

/// A GPU context on `device`, with validation (and synchronization validation) on request.
pub fn gpu_context(
    device: &vastworld::gpu::DeviceSelector,
    validation: bool,
) -> anyhow::Result<vastworld::gpu::GpuContext> {
    use anyhow::Context;
    vastworld::gpu::GpuContext::new(&vastworld::gpu::ContextOptions {
        instance: vastworld::gpu::InstanceOptions {
            validation,
            sync_validation: validation,
        },
        device: device.clone(),
        force_staging: false,
    })
    .context("creating the GPU context")
}
