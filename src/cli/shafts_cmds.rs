//! `vastworld shafts`: stylized light shafts (seed ch. 5) of a mesh or a voxel DAG. The
//! benchmark is in `shafts_bench.rs`, the demo in `shafts_demo.rs`, the light-map
//! optimization from painted strokes in `shafts_lightmap.rs`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::Vec3;
use vastworld::camera::{Camera, parse_vec3};
use vastworld::gpu::{DeviceSelector, GpuContext};
use vastworld::image_io;
use vastworld::passes::shafts::frame::ShaftFrame;
use vastworld::passes::shafts::gpu_hetero::GpuHeteroVolumes;
use vastworld::passes::shafts::gpu_tf::GpuTf;
use vastworld::passes::shafts::hetero::{BlendVolumes, Bounds, NoiseVolume, Strokes};
use vastworld::passes::shafts::noise::HoleParams;
use vastworld::passes::shafts::render::{Epipolar, Occluders, ShaftOptions, ShaftRenderer, Visibility};
use vastworld::passes::shafts::render::{HeteroStage, ShaftExtras};
use vastworld::passes::shafts::scene::ShaftScene;
use vastworld::passes::shafts::tf::{KeyframedTf, TfTexture, TransferFunction};

use super::numbered;
use super::voxel_cmds::{parse_camera_path, parse_size};

#[derive(Args, Clone)]
pub struct ShaftArgs {
    /// Scene: .gltf/.glb/.obj/.vox or @courtyard.
    pub scene: PathBuf,
    /// Direction toward the sun.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0.3,1,0.2")]
    pub light_dir: Vec3,
    /// Camera position and target (without both, and without --camera-path, the view
    /// frames the scene's bounds).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub eye: Option<Vec3>,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub target: Option<Vec3>,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0,1,0")]
    pub up: Vec3,
    #[arg(long, default_value_t = 60.0)]
    pub fovy: f32,
    #[arg(long, default_value = "960x540", value_parser = parse_size)]
    pub size: (u32, u32),
    /// The medium, the visibility method and the stylization.
    #[command(flatten)]
    pub style: ShaftStyle,
    /// Restrict hole creation to the triangles of these material indices.
    #[arg(long, value_delimiter = ',')]
    pub holes_materials: Vec<u32>,
    /// Print the view-ray parameters (average visibility, linearized depth) of pixels
    /// i,j — where a TF constraint placed "at that pixel" goes. Repeatable.
    #[arg(long, value_parser = parse_pixel)]
    pub probe: Vec<(u32, u32)>,
    /// Heterogeneity painting strokes (JSON) on the noise volume's blending volumes.
    #[arg(long)]
    pub hetero: Option<PathBuf>,
    /// Ray-marching steps of the heterogeneity term.
    #[arg(long, default_value_t = 64)]
    pub hetero_steps: u32,
    /// Heterogeneity at 1/N resolution per axis (1, 2 or 4), depth-aware upsampled.
    #[arg(long, default_value_t = 2)]
    pub hetero_res: u32,
    /// Side of the 3D Perlin noise volume (the seed's is 256); the painted blending volumes
    /// use min(side, 128) voxels per axis (they are smooth splats, sampled trilinearly).
    #[arg(long, default_value_t = 256)]
    pub hetero_size: u32,
    /// Default blending volumes: heterogeneity α, noise frequency f (mip level), intensity I.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0.5,1,1")]
    pub hetero_blend: Vec3,
    /// Light-map optimization from painted strokes (JSON: views with a camera and a PNG
    /// mask each; see README); the optimized light map then lights the scattering.
    #[arg(long)]
    pub lightmap_strokes: Option<PathBuf>,
    /// Render OUT_0000.png, … from a CSV camera path (eye, target[, fovy] per line).
    #[arg(long)]
    pub camera_path: Option<PathBuf>,
    /// Animate the sun: one direction x,y,z per line (as many lines as camera frames, or
    /// any number with a single camera).
    #[arg(long)]
    pub light_path: Option<PathBuf>,
    #[arg(long, default_value = "auto")]
    pub device: DeviceSelector,
    #[arg(long)]
    pub validation: bool,
    /// Print per-stage GPU times.
    #[arg(long)]
    pub timings: bool,
    /// Submit each stage on its own and print host wall times per stage (on CPU devices
    /// like lavapipe, timestamps behind rasterization read near zero).
    #[arg(long)]
    pub stage_wall: bool,
    /// Linear HDR copy of the image.
    #[arg(long)]
    pub exr: Option<PathBuf>,
    #[arg(short, long)]
    pub output: PathBuf,
}

