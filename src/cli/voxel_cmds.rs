//! `build`, `stats`, `verify` and `render --cpu`: the voxel/DAG commands.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use glam::Vec3;

use vastworld::camera::{Camera, parse_vec3};
use vastworld::dag::build::{AttrKind, BuildOptions, build_parts_of};
use vastworld::dag::format;
use vastworld::dag::quantize;
use vastworld::dag::shard;
use vastworld::dag::trace::TraceOptions;
use vastworld::dag::verify::verify_mapped;
use vastworld::image_io;
use vastworld::scene::{self, SceneData};
use vastworld::voxel::{GridTransform, LeafSource, MeshSource, VoxSource};

use super::shafts_cmds::ShaftStyle;

#[derive(Args)]
pub struct BuildArgs {
    /// Scene file: .gltf, .glb, .obj or .vox.
    pub input: PathBuf,
    /// Levels L (2^L voxels per side, 1..=17). Default for .vox: the smallest that fits.
    #[arg(long)]
    pub levels: Option<u32>,
    /// Output .vwdag file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// log2 of the streaming sub-cube side.
    #[arg(long, default_value_t = 8)]
    pub sub_levels: u32,
    /// Also print a one-line JSON summary (used by `bench build`).
    #[arg(long)]
    pub summary_json: bool,
    /// Color bits: 2^bits CIELAB clusters (24 = lossless).
    #[arg(long, default_value_t = 12)]
    pub color_bits: u32,
    /// Octahedral normal bits (even; 32 ≈ lossless).
    #[arg(long, default_value_t = 12)]
    pub normal_bits: u32,
    /// Geometry encoding: `all`, `plain` (offset-augmented DAG words), `nodes` (the
    /// uncompressed NODES layout), or a comma list of implicit-offset, byte-offsets,
    /// byte-pointers, mask8, entropy.
    #[arg(long, alias = "encoding", default_value = "all")]
    pub geometry: String,
    /// Palette-compress the attribute arrays (seed Algorithm 1). Needs each attribute
    /// array in memory once while the file is written (4 bytes per SVO node).
    #[arg(long)]
    pub palette: bool,
    /// Build only shard i of N (`i/N`): the contiguous Morton range of sub-cubes it owns,
    /// written as a part (-o part_i.vwpart) for `vastworld merge`.
    #[arg(long)]
    pub shard: Option<vastworld::dag::shard::ShardSpec>,
    #[command(flatten)]
    pub resources: super::shard_cmds::ResourceArgs,
}

/// `--geometry` → None (NODES section) or the encode options.
impl BuildArgs {
    /// A one-machine build of `input` at `levels` into `output`, fully compressed: palettes,
    /// every geometry compression, 12-bit colors and normals (the demo's and the viewer's).
    pub fn compressed(input: PathBuf, levels: Option<u32>, output: PathBuf) -> Self {
        Self {
            input,
            levels,
            output,
            sub_levels: 8,
            summary_json: false,
            color_bits: 12,
            normal_bits: 12,
            geometry: "all".into(),
            palette: true,
            shard: None,
            resources: Default::default(),
        }
    }
}

pub fn parse_geometry(s: &str) -> Result<Option<vastworld::dag::encode::EncodeOptions>> {
    use vastworld::dag::encode::EncodeOptions;
    Ok(match s {
        "nodes" => None,
        "all" => Some(EncodeOptions::all()),
        "plain" => Some(EncodeOptions::plain()),
        list => {
            let mut o = EncodeOptions::plain();
            for item in list.split(',').map(str::trim) {
                match item {
                    "implicit-offset" => o.implicit_first_offset = true,
                    "byte-offsets" => o.byte_offsets = true,
                    "byte-pointers" => o.byte_pointers = true,
                    "mask8" => o.mask8 = true,
                    "entropy" => o.entropy_pointers = true,
                    other => bail!(
                        "--geometry: unknown encoding `{other}` (all, plain, nodes, or a list of implicit-offset, \
                         byte-offsets, byte-pointers, mask8, entropy)"
                    ),
                }
            }
            Some(o)
        }
    })
}

/// A loaded scene and its leaf source at the chosen level count.
pub struct Prepared {
    pub scene: scene::Scene,
    pub levels: u32,
}

pub fn prepare(input: &Path, levels: Option<u32>) -> Result<Prepared> {
    prepare_or(input, levels, None)
}

