//! Sharded builds: shard i of N sweeps a contiguous range of the Morton-ordered sub-cubes
//! and writes a part ([`super::part`]); the merge rebuilds, from the parts, exactly the
//! state a one-machine sweep of every sub-cube would have left, and finishes it the same
//! way, so the merged file is byte-identical to the one-machine build's.
//!
//! Why it is exact: the one-machine build numbers the nodes of a level in the order they
//! are first met, sub-cube after sub-cube. Shard k's table lists its own nodes in the order
//! it first met them. Interning, level by level from the leaves up, shard 0's table, then
//! shard 1's, … (child ids remapped to the merged ids of the level below) meets every node
//! first where the one-machine build did, and so gives it the same id. Subtree sizes and
//! offsets follow from the children; the attribute chunks are concatenated in shard order,
//! which is Morton order; the levels above the sub-cubes are built from the roots, whose
//! attributes the parts keep as exact f32.

use std::path::PathBuf;

use glam::Vec3;

use super::build::{
    AttrKind, BuildError, BuildOptions, Built, CrcCheck, Limits, Packing, Stream, Swept, Table, UpperNode, sweep,
};
use super::part::{Part, PartHeader, PartWriter};
use super::quantize::AttrStats;
use crate::voxel::{GridTransform, LeafSource};

/// `i/N` as given on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShardSpec {
    pub index: u32,
    pub count: u32,
}

impl std::str::FromStr for ShardSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard {s}: expected i/N (e.g. 0/8)"))?;
        let (index, count): (u32, u32) = (
            i.trim()
                .parse()
                .map_err(|_| format!("--shard {s}: `{i}` is not a shard index"))?,
            n.trim()
                .parse()
                .map_err(|_| format!("--shard {s}: `{n}` is not a shard count"))?,
        );
        if count == 0 || count > 1 << 16 {
            return Err(format!("--shard {s}: the shard count must be 1..=65536"));
        }
        if index >= count {
            return Err(format!(
                "--shard {s}: shards are numbered 0..{count} (0/{count} … {}/{count})",
                count - 1
            ));
        }
        Ok(Self { index, count })
    }
}

/// The sub-cube index ranges of `count` shards over `cubes`: contiguous, in order, each
/// holding about the same number of (sub-cube, item) pairs (the voxelization work).
pub fn shard_ranges(cubes: &[(u64, Vec<usize>)], count: u32) -> Vec<std::ops::Range<usize>> {
    let weight = |c: &(u64, Vec<usize>)| c.1.len() as u128 + 1;
    let total: u128 = cubes.iter().map(weight).sum();
    let n = count as u128;
    let mut bounds = vec![0usize; count as usize + 1];
    let (mut acc, mut k) = (0u128, 1usize);
    for (i, c) in cubes.iter().enumerate() {
        // Sub-cube i goes to the shard its weight's start falls in.
        while k < count as usize && acc * n >= total * k as u128 {
            bounds[k] = i;
            k += 1;
        }
        acc += weight(c);
    }
    for b in bounds.iter_mut().skip(k) {
        *b = cubes.len();
    }
    bounds[count as usize] = cubes.len();
    bounds.windows(2).map(|w| w[0]..w[1]).collect()
}

