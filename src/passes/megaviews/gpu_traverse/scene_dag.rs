//! The DAG as the scene hierarchy on the GPU ([`super::super::scene_dag`]): the encoded
//! geometry words the ray caster reads (any encoding), plus a table of the DAG's nodes with
//! their leaf boxes, reached from a node's byte address by a rank table. Nothing is expanded.
//!
//! Bounds buffer (`uvec4` texels, glsl traverse.comp `vw_dag_node`): first the rank entries,
//! two per texel (.xy and .zw), per level one per 32 bytes of the level's data — (bit b set
//! when a node starts at byte 32·i + b, the texel of the first such node); then one texel per
//! DAG node, per level in address order: (byte address, child mask, leaf box
//! ([`crate::passes::megaviews::scene_dag::pack_box`])).
//! A traversal entry names its node by that texel, which holds all the traversal reads of a
//! node in one fetch (the expanded hierarchy takes two); the rank table turns a child pointer
//! (a byte address) into its texel: `prefix + popcount(bits below its byte)`. That costs 4
//! bytes per 32 bytes of geometry plus 16 bytes per DAG node.

use super::*;
use crate::dag::Dag;
use crate::dag::encode::{EncodeOptions, EncodedDag, encode_mapped};
use crate::passes::dag_raycast::gpu_raycast::{LEVEL_TABLE, encoded_level_table, upload_dag_words};
use crate::passes::megaviews::scene_dag::{DagScene, MAX_DAG_SCENE_LEVELS};

/// The packed bounds of a DAG scene ([`pack_bounds`]).
pub struct PackedBounds {
    /// The texels (the module doc's layout).
    pub texels: Vec<[u32; 4]>,
    /// Each level's first rank entry.
    pub rank_base: Vec<u32>,
    /// The root's texel.
    pub root: u32,
}

/// The bounds of an encoded DAG. `addresses[d][id]` is the byte address of node `id` of
/// level `d`.
pub fn pack_bounds(scene: &DagScene, e: &EncodedDag, addresses: &[Vec<u32>]) -> Result<PackedBounds, GpuError> {
    let levels = scene.dag.levels as usize;
    let blocks: Vec<usize> = (0..levels)
        .map(|d| addresses[d].iter().copied().max().unwrap_or(0) as usize / 32 + 1)
        .collect();
    let rank_entries: usize = blocks.iter().sum();
    let rank_texels = rank_entries.div_ceil(2);
    let nodes_total: usize = addresses.iter().map(|a| a.len()).sum();
    if (rank_texels + nodes_total) as u64 >= u32::MAX as u64 {
        return Err(GpuError::Invalid(format!(
            "{rank_entries} rank entries and {nodes_total} DAG nodes exceed the 32-bit bounds index"
        )));
    }
    let mut out = vec![[0u32; 4]; rank_texels + nodes_total];
    let mut rank_base = Vec::with_capacity(levels);
    let (mut r0, mut t0) = (0usize, rank_texels);
    for d in 0..levels {
        let lvl = &scene.dag.nodes[d];
        if addresses[d].len() != e.node_count(d as u32) as usize || addresses[d].len() != lvl.len() {
            return Err(GpuError::Invalid(format!("DAG level {d}: node counts disagree")));
        }
        let mut by_addr: Vec<(u32, u32)> = addresses[d].iter().enumerate().map(|(id, &a)| (a, id as u32)).collect();
        by_addr.sort_unstable();
        for (ord, &(a, id)) in by_addr.iter().enumerate() {
            let entry = r0 + a as usize / 32;
            let half = 2 * (entry & 1);
            let t = &mut out[entry / 2];
            if t[half] == 0 {
                t[half + 1] = (t0 + ord) as u32;
            }
            t[half] |= 1 << (a % 32);
            let b = scene.boxes[d][id as usize];
            out[t0 + ord] = [a, lvl.masks[id as usize] as u32, b[0], b[1]];
        }
        rank_base.push(r0 as u32);
        r0 += blocks[d];
        t0 += by_addr.len();
    }
    // Level 0 holds the root alone, the first node texel.
    Ok(PackedBounds {
        texels: out,
        rank_base,
        root: rank_texels as u32,
    })
}