/// [`prepare`], with `mesh_levels` for a triangle scene without --levels (None: required).
/// A voxel scene without --levels takes the smallest level count that holds it.
pub fn prepare_or(input: &Path, levels: Option<u32>, mesh_levels: Option<u32>) -> Result<Prepared> {
    let scene = super::load_scene(input)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let levels = match (&scene.data, levels, mesh_levels) {
        (_, Some(l), _) => l,
        (SceneData::Voxels(v), None, _) => vastworld::voxel::vox_source::min_levels(v.size),
        (SceneData::Triangles(_), None, Some(l)) => l,
        (SceneData::Triangles(_), None, None) => bail!("--levels is required for triangle scenes"),
    };
    vastworld::voxel::grid::check_levels(levels).map_err(anyhow::Error::msg)?;
    Ok(Prepared { scene, levels })
}

/// Runs `f` with the scene's leaf source and world→grid transform.
pub fn with_source<R>(p: &Prepared, f: impl FnOnce(&dyn LeafSource, GridTransform) -> Result<R>) -> Result<R> {
    match &p.scene.data {
        SceneData::Triangles(t) => {
            let src = MeshSource::new(t, p.levels).map_err(anyhow::Error::msg)?;
            if src.degenerate > 0 {
                eprintln!("warning: skipped {} zero-area triangles", src.degenerate);
            }
            let grid = src.grid;
            f(&src, grid)
        }
        SceneData::Voxels(v) => {
            let src = VoxSource::new(v, Some(p.levels)).map_err(anyhow::Error::msg)?;
            f(&src, GridTransform::identity(p.levels))
        }
    }
}

/// The input as a file records it: its file name only (`@courtyard` for the embedded
/// scene), never the directory it was built in, so the same input built anywhere gives
/// the same bytes and a shared file does not show the builder's directories.
fn input_name(input: &Path) -> String {
    match input.file_name() {
        Some(n) if !input.to_string_lossy().starts_with('@') => n.to_string_lossy().into_owned(),
        _ => input.display().to_string(),
    }
}

/// SHA-256 of the input file's bytes, in hex (files it references, a glTF's buffers and
/// textures, are not included); None for an embedded scene.
fn input_sha256(input: &Path) -> Result<Option<String>> {
    use sha2::Digest;
    if input.to_string_lossy().starts_with('@') {
        return Ok(None);
    }
    let mut f = std::fs::File::open(input).with_context(|| format!("reading {}", input.display()))?;
    let mut h = sha2::Sha256::new();
    std::io::copy(&mut f, &mut h).with_context(|| format!("reading {}", input.display()))?;
    Ok(Some(h.finalize().iter().map(|b| format!("{b:02x}")).collect()))
}

