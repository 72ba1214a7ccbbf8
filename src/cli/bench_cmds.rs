//! `vastworld bench build`: voxelization + DAG build throughput and peak memory, each
//! configuration in its own process so peak RSS is its own.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};
use clap::Args;

#[derive(Args)]
pub struct BenchBuildArgs {
    /// Scenes to build.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Level counts, e.g. 10,11,12.
    #[arg(long, value_delimiter = ',', default_value = "10")]
    pub levels: Vec<u32>,
    /// JSON output.
    #[arg(long, default_value = "out/bench_build.json")]
    pub json: PathBuf,
    /// Also build each scene as N shards + merge for each N given (e.g. 1,4,16), checked
    /// byte for byte against the one-machine build.
    #[arg(long, value_delimiter = ',')]
    pub shards: Vec<u32>,
    /// Shards run at a time (each with cores / parallel threads), standing in for nodes.
    #[arg(long, default_value_t = 2)]
    pub parallel: usize,
}

/// Peak resident set size of this process in bytes (Linux VmHWM), if known.
pub fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn bench_build(a: &BenchBuildArgs) -> Result<()> {
    let exe = std::env::current_exe()?;
    let tmp = tempfile::tempdir()?;
    let mut rows = Vec::new();
    println!(
        "{:<40} {:>3} {:>12} {:>12} {:>9} {:>12} {:>10}",
        "scene", "L", "voxels", "SVO nodes", "seconds", "Mvoxels/s", "peak RSS"
    );
    for input in &a.inputs {
        for &l in &a.levels {
            let out = tmp.path().join("bench.vwdag");
            let o = Command::new(&exe)
                .arg("build")
                .arg(input)
                .args(["--levels", &l.to_string(), "-o"])
                .arg(&out)
                .arg("--summary-json")
                .output()
                .with_context(|| format!("running build on {}", input.display()))?;
            if !o.status.success() {
                bail!(
                    "build of {} at L = {l} failed:\n{}",
                    input.display(),
                    String::from_utf8_lossy(&o.stderr)
                );
            }
            let text = String::from_utf8_lossy(&o.stdout);
            let line = text
                .lines()
                .find(|l| l.starts_with('{'))
                .context("no summary from build")?;
            let j: serde_json::Value = serde_json::from_str(line)?;
            let secs = j["seconds"].as_f64().unwrap_or(0.0);
            let voxels = j["voxels"].as_u64().unwrap_or(0);
            println!(
                "{:<40} {:>3} {:>12} {:>12} {:>9.2} {:>12.2} {:>7} MiB",
                input.display().to_string(),
                l,
                voxels,
                j["svo_nodes"].as_u64().unwrap_or(0),
                secs,
                voxels as f64 / secs.max(1e-9) / 1e6,
                j["peak_rss"].as_u64().unwrap_or(0) >> 20
            );
            if !a.shards.is_empty() {
                let whole = std::fs::read(&out)?;
                for &n in &a.shards {
                    rows.push(bench_shards(
                        &exe,
                        input,
                        l,
                        n,
                        a.parallel.max(1),
                        secs,
                        &whole,
                        tmp.path(),
                    )?);
                }
            }
            rows.push(j);
        }
    }
    if let Some(dir) = a.json.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let body = serde_json::to_string_pretty(&serde_json::json!({ "bench": "build", "rows": rows }))?;
    let tmpf = vastworld::image_io::temp_beside(&a.json)?;
    std::fs::write(tmpf.path(), body)?;
    tmpf.persist(&a.json)?;
    println!("wrote {}", a.json.display());
    Ok(())
}

