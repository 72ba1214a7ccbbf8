//! `vastworld view`: an interactive viewer on a Vulkan swapchain. Each frame is rendered by
//! the CLI's own passes ([`scene`]), scaled to the window, with an egui overlay on top
//! ([`overlay`]); [`app`] runs the window, the swapchain and the frames in flight.

mod app;
mod fly;
mod overlay;
mod scene;

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use glam::Vec3;

use vastworld::camera::parse_vec3;
use vastworld::gpu::DeviceSelector;

use super::shafts_cmds::ShaftStyle;
use super::voxel_cmds::parse_size;

#[derive(Copy, Clone, PartialEq, Eq, ValueEnum)]
pub enum Present {
    /// Vertical sync.
    Fifo,
    /// The newest frame replaces a waiting one (FIFO where the device has no mailbox).
    Mailbox,
}

#[derive(Copy, Clone, PartialEq, Eq, ValueEnum)]
pub enum FramePath {
    Auto,
    Gpu,
    Host,
}

#[derive(Args)]
pub struct ViewArgs {
    /// A .vwdag, a .vwcity (or CityJSON), or a mesh/.vox/@courtyard built on the fly at
    /// --levels.
    pub scene: PathBuf,
    /// Vulkan device: index or (part of) its name.
    #[arg(long, default_value = "auto")]
    pub device: DeviceSelector,
    /// Khronos validation and synchronization validation on; any message fails the run.
    #[arg(long)]
    pub validation: bool,
    /// Window size WxH.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Internal resolution as a fraction of the window's (0.05–1), upscaled to it; default
    /// 0.5 on a CPU device (lavapipe), 1 elsewhere.
    #[arg(long)]
    pub render_scale: Option<f32>,
    #[arg(long, value_enum, default_value = "fifo")]
    pub present: Present,
    /// Levels of the DAG a mesh or .vox is built into (default: 10 for meshes, the
    /// smallest that holds a .vox).
    #[arg(long)]
    pub levels: Option<u32>,
    /// Plays a CSV camera path back (eye_x,eye_y,eye_z,target_x,target_y,target_z[,fovy]
    /// per line, world units), one line per frame.
    #[arg(long)]
    pub camera_path: Option<PathBuf>,
    /// Writes the camera of every frame shown as a --camera-path CSV when the viewer exits.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Exits after N frames (with --camera-path: plays it back, looping when N is longer).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Writes every frame's window contents as DIR/view_NNNN.png (the screenshot key
    /// writes there too; default: the current directory).
    #[arg(long)]
    pub screenshot_dir: Option<PathBuf>,
    /// Where the save-camera key (C) appends the current camera as a --camera-path line.
    #[arg(long, default_value = "vastworld_cameras.csv")]
    pub save_camera: PathBuf,
    /// Start with the overlay hidden (Tab toggles it).
    #[arg(long)]
    pub no_overlay: bool,
    /// How a ray-cast frame reaches the window: `gpu` records it into the window's frame
    /// (resolved into its image on the GPU), `host` reads it back and copies it up again, as
    /// light shafts and cities always are; `auto`: host on a CPU device (lavapipe, where the
    /// two frames in flight only contend for the same cores), gpu elsewhere.
    #[arg(long, value_enum, default_value = "auto")]
    pub frame_path: FramePath,
    /// Camera position and target, world units (default: framing the scene).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub eye: Option<Vec3>,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub target: Option<Vec3>,
    #[arg(long, default_value_t = 60.0)]
    pub fovy: f32,
    /// Fly speed in world units per second (default: the scene's size / 8).
    #[arg(long)]
    pub speed: Option<f32>,
    #[arg(long)]
    pub shadows: bool,
    #[arg(long)]
    pub reflections: bool,
    /// Color-bleeding samples per pixel when GI is on (G toggles it; 0 starts it off).
    #[arg(long, default_value_t = 0)]
    pub gi_samples: u32,
    #[arg(long, default_value_t = 1.0)]
    pub lod_pixels: f32,
    /// Color of rays that miss, linear RGB 0–1.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0,0,0")]
    pub background: Vec3,
    /// Direction toward the sun (ray caster and light shafts).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub light_dir: Option<Vec3>,
    /// Start with light shafts on (L toggles them).
    #[arg(long)]
    pub shafts: bool,
    #[command(flatten, next_help_heading = "Light shafts")]
    pub shaft: ShaftStyle,
    /// City: start with the plain view (V toggles canonical/plain).
    #[arg(long)]
    pub plain: bool,
    /// City: canonical angle θc in radians.
    #[arg(long, default_value_t = vastworld::passes::city::shear::DEFAULT_CANONICAL_ANGLE)]
    pub canonical_angle: f32,
}