pub fn build_cmd(a: &BuildArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    if !(1..=24).contains(&a.color_bits) {
        bail!("--color-bits {}: must be 1..=24", a.color_bits);
    }
    quantize::check_normal_bits(a.normal_bits).map_err(anyhow::Error::msg)?;
    // Parsed before the build, so a typo costs nothing.
    let geometry = parse_geometry(&a.geometry)?;
    if a.shard.is_some() && (a.palette || a.geometry != "all") {
        bail!("--palette and --geometry are applied when the parts are merged: give them to `vastworld merge`");
    }
    // Attribute chunks spill next to the output, so memory holds only the DAG levels.
    let spill = output_dir(&a.output)?;
    let limits = super::shard_cmds::limits(&a.resources, &spill)?;
    let p = prepare(&a.input, a.levels)?;
    let info = serde_json::json!({
        "input": input_name(&a.input),
        "input_sha256": input_sha256(&a.input)?,
        "levels": p.levels,
        "sub_levels": a.sub_levels,
        "color_bits": a.color_bits,
        "normal_bits": a.normal_bits,
        "vastworld": env!("CARGO_PKG_VERSION"),
    });
    let opts = BuildOptions {
        sub_levels: a.sub_levels,
        progress: true,
        spill_dir: Some(spill),
        info: info.to_string(),
        limits,
        stats: Some(a.normal_bits),
        ..Default::default()
    };
    with_source(&p, |src, grid| {
        let cubes = src.cubes(a.sub_levels.clamp(1, src.levels()));
        let range = match a.shard {
            Some(sh) => shard::shard_ranges(&cubes, sh.count)[sh.index as usize].clone(),
            None => 0..cubes.len(),
        };
        let mut est = shard::estimate(src, &opts, shard::share(&cubes, range));
        if a.palette {
            // One attribute array in memory while it is palette-compressed.
            est.memory_bytes = est.memory_bytes.saturating_add(est.svo_nodes.saturating_mul(4));
        }
        super::shard_cmds::check_estimate("build", &est, &limits, &a.resources)?;
        if let Some(sh) = a.shard {
            let h = shard::build_shard(src, grid, &opts, sh, &cubes, &a.output)?;
            let lambda: u64 = h.svo_counts.iter().sum();
            return super::shard_cmds::report(
                &format!(
                    "shard {}/{} of {}: sub-cubes {}..{} of {}, {} voxels, {lambda} SVO nodes",
                    sh.index,
                    sh.count,
                    a.input.display(),
                    h.first_cube,
                    h.end_cube,
                    h.cubes,
                    h.voxels
                ),
                &a.output,
                t0,
                serde_json::json!({"shard": sh.index, "shards": sh.count, "voxels": h.voxels,
                                   "svo_nodes_below_roots": lambda, "spill_bytes": h.spill_bytes,
                                   "estimate": est}),
                a.resources.summary.as_deref(),
            );
        }
        let built = build_parts_of(src, &cubes, grid, &opts)?;
        let spill_bytes = built.spill_bytes();
        let encoding = format::FileEncoding {
            geometry,
            palette: a.palette,
        };
        let (levels, voxels, lambda, dag_nodes) =
            write_dag(built, info, a.color_bits, a.normal_bits, encoding, &a.output)?;
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "built {}: L = {levels}, {voxels} voxels, {lambda} SVO nodes (Λ), {dag_nodes} DAG nodes",
            a.output.display(),
        );
        println!(
            "  {:.2} s, {:.2} M voxels/s, {:.2} M SVO nodes/s",
            secs,
            voxels as f64 / secs / 1e6,
            lambda as f64 / secs / 1e6
        );
        let rss = super::bench_cmds::peak_rss();
        if let Some(r) = rss {
            println!("  peak RSS {} MiB, attribute spill {} MiB", r >> 20, spill_bytes >> 20);
        }
        let j = serde_json::json!({
            "input": a.input.display().to_string(), "levels": levels, "voxels": voxels,
            "svo_nodes": lambda, "dag_nodes": dag_nodes, "seconds": secs,
            "peak_rss": rss, "threads": rayon::current_num_threads(),
            "file_bytes": std::fs::metadata(&a.output).map(|m| m.len()).ok(), "estimate": est,
            "spill_bytes": spill_bytes,
        });
        if a.summary_json {
            println!("{j}");
        }
        if let Some(path) = &a.resources.summary {
            super::shard_cmds::write_json(path, &j)?;
        }
        Ok(())
    })
}

/// The directory an output goes to (its spill and temporary file live there); it must
/// exist.
pub fn output_dir(output: &Path) -> Result<PathBuf> {
    let dir = match output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        bail!(
            "-o {}: the output directory {} does not exist",
            output.display(),
            dir.display()
        );
    }
    Ok(dir)
}

/// Quantizes the attributes of `built` (the color histogram clustered into 2^color_bits
/// CIELAB centers, normals to `normal_bits`), records the error exactly in the build
/// section (per distinct color × count; normals per entry, summed in fixed point), and
/// writes the file. Shared by
/// `build` and `merge`, so both write the same bytes. Returns (L, voxels, Λ, DAG nodes).
pub fn write_dag(
    mut built: vastworld::dag::build::Built,
    mut info: serde_json::Value,
    color_bits: u32,
    normal_bits: u32,
    encoding: format::FileEncoding,
    output: &Path,
) -> Result<(u32, u64, u64, u64)> {
    let (levels, voxels, lambda) = (
        built.levels,
        *built.svo_counts.last().unwrap_or(&0),
        built.nodes[0].sizes[0],
    );
    let dag_nodes: u64 = built.nodes.iter().map(|l| l.len() as u64).sum();
    // Gathered during the build (or the shards), which then stored the normals quantized;
    // otherwise two passes over the arrays and the normals quantized as they are written.
    let normals_done = built.normals_quantized == Some(normal_bits);
    let stats = match built.stats.take() {
        Some(st) if st.normal_bits == normal_bits => st,
        _ => {
            let mut st = quantize::AttrStats::new(normal_bits);
            built.preorder(AttrKind::Color, &mut |w| st.add(w, &[]))?;
            built.preorder(AttrKind::Normal, &mut |w| st.add(&[], w))?;
            st
        }
    };
    let nb = normal_bits;
    let quant = quantize::ColorQuantizer::from_histogram(&stats.colors, color_bits).map_err(anyhow::Error::msg)?;
    let mut quality = quantize::color_quality(&stats.colors, &quant);
    if nb < 32 {
        quality.normal_deg_mean = stats.normal_deg_mean(lambda);
        quality.normal_deg_max = stats.normal_err_max;
    }
    info["quality"] = serde_json::to_value(&quality)?;
    info["color_clusters"] = quant.clusters.into();
    info["color_centers_lab"] = serde_json::to_value(&quant.centers)?;
    built.info = info.to_string();
    built.save_mapped(
        output,
        &|c| quant.apply(c),
        &|n| if normals_done { n } else { stats.quantized_normal(n) },
        encoding,
    )?;
    Ok((levels, voxels, lambda, dag_nodes))
}