/// Sweeps shard `spec` of `source` (whose sub-cubes are `cubes`, as `source.cubes` lists
/// them) and writes its part to `output` (atomically).
pub fn build_shard(
    source: &dyn LeafSource,
    grid: GridTransform,
    opts: &BuildOptions,
    spec: ShardSpec,
    cubes: &[(u64, Vec<usize>)],
    output: &std::path::Path,
) -> Result<PartHeader, BuildError> {
    let s = opts.sub_levels.clamp(1, source.levels());
    let range = shard_ranges(cubes, spec.count)[spec.index as usize].clone();
    let mut swept = sweep(source, &cubes[range.clone()], opts)?;
    let header = PartHeader {
        shard: spec.index,
        shards: spec.count,
        first_cube: range.start as u64,
        end_cube: range.end as u64,
        cubes: cubes.len() as u64,
        info: opts.info.clone(),
        levels: swept.levels,
        sub_levels: s,
        grid_origin_bits: grid.origin.to_array().map(f64::to_bits),
        grid_scale_bits: grid.scale.to_bits(),
        svo_counts: swept.svo_counts.clone(),
        voxels: swept.voxels,
        has_reflectance: swept.has_reflectance,
        chunks: swept.chunk_lens.len() as u64,
        spill_bytes: super::build::spill_bytes(&swept.colors, &swept.normals, &swept.reflectance),
        sections: Vec::new(),
    };
    let mut w = PartWriter::create(output)?;
    for g in swept.g0..swept.levels as usize {
        let l = &swept.tables[g].level;
        w.section(&format!("level{g}"), &mut |o| {
            o.write_all(&(l.masks.len() as u64).to_le_bytes())?;
            o.write_all(&(l.children.len() as u64).to_le_bytes())?;
            o.write_all(&l.masks)?;
            o.write_all(bytemuck::cast_slice(&l.children))
        })?;
    }
    w.section("roots", &mut |o| {
        for r in &swept.roots {
            o.write_all(&r.code.to_le_bytes())?;
            o.write_all(&r.id.to_le_bytes())?;
            let a = &r.attr;
            for v in a
                .color
                .to_array()
                .into_iter()
                .chain(a.normal.to_array())
                .chain([a.reflectance])
            {
                o.write_all(&v.to_bits().to_le_bytes())?;
            }
        }
        Ok(())
    })?;
    w.section("chunks", &mut |o| o.write_all(bytemuck::cast_slice(&swept.chunk_lens)))?;
    if let Some(st) = &swept.stats {
        w.section("stats", &mut |o| o.write_all(&st.to_bytes()))?;
    }
    let Swept {
        colors,
        normals,
        reflectance,
        ..
    } = &mut swept;
    for (name, kind, stream) in [
        ("colors", AttrKind::Color, colors),
        ("normals", AttrKind::Normal, normals),
        ("reflectance", AttrKind::Reflectance, reflectance),
    ] {
        w.section(name, &mut |o| stream.copy_to(Packing::of(kind), o))?;
    }
    w.finish(header.clone())?;
    Ok(header)
}

const ROOT_BYTES: usize = 8 + 4 + 7 * 4;

/// A set of parts, checked: one per shard, all from the same input and options, their
/// sub-cube ranges tiling the input's.
pub struct PartSet {
    pub parts: Vec<Part>,
}

impl PartSet {
    /// Opens and checks `paths` (any order). Every refusal names the part and the reason.
    pub fn open(paths: &[PathBuf], check_crc: bool) -> Result<Self, String> {
        if paths.is_empty() {
            return Err("no parts given".into());
        }
        let mut parts = Vec::with_capacity(paths.len());
        for p in paths {
            parts.push(Part::open(p, check_crc)?);
        }
        let first = &parts[0];
        let (h0, p0) = (first.header.clone(), first.path.clone());
        for p in &parts[1..] {
            let h = &p.header;
            let differ = |what: &str, a: String, b: String| {
                format!(
                    "{} is not from the same build as {}: {what} {b} vs {a}",
                    p.path.display(),
                    p0.display()
                )
            };
            if h.info != h0.info {
                let (a, b): (serde_json::Value, serde_json::Value) = (
                    serde_json::from_str(&h0.info).unwrap_or_default(),
                    serde_json::from_str(&h.info).unwrap_or_default(),
                );
                let key = a
                    .as_object()
                    .and_then(|o| o.keys().find(|k| a.get(k.as_str()) != b.get(k.as_str())).cloned())
                    .unwrap_or_else(|| "build options".into());
                return Err(differ(
                    &key,
                    a.get(&key).map(|v| v.to_string()).unwrap_or_default(),
                    b.get(&key).map(|v| v.to_string()).unwrap_or_default(),
                ));
            }
            if h.shards != h0.shards {
                return Err(differ("shard count", h0.shards.to_string(), h.shards.to_string()));
            }
            if (h.cubes, h.levels, h.sub_levels, h.grid_origin_bits, h.grid_scale_bits)
                != (
                    h0.cubes,
                    h0.levels,
                    h0.sub_levels,
                    h0.grid_origin_bits,
                    h0.grid_scale_bits,
                )
            {
                return Err(differ(
                    "sub-cube grid",
                    format!("{} sub-cubes, L = {}", h0.cubes, h0.levels),
                    format!("{} sub-cubes, L = {}", h.cubes, h.levels),
                ));
            }
        }
        parts.sort_by_key(|p| p.header.shard);
        for w in parts.windows(2) {
            if w[0].header.shard == w[1].header.shard {
                return Err(format!(
                    "shard {}/{} is given twice: {} and {}",
                    w[0].header.shard,
                    h0.shards,
                    w[0].path.display(),
                    w[1].path.display()
                ));
            }
        }
        let have: Vec<u32> = parts.iter().map(|p| p.header.shard).collect();
        let missing: Vec<String> = (0..h0.shards)
            .filter(|i| have.binary_search(i).is_err())
            .map(|i| format!("{i}/{}", h0.shards))
            .collect();
        if !missing.is_empty() {
            let shown: Vec<&str> = missing.iter().take(16).map(String::as_str).collect();
            return Err(format!(
                "the part set is incomplete: {} of {} shards missing ({}{})",
                missing.len(),
                h0.shards,
                shown.join(", "),
                if missing.len() > 16 { ", …" } else { "" }
            ));
        }
        let mut at = 0;
        for p in &parts {
            if p.header.first_cube != at {
                return Err(format!(
                    "{}: its sub-cubes start at {}, the previous shard's end at {at}",
                    p.path.display(),
                    p.header.first_cube
                ));
            }
            at = p.header.end_cube;
        }
        if at != h0.cubes {
            return Err(format!("the parts cover {at} of the input's {} sub-cubes", h0.cubes));
        }
        Ok(Self { parts })
    }

