//! Subcommands of the CLI beyond the backend ones in main.rs.
pub mod bench_cmds;
pub mod city_cmds;
pub mod gi_cmds;
pub mod memory_plot;
pub mod shafts_bench;
pub mod shafts_cmds;
pub mod shafts_demo;
pub mod shafts_lightmap;
pub mod shard_cmds;
pub mod view;
pub mod views_cmds;
pub mod views_io;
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

/// The global policy for the files a scene names.
pub fn scene_options() -> vastworld::scene::LoadOptions {
    SCENE_OPTIONS.get().copied().unwrap_or_default()
}

/// How every command loads a scene file: with the global policy for the files it names.
pub fn load_scene(path: &Path) -> Result<vastworld::scene::Scene, vastworld::scene::SceneError> {
    vastworld::scene::load_with(path, scene_options())
}

/// --eye and --target: both, or neither (None: the command frames the scene's bounds with
/// [`vastworld::camera::frame_bounds`] and says so).
pub fn eye_target(
    eye: Option<glam::Vec3>,
    target: Option<glam::Vec3>,
) -> anyhow::Result<Option<(glam::Vec3, glam::Vec3)>> {
    match (eye, target) {
        (Some(e), Some(t)) => Ok(Some((e, t))),
        (None, None) => Ok(None),
        _ => anyhow::bail!("give both --eye and --target, or neither (the view then frames the scene)"),
    }
}

/// The framing of a DAG's occupied box (grid units), printed in `space`'s units.
pub fn frame_dag(dag: &vastworld::dag::Dag, fovy: f32, size: (u32, u32), world: bool) -> (glam::Vec3, glam::Vec3) {
    use glam::Vec3;
    let (lo, hi) = dag.occupied_box(6).unwrap_or(([0; 3], [1 << dag.levels; 3]));
    let f = |v: [u32; 3]| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
    let (eye, target) = vastworld::camera::frame_bounds(f(lo), f(hi), fovy, size.0, size.1);
    let shown = |v: Vec3| {
        if world {
            dag.grid.to_world(v.as_dvec3()).as_vec3()
        } else {
            v
        }
    };
    let (e, t) = (shown(eye), shown(target));
    println!(
        "no --eye/--target: framing the scene from --eye {},{},{} --target {},{},{} ({} units)",
        e.x,
        e.y,
        e.z,
        t.x,
        t.y,
        t.z,
        if world { "world" } else { "grid" }
    );
    (eye, target)
}

/// Host memory the system reports available (Linux MemAvailable), if it reports it.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses `what` before it allocates when it needs more host memory than is available.
pub fn check_host_memory(what: &str, bytes: u64) -> anyhow::Result<()> {
    if let Some(free) = available_memory()
        && bytes > free
    {
        anyhow::bail!(
            "{what} needs about {:.1} GiB of host memory, {:.1} GiB are available",
            bytes as f64 / (1u64 << 30) as f64,
            free as f64 / (1u64 << 30) as f64
        );
    }
    Ok(())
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
/// Every command makes its contexts here, so that [`validation_verdict`] sees their logs.
pub fn gpu_context(
    device: &vastworld::gpu::DeviceSelector,
    validation: bool,
) -> anyhow::Result<vastworld::gpu::GpuContext> {
    gpu_context_with(&vastworld::gpu::ContextOptions {
        instance: vastworld::gpu::InstanceOptions {
            validation,
            sync_validation: validation,
            ..Default::default()
        },
        device: device.clone(),
        force_staging: false,
        ..Default::default()
    })
}

/// The validation logs of every context a command made with validation on, read once by
/// [`validation_verdict`] when the command has returned (its contexts dropped: the layer's
/// teardown messages, leaks among them, are in).
static VALIDATED: std::sync::Mutex<Vec<std::sync::Arc<vastworld::gpu::ValidationLog>>> =
    std::sync::Mutex::new(Vec::new());

/// Set in tests: every validated context starts with one message, to show that a command
/// reports it and fails (tests/cli.rs).
pub const INJECT_VALIDATION_ENV: &str = "VASTWORLD_TEST_INJECT_VALIDATION_MESSAGE";

/// [`gpu_context`] with explicit options.
pub fn gpu_context_with(opts: &vastworld::gpu::ContextOptions) -> anyhow::Result<vastworld::gpu::GpuContext> {
    use anyhow::Context;
    let ctx = vastworld::gpu::GpuContext::new(opts).context("creating the GPU context")?;
    if opts.instance.validation {
        let log = ctx.validation_log();
        if std::env::var_os(INJECT_VALIDATION_ENV).is_some() {
            log.push(vastworld::gpu::ValidationMessage {
                severity: vastworld::gpu::vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                id_name: "VASTWORLD-injected".into(),
                text: format!("a message injected by {INJECT_VALIDATION_ENV}"),
            });
        }
        VALIDATED.lock().unwrap_or_else(|e| e.into_inner()).push(log);
    }
    Ok(ctx)
}

/// The one exit path of `--validation`: prints every message the command's validated
/// contexts collected and fails when there was any. Called by main after every command.
pub fn validation_verdict() -> anyhow::Result<()> {
    let logs = std::mem::take(&mut *VALIDATED.lock().unwrap_or_else(|e| e.into_inner()));
    let messages: Vec<_> = logs.iter().flat_map(|l| l.take()).collect();
    for m in &messages {
        eprintln!("validation: {m}");
    }
    if !messages.is_empty() {
        anyhow::bail!(
            "{} validation message(s) from the Khronos validation layer (above)",
            messages.len()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    /// More memory than any machine has is refused by name, with both sizes; a little is not.
    #[test]
    fn host_memory_is_checked_before_allocating() {
        if super::available_memory().is_none() {
            return; // not Linux: nothing to check against
        }
        let e = super::check_host_memory("render --cpu at 16384x16384", u64::MAX)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("render --cpu at 16384x16384 needs about") && e.contains("GiB are available"),
            "{e}"
        );
        assert!(super::check_host_memory("a small render", 1 << 20).is_ok());
    }
}
