//! `vastworld shafts` and `vastworld bench shafts`: stylized light shafts (seed ch. 5).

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
    /// Restrict hole creation to the triangles of these material indices.
    #[arg(long, value_delimiter = ',')]
    pub holes_materials: Vec<u32>,
    /// Transfer function (JSON: layers over (visibility, linearized depth)) tinting the
    /// scattering; a key-framed TF file ({"keys": [...]}) is evaluated at --time.
    #[arg(long)]
    pub tf: Option<PathBuf>,
    /// Print the view-ray parameters (average visibility, linearized depth) of pixels
    /// i,j — where a TF constraint placed "at that pixel" goes. Repeatable.
    #[arg(long, value_parser = parse_pixel)]
    pub probe: Vec<(u32, u32)>,
    /// Time for key-framed transfer functions.
    #[arg(long, default_value_t = 0.0)]
    pub time: f32,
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

pub fn load_scene(path: &std::path::Path) -> Result<ShaftScene> {
    let scene = super::load_scene(path)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    ShaftScene::from_scene(&scene.data).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The default σt of a scene with bounds [lo, hi]: 0.75 / diagonal (`bench shafts`' rule).
pub fn scene_sigma_t(lo: Vec3, hi: Vec3) -> f32 {
    0.75 / (hi - lo).length().max(1e-6)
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
        let mut f = ShaftFrame::new(cam, self.light_dir, lo, hi)?;
        f.medium.sigma_t = self.sigma_t.unwrap_or_else(|| scene_sigma_t(lo, hi));
        f.medium.albedo = self.albedo;
        f.medium.g = self.g;
        f.light_radiance = self.light_radiance;
        f.sun = self.sun;
        f.bias = self.bias;
        f.validate()?;
        Ok(f)
    }

    pub fn options(&self) -> Result<ShaftOptions> {
        if !(16..=16384).contains(&self.shadow_size) {
            bail!("--shadow-size {}: 16..=16384", self.shadow_size);
        }
        let (w, h) = self.size;
        // Before rendering: a failed run must leave an existing image alone.
        if let Some(&(pi, pj)) = self.probe.iter().find(|&&(i, j)| i >= w || j >= h) {
            bail!("--probe {pi},{pj}: outside the {w}x{h} image");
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
        if !self.holes_materials.is_empty() && holes.is_none() {
            bail!("--holes-materials needs --holes");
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
            stage_wall: self.stage_wall,
        })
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
    if a.sigma_t.is_none() {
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
    let tf = a.tf.as_ref().map(|p| load_tf(p, a.time)).transpose()?;
    let hetero = match &a.hetero {
        Some(p) => Some(HeteroInput::load(a, p, &scene, &frames[0].camera)?),
        None => None,
    };
    let ctx = context(&a.device, a.validation)?;
    let r = ShaftRenderer::new(&ctx)?;
    let gs = r.upload(&ctx, &scene, &a.holes_materials)?;
    let lightmap = match &a.lightmap_strokes {
        Some(p) => Some(optimize_lightmap(a, p, &scene, &ctx, &r, &gs, &opts)?),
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
    if a.sigma_t.is_none() {
        println!(
            "σt = {:.6} per voxel: 0.75 / the occupied box's diagonal {:.1} voxels (--sigma-t sets it, per voxel)",
            scene_sigma_t(lo, hi),
            (hi - lo).length()
        );
    }
    let frame = a.frame_in(lo, hi, cam)?;
    let tf = a.tf.as_ref().map(|p| load_tf(p, a.time)).transpose()?;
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

#[derive(Args)]
pub struct BenchShaftsArgs {
    /// Scenes (default: $VASTWORLD_DATA/mesh/Sponza_LowPoly.gltf and
    /// $VASTWORLD_DATA/mesh/tree/scene.gltf).
    pub scenes: Vec<PathBuf>,
    #[arg(long, default_value = "480x270", value_parser = parse_size)]
    pub size: (u32, u32),
    #[arg(long, default_value_t = 1024)]
    pub shadow_size: u32,
    /// Naive ray-marching steps of the comparison (seed: 1024).
    #[arg(long, default_value_t = 1024)]
    pub naive: u32,
    /// Rows of the epipolar 1D min–max visibility (default: twice the shadow-map side).
    #[arg(long)]
    pub slices: Option<u32>,
    /// Closure kernel in texels: 2D radius (k − 1)/2 vs the 1D epipolar kernel k.
    #[arg(long, default_value_t = 41)]
    pub kernel: u32,
    /// Heterogeneity steps compared with the default 64 (default: 2048; on lavapipe, whose
    /// loop limit allows fewer, the most it runs; the output says which).
    #[arg(long)]
    pub hetero_steps: Option<u32>,
    #[arg(long, default_value_t = 128)]
    pub hetero_size: u32,
    /// Runs per configuration (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    #[arg(long, default_value = "auto")]
    pub device: DeviceSelector,
    #[arg(long, default_value = "out/bench_shafts.json")]
    pub json: PathBuf,
}

/// A camera and light for a benchmark scene: the Sponza atrium from its west end (sun
/// through the roof opening), anything else from outside at a third of its height.
fn bench_view(path: &std::path::Path, scene: &ShaftScene, size: (u32, u32)) -> Result<(Camera, Vec3, f32)> {
    let (lo, hi) = scene.bounds();
    let (c, e) = ((lo + hi) * 0.5, hi - lo);
    let name = path.to_string_lossy().to_ascii_lowercase();
    let (eye, target) = if name.contains("sponza") {
        (
            Vec3::new(lo.x + 0.18 * e.x, lo.y + 0.24 * e.y, c.z + 0.02 * e.z),
            Vec3::new(hi.x - 0.3 * e.x, lo.y + 0.45 * e.y, c.z - 0.03 * e.z),
        )
    } else {
        let r = e.max_element();
        (
            Vec3::new(c.x + 1.05 * r, lo.y + 0.2 * e.y, c.z + 1.05 * r),
            Vec3::new(c.x, lo.y + 0.5 * e.y, c.z),
        )
    };
    let cam = Camera::look_at(eye, target, Vec3::Y, 60.0, size.0, size.1)?;
    Ok((cam, Vec3::new(0.3, 1.0, 0.12), scene_sigma_t(lo, hi)))
}

fn stage_ms(out: &vastworld::passes::shafts::render::ShaftOutput, name: &str) -> f64 {
    out.wall.iter().filter(|t| t.name == name).map(|t| t.ms).sum()
}

/// `bench shafts` without scenes: Sponza and the tree of the benchmarks' data set, found
/// through `$VASTWORLD_DATA` only (never a path of the machine that built the binary).
fn default_bench_scenes() -> Result<Vec<PathBuf>> {
    let Some(data) = std::env::var_os("VASTWORLD_DATA") else {
        bail!(
            "bench shafts: no scenes given and VASTWORLD_DATA is not set; give the scenes \
             (e.g. Sponza_LowPoly.gltf tree/scene.gltf) or set VASTWORLD_DATA to the data set \
             that holds mesh/Sponza_LowPoly.gltf and mesh/tree/scene.gltf"
        );
    };
    let mesh = PathBuf::from(data).join("mesh");
    let scenes = vec![mesh.join("Sponza_LowPoly.gltf"), mesh.join("tree/scene.gltf")];
    if let Some(missing) = scenes.iter().find(|p| !p.is_file()) {
        bail!(
            "bench shafts: default scene {} is missing (looked for in VASTWORLD_DATA)",
            missing.display()
        );
    }
    Ok(scenes)
}

pub fn bench_shafts(a: &BenchShaftsArgs) -> Result<()> {
    use vastworld::passes::shafts::render::ShaftOutput;
    if a.repeats == 0 || a.repeats > 100 {
        bail!("--repeats {}: 1..=100", a.repeats);
    }
    if a.kernel < 3 || a.kernel % 2 == 0 || a.kernel > a.shadow_size {
        bail!("--kernel {}: odd, ≥ 3 and ≤ the shadow-map size", a.kernel);
    }
    let scenes = if a.scenes.is_empty() {
        default_bench_scenes()?
    } else {
        a.scenes.clone()
    };
    let ctx = context(&a.device, false)?;
    let r = ShaftRenderer::new(&ctx)?;
    println!(
        "GPU: {} — stage times are host wall times of separate submissions (median of {}), {}x{}, shadow map {}²",
        ctx.info().name,
        a.repeats,
        a.size.0,
        a.size.1,
        a.shadow_size
    );
    let mut rows = Vec::new();
    for path in &scenes {
        let scene = load_scene(path)?;
        let gs = r.upload(&ctx, &scene, &[])?;
        let (cam, light, sigma) = bench_view(path, &scene, a.size)?;
        let (lo, hi) = scene.bounds();
        let mut f = ShaftFrame::new(cam, light, lo, hi)?;
        f.medium.sigma_t = sigma;
        let pad = (hi - lo) * 0.01;
        let bounds = Bounds {
            min: lo - pad,
            max: hi + pad,
        };
        let noise = NoiseVolume::perlin(a.hetero_size, 8.0, 17)?;
        let blend = BlendVolumes::new(a.hetero_size.min(128), 0.5, 1.0, 1.0)?;
        let vols = GpuHeteroVolumes::upload(&ctx, &noise, &blend)?;
        let hetero_steps = match a.hetero_steps {
            Some(n) => n,
            None if ctx.info().has_loop_limit() => {
                let n = vastworld::passes::shafts::gpu_hetero::max_steps(vols.levels).min(2048) as u32;
                println!(
                    "  heterogeneity reference: {n} steps, the most {} runs with {} noise levels (2048 on other devices)",
                    ctx.info().name,
                    vols.levels
                );
                n
            }
            None => 2048,
        };
        let median_run = |opts: &ShaftOptions, extras: &ShaftExtras<'_>| -> Result<Vec<ShaftOutput>> {
            (0..a.repeats)
                .map(|_| Ok(r.render_with(&ctx, &gs, &f, opts, extras)?))
                .collect()
        };
        let med = |outs: &[ShaftOutput], name: &str| {
            let mut v: Vec<f64> = outs.iter().map(|o| stage_ms(o, name)).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let slices = a.slices.unwrap_or(2 * a.shadow_size);
        let base = ShaftOptions {
            shadow_size: a.shadow_size,
            visibility: Visibility::Epipolar(slices),
            stage_wall: true,
            ..Default::default()
        };
        let none = ShaftExtras::default();
        let pb = indicatif::ProgressBar::new(9);
        pb.set_message(path.display().to_string());
        let full = median_run(
            &ShaftOptions {
                visibility: Visibility::MinMax,
                ..base.clone()
            },
            &none,
        )?;
        pb.inc(1);
        let naive = median_run(
            &ShaftOptions {
                visibility: Visibility::Naive(a.naive),
                ..base.clone()
            },
            &none,
        )?;
        pb.inc(1);
        let epivis = median_run(
            &ShaftOptions {
                visibility: Visibility::Epipolar(slices),
                intermediates: true,
                ..base.clone()
            },
            &none,
        )?;
        let exact = r.render(
            &ctx,
            &gs,
            &f,
            &ShaftOptions {
                intermediates: true,
                visibility: Visibility::MinMax,
                ..base.clone()
            },
        )?;
        let naive_v = r.render(
            &ctx,
            &gs,
            &f,
            &ShaftOptions {
                intermediates: true,
                visibility: Visibility::Naive(a.naive),
                ..base.clone()
            },
        )?;
        let diff = |x: &ShaftOutput, y: &ShaftOutput| {
            let (p, q) = (
                x.visibility.as_ref().expect("asked"),
                y.visibility.as_ref().expect("asked"),
            );
            let d: Vec<f32> = p.data.iter().zip(&q.data).map(|(u, v)| (u - v).abs()).collect();
            let mean = d.iter().sum::<f32>() / d.len() as f32;
            (mean, d.iter().filter(|&&e| e > 0.05).count() as f64 / d.len() as f64)
        };
        let (epi_mean, epi_far) = diff(&epivis[0], &naive_v);
        let (mm_mean, mm_far) = diff(&exact, &naive_v);
        pb.inc(1);
        let radius = ((a.kernel - 1) / 2) as f32;
        let fill = median_run(
            &ShaftOptions {
                occluders: Occluders {
                    fill: Some(radius),
                    ..Default::default()
                },
                ..base.clone()
            },
            &none,
        )?;
        pb.inc(1);
        let epi = median_run(
            &ShaftOptions {
                occluders: Occluders {
                    epipolar: Some(Epipolar::Close(a.kernel)),
                    ..Default::default()
                },
                ..base.clone()
            },
            &none,
        )?;
        pb.inc(1);
        let mut hetero = Vec::new();
        for (steps, down) in [(64, 1), (hetero_steps, 1), (64, 2), (64, 4)] {
            let extras = ShaftExtras {
                lightmap: None,
                tf: None,
                hetero: Some(HeteroStage {
                    volumes: &vols,
                    bounds,
                    steps,
                    downsample: down,
                    sigma: 0.01,
                }),
            };
            hetero.push(((steps, down), med(&median_run(&base, &extras)?, "heterogeneity")));
            pb.inc(1);
        }
        pb.finish_and_clear();
        let vis_mm = med(&full, "visibility (min-max mipmaps)");
        let vis_naive = med(&naive, "visibility (naive)");
        let vis_epi_trav = med(&epivis, "visibility (epipolar 1D min-max)");
        let vis_epi_rect = med(&epivis, "epipolar rectification");
        let vis_epi = vis_epi_trav + vis_epi_rect;
        let c2 = med(&fill, "hole filling (2D closing)");
        let c1 = med(&epi, "epipolar enhancement");
        println!("\n{}", path.display());
        println!("  per stage (default frame: epipolar visibility):");
        let stages: Vec<(String, f64)> = epivis[0]
            .wall
            .iter()
            .map(|t| (t.name.clone(), med(&epivis, &t.name)))
            .collect();
        for (n, ms) in &stages {
            println!("    {n:<36} {ms:>10.2} ms");
        }
        println!(
            "  visibility: naive {} steps {vis_naive:.2} ms vs min-max {vis_mm:.2} ms: {:.1}x (target ≥ 10x)",
            a.naive,
            vis_naive / vis_mm
        );
        println!(
            "  visibility: naive {} steps {vis_naive:.2} ms vs epipolar 1D min-max ({slices} rows) {vis_epi:.2} ms = rectification {vis_epi_rect:.2} + rays {vis_epi_trav:.2}: {:.1}x (rays alone {:.1}x; target ≥ 10x)",
            a.naive,
            vis_naive / vis_epi,
            vis_naive / vis_epi_trav
        );
        println!(
            "  |V̄ − V̄ naive|: 2D min-max mean {mm_mean:.2e} ({:.2} % of pixels > 0.05), epipolar mean {epi_mean:.2e} ({:.2} % > 0.05)",
            100.0 * mm_far,
            100.0 * epi_far
        );
        println!(
            "  closing at kernel {}: 2D (r = {radius}) {c2:.2} ms vs 1D epipolar {c1:.2} ms: {:.1}x (target ≥ 10x)",
            a.kernel,
            c2 / c1
        );
        let h64 = hetero[0].1;
        println!(
            "  heterogeneity: 64 steps {h64:.2} ms vs {} steps {:.2} ms: {:.1}x; at 1/4 pixels {:.2} ms, 1/16 {:.2} ms (incl. upsampling)",
            hetero_steps,
            hetero[1].1,
            hetero[1].1 / h64,
            hetero[2].1,
            hetero[3].1
        );
        rows.push(serde_json::json!({
            "scene": path.display().to_string(),
            "hetero_steps": hetero_steps,
            "stages_ms": stages,
            "visibility_naive_ms": vis_naive, "visibility_minmax_ms": vis_mm, "visibility_ratio": vis_naive / vis_mm,
            "visibility_epipolar_ms": vis_epi, "epipolar_rectification_ms": vis_epi_rect,
            "epipolar_rays_ms": vis_epi_trav, "epipolar_slices": slices, "visibility_epipolar_ratio": vis_naive / vis_epi,
            "minmax_vs_naive_mean_abs": mm_mean, "epipolar_vs_naive_mean_abs": epi_mean,
            "minmax_vs_naive_frac_over_0_05": mm_far, "epipolar_vs_naive_frac_over_0_05": epi_far,
            "closing_2d_ms": c2, "closing_epipolar_ms": c1, "closing_ratio": c2 / c1,
            "hetero_64_ms": h64, "hetero_many_ms": hetero[1].1, "hetero_ratio": hetero[1].1 / h64,
            "hetero_quarter_ms": hetero[2].1, "hetero_sixteenth_ms": hetero[3].1,
        }));
    }
    let report = serde_json::json!({
        "device": ctx.info().name, "size": [a.size.0, a.size.1], "shadow_size": a.shadow_size,
        "naive_steps": a.naive, "kernel": a.kernel, "repeats": a.repeats,
        "rows": rows,
    });
    if let Some(dir) = a.json.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = a.json.clone();
    image_io::write_atomic(
        &a.json,
        |w| serde_json::to_writer_pretty(w, &report).map_err(std::io::Error::other),
        |source| image_io::ImageIoError::Io { path: json, source },
    )?;
    println!("\nwrote {}", a.json.display());
    Ok(())
}

/// examples/shafts/sunset_tf.json, the demo's stylized transfer function.
const SUNSET_TF: &str = include_str!("../../examples/shafts/sunset_tf.json");

/// `make demo`: light shafts of the embedded courtyard, sun through the trees and arches:
/// physically based (out/courtyard_shafts.png) and stylized — holes filled, silhouettes
/// dilated along epipolar lines, noise holes, a sunset transfer function
/// (out/courtyard_shafts_stylized.png).
pub fn demo_shafts(device: &DeviceSelector, dag: &std::path::Path, out: &std::path::Path) -> Result<()> {
    // The TF is compiled in and written beside the images (an example to edit), so the
    // demo needs no file of the source tree.
    let tf = out.join("sunset_tf.json");
    super::write_together(vec![(
        tf.clone(),
        Box::new(|p: &std::path::Path| Ok(std::fs::write(p, SUNSET_TF)?)),
    )])?;
    let base = ShaftArgs {
        scene: PathBuf::from("@courtyard"),
        light_dir: Vec3::new(0.5, 0.8, -0.4),
        eye: Some(Vec3::new(8.0, 3.0, 9.0)),
        target: Some(Vec3::new(0.0, 2.0, 0.0)),
        up: Vec3::Y,
        fovy: 60.0,
        size: (480, 320),
        shadow_size: 1024,
        naive: None,
        minmax_2d: false,
        epipolar_slices: None,
        sigma_t: Some(0.12),
        albedo: 0.8,
        g: 0.6,
        light_radiance: 5.0,
        sun: 2.5,
        bias: 2e-3,
        fill: None,
        epipolar_dilate: None,
        epipolar_close: None,
        holes: None,
        holes_grid: 8.0,
        holes_seed: 1,
        holes_angle: None,
        holes_materials: vec![],
        tf: None,
        probe: vec![],
        time: 0.0,
        hetero: None,
        hetero_steps: 64,
        hetero_res: 2,
        hetero_size: 128,
        hetero_blend: Vec3::new(0.5, 1.0, 1.0),
        lightmap_strokes: None,
        camera_path: None,
        light_path: None,
        device: device.clone(),
        validation: true,
        timings: false,
        stage_wall: true,
        exr: None,
        output: out.join("courtyard_shafts.png"),
    };
    shafts_cmd(&base)?;
    shafts_cmd(&ShaftArgs {
        fill: Some(2.0),
        epipolar_dilate: Some(10),
        holes: Some((2.0, 4, 0.5, 0.35)),
        tf: Some(tf.clone()),
        output: out.join("courtyard_shafts_stylized.png"),
        ..base.clone()
    })?;
    // The same courtyard as a voxel DAG: its shadow map and G-buffer ray cast; the frame is
    // in grid units, so σt per voxel is the mesh's per world unit over the grid scale.
    let scale = vastworld::dag::format::load(dag)?.grid.scale;
    shafts_cmd(&ShaftArgs {
        scene: dag.to_path_buf(),
        sigma_t: base.sigma_t.map(|s| (s as f64 / scale) as f32),
        fill: Some(2.0),
        tf: Some(tf),
        output: out.join("courtyard_dag_shafts.png"),
        ..base
    })
}

/// `--lightmap-strokes`: painted target radiance per view.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LightMapStrokes {
    /// Light-map side (texels over the light's view).
    #[serde(default = "default_lm_size")]
    lightmap_size: u32,
    /// Ray-marching steps of T and of the final in-scattering.
    #[serde(default = "default_lm_steps")]
    steps: u32,
    #[serde(default = "default_lm_iterations")]
    iterations: usize,
    #[serde(default = "default_lm_tolerance")]
    tolerance: f64,
    views: Vec<StrokeView>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StrokeView {
    eye: [f32; 3],
    target: [f32; 3],
    #[serde(default)]
    fovy: Option<f32>,
    /// PNG (relative to the JSON file): pixels with alpha ≥ 128 are constraints whose
    /// target in-scattered radiance is `scale` × the pixel's linear luminance.
    mask: PathBuf,
    #[serde(default = "default_scale")]
    scale: f32,
}

fn default_lm_size() -> u32 {
    32
}
fn default_lm_steps() -> u32 {
    32
}
fn default_lm_iterations() -> usize {
    200
}
fn default_lm_tolerance() -> f64 {
    1e-4
}
fn default_scale() -> f32 {
    1.0
}

/// Solves min ½‖Tx − b‖² on the GPU (CGLS) for the light map x from the painted views.
#[allow(clippy::too_many_arguments)]
fn optimize_lightmap(
    a: &ShaftArgs,
    path: &std::path::Path,
    scene: &ShaftScene,
    ctx: &GpuContext,
    r: &ShaftRenderer,
    gs: &vastworld::passes::shafts::render::ShaftGpuScene,
    opts: &ShaftOptions,
) -> Result<(vastworld::passes::shafts::gpu_map::GpuMap, u32)> {
    use vastworld::passes::shafts::gpu_lightmap::LightMapPass;
    use vastworld::passes::shafts::lightmap::{LightTransport, rays_from_pixels};
    use vastworld::passes::shafts::map::Map;
    use vastworld::passes::shafts::shadow_map::ShadowMap;
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let spec: LightMapStrokes =
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: light-map strokes: {e}", path.display()))?;
    if !(1..=1024).contains(&spec.lightmap_size) || !(1..=4096).contains(&spec.steps) {
        bail!("{}: lightmap_size must be 1..=1024 and steps 1..=4096", path.display());
    }
    if spec.views.is_empty() || spec.iterations == 0 || !(spec.tolerance > 0.0 && spec.tolerance.is_finite()) {
        bail!(
            "{}: needs ≥ 1 view, iterations ≥ 1 and a finite tolerance > 0",
            path.display()
        );
    }
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let (mut rays, mut b) = (Vec::new(), Vec::new());
    let mut shadow: Option<(vastworld::passes::shafts::shadow_map::LightView, Map)> = None;
    let mut frame0 = None;
    for (k, v) in spec.views.iter().enumerate() {
        let mask_path = dir.join(&v.mask);
        let img = image::open(&mask_path)
            .with_context(|| format!("{}: view {k}: mask {}", path.display(), mask_path.display()))?
            .to_rgba8();
        if !v.scale.is_finite() || v.scale < 0.0 {
            bail!("{}: view {k}: scale must be finite and ≥ 0", path.display());
        }
        let cam = Camera::look_at(
            Vec3::from(v.eye),
            Vec3::from(v.target),
            a.up,
            v.fovy.unwrap_or(a.fovy),
            img.width(),
            img.height(),
        )
        .with_context(|| format!("{}: view {k}", path.display()))?;
        let f = a.frame(scene, cam)?;
        let out = r.render(
            ctx,
            gs,
            &f,
            &ShaftOptions {
                intermediates: true,
                ..opts.clone()
            },
        )?;
        let depth = out.depth.expect("asked for intermediates");
        let ray_len = Map::from_fn(img.width(), img.height(), |i, j| f.ray_length(i, j, depth.get(i, j)))?;
        let mut pixels = Vec::new();
        for (i, j, p) in img.enumerate_pixels() {
            if p[3] >= 128 {
                pixels.push((i, j));
                let lin = |c: u8| vastworld::image_io::srgb_to_linear(c as f32 / 255.0);
                let lum = 0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2]);
                b.push(v.scale * lum / f.light_radiance.max(1e-12));
            }
        }
        rays.extend(rays_from_pixels(&cam, &ray_len, &pixels)?);
        if shadow.is_none() {
            shadow = Some((f.light, out.scatter_shadow.expect("asked for intermediates")));
            frame0 = Some(f);
        }
    }
    if rays.is_empty() {
        bail!("{}: the masks mark no constraint pixel (alpha ≥ 128)", path.display());
    }
    let (light, depth) = shadow.expect("at least one view");
    let f = frame0.expect("at least one view");
    let sm = ShadowMap { light, depth };
    let n = spec.lightmap_size;
    let lt = LightTransport::new(&sm, f.medium, n, n, spec.steps, f.bias, rays)?;
    let pass = LightMapPass::new(ctx)?;
    let mut t = pass.build(ctx, &lt)?;
    let x0 = vec![1.0f32; (n * n) as usize];
    let sol = pass.solve(ctx, &mut t, &b, &x0, spec.iterations, spec.tolerance)?;
    println!(
        "light map {n}x{n} from {} constraint pixels in {} views: CG {} iterations, residual {:.3e} -> {:.3e}",
        b.len(),
        spec.views.len(),
        sol.iterations,
        sol.residuals.first().copied().unwrap_or(f64::NAN),
        sol.residuals.last().copied().unwrap_or(f64::NAN)
    );
    // Negative light is not light: clamp (the solve is unconstrained).
    let x: Vec<f32> = sol.x.iter().map(|v| v.max(0.0)).collect();
    let map = Map {
        width: n,
        height: n,
        data: x,
    };
    Ok((
        vastworld::passes::shafts::gpu_map::GpuMap::upload(ctx, "light map", &map)?,
        spec.steps,
    ))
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