    pub fn header(&self) -> &PartHeader {
        &self.parts[0].header
    }

    pub fn grid(&self) -> GridTransform {
        let h = self.header();
        GridTransform {
            levels: h.levels,
            origin: glam::DVec3::from_array(h.grid_origin_bits.map(f64::from_bits)),
            scale: f64::from_bits(h.grid_scale_bits),
        }
    }

    /// The merged build, ready for the same quantization and layout as a one-machine
    /// build's [`Built`]; its attributes are read from the parts in place. The memory
    /// limit is checked after every level's tables.
    pub fn merge(&self, progress: bool, limits: &Limits) -> Result<Built, String> {
        let h0 = self.header();
        let levels = h0.levels;
        let s = h0.sub_levels.clamp(1, levels);
        let g0 = (levels - s) as usize;
        let corrupt = |p: &Part, what: String| format!("{}: corrupt: {what}", p.path.display());
        let bar = progress.then(|| {
            let b = indicatif::ProgressBar::new((levels as usize - g0) as u64 * self.parts.len() as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template("merge tables [{bar:30}] {pos}/{len} (level, part)  {elapsed}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            b
        });
        let mut tables: Vec<Table> = (0..levels).map(|_| Table::default()).collect();
        // maps[k][j]: the merged id of part k's node j at the level below the current one.
        let mut maps: Vec<Vec<u32>> = vec![Vec::new(); self.parts.len()];
        for g in (g0..levels as usize).rev() {
            let leaf_level = g + 1 == levels as usize;
            let (lower, this) = tables.split_at_mut(g + 1);
            let table = &mut lower[g];
            let next_sizes = this.first().map(|t| &t.level.sizes);
            let mut new_maps = Vec::with_capacity(self.parts.len());
            for (k, p) in self.parts.iter().enumerate() {
                let b = p.read_section(&format!("level{g}"))?;
                let word = |i: usize| {
                    b.get(i..i + 8)
                        .map(|w| u64::from_le_bytes(w.try_into().unwrap_or_default()))
                };
                let (Some(n), Some(nc)) = (word(0), word(8)) else {
                    return Err(corrupt(p, format!("level {g} is too short")));
                };
                let (n, nc) = (n as usize, nc as usize);
                if n.checked_add(nc.saturating_mul(4)).and_then(|v| v.checked_add(16)) != Some(b.len()) {
                    return Err(corrupt(
                        p,
                        format!("level {g}: {n} nodes, {nc} children in {} bytes", b.len()),
                    ));
                }
                let masks = &b[16..16 + n];
                let children: Vec<u32> = b[16 + n..]
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes(c.try_into().unwrap_or_default()))
                    .collect();
                let below = &maps[k];
                let mut map = Vec::with_capacity(n);
                let (mut at, mut ch) = (0usize, [0u32; 8]);
                for &mask in masks {
                    let c = if leaf_level { 0 } else { mask.count_ones() as usize };
                    if mask == 0 || at + c > children.len() {
                        return Err(corrupt(p, format!("level {g}: a node's children run past the table")));
                    }
                    for (d, &local) in ch.iter_mut().zip(&children[at..at + c]) {
                        *d = *below
                            .get(local as usize)
                            .ok_or_else(|| corrupt(p, format!("level {g}: child id {local} out of range")))?;
                    }
                    at += c;
                    let sizes = |c: u32| next_sizes.map_or(1, |s| s[c as usize]);
                    map.push(table.intern(mask, &ch[..c], sizes, leaf_level));
                }
                if at != children.len() {
                    return Err(corrupt(
                        p,
                        format!("level {g}: {} children left over", children.len() - at),
                    ));
                }
                new_maps.push(map);
                if let Some(b) = &bar {
                    b.inc(1);
                }
            }
            maps = new_maps;
            limits.check(0).map_err(|e| e.to_string())?;
        }
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        let mut roots: Vec<UpperNode> = Vec::new();
        let mut chunk_lens: Vec<u64> = Vec::new();
        let mut svo_counts = vec![0u64; levels as usize + 1];
        let (mut voxels, mut has_reflectance) = (0u64, false);
        let mut streams: [Vec<Stream>; 3] = Default::default();
        let mut first_chunk = Vec::new();
        // Statistics (and with them quantized normals) in every part or in none.
        let with_stats = self.parts.iter().filter(|p| p.section("stats").is_ok()).count();
        if with_stats != 0 && with_stats != self.parts.len() {
            return Err(format!(
                "{} of {} parts carry attribute statistics (quantized normals): they are not from one build",
                with_stats,
                self.parts.len()
            ));
        }
        let mut stats = (with_stats != 0).then(|| AttrStats::new(0));
        for (k, p) in self.parts.iter().enumerate() {
            let h = &p.header;
            if h.svo_counts.len() != svo_counts.len() {
                return Err(corrupt(p, "per-level counts".into()));
            }
            for (a, b) in svo_counts.iter_mut().zip(&h.svo_counts) {
                *a += b;
            }
            voxels += h.voxels;
            has_reflectance |= h.has_reflectance;
            if let Some(st) = &mut stats {
                let part = AttrStats::from_bytes(&p.read_section("stats")?).map_err(|e| corrupt(p, e))?;
                if k == 0 {
                    st.normal_bits = part.normal_bits;
                } else if part.normal_bits != st.normal_bits {
                    return Err(corrupt(p, format!("statistics for {}-bit normals", part.normal_bits)));
                }
                st.merge(&part);
            }
            let b = p.read_section("roots")?;
            if b.len() % ROOT_BYTES != 0 || (b.len() / ROOT_BYTES) as u64 != h.chunks {
                return Err(corrupt(
                    p,
                    format!("{} bytes of roots for {} chunks", b.len(), h.chunks),
                ));
            }
            for r in b.chunks_exact(ROOT_BYTES) {
                let f = |i: usize| {
                    f32::from_bits(u32::from_le_bytes(
                        r[12 + 4 * i..16 + 4 * i].try_into().unwrap_or_default(),
                    ))
                };
                let local = u32::from_le_bytes(r[8..12].try_into().unwrap_or_default());
                roots.push(UpperNode {
                    code: u64::from_le_bytes(r[..8].try_into().unwrap_or_default()),
                    mask: 0,
                    first: 0,
                    id: *maps[k]
                        .get(local as usize)
                        .ok_or_else(|| corrupt(p, format!("root id {local} out of range")))?,
                    attr: super::build::Attr {
                        color: Vec3::new(f(0), f(1), f(2)),
                        normal: Vec3::new(f(3), f(4), f(5)),
                        reflectance: f(6),
                    },
                    chunk: chunk_lens.len(),
                });
                chunk_lens.push(0);
            }
            let lens = p.read_section("chunks")?;
            if lens.len() as u64 != 8 * h.chunks {
                return Err(corrupt(p, "chunk lengths".into()));
            }
            let start = chunk_lens.len() - h.chunks as usize;
            let mut words = 0u64;
            for (d, c) in chunk_lens[start..].iter_mut().zip(lens.chunks_exact(8)) {
                *d = u64::from_le_bytes(c.try_into().unwrap_or_default());
                words += *d;
            }
            first_chunk.push(start);
            for (i, (name, kind)) in [
                ("colors", AttrKind::Color),
                ("normals", AttrKind::Normal),
                ("reflectance", AttrKind::Reflectance),
            ]
            .into_iter()
            .enumerate()
            {
                let sec = p.section(name)?;
                let packing = Packing::of(kind);
                if sec.bytes != words * packing.bytes as u64 {
                    return Err(corrupt(p, format!("{name}: {} bytes for {words} SVO nodes", sec.bytes)));
                }
                let f = std::fs::File::open(&p.path).map_err(|e| format!("{}: {e}", p.path.display()))?;
                let check = CrcCheck::new(
                    format!("{}: corrupt: section {name}", p.path.display()),
                    sec.bytes,
                    sec.crc32,
                );
                streams[i].push(Stream::in_file(f, sec.offset, packing, Some(check)).map_err(|e| e.to_string())?);
            }
        }
        if roots.is_empty() {
            return Err(BuildError::Empty.to_string());
        }
        let [colors, normals, reflectance] = streams.map(|parts| Stream::Chain {
            parts,
            first_chunk: first_chunk.clone(),
        });
        let swept = Swept {
            levels,
            g0,
            tables,
            svo_counts,
            voxels,
            roots,
            colors,
            normals,
            reflectance,
            has_reflectance,
            chunk_lens,
            stats,
        };
        Ok(swept.finish(self.grid(), h0.info.clone()))
    }
}

/// What a build (or one shard of it) is expected to need, before it starts.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Estimate {
    pub voxels: u64,
    pub svo_nodes: u64,
    /// Disk in the output's directory: the attribute spill (scratch) plus the output.
    pub disk_bytes: u64,
    /// Of which the spill.
    pub spill_bytes: u64,
    /// Resident memory on top of what the process holds already (the loaded scene).
    pub memory_bytes: u64,
}

