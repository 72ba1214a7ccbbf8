//! The scene hierarchy (seed §3.3.1): the SVO expanded from the DAG (or built from leaf
//! voxels) as a flat breadth-first node array. Each node has a bounding sphere around its
//! cube cell (the seed uses "bounding sphere volumes encompassing the cubical voxels"), the
//! box of its leaves (the tighter bound culling may use), the linear-RGB average color and
//! the average normal of its leaves. The tree is fully expanded, so levels are limited to 11.

use glam::Vec3;

use super::MegaViewsError;
use super::octree::group_sorted;
use crate::dag::Dag;
use crate::dag::attr::{unpack_color, unpack_normal};
use crate::voxel::morton;

/// Most levels of a scene hierarchy (the seed's default, 2048³): the tree is expanded in
/// memory, about 100 bytes per node.
pub const MAX_SCENE_LEVELS: u32 = 11;

/// Largest cell whose node gets the box of its leaves; a larger one (only the root of an
/// 11-level scene) keeps its cell as box, so the GPU's 10-bit box offsets hold every box.
pub const MAX_BOX_SIDE: u32 = 1024;

/// A leaf voxel: integer grid position, linear RGB color, unit normal (or zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Voxel {
    pub pos: [u32; 3],
    pub color: Vec3,
    pub normal: Vec3,
}

/// One scene node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneNode {
    /// Bounding sphere center (the cube cell's center), grid units.
    pub center: Vec3,
    /// Bounding sphere radius: half the cell diagonal, `side·√3/2`.
    pub radius: f32,
    /// Cell side, `2^(levels − level)`; the subdivision rule compares cell sizes.
    pub side: f32,
    pub level: u32,
    /// Average linear RGB of the leaves below.
    pub color: Vec3,
    /// Normalized average of the leaves' normals (zero when they cancel).
    pub normal: Vec3,
    /// Children are `first_child + rank` for the set bits of `child_mask`.
    pub first_child: u32,
    pub child_mask: u8,
    pub parent: u32,
    /// Range of this node's leaves in [`SceneTree::leaves`] (leaves are Morton sorted).
    pub leaf_begin: u32,
    pub leaf_end: u32,
    /// Box of the leaves below (the tighter bound culling uses), grid units: the leaves'
    /// cubes fill [lo, hi], inside the cell.
    pub lo: [u32; 3],
    pub hi: [u32; 3],
}

impl SceneNode {
    pub fn is_leaf(&self) -> bool {
        self.child_mask == 0
    }
    /// The node's cell, in units of its side.
    pub fn cell(&self) -> [u32; 3] {
        (self.center / self.side).floor().as_uvec3().to_array()
    }
    /// The cell's corners in grid units: [lo, hi].
    pub fn cell_bounds(&self) -> ([u32; 3], [u32; 3]) {
        let s = self.side as u32;
        let c = self.cell();
        (c.map(|c| c * s), c.map(|c| (c + 1) * s))
    }
    /// Corners of the leaves' box as grid-space points.
    pub fn box_lo(&self) -> Vec3 {
        Vec3::new(self.lo[0] as f32, self.lo[1] as f32, self.lo[2] as f32)
    }
    pub fn box_hi(&self) -> Vec3 {
        Vec3::new(self.hi[0] as f32, self.hi[1] as f32, self.hi[2] as f32)
    }
    /// Child node indices.
    pub fn children(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.child_mask.count_ones()).map(move |r| self.first_child + r)
    }
}

/// The scene hierarchy: node 0 is the root, leaves are at level `levels`.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneTree {
    pub levels: u32,
    pub nodes: Vec<SceneNode>,
    /// The voxels, Morton sorted and deduplicated (the first occurrence wins).
    pub leaves: Vec<Voxel>,
    /// Node index of each leaf voxel (parallel to `leaves`).
    pub leaf_nodes: Vec<u32>,
}

impl SceneTree {
    /// Expands a DAG into its SVO (leaves with their attributes).
    pub fn from_dag(dag: &Dag) -> Result<SceneTree, MegaViewsError> {
        if dag.levels == 0 || dag.levels > MAX_SCENE_LEVELS {
            return Err(MegaViewsError::BadLevels(dag.levels));
        }
        let voxels: Vec<Voxel> = dag
            .leaves()
            .into_iter()
            .map(|(pos, index)| {
                let (c, n) = dag.attributes_at(index).unwrap_or((0, 0));
                Voxel {
                    pos,
                    color: unpack_color(c),
                    normal: unpack_normal(n),
                }
            })
            .collect();
        SceneTree::from_voxels(dag.levels, &voxels)
    }

