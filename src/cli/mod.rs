//! Subcommands of the CLI beyond the backend ones in main.rs.
pub mod bench_cmds;
pub mod city_cmds;
pub mod gi_cmds;
pub mod shafts_cmds;
pub mod views_cmds;
pub mod voxel_cmds;

use std::path::{Path, PathBuf};

use anyhow::Context;

/// One output of a command: where it goes, and how to write it to the path it is handed.
pub type Output<'a> = (PathBuf, Box<dyn FnOnce(&Path) -> anyhow::Result<()> + 'a>);

static SCENE_OPTIONS: std::sync::OnceLock<vastworld::scene::LoadOptions> = std::sync::OnceLock::new();

/// The global `--allow-external-uris`, set once by `main`.
pub fn set_scene_options(o: vastworld::scene::LoadOptions) {
    let _ = SCENE_OPTIONS.set(o);
}

/// How every command loads a scene file: with the global policy for the files it names.
pub fn load_scene(path: &Path) -> Result<vastworld::scene::Scene, vastworld::scene::SceneError> {
    vastworld::scene::load_with(path, SCENE_OPTIONS.get().copied().unwrap_or_default())
}

/// Writes a command's outputs together: each goes to a temporary file beside its target
/// first, and only once every one is written are they renamed over their targets. So a
/// failed output (a missing directory, a full disk, a directory in the way) leaves every
/// old file in place; only a rename itself failing midway could not.
pub fn write_together(outputs: Vec<Output<'_>>) -> anyhow::Result<()> {
    if let Some((p, _)) = outputs.iter().find(|(p, _)| p.is_dir()) {
        anyhow::bail!("{} is a directory", p.display());
    }
    let mut staged = Vec::with_capacity(outputs.len());
    for (path, write) in outputs {
        let tmp = vastworld::image_io::temp_beside(&path)
            .with_context(|| format!("{}: cannot write there", path.display()))?
            .into_temp_path();
        write(&tmp).with_context(|| format!("writing {}", path.display()))?;
        staged.push((path, tmp));
    }
    for (path, tmp) in staged {
        tmp.persist(&path)
            .map_err(|e| e.error)
            .with_context(|| format!("renaming onto {}", path.display()))?;
    }
    Ok(())
}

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
