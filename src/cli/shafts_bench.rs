//! `vastworld bench shafts`: the light-shaft stages timed, configuration by configuration,
//! and the seed's comparisons as ratios of two configurations' stages measured in one run.
//! The configurations, comparisons and accuracy checks are tables ([`configs`],
//! [`RATIOS`], [`ACCURACY`]); a new comparison is a row.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::gpu::DeviceSelector;
use vastworld::image_io;
use vastworld::passes::shafts::frame::ShaftFrame;
use vastworld::passes::shafts::gpu_hetero::GpuHeteroVolumes;
use vastworld::passes::shafts::hetero::{BlendVolumes, Bounds, NoiseVolume};
use vastworld::passes::shafts::render::{
    Epipolar, HeteroStage, Occluders, ShaftExtras, ShaftOptions, ShaftOutput, ShaftRenderer, Visibility,
};
use vastworld::passes::shafts::scene::ShaftScene;

use super::shafts_cmds::{context, load_scene, scene_sigma_t};
use super::voxel_cmds::parse_size;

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

/// One timed configuration of the frame: its key, its options, and the heterogeneity
/// stage's (steps, downsample) when it has one.
struct Config {
    key: &'static str,
    opts: ShaftOptions,
    hetero: Option<(u32, u32)>,
}

/// The configurations, from the frame `base` (epipolar visibility, host-timed stages).
fn configs(a: &BenchShaftsArgs, base: &ShaftOptions, slices: u32, hetero_steps: u32) -> Vec<Config> {
    let with = |visibility: Visibility, occluders: Occluders| ShaftOptions {
        visibility,
        occluders,
        ..base.clone()
    };
    let plain = |key, visibility| Config {
        key,
        opts: with(visibility, Occluders::default()),
        hetero: None,
    };
    let hetero = |key, steps, down| Config {
        key,
        opts: base.clone(),
        hetero: Some((steps, down)),
    };
    let epi = Visibility::Epipolar(slices);
    vec![
        plain("epipolar", epi),
        plain("minmax", Visibility::MinMax),
        plain("naive", Visibility::Naive(a.naive)),
        Config {
            key: "closing_2d",
            opts: with(
                epi,
                Occluders {
                    fill: Some(((a.kernel - 1) / 2) as f32),
                    ..Default::default()
                },
            ),
            hetero: None,
        },
        Config {
            key: "closing_epipolar",
            opts: with(
                epi,
                Occluders {
                    epipolar: Some(Epipolar::Close(a.kernel)),
                    ..Default::default()
                },
            ),
            hetero: None,
        },
        hetero("hetero_64", 64, 1),
        hetero("hetero_many", hetero_steps, 1),
        hetero("hetero_quarter", 64, 2),
        hetero("hetero_sixteenth", 64, 4),
    ]
}