    /// Builds the hierarchy over leaf voxels in a 2^levels grid.
    pub fn from_voxels(levels: u32, voxels: &[Voxel]) -> Result<SceneTree, MegaViewsError> {
        if levels == 0 || levels > MAX_SCENE_LEVELS {
            return Err(MegaViewsError::BadLevels(levels));
        }
        if voxels.is_empty() {
            return Err(MegaViewsError::EmptyScene);
        }
        let mut keyed = Vec::with_capacity(voxels.len());
        for (index, v) in voxels.iter().enumerate() {
            if v.pos.iter().any(|&c| c >> levels != 0) {
                return Err(MegaViewsError::VoxelOutside {
                    index,
                    pos: v.pos,
                    levels,
                });
            }
            keyed.push((morton::encode(v.pos[0], v.pos[1], v.pos[2]), index));
        }
        // Stable sort + dedup keeps the first voxel given for a cell.
        keyed.sort_by_key(|k| k.0);
        keyed.dedup_by_key(|k| k.0);
        let codes: Vec<u64> = keyed.iter().map(|k| k.0).collect();
        let leaves: Vec<Voxel> = keyed.iter().map(|k| voxels[k.1]).collect();

        let groups = group_sorted(&codes, levels);
        let mut nodes: Vec<SceneNode> = groups
            .iter()
            .map(|g| {
                let side = (1u32 << (levels - g.level)) as f32;
                let cell = Vec3::new(g.cell[0] as f32, g.cell[1] as f32, g.cell[2] as f32);
                SceneNode {
                    center: (cell + 0.5) * side,
                    radius: side * super::exact::HALF_SQRT3,
                    side,
                    level: g.level,
                    color: Vec3::ZERO,
                    normal: Vec3::ZERO,
                    first_child: g.first_child,
                    child_mask: g.child_mask,
                    parent: g.parent,
                    leaf_begin: g.begin,
                    leaf_end: g.end,
                    lo: [0; 3],
                    hi: [0; 3],
                }
            })
            .collect();
        let mut leaf_nodes = vec![0u32; leaves.len()];
        // Attributes: averages over each node's leaf range (ranges are contiguous).
        for n in nodes.iter_mut() {
            let range = &leaves[n.leaf_begin as usize..n.leaf_end as usize];
            let count = range.len() as f32;
            n.color = range.iter().map(|v| v.color).sum::<Vec3>() / count;
            n.normal = range.iter().map(|v| v.normal).sum::<Vec3>().normalize_or_zero();
            if n.side as u32 > MAX_BOX_SIDE {
                (n.lo, n.hi) = n.cell_bounds();
            } else {
                n.lo = range
                    .iter()
                    .fold([u32::MAX; 3], |a, v| std::array::from_fn(|k| a[k].min(v.pos[k])));
                n.hi = range
                    .iter()
                    .fold([0; 3], |a, v| std::array::from_fn(|k| a[k].max(v.pos[k] + 1)));
            }
        }
        for (i, n) in nodes.iter().enumerate() {
            if n.level == levels {
                leaf_nodes[n.leaf_begin as usize] = i as u32;
            }
        }
        Ok(SceneTree {
            levels,
            nodes,
            leaves,
            leaf_nodes,
        })
    }

