//! `vastworld views`: many low-resolution omnidirectional depth maps of a scene at once, by
//! MegaViews or one of its baselines, written as an EXR atlas.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use glam::Vec3;

use vastworld::dag::Dag;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::{DeviceSelector, GpuContext};
use vastworld::passes::megaviews::gpu_traverse::{
    GpuFrame, GpuOptions, GpuScene, GpuSceneDag, GpuSceneTree, GpuViews, MegaViewsGpu, Method,
};
use vastworld::passes::megaviews::gpu_view_tree::GpuViewTreeBuilder;
use vastworld::passes::megaviews::{DagScene, SceneTree, View, ViewTree};
use vastworld::passes::radiosity::vpl::Light;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Distribution {
    /// Omnidirectional views at uniform random empty cells of the scene's bounding box.
    Random,
    /// Hemispherical VPLs on the surfaces lit by the sun (1 bounce).
    Vpl1,
    /// VPLs of up to 4 bounces.
    Vpl4,
}

/// The scene hierarchy the traversal runs over.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum HierarchyArg {
    /// The DAG itself: DAG nodes at positions, no expanded copy (any level up to 17).
    Dag,
    /// The SVO expanded from the DAG, a node per position (≤ 11 levels; the earlier path).
    Expanded,
    /// `bench views` only: MegaViews over both, side by side (the baselines over the DAG).
    Both,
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
    /// A .vwdag (any level up to 17), or a mesh/.vox voxelized at --levels.
    pub scene: PathBuf,
    /// Levels when voxelizing a mesh or .vox (a .vwdag keeps its own); default: a .vox's
    /// smallest level count that holds it, as `build` uses, and 10 for a mesh.
    #[arg(long)]
    pub levels: Option<u32>,
    /// The scene hierarchy: the DAG itself, or its expanded SVO (≤ 11 levels).
    #[arg(long, value_enum, default_value = "dag")]
    pub hierarchy: HierarchyArg,
    /// Map resolution per hemisphere (power of two).
    #[arg(long, default_value_t = 16)]
    pub view_res: u32,
    /// View placement.
    #[arg(long, value_enum, default_value = "random")]
    pub distribution: Distribution,
    /// Seed of the view placement.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The light that places the VPL distributions.
    #[command(flatten)]
    pub light: super::gi_cmds::LightArgs,
    /// Pair queue memory in MiB (two pair stacks and the render list); a frame whose levels
    /// do not fit is traversed in more, smaller chunks.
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
    /// Also write the views (position in grid and world units, direction, φ) and the
    /// atlas layout: JSON, or CSV for a .csv name.
    #[arg(long)]
    pub views_out: Option<PathBuf>,
    /// Render these views instead of placing them (--views and --distribution are then
    /// ignored): a file as --views-out writes, JSON or CSV.
    #[arg(long)]
    pub views_in: Option<PathBuf>,
    /// Print the stages, pair counts per iteration and memory per component.
    #[arg(long)]
    pub timings: bool,
}

/// Loads a .vwdag, or voxelizes any other scene file at `levels`.
/// A .vwdag as stored, or a scene built at `levels`: when not given, a .vox at the smallest
/// level count that holds it (as `build` does) and a mesh at `mesh_levels`.
pub fn load_dag(path: &Path, levels: Option<u32>, mesh_levels: u32) -> Result<Dag> {
    if path.extension().is_some_and(|e| e == "vwdag") {
        if let Some(l) = levels {
            bail!(
                "--levels {l}: {} is a built DAG (its levels are its own); --levels only voxelizes meshes and .vox files",
                path.display()
            );
        }
        return vastworld::dag::format::load(path).with_context(|| format!("loading {}", path.display()));
    }
    let p = super::voxel_cmds::prepare_or(path, levels, Some(mesh_levels))?;
    super::voxel_cmds::with_source(&p, |src, grid| {
        vastworld::dag::build::build(src, grid, &Default::default()).map_err(anyhow::Error::from)
    })
}

/// Frees the DAG's attribute arrays once the views are made: MegaViews reads only the
/// geometry (its maps are depths), and at L = 13 they are 6.7 GB of host memory.
fn free_attributes(dag: &mut Dag) {
    dag.attributes = Default::default();
}

/// The expanded scene hierarchy of a DAG (levels ≤ 11).
pub fn scene_tree(dag: &Dag) -> Result<SceneTree> {
    SceneTree::from_dag(dag).map_err(|e| anyhow::anyhow!("scene hierarchy: {e}"))
}

