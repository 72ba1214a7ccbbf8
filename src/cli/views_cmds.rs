//! `vastworld views`: many low-resolution omnidirectional depth maps of a scene at once, by
//! MegaViews or one of its baselines, written as an EXR atlas.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use glam::Vec3;

use vastworld::dag::Dag;
use vastworld::gpu::{DeviceSelector, GpuContext};
use vastworld::passes::megaviews::gpu::{GpuFrame, GpuOptions, GpuSceneTree, GpuViews, MegaViewsGpu, Method};
use vastworld::passes::megaviews::{SceneTree, View, ViewTree};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Distribution {
    /// Omnidirectional views at uniform random empty cells of the scene's bounding box.
    Random,
    /// Hemispherical VPLs on the surfaces lit by the sun (1 bounce).
    Vpl1,
    /// VPLs of up to 4 bounces.
    Vpl4,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    Megaviews,
    Manylods,
    Brute,
}

impl MethodArg {
    pub fn method(self) -> Method {
        match self {
            MethodArg::Megaviews => Method::MegaViews,
            MethodArg::Manylods => Method::ManyLods,
            MethodArg::Brute => Method::BruteForce,
        }
    }
}

/// Scene and view options shared by `views` and `bench views`.
#[derive(Args, Clone)]
pub struct SceneArgs {
    /// A .vwdag, or a mesh/.vox voxelized at --levels.
    pub scene: PathBuf,
    /// Levels when voxelizing a mesh (≤ 10: the scene hierarchy is expanded in memory).
    #[arg(long, default_value_t = 10)]
    pub levels: u32,
    /// Map resolution per hemisphere (power of two).
    #[arg(long, default_value_t = 16)]
    pub view_res: u32,
    /// View placement.
    #[arg(long, value_enum, default_value = "random")]
    pub distribution: Distribution,
    /// Seed of the view placement.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pair queue memory in MiB (two ping-pong queues and the render list); a frame that
    /// would overflow it runs in several passes.
    #[arg(long, default_value_t = 512)]
    pub max_queue_mb: u64,
    /// Memory for the view nodes' maps in MiB.
    #[arg(long, default_value_t = 8192)]
    pub max_map_mb: u64,
    #[arg(long, default_value = "auto")]
    pub device: DeviceSelector,
    /// Khronos validation layer on.
    #[arg(long)]
    pub validation: bool,
}

#[derive(Args)]
pub struct ViewsArgs {
    #[command(flatten)]
    pub common: SceneArgs,
    /// Number of views.
    #[arg(long, default_value_t = 4096)]
    pub views: u32,
    #[arg(long, value_enum, default_value = "megaviews")]
    pub method: MethodArg,
    /// EXR atlas of the fused maps (front | back hemisphere per tile, depth in grid units).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Views in the atlas (the first ones).
    #[arg(long, default_value_t = 1024)]
    pub atlas_views: u32,
    /// Print the stages, pair counts per iteration and memory per component.
    #[arg(long)]
    pub timings: bool,
}

/// Loads a .vwdag, or voxelizes any other scene file at `levels`.
pub fn load_dag(path: &Path, levels: u32) -> Result<Dag> {
    if path.extension().is_some_and(|e| e == "vwdag") {
        return vastworld::dag::format::load(path).with_context(|| format!("loading {}", path.display()));
    }
    let p = super::voxel_cmds::prepare(path, Some(levels))?;
    super::voxel_cmds::with_source(&p, |src, grid| {
        vastworld::dag::build::build(src, grid, &Default::default()).map_err(anyhow::Error::from)
    })
}

/// The scene hierarchy of a DAG (levels ≤ 10).
pub fn scene_tree(dag: &Dag) -> Result<SceneTree> {
    SceneTree::from_dag(dag).map_err(|e| anyhow::anyhow!("scene hierarchy: {e}"))
}

