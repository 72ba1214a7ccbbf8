//! The sparse voxel DAG with decoupled attributes (seed §2.4.1, Fig. 2.2).
//!
//! Geometry: identical subtrees are merged bottom-up; every child pointer carries an
//! offset = (depth-first pre-order index of the child) − (index of the parent) in the
//! original SVO, so the attribute index of any node is the sum of offsets along its path.
//! Attributes: dense arrays in that pre-order (Λ = number of SVO nodes, inner nodes
//! included: they hold the level-of-detail average of their children).
//!
//! Levels: node level d (0 = root) has children at level d + 1; the children of level
//! L − 1 are the leaf voxels, stored implicitly in the childmask.

pub mod attr;
pub mod build;
pub mod cdag;
pub mod encode;
pub mod encoded_load;
pub mod format;
pub mod palette;
pub mod palette_io;
pub mod part;
pub mod quantize;
pub mod query;
pub mod shard;
pub mod svo_layout;
pub mod tables;
pub mod trace;
pub mod verify;

use crate::voxel::GridTransform;

/// Largest Λ decoded into memory (per attribute array): `VASTWORLD_MAX_ENTRIES`, default
/// 2^31 (8 GiB per 32-bit array). A DAG compresses space, so a small file can describe an
/// enormous Λ; loaders refuse beyond this limit instead of allocating it.
pub fn max_in_memory_entries() -> u64 {
    std::env::var("VASTWORLD_MAX_ENTRIES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1 << 31)
}

/// One level of DAG nodes, packed: node i has `popcount(masks[i])` children at
/// `children[first[i]..]` (ids into the next level) with the matching `offsets`.
/// The lowest level stores no children: its leaves' offsets are 1, 2, … (rank + 1).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DagLevel {
    pub masks: Vec<u8>,
    pub first: Vec<u32>,
    pub children: Vec<u32>,
    pub offsets: Vec<u64>,
    /// SVO nodes in each node's subtree (the node included).
    pub sizes: Vec<u64>,
}

impl DagLevel {
    pub fn len(&self) -> usize {
        self.masks.len()
    }
    pub fn is_empty(&self) -> bool {
        self.masks.is_empty()
    }
}

/// The attribute arrays, one entry per SVO node in depth-first pre-order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Attributes {
    /// sRGB8 packed colors ([`attr::pack_color`]).
    pub colors: Vec<u32>,
    /// Octahedral 16:16 normals ([`attr::pack_normal`]).
    pub normals: Vec<u32>,
    /// Optional 8-bit mirror reflectance (0..=255); empty when no voxel reflects.
    pub reflectance: Vec<u8>,
}

/// A built DAG.
#[derive(Clone, Debug, PartialEq)]
pub struct Dag {
    pub levels: u32,
    pub grid: GridTransform,
    /// `nodes[d]` for d in 0..levels.
    pub nodes: Vec<DagLevel>,
    pub attributes: Attributes,
    /// SVO nodes per level 0..=levels (level `levels` = leaf voxels).
    pub svo_counts: Vec<u64>,
    /// How it was built (input, options), as JSON text.
    pub build_info: String,
}

impl Dag {
    /// Λ: number of SVO nodes = number of attribute entries.
    pub fn svo_node_count(&self) -> u64 {
        self.nodes.first().and_then(|l| l.sizes.first()).copied().unwrap_or(0)
    }

    /// Leaf voxels.
    pub fn voxel_count(&self) -> u64 {
        self.svo_counts.last().copied().unwrap_or(0)
    }

    /// DAG nodes over all levels (leaves are implicit).
    pub fn dag_node_count(&self) -> u64 {
        self.nodes.iter().map(|l| l.len() as u64).sum()
    }

    /// λ: distinct colors.
    pub fn distinct_colors(&self) -> usize {
        let mut v = self.attributes.colors.clone();
        v.sort_unstable();
        v.dedup();
        v.len()
    }

    /// The child `k` of node `node` at level `level`: (child id or leaf, offset), if present.
    pub fn child(&self, level: u32, node: u32, k: u32) -> Option<(u32, u64)> {
        let l = &self.nodes[level as usize];
        let mask = l.masks[node as usize];
        if mask >> k & 1 == 0 {
            return None;
        }
        let rank = (mask & ((1u16 << k) - 1) as u8).count_ones();
        if level + 1 == self.levels {
            // Leaf children: pre-order index = parent + rank + 1.
            Some((u32::MAX, rank as u64 + 1))
        } else {
            let at = (l.first[node as usize] + rank) as usize;
            Some((l.children[at], l.offsets[at]))
        }
    }
}
