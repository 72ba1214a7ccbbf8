//! The `vastworld` command line.

mod cli;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use vastworld::gpu::device::{self, REQUIRED_FEATURES};
use vastworld::gpu::instance::{Instance, InstanceOptions};
use vastworld::gpu::{ContextOptions, DeviceSelector};
use vastworld::image_io;
use vastworld::passes::selftest::{SelftestReport, run_selftest};

#[derive(Parser)]
#[command(name = "vastworld", version, about = "Vulkan renderer for large virtual worlds")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Let glTF URIs and OBJ material/texture paths name files outside the scene file's
    /// directory tree (absolute paths, `..`); refused by default.
    #[arg(long, global = true)]
    allow_external_uris: bool,
}

#[derive(Args, Clone)]
struct GpuArgs {
    /// Vulkan device: index or (part of) its name; default prefers discrete, integrated, CPU.
    #[arg(long, default_value = "auto")]
    device: DeviceSelector,
    /// Use the staging upload/readback path even where memory is host-visible.
    #[arg(long)]
    force_staging: bool,
}

#[derive(Subcommand)]
enum Command {
    /// List every Vulkan device with its limits; mark the one that would be selected.
    Devices {
        #[arg(long, default_value = "auto")]
        device: DeviceSelector,
    },
    /// Run both reference pipelines with validation on and compare them with the CPU.
    Selftest {
        #[command(flatten)]
        gpu: GpuArgs,
    },
    /// Voxelize a scene (.gltf/.glb/.obj/.vox) into a .vwdag file (or, with --shard i/N,
    /// into one part of a sharded build).
    Build(cli::voxel_cmds::BuildArgs),
    /// Merge the parts of a sharded build into the .vwdag the one-machine build writes.
    Merge(cli::shard_cmds::MergeArgs),
    /// Levels, node counts, Λ, λ, the world→grid transform and section sizes of a .vwdag.
    Stats(cli::voxel_cmds::StatsArgs),
    /// Re-voxelize the input and check every voxel and attribute through the DAG.
    Verify(cli::voxel_cmds::VerifyArgs),
    /// Ray-cast a .vwdag into a PNG (CPU reference; --aov writes the per-pixel hits).
    Render(cli::voxel_cmds::RenderArgs),
    /// SSIM and PSNR of two images (e.g. renders of a lossless and a quantized build).
    Compare(cli::voxel_cmds::CompareArgs),
    /// Stylized light shafts (single scattering with occluder manipulation) of a scene.
    Shafts(Box<cli::shafts_cmds::ShaftArgs>),
    /// Many omnidirectional depth maps at once (MegaViews, ManyLoDs or brute force) → EXR.
    Views(Box<cli::views_cmds::ViewsArgs>),
    /// Instant radiosity: VPLs from the sun, their shadow maps by MegaViews, gathering,
    /// cross bilateral filter → PNG.
    Gi(Box<cli::gi_cmds::GiArgs>),
    /// Glowing particles shadowed by their omnidirectional MegaViews maps → PNG.
    Particles(Box<cli::gi_cmds::ParticlesArgs>),
    /// Canonical-angle city views: `city prep` and `city render`.
    #[command(subcommand)]
    City(cli::city_cmds::CityCommand),
    /// Fly through a scene in a window: DAG ray casting (LOD, shadows, reflections, GI
    /// samples), light shafts, city views; overlay, screenshots, camera paths.
    View(Box<cli::view::ViewArgs>),
    /// Benchmarks (see `bench build --help`).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Self-test, the rendered procedural mesh (PNG + depth EXR), and the embedded courtyard
    /// built into a compressed DAG and ray cast on the GPU with shadows, reflections and
    /// color bleeding (out/courtyard.png).
    Demo {
        #[command(flatten)]
        gpu: GpuArgs,
        /// Output directory.
        #[arg(short, long, default_value = "out")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Voxelization + DAG build throughput (voxels/s) and peak RSS per scene and level.
    Build(cli::bench_cmds::BenchBuildArgs),
    /// GPU ray casting time of every geometry encoding × attribute layout, side by side.
    Raycast(cli::bench_cmds::BenchRaycastArgs),
    /// Canonical view (both passes) vs the plain view of a city, side by side, and prep time.
    City(cli::city_cmds::BenchCityArgs),
    /// Light-shaft stages: min-max vs naive visibility, 1D epipolar vs 2D closure,
    /// heterogeneity steps and resolution, per-stage times.
    Shafts(cli::shafts_bench::BenchShaftsArgs),
    /// MegaViews vs ManyLoDs vs brute force over view counts: table, JSON, PNG plot and the
    /// per-stage breakdown.
    Views(Box<cli::views_cmds::BenchViewsArgs>),
    /// Redraws the PNG plot of a `bench views` JSON (next to it, or -o), without measuring.
    ViewsPlot(cli::views_cmds::ViewsPlotArgs),
}

fn main() -> ExitCode {
    // A closed stdout (`vastworld devices | head`) ends the process quietly, as it does for
    // other Unix tools, instead of a panic in println!.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    cli::set_scene_options(vastworld::scene::LoadOptions {
        allow_external_uris: cli.allow_external_uris,
    });
    let r = match cli.command {
        Command::Devices { device } => devices(&device),
        Command::Selftest { gpu } => selftest(&gpu).map(|_| ()),
        Command::Demo { gpu, out } => demo(&gpu, &out),
        Command::Build(a) => cli::voxel_cmds::build_cmd(&a),
        Command::Merge(a) => cli::shard_cmds::merge_cmd(&a),
        Command::Stats(a) => cli::voxel_cmds::stats_cmd(&a),
        Command::Verify(a) => cli::voxel_cmds::verify_cmd(&a),
        Command::Render(a) => cli::voxel_cmds::render_cmd(&a),
        Command::Compare(a) => cli::voxel_cmds::compare_cmd(&a),
        Command::Bench(BenchCommand::Build(a)) => cli::bench_cmds::bench_build(&a),
        Command::Bench(BenchCommand::Raycast(a)) => cli::bench_cmds::bench_raycast(&a),
        Command::Bench(BenchCommand::City(a)) => cli::city_cmds::bench_city(&a),
        Command::Bench(BenchCommand::Shafts(a)) => cli::shafts_bench::bench_shafts(&a),
        Command::Bench(BenchCommand::Views(a)) => cli::views_cmds::bench_views(&a),
        Command::Bench(BenchCommand::ViewsPlot(a)) => cli::views_cmds::views_plot(&a),
        Command::City(c) => cli::city_cmds::city_cmd(&c),
        Command::Views(a) => cli::views_cmds::views_cmd(&a),
        Command::Gi(a) => cli::gi_cmds::gi_cmd(&a),
        Command::Particles(a) => cli::gi_cmds::particles_cmd(&a),
        Command::Shafts(a) => cli::shafts_cmds::shafts_cmd(&a),
        Command::View(a) => cli::view::view_cmd(&a),
    };
    // Every command's validation messages end here: printed, and the run fails.
    let r = match (r, cli::validation_verdict()) {
        (Ok(()), v) => v,
        (Err(e), _) => Err(e),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // A --device that names no device is a usage error (exit 2, as clap's are),
            // not a GPU failure: say which devices there are.
            let unknown = e
                .chain()
                .find_map(|c| match c.downcast_ref::<vastworld::gpu::GpuError>() {
                    Some(vastworld::gpu::GpuError::DeviceNotFound { wanted, available }) => {
                        Some((wanted.clone(), available.clone()))
                    }
                    _ => None,
                });
            if let Some((wanted, available)) = unknown {
                eprintln!("error: --device {wanted}: no such Vulkan device; the devices are: {available}");
                return ExitCode::from(2);
            }
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn mib(b: u64) -> String {
    format!("{} MiB", b >> 20)
}

fn devices(sel: &DeviceSelector) -> Result<()> {
    let instance = Instance::new(&InstanceOptions::default()).context("creating the Vulkan instance")?;
    let list = device::enumerate(&instance.raw, REQUIRED_FEATURES)?;
    if list.is_empty() {
        anyhow::bail!("no Vulkan device found (install mesa-vulkan-drivers for lavapipe)");
    }
    let chosen = device::select(&list, sel);
    for d in &list {
        let mark = matches!(&chosen, Ok(c) if c.index == d.index);
        let l = &d.limits;
        println!(
            "{} [{}] {}{}",
            if mark { "*" } else { " " },
            d.index,
            d.name,
            if mark { "  (selected)" } else { "" }
        );
        println!("      type           {}", d.type_name());
        println!("      driver         {} — {}", d.driver_name, d.driver_info);
        println!("      api            Vulkan {}", d.api_string());
        println!("      subgroup size  {}", d.subgroup_size);
        println!(
            "      storage range  {}   max allocation {}   texel buffer {} texels",
            mib(l.max_storage_buffer_range as u64),
            mib(d.max_memory_allocation_size),
            l.max_texel_buffer_elements
        );
        println!(
            "      shared memory  {} KiB   workgroup invocations {}   push constants {} B",
            l.max_compute_shared_memory_size / 1024,
            l.max_compute_work_group_invocations,
            l.max_push_constants_size
        );
        println!(
            "      image 2D       {}   sub-pixel bits {}   timestamp period {} ns ({} valid bits)",
            l.max_image_dimension2_d, l.sub_pixel_precision_bits, l.timestamp_period, d.timestamp_valid_bits
        );
        let optional: Vec<_> = d.optional.iter().map(|f| f.name()).collect();
        println!(
            "      optional       {}",
            if optional.is_empty() {
                "-".into()
            } else {
                optional.join(", ")
            }
        );
        println!(
            "      device memory  {} (largest device-local heap)",
            mib(d.device_local_bytes)
        );
        if !d.usable() {
            let why: Vec<_> = d.missing.iter().map(|f| f.name().to_string()).collect();
            println!("      NOT USABLE     missing: {}", why.join(", "));
        }
    }
    if let Err(e) = chosen {
        return Err(anyhow::Error::new(e).context("no device selected"));
    }
    Ok(())
}

fn validated_options(gpu: &GpuArgs) -> ContextOptions {
    ContextOptions {
        instance: InstanceOptions {
            validation: true,
            sync_validation: true,
            ..Default::default()
        },
        device: gpu.device.clone(),
        force_staging: gpu.force_staging,
        ..Default::default()
    }
}

/// Runs the self-test with validation; fails on any mismatch or validation message.
fn selftest(gpu: &GpuArgs) -> Result<SelftestReport> {
    let ctx = cli::gpu_context_with(&validated_options(gpu))?;
    let log = ctx.validation_log();
    println!(
        "device: {} ({}, Vulkan {}){}",
        ctx.info().name,
        ctx.info().type_name(),
        ctx.info().api_string(),
        if ctx.force_staging { ", staging path forced" } else { "" }
    );
    let report = run_selftest(&ctx, 256, 256)?;
    drop(ctx); // teardown inside validation: leaks are reported now
    println!(
        "compute: {} elements, {} queued, {} mismatches vs CPU",
        report.compact_n, report.compact_queued, report.compact_mismatches
    );
    println!(
        "raster:  {}x{}, {} px covered, triangle ids agree on {:.4}%, max depth error {:.2e}",
        report.image.width,
        report.image.height,
        report.raster_covered,
        report.raster_id_agreement * 100.0,
        report.raster_max_depth_error
    );
    println!("rounding: {}", report.rounding);
    println!("GPU timings:");
    for t in &report.timings {
        println!("  {:<32} {:>9.3} ms", t.name, t.ms);
    }
    // The shared exit path prints the messages; the verdict counts them here too.
    let messages = log.count();
    let mut failures = report.failures();
    if messages != 0 {
        failures.push(format!("{messages} validation message(s)"));
    }
    if !failures.is_empty() {
        anyhow::bail!("self-test FAILED:\n  {}", failures.join("\n  "));
    }
    println!("self-test passed (validation + synchronization validation: 0 messages)");
    Ok(report)
}

fn demo(gpu: &GpuArgs, out: &Path) -> Result<()> {
    let report = selftest(gpu)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let img = &report.image;
    let png = out.join("selftest_mesh.png");
    image_io::write_png_rgba8(&png, img.width, img.height, &img.color)?;
    let exr = out.join("selftest_depth.exr");
    image_io::write_exr_depth(&exr, img.width, img.height, &img.depth)?;
    println!("wrote {} and {}", png.display(), exr.display());

    // The embedded courtyard: voxelized into a compressed DAG and ray cast on the GPU with
    // shadows, reflections and color bleeding.
    use cli::voxel_cmds::{BuildArgs, RenderArgs, Space, build_cmd, render_cmd};
    let dag = out.join("courtyard.vwdag");
    let dag_path = dag.clone();
    build_cmd(&BuildArgs::compressed(
        PathBuf::from("@courtyard"),
        Some(10),
        dag.clone(),
    ))?;
    render_cmd(&RenderArgs {
        validation: true,
        timings: true,
        shadows: true,
        reflections: true,
        gi_samples: 8,
        eye: Some(glam::Vec3::new(8.0, 5.0, 9.0)),
        target: Some(glam::Vec3::new(0.0, 0.8, 0.0)),
        size: (480, 320),
        space: Space::World,
        background: glam::Vec3::new(0.55, 0.7, 0.9),
        aov: Some(out.join("courtyard_hits.exr")),
        ..RenderArgs::new(&dag, out.join("courtyard.png"), &gpu.device)
    })?;
    cli::gi_cmds::demo_gi(&gpu.device, &dag_path, out)?;
    cli::city_cmds::demo_city(&gpu.device, out)?;
    cli::shafts_demo::demo_shafts(&gpu.device, &dag_path, out)?;
    Ok(())
}
