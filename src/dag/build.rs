//! Streaming DAG build: the grid is processed in Morton-ordered sub-cubes of 2^S voxels per
//! side (S = `sub_levels`). Each sub-cube is voxelized and reduced to a small SVO on a
//! worker thread; its nodes are then merged, in Morton order, into per-level hash tables
//! shared by all sub-cubes (so identical subtrees anywhere are one DAG node), and its
//! attributes are emitted in depth-first pre-order. The levels above the sub-cubes are
//! merged last. Peak memory is the DAG, the attribute arrays (Λ entries each) and one batch
//! of sub-cube SVOs; the full SVO is never built.
//!
//! Node ids are assigned in the order nodes are first met (Morton order of sub-cubes,
//! bottom-up within each), so the output is identical for any thread count.

use glam::Vec3;
use rustc_hash::FxHashMap;

use super::attr::{pack_color, pack_normal};
use super::{Attributes, Dag, DagLevel};
use crate::voxel::{LeafAttr, LeafSource, Leaves};

/// Options of a build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    /// log2 of the sub-cube side (clamped to L).
    pub sub_levels: u32,
    /// Sub-cubes voxelized in parallel before they are merged.
    pub batch: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Free-form JSON recorded in the file's build section.
    pub info: String,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            sub_levels: 9,
            batch: 32,
            progress: false,
            info: "{}".into(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("the scene produced no voxels")]
    Empty,
    #[error("{0}")]
    Invalid(String),
}

/// Per-level hash-consing table of DAG nodes.
#[derive(Default)]
struct Table {
    level: DagLevel,
    map: FxHashMap<(u8, [u32; 8]), u32>,
}

impl Table {
    /// Returns the id of the node with `mask` and `children` (ids at the next level, whose
    /// subtree sizes are `child_sizes`), inserting it if new.
    fn intern(&mut self, mask: u8, children: &[u32], child_sizes: impl Fn(u32) -> u64, leaf_level: bool) -> u32 {
        let mut key = [0u32; 8];
        key[..children.len()].copy_from_slice(children);
        if let Some(&id) = self.map.get(&(mask, key)) {
            return id;
        }
        let l = &mut self.level;
        let id = l.masks.len() as u32;
        l.masks.push(mask);
        l.first.push(l.children.len() as u32);
        let size = if leaf_level {
            1 + mask.count_ones() as u64
        } else {
            let mut off = 1u64;
            for &c in children {
                l.children.push(c);
                l.offsets.push(off);
                off += child_sizes(c);
            }
            off
        };
        l.sizes.push(size);
        self.map.insert((mask, key), id);
        id
    }
}

/// Attributes during the build: linear color and (unnormalized) normal.
#[derive(Clone, Copy)]
struct Attr {
    color: Vec3,
    normal: Vec3,
}

impl From<LeafAttr> for Attr {
    fn from(a: LeafAttr) -> Self {
        Self {
            color: a.color,
            normal: a.normal,
        }
    }
}

/// Level-of-detail attribute: the mean of the children's colors (linear RGB) and the
/// renormalized mean of their normals.
fn average(children: &[Attr]) -> Attr {
    let n = children.len() as f32;
    let color = children.iter().map(|a| a.color).sum::<Vec3>() / n;
    let normal = children.iter().map(|a| a.normal).sum::<Vec3>();
    Attr {
        color,
        normal: normal.normalize_or(children[0].normal),
    }
}

/// One level of a sub-cube SVO: node codes (ascending), masks, first child, attributes.
#[derive(Default)]
struct LocalLevel {
    codes: Vec<u64>,
    masks: Vec<u8>,
    first: Vec<u32>,
    attrs: Vec<Attr>,
}

/// The SVO of one sub-cube: `levels[0]` is its root, `levels[S]` the leaves.
struct LocalSvo {
    levels: Vec<LocalLevel>,
}