#[derive(Args)]
pub struct StatsArgs {
    pub file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Print the attribute quantization error recorded at build time.
    #[arg(long)]
    pub quality: bool,
    /// Compute and print the seed's Tables 2.1–2.4 for this scene (with --json: as JSON).
    #[arg(long)]
    pub tables: bool,
}

pub fn stats_cmd(a: &StatsArgs) -> Result<()> {
    let dag = format::load(&a.file)?;
    if a.tables {
        let t = vastworld::dag::tables::tables(&dag, &[24, 14, 12], &[32, 12], 12).map_err(anyhow::Error::msg)?;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&t)?);
        } else {
            vastworld::dag::tables::print(&t);
        }
        return Ok(());
    }
    let bytes = std::fs::metadata(&a.file)?.len();
    let node_bytes: Vec<u64> = dag.nodes.iter().map(format::node_section_bytes).collect();
    let levels: Vec<_> = (0..=dag.levels as usize)
        .map(|d| {
            serde_json::json!({
                "level": d,
                "svo_nodes": dag.svo_counts[d],
                "dag_nodes": dag.nodes.get(d).map(|l| l.len()),
            })
        })
        .collect();
    let j = serde_json::json!({
        "file": a.file.display().to_string(),
        "levels": dag.levels,
        "voxels": dag.voxel_count(),
        "svo_nodes_lambda_upper": dag.svo_node_count(),
        "dag_nodes": dag.dag_node_count(),
        "distinct_colors_lambda": dag.distinct_colors(),
        "world_to_grid": { "origin": dag.grid.origin.to_array(), "scale": dag.grid.scale,
                           "rule": "grid = (world - origin) * scale" },
        "per_level": levels,
        "section_bytes": {
            "NODES": node_bytes.iter().sum::<u64>(),
            "COLORS": 4 * dag.svo_node_count(),
            "NORMALS": 4 * dag.svo_node_count(),
            "BUILD": dag.build_info.len(),
        },
        "file_bytes": bytes,
        "build": serde_json::from_str::<serde_json::Value>(&dag.build_info).unwrap_or(serde_json::Value::Null),
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&j)?);
        return Ok(());
    }
    println!("{}", a.file.display());
    println!("  levels L            {}", dag.levels);
    println!("  voxels              {}", dag.voxel_count());
    println!("  SVO nodes (Λ)       {}", dag.svo_node_count());
    println!("  DAG nodes           {}", dag.dag_node_count());
    println!("  distinct colors (λ) {}", dag.distinct_colors());
    let o = dag.grid.origin;
    println!(
        "  world→grid          grid = (world − ({:.6}, {:.6}, {:.6})) × {:.6}",
        o.x, o.y, o.z, dag.grid.scale
    );
    println!("  level   SVO nodes   DAG nodes  NODES bytes");
    for (d, &count) in dag.svo_counts.iter().enumerate() {
        match dag.nodes.get(d) {
            Some(l) => println!("  {d:>5} {count:>11} {:>11} {:>12}", l.len(), node_bytes[d]),
            None => println!("  {d:>5} {count:>11}      (leaves, implicit)"),
        }
    }
    if a.quality {
        let b: serde_json::Value = serde_json::from_str(&dag.build_info).unwrap_or_default();
        match serde_json::from_value::<quantize::Quality>(b["quality"].clone()) {
            Ok(q) => {
                println!(
                    "  quantization        {} color bits ({} clusters), {} normal bits",
                    b["color_bits"], b["color_clusters"], b["normal_bits"]
                );
                println!(
                    "  RGB error (sRGB8)   mean {:.3} / {:.3} / {:.3}, max {} / {} / {}",
                    q.rgb_mean[0], q.rgb_mean[1], q.rgb_mean[2], q.rgb_max[0], q.rgb_max[1], q.rgb_max[2]
                );
                println!(
                    "  CIE94 ΔE            mean {:.4}, max {:.4}",
                    q.delta_e94_mean, q.delta_e94_max
                );
                println!(
                    "  normal error        mean {:.4}°, max {:.4}°",
                    q.normal_deg_mean, q.normal_deg_max
                );
            }
            Err(_) => println!("  quantization        (no quality recorded: built by an older version)"),
        }
    }
    println!(
        "  sections (as decoded): NODES {} B, COLORS {} B, NORMALS {} B, BUILD {} B; file {} B",
        node_bytes.iter().sum::<u64>(),
        4 * dag.svo_node_count(),
        4 * dag.svo_node_count(),
        dag.build_info.len(),
        bytes
    );
    Ok(())
}

