//! `vastworld gi` (instant radiosity with MegaViews shadow maps of the VPLs) and
//! `vastworld particles` (glowing particles shadowed by their omnidirectional maps).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::Vec3;

use vastworld::camera::Camera;
use vastworld::dag::Dag;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::{DeviceSelector, GpuContext};
use vastworld::passes::megaviews::View;
use vastworld::passes::radiosity::gpu_gather::render_gi_gpu;
use vastworld::passes::radiosity::gpu_particles::render_particles_gpu;
use vastworld::passes::radiosity::maps::GpuMapMaker;
use vastworld::passes::radiosity::particles::ParticleOptions;
use vastworld::passes::radiosity::vpl::{DirectionalLight, VplOptions};
use vastworld::passes::radiosity::{GiScene, RadiosityOptions, RadiosityPass};

use super::views_cmds::{load_dag, scene_tree};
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

/// Camera and scene arguments shared by `gi` and `particles`.
#[derive(Args, Clone)]
pub struct ShotArgs {
    /// A .vwdag, or a mesh/.vox voxelized at --levels (≤ 11: the scene hierarchy is expanded).
    pub scene: PathBuf,
    #[arg(long, default_value_t = 9)]
    pub levels: u32,
    #[arg(long, value_parser = parse_vec3)]
    pub eye: Vec3,
    #[arg(long, value_parser = parse_vec3)]
    pub target: Vec3,
    /// Units of --eye / --target: world (the scene's own) or grid (voxels).
    #[arg(long, value_enum, default_value = "world")]
    pub space: Space,
    #[arg(long, default_value_t = 60.0)]
    pub fovy: f32,
    #[arg(long, value_parser = parse_size, default_value = "640x400")]
    pub size: (u32, u32),
    /// Direction towards the sun (world = grid axes).
    #[arg(long, value_parser = parse_vec3, default_value = "0.35,1,0.25")]
    pub light_dir: Vec3,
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
    light: DirectionalLight,
}

fn prepare(s: &ShotArgs) -> Result<Shot> {
    let dag = load_dag(&s.scene, s.levels)?;
    let tree = scene_tree(&dag)?;
    let to_grid = |v: Vec3| match s.space {
        Space::World => dag.grid.to_grid(v.as_dvec3()).as_vec3(),
        Space::Grid => v,
    };
    let camera = Camera::look_at(to_grid(s.eye), to_grid(s.target), Vec3::Y, s.fovy, s.size.0, s.size.1)?;
    let to_light = s.light_dir.try_normalize().context("--light-dir must not be zero")?;
    let ctx = super::gpu_context(&s.device, s.validation)?;
    let pass = RadiosityPass::new(&ctx)?;
    let scene = GiScene::upload(&ctx, &dag, EncodeOptions::all())?;
    let maker = GpuMapMaker::new(&ctx, &tree)?;
    Ok(Shot {
        dag,
        ctx,
        pass,
        scene,
        maker,
        camera,
        light: DirectionalLight {
            to_light,
            ..Default::default()
        },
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
    let shot = prepare(s)?;
    let mut opts = RadiosityOptions {
        light: shot.light,
        bounces: a.bounces,
        vpl_count: a.vpls,
        vpl_samples: a.vpl_samples,
        distance_cutoff: a.distance_cutoff,
        map_res: s.view_res,
        ambient: 0.03,
        background: Vec3::new(0.55, 0.7, 0.9),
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
    vastworld::image_io::write_png_linear(&s.output, img.width, img.height, &img.color)?;
    if let Some(p) = &a.indirect {
        vastworld::image_io::write_png_linear(p, img.width, img.height, &img.filtered)?;
    }
    println!("wrote {}", s.output.display());
    Ok(())
}

pub fn particles_cmd(a: &ParticlesArgs) -> Result<()> {
    let s = &a.shot;
    if a.count == 0 {
        bail!("--count must be ≥ 1");
    }
    let shot = prepare(s)?;
    let opts = ParticleOptions {
        count: a.count,
        seed: a.seed,
        time: a.time,
        radius: a.radius,
        intensity: a.intensity,
        spot_radius: a.spot_radius,
        shadows: !a.no_shadows,
        map_res: s.view_res,
        light: Some(DirectionalLight {
            color: Vec3::splat(0.25),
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

/// VPLs generated on the GPU from a sun at `to_light` (1 or 4 bounces), as views.
pub fn vpl_views(
    ctx: &GpuContext,
    dag: &Dag,
    count: u32,
    bounces: u32,
    to_light: Vec3,
    seed: u32,
) -> Result<Vec<View>> {
    let scene = GiScene::upload(ctx, dag, EncodeOptions::all())?;
    let pass = RadiosityPass::new(ctx)?;
    let opts = VplOptions {
        light: DirectionalLight {
            to_light: to_light.normalize(),
            ..Default::default()
        },
        vpl_count: count,
        bounces,
        seed,
        ..Default::default()
    };
    let mut vpls = pass.generate_vpls(ctx, &scene, dag, &opts)?;
    let views = vpls.views(ctx)?;
    if views.is_empty() {
        bail!("the light made no VPLs (does --light-dir reach the scene?)");
    }
    Ok(views)
}

/// `make demo`: the courtyard with instant radiosity (out/courtyard_gi.png) and with glowing
/// particles (out/courtyard_particles.png), both shadowed by MegaViews maps.
pub fn demo_gi(device: &DeviceSelector, dag: &std::path::Path, out: &std::path::Path) -> Result<()> {
    let shot = |output: &str| ShotArgs {
        scene: dag.to_path_buf(),
        levels: 10,
        eye: Vec3::new(8.0, 5.0, 9.0),
        target: Vec3::new(0.0, 0.8, 0.0),
        space: Space::World,
        fovy: 60.0,
        size: (480, 320),
        light_dir: Vec3::new(0.35, 1.0, 0.25),
        view_res: 16,
        output: out.join(output),
        timings: true,
        device: device.clone(),
        validation: false,
    };
    gi_cmd(&GiArgs {
        shot: shot("courtyard_gi.png"),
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