/// The medium, the visibility method and the stylization of a light-shaft frame: the
/// options `shafts` and `render --shafts` share.
#[derive(Args, Clone)]
pub struct ShaftStyle {
    /// Shadow-map resolution (square).
    #[arg(long, default_value_t = 1024)]
    pub shadow_size: u32,
    /// V̄ by naive ray marching with N steps (the reference) instead of the default
    /// epipolar 1D min–max trees.
    #[arg(long, conflicts_with = "minmax_2d")]
    pub naive: Option<u32>,
    /// V̄ by the exact 2D min–max mipmaps instead of the epipolar 1D trees.
    #[arg(long)]
    pub minmax_2d: bool,
    /// Rows of the epipolar rectification (default: twice the shadow-map side).
    #[arg(long)]
    pub epipolar_slices: Option<u32>,
    /// Extinction σt (1/scene unit), scattering albedo ρ, Henyey–Greenstein g. Default:
    /// 0.75 / the scene's bounding-box diagonal (as `bench shafts`: the same optical depth
    /// in every scene, whatever its units); the value used is printed.
    #[arg(long)]
    pub sigma_t: Option<f32>,
    #[arg(long, default_value_t = 0.8)]
    pub albedo: f32,
    #[arg(long, default_value_t = 0.6)]
    pub g: f32,
    /// Radiance of the light in the medium, and the sun's surface irradiance.
    #[arg(long, default_value_t = 6.0)]
    pub light_radiance: f32,
    #[arg(long, default_value_t = 2.5)]
    pub sun: f32,
    /// Shadow bias in light-depth units.
    #[arg(long, default_value_t = 2e-3)]
    pub bias: f32,
    /// Hole filling: 2D morphological closing of the scattering shadow map, radius in texels.
    #[arg(long)]
    pub fill: Option<f32>,
    /// Silhouette enhancement: 1D epipolar dilation with a kernel of K texels (Eq. 5.3).
    #[arg(long, conflicts_with = "epipolar_close")]
    pub epipolar_dilate: Option<u32>,
    /// The 1D epipolar closure with a kernel of K texels.
    #[arg(long)]
    pub epipolar_close: Option<u32>,
    /// Hole creation: Perlin fBm frequency, octaves, persistence, threshold (Eq. 5.4–5.5).
    #[arg(long, value_parser = parse_holes)]
    pub holes: Option<(f32, u32, f32, f32)>,
    /// Lattice cells across the shadow map at frequency 1, and the noise seed.
    #[arg(long, default_value_t = 8.0)]
    pub holes_grid: f32,
    #[arg(long, default_value_t = 1)]
    pub holes_seed: u64,
    /// Animation angle (radians) of the two-step rotated noise lookup.
    #[arg(long)]
    pub holes_angle: Option<f32>,
    /// Transfer function (JSON: layers over (visibility, linearized depth)) tinting the
    /// scattering; a key-framed TF file ({"keys": [...]}) is evaluated at --time.
    #[arg(long)]
    pub tf: Option<PathBuf>,
    /// Time for key-framed transfer functions.
    #[arg(long, default_value_t = 0.0)]
    pub time: f32,
}