pub fn view_cmd(a: &ViewArgs) -> Result<()> {
    // Before anything is loaded: without a display there is nothing to open.
    let display = ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()));
    if !display {
        bail!(
            "vastworld view needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set \
             (headless: run it under Xvfb, e.g. `xvfb-run -a vastworld view …`; files come from \
             `vastworld render`)"
        );
    }
    if let Some(s) = a.render_scale
        && !(s.is_finite() && (0.05..=1.0).contains(&s))
    {
        bail!("--render-scale {s}: must lie in 0.05..=1");
    }
    if !(a.lod_pixels.is_finite() && a.lod_pixels >= 0.0) {
        bail!("--lod-pixels must be a finite number ≥ 0");
    }
    if a.gi_samples > 4096 {
        bail!("--gi-samples {}: at most 4096", a.gi_samples);
    }
    if !a.background.cmpge(Vec3::ZERO).all() || !a.background.cmple(Vec3::ONE).all() {
        bail!("--background: each channel is linear RGB in 0–1");
    }
    if a.frames == Some(0) {
        bail!("--frames 0: nothing would be shown");
    }
    if let Some(sp) = a.speed
        && !(sp.is_finite() && sp > 0.0)
    {
        bail!("--speed {sp}: a finite number > 0");
    }
    let a_ = a.canonical_angle;
    if !(a_.is_finite() && (0.0..std::f32::consts::FRAC_PI_2).contains(&a_)) {
        bail!("--canonical-angle {a_}: must lie in [0, π/2) radians");
    }
    let light_dir = match a.light_dir {
        Some(l) if !(l.is_finite() && l.length() > 1e-6) => bail!("--light-dir: a finite, non-zero direction"),
        Some(l) => l.normalize(),
        None => vastworld::dag::trace::TraceOptions::default().light_dir,
    };
    // The shaft options are checked now, not on the first frame with shafts.
    a.shaft.options(false)?;
    let path = match &a.camera_path {
        Some(p) => Some(super::voxel_cmds::parse_camera_path(p, a.fovy)?),
        None => None,
    };
    super::eye_target(a.eye, a.target)?;
    if let Some(d) = &a.screenshot_dir {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let settings = scene::Settings {
        shadows: a.shadows,
        reflections: a.reflections,
        gi: a.gi_samples > 0,
        gi_samples: if a.gi_samples > 0 { a.gi_samples } else { 8 },
        lod_pixels: a.lod_pixels,
        background: a.background,
        light_dir,
        shafts: a.shafts,
        style: a.shaft.clone(),
        canonical: !a.plain,
        canonical_angle: a.canonical_angle,
    };
    app::run(a, settings, path)
}

/// A mesh or voxel scene built into a temporary .vwdag as `vastworld build` builds it
/// (palette-compressed, every geometry compression); a .vwdag or city as it is.
fn scene_file(a: &ViewArgs) -> Result<(PathBuf, Option<tempfile::TempDir>)> {
    let ext = a.scene.extension().and_then(|e| e.to_str()).unwrap_or("");
    if matches!(ext, "vwdag" | "vwcity" | "json") {
        if a.levels.is_some() {
            bail!(
                "--levels builds a mesh or .vox scene; {} is already built",
                a.scene.display()
            );
        }
        return Ok((a.scene.clone(), None));
    }
    let dir = tempfile::tempdir().context("a temporary directory for the build")?;
    let out = dir.path().join("scene.vwdag");
    let levels = match a.levels {
        Some(l) => Some(l),
        None if ext == "vox" => None,
        None => Some(10),
    };
    println!("building {} into a DAG (at --levels {:?})", a.scene.display(), levels);
    super::voxel_cmds::build_cmd(&super::voxel_cmds::BuildArgs::compressed(
        a.scene.clone(),
        levels,
        out.clone(),
    ))?;
    Ok((out, Some(dir)))
}
