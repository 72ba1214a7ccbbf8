//! `merge`, and what `build` and `merge` share for bounded, sharded builds: resource
//! limits (given, or what the machine has free), the estimate check before anything
//! starts, and the JSON summary every shard and merge writes.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Args;

use vastworld::dag::build::Limits;
use vastworld::dag::format;
use vastworld::dag::shard::{Estimate, PartSet};

#[derive(Args)]
pub struct MergeArgs {
    /// The parts of one sharded build (`build --shard i/N`), in any order.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Output .vwdag file (written to a temporary file, then renamed).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Geometry encoding, as for `build`.
    #[arg(long, alias = "encoding", default_value = "all")]
    pub geometry: String,
    /// Palette-compress the attribute arrays, as for `build`.
    #[arg(long)]
    pub palette: bool,
    #[command(flatten)]
    pub resources: ResourceArgs,
}

/// What `build` and `merge` may use, and where they report it.
#[derive(Args, Clone, Debug, Default)]
pub struct ResourceArgs {
    /// Memory limit in GB (default: the memory available now). Refused before the work
    /// starts when the estimate exceeds it; the work stops if it is crossed.
    #[arg(long)]
    pub max_memory_gb: Option<f64>,
    /// Disk limit in GB in the output's directory, for the attribute spill and the
    /// output together (default: its free space).
    #[arg(long)]
    pub max_disk_gb: Option<f64>,
    /// Write a JSON summary (voxels, nodes, seconds, peak RSS, disk) to this file.
    #[arg(long)]
    pub summary: Option<PathBuf>,
}

pub fn merge_cmd(a: &MergeArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let geometry = super::voxel_cmds::parse_geometry(&a.geometry)?;
    let dir = super::voxel_cmds::output_dir(&a.output)?;
    let limits = limits(&a.resources, &dir)?;
    // Attribute sections are CRC-checked as they are merged (one read instead of two).
    let set = PartSet::open(&a.parts, false).map_err(anyhow::Error::msg)?;
    let h = set.header().clone();
    stage(
        t0,
        &format!(
            "{} parts of one build checked (shards 0..{}, {} sub-cubes)",
            set.parts.len(),
            h.shards,
            h.cubes
        ),
    );
    let info: serde_json::Value = serde_json::from_str(&h.info)
        .map_err(|e| anyhow::anyhow!("{}: corrupt build section: {e}", set.parts[0].path.display()))?;
    let bits = |k: &str| {
        info.get(k)
            .and_then(|v| v.as_u64())
            .map(|v| v as u32)
            .ok_or_else(|| anyhow::anyhow!("{}: the build section has no {k}", set.parts[0].path.display()))
    };
    let (color_bits, normal_bits) = (bits("color_bits")?, bits("normal_bits")?);
    // The merge holds the merged tables and one part's level at a time; it writes the
    // output, about the size of the parts' attribute arrays and tables (plain encoding).
    let (mut attr_bytes, mut table_bytes) = (0u64, 0u64);
    for p in &set.parts {
        for s in &p.header.sections {
            match s.name.as_str() {
                "colors" | "normals" | "reflectance" => attr_bytes += s.bytes,
                _ => table_bytes += s.bytes,
            }
        }
    }
    let lambda: u64 = set.parts.iter().map(|p| p.header.svo_counts.iter().sum::<u64>()).sum();
    let est = Estimate {
        voxels: set.parts.iter().map(|p| p.header.voxels).sum(),
        svo_nodes: lambda,
        disk_bytes: attr_bytes + table_bytes,
        spill_bytes: 0,
        memory_bytes: table_bytes.saturating_mul(4) + if a.palette { 4 * lambda } else { 0 },
    };
    check_estimate("merge", &est, &limits, &a.resources)?;
    let built = set.merge(true, &limits).map_err(anyhow::Error::msg)?;
    stage(t0, "tables merged; quantizing and writing the attributes");
    let encoding = format::FileEncoding {
        geometry,
        palette: a.palette,
    };
    let (levels, voxels, lambda, dag_nodes) =
        super::voxel_cmds::write_dag(built, info, color_bits, normal_bits, encoding, &a.output)?;
    report(
        &format!(
            "merged {} parts: L = {levels}, {voxels} voxels, {lambda} SVO nodes (Λ), {dag_nodes} DAG nodes",
            set.parts.len()
        ),
        &a.output,
        t0,
        serde_json::json!({"parts": set.parts.len(), "levels": levels, "voxels": voxels,
                           "svo_nodes": lambda, "dag_nodes": dag_nodes, "estimate": est}),
        a.resources.summary.as_deref(),
    )
}