fn local_svo(leaves: Leaves, sub_levels: u32) -> Option<LocalSvo> {
    if leaves.codes.is_empty() {
        return None;
    }
    let s = sub_levels as usize;
    let mut levels: Vec<LocalLevel> = (0..=s).map(|_| LocalLevel::default()).collect();
    levels[s].codes = leaves.codes;
    levels[s].attrs = leaves.attrs.into_iter().map(Attr::from).collect();
    for d in (0..s).rev() {
        let (upper, lower) = levels.split_at_mut(d + 1);
        let (up, low) = (&mut upper[d], &lower[0]);
        let mut i = 0;
        while i < low.codes.len() {
            let parent = low.codes[i] >> 3;
            let start = i;
            let mut mask = 0u8;
            while i < low.codes.len() && low.codes[i] >> 3 == parent {
                mask |= 1 << (low.codes[i] & 7);
                i += 1;
            }
            up.codes.push(parent);
            up.masks.push(mask);
            up.first.push(start as u32);
            up.attrs.push(average(&low.attrs[start..i]));
        }
    }
    Some(LocalSvo { levels })
}

/// Appends the pre-order attributes of the subtree at (`d`, `i`) of `svo`.
fn emit_preorder(svo: &LocalSvo, d: usize, i: usize, out: &mut Attributes) {
    let l = &svo.levels[d];
    let a = l.attrs[i];
    out.colors.push(pack_color(a.color));
    out.normals.push(pack_normal(a.normal));
    if d + 1 == svo.levels.len() {
        return;
    }
    let first = l.first[i] as usize;
    for j in first..first + l.masks[i].count_ones() as usize {
        emit_preorder(svo, d + 1, j, out);
    }
}

/// A node above the sub-cubes (or a sub-cube root), for the final pre-order pass.
#[derive(Clone, Copy)]
struct UpperNode {
    code: u64,
    mask: u8,
    first: u32,
    id: u32,
    attr: Attr,
    /// For sub-cube roots: index of its attribute chunk.
    chunk: usize,
}

