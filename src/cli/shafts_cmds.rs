//! `vastworld shafts` and `vastworld bench shafts`: stylized light shafts (seed ch. 5).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::Vec3;
use vastworld::camera::{Camera, parse_vec3};
use vastworld::gpu::{ContextOptions, DeviceSelector, GpuContext, InstanceOptions};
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

use super::voxel_cmds::{parse_camera_path, parse_size};

#[derive(Args, Clone)]
pub struct ShaftArgs {
    /// Scene: .gltf/.glb/.obj/.vox or @courtyard.
    pub scene: PathBuf,
    /// Direction toward the sun.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0.3,1,0.2")]
    pub light_dir: Vec3,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, required_unless_present = "camera_path")]
    pub eye: Option<Vec3>,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, required_unless_present = "camera_path")]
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
    /// Naive ray marching with N steps instead of min–max mipmaps.
    #[arg(long)]
    pub naive: Option<u32>,
    /// Extinction σt (1/scene unit), scattering albedo ρ, Henyey–Greenstein g.
    #[arg(long, default_value_t = 0.05)]
    pub sigma_t: f32,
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
    /// Side of the 3D Perlin noise volume (the seed's is 256).
    #[arg(long, default_value_t = 256)]
    pub hetero_size: u32,
    /// Default blending volumes: heterogeneity α, noise frequency f (mip level), intensity I.
    #[arg(long, value_parser = parse_vec3, default_value = "0.5,1,1")]
    pub hetero_blend: Vec3,
    /// Render OUT_0000.png, … from a CSV camera path (eye, target[, fovy] per line).
    #[arg(long)]
    pub camera_path: Option<PathBuf>,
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
    let scene = vastworld::scene::load(path)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    ShaftScene::from_scene(&scene.data).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn context(device: &DeviceSelector, validation: bool) -> Result<GpuContext> {
    GpuContext::new(&ContextOptions {
        instance: InstanceOptions {
            validation,
            sync_validation: validation,
        },
        device: device.clone(),
        force_staging: false,
    })
    .context("creating the GPU context")
}

impl ShaftArgs {
    pub fn frame(&self, scene: &ShaftScene, cam: Camera) -> Result<ShaftFrame> {
        let (lo, hi) = scene.bounds();
        let mut f = ShaftFrame::new(cam, self.light_dir, lo, hi)?;
        f.medium.sigma_t = self.sigma_t;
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
            visibility: match self.naive {
                Some(n) => Visibility::Naive(n),
                None => Visibility::MinMax,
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

fn numbered(p: &std::path::Path, i: usize) -> PathBuf {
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

pub fn shafts_cmd(a: &ShaftArgs) -> Result<()> {
    let opts = a.options()?;
    let scene = load_scene(&a.scene)?;
    let (w, h) = a.size;
    let cams: Vec<Camera> = match &a.camera_path {
        None => vec![Camera::look_at(
            a.eye.context("--eye is required")?,
            a.target.context("--target is required")?,
            a.up,
            a.fovy,
            w,
            h,
        )?],
        Some(p) => parse_camera_path(p, a.fovy)?
            .into_iter()
            .map(|(e, t, fovy)| Ok(Camera::look_at(e, t, a.up, fovy, w, h)?))
            .collect::<Result<_>>()?,
    };
    let frames: Vec<ShaftFrame> = cams.into_iter().map(|c| a.frame(&scene, c)).collect::<Result<_>>()?;
    let tf = a.tf.as_ref().map(|p| load_tf(p, a.time)).transpose()?;
    let hetero = match &a.hetero {
        Some(p) => Some(HeteroInput::load(a, p, &scene, &frames[0].camera)?),
        None => None,
    };
    let ctx = context(&a.device, a.validation)?;
    let r = ShaftRenderer::new(&ctx)?;
    let gs = r.upload(&ctx, &scene, &a.holes_materials)?;
    let gtf = tf.as_ref().map(|t| GpuTf::upload(&ctx, t)).transpose()?;
    let gvol = hetero
        .as_ref()
        .map(|h| GpuHeteroVolumes::upload(&ctx, &h.noise, &h.blend))
        .transpose()?;
    println!("GPU: {}; {} triangles", ctx.info().name, scene.indices.len() / 3);
    for (i, f) in frames.iter().enumerate() {
        let extras = ShaftExtras {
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
        let px: Vec<[f32; 4]> = out.color.iter().map(|c| c.to_array()).collect();
        let path = if a.camera_path.is_some() {
            numbered(&a.output, i)
        } else {
            a.output.clone()
        };
        image_io::write_png_linear(&path, w, h, &px)?;
        if let Some(e) = &a.exr {
            let e = if a.camera_path.is_some() {
                numbered(e, i)
            } else {
                e.clone()
            };
            image_io::write_exr_rgba(&e, w, h, &px)?;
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
    }
    Ok(())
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
        blend.paint(&bounds, cam, &strokes);
        eprintln!(
            "heterogeneity: {}³ noise volume, {} strokes painted in {:.2} s",
            a.hetero_size,
            strokes.strokes.len(),
            t0.elapsed().as_secs_f64()
        );
        Ok(Self { noise, blend, bounds })
    }
}