pub fn load_scene(path: &std::path::Path) -> Result<ShaftScene> {
    let scene = super::load_scene(path)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    ShaftScene::from_scene(&scene.data).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The default σt of a scene with bounds [lo, hi]: 0.75 / diagonal (`bench shafts`' rule).
pub fn scene_sigma_t(lo: Vec3, hi: Vec3) -> f32 {
    vastworld::passes::shafts::frame::default_sigma_t(lo, hi)
}

pub fn context(device: &DeviceSelector, validation: bool) -> Result<GpuContext> {
    super::gpu_context(device, validation)
}

impl ShaftArgs {
    pub fn frame(&self, scene: &ShaftScene, cam: Camera) -> Result<ShaftFrame> {
        let (lo, hi) = scene.bounds();
        self.frame_in(lo, hi, cam)
    }

    /// The frame of a scene with bounds `lo..hi` (its units: world, or grid for a DAG).
    pub fn frame_in(&self, lo: Vec3, hi: Vec3, cam: Camera) -> Result<ShaftFrame> {
        self.style.frame(self.light_dir, lo, hi, cam)
    }

    pub fn options(&self) -> Result<ShaftOptions> {
        let (w, h) = self.size;
        // Before rendering: a failed run must leave an existing image alone.
        if let Some(&(pi, pj)) = self.probe.iter().find(|&&(i, j)| i >= w || j >= h) {
            bail!("--probe {pi},{pj}: outside the {w}x{h} image");
        }
        if !self.holes_materials.is_empty() && self.style.holes.is_none() {
            bail!("--holes-materials needs --holes");
        }
        self.style.options(self.stage_wall)
    }
}

impl ShaftStyle {
    /// The frame toward the sun `light_dir` of a scene with bounds `lo..hi` (world units,
    /// or grid units for a DAG), seen by `cam`.
    pub fn frame(&self, light_dir: Vec3, lo: Vec3, hi: Vec3, cam: Camera) -> Result<ShaftFrame> {
        let mut f = ShaftFrame::new(cam, light_dir, lo, hi)?;
        f.medium.sigma_t = self.sigma_t.unwrap_or_else(|| scene_sigma_t(lo, hi));
        f.medium.albedo = self.albedo;
        f.medium.g = self.g;
        f.light_radiance = self.light_radiance;
        f.sun = self.sun;
        f.bias = self.bias;
        f.validate()?;
        Ok(f)
    }

    /// The frame's options, checked.
    pub fn options(&self, stage_wall: bool) -> Result<ShaftOptions> {
        if !(16..=16384).contains(&self.shadow_size) {
            bail!("--shadow-size {}: 16..=16384", self.shadow_size);
        }
        let holes = self
            .holes
            .map(|(frequency, octaves, persistence, threshold)| HoleParams {
                frequency,
                octaves,
                persistence,
                threshold,
                grid: self.holes_grid,
                seed: self.holes_seed,
            });
        if let Some(p) = &holes {
            p.validate()?;
        }
        if let Some(a) = self.holes_angle
            && !a.is_finite()
        {
            bail!("--holes-angle {a}: must be finite");
        }
        Ok(ShaftOptions {
            shadow_size: self.shadow_size,
            visibility: match (self.naive, self.minmax_2d) {
                (Some(n), _) => Visibility::Naive(n),
                (_, true) => Visibility::MinMax,
                // The default follows the shadow map within the valid range; a given count
                // is checked as it is.
                _ => Visibility::Epipolar(self.epipolar_slices.unwrap_or(
                    (2 * self.shadow_size).clamp(8, vastworld::passes::shafts::epipolar_minmax::MAX_SLICES),
                )),
            },
            occluders: Occluders {
                fill: self.fill,
                epipolar: match (self.epipolar_dilate, self.epipolar_close) {
                    (Some(k), _) => Some(Epipolar::Dilate(k)),
                    (_, Some(k)) => Some(Epipolar::Close(k)),
                    _ => None,
                },
                holes,
                holes_angle: self.holes_angle,
            },
            intermediates: false,
            stage_wall,
        })
    }

    /// The transfer function, baked (`--tf` at `--time`).
    pub fn transfer_function(&self) -> Result<Option<TfTexture>> {
        self.tf.as_ref().map(|p| load_tf(p, self.time)).transpose()
    }
}

pub fn shafts_cmd(a: &ShaftArgs) -> Result<()> {
    if a.scene.extension().is_some_and(|e| e == "vwdag") {
        return shafts_dag_cmd(a);
    }
    let mut opts = a.options()?;
    opts.intermediates |= !a.probe.is_empty();
    let scene = load_scene(&a.scene)?;
    let (w, h) = a.size;
    let cams: Vec<Camera> = match &a.camera_path {
        None => {
            let (eye, target) = match super::eye_target(a.eye, a.target)? {
                Some(et) => et,
                None => {
                    let (lo, hi) = scene.bounds();
                    let (e, t) = vastworld::camera::frame_bounds(lo, hi, a.fovy, w, h);
                    println!(
                        "no --eye/--target: framing the scene from --eye {},{},{} --target {},{},{}",
                        e.x, e.y, e.z, t.x, t.y, t.z
                    );
                    (e, t)
                }
            };
            vec![Camera::look_at(eye, target, a.up, a.fovy, w, h)?]
        }
        Some(p) => parse_camera_path(p, a.fovy)?
            .into_iter()
            .map(|(e, t, fovy)| Ok(Camera::look_at(e, t, a.up, fovy, w, h)?))
            .collect::<Result<_>>()?,
    };
    if a.style.sigma_t.is_none() {
        let (lo, hi) = scene.bounds();
        println!(
            "σt = {:.5} per scene unit: 0.75 / the scene's diagonal {:.3} (--sigma-t sets it)",
            scene_sigma_t(lo, hi),
            (hi - lo).length()
        );
    }
    let lights = match &a.light_path {
        Some(p) => parse_light_path(p)?,
        None => vec![a.light_dir],
    };
    let n = match (cams.len(), lights.len()) {
        (c, l) if c == l || l == 1 => c,
        (1, l) => l,
        (c, l) => bail!("{c} camera frames and {l} light directions: give as many of each, or one of either"),
    };
    let frames: Vec<ShaftFrame> = (0..n)
        .map(|i| {
            let mut f = a.frame(&scene, cams[i.min(cams.len() - 1)])?;
            if a.light_path.is_some() {
                let (lo, hi) = scene.bounds();
                let l = lights[i.min(lights.len() - 1)];
                f.light = vastworld::passes::shafts::shadow_map::LightView::fit(l, lo, hi)?;
            }
            Ok(f)
        })
        .collect::<Result<_>>()?;
    let sequence = frames.len() > 1 || a.camera_path.is_some();
    let tf = a.style.transfer_function()?;
    let hetero = match &a.hetero {
        Some(p) => Some(HeteroInput::load(a, p, &scene, &frames[0].camera)?),
        None => None,
    };
    let ctx = context(&a.device, a.validation)?;
    let r = ShaftRenderer::new(&ctx)?;
    let gs = r.upload(&ctx, &scene, &a.holes_materials)?;
    let lightmap = match &a.lightmap_strokes {
        Some(p) => Some(super::shafts_lightmap::optimize_lightmap(
            a, p, &scene, &ctx, &r, &gs, &opts,
        )?),
        None => None,
    };
    let gtf = tf.as_ref().map(|t| GpuTf::upload(&ctx, t)).transpose()?;
    let gvol = hetero
        .as_ref()
        .map(|h| GpuHeteroVolumes::upload(&ctx, &h.noise, &h.blend))
        .transpose()?;
    println!("GPU: {}; {} triangles", ctx.info().name, scene.indices.len() / 3);
    if a.timings && !a.stage_wall && ctx.info().device_type == vastworld::gpu::vk::PhysicalDeviceType::CPU {
        eprintln!("note: on a CPU device timestamps behind rasterization read near zero; add --stage-wall");
    }
    for (i, f) in frames.iter().enumerate() {
        let extras = ShaftExtras {
            surface: None,
            lightmap: lightmap.as_ref().map(|(m, steps)| (m, *steps)),
            tf: gtf.as_ref(),
            hetero: match (&hetero, &gvol) {
                (Some(h), Some(v)) => Some(HeteroStage {
                    volumes: v,
                    bounds: h.bounds,
                    steps: a.hetero_steps,
                    downsample: a.hetero_res,
                    sigma: 0.01,
                }),
                _ => None,
            },
        };
        let out = r.render_with(&ctx, &gs, f, &opts, &extras)?;
        let path = if sequence {
            numbered(&a.output, i)
        } else {
            a.output.clone()
        };
        let exr = a.exr.as_ref().map(|e| {
            if a.camera_path.is_some() {
                numbered(e, i)
            } else {
                e.clone()
            }
        });
        write_output(a, f, &out, &path, exr)?;
    }
    Ok(())
}

/// Writes a frame's image (PNG, and the EXR when asked) and prints its probes and times.
fn write_output(
    a: &ShaftArgs,
    f: &ShaftFrame,
    out: &vastworld::passes::shafts::render::ShaftOutput,
    path: &std::path::Path,
    exr: Option<PathBuf>,
) -> Result<()> {
    let (w, h) = (f.camera.width, f.camera.height);
    let px: Vec<[f32; 4]> = out.color.iter().map(|c| c.to_array()).collect();
    let mut outputs: Vec<super::Output> = vec![(
        path.to_path_buf(),
        Box::new(|p: &std::path::Path| Ok(image_io::write_png_linear(p, w, h, &px)?)),
    )];
    if let Some(e) = exr {
        outputs.push((
            e,
            Box::new(|p: &std::path::Path| Ok(image_io::write_exr_rgba(p, w, h, &px)?)),
        ));
    }
    super::write_together(outputs)?;
    if let (Some(vis), Some(depth)) = (&out.visibility, &out.depth) {
        for &(pi, pj) in &a.probe {
            let lin = vastworld::passes::shafts::tf::linearize_depth(depth.get(pi, pj), f.near, f.far);
            println!(
                "pixel ({pi}, {pj}): average visibility {:.4}, linearized depth {lin:.4} (TF position [{:.4}, {lin:.4}])",
                vis.get(pi, pj),
                vis.get(pi, pj)
            );
        }
    }
    let total: f64 = out.timings.iter().map(|t| t.ms).sum();
    println!("wrote {} (GPU {total:.3} ms)", path.display());
    if a.timings {
        for t in &out.timings {
            println!("  {:<36} {:>10.3} ms", t.name, t.ms);
        }
    }
    for t in &out.wall {
        println!("  {:<36} {:>10.3} ms (host wall, own submission)", t.name, t.ms);
    }
    Ok(())
}

/// `shafts FILE.vwdag`: light shafts over a voxel DAG. The frame is in grid units (--eye and
/// --target in the file's world units, converted; σt per voxel); the shadow map and the
/// G-buffer are ray cast from the DAG on the GPU, every later stage is the mesh frame's.
fn shafts_dag_cmd(a: &ShaftArgs) -> Result<()> {
    use vastworld::passes::shafts::dag_source::dag_bounds;
    use vastworld::passes::shafts::gpu_dag_source::{DagShaftPasses, DagShaftScene};
    use vastworld::passes::shafts::render::ShaftSource;
    for (given, what) in [
        (
            !a.holes_materials.is_empty(),
            "--holes-materials (a mesh's material indices)",
        ),
        (a.lightmap_strokes.is_some(), "--lightmap-strokes"),
        (a.hetero.is_some(), "--hetero"),
        (a.camera_path.is_some(), "--camera-path"),
        (a.light_path.is_some(), "--light-path"),
    ] {
        if given {
            bail!("{what} works on mesh scenes only; {} is a .vwdag", a.scene.display());
        }
    }
    let mut opts = a.options()?;
    opts.intermediates |= !a.probe.is_empty();
    let dag = vastworld::dag::format::load(&a.scene)?;
    let (w, h) = a.size;
    let to_grid = |v: Vec3| dag.grid.to_grid(v.as_dvec3()).as_vec3();
    let (eye, target) = match super::eye_target(a.eye, a.target)? {
        Some((e, t)) => (to_grid(e), to_grid(t)),
        None => super::frame_dag(&dag, a.fovy, (w, h), true),
    };
    let cam = Camera::look_at(eye, target, a.up, a.fovy, w, h)?;
    let (lo, hi) = dag_bounds(&dag);
    if a.style.sigma_t.is_none() {
        println!(
            "σt = {:.6} per voxel: 0.75 / the occupied box's diagonal {:.1} voxels (--sigma-t sets it, per voxel)",
            scene_sigma_t(lo, hi),
            (hi - lo).length()
        );
    }
    let frame = a.frame_in(lo, hi, cam)?;
    let tf = a.style.transfer_function()?;
    let ctx = context(&a.device, a.validation)?;
    let r = ShaftRenderer::new(&ctx)?;
    let passes = DagShaftPasses::new(&ctx)?;
    let scene = DagShaftScene::upload(&ctx, &dag)?;
    let gtf = tf.as_ref().map(|t| GpuTf::upload(&ctx, t)).transpose()?;
    println!(
        "GPU: {}; DAG of {} levels, {} voxels",
        ctx.info().name,
        dag.levels,
        dag.voxel_count()
    );
    let extras = ShaftExtras {
        surface: None,
        lightmap: None,
        tf: gtf.as_ref(),
        hetero: None,
    };
    let source = ShaftSource::Dag {
        passes: &passes,
        scene: &scene,
    };
    let out = r.render_source(&ctx, source, &frame, &opts, &extras)?;
    write_output(a, &frame, &out, &a.output, a.exr.clone())
}

/// "f,o,p,h": frequency, octaves, persistence, threshold.
pub fn parse_holes(s: &str) -> Result<(f32, u32, f32, f32), String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 4 {
        return Err(format!(
            "`{s}`: expected f,o,p,h (frequency, octaves, persistence, threshold)"
        ));
    }
    let f = |x: &str, what: &str| {
        x.parse::<f32>()
            .map_err(|_| format!("`{s}`: {what} `{x}` is not a number"))
    };
    let o = v[1]
        .parse::<u32>()
        .map_err(|_| format!("`{s}`: octaves `{}` is not a whole number", v[1]))?;
    Ok((f(v[0], "frequency")?, o, f(v[2], "persistence")?, f(v[3], "threshold")?))
}

/// A TF file, or a key-framed one evaluated at `time`, baked.
pub fn load_tf(path: &std::path::Path, time: f32) -> Result<TfTexture> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let keyed = serde_json::from_str::<serde_json::Value>(&text)
        .map(|v| v.get("keys").is_some())
        .unwrap_or(false);
    let tf = if keyed {
        KeyframedTf::from_json(&text)
            .and_then(|k| k.eval(time))
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
    } else {
        TransferFunction::from_json(&text)
            .and_then(|t| t.bake())
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
    };
    Ok(tf)
}