/// Builds the DAG of everything `source` yields.
pub fn build(
    source: &dyn LeafSource,
    grid: crate::voxel::GridTransform,
    opts: &BuildOptions,
) -> Result<Dag, BuildError> {
    use rayon::prelude::*;

    let levels = source.levels();
    let s = opts.sub_levels.clamp(1, levels);
    let g0 = (levels - s) as usize; // global level of sub-cube roots
    let mut tables: Vec<Table> = (0..levels).map(|_| Table::default()).collect();
    let mut svo_counts = vec![0u64; levels as usize + 1];
    let cubes = source.cubes(s);
    let bar = progress_bar(opts.progress, cubes.len() as u64);
    let started = std::time::Instant::now();
    let mut voxels = 0u64;

    let mut roots: Vec<UpperNode> = Vec::new();
    let mut chunks: Vec<Attributes> = Vec::new();
    for batch in cubes.chunks(opts.batch.max(1)) {
        let svos: Vec<Option<LocalSvo>> = batch
            .par_iter()
            .map(|(cube, items)| local_svo(source.leaves(*cube, s, items), s))
            .collect();
        for ((cube, _), svo) in batch.iter().zip(svos) {
            let Some(svo) = svo else { continue };
            // Merge bottom-up into the shared tables.
            let mut ids: Vec<u32> = Vec::new();
            for d in (0..s as usize).rev() {
                let l = &svo.levels[d];
                let g = g0 + d;
                let leaf_level = g + 1 == levels as usize;
                let (lower_tables, this) = tables.split_at_mut(g + 1);
                let table = &mut lower_tables[g];
                let next_sizes = this.first().map(|t| &t.level.sizes);
                let mut new_ids = Vec::with_capacity(l.masks.len());
                for i in 0..l.masks.len() {
                    let n = l.masks[i].count_ones() as usize;
                    let first = l.first[i] as usize;
                    let children: &[u32] = if leaf_level { &[] } else { &ids[first..first + n] };
                    let sizes = |c: u32| next_sizes.map_or(1, |s| s[c as usize]);
                    new_ids.push(table.intern(l.masks[i], children, sizes, leaf_level));
                }
                ids = new_ids;
            }
            for (d, l) in svo.levels.iter().enumerate() {
                svo_counts[g0 + d] += l.codes.len() as u64;
            }
            voxels += svo.levels[s as usize].codes.len() as u64;
            let mut chunk = Attributes::default();
            emit_preorder(&svo, 0, 0, &mut chunk);
            roots.push(UpperNode {
                code: *cube,
                mask: 0,
                first: 0,
                id: ids[0],
                attr: svo.levels[0].attrs[0],
                chunk: chunks.len(),
            });
            chunks.push(chunk);
        }
        if let Some(b) = &bar {
            b.inc(batch.len() as u64);
            let secs = started.elapsed().as_secs_f64().max(1e-9);
            b.set_message(format!(
                "{:.2} M voxels, {:.2} M voxels/s",
                voxels as f64 / 1e6,
                voxels as f64 / secs / 1e6
            ));
        }
    }
    if roots.is_empty() {
        return Err(BuildError::Empty);
    }

    // Levels above the sub-cubes: group by parent code, merge into the tables.
    let mut upper: Vec<Vec<UpperNode>> = vec![Vec::new(); g0 + 1];
    upper[g0] = roots;
    for u in (0..g0).rev() {
        let low = &upper[u + 1];
        let mut up: Vec<UpperNode> = Vec::new();
        let mut i = 0;
        while i < low.len() {
            let parent = low[i].code >> 3;
            let start = i;
            let mut mask = 0u8;
            while i < low.len() && low[i].code >> 3 == parent {
                mask |= 1 << (low[i].code & 7);
                i += 1;
            }
            let children: Vec<u32> = low[start..i].iter().map(|n| n.id).collect();
            let attrs: Vec<Attr> = low[start..i].iter().map(|n| n.attr).collect();
            let (lower_tables, this) = tables.split_at_mut(u + 1);
            let next_sizes = &this[0].level.sizes;
            let id = lower_tables[u].intern(mask, &children, |c| next_sizes[c as usize], false);
            up.push(UpperNode {
                code: parent,
                mask,
                first: start as u32,
                id,
                attr: average(&attrs),
                chunk: usize::MAX,
            });
        }
        svo_counts[u] += up.len() as u64;
        upper[u] = up;
    }

    // Global pre-order: upper nodes interleaved with the sub-cube chunks.
    let total = tables[0].level.sizes[0];
    let mut attributes = Attributes {
        colors: Vec::with_capacity(total as usize),
        normals: Vec::with_capacity(total as usize),
    };
    fn walk(upper: &[Vec<UpperNode>], chunks: &mut [Attributes], u: usize, i: usize, out: &mut Attributes) {
        let n = upper[u][i];
        if u + 1 == upper.len() {
            let c = std::mem::take(&mut chunks[n.chunk]);
            out.colors.extend_from_slice(&c.colors);
            out.normals.extend_from_slice(&c.normals);
            return;
        }
        out.colors.push(pack_color(n.attr.color));
        out.normals.push(pack_normal(n.attr.normal));
        for j in n.first as usize..n.first as usize + n.mask.count_ones() as usize {
            walk(upper, chunks, u + 1, j, out);
        }
    }
    walk(&upper, &mut chunks, 0, 0, &mut attributes);
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if attributes.colors.len() as u64 != total {
        return Err(BuildError::Invalid(format!(
            "internal: {} attributes for {total} SVO nodes",
            attributes.colors.len()
        )));
    }
    Ok(Dag {
        levels,
        grid,
        nodes: tables.into_iter().map(|t| t.level).collect(),
        attributes,
        svo_counts,
        build_info: opts.info.clone(),
    })
}

fn progress_bar(on: bool, cubes: u64) -> Option<indicatif::ProgressBar> {
    if !on {
        return None;
    }
    let b = indicatif::ProgressBar::new(cubes);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "voxelize + merge [{bar:30}] {pos}/{len} sub-cubes  {msg}  elapsed {elapsed}  ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    Some(b)
}