#[derive(Args)]
pub struct VerifyArgs {
    pub file: PathBuf,
    /// The scene the file was built from.
    #[arg(long)]
    pub against: PathBuf,
}

pub fn verify_cmd(a: &VerifyArgs) -> Result<()> {
    let dag = format::load(&a.file)?;
    let p = prepare(&a.against, Some(dag.levels))?;
    let report = with_source(&p, |src, grid| {
        if (grid.origin - dag.grid.origin).abs().max_element() > 1e-9 * grid.origin.abs().max_element().max(1.0)
            || (grid.scale - dag.grid.scale).abs() > 1e-12 * grid.scale
        {
            bail!("the scene's world→grid transform differs from the file's: not the same input");
        }
        // A quantized build: expected attributes go through the recorded quantizer.
        let b: serde_json::Value = serde_json::from_str(&dag.build_info).unwrap_or_default();
        let centers: Vec<[f32; 3]> = serde_json::from_value(b["color_centers_lab"].clone()).unwrap_or_default();
        let nb = b["normal_bits"].as_u64().unwrap_or(32) as u32;
        quantize::check_normal_bits(nb).map_err(anyhow::Error::msg)?;
        let quant = quantize::ColorQuantizer::from_centers(&centers);
        Ok(verify_mapped(&dag, src, 8, &|c| quant.apply(c), &|n| {
            quantize::quantize_normal(n, nb)
        }))
    })?;
    println!(
        "{} voxels from {}, {} in the DAG: {} missing, {} attribute mismatches",
        report.source_voxels,
        a.against.display(),
        report.dag_voxels,
        report.missing,
        report.attribute_mismatches
    );
    if !report.ok() {
        bail!("verification FAILED");
    }
    println!("verified: every voxel and attribute matches");
    Ok(())
}

#[derive(Copy, Clone, PartialEq, Eq, ValueEnum)]
pub enum Space {
    World,
    Grid,
}

#[derive(Args)]
pub struct RenderArgs {
    pub file: PathBuf,
    /// Use the CPU reference ray caster.
    #[arg(long)]
    pub cpu: bool,
    /// Use the GPU ray caster (the default).
    #[arg(long)]
    pub gpu: bool,
    /// Vulkan device for --gpu: index or part of its name.
    #[arg(long, default_value = "auto")]
    pub device: vastworld::gpu::DeviceSelector,
    /// Run the GPU with the validation layer (fails on any message).
    #[arg(long)]
    pub validation: bool,
    /// Print per-pass GPU timings.
    #[arg(long)]
    pub timings: bool,
    /// Hard shadows (a shadow ray per lit hit).
    #[arg(long)]
    pub shadows: bool,
    /// One mirror bounce for voxels with reflectance.
    #[arg(long)]
    pub reflections: bool,
    /// Single-bounce color bleeding: stratified hemisphere samples per pixel (0 = off).
    #[arg(long, default_value_t = 0)]
    pub gi_samples: u32,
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
    /// Image size WxH.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Coordinates of --eye/--target: world (the input's) or grid (voxels).
    #[arg(long, value_enum, default_value = "world")]
    pub space: Space,
    /// Stop descending below this projected node size in pixels (0 = full resolution).
    #[arg(long, default_value_t = 1.0)]
    pub lod_pixels: f32,
    /// Color of rays that miss: linear RGB, each channel 0–1 (the PNG stores it
    /// sRGB-encoded), e.g. 0.05,0.05,0.08.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0,0,0")]
    pub background: Vec3,
    #[arg(short, long)]
    pub output: PathBuf,
    /// Per-pixel hit AOV as EXR (u32 channels x, y, z, level, index_lo, index_hi; f32 depth).
    #[arg(long)]
    pub aov: Option<PathBuf>,
    /// Render a numbered sequence (OUT_0000.png, …) from a CSV camera path:
    /// eye_x,eye_y,eye_z,target_x,target_y,target_z[,fovy] per line.
    #[arg(long)]
    pub camera_path: Option<PathBuf>,
    /// Direction toward the sun, in both the ray caster and the light shafts (default
    /// 0.4,0.8,0.3).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub light_dir: Option<Vec3>,
    /// Light shafts over the ray-cast image, in the same submission: the scattering shadow
    /// map ray cast from the sun, then the shafts' stages with the options below; the PNG is
    /// the composed frame. σt is per voxel (the frame is in grid units).
    #[arg(long, conflicts_with = "cpu")]
    pub shafts: bool,
    #[command(flatten, next_help_heading = "Light shafts (with --shafts)")]
    pub shaft: ShaftStyle,
}