/// The heterogeneity volumes: Perlin noise with mips and the painted blending volumes.
pub struct HeteroInput {
    pub noise: NoiseVolume,
    pub blend: BlendVolumes,
    pub bounds: Bounds,
}

impl HeteroInput {
    pub fn load(a: &ShaftArgs, path: &std::path::Path, scene: &ShaftScene, cam: &Camera) -> Result<Self> {
        if !(1..=512).contains(&a.hetero_size) {
            bail!("--hetero-size {}: 1..=512", a.hetero_size);
        }
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let strokes = Strokes::from_json(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let (lo, hi) = scene.bounds();
        let pad = (hi - lo) * 0.01;
        let bounds = Bounds {
            min: lo - pad,
            max: hi + pad,
        };
        let t0 = std::time::Instant::now();
        let noise = NoiseVolume::perlin(a.hetero_size, 8.0, 17)?;
        let b = a.hetero_blend;
        let mut blend = BlendVolumes::new(a.hetero_size.min(128), b.x, b.y, b.z)?;
        blend.paint(&bounds, cam, &strokes)?;
        eprintln!(
            "heterogeneity: {}³ noise volume, {} strokes painted in {:.2} s",
            a.hetero_size,
            strokes.strokes.len(),
            t0.elapsed().as_secs_f64()
        );
        Ok(Self { noise, blend, bounds })
    }
}

/// A light path: one direction toward the sun per line (x,y,z); `#` comments.
pub fn parse_light_path(path: &std::path::Path) -> Result<Vec<Vec3>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v = parse_vec3(line).map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), n + 1))?;
        if !v.is_finite() || v.length() < 1e-6 {
            bail!(
                "{}:{}: the light direction must be finite and non-zero",
                path.display(),
                n + 1
            );
        }
        if out.len() >= 100_000 {
            bail!("{}: more than 100000 frames", path.display());
        }
        out.push(v);
    }
    if out.is_empty() {
        bail!("{}: no light directions", path.display());
    }
    Ok(out)
}

/// "i,j" pixel coordinates.
pub fn parse_pixel(s: &str) -> Result<(u32, u32), String> {
    let (i, j) = s.split_once(',').ok_or_else(|| format!("`{s}`: expected i,j"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{s}`: `{v}` is not a pixel index"))
    };
    Ok((p(i)?, p(j)?))
}