#[derive(Args)]
pub struct BenchRaycastArgs {
    pub file: PathBuf,
    /// Image size WxH.
    #[arg(long, default_value = "256x256", value_parser = super::voxel_cmds::parse_size)]
    pub size: (u32, u32),
    /// Timed frames per camera and configuration (after one warm-up frame).
    #[arg(long, default_value_t = 5)]
    pub frames: u32,
    #[arg(long, default_value = "auto")]
    pub device: vastworld::gpu::DeviceSelector,
    #[arg(long, default_value = "out/bench_raycast.json")]
    pub json: PathBuf,
    /// Only the configurations whose name contains one of these (comma-separated,
    /// case-insensitive); the CDAG baseline always runs.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

/// Median GPU time per frame over a fixed orbit of four cameras, interleaved in one run:
/// the CDAG baseline, the seed's Fig. 2.7 steps, and every geometry encoding alone; ratios
/// against the CDAG and Mrays/s.
pub fn bench_raycast(a: &BenchRaycastArgs) -> Result<()> {
    use glam::Vec3;
    use vastworld::camera::Camera;
    use vastworld::dag::encode::EncodeOptions;
    use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag, TraceOptions};
    if a.frames == 0 {
        bail!("--frames must be ≥ 1");
    }
    let dag = vastworld::dag::format::load(&a.file)?;
    let ctx = super::gpu_context(&a.device, false)?;
    println!(
        "device {} ({}), LP_NUM_THREADS={}",
        ctx.info().name,
        ctx.info().type_name(),
        std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    );
    let side = (1u64 << dag.levels) as f32;
    let c = Vec3::splat(side * 0.5);
    let cams: Vec<Camera> = (0..4)
        .map(|i| {
            let t = i as f32 * std::f32::consts::FRAC_PI_2 + 0.4;
            let eye = c + Vec3::new(t.cos(), 0.55, t.sin()) * side * 0.9;
            Camera::look_at(eye, c, Vec3::Y, 55.0, a.size.0, a.size.1)
        })
        .collect::<Result<_, _>>()?;
    let pass = DagRaycastPass::new(&ctx)?;
    let opts = TraceOptions::default();
    let mut rows = Vec::new();
    // The seed's Fig. 2.7 comparison first, then every geometry encoding alone.
    let byte_offsets = EncodeOptions {
        implicit_first_offset: true,
        byte_offsets: true,
        ..EncodeOptions::plain()
    };
    enum Config {
        Cdag,
        Svo,
        Encoded(EncodeOptions, AttrLayout),
    }
    let mut configs: Vec<(String, Config)> = vec![
        ("CDAG (colors in nodes)".into(), Config::Cdag),
        ("SVO (attributes in nodes)".into(), Config::Svo),
        (
            "offset DAG + palette".into(),
            Config::Encoded(EncodeOptions::plain(), AttrLayout::Palette),
        ),
        (
            "+ byte-precise offsets".into(),
            Config::Encoded(byte_offsets, AttrLayout::Palette),
        ),
        (
            "+ all compression (entropy)".into(),
            Config::Encoded(EncodeOptions::all(), AttrLayout::Palette),
        ),
    ];
    for (name, o) in EncodeOptions::table_2_3_rows() {
        configs.push((format!("{name} (plain attrs)"), Config::Encoded(o, AttrLayout::Plain)));
    }
    println!(
        "{:<34} {:>10} {:>12} {:>9} {:>10}",
        "configuration", "MiB", "median ms", "× CDAG", "Mrays/s"
    );
    let rays = a.size.0 as f64 * a.size.1 as f64;
    // Everything is uploaded first; then each round renders every camera with every
    // configuration in turn, so the machine's drift (lavapipe on a shared CPU) hits all of
    // them alike. The ratio is the median of per-frame ratios to the CDAG frame of the same
    // round and camera.
    let wanted = |name: &str| {
        let n = name.to_lowercase();
        a.only.is_empty() || n.starts_with("cdag") || a.only.iter().any(|o| n.contains(&o.to_lowercase()))
    };
    let mut gpu = Vec::new();
    for (name, cfg) in configs.into_iter().filter(|(n, _)| wanted(n)) {
        let g = match cfg {
            Config::Cdag => GpuDag::upload_cdag(&ctx, &dag, 1 << 28)?,
            Config::Svo => match GpuDag::upload_svo(&ctx, &dag, 1 << 27) {
                Ok(g) => g,
                Err(e) => {
                    println!("{name:<34} skipped: {e}");
                    continue;
                }
            },
            Config::Encoded(o, layout) => GpuDag::upload(&ctx, &dag, o, layout)?,
        };
        for cam in &cams {
            pass.render(&ctx, &g, cam, &opts)?; // warm-up
        }
        gpu.push((name, g));
    }
    let mut times = vec![Vec::new(); gpu.len()];
    for _ in 0..a.frames {
        for cam in &cams {
            for (i, (_, g)) in gpu.iter().enumerate() {
                let img = pass.render(&ctx, g, cam, &opts)?;
                times[i].push(img.timings.iter().map(|t| t.ms).sum::<f64>());
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(|x, y| x.total_cmp(y));
        v[v.len() / 2]
    };
    for (i, (name, g)) in gpu.iter().enumerate() {
        let mut ratios: Vec<f64> = times[i].iter().zip(&times[0]).map(|(t, c)| t / c).collect();
        let ratio = median(&mut ratios);
        let ms = median(&mut times[i].clone());
        let mrays = rays / (ms / 1e3) / 1e6;
        println!(
            "{name:<34} {:>10.2} {:>12.3} {:>9.2} {:>10.3}",
            g.bytes as f64 / (1 << 20) as f64,
            ms,
            ratio,
            mrays
        );
        rows.push(serde_json::json!({
            "configuration": name, "bytes": g.bytes, "median_ms": ms,
            "ratio_vs_cdag": ratio, "mrays_per_s": mrays,
        }));
    }
    if let Some(dir) = a.json.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let body = serde_json::to_string_pretty(&serde_json::json!({
        "bench": "raycast", "file": a.file.display().to_string(), "device": ctx.info().name,
        "lp_num_threads": std::env::var("LP_NUM_THREADS").ok(), "size": [a.size.0, a.size.1],
        "frames": a.frames, "rows": rows,
    }))?;
    let tmpf = vastworld::image_io::temp_beside(&a.json)?;
    std::fs::write(tmpf.path(), body)?;
    tmpf.persist(&a.json)?;
    println!("wrote {}", a.json.display());
    Ok(())
}

/// One sharded build of `input` at L = `levels`: `n` shards, `parallel` at a time, then the
/// merge; checked against `whole` (the one-machine file, built in `whole_secs`).
#[allow(clippy::too_many_arguments)]
fn bench_shards(
    exe: &std::path::Path,
    input: &std::path::Path,
    levels: u32,
    n: u32,
    parallel: usize,
    whole_secs: f64,
    whole: &[u8],
    tmp: &std::path::Path,
) -> Result<serde_json::Value> {
    if n == 0 {
        bail!("--shards: a shard count is ≥ 1");
    }
    let dir = tmp.join(format!("shards{n}"));
    std::fs::create_dir_all(&dir)?;
    let threads = (std::thread::available_parallelism().map_or(1, |c| c.get()) / parallel).max(1);
    let read = |p: &std::path::Path| -> Result<serde_json::Value> {
        Ok(serde_json::from_slice(
            &std::fs::read(p).with_context(|| format!("no summary {}", p.display()))?,
        )?)
    };
    let started = std::time::Instant::now();
    let mut shards = Vec::new();
    for batch in (0..n).collect::<Vec<_>>().chunks(parallel) {
        let mut running = Vec::new();
        for &i in batch {
            let child = Command::new(exe)
                .arg("build")
                .arg(input)
                .args(["--levels", &levels.to_string(), "--shard", &format!("{i}/{n}"), "-o"])
                .arg(dir.join(format!("part_{i}.vwpart")))
                .arg("--summary")
                .arg(dir.join(format!("part_{i}.json")))
                .env("RAYON_NUM_THREADS", threads.to_string())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()?;
            running.push((i, child));
        }
        for (i, child) in running {
            let o = child.wait_with_output()?;
            if !o.status.success() {
                bail!("shard {i}/{n} failed:\n{}", String::from_utf8_lossy(&o.stderr));
            }
            shards.push(read(&dir.join(format!("part_{i}.json")))?);
        }
    }
    let shard_wall = started.elapsed().as_secs_f64();
    let merged = dir.join("merged.vwdag");
    let mut cmd = Command::new(exe);
    cmd.arg("merge")
        .arg("-o")
        .arg(&merged)
        .arg("--summary")
        .arg(dir.join("merge.json"));
    for i in 0..n {
        cmd.arg(dir.join(format!("part_{i}.vwpart")));
    }
    let o = cmd.output()?;
    if !o.status.success() {
        bail!("merge of {n} shards failed:\n{}", String::from_utf8_lossy(&o.stderr));
    }
    let m = read(&dir.join("merge.json"))?;
    let identical = std::fs::read(&merged)? == whole;
    let f = |j: &serde_json::Value, k: &str| j[k].as_f64().unwrap_or(0.0);
    let shard_secs: f64 = shards.iter().map(|j| f(j, "seconds")).sum();
    let merge_secs = f(&m, "seconds");
    let max_rss = shards
        .iter()
        .map(|j| j["peak_rss"].as_u64().unwrap_or(0))
        .max()
        .unwrap_or(0);
    let max_disk = shards
        .iter()
        .map(|j| j["file_bytes"].as_u64().unwrap_or(0) + j["spill_bytes"].as_u64().unwrap_or(0))
        .max()
        .unwrap_or(0);
    println!(
        "  {n:>3} shards ({parallel} at a time, {threads} threads each): shards {shard_secs:.2} s total, \
         {shard_wall:.2} s wall; merge {merge_secs:.2} s = {:.1} % of shards + merge, {:.1} % of the \
         one-machine {whole_secs:.2} s; per shard ≤ {} MiB peak RSS, ≤ {} MiB scratch (spill + part); \
         merge peak RSS {} MiB; {}",
        100.0 * merge_secs / (shard_secs + merge_secs).max(1e-9),
        100.0 * merge_secs / whole_secs.max(1e-9),
        max_rss >> 20,
        max_disk >> 20,
        m["peak_rss"].as_u64().unwrap_or(0) >> 20,
        if identical {
            "byte-identical to the one-machine file"
        } else {
            "DIFFERS from the one-machine file"
        }
    );
    if !identical {
        bail!(
            "{} at L = {levels}: the merge of {n} shards differs from the one-machine build",
            input.display()
        );
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(serde_json::json!({
        "input": input.display().to_string(), "levels": levels, "shards": n, "parallel": parallel,
        "threads_per_shard": threads, "shard_seconds_total": shard_secs, "shard_wall_seconds": shard_wall,
        "merge_seconds": merge_secs, "one_machine_seconds": whole_secs,
        "merge_share_of_total": merge_secs / (shard_secs + merge_secs).max(1e-9),
        "merge_over_one_machine": merge_secs / whole_secs.max(1e-9),
        "max_shard_peak_rss": max_rss, "max_scratch_bytes": max_disk, "merge_peak_rss": m["peak_rss"],
        "shards_detail": shards, "merge": m,
    }))
}