impl RenderArgs {
    /// The defaults of `vastworld render FILE -o OUTPUT --device DEVICE`.
    pub fn new(file: &Path, output: PathBuf, device: &vastworld::gpu::DeviceSelector) -> Self {
        use clap::Parser;
        #[derive(Parser)]
        struct Cmd {
            #[command(flatten)]
            a: RenderArgs,
        }
        let args = [
            std::ffi::OsStr::new("render"),
            "-o".as_ref(),
            output.as_os_str(),
            "--".as_ref(),
            file.as_os_str(),
        ];
        let mut a = Cmd::try_parse_from(args).expect("render's defaults parse").a;
        a.device = device.clone();
        a
    }
}

pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}`: expected WxH"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{s}`: `{v}` is not a size"))
    };
    let (w, h) = (p(w)?, p(h)?);
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("`{s}`: each side must be 1..=16384"));
    }
    Ok((w, h))
}

pub fn render_cmd(a: &RenderArgs) -> Result<()> {
    use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag, GpuImage, raycast};
    if !(a.lod_pixels >= 0.0 && a.lod_pixels.is_finite()) {
        bail!("--lod-pixels must be a finite number ≥ 0");
    }
    if a.cpu && a.gpu {
        bail!("--cpu and --gpu exclude each other");
    }
    if !a.background.cmpge(Vec3::ZERO).all() || !a.background.cmple(Vec3::ONE).all() {
        bail!(
            "--background {},{},{}: each channel is linear RGB in 0–1 (not 0–255)",
            a.background.x,
            a.background.y,
            a.background.z
        );
    }
    let bytes = std::fs::read(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    let (dag, enc, compressed) =
        format::from_bytes_compressed(&bytes).map_err(|m| anyhow::anyhow!("{}: {m}", a.file.display()))?;
    drop(bytes);
    let to_grid = |v: Vec3| match a.space {
        Space::World => dag.grid.to_grid(v.as_dvec3()).as_vec3(),
        Space::Grid => v,
    };
    // One camera, or a numbered sequence from --camera-path.
    let frames: Vec<(Camera, PathBuf, Option<PathBuf>)> = match &a.camera_path {
        None => vec![(
            {
                let (eye, target) = match super::eye_target(a.eye, a.target)? {
                    Some((e, t)) => (to_grid(e), to_grid(t)),
                    None => super::frame_dag(&dag, a.fovy, a.size, a.space == Space::World),
                };
                Camera::look_at(eye, target, a.up, a.fovy, a.size.0, a.size.1)?
            },
            a.output.clone(),
            a.aov.clone(),
        )],
        Some(path) => {
            let keys = parse_camera_path(path, a.fovy)?;
            let numbered = super::numbered;
            keys.iter()
                .enumerate()
                .map(|(i, &(eye, target, fovy))| {
                    let cam = Camera::look_at(to_grid(eye), to_grid(target), a.up, fovy, a.size.0, a.size.1)
                        .with_context(|| format!("{} frame {i}", path.display()))?;
                    Ok((cam, numbered(&a.output, i), a.aov.as_ref().map(|p| numbered(p, i))))
                })
                .collect::<Result<_>>()?
        }
    };
    if a.gi_samples > 4096 {
        bail!("--gi-samples {}: at most 4096", a.gi_samples);
    }
    let light_dir = match a.light_dir {
        Some(l) if !(l.is_finite() && l.length() > 1e-6) => {
            bail!("--light-dir {},{},{}: a finite, non-zero direction", l.x, l.y, l.z)
        }
        Some(l) => l.normalize(),
        None => TraceOptions::default().light_dir,
    };
    // Before anything is rendered: shaft options without --shafts would be ignored.
    let st = &a.shaft;
    if !a.shafts {
        let given = [
            (st.fill.is_some(), "--fill"),
            (st.epipolar_dilate.is_some(), "--epipolar-dilate"),
            (st.epipolar_close.is_some(), "--epipolar-close"),
            (st.holes.is_some(), "--holes"),
            (st.tf.is_some(), "--tf"),
            (st.naive.is_some(), "--naive"),
            (st.minmax_2d, "--minmax-2d"),
            (st.sigma_t.is_some(), "--sigma-t"),
            (st.epipolar_slices.is_some(), "--epipolar-slices"),
        ];
        if let Some((_, what)) = given.iter().find(|(g, _)| *g) {
            bail!("{what} is a light-shaft option: add --shafts");
        }
    }
    let shaft_opts = if a.shafts {
        Some((st.options(false)?, st.transfer_function()?))
    } else {
        None
    };
    let opts = TraceOptions {
        lod_pixels: a.lod_pixels,
        background: a.background,
        shadows: a.shadows,
        reflections: a.reflections,
        gi_samples: a.gi_samples,
        light_dir,
        ..Default::default()
    };
    // The ray-cast image, or the frame composed with light shafts (linear RGBA).
    let write =
        |img: &GpuImage, composed: Option<&[[f32; 4]]>, out: &Path, aov: &Option<PathBuf>, secs: f64| -> Result<()> {
            let hits = img.hits.iter().filter(|h| h.is_some()).count();
            let rgba: Vec<u8> = img.color.iter().flat_map(|c| c.to_le_bytes()).collect();
            let (w, h) = (img.width, img.height);
            let mut outputs: Vec<super::Output> = vec![(
                out.to_path_buf(),
                Box::new(move |p: &Path| match composed {
                    Some(c) => Ok(image_io::write_png_linear(p, w, h, c)?),
                    None => Ok(image_io::write_png_rgba8(p, w, h, &rgba)?),
                }),
            )];
            if let Some(aov) = aov {
                let scale = dag.grid.scale as f32;
                outputs.push((aov.clone(), Box::new(move |p: &Path| write_aov(p, img, scale))));
            }
            super::write_together(outputs)?;
            let gpu_ms: f64 = img.timings.iter().map(|t| t.ms).sum();
            println!(
                "rendered {}x{}{} on the {} in {:.3} s{} ({} of {} pixels hit) -> {}",
                img.width,
                img.height,
                if composed.is_some() { " with light shafts" } else { "" },
                if a.cpu { "CPU" } else { "GPU" },
                secs,
                if a.cpu {
                    String::new()
                } else {
                    format!(", GPU time {gpu_ms:.3} ms")
                },
                hits,
                img.hits.len(),
                out.display()
            );
            if a.timings {
                for t in &img.timings {
                    println!("  {:<24} {:>9.3} ms", t.name, t.ms);
                }
            }
            if let Some(aov) = aov {
                println!("hit AOV -> {}", aov.display());
            }
            Ok(())
        };
    if a.cpu {
        // The trace, the image as the GPU's, the PNG's bytes and the AOV's channels.
        let per_pixel = vastworld::dag::trace::RENDER_BYTES_PER_PIXEL
            + (std::mem::size_of::<u32>() + std::mem::size_of::<Option<vastworld::passes::dag_raycast::PixelHit>>())
                as u64
            + 4
            + if a.aov.is_some() { 32 } else { 0 };
        super::check_host_memory(
            &format!("render --cpu at {}x{}", a.size.0, a.size.1),
            a.size.0 as u64 * a.size.1 as u64 * per_pixel,
        )?;
        for (cam, out, aov) in &frames {
            let t0 = std::time::Instant::now();
            let img = raycast::reference(&dag, cam, &opts);
            write(&img, None, out, aov, t0.elapsed().as_secs_f64())?;
        }
        return Ok(());
    }
    let ctx = super::gpu_context(&a.device, a.validation).context("use --cpu for the CPU reference")?;
    // The GPU reads the file's encodings (all compressions for NODES files).
    let geometry = enc.geometry.unwrap_or_else(vastworld::dag::encode::EncodeOptions::all);
    let layout = if enc.palette {
        AttrLayout::Palette
    } else {
        AttrLayout::Plain
    };
    // The file's compressed sections go up as loaded (no second encoding or compression).
    let gdag = GpuDag::upload_with(&ctx, &dag, geometry, layout, &compressed)?;
    println!("GPU: {} ({} MiB of scene data)", ctx.info().name, gdag.bytes >> 20);
    if let Some((sopts, tf)) = &shaft_opts {
        use vastworld::passes::shafts::dag_source::dag_bounds;
        use vastworld::passes::shafts::gpu_dag_source::DagShaftScene;
        use vastworld::passes::shafts::gpu_over_raycast::RaycastShaftsPass;
        use vastworld::passes::shafts::gpu_tf::GpuTf;
        let (lo, hi) = dag_bounds(&dag);
        if st.sigma_t.is_none() {
            println!(
                "σt = {:.6} per voxel: 0.75 / the occupied box's diagonal {:.1} voxels (--sigma-t sets it, per voxel)",
                super::shafts_cmds::scene_sigma_t(lo, hi),
                (hi - lo).length()
            );
        }
        let pass = RaycastShaftsPass::new(&ctx)?;
        let scene = DagShaftScene::upload(&ctx, &dag)?;
        let gtf = tf.as_ref().map(|t| GpuTf::upload(&ctx, t)).transpose()?;
        for (cam, out, aov) in &frames {
            let frame = st.frame(light_dir, lo, hi, *cam)?;
            let t0 = std::time::Instant::now();
            let r = pass.render(&ctx, &gdag, &scene, &frame, &opts, sopts, gtf.as_ref())?;
            let color: Vec<[f32; 4]> = r.shafts.color.iter().map(|c| c.to_array()).collect();
            write(&r.image, Some(&color), out, aov, t0.elapsed().as_secs_f64())?;
        }
        return Ok(());
    }
    let pass = DagRaycastPass::new(&ctx)?;
    for (cam, out, aov) in &frames {
        let t0 = std::time::Instant::now();
        let img = pass.render(&ctx, &gdag, cam, &opts)?;
        write(&img, None, out, aov, t0.elapsed().as_secs_f64())?;
    }
    // The validation messages (teardown included) are read by the shared exit path.
    Ok(())
}