/// Deterministic xorshift for view placement.
pub struct Rng(pub u64);
impl Rng {
    pub fn f(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// `count` views of the given distribution inside the scene grid.
pub fn make_views(scene: &SceneTree, dist: Distribution, count: u32, seed: u64) -> Result<Vec<View>> {
    if count == 0 {
        bail!("--views must be ≥ 1");
    }
    match dist {
        Distribution::Random => Ok(random_views(scene, count, seed)),
        Distribution::Vpl1 | Distribution::Vpl4 => {
            bail!("--distribution {dist:?} is not available yet: VPL generation is not wired into `views`; use random")
        }
    }
}

/// Omnidirectional views at cell centers of the leaves' bounding box that hold no voxel.
pub fn random_views(scene: &SceneTree, count: u32, seed: u64) -> Vec<View> {
    let occupied: std::collections::HashSet<[u32; 3]> = scene.leaves.iter().map(|v| v.pos).collect();
    let lo = scene.leaves.iter().fold([u32::MAX; 3], |a, v| {
        [a[0].min(v.pos[0]), a[1].min(v.pos[1]), a[2].min(v.pos[2])]
    });
    let hi = scene.leaves.iter().fold([0; 3], |a, v| {
        [a[0].max(v.pos[0]), a[1].max(v.pos[1]), a[2].max(v.pos[2])]
    });
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut out = Vec::with_capacity(count as usize);
    let mut tries = 0u64;
    while out.len() < count as usize {
        let c: [u32; 3] =
            std::array::from_fn(|k| lo[k] + ((rng.f() * (hi[k] - lo[k] + 1) as f32) as u32).min(hi[k] - lo[k]));
        tries += 1;
        // Empty cells first; a scene with almost none falls back to any cell.
        if occupied.contains(&c) && tries < 64 * count as u64 {
            continue;
        }
        out.push(View::omni(Vec3::new(
            c[0] as f32 + 0.5,
            c[1] as f32 + 0.5,
            c[2] as f32 + 0.5,
        )));
    }
    out
}

/// Builds the view hierarchy and runs `method`; returns the frame and the host ms of the
/// hierarchy build.
pub fn run_method(
    ctx: &GpuContext,
    pass: &MegaViewsGpu,
    scene: &GpuSceneTree,
    views: &[View],
    opts: &GpuOptions,
    method: Method,
) -> Result<GpuFrame> {
    let t = Instant::now();
    let gv = match method {
        Method::MegaViews => {
            let tree = ViewTree::new(views, 1.0).map_err(|e| anyhow::anyhow!("views: {e}"))?;
            GpuViews::upload(ctx, &tree)?
        }
        _ => GpuViews::flat(ctx, views)?,
    };
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut frame = match method {
        Method::BruteForce => pass.brute_force(ctx, scene, &gv, opts)?,
        m => pass.traverse_and_fuse(ctx, scene, &gv, opts, m)?,
    };
    frame.stages.insert(0, ("view hierarchy".into(), build_ms));
    Ok(frame)
}

pub fn gpu_options(c: &SceneArgs) -> GpuOptions {
    GpuOptions {
        res: c.view_res,
        max_queue_bytes: c.max_queue_mb << 20,
        max_map_bytes: c.max_map_mb << 20,
        ..Default::default()
    }
}

fn mib(b: u64) -> String {
    format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
}

pub fn views_cmd(a: &ViewsArgs) -> Result<()> {
    let c = &a.common;
    let dag = load_dag(&c.scene, c.levels)?;
    let scene = scene_tree(&dag)?;
    let views = make_views(&scene, c.distribution, a.views, c.seed)?;
    let ctx = super::gpu_context(&c.device, c.validation)?;
    let pass = MegaViewsGpu::new(&ctx)?;
    let gs = GpuSceneTree::upload(&ctx, &scene)?;
    let opts = gpu_options(c);
    let mut frame = run_method(&ctx, &pass, &gs, &views, &opts, a.method.method())?;
    let total: f64 = frame.stages.iter().map(|s| s.1).sum();
    println!(
        "{} views, {} scene nodes ({} leaves), {}: {total:.1} ms, {} pass(es), {} maps",
        views.len(),
        scene.nodes.len(),
        scene.leaves.len(),
        a.method.method().name(),
        frame.passes,
        frame.maps_used
    );
    if a.timings {
        for (name, ms) in &frame.stages {
            println!("  {name:<16} {ms:>10.2} ms");
        }
        for (i, k) in frame.iterations.iter().enumerate() {
            println!(
                "  iteration {i:>2}: {:>10} pairs  {:>9} culled  {:>9} rendered  {:>10} subdivided  {:>8} multi-pixel",
                k.pairs, k.culled, k.rendered, k.subdivided, k.multi_pixel
            );
        }
        let m = frame.memory;
        println!(
            "  memory: pair queue {}, maps {}, scene hierarchy {}, view hierarchy {}, fused maps {}",
            mib(m.pair_queue),
            mib(m.maps),
            mib(m.scene),
            mib(m.views),
            mib(m.fused)
        );
    }
    let fused = frame.read_fused(&ctx)?;
    write_atlas(&a.output, &fused, opts.res, a.atlas_views.min(views.len() as u32))?;
    println!("wrote {}", a.output.display());
    Ok(())
}

/// Tiles of 2R×R (front | back hemisphere), 32 per row; empty texels are +∞.
pub fn write_atlas(path: &Path, fused: &[f32], res: u32, views: u32) -> Result<()> {
    if views == 0 {
        bail!("--atlas-views must be ≥ 1");
    }
    let cols = views.min(32);
    let rows = views.div_ceil(cols);
    let (w, h) = (cols * 2 * res, rows * res);
    let mut img = vec![f32::INFINITY; (w * h) as usize];
    let l0 = (2 * res * res) as usize;
    for v in 0..views as usize {
        let (tx, ty) = ((v as u32 % cols) * 2 * res, (v as u32 / cols) * res);
        for hemi in 0..2 {
            for j in 0..res {
                for i in 0..res {
                    let d = fused[v * l0 + (hemi * res * res + j * res + i) as usize];
                    img[((ty + j) * w + tx + hemi * res + i) as usize] = d;
                }
            }
        }
    }
    vastworld::image_io::write_exr_depth(path, w, h, &img)?;
    Ok(())
}