    /// Whether `ancestor` is `node` or above it.
    pub fn is_ancestor(&self, ancestor: u32, mut node: u32) -> bool {
        while node != u32::MAX {
            if node == ancestor {
                return true;
            }
            node = self.nodes[node as usize].parent;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vox(x: u32, y: u32, z: u32, c: f32) -> Voxel {
        Voxel {
            pos: [x, y, z],
            color: Vec3::splat(c),
            normal: Vec3::Y,
        }
    }

    #[test]
    fn spheres_bound_leaves_and_colors_average() {
        let t = SceneTree::from_voxels(3, &[vox(0, 0, 0, 0.0), vox(7, 7, 7, 1.0), vox(7, 6, 7, 1.0)]).unwrap();
        assert_eq!(t.nodes[0].color, Vec3::splat(2.0 / 3.0));
        assert_eq!(t.nodes[0].center, Vec3::splat(4.0));
        for (i, n) in t.nodes.iter().enumerate() {
            for v in &t.leaves[n.leaf_begin as usize..n.leaf_end as usize] {
                let p = Vec3::new(v.pos[0] as f32, v.pos[1] as f32, v.pos[2] as f32);
                // Every corner of the voxel lies in the node's sphere.
                for k in 0..8 {
                    let c = p + Vec3::new((k & 1) as f32, (k >> 1 & 1) as f32, (k >> 2 & 1) as f32);
                    assert!((c - n.center).length() <= n.radius + 1e-4, "node {i}");
                }
            }
        }
        assert_eq!(t.leaf_nodes.len(), 3);
        for (l, &n) in t.leaf_nodes.iter().enumerate() {
            assert!(t.nodes[n as usize].is_leaf());
            assert_eq!(t.nodes[n as usize].leaf_begin as usize, l);
        }
    }

    #[test]
    fn from_dag_expands_every_leaf_with_its_attributes() {
        use crate::scene::VoxelScene;
        use crate::voxel::{GridTransform, VoxSource};
        let voxels: Vec<([u32; 3], Vec3)> = (0..200u32)
            .map(|i| ([i * 7 % 15, i * 13 % 14, i * 3 % 15], Vec3::splat((i % 5) as f32 / 5.0)))
            .collect::<std::collections::BTreeMap<_, _>>()
            .into_iter()
            .collect();
        let src = VoxSource::new(
            &VoxelScene {
                size: [15, 14, 15],
                voxels: voxels.clone(),
            },
            None,
        )
        .unwrap();
        let dag = crate::dag::build::build(&src, GridTransform::identity(4), &Default::default()).unwrap();
        let t = SceneTree::from_dag(&dag).unwrap();
        assert_eq!(t.leaves.len() as u64, dag.voxel_count());
        let leaf_count = t.nodes.iter().filter(|n| n.is_leaf()).count();
        assert_eq!(leaf_count, t.leaves.len());
        assert!(t.nodes.iter().all(|n| n.is_leaf() == (n.level == 4)));
        // SVO node count per level matches the DAG's.
        for (level, &count) in dag.svo_counts.iter().enumerate() {
            assert_eq!(
                t.nodes.iter().filter(|n| n.level as usize == level).count() as u64,
                count
            );
        }
        assert!(t.leaves.iter().all(|v| v.color.is_finite() && v.normal.is_finite()));
    }

    /// Leaf boxes are tight below cells of 1024; an 11-level root keeps its cell; the GPU
    /// packing holds every box.
    #[test]
    fn leaf_boxes_and_eleven_levels() {
        let t = SceneTree::from_voxels(11, &[vox(3, 5, 7, 0.0), vox(1500, 9, 2000, 1.0)]).unwrap();
        assert_eq!((t.nodes[0].lo, t.nodes[0].hi), ([0; 3], [2048; 3]));
        for n in &t.nodes[1..] {
            let range = &t.leaves[n.leaf_begin as usize..n.leaf_end as usize];
            for k in 0..3 {
                assert_eq!(n.lo[k], range.iter().map(|v| v.pos[k]).min().unwrap());
                assert_eq!(n.hi[k], range.iter().map(|v| v.pos[k] + 1).max().unwrap());
            }
        }
        let boxes = crate::passes::megaviews::gpu_traverse::pack_boxes(&t).unwrap();
        // The level-1 node of the first voxel: cell 0, box [3, 4) × [5, 6) × [7, 8).
        let l1 = t.nodes.iter().position(|n| n.level == 1 && n.lo == [3, 5, 7]).unwrap();
        assert_eq!(boxes[l1], [3 | 5 << 10 | 7 << 20, 1020 | 1018 << 10 | 1016 << 20]);
        assert_eq!(boxes[0], [0, 0]);
        assert_eq!(
            SceneTree::from_voxels(12, &[vox(0, 0, 0, 0.0)]),
            Err(MegaViewsError::BadLevels(12))
        );
    }

    #[test]
    fn bad_scene_input_is_an_error() {
        assert_eq!(SceneTree::from_voxels(3, &[]), Err(MegaViewsError::EmptyScene));
        assert_eq!(
            SceneTree::from_voxels(0, &[vox(0, 0, 0, 0.0)]),
            Err(MegaViewsError::BadLevels(0))
        );
        assert!(matches!(
            SceneTree::from_voxels(2, &[vox(4, 0, 0, 0.0)]),
            Err(MegaViewsError::VoxelOutside { index: 0, .. })
        ));
    }
}