/// A line per merge stage with the time since the start (a Slurm log shows where it is).
fn stage(t0: std::time::Instant, what: &str) {
    eprintln!("merge: {what} ({:.1} s)", t0.elapsed().as_secs_f64());
}

/// The limits a build or merge runs under: the given ones, or what is free now.
pub fn limits(r: &ResourceArgs, dir: &Path) -> Result<Limits> {
    let gb = |v: Option<f64>, flag: &str| -> Result<Option<u64>> {
        match v {
            None => Ok(None),
            Some(g) if g.is_finite() && g > 0.0 => Ok(Some((g * 1e9) as u64)),
            Some(g) => bail!("--{flag} {g}: must be a positive number of GB"),
        }
    };
    Ok(Limits {
        max_memory: gb(r.max_memory_gb, "max-memory-gb")?
            .or_else(|| available_memory().map(|free| free + vastworld::dag::build::current_rss().unwrap_or(0))),
        max_disk: gb(r.max_disk_gb, "max-disk-gb")?.or_else(|| free_disk(dir)),
    })
}

/// Refuses, before anything starts, an estimate that does not fit the limits.
pub fn check_estimate(what: &str, est: &Estimate, limits: &Limits, r: &ResourceArgs) -> Result<()> {
    let gb = |b: u64| b as f64 / 1e9;
    let rss = vastworld::dag::build::current_rss().unwrap_or(0);
    let basis = format!("estimate for {} voxels, {} SVO nodes", est.voxels, est.svo_nodes);
    if let Some(max) = limits.max_disk
        && est.disk_bytes > max
    {
        let given = match r.max_disk_gb {
            Some(g) => format!("--max-disk-gb {g}"),
            None => format!("the {:.2} GB free in the output's directory", gb(max)),
        };
        bail!(
            "the {what} needs about {:.2} GB of disk ({:.2} GB of scratch spill + the output; {basis}), more than {given}",
            gb(est.disk_bytes),
            gb(est.spill_bytes)
        );
    }
    if let Some(max) = limits.max_memory
        && est.memory_bytes + rss > max
    {
        let given = match r.max_memory_gb {
            Some(g) => format!("--max-memory-gb {g}"),
            None => format!("the {:.2} GB of memory available", gb(max)),
        };
        bail!(
            "the {what} needs about {:.2} GB of memory ({:.2} GB held now + {:.2} GB, {basis}), more than {given}",
            gb(est.memory_bytes + rss),
            gb(rss),
            gb(est.memory_bytes)
        );
    }
    Ok(())
}

/// Prints a finished step's line, times and peak RSS; writes its JSON summary.
pub fn report(
    line: &str,
    output: &Path,
    t0: std::time::Instant,
    mut j: serde_json::Value,
    summary: Option<&Path>,
) -> Result<()> {
    let secs = t0.elapsed().as_secs_f64();
    let rss = super::bench_cmds::peak_rss();
    let bytes = std::fs::metadata(output).map(|m| m.len()).ok();
    println!("{line} -> {}", output.display());
    println!(
        "  {secs:.2} s, peak RSS {} MiB, {} MiB written",
        rss.unwrap_or(0) >> 20,
        bytes.unwrap_or(0) >> 20
    );
    j["seconds"] = secs.into();
    j["peak_rss"] = rss.into();
    j["file_bytes"] = bytes.into();
    j["output"] = output.display().to_string().into();
    if let Some(path) = summary {
        write_json(path, &j)?;
    }
    Ok(())
}

/// Writes `j` to `path` through a temporary file and a rename.
pub fn write_json(path: &Path, j: &serde_json::Value) -> Result<()> {
    use std::io::Write;
    super::voxel_cmds::output_dir(path)?;
    let mut tmp = vastworld::image_io::temp_beside(path)?;
    writeln!(tmp, "{}", serde_json::to_string_pretty(j)?)?;
    tmp.persist(path)
        .map_err(|e| anyhow::anyhow!("writing {}: {}", path.display(), e.error))?;
    Ok(())
}

fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn free_disk(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a NUL-terminated path and `st` a writable statvfs.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some(st.f_bavail as u64 * st.f_frsize as u64)
}