/// A comparison: the stages of configuration `slow` against those of `fast`.
struct Ratio {
    key: &'static str,
    label: &'static str,
    slow: (&'static str, &'static [&'static str]),
    fast: (&'static str, &'static [&'static str]),
    /// The seed's target for slow / fast.
    target: Option<f64>,
}

const VIS_NAIVE: &[&str] = &["visibility (naive)"];
const HETERO: &[&str] = &["heterogeneity"];

/// Seed §5.5's comparisons.
const RATIOS: &[Ratio] = &[
    Ratio {
        key: "visibility",
        label: "visibility: naive vs 2D min-max mipmaps",
        slow: ("naive", VIS_NAIVE),
        fast: ("minmax", &["visibility (min-max mipmaps)"]),
        target: Some(10.0),
    },
    Ratio {
        key: "visibility_epipolar",
        label: "visibility: naive vs epipolar 1D min-max (rectification + rays)",
        slow: ("naive", VIS_NAIVE),
        fast: (
            "epipolar",
            &["epipolar rectification", "visibility (epipolar 1D min-max)"],
        ),
        target: Some(10.0),
    },
    Ratio {
        key: "visibility_epipolar_rays",
        label: "visibility: naive vs epipolar 1D min-max rays alone",
        slow: ("naive", VIS_NAIVE),
        fast: ("epipolar", &["visibility (epipolar 1D min-max)"]),
        target: None,
    },
    Ratio {
        key: "closing",
        label: "closing: 2D (r = (k - 1)/2) vs 1D epipolar (kernel k)",
        slow: ("closing_2d", &["hole filling (2D closing)"]),
        fast: ("closing_epipolar", &["epipolar enhancement"]),
        target: Some(10.0),
    },
    Ratio {
        key: "hetero",
        label: "heterogeneity: many steps vs 64",
        slow: ("hetero_many", HETERO),
        fast: ("hetero_64", HETERO),
        target: None,
    },
    Ratio {
        key: "hetero_quarter",
        label: "heterogeneity at 64 steps: all pixels vs 1/4 (incl. upsampling)",
        slow: ("hetero_64", HETERO),
        fast: ("hetero_quarter", HETERO),
        target: None,
    },
    Ratio {
        key: "hetero_sixteenth",
        label: "heterogeneity at 64 steps: all pixels vs 1/16 (incl. upsampling)",
        slow: ("hetero_64", HETERO),
        fast: ("hetero_sixteenth", HETERO),
        target: None,
    },
];

/// A visibility method of the given epipolar slice count.
type Method = fn(u32) -> Visibility;

/// The visibility methods whose V̄ is compared with the naive reference.
const ACCURACY: &[(&str, Method)] = &[("minmax", |_| Visibility::MinMax), ("epipolar", Visibility::Epipolar)];

/// Per stage, the median over the repeats of its host wall time.
fn medians(outs: &[ShaftOutput]) -> Vec<(String, f64)> {
    outs[0]
        .wall
        .iter()
        .map(|t| {
            let mut v: Vec<f64> = outs
                .iter()
                .map(|o| o.wall.iter().filter(|u| u.name == t.name).map(|u| u.ms).sum())
                .collect();
            v.sort_by(f64::total_cmp);
            (t.name.clone(), v[v.len() / 2])
        })
        .collect()
}

/// The sum of `stages` in a configuration's medians; an error names a missing stage.
fn stages_ms(timed: &[(&str, Vec<(String, f64)>)], config: &str, stages: &[&str]) -> Result<f64> {
    let (_, m) = timed
        .iter()
        .find(|(k, _)| *k == config)
        .with_context(|| format!("bench shafts: no configuration `{config}`"))?;
    stages
        .iter()
        .map(|s| {
            m.iter()
                .find(|(n, _)| n == s)
                .map(|(_, ms)| *ms)
                .with_context(|| format!("bench shafts: configuration `{config}` has no stage `{s}`"))
        })
        .sum()
}

pub fn bench_shafts(a: &BenchShaftsArgs) -> Result<()> {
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
        let slices = a.slices.unwrap_or(2 * a.shadow_size);
        let base = ShaftOptions {
            shadow_size: a.shadow_size,
            visibility: Visibility::Epipolar(slices),
            stage_wall: true,
            ..Default::default()
        };
        let configs = configs(a, &base, slices, hetero_steps);
        let pb = indicatif::ProgressBar::new((configs.len() + ACCURACY.len() + 1) as u64);
        pb.set_message(path.display().to_string());
        let mut timed = Vec::new();
        for c in &configs {
            let extras = ShaftExtras {
                hetero: c.hetero.map(|(steps, downsample)| HeteroStage {
                    volumes: &vols,
                    bounds,
                    steps,
                    downsample,
                    sigma: 0.01,
                }),
                ..Default::default()
            };
            let outs = (0..a.repeats)
                .map(|_| Ok(r.render_with(&ctx, &gs, &f, &c.opts, &extras)?))
                .collect::<Result<Vec<_>>>()?;
            timed.push((c.key, medians(&outs)));
            pb.inc(1);
        }
        // Accuracy: each method's V̄ against the naive one.
        let visibility = |v: Visibility| -> Result<_> {
            let o = ShaftOptions {
                intermediates: true,
                visibility: v,
                ..base.clone()
            };
            r.render(&ctx, &gs, &f, &o)?.visibility.context("V̄ was asked for")
        };
        let naive_v = visibility(Visibility::Naive(a.naive))?;
        pb.inc(1);
        let mut accuracy = Vec::new();
        for (key, method) in ACCURACY {
            let v = visibility(method(slices))?;
            let d: Vec<f32> = v.data.iter().zip(&naive_v.data).map(|(u, w)| (u - w).abs()).collect();
            let mean = d.iter().sum::<f32>() / d.len() as f32;
            let far = d.iter().filter(|&&e| e > 0.05).count() as f64 / d.len() as f64;
            accuracy.push((*key, mean, far));
            pb.inc(1);
        }
        pb.finish_and_clear();

        println!("\n{}", path.display());
        println!("  per stage (default frame: epipolar visibility, {slices} rows):");
        for (n, ms) in &timed[0].1 {
            println!("    {n:<36} {ms:>10.2} ms");
        }
        println!(
            "  naive: {} steps; kernel k = {}; heterogeneity: {hetero_steps} steps against 64",
            a.naive, a.kernel
        );
        let mut ratios = serde_json::Map::new();
        for q in RATIOS {
            let slow = stages_ms(&timed, q.slow.0, q.slow.1)?;
            let fast = stages_ms(&timed, q.fast.0, q.fast.1)?;
            let target = q.target.map_or(String::new(), |t| format!(" (target ≥ {t}x)"));
            println!(
                "  {:<66} {slow:>9.2} ms vs {fast:>8.2} ms: {:>6.1}x{target}",
                q.label,
                slow / fast
            );
            ratios.insert(
                q.key.into(),
                serde_json::json!({"slow_ms": slow, "fast_ms": fast, "ratio": slow / fast, "target": q.target}),
            );
        }
        for (key, mean, far) in &accuracy {
            println!(
                "  |V̄ − V̄ naive| of {key:<10} mean {mean:.2e}, {:.2} % of pixels > 0.05",
                100.0 * far
            );
        }
        let configs_ms: serde_json::Map<String, serde_json::Value> = timed
            .iter()
            .map(|(k, m)| ((*k).to_string(), serde_json::json!(m)))
            .collect();
        let accuracy: serde_json::Map<String, serde_json::Value> = accuracy
            .iter()
            .map(|(k, mean, far)| {
                (
                    (*k).to_string(),
                    serde_json::json!({"mean_abs": mean, "frac_over_0_05": far}),
                )
            })
            .collect();
        rows.push(serde_json::json!({
            "scene": path.display().to_string(),
            "hetero_steps": hetero_steps,
            "epipolar_slices": slices,
            "configs_ms": configs_ms,
            "ratios": ratios,
            "vs_naive": accuracy,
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
