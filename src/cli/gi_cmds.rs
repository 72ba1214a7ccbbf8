//! `vastworld gi` (instant radiosity with MegaViews shadow maps of the VPLs) and
//! `vastworld particles` (glowing particles shadowed by their omnidirectional maps).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use glam::Vec3;

use vastworld::camera::Camera;
use vastworld::dag::Dag;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::{DeviceSelector, GpuContext};
use vastworld::passes::megaviews::View;
use vastworld::passes::radiosity::gpu_gather::render_gi_gpu;
use vastworld::passes::radiosity::gpu_particles::render_particles_gpu;
use vastworld::passes::radiosity::maps::{GpuMapMaker, MapMethod};
use vastworld::passes::radiosity::particles::ParticleOptions;
use vastworld::passes::radiosity::vpl::{Light, VplOptions};
use vastworld::passes::radiosity::{GiScene, RadiosityOptions, RadiosityPass};

use super::views_cmds::load_dag;
use super::voxel_cmds::{Space, parse_size};

pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|c| c.trim().parse::<f32>().map_err(|e| format!("`{s}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(x, y, z)),
        _ => Err(format!("`{s}`: expected three finite numbers X,Y,Z")),
    }
}

/// The light of `gi`, `particles`, and of the VPL distributions of `views` / `bench views`:
/// a sun by default, a spot light with --spot.
#[derive(Args, Clone, Debug)]
pub struct LightArgs {
    /// Direction towards the sun (world = grid axes). How much of the scene it lights
    /// decides how close the VPLs are, hence how much MegaViews can share.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0.35,1,0.25")]
    pub light_dir: Vec3,
    /// A spot light at X,Y,Z (grid units; `gi`/`particles`: in --space) instead of the sun.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub spot: Option<Vec3>,
    /// The spot's axis.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0,-1,0")]
    pub spot_dir: Vec3,
    /// The spot's cone half angle in degrees, (0, 180].
    #[arg(long, default_value_t = 60.0)]
    pub spot_angle: f32,
}

impl Default for LightArgs {
    fn default() -> Self {
        Self {
            light_dir: Vec3::new(0.35, 1.0, 0.25),
            spot: None,
            spot_dir: Vec3::NEG_Y,
            spot_angle: 60.0,
        }
    }
}

impl LightArgs {
    /// The light, with `color` as the sun's irradiance; a spot's intensity is set so that a
    /// surface facing it where its axis first hits the scene receives `color` (intensity =
    /// color · d², d = that distance; the spot's own position if the axis hits nothing).
    pub fn light(&self, dag: &Dag, pos_to_grid: impl Fn(Vec3) -> Vec3, color: Vec3) -> Result<Light> {
        let check = |l: Light| l.checked().map_err(|e| anyhow::anyhow!("{e}"));
        let Some(p) = self.spot else {
            let to_light = self.light_dir.try_normalize().context("--light-dir must not be zero")?;
            return check(Light {
                to_light,
                color,
                spot: None,
            });
        };
        let pos = pos_to_grid(p);
        let axis = self.spot_dir.try_normalize().context("--spot-dir must not be zero")?;
        if !(self.spot_angle > 0.0 && self.spot_angle <= 180.0) {
            bail!("--spot-angle must be in (0, 180] degrees (got {})", self.spot_angle);
        }
        let d = dag.trace(pos, axis, 0.0, 0.0).map_or(1.0, |h| h.t.max(1.0));
        check(Light::spot(pos, axis, self.spot_angle.to_radians(), color * d * d))
    }

    /// How the VPLs' light is described in bench headers.
    pub fn describe(&self) -> String {
        match self.spot {
            None => format!("a sun towards {}", self.light_dir),
            Some(p) => format!("a spot at {p} along {}, {}° half angle", self.spot_dir, self.spot_angle),
        }
    }
}

/// Camera and scene arguments shared by `gi` and `particles`.
#[derive(Args, Clone)]
pub struct ShotArgs {
    /// A .vwdag (up to 17 levels: the DAG is the MegaViews scene hierarchy), or a mesh/.vox
    /// voxelized at --levels.
    pub scene: PathBuf,
    /// Levels when voxelizing; default: a .vox's smallest level count that holds it, as
    /// `build` uses, and 9 for a mesh.
    #[arg(long)]
    pub levels: Option<u32>,
    /// Camera position and target (without both, the view frames the scene's bounds).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub eye: Option<Vec3>,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub target: Option<Vec3>,
    /// Units of --eye / --target: world (the scene's own) or grid (voxels).
    #[arg(long, value_enum, default_value = "world")]
    pub space: Space,
    #[arg(long, default_value_t = 60.0)]
    pub fovy: f32,
    #[arg(long, value_parser = parse_size, default_value = "640x400")]
    pub size: (u32, u32),
    #[command(flatten)]
    pub light: LightArgs,
    /// Map resolution per hemisphere (power of two).
    #[arg(long, default_value_t = 16)]
    pub view_res: u32,
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the stage times.
    #[arg(long)]
    pub timings: bool,
    #[arg(long, default_value = "auto")]
    pub device: DeviceSelector,
    #[arg(long)]
    pub validation: bool,
}