/// The DAG scene on the GPU.
pub struct GpuSceneDag {
    /// Texel views of the words (R32UI) and the bounds (RGBA32UI) when both fit
    /// maxTexelBufferElements. Declared first: views are destroyed before their buffers.
    pub texels: Option<(TexelView, TexelView)>,
    pub words: Buffer,
    pub bounds: Buffer,
    /// Per level (data base, field widths, entropy table base, first rank entry): the
    /// traversal's uniform block.
    pub level_table: Buffer,
    /// The root's texel in `bounds` (the entry that seeds a traversal).
    pub root: u32,
    /// The leaf voxels as 16-byte scene nodes (brute force only; uploaded when asked for).
    pub leaves: Option<Buffer>,
    pub leaf_count: u32,
    pub options: EncodeOptions,
    pub levels: u32,
    /// Geometry words and boxes with their rank table, bytes.
    pub geometry_bytes: u64,
    pub bounds_bytes: u64,
}

impl GpuSceneDag {
    /// Encodes `dag` with `options` (the file's geometry encoding) and uploads it with its
    /// bounds; `leaves` also uploads the leaf voxels for brute force (≤ 16 levels).
    pub fn upload(ctx: &GpuContext, dag: &Dag, options: EncodeOptions, leaves: bool) -> GpuResult<Self> {
        if dag.levels > MAX_DAG_SCENE_LEVELS {
            return Err(GpuError::Invalid(format!(
                "a DAG scene of {} levels: MegaViews takes at most {MAX_DAG_SCENE_LEVELS}",
                dag.levels
            )));
        }
        let scene = DagScene::new(dag).map_err(|e| GpuError::Invalid(format!("DAG scene: {e}")))?;
        let (e, addresses) = encode_mapped(dag, options).map_err(|e| GpuError::Invalid(e.to_string()))?;
        if e.words.len() as u64 >= u32::MAX as u64 / 4 {
            return Err(GpuError::Invalid(format!(
                "{} geometry words exceed the traversal's 32-bit byte addresses",
                e.words.len()
            )));
        }
        let PackedBounds {
            texels: bounds,
            rank_base,
            root,
        } = pack_bounds(&scene, &e, &addresses)?;
        let mut table = encoded_level_table(&e.header);
        for (d, r) in rank_base.iter().enumerate() {
            table[d][3] = *r;
        }
        let geometry_bytes = 4 * e.words.len() as u64;
        let bounds_bytes = 16 * bounds.len() as u64;
        let heap = ctx.info().device_local_bytes;
        if heap != 0 && geometry_bytes + bounds_bytes > heap {
            return Err(GpuError::Invalid(format!(
                "the DAG scene needs {} bytes, {} has {heap}",
                geometry_bytes + bounds_bytes,
                ctx.info().name
            )));
        }
        let words = upload_dag_words(ctx, "megaviews dag words", &e.words)?;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
        let bounds = ctx.buffer_from("megaviews dag bounds", usage, &bounds)?;
        let flat: Vec<[u32; 4]> = table.to_vec();
        let level_table = ctx.buffer_from(
            "megaviews dag levels",
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_BUFFER,
            &flat,
        )?;
        debug_assert_eq!(flat.len(), LEVEL_TABLE);
        let texels = TexelView::if_fits(ctx, &words, vk::Format::R32_UINT, 4)?.zip(TexelView::if_fits(
            ctx,
            &bounds,
            vk::Format::R32G32B32A32_UINT,
            16,
        )?);
        let (leaves, leaf_count) = if leaves {
            let packed = pack_leaves(dag)?;
            let n = packed.len() as u32;
            (
                Some(ctx.buffer_from("megaviews dag leaves", vk::BufferUsageFlags::STORAGE_BUFFER, &packed)?),
                n,
            )
        } else {
            (None, 0)
        };
        Ok(Self {
            texels,
            words,
            bounds,
            level_table,
            root,
            leaves,
            leaf_count,
            options,
            levels: dag.levels,
            geometry_bytes,
            bounds_bytes,
        })
    }
}

/// The leaf voxels of `dag` as 16-byte scene nodes (`VwSceneNodes`: 16-bit cells), for brute
/// force, which has no hierarchy.
fn pack_leaves(dag: &Dag) -> GpuResult<Vec<[u32; 4]>> {
    if dag.levels > 16 {
        return Err(GpuError::Invalid(format!(
            "brute force over a DAG of {} levels: its leaf list holds 16-bit cells (≤ 16 levels)",
            dag.levels
        )));
    }
    Ok(dag
        .leaves()
        .into_iter()
        .map(|(p, _)| [p[0] | p[1] << 16, p[2] | dag.levels << 16, 0, 0])
        .collect())
}