/// Bytes per SVO node of the attribute spill (3 color + 4 normal + 1 reflectance).
pub const SPILL_BYTES_PER_NODE: u64 = 8;

/// Estimates the needs of sweeping `share` (0–1, the shard's fraction of the sub-cube
/// work) of `source`. A heuristic, stated so it can be checked: leaves from
/// [`LeafSource::estimated_voxels`] (an over-estimate for meshes, exact for .vox); SVO
/// nodes 4/3 of the leaves (a surface quarters per level); DAG nodes 1/64 of the SVO
/// nodes (measured: 1/300 on the courtyard at L = 10, 1/446 on Sponza at L = 12; a scene
/// without repetition shares less, which the limit checks while running catch) at ~112
/// bytes each in the
/// tables and their hash maps; `batch` sub-cube SVOs in flight at ~40 bytes per voxel;
/// disk: the spill, the output's attribute arrays (plain, 8 bytes per node) and its nodes.
pub fn estimate(source: &dyn LeafSource, opts: &BuildOptions, share: f64) -> Estimate {
    let levels = source.levels();
    let s = opts.sub_levels.clamp(1, levels);
    let voxels = (source.estimated_voxels() as f64 * share.clamp(0.0, 1.0)).ceil() as u64;
    let svo_nodes = voxels.saturating_add(voxels / 3);
    let dag_nodes = svo_nodes / 64;
    let batch = if opts.batch == 0 {
        rayon::current_num_threads()
    } else {
        opts.batch
    } as u64;
    // A surface through a sub-cube holds about 3 · side² voxels.
    let per_cube = (3u64 << (2 * s)).min(voxels.max(1));
    Estimate {
        voxels,
        svo_nodes,
        disk_bytes: svo_nodes
            .saturating_mul(2 * SPILL_BYTES_PER_NODE)
            .saturating_add(dag_nodes.saturating_mul(24)),
        spill_bytes: svo_nodes.saturating_mul(SPILL_BYTES_PER_NODE),
        memory_bytes: dag_nodes
            .saturating_mul(112)
            .saturating_add(batch.saturating_mul(per_cube).saturating_mul(40)),
    }
}

/// The fraction of the sub-cube work that `range` of `cubes` holds (weights as in
/// [`shard_ranges`]).
pub fn share(cubes: &[(u64, Vec<usize>)], range: std::ops::Range<usize>) -> f64 {
    let w = |c: &[(u64, Vec<usize>)]| c.iter().map(|c| c.1.len() as f64 + 1.0).sum::<f64>();
    w(&cubes[range]) / w(cubes).max(1.0)
}
