//! Point queries: (x, y, z, level) → the node there, its attribute index and attributes.

use super::Dag;
use super::encode::DagGeometry;

/// A node found by a query or a ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeHit {
    /// Level of the node: 0 = root, L = leaf voxel.
    pub level: u32,
    /// DAG node id at that level (`u32::MAX` for leaf voxels, which are implicit).
    pub node: u32,
    /// Depth-first pre-order index = attribute index.
    pub index: u64,
}

impl Dag {
    /// The node at integer coordinates (x, y, z) of `level` (each < 2^level), if it exists.
    pub fn query(&self, x: u32, y: u32, z: u32, level: u32) -> Option<NodeHit> {
        query(self, x, y, z, level)
    }

    /// Color (packed sRGB8) and normal (packed octahedral) of attribute `index`.
    pub fn attributes_at(&self, index: u64) -> Option<(u32, u32)> {
        let i = usize::try_from(index).ok()?;
        Some((*self.attributes.colors.get(i)?, *self.attributes.normals.get(i)?))
    }

    /// A box (grid units, [lo, hi]) around every voxel, from the occupied cells `depth` levels
    /// down (at most `levels`; 2^depth per side, so at most 8^depth nodes are visited): tight to
    /// 2^(levels − depth) voxels. None for an empty DAG.
    pub fn occupied_box(&self, depth: u32) -> Option<([u32; 3], [u32; 3])> {
        let depth = depth.min(self.levels);
        let cell = 1u32 << (self.levels - depth);
        let (mut lo, mut hi) = ([u32::MAX; 3], [0u32; 3]);
        let mut stack = vec![(0u32, 0u32, [0u32; 3])];
        while let Some((d, node, at)) = stack.pop() {
            if d == depth {
                for a in 0..3 {
                    lo[a] = lo[a].min(at[a]);
                    hi[a] = hi[a].max(at[a] + cell);
                }
                continue;
            }
            let half = 1u32 << (self.levels - d - 1);
            for k in 0..8u32 {
                if let Some((child, _)) = self.child(d, node, k) {
                    let c = [
                        at[0] + (k & 1) * half,
                        at[1] + (k >> 1 & 1) * half,
                        at[2] + (k >> 2 & 1) * half,
                    ];
                    stack.push((d + 1, child, c));
                }
            }
        }
        (lo[0] <= hi[0]).then_some((lo, hi))
    }

    /// Every leaf voxel as (x, y, z, attribute index), in Morton order (for verification).
    pub fn leaves(&self) -> Vec<([u32; 3], u64)> {
        let mut out = Vec::new();
        let mut stack = vec![(0u32, 0u32, [0u32; 3], 0u64)];
        while let Some((d, node, lo, index)) = stack.pop() {
            let half = 1u32 << (self.levels - d - 1);
            // Push in reverse so children pop in child order.
            for k in (0..8).rev() {
                let Some((child, off)) = self.child(d, node, k) else {
                    continue;
                };
                let c = [
                    lo[0] + (k & 1) * half,
                    lo[1] + (k >> 1 & 1) * half,
                    lo[2] + (k >> 2 & 1) * half,
                ];
                if d + 1 == self.levels {
                    out.push((c, index + off));
                } else {
                    stack.push((d + 1, child, c, index + off));
                }
            }
        }
        // Stack order gives pre-order per subtree; leaves of one node come out reversed.
        out.sort_by_key(|(p, _)| crate::voxel::morton::encode(p[0], p[1], p[2]));
        out
    }
}

/// [`Dag::query`] on any geometry (the in-memory DAG or an encoding): the node at
/// (x, y, z) of `level`, if it exists.
pub fn query<G: DagGeometry + ?Sized>(g: &G, x: u32, y: u32, z: u32, level: u32) -> Option<NodeHit> {
    if level > g.levels() || [x, y, z].iter().any(|&c| (c as u64) >= 1u64 << level) {
        return None;
    }
    let (mut node, mut index) = (g.root(), 0u64);
    for d in 0..level {
        let b = level - 1 - d;
        let k = (x >> b & 1) | (y >> b & 1) << 1 | (z >> b & 1) << 2;
        let (child, off) = g.child(d, node, k)?;
        node = child;
        index += off;
    }
    Some(NodeHit { level, node, index })
}