/// The DAG as its own scene hierarchy (levels ≤ 17).
pub fn dag_scene(dag: &Dag) -> Result<DagScene<'_>> {
    DagScene::new(dag).map_err(|e| anyhow::anyhow!("DAG scene hierarchy: {e}"))
}

/// The scene hierarchy on the GPU as `h` says (brute force needs the DAG's leaf list).
pub fn upload_scene(ctx: &GpuContext, dag: &Dag, h: HierarchyArg, brute_force: bool) -> Result<GpuScene> {
    Ok(match h {
        HierarchyArg::Expanded => GpuSceneTree::upload(ctx, &scene_tree(dag)?)?.into(),
        _ => GpuSceneDag::upload(ctx, dag, EncodeOptions::all(), brute_force)?.into(),
    })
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

/// `count` views of the given distribution inside the scene grid. VPLs are generated on the
/// GPU from `light` (a sun, --light-dir, or a spot, --spot), then read back: the light rays form a square
/// grid and some miss, so the grid is made denser until there are enough, and a seeded
/// uniform subset of `count` is kept (fewer only when the light reaches too little of the
/// scene).
pub fn make_views(
    ctx: &GpuContext,
    dag: &Dag,
    scene: &DagScene,
    dist: Distribution,
    count: u32,
    seed: u64,
    light: &super::gi_cmds::LightArgs,
) -> Result<Vec<View>> {
    let most = vastworld::passes::megaviews::gpu_view_tree::MAX_CAPACITY;
    if count == 0 || count > most {
        bail!("--views {count}: must be 1..={most} (the view hierarchy's capacity)");
    }
    if !light.light_dir.is_finite() || light.light_dir.length_squared() == 0.0 {
        bail!(
            "--light-dir must be a finite, non-zero direction (got {})",
            light.light_dir
        );
    }
    if dist == Distribution::Random {
        return Ok(random_views(scene, count, seed));
    }
    let light = light.light(dag, |p| p, Vec3::ONE)?;
    match dist {
        Distribution::Vpl4 => vpl_count_views(ctx, dag, count, 4, light, seed),
        _ => vpl_count_views(ctx, dag, count, 1, light, seed),
    }
}

fn vpl_count_views(
    ctx: &GpuContext,
    dag: &Dag,
    count: u32,
    bounces: u32,
    light: Light,
    seed: u64,
) -> Result<Vec<View>> {
    let mut rays = count;
    let mut views = super::gi_cmds::vpl_views(ctx, dag, rays, bounces, light, seed as u32)?;
    // At most 3 rescalings once some VPLs exist, and 8 quadruplings while none do (a grid
    // of a few light rays can miss a small scene entirely).
    let (mut rescaled, mut grown) = (0, 0);
    while views.len() < count as usize && rescaled < 3 && grown < 8 {
        let want = if views.is_empty() {
            grown += 1;
            rays as f64 * 4.0
        } else {
            // VPLs per light ray are about constant: scale the ray count by what was missing.
            rescaled += 1;
            (rays as f64 * count as f64 / views.len() as f64 * 1.05).ceil()
        };
        if want > u32::MAX as f64 / 2.0 {
            break;
        }
        rays = want as u32;
        views = super::gi_cmds::vpl_views(ctx, dag, rays, bounces, light, seed as u32)?;
    }
    if views.is_empty() {
        bail!("the light made no VPLs with up to {rays} light rays (does --light-dir or --spot reach the scene?)");
    }
    if views.len() > count as usize {
        // A partial Fisher–Yates shuffle picks the subset; it keeps its generation order.
        let mut rng = Rng(seed.wrapping_mul(0xD1B5_4A32_D192_ED03) | 1);
        let mut idx: Vec<u32> = (0..views.len() as u32).collect();
        for i in 0..count as usize {
            let j = i + ((rng.f() as f64 * (idx.len() - i) as f64) as usize).min(idx.len() - i - 1);
            idx.swap(i, j);
        }
        let mut keep = idx[..count as usize].to_vec();
        keep.sort_unstable();
        views = keep.into_iter().map(|i| views[i as usize]).collect();
    }
    Ok(views)
}

/// Omnidirectional views at cell centers of the leaves' bounding box that hold no voxel
/// (occupancy is a DAG query: nothing is expanded).
pub fn random_views(scene: &DagScene, count: u32, seed: u64) -> Vec<View> {
    let levels = scene.dag.levels;
    let occupied = |c: &[u32; 3]| scene.dag.query(c[0], c[1], c[2], levels).is_some();
    let (lo, hi_excl) = scene.root_box;
    let hi: [u32; 3] = std::array::from_fn(|k| hi_excl[k] - 1);
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut out = Vec::with_capacity(count as usize);
    let mut tries = 0u64;
    while out.len() < count as usize {
        let c: [u32; 3] =
            std::array::from_fn(|k| lo[k] + ((rng.f() * (hi[k] - lo[k] + 1) as f32) as u32).min(hi[k] - lo[k]));
        tries += 1;
        // Empty cells first; a scene with almost none falls back to any cell.
        if occupied(&c) && tries < 64 * count as u64 {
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

/// Builds the view hierarchy (on the GPU for MegaViews; the flat one of ManyLoDs and brute
/// force is uploaded) and runs `method`; the frame's first stage is the hierarchy's host ms.
pub fn run_method(
    ctx: &GpuContext,
    pass: &MegaViewsGpu,
    builder: &GpuViewTreeBuilder,
    scene: &GpuScene,
    views: &[View],
    opts: &GpuOptions,
    method: Method,
) -> Result<GpuFrame> {
    let t = Instant::now();
    let gv = match method {
        Method::MegaViews => {
            GpuViews::build(ctx, builder, views, scene.levels()).map_err(|e| anyhow::anyhow!("views: {e}"))?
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
    if c.hierarchy == HierarchyArg::Both {
        bail!("--hierarchy both is for `bench views`; `views` renders over one hierarchy (dag or expanded)");
    }
    let mut dag = load_dag(&c.scene, c.levels, 10)?;
    let scene = dag_scene(&dag)?;
    let ctx = super::gpu_context(&c.device, c.validation)?;
    let views = match &a.views_in {
        Some(p) => {
            let v = super::views_io::read_views(p, &dag.grid)?;
            let most = vastworld::passes::megaviews::gpu_view_tree::MAX_CAPACITY;
            if v.len() > most as usize {
                bail!(
                    "--views-in {}: {} views, the view hierarchy holds at most {most}",
                    p.display(),
                    v.len()
                );
            }
            ViewTree::check(&v, dag.levels).map_err(|e| anyhow::anyhow!("--views-in {}: {e}", p.display()))?;
            v
        }
        None => make_views(&ctx, &dag, &scene, c.distribution, a.views, c.seed, &c.light)?,
    };
    drop(scene);
    free_attributes(&mut dag);
    let pass = MegaViewsGpu::new(&ctx)?;
    let builder = GpuViewTreeBuilder::new(&ctx)?;
    let gs = upload_scene(&ctx, &dag, c.hierarchy, a.method == MethodArg::Brute)?;
    let opts = gpu_options(c);
    let mut frame = run_method(&ctx, &pass, &builder, &gs, &views, &opts, a.method.method())?;
    let total: f64 = frame.stages.iter().map(|s| s.1).sum();
    println!(
        "{} views, L = {}, {} DAG nodes ({} leaves), {} over the {}: {total:.1} ms, {} pairs, {} traversal steps, {} maps",
        views.len(),
        dag.levels,
        dag.dag_node_count(),
        dag.voxel_count(),
        a.method.method().name(),
        if gs.is_dag() { "DAG" } else { "expanded SVO" },
        frame.iterations.iter().map(|k| k.pairs).sum::<u64>(),
        frame.steps,
        frame.maps_used
    );
    if a.timings {
        for (name, ms) in &frame.stages {
            println!("  {name:<16} {ms:>10.2} ms");
        }
        match frame.fusion_texel_pages {
            0 => println!("  fusion: maps read by address"),
            n => println!("  fusion: maps read as texels ({n} pages)"),
        }
        for (i, k) in frame.iterations.iter().enumerate() {
            println!(
                "  iteration {i:>2}: {:>10} pairs  {:>9} culled  {:>9} rendered  {:>10} subdivided  {:>8} multi-pixel",
                k.pairs, k.culled, k.rendered, k.subdivided, k.multi_pixel
            );
        }
        let m = frame.memory;
        println!(
            "  memory: pair queue {}, maps {}, scene ({}) {}, view hierarchy {}, fused maps {}",
            mib(m.pair_queue),
            mib(m.maps),
            if gs.is_dag() {
                "DAG words + bounds"
            } else {
                "expanded hierarchy"
            },
            mib(m.scene),
            mib(m.views),
            mib(m.fused)
        );
    }
    let fused = frame.read_fused(&ctx)?;
    let (w, h, img) = atlas(&fused, opts.res, a.atlas_views.min(views.len() as u32))?;
    let mut outputs: Vec<super::Output> = vec![(
        a.output.clone(),
        Box::new(move |p: &Path| Ok(vastworld::image_io::write_exr_depth(p, w, h, &img)?)),
    )];
    if let Some(p) = &a.views_out {
        outputs.push(super::views_io::views_output(p, &views, &dag.grid, opts.res)?);
    }
    super::write_together(outputs)?;
    println!("wrote {}", a.output.display());
    if let Some(p) = &a.views_out {
        println!("wrote {} ({} views)", p.display(), views.len());
    }
    Ok(())
}

/// Tiles of 2R×R (front | back hemisphere), 32 per row; empty texels are +∞
/// ([`super::views_io::ATLAS_LAYOUT`]): (width, height, texels).
pub fn atlas(fused: &[f32], res: u32, views: u32) -> Result<(u32, u32, Vec<f32>)> {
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
    Ok((w, h, img))
}

#[derive(Args)]
pub struct BenchViewsArgs {
    #[command(flatten)]
    pub common: SceneArgs,
    /// View counts (k = 1024, m = 1024²).
    #[arg(long, value_delimiter = ',', default_value = "1k,4k,16k,64k,256k,1m")]
    pub counts: Vec<String>,
    /// Longest predicted run of a baseline that is measured; beyond it the time is
    /// extrapolated linearly from the largest measured count (and marked so).
    #[arg(long, default_value_t = 600.0)]
    pub max_baseline_s: f64,
    /// The same limit for ManyLoDs alone (default: --max-baseline-s), e.g. to measure
    /// ManyLoDs at every count while brute force is extrapolated.
    #[arg(long)]
    pub max_manylods_s: Option<f64>,
    /// MegaViews runs per count: the table, the JSON and the plot take the median run (all
    /// run times are in the JSON). The baselines run once per count.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=99))]
    pub repeat: u32,
    /// Leave brute force out (its leaf list alone is 16 bytes per voxel: 10 GB at L = 13).
    #[arg(long)]
    pub no_brute: bool,
    /// JSON output (the plot goes next to it as .png).
    #[arg(long, default_value = "out/bench_views.json")]
    pub json: PathBuf,
}

pub fn parse_count(s: &str) -> Result<u32> {
    let t = s.trim().to_ascii_lowercase();
    let (num, mul) = match t.chars().last() {
        Some('k') => (&t[..t.len() - 1], 1024u64),
        Some('m') => (&t[..t.len() - 1], 1 << 20),
        _ => (&t[..], 1),
    };
    let n: u64 = num.parse().with_context(|| format!("view count `{s}`"))?;
    let v = n.saturating_mul(mul);
    if v == 0 || v > 1 << 24 {
        bail!("view count `{s}` outside 1..=16M");
    }
    Ok(v as u32)
}

struct Point {
    views: u32,
    ms: f64,
    extrapolated: bool,
}

/// What `bench views` keeps of a MegaViews frame: per-stage times, steps, maps, pairs and
/// memory.
fn frame_detail(frame: &GpuFrame) -> serde_json::Value {
    serde_json::json!({
        "stages_ms": frame.stages.iter().map(|(s, t)| (s.clone(), *t)).collect::<std::collections::BTreeMap<_, _>>(),
        "steps": frame.steps,
        "maps": frame.maps_used,
        "pairs": frame.iterations.iter().map(|c| c.pairs).sum::<u64>(),
        "pairs_per_iteration": frame.iterations.iter().map(|c| c.pairs).collect::<Vec<_>>(),
        "memory_bytes": {
            "pair_queue": frame.memory.pair_queue, "maps": frame.memory.maps,
            "scene": frame.memory.scene, "views": frame.memory.views, "fused": frame.memory.fused,
        },
    })
}

/// The memory report a [`frame_detail`] holds.
fn memory_of(detail: &serde_json::Value) -> Option<vastworld::passes::megaviews::gpu_traverse::MemoryReport> {
    let m = &detail["memory_bytes"];
    Some(vastworld::passes::megaviews::gpu_traverse::MemoryReport {
        pair_queue: m["pair_queue"].as_u64()?,
        maps: m["maps"].as_u64()?,
        scene: m["scene"].as_u64()?,
        views: m["views"].as_u64()?,
        fused: m["fused"].as_u64()?,
    })
}

pub fn bench_views(a: &BenchViewsArgs) -> Result<()> {
    let c = &a.common;
    let counts: Vec<u32> = a.counts.iter().map(|s| parse_count(s)).collect::<Result<_>>()?;
    let mut dag = load_dag(&c.scene, c.levels, 10)?;
    let ctx = super::gpu_context(&c.device, c.validation)?;
    println!(
        "device {} ({}), LP_NUM_THREADS={}; scene {} at L = {}: {} DAG nodes, {} SVO nodes, {} leaves; views {:?}{}",
        ctx.info().name,
        ctx.info().type_name(),
        std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "unset".into()),
        c.scene.display(),
        dag.levels,
        dag.dag_node_count(),
        dag.svo_node_count(),
        dag.voxel_count(),
        c.distribution,
        match c.distribution {
            Distribution::Random => String::new(),
            _ => format!(" from {}", c.light.describe()),
        }
    );
    // Every count's views first (VPLs are ray cast with the DAG's attributes), then the
    // attributes go: the traversal reads only the geometry.
    let all_views: Vec<Vec<View>> = {
        let scene = dag_scene(&dag)?;
        counts
            .iter()
            .map(|&n| make_views(&ctx, &dag, &scene, c.distribution, n, c.seed, &c.light))
            .collect::<Result<_>>()?
    };
    free_attributes(&mut dag);
    let pass = MegaViewsGpu::new(&ctx)?;
    let builder = GpuViewTreeBuilder::new(&ctx)?;
    let primary = if c.hierarchy == HierarchyArg::Expanded {
        HierarchyArg::Expanded
    } else {
        HierarchyArg::Dag
    };
    let gs = upload_scene(&ctx, &dag, primary, !a.no_brute)?;
    // --hierarchy both: MegaViews over the expanded SVO too, in the same run.
    let expanded = match c.hierarchy {
        HierarchyArg::Both => Some(upload_scene(&ctx, &dag, HierarchyArg::Expanded, false)?),
        _ => None,
    };
    println!(
        "scene hierarchy: {} ({}){}",
        if gs.is_dag() { "the DAG" } else { "the expanded SVO" },
        mib(gs.bytes()),
        expanded.as_ref().map_or(String::new(), |e| format!(
            "; also MegaViews over the expanded SVO ({})",
            mib(e.bytes())
        ))
    );
    let opts = gpu_options(c);
    let methods = [Method::MegaViews, Method::ManyLods, Method::BruteForce];
    let mut series: Vec<Vec<Point>> = vec![Vec::new(), Vec::new(), Vec::new()];
    let mut rows = Vec::new();
    if a.repeat > 1 {
        println!("MegaViews: the median of {} runs per count", a.repeat);
    }
    println!(
        "{:>8} {:>12} {:>12} {:>12} {:>9} {:>9}  MegaViews stages (ms): hierarchy / traversal / push / fusion, steps, pairs",
        "views", "MegaViews", "ManyLoDs", "brute", "ML/MV", "BF/MV"
    );
    // The JSON and the plot of the rows so far (atomically replaced), after every count: an
    // interrupted run keeps what it measured.
    if let Some(dir) = a.json.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let save = |rows: &[serde_json::Value], series: &[Vec<Point>]| -> Result<std::path::PathBuf> {
        // Memory per component of every MegaViews run (seed Fig. 3.14).
        let mut bars = Vec::new();
        for r in rows {
            let n = r["views"].as_u64().unwrap_or(0);
            let label = |what: &str| format!("{n} views {what}");
            if let Some(m) = memory_of(&r["megaviews"]) {
                bars.push((label(if gs.is_dag() { "DAG" } else { "expanded" }), m));
            }
            if let Some(m) = memory_of(&r["megaviews_expanded"]["detail"]) {
                bars.push((label("expanded"), m));
            }
        }
        super::memory_plot::memory_plot(&a.json.with_extension("memory.png"), &bars)?;
        let json = serde_json::json!({
            "device": ctx.info().name,
            "scene": c.scene.display().to_string(),
            "levels": dag.levels,
            "leaves": dag.voxel_count(),
            "hierarchy": if gs.is_dag() { "dag" } else { "expanded" },
            "scene_bytes": gs.bytes(),
            "expanded_scene_bytes": expanded.as_ref().map(|e| e.bytes()),
            "view_res": c.view_res,
            "distribution": format!("{:?}", c.distribution),
            "light_dir": c.light.light_dir.to_array(),
            "spot": c.light.spot.map(|p| serde_json::json!({
                "pos": p.to_array(),
                "dir": c.light.spot_dir.to_array(),
                "half_angle_deg": c.light.spot_angle,
            })),
            "rows": rows,
        });
        let tmp = a.json.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&json)?)?;
        std::fs::rename(&tmp, &a.json)?;
        let png = a.json.with_extension("png");
        plot(&png, series)?;
        Ok(png)
    };
    for views in &all_views {
        let n = views.len() as u32;
        let mut failed = None;
        let mut ms = [0.0f64; 3];
        let mut extrapolated = [false; 3];
        let mut detail = serde_json::Value::Null;
        let mut mv_runs = Vec::new();
        for (k, &m) in methods.iter().enumerate() {
            if m == Method::BruteForce && a.no_brute {
                continue; // 0 ms: left out of the table, the ratios and the plot
            }
            // Predict from the largest measured count; extrapolate when over budget.
            let last = series[k].iter().rev().find(|p| !p.extrapolated);
            let predicted = last.map(|p| p.ms * n as f64 / p.views as f64);
            let limit_s = match m {
                Method::ManyLods => a.max_manylods_s.unwrap_or(a.max_baseline_s),
                _ => a.max_baseline_s,
            };
            if k > 0 && predicted.is_some_and(|p| p > limit_s * 1e3) {
                ms[k] = predicted.unwrap_or(0.0);
                extrapolated[k] = true;
            } else {
                let runs = if m == Method::MegaViews { a.repeat } else { 1 };
                // Each run's total and details; its frame (and the GPU memory it holds) is
                // dropped before the next run.
                let mut done = Vec::new();
                for _ in 0..runs {
                    match run_method(&ctx, &pass, &builder, &gs, views, &opts, m) {
                        Ok(f) => done.push((f.stages.iter().map(|s| s.1).sum::<f64>(), frame_detail(&f))),
                        Err(e) => {
                            failed = Some(format!("{} at {n} views: {e:#}", m.name()));
                            break;
                        }
                    }
                }
                if failed.is_some() {
                    break;
                }
                // The median run (the upper one of an even count).
                done.sort_by(|x, y| x.0.total_cmp(&y.0));
                let times: Vec<f64> = done.iter().map(|f| f.0).collect();
                let (total, run_detail) = done.swap_remove(done.len() / 2);
                ms[k] = total;
                if m == Method::MegaViews {
                    mv_runs = times;
                    detail = run_detail;
                }
            }
            series[k].push(Point {
                views: n,
                ms: ms[k],
                extrapolated: extrapolated[k],
            });
        }
        // MegaViews over the expanded SVO (--hierarchy both): its median run and details.
        let mut exp = serde_json::Value::Null;
        if let (Some(e), None) = (&expanded, &failed) {
            let mut done = Vec::new();
            for _ in 0..a.repeat {
                match run_method(&ctx, &pass, &builder, e, views, &opts, Method::MegaViews) {
                    Ok(f) => done.push((f.stages.iter().map(|s| s.1).sum::<f64>(), frame_detail(&f))),
                    Err(err) => {
                        failed = Some(format!("megaviews over the expanded SVO at {n} views: {err:#}"));
                        break;
                    }
                }
            }
            if failed.is_none() {
                done.sort_by(|x, y| x.0.total_cmp(&y.0));
                let (total, d) = done.swap_remove(done.len() / 2);
                println!(
                    "{:>8} expanded SVO: MegaViews {total:.1} ms (expanded/DAG {:.2}×), pairs {}",
                    n,
                    total / ms[0],
                    d["pairs"]
                );
                exp = serde_json::json!({ "ms": total, "detail": d });
            }
        }
        if let Some(why) = failed {
            // Keep what was measured: the table so far, the JSON and the plot.
            for s in series.iter_mut() {
                s.retain(|p| p.views != n);
            }
            eprintln!("stopped: {why}");
            break;
        }
        let cell = |k: usize| match ms[k] {
            0.0 => "-".to_string(),
            t => format!("{t:.1}{}", if extrapolated[k] { "*" } else { "" }),
        };
        let ratio = |k: usize| match ms[k] {
            0.0 => "-".to_string(),
            t => format!("{:.2}×", t / ms[0]),
        };
        let st = &detail["stages_ms"];
        println!(
            "{:>8} {:>12} {:>12} {:>12} {:>9} {:>9}  {:.1} / {:.1} / {:.1} / {:.1}, {}, {}",
            n,
            cell(0),
            cell(1),
            cell(2),
            ratio(1),
            ratio(2),
            st["view hierarchy"].as_f64().unwrap_or(0.0),
            st["traversal"].as_f64().unwrap_or(0.0),
            st["push"].as_f64().unwrap_or(0.0),
            st["fusion"].as_f64().unwrap_or(0.0),
            detail["steps"],
            detail["pairs"]
        );
        rows.push(serde_json::json!({
            "views": n,
            "megaviews_ms": ms[0], "manylods_ms": ms[1], "brute_ms": ms[2], "brute_skipped": a.no_brute,
            "manylods_extrapolated": extrapolated[1], "brute_extrapolated": extrapolated[2],
            "megaviews": detail, "megaviews_runs_ms": mv_runs,
            "megaviews_expanded": exp,
        }));
        save(&rows, &series)?;
    }
    println!("(* = extrapolated linearly from the largest measured count)");
    let mv_at = |n: u32| series[0].iter().find(|p| p.views == n).map(|p| p.ms);
    if let (Some(t4), Some(t64)) = (mv_at(4096), mv_at(65536)) {
        println!("MegaViews time(64K)/time(4K) = {:.2}", t64 / t4);
    }
    let png = save(&rows, &series)?;
    println!(
        "wrote {}, {} and {} (memory per component)",
        a.json.display(),
        png.display(),
        a.json.with_extension("memory.png").display()
    );
    Ok(())
}

#[derive(Args)]
pub struct ViewsPlotArgs {
    /// A JSON written by `bench views`.
    pub json: PathBuf,
    /// The PNG (default: the JSON's path with .png).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// `bench views-plot`: the plot of a saved `bench views` run.
pub fn views_plot(a: &ViewsPlotArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.json).with_context(|| format!("reading {}", a.json.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", a.json.display()))?;
    let rows = v["rows"]
        .as_array()
        .with_context(|| format!("{} has no `rows` array (not a bench views JSON?)", a.json.display()))?;
    let mut series: Vec<Vec<Point>> = vec![Vec::new(), Vec::new(), Vec::new()];
    for (i, r) in rows.iter().enumerate() {
        let views = r["views"].as_u64().filter(|&n| (1..=1 << 24).contains(&n));
        let views = views.with_context(|| format!("row {i}: `views` missing or outside 1..=16M"))? as u32;
        for (k, key) in ["megaviews", "manylods", "brute"].iter().enumerate() {
            let ms = r[format!("{key}_ms")].as_f64().filter(|t| t.is_finite() && *t >= 0.0);
            let ms = ms.with_context(|| format!("row {i}: `{key}_ms` missing, negative or not finite"))?;
            let extrapolated = r[format!("{key}_extrapolated")].as_bool().unwrap_or(false);
            series[k].push(Point {
                views,
                ms,
                extrapolated,
            });
        }
    }
    let png = a.output.clone().unwrap_or_else(|| a.json.with_extension("png"));
    plot(&png, &series)?;
    println!("wrote {}", png.display());
    Ok(())
}

/// Time vs views on log–log axes (seed Fig. 3.10): MegaViews blue, ManyLoDs orange, brute
/// force red; extrapolated segments dashed; grid lines and labels at every decade, a legend.
fn plot(path: &Path, series: &[Vec<Point>]) -> Result<()> {
    use vastworld::image_text;
    // Margins: left for the time labels, bottom for the view counts.
    let (w, h, m, ml, mb) = (800u32, 560u32, 40f64, 100f64, 60f64);
    let mut img = vec![255u8; (w * h * 4) as usize];
    let all: Vec<&Point> = series.iter().flatten().filter(|p| p.ms > 0.0).collect();
    if all.is_empty() {
        return Ok(());
    }
    let lx = |v: f64| v.log10();
    let (x0, x1) = all.iter().fold((f64::MAX, f64::MIN), |a, p| {
        (a.0.min(lx(p.views as f64)), a.1.max(lx(p.views as f64)))
    });
    let (y0, y1) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(lx(p.ms)), a.1.max(lx(p.ms))));
    let (x0, x1, y0, y1) = (
        x0.floor(),
        x1.ceil().max(x0.floor() + 1.0),
        y0.floor(),
        y1.ceil().max(y0.floor() + 1.0),
    );
    let px = |x: f64| ml + (x - x0) / (x1 - x0) * (w as f64 - ml - m);
    let py = |y: f64| h as f64 - mb - (y - y0) / (y1 - y0) * (h as f64 - mb - m);
    fn put(img: &mut [u8], w: u32, h: u32, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
            let i = ((y as u32 * w + x as u32) * 4) as usize;
            img[i..i + 3].copy_from_slice(&c);
        }
    }
    let line = |img: &mut [u8], a: (f64, f64), b: (f64, f64), c: [u8; 3], dashed: bool, thick: i64| {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as i64).max(1);
        for s in 0..=steps {
            if dashed && (s / 6) % 2 == 1 {
                continue;
            }
            let t = s as f64 / steps as f64;
            let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            for dx in -thick..=thick {
                for dy in -thick..=thick {
                    put(img, w, h, x as i64 + dx, y as i64 + dy, c);
                }
            }
        }
    };
    let grid = [200u8, 200, 200];
    for d in x0 as i64..=x1 as i64 {
        line(&mut img, (px(d as f64), py(y0)), (px(d as f64), py(y1)), grid, false, 0);
    }
    for d in y0 as i64..=y1 as i64 {
        line(&mut img, (px(x0), py(d as f64)), (px(x1), py(d as f64)), grid, false, 0);
    }
    line(&mut img, (px(x0), py(y0)), (px(x1), py(y0)), [0, 0, 0], false, 0);
    line(&mut img, (px(x0), py(y0)), (px(x0), py(y1)), [0, 0, 0], false, 0);
    let ink = [40u8, 40, 40];
    let (cw, ch) = (image_text::CELL.0 as f64 * 2.0, image_text::CELL.1 as f64 * 2.0);
    for d in x0 as i64..=x1 as i64 {
        let t = decade_label(d, &["", "k", "M", "G"]);
        let tx = px(d as f64) - image_text::width(&t, 2) as f64 / 2.0;
        image_text::draw(&mut img, w, h, tx as i64, (py(y0) + 8.0) as i64, 2, ink, &t);
    }
    for d in y0 as i64..=y1 as i64 {
        let t = if d < 3 {
            format!("{}ms", decade_label(d, &[""]))
        } else {
            format!("{}s", decade_label(d - 3, &[""]))
        };
        let tx = px(x0) - 8.0 - image_text::width(&t, 2) as f64;
        image_text::draw(&mut img, w, h, tx as i64, (py(d as f64) - ch / 2.0) as i64, 2, ink, &t);
    }
    let title = "views";
    let tx = (px(x0) + px(x1)) / 2.0 - image_text::width(title, 2) as f64 / 2.0;
    image_text::draw(&mut img, w, h, tx as i64, (py(y0) + 14.0 + ch) as i64, 2, ink, title);
    image_text::draw(&mut img, w, h, 8, (m / 2.0 - ch / 2.0) as i64, 2, ink, "time");
    let names = ["MegaViews", "ManyLoDs", "brute force"];
    image_text::draw(
        &mut img,
        w,
        h,
        (px(x0) + 10.0) as i64,
        (py(y1) + 10.0 + 22.0 * 3.0) as i64,
        2,
        ink,
        "dashed: extrapolated",
    );
    let colors = [[31u8, 119, 180], [255, 127, 14], [214, 39, 40]];
    for (k, s) in series.iter().enumerate() {
        for pair in s.windows(2) {
            let (p, q) = (&pair[0], &pair[1]);
            if p.ms <= 0.0 || q.ms <= 0.0 {
                continue;
            }
            line(
                &mut img,
                (px(lx(p.views as f64)), py(lx(p.ms))),
                (px(lx(q.views as f64)), py(lx(q.ms))),
                colors[k],
                q.extrapolated,
                1,
            );
        }
        for p in s.iter().filter(|p| p.ms > 0.0) {
            let (x, y) = (px(lx(p.views as f64)) as i64, py(lx(p.ms)) as i64);
            for dx in -3..=3 {
                for dy in -3..=3 {
                    put(&mut img, w, h, x + dx, y + dy, colors[k]);
                }
            }
        }
        // Legend, top left, in series order: a swatch and the method's name.
        let (lx0, ly0) = (px(x0) as i64 + 10, py(y1) as i64 + 10 + 22 * k as i64);
        for dx in 0..24 {
            for dy in 0..ch as i64 {
                put(&mut img, w, h, lx0 + dx, ly0 + dy, colors[k]);
            }
        }
        image_text::draw(&mut img, w, h, lx0 + 24 + cw as i64, ly0, 2, ink, names[k]);
    }
    vastworld::image_io::write_png_rgba8(path, w, h, &img)?;
    Ok(())
}

/// 10^d with an SI suffix per three decades (1, 10, 100, 1k, …), or "1e{d}" past the suffixes.
fn decade_label(d: i64, suffixes: &[&str]) -> String {
    if d < 0 {
        return format!("1e{d}");
    }
    match suffixes.get((d / 3) as usize) {
        Some(s) => format!("{}{s}", 10u64.pow((d % 3) as u32)),
        None => format!("1e{d}"),
    }
}

#[cfg(test)]
mod tests {
    use super::decade_label;

    #[test]
    fn decade_labels() {
        let views = ["", "k", "M", "G"];
        let got: Vec<String> = [0, 1, 2, 3, 5, 6, 9, 12, -1]
            .iter()
            .map(|&d| decade_label(d, &views))
            .collect();
        assert_eq!(got, ["1", "10", "100", "1k", "100k", "1M", "1G", "1e12", "1e-1"]);
        assert_eq!(decade_label(4, &[""]), "1e4");
    }
}
