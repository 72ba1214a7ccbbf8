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
            rows.push(j);
        }
    }
    if let Some(dir) = a.json.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let body = serde_json::to_string_pretty(&serde_json::json!({ "bench": "build", "rows": rows }))?;
    let tmpf = tempfile::NamedTempFile::new_in(a.json.parent().unwrap_or(std::path::Path::new(".")))?;
    std::fs::write(tmpf.path(), body)?;
    tmpf.persist(&a.json)?;
    println!("wrote {}", a.json.display());
    Ok(())
}