/// A camera path: one frame per line, `eye_x,eye_y,eye_z,target_x,target_y,target_z[,fovy]`
/// (in the --space of the command); blank lines and lines starting with `#` are skipped.
pub fn parse_camera_path(path: &Path, default_fovy: f32) -> Result<Vec<(Vec3, Vec3, f32)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f32> = line
            .split(',')
            .map(|f| f.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("{}:{}: not a list of numbers: `{line}`", path.display(), n + 1))?;
        if !(v.len() == 6 || v.len() == 7) || v.iter().any(|x| !x.is_finite()) {
            bail!(
                "{}:{}: expected 6 or 7 finite numbers (eye, target[, fovy]), got `{line}`",
                path.display(),
                n + 1
            );
        }
        if out.len() >= 100_000 {
            bail!("{}: more than 100000 frames", path.display());
        }
        out.push((
            Vec3::new(v[0], v[1], v[2]),
            Vec3::new(v[3], v[4], v[5]),
            v.get(6).copied().unwrap_or(default_fovy),
        ));
    }
    if out.is_empty() {
        bail!("{}: no frames", path.display());
    }
    Ok(out)
}

/// EXR with u32 channels (misses = 0xFFFFFFFF, i.e. −1 as i32) and f32 world depth.
fn write_aov(path: &Path, img: &vastworld::passes::dag_raycast::GpuImage, grid_scale: f32) -> Result<()> {
    use exr::prelude::*;
    let n = img.hits.len();
    let mut ch: Vec<Vec<u32>> = (0..6).map(|_| Vec::with_capacity(n)).collect();
    let mut depth = Vec::with_capacity(n);
    for h in &img.hits {
        match h {
            Some((coords, level, index, t)) => {
                let v = [
                    coords[0],
                    coords[1],
                    coords[2],
                    *level,
                    *index as u32,
                    (*index >> 32) as u32,
                ];
                for (c, x) in ch.iter_mut().zip(v) {
                    c.push(x);
                }
                depth.push(t / grid_scale);
            }
            None => {
                ch.iter_mut().for_each(|c| c.push(u32::MAX));
                depth.push(-1.0);
            }
        }
    }
    let names = ["x", "y", "z", "level", "index_lo", "index_hi"];
    let mut channels: Vec<AnyChannel<FlatSamples>> = names
        .iter()
        .zip(ch)
        .map(|(nm, v)| AnyChannel::new(*nm, FlatSamples::U32(v)))
        .collect();
    channels.push(AnyChannel::new("depth", FlatSamples::F32(depth)));
    let layer = Layer::new(
        (img.width as usize, img.height as usize),
        LayerAttributes::named("hits"),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    image_io::write_atomic(
        path,
        |w| Image::from_layer(layer).write().non_parallel().to_buffered(w), // deterministic bytes
        |source| image_io::ImageIoError::Exr {
            path: path.to_path_buf(),
            source,
        },
    )?;
    Ok(())
}

#[derive(Args)]
pub struct CompareArgs {
    pub a: PathBuf,
    pub b: PathBuf,
}

pub fn compare_cmd(a: &CompareArgs) -> Result<()> {
    let c = vastworld::image_compare::compare_files(&a.a, &a.b)?;
    println!("SSIM {:.6}", c.ssim);
    if c.psnr_db.is_infinite() {
        println!("PSNR inf dB (identical)");
    } else {
        println!("PSNR {:.3} dB", c.psnr_db);
    }
    Ok(())
}