#[derive(Args)]
pub struct GiArgs {
    #[command(flatten)]
    pub shot: ShotArgs,
    /// How the VPLs' shadow maps are made: MegaViews (one frame with the VPLs), or the
    /// ManyLoDs or brute-force baseline (a submission of their own), to compare the GI.
    #[arg(long, value_enum, default_value = "megaviews")]
    pub maps: MapsArg,
    /// VPL budget (the light rays are a square grid, so a few fewer may be made).
    #[arg(long, default_value_t = 16384)]
    pub vpls: u32,
    /// 1: VPLs where light rays hit; 4: each light ray bounces, one VPL per bounce.
    #[arg(long, default_value_t = 1)]
    pub bounces: u32,
    /// VPLs gathered per pixel (of those that survive the hierarchical culling).
    #[arg(long, default_value_t = 64)]
    pub vpl_samples: u32,
    /// Ignore VPLs farther than this (grid units).
    #[arg(long)]
    pub distance_cutoff: Option<f32>,
    /// Turn the cross bilateral filter of the indirect light off.
    #[arg(long)]
    pub no_bilateral: bool,
    /// Also write the indirect light alone (filtered) here.
    #[arg(long)]
    pub indirect: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MapsArg {
    Megaviews,
    Manylods,
    Brute,
}

#[derive(Args)]
pub struct ParticlesArgs {
    #[command(flatten)]
    pub shot: ShotArgs,
    #[arg(long, default_value_t = 256)]
    pub count: u32,
    /// Animation time (the particles drift along loops).
    #[arg(long, default_value_t = 0.0)]
    pub time: f32,
    /// Glow radius (grid units).
    #[arg(long, default_value_t = 8.0)]
    pub radius: f32,
    /// Glow intensity (falls off as 1/d² inside the radius).
    #[arg(long, default_value_t = 4.0)]
    pub intensity: f32,
    /// Radius of the emissive spot drawn at each particle (grid units).
    #[arg(long, default_value_t = 0.35)]
    pub spot_radius: f32,
    #[arg(long, default_value_t = 1)]
    pub seed: u32,
    /// Unshadowed glow (for comparison).
    #[arg(long)]
    pub no_shadows: bool,
}

struct Shot {
    dag: Dag,
    ctx: GpuContext,
    pass: RadiosityPass,
    scene: GiScene,
    maker: GpuMapMaker,
    camera: Camera,
    light: Light,
}

/// `brute_force`: the maps will be made by brute force (the DAG scene then holds its leaves).
fn prepare(s: &ShotArgs, brute_force: bool) -> Result<Shot> {
    let dag = load_dag(&s.scene, s.levels, 9)?;
    let to_grid = |v: Vec3| match s.space {
        Space::World => dag.grid.to_grid(v.as_dvec3()).as_vec3(),
        Space::Grid => v,
    };
    let (eye, target) = match super::eye_target(s.eye, s.target)? {
        Some((e, t)) => (to_grid(e), to_grid(t)),
        None => super::frame_dag(&dag, s.fovy, s.size, s.space == Space::World),
    };
    let camera = Camera::look_at(eye, target, Vec3::Y, s.fovy, s.size.0, s.size.1)?;
    let light = s.light.light(&dag, to_grid, Light::default().color)?;
    let ctx = super::gpu_context(&s.device, s.validation)?;
    let pass = RadiosityPass::new(&ctx)?;
    let scene = GiScene::upload(&ctx, &dag, EncodeOptions::all())?;
    let maker = GpuMapMaker::from_dag(&ctx, &dag, EncodeOptions::all(), brute_force)?;
    Ok(Shot {
        dag,
        ctx,
        pass,
        scene,
        maker,
        camera,
        light,
    })
}

fn print_timings(t: &[vastworld::gpu::Timing], total_ms: f64) {
    for x in t {
        println!("  {:<24} {:>10.2} ms", x.name, x.ms);
    }
    println!("  {:<24} {:>10.2} ms (host)", "total", total_ms);
}

pub fn gi_cmd(a: &GiArgs) -> Result<()> {
    let s = &a.shot;
    let shot = prepare(s, a.maps == MapsArg::Brute)?;
    let mut opts = RadiosityOptions {
        light: shot.light,
        bounces: a.bounces,
        vpl_count: a.vpls,
        vpl_samples: a.vpl_samples,
        distance_cutoff: a.distance_cutoff,
        map_res: s.view_res,
        ambient: 0.03,
        background: Vec3::new(0.55, 0.7, 0.9),
        maps: match a.maps {
            MapsArg::Megaviews => MapMethod::MegaViews,
            MapsArg::Manylods => MapMethod::ManyLoDs,
            MapsArg::Brute => MapMethod::BruteForce,
        },
        ..Default::default()
    };
    if a.no_bilateral {
        opts.bilateral = None;
    }
    opts.check().map_err(|e| anyhow::anyhow!("{e}"))?;
    let t = Instant::now();
    let img = render_gi_gpu(
        &shot.ctx,
        &shot.pass,
        &shot.scene,
        Some(&shot.maker),
        &shot.dag,
        &shot.camera,
        &opts,
    )?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    println!(
        "{} VPLs, {} samples per pixel: {ms:.1} ms",
        img.vpl_count, a.vpl_samples
    );
    if s.timings {
        print_timings(&img.timings, ms);
    }
    let (w, h) = (img.width, img.height);
    let mut outputs: Vec<super::Output> = vec![(
        s.output.clone(),
        Box::new(|p: &std::path::Path| Ok(vastworld::image_io::write_png_linear(p, w, h, &img.color)?)),
    )];
    if let Some(p) = &a.indirect {
        outputs.push((
            p.clone(),
            Box::new(|p: &std::path::Path| Ok(vastworld::image_io::write_png_linear(p, w, h, &img.filtered)?)),
        ));
    }
    super::write_together(outputs)?;
    println!("wrote {}", s.output.display());
    Ok(())
}

pub fn particles_cmd(a: &ParticlesArgs) -> Result<()> {
    let s = &a.shot;
    if a.count == 0 {
        bail!("--count must be ≥ 1");
    }
    let shot = prepare(s, false)?;
    let opts = ParticleOptions {
        count: a.count,
        seed: a.seed,
        time: a.time,
        radius: a.radius,
        intensity: a.intensity,
        spot_radius: a.spot_radius,
        shadows: !a.no_shadows,
        map_res: s.view_res,
        light: Some(Light {
            color: shot.light.color * 0.25,
            ..shot.light
        }),
        background: Vec3::new(0.02, 0.02, 0.05),
        ..Default::default()
    };
    let t = Instant::now();
    let img = render_particles_gpu(
        &shot.ctx,
        &shot.pass,
        &shot.scene,
        Some(&shot.maker),
        &shot.dag,
        &shot.camera,
        &opts,
    )?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    println!("{} particles: {ms:.1} ms", a.count);
    if s.timings {
        println!("  {:<24} {:>10.2} ms (host)", "total", ms);
    }
    vastworld::image_io::write_png_linear(&s.output, img.width, img.height, &img.color)?;
    println!("wrote {}", s.output.display());
    Ok(())
}

/// VPLs generated on the GPU from `light` (1 or 4 bounces), as views (none when every
/// light ray missed).
pub fn vpl_views(ctx: &GpuContext, dag: &Dag, count: u32, bounces: u32, light: Light, seed: u32) -> Result<Vec<View>> {
    let scene = GiScene::upload(ctx, dag, EncodeOptions::all())?;
    let pass = RadiosityPass::new(ctx)?;
    let opts = VplOptions {
        light,
        vpl_count: count,
        bounces,
        seed,
        ..Default::default()
    };
    let mut vpls = pass.generate_vpls(ctx, &scene, dag, &opts)?;
    // Possibly none: a coarse light grid can miss a small scene; the caller densifies it.
    Ok(vpls.views(ctx)?)
}

/// `make demo`: the courtyard with instant radiosity (out/courtyard_gi.png) and with glowing
/// particles (out/courtyard_particles.png), both shadowed by MegaViews maps.
pub fn demo_gi(device: &DeviceSelector, dag: &std::path::Path, out: &std::path::Path) -> Result<()> {
    let shot = |output: &str| ShotArgs {
        scene: dag.to_path_buf(),
        levels: None,
        eye: Some(Vec3::new(8.0, 5.0, 9.0)),
        target: Some(Vec3::new(0.0, 0.8, 0.0)),
        space: Space::World,
        fovy: 60.0,
        size: (480, 320),
        light: LightArgs::default(),
        view_res: 16,
        output: out.join(output),
        timings: true,
        device: device.clone(),
        validation: false,
    };
    gi_cmd(&GiArgs {
        shot: shot("courtyard_gi.png"),
        maps: MapsArg::Megaviews,
        vpls: 16384,
        bounces: 1,
        vpl_samples: 64,
        distance_cutoff: None,
        no_bilateral: false,
        indirect: Some(out.join("courtyard_gi_indirect.png")),
    })?;
    particles_cmd(&ParticlesArgs {
        shot: shot("courtyard_particles.png"),
        count: 96,
        time: 1.5,
        radius: 64.0,
        intensity: 3000.0,
        spot_radius: 2.0,
        seed: 1,
        no_shadows: false,
    })
}
